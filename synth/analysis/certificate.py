"""Exact robust-stability certificate over a stiffness interval, no sampling.

For gains and a shift ``a``, the shifted polynomial ``Q_K(s) = P_K(s - a)`` has coefficients
affine in K. It is Hurwitz iff ``q3, q2, q1, q0 > 0`` and ``D3 = q3 q2 q1 - q1^2 - q3^2 q0 > 0``
(Lienard-Chipart). Positivity of an affine function on an interval is decided at its ends.
Since ``q3 = k f2 - 4a`` does not depend on K, ``D3`` is a *quadratic* in K, whose minimum on
the interval is at an end or at its vertex. So "every root left of ``-a`` for every K in the
interval" is decided by a handful of evaluations.

The final test runs in exact rational arithmetic (GMP rationals, :class:`gmpy2.mpq`) on the exact
binary values of the floats involved, so a certified rate is proven for the printed numbers.
Bisection on ``a`` in floating point finds the rate; the rational test confirms it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from gmpy2 import mpq

from synth.errors import CertificateError
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients, shift_coefficients

__all__ = [
    "METHOD",
    "IntervalCertificate",
    "certify_interval",
    "d3_quadratic",
    "float_decay_rate",
    "shifted_hurwitz_on_interval",
]


METHOD = "exact-interval-lienard-chipart"
"""Name of the method, as reported in ``certificate.method``."""


def d3_quadratic(q_lo: tuple[Any, ...], q_hi: tuple[Any, ...]) -> tuple[Any, Any, Any]:
    """Coefficients of ``D3(t) = d0 + d1 t + d2 t^2`` along ``K = K_min + t (K_max - K_min)``.

    Parameters
    ----------
    q_lo, q_hi : tuple
        Shifted coefficients ``(q3, q2, q1, q0)`` at ``K_min`` and ``K_max``; ``q3`` must agree.

    Returns
    -------
    tuple
        ``(d0, d1, d2)``; ``d0 = D3(K_min)`` and ``d0 + d1 + d2 = D3(K_max)``.
    """
    q3 = q_lo[0]
    A2, A1, A0 = q_lo[1], q_lo[2], q_lo[3]
    B2, B1, B0 = q_hi[1] - A2, q_hi[2] - A1, q_hi[3] - A0
    d0 = q3 * A2 * A1 - A1 * A1 - q3 * q3 * A0
    d1 = q3 * (A2 * B1 + B2 * A1) - 2 * A1 * B1 - q3 * q3 * B0
    d2 = q3 * B2 * B1 - B1 * B1
    return d0, d1, d2


def _data(robot: Robot, gains: Gains, interval: StiffnessInterval, exact: bool) -> tuple:
    conv = mpq if exact else float
    M, g, l = conv(robot.M), conv(robot.g), conv(robot.l)
    J1, J2 = conv(robot.J1), conv(robot.J2)
    f1, f2, k = conv(gains.f1), conv(gains.f2), conv(gains.k)
    Mgl, J = M * g * l, J1 + J2
    lo = closed_loop_coefficients(Mgl, J, J1, k * f1, k * f2, k, conv(interval.K_min))
    hi = closed_loop_coefficients(Mgl, J, J1, k * f1, k * f2, k, conv(interval.K_max))
    return lo, hi


def _failure(lo: tuple, hi: tuple, a: Any) -> tuple[str, float] | None:
    """Return ``None`` if Q is Hurwitz on the whole interval, else (condition, t of failure)."""
    q_lo = shift_coefficients(*lo, a)
    q_hi = shift_coefficients(*hi, a)
    if q_lo[0] <= 0:
        return ("q3", math.nan)
    for name, i in (("q2", 1), ("q1", 2), ("q0", 3)):
        if q_lo[i] <= 0:
            return (name, 0.0)
        if q_hi[i] <= 0:
            return (name, 1.0)
    d0, d1, d2 = d3_quadratic(q_lo, q_hi)
    if d0 <= 0:
        return ("D3", 0.0)
    if d0 + d1 + d2 <= 0:
        return ("D3", 1.0)
    if d2 > 0 and 0 < -d1 < 2 * d2 and 4 * d0 * d2 - d1 * d1 <= 0:
        return ("D3", float(-d1 / (2 * d2)))
    return None


def shifted_hurwitz_on_interval(
    robot: Robot, gains: Gains, interval: StiffnessInterval, a: float, *, exact: bool = True
) -> bool:
    """Decide whether every closed-loop root lies left of ``-a`` for every K in the interval.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    a : float
        Decay rate to test, 1/s.
    exact : bool, optional
        Use exact rational arithmetic (default). ``False`` uses floats, for speed.

    Returns
    -------
    bool
        True iff ``P_K(s - a)`` is Hurwitz for all K in ``[K_min, K_max]``.
    """
    lo, hi = _data(robot, gains, interval, exact)
    return _failure(lo, hi, mpq(a) if exact else float(a)) is None


def float_decay_rate(
    robot: Robot,
    gains: Gains,
    interval: StiffnessInterval,
    *,
    lower: float,
    upper: float,
    iterations: int = 45,
) -> float:
    """Worst-case decay rate by floating-point bisection inside ``[lower, upper]``: fast, *not*
    a certificate (use :func:`certify_interval` for the numbers you report).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    lower, upper : float
        Bracket, 1/s. If the test fails at ``lower``, ``lower - |lower|`` is returned.
    iterations : int, optional
        Bisection steps (default 45).

    Returns
    -------
    float
        The lower end of the final bracket, 1/s.
    """
    lo, hi = _data(robot, gains, interval, exact=False)
    if _failure(lo, hi, lower) is not None:
        return lower - abs(lower)
    return _bisect(lo, hi, lower, upper, rtol=0.0, max_iter=iterations)[0]


def _bisect(lo: tuple, hi: tuple, a_lo: float, a_hi: float, *, rtol: float,
            max_iter: int) -> tuple[float, float]:
    """Float bisection of the shift: the test passes at ``a_lo`` and fails at ``a_hi``."""
    for _ in range(max_iter):
        if a_hi - a_lo <= rtol * max(abs(a_lo), abs(a_hi), 1e-300):
            break
        mid = 0.5 * (a_lo + a_hi)
        if _failure(lo, hi, mid) is None:
            a_lo = mid
        else:
            a_hi = mid
    return a_lo, a_hi


@dataclass(frozen=True, slots=True)
class IntervalCertificate:
    """Proven bracket on the worst-case decay rate of fixed gains over a stiffness interval.

    Parameters
    ----------
    robot : Robot
        Robot parameters the proof used (their exact binary values).
    gains : Gains
        The gains certified (their exact binary values).
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    decay_rate : float
        Certified decay rate, 1/s: the exact test proved every root left of ``-decay_rate``
        for every K in the interval. Negative when the loop is not robustly stable.
    refuted_rate : float
        A rate the exact test refuted, 1/s: some K has a root at or right of ``-refuted_rate``.
        The true worst-case decay rate lies in ``[decay_rate, refuted_rate)``.
    worst_case_K : float
        Stiffness where the test at ``refuted_rate`` fails, N m/rad.
    binding : str
        Hurwitz condition that fails there: ``"q3"``, ``"q2"``, ``"q1"``, ``"q0"`` or ``"D3"``.
    upper_bound : float
        ``w(K_min)``, 1/s: no gains exceed it on this interval.
    method : str, optional
        :data:`METHOD`.
    """

    robot: Robot
    gains: Gains
    interval: StiffnessInterval
    decay_rate: float
    refuted_rate: float
    worst_case_K: float
    binding: str
    upper_bound: float
    method: str = METHOD

    @property
    def robustly_stable(self) -> bool:
        """Whether the gains are proven to stabilise every K in the interval."""
        return self.decay_rate > 0.0

    @property
    def gap(self) -> float:
        """``upper_bound - decay_rate``, 1/s."""
        return self.upper_bound - self.decay_rate

    @property
    def relative_gap(self) -> float:
        """``gap / upper_bound``."""
        return self.gap / self.upper_bound


def _root_radius(lo: tuple, hi: tuple) -> float:
    """Cauchy bound on the root modulus, valid for every K in the interval."""
    return 1.0 + max(max(abs(x), abs(y)) for x, y in zip(lo, hi, strict=True))


def certify_interval(
    robot: Robot,
    gains: Gains,
    interval: StiffnessInterval,
    *,
    rtol: float = 1e-13,
    max_iter: int = 200,
) -> IntervalCertificate:
    """Certify the worst-case decay rate of ``gains`` over ``interval`` exactly.

    Bisection on the shift ``a`` uses the floating-point test; the lower end is then confirmed,
    and the upper end refuted, in exact rational arithmetic. If rounding made the float test
    wrong, the bracket is widened until the exact test agrees.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval; ``K_min`` must exceed Mgl.
    rtol : float, optional
        Relative width of the final bracket (default 1e-13).
    max_iter : int, optional
        Bisection steps at most (default 200).

    Returns
    -------
    IntervalCertificate
        The proven bracket, the worst-case K and the binding condition.

    Raises
    ------
    InfeasibleIntervalError
        If ``K_min <= Mgl``.
    CertificateError
        If the exact test cannot confirm any bracket (it should never happen).
    """
    interval.check_feasible(robot)
    w = robot.foot_mode(interval.K_min)
    lo_f, hi_f = _data(robot, gains, interval, exact=False)
    a_lo, a_hi = _bisect(lo_f, hi_f, -_root_radius(lo_f, hi_f), w, rtol=rtol, max_iter=max_iter)
    lo_x, hi_x = _data(robot, gains, interval, exact=True)
    width = max(a_hi - a_lo, rtol * max(abs(a_lo), 1e-300))
    for _ in range(60):
        if _failure(lo_x, hi_x, mpq(a_lo)) is None:
            break
        a_lo -= width
        width *= 2.0
    else:
        raise CertificateError(
            "the exact test could not confirm any decay rate for gains "
            f"{gains.as_tuple()!r}; please report this case."
        )
    width = max(a_hi - a_lo, rtol * max(abs(a_hi), 1e-300))
    for _ in range(60):
        fail = _failure(lo_x, hi_x, mpq(a_hi))
        if fail is not None:
            break
        a_hi += width
        width *= 2.0
    else:
        raise CertificateError(
            f"the exact test could not refute any decay rate for gains {gains.as_tuple()!r}."
        )
    binding, t = fail
    if binding == "q3":
        worst_K = interval.K_min
    else:
        worst_K = interval.K_min + t * (interval.K_max - interval.K_min)
    return IntervalCertificate(
        robot=robot,
        gains=gains,
        interval=interval,
        decay_rate=float(a_lo),
        refuted_rate=float(a_hi),
        worst_case_K=float(worst_K),
        binding=binding,
        upper_bound=w,
    )
