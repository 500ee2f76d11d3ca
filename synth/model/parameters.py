"""Frozen, validated parameters: the robot, the sole-stiffness interval and the gains.

Units: M in kg, g in m/s^2, l in m, J1 and J2 in kg m^2, K in N m/rad, f1 in N m/rad,
f2 in N m s/rad, k in rad/(N m s^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from synth.errors import InfeasibleIntervalError, ParameterError

__all__ = [
    "GAIN_HEADROOM",
    "GAIN_LIMIT",
    "GAIN_PARAMETERS",
    "K_GAIN_LIMIT",
    "K_MAX_RATIO",
    "PARAMETERS",
    "ROBOT_PARAMETERS",
    "STIFFNESS",
    "Gains",
    "ParameterSpec",
    "Robot",
    "StiffnessInterval",
    "as_real",
    "check_gains",
    "format_number",
    "format_range",
]


def _short(value: object, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a hostile value stays one short line)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**limit:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def as_real(name: str, value: object, *, where: str = "") -> float:
    """Return ``value`` as a finite float, or raise a :class:`ParameterError` that names it.

    Parameters
    ----------
    name : str
        Name of the quantity, used in the message.
    value : object
        The value to check. ``bool`` and strings are refused, and so are integers too large for
        a float (beyond about 1.8e308).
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
            f"{name}{place} must be a number, got {_short(value)} ({type(value).__name__}). "
            f"Write it as a plain number, for example {name} = 50.0."
        )
    try:
        x = float(value)
    except OverflowError:
        raise ParameterError(
            f"{name}{place} is {_short(value)}, too large for a floating-point number (at most "
            "about 1.8e308), and far outside its supported range (docs/input.md)."
        ) from None
    if not math.isfinite(x):
        raise ParameterError(f"{name}{place} must be finite, got {value!r}. Give a finite number.")
    return x


def format_number(x: float) -> str:
    """A short form of a range end: ``1e6``, ``1e-9``, ``0.001``, ``-1e18``.

    Parameters
    ----------
    x : float
        The number.

    Returns
    -------
    str
        ``format(x, "g")`` without the exponent's sign and leading zeros.
    """
    text = f"{x:g}"
    if x != 0.0 and "e" not in text and abs(x) >= 1e4:
        text = f"{x:.5e}"
    if "e" in text:
        mant, exp = text.split("e")
        if "." in mant:
            mant = mant.rstrip("0").rstrip(".")
        sign = "-" if exp.startswith("-") else ""
        text = f"{mant}e{sign}{exp.lstrip('+-').lstrip('0') or '0'}"
    return text


def format_range(lower: float, upper: float, unit: str = "") -> str:
    """A closed range for messages and docs: ``"[0.001, 1e+05] kg"``.

    Parameters
    ----------
    lower, upper : float
        The ends.
    unit : str, optional
        Unit appended after the range.

    Returns
    -------
    str
        The range.
    """
    text = f"[{format_number(lower)}, {format_number(upper)}]"
    return f"{text} {unit}" if unit else text


@dataclass(frozen=True, slots=True)
class ParameterSpec:
    """Name, unit and supported range of one parameter: declared once, used by every reader.

    The range is chosen so that every computation downstream (floats, the exact rational
    certificates, the CasADi scaling, matrix exponentials) stays finite; it is listed in
    docs/input.md and named in every message that refuses a value.

    Parameters
    ----------
    name : str
        The name used in problem files, studies and the API.
    unit : str
        SI unit, for messages.
    description : str
        What it is.
    lower : float
        Smallest supported value (included).
    upper : float
        Largest supported value (included).
    """

    name: str
    unit: str
    description: str
    lower: float
    upper: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)
                and self.lower < self.upper):
            raise ValueError(f"ParameterSpec {self.name}: need finite lower < upper.")

    @property
    def range_text(self) -> str:
        """The supported range with its unit, for messages: ``"[0.001, 1e+05] kg"``."""
        return format_range(self.lower, self.upper, self.unit)

    def check(self, value: object, *, label: str = "", where: str = "") -> float:
        """Return ``value`` as a float in the supported range, or raise a :class:`ParameterError`.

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
        if (isinstance(value, int) and not isinstance(value, bool)
                and not self.lower <= value <= self.upper):
            raise self._out_of_range(name, value, where)
        x = as_real(name, value, where=where)
        if not self.lower <= x <= self.upper:
            raise self._out_of_range(name, x, where)
        return x

    def _out_of_range(self, name: str, value: float | int, where: str) -> ParameterError:
        at = f" in {where}" if where else ""
        got = _short(value) if isinstance(value, int) else repr(value)
        if value <= 0.0 < self.lower:
            bound = "positive"
        elif value > self.upper:
            bound = f"at most {self.upper:g}"
        else:
            bound = f"at least {self.lower:g}"
        return ParameterError(
            f"{name} must be {bound} ({self.description}; supported range {self.range_text}), "
            f"got {got}{at}. Give a value in that range."
        )


ROBOT_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("M", "kg", "total mass", 1e-3, 1e5),
    ParameterSpec("g", "m/s^2", "gravitational acceleration", 1e-3, 1e3),
    ParameterSpec("l", "m", "height of the centre of mass above the ankle", 1e-3, 1e2),
    ParameterSpec("J1", "kg m^2", "inertia of the link about the ankle", 1e-6, 1e6),
    ParameterSpec("J2", "kg m^2", "inertia of the foot", 1e-9, 1e6),
)
"""The robot's parameters (seed Table 1), in the order of :class:`Robot`, with their supported
ranges: from a 1 g, 1 mm toy to a 100 t machine, any gravity from an asteroid's to 100 times
Earth's. Within them ``Mgl`` lies in [1e-9, 1e10] N m/rad and every closed-loop frequency below
about 1e11 rad/s, which floats, the exact rationals and the NLP scaling all carry."""

STIFFNESS = ParameterSpec("K", "N m/rad", "sole stiffness", 1e-6, 1e15)
"""The sole stiffness. Beyond 1e15 N m/rad the sole is rigid for every gain that matters, and
the certificates' floating-point screening would overflow."""

K_MAX_RATIO = 1e9
"""Largest ``K_max / K_min`` of a stiffness interval (a wider one is a rigid sole at its top
end; split it into several problems)."""

GAIN_LIMIT = 1e18
"""Largest ``|f1|`` (N m/rad) and ``|f2|`` (N m s/rad) accepted."""

K_GAIN_LIMIT = 1e9
"""Largest ``|k|`` accepted, rad/(N m s^2)."""

GAIN_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("f1", "N m/rad", "angle gain of the desired ZMP", -GAIN_LIMIT, GAIN_LIMIT),
    ParameterSpec("f2", "N m s/rad", "angular-rate gain of the desired ZMP", -GAIN_LIMIT,
                  GAIN_LIMIT),
    ParameterSpec("k", "rad/(N m s^2)", "ZMP compensation gain", -K_GAIN_LIMIT, K_GAIN_LIMIT),
)
"""The controller gains (seed Eq. 15-18) and the range supported for gains a user gives. Any
sign is accepted (the certificates then say whether the loop is stable); the magnitudes are
bounded so that the closed-loop coefficients, about ``k f1 K / J``, stay below about 1e50 and
the Hurwitz minors the certificate evaluates below about 1e170 over every supported robot and
stiffness. The optima of supported robots lie well inside (``k`` near ``1/J``, ``f1`` near
``K``). :func:`check_gains` holds given gains to this range; :class:`Gains` itself accepts
:data:`GAIN_HEADROOM` times more, so that gain boxes and fragility around gains at the edge of
the range can be built."""

GAIN_HEADROOM = 10.0
"""Factor by which :class:`Gains` accepts magnitudes beyond :data:`GAIN_PARAMETERS` (for the
gain boxes ``g (1 +- t)`` the certificates build around given gains)."""

_GAIN_HARD = tuple(ParameterSpec(p.name, p.unit, p.description, GAIN_HEADROOM * p.lower,
                                 GAIN_HEADROOM * p.upper) for p in GAIN_PARAMETERS)


def check_gains(gains: Gains, *, where: str = "") -> Gains:
    """Hold gains a user gives to the supported range of :data:`GAIN_PARAMETERS`.

    Parameters
    ----------
    gains : Gains
        The gains.
    where : str, optional
        Where they came from, for the message.

    Returns
    -------
    Gains
        ``gains``.

    Raises
    ------
    ParameterError
        If a gain lies outside its supported range.
    """
    for spec in GAIN_PARAMETERS:
        spec.check(getattr(gains, spec.name), where=where)
    return gains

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
        for spec in _GAIN_HARD:
            object.__setattr__(self, spec.name, spec.check(getattr(self, spec.name)))

    def as_tuple(self) -> tuple[float, float, float]:
        """The gains as a tuple.

        Returns
        -------
        tuple of float
            ``(f1, f2, k)``.
        """
        return (self.f1, self.f2, self.k)
