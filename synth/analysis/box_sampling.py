"""Sampling a parameter box: its points, decay rates at points, and a worst-point search.

Sampling gives *upper* bounds on the robust decay rate (a point where the loop is slow), never a
certificate; the proofs are in :mod:`synth.analysis.box_certificate` and
:mod:`synth.analysis.certificate`.
"""

from __future__ import annotations

import itertools

import numpy as np

from synth.analysis.decay import polynomial_decay_rates
from synth.model.parameters import Gains, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients
from synth.problem.uncertainty import COORDINATES, UncertaintyBox

__all__ = [
    "box_points",
    "point_decay_rates",
    "sampled_box_decay",
    "unit_samples",
    "unit_vertices",
    "worst_point_search",
]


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
        Shape (N,), from the roots of Eq. 31 at each point.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    K, Mgl, J1, J2 = pts.T
    c = closed_loop_coefficients(Mgl, J1 + J2, J1, gains.k * gains.f1, gains.k * gains.f2,
                                 gains.k, K)
    return polynomial_decay_rates(*c)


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


def worst_point_search(
    box: UncertaintyBox,
    interval: StiffnessInterval,
    gains: Gains,
    *,
    samples: int = 2000,
    polish: int = 3,
    seed: int = 0,
) -> tuple[float, np.ndarray]:
    """Find a point of the box where the decay rate of ``gains`` is smallest (a local search).

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    gains : Gains
        Controller gains.
    samples : int, optional
        Uniform random points besides the vertices and the centre (default 2000).
    polish : int, optional
        Bounded Nelder-Mead searches started from the worst samples (default 3).
    seed : int, optional
        Seed of the random points.

    Returns
    -------
    rate : float
        Smallest decay rate found, 1/s (an upper bound on the robust rate).
    point : numpy.ndarray
        ``(K, Mgl, J1, J2)`` where it occurs.
    """
    from scipy.optimize import minimize

    coords = box.coordinates(interval)
    n = len(coords)
    t = unit_samples(n, samples=samples, seed=seed)
    rates = point_decay_rates(gains, box_points(box, interval, t, coords))
    order = np.argsort(rates)
    best_t, best_rate = t[order[0]], float(rates[order[0]])
    if n > 0:
        def f(tt: np.ndarray) -> float:
            tt = np.clip(tt, 0.0, 1.0).reshape(1, n)
            return float(point_decay_rates(gains, box_points(box, interval, tt, coords))[0])

        for i in order[:polish]:
            res = minimize(f, t[i], method="Nelder-Mead", bounds=[(0.0, 1.0)] * n,
                           options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 200 * n})
            if res.fun < best_rate:
                best_rate, best_t = float(res.fun), np.clip(res.x, 0.0, 1.0)
    point = box_points(box, interval, best_t.reshape(1, n), coords)[0]
    return best_rate, point
