"""Zero-dynamics stability conditions of the seed paper (Eq. 20 and Eq. 30), with their numbers.

Eq. 20: the zero dynamics (Eq. 19) at stiffness K are stable iff ``f1 > Mgl K / (K - Mgl)`` and
``f2 > 0``. The bound falls with K, so over ``[K_min, K_max]`` it binds at ``K_min``.
Eq. 30: the same condition read as a bound on K: unstable for ``K < f1 Mgl / (f1 - Mgl)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import plant_coefficients

__all__ = [
    "ZeroDynamicsCheck",
    "check_zero_dynamics",
    "eq20_f1_bound",
    "eq30_K_boundary",
    "routh_hurwitz_stable",
]


def eq20_f1_bound(robot: Robot, K: float) -> float:
    """Smallest f1 (exclusive) for stable zero dynamics at stiffness K (Eq. 20), N m/rad.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    K : float
        Sole stiffness, N m/rad. For ``K <= Mgl`` no f1 works and ``inf`` is returned.

    Returns
    -------
    float
        ``Mgl K / (K - Mgl)``; its limit as K -> infinity is Mgl.
    """
    Mgl = robot.Mgl
    if math.isinf(K):
        return Mgl
    if K <= Mgl:
        return math.inf
    # c0 = k (a1 - a2 f1) > 0 (Eq. 31) <=> f1 > a1 / a2 = Mgl K / (K - Mgl)
    a1, a2, _ = plant_coefficients(Mgl, robot.J, robot.J1, K)
    return a1 / a2


def eq30_K_boundary(robot: Robot, f1: float) -> float:
    """Stiffness below which the zero dynamics are unstable for this f1 (Eq. 30), N m/rad.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f1 : float
        Angle gain, N m/rad. For ``f1 <= Mgl`` every K is unstable and ``inf`` is returned.

    Returns
    -------
    float
        ``f1 Mgl / (f1 - Mgl)``.
    """
    Mgl = robot.Mgl
    return math.inf if f1 <= Mgl else f1 * Mgl / (f1 - Mgl)


def routh_hurwitz_stable(coefficients: tuple[float, ...]) -> bool:
    """Numeric Routh-Hurwitz test of a real polynomial, highest power first.

    Parameters
    ----------
    coefficients : sequence of float
        Polynomial coefficients; the leading one must be nonzero.

    Returns
    -------
    bool
        True iff the first column of the Routh array has no sign change and no zero.
    """
    c = [float(x) for x in coefficients]
    if c[0] < 0:
        c = [-x for x in c]
    n = len(c) - 1
    rows = [c[0::2], c[1::2]]
    width = len(rows[0])
    rows = [r + [0.0] * (width - len(r)) for r in rows]
    for _ in range(n - 1):
        upper, lower = rows[-2], rows[-1]
        if lower[0] == 0.0:
            return False
        new = [
            (lower[0] * upper[j + 1] - upper[0] * lower[j + 1]) / lower[0]
            for j in range(width - 1)
        ] + [0.0]
        rows.append(new)
    return all(r[0] > 0.0 for r in rows[: n + 1])


@dataclass(frozen=True, slots=True)
class ZeroDynamicsCheck:
    """Eq. 20 and Eq. 30 evaluated for gains on a stiffness interval.

    Parameters
    ----------
    f1_bound : float
        Eq. 20 bound ``Mgl K_min / (K_min - Mgl)``, N m/rad; f1 must exceed it.
    f1_margin : float
        ``f1 - f1_bound``, N m/rad; positive when Eq. 20 holds for f1.
    f2_positive : bool
        Whether ``f2 > 0``.
    K_boundary : float
        Eq. 30 stiffness ``f1 Mgl / (f1 - Mgl)``, N m/rad; the loop's zero dynamics are unstable
        below it.
    K_margin : float
        ``K_min - K_boundary``, N m/rad; positive when Eq. 30 holds on the whole interval.
    """

    f1_bound: float
    f1_margin: float
    f2_positive: bool
    K_boundary: float
    K_margin: float

    @property
    def eq20(self) -> bool:
        """Whether Eq. 20 holds at every K of the interval."""
        return self.f1_margin > 0.0 and self.f2_positive

    @property
    def eq30(self) -> bool:
        """Whether every K of the interval lies above the Eq. 30 boundary."""
        return self.K_margin > 0.0


def check_zero_dynamics(
    robot: Robot, gains: Gains, interval: StiffnessInterval
) -> ZeroDynamicsCheck:
    """Evaluate Eq. 20 and Eq. 30 for ``gains`` over ``interval``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval.

    Returns
    -------
    ZeroDynamicsCheck
        The bounds and margins.
    """
    bound = eq20_f1_bound(robot, interval.K_min)
    K_b = eq30_K_boundary(robot, gains.f1)
    return ZeroDynamicsCheck(
        f1_bound=bound,
        f1_margin=gains.f1 - bound,
        f2_positive=gains.f2 > 0.0,
        K_boundary=K_b,
        K_margin=interval.K_min - K_b,
    )
