"""Independent convex inner approximation for the K-only problem (cvxpy, no NLP).

The program is :mod:`synth.formulations.spr_program` (strict positive realness of the shifted
closed loop against a central polynomial, per stiffness segment). With one segment
``[K_min, K_max]`` it is the textbook condition; for this plant it is infeasible at every useful
rate (for good gains ``Q_{K_min}`` has nearly coincident roots and ``Q_{K_max}`` a lightly damped
pair, and no quartic stays within 90 degrees of both). So the interval is covered by segments,
each with its own central polynomial: still a sound convex inner approximation.

Algorithm: bisection on ``a`` gives the best rate for the current centres; the centres become
the new gains' polynomials at the segments' geometric midpoints (at 0.9 of their certified
rate, so they are Hurwitz); segments whose condition binds just above the rate reached are
split in two (a segment exchange); repeat while the rate improves or segments are split. The
starting gains are the closed-form single-K optima (:func:`synth.synthesis.exchange.start_gains`),
so no NLP is involved. Every gains vector is re-certified with the exact interval test, and the
rates reported are those exact certificates.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from synth.analysis.analyze import analyze
from synth.analysis.certificate import IntervalCertificate, certify_interval
from synth.analysis.decay import nominal_optimum
from synth.errors import SolverError
from synth.formulations.spr_program import SPRScaling, bound_rows, feasible_gains, spr_polynomial
from synth.problem import Problem
from synth.problem.honour import refuse_unhonoured
from synth.status import SolverStats, SolverStatus
from synth.synthesis.exchange import start_gains
from synth.synthesis.result import SynthesisResult

__all__ = ["METHOD", "TABLES", "inner_synthesis"]

METHOD = "inner-spr-central-polynomial"
"""Name of the method, as reported in ``result.method``."""

TABLES: frozenset[str] = frozenset({"foot"})
"""Optional problem tables this method honours."""

_CENTRE_BACKOFF = 0.9
_PROBE = 0.01


def _centrals(sc: SPRScaling, y: np.ndarray, a: float,
              nodes: list[float]) -> list[np.ndarray] | None:
    """Central polynomials ``(d4, .., d0)``: ``Q`` of gains ``y`` at shift ``a`` at the
    geometric midpoint of each segment; None unless all are Hurwitz."""
    out = []
    for j in range(len(nodes) - 1):
        d = np.concatenate([[1.0], sc.q(y, math.sqrt(nodes[j] * nodes[j + 1]), a)])
        if not np.all(np.roots(d).real < 0):
            return None
        out.append(d)
    return out


_U = np.concatenate([[0.0], np.logspace(-6, 6, 2000)])


def _binding(sc: SPRScaling, nodes: list[float], centres: list[np.ndarray], y: np.ndarray,
             a: float) -> list[int]:
    """Segments whose SPR condition fails for the fixed gains ``y`` at shift ``a`` (sampled in
    u; used only to decide where to refine, never as a proof)."""
    out = []
    for j, d in enumerate(centres):
        for K in (nodes[j], nodes[j + 1]):
            p = spr_polynomial(tuple(sc.q(y, K, a)), tuple(d / np.max(np.abs(d))))
            if np.min(np.polyval(p[::-1], _U) / (1.0 + _U ** 4)) <= 0.0:
                out.append(j)
                break
    return out


def _halve(nodes: list[float]) -> list[float]:
    out = [nodes[0]]
    for lo, hi in itertools.pairwise(nodes):
        out += [math.sqrt(lo * hi), hi]
    return out


def _bisect(sc: SPRScaling, nodes: list[float], centres: list[np.ndarray], lo: float, hi: float,
            rows: tuple, eps_min: float, tol: float
            ) -> tuple[tuple[np.ndarray, float] | None, int]:
    found, solves = None, 0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        y = feasible_gains(sc, nodes, centres, mid, rows, eps_min)
        solves += 1
        if y is None:
            hi = mid
        else:
            lo, found = mid, (y, mid)
    return found, solves




def inner_synthesis(
    problem: Problem,
    *,
    segments: int = 8,
    max_segments: int = 48,
    max_rounds: int = 30,
    rtol: float = 1e-5,
    eps_min: float = 1e-9,
) -> SynthesisResult:
    """Certified robust gains from the SPR inner approximation alone (no NLP).

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval and gain bounds; no ``[uncertainty]``.
    segments : int, optional
        Initial number of stiffness segments, each with its own central polynomial (default 8;
        1 is the plain two-endpoint condition). Segments whose condition binds are split.
    max_segments : int, optional
        Most segments after splitting (default 48).
    max_rounds : int, optional
        Central-polynomial updates at most (default 30).
    rtol : float, optional
        Bisection tolerance relative to ``w(K_min)`` (default 1e-5).
    eps_min : float, optional
        Smallest accepted SPR margin (default 1e-9).

    Returns
    -------
    SynthesisResult
        The best gains, certified exactly. ``source`` is ``"lmi"`` when the LMIs produced them
        and ``"start"`` when a closed-form start certified higher; ``solver_decay_rate`` is the
        largest rate at which the LMIs were feasible (a proven lower bound for the LMI gains);
        ``points`` are the final segment ends; ``stats.solves`` counts conic solves and
        ``stats.iterations`` central-polynomial rounds.

    Raises
    ------
    ParameterError
        If the problem has a table this method cannot honour.
    SolverError
        If neither the closed-form starts nor the LMIs give robustly stabilising gains.
    """
    refuse_unhonoured(problem, TABLES, by="inner_synthesis", use="synth.synthesize(problem)")
    t0 = time.perf_counter()
    robot, interval, bounds = problem.robot, problem.interval, problem.bounds
    sc = SPRScaling(robot, interval)
    rows = bound_rows(sc, bounds)
    n_seg = max(1, int(segments)) if interval.K_max > interval.K_min else 1
    best_cert: IntervalCertificate | None = None
    source = "start"
    for g in start_gains(robot, interval, 6):
        if not bounds.contains(g):
            continue
        cert = certify_interval(robot, g, interval)
        if best_cert is None or cert.decay_rate > best_cert.decay_rate:
            best_cert = cert
    w0 = sc.w0
    solves, rounds = 0, 0
    lmi_rate = -math.inf
    lmi_cert: IntervalCertificate | None = None
    if best_cert is not None:
        y, a = sc.y(best_cert.gains), best_cert.decay_rate - 0.25 * w0
    else:
        y, a = sc.y(nominal_optimum(robot, interval.K_min)), -w0
    nodes = sc.nodes(n_seg)
    refined = False
    centres = _centrals(sc, y, a, nodes)
    while centres is not None and rounds < max_rounds:
        rounds += 1
        found, ns = _bisect(sc, nodes, centres, a - 0.1 * w0, w0, rows, eps_min, rtol * w0)
        solves += ns
        if found is None:
            # Infeasible everywhere: halve every segment and try again, while allowed.
            if 2 * (len(nodes) - 1) > max_segments:
                break
            nodes = _halve(nodes)
            centres = _centrals(sc, y, a, nodes)
            continue
        y, a = found
        cert = certify_interval(robot, sc.gains(y), interval)
        if best_cert is None or cert.decay_rate > best_cert.decay_rate:
            best_cert, source = cert, "lmi"
        improved = lmi_cert is None or cert.decay_rate > lmi_cert.decay_rate + rtol * w0
        if lmi_cert is None or cert.decay_rate > lmi_cert.decay_rate:
            lmi_rate, lmi_cert = a, cert
        # Refine the segments that bind just above the rate reached (segment exchange).
        split = _binding(sc, nodes, centres, y, a + _PROBE * w0)
        if not improved and not split:
            if refined:
                break
            # Nothing binds visibly: refine everywhere once.
            split, refined = list(range(len(nodes) - 1)), True
        if len(nodes) - 1 + len(split) > max_segments:
            if not improved:
                break
            split = []
        for j in sorted(split, reverse=True):
            nodes.insert(j + 1, math.sqrt(nodes[j] * nodes[j + 1]))
        centres = _centrals(sc, y, _CENTRE_BACKOFF * cert.decay_rate, nodes)
    if best_cert is None or not best_cert.robustly_stable:
        raise SolverError(
            "the SPR inner approximation found no robustly stabilising gains on "
            f"[{interval.K_min!r}, {interval.K_max!r}] N m/rad. Narrow the interval or widen "
            "the gain bounds.",
            status=SolverStatus.FAILED,
        )
    analysis = analyze(problem, best_cert.gains, certificate=best_cert, regions=False)
    # The gains are exactly certified whichever way they came: the method has converged.
    stats = SolverStats(status=SolverStatus.SOLVED,
                        return_status="optimal" if source == "lmi" else "closed-form start",
                        solves=solves, iterations=rounds, wall_time=time.perf_counter() - t0)
    return SynthesisResult(problem=problem, gains=best_cert.gains, analysis=analysis,
                           method=METHOD, stats=stats, source=source,
                           solver_decay_rate=lmi_rate,
                           points=tuple((K, robot.Mgl, robot.J1, robot.J2) for K in nodes))
