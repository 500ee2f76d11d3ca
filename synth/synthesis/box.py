"""Robust synthesis over a box of uncertain parameters: scenario NLP, exchange loop, convex proof.

1. Scenarios start as the vertices of the box in the coordinates ``(K, Mgl, J1, J2)`` that vary.
2. The NLP (:mod:`synth.formulations.robust_nlp`) maximises the decay rate at the scenarios,
   from closed-form starts (the single-K optima of the heaviest, largest-inertia robot in the
   box; :func:`synth.synthesis.exchange.start_gains`).
3. Each solution is searched for its worst point (vertices, centre, random points, then a
   bounded Nelder-Mead polish, :func:`synth.analysis.box_sampling.worst_point_search`). If the
   worst point's decay rate is below the NLP's value, that point becomes a scenario and the NLP
   is solved again (the shared exchange loop, :mod:`synth.synthesis.exchange`).
4. The best gains (by sampled worst case) are certified by the box certificate
   (:mod:`synth.analysis.box_certificate`).
5. Proof search: where that proof leaves more than :data:`PROOF_GAP` of the sampled worst case
   on the table, a few equivalent gains (the other distinct candidates, and the best gains
   rounded to 12, 10 and 8 significant digits, which move the sampled worst case by about
   1e-8 relative) are certified as well, and the best proven rate wins
   (:func:`prove_best`). The SOS step of the box certificate succeeds or fails at the
   level of the conic solver's accuracy, so gains equal to eight digits can be proven at
   different rates (the certificate's own escalation searches the rate without assuming
   monotone success, but its probes are finitely many); the certificate stays the judge of
   each.

The result reports the sampled worst case (an upper bound on the true robust rate) and the
certified bound (a proven lower bound) side by side.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import cast

import numpy as np

from synth.analysis.analyze import Analysis, analyze
from synth.analysis.box_sampling import box_points, unit_vertices, worst_point_search
from synth.errors import SolverError
from synth.formulations.robust_nlp import NLPScaling, NLPSolution, decay_nlp
from synth.model.parameters import ROBOT_PARAMETERS, Gains, Robot
from synth.problem import Problem
from synth.problem.honour import refuse_unhonoured
from synth.problem.uncertainty import UncertaintyBox
from synth.status import CONVERGED, SolverStats, SolverStatus
from synth.synthesis.exchange import (
    Candidate,
    Evaluation,
    Exchange,
    Point,
    merge_runs,
    multi_start,
    start_gains,
)
from synth.synthesis.global_search import log_gain_box
from synth.synthesis.result import SynthesisResult

__all__ = ["METHOD", "TABLES", "synthesize_box"]

METHOD = "box-scenario-nlp-exchange"
"""Name of the method, as reported in ``result.method``."""

TABLES: frozenset[str] = frozenset({"uncertainty", "foot"})
"""Optional problem tables this method honours."""

_MAX_SCENARIOS = 40

PROOF_GAP = 0.005
"""Relative gap ``1 - certified / sampled`` above which :func:`prove_best` tries more gains."""

PROOF_TRIES = 4
"""Most extra certificates :func:`prove_best` computes."""

_ROUNDINGS = (12, 10, 8)


def heavy_robot(box: UncertaintyBox) -> Robot:
    """The robot at the top of every interval of the box (largest Mgl and inertias).

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.

    Returns
    -------
    Robot
        M, g, l, J1, J2 each at its upper end.
    """
    return Robot(**{p.name: getattr(box, p.name)[1] for p in ROBOT_PARAMETERS})


class _BoxExchange:
    def __init__(self, problem: Problem, samples: int, seed: int) -> None:
        box, iv = cast(UncertaintyBox, problem.uncertainty), problem.interval  # checked
        self.problem, self.box, self.samples, self.seed = problem, box, samples, seed
        w0 = box.foot_mode_bound(iv)
        self.scaling = NLPScaling(w0, w0 * w0 * box.J[1] / (iv.K_min * box.J1[1]), box.Mgl[1])
        coords = box.coordinates(iv)
        n = len(coords)
        t = np.array(unit_vertices(n), dtype=float).reshape(-1, n)
        self.vertices = tuple(tuple(float(v) for v in p) for p in box_points(box, iv, t, coords))

    def solve(self, points: tuple[Point, ...], gains: Gains, a: float, *,
              max_iter: int | None = None) -> NLPSolution:
        p, b = self.problem, self.problem.bounds
        nlp = decay_nlp(len(points), max_iter=max_iter or p.solver.max_iter, tol=p.solver.tol)
        sol = nlp.solve(np.array(points), gains, a, scaling=self.scaling,
                        f1_range=(b.f1_min, b.f1_max), f2_range=(b.f2_min, b.f2_max),
                        k_range=(b.k_min, b.k_max))
        return sol if sol.gains is None else replace(sol, gains=b.clip(sol.gains))

    def evaluate(self, gains: Gains) -> Evaluation:
        rate, point = worst_point_search(self.box, self.problem.interval, gains,
                                         samples=self.samples, seed=self.seed)
        return Evaluation(rate, tuple(float(v) for v in point))

    def add_point(self, points: tuple[Point, ...], ev: Evaluation) -> tuple[Point, ...] | None:
        if ev.point is None or len(points) >= _MAX_SCENARIOS:
            return None
        return (*points, ev.point)

    def start_rate(self, ev: Evaluation) -> float:
        return ev.rate - 0.05 * abs(ev.rate) - 1e-3 * self.scaling.w0

    def exchange(self, *, max_iter: int | None = None) -> Exchange:
        def solve(points: tuple[Point, ...], gains: Gains, a: float) -> NLPSolution:
            return self.solve(points, gains, a, max_iter=max_iter)

        return Exchange(initial_points=self.vertices, solve=solve, evaluate=self.evaluate,
                        add_point=self.add_point, start_rate=self.start_rate,
                        tolerance=1e-9 * self.scaling.w0,
                        rounds=self.problem.solver.exchange_rounds)


def _pool(candidates: tuple[Candidate, ...], strict: bool) -> list[Candidate]:
    stable = [c for c in candidates if c.evaluation.rate > 0]
    converged = [c for c in stable if c.solution.status in CONVERGED]
    return converged if (strict or converged) else stable


def _global_start(bx: _BoxExchange, starts: list[Gains], seed: int) -> Gains | None:
    """Differential evolution of the sampled worst-case decay over the box (its vertices,
    centre and 32 random points, times 16 stiffnesses) over log-gains."""
    from scipy.optimize import differential_evolution

    from synth.analysis.box_sampling import point_decay_rates, unit_samples

    box, iv = bx.box, bx.problem.interval
    coords = box.coordinates(iv)
    pts = box_points(box, iv, unit_samples(len(coords), samples=32, seed=seed), coords)
    Ks = np.geomspace(iv.K_min, iv.K_max, 16) if not iv.nominal else np.array([iv.K_min])
    full = np.repeat(pts, len(Ks), axis=0)
    full[:, 0] = np.tile(Ks, len(pts))
    bounds = log_gain_box(starts)
    b = bx.problem.bounds

    def f(x: np.ndarray) -> float:
        g = Gains(*(float(v) for v in np.exp(x)))
        if not b.contains(g):
            return 1e6
        return -float(np.min(point_decay_rates(g, full)))

    res = differential_evolution(f, bounds, popsize=8, maxiter=40, seed=seed, tol=1e-10,
                                 polish=False, init="sobol")
    if not np.all(np.isfinite(res.x)) or -res.fun <= 0.0:
        return None
    return b.clip(Gains(*(float(v) for v in np.exp(res.x))))


def _round(g: Gains, digits: int) -> Gains:
    return Gains(*(float(f"{v:.{digits - 1}e}") for v in g.as_tuple()))


def _distinct(g: Gains, seen: list[Gains]) -> bool:
    return all(any(abs(a - b) > 1e-13 * abs(b) for a, b in zip(g.as_tuple(), h.as_tuple(),
                                                                strict=True)) for h in seen)


def _sampled(c: Candidate, analysis: Analysis) -> float:
    return min(c.evaluation.rate, analysis.certificate.sampled_decay_rate)


def prove_best(problem: Problem, bx: _BoxExchange, ranked: list[Candidate], best: Candidate,
               analysis: Analysis, *, gap: float = PROOF_GAP,
               tries: int = PROOF_TRIES) -> tuple[Candidate, Analysis, int]:
    """Certify equivalent gains where the proof of ``best`` leaves a gap; keep the best proven.

    Parameters
    ----------
    problem : Problem
        The box problem.
    bx : _BoxExchange
        Its exchange (``bx.evaluate(gains)`` gives the sampled worst case of new gains).
    ranked : list of Candidate
        Candidates, best sampled worst case first.
    best : Candidate
        The chosen candidate.
    analysis : Analysis
        Its analysis (robustly stable).
    gap : float, optional
        Stop once ``certified >= (1 - gap) * sampled`` (default :data:`PROOF_GAP`).
    tries : int, optional
        Most extra certificates (default :data:`PROOF_TRIES`).

    Returns
    -------
    best : Candidate
        The candidate with the highest certified decay rate (``best`` itself unless another
        is proven strictly higher).
    analysis : Analysis
        Its analysis.
    tries : int
        Extra certificates computed.
    """
    target = (1.0 - gap) * _sampled(best, analysis)
    seen = [best.gains]
    others: list[Candidate] = []
    for c in ranked:
        if len(others) >= 1:
            break
        if c.evaluation.rate > analysis.certified_decay_rate and _distinct(c.gains, seen):
            others.append(c)
            seen.append(c.gains)
    roundings = []
    for digits in _ROUNDINGS:
        g = problem.bounds.clip(_round(best.gains, digits))
        if _distinct(g, seen):
            roundings.append(g)
            seen.append(g)
    done = 0
    queue: list[Candidate | Gains] = [*others, *roundings]
    for item in queue:
        if analysis.certified_decay_rate >= target or done >= tries:
            break
        if isinstance(item, Candidate):
            cand = item
        else:
            cand = Candidate(replace(best.solution, gains=item), bx.evaluate(item), best.points)
        done += 1
        try:
            trial = analyze(problem, cand.gains, regions=False)
        except SolverError:
            continue  # no proof for these gains: the judge said nothing, keep the best so far
        if trial.robustly_stable and trial.certified_decay_rate > analysis.certified_decay_rate:
            best, analysis = cand, trial
    return best, analysis, done


def synthesize_box(problem: Problem, *, samples: int = 2000, seed: int = 0,
                   strict: bool = True) -> SynthesisResult:
    """Maximise the decay rate over the problem's uncertainty box and certify the result.

    Parameters
    ----------
    problem : Problem
        A problem with an ``[uncertainty]`` box.
    samples : int, optional
        Random points per worst-point search (default 2000).
    seed : int, optional
        Seed of the searches.
    strict : bool, optional
        Prefer gains from converged solves (default); with ``False`` a solve that hit a limit
        may give the result (``result.converged`` is then False).

    Returns
    -------
    SynthesisResult
        The gains, their box certificate (``result.certificate``) and the sampled worst case
        (``result.sampled_decay_rate``).

    Raises
    ------
    ParameterError
        If the problem has no uncertainty box, or a table this method cannot honour.
    SolverError
        If no NLP solve gives gains within the bounds that are stable at the sampled points
        (after escalating: every start with ten times the iterations, then a global phase),
        or the box certificate proves neither of the two best candidates robustly stable.
    """
    refuse_unhonoured(problem, TABLES, by="synthesize_box", use="synth.synthesize(problem)")
    if problem.uncertainty is None:
        from synth.errors import ParameterError

        raise ParameterError(
            f"synthesize_box needs a problem with an [uncertainty] table; {problem.name!r} has "
            "none. Use synth.synthesize(problem), which picks the method from the problem."
        )
    t0 = time.perf_counter()
    bx = _BoxExchange(problem, samples, seed)
    heavy = heavy_robot(bx.box)
    starts = start_gains(heavy, problem.interval, problem.solver.starts)
    run = multi_start(bx.exchange(), starts)
    pool = _pool(run.candidates, strict)
    escalated = []
    if not pool:
        # escalate on our own before any failure: every start with ten times the iterations
        escalated.append("every start, 10x iterations")
        from synth.synthesis.interval import escalated_iterations

        cap = escalated_iterations(problem.solver)
        more = start_gains(heavy, problem.interval, 8)
        run = merge_runs(run, multi_start(bx.exchange(max_iter=cap), more))
        pool = _pool(run.candidates, strict)
    if not pool:
        escalated.append("a global phase")
        g = _global_start(bx, start_gains(heavy, problem.interval, 8), seed)
        if g is not None:
            run = merge_runs(run, multi_start(bx.exchange(max_iter=escalated_iterations(
                problem.solver)), [g]))
            pool = _pool(run.candidates, strict)
    if not pool:
        statuses = ", ".join(sorted(set(run.statuses))) or "failed"
        remedy = ("Widen the gain bounds in [bounds], or narrow the uncertainty intervals."
                  if problem.bounds.active else
                  "Narrow the uncertainty intervals: no gains may stabilise the whole box.")
        raise SolverError(
            f"box synthesis found no gains stable at the sampled points for {problem.name!r} "
            f"(solver outcomes: {statuses}; tried every closed-form start with more "
            f"iterations and a global phase). {remedy}",
            status=SolverStatus.FAILED,
        )
    ranked = sorted(pool, key=lambda c: c.evaluation.rate, reverse=True)
    best: Candidate = ranked[0]
    analysis = analyze(problem, best.gains, regions=False)
    if not analysis.robustly_stable:
        # the box certificate could not prove these gains: the next distinct candidate once
        other = next((c for c in ranked[1:] if c.gains != best.gains and c.evaluation.rate
                      > 0.5 * best.evaluation.rate), None)
        if other is not None:
            second = analyze(problem, other.gains, regions=False)
            if second.robustly_stable:
                best, analysis = other, second
    if not analysis.robustly_stable:
        widest = max(bx.box.uncertain, key=lambda n: (getattr(bx.box, n)[1] - getattr(
            bx.box, n)[0]) / getattr(bx.box, n)[1], default=None)
        raise SolverError(
            f"box synthesis for {problem.name!r} found gains {best.gains.as_tuple()!r} whose "
            f"sampled worst-case decay over the box is {best.evaluation.rate!r} 1/s, but the "
            f"box certificate ({analysis.certificate.method}) proves no positive rate for "
            "them, nor for the next candidate. Narrow the uncertainty intervals (the widest "
            f"relative one is {widest}) so that the certificate can prove them.",
            status=SolverStatus.FAILED)
    best, analysis, _ = prove_best(problem, bx, ranked, best, analysis)
    rate, _ = worst_point_search(bx.box, problem.interval, best.gains, samples=10 * samples,
                                 polish=5, seed=seed + 1)
    sampled = min(rate, best.evaluation.rate, analysis.certificate.sampled_decay_rate)
    stats = SolverStats(status=best.solution.status, return_status=best.solution.return_status,
                        solves=run.solves, iterations=run.iterations,
                        wall_time=time.perf_counter() - t0)
    return SynthesisResult(problem=problem, gains=best.gains, analysis=analysis, method=METHOD,
                           stats=stats, source="nlp", solver_decay_rate=best.solution.decay_rate,
                           points=best.points, sampled_decay_rate=sampled if math.isfinite(
                               sampled) else math.nan)
