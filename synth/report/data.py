"""Every number of the report, computed once for the loop the problem states.

:func:`compute_report` synthesizes (unless given a result), takes every certified number from
:func:`synth.analyze` (the :class:`~synth.analysis.analyze.Analysis` of each set of gains, or
the sampled-data certificate for the guideline rows of a sampled-data problem), and computes
the gridded views (roots, damping over K, decay beyond the interval, margins, time responses)
of *the loop that runs*: sampled-data with its hold and delay, with its lags, over its gain box
(:mod:`synth.analysis.roots`, :mod:`synth.analysis.margins`). Nothing here is drawn or written;
:mod:`synth.report.document` does that from a :class:`ReportData`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from synth.analysis.analyze import ANALYSED_TABLES, Analysis, analyze
from synth.analysis.areas import AreaPoint, classify_area, representative_points
from synth.analysis.certificate import certify_interval
from synth.analysis.conditions import ZeroDynamicsCheck, check_zero_dynamics
from synth.analysis.goals import GoalCheck, goal_analysis
from synth.analysis.guidelines import GuidelinePoint, guideline_gains
from synth.analysis.margins import LoopMargins, loop_margins
from synth.analysis.roots import (
    DampingSample,
    OutsideCurve,
    PoleData,
    decay_rate_function,
    loop_decay_rates,
    outside_curve,
    poles_at,
    worst_damping,
)
from synth.analysis.time_response import Disturbance, foot_limits, time_response
from synth.errors import ParameterError, SolverError, SynthInputError
from synth.model.parameters import Gains, StiffnessInterval
from synth.problem import Problem
from synth.problem.honour import refuse_unhonoured
from synth.problem.scope import scope_text

if TYPE_CHECKING:
    from synth.synthesis import SynthesisResult

__all__ = [
    "PUSH_DURATION",
    "REPORTED_TABLES",
    "REPORT_PUSH",
    "DecayKData",
    "GainRow",
    "KSweep",
    "PeriodView",
    "PushRun",
    "ReportData",
    "compute_report",
    "report_refusal",
    "simulate",
    "simulated_loop",
]

REPORT_PUSH = 0.1
"""The push of the time-response section without a ``[foot]`` table: theta_dot(0), rad/s."""

PUSH_DURATION = 8.0
"""Length of the push simulations, s."""


REPORTED_TABLES: frozenset[str] = ANALYSED_TABLES
"""Optional problem tables the report honours: those :func:`synth.analyze` honours."""


def report_refusal(problem: Problem) -> str | None:
    """Why the report cannot honour ``problem``, or None if it can.

    The report honours what :func:`synth.analyze` honours (:data:`REPORTED_TABLES`) and needs
    a synthesis method for the problem. A lag stated as an interval is viewed at its middle and
    certified over the whole interval.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    str or None
        A one-line reason, or None.
    """
    from synth.synthesis.methods import select_method

    try:
        refuse_unhonoured(problem, REPORTED_TABLES, by="synth report")
        select_method(problem)
    except SynthInputError as exc:
        return str(exc).splitlines()[0]
    return None



def simulate(problem: Problem, gains: Gains, K: float, *, disturbance: Disturbance,
             model: str, duration: float) -> Any:
    """One time response of the loop the problem states (sampled data, delay, lags).

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Controller gains.
    K : float
        Stiffness, N m/rad.
    disturbance : Disturbance
        Push, tilt, torque.
    model : str
        ``"linear"`` or ``"nonlinear"``.
    duration : float
        Simulated time, s.

    Returns
    -------
    TimeResponse
        The response.
    """
    return time_response(problem, gains, K, disturbance=disturbance, model=model,
                         duration=duration)


def simulated_loop(problem: Problem) -> str:
    """What the time responses simulate, in words.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    str
        One phrase.
    """
    from synth.analysis.roots import loop_description

    return "the loop the problem states: the " + loop_description(problem)


@dataclass(frozen=True, slots=True)
class PushRun:
    """One push response of the time-response section.

    Parameters
    ----------
    label : str
        Which gains (``"synthesized"``, ``"guideline D"``, ...).
    gains : Gains
        The gains.
    K : float
        Stiffness, N m/rad.
    model : str
        ``"linear"`` or ``"nonlinear"``.
    push : float
        Initial body rate, rad/s (negative: backwards, towards the heel).
    response : object
        The :class:`synth.analysis.time_response.TimeResponse`.
    case : str, optional
        ``"push"`` (the section's standard push) or ``"binding"`` (the foot's binding push).
    """

    label: str
    gains: Gains
    K: float
    model: str
    push: float
    response: Any
    case: str = "push"


@dataclass(frozen=True, slots=True)
class GainRow:
    """One set of gains, certified and viewed on the loop the problem states.

    Parameters
    ----------
    label : str
        ``"synthesized"`` or ``"guideline A4"``, ...
    gains : Gains
        The gains.
    rate : float
        Certified worst-case decay rate over everything the problem states (the headline
        number of an :class:`Analysis`), 1/s.
    method : str
        The method that certified ``rate``.
    worst_K : float or None
        Worst-case stiffness of the decay certificate (of the nominal gains), N m/rad.
    analysis : Analysis or None
        The analysis (None for the guideline rows of a sampled-data problem, certified by the
        sampled-data certificate alone).
    goal_checks : tuple of GoalCheck
        Robust stability and each goal of ``[goals]``, on the same loop, box and interval.
    certified_damping : float or None
        Certified worst-case damping ratio (None where the certificate does not model the
        loop).
    fragility : tuple of (float, float or None)
        ``(gain error, certified decay rate)`` pairs.
    damping : DampingSample
        Worst damping on a K grid of the loop that runs (gridded).
    zero_dynamics : ZeroDynamicsCheck
        Eq. 20 and Eq. 30.
    area : AreaPoint or None
        Area of (f1, f2) on the paper's map.
    """

    label: str
    gains: Gains
    rate: float
    method: str
    worst_K: float | None
    analysis: Analysis | None
    goal_checks: tuple[GoalCheck, ...]
    certified_damping: float | None
    fragility: tuple[tuple[float, float | None], ...]
    damping: DampingSample
    zero_dynamics: ZeroDynamicsCheck
    area: AreaPoint | None

    @property
    def goals_hold(self) -> bool | None:
        """Whether robust stability and every goal hold (None: no goal checks)."""
        return None if not self.goal_checks else all(c.holds for c in self.goal_checks)


@dataclass(frozen=True, slots=True)
class DecayKData:
    """Decay rate of the synthesized gains against K, on the loop that runs.

    Parameters
    ----------
    gains : Gains
        The gains.
    K : numpy.ndarray
        Stiffness values, N m/rad.
    rate : numpy.ndarray
        Rate at each single K, 1/s.
    certified_each : bool
        Whether ``rate`` is certified at each K (exact single-K certificates), or gridded
        eigenvalues.
    bound : numpy.ndarray or None
        The foot-mode frequency ``w(K)`` where it is a proven bound (the paper's
        continuous loop), else None.
    interval : StiffnessInterval
        The problem's interval.
    robust_rate : float
        The headline certified rate, 1/s.
    robust_label : str
        Over what it holds.
    worst_case_K : float or None
        Where the decay certificate binds, N m/rad.
    nominal_rate : float or None
        With a gain box, the nominal gains' certified rate (the curve's level), 1/s.
    """

    gains: Gains
    K: np.ndarray
    rate: np.ndarray
    certified_each: bool
    bound: np.ndarray | None
    interval: StiffnessInterval
    robust_rate: float
    robust_label: str
    worst_case_K: float | None
    nominal_rate: float | None


@dataclass(frozen=True, slots=True)
class KSweep:
    """Robust decay rate against k with (f1, f2) held, on the loop that runs.

    Parameters
    ----------
    label : str
        Legend text.
    k : numpy.ndarray
        ZMP gains, rad/(N m s^2).
    rate : numpy.ndarray
        Robust decay rate over the interval at each k, 1/s.
    chosen_k : float
        The k used, rad/(N m s^2).
    chosen_rate : float
        Its rate on the same curve (certified where the curve is), 1/s.
    colour : str or None, optional
        Line colour.
    """

    label: str
    k: np.ndarray
    rate: np.ndarray
    chosen_k: float
    chosen_rate: float
    colour: str | None = None


@dataclass(frozen=True, slots=True)
class PeriodView:
    """The sampled-data view: decay rate against the control period.

    Parameters
    ----------
    periods : numpy.ndarray
        Periods of the gridded curves, s.
    delay_ratio : float
        delay / period, kept along the curves.
    gains_rate : numpy.ndarray
        Gridded decay rate of the recommended gains at each period, 1/s.
    continuous_rate_curve : numpy.ndarray
        Gridded decay rate of the continuous design at each period, 1/s.
    design_period : float
        The problem's period, s.
    certified : float
        Certified rate of the recommended gains at the design period, 1/s.
    continuous_design_rate : float
        Certified rate of the continuous design at the design period, 1/s.
    continuous_design_gains : Gains
        The continuous design (the synthesis without ``[implementation]``).
    continuous_time_rate : float
        That design's continuous-time certified rate, 1/s.
    max_stable_period : float
        Largest period proven stable for the recommended gains (same delay ratio), s.
    max_stable_refuted : float
        Smallest period proven unstable, s.
    table : tuple of (float, float, float)
        ``(period, recommended gains, continuous design)`` rows, gridded except at the design
        period, s and 1/s.
    """

    periods: np.ndarray
    delay_ratio: float
    gains_rate: np.ndarray
    continuous_rate_curve: np.ndarray
    design_period: float
    certified: float
    continuous_design_rate: float
    continuous_design_gains: Gains
    continuous_time_rate: float
    max_stable_period: float
    max_stable_refuted: float
    table: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True, slots=True)
class ReportData:
    """Every number the report prints or plots.

    Parameters
    ----------
    problem : Problem
        The problem.
    result : SynthesisResult
        The certified synthesis (with its pole-region certificates where modelled).
    scope : str
        Over what the headline certified rate holds (:func:`synth.problem.scope.scope_text`).
    rows : tuple of GainRow
        The synthesized gains first, then each guideline row with gains.
    guidelines : tuple of GuidelinePoint
        The paper's rules in A4, B, D and F (on the paper's continuous loop).
    representatives : dict
        Area name -> :class:`AreaPoint`.
    poles : tuple of PoleData
        Roots of the synthesized gains at K_min, the worst K and K_max.
    outside : tuple of OutsideCurve
        Decay rate beyond the interval, one per row.
    decay_K : DecayKData
        The synthesized gains' rate against K.
    sweeps : tuple of KSweep
        Rate against k, one per row.
    margins : dict
        Label -> :class:`LoopMargins` (the synthesized gains on a finer grid).
    pushes : tuple of PushRun
        Push responses.
    foot_limits : object or None
        :class:`synth.analysis.time_response.FootLimits` of the synthesized gains.
    push : float
        The push simulated in the standard runs, rad/s.
    period : PeriodView or None
        With ``[implementation]``.
    timings : tuple of (str, float)
        Wall time of each step, s.
    command : str
        The command that regenerates the report.
    """

    problem: Problem
    result: SynthesisResult
    scope: str
    rows: tuple[GainRow, ...]
    guidelines: tuple[GuidelinePoint, ...]
    representatives: dict[str, AreaPoint]
    poles: tuple[PoleData, ...]
    outside: tuple[OutsideCurve, ...]
    decay_K: DecayKData
    sweeps: tuple[KSweep, ...]
    margins: dict[str, LoopMargins]
    pushes: tuple[PushRun, ...]
    foot_limits: Any
    push: float
    period: PeriodView | None
    timings: tuple[tuple[str, float], ...]
    command: str

    @property
    def synthesized(self) -> GainRow:
        """The synthesized row."""
        return self.rows[0]

    @property
    def analysis(self) -> Analysis:
        """The analysis of the synthesized gains."""
        return self.result.analysis

    @property
    def rate(self) -> float:
        """The headline: certified decay rate over everything the problem states, 1/s."""
        return self.result.analysis.certified_decay_rate

    def row(self, label: str) -> GainRow | None:
        """The row with this label, or None.

        Parameters
        ----------
        label : str
            Row label.

        Returns
        -------
        GainRow or None
            The row.
        """
        return next((r for r in self.rows if r.label == label), None)

    def gain_sets(self) -> list[tuple[str, Gains]]:
        """``(label, gains)`` of every row, synthesized first.

        Returns
        -------
        list of (str, Gains)
            The rows' gains.
        """
        return [(r.label, r.gains) for r in self.rows]

    def best_guideline(self) -> GainRow | None:
        """The guideline row with the best certified rate on the loop that runs.

        Returns
        -------
        GainRow or None
            None without guideline rows.
        """
        rows = [r for r in self.rows[1:]]
        return max(rows, key=lambda r: r.rate) if rows else None


# --------------------------------------------------------------------------------------------
# Rows: certified on the loop that runs
# --------------------------------------------------------------------------------------------


def _area(problem: Problem, gains: Gains) -> AreaPoint | None:
    try:
        return classify_area(problem.robot, gains.f1, gains.f2)
    except ParameterError:
        return None


def _row_from_analysis(problem: Problem, label: str, a: Analysis, n_grid: int) -> GainRow:
    reg = a.regions
    frag = tuple((c.tolerance, c.value) for c in reg.fragility) if reg is not None else ()
    return GainRow(
        label=label, gains=a.gains, rate=a.certified_decay_rate, method=_rate_method(a),
        worst_K=getattr(a.certificate, "worst_case_K", None), analysis=a,
        goal_checks=a.goal_checks,
        certified_damping=None if reg is None else reg.damping.value, fragility=frag,
        damping=worst_damping(problem, a.gains, n=n_grid), zero_dynamics=a.zero_dynamics,
        area=_area(problem, a.gains))


def _rate_method(a: Analysis) -> str:
    g = a.problem.goals
    if (g is not None and g.gain_tolerance is not None and a.regions is not None
            and a.regions.decay.value is not None
            and a.regions.decay.value <= a.certificate.decay_rate):
        return a.regions.decay.method
    return a.certificate.method


def _guideline_row(problem: Problem, label: str, gains: Gains, n_grid: int) -> GainRow:
    if problem.implementation is not None and problem.goals is None:
        # The sampled-data certificate of these gains (analyze would also bracket their
        # largest stable period, which the comparison does not show).
        from synth.analysis.sampled_certificate import SampledScope, certify_sampled

        cert = certify_sampled(SampledScope.from_problem(problem), gains)
        return GainRow(label=label, gains=gains, rate=cert.decay_rate, method=cert.method,
                       worst_K=cert.worst_case_K, analysis=None, goal_checks=(),
                       certified_damping=None, fragility=(),
                       damping=worst_damping(problem, gains, n=n_grid),
                       zero_dynamics=check_zero_dynamics(problem.robot, gains, problem.interval),
                       area=_area(problem, gains))
    # the comparison shows each row's decay under +-1 % gain error only: its fragility
    # certificates at that error alone (the same certificate as in the full set)
    if problem.implementation is not None:
        from synth.analysis.sampled_certificate import sampled_goal_analysis

        regions = sampled_goal_analysis(problem, gains, fragility=True,
                                        fragility_tolerances=GUIDELINE_FRAGILITY)
    else:
        regions = goal_analysis(problem, gains, fragility_tolerances=GUIDELINE_FRAGILITY)
    return _row_from_analysis(problem, label, analyze(problem, gains, regions=regions), n_grid)


GUIDELINE_FRAGILITY: tuple[float, ...] = (0.01,)
"""The gain errors of the guideline rows' fragility certificates (the comparison table's
"decay under +-1 % gain error")."""


# --------------------------------------------------------------------------------------------
# Gridded views
# --------------------------------------------------------------------------------------------


def _exact_each(problem: Problem) -> bool:
    """Whether single-K certificates of the loop are cheap (continuous, no box)."""
    return problem.implementation is None and problem.uncertainty is None


def _decay_K(problem: Problem, result: SynthesisResult, scope: str, n: int) -> DecayKData:
    a = result.analysis
    g, iv = result.gains, problem.interval
    robot = problem.robot
    if iv.nominal:
        lo = max(iv.K_min / 1.5, robot.Mgl * (1.0 + 1e-3))
        K = np.geomspace(lo, iv.K_max * 1.5, n)
    else:
        K = np.geomspace(iv.K_min, iv.K_max, n)
    wK = getattr(a.certificate, "worst_case_K", None)
    if wK is not None and math.isfinite(wK) and iv.K_min <= wK <= iv.K_max:
        K = np.unique(np.append(K, wK))
    if _exact_each(problem):
        loop = problem.loop
        rate = np.array([certify_interval(loop, g, StiffnessInterval(Ki, Ki)).decay_rate
                         for Ki in K])
        each = True
    else:
        rate = loop_decay_rates(problem, g, K)
        each = False
    bound = None
    if problem.implementation is None and problem.loop.quartic and problem.uncertainty is None:
        bound = np.array([robot.foot_mode(float(Ki)) for Ki in K])
    nominal = None
    if a.certified_decay_rate != a.certificate.decay_rate:
        nominal = a.certificate.decay_rate
    return DecayKData(g, K, rate, each, bound, iv, a.certified_decay_rate, scope, wK, nominal)


def _sweep_values(k_used: Sequence[float], k_ref: float, k_max: float) -> np.ndarray:
    ks = [k_ref * np.logspace(-2.0, 3.0, 26)]
    for k in k_used:
        ks.append(k * np.logspace(-0.4, 0.4, 17))
    extra = list(k_used) + ([k_max] if math.isfinite(k_max) else [])
    return np.unique(np.concatenate([*ks, extra]))


def _robust_rates_over_k(problem: Problem, f1: float, f2: float, ks: np.ndarray) -> np.ndarray:
    """Robust rate over the interval at each k: certified (continuous) or gridded."""
    iv = problem.interval
    if _exact_each(problem):
        loop = problem.loop
        return np.array([certify_interval(loop, Gains(f1, f2, float(k)), iv).decay_rate
                         for k in ks])
    Ks = np.array([iv.K_min]) if iv.nominal else np.geomspace(iv.K_min, iv.K_max, 40)
    rates = decay_rate_function(problem, Ks)
    return np.array([float(np.min(rates(Gains(f1, f2, float(k))))) for k in ks])


def _period_view(problem: Problem, result: SynthesisResult, design: Any) -> PeriodView:
    imp = problem.implementation
    s = result.analysis.sampled
    if s is None:
        from synth.analysis.sampled_certificate import SampledScope, max_stable_period

        bracket = max_stable_period(SampledScope.from_problem(problem), result.gains, None,
                                    imp.delay_ratio)
    else:
        bracket = s.max_stable_period
    T = imp.period
    top = max(bracket.upper if math.isfinite(bracket.upper) else 4 * T, 2.0 * T)
    periods = np.unique(np.concatenate([np.geomspace(min(1e-4, T / 10), 1.25 * top, 28), [T]]))
    iv = problem.interval
    Ks = np.array([iv.K_min]) if iv.nominal else np.unique(np.concatenate(
        [np.geomspace(iv.K_min, iv.K_max, 24), np.linspace(iv.K_min, iv.K_max, 6)]))

    mine, cont = [], []
    for P in periods:
        rates = decay_rate_function(problem, Ks, implementation=imp.at_period(float(P)))
        mine.append(float(np.min(rates(result.gains))))
        cont.append(float(np.min(rates(design.gains))))
    mine, cont = np.array(mine), np.array(cont)
    rows = []
    for P in sorted({1e-3, 2e-3, T, 2 * T, 0.5 * bracket.lower, 0.9 * bracket.lower} - {0.0}):
        if P <= 0.0 or P > 1.25 * top:
            continue
        if P == T:
            rows.append((T, result.analysis.certified_decay_rate, design.decay_rate))
        else:
            rows.append((P, float(np.interp(P, periods, mine)),
                         float(np.interp(P, periods, cont))))
    view = PeriodView(periods=periods, delay_ratio=imp.delay_ratio, gains_rate=mine,
                      continuous_rate_curve=cont, design_period=T,
                      certified=result.analysis.certified_decay_rate,
                      continuous_design_rate=design.decay_rate,
                      continuous_design_gains=design.gains,
                      continuous_time_rate=design.continuous_certificate.decay_rate,
                      max_stable_period=bracket.lower, max_stable_refuted=bracket.upper,
                      table=tuple(rows))
    return view


def _pushes(problem: Problem, row: GainRow, push: float) -> list[PushRun]:
    """The standard push at the ends of the interval, linear and nonlinear."""
    iv = problem.interval
    Ks = (iv.K_min,) if iv.nominal else (iv.K_min, iv.K_max)
    runs = []
    for K in Ks:
        for model in ("linear", "nonlinear"):
            resp = _simulated_or_none(problem, row.gains, K, push, model)
            if resp is not None:
                runs.append(PushRun(row.label, row.gains, K, model, push, resp))
    return runs


def _simulated_or_none(problem: Problem, gains: Gains, K: float, push: float,
                       model: str) -> Any:
    """The push response, or None when the loop diverges (gains unstable on the loop that
    runs: the text says the row is not simulated)."""
    try:
        return simulate(problem, gains, K, disturbance=Disturbance(push=push), model=model,
                        duration=PUSH_DURATION)
    except ParameterError:
        raise  # a bad argument is a bug here, not a diverging loop
    except (SolverError, ArithmeticError, ValueError):  # ValueError: math domain error
        return None


def _binding_pushes(problem: Problem, rows: Sequence[GainRow], limits: Any) -> list[PushRun]:
    """Every row pushed with the foot's binding push at its worst K."""
    if limits is None or not limits.max_push > 0.0:
        return []
    edge = limits.binding("push")
    v = edge.direction * edge.limit
    runs = []
    for row in rows:
        for model in ("linear", "nonlinear"):
            resp = _simulated_or_none(problem, row.gains, edge.K, v, model)
            if resp is not None:
                runs.append(PushRun(row.label, row.gains, edge.K, model, v, resp, "binding"))
    return runs


def fork_pool(workers: int) -> Any:
    """A pool of forked worker processes (None for ``workers <= 1`` or without fork).

    The report's independent pieces (the guideline rows, each row's views, each figure) run
    in it: on a 2-core machine two at a time.

    Parameters
    ----------
    workers : int
        Processes.

    Returns
    -------
    concurrent.futures.ProcessPoolExecutor or None
        The pool.
    """
    if workers <= 1:
        return None
    return process_pool(workers)


def process_pool(processes: int) -> Any:
    """A pool of exactly ``processes`` forked worker processes (None without fork).

    Parameters
    ----------
    processes : int
        Processes, at least 1.

    Returns
    -------
    concurrent.futures.ProcessPoolExecutor or None
        The pool.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    try:
        ctx = multiprocessing.get_context("fork")
    except ValueError:
        return None
    return ProcessPoolExecutor(max_workers=max(1, int(processes)), mp_context=ctx)


def default_workers() -> int:
    """Worker processes of a report: 2 where at least 2 cores are available, else 1.

    Returns
    -------
    int
        The count.
    """
    import os

    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    return 2 if n >= 2 else 1


@dataclass(frozen=True, slots=True)
class _Views:
    outside: OutsideCurve
    sweep: KSweep
    margins: LoopMargins
    pushes: tuple[PushRun, ...]


def _limits_job(problem: Problem, row: GainRow) -> tuple[Any, list[PushRun]]:
    """The foot limits of the recommended gains and their binding pushes."""
    limits = foot_limits(problem, row.gains)
    return limits, _binding_pushes(problem, [row], limits)


def _views_job(problem: Problem, row: GainRow, gl: GuidelinePoint | None, first: bool,
               push: float) -> _Views:
    from synth.analysis.decay import nominal_optimum

    cheap = _exact_each(problem)
    outside = outside_curve(problem, row.gains, label=row.label, certify=cheap or first,
                            n=240 if cheap else 120)
    if gl is not None and cheap and problem.loop.quartic:
        ks, kr = gl.k_sweep, gl.k_rates  # certified on this very loop already
    else:
        k_ref = nominal_optimum(problem.robot, problem.interval.K_min).k
        ks = _sweep_values([row.gains.k], k_ref, problem.bounds.k_max)
        kr = _robust_rates_over_k(problem, row.gains.f1, row.gains.f2, ks)
    # the marker: the certified rate of these (nominal) gains on the loop that runs
    chosen = row.analysis.certificate.decay_rate if row.analysis is not None else row.rate
    sweep = KSweep(f"{row.label} (f1, f2)", np.asarray(ks), np.asarray(kr), row.gains.k, chosen)
    margins = loop_margins(problem, row.gains, n=40 if first else 16)
    return _Views(outside, sweep, margins, tuple(_pushes(problem, row, push)))


def _guideline_row_job(problem: Problem, gl: GuidelinePoint, n_grid: int, push: float
                       ) -> tuple[GainRow, _Views]:
    row = _guideline_row(problem, f"guideline {gl.area}", gl.gains, n_grid)
    return row, _views_job(problem, row, gl, False, push)


GUIDELINE_AREAS: tuple[str, ...] = ("A4", "B", "D", "F")
"""The recommended areas whose guideline gains the report compares, in its order."""


def _guideline_area_job(problem: Problem, area: str, n_grid: int, push: float
                        ) -> tuple[GuidelinePoint, tuple[GainRow, _Views] | None]:
    """One area's guideline gains (the paper's rules), their row and views: independent of
    the synthesis and of the other areas (:func:`guideline_gains` treats each area alone)."""
    gl = guideline_gains(problem, areas=(area,))[0]
    return gl, None if gl.gains is None else _guideline_row_job(problem, gl, n_grid, push)


def _separate_continuous_design(problem: Problem, result: SynthesisResult | None) -> bool:
    """Whether the report synthesizes the continuous design itself (a sampled-data problem
    whose synthesis does not attach it: goals, a box or a lag interval); it then runs
    alongside the synthesis, which it does not depend on."""
    if problem.implementation is None:
        return False
    if result is not None:
        return result.continuous_design is None
    return (problem.goals is not None or problem.uncertainty is not None
            or bool(problem.lag_ranges))


def _continuous_design_job(problem: Problem) -> Any:
    from synth.synthesis.sampled import continuous_design

    return continuous_design(problem)


def _run(pool: Any, fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` in the pool (a future) or now (a finished value)."""
    if pool is None:
        return _Done(fn(*args))
    return pool.submit(fn, *args)


class _Done:
    def __init__(self, value: Any) -> None:
        self.value = value

    def done(self) -> bool:
        return True

    def result(self) -> Any:
        return self.value


def compute_report(
    problem: Problem,
    *,
    result: SynthesisResult | None = None,
    command: str = "",
    progress: Callable[[str], None] | None = None,
    workers: int | None = None,
    while_waiting: Callable[..., None] | None = None,
) -> ReportData:
    """Synthesize (unless given a result) and compute every number of the report.

    Parameters
    ----------
    problem : Problem
        The problem; :func:`report_refusal` must accept it.
    result : SynthesisResult, optional
        A synthesis of ``problem`` to use instead of running :func:`synth.synthesize`.
    command : str, optional
        The command that regenerates the report, printed in it.
    progress : callable, optional
        Called with a short description at the start of each step (for progress output).
    workers : int, optional
        Worker processes for the independent pieces (default :func:`default_workers`; 1
        computes everything in this process).
    while_waiting : callable, optional
        Called once in this process, the first time it has nothing left to compute but waits
        for the workers, with the keywords ``synthesized`` (the recommended gains' :class:`GainRow`)
        and ``representatives`` (area name -> :class:`AreaPoint`):
        :func:`synth.report.document.build_report` imports the plotting library there and
        starts drawing the figures that need nothing more.

    Returns
    -------
    ReportData
        The numbers.
    """
    from synth.synthesis import synthesize

    reason = report_refusal(problem)
    if reason is not None:
        raise ParameterError(reason)
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}.")
    if result is not None and result.problem != problem:
        raise ParameterError("the synthesis result given is for another problem.")
    timings: list[tuple[str, float]] = []
    clock = [time.perf_counter(), "start"]

    def step(what: str) -> None:
        now = time.perf_counter()
        timings.append((str(clock[1]), now - float(clock[0])))
        clock[0], clock[1] = now, what
        if progress is not None:
            progress(what)

    iv = problem.interval
    n_grid = 160 if problem.implementation is not None else 400
    # scipy's integrators take a second to import: once here, before the workers fork,
    # instead of once in every process at its first nonlinear time response; only for the
    # loops simulated by solve_ivp (the paper's continuous loop: a sampled loop and a loop
    # with lags are simulated by exponential collocation). python-control, which takes
    # seconds more, is not needed by the report.
    if problem.implementation is None and problem.loop.quartic:
        import scipy.integrate  # noqa: F401

    pool = fork_pool(workers)
    try:
        # Independent of the synthesis, so started first and run alongside it: the continuous
        # design of a sampled-data problem (the longest job, first) and, per area, the
        # guideline gains with their row certified on the loop the problem states and views.
        design_job = (_run(pool, _continuous_design_job, problem)
                      if _separate_continuous_design(problem, result) else None)
        area_jobs = [_run(pool, _guideline_area_job, problem, area, n_grid, REPORT_PUSH)
                     for area in GUIDELINE_AREAS]
        if result is None:
            step("synthesizing the gains (guideline gains and rows alongside)")
            result = synthesize(problem)
        step("certifying damping, |s| and fragility of the synthesized gains")
        result = result.with_regions()
        a = result.analysis
        goals = problem.goals
        tol = goals.gain_tolerance if goals is not None and a.regions is not None else None
        scope = scope_text(problem, gain_tolerance=tol)
        synth_row = _row_from_analysis(problem, "synthesized", a, n_grid)
        push = REPORT_PUSH
        limits_job = (_run(pool, _limits_job, problem, synth_row)
                      if problem.foot is not None else None)
        step("views of the recommended gains: beyond the interval, against k, margins, pushes")
        # in a worker if one is free (else computed here while waiting, see idle)
        views_job = _run(pool, _views_job, problem, synth_row, None, True, push)
        K_worst = synth_row.worst_K
        Ks = [iv.K_min] if iv.nominal else [iv.K_min, iv.K_max]
        if (K_worst is not None and math.isfinite(K_worst) and not iv.nominal
                and all(abs(K_worst - K) > 1e-6 * K for K in Ks)):
            Ks.insert(1, K_worst)
        poles = tuple(poles_at(problem, result.gains, K) for K in Ks)
        decay_K = _decay_K(problem, result, scope, 160 if _exact_each(problem) else 120)
        reps = representative_points(problem.robot)  # here, not after the guideline rows
        started: list[bool] = []

        def idle() -> None:
            """This process has nothing left but to wait: start the figures that need
            nothing more, then compute here what no worker has taken yet, the last submitted
            first (the recommended gains' views, the foot limits, the guideline areas)."""
            nonlocal limits_job, views_job
            if while_waiting is not None and not started:
                started.append(True)
                while_waiting(synthesized=synth_row, representatives=reps)
            if not isinstance(views_job, _Done) and views_job.cancel():
                views_job = _Done(_views_job(problem, synth_row, None, True, push))
            if limits_job is not None and not isinstance(limits_job, _Done) \
                    and limits_job.cancel():
                limits_job = _Done(_limits_job(problem, synth_row))
            for i in reversed(range(len(area_jobs))):
                if not isinstance(area_jobs[i], _Done) and area_jobs[i].cancel():
                    area_jobs[i] = _Done(_guideline_area_job(
                        problem, GUIDELINE_AREAS[i], n_grid, REPORT_PUSH))

        period = None
        if problem.implementation is not None:
            design = result.continuous_design
            if design is None:
                step("waiting for the continuous design at this period (a synthesis without "
                     "[implementation], run alongside)")
                if design_job is not None and not design_job.done():
                    idle()
                design = design_job.result() if design_job is not None else \
                    _continuous_design_job(problem)
                result = replace(result, continuous_design=design)  # the record carries it too
            step("decay rate against the control period")
            period = _period_view(problem, result, design)
        step("waiting for the guideline rows")
        idle()
        done = [j.result() for j in area_jobs]
        guides = tuple(gl for gl, _ in done)
        rows = [synth_row, *(rv[0] for _, rv in done if rv is not None)]
        views = [views_job.result(), *(rv[1] for _, rv in done if rv is not None)]
        limits = None
        binding: list[PushRun] = []
        if limits_job is not None:
            step("largest push and tilt kept on the foot, and the binding push of every row")
            limits, binding = limits_job.result()
        if limits is not None and len(rows) > 1:
            # the rows' binding pushes in the workers, the last one here
            jobs = [_run(pool, _binding_pushes, problem, [r], limits) for r in rows[1:-1]]
            last = _binding_pushes(problem, rows[-1:], limits)
            for j in jobs:
                binding += j.result()
            binding += last
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    step("done")
    return ReportData(problem=problem, result=result, scope=scope, rows=tuple(rows),
                      guidelines=guides, representatives=reps,
                      poles=poles, outside=tuple(v.outside for v in views), decay_K=decay_K,
                      sweeps=tuple(v.sweep for v in views),
                      margins={r.label: v.margins for r, v in zip(rows, views, strict=True)},
                      pushes=(*(p for v in views for p in v.pushes), *binding),
                      foot_limits=limits,
                      push=push, period=period, timings=tuple(timings[1:]), command=command)
