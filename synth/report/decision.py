"""Numbers for the report's decision sections: pole damping, worst damping over K, and the
decay rate outside the design interval.

Everything here is computed from the model (:mod:`synth.model`) with floating-point
eigenvalues: these numbers describe behaviour and are labelled *sampled* in the report. The
certified numbers come from :func:`synth.analysis.certificate.certify_interval` only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth.analysis.certificate import certify_interval
from synth.analysis.guidelines import closed_loop_roots_grid
from synth.errors import ParameterError
from synth.model.parameters import Gains, Robot, StiffnessInterval

__all__ = [
    "DampingSample",
    "OutsideCurve",
    "PoleData",
    "damping_ratio",
    "outside_curve",
    "poles_at",
    "worst_damping",
]


def _frozen(a: np.ndarray, dtype: type) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


def damping_ratio(roots: np.ndarray) -> np.ndarray:
    """Damping ratio ``-Re s / |s|`` of each root (1 for a real stable root; 0 at s = 0).

    Parameters
    ----------
    roots : array_like
        Complex roots, 1/s.

    Returns
    -------
    numpy.ndarray
        Same shape; negative for a root in the right half-plane.
    """
    r = np.asarray(roots, complex)
    mag = np.abs(r)
    return np.where(mag > 0.0, -r.real / np.where(mag > 0.0, mag, 1.0), 0.0)


@dataclass(frozen=True, slots=True)
class PoleData:
    """The four closed-loop roots (Eq. 31) of one set of gains at one stiffness.

    Parameters
    ----------
    K : float
        Stiffness, N m/rad.
    roots : numpy.ndarray
        Roots, 1/s, sorted by decreasing real part (slowest first), upper root of a pair first.
    """

    K: float
    roots: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "roots", _frozen(self.roots, complex))

    @property
    def damping(self) -> np.ndarray:
        """Damping ratio of each root (see :func:`damping_ratio`)."""
        return damping_ratio(self.roots)

    @property
    def natural_frequency(self) -> np.ndarray:
        """``|s|`` of each root, rad/s."""
        return np.abs(self.roots)

    @property
    def damped_frequency(self) -> np.ndarray:
        """``|Im s|`` of each root, rad/s (0 for a real root)."""
        return np.abs(self.roots.imag)


def poles_at(robot: Robot, gains: Gains, K: float) -> PoleData:
    """Closed-loop roots of ``gains`` at the stiffness ``K``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Stiffness, N m/rad.

    Returns
    -------
    PoleData
        The roots, slowest first.
    """
    roots = closed_loop_roots_grid(robot, gains.f1, gains.f2, gains.k, np.array([K]))[0]
    roots = np.where(np.abs(roots.imag) < 1e-12 * np.maximum(np.abs(roots), 1.0),
                     roots.real + 0j, roots)
    order = np.lexsort((-roots.imag, -roots.real))
    return PoleData(float(K), roots[order])


@dataclass(frozen=True, slots=True)
class DampingSample:
    """The smallest damping ratio of the closed-loop roots over a grid of K.

    Parameters
    ----------
    gains : Gains
        The gains.
    n : int
        Number of stiffness values sampled (log-spaced over the interval, ends included).
    ratio : float
        Smallest damping ratio met.
    K : float
        Where, N m/rad.
    root : complex
        The root with that ratio (upper one of its pair), 1/s.
    """

    gains: Gains
    n: int
    ratio: float
    K: float
    root: complex


def worst_damping(robot: Robot, gains: Gains, interval: StiffnessInterval, *,
                  n: int = 400) -> DampingSample:
    """Smallest damping ratio of the closed-loop roots on ``n`` stiffness values (sampled).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    n : int, optional
        Log-spaced samples over the interval, ends included (default 400).

    Returns
    -------
    DampingSample
        The worst ratio, where it occurs and the root. A sample, not a bound: between the
        samples the ratio may be a little smaller.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ParameterError(f"n must be an integer >= 2, got {n!r}.")
    K = np.unique(np.geomspace(interval.K_min, interval.K_max, n))
    roots = closed_loop_roots_grid(robot, gains.f1, gains.f2, gains.k, K)
    zeta = damping_ratio(roots)
    i, j = np.unravel_index(int(np.argmin(zeta)), zeta.shape)
    root = complex(roots[i, j])
    return DampingSample(gains, int(K.size), float(zeta[i, j]), float(K[i]),
                         complex(root.real, abs(root.imag)))


@dataclass(frozen=True, slots=True)
class OutsideCurve:
    """Decay rate of fixed gains on stiffness values beyond the design interval.

    Parameters
    ----------
    label : str
        Which gains.
    gains : Gains
        The gains.
    K : numpy.ndarray
        Stiffness values, N m/rad, log-spaced over ``[0.5 K_min, 2 K_max]``.
    rate : numpy.ndarray
        ``-max Re s`` of the closed-loop roots at each K (floating-point eigenvalues), 1/s;
        negative where the loop is unstable.
    stiff : StiffnessInterval
        ``[K_min, hi K_max]``: the design interval extended to stiffer soles.
    stiff_rate : float
        Certified robust decay rate over ``stiff`` (exact test), 1/s.
    softest_stable_K : float
        Smallest sampled K from which every sampled K up to K_min has a positive rate,
        N m/rad (``K[0]`` if all are stable; ``K_min`` if none below it is).
    """

    label: str
    gains: Gains
    K: np.ndarray
    rate: np.ndarray
    stiff: StiffnessInterval
    stiff_rate: float
    softest_stable_K: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", _frozen(self.K, float))
        object.__setattr__(self, "rate", _frozen(self.rate, float))
        if self.K.shape != self.rate.shape:
            raise ParameterError("OutsideCurve: K and rate must have one shape.")

    def rate_at(self, K: float) -> float:
        """Eigenvalue decay rate at one stiffness (interpolated on log K).

        Parameters
        ----------
        K : float
            Stiffness, N m/rad, inside the sampled range.

        Returns
        -------
        float
            1/s.
        """
        return float(np.interp(math.log(K), np.log(self.K), self.rate))


def outside_curve(robot: Robot, gains: Gains, interval: StiffnessInterval, *, label: str,
                  n: int = 240, lo: float = 0.5, hi: float = 2.0) -> OutsideCurve:
    """Decay rate of ``gains`` for K from ``lo K_min`` to ``hi K_max``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        The design interval, N m/rad.
    label : str
        Which gains (for legends).
    n : int, optional
        Log-spaced stiffness values (default 240), plus the interval ends.
    lo, hi : float, optional
        Factors on K_min and K_max (defaults 0.5 and 2).

    Returns
    -------
    OutsideCurve
        The curve, the certified rate over ``[K_min, hi K_max]`` and the softest stable K.
    """
    if not (0.0 < lo <= 1.0 <= hi and math.isfinite(hi)):
        raise ParameterError(f"need 0 < lo <= 1 <= hi < inf, got lo = {lo!r}, hi = {hi!r}.")
    K_lo, K_hi = lo * interval.K_min, hi * interval.K_max
    K = np.unique(np.concatenate([np.geomspace(K_lo, K_hi, n),
                                  [interval.K_min, interval.K_max]]))
    roots = closed_loop_roots_grid(robot, gains.f1, gains.f2, gains.k, K)
    rate = -np.max(roots.real, axis=-1)
    stiff = StiffnessInterval(interval.K_min, K_hi)
    below = K <= interval.K_min
    unstable = np.nonzero(below & (rate <= 0.0))[0]
    softest = float(K[unstable[-1] + 1]) if unstable.size else float(K[0])
    return OutsideCurve(label, gains, K, rate, stiff,
                        certify_interval(robot, gains, stiff).decay_rate, softest)
