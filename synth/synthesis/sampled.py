"""Synthesis for a sampled-data implementation: a given control period and computation delay.

The method starts from the continuous-time design of the problem (and the usual closed-form
starts), solves the sampled-data NLP (:mod:`synth.formulations.sampled_nlp`) at stiffness nodes
``K_min`` and ``K_max``, and runs the multi-start exchange loop (:mod:`synth.synthesis.
exchange`): a floating-point screening over the interval names the worst stiffness, which joins
the nodes while the NLP's value exceeds it. The best candidates are then certified with ball
arithmetic (:func:`synth.analysis.sampled_certificate.certify_sampled`); the result reports only
that certificate.

Combination with other tables: ``[foot]`` (validation only) is honoured; ``[uncertainty]`` and
``[goals]`` are refused by :data:`TABLES` (the dispatcher says so): the ball-arithmetic
certificate covers the K interval of one robot, not a box of robot parameters or design goals.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

from synth.analysis.analyze import analyze
from synth.analysis.certificate import IntervalCertificate, certify_interval
from synth.analysis.sampled_certificate import (
    SampledCertificate,
    certify_sampled,
    max_stable_period,
    screen_sampled,
)
from synth.errors import ParameterError, SolverError
from synth.formulations.robust_nlp import NLPSolution
from synth.formulations.sampled_nlp import sampled_decay_nlp
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.problem.honour import refuse_unhonoured
from synth.status import CONVERGED, SolverStats, SolverStatus
from synth.synthesis.exchange import (
    Candidate,
    Evaluation,
    Exchange,
    Point,
    multi_start,
    start_gains,
)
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

TABLES: frozenset[str] = frozenset({"implementation", "foot"})
"""Optional tables this method honours; it needs ``[implementation]``."""

_EXCHANGE_RTOL = 1e-6
_NODE_MERGE = 1e-3
_MAX_NODES = 10
_CERTIFIED = 3
"""Candidates certified with ball arithmetic, best screened first."""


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
    """
    from synth.synthesis import synthesize

    if problem.implementation is None:
        raise ParameterError("continuous_design needs a problem with an [implementation] table.")
    result = synthesize(replace(problem, implementation=None))
    cert = result.analysis.certificate
    sampled = certify_sampled(problem.robot, result.gains, problem.interval,
                              problem.implementation)
    return ContinuousDesign(gains=result.gains, continuous_certificate=cert,
                            sampled_certificate=sampled)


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
    if periods is None:
        top = max_stable_period(problem.robot, gains, problem.interval, imp.delay_ratio).lower
        top = max(min(top, 0.1), 2e-3)
        periods = tuple(float(T) for T in np.geomspace(1e-3, 0.95 * top, 5))
    cont, samp = [], []
    for T in periods:
        at = imp.at_period(T)
        cont.append(certify_sampled(problem.robot, gains, problem.interval, at).decay_rate)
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

    def solve(self, points: tuple[Point, ...], gains: Gains, a: float) -> NLPSolution:
        p = self.problem
        nlp = sampled_decay_nlp(len(points), max_iter=p.solver.max_iter, tol=p.solver.tol)
        nodes = tuple(pt[0] for pt in points)
        b = p.bounds
        x0 = nlp.start(p.robot, p.interval, p.implementation, nodes, gains, a)
        sol = nlp.solve(p.robot, p.interval, p.implementation, nodes, x0,
                        f1_range=(b.f1_min, b.f1_max), f2_range=(b.f2_min, b.f2_max),
                        k_range=(b.k_min, b.k_max))
        return sol if sol.gains is None else replace(sol, gains=b.clip(sol.gains))

    def evaluate(self, gains: Gains) -> Evaluation:
        p = self.problem
        rate, K = screen_sampled(p.robot, gains, p.interval, p.implementation)
        return Evaluation(rate, self.point(K), None)

    def exchange(self) -> Exchange:
        return Exchange(
            initial_points=self.initial_points,
            solve=self.solve, evaluate=self.evaluate, add_point=self.add_point,
            start_rate=self.start_rate, tolerance=_EXCHANGE_RTOL * self.upper,
            rounds=self.problem.solver.exchange_rounds,
        )


def synthesize_sampled(problem: Problem, *, strict: bool = True) -> SynthesisResult:
    """Maximise the certified sampled-data decay rate at the problem's period and delay.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval, gain bounds, solver options and an ``[implementation]``
        table; no ``[uncertainty]`` or ``[goals]``.
    strict : bool, optional
        Raise unless a solve converged (default). ``False`` also accepts gains from a solve
        that hit a limit.

    Returns
    -------
    SynthesisResult
        Gains with their ball-arithmetic certificate (``result.analysis.certificate``) and the
        sampled-data analysis (``result.analysis.sampled``).

    Raises
    ------
    ParameterError
        If the problem has no ``[implementation]`` or a table this method cannot honour.
    SolverError
        If no (converged, with ``strict``) solve gives certified stabilising gains.
    """
    refuse_unhonoured(problem, TABLES, by="synthesize_sampled",
                      use="synth.synthesize(problem), which picks the method from the problem")
    if problem.implementation is None:
        raise ParameterError("synthesize_sampled needs an [implementation] table (period, "
                             "delay); use synth.synthesize for a continuous-time controller.")
    t0 = time.perf_counter()
    sx = _SampledExchange(problem)
    try:
        comparison: ContinuousDesign | None = continuous_design(problem)
    except SolverError:  # no continuous design: the closed-form starts alone
        comparison = None
    design = None if comparison is None else comparison.gains
    starts = [*([design] if design is not None else []),
              *start_gains(problem.robot, problem.interval, problem.solver.starts)]
    run = multi_start(sx.exchange(), starts)
    pool = [c for c in run.candidates if problem.bounds.contains(c.gains)]
    usable = pool if not strict else [c for c in pool if c.solution.status in CONVERGED]
    usable = sorted(usable, key=lambda c: c.evaluation.rate, reverse=True)
    # the continuous design itself is a candidate too: never return worse than it
    best: tuple[Candidate | None, SampledCertificate] | None = None
    r, iv, imp = problem.robot, problem.interval, problem.implementation
    for cand in usable[:_CERTIFIED]:
        cert = certify_sampled(r, cand.gains, iv, imp)
        if best is None or cert.decay_rate > best[1].decay_rate:
            best = (cand, cert)
        if cert.decay_rate >= cand.evaluation.rate - 1e-5 * sx.upper:
            break
    if comparison is not None and (best is None or best[1].decay_rate <= 0.0):
        cert = comparison.sampled_certificate
        if cert.stable and (best is None or cert.decay_rate > best[1].decay_rate):
            best = (None, cert)
    if best is None or not best[1].stable:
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
