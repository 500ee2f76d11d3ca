"""The one multi-start exchange loop that every NLP-based synthesis method runs.

An exchange (the semi-infinite programming habit) alternates between

1. solving an NLP at a finite set of *points* (scenarios ``(K, Mgl, J1, J2)``), and
2. evaluating the solution everywhere it must hold (an exact certificate over a K interval, or
   a worst-point search over a box), which names the point where it is worst.

When the evaluation falls short of the NLP's own value by more than a tolerance, the worst point
joins the NLP (or replaces a nearby one) and the NLP is solved again from the last solution.
The loop runs from several starting gains (:func:`start_gains`, one list of start fractions for
every method) and keeps every candidate, so the method can choose by its own rule. The first
start runs the full exchange. With a ``screen`` solver (an NLP with a small iteration cap), each
further start is first solved once at the first run's final points, and its exchange goes on only
if that solve is usable; a start that heads for a poor local optimum then costs a capped solve,
not a full one (measured on the benchmark robots: a third of the IPOPT iterations).

A method describes its NLP, its evaluation and its point policy in an :class:`Exchange`; the
loop itself knows nothing about intervals, boxes or goals.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, cast

from synth.analysis.decay import nominal_optimum
from synth.formulations.robust_nlp import NLPSolution
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.status import CONVERGED, USABLE

__all__ = [
    "START_FRACTIONS",
    "Candidate",
    "Evaluation",
    "Exchange",
    "ExchangeRun",
    "Point",
    "merge_runs",
    "multi_start",
    "start_gains",
]

Point = tuple[float, ...]
"""A scenario of the NLP: ``(K, Mgl, J1, J2)`` in N m/rad, N m/rad, kg m^2, kg m^2."""

START_FRACTIONS: tuple[float, ...] = (0.0, 0.1, 0.4, 0.02, 0.25, 0.7, 1.0, 0.05)
"""Starts: closed-form single-K optima at ``K = K_min (K_max/K_min)^t`` for these ``t``."""


def start_gains(robot: Robot, interval: StiffnessInterval, count: int) -> list[Gains]:
    """Starting gains: the closed-form single-K optima at ``count`` stiffness values.

    Parameters
    ----------
    robot : Robot
        Robot whose optima are used (for a box: its heaviest, largest-inertia robot).
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    count : int
        Number of starts, 1 to 8 (a nominal interval gives one).

    Returns
    -------
    list of Gains
        ``nominal_optimum(robot, K_min (K_max/K_min)^t)`` for the first ``count`` of
        :data:`START_FRACTIONS`.
    """
    rho = interval.K_max / interval.K_min
    fractions = (0.0,) if interval.nominal else START_FRACTIONS[:count]
    return [nominal_optimum(robot, interval.K_min * rho**t) for t in fractions]


@dataclass(frozen=True, slots=True)
class Evaluation:
    """How good some gains are everywhere they must hold.

    Parameters
    ----------
    rate : float
        Worst-case decay rate found, 1/s (certified or sampled, as the method says).
    point : tuple of float or None
        Scenario where it is worst, to add to the NLP; None when there is no point to add
        (the worst case is at a point the NLP already holds, or it is not a point at all).
    payload : object, optional
        What produced the evaluation (e.g. the exact certificate), kept for the method.
    """

    rate: float
    point: Point | None
    payload: Any = None


@dataclass(frozen=True, slots=True)
class Candidate:
    """One solve of the loop with its evaluation.

    Parameters
    ----------
    solution : NLPSolution
        The solve (its gains are not None).
    evaluation : Evaluation
        Evaluation of ``solution.gains``.
    points : tuple of tuple of float
        Scenarios of that solve.
    """

    solution: NLPSolution
    evaluation: Evaluation
    points: tuple[Point, ...]

    @property
    def gains(self) -> Gains:
        """The candidate's gains."""
        return cast(Gains, self.solution.gains)  # the loop keeps only solves with gains


@dataclass(frozen=True)
class Exchange:
    """What a method gives the loop.

    Parameters
    ----------
    initial_points : tuple of tuple of float
        Scenarios of the first solve.
    solve : callable
        ``solve(points, gains, a) -> NLPSolution``: the NLP from ``gains`` with starting rate
        ``a`` (1/s). Gains it returns must already satisfy the problem's bounds.
    evaluate : callable
        ``evaluate(gains) -> Evaluation``.
    add_point : callable
        ``add_point(points, evaluation) -> points or None``: the next scenarios, or None to
        stop.
    start_rate : callable
        ``start_rate(evaluation) -> float``: starting rate of the next solve, 1/s (a little
        below the evaluation, so the start is feasible).
    tolerance : float
        Stop when the NLP's rate exceeds the evaluation by at most this, 1/s.
    rounds : int
        Exchange rounds after the first solve.
    screen : callable or None, optional
        Like ``solve``, with a small iteration cap: the first solve of every start after the
        first, at the first run's final points. None solves every start like the first.
    settled : callable or None, optional
        ``settled(candidates) -> bool``: whether the candidates so far already answer the
        problem, so that the remaining starts are skipped (they are the escalation of an
        unsettled run). None runs every start.
    rerun : bool, optional
        When nothing settles, run the full exchanges of the other starts as well (default True;
        a method with its own polish turns it off).
    start_evaluate : callable or None, optional
        Like ``evaluate``, for the starting gains, whose evaluation only sets the starting rate
        (a float estimate serves); None uses ``evaluate``.
    """

    initial_points: tuple[Point, ...]
    solve: Callable[[tuple[Point, ...], Gains, float], NLPSolution]
    evaluate: Callable[[Gains], Evaluation]
    add_point: Callable[[tuple[Point, ...], Evaluation], tuple[Point, ...] | None]
    start_rate: Callable[[Evaluation], float]
    tolerance: float
    rounds: int
    screen: Callable[[tuple[Point, ...], Gains, float], NLPSolution] | None = None
    settled: Callable[[list[Candidate]], bool] | None = None
    rerun: bool = True
    start_evaluate: Callable[[Gains], Evaluation] | None = None


@dataclass(frozen=True, slots=True)
class ExchangeRun:
    """Everything the loop produced.

    Parameters
    ----------
    candidates : tuple of Candidate
        Every usable solve, in order.
    solves : int
        NLP solves run.
    iterations : int
        Solver iterations in total.
    statuses : tuple of str
        Status of every solve (for failure messages).
    """

    candidates: tuple[Candidate, ...]
    solves: int
    iterations: int
    statuses: tuple[str, ...]


def merge_runs(a: ExchangeRun | None, b: ExchangeRun) -> ExchangeRun:
    """Two runs of the loop as one: their candidates in order and their solver counts summed.

    Parameters
    ----------
    a : ExchangeRun or None
        The earlier run (None: none yet).
    b : ExchangeRun
        The later run.

    Returns
    -------
    ExchangeRun
        ``b`` itself when ``a`` is None.
    """
    if a is None:
        return b
    return ExchangeRun(a.candidates + b.candidates, a.solves + b.solves,
                       a.iterations + b.iterations, a.statuses + b.statuses)


def _exchange(ex: Exchange, start: Gains, points: tuple[Point, ...],
              first: Callable[[tuple[Point, ...], Gains, float], NLPSolution],
              out: list[Candidate], counts: list[int], statuses: list[str]) -> None:
    ev = (ex.start_evaluate or ex.evaluate)(start)
    gains, a, solve = start, ex.start_rate(ev), first
    screening = first is not ex.solve
    for _ in range(ex.rounds + 1):
        sol = solve(points, gains, a)
        solve = ex.solve
        counts[0] += 1
        counts[1] += max(sol.iterations, 0)
        statuses.append(sol.status.value)
        if sol.gains is None or sol.status not in USABLE:
            return
        ev = ex.evaluate(sol.gains)
        out.append(Candidate(sol, ev, points))
        if sol.decay_rate - ev.rate <= ex.tolerance or (screening and
                                                         sol.status not in CONVERGED):
            return  # done, or a screened start that did not converge within its cap
        screening = False
        nxt = ex.add_point(points, ev)
        if nxt is None:
            return
        points, gains, a = nxt, sol.gains, ex.start_rate(ev)


def multi_start(ex: Exchange, starts: Sequence[Gains]) -> ExchangeRun:
    """Run the exchange loop from every start.

    Parameters
    ----------
    ex : Exchange
        The method's NLP, evaluation and point policy.
    starts : sequence of Gains
        Starting gains (e.g. from :func:`start_gains`); the first runs the full exchange.

    Returns
    -------
    ExchangeRun
        Every usable candidate and the solver counts.
    """
    out: list[Candidate] = []
    counts = [0, 0]
    statuses: list[str] = []
    for i in range(len(starts)):
        if i > 0 and ex.settled is not None and ex.settled(out):
            break
        start = starts[i]  # a lazy sequence computes a start only when it runs
        best = max(out, key=lambda c: c.evaluation.rate, default=None)
        if i == 0 or ex.screen is None or best is None:
            _exchange(ex, start, ex.initial_points, ex.solve, out, counts, statuses)
        else:
            _exchange(ex, start, best.points, ex.screen, out, counts, statuses)
    best = max(out, key=lambda c: c.evaluation.rate, default=None)
    if ex.rerun and ex.screen is not None and (
            best is None or best.solution.decay_rate - best.evaluation.rate > ex.tolerance):
        # Nothing settled (the evaluation still falls short of the NLP): run the other starts'
        # full exchanges as well; their different roundings of the same optimum often certify
        # higher where roots coalesce.
        for start in starts[1:]:
            _exchange(ex, start, ex.initial_points, ex.solve, out, counts, statuses)
    return ExchangeRun(tuple(out), counts[0], counts[1], tuple(statuses))
