"""Synthesis: known answers, certified gains against the stability conditions, failure policy."""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import replace
from fractions import Fraction

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import synth
from synth.analysis.certificate import certify_interval
from synth.analysis.conditions import eq20_f1_bound, eq30_K_boundary
from synth.analysis.decay import decay_rates, nominal_optimum
from synth.errors import SolverError
from synth.model import Robot, StiffnessInterval, closed_loop_matrix
from synth.model.polynomials import closed_loop_coefficients
from synth.problem import GainBounds, Problem, SolverOptions
from synth.status import SolverStatus, from_ipopt
from tests.conftest import random_problem


def max_real_root(robot: Robot, gains, K: float) -> float:
    """Largest real part of the closed-loop roots, from the exact rational coefficients with
    50-digit root finding: independent of floating-point eigenvalues, whose error near the
    coalesced roots of an optimum is about eps^(1/m) for an m-fold root."""
    with mpmath.workdps(50):
        Mgl = Fraction(robot.M) * Fraction(robot.g) * Fraction(robot.l)
        J1 = Fraction(robot.J1)
        J = J1 + Fraction(robot.J2)
        f1, f2, k = (Fraction(v) for v in gains.as_tuple())
        c = closed_loop_coefficients(Mgl, J, J1, k * f1, k * f2, k, Fraction(K))
        coeffs = [mpmath.mpf(1)] + [mpmath.mpf(x.numerator) / x.denominator for x in c]
        roots = mpmath.polyroots(coeffs[::-1], maxsteps=400, extraprec=400, asc=True)
        return float(max(mpmath.re(r) for r in roots))


def _check_certified(result, n=400):
    """Every closed-loop root, at many K, lies left of minus the certified rate; Eq. 20/30."""
    p, g = result.problem, result.gains
    iv, r = p.interval, p.robot
    a = result.certified_decay_rate
    assert a > 0
    assert a <= result.upper_bound
    assert g.f1 > eq20_f1_bound(r, iv.K_min) and g.f2 > 0  # Eq. 20 on the whole interval
    assert eq30_K_boundary(r, g.f1) < iv.K_min  # Eq. 30
    assert result.zero_dynamics.eq20 and result.zero_dynamics.eq30
    Ks = np.unique(np.concatenate([np.linspace(iv.K_min, iv.K_max, n),
                                   np.geomspace(iv.K_min, iv.K_max, n)]))
    Ks = np.clip(Ks, iv.K_min, iv.K_max)  # geomspace may round just outside the interval
    for K in Ks:
        # eigenvalues of A - k B C agree to the accuracy a clustered spectrum allows
        eig = np.linalg.eigvals(closed_loop_matrix(r, g, K))
        assert np.max(eig.real) < -a + 1e-3 * a
    for K in Ks[:: max(1, len(Ks) // 40)]:
        assert max_real_root(r, g, K) < -a
    # the number reported is the exact certificate of the exact gains reported
    again = certify_interval(r, g, iv)
    assert again.decay_rate == result.certified_decay_rate


def test_paper_case_reaches_the_reference(paper_problem):
    """The best known certified robust decay rate on the paper's case is 3.126414 1/s."""
    res = synth.synthesize(paper_problem)
    assert res.certified_decay_rate >= 3.126413
    assert res.upper_bound == pytest.approx(3.184206, abs=5e-7)
    assert res.stats.status in (SolverStatus.SOLVED, SolverStatus.ACCEPTABLE) and res.converged
    assert res.gains.f1 == pytest.approx(1458.49, rel=1e-4)
    assert res.gains.f2 == pytest.approx(619.567, rel=1e-4)
    assert res.gains.k == pytest.approx(0.0203717, rel=1e-4)
    _check_certified(res)


@pytest.mark.parametrize("K", [1000.0, 3000.0, 8000.0])
def test_nominal_mode_reaches_the_closed_form_limit(paper_robot, K):
    res = synth.synthesize(Problem(paper_robot, StiffnessInterval(K, K)))
    w = paper_robot.foot_mode(K)
    # the optimum is a quadruple root that float gains cannot hold (it moves by eps^(1/4));
    # the declustered closed form certifies within 1e-6 of the limit
    assert res.certified_decay_rate == pytest.approx(w, rel=1e-6)
    assert res.certified_decay_rate < w
    assert res.source == "closed-form"
    _check_certified(res)


@pytest.mark.parametrize("seed", range(6))
def test_random_problems_are_certified(seed):
    res = synth.synthesize(random_problem(random.Random(100 + seed)))
    _check_certified(res, n=150)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    M=st.floats(20, 120), l=st.floats(0.5, 1.3), inertia=st.floats(0.8, 1.2),
    J2=st.floats(0.05, 2.0), lo=st.floats(1.05, 6.0), ratio=st.floats(1.0, 30.0),
)
def test_hypothesis_random_robots(M, l, inertia, J2, lo, ratio):
    robot = Robot(M=M, g=9.81, l=l, J1=M * l * l * inertia, J2=J2)
    K_min = robot.Mgl * lo
    res = synth.synthesize(Problem(robot, StiffnessInterval(K_min, K_min * ratio)))
    _check_certified(res, n=60)
    # the robust optimum can never beat the nominal one at K_min
    assert res.certified_decay_rate <= robot.foot_mode(K_min)


def test_near_degenerate_interval_does_not_settle_for_a_runaway():
    """K_min 1 % above Mgl: every closed-form start runs away to k -> 0 (a converged solve
    certified at 2e-12 1/s); the weak answer escalates to the global phase, which finds
    0.0237 1/s (bench/bench_near_degenerate.py, case nd1343)."""
    robot = Robot(M=26.66142225130025, g=9.81, l=1.2245688615308346, J1=54.28481713880473,
                  J2=0.025952504806455463)
    p = Problem(robot, StiffnessInterval(323.40422009848487, 4514.321756308234))
    res = synth.synthesize(p)
    _check_certified(res, n=200)
    w = robot.foot_mode(p.interval.K_min)
    assert res.certified_decay_rate >= 0.05 * w  # 0.0987 w; the runaway gave 1e-11 w
    base = certify_interval(robot, nominal_optimum(robot, p.interval.K_min), p.interval)
    assert res.certified_decay_rate > 100 * base.decay_rate


def test_wider_interval_never_helps(paper_robot):
    rates = [
        synth.synthesize(Problem(paper_robot, StiffnessInterval(1000.0, hi))).certified_decay_rate
        for hi in (1000.0, 2000.0, 5000.0, 10000.0, 30000.0)
    ]
    assert all(b <= a * (1 + 1e-9) for a, b in itertools.pairwise(rates))


def test_gain_bounds_are_respected(paper_problem):
    p = replace(paper_problem, bounds=GainBounds(k_max=0.015, f1_max=5000.0, f2_min=100.0))
    res = synth.synthesize(p)
    assert res.gains.k <= 0.015 * (1 + 1e-9)
    assert res.gains.f1 <= 5000.0 * (1 + 1e-9)
    assert res.gains.f2 >= 100.0 * (1 - 1e-9)
    _check_certified(res)
    free = synth.synthesize(paper_problem)
    assert res.certified_decay_rate <= free.certified_decay_rate * (1 + 1e-9)


def test_infeasible_bounds_raise_solver_error(paper_problem):
    """f1 capped below the Eq. 20 bound: no stabilising gains, a solver failure, not a result."""
    p = replace(paper_problem, bounds=GainBounds(f1_max=900.0))
    with pytest.raises(SolverError, match=r"no stabilising gains exist .* = 960\.784 N m/rad"):
        synth.synthesize(p)
    with pytest.raises(SolverError, match=r"Raise f1_max above 960\.784"):
        synth.synthesize_limited(p)


def test_limited_solve_policy(paper_problem, monkeypatch):
    """When every solve hits its limit (escalation included), synthesize raises;
    synthesize_limited returns a certified, not-converged result (the rockit failure policy)."""
    import synth.synthesis.interval as interval_mod

    real = interval_mod._IntervalExchange.solve

    def limited(self, points, gains, a, *, max_iter=None):
        sol = real(self, points, gains, a, max_iter=3)
        return replace(sol, status=SolverStatus.LIMITED) if sol.gains is not None else sol

    monkeypatch.setattr(interval_mod._IntervalExchange, "solve", limited)
    p = replace(paper_problem, solver=SolverOptions(max_iter=3, starts=1, exchange_rounds=0))
    with pytest.raises(SolverError, match="no certified"):
        synth.synthesize(p)
    try:
        res = synth.synthesize_limited(p)
    except SolverError:
        return  # an iterate that is not even robustly stable is also a failure
    assert not res.converged and res.stats.status is SolverStatus.LIMITED
    assert certify_interval(p.robot, res.gains, p.interval).decay_rate == res.certified_decay_rate


def test_limits_escalate_on_their_own(paper_problem, monkeypatch):
    """A first stage that only hits its limit is not a failure: the method escalates (every
    start, ten times the default iterations) and reports a converged, certified result
    (issue 16: escalate before any failure)."""
    import synth.synthesis.interval as interval_mod

    real = interval_mod._IntervalExchange.solve

    def first_stage_limited(self, points, gains, a, *, max_iter=None):
        sol = real(self, points, gains, a, max_iter=max_iter)
        if (max_iter or 0) < 3000 and sol.gains is not None:
            return replace(sol, status=SolverStatus.LIMITED)
        return sol

    monkeypatch.setattr(interval_mod._IntervalExchange, "solve", first_stage_limited)
    res = synth.synthesize(paper_problem)
    assert res.converged
    assert res.certified_decay_rate >= 3.126413 - 1e-6
    assert certify_interval(paper_problem.robot, res.gains,
                            paper_problem.interval).decay_rate == res.certified_decay_rate


@pytest.mark.parametrize(
    ("text", "status"),
    [
        ("Solve_Succeeded", SolverStatus.SOLVED),
        ("Solved_To_Acceptable_Level", SolverStatus.ACCEPTABLE),
        ("Maximum_Iterations_Exceeded", SolverStatus.LIMITED),
        ("Maximum_CpuTime_Exceeded", SolverStatus.LIMITED),
        ("Infeasible_Problem_Detected", SolverStatus.FAILED),
        ("Restoration_Failed", SolverStatus.FAILED),
        ("something new", SolverStatus.FAILED),
    ],
)
def test_ipopt_status_mapping(text, status):
    assert from_ipopt(text) is status
    assert status.converged == (status in (SolverStatus.SOLVED, SolverStatus.ACCEPTABLE))


def test_solver_is_built_once():
    from synth.formulations.robust_nlp import decay_nlp

    synth.synthesize(Problem.paper())
    before = decay_nlp.cache_info()
    synth.synthesize(Problem.paper())
    after = decay_nlp.cache_info()
    assert after.misses == before.misses and after.hits > before.hits


def test_result_is_frozen(paper_problem):
    res = synth.synthesize(paper_problem)
    with pytest.raises(AttributeError):
        res.gains = None  # type: ignore[misc]
    assert math.isfinite(res.stats.wall_time) and res.stats.solves >= 1


def test_decay_profile_is_flat_at_the_optimum(paper_problem):
    """At the robust optimum the worst-case decay is attained at both ends (the certificate
    reports one of them) and the profile stays above the certified value in between."""
    res = synth.synthesize(paper_problem)
    iv = paper_problem.interval
    d = decay_rates(paper_problem.robot, res.gains, np.linspace(iv.K_min, iv.K_max, 2001))
    assert d.min() >= res.certified_decay_rate * (1 - 1e-9)
    assert d[0] == pytest.approx(res.certified_decay_rate, rel=1e-6)
    assert d[-1] == pytest.approx(res.certified_decay_rate, rel=1e-6)


def test_polish_recovers_a_double_root_optimum():
    """A tiny robot whose optimum has a double root at K_min. Synthesis reaches what
    differential evolution + Nelder-Mead reach (0.0594964442 1/s). Perturbing its gains by 1e-8
    costs ~1e-7 of the certified rate (square-root sensitivity), as a solver's residual can;
    the polish of the certified rate then recovers it."""
    from synth.formulations.robust_nlp import NLPSolution
    from synth.synthesis.exchange import Candidate, Evaluation
    from synth.synthesis.interval import _IntervalExchange, _polish

    robot = Robot(M=1e-3, g=9.8, l=1e-3, J1=1e-6, J2=1e-7)
    problem = Problem(robot, StiffnessInterval(1e-5, 1e-3))
    res = synth.synthesize(problem)
    assert res.certified_decay_rate >= 0.0594964442 * (1 - 1e-6)
    g = res.gains
    shaken = synth.Gains(g.f1 * (1 + 1e-8), g.f2, g.k)
    cert = certify_interval(robot, shaken, problem.interval)
    assert res.certified_decay_rate - cert.decay_rate > 1e-9 * cert.upper_bound
    sol = NLPSolution(gains=shaken, decay_rate=res.certified_decay_rate, status=res.stats.status,
                      return_status=res.stats.return_status, iterations=0)
    ix = _IntervalExchange(problem)
    judged = ix.judge(shaken)
    polished, source = _polish(problem, ix, Candidate(sol, Evaluation(cert.decay_rate, None,
                                                                      judged), res.points))
    assert source == "nlp+polish"
    assert polished.evaluation.rate >= res.certified_decay_rate * (1 - 1e-8)
    assert polished.evaluation.rate > cert.decay_rate


@pytest.mark.parametrize(
    "bounds",
    [
        GainBounds(f1_max=1400.0),
        GainBounds(f1_min=1500.0),
        GainBounds(f2_max=600.0),
        GainBounds(f2_min=650.0),
        GainBounds(k_max=0.019),
        GainBounds(k_min=0.021),
        GainBounds(f1_max=1400.0, f2_max=600.0, k_max=0.019),
    ],
)
def test_active_bounds_are_met_exactly_and_beat_the_clipped_optimum(paper_problem, bounds):
    """Each range, when it cuts the free optimum, is met exactly (not up to the solver's
    tolerance), and the answer beats the naive feasible point: the free optimum clipped."""
    free = synth.synthesize(paper_problem)
    res = synth.synthesize(replace(paper_problem, bounds=bounds))
    assert bounds.contains(res.gains)
    clipped = bounds.clip(free.gains)
    assert clipped != free.gains  # the bound is active
    naive = certify_interval(paper_problem.robot, clipped, paper_problem.interval).decay_rate
    assert res.certified_decay_rate >= naive
    assert res.certified_decay_rate <= free.certified_decay_rate * (1 + 1e-9)
    moved = [name for name in ("f1", "f2", "k")
             if getattr(clipped, name) != getattr(free.gains, name)]
    if len(moved) == 1:  # one range cut the free optimum: the answer sits on it
        name = moved[0]
        assert getattr(res.gains, name) == pytest.approx(getattr(clipped, name), rel=1e-6)
    _check_certified(res, n=100)
