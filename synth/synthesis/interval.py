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
from synth.errors import ParameterError, SolverError
from synth.formulations.robust_nlp import NLPScaling, NLPSolution, decay_nlp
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
from synth.synthesis.result import SynthesisResult

__all__ = ["METHOD", "TABLES", "StiffnessNodes", "refuse_tables", "synthesize_interval"]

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
_NODE_MERGE = 0.02
_NARROW = 1e-13
_MAX_NODES = 10
_SCREEN_ITER = 40
"""Iteration cap of the screening solve of every start after the first (screening solves that
converge take 10-40 iterations on the benchmark robots; a start heading for a poor local
optimum runs into IPOPT's limit of 300)."""


def refuse_tables(problem: Problem, honoured: frozenset[str], name: str, alternative: str) -> None:
    """Raise :class:`ParameterError` if ``problem`` has a table ``name`` cannot honour.

    Parameters
    ----------
    problem : Problem
        The problem.
    honoured : frozenset of str
        Optional tables the method honours.
    name : str
        The method's public function, for the message.
    alternative : str
        The call that can honour the problem, for the message.
    """
    if not isinstance(problem, Problem):
        raise ParameterError(f"{name} expects a synth.Problem, got {type(problem).__name__}.")
    extra = [t for t in problem.tables if t not in honoured]
    if extra:
        raise ParameterError(
            f"{name} cannot honour the [{'], ['.join(extra)}] table(s) of {problem.name!r}, and "
            f"synth never ignores a table. Use {alternative}."
        )


class StiffnessNodes:
    """The stiffness-node policy of every method over one robot's K interval.

    Nodes start at ``K_min`` and ``K_max`` (one node for an interval narrower than 1e-13
    relative: two nodes one ulp apart would make the NLP singular, and the certificate still
    covers the whole interval). A worst K the evaluation names joins the nodes, or replaces an
    interior node within ``merge`` of it (in ``t = (K - K_min)/(K_max - K_min)``), up to
    ``max_nodes``; one that repeats a node stops the loop. Methods subclass it and add their
    ``solve`` and ``evaluate``.

    Parameters
    ----------
    problem : Problem
        The problem (its robot, interval and solver options are used).
    merge : float, optional
        Distance in t within which a new node replaces an interior one (default 0.02).
    max_nodes : int, optional
        Most nodes (default 10).
    """

    def __init__(self, problem: Problem, *, merge: float = _NODE_MERGE,
                 max_nodes: int = _MAX_NODES) -> None:
        self.problem, self.merge, self.max_nodes = problem, merge, max_nodes
        iv = problem.interval
        self.upper = problem.robot.foot_mode(iv.K_min)
        self.narrow = iv.K_max - iv.K_min <= _NARROW * iv.K_min
        nodes = (iv.K_min,) if self.narrow else (iv.K_min, iv.K_max)
        self.initial_points = tuple(self.point(K) for K in nodes)

    def point(self, K: float) -> Point:
        """The scenario of stiffness ``K`` for the problem's robot.

        Parameters
        ----------
        K : float
            Stiffness, N m/rad.

        Returns
        -------
        tuple of float
            ``(K, Mgl, J1, J2)``.
        """
        r = self.problem.robot
        return (float(K), r.Mgl, r.J1, r.J2)

    def t(self, K: float) -> float:
        """Position of ``K`` in the interval, 0 at ``K_min`` and 1 at ``K_max``.

        Parameters
        ----------
        K : float
            Stiffness, N m/rad.

        Returns
        -------
        float
            ``(K - K_min) / (K_max - K_min)``.
        """
        iv = self.problem.interval
        return (K - iv.K_min) / (iv.K_max - iv.K_min)

    def add_point(self, points: tuple[Point, ...], ev: Evaluation) -> tuple[Point, ...] | None:
        """The next nodes after an evaluation, or None to stop.

        Parameters
        ----------
        points : tuple of tuple of float
            Current nodes.
        ev : Evaluation
            Evaluation of the last solve; ``ev.point`` is its worst K or None.

        Returns
        -------
        tuple of tuple of float or None
            The nodes, sorted by K.
        """
        if ev.point is None or self.narrow or any(
                abs(ev.point[0] - p[0]) <= _NARROW * p[0] for p in points):
            return None
        t_new = self.t(ev.point[0])
        interior = [p for p in points if 0.0 < self.t(p[0]) < 1.0]
        near = [p for p in interior if abs(self.t(p[0]) - t_new) < self.merge]
        if near:
            out = [ev.point if p == near[0] else p for p in points]
        elif len(points) < self.max_nodes:
            out = [*points, ev.point]
        else:
            return None
        return tuple(sorted(out))

    def start_rate(self, ev: Evaluation) -> float:
        """Starting rate of the next solve: a little below the evaluation, 1/s.

        Parameters
        ----------
        ev : Evaluation
            The evaluation.

        Returns
        -------
        float
            ``rate - 5 % |rate| - 1e-9 w(K_min)``.
        """
        return ev.rate - 0.05 * abs(ev.rate) - 1e-9 * self.upper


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
    refuse_tables(problem, TABLES, "synthesize_interval",
                  "synth.synthesize(problem), which picks the method from the problem")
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
    analysis = analyze(problem, best.gains, certificate=_cert(best))
    stats = SolverStats(status=best.solution.status, return_status=best.solution.return_status,
                        solves=run.solves, iterations=run.iterations,
                        wall_time=time.perf_counter() - t0)
    return SynthesisResult(problem=problem, gains=best.gains, analysis=analysis, method=METHOD,
                           stats=stats, source=source,
                           solver_decay_rate=best.solution.decay_rate, points=best.points)

