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
from dataclasses import replace

from synth.analysis.analyze import analyze
from synth.analysis.sampled_certificate import (
    SampledCertificate,
    certify_sampled,
    continuous_design,
    screen_sampled,
)
from synth.errors import SolverError
from synth.formulations.robust_nlp import NLPSolution
from synth.formulations.sampled_nlp import sampled_decay_nlp
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.status import CONVERGED, SolverStats, SolverStatus
from synth.synthesis.exchange import (
    Candidate,
    Evaluation,
    Exchange,
    Point,
    multi_start,
    start_gains,
)
from synth.synthesis.interval import StiffnessNodes, refuse_tables
from synth.synthesis.result import SynthesisResult

__all__ = ["METHOD", "TABLES", "synthesize_sampled"]

METHOD = "sampled-nlp-exchange"
"""Name of the method, as reported in ``result.method``."""

TABLES: frozenset[str] = frozenset({"implementation", "foot"})
"""Optional tables this method honours; it needs ``[implementation]``."""

_EXCHANGE_RTOL = 1e-6
_NODE_MERGE = 1e-3
_MAX_NODES = 10
_CERTIFIED = 3
"""Candidates certified with ball arithmetic, best screened first."""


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
    refuse_tables(problem, TABLES, "synthesize_sampled",
                  "synth.synthesize(problem), which picks the method from the problem")
    if problem.implementation is None:
        from synth.errors import ParameterError

        raise ParameterError("synthesize_sampled needs an [implementation] table (period, "
                             "delay); use synth.synthesize for a continuous-time controller.")
    t0 = time.perf_counter()
    sx = _SampledExchange(problem)
    try:
        design: Gains | None = continuous_design(problem)
    except SolverError:  # no continuous design: the closed-form starts alone
        design = None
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
    if design is not None and (best is None or best[1].decay_rate <= 0.0):
        cert = certify_sampled(r, design, iv, imp)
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
    analysis = analyze(problem, cert.gains, certificate=cert)
    if cand is None:
        stats = SolverStats(status=SolverStatus.SOLVED, return_status="continuous design",
                            solves=run.solves, iterations=run.iterations,
                            wall_time=time.perf_counter() - t0)
        return SynthesisResult(problem=problem, gains=cert.gains, analysis=analysis,
                               method=METHOD, stats=stats, source="start")
    stats = SolverStats(status=cand.solution.status, return_status=cand.solution.return_status,
                        solves=run.solves, iterations=run.iterations,
                        wall_time=time.perf_counter() - t0)
    return SynthesisResult(problem=problem, gains=cert.gains, analysis=analysis, method=METHOD,
                           stats=stats, source="nlp",
                           solver_decay_rate=cand.solution.decay_rate, points=cand.points,
                           sampled_decay_rate=cand.evaluation.rate)
