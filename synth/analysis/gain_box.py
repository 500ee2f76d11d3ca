"""Exact pole-region tests over a box of gains, stiffness and loop parameters: Hermite-Bernstein.

The division-free characteristic coefficients of a loop (:meth:`synth.model.loop.LoopModel.
numerators`: for the compliant-sole family ``(ta s + 1)(ts s + 1) Den + k (...)``) are
multi-affine in the box coordinates ``x = (f1, f2, k, K, Mgl, J1, J2, ta, ts)`` (those that are
not fixed). Each pole-region question used by synth is turned into "is a polynomial ``q_x(z)`` of
degree n Hurwitz for every ``x`` in a box", where the coefficients of ``q_x`` are linear in those
of ``P`` and hence again multi-affine in ``x``:

- decay rate ``a``: ``q(z) = P(z - a)`` (shift);
- damping ratio ``zeta``: ``q(z) = P(w z)`` with ``w`` a rational point of the unit circle at
  angle ``gamma``, ``sin(gamma) = zeta`` (rotation; see :mod:`synth.analysis.pole_regions`);
- largest modulus ``omega``: ``q(z) = (1 - z)^n P(omega (1 + z)/(1 - z))`` (Moebius map of the
  disk ``|s| < omega`` onto the left half-plane).

``P`` is not divided by its leading coefficient (``J ta ts``, which varies over the box when an
inertia or a lag does): the tests below hold for a non-monic polynomial, and a positive definite
Hermite matrix itself proves that the degree stays n.

**Hermite matrix.** A polynomial ``q`` of degree n (complex coefficients allowed) is Hurwitz iff
its Hermite matrix ``H(q)`` (n x n) is positive definite (Hermite-Fujiwara), where

    (q(z) conj(q)(u) - q#(z) conj(q#)(u)) / (z + u) = sum_jk H_jk z^j u^k,
    q#(z) = conj(q(-conj(z))).

``H`` is a Hermitian form in the coefficients of ``q``: ``H(q) = F(q, q)`` with ``F`` linear in
its first argument and conjugate-linear in its second. If the coefficient of ``z^n`` vanishes,
the last row and column of ``H`` vanish, so ``H > 0`` also proves the degree is n.

**Bernstein expansion.** On a box, ``q_x`` is multi-affine, so it is the multilinear
interpolation of its values ``q_v`` at the 2^d vertices. Then ``H(q_x)`` has degree at most two
in each coordinate, and its Bernstein coefficients (degree 2 per coordinate) are
``H_beta = sum_{v + v' = beta} F(q_v, q_v') / 2^{#(beta_i = 1)}``. Since the Bernstein basis
functions are nonnegative and sum to one, ``H(q_x)`` is a convex combination of the
``H_beta``: if every ``H_beta`` is positive definite, so is every ``H(q_x)``, and every ``q_x``
is Hurwitz of degree n. Boxes where this fails are halved (the enclosure converges as the boxes
shrink).

The search for a level (decay rate, damping, radius) runs in floating point; the final test runs
in exact integer arithmetic on the exact binary values of every float involved (vertex
coefficients are scaled to integers, positive-definiteness is decided by fraction-free Bareiss
elimination over the Gaussian integers), so a certified level is proven for the printed numbers.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from synth.errors import CertificateError, ParameterError
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot, StiffnessInterval

__all__ = [
    "GAIN_AXES",
    "LOOP_AXES",
    "Box",
    "BoxSpace",
    "GainBox",
    "LevelSearch",
    "hermite_matrix",
    "parameter_axes",
    "search_level",
]

Box = tuple[tuple[Fraction, Fraction], ...]
"""Ranges of the box axes (``(f1, f2, k, K)``, then the uncertain loop coordinates) as exact
rationals."""

GAIN_AXES: tuple[str, ...] = ("f1", "f2", "k", "K")
"""The first four axes of every box: the gains and the sole stiffness."""

LOOP_AXES: tuple[str, ...] = ("Mgl", "J1", "J2", "ta", "ts")
"""Loop coordinates that may be box axes, in the order they follow ``GAIN_AXES``."""

Transform = Callable[[Any, Any, bool], Any]
"""``coefficients, level, exact -> transformed ascending coefficients`` (all vertices at once:
an ``(V, n + 1)`` float array, or a list of V lists of exact rationals)."""

ParameterRanges = tuple[tuple[str, Fraction, Fraction], ...]
"""Uncertain loop coordinates with their exact ranges, ``((name, lo, hi), ...)``."""


def parameter_axes(mgl: tuple[Any, Any] | None = None,
                   parameters: Mapping[str, tuple[Any, Any]] | Sequence[tuple[str, Any, Any]]
                   | None = None) -> ParameterRanges:
    """The uncertain loop coordinates of a box, in the canonical order of :data:`LOOP_AXES`.

    Parameters
    ----------
    mgl : tuple or None, optional
        Range of M g l, N m/rad (the older spelling of ``parameters={"Mgl": ...}``).
    parameters : mapping or sequence, optional
        ``{name: (lo, hi)}`` or ``((name, lo, hi), ...)`` for any of :data:`LOOP_AXES`
        (units: N m/rad, kg m^2, s). A zero-width range is a fixed value and is dropped.

    Returns
    -------
    tuple
        ``((name, lo, hi), ...)`` with exact :class:`fractions.Fraction` ends.

    Raises
    ------
    ParameterError
        For an unknown name, a name given twice, or an inverted or non-positive range.
    """
    items: list[tuple[str, Any, Any]] = []
    if parameters is not None:
        if isinstance(parameters, Mapping):
            items += [(n, r[0], r[1]) for n, r in parameters.items()]
        else:
            items += [tuple(p) for p in parameters]  # type: ignore[misc]
    if mgl is not None:
        items.append(("Mgl", mgl[0], mgl[1]))
    seen: dict[str, tuple[Fraction, Fraction]] = {}
    for name, lo, hi in items:
        if name not in LOOP_AXES:
            raise ParameterError(
                f"box coordinate {name!r} is not a loop coordinate; expected one of "
                f"{', '.join(LOOP_AXES)}.")
        if name in seen:
            raise ParameterError(f"box coordinate {name!r} is given twice (mgl= and "
                                 "parameters= name the same coordinate: give it once).")
        a, b = Fraction(lo), Fraction(hi)
        if not 0 < a <= b:
            raise ParameterError(
                f"box coordinate {name} must have 0 < lo <= hi, got [{float(a)!r}, "
                f"{float(b)!r}].")
        seen[name] = (a, b)
    return tuple((n, *seen[n]) for n in LOOP_AXES if n in seen and seen[n][0] < seen[n][1])


@dataclass(frozen=True, slots=True)
class GainBox:
    """The set of gains ``f1 (1 +- t) x f2 (1 +- t) x k (1 +- t)``, stiffnesses ``K`` and the
    uncertain loop coordinates.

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
        ``[uncertainty]`` box in M, g, l); None: the loop's own Mgl.
    parameters : tuple, optional
        Further uncertain loop coordinates ``((name, lo, hi), ...)`` among :data:`LOOP_AXES`
        (see :func:`parameter_axes`): J1, J2 (kg m^2), ta, ts (s), or Mgl.
    """

    gains: Gains
    tolerance: float
    interval: StiffnessInterval
    mgl: tuple[Fraction, Fraction] | None = None
    parameters: ParameterRanges = ()

    def __post_init__(self) -> None:
        t = float(self.tolerance)
        if not 0.0 <= t <= 0.5:
            raise ParameterError(f"gain tolerance must be in [0, 0.5], got {t!r}.")
        object.__setattr__(self, "tolerance", t)
        object.__setattr__(self, "parameters", parameter_axes(self.mgl, self.parameters))
        object.__setattr__(self, "mgl", None)

    @property
    def axes(self) -> tuple[str, ...]:
        """Names of the axes of :meth:`ranges`: ``f1, f2, k, K``, then the loop coordinates."""
        return (*GAIN_AXES, *(p[0] for p in self.parameters))

    def ranges(self) -> Box:
        """Exact ranges of the axes covering the box of the printed floats.

        With a tolerance, each gain range ``g (1 +- t)`` (exact) is widened outwards to ends
        with at most 32 significant bits (by less than 2^-31 of its value): a proof over the
        wider box holds over the stated one, and short numbers keep the exact arithmetic fast.

        Returns
        -------
        tuple
            One ``(lo, hi)`` pair of :class:`fractions.Fraction` per axis.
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
        out += [(lo, hi) for _, lo, hi in self.parameters]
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


def _divide(N: Any) -> Any:
    """Solve ``N_jk = H_{j-1,k} + H_{j,k-1}`` for ``H`` (the division by ``z + u``).

    Works on arrays of shape ``(..., n + 1, n + 1)`` (float, complex or object); returns
    ``(..., n, n)``.
    """
    n = N.shape[-1] - 1
    H = np.zeros((*N.shape[:-2], n, n), dtype=N.dtype)
    if N.dtype == object:
        H[...] = 0
    for j in range(n):
        for m in range(n):
            H[..., j, m] = N[..., j, m + 1] - (H[..., j - 1, m + 1] if j and m < n - 1 else 0)
    return H


@functools.lru_cache(maxsize=16)
def _sign(m: int) -> np.ndarray:
    return np.array([[(-1.0) ** (j + k) for k in range(m)] for j in range(m)])


def hermite_matrix(q: Sequence[complex]) -> np.ndarray:
    """Hermite matrix of a polynomial with ascending coefficients ``q`` (floating point).

    Parameters
    ----------
    q : sequence of complex
        ``[q0, q1, ..., qn]``, ``qn != 0``.

    Returns
    -------
    numpy.ndarray
        The n x n Hermitian matrix; positive definite iff ``q`` is Hurwitz of degree n.
    """
    v = np.asarray(q, dtype=complex)
    O = np.outer(v, v.conj())
    N = O - _sign(len(v)) * O.conj()
    return _divide(N)


@functools.lru_cache(maxsize=16)
def _pairs(d: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Ordered vertex pairs ``(v, v')`` sorted by ``beta = v + v'``; returns the flat pair
    indices ``v * V + v'``, the start of each beta's group, and the number of betas."""
    V = 2**d
    v = np.arange(V)
    beta = np.zeros((V, V), dtype=np.int64)
    for i in range(d):
        bit = (v >> (d - 1 - i)) & 1
        beta = 3 * beta + bit[:, None] + bit[None, :]
    flat = beta.reshape(-1)
    order = np.argsort(flat, kind="stable").astype(np.intp)
    sb = flat[order]
    starts = np.flatnonzero(np.concatenate([[True], sb[1:] != sb[:-1]])).astype(np.intp)
    return order, starts, 3**d


_CHUNK = 2**22
"""Entries of the vertex-pair outer products formed at once (memory bound of the float test)."""


def _bernstein_float(Q: np.ndarray) -> np.ndarray:
    """Bernstein coefficients (up to positive factors) of ``H(q_x)``: ``(3^d, n, n)``."""
    V, m = Q.shape
    d = V.bit_length() - 1
    order, starts, _ = _pairs(d)
    if V * V * m * m <= _CHUNK:
        Oall = Q[:, None, :, None] * Q.conj()[None, :, None, :]
        O = np.add.reduceat(Oall.reshape(V * V, m, m)[order], starts, axis=0)
    else:  # one row of the outer products at a time: V^2 (n + 1) entries
        O = np.empty((len(starts), m, m), dtype=Q.dtype)
        Qc = Q.conj()
        for j in range(m):
            Oj = (Q[:, None, j, None] * Qc[None, :, :]).reshape(V * V, m)
            O[:, j, :] = np.add.reduceat(Oj[order], starts, axis=0)
    N = O - _sign(m) * O.conj()
    return _divide(N)


def _pd_float(H: np.ndarray) -> np.ndarray:
    """Which of a stack of Hermitian matrices are (numerically, with a margin) definite."""
    lam = np.linalg.eigvalsh(H)
    scale = np.max(np.abs(lam), axis=-1)
    return lam[..., 0] > 1e-12 * scale


def _bernstein_exact(Q_re: list[list[Any]], Q_im: list[list[Any]] | None) -> tuple[Any, Any]:
    """Integer Bernstein coefficients of ``H`` (up to positive factors): real and imaginary
    parts as object arrays of shape ``(3^d, n, n)`` (``fmpz`` entries; None for the imaginary
    part of a real polynomial).

    The sums over vertex pairs ``v + v' = beta`` are products of multi-affine polynomials; a
    Kronecker substitution (``y_i -> X^(3^i)``, no carries since each degree is at most 2) makes
    them univariate products done by FLINT.
    """
    from flint import fmpz_poly

    V = len(Q_re)
    m = len(Q_re[0])
    n = m - 1
    d = V.bit_length() - 1
    nb = 3**d
    expo = [sum(((v >> (d - 1 - i)) & 1) * 3 ** (d - 1 - i) for i in range(d)) for v in range(V)]

    def polys(Q: list[list[Any]]) -> list[Any]:
        out = []
        for j in range(m):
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
    N_re = [[zero] * m for _ in range(m)]
    N_im = [[zero] * m for _ in range(m)]
    for j in range(m):
        for k in range(1, m):
            if (j + k) % 2:
                N_re[j][k] = R[j] * R[k] if I is None else R[j] * R[k] + I[j] * I[k]
            elif I is not None:
                N_im[j][k] = I[j] * R[k] - R[j] * I[k]

    def divide(N: list[list[Any]]) -> np.ndarray:
        H = [[zero] * n for _ in range(n)]
        for j in range(n):
            for c in range(n):
                H[j][c] = N[j][c + 1] - H[j - 1][c + 1] if j and c < n - 1 else N[j][c + 1]
        out = np.empty((n, n, nb), dtype=object)
        for j in range(n):
            for c in range(n):
                out[j, c, :] = coeffs(H[j][c])
        return out.transpose(2, 0, 1)

    return divide(N_re), (divide(N_im) if I is not None else None)


def _pd_exact(A: Any, B: Any | None) -> bool:
    """Exact positive-definiteness of the Hermitian integer matrix ``A + i B`` (n x n):
    fraction-free Bareiss elimination over the Gaussian integers; the pivots are the leading
    principal minors (Sylvester's criterion)."""
    n = len(A)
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
# The coordinate space: a loop and the names of the box axes
# --------------------------------------------------------------------------------------------


def _q(x: Any) -> Any:
    """An exact rational (python-flint ``fmpq``, about 15 times faster than ``Fraction``)."""
    from flint import fmpq

    f = Fraction(x)
    return fmpq(f.numerator, f.denominator)


class BoxSpace:
    """A loop and the axes of its boxes: evaluates the vertex coefficients of a box.

    Parameters
    ----------
    loop : Loop
        The loop; its parameters give the coordinates that are not box axes.
    axes : tuple of str
        ``("f1", "f2", "k", "K", ...)``: the gains and K, then loop coordinates among
        :data:`LOOP_AXES` that vary over the box (each must be a coordinate of the loop).
    """

    __slots__ = ("_exact", "_float", "axes", "loop", "n")

    def __init__(self, loop: Loop, axes: tuple[str, ...] = GAIN_AXES) -> None:
        if not isinstance(loop, Loop):
            raise ParameterError(f"BoxSpace needs a Loop, got {type(loop).__name__}.")
        axes = tuple(axes)
        if axes[:4] != GAIN_AXES:
            raise ParameterError(f"box axes must start with {GAIN_AXES}, got {axes!r}.")
        coords = loop.model.coordinates
        bad = [a for a in axes[4:] if a not in coords or a == "K"]
        if bad:
            raise ParameterError(
                f"box axes {bad!r} are not coordinates of the loop {loop.model.name!r} "
                f"(coordinates: {', '.join(coords)}).")
        self.loop, self.axes, self.n = loop, axes, loop.order
        self._float = loop.coordinates(0.0)
        self._exact = loop.coordinates(_q(0), convert=_q)
        _check_multi_affine(loop, axes)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, BoxSpace) and (self.loop, self.axes) == (other.loop, other.axes)

    def __hash__(self) -> int:
        return hash((self.loop, self.axes))

    @classmethod
    def of(cls, plant: Robot | Loop | BoxSpace, box: Box) -> BoxSpace:
        """The space of ``plant`` for a box: a :class:`BoxSpace` itself, or the loop (a Robot:
        the paper's loop) with the axes ``f1, f2, k, K`` (and ``Mgl`` for a fifth range).

        Parameters
        ----------
        plant : Robot, Loop or BoxSpace
            The plant.
        box : Box
            The ranges (their number picks the axes of a Robot or a Loop).

        Returns
        -------
        BoxSpace
            The space.
        """
        if isinstance(plant, BoxSpace):
            if len(plant.axes) != len(box):
                raise ParameterError(
                    f"the box has {len(box)} ranges but the space has axes {plant.axes!r}.")
            return plant
        loop = Loop.compliant_sole(plant) if isinstance(plant, Robot) else plant
        if len(box) == 4:
            return _space(loop, GAIN_AXES)
        if len(box) == 5:
            return _space(loop, (*GAIN_AXES, "Mgl"))
        raise ParameterError(
            f"a box of {len(box)} ranges needs a BoxSpace that names its axes.")

    def coefficients(self, box: Box, exact: bool) -> Any:
        """Division-free characteristic coefficients at the vertices of ``box``, ascending.

        Parameters
        ----------
        box : Box
            Ranges of the axes.
        exact : bool
            Exact rationals (a list of V lists of ``fmpq``) or floats (a ``(V, n + 1)`` array,
            divided by the largest leading coefficient: a positive constant).

        Returns
        -------
        list or numpy.ndarray
            One row per vertex of the free axes, ascending powers.
        """
        free = _free(box)
        V = 2 ** len(free)
        if exact:
            base = [_q(lo) for lo, _ in box]
            hi = [_q(h) for _, h in box]
            out = []
            for v in range(V):
                point = list(base)
                for i, axis in enumerate(free):
                    if (v >> (len(free) - 1 - i)) & 1:
                        point[axis] = hi[axis]
                x = dict(self._exact)
                for name, val in zip(self.axes[3:], point[3:], strict=True):
                    x[name] = val
                f1, f2, k = point[:3]
                out.append(list(self.loop.model.numerators(x, k * f1, k * f2, k))[::-1])
            return out
        cols = []
        bits = np.arange(V)
        for axis, (lo, hi) in enumerate(box):
            col = np.full(V, float(lo))
            if axis in free:
                i = free.index(axis)
                on = ((bits >> (len(free) - 1 - i)) & 1).astype(bool)
                col[on] = float(hi)
            cols.append(col)
        x = dict(self._float)
        for name, col in zip(self.axes[3:], cols[3:], strict=True):
            x[name] = col
        f1, f2, k = cols[:3]
        c = self.loop.model.numerators(x, k * f1, k * f2, k)
        C = np.stack([np.broadcast_to(np.asarray(ci, dtype=float), (V,)) for ci in c[::-1]],
                     axis=1)
        return C / np.max(np.abs(C[:, -1]))


@functools.lru_cache(maxsize=64)
def _space(loop: Loop, axes: tuple[str, ...]) -> BoxSpace:
    return BoxSpace(loop, axes)


def _check_multi_affine(loop: Loop, axes: tuple[str, ...]) -> None:
    """Refuse a loop whose characteristic coefficients are not multi-affine in the box axes.

    The coefficients are computed once on :class:`~synth.model.multipoly.Poly` variables (one
    per axis; the other coordinates at their values): from the division-free numerators for
    the compliant-sole family, from the closed-loop matrix by Faddeev-LeVerrier otherwise.
    """
    from synth.model.loop import CompliantSole, faddeev_leverrier
    from synth.model.multipoly import Poly

    d = len(axes)
    var = {a: Poly(d, {tuple(1 if j == i else 0 for j in range(d)): 1}) for i, a in
           enumerate(axes)}
    x = dict(loop.coordinates(0.0))
    x.update({a: var[a] for a in axes[3:]})
    f1, f2, k = var["f1"], var["f2"], var["k"]
    try:
        if isinstance(loop.model, CompliantSole):
            coeffs = loop.model.numerators(x, k * f1, k * f2, k)
        else:
            coeffs = faddeev_leverrier(loop.model.closed_loop_matrix(x, f1, f2, k))
    except TypeError as exc:
        raise ParameterError(
            f"the pole-region box certificates need the characteristic coefficients of loop "
            f"{loop.model.name!r} as polynomials in {', '.join(axes)}, but its matrix does not "
            f"take polynomial entries ({exc}); write it with + - * only.") from None
    for c in coeffs:
        if not isinstance(c, Poly):
            continue
        bad = [a for i, a in enumerate(axes) if c.degree_in(i) > 1]
        if bad:
            raise ParameterError(
                f"the pole-region box certificates need characteristic coefficients affine in "
                f"each box coordinate separately, but those of loop {loop.model.name!r} have "
                f"degree {max(c.degree_in(axes.index(a)) for a in bad)} in "
                f"{', '.join(bad)}. Fix those coordinates, or certify one value at a time.")


# --------------------------------------------------------------------------------------------
# The box test
# --------------------------------------------------------------------------------------------


def _free(box: Box) -> list[int]:
    return [i for i, (lo, hi) in enumerate(box) if lo < hi]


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
    idx = np.flatnonzero(failing)
    counts = [int(np.count_nonzero((idx // 3 ** (d - 1 - i)) % 3 == 1)) for i in range(d)]
    widths = [float(box[a][1] - box[a][0]) / max(abs(float(sum(box[a]))) / 2.0, 1e-300)
              for a in free]
    i = max(range(d), key=lambda i: (counts[i], widths[i]))
    return free[i]


@functools.lru_cache(maxsize=16)
def _corner_index(d: int) -> np.ndarray:
    b = np.arange(3**d)
    ok = np.ones(3**d, dtype=bool)
    for i in range(d):
        ok &= (b // 3**i) % 3 != 1
    return np.flatnonzero(ok)


@dataclass(frozen=True, slots=True)
class _Region:
    transform: Transform
    complex_valued: bool
    leading_positive: bool  # check q_n > 0 at every vertex (degree stays n)


def _box_float(plant: Any, region: _Region, box: Box, level: float,
               cache: dict) -> tuple[bool, bool, int | None]:
    """Float test of one box: ``(proved, corner_fails, axis to split)``."""
    space = BoxSpace.of(plant, box)
    C = cache.get(box)
    if C is None:
        C = space.coefficients(box, exact=False)
        cache[box] = C
    Q = region.transform(C, level, False)
    if not np.all(np.isfinite(Q)):
        return False, True, None
    n = Q.shape[1] - 1
    if region.leading_positive and np.any(Q[:, n].real <= 0):
        return False, True, None
    top, bottom = np.max(np.abs(Q[:, n])), np.max(np.abs(Q[:, 0]))
    if top > 0 and bottom > 0:
        Q = Q * (bottom / top) ** (np.arange(n + 1) / n)
    Q = Q / np.max(np.abs(Q))
    H = _bernstein_float(Q)
    ok = _pd_float(H)
    if np.all(ok):
        return True, False, None
    d = len(_free(box))
    if not np.all(ok[_corner_index(d)]):
        return False, True, None
    return False, False, _split_axis(box, ~ok)


def _box_exact(plant: Any, region: _Region, box: Box, level: Any) -> bool:
    space = BoxSpace.of(plant, box)
    rows = region.transform(space.coefficients(box, exact=True), level, True)
    m = len(rows[0])
    if region.complex_valued:
        re = _to_integers([[x[0] for x in r] + [x[1] for x in r] for r in rows])
        Q_re = [r[:m] for r in re]
        Q_im = [r[m:] for r in re]
    else:
        Q_re, Q_im = _to_integers(rows), None
    if region.leading_positive and any(r[m - 1] <= 0 for r in Q_re):
        return False
    if _pd_short(Q_re, Q_im):
        return True
    A, B = _bernstein_exact(Q_re, Q_im)
    t = _balance(A)
    if t is None:
        return False
    A, B = _scale(A, t), None if B is None else _scale(B, t)
    proven = _pd_congruence(A, B)
    return all(_pd_exact(A[b].tolist(), None if B is None else B[b].tolist())
               for b in np.flatnonzero(~proven))


def _balance(A: np.ndarray) -> list[int] | None:
    """Exponents ``t_j`` of the diagonal congruence ``diag(2^t_j)`` that brings the smallest
    diagonal entry of each row of a stack of matrices to within a factor 4 of the largest;
    None if some diagonal entry is not positive (then a matrix is not definite)."""
    n = A.shape[-1]
    diag = [int(A[:, j, j].min()) for j in range(n)]
    if any(x <= 0 for x in diag):
        return None
    T = max(x.bit_length() for x in diag)
    return [(T - x.bit_length()) // 2 for x in diag]


def _scale(A: np.ndarray, t: list[int]) -> np.ndarray:
    """``diag(2^t) A diag(2^t)`` for every matrix of a stack (exact integers)."""
    n = len(t)
    S = np.empty((n, n), dtype=object)
    for j in range(n):
        for c in range(n):
            S[j, c] = 1 << (t[j] + t[c])
    return A * S


_VERTEX_BITS = 80
"""Bits kept of the vertex coefficients in the short exact test (:func:`_pd_short`)."""

_MATRIX_BITS = 62
"""Bits kept of the Bernstein coefficients in the short exact test."""


def _trunc(x: int, e: int) -> int:
    """``x / 2^e`` rounded towards zero."""
    return x >> e if x >= 0 else -((-x) >> e)


def _pd_short(Q_re: list[list[Any]], Q_im: list[list[Any]] | None) -> bool:
    """A sufficient exact test that every Bernstein coefficient of ``H`` is definite, on short
    integers: True proves it; False decides nothing (the full test then runs).

    *Vertex rounding.* In units of ``2^e`` the vertex coefficients are ``q = q' + delta``
    with ``q'`` the integers truncated to :data:`_VERTEX_BITS` bits and each part of ``delta``
    in (-1, 1), so ``|delta| < 2``; ``Q_a`` bounds ``|q'_a|`` over the vertices. An entry
    ``H_jm`` is a signed sum of at most n terms ``O_ab -+ conj(O_ab)``, ``O_ab = q_a conj(q_b)``,
    ``a + b = j + m + 1`` (the division by ``z + u`` telescopes), and each Bernstein coefficient
    (as computed: without the factor ``2^-(#beta_i = 1)``) sums at most ``2^d`` vertex pairs.
    So every Bernstein coefficient ``H_beta(q) = H_beta(q') + E`` with
    ``|E_jm| <= eps_jm = 2^d sum_(a+b=j+m+1) 2 (2 Q_a + 2 Q_b + 4)``.

    *Scaling and matrix rounding.* With ``S = diag(2^t_j)`` (balancing the diagonal, which may
    span many orders of magnitude), ``S H_beta(q') S = 2^f (H'' + F)`` where ``H''`` keeps
    :data:`_MATRIX_BITS` bits (the real part rounded down entrywise, the imaginary part on the
    upper triangle and mirrored, so ``H''`` stays Hermitian) and each part of ``F`` lies in
    [0, 1): ``||F||_2 < 2 n``. Since ``||S E S||_2 <= sum_jm 2^(t_j + t_m) eps_jm =: err``, if
    ``H'' - c I`` is positive definite (exact Bareiss on short integers) with
    ``c >= err / 2^f + 2 n``, then ``S H_beta(q) S`` and hence ``H_beta(q)`` are (Weyl's
    inequality).
    """
    m = len(Q_re[0])
    n = m - 1
    V = len(Q_re)
    d = V.bit_length() - 1
    parts = [Q_re] if Q_im is None else [Q_re, Q_im]
    top = max(abs(int(x)) for Q in parts for r in Q for x in r)
    e = max(0, top.bit_length() - _VERTEX_BITS)
    if e == 0:
        return False  # already short: the full test is as fast
    from flint import fmpz

    R = [[fmpz(_trunc(int(x), e)) for x in r] for r in Q_re]
    I = [[fmpz(_trunc(int(x), e)) for x in r] for r in Q_im] if Q_im is not None else None
    Qa = [max(abs(int(R[v][a])) + (abs(int(I[v][a])) if I is not None else 0)
              for v in range(V)) for a in range(m)]
    A, B = _bernstein_exact(R, I)
    t = _balance(A)
    if t is None:
        return False
    err = 0
    for j in range(n):
        for c in range(n):
            eps = sum(2 * (2 * Qa[a] + 2 * Qa[j + c + 1 - a] + 4)
                      for a in range(max(0, j + c + 1 - n), min(n, j + c + 1) + 1))
            err += (eps << d) << (t[j] + t[c])
    A = _scale(A, t)
    B = None if B is None else _scale(B, t)
    top = max(A.max(), -A.min())
    if B is not None:
        top = max(top, B.max(), -B.min())
    f = max(0, int(top).bit_length() - _MATRIX_BITS)
    c = -(-err // 2**f) + 2 * n
    idx = np.arange(n)
    As = A >> f
    As[:, idx, idx] -= c
    if any(x <= 0 for x in As[:, idx, idx].flat):
        return False
    Bs = None
    if B is not None:
        iu, ju = np.triu_indices(n, 1)
        Bs = np.zeros_like(B)
        upper = B[:, iu, ju] >> f
        Bs[:, iu, ju] = upper
        Bs[:, ju, iu] = -upper
    proven = _pd_congruence(As, Bs)
    for b in np.flatnonzero(~proven):
        if not _pd_exact(As[b].tolist(), None if Bs is None else Bs[b].tolist()):
            return False
    return True


_CONGRUENCE_BITS = 24
"""Bits kept of each matrix in the machine-integer congruence test (:func:`_pd_congruence`)."""

_CONGRUENCE_X_BITS = 10
"""Bits of the entries of the integer congruence matrix ``X`` in that test."""


def _pd_congruence(A: np.ndarray, B: np.ndarray | None) -> np.ndarray:
    """Which Hermitian integer matrices ``A[b] + i B[b]`` of a stack are proven positive
    definite by a congruence and Gershgorin's theorem, in exact machine integers.

    Each matrix ``H`` is rounded down to :data:`_CONGRUENCE_BITS` bits (``H / 2^g = M' + F``
    with each part of ``F`` in [0, 1), ``||F||_2 < 2 n``; the imaginary part is rounded on the
    upper triangle and mirrored), and ``M = M' - 2 n I``. A floating-point eigendecomposition
    proposes ``X ~ M^(-1/2)``, rounded to Gaussian integers of :data:`_CONGRUENCE_X_BITS` bits.
    ``G = X^H M X`` is then computed exactly in int64 (every partial sum is bounded below
    2^55). If ``G`` is strictly diagonally dominant with a positive diagonal, it is positive
    definite (Gershgorin), so ``X`` is invertible and ``M`` is positive definite, hence so is
    ``H`` (Weyl). A False entry decides nothing (ill-conditioned matrices fall through to
    Bareiss elimination).
    """
    nb, n, _ = A.shape
    if n > 8:  # the int64 bounds below hold up to n = 8
        return np.zeros(nb, dtype=bool)
    top = max(A.max(), -A.min())
    if B is not None:
        top = max(top, B.max(), -B.min())
    g = max(0, int(top).bit_length() - _CONGRUENCE_BITS)
    Mr = np.array((A >> g).tolist(), dtype=np.int64).reshape(nb, n, n)
    idx = np.arange(n)
    Mr[:, idx, idx] -= 2 * n
    Mi = np.zeros_like(Mr)
    if B is not None:
        iu, ju = np.triu_indices(n, 1)
        upper = np.array((B[:, iu, ju] >> g).tolist(), dtype=np.int64).reshape(nb, -1)
        Mi[:, iu, ju] = upper
        Mi[:, ju, iu] = -upper
    Mf = Mr.astype(float) + 1j * Mi.astype(float)  # exact: |entries| < 2^53
    w, V = np.linalg.eigh(Mf)
    ok = np.all(np.isfinite(w), axis=1) & (w[:, 0] > 0)
    X = V / np.sqrt(np.where(w > 0, w, 1.0))[:, None, :]
    big = np.max(np.abs(np.concatenate([X.real, X.imag], axis=1)), axis=(1, 2))
    X = X * (2.0**_CONGRUENCE_X_BITS / np.where(big > 0, big, 1.0))[:, None, None]
    Xr = np.rint(X.real).astype(np.int64)
    Xi = np.rint(X.imag).astype(np.int64)
    Pr = Mr @ Xr - Mi @ Xi
    Pi = Mr @ Xi + Mi @ Xr
    XrT, XiT = Xr.transpose(0, 2, 1), Xi.transpose(0, 2, 1)
    Gr = XrT @ Pr + XiT @ Pi
    Gi = XrT @ Pi - XiT @ Pr
    off = np.abs(Gr) + np.abs(Gi)
    diag = Gr[:, idx, idx]
    rows = off.sum(axis=2) - off[:, idx, idx]
    return ok & np.all(diag > rows, axis=1) & np.all(Gi[:, idx, idx] == 0, axis=1)


def _test_float(plant: Any, region: _Region, box: Box, level: float, max_boxes: int,
                cache: dict, start: list[Box] | None = None) -> tuple[bool, list[Box]]:
    """Float screening with subdivision, from ``start`` (a partition of the box; default the box
    itself): ``(passed, leaves)``."""
    space = BoxSpace.of(plant, box)
    stack, leaves, count = list(start) if start else [box], [], 0
    while stack:
        b = stack.pop()
        count += 1
        if count > max_boxes:
            return False, []
        proved, corner, axis = _box_float(space, region, b, level, cache)
        if proved:
            leaves.append(b)
        elif corner:
            return False, []
        else:
            stack.extend(_split(b, axis))
    return True, leaves


def _test_exact(plant: Any, region: _Region, leaves: list[Box], level: Any,
                max_boxes: int) -> tuple[bool, int]:
    """Exact test over the leaves (split further where needed): ``(proved, boxes)``."""
    stack, count = list(leaves), 0
    space = BoxSpace.of(plant, leaves[0]) if leaves else None
    while stack:
        b = stack.pop()
        count += 1
        if count > max_boxes:
            return False, count
        if not _box_exact(space, region, b, level):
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
    plant: Robot | Loop | BoxSpace,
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
    plant : Robot, Loop or BoxSpace
        The loop and the names of the box axes (a Robot or a Loop: axes ``f1, f2, k, K`` and
        ``Mgl`` for a fifth range).
    region : _Region
        The pole-region transform.
    box : Box
        Exact ranges of the axes.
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
    space = BoxSpace.of(plant, box)
    cache: dict = {}
    easy, hard = _short_float(easy), _short_float(hard)
    ok, leaves = _test_float(space, region, box, easy, max_boxes, cache)
    if not ok:
        # widen towards easier levels a few times before giving up
        step = easy - hard
        for _ in range(20):
            easy = _short_float(easy + step)
            step *= 2.0
            ok, leaves = _test_float(space, region, box, easy, max_boxes, cache)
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
        ok, leaves = _test_float(space, region, box, mid, max_boxes, cache, lo_leaves)
        if ok:
            lo, lo_leaves = mid, leaves
        else:
            hi = mid
    width = max(abs(hi - lo), rtol * max(abs(lo), 1e-300))
    direction = 1.0 if easy > hard else -1.0
    for _ in range(30):
        proved, boxes = _test_exact(space, region, lo_leaves, _q(lo), max_exact_boxes)
        if proved:
            return LevelSearch(level=lo, failed=hi, boxes=boxes)
        lo = _short_float(lo + direction * width)
        width *= 2.0
        ok, leaves = _test_float(space, region, box, lo, max_boxes, cache)
        lo_leaves = leaves if ok else [box]
    raise CertificateError(
        "the exact Hermite-Bernstein test refuted every level the float search proposed; "
        "please report this case."
    )
