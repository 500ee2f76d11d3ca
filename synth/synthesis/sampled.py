"""Synthesis for a sampled-data implementation: a given control period and computation delay,
composed with every other table (gain tolerance, damping and |s| goals, objective
"tolerance", min_decay, the ``[uncertainty]`` box and actuator/sensor lags).

**The plain loop** (no ``[goals]``, no box, no lag interval; fixed lags allowed): the method
starts from the continuous-time design of the problem (where one exists) and the usual
closed-form starts, solves the sampled-data NLP of order ``n + 1`` (:class:`~synth.formulations.
sampled_nlp.SampledDecayNLP`) at stiffness nodes ``K_min`` and ``K_max``, and runs the
multi-start exchange loop (:mod:`synth.synthesis.exchange`): a floating-point screening over
the interval names the worst stiffness, which joins the nodes while the NLP's value exceeds it.
Every start after the first begins with a solve capped at 40 iterations at the first run's
nodes (the full exchanges of the others run too where none converged). The global phase
(:mod:`synth.synthesis.global_search`, a short differential evolution on a batched screen)
then looks over the whole gain space the closed forms span; where its point screens more than
1 % above the best the starts reached, the exchange runs from it as well. The best candidates
are then certified with ball arithmetic, best screened first, skipping one that screens below
the best certified rate or lies within 1e-6 of gains already certified.

**Composed problems**: the goal NLP (:class:`~synth.formulations.sampled_nlp.SampledGoalNLP`)
holds scenarios ``(K, point of the parameter and lag boxes, corner of the gain box)``: the 8
gain-box corners at ``K_min`` and ``K_max`` at the box's worst-guess corner to start; damping
and |s| act on the equivalent roots of every scenario. An exchange adds the worst point that a
floating-point screening finds (box corners and centre, random interior gains, K grid) while
the NLP's decay rate or a goal falls short there. A start that misses a goal on a coarse grid
is first moved to one that meets them all (a short Nelder-Mead on the goal shortfall,
:meth:`_Composed.feasible_start`): from far off the goals the NLP tends to run off to huge
gains. Where no closed-form start is even sampled-stable (long periods, slow lags), or the
search certifies nothing, the plain sampled-data NLP's design on the nominal loop is one more
start (:func:`_plain_sampled_start`); with objective "decay" the global phase's point (over
the gain box's corners) is one more where nothing was certified or where it screens more than
1 % above the winner. Candidates are judged by the ball-arithmetic
certificates (:mod:`synth.analysis.sampled_certificate`): the decay rate over the whole box,
and each goal as a level test; goals carry a margin in the NLP (1e-6 relative, then 1e-4,
then 1e-2) so that the certificate of the rounded solution meets them. Before the costly goal
analysis, a short level branch and bound looks for a point of the box that misses a damping
or |s| goal (the grid screening can miss it), and a design the certificate already refused
(another rounding of the same gains) is not certified again. The reported numbers
are the certificate's, never the solver's.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from synth.analysis.analyze import analyze
from synth.analysis.certificate import IntervalCertificate, certify_interval
from synth.analysis.sampled_certificate import (
    SampledCertificate,
    SampledGoalAnalysis,
    SampledScope,
    _region,
    certify_sampled,
    max_stable_period,
    sample_equivalent_roots,
    sampled_goal_analysis,
    screen_sampled,
)
from synth.errors import GoalsNotMetError, ParameterError, SolverError
from synth.formulations.robust_nlp import NLPSolution
from synth.formulations.sampled_nlp import (
    SampledGoalSolution,
    SampledScenario,
    node_data,
    sampled_decay_nlp,
    sampled_goal_nlp,
)
from synth.model.parameters import GAIN_LIMIT, K_GAIN_LIMIT, Gains, Robot
from synth.model.sampled import sampled_order
from synth.problem import Problem
from synth.problem.honour import refuse_unhonoured
from synth.problem.lags import Lag
from synth.status import CONVERGED, SolverStats, SolverStatus
from synth.synthesis.exchange import (
    Candidate,
    Evaluation,
    Exchange,
    ExchangeRun,
    Point,
    merge_runs,
    multi_start,
    start_gains,
)
from synth.synthesis.global_search import (
    GlobalStart,
    SampledRootScreen,
    closed_forms,
    gains_from_log,
    global_start,
    log_gain_box,
)
from synth.synthesis.goals import Achievable
from synth.synthesis.nodes import StiffnessNodes
from synth.synthesis.result import SynthesisResult

__all__ = [
    "METHOD",
    "TABLES",
    "ContinuousDesign",
    "PeriodSweep",
    "continuous_design",
    "period_sweep",
    "synthesize_sampled",
]

METHOD = "sampled-nlp-exchange"
"""Name of the method, as reported in ``result.method``."""

TABLES: frozenset[str] = frozenset({"implementation", "foot", "goals", "uncertainty",
                                   "actuator", "sensor"})
"""Optional tables this method honours; it needs ``[implementation]``."""

_EXCHANGE_RTOL = 1e-6
_NODE_MERGE = 1e-3
_MAX_NODES = 10
_CERTIFIED = 3
"""Candidates certified with ball arithmetic, best screened first."""
_SCREEN_ITER = 40
"""Iteration cap of the first solve of every start after the first (at the first run's final
stiffness nodes): a start heading for a poor local optimum then costs a capped solve."""
_SAME_DESIGN = 1e-9
"""Largest relative gain difference of two candidates taken as the same design."""
_NEAR_DESIGN = 1e-6
"""Relative gain difference below which a candidate is not certified after a neighbour: its
decay rate differs by about as much, less than another certificate could gain."""


@dataclass(frozen=True, slots=True)
class ContinuousDesign:
    """The continuous-time design of a sampled-data problem, run at the problem's period.

    Parameters
    ----------
    gains : Gains
        Gains of :func:`synth.synthesize` on the problem without its ``[implementation]``.
    continuous_certificate : IntervalCertificate
        Their exact continuous-time certificate.
    sampled_certificate : SampledCertificate
        Their ball-arithmetic certificate at the problem's period and delay.
    """

    gains: Gains
    continuous_certificate: IntervalCertificate
    sampled_certificate: SampledCertificate

    @property
    def decay_rate(self) -> float:
        """Certified sampled-data decay rate of the continuous design, 1/s."""
        return self.sampled_certificate.decay_rate


def continuous_design(problem: Problem) -> ContinuousDesign:
    """Synthesize the continuous-time design of ``problem`` and certify it at its period.

    A synthesis, not an analysis: callers that show the comparison run it once per problem
    (:func:`synthesize_sampled` attaches it to its result).

    Parameters
    ----------
    problem : Problem
        A problem with an ``[implementation]`` table.

    Returns
    -------
    ContinuousDesign
        Gains and both certificates.

    Raises
    ------
    SolverError
        If the continuous synthesis fails.
    ParameterError
        If no continuous-time method honours the problem without its ``[implementation]``.
    """
    from synth.synthesis import synthesize

    if problem.implementation is None:
        raise ParameterError("continuous_design needs a problem with an [implementation] table.")
    result = synthesize(replace(problem, implementation=None))
    cert = result.analysis.certificate
    sampled = certify_sampled(SampledScope.from_problem(problem), result.gains,
                              tolerance=_box_tolerance(problem))
    return ContinuousDesign(gains=result.gains, continuous_certificate=cert,
                            sampled_certificate=sampled)


def _box_tolerance(problem: Problem) -> float:
    """The gain tolerance the decay certificate covers: ``[goals] gain_tolerance`` (0 with
    objective "tolerance", whose tolerance is the result)."""
    g = problem.goals
    return g.tolerance if g is not None and g.objective == "decay" else 0.0


@dataclass(frozen=True, slots=True)
class PeriodSweep:
    """Certified sampled-data decay rates against the control period.

    Parameters
    ----------
    periods : tuple of float
        Control periods, s.
    delay_ratio : float
        ``delay / period`` along the sweep.
    continuous : tuple of float
        Certified rate of the continuous design at each period, 1/s.
    sampled : tuple of float
        Certified rate of the sampled-data design synthesized for each period, 1/s (NaN where
        the synthesis found no stable gains).
    continuous_rate : float
        Continuous-time certified rate of the continuous design, 1/s.
    """

    periods: tuple[float, ...]
    delay_ratio: float
    continuous: tuple[float, ...]
    sampled: tuple[float, ...]
    continuous_rate: float

    def plot(self, ax: Any = None) -> Any:
        """Draw both curves against the period in ms.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on (a new figure if omitted).

        Returns
        -------
        matplotlib.axes.Axes
            The axes.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6.4, 4.0))
        ms = [1e3 * T for T in self.periods]
        ax.plot(ms, self.continuous, "o-", color="#1f77b4",
                label="continuous design, run at period T")
        ax.plot(ms, self.sampled, "s-", color="#d62728",
                label="sampled-data design for period T")
        ax.axhline(self.continuous_rate, color="#7f7f7f", ls="--", lw=1.0,
                   label=f"continuous-time certificate {self.continuous_rate:.4g} 1/s")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("control period T (ms)")
        ax.set_ylabel("certified decay rate (1/s)")
        ax.set_title(f"Decay rate against period (delay = {self.delay_ratio:.3g} T)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        return ax


def period_sweep(problem: Problem, periods: Any = None, *,
                 design: ContinuousDesign | None = None) -> PeriodSweep:
    """Certify the continuous design and synthesize a sampled-data design at each period.

    Parameters
    ----------
    problem : Problem
        A problem with an ``[implementation]`` table (its delay ratio is kept).
    periods : sequence of float, optional
        Periods, s (default: five from 1 ms to the continuous design's largest stable period).
    design : ContinuousDesign, optional
        The problem's continuous design, if already computed.

    Returns
    -------
    PeriodSweep
        Both curves, certified with ball arithmetic.
    """
    import math

    import numpy as np

    from synth.synthesis import synthesize

    imp = problem.implementation
    if imp is None:
        raise ParameterError("period_sweep needs a problem with an [implementation] table.")
    gains = (design or continuous_design(problem)).gains
    scope = SampledScope.from_problem(problem)
    t = _box_tolerance(problem)
    if periods is None:
        top = max_stable_period(scope, gains, None, imp.delay_ratio, tolerance=t).lower
        top = max(min(top, 0.1), 2e-3)
        periods = tuple(float(T) for T in np.geomspace(1e-3, 0.95 * top, 5))
    cont, samp = [], []
    for T in periods:
        at = imp.at_period(T)
        cont.append(certify_sampled(scope.at(at), gains, tolerance=t).decay_rate)
        try:
            samp.append(synthesize(replace(problem, implementation=at)).certified_decay_rate)
        except SolverError:
            samp.append(math.nan)
    return PeriodSweep(periods=tuple(periods), delay_ratio=imp.delay_ratio,
                       continuous=tuple(cont), sampled=tuple(samp),
                       continuous_rate=certify_interval(problem.robot, gains,
                                                        problem.interval).decay_rate)


class _SampledExchange(StiffnessNodes):
    def __init__(self, problem: Problem) -> None:
        super().__init__(problem, merge=_NODE_MERGE, max_nodes=_MAX_NODES)
        self.loop = problem.loop
        self.degree = self.loop.order + 1

    def solve(self, points: tuple[Point, ...], gains: Gains, a: float, *,
              max_iter: int | None = None) -> NLPSolution:
        p = self.problem
        cap = p.solver.max_iter if max_iter is None else min(max_iter, p.solver.max_iter)
        nlp = sampled_decay_nlp(len(points), degree=self.degree, max_iter=cap,
                                tol=p.solver.tol)
        nodes = tuple(pt[0] for pt in points)
        b = p.bounds
        x0 = nlp.start(self.loop, p.interval, p.implementation, nodes, gains, a)
        sol = nlp.solve(self.loop, p.interval, p.implementation, nodes, x0,
                        f1_range=(b.f1_min, b.f1_max), f2_range=(b.f2_min, b.f2_max),
                        k_range=(b.k_min, b.k_max))
        return sol if sol.gains is None else replace(sol, gains=b.clip(sol.gains))

    def evaluate(self, gains: Gains) -> Evaluation:
        p = self.problem
        rate, K = screen_sampled(self.loop, gains, p.interval, p.implementation)
        return Evaluation(rate, self.point(K), None)

    def screen(self, points: tuple[Point, ...], gains: Gains, a: float) -> NLPSolution:
        return self.solve(points, gains, a, max_iter=_SCREEN_ITER)

    def exchange(self, *, screen: bool = True) -> Exchange:
        return Exchange(
            initial_points=self.initial_points,
            solve=self.solve, evaluate=self.evaluate, add_point=self.add_point,
            start_rate=self.start_rate, tolerance=_EXCHANGE_RTOL * self.upper,
            rounds=self.problem.solver.exchange_rounds,
            screen=self.screen if screen else None,
        )


def _composed(problem: Problem) -> bool:
    """Whether the problem needs the composed method (goals, a box or a lag interval)."""
    return (problem.goals is not None or problem.uncertainty is not None
            or bool(problem.lag_ranges))


def synthesize_sampled(problem: Problem, *, strict: bool = True) -> SynthesisResult:
    """Maximise the certified sampled-data decay rate (or gain tolerance) at the problem's
    period and delay, with every goal, box and lag the problem states.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval, gain bounds, solver options and an ``[implementation]``
        table; optionally ``[goals]``, ``[uncertainty]``, ``[actuator]``, ``[sensor]``.
    strict : bool, optional
        Raise unless a solve converged (default). ``False`` also accepts gains from a solve
        that hit a limit.

    Returns
    -------
    SynthesisResult
        Gains with their ball-arithmetic certificate (``result.analysis.certificate``), the
        sampled-data analysis (``result.analysis.sampled``) and, with ``[goals]``, the goal
        certificates (``result.analysis.regions``).

    Raises
    ------
    ParameterError
        If the problem has no ``[implementation]`` or a table this method cannot honour.
    SolverError
        If no (converged, with ``strict``) solve gives certified gains (with ``[goals]``: gains
        that meet every goal; the message gives the best certified values found).
    """
    refuse_unhonoured(problem, TABLES, by="synthesize_sampled",
                      use="synth.synthesize(problem), which picks the method from the problem")
    if problem.implementation is None:
        raise ParameterError("synthesize_sampled needs an [implementation] table (period, "
                             "delay); use synth.synthesize for a continuous-time controller.")
    if _composed(problem):
        return _synthesize_composed(problem, strict=strict)
    return _synthesize_plain(problem, strict=strict)


def _synthesize_plain(problem: Problem, *, strict: bool) -> SynthesisResult:
    t0 = time.perf_counter()
    sx = _SampledExchange(problem)
    try:
        comparison: ContinuousDesign | None = continuous_design(problem)
    except (SolverError, ParameterError):  # no continuous design: the closed-form starts alone
        comparison = None
    design = None if comparison is None else comparison.gains
    starts = [*([design] if design is not None else []),
              *start_gains(problem.robot, problem.interval, problem.solver.starts)]
    run = multi_start(sx.exchange(), starts)

    def usable_of(r: ExchangeRun) -> list[Candidate]:
        pool = [c for c in r.candidates if problem.bounds.contains(c.gains)]
        return pool if not strict else [c for c in pool if c.solution.status in CONVERGED]

    usable = usable_of(run)

    if not usable and len(starts) > 1:
        # nothing converged: the other starts' full exchanges (their screening solves may
        # have stopped at the cap on the way to a converged design)
        more = multi_start(sx.exchange(screen=False), starts[1:])
        usable += usable_of(more)
        run = merge_runs(run, more)
    # the global phase: where it finds a markedly better basin than every start reached, the
    # exchange runs from its point too
    scope = SampledScope.from_problem(problem)
    glob = _global_start(problem, problem.robot, scope)
    found = max((c.evaluation.rate for c in usable), default=-math.inf)
    if _better_basin(sx.evaluate(glob.gains).rate, found, sx.upper):
        more = multi_start(sx.exchange(), [glob.gains])
        usable += usable_of(more)
        run = merge_runs(run, more)
    usable = sorted(usable, key=lambda c: c.evaluation.rate, reverse=True)
    # the continuous design itself is a candidate too: never return worse than it
    best: tuple[Candidate | None, SampledCertificate] | None = None
    imp = problem.implementation
    tried: list[Gains] = []
    for cand in usable[:_CERTIFIED]:
        if best is not None and (cand.evaluation.rate <= best[1].decay_rate
                                 or _same_design(cand.gains, tried, _NEAR_DESIGN)):
            continue  # it cannot beat the certified rate: screened below it, or a neighbour
        cert = certify_sampled(scope, cand.gains)
        tried.append(cand.gains)
        if best is None or cert.decay_rate > best[1].decay_rate:
            best = (cand, cert)
        if cert.decay_rate >= cand.evaluation.rate - 1e-5 * sx.upper:
            break
    if comparison is not None and (best is None or best[1].decay_rate <= 0.0):
        cert = comparison.sampled_certificate
        if cert.robustly_stable and (best is None or cert.decay_rate > best[1].decay_rate):
            best = (None, cert)
    if best is None or not best[1].robustly_stable:
        statuses = ", ".join(sorted(set(run.statuses))) or "failed"
        raise SolverError(
            f"sampled-data synthesis found no gains certified stable for {problem.name!r} at "
            f"{imp.describe()} (solver outcomes: {statuses}). Shorten the period or the delay, "
            "narrow the stiffness interval, or raise [solver] max_iter / starts.",
            status=SolverStatus.FAILED,
        )
    cand, cert = best
    analysis = analyze(problem, cert.gains, certificate=cert, regions=False)
    if cand is None:
        stats = SolverStats(status=SolverStatus.SOLVED, return_status="continuous design",
                            solves=run.solves, iterations=run.iterations,
                            wall_time=time.perf_counter() - t0)
        return SynthesisResult(problem=problem, gains=cert.gains, analysis=analysis,
                               method=METHOD, stats=stats, source="start",
                               continuous_design=comparison)
    stats = SolverStats(status=cand.solution.status, return_status=cand.solution.return_status,
                        solves=run.solves, iterations=run.iterations,
                        wall_time=time.perf_counter() - t0)
    return SynthesisResult(problem=problem, gains=cert.gains, analysis=analysis, method=METHOD,
                           stats=stats, source="nlp",
                           solver_decay_rate=cand.solution.decay_rate, points=cand.points,
                           sampled_decay_rate=cand.evaluation.rate,
                           continuous_design=comparison)


_BETTER_BASIN = 0.01
"""Relative lead of the global phase's screened rate over the best start's that makes it a
start of its own (below it, the starts already reached that basin)."""


def _global_start(problem: Problem, robot: Robot, scope: SampledScope, *,
                  tolerance: float = 0.0) -> GlobalStart:
    """The global phase (:mod:`synth.synthesis.global_search`) on the problem's scope, over
    the gain box of relative size ``tolerance``."""
    goals = problem.goals
    w0 = scope.loop.robot.foot_mode(problem.interval.K_min)
    box = log_gain_box(closed_forms(robot, problem.interval), bounds=problem.bounds)
    return global_start(SampledRootScreen(scope, tolerance=tolerance), box, w0=w0,
                        zeta=None if goals is None else goals.min_damping,
                        omega=None if goals is None else goals.max_frequency,
                        min_decay=None if goals is None else goals.min_decay)


def _same_design(gains: Gains, others: list[Gains], rtol: float = _SAME_DESIGN) -> bool:
    """Whether ``gains`` lie within ``rtol`` (relative, each gain) of one of ``others``."""
    g = np.array(gains.as_tuple())
    return any(float(np.max(np.abs(np.array(o.as_tuple()) / g - 1.0))) <= rtol
               for o in others)


def _better_basin(rate: float, best: float, scale: float) -> bool:
    """Whether a screened ``rate`` leads the best start's by more than :data:`_BETTER_BASIN`
    (relative; ``scale`` 1/s guards a best rate near 0)."""
    return rate > 0.0 and rate > best + _BETTER_BASIN * max(abs(best), 1e-3 * scale)


# --------------------------------------------------------------------------------------------
# Composed problems: goals, boxes and lag intervals
# --------------------------------------------------------------------------------------------


_MARGINS = (1e-4, 1e-3, 1e-2)
_ROUNDS = 8
_INTERIOR = 16
_GRID = 64
_COMPOSED_MAX_ITER = 150
_ENOUGH = 2
"""Starts that reach a converged, sampled-feasible design before the rest are skipped."""
_FEASIBLE_K = 8
"""K grid of the goal-feasible start search (gain-box corners and centre at each K)."""
_FEASIBLE_MARGIN = 0.05
"""Relative margin on each goal the feasible start search aims for."""
_FEASIBLE_EVALUATIONS = 150
_LEVEL_BUDGET = 200
"""Pieces of the level branch and bound that looks for a point missing a goal."""
_LEVEL_MISS = 1e-6
"""Relative miss of that point needed to skip the goal analysis (far above the error of
floating-point eigenvalues, even of nearly double roots, and far below the goal margins)."""


class _FeasibleFoundError(Exception):
    """Raised inside the feasible-start search at the first point that meets the goals."""


@dataclass(frozen=True, slots=True)
class _Targets:
    """What the composed NLP is asked for: the goals with a margin."""

    objective: str
    tolerance: float  # fixed gain tolerance (objective "decay")
    zeta: float | None
    omega: float | None
    min_decay: float | None


@dataclass(frozen=True, slots=True)
class _Screen:
    """Floating-point worst values over a grid of the box, with where they are."""

    rate: float
    rate_at: SampledScenario
    damping: float
    damping_at: SampledScenario
    modulus: float
    modulus_at: SampledScenario


class _Composed:
    """The composed sampled-data synthesis of one problem."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.scope = SampledScope.from_problem(problem)
        self.loop = self.scope.loop
        self.imp = problem.implementation
        goals = problem.goals
        self.objective = goals.objective if goals is not None else "decay"
        self.t_box = _box_tolerance(problem)
        self.zeta = None if goals is None else goals.min_damping
        self.omega = None if goals is None else goals.max_frequency
        self.min_decay = None if goals is None else goals.min_decay
        self.degree = sampled_order(self.loop, self.imp)
        iv = problem.interval
        self.w0 = self.loop.robot.foot_mode(iv.K_min)
        self.ks = self.w0 * self.w0 * self.loop.robot.J / (iv.K_min * self.loop.robot.J1)
        self.gain_box = self.objective == "tolerance" or self.t_box > 0.0
        self.data_cache: dict[Any, list[float]] = {}
        self.solves = 0
        self.iterations = 0
        self.statuses: list[str] = []
        self.rng = np.random.default_rng(0)
        self.start_cache: dict[tuple[Gains, float], Gains] = {}
        self.refused: list[Gains] = []  # certified gains that missed a goal
        # the box's worst-guess corner: every range at its top (largest Mgl, inertia, lags)
        self.worst_corner = tuple(sorted(self.scope.corner_coordinates()[-2].items())) \
            if self.scope.ranges else ()

    # scenarios --------------------------------------------------------------------------

    def initial(self) -> list[SampledScenario]:
        iv = self.problem.interval
        Ks = (iv.K_min,) if iv.nominal else (iv.K_min, iv.K_max)
        es = [(a, b, c) for a in (-1.0, 1.0) for b in (-1.0, 1.0) for c in (-1.0, 1.0)] \
            if self.gain_box else [(0.0, 0.0, 0.0)]
        return [SampledScenario(K, self.worst_corner, e) for K in Ks for e in es]

    def data(self, sc: SampledScenario) -> list[float]:
        key = sc.plant_key()
        got = self.data_cache.get(key)
        if got is None:
            got = node_data(self.loop, sc.K, self.imp, self.w0, self.ks,
                            coordinates=dict(sc.coordinates), poles_only=True)
            self.data_cache[key] = got
        return got

    # one solve --------------------------------------------------------------------------

    def solve(self, scenarios: list[SampledScenario], gains: Gains, a: float, t: float,
              tg: _Targets) -> Any:
        n = len(scenarios)
        slots = 1 << max(2, (n - 1).bit_length())
        opts = self.problem.solver
        nlp = sampled_goal_nlp(slots, self.degree, tg.zeta is not None, tg.omega is not None,
                               objective=tg.objective,
                               max_iter=min(opts.max_iter, _COMPOSED_MAX_ITER), tol=opts.tol)
        data = [self.data(sc) for sc in scenarios]
        es = [sc.e for sc in scenarios]
        p = nlp.parameters(self.loop, self.problem.interval, self.imp, data, es, zeta=tg.zeta,
                           omega=tg.omega)
        x0 = nlp.start(self.loop, self.problem.interval, self.imp, data, es, gains, a, t)
        b = self.problem.bounds
        tol_bounds = (0.0, 0.5) if tg.objective == "tolerance" else (tg.tolerance, tg.tolerance)
        sol = nlp.solve(self.loop, self.problem.interval, p, x0, tolerance=tol_bounds,
                        min_decay=tg.min_decay, f1_range=(b.f1_min, b.f1_max),
                        f2_range=(b.f2_min, b.f2_max), k_range=(b.k_min, b.k_max))
        self.solves += 1
        self.iterations += max(sol.iterations, 0)
        self.statuses.append(sol.status.value)
        if sol.gains is not None:
            sol = replace(sol, gains=b.clip(sol.gains))
        return sol

    # screening --------------------------------------------------------------------------

    def screen(self, gains: Gains, t: float) -> _Screen:
        pts, roots = sample_equivalent_roots(self.scope, gains, tolerance=t, points=_GRID,
                                             interior=_INTERIOR if t > 0 else 0,
                                             seed=int(self.rng.integers(1 << 30)))
        rates = -np.max(roots.real, axis=1)
        fin = np.isfinite(roots.real)
        mod = np.abs(roots)
        damp_all = np.where(fin & (mod > 0), -roots.real / np.where(mod > 0, mod, 1.0), 1.0)
        damp = np.min(damp_all, axis=1)
        mods = np.max(np.where(fin, mod, np.inf), axis=1)
        ir, iz, im = int(np.argmin(rates)), int(np.argmin(damp)), int(np.argmax(mods))
        g0 = gains.as_tuple()

        def scenario(i: int) -> SampledScenario:
            row = pts[i]
            e = tuple(0.0 if t == 0 else float(np.clip((row[n] / g - 1.0) / t, -1.0, 1.0))
                      for n, g in zip(("f1", "f2", "k"), g0, strict=True))
            coords = tuple(sorted((n, float(v)) for n, v in row.items()
                                  if n not in ("K", "f1", "f2", "k")))
            return SampledScenario(float(row["K"]), coords, e)  # type: ignore[arg-type]

        return _Screen(float(rates[ir]), scenario(ir), float(damp[iz]), scenario(iz),
                       float(mods[im]), scenario(im))

    def feasible(self, sc: _Screen) -> bool:
        ok = sc.rate > 0.0
        if self.zeta is not None:
            ok = ok and sc.damping >= self.zeta
        if self.omega is not None:
            ok = ok and sc.modulus <= self.omega
        if self.min_decay is not None:
            ok = ok and sc.rate >= self.min_decay
        return ok

    # the exchange -----------------------------------------------------------------------

    def exchange(self, start: Gains, tg: _Targets) -> tuple[Any, list[SampledScenario]] | None:
        scenarios = self.initial()
        t = tg.tolerance if tg.objective == "decay" else 0.01
        sc0 = self.screen(start, tg.tolerance)
        a = sc0.rate - 0.05 * abs(sc0.rate) - 1e-9 * self.w0
        if tg.min_decay is not None:
            a = max(a, tg.min_decay)
        gains = start
        best = None
        for _ in range(_ROUNDS):
            sol = self.solve(scenarios, gains, a, t, tg)
            if sol.gains is None or sol.status not in CONVERGED:
                break  # a solve that hit its limit has usually run off: the next start
            t_sol = sol.tolerance if tg.objective == "tolerance" else tg.tolerance
            sc = self.screen(sol.gains, t_sol)
            best = (sol, list(scenarios), sc)
            new = []
            slack = 1e-9 * max(1.0, abs(sol.decay_rate))
            if sc.rate < sol.decay_rate - max(slack, _EXCHANGE_RTOL * self.w0):
                new.append(sc.rate_at)
            if tg.zeta is not None and sc.damping < tg.zeta - 1e-9:
                new.append(sc.damping_at)
            if tg.omega is not None and sc.modulus > tg.omega * (1 + 1e-9):
                new.append(sc.modulus_at)
            new = [x for x in dict.fromkeys(new) if x not in scenarios]
            if not new:
                break
            scenarios = [*scenarios, *new]
            gains, a, t = sol.gains, min(sol.decay_rate, sc.rate), t_sol
            if tg.min_decay is not None:
                a = max(a, tg.min_decay)
        return None if best is None else (best[0], best[1])

    def targets(self, margin: float) -> _Targets:
        return _Targets(
            objective=self.objective, tolerance=self.t_box,
            zeta=None if self.zeta is None else min(self.zeta + margin * max(self.zeta, 0.05),
                                                    0.999),
            omega=None if self.omega is None else self.omega * (1 - margin),
            min_decay=None if self.min_decay is None else self.min_decay * (1 + margin))

    # a goal-feasible start ----------------------------------------------------------------

    def goal_shortfall(self, rate: float, damping: float, modulus: float, *,
                       extra: float = 0.0) -> float:
        """How far sampled values miss the goals (0: met, with the relative ``extra``)."""
        short = 0.0
        if self.zeta is not None:
            short += max(0.0, self.zeta * (1.0 + extra) - damping)
        if self.omega is not None:
            short += max(0.0, modulus / (self.omega * (1.0 - extra)) - 1.0)
        if self.min_decay is not None:
            short += max(0.0, self.min_decay * (1.0 + extra) - rate) / self.w0
        if rate <= 0.0:
            short += 1.0 - rate / self.w0
        return short

    def feasible_start(self, start: Gains, t: float) -> Gains:
        """A start that meets the goals on a coarse sampled grid, found from ``start`` by a
        short Nelder-Mead on the goal shortfall (log-gains; it stops at the first point that
        meets every goal with a 5 % margin). The goal NLP run from a start that misses a goal
        by far tends to run off to huge gains; from such a point it converges in a few
        iterations. ``start`` itself where it already meets the goals, where the problem has
        no goal beyond stability, or where the search does not improve on it."""
        if self.zeta is None and self.omega is None and self.min_decay is None:
            return start
        got = self.start_cache.get((start, t))
        if got is not None:
            return got
        from scipy.optimize import minimize

        def value(x: np.ndarray) -> float:
            decay, zeta, omega = _sampled_measures(self.scope, np.exp(x), t, _FEASIBLE_K)
            return self.goal_shortfall(decay, zeta, omega, extra=_FEASIBLE_MARGIN)

        x0 = np.log(start.as_tuple())
        first = value(x0)
        best: list[Any] = [first, start]
        if first > 0.0:
            def short(x: np.ndarray) -> float:
                val = value(x)
                if val < best[0]:
                    best[0], best[1] = val, Gains(*(float(v) for v in np.exp(x)))
                if val == 0.0:
                    raise _FeasibleFoundError
                return val

            simplex = np.vstack([x0, *(x0 + 0.1 * e for e in np.eye(3))])
            with contextlib.suppress(_FeasibleFoundError):
                minimize(short, x0, method="Nelder-Mead",
                         options={"initial_simplex": simplex,
                                  "maxfev": _FEASIBLE_EVALUATIONS, "xatol": 1e-6,
                                  "fatol": 1e-12})
        out = self.problem.bounds.clip(best[1]) if best[0] < first else start
        self.start_cache[(start, t)] = out
        return out

    # certification ----------------------------------------------------------------------

    def misses_a_level(self, gains: Gains) -> bool:
        """Whether a floating-point point of the box misses the damping or |s| goal, found by
        the level branch and bound of the certificate (which samples where the bound is
        weakest, so it finds the worst points that the grid screening misses): at such gains
        the full goal analysis cannot hold, and its damping branch and bound to 1e-5 (the
        costly step) is skipped. False where undecided within a short budget, or with
        objective "tolerance" (the gain box is then the result)."""
        if self.objective == "tolerance":
            return False
        for which, level in (("damping", self.zeta), ("frequency", self.omega)):
            if level is None:
                continue
            res = _region(self.scope, gains, self.t_box, which, tol=0.0,
                          budget=_LEVEL_BUDGET, level=level)
            miss = (res.sampled < level * (1.0 - _LEVEL_MISS) if which == "damping"
                    else res.sampled > level * (1.0 + _LEVEL_MISS))
            if res.decided is False and miss:
                return True
        return False

    def refused_before(self, gains: Gains) -> bool:
        """Whether gains within 1e-9 relative (each gain) of ``gains`` were certified and
        missed a goal: the goals' verdict is that of the same design, so the certificate,
        the costly step, is not run again."""
        return _same_design(gains, self.refused)

    def certify(self, gains: Gains, *, budget: int | None = None) -> SampledGoalAnalysis:
        kw = {} if budget is None else {"budget": budget}
        return sampled_goal_analysis(self.problem, gains, scope=self.scope, **kw)


def _sampled_measures(scope: SampledScope, gains: Any, tolerance: float,
                      points: int) -> tuple[float, float, float]:
    """Sampled (not certified) worst decay rate (1/s), damping ratio and largest |s| (rad/s)
    of the equivalent roots over the scope's sample, for gains ``(f1, f2, k)``; gains outside
    what synth accepts (a derivative-free search in log-gains can run off there) score as
    unstable."""
    v = [float(x) for x in gains]
    if not all(math.isfinite(x) for x in v) or max(abs(v[0]), abs(v[1])) > GAIN_LIMIT \
            or abs(v[2]) > K_GAIN_LIMIT:
        return -math.inf, -1.0, math.inf
    g = Gains(*v)
    _, r = sample_equivalent_roots(scope, g, tolerance=tolerance, points=points)
    fin = np.isfinite(r.real)
    mod = np.abs(r)
    with np.errstate(all="ignore"):
        z = np.where(fin & (mod > 0), -r.real / np.where(mod > 0, mod, 1.0), 1.0)
    return (float(np.min(-np.max(r.real, axis=1))), float(np.min(z)),
            float(np.max(np.where(fin, mod, np.inf))))


def _worst_robot(scope: SampledScope) -> Robot:
    """The box's heaviest, largest-inertia robot (the scope's robot without a box)."""
    if not scope.ranges:
        return scope.robot
    top = {name: scope.parameter_range(name)[1] for name in ("M", "g", "l", "J1", "J2")}
    return Robot(**top)


def _composed_starts(problem: Problem, scope: SampledScope) -> list[Gains]:
    """Closed-form starts of the box's heaviest, largest-inertia robot."""
    return start_gains(_worst_robot(scope), problem.interval, problem.solver.starts)


def _start_score(cx: _Composed, sc: _Screen) -> tuple[float, float]:
    """Order of the starts: goal shortfall first (smaller is better), then decay rate."""
    short = 0.0
    if cx.zeta is not None:
        short += max(0.0, cx.zeta - sc.damping)
    if cx.omega is not None:
        short += max(0.0, sc.modulus / cx.omega - 1.0)
    if sc.rate <= 0:
        short += 1.0 + abs(sc.rate) / cx.w0
    return (short, -sc.rate)


def _plain_sampled_start(problem: Problem, cx: _Composed) -> Gains | None:
    """Gains of the plain sampled-data NLP (no goals, no box: the loop at the box's worst-guess
    robot and the lags' middles), run from the closed-form starts; None if none converges to a
    sampled-stable design. A start for the composed search where every closed-form start is
    sampled-unstable (long periods and delays, slow lags: the continuous optima are then far
    outside the stable set, and the goal NLP and Nelder-Mead do not find their way back)."""
    lags = {}
    for table in ("actuator", "sensor"):
        lag = getattr(problem, table)
        if lag is not None:
            lags[table] = Lag(lag.nominal, table=table)
    nominal = replace(problem, robot=_worst_robot(cx.scope), goals=None, uncertainty=None,
                      **lags)
    sx = _SampledExchange(nominal)
    run = multi_start(sx.exchange(), _composed_starts(problem, cx.scope))
    cx.solves += run.solves
    cx.iterations += run.iterations
    cx.statuses += list(run.statuses)
    usable = [c for c in run.candidates if c.solution.status in CONVERGED
              and problem.bounds.contains(c.gains) and c.evaluation.rate > 0.0]
    best = max(usable, key=lambda c: c.evaluation.rate, default=None)
    return None if best is None else best.gains


def _composed_search(problem: Problem, cx: _Composed, starts: list[Gains], t_start: float, *,
                     strict: bool) -> tuple[Any, list[Any], list[Gains]]:
    """Solve from the starts in order of promise at the first margin; escalate the margin.
    Returns the winner (candidate and its goal analysis, or None), the candidates that did not
    certify, and the starts the last margin ran from."""
    cands: list[tuple[float, Any, list[SampledScenario], float]] = []
    winner = None
    for margin in _MARGINS:
        tg = cx.targets(margin)
        found = []
        for start in starts:
            out = cx.exchange(cx.feasible_start(start, t_start), tg)
            if out is None:
                continue
            sol, scen = out
            if strict and sol.status not in CONVERGED:
                continue
            if not problem.bounds.contains(sol.gains):
                continue
            t_sol = sol.tolerance if cx.objective == "tolerance" else cx.t_box
            sc = cx.screen(sol.gains, t_sol)
            score = t_sol if cx.objective == "tolerance" else sc.rate
            ok = cx.feasible(sc)
            found.append((score if ok else -math.inf, sol, scen, sc.rate))
            if sum(1 for f in found if f[0] > -math.inf) >= _ENOUGH:
                break
        found.sort(key=lambda c: c[0], reverse=True)
        for cand in found[:_CERTIFIED]:
            if cand[0] == -math.inf:
                break
            if cx.refused_before(cand[1].gains):
                continue  # the same design as one the certificate refused (another rounding)
            if cx.misses_a_level(cand[1].gains):
                cx.refused.append(cand[1].gains)
                cands.append(cand)
                continue
            ga = cx.certify(cand[1].gains)
            if ga.holds:
                winner = (cand, ga)
                break
            cx.refused.append(cand[1].gains)
            cands.append(cand)
        if winner is not None:
            break
        cands += [c for c in found if c[0] == -math.inf]
        if not any(c[0] > -math.inf for c in found):
            break  # nothing even sampled-feasible: larger margins cannot help
        starts = [c[1].gains for c in found[:2]]
    return winner, cands, starts


def _synthesize_composed(problem: Problem, *, strict: bool) -> SynthesisResult:
    t0 = time.perf_counter()
    cx = _Composed(problem)
    comparison: ContinuousDesign | None = None  # (synthesize it with continuous_design)
    starts = _composed_starts(problem, cx.scope)
    t_start = cx.t_box if cx.objective == "decay" else 0.01
    screens = [cx.screen(g, t_start) for g in starts]
    order = sorted(range(len(starts)), key=lambda i: _start_score(cx, screens[i]))
    starts = [starts[i] for i in order]
    plain_tried = False
    if all(sc.rate <= 0.0 for sc in screens):
        # no closed-form start is even sampled-stable: the plain sampled design first
        plain_tried = True
        plain = _plain_sampled_start(problem, cx)
        starts = [plain, *starts] if plain is not None else starts
    winner, cands, starts = _composed_search(problem, cx, starts, t_start, strict=strict)
    if cx.objective == "decay":
        winner, more, last = _from_global(problem, cx, winner, t_start, strict=strict)
        cands += more
        starts = [*last, *starts]
    if winner is None and not plain_tried:
        # escalate before any failure: the plain sampled design as one more start
        plain = _plain_sampled_start(problem, cx)
        if plain is not None:
            winner, more, last = _composed_search(problem, cx, [plain], t_start, strict=strict)
            cands += more
            starts = [*last, *starts]
    achievable: list[tuple[str, Gains, SampledGoalAnalysis]] = []
    if winner is None:
        # the best achievable value of each failing goal (the answer to report if nothing
        # holds); a design that reaches every goal starts the NLP once more, and is the
        # answer if that does not improve on it
        achievable = _composed_achievable(cx, cands, starts)
        for _, g, ga in achievable:
            if not ga.holds:
                continue
            winner = ((ga.decay.value, SampledGoalSolution(
                g, ga.decay.value, cx.t_box, SolverStatus.SOLVED, "best achievable", 0), [],
                ga.decay.value), ga)
            out = cx.exchange(g, cx.targets(_MARGINS[-1]))
            if out is not None and out[0].status in CONVERGED and problem.bounds.contains(
                    out[0].gains):
                ga2 = cx.certify(out[0].gains)
                if ga2.holds and ga2.decay.value > ga.decay.value:
                    winner = ((ga2.decay.value, out[0], out[1], ga2.decay.value), ga2)
            break
    stats_kw = dict(solves=cx.solves, iterations=cx.iterations,
                    wall_time=time.perf_counter() - t0)
    if winner is None:
        raise _composed_failure(problem, cx, statuses=cx.statuses, achievable=achievable)
    (_score, sol, scen, srate), ga = winner
    cert = ga.certificate
    analysis = analyze(problem, sol.gains, certificate=cert, regions=ga)
    stats = SolverStats(status=sol.status, return_status=sol.return_status, **stats_kw)
    points = tuple((sc.K, *(v for _, v in sc.coordinates), *sc.e) for sc in scen)
    return SynthesisResult(problem=problem, gains=sol.gains, analysis=analysis, method=METHOD,
                           stats=stats,
                           source={"best achievable": "best-achievable",
                                   "global phase": "global"}.get(sol.return_status, "nlp"),
                           solver_decay_rate=sol.decay_rate, points=points,
                           sampled_decay_rate=srate, continuous_design=comparison)


def _from_global(problem: Problem, cx: _Composed, winner: Any, t_start: float, *,
                 strict: bool) -> tuple[Any, list[Any], list[Gains]]:
    """The composed search once more, from the global phase's point, where nothing was
    certified or where that point's screened decay rate leads the winner's certified rate by
    more than :data:`_BETTER_BASIN` with every goal met on the screen (and the point itself
    certified where the search from it ends lower than it screens); the better certified
    design wins. Returns the winner, the new candidates that did not certify and the last
    starts."""
    glob = _global_start(problem, _worst_robot(cx.scope), cx.scope, tolerance=cx.t_box)
    sc = cx.screen(glob.gains, t_start)
    # against the winner's certified rate: where its certificate falls short of its screen
    # (bench s093: 2.6926 certified, 2.7475 screened), a point that screens above it may prove
    # more
    if winner is not None and not (cx.feasible(sc)
                                   and _better_basin(sc.rate, winner[1].decay.value, cx.w0)):
        return winner, [], []
    found, more, last = _composed_search(problem, cx, [glob.gains], t_start, strict=strict)
    if (cx.feasible(sc) and (found is None or _better_basin(sc.rate, found[1].decay.value,
                                                            cx.w0))
            and problem.bounds.contains(glob.gains) and not cx.refused_before(glob.gains)):
        # the NLP from the global point ended lower than the point itself screens (bench
        # s073: 0.124 1/s from a point that screens 0.182): the point is a candidate too
        ga = cx.certify(glob.gains)
        if ga.holds and (found is None or ga.decay.value > found[1].decay.value):
            sol = SampledGoalSolution(glob.gains, ga.decay.value, cx.t_box, SolverStatus.SOLVED,
                                      "global phase", 0)
            found = ((ga.decay.value, sol, [], sc.rate), ga)
        elif not ga.holds:
            cx.refused.append(glob.gains)
    if found is not None and (winner is None or found[1].decay.value > winner[1].decay.value):
        return found, more, last
    return winner, more, last


_ACHIEVE_K = 32
_ACHIEVE_BUDGET = 500
_ACHIEVE_EVALUATIONS = 300


def _achievable(cx: _Composed, seeds: list[Gains], goal: str) -> Gains:
    """Gains that maximise one goal's sampled value with the other goals as penalties
    (Nelder-Mead on the log-gains over the box grid): the best achievable, to certify."""
    from scipy.optimize import minimize

    t = cx.t_box

    def measures(x: np.ndarray) -> tuple[float, float, float]:
        return _sampled_measures(cx.scope, np.exp(x), t, _ACHIEVE_K)

    def objective(x: np.ndarray) -> float:
        rate, z, w = measures(x)
        if rate <= 0:
            return 10.0 - rate / cx.w0
        pen = 0.0
        if goal != "min_damping" and cx.zeta is not None:
            pen += 10.0 * max(0.0, cx.zeta - z)
        if goal != "max_frequency" and cx.omega is not None:
            pen += 10.0 * max(0.0, w / cx.omega - 1.0)
        value = {"min_damping": z, "max_frequency": -w / (cx.omega or 1.0),
                 "min_decay": rate / cx.w0}[goal]
        return -value + pen

    ranked = sorted(seeds, key=lambda g: objective(np.log(g.as_tuple())))
    best_x, best_f = None, math.inf
    for seed in ranked[:2]:
        x0 = np.log(seed.as_tuple())
        simplex = np.vstack([x0, *(x0 + 0.1 * e for e in np.eye(3))])
        res = minimize(objective, x0, method="Nelder-Mead",
                       options={"initial_simplex": simplex,
                                "maxfev": _ACHIEVE_EVALUATIONS // 2, "xatol": 1e-7,
                                "fatol": 1e-10})
        if res.fun < best_f:
            best_x, best_f = res.x, res.fun
    return cx.problem.bounds.clip(gains_from_log(best_x))


def _composed_achievable(cx: _Composed, cands: list[Any], starts: list[Gains]
                         ) -> list[tuple[str, Gains, SampledGoalAnalysis]]:
    """For each failing goal: gains that maximise it with the other goals held, certified
    (a short ball budget first; the full certificate where the short one misses the goal but
    the sampled value reaches it)."""
    seeds = [*starts, *(c[1].gains for c in cands if c[1].gains is not None)]
    if not seeds:
        return []
    screens = [cx.screen(g, cx.t_box) for g in seeds]
    failing = []
    if cx.zeta is not None and max(sc.damping for sc in screens) < cx.zeta:
        failing.append("min_damping")
    if cx.omega is not None and min(sc.modulus for sc in screens) > cx.omega:
        failing.append("max_frequency")
    if cx.min_decay is not None and max(sc.rate for sc in screens) < cx.min_decay:
        failing.append("min_decay")
    if not failing:  # each goal alone is met somewhere: report the one that fails most often
        failing = ["min_damping"] if cx.zeta is not None else (
            ["max_frequency"] if cx.omega is not None else ["min_decay"])
    out = []
    for goal in failing[:2]:
        g = _achievable(cx, seeds, goal)
        ga = cx.certify(g, budget=_ACHIEVE_BUDGET)
        if not ga.holds and cx.feasible(cx.screen(g, cx.t_box)):
            ga = cx.certify(g)
        out.append((goal, g, ga))
    return out


def _composed_failure(problem: Problem, cx: _Composed, *, statuses: Any,
                      achievable: list[tuple[str, Gains, SampledGoalAnalysis]]
                      ) -> GoalsNotMetError:
    names = {"min_damping": "damping", "max_frequency": "|s| (rad/s)",
             "min_decay": "decay rate (1/s)"}
    required = {"min_damping": cx.zeta, "max_frequency": cx.omega,
                "min_decay": cx.min_decay}
    parts, records = [], []
    for goal, g, ga in achievable:
        value = {"min_damping": ga.damping.value, "max_frequency": ga.frequency.value,
                 "min_decay": ga.decay.value}[goal]
        decay = ga.decay.value if ga.decay.value is not None and ga.decay.value > 0 else None
        where = f"gain tolerance {cx.t_box:g}, " if cx.t_box else ""
        held = "the other goals held as penalties"
        records.append(Achievable(goal=goal, required=float(required[goal] or 0.0),
                                  value=value if decay is not None else None,
                                  decay_rate=decay, gains=g if decay is not None else None,
                                  held=held))
        if decay is None:
            parts.append(f"no robustly stable design found while maximising the {names[goal]}")
            continue
        parts.append(
            f"best certified {names[goal]} synth reached ({where}{held}): {value!r}, "
            f"certified decay rate {decay!r} 1/s there, with gains (f1, f2, k) = "
            f"{g.as_tuple()!r}")
    best = (" " + "; ".join(parts) + ".") if parts else ""
    outcomes = ", ".join(sorted(set(statuses))) or "failed"
    return GoalsNotMetError(
        f"sampled-data synthesis found no gains that meet every goal of {problem.name!r} over "
        f"{cx.scope.describe()} (solver outcomes: {outcomes}).{best} Relax the failing goal "
        "to what is achievable, shorten the period, the delay or the lags, or raise [solver] "
        "max_iter / starts.", achievable=tuple(records), status=SolverStatus.FAILED)
