"""Helpers for a robot team's own test suite: assert that gains still meet a problem's goals.

::

    from synth import Gains, load_problem
    from synth.testing import assert_goals

    def test_deployed_gains():
        assert_goals(load_problem("robot.toml"), Gains(f1=..., f2=..., k=...))

:func:`assert_goals` certifies robust stability over the stiffness interval (and the
``[uncertainty]`` box, if any) and every goal of the ``[goals]`` table, exactly, as
``synth check`` does, and raises :class:`AssertionError` naming each failing goal with its
certified and required value.
"""

from __future__ import annotations

from dataclasses import dataclass

from synth.model.parameters import Gains
from synth.problem import Problem

__all__ = ["GoalReport", "assert_goals", "check_goals"]


@dataclass(frozen=True, slots=True)
class GoalReport:
    """Verdict of :func:`check_goals`.

    Parameters
    ----------
    holds : bool
        Whether robust stability and every goal hold.
    lines : tuple of str
        One line per goal (robust stability first): verdict, certified and required value.
    message : str
        The failing goals, one per line (empty if all hold).
    decay_rate : float, optional
        The certified robust decay rate, 1/s (NaN when no certificate gives it).
    """

    holds: bool
    lines: tuple[str, ...]
    message: str
    decay_rate: float = float("nan")


def check_goals(problem: Problem, gains: Gains) -> GoalReport:
    """Certify robust stability and every goal of ``problem`` for ``gains`` (no fragility).

    Parameters
    ----------
    problem : Problem
        The problem (its ``[goals]`` table, if any, names the goals).
    gains : Gains
        The gains, used exactly as given.

    Returns
    -------
    GoalReport
        The verdict and one line per goal.

    Raises
    ------
    ParameterError
        For a problem whose tables the goal certificates cannot honour.
    """
    from synth.errors import ParameterError

    if not isinstance(problem, Problem):
        raise ParameterError(f"check_goals expects a synth.Problem, got {type(problem).__name__}.")
    if not isinstance(gains, Gains):
        raise ParameterError(f"check_goals expects synth.Gains, got {type(gains).__name__}.")
    from synth.analysis.analyze import analyze
    from synth.problem.scope import scope_text

    if problem.implementation is not None:  # the loop that runs: sampled-data certificates
        from synth.analysis.sampled_certificate import sampled_goal_analysis

        ga = sampled_goal_analysis(problem, gains, fragility=False)
        where = f" over {scope_text(problem, gain_tolerance=ga.tolerance)}"
        if problem.goals is None:
            g = ga.goals[0]
            line = (f"robust_stability {'holds' if g.holds else 'FAILS'}: certified decay rate "
                    f"{g.certified!r} {'>' if g.holds else '<='} required 0.0{where} "
                    f"({g.method})")
            return GoalReport(g.holds, (line,), "" if g.holds else line)
        lines = tuple(f"{g.describe()}{where} ({g.method})" for g in ga.goals)
        return GoalReport(ga.holds, lines, ga.message())
    if problem.goals is None:  # robust stability of the loop the problem states
        a = analyze(problem, gains, regions=False)
        ok = a.robustly_stable
        line = (f"robust_stability {'holds' if ok else 'FAILS'}: certified decay rate "
                f"{a.certified_decay_rate!r} {'>' if ok else '<='} required 0.0 over "
                f"{scope_text(problem)} ({a.method})")
        return GoalReport(ok, (line,), "" if ok else line, a.certified_decay_rate)
    from synth.analysis.goals import goal_analysis

    ga = goal_analysis(problem, gains, fragility=False)
    a = analyze(problem, gains, regions=ga)
    where = f" over {scope_text(problem, gain_tolerance=ga.tolerance)}"
    lines = tuple(f"{g.describe()}{where} ({g.method})" for g in a.goal_checks)
    return GoalReport(ga.holds, lines, ga.message(), a.certified_decay_rate)


def assert_goals(problem: Problem, gains: Gains) -> None:
    """Raise :class:`AssertionError` unless robust stability and every goal of ``problem``
    are certified for ``gains``.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        The gains.

    Raises
    ------
    AssertionError
        Naming each failing goal, its certified value and its required value.
    """
    report = check_goals(problem, gains)
    if not report.holds:
        raise AssertionError(f"gains {gains.as_tuple()!r} miss goals of {problem.name!r}:\n"
                             f"{report.message}")
