"""The composed sampled-data search's fallback start: the plain sampled-data NLP design where
no closed-form start is even sampled-stable (a long period with a slow actuator lag)."""

from __future__ import annotations

import math
import time

from synth.model import Gains, Robot, StiffnessInterval
from synth.problem import Problem
from synth.problem.goals import Goals
from synth.problem.implementation import Implementation
from synth.problem.lags import Lag
from synth.synthesis.sampled import (
    _Composed,
    _composed_starts,
    _plain_sampled_start,
    _sampled_measures,
)

# bench/bench_sampled_search.py case s035: T 9.8 ms, actuator lag 13.9 ms, K_max/K_min 81
SLOW_LOOP = Problem(
    Robot(M=99.94748852808131, g=3.71, l=0.799417888132057, J1=81.14459605953861,
          J2=0.8351072145727972),
    StiffnessInterval(681.0593070228165, 55466.16883991283),
    goals=Goals(gain_tolerance=0.001349064084002384, min_damping=0.37128515127582407),
    implementation=Implementation(0.00983250822455167, 0.0),
    actuator=Lag(0.013917658106025002), name="slow_loop")


def test_plain_sampled_start_is_stable_where_the_closed_forms_are_not():
    cx = _Composed(SLOW_LOOP)
    t = cx.t_box
    for g in _composed_starts(SLOW_LOOP, cx.scope):
        assert _sampled_measures(cx.scope, g.as_tuple(), t, 8)[0] < 0.0
    c0 = time.process_time()
    start = _plain_sampled_start(SLOW_LOOP, cx)
    assert time.process_time() - c0 < 5.0
    assert start is not None
    rate, damping, _ = _sampled_measures(cx.scope, start.as_tuple(), t, 16)
    assert rate > 0.1
    assert damping > 0.0
    assert cx.solves > 0


# bench/bench_sampled_search.py case s039: gains +-0.6 %, damping >= 0.3282
DAMPED = Problem(
    Robot(M=26.673904466589086, g=1.62, l=1.1181558641853933, J1=38.58222423216997,
          J2=0.046274932380329294),
    StiffnessInterval(66.01551840363187, 1128.8322519922824),
    goals=Goals(gain_tolerance=0.0059966473834843735, min_damping=0.3282109086399788),
    implementation=Implementation(0.008838240176052921, 0.005406937556209767), name="damped")
# the goal NLP's answer at the first margin: grid-screened feasible, certified damping 0.32813
SHORT = Gains(208.9637654254446, 232.75344567743093, 0.03972085219861684)


def test_a_point_missing_the_damping_goal_skips_the_certificate():
    cx = _Composed(DAMPED)
    sc = cx.screen(SHORT, cx.t_box)
    assert cx.feasible(sc)  # the grid screening misses the worst point
    c0 = time.process_time()
    assert cx.misses_a_level(SHORT)
    assert time.process_time() - c0 < 1.0
    cx.refused.append(SHORT)
    twin = Gains(SHORT.f1 * (1 + 1e-12), SHORT.f2, SHORT.k * (1 - 1e-12))
    assert cx.refused_before(twin)
    assert not cx.refused_before(Gains(SHORT.f1 * 1.001, SHORT.f2, SHORT.k))


# bench/bench_sampled_search.py case s015: the goal NLP's first answer meets the damping goal
# with a wide margin (sampled worst 0.39), but the value branch and bound ran out of pieces at
# a bound of 0.0053 and the design was refused; synth then certified 0.00155 1/s
S015 = Problem(
    Robot(M=96.12157928187958, g=9.81, l=0.6628511701060681, J1=40.080181085737685,
          J2=0.0462591872199991),
    StiffnessInterval(886.9476092161505, 1275.0116377311945),
    goals=Goals(gain_tolerance=0.0016044475668834017, min_damping=0.16154569629764204),
    implementation=Implementation(0.0005640091538868461, 8.493409433148731e-05), name="s015")
WIDE_MARGIN = Gains(2780.1044208632243, 1097.9616838120685, 0.010031156840167312)


def test_a_goal_the_level_test_proves_holds():
    from synth.analysis.sampled_certificate import sampled_goal_analysis

    ga = sampled_goal_analysis(S015, WIDE_MARGIN)
    assert ga.holds
    assert ga.damping.value >= S015.goals.min_damping
    assert ga.damping.value <= ga.damping.sampled + 1e-12


def test_a_search_that_runs_off_to_huge_gains_scores_them_unstable():
    # bench case s099: the feasible-start Nelder-Mead reached f2 = 3.8e21, beyond what Gains
    # accepts, and the ParameterError escaped synthesize as a traceback
    cx = _Composed(DAMPED)
    assert _sampled_measures(cx.scope, (1e3, 3.8e21, 0.01), cx.t_box, 8) == (
        -math.inf, -1.0, math.inf)
    assert _sampled_measures(cx.scope, (1e3, 1e2, math.nan), cx.t_box, 8)[0] == -math.inf
