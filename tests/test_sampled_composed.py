"""The sampled-data loop composed with everything: lags discretised with the plant, ball
certificates over gain boxes, parameter boxes and lag intervals, damping and modulus of the
equivalent roots ln(z)/T, the goal analysis, synth check, and the composed synthesis.

Quick checks run by default; the full soundness and synthesis checks are marked slow (the
benchmarks bench/bench_composed_sampled.py and bench/bench_sampled_composed.py run them at
scale)."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import synth
from synth.analysis.sampled_certificate import (
    METHOD_DAMPING,
    METHOD_FREQUENCY,
    SampledGoalAnalysis,
    SampledScope,
    certify_sampled,
    certify_sampled_damping,
    certify_sampled_frequency,
    sampled_goal_analysis,
)
from synth.errors import GoalsNotMetError, ParameterError
from synth.model import Gains, Robot, StiffnessInterval
from synth.model.loop import Loop
from synth.model.sampled import (
    equivalent_roots,
    sampled_closed_loop_matrix,
    sampled_equivalent_roots,
    sampled_order,
)
from synth.problem import Problem, load_problem
from synth.problem.goals import Goals
from synth.problem.implementation import Implementation
from synth.problem.lags import Lag
from synth.testing import assert_goals, check_goals

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import bench_composed_sampled as ref  # noqa: E402  (the independent reference)

PAPER_GAINS = Gains(f1=1458.4923664146488, f2=619.5665559732105, k=0.020371711800873698)
SAMPLED_GAINS = Gains(1433.6722827585988, 605.6447693059298, 0.020723527156118714)
COMPOSED_GAINS = Gains(1426.1219833618497, 557.7292261974486, 0.04180303992851693)
FIVE = Implementation(0.005, 0.005)


def _paper_goals_5ms() -> Problem:
    return replace(Problem.paper(), name="paper_goals_5ms",
                   goals=Goals(gain_tolerance=0.01, min_damping=0.3), implementation=FIVE)


# ---------------------------------------------------------------- the loop of any Loop

@pytest.mark.parametrize("lags", [{"actuator": 0.02}, {"sensor": 0.01},
                                  {"actuator": 0.02, "sensor": 0.01}])
@pytest.mark.parametrize("T, d", [(0.005, 0.005), (0.005, 0.002), (0.002, 0.0)])
def test_lag_loops_match_an_independent_discretisation(lags, T, d):
    loop = Loop.compliant_sole(Robot.paper(), **lags)
    params = {"M": 50.0, "g": 9.8, "l": 1.0, "J1": 50.0, "J2": 0.3,
              **({"ta": lags["actuator"]} if "actuator" in lags else {}),
              **({"ts": lags["sensor"]} if "sensor" in lags else {})}
    imp = Implementation(T, d)
    F = ref.closed_loop(params, PAPER_GAINS.as_tuple(), 3000.0, T, d)
    ours = sampled_closed_loop_matrix(loop, PAPER_GAINS, 3000.0, imp)
    assert ours.shape == (loop.order + 1, loop.order + 1)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(ours)),
                               np.sort_complex(np.linalg.eigvals(F)), atol=1e-12, rtol=0)
    s = sampled_equivalent_roots(loop, PAPER_GAINS, [3000.0], imp)[0]
    assert len(s) == sampled_order(loop, imp)
    expect = ref.equivalent(params, PAPER_GAINS.as_tuple(), 3000.0, T, d)
    np.testing.assert_allclose(np.sort_complex(s), np.sort_complex(np.array(expect)),
                               rtol=1e-9, atol=1e-9)


def test_equivalent_roots_principal_branch_and_zero():
    T = 0.005
    s = equivalent_roots(np.array([(-1.5 - 1.0) / T, -1.0 / T, 0.0]), T)
    assert s[0].imag == pytest.approx(math.pi / T)
    assert s[1].real == -math.inf
    assert s[2] == 0


# ---------------------------------------------------------------- the paper's numbers

@pytest.mark.parametrize("gains, T, d, value", [
    (SAMPLED_GAINS, 0.005, 0.005, 2.7497026548265806),
    (PAPER_GAINS, 0.005, 0.005, 2.2001561536160583),
])
def test_paper_numbers_unchanged(gains, T, d, value):
    cert = certify_sampled(Robot.paper(), gains, StiffnessInterval(1000.0, 10000.0),
                           Implementation(T, d))
    assert cert.decay_rate == pytest.approx(value, rel=1e-9, abs=0)


@pytest.mark.parametrize("T, d, table", [(1e-3, 1e-3, 2.487), (5e-3, 0.0, 2.402)])
def test_issue_11_table_rest(T, d, table):
    cert = certify_sampled(Robot.paper(), PAPER_GAINS, StiffnessInterval(1000.0, 10000.0),
                           Implementation(T, d))
    assert cert.decay_rate == pytest.approx(table, abs=6e-4)


# ---------------------------------------------------------------- damping and modulus

def test_damping_and_modulus_of_the_paper_design_at_5ms():
    iv = StiffnessInterval(1000.0, 10000.0)
    z = certify_sampled_damping(Robot.paper(), SAMPLED_GAINS, iv, FIVE)
    w = certify_sampled_frequency(Robot.paper(), SAMPLED_GAINS, iv, FIVE)
    assert z.method == METHOD_DAMPING and w.method == METHOD_FREQUENCY
    Ks = np.linspace(1000.0, 10000.0, 400)
    s = sampled_equivalent_roots(Robot.paper(), SAMPLED_GAINS, Ks, FIVE)
    dense_z = float(np.min(-s.real / np.abs(s)))
    dense_w = float(np.max(np.abs(s)))
    assert z.value <= dense_z and dense_z - z.value < 1e-4
    assert w.value >= dense_w and w.value - dense_w < 1e-3 * dense_w
    assert z.value == pytest.approx(0.1370, abs=2e-4)  # the foot mode at K_max


_LAG_CASE = dict(params={"M": 52.38327648331624, "g": 9.81, "l": 0.6206793391396015,
                         "J1": 21.39864241787878, "J2": 0.1912507590017084,
                         "ta": 0.004565970968917084, "ts": 0.009805622305922947},
                 interval=(550.6965471364671, 1331.3473631717384),
                 gains=(770.3756984252822, 245.173834955655, 0.05155199943656733),
                 tolerance=0.0, period=0.004202653155351674, delay=0.0)


@pytest.mark.parametrize("ranges", [{"ts": (0.0068, 0.0128)}, {"ta": (0.004, 0.005)},
                                    {"ta": (0.004, 0.005), "ts": (0.0068, 0.0128)}])
def test_lag_interval_enclosures_contain_every_point_and_stay_tight(ranges):
    """Over a lag interval the plant block's polynomials are enclosed by peeling the lag
    states: the box coefficients contain the exact ones at random points of the piece, and
    stay as tight as the variation itself (Faddeev-LeVerrier's were ~1e10 times their
    value, so no lag interval was ever certified)."""
    from flint import ctx

    import synth.analysis.sampled_certificate as sc

    case = ref.Case(seed=0, ranges=ranges, **_LAG_CASE)
    enc = sc._Encloser(ref.scope_of(case), Gains(*case.gains), 0.0)
    assert enc.lag_varies
    rng = np.random.default_rng(3)
    old, ctx.prec = ctx.prec, sc._PREC
    try:
        mid = [0.5 * (lo + hi) for lo, hi in zip(enc.lo, enc.hi, strict=True)]
        piece = tuple((m - 1e-4 * (hi - lo), m + 1e-4 * (hi - lo))
                      for m, lo, hi in zip(mid, enc.lo, enc.hi, strict=True))
        box = enc.coefficients(piece).box
        for _ in range(5):
            x = [lo + (hi - lo) * u for (lo, hi), u in zip(piece, rng.uniform(size=len(piece)),
                                                          strict=True)]
            exact = enc.coefficients(tuple((v, v) for v in x)).mid
            assert all(b.contains(e) for b, e in zip(box, exact, strict=True))
        width = [float(b.rad()) / abs(float(b.mid())) for b in box[:-1] if not b.is_zero()]
        assert max(width) < 1e-3, width
    finally:
        ctx.prec = old


@pytest.mark.slow
def test_sampled_certificate_over_a_sensor_lag_interval():
    """A sensor low-pass in [6.9, 12.7] ms, 4.2 ms period: the certified decay, damping and
    |s| hold at dense points and lie within 1e-4 of them (before the peeled enclosures, the
    piece budget ran out with no claim after ~80 s)."""
    case = ref.Case(seed=0, ranges={"ts": (0.006863935614146062, 0.012747308997699831)},
                    **_LAG_CASE)
    scope = ref.scope_of(case)
    g = Gains(*case.gains)
    cert = certify_sampled(scope, g)
    damp = certify_sampled_damping(scope, g)
    worst = [math.inf, math.inf]
    for p, gp, K in ref.sample_points(case, 12, 16, [cert.worst_case_K]):
        rate, zeta, _ = ref.measures(ref.equivalent(p, gp, K, case.period, case.delay))
        worst = [min(worst[0], rate), min(worst[1], zeta)]
    assert cert.decay_rate <= worst[0] < cert.decay_rate + 1e-4
    assert damp.value is not None and damp.value <= worst[1] < damp.value + 1e-4


@pytest.mark.slow
def test_composed_box_claims_hold_at_dense_points():
    """Gain box +-0.5 %, an actuator-lag interval, a short K interval: every certified claim
    holds at the box's corners and interior points (independent reference, 50 digits near
    the claims). Five ball coordinates (K, ta, f1, f2, k): about 80 s, and the piece budget
    may end the certificate without a claim (then nothing is claimed, which is sound)."""
    case = ref.Case(seed=0, params={"M": 50.0, "g": 9.8, "l": 1.0, "J1": 50.0, "J2": 0.3,
                                    "ta": 0.01},
                    ranges={"ta": (0.008, 0.012)}, interval=(1500.0, 2000.0),
                    gains=(1433.67, 605.64, 0.016), tolerance=0.005, period=0.005,
                    delay=0.0025)
    scope = ref.scope_of(case)
    g = Gains(*case.gains)
    cert = certify_sampled(scope, g, tolerance=case.tolerance)
    damp = certify_sampled_damping(scope, g, tolerance=case.tolerance, tol=1e-4)
    assert cert.parameters == ("K", "ta", "f1", "f2", "k")
    assert cert.robustly_stable or cert.decay_rate == -math.inf  # a claim, or none at all
    for p, gp, K in ref.sample_points(case, 6, 8, [cert.worst_case_K]):
        rate, zeta, _ = ref.measures(ref.equivalent(p, gp, K, case.period, case.delay))
        assert rate >= cert.decay_rate - 1e-9
        if damp.value is not None:
            assert zeta >= damp.value - 1e-9


def test_scope_validation():
    with pytest.raises(ParameterError, match="no parameter"):
        SampledScope(Loop.paper(), StiffnessInterval(1000.0, 2000.0), FIVE, (("ta", 0.01, 0.02),))
    with pytest.raises(ParameterError, match="largest Mgl"):
        SampledScope(Loop.paper(), StiffnessInterval(500.0, 2000.0), FIVE, (("M", 50.0, 52.0),))


# ---------------------------------------------------------------- goals, check, analyze

def test_goal_analysis_of_the_composed_design():
    p = _paper_goals_5ms()
    ga = sampled_goal_analysis(p, COMPOSED_GAINS)
    assert isinstance(ga, SampledGoalAnalysis)
    assert ga.holds, ga.message()
    assert ga.tolerance == 0.01 and ga.certificate.tolerance == 0.01
    assert ga.damping.value >= 0.3
    assert [g.name for g in ga.goals] == ["robust_stability", "min_damping"]


def test_check_and_assert_goals_on_the_loop_that_runs(tmp_path):
    p = _paper_goals_5ms()
    rep = check_goals(p, SAMPLED_GAINS)  # the decay-only design: damping 0.133 < 0.3
    assert not rep.holds
    assert "min_damping FAILS" in rep.message and "T = 5 ms" in rep.lines[1]
    with pytest.raises(AssertionError, match="min_damping"):
        assert_goals(p, SAMPLED_GAINS)
    assert check_goals(replace(p, goals=None), SAMPLED_GAINS).holds


def test_synth_check_exits_0_on_its_own_run_output(tmp_path):
    out = tmp_path / "out.json"
    out.write_text(json.dumps({"gains": dict(zip(("f1", "f2", "k"),
                                                  SAMPLED_GAINS.as_tuple(), strict=True))}))
    from synth.cli import main

    assert main(["check", str(ROOT / "problems" / "paper_sampled_5ms.toml"), "--gains",
                 str(out)]) == 0


def test_deployed_problem_loads_with_every_departure():
    p = load_problem(ROOT / "problems" / "paper_deployed.toml")
    assert set(p.tables) == {"goals", "implementation", "actuator"}
    assert p.goals.gain_tolerance == 0.01 and p.goals.min_damping == 0.2
    assert p.implementation == FIVE and p.loop.order == 5
    from synth.synthesis.methods import select_method

    assert select_method(p).name == "sampled-nlp-exchange"


# ---------------------------------------------------------------- slow: synthesis

@pytest.mark.slow
def test_composed_synthesis_meets_every_goal_where_one_departure_ignored_does_not():
    p = _paper_goals_5ms()
    res = synth.synthesize(p)
    assert res.analysis.regions.holds
    assert res.analysis.regions.damping.value >= 0.3
    assert res.certified_decay_rate == pytest.approx(1.6402, abs=2e-3)
    imp_only = synth.synthesize(replace(p, goals=None)).gains
    assert not sampled_goal_analysis(p, imp_only).holds


@pytest.mark.slow
def test_lag_interval_synthesis_is_certified_over_the_interval():
    p = replace(Problem.paper().with_interval(1000.0, 4000.0), implementation=FIVE,
                actuator=Lag(0.01, 0.02, "actuator"))
    res = synth.synthesize(p)
    assert res.certificate.ranges == (("ta", 0.01, 0.02),)
    for ta in (0.01, 0.015, 0.02):
        loop = Loop.compliant_sole(Robot.paper(), actuator=ta)
        s = sampled_equivalent_roots(loop, res.gains, np.linspace(1000.0, 4000.0, 50), FIVE)
        assert res.certified_decay_rate <= float(np.min(-np.max(s.real, axis=1)))


@pytest.mark.slow
def test_infeasible_goals_report_the_best_achievable():
    p = load_problem(ROOT / "problems" / "paper_deployed.toml")
    p = replace(p, goals=replace(p.goals, min_damping=0.3))  # not achievable on this loop
    with pytest.raises(GoalsNotMetError, match="best certified damping") as err:
        synth.synthesize(p)
    (a,) = err.value.achievable
    assert a.goal == "min_damping" and a.required == 0.3 and a.gains is not None
    assert 0.2 < a.value < 0.3 and a.decay_rate > 0.0
    ga = sampled_goal_analysis(replace(p, goals=replace(p.goals, min_damping=0.2)), a.gains)
    assert ga.damping.value >= a.value - 1e-12  # the printed value is certified


@pytest.mark.slow
def test_deployed_problem_is_synthesized_and_certified():
    """A reachable goal found by the best-achievable stage is a design, not a failure."""
    p = load_problem(ROOT / "problems" / "paper_deployed.toml")
    res = synth.synthesize(p)
    assert res.analysis.regions.holds and res.analysis.regions.damping.value >= 0.2
    assert res.certified_decay_rate > 0.5


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(8))
def test_random_composed_certificates_are_sound(seed):
    row = ref.check_case(seed, nk=16, interior=16)
    assert not row["violations"], row
