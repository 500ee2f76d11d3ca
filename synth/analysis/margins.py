"""Classical margins of the loop that runs, over the stiffness interval (gridded, not certified).

The loop is broken at the actuator command (:func:`synth.analysis.closed_loop.loop_transfer`:
continuous time with the problem's lags, or the exact discretisation of the sampled-data loop
with its hold and delay). On a grid of K:

- **phase margin** and **delay margin**: the gain crossovers ``|L(j w)| = 1`` are located on a
  dense frequency grid of the loop's frequency response (the polynomials of
  :func:`synth.analysis.closed_loop.loop_polynomials`; python-control's
  :func:`control.stability_margins` gives the same on the continuous loop) and refined by
  Brent's method on ``log |L|``; the phase margin is ``180 deg + arg L`` at the crossover, the
  delay margin the extra input delay ``PM / w_c`` (s) that the loop tolerates at that
  crossover; the smallest over the crossovers is kept. In discrete time the frequencies stop
  at the Nyquist frequency ``pi / T`` and the delay margin is in seconds of continuous time.
- **gain margins** (a factor on the loop gain k, that is on ``L``): the largest factor below 1
  and the smallest above 1 at which some grid K loses stability, by bisection on the factor of
  the floating-point decay rate of the closed loop (the characteristic polynomial is affine in the
  gain products, so it is built once per K);
  ``0`` and ``inf`` when none is found in ``[1e-3, 1e3]``.

Nothing here is certified: the decay rate of a report is; these margins are evaluated at the
grid's stiffness values only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from synth.analysis.closed_loop import loop_polynomials
from synth.analysis.roots import decay_rate_function
from synth.errors import ParameterError
from synth.model.parameters import Gains
from synth.problem import Problem

__all__ = ["GAIN_RANGE", "LoopMargins", "loop_margins"]

GAIN_RANGE = (1e-3, 1e3)
"""Factors on the loop gain searched for the gain margins."""


def _frozen(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one set of gains on a grid of K (see the module docstring).

    Parameters
    ----------
    K : numpy.ndarray
        Stiffness values, N m/rad.
    phase_margin : numpy.ndarray
        Smallest phase margin at each K over its gain crossovers, deg (NaN: no crossover).
    crossover : numpy.ndarray
        The gain-crossover frequency of that margin, rad/s.
    delay_margin : numpy.ndarray
        Smallest extra input delay ``PM / w_c`` at each K, s (NaN: no crossover).
    gain_down : float
        Largest factor below 1 on the loop gain at which some grid K is unstable (0: none).
    gain_down_K : float or None
        Where, N m/rad.
    gain_up : float
        Smallest factor above 1 at which some grid K is unstable (``inf``: none).
    gain_up_K : float or None
        Where, N m/rad.
    sampled : bool
        Whether the loop is the sampled-data loop (discrete time).
    """

    K: np.ndarray
    phase_margin: np.ndarray
    crossover: np.ndarray
    delay_margin: np.ndarray
    gain_down: float
    gain_down_K: float | None
    gain_up: float
    gain_up_K: float | None
    sampled: bool

    def __post_init__(self) -> None:
        for name in ("K", "phase_margin", "crossover", "delay_margin"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    def worst(self) -> tuple[float, float, float, float]:
        """The smallest phase and delay margins over the grid and where they occur.

        Returns
        -------
        tuple of float
            ``(phase margin deg, its K, delay margin s, its K)`` (NaN where none).
        """
        out = []
        for arr in (self.phase_margin, self.delay_margin):
            if np.all(np.isnan(arr)):
                out += [math.nan, math.nan]
            else:
                i = int(np.nanargmin(arr))
                out += [float(arr[i]), float(self.K[i])]
        return out[0], out[1], out[2], out[3]


class _Polys:
    """``L = N / D`` as polynomials, evaluated fast on many frequencies."""

    def __init__(self, num: np.ndarray, den: np.ndarray, dt: float) -> None:
        self.num, self.den, self.dt = num, den, dt

    def __call__(self, w: np.ndarray) -> np.ndarray:
        x = np.exp(1j * w * self.dt) if self.dt else 1j * w
        return np.polyval(self.num, x) / np.polyval(self.den, x)


def _crossovers(L: _Polys, w_max: float) -> list[tuple[float, float]]:
    """``(w_c, phase margin deg)`` at every gain crossover up to ``w_max``."""
    from scipy.optimize import brentq

    w = np.geomspace(1e-3, w_max, 2500)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.log(np.abs(L(w)))
    out = []
    ok = np.isfinite(f[:-1]) & np.isfinite(f[1:]) & (np.sign(f[:-1]) != np.sign(f[1:]))
    for i in np.nonzero(ok)[0]:
        a, b = float(w[i]), float(w[i + 1])
        try:
            wc = brentq(lambda x: float(np.log(np.abs(L(np.array([x]))[0]))), a, b,
                        xtol=1e-12 * b)
        except ValueError:
            continue
        Lc = complex(L(np.array([wc]))[0])
        pm = math.degrees(math.atan2(Lc.imag, Lc.real)) + 180.0
        pm = (pm + 180.0) % 360.0 - 180.0
        out.append((wc, pm))
    return out


def _scaled_rates(problem: Problem, gains: Gains, K: np.ndarray
                  ) -> Callable[[float], np.ndarray]:
    """``alpha -> decay rates at each K`` of the loop with k scaled by alpha (floating point;
    :func:`synth.analysis.roots.decay_rate_function`)."""
    rates = decay_rate_function(problem, K)
    return lambda alpha: rates(Gains(gains.f1, gains.f2, gains.k * alpha))


def _gain_factor(rates: Callable[[float], np.ndarray], K: np.ndarray, up: bool
                 ) -> tuple[float, float | None]:
    """The first factor on k (above or below 1) where some K of the grid is unstable."""
    def worst(alpha: float) -> tuple[float, float]:
        r = rates(alpha)
        i = int(np.argmin(r))
        return float(r[i]), float(K[i])

    lo_f, hi_f = GAIN_RANGE
    grid = np.geomspace(1.0, hi_f if up else lo_f, 25)[1:]
    prev = 1.0
    for a in grid:
        if worst(float(a))[0] <= 0.0:
            good, bad = prev, float(a)
            for _ in range(60):
                mid = math.sqrt(good * bad)
                if worst(mid)[0] > 0.0:
                    good = mid
                else:
                    bad = mid
                if abs(math.log(bad / good)) < 1e-6:
                    break
            return bad, worst(bad)[1]
        prev = float(a)
    return (math.inf, None) if up else (0.0, None)


def loop_margins(problem: Problem, gains: Gains, *, n: int = 40) -> LoopMargins:
    """Phase, delay and gain margins of ``gains`` on the loop that runs, over a K grid.

    Parameters
    ----------
    problem : Problem
        The problem (interval, lags, sampled-data implementation; the nominal robot of an
        ``[uncertainty]`` box).
    gains : Gains
        Controller gains.
    n : int, optional
        Log-spaced stiffness values over the interval, ends included (default 40; one for a
        nominal interval).

    Returns
    -------
    LoopMargins
        The margins (floating point on the grid, not certified).
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ParameterError(f"n must be an integer >= 2, got {n!r}.")
    iv = problem.interval
    Ks = np.array([iv.K_min]) if iv.nominal else np.geomspace(iv.K_min, iv.K_max, n)
    params = {name: 0.5 * (lo + hi) for name, (lo, hi) in problem.lag_ranges.items()}
    if problem.uncertainty is not None:
        params |= {name: getattr(problem.robot, name) for name in problem.uncertainty.uncertain}
    params = params or None  # the nominal loop: the middle of each interval (Problem.loop)
    imp = problem.implementation
    w_max = 0.999 * math.pi / imp.period if imp is not None else 1e4
    pm, wc, dm = [], [], []
    for K in Ks:
        cross = _crossovers(_Polys(*loop_polynomials(problem, gains, float(K),
                                                     parameters=params)), w_max)
        if not cross:
            pm.append(math.nan)
            wc.append(math.nan)
            dm.append(math.nan)
            continue
        w_b, p_b = min(cross, key=lambda c: c[1])
        pm.append(p_b)
        wc.append(w_b)
        delays = [math.radians(p) / w for w, p in cross if p > 0.0]
        dm.append(min(delays) if delays else 0.0)
    rates = _scaled_rates(problem, gains, Ks)
    up, up_K = _gain_factor(rates, Ks, True)
    down, down_K = _gain_factor(rates, Ks, False)
    return LoopMargins(Ks, np.array(pm), np.array(wc), np.array(dm), down, down_K, up, up_K,
                       imp is not None)
