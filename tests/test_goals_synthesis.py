"""Synthesis with [goals]: the goals are met by the exact certificates, or the failure names
them; the entry point picks the goal method and refuses tables it cannot honour."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from synth import synthesize
from synth.analysis.goals import goal_analysis
from synth.errors import GoalsNotMetError, ParameterError, SolverError
from synth.problem import Problem
from synth.problem.goals import Goals
from synth.problem.uncertainty import UncertaintyBox
from synth.report.summary import format_record, synthesis_record
from synth.synthesis.goals import Achievable, synthesize_goals


def _paper(**goals) -> Problem:
    return replace(Problem.paper(), goals=Goals(**goals))


def test_damping_design_meets_its_goal_and_reports_it():
    r = synthesize(_paper(min_damping=0.5))
    assert r.method == "goal-nlp-exchange"
    g = r.analysis.regions
    assert g.holds and g.damping.value >= 0.5
    assert g.decay.value == pytest.approx(1.8717, abs=2e-3)
    rec = synthesis_record(r)
    assert rec["goals"]["min_damping"]["holds"] is True
    assert rec["certified_min_damping"] >= 0.5
    assert "goal min_damping: holds" in format_record(rec)


def test_infeasible_goals_raise_naming_them():
    # a tiny |s| cap: no gains reach it on this interval (the foot mode alone exceeds it)
    with pytest.raises(SolverError) as exc:
        synthesize(_paper(max_frequency=1.0))
    assert "max_frequency" in str(exc.value)


@pytest.mark.slow
def test_goals_with_uncertain_inertia_are_certified_over_the_box():
    # the inertias are box coordinates of the goal certificates (they were refused)
    robot = Problem.paper().robot
    p = Problem(robot, Problem.paper().interval, goals=Goals(min_damping=0.3),
                uncertainty=UncertaintyBox.from_robot(robot, J2=(0.2, 0.4)))
    r = synthesize(p)
    assert r.analysis.regions.holds and r.analysis.regions.damping.value >= 0.3
    assert r.analysis.regions.damping.parameters == (("J2", 0.2, 0.4),)


@pytest.mark.slow
def test_goals_with_an_mgl_box():
    robot = Problem.paper().robot
    p = Problem(robot, Problem.paper().interval, goals=Goals(min_damping=0.2),
                uncertainty=UncertaintyBox.from_robot(robot, M=(45.0, 55.0)))
    r = synthesize(p)
    assert r.method == "goal-nlp-exchange"
    assert r.analysis.regions.holds and r.analysis.regions.damping.value >= 0.2


def test_tolerance_design_beats_the_pure_decay_gains_under_error():
    r = synthesize(_paper(gain_tolerance=0.01))
    g = r.analysis.regions
    assert g.tolerance == 0.01
    assert r.certified_decay_rate == g.decay.value
    assert g.decay.value >= 1.3 * 1.605


def test_tolerance_objective_finds_a_certified_tolerance():
    r = synthesize(_paper(objective="tolerance", min_decay=1.5))
    g = r.analysis.regions
    assert g.certified_gain_tolerance > 0.04
    assert g.decay.value >= 1.5


def test_deployable_design():
    r = synthesize(_paper(gain_tolerance=0.01, min_damping=0.3))
    g = r.analysis.regions
    assert g.holds and g.damping.value >= 0.3 and g.decay.value > 1.605


@pytest.mark.parametrize("limit", [0.0, -1.0, math.nan, True, "8"])
def test_time_limit_is_validated(limit):
    with pytest.raises(ParameterError, match="time_limit"):
        synthesize_goals(_paper(min_damping=0.3), time_limit=limit)


def test_a_search_cut_by_its_time_limit_says_so_and_reports_certified_values():
    # the foot mode alone exceeds |s| = 1: infeasible; a tiny budget still ends with a
    # certified best-achievable value at certified gains, and the message says it was cut
    problem = _paper(max_frequency=1.0)
    with pytest.raises(GoalsNotMetError) as exc:
        synthesize_goals(problem, time_limit=0.05)
    assert "time limit of 0.05 CPU s" in str(exc.value)
    (a,) = exc.value.achievable
    assert a.goal == "max_frequency" and a.value is not None and a.value > 1.0
    check = goal_analysis(replace(problem, goals=Goals()), a.gains, fragility=False)
    assert check.frequency.value <= a.value * (1 + 1e-9)
    assert check.decay.value > 0.0


def test_an_achievable_value_with_other_goals_dropped_says_so():
    a = Achievable("min_damping", 0.3, 0.002, 0.01, None, "", "min_decay 0.05 1/s")
    text = a.describe(0.005)
    assert "no gains found at gain tolerance 0.005 that hold min_decay 0.05 1/s" in text
    assert "robust stability alone" in text and "0.002" in text
    assert not a.meets
