"""Certified pole regions over the stiffness interval, a gain box and loop parameters.

Each certificate proves, for every K in the interval, every gain in the box
``f1 (1 +- t) x f2 (1 +- t) x k (1 +- t)`` (``t = 0``: the given gains alone) and every value
of the uncertain loop coordinates (``Mgl``, ``J1``, ``J2``, the lag time constants ``ta`` and
``ts``; ``parameters=``), that every closed-loop root of the loop (any order n) lies in a region:

- **decay rate** ``a``: ``Re s < -a``. For ``t = 0`` and no uncertain loop coordinate this is the
  exact K-interval test of :func:`synth.analysis.certificate.certify_interval`; otherwise it is
  the Hermite-Bernstein box test of :mod:`synth.analysis.gain_box` on ``P(z - a)``.
- **damping ratio** ``zeta``: ``|arg(-s)| < arccos(zeta)``. With the rational unit-circle point
  ``w = ((1 - u^2) + 2 i u) / (1 + u^2)`` (angle ``gamma = 2 atan(u)``), every root of ``P``
  lies in the sector ``|arg(-s)| < pi/2 - gamma`` iff ``P(w z)`` is Hurwitz (its roots are the
  roots of ``P`` turned by ``-gamma``; the conjugate roots cover the other side). The certified
  ratio is ``sin(gamma) = 2u / (1 + u^2)``, computed exactly and rounded down.
- **largest modulus** ``omega``: ``|s| < omega``. ``s = omega (1 + z)/(1 - z)`` maps the left
  half-plane onto the disk, so the roots lie in the disk iff
  ``(1 - z)^n P(omega (1 + z)/(1 - z))`` keeps degree n (``(-1)^n P(-omega) > 0``) and is
  Hurwitz.

``P`` is the loop's division-free characteristic polynomial (leading coefficient ``J ta ts``,
positive on the box). Every transformed coefficient is linear in those of ``P``, hence
multi-affine in the box coordinates, which is what the box test needs. Bisection on the level
runs in floating point; the final proof is exact.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from synth.analysis.certificate import METHOD as METHOD_DECAY_INTERVAL
from synth.analysis.certificate import as_loop, certify_interval
from synth.analysis.gain_box import (
    BoxSpace,
    GainBox,
    ParameterRanges,
    _q,
    _Region,
    _space,
    _test_exact,
    _test_float,
    parameter_axes,
    search_level,
)
from synth.model.loop import CompliantSole, Loop, damping_ratios, polynomial_roots
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import taylor_shift

__all__ = [
    "METHOD_DAMPING",
    "METHOD_DECAY_BOX",
    "METHOD_DECAY_INTERVAL",
    "METHOD_FREQUENCY",
    "RegionCertificate",
    "SampledRegions",
    "certify_decay",
    "certify_max_frequency",
    "certify_min_damping",
    "mgl_robots",
    "region_holds",
    "region_space",
    "roots_on_grid",
    "sample_regions",
]

_BRACKET = 1e-4
"""Relative width of the first bracket below the sampled worst case (widened when needed)."""

METHOD_DECAY_BOX = "hermite-bernstein-box/shift"
METHOD_DAMPING = "hermite-bernstein-box/rotation"
METHOD_FREQUENCY = "hermite-bernstein-box/moebius"

Plant = Robot | Loop
Parameters = Mapping[str, tuple[Any, Any]] | Sequence[tuple[str, Any, Any]] | None


@dataclass(frozen=True, slots=True)
class RegionCertificate:
    """A proven pole-region level over the stiffness interval, the gain box and the uncertain
    loop coordinates.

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
        Boxes in the exact proof (0 for the interval test).
    parameters : tuple, optional
        The uncertain loop coordinates the level also holds over, ``((name, lo, hi), ...)``
        (floats; N m/rad for Mgl, kg m^2 for J1 and J2, s for ta and ts); empty: the loop's
        own values.
    """

    quantity: str
    value: float | None
    sampled: float
    method: str
    tolerance: float
    boxes: int
    parameters: tuple[tuple[str, float, float], ...] = ()


# --------------------------------------------------------------------------------------------
# Transforms: ascending division-free coefficients of every vertex, level -> ascending q
# --------------------------------------------------------------------------------------------


def _shift(C: Any, a: Any, exact: bool) -> Any:
    if exact:
        return [list(taylor_shift(tuple(row[::-1]), a))[::-1] for row in C]
    m = C.shape[1]
    T = _shift_matrix(m - 1, a)
    return C @ T


def _shift_matrix(n: int, a: float) -> np.ndarray:
    """``T`` with ``q = p T`` for ascending rows: ``q_l = sum_i C(i, l) (-a)^(i - l) p_i``."""
    T = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for l in range(i + 1):
            T[i, l] = math.comb(i, l) * (-a) ** (i - l)
    return T


def _rotate(C: Any, u: Any, exact: bool) -> Any:
    if not exact:
        m = C.shape[1]
        n = m - 1
        w = complex(1.0 - u * u, 2.0 * u)
        r = 1.0 + u * u
        j = np.arange(m)
        return C * (w**j * r ** (n - j))
    re, im = 1 - u * u, 2 * u
    r = 1 + u * u
    m = len(C[0])
    n = m - 1
    rpow = [r ** (n - j) for j in range(m)]
    wpow = []
    pr, pi = u * 0 + 1, u * 0
    for _ in range(m):
        wpow.append((pr, pi))
        pr, pi = pr * re - pi * im, pr * im + pi * re
    out = []
    for row in C:
        q = []
        for j in range(m):
            scale = row[j] * rpow[j]
            q.append((scale * wpow[j][0], scale * wpow[j][1]))
        out.append(q)
    return out


@functools.lru_cache(maxsize=16)
def _moebius_matrix(n: int) -> tuple[tuple[int, ...], ...]:
    """``M[j][m]``: coefficient of ``z^m`` in ``(1 + z)^j (1 - z)^(n - j)``."""
    rows = []
    for j in range(n + 1):
        p = [math.comb(j, i) for i in range(j + 1)]
        q = [math.comb(n - j, i) * (-1) ** i for i in range(n - j + 1)]
        prod = [0] * (n + 1)
        for a, x in enumerate(p):
            for b, y in enumerate(q):
                prod[a + b] += x * y
        rows.append(tuple(prod))
    return tuple(rows)


def _moebius(C: Any, omega: Any, exact: bool) -> Any:
    if not exact:
        m = C.shape[1]
        n = m - 1
        M = np.array(_moebius_matrix(n), dtype=float)
        return (C * omega ** (np.arange(m) - n)) @ M
    m = len(C[0])
    n = m - 1
    M = _moebius_matrix(n)
    wp = [omega**j for j in range(m)]
    out = []
    for row in C:
        scaled = [row[j] * wp[j] for j in range(m)]
        out.append([sum((scaled[j] * M[j][c] for j in range(m) if M[j][c]), scaled[0] * 0)
                    for c in range(m)])
    return out


_DECAY = _Region(transform=_shift, complex_valued=False, leading_positive=False)
_DAMPING = _Region(transform=_rotate, complex_valued=True, leading_positive=False)
_FREQUENCY = _Region(transform=_moebius, complex_valued=False, leading_positive=True)


# --------------------------------------------------------------------------------------------
# The box of a plant: its loop, its axes and their ranges
# --------------------------------------------------------------------------------------------


def region_space(plant: Plant, gains: Gains, interval: StiffnessInterval, *,
                 tolerance: float = 0.0, mgl: tuple[Fraction, Fraction] | None = None,
                 parameters: Parameters = None) -> tuple[BoxSpace, tuple]:
    """The coordinate space and the exact box of the pole-region certificates.

    Parameters
    ----------
    plant : Robot or Loop
        The loop (a Robot stands for the paper's loop of that robot); its parameters give
        every coordinate that is not uncertain.
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    tolerance : float, optional
        Relative gain error t of the box.
    mgl : tuple of Fraction or None, optional
        Range of M g l, N m/rad.
    parameters : mapping or sequence, optional
        Further uncertain loop coordinates (see :func:`synth.analysis.gain_box.parameter_axes`).

    Returns
    -------
    space : BoxSpace
        The loop and the axes.
    box : tuple
        Exact ranges of the axes.
    """
    loop = as_loop(plant)
    gb = GainBox(gains, tolerance, interval, parameters=parameter_axes(mgl, parameters))
    return _space(loop, gb.axes), gb.ranges()


def _extra(plant: Plant, mgl: Any, parameters: Parameters) -> tuple[Loop, ParameterRanges]:
    loop = as_loop(plant)
    extra = parameter_axes(mgl, parameters)
    coords = loop.model.coordinates
    bad = [n for n, _, _ in extra if n not in coords]
    if bad:
        from synth.errors import ParameterError

        raise ParameterError(
            f"the loop {loop.model.name!r} has no coordinate {bad[0]!r} (coordinates: "
            f"{', '.join(coords)}); an uncertain lag needs the loop with that lag.")
    return loop, extra


def _float_ranges(extra: ParameterRanges) -> tuple[tuple[str, float, float], ...]:
    return tuple((n, float(lo), float(hi)) for n, lo, hi in extra)


def _rate_scale(loop: Loop, extra: ParameterRanges, interval: StiffnessInterval) -> float:
    """The foot-mode frequency at the box's softest corner (a scale, not a claim)."""
    if not isinstance(loop.model, CompliantSole):
        return loop.rate_scale(interval)
    r = {n: (float(lo), float(hi)) for n, lo, hi in extra}
    if not r:
        return loop.robot.foot_mode(interval.K_min)
    Mgl = r["Mgl"][1] if "Mgl" in r else loop.Mgl
    J = (r["J1"][1] if "J1" in r else loop.value("J1")) + (
        r["J2"][1] if "J2" in r else loop.value("J2"))
    return math.sqrt(max(interval.K_min - Mgl, 0.0) / J)


# --------------------------------------------------------------------------------------------
# Sampling (the brackets, and the independent check that a certificate never beats)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SampledRegions:
    """Worst values over sampled points of the box and the interval (not a certificate).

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


def _parameter_points(extra: ParameterRanges, interior: int, seed: int
                      ) -> list[dict[str, float]]:
    """The vertices of the loop-coordinate box (``[{}]`` without one) and ``interior``
    seeded random points inside it."""
    names = [n for n, _, _ in extra]
    ends = [(float(lo), float(hi)) for _, lo, hi in extra]
    pts = [dict(zip(names, c, strict=True)) for c in itertools.product(*ends)]
    if extra and interior:
        rng = np.random.default_rng(seed + 7919)
        for u in rng.random((interior, len(names))):
            pts.append({n: lo + ui * (hi - lo) for n, (lo, hi), ui in zip(names, ends, u,
                                                                            strict=True)})
    return pts


def _grid_roots(loop: Loop, gains_list: list[Gains], K: np.ndarray,
                point: Mapping[str, float]) -> np.ndarray:
    f1 = np.repeat([g.f1 for g in gains_list], len(K))
    f2 = np.repeat([g.f2 for g in gains_list], len(K))
    k = np.repeat([g.k for g in gains_list], len(K))
    KK = np.tile(K, len(gains_list))
    x = loop.coordinates(KK)
    x.update(point)
    c = loop.model.numerators(x, k * f1, k * f2, k)
    C = np.stack([np.broadcast_to(np.asarray(ci, dtype=float), KK.shape) for ci in c], axis=-1)
    return polynomial_roots(C / C[:, :1])


def roots_on_grid(plant: Plant, gains_list: list[Gains], K: np.ndarray) -> np.ndarray:
    """Closed-loop roots for every gain set and stiffness (companion eigenvalues).

    Parameters
    ----------
    plant : Robot or Loop
        The loop (a Robot stands for the paper's loop of that robot).
    gains_list : list of Gains
        Gain sets.
    K : numpy.ndarray
        Stiffnesses, N m/rad.

    Returns
    -------
    numpy.ndarray
        Complex roots, shape ``(len(gains_list) * len(K), order)``.
    """
    return _grid_roots(as_loop(plant), gains_list, np.asarray(K, dtype=float), {})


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


def sample_regions(plant: Plant, gains: Gains, interval: StiffnessInterval, *,
                   tolerance: float = 0.0, n_K: int = 257, interior: int = 0,
                   seed: int = 0, mgl: tuple[Fraction, Fraction] | None = None,
                   parameters: Parameters = None) -> SampledRegions:
    """Worst decay, damping and |s| over corners, centre and random interior gains of the box,
    the vertices (and ``interior`` random points) of the loop-coordinate box and ``n_K``
    stiffnesses (geometric grid with both ends): an estimate, not a proof.

    Parameters
    ----------
    plant : Robot or Loop
        The loop (a Robot stands for the paper's loop of that robot).
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    tolerance : float, optional
        Relative gain error t of the box (default 0).
    n_K : int, optional
        Stiffness samples (default 257).
    interior : int, optional
        Random interior points of the gain box and of the loop-coordinate box (default 0).
    seed : int, optional
        Seed of the interior points.
    mgl : tuple of Fraction or None, optional
        Range of M g l (both ends are sampled), N m/rad.
    parameters : mapping or sequence, optional
        Further uncertain loop coordinates (every vertex is sampled).

    Returns
    -------
    SampledRegions
        The worst sampled values.
    """
    loop, extra = _extra(plant, mgl, parameters)
    gbox = GainBox(gains, tolerance, interval)
    if interval.nominal:
        K = np.array([interval.K_min])
    else:
        K = np.geomspace(interval.K_min, interval.K_max, n_K)
        K[0], K[-1] = interval.K_min, interval.K_max
    gl = _sample_gains(gbox, interior, seed)
    r = np.concatenate([_grid_roots(loop, gl, K, p)
                        for p in _parameter_points(extra, interior, seed)])
    return SampledRegions(decay_rate=float(np.min(-r.real)),
                          min_damping=float(np.min(damping_ratios(r))),
                          max_frequency=float(np.max(np.abs(r))))


# --------------------------------------------------------------------------------------------
# Certificates
# --------------------------------------------------------------------------------------------


def _rtol(tolerance: float, rtol: float | None) -> float:
    if rtol is not None:
        return rtol
    return 1e-9 if tolerance == 0.0 else 1e-6


def certify_decay(plant: Plant, gains: Gains, interval: StiffnessInterval, *,
                  tolerance: float = 0.0, rtol: float | None = None,
                  sampled: SampledRegions | None = None,
                  mgl: tuple[Fraction, Fraction] | None = None,
                  parameters: Parameters = None,
                  bracket: float = _BRACKET) -> RegionCertificate:
    """Certified worst-case decay rate over the interval, the gain box and the loop box.

    Parameters
    ----------
    plant : Robot or Loop
        The loop, any order (a Robot stands for the paper's loop of that robot).
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    tolerance : float, optional
        Relative gain error t (default 0: with no uncertain loop coordinate, the exact
        K-interval test alone).
    rtol : float, optional
        Relative width of the bisection (default 1e-9 without a gain box, 1e-6 with one).
    sampled : SampledRegions, optional
        A sample to reuse for the bracket.
    mgl : tuple of Fraction or None, optional
        Exact range of M g l when it is uncertain, N m/rad (a box coordinate).
    parameters : mapping or sequence, optional
        Further uncertain loop coordinates, ``{name: (lo, hi)}`` for any of Mgl (N m/rad),
        J1, J2 (kg m^2), ta, ts (s).
    bracket : float, optional
        Relative width of the first bracket below the sampled value (default 1e-4; widened
        when needed). A wider one with a larger ``rtol`` gives a quicker, looser certificate.

    Returns
    -------
    RegionCertificate
        ``value`` in 1/s; negative when the box is not proven robustly stable.
    """
    loop, extra = _extra(plant, mgl, parameters)
    sampled = sampled or sample_regions(loop, gains, interval, tolerance=tolerance,
                                        parameters=extra)
    if tolerance == 0.0 and not extra:
        cert = certify_interval(loop, gains, interval)
        return RegionCertificate("decay_rate", cert.decay_rate, sampled.decay_rate,
                                 cert.method, 0.0, 0)
    space, box = region_space(loop, gains, interval, tolerance=tolerance, parameters=extra)
    est = sampled.decay_rate
    scale = abs(est) + _rate_scale(loop, extra, interval)
    res = search_level(space, _DECAY, box, easy=est - bracket * scale, hard=est,
                       rtol=_rtol(tolerance, rtol))
    value = res.level
    if value is None:  # not even a crude rate: report a certified, very negative one
        value = -math.inf
    return RegionCertificate("decay_rate", value, est, METHOD_DECAY_BOX, tolerance, res.boxes,
                             _float_ranges(extra))


def certify_min_damping(plant: Plant, gains: Gains, interval: StiffnessInterval, *,
                        tolerance: float = 0.0, rtol: float | None = None,
                        sampled: SampledRegions | None = None,
                        mgl: tuple[Fraction, Fraction] | None = None,
                        parameters: Parameters = None,
                        bracket: float = _BRACKET) -> RegionCertificate:
    """Certified worst-case damping ratio of the closed-loop roots.

    Parameters
    ----------
    plant : Robot or Loop
        The loop, any order (a Robot stands for the paper's loop of that robot).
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
    parameters : mapping or sequence, optional
        Further uncertain loop coordinates (see :func:`certify_decay`).
    bracket : float, optional
        Relative width of the first bracket below the sampled value (default 1e-4; widened
        when needed). A wider one with a larger ``rtol`` gives a quicker, looser certificate.

    Returns
    -------
    RegionCertificate
        ``value``: every root has damping ratio above it; None if not robustly stable.
    """
    loop, extra = _extra(plant, mgl, parameters)
    sampled = sampled or sample_regions(loop, gains, interval, tolerance=tolerance,
                                        parameters=extra)
    method = METHOD_DAMPING
    where = _float_ranges(extra)
    zeta = sampled.min_damping
    if not zeta > 0.0:
        return RegionCertificate("min_damping", None, zeta, method, tolerance, 0, where)
    space, box = region_space(loop, gains, interval, tolerance=tolerance, parameters=extra)
    u_hard = min(zeta / (1.0 + math.sqrt(max(1.0 - zeta * zeta, 0.0))), 1.0)
    res = search_level(space, _DAMPING, box, easy=(1 - bracket) * u_hard, hard=u_hard,
                       rtol=_rtol(tolerance, rtol))
    if res.level is None or res.level <= 0.0:
        ok = search_level(space, _DAMPING, box, easy=0.0, hard=1e-300, rtol=1.0, max_iter=0)
        value = 0.0 if ok.level is not None else None
        return RegionCertificate("min_damping", value, zeta, method, tolerance, ok.boxes, where)
    u = Fraction(res.level)
    exact = 2 * u / (1 + u * u)
    value = float(exact)
    if Fraction(value) > exact:
        value = math.nextafter(value, -math.inf)
    return RegionCertificate("min_damping", value, zeta, method, tolerance, res.boxes, where)


def certify_max_frequency(plant: Plant, gains: Gains, interval: StiffnessInterval, *,
                          tolerance: float = 0.0, rtol: float | None = None,
                          sampled: SampledRegions | None = None,
                          mgl: tuple[Fraction, Fraction] | None = None,
                          parameters: Parameters = None,
                          bracket: float = _BRACKET) -> RegionCertificate:
    """Certified largest modulus |s| of the closed-loop roots.

    Parameters
    ----------
    plant : Robot or Loop
        The loop, any order (a Robot stands for the paper's loop of that robot).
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
    parameters : mapping or sequence, optional
        Further uncertain loop coordinates (see :func:`certify_decay`).
    bracket : float, optional
        Relative width of the first bracket below the sampled value (default 1e-4; widened
        when needed). A wider one with a larger ``rtol`` gives a quicker, looser certificate.

    Returns
    -------
    RegionCertificate
        ``value`` in rad/s: every root has ``|s| < value``.
    """
    loop, extra = _extra(plant, mgl, parameters)
    sampled = sampled or sample_regions(loop, gains, interval, tolerance=tolerance,
                                        parameters=extra)
    space, box = region_space(loop, gains, interval, tolerance=tolerance, parameters=extra)
    est = sampled.max_frequency
    res = search_level(space, _FREQUENCY, box, easy=(1 + bracket) * est, hard=est,
                       rtol=_rtol(tolerance, rtol))
    return RegionCertificate("max_frequency", res.level, est, METHOD_FREQUENCY, tolerance,
                             res.boxes, _float_ranges(extra))


def region_holds(plant: Plant, gains: Gains, interval: StiffnessInterval, quantity: str,
                 level: float, *, tolerance: float = 0.0, exact: bool = True,
                 mgl: tuple[Fraction, Fraction] | None = None,
                 parameters: Parameters = None) -> bool:
    """Exact test of one level (no search): does every root lie in the region?

    Parameters
    ----------
    plant : Robot or Loop
        The loop, any order (a Robot stands for the paper's loop of that robot).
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
    parameters : mapping or sequence, optional
        Further uncertain loop coordinates (see :func:`certify_decay`).

    Returns
    -------
    bool
        True if proven; False if the test (float screening, then exact) could not prove it.
    """
    loop, extra = _extra(plant, mgl, parameters)
    space, box = region_space(loop, gains, interval, tolerance=tolerance, parameters=extra)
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
        from synth.errors import ParameterError

        raise ParameterError(
            f"unknown quantity {quantity!r}; expected decay_rate, min_damping or max_frequency.")
    ok, leaves = _test_float(space, region, box, x, 2000, {})
    if not exact:
        return ok
    if not ok:  # a short exact attempt only: the float screening already failed
        return _test_exact(space, region, [box], _q(x), 32)[0]
    return _test_exact(space, region, leaves, _q(x), 4000)[0]
