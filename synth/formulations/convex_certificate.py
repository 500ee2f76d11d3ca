"""Convex (cvxpy) certificate of a decay rate over a box of uncertain parameters.

Method: Lienard-Chipart conditions with vertex tests and one sum-of-squares certificate
---------------------------------------------------------------------------------------
The closed loop depends on the uncertain parameters through ``p = (K, Mgl, J1, J2)`` (M, g and l
only through their product; see :mod:`synth.problem.uncertainty`). Multiplied by ``J = J1 + J2`` the
closed-loop polynomial (model-facts §2) reads::

    J P(s) = J s^4 + J k f2 s^3 + (K - Mgl + J k f1 + k J1 K) s^2
             + k f2 (K - Mgl) s + k f1 (K - Mgl) - k Mgl K

Every coefficient is *multi-affine* in p (affine in each parameter separately), and so is every
coefficient of the shifted polynomial ``Q(s) = J P(s - a)``, because the shift is linear in the
coefficients. With a positive leading coefficient, the quartic ``Q`` is Hurwitz (every root of P
left of ``-a``) iff ``q4, q3, q2, q1, q0 > 0`` and ``D3 = q3 q2 q1 - q4 q1^2 - q3^2 q0 > 0``
(Lienard-Chipart). So, over the box:

* ``q_i > 0`` on the box iff ``q_i > 0`` at its vertices: a multi-affine function takes its
  extreme values at vertices. This part is exact and decided in rational arithmetic.
* ``D3`` is a polynomial in the normalised coordinates ``t in [0, 1]^n`` (degree 2 in (K, Mgl),
  up to 5 when the inertias are uncertain). Its positivity on the box is proved by a
  sum-of-squares identity with Schmuedgen/Putinar-type multipliers (cvxpy, Clarabel)::

      D3(t) - gamma = s0(t) + sum_h s_h(t) h(t),   h in {t_i, 1 - t_i} and their pairwise products

  where ``s0`` and ``s_h`` are SOS (Gram matrices ``G >= 0``); maximising ``gamma`` gives the
  SOS lower bound of ``D3`` on the box. The Gram bases are the monomials of total degree up to
  the order whose degree in coordinate ``i`` is at most ``ceil(deg_i(D3) / 2)``; any basis gives
  a valid proof, and this one keeps the program small when the inertias vary. With K alone,
  ``D3`` is a quadratic in ``t`` and this is Lukacs' theorem: the certificate is then exact, up
  to the bisection tolerance and margins.

Bisection on the shift ``a`` gives the largest rate this method proves.

Why this method and not vertex LMIs
    The closed-loop state matrix is not affine in p (``K Mgl / J`` and ``K J1 / J``), and a
    common quadratic Lyapunov function over a stiffness range of 10x cannot follow the
    coalescing roots of an optimised loop, so vertex LMIs lose much of the decay rate. The
    Hurwitz conditions above lose nothing in the coefficients and, for K alone, nothing in D3;
    the only relaxation is the SOS degree for D3 when two or more parameters vary, and it can be
    raised (``order``).

Re-verification (what makes a certificate)
    Only the ``optimal`` status of Clarabel is a candidate. The returned Gram matrices, scalar
    multipliers and ``gamma`` are then checked in exact rational arithmetic on the exact binary
    values of the floats: the residual ``r = D3 - gamma - sum(...)`` of the polynomial identity is
    computed exactly; each Gram matrix ``G`` gets a proven eigenvalue lower bound ``mu`` (an exact
    LDL^T factorisation of ``G - mu I`` with positive pivots). On ``[0, 1]^n`` every monomial and
    every ``h`` lies in ``[0, 1]``, so::

        D3(t) >= gamma + sum_G min(mu_G, 0) dim(G) + sum min(lambda, 0) - ||r||_1

    and the certificate holds iff this number is positive. Together with the exact vertex tests
    of ``q_i`` it is a proof that every root lies left of ``-a`` everywhere in the box.
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from synth.model.parameters import Gains, StiffnessInterval
from synth.problem.uncertainty import COORDINATES, UncertaintyBox

__all__ = [
    "METHOD",
    "BoxCertificate",
    "box_points",
    "box_polynomials",
    "certify_box",
    "point_decay_rates",
    "sampled_box_decay",
    "unit_samples",
    "unit_vertices",
]

METHOD = "sos-box-lienard-chipart"
"""Name of the method, as reported in ``certificate.method``."""

Poly = dict[tuple[int, ...], Any]


# ----------------------------------------------------------------------------- polynomials
def _padd(*ps: Poly) -> Poly:
    out: Poly = {}
    for p in ps:
        for e, c in p.items():
            out[e] = out.get(e, 0) + c
    return {e: c for e, c in out.items() if c != 0}


def _pscale(p: Poly, c: Any) -> Poly:
    return {e: v * c for e, v in p.items() if v * c != 0}


def _pmul(p: Poly, q: Poly) -> Poly:
    out: Poly = {}
    for e1, c1 in p.items():
        for e2, c2 in q.items():
            e = tuple(a + b for a, b in zip(e1, e2, strict=True))
            out[e] = out.get(e, 0) + c1 * c2
    return {e: c for e, c in out.items() if c != 0}


def _const(c: Any, n: int) -> Poly:
    return {(0,) * n: c} if c != 0 else {}


def _degree(p: Poly) -> int:
    return max((sum(e) for e in p), default=0)


def box_polynomials(
    box: UncertaintyBox,
    interval: StiffnessInterval,
    gains: Gains,
    a: float,
    *,
    exact: bool = False,
) -> tuple[tuple[str, ...], list[Poly], Poly]:
    """Shifted, scaled Hurwitz data over the box as polynomials in normalised coordinates.

    Coordinate ``i`` is ``x_i = lo_i + t_i (hi_i - lo_i)`` with ``t_i`` in [0, 1], for the
    uncertain coordinates among ``(K, Mgl, J1, J2)``. The polynomial ``Q(w0 z) / (J0 w0^4)`` with
    ``Q(s) = J P(s - a)`` is Hurwitz in z iff every root of P lies left of ``-a``; ``w0`` and
    ``J0`` are positive scales (the box's foot-mode bound and its largest J).

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    gains : Gains
        Controller gains.
    a : float
        Shift (decay rate to test), 1/s.
    exact : bool, optional
        Rational arithmetic on the exact binary values of the inputs (default False: floats).

    Returns
    -------
    coords : tuple of str
        Names of the uncertain coordinates, in the order of the exponent tuples.
    q : list of dict
        Scaled coefficients ``[q4, q3, q2, q1, q0]``; each maps exponent tuples to coefficients.
    d3 : dict
        ``D3 = q3 q2 q1 - q4 q1^2 - q3^2 q0`` as a polynomial.
    """
    conv = Fraction if exact else float
    ranges = box.coordinate_ranges(interval)
    coords = box.coordinates(interval)
    n = len(coords)
    var: dict[str, Poly] = {}
    for name in COORDINATES:
        lo, hi = ranges[name]
        if name in coords:
            i = coords.index(name)
            unit = tuple(1 if j == i else 0 for j in range(n))
            if name == "Mgl":
                lo = box.M[0] * box.g[0] * box.l[0] if not exact else (
                    conv(box.M[0]) * conv(box.g[0]) * conv(box.l[0]))
                hi = box.M[1] * box.g[1] * box.l[1] if not exact else (
                    conv(box.M[1]) * conv(box.g[1]) * conv(box.l[1]))
            lo, hi = conv(lo), conv(hi)
            var[name] = _padd(_const(lo, n), {unit: hi - lo})
        else:
            if name == "Mgl" and exact:
                val = conv(box.M[0]) * conv(box.g[0]) * conv(box.l[0])
            else:
                val = conv(lo)
            var[name] = _const(val, n)
    f1, f2, k = conv(gains.f1), conv(gains.f2), conv(gains.k)
    kf1, kf2 = k * f1, k * f2
    Kp, Mp, J1p = var["K"], var["Mgl"], var["J1"]
    Jp = _padd(J1p, var["J2"])
    KmM = _padd(Kp, _pscale(Mp, -1))
    b4 = Jp
    b3 = _pscale(Jp, kf2)
    b2 = _padd(KmM, _pscale(Jp, kf1), _pscale(_pmul(J1p, Kp), k))
    b1 = _pscale(KmM, kf2)
    b0 = _padd(_pscale(KmM, kf1), _pscale(_pmul(Mp, Kp), -k))
    A = conv(a)
    q4 = b4
    q3 = _padd(b3, _pscale(b4, -4 * A))
    q2 = _padd(b2, _pscale(b3, -3 * A), _pscale(b4, 6 * A * A))
    q1 = _padd(b1, _pscale(b2, -2 * A), _pscale(b3, 3 * A * A), _pscale(b4, -4 * A * A * A))
    q0 = _padd(b0, _pscale(b1, -A), _pscale(b2, A * A), _pscale(b3, -A * A * A),
               _pscale(b4, A * A * A * A))
    w0 = conv(_scale_frequency(box, interval))
    J0 = conv(box.J[1])
    qs = [_pscale(qi, 1 / (J0 * w0 ** (4 - i))) for qi, i in zip((q4, q3, q2, q1, q0),
                                                                 (4, 3, 2, 1, 0), strict=True)]
    s4, s3, s2, s1, s0 = qs
    d3 = _padd(_pmul(_pmul(s3, s2), s1), _pscale(_pmul(s4, _pmul(s1, s1)), -1),
               _pscale(_pmul(_pmul(s3, s3), s0), -1))
    return coords, qs, d3


def _scale_frequency(box: UncertaintyBox, interval: StiffnessInterval) -> float:
    return box.foot_mode_bound(interval)


def unit_vertices(n: int) -> list[tuple[int, ...]]:
    """Vertices of the unit box ``[0, 1]^n`` as 0/1 tuples.

    Parameters
    ----------
    n : int
        Dimension.

    Returns
    -------
    list of tuple of int
        ``2**n`` vertices.
    """
    return list(itertools.product((0, 1), repeat=n))


def _peval_vertex(p: Poly, v: tuple[int, ...]) -> Any:
    total: Any = 0
    for e, c in p.items():
        if all(vi == 1 or ei == 0 for vi, ei in zip(v, e, strict=True)):
            total += c
    return total


def _coefficients_positive(qs: list[Poly], n: int) -> bool:
    for q in qs:
        if any(ei > 1 for e in q for ei in e):  # pragma: no cover - structural guarantee
            raise AssertionError("a Hurwitz coefficient is not multi-affine; vertex test invalid")
        for v in unit_vertices(n):
            if not _peval_vertex(q, v) > 0:
                return False
    return True


# ----------------------------------------------------------------------------- SOS program
def _monomials(n: int, deg: int) -> list[tuple[int, ...]]:
    out = [e for e in itertools.product(range(deg + 1), repeat=n) if sum(e) <= deg]
    return sorted(out, key=lambda e: (sum(e), tuple(-x for x in e)))


def _generators(n: int, order: int) -> list[Poly]:
    """Box constraints ``t_i >= 0``, ``1 - t_i >= 0`` and products of two of them.

    Order 1 (scalar multipliers) uses every distinct pairwise product (Handelman degree 2);
    higher orders, whose multipliers are SOS polynomials, use only ``t_i (1 - t_i)`` (Putinar),
    to keep the program small.
    """
    lin: list[Poly] = []
    for i in range(n):
        unit = tuple(1 if j == i else 0 for j in range(n))
        lin.append({unit: 1})
        lin.append(_padd(_const(1, n), {unit: -1}))
    if order == 1:
        pairs = [_pmul(lin[i], lin[j]) for i in range(len(lin)) for j in range(i + 1, len(lin))]
    else:
        pairs = [_pmul(lin[2 * i], lin[2 * i + 1]) for i in range(n)]
    return lin + pairs


@dataclass(frozen=True)
class _Block:
    """One multiplier: ``h(t) * z(t)^T G z(t)`` (``size == 1``: a scalar ``lambda >= 0``)."""

    h: Poly
    basis: tuple[tuple[int, ...], ...]

    @property
    def size(self) -> int:
        return len(self.basis)


class _SOSProgram:
    """The parametrised cvxpy program for a given number of coordinates and SOS order."""

    def __init__(self, n: int, order: int, caps: tuple[int, ...]) -> None:
        import cvxpy as cp
        import scipy.sparse as sp

        self.n, self.order = n, order

        def capped(deg: int) -> tuple[tuple[int, ...], ...]:
            return tuple(e for e in _monomials(n, deg)
                         if all(x <= c for x, c in zip(e, caps, strict=True)))

        blocks = [_Block(_const(1, n), capped(order))]
        sub = capped(order - 1)
        blocks += [_Block(h, sub) for h in _generators(n, order)]
        self.blocks = blocks
        support = {(0,) * n}
        for blk in blocks:
            for zi in blk.basis:
                for zj in blk.basis:
                    for eh in blk.h:
                        support.add(tuple(x + y + z for x, y, z in zip(zi, zj, eh, strict=True)))
        self.monos = sorted(support, key=lambda e: (sum(e), tuple(-x for x in e)))
        self.index = {e: i for i, e in enumerate(self.monos)}
        m = len(self.monos)
        self.fpar = cp.Parameter(m, name="d3")
        self.gamma = cp.Variable(name="gamma")
        self.grams: list[Any] = []
        self.A: list[Any] = []
        for blk in blocks:
            rows: list[int] = []
            cols: list[int] = []
            vals: list[int] = []
            s = blk.size
            for i, zi in enumerate(blk.basis):
                for j, zj in enumerate(blk.basis):
                    for eh, ch in blk.h.items():
                        e = tuple(x + y + z for x, y, z in zip(zi, zj, eh, strict=True))
                        rows.append(self.index[e])
                        cols.append(i + j * s)
                        vals.append(ch)
            A = sp.coo_matrix((vals, (rows, cols)), shape=(m, s * s)).tocsr()
            self.A.append(A)
        expr = 0
        self.lam = None
        scalar = [i for i, b in enumerate(blocks) if b.size == 1 and i > 0]
        self.scalar = scalar
        if scalar:
            self.lam = cp.Variable(len(scalar), nonneg=True, name="lam")
            B = sp.hstack([self.A[i] for i in scalar]).tocsr()
            expr = expr + B @ self.lam
        self.gram_blocks = [i for i in range(len(blocks)) if i not in scalar]
        for i in self.gram_blocks:
            s = blocks[i].size
            G = cp.Variable((s, s), PSD=True, name=f"G{i}")
            self.grams.append(G)
            expr = expr + self.A[i] @ cp.vec(G, order="F")
        e0 = np.zeros(m)
        e0[self.index[(0,) * n]] = 1.0
        cons = [expr + self.gamma * e0 == self.fpar]
        self.problem = cp.Problem(cp.Maximize(self.gamma), cons)


@functools.lru_cache(maxsize=16)
def _program(n: int, order: int, caps: tuple[int, ...] | None = None) -> _SOSProgram:
    """The SOS program; ``caps`` bounds each coordinate's degree in the Gram bases."""
    return _SOSProgram(n, order, caps if caps is not None else (order,) * n)


def _caps(d3: Poly, n: int, order: int) -> tuple[int, ...]:
    """Per-coordinate degree caps of the Gram bases from D3's degree in each coordinate:
    ``ceil(deg_i / 2)``, at most ``order``. (Any basis gives a valid proof; a smaller one a
    smaller program.)"""
    return tuple(min(order, -(-max((e[i] for e in d3), default=0) // 2)) for i in range(n))


_CLARABEL_OPTIONS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10,
                     "max_iter": 200}


def _run_solver(problem: Any) -> str:
    """Solve with Clarabel (explicitly) and return the cvxpy status string."""
    import warnings

    import cvxpy as cp

    with warnings.catch_warnings():
        # cvxpy warns on inaccurate solutions; the status is handled (never a certificate).
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        problem.solve(solver=cp.CLARABEL, **_CLARABEL_OPTIONS)
    return str(problem.status)


@dataclass(frozen=True)
class _Proof:
    gamma: float
    grams: tuple[np.ndarray, ...]
    lam: np.ndarray
    scale: float
    caps: tuple[int, ...] | None = None


def _solve_sos(d3: Poly, n: int, order: int) -> tuple[str, _Proof | None, str]:
    """Solve the SOS program for ``d3``; return (status, proof or None, reason)."""
    import cvxpy as cp

    caps = _caps(d3, n, order)
    prog = _program(n, order, caps)
    vec = np.zeros(len(prog.monos))
    for e, c in d3.items():
        i = prog.index.get(e)
        if i is None:
            return ("degree", None, f"D3 (degree {_degree(d3)}) has a monomial {e} outside "
                    f"the order-{order} SOS program; raise order")
        vec[i] = float(c)
    big = float(np.max(np.abs(vec))) if vec.size else 0.0
    if big == 0.0:
        return ("zero", None, "D3 vanishes identically")
    scale = 2.0 ** -math.ceil(math.log2(big))  # exact power of two
    prog.fpar.value = vec * scale
    try:
        status = _run_solver(prog.problem)
    except (cp.error.SolverError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return ("error", None, f"solver error: {exc}")
    if status != cp.OPTIMAL:
        return (status, None, f"solver status {status!r} (only 'optimal' is a candidate)")
    grams = tuple(0.5 * (G.value + G.value.T) for G in prog.grams)
    lam = np.asarray(prog.lam.value, dtype=float) if prog.lam is not None else np.zeros(0)
    gamma = float(prog.gamma.value)
    if not (math.isfinite(gamma) and all(np.all(np.isfinite(G)) for G in grams)
            and np.all(np.isfinite(lam))):
        return ("error", None, "solver returned non-finite values")
    return (status, _Proof(gamma, grams, lam, scale, caps), "")


def _ldl_positive(G: list[list[Fraction]]) -> bool:
    """Exact test that a symmetric rational matrix is positive definite (LDL^T pivots > 0)."""
    n = len(G)
    A = [row[:] for row in G]
    for k in range(n):
        piv = A[k][k]
        if piv <= 0:
            return False
        for i in range(k + 1, n):
            f = A[i][k] / piv
            if f != 0:
                Ai, Ak = A[i], A[k]
                for j in range(k + 1, i + 1):
                    Ai[j] -= f * Ak[j]
        for i in range(k + 1, n):
            for j in range(k + 1, i):
                A[j][i] = A[i][j]
    return True


def _eig_lower_bound(G: np.ndarray, *, exact: bool) -> Any:
    """A lower bound on the smallest eigenvalue of ``G`` (proven when ``exact``)."""
    lam = float(np.linalg.eigvalsh(G)[0])
    norm = float(np.linalg.norm(G))
    margin = 1e-11 * max(norm, 1e-300) + 1e-300
    cand = lam - margin
    if not exact:
        return cand - 1e3 * G.shape[0] * np.finfo(float).eps * norm
    Gx = [[Fraction(float(x)) for x in row] for row in G]
    for _ in range(8):
        c = Fraction(cand)
        shifted = [[Gx[i][j] - (c if i == j else 0) for j in range(len(Gx))]
                   for i in range(len(Gx))]
        if _ldl_positive(shifted):
            return c
        margin *= 100.0
        cand = lam - margin
    return None


def _verify(d3: Poly, proof: _Proof, n: int, order: int, *, exact: bool) -> tuple[bool, float,
                                                                                  float]:
    """Check the SOS identity; return (holds, proven lower bound of scaled D3, ||r||_1)."""
    prog = _program(n, order, proof.caps)
    conv = Fraction if exact else float
    scale = conv(proof.scale)
    resid: dict[int, Any] = {}
    for e, c in d3.items():
        if e not in prog.index:
            return (False, -math.inf, math.inf)
        resid[prog.index[e]] = (c if exact else float(c)) * scale
    i0 = prog.index[(0,) * n]
    resid[i0] = resid.get(i0, 0) - conv(proof.gamma)
    slack: Any = conv(0)
    abs_terms: float = 0.0
    for k, i in enumerate(prog.scalar):
        lam_k = float(proof.lam[k])
        A = prog.A[i].tocoo()
        lam_x = conv(lam_k)
        for r, v in zip(A.row, A.data, strict=True):
            resid[int(r)] = resid.get(int(r), 0) - int(v) * lam_x
            abs_terms += abs(v * lam_k)
        if lam_k < 0:
            slack += lam_x
    for G, i in zip(proof.grams, prog.gram_blocks, strict=True):
        mu = _eig_lower_bound(G, exact=exact)
        if mu is None:
            return (False, -math.inf, math.inf)
        if mu < 0:
            slack += mu * G.shape[0]
        A = prog.A[i].tocoo()
        gv = G.reshape(-1, order="F")
        if exact:
            gx = [Fraction(float(x)) for x in gv]
            for r, c, v in zip(A.row, A.col, A.data, strict=True):
                resid[int(r)] = resid.get(int(r), 0) - int(v) * gx[c]
        else:
            contrib = A @ gv
            for r in range(len(contrib)):
                if contrib[r] != 0:
                    resid[r] = resid.get(r, 0) - float(contrib[r])
            abs_terms += float(np.sum(np.abs(A) @ np.abs(gv)))
    r1 = sum(abs(v) for v in resid.values())
    if not exact:
        r1 += 1e-13 * (abs_terms + sum(abs(v) for v in d3.values()) * float(scale) + 1.0)
    bound = conv(proof.gamma) + slack - r1
    return (bool(bound > 0), float(bound), float(r1))


# ----------------------------------------------------------------------------- sampling
def box_points(box: UncertaintyBox, interval: StiffnessInterval, t: np.ndarray,
               coords: tuple[str, ...]) -> np.ndarray:
    """Map normalised points of ``[0, 1]^n`` to physical parameter points.

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    t : numpy.ndarray
        Shape (N, n), normalised coordinates in the order of ``coords``.
    coords : tuple of str
        Uncertain coordinates (from :meth:`UncertaintyBox.coordinates`).

    Returns
    -------
    numpy.ndarray
        Shape (N, 4): K (N m/rad), Mgl (N m/rad), J1 and J2 (kg m^2).
    """
    ranges = box.coordinate_ranges(interval)
    out = np.empty((t.shape[0], 4))
    for j, name in enumerate(COORDINATES):
        lo, hi = ranges[name]
        out[:, j] = lo + t[:, coords.index(name)] * (hi - lo) if name in coords else lo
    return out


def point_decay_rates(gains: Gains, points: np.ndarray) -> np.ndarray:
    """Decay rates ``-max Re(root)`` of the closed loop at parameter points, 1/s.

    Parameters
    ----------
    gains : Gains
        Controller gains.
    points : numpy.ndarray
        Shape (N, 4): columns K (N m/rad), Mgl (N m/rad), J1 and J2 (kg m^2).

    Returns
    -------
    numpy.ndarray
        Shape (N,), from the eigenvalues of the companion matrices.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    K, Mgl, J1, J2 = pts.T
    J = J1 + J2
    kf1, kf2, k = gains.k * gains.f1, gains.k * gains.f2, gains.k
    w2 = (K - Mgl) / J
    c3 = np.full_like(K, kf2)
    c2 = w2 + kf1 + k * J1 * K / J
    c1 = kf2 * w2
    c0 = (kf1 * (K - Mgl) - k * Mgl * K) / J
    C = np.zeros((pts.shape[0], 4, 4))
    C[:, 0, :] = -np.stack([c3, c2, c1, c0], axis=1)
    C[:, 1, 0] = C[:, 2, 1] = C[:, 3, 2] = 1.0
    return -np.max(np.linalg.eigvals(C).real, axis=1)


def unit_samples(n: int, *, samples: int = 0, grid: int = 0, seed: int = 0) -> np.ndarray:
    """Points of the unit cube ``[0, 1]^n``: its vertices, its centre, an optional full grid and
    ``samples`` seeded uniform points, in that order.

    Parameters
    ----------
    n : int
        Dimension.
    samples : int, optional
        Number of uniform random points (default 0).
    grid : int, optional
        Points per coordinate of a full grid (default 0: none).
    seed : int, optional
        Seed of the random points.

    Returns
    -------
    numpy.ndarray
        Shape ``(m, n)``.
    """
    parts = [np.array(unit_vertices(n), dtype=float).reshape(2 ** n, n), np.full((1, n), 0.5)]
    if grid > 1:
        axis = np.linspace(0.0, 1.0, grid)
        parts.append(np.array(list(itertools.product(axis, repeat=n))).reshape(-1, n))
    if samples > 0:
        parts.append(np.random.default_rng(seed).random((samples, n)))
    return np.vstack(parts)


def sampled_box_decay(
    box: UncertaintyBox,
    interval: StiffnessInterval,
    gains: Gains,
    *,
    samples: int = 0,
    grid: int = 0,
    seed: int = 0,
) -> tuple[float, np.ndarray]:
    """Smallest decay rate over vertices, centre, a grid and random points of the box.

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    gains : Gains
        Controller gains.
    samples : int, optional
        Number of uniform random points (default 0).
    grid : int, optional
        Points per coordinate of a full grid (default 0: none).
    seed : int, optional
        Seed of the random points.

    Returns
    -------
    rate : float
        The smallest sampled decay rate, 1/s: an *upper* bound on the robust rate.
    point : numpy.ndarray
        Where it occurs: (K, Mgl, J1, J2).
    """
    coords = box.coordinates(interval)
    t = unit_samples(len(coords), samples=samples, grid=grid, seed=seed)
    pts = box_points(box, interval, t, coords)
    rates = point_decay_rates(gains, pts)
    i = int(np.argmin(rates))
    return float(rates[i]), pts[i]


# ----------------------------------------------------------------------------- certificate
@dataclass(frozen=True, slots=True)
class BoxCertificate:
    """Outcome of the convex certificate of fixed gains over a box of uncertain parameters.

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    gains : Gains
        The gains (their exact binary values were certified).
    certified : bool
        Whether some decay rate was proven over the whole box.
    decay_rate : float
        Proven lower bound on the decay rate over the box, 1/s (NaN if not certified).
    sampled_decay_rate : float
        Smallest decay rate found at the box's vertices and centre, 1/s: an upper bound on the
        true robust rate.
    upper_bound : float
        ``min over the box of w = sqrt((K - Mgl)/J)``, 1/s: no gains exceed it.
    coordinates : tuple of str
        Uncertain box coordinates, among ``("K", "Mgl", "J1", "J2")``.
    order : int
        SOS relaxation order (multipliers of degree up to ``2 * order``).
    margin : float
        Proven lower bound of the normalised D3 over the box at ``decay_rate`` (NaN if not
        certified).
    residual : float
        ``||r||_1`` of the exact polynomial-identity residual at ``decay_rate``.
    solves : int
        Conic solves run.
    reason : str
        Why the certificate failed (empty when certified).
    wall_time : float
        Time taken, s.
    method : str
        :data:`METHOD`.
    """

    box: UncertaintyBox
    interval: StiffnessInterval
    gains: Gains
    certified: bool
    decay_rate: float
    sampled_decay_rate: float
    upper_bound: float
    coordinates: tuple[str, ...]
    order: int
    margin: float
    residual: float
    solves: int
    reason: str
    wall_time: float
    method: str = METHOD

    @property
    def robustly_stable(self) -> bool:
        """Whether the gains are proven to stabilise every point of the box."""
        return self.certified and self.decay_rate > 0.0

    @property
    def gap(self) -> float:
        """``sampled_decay_rate - decay_rate``, 1/s: how much the proof may leave on the table."""
        return self.sampled_decay_rate - self.decay_rate if self.certified else math.nan


def _default_order(box: UncertaintyBox, interval: StiffnessInterval, gains: Gains) -> int:
    w = box.foot_mode_bound(interval)
    deg = max(_degree(box_polynomials(box, interval, gains, a)[2]) for a in (0.0, 0.37 * w))
    return max(1, math.ceil(deg / 2))


def _check(box: UncertaintyBox, interval: StiffnessInterval, gains: Gains, a: float,
           order: int, *, exact: bool) -> tuple[bool, str, float, float, int]:
    """(holds, reason, margin, residual, solves) for shift ``a``."""
    coords, qs, d3 = box_polynomials(box, interval, gains, a, exact=exact)
    n = len(coords)
    if not _coefficients_positive(qs, n):
        return (False, "a Hurwitz coefficient is not positive at some vertex", math.nan,
                math.nan, 0)
    if n == 0:
        ok = bool(d3.get((), 0) > 0)
        return (ok, "" if ok else "D3 is not positive", float(d3.get((), 0)), 0.0, 0)
    d3f = d3 if not exact else {e: float(c) for e, c in d3.items()}
    _status, proof, reason = _solve_sos(d3f, n, order)
    if proof is None:
        return (False, reason, math.nan, math.nan, 1)
    ok, bound, r1 = _verify(d3, proof, n, order, exact=exact)
    if not ok:
        return (False, f"re-check failed: proven bound {bound:.3g} <= 0", bound, r1, 1)
    return (True, "", bound, r1, 1)


def certify_box(
    box: UncertaintyBox,
    interval: StiffnessInterval,
    gains: Gains,
    *,
    order: int | None = None,
    rtol: float = 1e-6,
    max_solves: int = 80,
) -> BoxCertificate:
    """Prove a lower bound on the decay rate of ``gains`` at every point of the box.

    Bisection on the shift ``a``: each step proves (or fails to prove) that every closed-loop
    root lies left of ``-a`` for all parameters in the box, by exact vertex tests of the shifted
    coefficients and a re-verified SOS certificate of D3 (see the module docstring). The final
    rate is re-proven in exact rational arithmetic.

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    interval : StiffnessInterval
        Stiffness interval, N m/rad; ``K_min`` must exceed the box's largest Mgl.
    gains : Gains
        Controller gains.
    order : int, optional
        SOS relaxation order; default ``ceil(deg(D3) / 2)`` (1 for K and Mgl).
    rtol : float, optional
        Bisection tolerance, relative to the foot-mode bound (default 1e-6).
    max_solves : int, optional
        Cap on conic solves (default 80).

    Returns
    -------
    BoxCertificate
        ``certified`` is False when no rate could be proven (solver status other than
        ``optimal``, a failed re-check, or gains unstable somewhere in the box).

    Raises
    ------
    InfeasibleIntervalError
        If ``K_min`` does not exceed the largest Mgl in the box.
    """
    t0 = time.perf_counter()
    w_bound = box.foot_mode_bound(interval)
    if order is None:
        order = _default_order(box, interval, gains)
    order = int(order)
    sampled, _ = sampled_box_decay(box, interval, gains)
    coords = box.coordinates(interval)
    solves = 0
    reasons: list[str] = []
    a_fail = min(sampled, w_bound)
    span = max(0.05 * abs(a_fail), 1e-3 * w_bound)
    a_ok = None
    best: tuple[float, float] = (math.nan, math.nan)
    for _ in range(12):
        a_try = a_fail - span
        ok, reason, margin, resid, ns = _check(box, interval, gains, a_try, order, exact=False)
        solves += ns
        if ok:
            a_ok, best = a_try, (margin, resid)
            break
        reasons.append(reason)
        a_fail = a_try
        span *= 4.0
    if a_ok is not None:
        while a_fail - a_ok > rtol * w_bound and solves < max_solves:
            mid = 0.5 * (a_ok + a_fail)
            ok, reason, margin, resid, ns = _check(box, interval, gains, mid, order, exact=False)
            solves += ns
            if ok:
                a_ok, best = mid, (margin, resid)
            else:
                a_fail = mid
        # The proof of record: exact rational re-check, stepping down if rounding bites.
        step = max(a_fail - a_ok, rtol * w_bound)
        proven = None
        for _ in range(6):
            ok, reason, margin, resid, ns = _check(box, interval, gains, a_ok, order, exact=True)
            solves += ns
            if ok:
                proven, best = a_ok, (margin, resid)
                break
            reasons.append(f"exact re-check: {reason}")
            a_ok -= step
            step *= 4.0
        a_ok = proven
    certified = a_ok is not None
    return BoxCertificate(
        box=box,
        interval=interval,
        gains=gains,
        certified=certified,
        decay_rate=float(a_ok) if certified else math.nan,
        sampled_decay_rate=sampled,
        upper_bound=w_bound,
        coordinates=coords,
        order=order,
        margin=best[0] if certified else math.nan,
        residual=best[1] if certified else math.nan,
        solves=solves,
        reason="" if certified else ("; ".join(dict.fromkeys(reasons)) or "no rate proven"),
        wall_time=time.perf_counter() - t0,
    )
