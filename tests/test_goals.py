"""Design goals: the [goals] table, the exact pole-region certificates against independent
high-precision roots, fragility known answers, goal analysis verdicts."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synth.analysis.decay import nominal_optimum
from synth.analysis.gain_box import GainBox, hermite_matrix
from synth.analysis.goals import goal_analysis
from synth.analysis.pole_regions import (
    certify_decay,
    certify_max_frequency,
    certify_min_damping,
    region_holds,
)
from synth.errors import ParameterError, ProblemFileError
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients
from synth.problem import Problem, problem_from_dict
from synth.problem.goals import Goals
from synth.report.goals import goals_record
from tests.conftest import random_problem

ISSUE_GAINS = Gains(f1=1458.49, f2=619.567, k=0.0203717)
PAPER_IV = StiffnessInterval(1000.0, 10000.0)


# --------------------------------------------------------------------------------------------
# [goals] table
# --------------------------------------------------------------------------------------------


def _paper_dict(goals: dict) -> dict:
    return {"robot": {"M": 50.0, "g": 9.8, "l": 1.0, "J1": 50.0, "J2": 0.3},
            "stiffness": {"K_min": 1000.0, "K_max": 10000.0}, "goals": goals}


def test_goals_table_reads():
    p = problem_from_dict(_paper_dict({"gain_tolerance": 0.01, "min_damping": 0.5,
                                       "max_frequency": 40}), where="x.toml")
    assert p.goals == Goals(gain_tolerance=0.01, min_damping=0.5, max_frequency=40.0)
    assert p.goals.tolerance == 0.01
    assert problem_from_dict(_paper_dict({})["robot"] and {
        "robot": _paper_dict({})["robot"], "stiffness": _paper_dict({})["stiffness"]}).goals is None


@pytest.mark.parametrize("table, fragment", [
    ({"gain_tol": 0.01}, "unknown key 'gain_tol'"),
    ({"gain_tolerance": 0.0}, "(0, 0.5]"),
    ({"gain_tolerance": 0.7}, "(0, 0.5]"),
    ({"min_damping": 1.0}, "(0, 1)"),
    ({"min_damping": -0.1}, "(0, 1)"),
    ({"max_frequency": 0}, "> 0 rad/s"),
    ({"min_decay": -1.0}, "> 0 1/s"),
    ({"objective": "speed"}, "one of 'decay', 'tolerance'"),
    ({"objective": "tolerance"}, "needs min_decay"),
    ({"objective": "tolerance", "min_decay": 1.5, "gain_tolerance": 0.01}, "remove"),
    ({"min_damping": "0.5"}, "must be a number"),
    ({"objective": 3}, "must be a string"),
])
def test_goals_table_refuses(table, fragment):
    with pytest.raises((ParameterError, ProblemFileError)) as exc:
        problem_from_dict(_paper_dict(table), where="x.toml")
    assert fragment in str(exc.value)
    assert "x.toml" in str(exc.value)


def test_goals_constructor_validates():
    with pytest.raises(ParameterError, match=r"\(0, 1\)"):
        Goals(min_damping=2.0)
    with pytest.raises(ParameterError, match="Goals"):
        Problem(Robot.paper(), PAPER_IV, goals={"min_damping": 0.5})


# --------------------------------------------------------------------------------------------
# The Hermite matrix criterion
# --------------------------------------------------------------------------------------------


def test_hermite_matrix_decides_hurwitz_for_complex_quartics():
    rng = np.random.default_rng(3)
    for _ in range(500):
        roots = rng.normal(size=4) + 1j * rng.normal(size=4)
        H = hermite_matrix(np.poly(roots)[::-1])
        np.testing.assert_allclose(H, H.conj().T, atol=1e-12)
        assert (np.linalg.eigvalsh(H)[0] > 0) == bool(np.all(roots.real < 0))


# --------------------------------------------------------------------------------------------
# Independent check: high-precision roots on dense K at box corners and interior points
# --------------------------------------------------------------------------------------------


def _mp_roots(robot: Robot, g: Gains, K: float) -> list:
    mpmath.mp.dps = 40
    mp = mpmath.mpf
    c3, c2, c1, c0 = closed_loop_coefficients(mp(robot.Mgl), mp(robot.J), mp(robot.J1),
                                              mp(g.k) * mp(g.f1), mp(g.k) * mp(g.f2), mp(g.k),
                                              mp(K))
    return mpmath.polyroots([c0, c1, c2, c3, 1], maxsteps=200, extraprec=100, asc=True)


def _float_roots(robot: Robot, g: Gains, K: float) -> np.ndarray:
    c3, c2, c1, c0 = closed_loop_coefficients(robot.Mgl, robot.J, robot.J1, g.k * g.f1,
                                              g.k * g.f2, g.k, K)
    return np.roots([1.0, c3, c2, c1, c0])


def _independent(robot: Robot, gains: Gains, iv: StiffnessInterval, t: float, *, n_K: int,
                 interior: int, seed: int = 1) -> tuple[float, float, float]:
    """Worst decay, damping and modulus over the gain-box corners, ``interior`` random gains
    and ``n_K`` stiffness values: float roots everywhere, then 40-digit roots (mpmath) at
    every point within 1e-3 of the float worst of each quantity (float roots of clustered
    roots are good to about eps^(1/4); floats find the worst points,
    the value returned is the high-precision one)."""
    pts = [gains]
    if t > 0:
        f1, f2, k = gains.as_tuple()
        pts += [Gains(f1 * (1 + a * t), f2 * (1 + b * t), k * (1 + c * t))
                for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]
        rng = random.Random(seed)
        pts += [Gains(f1 * (1 + rng.uniform(-t, t)), f2 * (1 + rng.uniform(-t, t)),
                      k * (1 + rng.uniform(-t, t))) for _ in range(interior)]
    Ks = [iv.K_min] if iv.nominal else list(np.linspace(iv.K_min, iv.K_max, n_K))
    where = [(g, K) for g in pts for K in Ks]
    per = np.array([[(-r.real).min(), (-r.real / np.abs(r)).min(), np.abs(r).max()]
                    for r in (_float_roots(robot, g, K) for g, K in where)])
    near = set()
    for j, worst in enumerate((per[:, 0].min(), per[:, 1].min(), per[:, 2].max())):
        near |= set(np.flatnonzero(np.abs(per[:, j] - worst) <= 1e-3 * max(abs(worst), 1.0)))
    decay, damping, freq = math.inf, math.inf, 0.0
    for i in sorted(near):
        for r in _mp_roots(robot, *where[i]):
            re, mod = float(mpmath.re(r)), float(abs(r))
            decay = min(decay, -re)
            damping = min(damping, -re / mod)
            freq = max(freq, mod)
    return decay, damping, freq


@pytest.mark.parametrize("t, n_K", [(0.0, 300), (0.01, 40)])
def test_certificates_never_beat_high_precision_roots(t, n_K):
    robot = Robot.paper()
    decay, damping, freq = _independent(robot, ISSUE_GAINS, PAPER_IV, t, n_K=n_K, interior=2)
    d = certify_decay(robot, ISSUE_GAINS, PAPER_IV, tolerance=t)
    z = certify_min_damping(robot, ISSUE_GAINS, PAPER_IV, tolerance=t)
    w = certify_max_frequency(robot, ISSUE_GAINS, PAPER_IV, tolerance=t)
    assert d.value <= decay
    assert z.value <= damping
    assert w.value >= freq
    # and they are tight (to the coarseness of the K grid)
    assert d.value == pytest.approx(decay, rel=1e-3)
    assert z.value == pytest.approx(damping, rel=1e-3)
    assert w.value == pytest.approx(freq, rel=1e-3)


@pytest.mark.parametrize("t, expected", [(0.001, 2.256), (0.01, 1.605), (0.05, 0.985)])
def test_fragility_known_answers(t, expected):
    # the issue's table for the rounded reference gains (+-0.1 %: 2.257 for the full-precision
    # gains; these 6-digit gains give 2.2563)
    cert = certify_decay(Robot.paper(), ISSUE_GAINS, PAPER_IV, tolerance=t)
    assert cert.value == pytest.approx(expected, abs=1.5e-3)
    assert cert.value <= cert.sampled


def test_worst_damping_at_an_end_of_the_interval():
    # for the reference gains the least damped root sits at K_max (ringing after a push)
    robot = Robot.paper()
    at_end = min(float(-mpmath.re(r) / abs(r)) for r in _mp_roots(robot, ISSUE_GAINS, 10000.0))
    inside = min(float(-mpmath.re(r) / abs(r)) for K in np.linspace(1000, 9900, 40)
                 for r in _mp_roots(robot, ISSUE_GAINS, K))
    assert at_end < inside
    z = certify_min_damping(robot, ISSUE_GAINS, PAPER_IV)
    assert z.value <= at_end
    assert z.value == pytest.approx(at_end, rel=1e-8)
    assert z.value == pytest.approx(0.165174, abs=1e-6)


def test_region_holds_is_exact_at_and_beyond_the_certified_level():
    robot = Robot.paper()
    z = certify_min_damping(robot, ISSUE_GAINS, PAPER_IV)
    assert region_holds(robot, ISSUE_GAINS, PAPER_IV, "min_damping", z.value)
    assert not region_holds(robot, ISSUE_GAINS, PAPER_IV, "min_damping", z.sampled * 1.0001)
    w = certify_max_frequency(robot, ISSUE_GAINS, PAPER_IV, tolerance=0.01)
    assert region_holds(robot, ISSUE_GAINS, PAPER_IV, "max_frequency", w.value, tolerance=0.01)
    assert not region_holds(robot, ISSUE_GAINS, PAPER_IV, "max_frequency", w.sampled * 0.9999,
                            tolerance=0.01)


def test_exact_and_float_box_tests_agree_away_from_the_boundary():
    from synth.analysis.gain_box import _box_exact, _box_float, _q
    from synth.analysis.pole_regions import _DAMPING, _DECAY, _FREQUENCY

    robot = Robot.paper()
    box = GainBox(ISSUE_GAINS, 0.01, StiffnessInterval(1000.0, 1200.0)).ranges()
    d = certify_decay(robot, ISSUE_GAINS, StiffnessInterval(1000.0, 1200.0), tolerance=0.01)
    for region, good, bad in ((_DECAY, 0.9 * d.value, 1.1 * d.sampled),
                              (_DAMPING, 0.05, 0.9), (_FREQUENCY, 100.0, 5.0)):
        for level, expected in ((good, True), (bad, False)):
            assert _box_exact(robot, region, box, _q(level)) is expected
            assert _box_float(robot, region, box, level, {})[0] is expected
    assert region_holds(robot, ISSUE_GAINS, PAPER_IV, "decay_rate", 1.6, tolerance=0.01)
    assert not region_holds(robot, ISSUE_GAINS, PAPER_IV, "decay_rate", 1.6051, tolerance=0.01)


def test_unstable_gains_have_no_damping_certificate():
    robot = Robot.paper()
    bad = Gains(f1=400.0, f2=600.0, k=0.02)  # f1 below Mgl K/(K - Mgl): c0 < 0
    assert certify_decay(robot, bad, PAPER_IV).value < 0
    assert certify_min_damping(robot, bad, PAPER_IV).value is None


def test_gain_box_ranges_cover_the_stated_box():
    box = GainBox(ISSUE_GAINS, 0.01, PAPER_IV).ranges()
    from fractions import Fraction

    for (lo, hi), g in zip(box[:3], ISSUE_GAINS.as_tuple(), strict=False):
        assert lo <= Fraction(g) * Fraction(0.99) and hi >= Fraction(g) * Fraction(1.01)
        assert float(hi - lo) == pytest.approx(0.02 * g, rel=1e-7)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), t=st.sampled_from([0.0, 0.003, 0.02]))
def test_random_robots_certificates_below_sampling(seed, t):
    rng = random.Random(seed)
    problem = random_problem(rng, max_ratio=5.0)
    robot, iv = problem.robot, problem.interval
    # a robustly stable design: the single-K optimum at the top of the interval, detuned
    g0 = nominal_optimum(robot, iv.K_max)
    gains = Gains(g0.f1 * rng.uniform(1.0, 1.3), g0.f2 * rng.uniform(1.0, 1.3), g0.k)
    decay, damping, freq = _independent(robot, gains, iv, t, n_K=25, interior=2, seed=seed)
    d = certify_decay(robot, gains, iv, tolerance=t)
    assert d.value <= decay
    w = certify_max_frequency(robot, gains, iv, tolerance=t)
    assert w.value >= freq
    z = certify_min_damping(robot, gains, iv, tolerance=t)
    if d.value > 0:
        assert z.value is not None and z.value <= damping
    else:
        assert z.value is None or z.value <= damping


# --------------------------------------------------------------------------------------------
# Goal analysis
# --------------------------------------------------------------------------------------------


def test_goal_analysis_records_and_verdicts():
    p = replace(Problem.paper(), goals=Goals(min_damping=0.5, max_frequency=40.0))
    a = goal_analysis(p, ISSUE_GAINS)
    assert not a.holds
    assert [g.name for g in a.failures] == ["min_damping"]
    assert "min_damping FAILS: certified 0.1651" in a.message()
    assert "required 0.5" in a.message()
    rec = goals_record(a)
    assert set(rec["goals"]) == {"min_damping", "max_frequency"}
    assert rec["goals"]["max_frequency"]["holds"] is True
    assert rec["goals"]["min_damping"]["method"].startswith("hermite-bernstein")
    assert [f["tolerance"] for f in rec["fragility"]] == [0.001, 0.01, 0.05]
    assert "certified_decay_rate" not in rec  # the interval certificate's key stands


def test_goal_analysis_over_the_gain_box():
    p = replace(Problem.paper(), goals=Goals(gain_tolerance=0.01, min_damping=0.1))
    a = goal_analysis(p, ISSUE_GAINS, fragility=False)
    assert a.holds and a.tolerance == 0.01
    assert a.decay.value == pytest.approx(1.605, abs=1e-3)
    assert a.fragility == ()
    assert goals_record(a)["certified_decay_rate"] == a.decay.value


def test_goal_analysis_tolerance_objective():
    p = replace(Problem.paper(), goals=Goals(objective="tolerance", min_decay=1.5))
    a = goal_analysis(p, ISSUE_GAINS, fragility=False)
    t = a.certified_gain_tolerance
    assert 0.0125 < t < 0.0145
    assert a.decay.value >= 1.5
    assert certify_decay(Robot.paper(), ISSUE_GAINS, PAPER_IV, tolerance=t * 1.02).value < 1.5


def test_goal_analysis_takes_uncertain_inertia():
    # J1 and J2 are box coordinates (the division-free coefficients are multi-affine in them)
    from synth.problem.uncertainty import UncertaintyBox

    robot = Robot.paper()
    box = UncertaintyBox.from_robot(robot, J1=(49.0, 51.0))
    p = Problem(robot, PAPER_IV, uncertainty=box, goals=Goals(min_damping=0.3))
    a = goal_analysis(p, ISSUE_GAINS, fragility=False)
    assert a.decay.parameters == (("J1", 49.0, 51.0),)
    assert [g.name for g in a.failures] == ["min_damping"]
    assert a.damping.value <= certify_min_damping(robot, ISSUE_GAINS, PAPER_IV).value


def test_goal_analysis_over_an_mgl_box_never_beats_sampling():
    from synth.problem.uncertainty import UncertaintyBox

    robot = Robot.paper()
    box = UncertaintyBox.from_robot(robot, M=(48.0, 52.0))
    p = Problem(robot, PAPER_IV, uncertainty=box, goals=Goals(gain_tolerance=0.001))
    a = goal_analysis(p, ISSUE_GAINS, fragility=False)
    worst = math.inf
    for M in (48.0, 52.0):
        r = Robot(M=M, g=9.8, l=1.0, J1=50.0, J2=0.3)
        worst = min(worst, _independent(r, ISSUE_GAINS, PAPER_IV, 0.001, n_K=30,
                                        interior=0)[0])
    assert a.decay.value <= worst
    assert a.decay.value == pytest.approx(worst, rel=1e-3)
    # heavier robot, tighter bound: below the nominal robot's box rate
    assert a.decay.value < certify_decay(robot, ISSUE_GAINS, PAPER_IV, tolerance=0.001).value
