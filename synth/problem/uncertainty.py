"""Boxes of uncertain robot parameters: the ``[uncertainty]`` table of a problem file.

A problem may give an interval, instead of a value, for any of the robot parameters M, g, l,
J1 and J2::

    [robot]
    g = 9.8
    J1 = 50.0
    J2 = 0.3
    [uncertainty]
    M = [45.0, 55.0]     # kg
    l = [0.95, 1.05]     # m

The stiffness interval stays in ``[stiffness]``. A parameter is either fixed (in ``[robot]``) or
uncertain (in ``[uncertainty]``), never both and never neither.

The closed loop depends on M, g and l only through ``Mgl = M g l``. The product of positive
intervals is an interval, ``[M_lo g_lo l_lo, M_hi g_hi l_hi]``, and every value in it is reached,
so a certificate over the Mgl interval is exactly a certificate over the (M, g, l) box. The
parameters the certificates work with are therefore ``(K, Mgl, J1, J2)``; those with a nonzero
width are the *uncertain coordinates* of the box.

This module imports nothing heavy, so problem files can be read without numpy.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

from synth.errors import InfeasibleIntervalError, ParameterError, ProblemFileError
from synth.model.parameters import ROBOT_PARAMETERS as _ROBOT_SPECS
from synth.model.parameters import Robot, StiffnessInterval, as_real
from synth.problem.tables import check_keys, short_repr

__all__ = [
    "COORDINATES",
    "ROBOT_PARAMETERS",
    "UncertaintyBox",
    "box_from_tables",
]

ROBOT_PARAMETERS: tuple[str, ...] = tuple(p.name for p in _ROBOT_SPECS)
"""Robot parameters that may be uncertain, in this order (declared in
:data:`synth.model.parameters.ROBOT_PARAMETERS`)."""

COORDINATES: tuple[str, ...] = ("K", "Mgl", "J1", "J2")
"""Coordinates of the parameter box the closed loop depends on, in this order."""

_UNITS = {p.name: p.unit for p in _ROBOT_SPECS}
_SPECS = {p.name: p for p in _ROBOT_SPECS}


def _interval(name: str, value: object, *, where: str = "") -> tuple[float, float]:
    place = f" in {where}" if where else ""
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ParameterError(
            f"uncertain parameter {name}{place} must be an interval [lo, hi] of two numbers, "
            f"got {short_repr(value)}. Write it as {name} = [lo, hi] ({_UNITS.get(name, '')})."
        )
    spec = _SPECS.get(name)
    for i, v in enumerate(value):
        if (spec is not None and isinstance(v, int) and not isinstance(v, bool)
                and abs(v) >= 2**1024):
            spec.check(v, label=f"{name}[{i}]", where=where)  # beyond a float: name the range
    lo = as_real(f"{name}[0]", value[0], where=where)
    hi = as_real(f"{name}[1]", value[1], where=where)
    if lo > hi:
        raise ParameterError(
            f"the interval for {name}{place} is inverted: [{lo!r}, {hi!r}]. Give [lo, hi] with "
            f"lo < hi, for example {name} = [{hi!r}, {lo!r}]."
        )
    if lo == hi:
        raise ParameterError(
            f"the interval for {name}{place} is empty (zero width): [{lo!r}, {hi!r}]. "
            f"Give lo < hi, or move {name} = {lo!r} to [robot] as a fixed value."
        )
    if lo <= 0.0:
        raise ParameterError(
            f"the interval for {name}{place} must lie above zero ({_UNITS.get(name, '')}), got "
            f"[{lo!r}, {hi!r}]. Every robot parameter is positive."
        )
    if spec is not None:  # the supported range of [robot] holds for both ends
        spec.check(value[0], label=f"{name}[0]", where=where)
        spec.check(value[1], label=f"{name}[1]", where=where)
    return lo, hi


@dataclass(frozen=True, slots=True)
class UncertaintyBox:
    """Closed intervals for the robot parameters; a zero-width interval is a fixed value.

    Parameters
    ----------
    M : tuple of float
        ``(lo, hi)`` of the mass, kg.
    g : tuple of float
        ``(lo, hi)`` of the gravitational acceleration, m/s^2.
    l : tuple of float
        ``(lo, hi)`` of the centre-of-mass height, m.
    J1 : tuple of float
        ``(lo, hi)`` of the link inertia, kg m^2.
    J2 : tuple of float
        ``(lo, hi)`` of the foot inertia, kg m^2.

    Notes
    -----
    Build it with :meth:`from_robot` or :func:`box_from_tables`. Every bound must be positive
    and finite, with ``lo <= hi``.
    """

    M: tuple[float, float]
    g: tuple[float, float]
    l: tuple[float, float]
    J1: tuple[float, float]
    J2: tuple[float, float]

    def __post_init__(self) -> None:
        for name in ROBOT_PARAMETERS:
            value = getattr(self, name)
            if not isinstance(value, tuple) or len(value) != 2:
                raise ParameterError(
                    f"UncertaintyBox.{name} must be a tuple (lo, hi), got {short_repr(value)}."
                )
            spec = _SPECS[name]
            lo = spec.check(value[0], label=f"UncertaintyBox.{name}[0]")
            hi = spec.check(value[1], label=f"UncertaintyBox.{name}[1]")
            if not 0.0 < lo <= hi:
                raise ParameterError(
                    f"UncertaintyBox.{name} must satisfy 0 < lo <= hi ({_UNITS[name]}), got "
                    f"({lo!r}, {hi!r}). Swap inverted bounds; every robot parameter is positive."
                )
            object.__setattr__(self, name, (lo, hi))

    @classmethod
    def from_robot(cls, robot: Robot, **intervals: tuple[float, float]) -> UncertaintyBox:
        """Box with the robot's values fixed except the parameters given as intervals.

        Parameters
        ----------
        robot : Robot
            Values of the parameters not given in ``intervals``.
        **intervals : tuple of float
            ``name=(lo, hi)`` for any of M, g, l, J1, J2 (units as in :class:`Robot`).

        Returns
        -------
        UncertaintyBox
            The box.
        """
        unknown = sorted(set(intervals) - set(ROBOT_PARAMETERS))
        if unknown:
            raise ParameterError(
                f"unknown uncertain parameter {unknown[0]!r}; allowed: "
                f"{', '.join(ROBOT_PARAMETERS)}."
            )
        values = {}
        for name in ROBOT_PARAMETERS:
            if name in intervals:
                values[name] = _interval(name, intervals[name])
            else:
                v = getattr(robot, name)
                values[name] = (v, v)
        return cls(**values)

    def range(self, name: str) -> tuple[float, float]:
        """Interval of a robot parameter or of a box coordinate.

        Parameters
        ----------
        name : str
            One of M, g, l, J1, J2, Mgl (N m/rad) or J (kg m^2).

        Returns
        -------
        tuple of float
            ``(lo, hi)``.
        """
        if name in ROBOT_PARAMETERS:
            return getattr(self, name)
        if name == "Mgl":
            return (self.M[0] * self.g[0] * self.l[0], self.M[1] * self.g[1] * self.l[1])
        if name == "J":
            return (self.J1[0] + self.J2[0], self.J1[1] + self.J2[1])
        raise ParameterError(
            f"unknown parameter {name!r}; expected one of {', '.join(ROBOT_PARAMETERS)}, Mgl, J."
        )

    @property
    def Mgl(self) -> tuple[float, float]:
        """Interval of the gravity stiffness M g l, N m/rad."""
        return self.range("Mgl")

    @property
    def J(self) -> tuple[float, float]:
        """Interval of the total inertia J1 + J2, kg m^2."""
        return self.range("J")

    @property
    def uncertain(self) -> tuple[str, ...]:
        """Robot parameters with a nonzero width, in the order of :data:`ROBOT_PARAMETERS`."""
        return tuple(n for n in ROBOT_PARAMETERS if getattr(self, n)[0] < getattr(self, n)[1])

    def coordinates(self, interval: StiffnessInterval) -> tuple[str, ...]:
        """Box coordinates (of :data:`COORDINATES`) with a nonzero width.

        Parameters
        ----------
        interval : StiffnessInterval
            Stiffness interval, N m/rad.

        Returns
        -------
        tuple of str
            For example ``("K", "Mgl")`` when K and M are uncertain.
        """
        lo_hi = self.coordinate_ranges(interval)
        return tuple(n for n in COORDINATES if lo_hi[n][0] < lo_hi[n][1])

    def coordinate_ranges(self, interval: StiffnessInterval) -> dict[str, tuple[float, float]]:
        """Intervals of K, Mgl, J1 and J2.

        Parameters
        ----------
        interval : StiffnessInterval
            Stiffness interval, N m/rad.

        Returns
        -------
        dict
            Name to ``(lo, hi)``.
        """
        return {"K": (interval.K_min, interval.K_max), "Mgl": self.Mgl, "J1": self.J1,
                "J2": self.J2}

    def nominal(self) -> Robot:
        """The robot at the centre of the box (used where one robot is needed).

        Returns
        -------
        Robot
            Each parameter at the midpoint of its interval.
        """
        return Robot(**{n: 0.5 * (getattr(self, n)[0] + getattr(self, n)[1])
                        for n in ROBOT_PARAMETERS})

    def contains(self, robot: Robot) -> bool:
        """Whether every parameter of ``robot`` lies in the box.

        Parameters
        ----------
        robot : Robot
            The robot to test.

        Returns
        -------
        bool
            True if inside (bounds included).
        """
        return all(getattr(self, n)[0] <= getattr(robot, n) <= getattr(self, n)[1]
                   for n in ROBOT_PARAMETERS)

    def vertex_robots(self) -> list[Robot]:
        """Robots at the vertices of the box of uncertain parameters.

        Returns
        -------
        list of Robot
            ``2**len(self.uncertain)`` robots.
        """
        names = self.uncertain
        out = []
        for corner in itertools.product((0, 1), repeat=len(names)):
            values = {n: getattr(self, n)[0] for n in ROBOT_PARAMETERS}
            for n, c in zip(names, corner, strict=True):
                values[n] = getattr(self, n)[c]
            out.append(Robot(**values))
        return out

    def foot_mode_bound(self, interval: StiffnessInterval) -> float:
        """``min over the box of w = sqrt((K - Mgl)/J)``, 1/s: no gains exceed it on the box.

        Parameters
        ----------
        interval : StiffnessInterval
            Stiffness interval, N m/rad.

        Returns
        -------
        float
            ``sqrt((K_min - Mgl_max) / J_max)``.
        """
        self.check_feasible(interval)
        return math.sqrt((interval.K_min - self.Mgl[1]) / self.J[1])

    def check_feasible(self, interval: StiffnessInterval) -> None:
        """Raise :class:`InfeasibleIntervalError` unless ``K_min > Mgl_max``.

        Parameters
        ----------
        interval : StiffnessInterval
            Stiffness interval, N m/rad.
        """
        Mgl_max = self.Mgl[1]
        if interval.K_min <= Mgl_max:
            raise InfeasibleIntervalError(
                f"K_min = {interval.K_min!r} N m/rad is not above the largest Mgl = M*g*l in the "
                f"uncertainty box, {Mgl_max!r} N m/rad. No gains stabilise a sole with "
                "K <= Mgl. Raise K_min, or narrow the intervals of M, g or l."
            )


def box_from_tables(
    robot_table: dict[str, Any],
    uncertainty_table: dict[str, Any],
    *,
    where: str = "problem",
) -> tuple[Robot, UncertaintyBox]:
    """Read the ``[robot]`` and ``[uncertainty]`` tables of a problem file into a box.

    Parameters
    ----------
    robot_table : dict
        Fixed values; may omit the uncertain parameters. Keys already checked against
        :data:`ROBOT_PARAMETERS` by the caller.
    uncertainty_table : dict
        ``name = [lo, hi]`` for uncertain parameters.
    where : str, optional
        Source named in error messages.

    Returns
    -------
    nominal : Robot
        The robot at the centre of the box.
    box : UncertaintyBox
        The box.

    Raises
    ------
    ProblemFileError
        A parameter given in both tables, in neither, or an unknown name.
    ParameterError
        An interval that is not two numbers, is empty or inverted, or is not positive.
    """
    check_keys(uncertainty_table, ROBOT_PARAMETERS, table_name="uncertainty", where=where,
               hint="(K stays in [stiffness])")
    if not uncertainty_table:
        raise ProblemFileError(
            f"{where}: [uncertainty] is empty. Give at least one interval, for example "
            "M = [45.0, 55.0], or remove the table."
        )
    both = [n for n in ROBOT_PARAMETERS if n in robot_table and n in uncertainty_table]
    if both:
        raise ProblemFileError(
            f"{where}: {both[0]} is given both in [robot] ({short_repr(robot_table[both[0]])}) "
            f"and in [uncertainty] ({short_repr(uncertainty_table[both[0]])}). Keep it in one "
            "place: [robot] for "
            "a fixed value, [uncertainty] for an interval."
        )
    values: dict[str, tuple[float, float]] = {}
    for name in ROBOT_PARAMETERS:
        if name in uncertainty_table:
            values[name] = _interval(name, uncertainty_table[name], where=f"{where} [uncertainty]")
        elif name in robot_table:
            v = _SPECS[name].check(robot_table[name], where=f"{where} [robot]")
            values[name] = (v, v)
        else:
            raise ProblemFileError(
                f"{where}: missing parameter {name!r}. Give it in [robot] as a fixed value, for "
                f"example {name} = 1.0, or in [uncertainty] as an interval [lo, hi]."
            )
    box = UncertaintyBox(**values)
    return box.nominal(), box
