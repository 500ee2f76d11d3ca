"""The global phase of the sampled-data searches (synth/synthesis/global_search.py): its
batched screen agrees with the per-point equivalent roots, its box respects the gain bounds,
and it leads the search out of the closed forms' poor basins (bench/bench_sampled_search.py
cases, against that bench's differential-evolution baseline)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import synth
from synth.analysis.sampled_certificate import SampledScope, sample_equivalent_roots
from synth.errors import ParameterError
from synth.model import Gains, Robot, StiffnessInterval
from synth.problem import GainBounds, Problem
from synth.problem.goals import Goals
from synth.problem.implementation import Implementation
from synth.problem.lags import Lag
from synth.synthesis.global_search import (
    SampledRootScreen,
    closed_forms,
    global_start,
    log_gain_box,
)

PAPER = Robot(M=60.0, g=9.81, l=0.8, J1=50.0, J2=0.5)

# bench/bench_sampled_search.py case s045: +-0.3 %, T 12.5 ms, delay 9.8 ms; the closed-form
# starts end at 0.6005 1/s, the baseline certifies 0.69664
S045 = Problem(
    Robot(M=73.20780870481371, g=9.81, l=0.8340880645041788, J1=31.50843110954707,
          J2=0.09463232421097256),
    StiffnessInterval(679.3146579032041, 809.2929096596464),
    goals=Goals(gain_tolerance=0.002981876832210231),
    implementation=Implementation(0.01252432404051022, 0.009833997135832669), name="s045")

# case s026: the plain loop, K_max/K_min 40, T = delay = 2.3 ms; the closed-form starts end
# at 1.0454 1/s, the baseline certifies 1.61362
S026 = Problem(
    Robot(M=116.84620281544798, g=9.81, l=0.5221110203559236, J1=24.30936278128873,
          J2=0.038847055470433975),
    StiffnessInterval(17620.297112176915, 712320.2430541771),
    implementation=Implementation(0.0022917055479113905, 0.0022917055479113905), name="s026")


@pytest.mark.parametrize("tolerance", [0.0, 0.01])
def test_the_batched_screen_matches_the_per_point_roots(tolerance):
    iv = StiffnessInterval(1000.0, 10000.0)
    imp = Implementation(0.005, 0.005)
    scope = SampledScope.from_problem(Problem(PAPER, iv, implementation=imp))
    screen = SampledRootScreen(scope, tolerance=tolerance, points=4)
    rows = [Gains(1433.67, 605.64, 0.0207), Gains(2867.34, 605.64, 0.0207)]
    got = screen.roots(np.array([g.as_tuple() for g in rows]))
    assert got.shape == (2, screen.size * (8 if tolerance else 1), screen.order)
    # the same gain corners (outer) and K grid (inner), one point at a time
    Ks = np.geomspace(iv.K_min, iv.K_max, 4)
    for roots, g in zip(got, rows, strict=True):
        j = 0
        for c in screen.corners:
            gc = Gains(*(float(v) for v in np.array(g.as_tuple()) * c))
            for K in Ks:
                one = SampledScope(scope.loop, StiffnessInterval(float(K), float(K)), imp)
                _, want = sample_equivalent_roots(one, gc, points=1)
                np.testing.assert_allclose(np.sort(roots[j].real), np.sort(want[0].real),
                                           rtol=1e-8, atol=1e-8)
                j += 1


def test_the_box_respects_the_gain_bounds():
    starts = closed_forms(PAPER, StiffnessInterval(1000.0, 10000.0))
    free = log_gain_box(starts)
    assert all(lo < hi for lo, hi in free)
    logs = np.log([g.as_tuple() for g in starts])
    np.testing.assert_allclose([lo for lo, _ in free], logs.min(axis=0) - math.log(30.0),
                               rtol=0, atol=1e-12)
    tight = log_gain_box(starts, bounds=GainBounds(f1_max=2000.0, k_min=0.01))
    assert tight[0][1] == pytest.approx(math.log(2000.0), rel=0, abs=1e-12)
    assert tight[2][0] == pytest.approx(math.log(0.01), rel=0, abs=1e-12)
    assert tight[1] == free[1]
    # bounds beside the envelope: the box is within them
    below = log_gain_box(starts, bounds=GainBounds(f1_min=1.0, f1_max=2.0))
    assert math.log(1.0) <= below[0][0] < below[0][1] == pytest.approx(math.log(2.0))
    above = log_gain_box(starts, bounds=GainBounds(f1_min=1e9))
    assert above[0] == pytest.approx((math.log(1e9), math.log(1e9) + 2 * math.log(30.0)))


def test_the_global_point_of_the_paper_loop_is_near_the_certified_optimum():
    p = synth.load_problem("problems/paper_sampled_5ms.toml")
    scope = SampledScope.from_problem(p)
    w0 = p.robot.foot_mode(p.interval.K_min)
    box = log_gain_box(closed_forms(p.robot, p.interval), bounds=p.bounds)
    glob = global_start(SampledRootScreen(scope), box, w0=w0)
    assert glob.shortfall == 0.0
    # the NLP's certified optimum is 2.7497 1/s; the screen (12 K points) is a little higher
    assert 0.95 * 2.7497 <= glob.rate <= 1.05 * 2.7497
    assert 24 * 61 < glob.evaluations <= 24 * 61 + 160


@pytest.mark.parametrize("bad", [{"points": 1}, {"points": True}, {"tolerance": -0.1},
                                 {"tolerance": 1.0}])
def test_screen_options_are_validated(bad):
    p = synth.load_problem("problems/paper_sampled_5ms.toml")
    with pytest.raises(ParameterError):
        SampledRootScreen(SampledScope.from_problem(p), **bad)


def test_a_gain_box_design_reaches_the_baseline():
    result = synth.synthesize(S045)
    assert result.analysis.certificate.decay_rate >= 0.99 * 0.69664


@pytest.mark.slow
def test_a_plain_design_reaches_the_baseline():
    result = synth.synthesize(S026)
    assert result.analysis.certificate.decay_rate >= 0.99 * 1.61362


# case s010: T = delay = 7.2 ms with an 11 ms actuator lag; every screening solve of the later
# starts stops at its cap, and the search must not give up before their full exchanges
S010 = Problem(
    Robot(M=40.9149297993477, g=9.81, l=0.9019536681981799, J1=33.02730417509855,
          J2=0.028846859997137483),
    StiffnessInterval(3167.882849933382, 68912.16790967806),
    implementation=Implementation(0.007224774747874593, 0.007224774747874593),
    actuator=Lag(0.010936787270768392), name="s010")


@pytest.mark.slow
def test_a_search_whose_screening_solves_all_stop_still_certifies():
    result = synth.synthesize(S010)
    assert result.analysis.certificate.decay_rate >= 0.99 * 0.230111


def test_log_gains_beyond_the_accepted_range_are_capped():
    from synth.model.parameters import GAIN_LIMIT, K_GAIN_LIMIT
    from synth.synthesis.global_search import gains_from_log

    g = gains_from_log([math.log(1500.0), 60.0, 1e4])
    assert g.f1 == pytest.approx(1500.0, rel=1e-15)
    assert g.f2 == 0.1 * GAIN_LIMIT and g.k == 0.1 * K_GAIN_LIMIT
    x = np.log([1433.67, 605.64, 0.0207])
    assert gains_from_log(x).as_tuple() == tuple(float(v) for v in np.exp(x))
