"""Certified pole regions over the stiffness interval and a gain box: decay, damping, |s|.

Each certificate proves, for every K in the interval and every gain in the box
``f1 (1 +- t) x f2 (1 +- t) x k (1 +- t)`` (``t = 0``: the given gains alone), that every
closed-loop root lies in a region:

- **decay rate** ``a``: ``Re s < -a``. For ``t = 0`` this is the exact Lienard-Chipart interval
  test of :func:`synth.analysis.certificate.certify_interval`; for ``t > 0`` it is the
  Hermite-Bernstein box test of :mod:`synth.analysis.gain_box` on ``P(z - a)``.
- **damping ratio** ``zeta``: ``|arg(-s)| < arccos(zeta)``. With the rational unit-circle point
  ``w = ((1 - u^2) + 2 i u) / (1 + u^2)`` (angle ``gamma = 2 atan(u)``), every root of ``P``
  lies in the sector ``|arg(-s)| < pi/2 - gamma`` iff ``P(w z)`` is Hurwitz (its roots are the
  roots of ``P`` turned by ``-gamma``; the conjugate roots cover the other side). The certified
  ratio is ``sin(gamma) = 2u / (1 + u^2)``, computed exactly and rounded down.
- **largest modulus** ``omega``: ``|s| < omega``. ``s = omega (1 + z)/(1 - z)`` maps the left
  half-plane onto the disk, so the roots lie in the disk iff
  ``(1 - z)^4 P(omega (1 + z)/(1 - z))`` keeps degree 4 (``P(-omega) > 0``) and is Hurwitz.

Every transformed coefficient is affine in those of ``P``, hence multi-affine in
``(f1, f2, k, K)``, which is what the box test needs. Bisection on the level runs in floating
point; the final proof is exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from synth.analysis.certificate import certify_interval
from synth.analysis.gain_box import GainBox, _Region, search_level
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients, shift_coefficients

__all__ = [
    "RegionCertificate",
    "SampledRegions",
    "certify_decay",
    "certify_max_frequency",
    "certify_min_damping",
    "mgl_robots",
    "region_holds",
    "roots_on_grid",
    "sample_regions",
]

_BRACKET = 1e-4
"""Relative width of the first bracket below the sampled worst case (widened when needed)."""

METHOD_DECAY_INTERVAL = "exact-interval-lienard-chipart"
METHOD_DECAY_BOX = "hermite-bernstein-box/shift"
METHOD_DAMPING = "hermite-bernstein-box/rotation"
METHOD_FREQUENCY = "hermite-bernstein-box/moebius"


@dataclass(frozen=True, slots=True)
class RegionCertificate:
    """A proven pole-region level over the stiffness interval and the gain box.

    Parameters
    ----------
    quantity : str
        ``"decay_rate"`` (1/s; every root has ``Re s < -value``), ``"min_damping"`` (every
        root has damping ratio above ``value``) or ``"max_frequency"`` (rad/s; every root has
        ``|s| < value``).
    value : float or None
        The certified level; None when the loop is not proven robustly stable (no damping or
        frequency certificate is then given).
    sampled : float
        The worst value over sampled points (box corners and centre, K on a grid): the true
        worst case is at least as bad, so ``value`` never beats it.
    method : str
        How the level was proven.
    tolerance : float
        Relative gain error t of the box.
    boxes : int
        Boxes in the exact proof (0 for the interval Lienard-Chipart test).
    """

    quantity: str
    value: float | None
    sampled: float
    method: str
    tolerance: float
    boxes: int


# --------------------------------------------------------------------------------------------
# Transforms: (c3, c2, c1, c0), level -> ascending coefficients
# --------------------------------------------------------------------------------------------


def _shift(c: tuple[Any, ...], a: Any, exact: bool) -> list[Any]:
    q3, q2, q1, q0 = shift_coefficients(*c, a)
    return [q0, q1, q2, q3, a * 0 + 1 if exact else 1.0]


def _rotate(c: tuple[Any, ...], u: Any, exact: bool) -> list[Any]:
    c3, c2, c1, c0 = c
    coeffs = [c0, c1, c2, c3, 1]
    if not exact:
        w = complex(1.0 - u * u, 2.0 * u)
        r = 1.0 + u * u
        return [coeffs[j] * w**j * r ** (4 - j) for j in range(5)]
    re, im = 1 - u * u, 2 * u
    r = 1 + u * u
    out = []
    pr, pi = u * 0 + 1, u * 0
    for j in range(5):
        scale = coeffs[j] * r ** (4 - j)
        out.append((scale * pr, scale * pi))
        pr, pi = pr * re - pi * im, pr * im + pi * re
    return out


_MOEBIUS = [[0] * 5 for _ in range(5)]
for _j in range(5):
    _p = np.polynomial.polynomial.polymul(
        np.polynomial.polynomial.polypow([1, 1], _j),
        np.polynomial.polynomial.polypow([1, -1], 4 - _j))
    for _m, _v in enumerate(_p):
        _MOEBIUS[_j][_m] = round(float(_v))


def _moebius(c: tuple[Any, ...], omega: Any, exact: bool) -> list[Any]:
    c3, c2, c1, c0 = c
    coeffs = [c0, c1, c2, c3, 1]
    if not exact:
        scaled = [coeffs[j] * (omega ** (j - 4)) for j in range(5)]
    else:
        scaled = [coeffs[j] * omega**j for j in range(5)]
    return [sum(scaled[j] * _MOEBIUS[j][m] for j in range(5)) for m in range(5)]


_DECAY = _Region(transform=_shift, complex_valued=False, leading_positive=False)
_DAMPING = _Region(transform=_rotate, complex_valued=True, leading_positive=False)
_FREQUENCY = _Region(transform=_moebius, complex_valued=False, leading_positive=True)


# --------------------------------------------------------------------------------------------
# Sampling (the brackets, and the independent check that a certificate never beats)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SampledRegions:
    """Worst values over sampled points of the gain box and the interval (not a certificate).

    Parameters
    ----------
    decay_rate : float
        Smallest ``-max Re s`` sampled, 1/s.
    min_damping : float
        Smallest damping ratio ``-Re s / |s|`` sampled.
    max_frequency : float
        Largest ``|s|`` sampled, rad/s.
    """

    decay_rate: float
    min_damping: float
    max_frequency: float


def _sample_gains(gbox: GainBox, interior: int, seed: int) -> list[Gains]:
    out = [gbox.gains, *gbox.corners()] if gbox.tolerance > 0 else [gbox.gains]
    if gbox.tolerance > 0 and interior:
        rng = np.random.default_rng(seed)
        t = gbox.tolerance
        for e in rng.uniform(-t, t, size=(interior, 3)):
            f1, f2, k = gbox.gains.as_tuple()
            out.append(Gains(f1 * (1 + e[0]), f2 * (1 + e[1]), k * (1 + e[2])))
    return out


def roots_on_grid(robot: Robot, gains_list: list[Gains], K: np.ndarray) -> np.ndarray:
    """Closed-loop roots for every gain set and stiffness (companion eigenvalues).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains_list : list of Gains
        Gain sets.
    K : numpy.ndarray
        Stiffnesses, N m/rad.

    Returns
    -------
    numpy.ndarray
        Complex roots, shape ``(len(gains_list) * len(K), 4)``.
    """
    f1 = np.repeat([g.f1 for g in gains_list], len(K))
    f2 = np.repeat([g.f2 for g in gains_list], len(K))
    k = np.repeat([g.k for g in gains_list], len(K))
    KK = np.tile(K, len(gains_list))
    c3, c2, c1, c0 = closed_loop_coefficients(robot.Mgl, robot.J, robot.J1, k * f1, k * f2, k,
                                              KK)
    n = len(KK)
    C = np.zeros((n, 4, 4))
    C[:, 0, :] = -np.stack([c3, c2, c1, c0], axis=1)
    C[:, 1, 0] = C[:, 2, 1] = C[:, 3, 2] = 1.0
    return np.linalg.eigvals(C)


def mgl_robots(robot: Robot, mgl: tuple[Fraction, Fraction] | None) -> list[Robot]:
    """Robots at the ends of an Mgl range (M rescaled; J1 and J2 kept), or ``[robot]``.

    Parameters
    ----------
    robot : Robot
        The nominal robot.
    mgl : tuple of Fraction or None
        Range of M g l, N m/rad.

    Returns
    -------
    list of Robot
        One or two robots.
    """
    if mgl is None:
        return [robot]
    return [Robot(M=float(m) / (robot.g * robot.l), g=robot.g, l=robot.l, J1=robot.J1,
                  J2=robot.J2) for m in mgl]


def sample_regions(robot: Robot, gains: Gains, interval: StiffnessInterval, *,
                   tolerance: float = 0.0, n_K: int = 257, interior: int = 0,
                   seed: int = 0, mgl: tuple[Fraction, Fraction] | None = None
                   ) -> SampledRegions:
    """Worst decay, damping and |s| over corners, centre and random interior gains of the box
    and ``n_K`` stiffnesses (geometric grid with both ends): an estimate, not a proof.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    tolerance : float, optional
        Relative gain error t of the box (default 0).
    n_K : int, optional
        Stiffness samples (default 257).
    interior : int, optional
        Random interior gain points (default 0).
    seed : int, optional
        Seed of the interior points.
    mgl : tuple of Fraction or None, optional
        Range of M g l (both ends are sampled), N m/rad.

    Returns
    -------
    SampledRegions
        The worst sampled values.
    """
    gbox = GainBox(gains, tolerance, interval)
    if interval.nominal:
        K = np.array([interval.K_min])
    else:
        K = np.geomspace(interval.K_min, interval.K_max, n_K)
        K[0], K[-1] = interval.K_min, interval.K_max
    r = np.concatenate([roots_on_grid(rb, _sample_gains(gbox, interior, seed), K)
                        for rb in mgl_robots(robot, mgl)])
    mod = np.abs(r)
    damping = np.where(mod > 0, -r.real / np.where(mod > 0, mod, 1.0), -1.0)
    return SampledRegions(decay_rate=float(np.min(-r.real)), min_damping=float(np.min(damping)),
                          max_frequency=float(np.max(mod)))


# --------------------------------------------------------------------------------------------
# Certificates
# --------------------------------------------------------------------------------------------


def _rtol(tolerance: float, rtol: float | None) -> float:
    if rtol is not None:
        return rtol
    return 1e-9 if tolerance == 0.0 else 1e-6


def certify_decay(robot: Robot, gains: Gains, interval: StiffnessInterval, *,
                  tolerance: float = 0.0, rtol: float | None = None,
                  sampled: SampledRegions | None = None,
                  mgl: tuple[Fraction, Fraction] | None = None) -> RegionCertificate:
    """Certified worst-case decay rate over the interval and the gain box.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    tolerance : float, optional
        Relative gain error t (default 0: the exact interval test alone).
    rtol : float, optional
        Relative width of the bisection (default 1e-9 without a box, 1e-6 with one).
    sampled : SampledRegions, optional
        A sample to reuse for the bracket.
    mgl : tuple of Fraction or None, optional
        Exact range of M g l when it is uncertain, N m/rad (a box coordinate).

    Returns
    -------
    RegionCertificate
        ``value`` in 1/s; negative when the box is not proven robustly stable.
    """
    sampled = sampled or sample_regions(robot, gains, interval, tolerance=tolerance, mgl=mgl)
    if tolerance == 0.0 and mgl is None:
        cert = certify_interval(robot, gains, interval)
        return RegionCertificate("decay_rate", cert.decay_rate, sampled.decay_rate,
                                 METHOD_DECAY_INTERVAL, 0.0, 0)
    box = GainBox(gains, tolerance, interval, mgl).ranges()
    est = sampled.decay_rate
    scale = abs(est) + min(r.foot_mode(interval.K_min) for r in mgl_robots(robot, mgl))
    res = search_level(robot, _DECAY, box, easy=est - _BRACKET * scale, hard=est,
                       rtol=_rtol(tolerance, rtol))
    value = res.level
    if value is None:  # not even a crude rate: report a certified, very negative one
        value = -math.inf
    return RegionCertificate("decay_rate", value, est, METHOD_DECAY_BOX, tolerance, res.boxes)


def certify_min_damping(robot: Robot, gains: Gains, interval: StiffnessInterval, *,
                        tolerance: float = 0.0, rtol: float | None = None,
                        sampled: SampledRegions | None = None,
                        mgl: tuple[Fraction, Fraction] | None = None) -> RegionCertificate:
    """Certified worst-case damping ratio of the closed-loop roots.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    tolerance : float, optional
        Relative gain error t (default 0).
    rtol : float, optional
        Relative width of the bisection on ``u = tan(gamma/2)``.
    sampled : SampledRegions, optional
        A sample to reuse for the bracket.
    mgl : tuple of Fraction or None, optional
        Exact range of M g l when it is uncertain, N m/rad (a box coordinate).

    Returns
    -------
    RegionCertificate
        ``value``: every root has damping ratio above it; None if not robustly stable.
    """
    sampled = sampled or sample_regions(robot, gains, interval, tolerance=tolerance, mgl=mgl)
    method = METHOD_DAMPING
    zeta = sampled.min_damping
    if not zeta > 0.0:
        return RegionCertificate("min_damping", None, zeta, method, tolerance, 0)
    box = GainBox(gains, tolerance, interval, mgl).ranges()
    u_hard = min(zeta / (1.0 + math.sqrt(max(1.0 - zeta * zeta, 0.0))), 1.0)
    res = search_level(robot, _DAMPING, box, easy=(1 - _BRACKET) * u_hard, hard=u_hard,
                       rtol=_rtol(tolerance, rtol))
    if res.level is None or res.level <= 0.0:
        ok = search_level(robot, _DAMPING, box, easy=0.0, hard=1e-300, rtol=1.0, max_iter=0)
        value = 0.0 if ok.level is not None else None
        return RegionCertificate("min_damping", value, zeta, method, tolerance, ok.boxes)
    u = Fraction(res.level)
    exact = 2 * u / (1 + u * u)
    value = float(exact)
    if Fraction(value) > exact:
        value = math.nextafter(value, -math.inf)
    return RegionCertificate("min_damping", value, zeta, method, tolerance, res.boxes)


def certify_max_frequency(robot: Robot, gains: Gains, interval: StiffnessInterval, *,
                          tolerance: float = 0.0, rtol: float | None = None,
                          sampled: SampledRegions | None = None,
                          mgl: tuple[Fraction, Fraction] | None = None) -> RegionCertificate:
    """Certified largest modulus |s| of the closed-loop roots.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    tolerance : float, optional
        Relative gain error t (default 0).
    rtol : float, optional
        Relative width of the bisection on omega.
    sampled : SampledRegions, optional
        A sample to reuse for the bracket.
    mgl : tuple of Fraction or None, optional
        Exact range of M g l when it is uncertain, N m/rad (a box coordinate).

    Returns
    -------
    RegionCertificate
        ``value`` in rad/s: every root has ``|s| < value``.
    """
    sampled = sampled or sample_regions(robot, gains, interval, tolerance=tolerance, mgl=mgl)
    box = GainBox(gains, tolerance, interval, mgl).ranges()
    est = sampled.max_frequency
    res = search_level(robot, _FREQUENCY, box, easy=(1 + _BRACKET) * est, hard=est,
                       rtol=_rtol(tolerance, rtol))
    return RegionCertificate("max_frequency", res.level, est, METHOD_FREQUENCY, tolerance,
                             res.boxes)


def region_holds(robot: Robot, gains: Gains, interval: StiffnessInterval, quantity: str,
                 level: float, *, tolerance: float = 0.0, exact: bool = True,
                 mgl: tuple[Fraction, Fraction] | None = None) -> bool:
    """Exact test of one level (no search): does every root lie in the region?

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    quantity : str
        ``"decay_rate"``, ``"min_damping"`` or ``"max_frequency"``.
    level : float
        The level: a (1/s), zeta, or omega (rad/s).
    tolerance : float, optional
        Relative gain error t.
    exact : bool, optional
        Confirm in exact arithmetic (default). ``False``: float screening only (fast, not a
        proof; for searches).
    mgl : tuple of Fraction or None, optional
        Exact range of M g l when it is uncertain, N m/rad.

    Returns
    -------
    bool
        True if proven; False if the test (float screening, then exact) could not prove it.
    """
    from synth.analysis.gain_box import _q, _test_exact, _test_float

    box = GainBox(gains, tolerance, interval, mgl).ranges()
    if quantity == "decay_rate":
        region, x = _DECAY, level
    elif quantity == "min_damping":
        region = _DAMPING
        # the smallest u with 2u/(1+u^2) >= zeta, rounded up
        x = level / (1.0 + math.sqrt(1.0 - level * level))
        while 2 * Fraction(x) / (1 + Fraction(x) ** 2) < Fraction(level):
            x = math.nextafter(x, math.inf)
    elif quantity == "max_frequency":
        region, x = _FREQUENCY, level
    else:
        raise ValueError(f"unknown quantity {quantity!r}.")
    ok, leaves = _test_float(robot, region, box, x, 2000, {})
    if not exact:
        return ok
    if not ok:  # a short exact attempt only: the float screening already failed
        return _test_exact(robot, region, [box], _q(x), 32)[0]
    return _test_exact(robot, region, leaves, _q(x), 4000)[0]
