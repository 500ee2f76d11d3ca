"""Hurwitz tests for polynomials of any degree: at a point, and over a stiffness interval.

For ``p(s) = a_0 s^n + a_1 s^(n-1) + ... + a_n`` with ``a_0 > 0``, the Hurwitz matrix is
``H_ij = a_(2j - i)`` (1-based, ``a_m = 0`` outside ``0..n``) and ``Delta_k`` is its leading
principal minor of order k. Lienard-Chipart: ``p`` is Hurwitz iff every ``a_i > 0`` and
``Delta_(n-1), Delta_(n-3), ... > 0``.

**Over an interval.** Let the coefficients be polynomials in K with a leading coefficient that
keeps its sign on ``[K_lo, K_hi]``. Roots move continuously with K, so ``p_K`` can lose the
Hurwitz property only by a root crossing the imaginary axis: at ``s = 0`` (then ``a_n(K) = 0``)
or at a pair ``+-i w`` (then two roots sum to zero, and by Orlando's formula
``Delta_(n-1) = +-a_0^(n-1) prod_(i<j) (s_i + s_j) = 0``). Conversely a Hurwitz polynomial has
``a_n > 0`` and ``Delta_(n-1) > 0``. Hence ``p_K`` is Hurwitz for every K of the interval iff it
is at ``K_lo`` and neither ``a_n`` nor ``Delta_(n-1)`` has a root in ``[K_lo, K_hi]``
(``docs/theory.md``).

The exact test decides the roots with a Sturm sequence in python-flint's rational polynomials
(``fmpq_poly``): exact univariate root counting with nothing but exact arithmetic, after a
cheap Descartes-rule screen. (python-flint's own ``real_roots`` is not implemented for rational
polynomials, and its ``complex_roots`` costs more than a Sturm count at these degrees.) The float
test used to search does the same with numpy: the polynomials are fitted at Chebyshev nodes and
their roots are companion eigenvalues; it is batched over many shifts at once.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "bareiss_determinant",
    "has_root_in",
    "hurwitz_determinant",
    "hurwitz_matrix",
    "lienard_chipart_failure",
    "taylor_shift_matrix",
]


def hurwitz_matrix(q: Sequence[Any], size: int | None = None) -> list[list[Any]]:
    """Leading ``size x size`` block of the Hurwitz matrix of ``q`` (highest power first).

    Parameters
    ----------
    q : sequence
        Coefficients ``a_0, ..., a_n``.
    size : int, optional
        Order of the block (default ``n``).

    Returns
    -------
    list of list
        ``H_ij = a_(2j - i)`` (1-based), zero outside the coefficients.
    """
    n = len(q) - 1
    size = n if size is None else size
    zero = q[0] * 0
    rows = []
    for i in range(1, size + 1):
        row = []
        for j in range(1, size + 1):
            m = 2 * j - i
            row.append(q[m] if 0 <= m <= n else zero)
        rows.append(row)
    return rows


def bareiss_determinant(M: Sequence[Sequence[Any]], *,
                        divide: Callable[[Any, Any], Any] | None = None) -> Any:
    """Determinant by fraction-free Bareiss elimination, for exact rings.

    Every division is exact (Sylvester's identity), so it serves rationals and polynomials
    with rational coefficients (python-flint ``fmpq_poly``) alike.

    Parameters
    ----------
    M : sequence of sequences
        Square matrix.
    divide : callable, optional
        Exact division ``divide(x, y)`` (default ``x / y``; use ``//`` for polynomials).

    Returns
    -------
    number
        ``det(M)`` in the entries' type.
    """
    div = divide or (lambda x, y: x / y)
    A = [list(r) for r in M]
    n = len(A)
    if n == 0:
        return 1
    sign = 1
    prev: Any = 1
    for k in range(n - 1):
        if _is_zero(A[k][k]):
            swap = next((r for r in range(k + 1, n) if not _is_zero(A[r][k])), None)
            if swap is None:
                return A[0][0] * 0
            A[k], A[swap] = A[swap], A[k]
            sign = -sign
        for i in range(k + 1, n):
            for j in range(k + 1, n):
                A[i][j] = div(A[k][k] * A[i][j] - A[i][k] * A[k][j], prev)
        prev = A[k][k]
    return A[n - 1][n - 1] if sign > 0 else -A[n - 1][n - 1]


def _is_zero(x: Any) -> bool:
    z = getattr(x, "is_zero", None)
    return bool(z()) if callable(z) else x == 0


def hurwitz_determinant(q: Sequence[Any], k: int, *,
                        divide: Callable[[Any, Any], Any] | None = None) -> Any:
    """Hurwitz determinant ``Delta_k`` of ``q``.

    Parameters
    ----------
    q : sequence
        Coefficients, highest power first.
    k : int
        Order of the minor, ``1 <= k <= n``.
    divide : callable, optional
        Exact division for :func:`bareiss_determinant`.

    Returns
    -------
    number
        ``Delta_k``.
    """
    return bareiss_determinant(hurwitz_matrix(q, k), divide=divide)


def lienard_chipart_failure(q: Sequence[Any]) -> str | None:
    """The first Lienard-Chipart condition that fails for ``q`` (exact numbers), or None.

    Parameters
    ----------
    q : sequence
        Coefficients ``a_0 > 0, ..., a_n``, highest power first, of an exact number type.

    Returns
    -------
    str or None
        ``"q<i>"`` for a coefficient of ``s^i`` that is not positive, ``"D<k>"`` for a Hurwitz
        determinant that is not positive; None when ``q`` is Hurwitz.
    """
    n = len(q) - 1
    for idx in range(1, n + 1):
        if not q[idx] > 0:
            return f"q{n - idx}"
    for k in range(n - 1, 0, -2):
        if k >= 2 and not hurwitz_determinant(q, k) > 0:
            return f"D{k}"
    return None


def _shift_pattern(n: int) -> tuple[np.ndarray, np.ndarray]:
    C = np.zeros((n + 1, n + 1))
    E = np.zeros((n + 1, n + 1), dtype=int)
    for i in range(n + 1):
        for m in range(i + 1):
            C[n - m, n - i] = math.comb(i, m)
            E[n - m, n - i] = i - m
    return C, E


_SHIFT_PATTERNS: dict[int, tuple[np.ndarray, np.ndarray]] = {
    n: _shift_pattern(n) for n in range(1, 13)}


def taylor_shift_matrix(n: int, a: Any) -> np.ndarray:
    """Matrix S with ``q = S p`` for ``q(s) = p(s - a)``, both highest power first (floats).

    Parameters
    ----------
    n : int
        Degree.
    a : float or array
        Shift; an array of B shifts gives shape ``(B, n + 1, n + 1)``.

    Returns
    -------
    numpy.ndarray
        Shape ``(n + 1, n + 1)`` or ``(B, n + 1, n + 1)``.
    """
    C, E = _SHIFT_PATTERNS[n] if n in _SHIFT_PATTERNS else _shift_pattern(n)
    # ascending: q_l = sum_{i >= l} C(i, l) (-a)^(i - l) p_i; index highest-first = n - power
    a = np.asarray(a, dtype=float)
    powers = np.cumprod(np.concatenate(
        [np.ones((*a.shape, 1)), np.repeat(-a[..., None], n, axis=-1)], axis=-1), axis=-1)
    return C * powers[..., E]


# --------------------------------------------------------------------------------------------
# Exact univariate root tests (python-flint fmpq_poly)
# --------------------------------------------------------------------------------------------


def _descartes_no_root(p: Any) -> bool:
    """True if Descartes' rule proves ``p`` (in t) has no root in the open interval (0, 1)."""
    from flint import fmpq_poly

    d = p.degree()
    if d <= 0:
        return True
    # roots of p in (0, 1) <-> roots of (1 + u)^d p(1 / (1 + u)) in (0, inf)
    c = p.coeffs()  # ascending
    rev = fmpq_poly(list(reversed(c)))  # u^d p(1/u)
    shifted = rev(fmpq_poly([1, 1]))
    signs = [x > 0 for x in shifted.coeffs() if x != 0]
    return all(s == signs[0] for s in signs)


def _sturm_count(p: Any) -> int:
    """Number of distinct real roots of ``p`` in (0, 1] by a Sturm sequence."""
    seq = [p, p.derivative()]
    while seq[-1].degree() > 0:
        r = seq[-2] % seq[-1]
        if r.is_zero():
            break
        seq.append(-r)

    def changes(x: Any) -> int:
        vals = [v for v in (s(x) for s in seq) if v != 0]
        return sum(1 for u, v in itertools.pairwise(vals) if (u > 0) != (v > 0))

    return changes(0) - changes(1)


def has_root_in(p: Any) -> bool:
    """Whether the rational polynomial ``p(t)`` has a root in the closed interval ``[0, 1]``.

    Exact: a Descartes screen, then a Sturm count.

    Parameters
    ----------
    p : flint.fmpq_poly
        The polynomial (in the normalised stiffness ``t``).

    Returns
    -------
    bool
        True if ``p(t) = 0`` for some ``t`` in [0, 1] (always True for the zero polynomial).
    """
    if p.is_zero():
        return True
    if p(0) == 0 or p(1) == 0:
        return True
    if p.degree() <= 0:
        return False
    if p.degree() == 1:
        return (p(0) > 0) != (p(1) > 0)
    if _descartes_no_root(p):
        return False
    return _sturm_count(p) > 0
