"""The convex inner approximation's program: strict positive realness against a central
polynomial, as a cvxpy problem (two small LMIs per stiffness point).

For fixed K and shift ``a`` the coefficients of ``Q_K(s) = P_K(s - a)`` are affine in the scaled
gains ``y = (k f1 / w0^2, k f2 / w0, k / k_s)`` (Eq. 31 is affine in ``(k f1, k f2, k)``; the shift
is linear in the coefficients). Let ``d`` be a fixed monic Hurwitz quartic, the *central
polynomial*. If::

    Re[ Q(jw) conj(d(jw)) ] > 0   for every real w

then ``Q/d`` never crosses the imaginary axis, so ``Q`` is Hurwitz. Writing
``Q(jw) = E_Q(u) + j w O_Q(u)`` with ``u = w^2``::

    p(u) = E_Q(u) E_d(u) + u O_Q(u) O_d(u) > 0   for u >= 0

a quartic in u whose coefficients are affine in y. Positivity on ``u >= 0`` is exactly
``p = s0 + u s1`` with SOS ``s0`` (degree 4) and ``s1`` (degree 2). Imposing the condition at
both ends of a stiffness segment with the *same* ``d`` makes ``Q_K`` Hurwitz for every K of the
segment (``Q_K`` is affine in K and the set that passes is convex). The algorithm that chooses
segments and central polynomials is :mod:`synth.synthesis.inner`.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients, shift_coefficients

__all__ = ["PROGRAM_SIZES", "SPRScaling", "bound_rows", "feasible_gains", "spr_polynomial"]

PROGRAM_SIZES: tuple[int, ...] = (1, 8, 16, 24, 32, 48, 64)
"""Program sizes (segments) built; a smaller problem is padded with always-feasible segments
so that each size is compiled by cvxpy once per process."""

_NODE_POWER = 2.0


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


class SPRScaling:
    """Scales of the program's variables for one robot on an interval.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    """

    def __init__(self, robot: Robot, interval: StiffnessInterval) -> None:
        self.robot, self.interval = robot, interval
        self.w0 = robot.foot_mode(interval.K_min)
        self.ks = self.w0 ** 2 * robot.J / (interval.K_min * robot.J1)

    def nodes(self, n_seg: int) -> list[float]:
        """Segment ends, N m/rad: ``K_min (K_max/K_min)^((j/n)^p)``, denser near K_min, where
        the roots of an optimised loop coalesce and move fastest with K.

        Parameters
        ----------
        n_seg : int
            Number of segments.

        Returns
        -------
        list of float
            ``n_seg + 1`` stiffness values.
        """
        lo, hi = self.interval.K_min, self.interval.K_max
        pts = [lo * (hi / lo) ** ((j / n_seg) ** _NODE_POWER) for j in range(n_seg + 1)]
        pts[0], pts[-1] = lo, hi
        return pts

    def gains(self, y: np.ndarray) -> Gains:
        """Gains of the scaled variables ``y``.

        Parameters
        ----------
        y : numpy.ndarray
            ``(k f1 / w0^2, k f2 / w0, k / k_s)``.

        Returns
        -------
        Gains
            The gains.
        """
        k = float(y[2]) * self.ks
        return Gains(f1=float(y[0]) * self.w0 ** 2 / k, f2=float(y[1]) * self.w0 / k, k=k)

    def y(self, gains: Gains) -> np.ndarray:
        """Scaled variables of ``gains``.

        Parameters
        ----------
        gains : Gains
            The gains.

        Returns
        -------
        numpy.ndarray
            ``(k f1 / w0^2, k f2 / w0, k / k_s)``.
        """
        return np.array([gains.k * gains.f1 / self.w0 ** 2, gains.k * gains.f2 / self.w0,
                         gains.k / self.ks])

    def q(self, y: np.ndarray, K: float, a: float) -> np.ndarray:
        """Scaled shifted coefficients ``(q3, q2, q1, q0)`` in ``z = s / w0``.

        Parameters
        ----------
        y : numpy.ndarray
            Scaled gains.
        K : float
            Stiffness, N m/rad.
        a : float
            Shift, 1/s.

        Returns
        -------
        numpy.ndarray
            Four coefficients.
        """
        r, w0 = self.robot, self.w0
        c = closed_loop_coefficients(r.Mgl, r.J, r.J1, y[0] * w0 ** 2, y[1] * w0,
                                     y[2] * self.ks, K)
        qs = shift_coefficients(*c, a)
        return np.array([qs[i] / w0 ** (i + 1) for i in range(4)], dtype=float)

    def affine(self, K: float, a: float) -> tuple[np.ndarray, np.ndarray]:
        """``q(y) = q0 + Q @ y`` at stiffness K and shift a.

        Parameters
        ----------
        K : float
            Stiffness, N m/rad.
        a : float
            Shift, 1/s.

        Returns
        -------
        base, Q : numpy.ndarray
            Shapes (4,) and (4, 3).
        """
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


def bound_rows(sc: SPRScaling, bounds: Any) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``A y >= b`` for the gain bounds (k > 0 always); inactive rows are ``0 >= -1``.

    Parameters
    ----------
    sc : SPRScaling
        Scales.
    bounds : GainBounds or None
        Gain ranges.

    Returns
    -------
    A, b : numpy.ndarray
        Shapes (6, 3) and (6,), rows normalised.
    """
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


def feasible_gains(sc: SPRScaling, nodes: list[float], centres: list[np.ndarray], a: float,
              rows: tuple[np.ndarray, np.ndarray], eps_min: float) -> np.ndarray | None:
    """Solve the LMIs at shift ``a``: gains ``y`` or None (any status but optimal is None).

    Parameters
    ----------
    sc : SPRScaling
        Scales.
    nodes : list of float
        Segment ends, N m/rad.
    centres : list of numpy.ndarray
        Central polynomial ``(d4, .., d0)`` of each segment.
    a : float
        Shift, 1/s.
    rows : tuple of numpy.ndarray
        Gain-bound rows from :func:`bound_rows`.
    eps_min : float
        Smallest accepted SPR margin.

    Returns
    -------
    numpy.ndarray or None
        Scaled gains ``y`` when the LMIs are feasible with margin at least ``eps_min``.
    """
    import cvxpy as cp

    n_seg = len(centres)
    prog = _program(next((b for b in PROGRAM_SIZES if b >= n_seg), n_seg))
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
