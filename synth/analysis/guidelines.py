"""Guideline gains: the paper's rules for (f1, f2) and k, read as favourably as they allow.

The paper (section 6) recommends (f1, f2) in areas A4, B, D or F (:mod:`synth.analysis.areas`),
stable zero dynamics (Eq. 20) and "k as big as possible". :func:`guideline_gains` builds one
certified point per recommended area, so that the report can hold the synthesized gains against
them on equal terms: k is tuned for each point to the same precision as the synthesis tunes its
own k (a bounded scalar search of the certified rate in log k).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from synth.analysis.areas import (
    _CODE,
    RECOMMENDED,
    AreaPoint,
    area_map,
    classify_area,
    meeting_point,
)
from synth.analysis.certificate import IntervalCertificate, certify_interval
from synth.analysis.conditions import ZeroDynamicsCheck, check_zero_dynamics, eq20_f1_bound
from synth.analysis.decay import nominal_optimum
from synth.errors import ParameterError
from synth.model.parameters import Gains, Robot
from synth.model.polynomials import closed_loop_coefficients
from synth.problem import Problem

__all__ = [
    "K_XATOL",
    "PLATEAU_RTOL",
    "GuidelinePoint",
    "certified_k_sweep",
    "closed_loop_roots_grid",
    "guideline_gains",
    "k_sweep_values",
    "tune_k",
]

def closed_loop_roots_grid(robot: Robot, f1: np.ndarray, f2: np.ndarray, k: np.ndarray,
                           K: np.ndarray) -> np.ndarray:
    """Closed-loop roots (Eq. 31) for arrays of gains and stiffness values, 1/s.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f1, f2, k : array_like
        Gains (broadcast against each other), N m/rad, N m s/rad, rad/(N m s^2).
    K : array_like
        Stiffness values, N m/rad (1-D); a trailing axis.

    Returns
    -------
    numpy.ndarray
        Complex, shape ``(*broadcast(f1, f2, k).shape, K.size, 4)``.
    """
    f1, f2, k = np.broadcast_arrays(np.asarray(f1, float), np.asarray(f2, float),
                                    np.asarray(k, float))
    Kb = np.asarray(K, float).reshape((1,) * f1.ndim + (-1,))
    f1b, f2b, kb = f1[..., None], f2[..., None], k[..., None]
    shape = np.broadcast_shapes(kb.shape, Kb.shape)
    c = closed_loop_coefficients(robot.Mgl, robot.J, robot.J1, kb * f1b, kb * f2b, kb, Kb)
    comp = np.zeros((*shape, 4, 4))
    for j, cj in enumerate(c):
        comp[..., 0, j] = -np.broadcast_to(cj, shape)
    comp[..., 1, 0] = comp[..., 2, 1] = comp[..., 3, 2] = 1.0
    return np.linalg.eigvals(comp)


def _sampled_robust_rates(robot: Robot, f1: np.ndarray, f2: np.ndarray, k: np.ndarray,
                          K: np.ndarray) -> np.ndarray:
    """Worst decay rate over the sampled K for each (f1, f2, k) (broadcast), 1/s."""
    rates = -np.max(closed_loop_roots_grid(robot, f1, f2, k, K).real, axis=-1)
    return rates.min(axis=-1)


@dataclass(frozen=True, slots=True)
class GuidelinePoint:
    """Gains built by the paper's rules in one recommended area, with their certificate.

    Parameters
    ----------
    area : str
        The recommended area (``"A4"``, ``"B"``, ``"D"`` or ``"F"``).
    gains : Gains or None
        The gains, or None when no point of the area meets Eq. 20 and the gain bounds.
    point : AreaPoint or None
        Area data of ``(gains.f1, gains.f2)``.
    certificate : IntervalCertificate or None
        Exact certificate of ``gains`` over the problem's interval.
    zero_dynamics : ZeroDynamicsCheck or None
        Eq. 20 and Eq. 30 for ``gains``.
    k_rule : str
        How k was chosen, in words.
    k_sweep : numpy.ndarray
        ZMP gains tried for the chosen (f1, f2), rad/(N m s^2).
    k_rates : numpy.ndarray
        Certified robust decay rate at each ``k_sweep`` value, 1/s.
    note : str
        Why the row is empty, or ``""``.
    """

    area: str
    gains: Gains | None
    point: AreaPoint | None
    certificate: IntervalCertificate | None
    zero_dynamics: ZeroDynamicsCheck | None
    k_rule: str
    k_sweep: np.ndarray
    k_rates: np.ndarray
    note: str

    def __post_init__(self) -> None:
        if self.area not in RECOMMENDED:
            raise ParameterError(f"guideline area must be one of {sorted(RECOMMENDED)}.")
        for name in ("k_sweep", "k_rates"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.k_sweep.shape != self.k_rates.shape:
            raise ParameterError("k_sweep and k_rates must have the same shape.")


K_XATOL = 1e-9
"""Tolerance of the guideline k search in log k: a relative step of about 1e-9 in k."""

PLATEAU_RTOL = 0.01
"""On a plateau (rate still rising at the sweep's end), k is the smallest within this fraction
of the end's certified rate."""


def _plateau_k(problem: Problem, f1: float, f2: float, ks: np.ndarray) -> float:
    """Smallest k (bisection in log k) whose certified rate is within PLATEAU_RTOL of k = ks[-1]."""
    robot, iv = problem.robot, problem.interval

    def rate(k: float) -> float:
        return certify_interval(robot, Gains(f1, f2, k), iv).decay_rate

    top = rate(float(ks[-1]))
    target = top - PLATEAU_RTOL * abs(top)
    rates = np.array([rate(float(k)) for k in ks])
    j = int(np.nonzero(rates >= target)[0][0])
    if j == 0:
        return float(ks[0])
    lo, hi = math.log(float(ks[j - 1])), math.log(float(ks[j]))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if rate(math.exp(mid)) >= target:
            hi = mid
        else:
            lo = mid
        if hi - lo < K_XATOL:
            break
    return math.exp(hi)


def k_sweep_values(problem: Problem, *, n: int = 31) -> np.ndarray:
    """ZMP gains to sweep for a problem: ``k_ref 10^[-2, 3]`` within the problem's k bounds.

    Parameters
    ----------
    problem : Problem
        The problem; ``k_ref`` is the single-K optimum at ``K_min``
        (:func:`synth.analysis.decay.nominal_optimum`).
    n : int, optional
        Number of log-spaced values before clipping (default 31).

    Returns
    -------
    numpy.ndarray
        Increasing k values, rad/(N m s^2); ``k_max`` is included when it is finite.
    """
    b = problem.bounds
    k_ref = nominal_optimum(problem.robot, problem.interval.K_min).k
    ks = k_ref * np.logspace(-2.0, 3.0, n)
    ks = ks[(ks >= b.k_min) & (ks <= b.k_max) & (ks > 0.0)]
    if math.isfinite(b.k_max):
        ks = np.append(ks, b.k_max)
    return np.unique(ks)


def certified_k_sweep(problem: Problem, f1: float, f2: float, k: np.ndarray) -> np.ndarray:
    """Certified robust decay rate over the problem's interval at each k, 1/s.

    Parameters
    ----------
    problem : Problem
        The problem (robot and stiffness interval).
    f1 : float
        Angle gain, N m/rad.
    f2 : float
        Rate gain, N m s/rad.
    k : array_like
        ZMP gains, rad/(N m s^2).

    Returns
    -------
    numpy.ndarray
        ``certify_interval(...).decay_rate`` for each k.
    """
    return np.array([certify_interval(problem.robot, Gains(f1, f2, float(ki)),
                                      problem.interval).decay_rate for ki in np.asarray(k)])


def tune_k(
    problem: Problem, f1: float, f2: float, *, k_lo: float, k_hi: float, xatol: float = K_XATOL
) -> tuple[float, float]:
    """The k in ``[k_lo, k_hi]`` with the best certified robust decay rate, for fixed (f1, f2).

    A bounded scalar search (scipy ``minimize_scalar``, method ``"bounded"``) of the exact
    certificate's rate over ``log k``, to ``xatol``; the ends of the bracket are tried too, so
    the result is never worse than either. The rate returned is the exact certificate of the
    returned float k.

    Parameters
    ----------
    problem : Problem
        Robot and stiffness interval.
    f1 : float
        Angle gain, N m/rad.
    f2 : float
        Rate gain, N m s/rad.
    k_lo : float
        Lower end of the bracket, rad/(N m s^2); positive.
    k_hi : float
        Upper end, rad/(N m s^2); at least ``k_lo``.
    xatol : float, optional
        Tolerance in ``log k`` (default :data:`K_XATOL`).

    Returns
    -------
    k : float
        The ZMP gain, rad/(N m s^2).
    rate : float
        Its certified robust decay rate, 1/s.
    """
    from scipy.optimize import minimize_scalar

    if not (0.0 < k_lo <= k_hi and math.isfinite(k_hi)):
        raise ParameterError(
            f"tune_k needs 0 < k_lo <= k_hi < inf rad/(N m s^2), got [{k_lo!r}, {k_hi!r}]."
        )
    robot, iv = problem.robot, problem.interval

    def rate(k: float) -> float:
        return certify_interval(robot, Gains(f1, f2, k), iv).decay_rate

    tried = [(rate(k_lo), k_lo), (rate(k_hi), k_hi)]
    if k_hi > k_lo:
        res = minimize_scalar(lambda u: -rate(math.exp(u)),
                              bounds=(math.log(k_lo), math.log(k_hi)), method="bounded",
                              options={"xatol": xatol, "maxiter": 200})
        k = min(max(math.exp(float(res.x)), k_lo), k_hi)
        tried.append((rate(k), k))
    best_rate, best_k = max(tried)
    return best_k, best_rate


def guideline_gains(
    problem: Problem, *, areas: Sequence[str] = ("A4", "B", "D", "F"), n: int = 160,
    tuned: int = 6,
) -> tuple[GuidelinePoint, ...]:
    """Gains in each recommended area, chosen by the paper's rules, each certified.

    The rules: (f1, f2) in the area, with stable zero dynamics on the whole interval (Eq. 20
    at ``K_min``) and inside the problem's gain bounds; k as big as pays. The text does not
    pick one point of an area, so we read the rules as favourably as they allow:

    1. candidates: the grid points of the area (grids of :func:`~synth.analysis.areas.area_map`
       and a fine grid near :func:`~synth.analysis.areas.meeting_point`, ``n`` per axis)
       that meet Eq. 20 and the bounds, ranked by their sampled robust decay rate (40 K
       samples) on the k values of :func:`k_sweep_values`;
    2. for each of the best ``tuned`` candidates, k is tuned by :func:`tune_k` inside the
       bracket of sweep values around its sampled best, within the k bounds, to the same
       precision as the synthesis tunes its own k;
    3. the candidate with the best certified rate wins. When its rate still rises at the end
       of the sweep (a plateau, as in A4), k is the smallest value within
       :data:`PLATEAU_RTOL` of the rate there: a larger k does not pay.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval and gain bounds.
    areas : sequence of str, optional
        Recommended areas to build (default all four).
    n : int, optional
        Grid size per axis for the candidate points (default 160).
    tuned : int, optional
        Candidates whose k is tuned exactly (default 6).

    Returns
    -------
    tuple of GuidelinePoint
        One per area, in the order given.
    """
    if isinstance(tuned, bool) or not isinstance(tuned, int) or tuned < 1:
        raise ParameterError(f"tuned must be an integer >= 1, got {tuned!r}.")
    robot, iv, b = problem.robot, problem.interval, problem.bounds
    f1_min = eq20_f1_bound(robot, iv.K_min) * (1.0 + 1e-9)
    grids = [area_map(robot, n=n), area_map(robot, kind="sheared", n=n)]
    f2_star, f1_star = meeting_point(robot)
    if f1_min < 1.02 * f1_star:
        # B and F reach above the Eq. 20 bound only in thin wedges near the meeting point.
        lo = 0.8 * math.sqrt(robot.J1 / robot.J)
        grids.append(area_map(robot, f2=f2_star * np.linspace(lo, 1.1, n),
                              y=np.linspace(f1_min, 1.02 * f1_star, n)))
    ks = k_sweep_values(problem)
    K_samples = np.unique(np.concatenate([np.geomspace(iv.K_min, iv.K_max, 40),
                                          [iv.K_min, iv.K_max]]))
    rule = ("k tuned for the best certified robust rate within the k bounds (bounded scalar "
            f"search in log k to {K_XATOL:g}, as precise as the synthesized k); where the rate "
            f"only creeps up with k, the smallest k within {100 * PLATEAU_RTOL:g} % of the "
            "rate at the end of the sweep (a larger k does not pay)")
    out = []
    for area in areas:
        if area not in RECOMMENDED:
            raise ParameterError(f"{area!r} is not a recommended area ({sorted(RECOMMENDED)}).")
        code = _CODE[area]
        f1s, f2s = [], []
        for g in grids:
            f2g = np.broadcast_to(g.f2[None, :], g.codes.shape)
            ok = ((g.codes == code) & (g.f1 > f1_min) & (g.f1 >= b.f1_min) & (g.f1 <= b.f1_max)
                  & (f2g >= b.f2_min) & (f2g <= b.f2_max))
            f1s.append(g.f1[ok])
            f2s.append(f2g[ok])
        f1c, f2c = np.concatenate(f1s), np.concatenate(f2s)
        if f1c.size == 0 or ks.size == 0:
            out.append(GuidelinePoint(
                area, None, None, None, None, rule, np.empty(0), np.empty(0),
                f"no grid point of area {area} has f1 above the Eq. 20 bound "
                f"{f1_min:.6g} N m/rad at K_min within the gain bounds"))
            continue
        if f1c.size > 2000:
            idx = np.linspace(0, f1c.size - 1, 2000).astype(int)
            f1c, f2c = f1c[idx], f2c[idx]
        coarse = _sampled_robust_rates(robot, f1c[:, None], f2c[:, None], ks[None, ::5],
                                       K_samples[::6]).max(axis=1)
        top = np.argsort(-coarse, kind="stable")[:24]
        f1c, f2c = f1c[top], f2c[top]
        sampled = _sampled_robust_rates(robot, f1c[:, None], f2c[:, None], ks[None, :],
                                        K_samples)
        order = np.argsort(-sampled.max(axis=1), kind="stable")[:tuned]
        best: tuple[float, float, float, float] | None = None
        for j in order:
            i = int(np.argmax(sampled[j]))
            f1, f2 = float(f1c[j]), float(f2c[j])
            k, r = tune_k(problem, f1, f2, k_lo=float(ks[max(i - 1, 0)]),
                          k_hi=float(ks[min(i + 1, ks.size - 1)]))
            if best is None or r > best[0]:
                best = (r, f1, f2, k)
        _, f1, f2, k = best
        if k >= float(ks[-1]) * (1.0 - 1e-12) and not (math.isfinite(b.k_max)
                                                      and float(ks[-1]) == b.k_max):
            # Still rising at the end of the sweep: a plateau, where a larger k does not pay.
            k = _plateau_k(problem, f1, f2, ks)
        k_all = np.unique(np.append(ks, k))
        gains = Gains(f1, f2, k)
        out.append(GuidelinePoint(
            area, gains, classify_area(robot, f1, f2),
            certify_interval(robot, gains, iv), check_zero_dynamics(robot, gains, iv),
            rule, k_all, certified_k_sweep(problem, f1, f2, k_all), ""))
    return tuple(out)
