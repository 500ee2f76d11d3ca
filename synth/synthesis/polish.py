"""Batched floating-point screens and the rounding polish of the paper's quartic loop.

At a robust optimum several closed-loop roots meet, and rounding the gains to floats moves a
double root by about ``sqrt(eps)``: the exact certificate of the NLP's gains can fall short of
the NLP's value by ~1e-7 relative, depending on which way the rounding splits the root. The
polish here moves each gain by relative steps of 1e-8 down to 1e-15 (a compass pattern, plus a
few random directions at the same scales) and keeps the gains whose float test certifies the
most; every move of a round is judged at once by a vectorised Lienard-Chipart/D3 bisection
over the whole batch (:func:`quartic_rates`), and only the best few are then certified exactly.
Nothing here is a certificate: the caller certifies what it keeps
(:func:`synth.analysis.certificate.certify_interval`).
"""

from __future__ import annotations

import math

import numpy as np

from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients

__all__ = ["POLISH_STEPS", "polish_candidates", "quartic_pass", "quartic_rates"]

POLISH_STEPS = (1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13, 1e-14, 1e-15)
"""Relative steps of the compass polish."""

_RANDOM = 16
_ROUNDS = 3


def _coefficients(robot: Robot, G: np.ndarray, K: float) -> tuple[np.ndarray, ...]:
    f1, f2, k = G[:, 0], G[:, 1], G[:, 2]
    return closed_loop_coefficients(robot.Mgl, robot.J, robot.J1, k * f1, k * f2, k, K)


def quartic_pass(lo: tuple[np.ndarray, ...], hi: tuple[np.ndarray, ...], a: np.ndarray
                 ) -> np.ndarray:
    """Float Lienard-Chipart test over the interval for a batch: True where ``P_K(s - a)``
    passes for every K (the D3 quadratic's vertex included).

    Parameters
    ----------
    lo, hi : tuple of numpy.ndarray
        Monic coefficients ``(c3, c2, c1, c0)`` at ``K_min`` and ``K_max``, each of shape (B,).
    a : numpy.ndarray
        Shifts, shape (B,).

    Returns
    -------
    numpy.ndarray
        Booleans, shape (B,).
    """
    a2 = a * a
    a3 = a2 * a
    a4 = a2 * a2
    c3, c2, c1, c0 = lo
    q3 = c3 - 4.0 * a
    A2 = c2 - 3.0 * a * c3 + 6.0 * a2
    A1 = c1 - 2.0 * a * c2 + 3.0 * a2 * c3 - 4.0 * a3
    A0 = c0 - a * c1 + a2 * c2 - a3 * c3 + a4
    h3, h2, h1, h0 = hi  # h3 = c3: k f2 does not depend on K
    p2 = h2 - 3.0 * a * h3 + 6.0 * a2
    p1 = h1 - 2.0 * a * h2 + 3.0 * a2 * h3 - 4.0 * a3
    p0 = h0 - a * h1 + a2 * h2 - a3 * h3 + a4
    ok = (q3 > 0) & (A2 > 0) & (A1 > 0) & (A0 > 0) & (p2 > 0) & (p1 > 0) & (p0 > 0)
    B2, B1, B0 = p2 - A2, p1 - A1, p0 - A0
    q3A1 = q3 * A1
    q3q3 = q3 * q3
    d0 = q3A1 * A2 - A1 * A1 - q3q3 * A0
    d1 = q3 * (A2 * B1 + B2 * A1) - 2.0 * A1 * B1 - q3q3 * B0
    d2 = q3 * B2 * B1 - B1 * B1
    ok &= (d0 > 0) & (d0 + d1 + d2 > 0)
    vertex = (d2 > 0) & (d1 < 0) & (-d1 < 2.0 * d2) & (4.0 * d0 * d2 - d1 * d1 <= 0)
    return ok & ~vertex


def quartic_rates(robot: Robot, gains: np.ndarray, interval: StiffnessInterval, *,
                  lower: float, upper: float, rounds: int = 6, grid: int = 16,
                  rtol: float | None = None) -> np.ndarray:
    """Worst-case decay rates of a batch of gains by a float grid search in ``[lower, upper]``.

    Each round tests ``grid`` evenly spaced shifts inside every bracket at once and keeps the
    last that passes before the first that fails; six rounds of 16 narrow a bracket by
    ``17^6 ~ 2e7``. Not a certificate. Gains failing at ``lower`` get ``lower - |lower|``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : numpy.ndarray
        Shape (B, 3): ``f1, f2, k`` per row.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    lower, upper : float
        Bracket, 1/s.
    rounds : int, optional
        Grid rounds.
    grid : int, optional
        Shifts per round.
    rtol : float, optional
        Run only the rounds needed to narrow ``[lower, upper]`` to ``rtol`` relative (at most
        ``rounds``). None runs ``rounds``.

    Returns
    -------
    numpy.ndarray
        Rates, 1/s, shape (B,).
    """
    G = np.atleast_2d(np.asarray(gains, dtype=float))
    lo = tuple(c[:, None] for c in _coefficients(robot, G, interval.K_min))
    hi = tuple(c[:, None] for c in _coefficients(robot, G, interval.K_max))
    B = len(G)
    a_lo = np.full(B, float(lower))
    a_hi = np.full(B, float(upper))
    good = quartic_pass(tuple(c[:, 0] for c in lo), tuple(c[:, 0] for c in hi), a_lo)
    frac = np.arange(1, grid + 1) / (grid + 1)
    rows = np.arange(B)
    if rtol is not None:
        width = (float(upper) - float(lower)) / (rtol * max(abs(lower), abs(upper), 1e-300))
        if width > 1.0:
            rounds = min(rounds, math.ceil(math.log(width) / math.log(grid + 1)))
    for _ in range(rounds):
        shifts = a_lo[:, None] + (a_hi - a_lo)[:, None] * frac[None, :]
        ok = quartic_pass(lo, hi, shifts)
        # first failing shift of each row (grid if none fails)
        bad = ~ok
        first_bad = np.where(bad.any(axis=1), bad.argmax(axis=1), grid)
        new_lo = np.where(first_bad > 0, shifts[rows, np.maximum(first_bad - 1, 0)], a_lo)
        new_hi = np.where(first_bad < grid, shifts[rows, np.minimum(first_bad, grid - 1)], a_hi)
        a_lo, a_hi = new_lo, new_hi
    return np.where(good, a_lo, lower - abs(lower))


def polish_candidates(robot: Robot, gains: Gains, interval: StiffnessInterval, *,
                      lower: float, upper: float,
                      bounds: tuple[np.ndarray, np.ndarray] | None = None, seed: int = 0,
                      keep: int = 3, target: float | None = None,
                      centre_rate: float | None = None,
                      rtol: float | None = None) -> list[tuple[Gains, float]]:
    """Gains near ``gains`` whose float worst-case rate is highest, best first.

    Each round moves every gain of the current best by ``+-step`` for each step of
    :data:`POLISH_STEPS`, and adds random moves at the same scales; the best of the round
    becomes the next centre while it improves, and until its float rate reaches ``target``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        The NLP's gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    lower, upper : float
        Bracket of the float bisection, 1/s.
    bounds : tuple of numpy.ndarray, optional
        Lower and upper ends of ``(f1, f2, k)`` (moves outside are dropped).
    seed : int, optional
        Seed of the random moves.
    keep : int, optional
        Candidates returned.
    target : float, optional
        Stop after the first round whose best float rate reaches this, 1/s (the NLP's own rate:
        what rounding lost is then recovered; later rounds add about 1e-11 relative). None runs
        every round while they improve.
    centre_rate : float, optional
        The rate of ``gains`` if already known (its exact certificate), 1/s; None evaluates it.
    rtol : float, optional
        Resolution of the float rates (see :func:`quartic_rates`); None: six grid rounds.

    Returns
    -------
    list of (Gains, float)
        Distinct gains and their float rates, best first (``gains`` itself included).
    """
    rng = np.random.default_rng(seed)
    steps = np.array(POLISH_STEPS)
    centre = np.array(gains.as_tuple(), dtype=float)
    seen: dict[tuple[float, float, float], float] = {}
    best_rate = (float(centre_rate) if centre_rate is not None else
                 float(quartic_rates(robot, centre[None], interval, lower=lower, upper=upper,
                                     rtol=rtol)[0]))
    seen[tuple(centre)] = best_rate
    for _ in range(_ROUNDS):
        moves = []
        for i in range(3):
            for sgn in (1.0, -1.0):
                m = np.ones((len(steps), 3))
                m[:, i] += sgn * steps
                moves.append(m)
        scale = steps[rng.integers(0, len(steps), size=_RANDOM)]
        moves.append(1.0 + rng.standard_normal((_RANDOM, 3)) * scale[:, None])
        cand = centre[None, :] * np.vstack(moves)
        if bounds is not None:
            lo_b, hi_b = bounds
            cand = cand[np.all((cand >= lo_b) & (cand <= hi_b), axis=1)]
        if not len(cand):
            break
        rates = quartic_rates(robot, cand, interval, lower=lower, upper=upper, rtol=rtol)
        for c, r in zip(cand, rates, strict=True):
            seen[tuple(float(v) for v in c)] = float(r)
        j = int(np.argmax(rates))
        if not rates[j] > best_rate:
            break
        centre, best_rate = cand[j], float(rates[j])
        if target is not None and best_rate >= target:
            break
    ranked = sorted(seen.items(), key=lambda kv: kv[1], reverse=True)
    out = []
    for g, r in ranked[:keep]:
        if math.isfinite(r):
            out.append((Gains(*g), r))
    return out
