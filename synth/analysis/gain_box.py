"""Exact pole-region tests over a box of gains and stiffness: the Hermite-Bernstein method.

The closed-loop coefficients (Eq. 31) are multi-affine in the coordinates ``x = (f1, f2, k, K)``.
Each pole-region question used by synth is turned into "is a quartic ``q_x(z)`` Hurwitz for every
``x`` in a box", where the coefficients of ``q_x`` are affine in those of ``P`` and hence again
multi-affine in ``x``:

- decay rate ``a``: ``q(z) = P(z - a)`` (shift);
- damping ratio ``zeta``: ``q(z) = P(w z)`` with ``w`` a rational point of the unit circle at
  angle ``gamma``, ``sin(gamma) = zeta`` (rotation; see :mod:`synth.analysis.pole_regions`);
- largest modulus ``omega``: ``q(z) = (1 - z)^4 P(omega (1 + z)/(1 - z))`` (Moebius map of the
  disk ``|s| < omega`` onto the left half-plane).

**Hermite matrix.** A polynomial ``q`` of degree n (complex coefficients allowed) is Hurwitz iff
its Hermite matrix ``H(q)`` is positive definite (Hermite-Fujiwara), where

    (q(z) conj(q)(u) - q#(z) conj(q#)(u)) / (z + u) = sum_jk H_jk z^j u^k,
    q#(z) = conj(q(-conj(z))).

``H`` is a Hermitian form in the coefficients of ``q``: ``H(q) = F(q, q)`` with ``F`` linear in
its first argument and conjugate-linear in its second.

**Bernstein expansion.** On a box, ``q_x`` is multi-affine, so it is the multilinear
interpolation of its values ``q_v`` at the 2^d vertices. Then ``H(q_x)`` has degree at most two
in each coordinate, and its Bernstein coefficients (degree 2 per coordinate) are
``H_beta = sum_{v + v' = beta} F(q_v, q_v') / 2^{#(beta_i = 1)}``. Since the Bernstein basis
functions are nonnegative and sum to one, ``H(q_x)`` is a convex combination of the
``H_beta``: if every ``H_beta`` is positive definite, so is every ``H(q_x)``, and every ``q_x``
is Hurwitz. Boxes where this fails are halved (the enclosure converges as the boxes shrink).

The search for a level (decay rate, damping, radius) runs in floating point; the final test runs
in exact integer arithmetic on the exact binary values of every float involved (vertex
coefficients are scaled to integers, positive-definiteness is decided by fraction-free Bareiss
elimination over the Gaussian integers), so a certified level is proven for the printed numbers.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from synth.errors import CertificateError, ParameterError
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients

__all__ = [
    "Box",
    "GainBox",
    "LevelSearch",
    "hermite_matrix",
    "search_level",
]

Box = tuple[tuple[Fraction, Fraction], ...]
"""Ranges of ``(f1, f2, k, K)`` (and ``Mgl`` when uncertain) as exact rationals."""

Transform = Callable[[tuple[Any, Any, Any, Any], Any, bool], list[Any]]
"""``(c3, c2, c1, c0), level, exact -> ascending coefficients [q0, ..., q4]`` (per vertex)."""


@dataclass(frozen=True, slots=True)
class GainBox:
    """The set of gains ``f1 (1 +- t) x f2 (1 +- t) x k (1 +- t)`` and stiffnesses ``K``.

    Parameters
    ----------
    gains : Gains
        Nominal gains.
    tolerance : float
        Relative gain error t, in [0, 0.5]; 0 is the nominal gains alone.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    mgl : tuple of Fraction or None, optional
        Exact range of the gravity stiffness M g l, N m/rad, when it is uncertain (an
        ``[uncertainty]`` box in M, g, l; the coefficients are affine in Mgl); None: the
        robot's own Mgl.
    """

    gains: Gains
    tolerance: float
    interval: StiffnessInterval
    mgl: tuple[Fraction, Fraction] | None = None

    def __post_init__(self) -> None:
        t = float(self.tolerance)
        if not 0.0 <= t <= 0.5:
            raise ParameterError(f"gain tolerance must be in [0, 0.5], got {t!r}.")
        object.__setattr__(self, "tolerance", t)

    def ranges(self) -> Box:
        """Exact ranges of ``(f1, f2, k, K)`` covering the box of the printed floats.

        With a tolerance, each gain range ``g (1 +- t)`` (exact) is widened outwards to ends
        with at most 32 significant bits (by less than 2^-31 of its value): a proof over the
        wider box holds over the stated one, and short numbers keep the exact arithmetic fast.

        Returns
        -------
        tuple
            Four ``(lo, hi)`` pairs of :class:`fractions.Fraction`.
        """
        t = Fraction(self.tolerance)
        out = []
        for g in self.gains.as_tuple():
            a, b = Fraction(g) * (1 - t), Fraction(g) * (1 + t)
            lo, hi = min(a, b), max(a, b)
            if t > 0:
                lo, hi = _short(lo, down=True), _short(hi, down=False)
            out.append((lo, hi))
        out.append((Fraction(self.interval.K_min), Fraction(self.interval.K_max)))
        if self.mgl is not None:
            out.append((Fraction(self.mgl[0]), Fraction(self.mgl[1])))
        return tuple(out)

    def corners(self) -> list[Gains]:
        """The 2^3 corner gains (1 when the tolerance is 0).

        Returns
        -------
        list of Gains
            Corner gains as floats (rounded to nearest).
        """
        if self.tolerance == 0.0:
            return [self.gains]
        t = self.tolerance
        f1, f2, k = self.gains.as_tuple()
        return [Gains(f1 * (1 + s1 * t), f2 * (1 + s2 * t), k * (1 + s3 * t))
                for s1 in (-1, 1) for s2 in (-1, 1) for s3 in (-1, 1)]


def _short(x: Fraction, *, down: bool, bits: int = 32) -> Fraction:
    """``x`` rounded down (or up) to a dyadic rational with ``bits`` significant bits."""
    if x == 0:
        return x
    e = math.floor(math.log2(abs(x))) - bits + 1
    scaled = x / Fraction(2) ** e
    n = math.floor(scaled) if down else math.ceil(scaled)
    return Fraction(n) * Fraction(2) ** e


def _short_float(x: float, bits: int = 32) -> float:
    """``x`` rounded to ``bits`` significant bits (a float, exactly representable)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    m, e = math.frexp(x)
    return math.ldexp(round(m * 2.0**bits), e - bits)


# --------------------------------------------------------------------------------------------
# Hermite matrix and its Bernstein coefficients
# --------------------------------------------------------------------------------------------


def _divide(N_re: Any, N_im: Any | None) -> tuple[Any, Any | None]:
    """Solve ``N_jk = H_{j-1,k} + H_{j,k-1}`` for ``H`` (the division by ``z + u``).

    Works on arrays of shape ``(..., 5, 5)`` (float or object); returns ``(..., 4, 4)``.
    """
    shape = (*N_re.shape[:-2], 4, 4)
    parts = []
    for N in (N_re, N_im):
        if N is None:
            parts.append(None)
            continue
        H = np.zeros(shape, dtype=N.dtype)
        if N.dtype == object:
            H[...] = 0
        for j in range(4):
            for m in range(4):
                H[..., j, m] = N[..., j, m + 1] - (H[..., j - 1, m + 1] if j and m < 3 else 0)
        parts.append(H)
    return parts[0], parts[1]


def hermite_matrix(q: Sequence[complex]) -> np.ndarray:
    """Hermite matrix of a quartic with ascending coefficients ``q`` (floating point).

    Parameters
    ----------
    q : sequence of complex
        ``[q0, q1, q2, q3, q4]``, ``q4 != 0``.

    Returns
    -------
    numpy.ndarray
        The 4x4 Hermitian matrix; positive definite iff ``q`` is Hurwitz.
    """
    v = np.asarray(q, dtype=complex)
    O = np.outer(v, v.conj())
    N = O - _SIGN * O.conj()
    H, _ = _divide(N, None)
    return H


_SIGN = np.array([[(-1.0) ** (j + k) for k in range(5)] for j in range(5)])
_ODD = (1.0 - _SIGN) / 2.0  # 1 where j + k is odd
_EVEN = (1.0 + _SIGN) / 2.0


@functools.lru_cache(maxsize=8)
def _pairs(d: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Ordered vertex pairs ``(v, v')`` sorted by ``beta = v + v'``; returns the flat pair
    indices ``v * V + v'``, the start of each beta's group, and the number of betas."""
    V = 2**d
    keyed = []
    for v in range(V):
        for w in range(V):
            beta = 0
            for i in range(d):
                beta = 3 * beta + ((v >> (d - 1 - i)) & 1) + ((w >> (d - 1 - i)) & 1)
            keyed.append((beta, v * V + w))
    keyed.sort()
    order = np.array([p for _, p in keyed], dtype=np.intp)
    betas = [b for b, _ in keyed]
    starts = np.array([i for i in range(len(betas)) if i == 0 or betas[i] != betas[i - 1]],
                      dtype=np.intp)
    return order, starts, 3**d


def _bernstein_float(Q: np.ndarray) -> np.ndarray:
    """Bernstein coefficients (up to positive factors) of ``H(q_x)``: ``(3^d, 4, 4)``."""
    V = Q.shape[0]
    d = V.bit_length() - 1
    order, starts, _ = _pairs(d)
    Oall = Q[:, None, :, None] * Q.conj()[None, :, None, :]
    O = np.add.reduceat(Oall.reshape(V * V, 5, 5)[order], starts, axis=0)
    N = O - _SIGN * O.conj()
    H, _ = _divide(N, None)
    return H


def _pd_float(H: np.ndarray) -> np.ndarray:
    """Which of a stack of Hermitian matrices are (numerically, with a margin) definite."""
    lam = np.linalg.eigvalsh(H)
    scale = np.max(np.abs(lam), axis=-1)
    return lam[..., 0] > 1e-12 * scale


def _bernstein_exact(Q_re: list[list[Any]], Q_im: list[list[Any]] | None) -> tuple[Any, Any]:
    """Integer Bernstein coefficients of ``H`` (up to positive factors): real and imaginary
    parts as lists ``[beta][j][k]`` of 4x4 integer matrices.

    The sums over vertex pairs ``v + v' = beta`` are products of multi-affine polynomials; a
    Kronecker substitution (``y_i -> X^(3^i)``, no carries since each degree is at most 2) makes
    them univariate products done by FLINT.
    """
    from flint import fmpz_poly

    V = len(Q_re)
    d = V.bit_length() - 1
    nb = 3**d
    expo = [sum(((v >> (d - 1 - i)) & 1) * 3 ** (d - 1 - i) for i in range(d)) for v in range(V)]

    def polys(Q: list[list[Any]]) -> list[Any]:
        out = []
        for j in range(5):
            c = [0] * (expo[-1] + 1)
            for v in range(V):
                c[expo[v]] = Q[v][j]
            out.append(fmpz_poly(c))
        return out

    def coeffs(p: Any) -> list[Any]:
        c = p.coeffs()
        return c + [0] * (nb - len(c))

    R = polys(Q_re)
    I = polys(Q_im) if Q_im is not None else None
    zero = fmpz_poly([])
    # N_jk = O_jk - (-1)^(j+k) conj(O_jk): real part on odd j+k, imaginary part on even j+k
    N_re = [[zero] * 5 for _ in range(5)]
    N_im = [[zero] * 5 for _ in range(5)]
    for j in range(5):
        for k in range(1, 5):
            if (j + k) % 2:
                N_re[j][k] = R[j] * R[k] if I is None else R[j] * R[k] + I[j] * I[k]
            elif I is not None:
                N_im[j][k] = I[j] * R[k] - R[j] * I[k]

    def divide(N: list[list[Any]]) -> list[list[list[Any]]]:
        H = [[zero] * 4 for _ in range(4)]
        for j in range(4):
            for m in range(4):
                H[j][m] = N[j][m + 1] - H[j - 1][m + 1] if j and m < 3 else N[j][m + 1]
        cs = [[coeffs(H[j][m]) for m in range(4)] for j in range(4)]
        return [[[cs[j][m][b] for m in range(4)] for j in range(4)] for b in range(nb)]

    return divide(N_re), (divide(N_im) if I is not None else None)


def _pd_exact(A: Any, B: Any | None) -> bool:
    """Exact positive-definiteness of the Hermitian integer matrix ``A + i B`` (4x4):
    fraction-free Bareiss elimination over the Gaussian integers; the pivots are the leading
    principal minors (Sylvester's criterion)."""
    n = 4
    re = [list(row) for row in A]
    im = [list(row) for row in B] if B is not None else None
    prev = 1
    for k in range(n):
        p = re[k][k]
        if p <= 0 or (im is not None and im[k][k] != 0):
            return False
        for i in range(k + 1, n):
            for j in range(k + 1, n):
                if im is None:
                    re[i][j] = (re[i][j] * p - re[i][k] * re[k][j]) // prev
                else:
                    a, b = re[i][k], im[i][k]
                    c, e = re[k][j], im[k][j]
                    pr = re[i][j] * p - (a * c - b * e)
                    pi = im[i][j] * p - (a * e + b * c)
                    re[i][j], im[i][j] = pr // prev, pi // prev
        prev = p
    return True


# --------------------------------------------------------------------------------------------
# Vertex coefficients and the box test
# --------------------------------------------------------------------------------------------


def _free(box: Box) -> list[int]:
    return [i for i, (lo, hi) in enumerate(box) if lo < hi]


def _vertices(box: Box, exact: bool) -> list[tuple[Any, ...]]:
    """Vertices of the box over its free coordinates (fixed ones at their value)."""
    free = _free(box)
    conv = _q if exact else float
    out = []
    for v in range(2 ** len(free)):
        point = [conv(lo) for lo, _ in box]
        for i, axis in enumerate(free):
            if (v >> (len(free) - 1 - i)) & 1:
                point[axis] = conv(box[axis][1])
        out.append(tuple(point))
    return out


def _q(x: Any) -> Any:
    """An exact rational (python-flint ``fmpq``, about 15 times faster than ``Fraction``)."""
    from flint import fmpq

    f = Fraction(x)
    return fmpq(f.numerator, f.denominator)


def _robot_data(robot: Robot, exact: bool) -> tuple[Any, Any, Any]:
    conv = _q if exact else float
    M, g, l = conv(robot.M), conv(robot.g), conv(robot.l)
    J1, J2 = conv(robot.J1), conv(robot.J2)
    return M * g * l, J1 + J2, J1


def _coefficients(robot: Robot, box: Box, exact: bool) -> list[tuple[Any, Any, Any, Any]]:
    Mgl, J, J1 = _robot_data(robot, exact)
    out = []
    for point in _vertices(box, exact):
        f1, f2, k, K = point[:4]
        m = point[4] if len(point) > 4 else Mgl
        out.append(closed_loop_coefficients(m, J, J1, k * f1, k * f2, k, K))
    return out


def _to_integers(rows: list[list[Any]]) -> list[list[Any]]:
    """Scale exact rationals (``fmpq``) by their common denominator: integers (``fmpz``)."""
    from flint import fmpz

    den = fmpz(1)
    for row in rows:
        for x in row:
            den = den.lcm(x.q)
    return [[(x * den).p for x in row] for row in rows]


def _split(box: Box, axis: int | None = None) -> tuple[Box, Box]:
    """Halve the box along ``axis``, or along its relatively widest free coordinate."""
    best = axis
    if best is None:
        width = -1.0
        for i, (lo, hi) in enumerate(box):
            if lo < hi:
                w = float(hi - lo) / max(abs(float(lo + hi)) / 2.0, 1e-300)
                if w > width:
                    best, width = i, w
    lo, hi = box[best]
    mid = (lo + hi) / 2
    left = tuple((lo, mid) if i == best else r for i, r in enumerate(box))
    right = tuple((mid, hi) if i == best else r for i, r in enumerate(box))
    return left, right


def _split_axis(box: Box, failing: np.ndarray) -> int:
    """The free coordinate to halve: the one most often at a middle Bernstein index among the
    coefficients that are not definite (ties: the relatively widest)."""
    free = _free(box)
    d = len(free)
    counts = np.zeros(d)
    for b in np.flatnonzero(failing):
        for i in range(d):
            if (b // 3 ** (d - 1 - i)) % 3 == 1:
                counts[i] += 1
    widths = [float(box[a][1] - box[a][0]) / max(abs(float(sum(box[a]))) / 2.0, 1e-300)
              for a in free]
    i = max(range(d), key=lambda i: (counts[i], widths[i]))
    return free[i]


@dataclass(frozen=True, slots=True)
class _Region:
    transform: Transform
    complex_valued: bool
    leading_positive: bool  # check q4 > 0 at every vertex (degree stays 4)


def _box_float(robot: Robot, region: _Region, box: Box, level: float,
               cache: dict) -> tuple[bool, bool, int | None]:
    """Float test of one box: ``(proved, corner_fails, axis to split)``."""
    key = box
    cs = cache.get(key)
    if cs is None:
        cs = _coefficients(robot, box, exact=False)
        cache[key] = cs
    Q = np.array([region.transform(c, level, False) for c in cs],
                 dtype=complex if region.complex_valued else float)
    if not np.all(np.isfinite(Q)):
        return False, True, None
    if region.leading_positive and np.any(Q[:, 4].real <= 0):
        return False, True, None
    top, bottom = np.max(np.abs(Q[:, 4])), np.max(np.abs(Q[:, 0]))
    if top > 0 and bottom > 0:
        Q = Q * (bottom / top) ** (np.arange(5) / 4.0)
    Q = Q / np.max(np.abs(Q))
    H = _bernstein_float(Q)
    ok = _pd_float(H)
    if np.all(ok):
        return True, False, None
    d = len(_free(box))
    corner_idx = [b for b in range(3**d) if all(((b // 3**i) % 3) != 1 for i in range(d))]
    if not np.all(ok[corner_idx]):
        return False, True, None
    return False, False, _split_axis(box, ~ok)


def _box_exact(robot: Robot, region: _Region, box: Box, level: Any) -> bool:
    cs = _coefficients(robot, box, exact=True)
    rows = [region.transform(c, level, True) for c in cs]
    if region.complex_valued:
        re = _to_integers([[x[0] for x in r] + [x[1] for x in r] for r in rows])
        Q_re = [r[:5] for r in re]
        Q_im = [r[5:] for r in re]
    else:
        Q_re, Q_im = _to_integers(rows), None
    if region.leading_positive and any(r[4] <= 0 for r in Q_re):
        return False
    A, B = _bernstein_exact(Q_re, Q_im)
    return all(_pd_exact(A[b], None if B is None else B[b]) for b in range(len(A)))


def _test_float(robot: Robot, region: _Region, box: Box, level: float, max_boxes: int,
                cache: dict, start: list[Box] | None = None) -> tuple[bool, list[Box]]:
    """Float screening with subdivision, from ``start`` (a partition of the box; default the box
    itself): ``(passed, leaves)``."""
    stack, leaves, count = list(start) if start else [box], [], 0
    while stack:
        b = stack.pop()
        count += 1
        if count > max_boxes:
            return False, []
        proved, corner, axis = _box_float(robot, region, b, level, cache)
        if proved:
            leaves.append(b)
        elif corner:
            return False, []
        else:
            stack.extend(_split(b, axis))
    return True, leaves


def _test_exact(robot: Robot, region: _Region, leaves: list[Box], level: Any,
                max_boxes: int) -> tuple[bool, int]:
    """Exact test over the leaves (split further where needed): ``(proved, boxes)``."""
    stack, count = list(leaves), 0
    while stack:
        b = stack.pop()
        count += 1
        if count > max_boxes:
            return False, count
        if not _box_exact(robot, region, b, level):
            if not _free(b):
                return False, count
            stack.extend(_split(b))
    return True, count


@dataclass(frozen=True, slots=True)
class LevelSearch:
    """Outcome of :func:`search_level`.

    Parameters
    ----------
    level : float or None
        The hardest level proven exactly (None if not even ``easy`` was proven).
    failed : float
        The easiest level the float search could not prove (the bracket's other end).
    boxes : int
        Boxes in the exact proof.
    """

    level: float | None
    failed: float
    boxes: int


def search_level(
    robot: Robot,
    region: _Region,
    box: Box,
    *,
    easy: float,
    hard: float,
    rtol: float,
    max_iter: int = 80,
    max_boxes: int = 300,
    max_exact_boxes: int = 2000,
) -> LevelSearch:
    """Bisection on a level between ``easy`` (expected to pass) and ``hard`` (fails), float
    screening, then an exact proof at the hardest level found.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    region : _Region
        The pole-region transform.
    box : Box
        Exact ranges of ``(f1, f2, k, K)``.
    easy, hard : float
        Bracket of the level.
    rtol : float
        Relative width at which the bisection stops.
    max_iter : int, optional
        Bisection steps at most.
    max_boxes : int, optional
        Boxes per float test; a test that needs more counts as failed.
    max_exact_boxes : int, optional
        Boxes in the exact proof at most.

    Returns
    -------
    LevelSearch
        The proven level and the bracket.

    Raises
    ------
    CertificateError
        If the exact test refutes every level the float search proposes.
    """
    cache: dict = {}
    easy, hard = _short_float(easy), _short_float(hard)
    ok, leaves = _test_float(robot, region, box, easy, max_boxes, cache)
    if not ok:
        # widen towards easier levels a few times before giving up
        step = easy - hard
        for _ in range(20):
            easy = _short_float(easy + step)
            step *= 2.0
            ok, leaves = _test_float(robot, region, box, easy, max_boxes, cache)
            if ok:
                break
        else:
            return LevelSearch(level=None, failed=easy, boxes=0)
    lo, hi, lo_leaves = easy, hard, leaves
    for _ in range(max_iter):
        if abs(hi - lo) <= rtol * max(abs(lo), abs(hi), 1e-300):
            break
        mid = _short_float(0.5 * (lo + hi))
        if mid in (lo, hi):
            break
        ok, leaves = _test_float(robot, region, box, mid, max_boxes, cache, lo_leaves)
        if ok:
            lo, lo_leaves = mid, leaves
        else:
            hi = mid
    width = max(abs(hi - lo), rtol * max(abs(lo), 1e-300))
    direction = 1.0 if easy > hard else -1.0
    for _ in range(30):
        proved, boxes = _test_exact(robot, region, lo_leaves, _q(lo), max_exact_boxes)
        if proved:
            return LevelSearch(level=lo, failed=hi, boxes=boxes)
        lo = _short_float(lo + direction * width)
        width *= 2.0
        ok, leaves = _test_float(robot, region, box, lo, max_boxes, cache)
        lo_leaves = leaves if ok else [box]
    raise CertificateError(
        "the exact Hermite-Bernstein test refuted every level the float search proposed; "
        "please report this case."
    )
