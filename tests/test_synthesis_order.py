"""The ordered quartic decay NLP (b1 <= b2 rows): where it is used and its fallbacks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synth.formulations.robust_nlp import (
    ORDER_MIN_MARGIN,
    NLPScaling,
    decay_nlp,
    order_safe,
)
from synth.model import Robot, StiffnessInterval
from synth.problem import Problem
from synth.synthesis.interval import closed_form_starts

PAPER = Robot(M=50.0, g=9.8, l=1.0, J1=50.0, J2=0.3)


def _points(robot: Robot, K_min: float, K_max: float) -> np.ndarray:
    return np.array([[K, robot.Mgl, robot.J1, robot.J2] for K in (K_min, K_max)])


@pytest.mark.parametrize(("factor", "expected"), [
    (2.0, True), (ORDER_MIN_MARGIN, True), (ORDER_MIN_MARGIN * (1 - 1e-12), False),
    (1.001, False)])
def test_order_safe_needs_every_scenario_clear_of_Mgl(factor, expected):
    pts = _points(PAPER, factor * PAPER.Mgl, 20.0 * PAPER.Mgl)
    assert order_safe(pts) is expected
    assert order_safe(pts[::-1]) is expected


def _solve(robot: Robot, K_min: float, K_max: float, *, max_iter: int = 300):
    iv = StiffnessInterval(K_min, K_max)
    start = closed_form_starts(Problem(robot, iv), (0.0,))[0]
    nlp = decay_nlp(2, max_iter=max_iter)
    sol = nlp.solve(_points(robot, K_min, K_max), start, 0.9 * robot.foot_mode(K_min),
                    scaling=NLPScaling.for_robot(robot, iv))
    return nlp, sol


def test_near_degenerate_scenarios_solve_the_unordered_nlp():
    robot = PAPER
    K_min = 1.01 * robot.Mgl
    nlp, sol = _solve(robot, K_min, 10.0 * K_min)
    assert nlp._plain is not None  # the unordered solver ran
    # the same solve by hand: the unordered NLP from the unsorted start factors
    iv = StiffnessInterval(K_min, 10.0 * K_min)
    start = closed_form_starts(Problem(robot, iv), (0.0,))[0]
    sc = NLPScaling.for_robot(robot, iv)
    a0 = 0.9 * robot.foot_mode(K_min)
    x0 = [start.k * start.f1 / sc.w0**2, start.k * start.f2 / sc.w0, start.k / sc.k_scale,
          a0 / sc.w0]
    par = [sc.w0, sc.k_scale, sc.Mgl_ref]
    for p in _points(robot, K_min, 10.0 * K_min):
        par += [p[0], p[1], p[2], p[2] + p[3]]
        x0 += nlp.start_factors(p, start, a0, sc.w0, ordered=False)
    inf = math.inf
    lbx = [-inf, 0.0, 0.0, -inf] + [0.0] * 8
    ubx = [inf] * 12
    lbg = [0.0] * 8 + [0.0, 0.0, -inf, 0.0]
    ubg = [0.0] * 8 + [inf] * 4
    x, _, its = nlp._solve_plain(x0, par, lbx, ubx, lbg, ubg)
    assert sol.iterations == its
    assert sol.decay_rate == x[3] * sc.w0


def test_an_ordered_solve_that_hits_its_limit_is_redone_unordered():
    # 3 iterations cannot converge: the unordered solve from the same start follows (3 more)
    nlp, sol = _solve(PAPER, 1000.0, 10000.0, max_iter=3)
    assert nlp._plain is not None
    assert sol.iterations == 6
    assert sol.return_status == "Maximum_Iterations_Exceeded"


def test_only_first_solves_of_the_quartic_are_ordered():
    assert decay_nlp(2).ordered
    assert not decay_nlp(3, warm=True).ordered
    nlp = decay_nlp(3, warm=True)
    assert nlp._plain is nlp._solver  # one unordered solver, no second build


def test_a_round_settles_only_at_the_best_certified_rate():
    from synth.formulations.robust_nlp import NLPSolution
    from synth.model.parameters import Gains
    from synth.status import SolverStatus
    from synth.synthesis.exchange import Candidate, Evaluation
    from synth.synthesis.interval import _IntervalExchange

    problem = Problem(PAPER, StiffnessInterval(1000.0, 10000.0))
    ix = _IntervalExchange(problem)
    g = Gains(f1=1458.0, f2=620.0, k=0.02)

    def cand(nlp_rate: float, cert_rate: float) -> Candidate:
        sol = NLPSolution(g, nlp_rate, SolverStatus.SOLVED, "Solve_Succeeded", 10)
        return Candidate(sol, Evaluation(cert_rate, None, object()), ())

    early = cand(3.0, 2.0)  # certified 2.0, short of its NLP value: not settled
    poorer = cand(1.0, 1.0)  # meets its NLP value, but below the earlier certificate
    assert not ix.settled([early])
    assert ix.settled([poorer])
    assert not ix.settled([early, poorer])
    assert ix.settled([early, cand(2.5, 2.5)])
