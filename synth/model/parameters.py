"""Frozen, validated parameters: the robot, the sole-stiffness interval and the gains.

Units: M in kg, g in m/s^2, l in m, J1 and J2 in kg m^2, K in N m/rad, f1 in N m/rad,
f2 in N m s/rad, k in rad/(N m s^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from synth.errors import InfeasibleIntervalError, ParameterError

__all__ = [
    "GAIN_PARAMETERS",
    "K_MAX_RATIO",
    "PARAMETERS",
    "ROBOT_PARAMETERS",
    "STIFFNESS",
    "Gains",
    "ParameterSpec",
    "Robot",
    "StiffnessInterval",
    "as_real",
]


def as_real(name: str, value: object, *, where: str = "") -> float:
    """Return ``value`` as a finite float, or raise a :class:`ParameterError` that names it.

    Parameters
    ----------
    name : str
        Name of the quantity, used in the message.
    value : object
        The value to check. ``bool`` and strings are refused.
    where : str, optional
        Where the value came from (for example a file and table), used in the message.

    Returns
    -------
    float
        The value as a float.
    """
    place = f" in {where}" if where else ""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(
            f"{name}{place} must be a number, got {value!r} ({type(value).__name__}). "
            f"Write it as a plain number, for example {name} = 50.0."
        )
    x = float(value)
    if not math.isfinite(x):
        raise ParameterError(f"{name}{place} must be finite, got {value!r}. Give a finite number.")
    return x


@dataclass(frozen=True, slots=True)
class ParameterSpec:
    """Name, unit and valid range of one parameter: declared once, used by every reader.

    Parameters
    ----------
    name : str
        The name used in problem files, studies and the API.
    unit : str
        SI unit, for messages.
    description : str
        What it is.
    upper : float, optional
        Largest allowed value (default: any finite number). Every parameter is positive.
    """

    name: str
    unit: str
    description: str
    upper: float = math.inf

    def check(self, value: object, *, label: str = "", where: str = "") -> float:
        """Return ``value`` as a float in the valid range, or raise a :class:`ParameterError`.

        Parameters
        ----------
        value : object
            The value to check.
        label : str, optional
            Name to use in the message instead of :attr:`name` (e.g. ``"K_min"``).
        where : str, optional
            Where it came from, for the message.

        Returns
        -------
        float
            The value.
        """
        name = label or self.name
        x = as_real(name, value, where=where)
        place = f" in {where}" if where else ""
        if not 0.0 < x <= self.upper:
            limit = f" and at most {self.upper:g}" if math.isfinite(self.upper) else ""
            raise ParameterError(
                f"{name}{place} must be positive{limit} ({self.description}, {self.unit}), "
                f"got {x!r}. Give a value in that range."
            )
        return x


ROBOT_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("M", "kg", "total mass"),
    ParameterSpec("g", "m/s^2", "gravitational acceleration"),
    ParameterSpec("l", "m", "height of the centre of mass above the ankle"),
    ParameterSpec("J1", "kg m^2", "inertia of the link about the ankle"),
    ParameterSpec("J2", "kg m^2", "inertia of the foot"),
)
"""The robot's parameters (seed Table 1), in the order of :class:`Robot`."""

STIFFNESS = ParameterSpec("K", "N m/rad", "sole stiffness", upper=1e15)
"""The sole stiffness. Beyond 1e15 N m/rad the sole is rigid for every gain that matters, and
the certificates' floating-point screening would overflow."""

K_MAX_RATIO = 1e9
"""Largest ``K_max / K_min`` of a stiffness interval (a wider one is a rigid sole at its top
end; split it into several problems)."""

GAIN_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("f1", "N m/rad", "angle gain of the desired ZMP"),
    ParameterSpec("f2", "N m s/rad", "angular-rate gain of the desired ZMP"),
    ParameterSpec("k", "rad/(N m s^2)", "ZMP compensation gain"),
)
"""The controller gains (seed Eq. 15-18)."""

PARAMETERS: dict[str, ParameterSpec] = {
    p.name: p for p in (*ROBOT_PARAMETERS, STIFFNESS, *GAIN_PARAMETERS)}
"""Every parameter by name."""


@dataclass(frozen=True, slots=True)
class Robot:
    """Single-link robot on a compliant sole (seed Table 1 and Eq. 9-10).

    Parameters
    ----------
    M : float
        Total mass, kg.
    g : float
        Gravitational acceleration, m/s^2.
    l : float
        Height of the centre of mass above the ankle, m.
    J1 : float
        Moment of inertia of the link about the ankle, kg m^2.
    J2 : float
        Moment of inertia of the foot, kg m^2.
    """

    M: float
    g: float
    l: float
    J1: float
    J2: float

    def __post_init__(self) -> None:
        for spec in ROBOT_PARAMETERS:
            object.__setattr__(self, spec.name, spec.check(getattr(self, spec.name)))

    @classmethod
    def paper(cls) -> Robot:
        """The robot of the seed paper's Table 1.

        Returns
        -------
        Robot
            M = 50 kg, g = 9.8 m/s^2, l = 1 m, J1 = 50 kg m^2, J2 = 0.3 kg m^2.
        """
        return cls(M=50.0, g=9.8, l=1.0, J1=50.0, J2=0.3)

    @property
    def J(self) -> float:
        """Total inertia J1 + J2, kg m^2."""
        return self.J1 + self.J2

    @property
    def Mgl(self) -> float:
        """Gravity stiffness M*g*l, N m/rad. No gains stabilise a sole with K <= Mgl."""
        return self.M * self.g * self.l

    def foot_mode(self, K: float) -> float:
        """Foot-mode frequency w = sqrt((K - Mgl)/J), 1/s (seed Eq. 32).

        Parameters
        ----------
        K : float
            Sole stiffness, N m/rad; must exceed :attr:`Mgl`.

        Returns
        -------
        float
            w in 1/s. It is also the largest decay rate any gains reach at this K.
        """
        if K <= self.Mgl:
            raise InfeasibleIntervalError(
                f"K = {K!r} N m/rad is not above Mgl = {self.Mgl!r} N m/rad: no gains stabilise it."
            )
        from synth.model.polynomials import plant_coefficients

        return math.sqrt(-plant_coefficients(self.Mgl, self.J, self.J1, K)[1])


@dataclass(frozen=True, slots=True)
class StiffnessInterval:
    """Interval [K_min, K_max] of sole stiffness, N m/rad. ``K_min == K_max`` is the nominal case.

    Parameters
    ----------
    K_min : float
        Smallest stiffness, N m/rad.
    K_max : float
        Largest stiffness, N m/rad; at least ``K_min``.
    """

    K_min: float
    K_max: float

    def __post_init__(self) -> None:
        lo = STIFFNESS.check(self.K_min, label="K_min")
        hi = STIFFNESS.check(self.K_max, label="K_max")
        if lo > hi:
            raise ParameterError(
                f"the stiffness interval needs K_min <= K_max, got K_min = {lo!r} and "
                f"K_max = {hi!r} N m/rad. Swap them, or set both equal for a nominal design."
            )
        if hi > K_MAX_RATIO * lo:
            raise ParameterError(
                f"the stiffness interval [{lo!r}, {hi!r}] N m/rad spans a factor "
                f"{hi / lo:.3g}; at most {K_MAX_RATIO:g} is supported (a sole that much stiffer "
                "is rigid for any useful gains). Split it into narrower problems."
            )
        object.__setattr__(self, "K_min", lo)
        object.__setattr__(self, "K_max", hi)

    @property
    def nominal(self) -> bool:
        """Whether the interval is a single stiffness."""
        return self.K_min == self.K_max

    def check_feasible(self, robot: Robot) -> None:
        """Raise :class:`InfeasibleIntervalError` unless K_min > Mgl for ``robot``.

        Parameters
        ----------
        robot : Robot
            The robot whose gravity stiffness Mgl bounds the interval from below.
        """
        if self.K_min <= robot.Mgl:
            raise InfeasibleIntervalError(
                f"K_min = {self.K_min!r} N m/rad is not above Mgl = M*g*l = {robot.Mgl!r} N m/rad. "
                "No gains stabilise a sole with K <= Mgl: the closed-loop coefficients of s^3 "
                "(k*f2) and s (k*f2*(K - Mgl)/J) cannot both be positive. "
                f"Raise K_min above {robot.Mgl!r}."
            )


@dataclass(frozen=True, slots=True)
class Gains:
    """Balance-controller gains (seed Eq. 15-18): u = -k*(tau + f1*theta + f2*theta_dot).

    Parameters
    ----------
    f1 : float
        Angle gain of the desired ZMP, N m/rad.
    f2 : float
        Angular-rate gain of the desired ZMP, N m s/rad.
    k : float
        ZMP compensation gain, rad/(N m s^2).
    """

    f1: float
    f2: float
    k: float

    def __post_init__(self) -> None:
        for name in ("f1", "f2", "k"):
            object.__setattr__(self, name, as_real(name, getattr(self, name)))

    def as_tuple(self) -> tuple[float, float, float]:
        """The gains as a tuple.

        Returns
        -------
        tuple of float
            ``(f1, f2, k)``.
        """
        return (self.f1, self.f2, self.k)
