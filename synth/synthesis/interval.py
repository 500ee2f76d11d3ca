"""Robust synthesis over a stiffness interval for one robot: NLP, exchange loop, exact proof.

The NLP (:mod:`synth.formulations.robust_nlp`) holds stiffness nodes, starting at ``K_min`` and
``K_max``; each solution is certified exactly over the whole interval
(:func:`synth.analysis.certificate.certify_interval`), and while the certificate falls short of
the NLP's value the certificate's worst K becomes a node (:mod:`synth.synthesis.exchange`).
Starts are the closed-form single-K optima at a few K in the interval.

Failure policy (the rockit habit): with ``strict=True`` the method raises
:class:`~synth.errors.SolverError` unless a solve converged and its gains are certified robustly
stable; ``strict=False`` accepts gains from a solve that hit a limit, marked
``converged=False``. The decay rate a result reports is always the exact certificate of the exact
gains it holds.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from synth.analysis.analyze import analyze
from synth.analysis.certificate import IntervalCertificate, certify_interval, float_decay_rate
from synth.analysis.decay import declustered_optimum
from synth.errors import SolverError
from synth.formulations.robust_nlp import NLPScaling, NLPSolution, decay_nlp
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

__all__ = ["METHOD", "TABLES", "synthesize_interval"]

METHOD = "interval-nlp-exchange"
"""Name of the method, as reported in ``result.method``."""

TABLES: frozenset[str] = frozenset({"foot"})
"""Optional problem tables this method honours (``[foot]`` concerns validation only)."""

_SHORTFALLS = (1e-6, 3e-7, 1e-7, 3e-8, 1e-8)
_SPLITS = (1.5, 3.0, 6.0, 20.0)
"""Nominal designs: the declustered closed-form family tried beside the NLP's answer."""

_EXCHANGE_RTOL = 1e-9
_POLISH_EVALUATIONS = 120
_NM_EVALUATIONS = 300
_POLISH_STEPS = (1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13, 1e-14, 1e-15)
_NARROW = 1e-13
_SCREEN_ITER = 40
"""Iteration cap of the screening solve of every start after the first (screening solves that
converge take 10-40 iterations on the benchmark robots; a start heading for a poor local
optimum runs into IPOPT's limit of 300)."""


class _IntervalExchange(StiffnessNodes):
    """Nodes, certificate and NLP of the K-interval problem."""

    def __init__(self, problem: Problem) -> None:
        super().__init__(problem)
        self.scaling = NLPScaling.for_robot(problem.robot, problem.interval)

    def solve(self, points: tuple[Point, ...], gains: Gains, a: float, *,
              max_iter: int | None = None) -> NLPSolution:
        p = self.problem
        warm = len(points) > len(self.initial_points)  # an exchange round: a near-optimal start
        nlp = decay_nlp(len(points), max_iter=max_iter or p.solver.max_iter, tol=p.solver.tol,
                        warm=warm)
        b = p.bounds
        sol = nlp.solve(np.array(points), gains, a, scaling=self.scaling,
                        f1_range=(b.f1_min, b.f1_max), f2_range=(b.f2_min, b.f2_max),
                        k_range=(b.k_min, b.k_max))
        # IPOPT meets a bound only to its tolerance: certify gains exactly within the bounds
        return sol if sol.gains is None else replace(sol, gains=b.clip(sol.gains))

    def screen(self, points: tuple[Point, ...], gains: Gains, a: float) -> NLPSolution:
        cap = min(_SCREEN_ITER, self.problem.solver.max_iter)
        return self.solve(points, gains, a, max_iter=cap)

    def evaluate(self, gains: Gains) -> Evaluation:
        cert = certify_interval(self.problem.robot, gains, self.problem.interval)
        iv = self.problem.interval
        interior = cert.binding == "D3" and iv.K_min < cert.worst_case_K < iv.K_max
        return Evaluation(cert.decay_rate, self.point(cert.worst_case_K) if interior else None,
                          cert)

    def exchange(self) -> Exchange:
        return Exchange(
            initial_points=self.initial_points, solve=self.solve, evaluate=self.evaluate,
            add_point=self.add_point, start_rate=self.start_rate,
            tolerance=_EXCHANGE_RTOL * self.upper, rounds=self.problem.solver.exchange_rounds,
            screen=self.screen,
        )


def _cert(c: Candidate) -> IntervalCertificate:
    return c.evaluation.payload


def _closed_form(problem: Problem, nlp: Candidate) -> list[tuple[Candidate, str]]:
    """Nominal designs: declustered closed-form gains, which survive rounding far better than
    the quadruple root the NLP converges to. They carry the NLP's status, which vouches that
    the optimum is the closed-form limit (the gains are then within the bounds checked here)."""
    K = problem.interval.K_min
    out = []
    for shortfall in _SHORTFALLS:
        for split in _SPLITS:
            gains = declustered_optimum(problem.robot, K, shortfall=shortfall, split=split)
            if not problem.bounds.contains(gains):
                continue
            cert = certify_interval(problem.robot, gains, problem.interval)
            sol = replace(nlp.solution, gains=gains)
            out.append((Candidate(sol, Evaluation(cert.decay_rate, None, cert), nlp.points),
                        "closed-form"))
    return out


def _polish(problem: Problem, cand: Candidate) -> tuple[Candidate, str]:
    """A compass search on the gains near the NLP's optimum, maximising the certified rate.

    Needed only where the certificate of the NLP's gains falls short of the NLP's own value:
    at an optimum with a double root, the solver's residual of ~1e-14 costs ~1e-7 of the rate
    (square-root sensitivity: a perturbation splits the double root into two real roots or a
    complex pair, depending on its direction). Moving each gain by a relative step of 1e-8 down
    to 1e-15, both ways, finds floats whose roots split the harmless way; each move is judged
    by the fast float bisection and the best gains are then certified exactly.
    """
    cert, sol = _cert(cand), cand.solution
    if sol.decay_rate - cert.decay_rate <= _EXCHANGE_RTOL * cert.upper_bound:
        return cand, "nlp"
    robot, iv, bounds = problem.robot, problem.interval, problem.bounds
    lower = cert.decay_rate - 1e-6 * abs(cert.decay_rate)
    upper = max(sol.decay_rate, cert.refuted_rate) + 1e-6 * abs(cert.decay_rate)

    def rate(g: tuple[float, float, float]) -> float:
        gains = Gains(*g)
        if not bounds.contains(gains):
            return -math.inf
        return float_decay_rate(robot, gains, iv, lower=lower, upper=upper, iterations=40)

    best = cand.gains.as_tuple()
    best_rate = rate(best)
    evaluations = 1
    for step in _POLISH_STEPS:
        improved = True
        while improved and evaluations < _POLISH_EVALUATIONS:
            improved = False
            for i in range(3):
                for sign in (1.0, -1.0):
                    trial = list(best)
                    trial[i] = best[i] * (1.0 + sign * step)
                    r = rate((trial[0], trial[1], trial[2]))
                    evaluations += 1
                    if r > best_rate:
                        best, best_rate, improved = (trial[0], trial[1], trial[2]), r, True
    if sol.decay_rate - best_rate > _EXCHANGE_RTOL * cert.upper_bound:
        # Still short (a worst case pinned against an end of the interval, say): a
        # derivative-free simplex search of the same objective, from the compass's best.
        best = _nelder_mead(rate, best)
    gains = Gains(*best)
    polished = certify_interval(robot, gains, iv)
    if polished.decay_rate <= cert.decay_rate:
        return cand, "nlp"
    return (Candidate(replace(sol, gains=gains), Evaluation(polished.decay_rate, None, polished),
                      cand.points), "nlp+polish")


def _nelder_mead(rate: Any, x: tuple[float, float, float]) -> tuple[float, float, float]:
    """Nelder-Mead on the log-gains, maximising ``rate``; returns the best point found."""
    from scipy.optimize import minimize

    x0 = np.log(x)
    simplex = np.vstack([x0, *(x0 + 1e-7 * e for e in np.eye(3))])
    res = minimize(lambda v: -rate(tuple(float(t) for t in np.exp(v))), x0,
                   method="Nelder-Mead", options={"initial_simplex": simplex, "xatol": 1e-14,
                                                  "fatol": 1e-18, "maxfev": _NM_EVALUATIONS})
    if not np.all(np.isfinite(res.x)) or -res.fun <= rate(x):
        return x
    g = np.exp(res.x)
    return (float(g[0]), float(g[1]), float(g[2]))


def synthesize_interval(problem: Problem, *, strict: bool = True) -> SynthesisResult:
    """Maximise the certified worst-case decay rate over the stiffness interval of one robot.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval, gain bounds and solver options; no ``[uncertainty]`` (use
        :func:`synth.synthesize`, which picks the method from the problem).
    strict : bool, optional
        Raise unless a solve converged (default). ``False`` also accepts gains from a solve
        that hit a limit (``result.converged`` is then False).

    Returns
    -------
    SynthesisResult
        Gains with their exact certificate.

    Raises
    ------
    ParameterError
        If the problem has a table this method cannot honour.
    SolverError
        If no (converged, with ``strict``) solve gives certified robustly stabilising gains.
    """
    refuse_unhonoured(problem, TABLES, by="synthesize_interval",
                      use="synth.synthesize(problem), which picks the method from the problem")
    t0 = time.perf_counter()
    ix = _IntervalExchange(problem)
    starts = start_gains(problem.robot, problem.interval, problem.solver.starts)
    run = multi_start(ix.exchange(), starts)
    pool: list[tuple[Candidate, str]] = [
        (c, "nlp") for c in run.candidates if problem.bounds.contains(c.gains)]
    if ix.narrow and pool:  # a nominal design, or nearly: try the declustered closed forms
        pool += _closed_form(problem, min((c for c, _ in pool), key=lambda c: _cert(c).gap))
    stable = [(c, s) for c, s in pool if _cert(c).robustly_stable]
    converged = [(c, s) for c, s in stable if c.solution.status in CONVERGED]
    chosen = converged if (strict or converged) else stable
    if not chosen:
        statuses = ", ".join(sorted(set(run.statuses))) or "failed"
        raise SolverError(
            f"synthesis found no certified robustly stabilising gains for {problem.name!r} "
            f"(solver outcomes: {statuses}). Widen the gain bounds, narrow the stiffness "
            "interval, or raise [solver] max_iter / starts.",
            status=SolverStatus.FAILED,
        )
    best, source = max(chosen, key=lambda cs: _cert(cs[0]).decay_rate)
    if source == "nlp":
        best, source = _polish(problem, best)
    analysis = analyze(problem, best.gains, certificate=_cert(best), regions=False)
    stats = SolverStats(status=best.solution.status, return_status=best.solution.return_status,
                        solves=run.solves, iterations=run.iterations,
                        wall_time=time.perf_counter() - t0)
    return SynthesisResult(problem=problem, gains=best.gains, analysis=analysis, method=METHOD,
                           stats=stats, source=source,
                           solver_decay_rate=best.solution.decay_rate, points=best.points)

