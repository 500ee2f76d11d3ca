"""Roots of the loop that runs, for the views of a report: poles at one stiffness, the worst
damping over the interval, and the decay rate beyond the interval.

Everything here is floating point on a grid of K: these numbers *describe* the loop and are
labelled gridded (not certified) wherever they are shown. The certified numbers come from the
certificates (:func:`synth.analyze`).

"The loop that runs" is the loop the problem states:

- continuous time, with the actuator and sensor lags of the problem (:attr:`Problem.loop`):
  the roots of the characteristic polynomial (:meth:`synth.model.loop.Loop.roots`);
- with an ``[implementation]`` table, the sampled-data loop with its hold and delay
  (:mod:`synth.model.sampled`): the eigenvalues z of ``Phi_cl``, shown as the equivalent roots
  ``s = ln(z) / T`` (principal branch), so that ``-max Re s`` is the sampled decay rate
  ``-ln(rho) / T`` and the damping ratio of a pair is that of ``s``;
- with an ``[uncertainty]`` box, the nominal robot (``problem.robot``): gridded views of one
  robot; the certificates cover the box;
- with a lag stated as an interval, the loop at the middle of the interval
  (:attr:`Problem.loop`): gridded views of one loop; the certificates cover the interval.

Damping ratios follow the one convention of :func:`synth.model.loop.damping_ratios`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.errors import ParameterError
from synth.model.loop import damping_ratios
from synth.model.parameters import Gains, StiffnessInterval
from synth.model.sampled import delta_blocks, feedback_rows, sampled_decay_rates
from synth.problem import Problem

__all__ = [
    "DampingSample",
    "OutsideCurve",
    "PoleData",
    "certified_rate_over",
    "decay_rate_function",
    "loop_decay_rates",
    "loop_description",
    "loop_roots",
    "outside_curve",
    "poles_at",
    "stability_boundary",
    "worst_damping",
]


def _frozen(a: Any, dtype: type) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


def _check(problem: Problem, gains: Gains) -> None:
    if not isinstance(problem, Problem):
        raise ParameterError(f"expected a synth.Problem, got {type(problem).__name__}.")
    if not isinstance(gains, Gains):
        raise ParameterError(f"expected synth.Gains, got {type(gains).__name__}.")


def loop_description(problem: Problem) -> str:
    """The loop whose roots these functions give, in words.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    str
        For example ``"sampled-data loop (T = 5 ms, delay = 5 ms, zoh; roots s = ln(z)/T)"``.
    """
    parts = []
    imp = problem.implementation
    if imp is not None:
        parts.append(f"sampled-data loop ({imp.describe()}; roots s = ln(z)/T)")
    else:
        parts.append("continuous-time loop")
    lags = [lag.describe() for lag in (problem.actuator, problem.sensor) if lag is not None]
    if lags:
        parts.append("with " + " and ".join(lags))
    middles = [f"{name} = {0.5 * (lo + hi) * 1e3:.6g} ms"
               for name, (lo, hi) in problem.lag_ranges.items()]
    if middles:
        parts.append("views at the middle of the lag interval (" + ", ".join(middles)
                     + "; the certificates cover the whole interval)")
    if problem.uncertainty is not None:
        parts.append("nominal robot of the [uncertainty] box")
    return ", ".join(parts)


def _sampled_w(problem: Problem, gains: Gains, Ks: np.ndarray,
               implementation: Any = None) -> np.ndarray:
    """Eigenvalues ``w = (z - 1)/T`` of the delta-form sampled loop at each K (batched)."""
    imp = implementation if implementation is not None else problem.implementation
    loop = problem.loop
    flat = Ks.ravel()
    out = []
    for i0 in range(0, flat.size, 256):
        M0, gv, sc = delta_blocks(loop, flat[i0:i0 + 256], imp)
        rows = feedback_rows(loop, np.tile(gains.as_tuple(), (len(M0), 1)), sc)
        out.append(np.linalg.eigvals(M0 - gv @ rows))
    return np.concatenate(out).reshape(*Ks.shape, -1)


def _sampled_roots(problem: Problem, gains: Gains, Ks: np.ndarray) -> np.ndarray:
    T = problem.implementation.period
    w = _sampled_w(problem, gains, Ks)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.log1p(T * w.astype(complex)) / T  # z = 1 + T w, principal branch
    return np.where(np.isfinite(s), s, -np.inf + 0j)


def loop_roots(problem: Problem, gains: Gains, K: Any) -> np.ndarray:
    """Roots of the loop that runs at each stiffness (see the module docstring), 1/s.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Controller gains.
    K : float or array_like
        Stiffness values, N m/rad.

    Returns
    -------
    numpy.ndarray
        Complex, shape ``(*K.shape, n)``; for a sampled loop the equivalent roots
        ``ln(z)/T`` (``-inf`` for an eigenvalue z = 0 of the held input).
    """
    _check(problem, gains)
    Ks = np.asarray(K, dtype=float)
    if problem.implementation is not None:
        return _sampled_roots(problem, gains, Ks)
    return problem.loop.roots(gains, Ks)


def loop_decay_rates(problem: Problem, gains: Gains, K: Any) -> np.ndarray:
    """``-max Re s`` of the loop that runs at each stiffness, 1/s (gridded, not certified).

    For a sampled loop this is ``-ln(rho(Phi_cl)) / T``
    (:func:`synth.model.sampled.sampled_decay_rates`).

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Controller gains.
    K : float or array_like
        Stiffness values, N m/rad.

    Returns
    -------
    numpy.ndarray
        Shape of K; negative where the loop is unstable.
    """
    _check(problem, gains)
    Ks = np.asarray(K, dtype=float)
    if problem.implementation is not None:
        return sampled_decay_rates(problem.loop, gains, Ks.ravel(),
                                   problem.implementation).reshape(Ks.shape)
    return problem.loop.decay_rates(gains, Ks)


def decay_rate_function(problem: Problem, K: Any, *, implementation: Any = None
                        ) -> Callable[[Gains], np.ndarray]:
    """``gains -> decay rates at each K`` of the loop that runs, built once for many gains.

    For a sampled loop the matrix exponentials of the exact discretisation do not depend on
    the gains: they are computed once for the whole grid (batched), and each set of gains costs
    one batch of 5 x 5 eigenvalue problems. Floating point, gridded.

    Parameters
    ----------
    problem : Problem
        The problem.
    K : array_like
        Stiffness values, N m/rad.
    implementation : Implementation, optional
        Another period and delay than the problem's (for period sweeps).

    Returns
    -------
    callable
        ``rates(gains) -> numpy.ndarray`` of shape ``(len(K),)``, 1/s.
    """
    Ks = np.atleast_1d(np.asarray(K, dtype=float))
    imp = implementation if implementation is not None else problem.implementation
    if imp is None:
        loop = problem.loop
        return lambda gains: np.atleast_1d(loop.decay_rates(gains, Ks))
    T = imp.period
    loop = problem.loop
    blocks = [delta_blocks(loop, Ks[i0:i0 + 256], imp) for i0 in range(0, Ks.size, 256)]

    def rates(gains: Gains) -> np.ndarray:
        out = []
        for M0, gv, sc in blocks:
            rows = feedback_rows(loop, np.tile(gains.as_tuple(), (len(M0), 1)), sc)
            w = np.linalg.eigvals(M0 - gv @ rows)
            t = 2.0 * T * w.real + T * T * np.abs(w) ** 2  # |1 + T w|^2 - 1, no cancellation
            out.append(-np.max(np.log1p(np.maximum(t, -1.0 + 2.0**-52)), axis=-1) / (2.0 * T))
        return np.concatenate(out)

    return rates


@dataclass(frozen=True, slots=True)
class PoleData:
    """The roots of the loop that runs for one set of gains at one stiffness.

    Parameters
    ----------
    K : float
        Stiffness, N m/rad.
    roots : numpy.ndarray
        Roots, 1/s, sorted by decreasing real part (slowest first), upper root of a pair
        first; equivalent roots ``ln(z)/T`` for a sampled loop.
    period : float or None, optional
        Control period T of a sampled loop, s (None: continuous time).
    """

    K: float
    roots: np.ndarray
    period: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "roots", _frozen(self.roots, complex))

    @property
    def damping(self) -> np.ndarray:
        """Damping ratio of each root (:func:`synth.model.loop.damping_ratios`)."""
        r = self.roots
        return np.where(np.isfinite(r.real), damping_ratios(np.where(np.isfinite(r.real), r,
                                                                     -1.0)), 1.0)

    @property
    def natural_frequency(self) -> np.ndarray:
        """``|s|`` of each root, rad/s."""
        return np.abs(self.roots)

    @property
    def damped_frequency(self) -> np.ndarray:
        """``|Im s|`` of each root, rad/s (0 for a real root)."""
        return np.abs(np.where(np.isfinite(self.roots.real), self.roots.imag, 0.0))

    @property
    def z(self) -> np.ndarray | None:
        """Eigenvalues ``z = exp(s T)`` of a sampled loop (None in continuous time)."""
        if self.period is None:
            return None
        with np.errstate(invalid="ignore"):
            return np.where(np.isfinite(self.roots.real), np.exp(self.roots * self.period), 0.0)


def _tidy(roots: np.ndarray) -> np.ndarray:
    finite = np.isfinite(roots.real)
    mag = np.where(finite, np.abs(roots), 1.0)
    real = np.abs(roots.imag) < 1e-12 * np.maximum(mag, 1.0)
    roots = np.where(real & finite, roots.real + 0j, roots)
    order = np.lexsort((-np.where(finite, roots.imag, 0.0),
                        -np.where(finite, roots.real, -np.inf)))
    return roots[order]


def poles_at(problem: Problem, gains: Gains, K: float) -> PoleData:
    """Roots of the loop that runs for ``gains`` at the stiffness ``K``.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Controller gains.
    K : float
        Stiffness, N m/rad.

    Returns
    -------
    PoleData
        The roots, slowest first.
    """
    roots = loop_roots(problem, gains, np.array([float(K)]))[0]
    imp = problem.implementation
    return PoleData(float(K), _tidy(roots), None if imp is None else imp.period)


@dataclass(frozen=True, slots=True)
class DampingSample:
    """The smallest damping ratio of the loop's roots over a grid of K (gridded).

    Parameters
    ----------
    gains : Gains
        The gains.
    n : int
        Number of stiffness values (log-spaced over the interval, ends included).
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


def worst_damping(problem: Problem, gains: Gains, *, n: int = 400) -> DampingSample:
    """Smallest damping ratio of the roots of the loop that runs on ``n`` stiffness values.

    Parameters
    ----------
    problem : Problem
        The problem (its interval and loop).
    gains : Gains
        Controller gains.
    n : int, optional
        Log-spaced samples over the interval, ends included (default 400).

    Returns
    -------
    DampingSample
        The worst ratio, where it occurs and the root. A grid, not a bound: between the
        grid points the ratio may be a little smaller.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ParameterError(f"n must be an integer >= 2, got {n!r}.")
    iv = problem.interval
    K = np.unique(np.geomspace(iv.K_min, iv.K_max, n))
    roots = loop_roots(problem, gains, K)
    finite = np.isfinite(roots.real)
    zeta = np.where(finite, damping_ratios(np.where(finite, roots, -1.0)), np.inf)
    i, j = np.unravel_index(int(np.argmin(zeta)), zeta.shape)
    root = complex(roots[i, j])
    return DampingSample(gains, int(K.size), float(zeta[i, j]), float(K[i]),
                         complex(root.real, abs(root.imag)))


def stability_boundary(problem: Problem, gains: Gains, K_unstable: float, K_stable: float, *,
                       rtol: float = 1e-9) -> float:
    """Stiffness where the loop that runs loses stability, by bisection on the decay rate.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Controller gains.
    K_unstable : float
        A stiffness where the decay rate is at most 0, N m/rad.
    K_stable : float
        A stiffness where it is positive, N m/rad.
    rtol : float, optional
        Relative width of the final bracket (default 1e-9).

    Returns
    -------
    float
        The stable end of the final bracket, N m/rad (floating-point eigenvalues: a located
        crossing, not a certificate).
    """
    lo, hi = float(K_unstable), float(K_stable)

    def rate(K: float) -> float:
        return float(loop_decay_rates(problem, gains, np.array([K]))[0])

    if not (rate(lo) <= 0.0 < rate(hi)):
        raise ParameterError("stability_boundary needs an unstable and a stable stiffness.")
    for _ in range(200):
        if abs(hi - lo) <= rtol * max(abs(hi), 1.0):
            break
        mid = 0.5 * (lo + hi)
        if rate(mid) > 0.0:
            hi = mid
        else:
            lo = mid
    return hi


def certified_rate_over(problem: Problem, gains: Gains, interval: StiffnessInterval) -> float:
    """Certified worst-case decay rate of ``gains`` over another stiffness interval, 1/s.

    The certificate of the loop the problem states, on ``interval`` instead of the problem's:
    the exact K-interval certificate (any order, lags included), the box certificate with an
    ``[uncertainty]`` table, the ball-arithmetic sampled-data certificate with an
    ``[implementation]`` table. Gains alone (no gain box).

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        The interval, N m/rad.

    Returns
    -------
    float
        The certified rate, 1/s.
    """
    _check(problem, gains)
    if problem.implementation is not None:
        from synth.analysis.sampled_certificate import SampledScope, certify_sampled

        scope = SampledScope.of(problem.loop, interval, problem.implementation,
                                uncertainty=problem.uncertainty, lags=problem.lag_ranges)
        return certify_sampled(scope, gains).decay_rate
    if problem.uncertainty is not None and problem.loop.quartic:
        from synth.analysis.box_certificate import certify_box

        return certify_box(problem.uncertainty, gains, interval).decay_rate
    if problem.uncertainty is not None or problem.lag_ranges:
        # the same certificate as analyze: over the parameter box and the lag intervals
        from synth.analysis.box_certificate import certify_loop_box
        from synth.analysis.goals import parameter_ranges

        return certify_loop_box(problem.loop, gains, interval,
                                parameters=parameter_ranges(problem),
                                uncertainty=problem.uncertainty).decay_rate
    from synth.analysis.certificate import certify_interval

    return certify_interval(problem.loop, gains, interval).decay_rate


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
        Stiffness values, N m/rad, log-spaced over ``[lo K_min, hi K_max]``.
    rate : numpy.ndarray
        ``-max Re s`` of the loop that runs at each K (floating point), 1/s; negative where
        it is unstable.
    stiff : StiffnessInterval
        ``[K_min, hi K_max]``: the design interval extended to stiffer soles.
    stiff_rate : float or None
        Certified robust decay rate over ``stiff`` (None: not computed), 1/s.
    boundary_K : float or None
        Where the loop loses stability below K_min (bisection to 1e-9 relative on the
        eigenvalues), N m/rad; None when every K of the grid below K_min is stable.
    """

    label: str
    gains: Gains
    K: np.ndarray
    rate: np.ndarray
    stiff: StiffnessInterval
    stiff_rate: float | None
    boundary_K: float | None

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", _frozen(self.K, float))
        object.__setattr__(self, "rate", _frozen(self.rate, float))
        if self.K.shape != self.rate.shape:
            raise ParameterError("OutsideCurve: K and rate must have one shape.")

    def rate_at(self, K: float) -> float:
        """Decay rate at one stiffness (interpolated on log K between grid points).

        Parameters
        ----------
        K : float
            Stiffness, N m/rad, inside the grid's range.

        Returns
        -------
        float
            1/s.
        """
        return float(np.interp(math.log(K), np.log(self.K), self.rate))


def outside_curve(problem: Problem, gains: Gains, *, label: str, n: int = 240,
                  lo: float = 0.5, hi: float = 2.0, certify: bool = True) -> OutsideCurve:
    """Decay rate of ``gains`` on the loop that runs for K from ``lo K_min`` to ``hi K_max``.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Controller gains.
    label : str
        Which gains (for legends).
    n : int, optional
        Log-spaced stiffness values (default 240), plus the interval ends.
    lo, hi : float, optional
        Factors on K_min and K_max (defaults 0.5 and 2).
    certify : bool, optional
        Certify the rate over ``[K_min, hi K_max]`` (:func:`certified_rate_over`; default).

    Returns
    -------
    OutsideCurve
        The curve, the located stability boundary below K_min and the certified rate over the
        interval extended to stiffer soles.
    """
    if not (0.0 < lo <= 1.0 <= hi and math.isfinite(hi)):
        raise ParameterError(f"need 0 < lo <= 1 <= hi < inf, got lo = {lo!r}, hi = {hi!r}.")
    iv = problem.interval
    K_lo, K_hi = lo * iv.K_min, hi * iv.K_max
    K = np.unique(np.concatenate([np.geomspace(K_lo, K_hi, n), [iv.K_min, iv.K_max]]))
    rate = loop_decay_rates(problem, gains, K)
    stiff = StiffnessInterval(iv.K_min, K_hi)
    below = np.nonzero((K <= iv.K_min) & (rate <= 0.0))[0]
    boundary = None
    if below.size and K[below[-1]] < iv.K_min and rate[below[-1] + 1] > 0.0:
        j = int(below[-1])
        boundary = stability_boundary(problem, gains, float(K[j]), float(K[j + 1]))
    elif below.size:
        boundary = iv.K_min
    stiff_rate = certified_rate_over(problem, gains, stiff) if certify else None
    return OutsideCurve(label, gains, K, rate, stiff, stiff_rate, boundary)
