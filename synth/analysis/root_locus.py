"""Root loci of the seed paper as data: the zero dynamics over K (Eq. 21) and the closed loop
over k (Eq. 31).

Both are loci of ``D(s) + g N(s) = 0`` for a scalar gain ``g`` running from 0 to infinity, that
is, of ``1 + g N(s)/D(s)``. They are computed with python-control (``tf`` and
``root_locus_map``, whose branches are sorted for continuity). Plotting is a separate step
(:mod:`synth.report.figures`).

* Zero dynamics, gain K (N m/rad): ``D = (f2 s + f1)(J s^2 - Mgl)``,
  ``N = J1 s^2 + f2 s + f1 - Mgl``.
  K -> 0 ends: Eq. 22; K -> infinity ends: Eq. 23 and one branch to ``-infinity``.
  Mark: the Eq. 30 stiffness, where a root crosses ``s = 0`` (the paper's triangle).
* Closed loop at one K, gain k (rad/(N m s^2)): ``D = s^4 + w2 s^2`` with
  ``w2 = (K - Mgl)/J``, ``N = zero-dynamics cubic (Eq. 19) / J``. k -> 0 ends: Eq. 32;
  k -> infinity ends: the zero-dynamics roots at this K and one branch to ``-infinity``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth.analysis.conditions import eq30_K_boundary
from synth.analysis.decay import nominal_optimum
from synth.errors import ParameterError
from synth.model.parameters import Robot, as_real
from synth.model.plant import compliance_mode_poles_grid, open_loop_poles, rigid_mode_zeros_grid
from synth.model.polynomials import (
    closed_loop_coefficients,
    zero_dynamics_coefficients,
    zero_dynamics_coefficients_affine,
)

__all__ = ["LocusMark", "RootLocus", "closed_loop_locus", "zero_dynamics_locus"]


def _frozen(a: np.ndarray, dtype: type) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, slots=True)
class LocusMark:
    """A marked point of a locus: the roots at one gain.

    Parameters
    ----------
    name : str
        ``"eq30"`` (the Eq. 30 stiffness) or ``"design"`` (the chosen gain).
    label : str
        Text for legends.
    gain : float
        The gain value (K in N m/rad, or k in rad/(N m s^2)).
    roots : numpy.ndarray
        Roots of ``D + gain N`` there, 1/s.
    """

    name: str
    label: str
    gain: float
    roots: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "roots", _frozen(self.roots, complex))


@dataclass(frozen=True, slots=True)
class RootLocus:
    """Root locus of ``D(s) + g N(s) = 0`` over ``g >= 0``.

    Parameters
    ----------
    gain_name : str
        ``"K"`` (zero dynamics, Eq. 21) or ``"k"`` (closed loop, Eq. 31).
    numerator : numpy.ndarray
        Coefficients of N, highest power first.
    denominator : numpy.ndarray
        Coefficients of D, highest power first.
    gains : numpy.ndarray
        Increasing gains, shape (n,), from near 0 to very large.
    loci : numpy.ndarray
        Roots at each gain, shape (n, deg D), 1/s; column j is one continuous branch.
    poles : numpy.ndarray
        Roots of D, the gain -> 0 ends (Eq. 22 or Eq. 32), 1/s.
    zeros : numpy.ndarray
        Roots of N, the finite gain -> infinity ends (Eq. 23, or the zero dynamics), 1/s.
    marks : tuple of LocusMark
        Marked gains.
    title : str
        Short description for figures.
    """

    gain_name: str
    numerator: np.ndarray
    denominator: np.ndarray
    gains: np.ndarray
    loci: np.ndarray
    poles: np.ndarray
    zeros: np.ndarray
    marks: tuple[LocusMark, ...]
    title: str

    def __post_init__(self) -> None:
        if self.gain_name not in ("K", "k"):
            raise ParameterError(f"gain_name must be 'K' or 'k', got {self.gain_name!r}.")
        for name, dt in (("numerator", float), ("denominator", float), ("gains", float),
                         ("loci", complex), ("poles", complex), ("zeros", complex)):
            object.__setattr__(self, name, _frozen(getattr(self, name), dt))
        n_deg = self.denominator.size - 1
        if self.loci.shape != (self.gains.size, n_deg):
            raise ParameterError(
                f"loci must have shape (n_gains, deg D) = ({self.gains.size}, {n_deg}), got "
                f"{self.loci.shape}."
            )
        if np.any(np.diff(self.gains) <= 0):
            raise ParameterError("gains must be strictly increasing.")

    @property
    def n_branches(self) -> int:
        """Number of branches, ``deg D``."""
        return self.denominator.size - 1

    @property
    def n_asymptotes(self) -> int:
        """Branches that go to infinity, ``deg D - deg N``."""
        return self.n_branches - (self.numerator.size - 1)

    def roots_at(self, gain: float) -> np.ndarray:
        """Roots of ``D + gain N`` at one gain.

        Parameters
        ----------
        gain : float
            The gain, in the units of ``gain_name``.

        Returns
        -------
        numpy.ndarray
            Complex roots, 1/s.
        """
        g = as_real("gain", gain)
        num = np.concatenate([np.zeros(self.denominator.size - self.numerator.size),
                              self.numerator])
        return np.roots(self.denominator + g * num)

    def mark(self, name: str) -> LocusMark | None:
        """The mark with this name, or None.

        Parameters
        ----------
        name : str
            ``"eq30"`` or ``"design"``.

        Returns
        -------
        LocusMark or None
            The mark.
        """
        for m in self.marks:
            if m.name == name:
                return m
        return None


_REFINE_PASSES = 4
"""Passes of gain refinement where the roots jump (each halves the worst steps)."""


def _roots(numerator: np.ndarray, denominator: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Roots of ``D + g N`` for each gain (companion-matrix eigenvalues), shape (n, deg D)."""
    num = np.concatenate([np.zeros(denominator.size - numerator.size), numerator])
    poly = denominator[None, :] + gains[:, None] * num[None, :]
    deg = denominator.size - 1
    comp = np.zeros((gains.size, deg, deg))
    comp[:, 0, :] = -poly[:, 1:] / poly[:, :1]
    comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
    return np.linalg.eigvals(comp)


def _sort_branches(loci: np.ndarray, *, window: int = 64) -> np.ndarray:
    """Reorder each row's roots to continue the previous row's (nearest assignment).

    Row ``r`` takes the permutation ``p`` of its roots with the smallest
    ``sum_j |row[p[j]] - prev[j]|`` (the first such in :func:`itertools.permutations` order).
    The distances are those of Python's ``abs`` (``hypot``), summed in the same order, so the
    result is the one of the plain per-row search; it is vectorised over runs of rows that keep
    the previous row's order (branches rarely swap), ``window`` rows at a time.
    """
    import itertools

    loci = np.asarray(loci, dtype=complex)
    n, deg = loci.shape
    perms = np.array(list(itertools.permutations(range(deg))), dtype=np.intp)
    diff = loci[1:, :, None] - loci[:-1, None, :]
    dist = np.hypot(diff.real, diff.imag)  # dist[r, i, m] = |row_{r+1}[i] - row_r[m]|
    chosen = np.zeros(n, dtype=np.intp)  # index into perms of each row's order
    s, r0 = 0, 0
    while r0 < n - 1:
        d = dist[r0:r0 + window][:, perms, perms[s][None, :]]
        cost = d[:, :, 0].copy()
        for j in range(1, deg):
            cost += d[:, :, j]
        nan = np.isnan(cost)  # min() never picks a NaN cost, and keeps the first if it is NaN
        best = np.argmin(np.where(nan, np.inf, cost), axis=1)
        best[nan[:, 0]] = 0
        moved = np.nonzero(best != s)[0]
        stop = best.size if moved.size == 0 else int(moved[0]) + 1
        chosen[r0 + 1:r0 + 1 + stop] = s
        if moved.size:
            s = int(best[moved[0]])
            chosen[r0 + stop] = s
        r0 += stop
    return np.take_along_axis(loci, perms[chosen], axis=1)


def _set_jump(loci: np.ndarray) -> np.ndarray:
    """How far each row's root set is from the next (largest nearest-root distance); the same
    for any order of the roots within a row."""
    d = np.abs(loci[:-1, :, None] - loci[1:, None, :])
    return np.maximum(d.min(axis=2).max(axis=1), d.min(axis=1).max(axis=1))


def _trace(numerator: np.ndarray, denominator: np.ndarray, extra: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Gains ``extra``, refined where the roots jump, and the loci sorted into branches.

    The same computation as python-control's ``root_locus_map`` (roots of ``D + g N`` for each
    gain, branches sorted for continuity), vectorised: a report draws 14 loci. The refinement
    measures jumps between root sets (no sorting), so the branches are sorted once.
    """
    gains = np.unique(extra[extra > 0.0])
    for _ in range(_REFINE_PASSES):
        loci = _roots(numerator, denominator, gains)
        scale = np.maximum(np.abs(loci[:-1]), np.abs(loci[1:])).max(axis=1)
        jump = _set_jump(loci)
        bad = np.nonzero(jump > 0.05 * np.minimum(scale, np.median(np.abs(loci)) * 4 + 1e-12))[0]
        if bad.size == 0:
            break
        mids = np.sqrt(gains[bad] * gains[bad + 1])
        gains = np.unique(np.concatenate([gains, mids]))
    loci = _sort_branches(_roots(numerator, denominator, gains))
    return gains, loci


def _positive_int(name: str, n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or n < 10:
        raise ParameterError(f"{name} must be an integer >= 10, got {n!r}.")
    return n


def zero_dynamics_locus(robot: Robot, f1: float, f2: float, *, n: int = 400) -> RootLocus:
    """Locus of the zero-dynamics roots (Eq. 21) as the sole stiffness K runs from 0 to infinity.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f1 : float
        Angle gain, N m/rad.
    f2 : float
        Rate gain, N m s/rad; must be positive (else D loses its degree).
    n : int, optional
        Log-spaced stiffness values added to python-control's own choice, over
        ``Mgl [1e-8, 1e10]`` (default 400).

    Returns
    -------
    RootLocus
        ``gain_name="K"``; poles Eq. 22, zeros Eq. 23; mark ``"eq30"`` at the Eq. 30 stiffness
        when ``f1 > Mgl``.
    """
    f1 = as_real("f1", f1)
    f2 = as_real("f2", f2)
    n = _positive_int("n", n)
    if f2 <= 0.0:
        raise ParameterError(f"the zero-dynamics locus needs f2 > 0 N m s/rad, got {f2!r}.")
    Mgl = robot.Mgl
    den_c, num_c = zero_dynamics_coefficients_affine(Mgl, robot.J, robot.J1, f1, f2)
    num = np.array(num_c[1:], float)
    den = np.array(den_c, float)
    K_b = eq30_K_boundary(robot, f1)
    extra = Mgl * np.logspace(-8.0, 10.0, n)
    if math.isfinite(K_b):
        extra = np.append(extra, K_b)
    gains, loci = _trace(num, den, extra)
    poles = compliance_mode_poles_grid(robot, f1, f2).astype(complex)
    zeros = rigid_mode_zeros_grid(robot, f1, f2)
    marks = []
    if math.isfinite(K_b):
        marks.append(LocusMark("eq30", f"Eq. 30: K = {K_b:.6g} N m/rad", K_b,
                               np.roots(den + K_b * np.concatenate([[0.0], num]))))
    return RootLocus("K", num, den, gains, loci, poles, zeros, tuple(marks),
                     f"zero dynamics, f1 = {f1:.6g}, f2 = {f2:.6g}")


def closed_loop_locus(
    robot: Robot, f1: float, f2: float, K: float, *, k: float | None = None, n: int = 400
) -> RootLocus:
    """Locus of the closed-loop roots (Eq. 31) at stiffness K as the ZMP gain k runs over [0, inf).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f1 : float
        Angle gain, N m/rad.
    f2 : float
        Rate gain, N m s/rad.
    K : float
        Sole stiffness, N m/rad; positive.
    k : float, optional
        A gain to mark (``"design"``), rad/(N m s^2); it is also added to the traced gains.
    n : int, optional
        Log-spaced gains added to python-control's choice, over ``k_ref [1e-8, 1e8]`` with
        ``k_ref`` the single-K optimum of :func:`synth.analysis.decay.nominal_optimum`
        (``1 / Mgl`` when ``K <= Mgl``) (default 400).

    Returns
    -------
    RootLocus
        ``gain_name="k"``; poles Eq. 32; zeros the zero-dynamics roots at K (Eq. 19).
    """
    f1 = as_real("f1", f1)
    f2 = as_real("f2", f2)
    K = as_real("K", K)
    n = _positive_int("n", n)
    if K <= 0.0:
        raise ParameterError(f"K must be positive (N m/rad), got {K!r}.")
    J, Mgl = robot.J, robot.Mgl
    # Eq. 31 = (s^4 + w2 s^2) + k (zero-dynamics cubic, Eq. 19) / J: the k = 0 polynomial and
    # the k-slope, both from synth.model.
    den = np.array([1.0, *closed_loop_coefficients(Mgl, J, robot.J1, 0.0, 0.0, 0.0, K)])
    num = np.array(zero_dynamics_coefficients(Mgl, J, robot.J1, f1, f2, K), float) / J
    if num[0] == 0.0:
        raise ParameterError("closed_loop_locus needs f2 != 0 (the zero dynamics are cubic).")
    k_ref = nominal_optimum(robot, K).k if K > Mgl else 1.0 / Mgl
    extra = k_ref * np.logspace(-8.0, 8.0, n)
    marks = []
    if k is not None:
        k = as_real("k", k)
        extra = np.append(extra, k)
        marks.append(LocusMark("design", f"k = {k:.6g}", k,
                               np.roots(den + k * np.concatenate([[0.0], num]))))
    gains, loci = _trace(num, den, extra)
    return RootLocus("k", num, den, gains, loci, open_loop_poles(robot, K), np.roots(num),
                     tuple(marks), f"closed loop at K = {K:.6g} N m/rad")
