"""The composed sampled-data search's fallback start: the plain sampled-data NLP design where
no closed-form start is even sampled-stable (a long period with a slow actuator lag)."""

from __future__ import annotations

import time

from synth.model import Robot, StiffnessInterval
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
