"""Sparse multivariate polynomials with exact or float coefficients.

The box certificates evaluate the model's own formulas
(:func:`synth.model.polynomials.closed_loop_numerators`) on :class:`Poly` objects, so that the
closed-loop polynomial over a parameter box is obtained from the one place where Eq. 31 is
written, not typed again. Only ``+ - *`` between polynomials and ``* /`` by scalars are needed.

A polynomial in ``n`` variables ``t_1 .. t_n`` maps exponent tuples to coefficients.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Poly"]


class Poly:
    """A sparse polynomial in ``n`` variables; immutable.

    Parameters
    ----------
    n : int
        Number of variables.
    terms : dict, optional
        Exponent tuple (length ``n``) to coefficient; zero coefficients are dropped.
    """

    __slots__ = ("n", "terms")

    def __init__(self, n: int, terms: dict[tuple[int, ...], Any] | None = None) -> None:
        self.n = int(n)
        self.terms = {e: c for e, c in (terms or {}).items() if c != 0}

    @classmethod
    def constant(cls, c: Any, n: int) -> Poly:
        """The constant polynomial ``c``.

        Parameters
        ----------
        c : number
            The value.
        n : int
            Number of variables.

        Returns
        -------
        Poly
            ``c`` as a polynomial.
        """
        return cls(n, {(0,) * n: c})

    @classmethod
    def affine(cls, lo: Any, hi: Any, i: int, n: int) -> Poly:
        """``lo + t_i (hi - lo)``: a box coordinate as a function of its normalised variable.

        Parameters
        ----------
        lo, hi : number
            Ends of the coordinate's interval.
        i : int
            Index of the variable.
        n : int
            Number of variables.

        Returns
        -------
        Poly
            The affine polynomial.
        """
        unit = tuple(1 if j == i else 0 for j in range(n))
        return cls(n, {(0,) * n: lo, unit: hi - lo})

    def _lift(self, other: Any) -> Poly:
        return other if isinstance(other, Poly) else Poly.constant(other, self.n)

    def __add__(self, other: Any) -> Poly:
        o = self._lift(other)
        out = dict(self.terms)
        for e, c in o.terms.items():
            out[e] = out.get(e, 0) + c
        return Poly(self.n, out)

    __radd__ = __add__

    def __neg__(self) -> Poly:
        return Poly(self.n, {e: -c for e, c in self.terms.items()})

    def __sub__(self, other: Any) -> Poly:
        return self + (-self._lift(other))

    def __rsub__(self, other: Any) -> Poly:
        return self._lift(other) - self

    def __mul__(self, other: Any) -> Poly:
        if not isinstance(other, Poly):
            return Poly(self.n, {e: c * other for e, c in self.terms.items()})
        out: dict[tuple[int, ...], Any] = {}
        for e1, c1 in self.terms.items():
            for e2, c2 in other.terms.items():
                e = tuple(a + b for a, b in zip(e1, e2, strict=True))
                out[e] = out.get(e, 0) + c1 * c2
        return Poly(self.n, out)

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> Poly:
        if isinstance(other, Poly):
            raise TypeError("a Poly can only be divided by a scalar")
        return Poly(self.n, {e: c / other for e, c in self.terms.items()})

    @property
    def degree(self) -> int:
        """Total degree (0 for the zero polynomial)."""
        return max((sum(e) for e in self.terms), default=0)

    def degree_in(self, i: int) -> int:
        """Degree in variable ``i``.

        Parameters
        ----------
        i : int
            Index of the variable.

        Returns
        -------
        int
            The largest exponent of ``t_i``.
        """
        return max((e[i] for e in self.terms), default=0)

    def at_vertex(self, v: tuple[int, ...]) -> Any:
        """Value at a vertex of the unit box (each ``t_i`` 0 or 1).

        Parameters
        ----------
        v : tuple of int
            0/1 per variable.

        Returns
        -------
        number
            The value, exact when the coefficients are.
        """
        total: Any = 0
        for e, c in self.terms.items():
            if all(vi == 1 or ei == 0 for vi, ei in zip(v, e, strict=True)):
                total += c
        return total

    def map_coefficients(self, f: Any) -> Poly:
        """The polynomial with ``f`` applied to every coefficient (e.g. ``float``).

        Parameters
        ----------
        f : callable
            Coefficient map.

        Returns
        -------
        Poly
            The mapped polynomial.
        """
        return Poly(self.n, {e: f(c) for e, c in self.terms.items()})

    def __repr__(self) -> str:
        return f"Poly({self.n}, {self.terms!r})"
