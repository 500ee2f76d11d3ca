"""Independent convex inner approximation for the K-only problem (cvxpy, no NLP).

Method: strict positive realness against a central polynomial
--------------------------------------------------------------
For fixed K and shift ``a`` the coefficients of ``Q_K(s) = P_K(s - a)`` are affine in the scaled
gains ``y = (k f1 / w0^2, k f2 / w0, k / k_s)`` (model-facts §2; the shift is linear in the
coefficients). Let ``d`` be a fixed monic Hurwitz quartic, the *central polynomial*. If::

    Re[ Q(jw) conj(d(jw)) ] > 0   for every real w

then ``Q/d`` never crosses the imaginary axis, so ``Q`` has as many left-half-plane roots as
``d``: ``Q`` is Hurwitz. Writing ``Q(jw) = E_Q(u) + j w O_Q(u)`` with ``u = w^2``::

    p(u) = E_Q(u) E_d(u) + u O_Q(u) O_d(u) > 0   for u >= 0

a quartic in u whose coefficients are affine in y. Positivity on ``u >= 0`` is exactly
``p = s0 + u s1`` with SOS ``s0`` (degree 4) and ``s1`` (degree 2): two small LMIs.

The set of ``Q`` that pass for one ``d`` is convex. ``Q_K`` is affine in K, so imposing the
condition at both ends of a stiffness segment, with the *same* ``d``, makes ``Q_K`` Hurwitz for
every K of the segment. With one segment ``[K_min, K_max]`` this is the textbook condition; for
this plant it is infeasible at every useful rate (for good gains ``Q_{K_min}`` has nearly
coincident roots and ``Q_{K_max}`` a lightly damped pair, and no quartic stays within 90 degrees
of both). So the interval is covered by segments, each with its own central polynomial: still a
sound convex inner approximation of the gains with robust decay rate ``a``.

Algorithm: bisection on ``a`` gives the best rate for the current centres; the centres become
the new gains' polynomials at the segments' geometric midpoints (at 0.9 of their certified
rate, so they are Hurwitz); segments whose condition binds just above the rate reached are
split in two (a segment exchange); repeat while the rate improves or segments are split. The
starting gains are the closed-form single-K optima (model-facts §3), so no NLP is involved.
Every gains vector is re-certified with the exact interval test
:func:`synth.analysis.certificate.certify_interval`, and the rates reported are those exact
certificates.
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.analysis.certificate import IntervalCertificate, certify_interval
from synth.analysis.decay import nominal_optimum
from synth.errors import SolverError
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients, shift_coefficients
from synth.status import SolverStatus

__all__ = ["METHOD", "InnerResult", "inner_synthesis", "spr_polynomial"]

METHOD = "spr-central-polynomial"
"""Name of the method, as reported in records."""

_START_FRACTIONS = (0.0, 0.1, 0.25, 0.4, 0.7, 1.0)
_NODE_POWER = 2.0
_CENTRE_BACKOFF = 0.9
_PROBE = 0.01
_SIZES = (1, 8, 16, 24, 32, 48, 64)
"""Program sizes (segments) built; a smaller problem is padded with always-feasible segments
so that each size is compiled by cvxpy once per process."""


@dataclass(frozen=True, slots=True)
class InnerResult:
    """Gains from the convex inner approximation, with their exact certificate.

    Parameters
    ----------
    gains : Gains
        Best gains found (full precision).
    certificate : IntervalCertificate
        Exact interval certificate of ``gains``.
    lmi_certificate : IntervalCertificate or None
        Exact certificate of the best gains the LMIs produced (None if no LMI was feasible).
        ``gains`` are these unless a closed-form start certified higher.
    lmi_decay_rate : float
        Largest rate at which the SPR LMIs were feasible, 1/s (-inf if never): a proven
        lower bound for the LMI gains, at most their exact certificate.
    rounds : int
        Central-polynomial updates.
    segments : int
        Stiffness segments at the end (after splitting).
    solves : int
        Conic solves.
    wall_time : float
        Time taken, s.
    method : str
        :data:`METHOD`.
    """

    gains: Gains
    certificate: IntervalCertificate
    lmi_certificate: IntervalCertificate | None
    lmi_decay_rate: float
    rounds: int
    segments: int
    solves: int
    wall_time: float
    method: str = METHOD

    @property
    def decay_rate(self) -> float:
        """Exactly certified worst-case decay rate of :attr:`gains`, 1/s."""
        return self.certificate.decay_rate


def spr_polynomial(q: tuple[Any, ...], d: tuple[Any, ...]) -> list[Any]:
    """Coefficients ``[p0, ..., p4]`` of ``p(u) = Re[Q(jw) conj(d(jw))]``, ``u = w^2``.

    Parameters
    ----------
    q : tuple
        ``(q3, q2, q1, q0)`` of the monic quartic Q.
    d : tuple
        ``(d4, d3, d2, d1, d0)`` of the central quartic d (``d4 > 0``).

    Returns
    -------
    list
        Coefficients of ``u^0 .. u^4``; ``p4 = d4``.
    """
    q3, q2, q1, q0 = q
    d4, d3, d2, d1, d0 = d
    return [
        q0 * d0,
        q1 * d1 - q2 * d0 - q0 * d2,
        q0 * d4 + d0 + q2 * d2 - q1 * d3 - q3 * d1,
        q3 * d3 - q2 * d4 - d2,
        d4 + q0 * 0,
    ]


def _spr_matrix(d: np.ndarray) -> np.ndarray:
    """``L`` with ``p = L @ [1, q3, q2, q1, q0]`` for ``d = (d4, d3, d2, d1, d0)``."""
    d4, d3, d2, d1, d0 = d
    return np.array([
        [0.0, 0.0, 0.0, 0.0, d0],
        [0.0, 0.0, -d0, d1, -d2],
        [d0, -d1, d2, -d3, d4],
        [-d2, d3, -d4, 0.0, 0.0],
        [d4, 0.0, 0.0, 0.0, 0.0],
    ])


class _Scaling:
    def __init__(self, robot: Robot, interval: StiffnessInterval) -> None:
        self.robot, self.interval = robot, interval
        self.w0 = robot.foot_mode(interval.K_min)
        self.ks = self.w0 ** 2 * robot.J / (interval.K_min * robot.J1)

    def nodes(self, n_seg: int) -> list[float]:
        """Segment ends, N m/rad: ``K_min (K_max/K_min)^((j/n)^p)``, denser near K_min, where
        the roots of an optimised loop coalesce and move fastest with K."""
        lo, hi = self.interval.K_min, self.interval.K_max
        pts = [lo * (hi / lo) ** ((j / n_seg) ** _NODE_POWER) for j in range(n_seg + 1)]
        pts[0], pts[-1] = lo, hi
        return pts

    def gains(self, y: np.ndarray) -> Gains:
        k = float(y[2]) * self.ks
        return Gains(f1=float(y[0]) * self.w0 ** 2 / k, f2=float(y[1]) * self.w0 / k, k=k)

    def y(self, gains: Gains) -> np.ndarray:
        return np.array([gains.k * gains.f1 / self.w0 ** 2, gains.k * gains.f2 / self.w0,
                         gains.k / self.ks])

    def q(self, y: np.ndarray, K: float, a: float) -> np.ndarray:
        """Scaled shifted coefficients ``(q3, q2, q1, q0)`` in ``z = s / w0``."""
        r, w0 = self.robot, self.w0
        c = closed_loop_coefficients(r.Mgl, r.J, r.J1, y[0] * w0 ** 2, y[1] * w0,
                                     y[2] * self.ks, K)
        qs = shift_coefficients(*c, a)
        return np.array([qs[i] / w0 ** (i + 1) for i in range(4)], dtype=float)

    def affine(self, K: float, a: float) -> tuple[np.ndarray, np.ndarray]:
        """``q(y) = q0 + Q @ y`` at stiffness K and shift a."""
        base = self.q(np.zeros(3), K, a)
        Q = np.column_stack([self.q(np.eye(3)[j], K, a) - base for j in range(3)])
        return base, Q


class _Program:
    """max eps s.t., on each segment, p - eps (1 + u^4) = s0 + u s1 at both ends; gain bounds."""

    def __init__(self, n_seg: int) -> None:
        import cvxpy as cp

        self.n_seg = n_seg
        self.y = cp.Variable(3, name="y")
        self.eps = cp.Variable(name="eps")
        m = 2 * n_seg
        self.P = [cp.Parameter((5, 3)) for _ in range(m)]
        self.c = [cp.Parameter(5) for _ in range(m)]
        self.Ab = cp.Parameter((6, 3))
        self.bb = cp.Parameter(6)
        cons = [self.Ab @ self.y >= self.bb, self.eps <= 1.0]
        for P, c in zip(self.P, self.c, strict=True):
            G0 = cp.Variable((3, 3), PSD=True)
            G1 = cp.Variable((2, 2), PSD=True)
            p = c + P @ self.y
            cons += [
                p[0] - self.eps == G0[0, 0],
                p[1] == 2 * G0[0, 1] + G1[0, 0],
                p[2] == 2 * G0[0, 2] + G0[1, 1] + 2 * G1[0, 1],
                p[3] == 2 * G0[1, 2] + G1[1, 1],
                p[4] - self.eps == G0[2, 2],
            ]
        self.problem = cp.Problem(cp.Maximize(self.eps), cons)


@functools.lru_cache(maxsize=8)
def _program(n_seg: int) -> _Program:
    return _Program(n_seg)


def _bound_rows(sc: _Scaling, bounds: Any) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``A y >= b`` for the gain bounds (k > 0 always); inactive rows are ``0 >= -1``."""
    w0, ks = sc.w0, sc.ks
    A = np.zeros((6, 3))
    b = -np.ones(6)
    f1_min, f1_max, f2_min, f2_max, k_min, k_max = (
        (-math.inf, math.inf, 0.0, math.inf, 0.0, math.inf) if bounds is None else
        (bounds.f1_min, bounds.f1_max, bounds.f2_min, bounds.f2_max, bounds.k_min, bounds.k_max))
    A[0] = [0.0, 0.0, 1.0]
    b[0] = max(k_min / ks, 1e-6)
    if math.isfinite(k_max):
        A[1], b[1] = [0.0, 0.0, -1.0], -k_max / ks
    A[2], b[2] = [0.0, w0, -max(f2_min, 0.0) * ks], 0.0
    if math.isfinite(f2_max):
        A[3], b[3] = [0.0, -w0, f2_max * ks], 0.0
    if math.isfinite(f1_min):
        A[4], b[4] = [w0 ** 2, 0.0, -f1_min * ks], 0.0
    if math.isfinite(f1_max):
        A[5], b[5] = [-(w0 ** 2), 0.0, f1_max * ks], 0.0
    norms = np.maximum(np.linalg.norm(A, axis=1), 1.0)
    return A / norms[:, None], b / norms


def _run_solver(problem: Any) -> str:
    """Solve with Clarabel (explicitly) and return the cvxpy status string."""
    import cvxpy as cp

    problem.solve(solver=cp.CLARABEL)
    return str(problem.status)


def _feasible(sc: _Scaling, nodes: list[float], centres: list[np.ndarray], a: float,
              rows: tuple[np.ndarray, np.ndarray], eps_min: float) -> np.ndarray | None:
    """Solve the LMIs at shift ``a``: gains ``y`` or None (any status but optimal is None)."""
    import cvxpy as cp

    n_seg = len(centres)
    prog = _program(next((b for b in _SIZES if b >= n_seg), n_seg))
    for j in range(n_seg, prog.n_seg):  # padding: p(u) = (1 + u^2)^2, always feasible
        for e in range(2):
            prog.c[2 * j + e].value = np.array([1.0, 0.0, 2.0, 0.0, 1.0])
            prog.P[2 * j + e].value = np.zeros((5, 3))
    for j, d in enumerate(centres):
        L = _spr_matrix(d / np.max(np.abs(d)))
        for e, K in enumerate((nodes[j], nodes[j + 1])):
            base, Q = sc.affine(K, a)
            prog.c[2 * j + e].value = L @ np.concatenate([[1.0], base])
            prog.P[2 * j + e].value = L[:, 1:] @ Q
    prog.Ab.value, prog.bb.value = rows
    try:
        status = _run_solver(prog.problem)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return None
    if status != cp.OPTIMAL or prog.eps.value is None or prog.eps.value < eps_min:
        return None
    y = np.asarray(prog.y.value, dtype=float)
    return y if np.all(np.isfinite(y)) and y[2] > 0 else None


def _centrals(sc: _Scaling, y: np.ndarray, a: float, nodes: list[float]) -> list[np.ndarray] | None:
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


def _binding(sc: _Scaling, nodes: list[float], centres: list[np.ndarray], y: np.ndarray,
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


def _bisect(sc: _Scaling, nodes: list[float], centres: list[np.ndarray], lo: float, hi: float,
            rows: tuple, eps_min: float, tol: float
            ) -> tuple[tuple[np.ndarray, float] | None, int]:
    found, solves = None, 0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        y = _feasible(sc, nodes, centres, mid, rows, eps_min)
        solves += 1
        if y is None:
            hi = mid
        else:
            lo, found = mid, (y, mid)
    return found, solves


def inner_synthesis(
    robot: Robot,
    interval: StiffnessInterval,
    *,
    bounds: Any = None,
    segments: int = 8,
    max_segments: int = 48,
    max_rounds: int = 30,
    rtol: float = 1e-5,
    eps_min: float = 1e-9,
) -> InnerResult:
    """Certified robust gains from the SPR inner approximation alone (no NLP).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    interval : StiffnessInterval
        Stiffness interval, N m/rad; ``K_min`` must exceed Mgl.
    bounds : GainBounds, optional
        Gain ranges (:class:`synth.problem.GainBounds`); default unbounded.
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
    InnerResult
        The best gains, certified exactly.

    Raises
    ------
    SolverError
        If neither the closed-form starts nor the LMIs give robustly stabilising gains.
    """
    t0 = time.perf_counter()
    interval.check_feasible(robot)
    sc = _Scaling(robot, interval)
    rows = _bound_rows(sc, bounds)
    n_seg = max(1, int(segments)) if interval.K_max > interval.K_min else 1
    rho = interval.K_max / interval.K_min
    best_cert: IntervalCertificate | None = None
    for t in _START_FRACTIONS:
        g = nominal_optimum(robot, interval.K_min * rho ** t)
        if bounds is not None and not (bounds.f1_min <= g.f1 <= bounds.f1_max
                                       and bounds.f2_min <= g.f2 <= bounds.f2_max
                                       and bounds.k_min <= g.k <= bounds.k_max):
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
            best_cert = cert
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
    return InnerResult(
        gains=best_cert.gains,
        certificate=best_cert,
        lmi_certificate=lmi_cert,
        lmi_decay_rate=lmi_rate,
        rounds=rounds,
        segments=len(nodes) - 1,
        solves=solves,
        wall_time=time.perf_counter() - t0,
    )
