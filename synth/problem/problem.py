"""Synthesis problems: a robot, a stiffness interval, gain bounds and solver options.

Problems are frozen dataclasses, validated on construction, and can be read from TOML files::

    [robot]
    M = 50.0     # kg
    g = 9.8      # m/s^2
    l = 1.0      # m
    J1 = 50.0    # kg m^2
    J2 = 0.3     # kg m^2
    [stiffness]
    K_min = 1000.0   # N m/rad
    K_max = 10000.0
    [bounds]         # optional
    k_max = 0.05
    [solver]         # optional
    starts = 3

Unknown tables and keys are refused with an error that names them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from synth.errors import ParameterError, ProblemFileError
from synth.model.loop import Loop
from synth.model.parameters import (
    GAIN_PARAMETERS,
    ROBOT_PARAMETERS,
    STIFFNESS,
    Gains,
    ParameterSpec,
    Robot,
    StiffnessInterval,
    as_real,
    format_number,
)
from synth.problem.foot import FOOT_KEYS, Foot
from synth.problem.goals import Goals
from synth.problem.implementation import IMPLEMENTATION_KEYS, Implementation, check_period
from synth.problem.lags import Lag
from synth.problem.reading import load_toml
from synth.problem.tables import check_keys, read_table, short_repr
from synth.problem.uncertainty import UncertaintyBox, box_from_tables

__all__ = [
    "BOUND_SPECS",
    "MAX_NAME_LENGTH",
    "MAX_PERIOD_FREQUENCY",
    "STUDY_KEYS",
    "GainBounds",
    "Problem",
    "SolverOptions",
    "check_name",
    "load_problem",
    "problem_from_dict",
]

_GAIN_SPECS = {p.name: p for p in GAIN_PARAMETERS}

BOUND_SPECS: dict[str, ParameterSpec] = {
    f"{g}_{end}": ParameterSpec(f"{g}_{end}", _GAIN_SPECS[g].unit,
                                f"{'lower' if end == 'min' else 'upper'} bound on {g}",
                                _GAIN_SPECS[g].lower, _GAIN_SPECS[g].upper)
    for g in ("f1", "f2", "k") for end in ("min", "max")
}
"""Supported range of each ``[bounds]`` key: a finite bound lies in the range of its gain
(``|f1|, |f2| <= 1e18``, ``|k| <= 1e9``); an omitted bound is unbounded."""

MAX_PERIOD_FREQUENCY = 100.0
"""Largest control period accepted, in radians of the sole's fastest mode: ``period *
sqrt(K_max / J) <= 100``. Beyond, the sampled-data matrix exponentials lose their accuracy; a
stabilising period is below about 1 radian (the paper's robot: 19 ms, 0.26 rad)."""

MAX_NAME_LENGTH = 200
"""Longest problem name accepted, characters."""

STUDY_KEYS: tuple[str, ...] = ("base", "grid", "monte_carlo", "mode", "gains", "seed",
                               "allow_limited", "description")
"""Top-level keys of a study file that a problem file never has: their presence means the file
given as a problem is a study file."""


def check_name(name: object, *, where: str, key: str = "name") -> str:
    """A name is one line of plain text: a string of at most 200 printable characters.

    Names reach terminals, figure titles and file contents; they are never read as markup.

    Parameters
    ----------
    name : object
        The value.
    where : str
        Source named in messages.
    key : str, optional
        The key that held it.

    Returns
    -------
    str
        The name.

    Raises
    ------
    ProblemFileError
        If it is not a string, is empty or too long, or holds a control character (a line
        break, a tab, an escape sequence).
    """
    if not isinstance(name, str):
        raise ProblemFileError(
            f"{where}: {key} must be a string, got {type(name).__name__}. Write it in quotes, "
            f"for example {key} = \"my_robot\"."
        )
    if not name.strip() or len(name) > MAX_NAME_LENGTH:
        raise ProblemFileError(
            f"{where}: {key} must be 1 to {MAX_NAME_LENGTH} characters of text, got "
            f"{len(name)} characters. Give a short label, for example {key} = \"my_robot\"."
        )
    bad = next((c for c in name if not c.isprintable()), None)
    if bad is not None:
        raise ProblemFileError(
            f"{where}: {key} must be one line of printable text; it holds the control "
            f"character {bad!r}. Remove it."
        )
    return name


def _range(name: str, lo: float, hi: float) -> None:
    if math.isnan(lo) or math.isnan(hi):
        raise ParameterError(f"bounds on {name} must be numbers, got [{lo!r}, {hi!r}].")
    if lo >= hi:
        raise ParameterError(
            f"the bounds on {name} are empty: {name}_min = {lo!r} is not below "
            f"{name}_max = {hi!r}. Give {name}_min < {name}_max, or leave one out."
        )


@dataclass(frozen=True, slots=True)
class GainBounds:
    """Optional ranges for the gains. Omitted ends are unbounded (k and f2 stay positive).

    Parameters
    ----------
    f1_min, f1_max : float, optional
        Range of f1, N m/rad.
    f2_min, f2_max : float, optional
        Range of f2, N m s/rad.
    k_min, k_max : float, optional
        Range of k, rad/(N m s^2).
    """

    f1_min: float = -math.inf
    f1_max: float = math.inf
    f2_min: float = 0.0
    f2_max: float = math.inf
    k_min: float = 0.0
    k_max: float = math.inf

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and math.isinf(v) and v == f.default:
                continue  # the default: unbounded on this side
            spec = BOUND_SPECS[f.name]
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ParameterError(
                    f"bound {f.name} must be a number, got {short_repr(v)} ({type(v).__name__})."
                )
            object.__setattr__(self, f.name, spec.check(v, where="[bounds]"))
        for name in ("f1", "f2", "k"):
            _range(name, getattr(self, f"{name}_min"), getattr(self, f"{name}_max"))
        if self.k_max <= 0.0 or self.f2_max <= 0.0:
            raise ParameterError(
                "k_max and f2_max must be positive: k > 0 and f2 > 0 are needed for stability "
                f"(Eq. 20), got k_max = {self.k_max!r}, f2_max = {self.f2_max!r}."
            )

    @property
    def active(self) -> bool:
        """Whether any bound differs from the default."""
        return self != GainBounds()

    def contains(self, gains: Gains) -> bool:
        """Whether ``gains`` lie within every range (ends included).

        Parameters
        ----------
        gains : Gains
            Gains to test.

        Returns
        -------
        bool
            True iff ``f1_min <= f1 <= f1_max``, and likewise for f2 and k.
        """
        return (self.f1_min <= gains.f1 <= self.f1_max and self.f2_min <= gains.f2 <= self.f2_max
                and self.k_min <= gains.k <= self.k_max)

    def clip(self, gains: Gains) -> Gains:
        """The nearest gains within the ranges: each gain clipped to its own range.

        A solver meets a bound only up to its tolerance; clipping makes the gains that are then
        certified lie exactly within the bounds.

        Parameters
        ----------
        gains : Gains
            Gains to clip.

        Returns
        -------
        Gains
            ``gains`` itself when already within the ranges.
        """
        if self.contains(gains):
            return gains
        return Gains(
            f1=min(max(gains.f1, self.f1_min), self.f1_max),
            f2=min(max(gains.f2, self.f2_min), self.f2_max),
            k=min(max(gains.k, self.k_min), self.k_max),
        )


_TOL_RANGE = (1e-14, 0.1)
"""Supported range of the IPOPT tolerance ``tol`` (below 1e-14 a double cannot resolve it)."""


@dataclass(frozen=True, slots=True)
class SolverOptions:
    """Options of the synthesis NLP.

    Parameters
    ----------
    starts : int, optional
        Number of built starting points (1 to 8, default 3).
    max_iter : int, optional
        IPOPT iteration limit per solve of the first stage (default 300). When no first-stage
        design is certified, the searches escalate on their own (more starts, more iterations,
        a global phase) before they report a failure; a strict call still returns only designs
        from converged solves.
    tol : float, optional
        IPOPT tolerance, in [1e-14, 0.1] (default 1e-10).
    exchange_rounds : int, optional
        Rounds of the exchange loop that add the certificate's worst stiffness as a node
        (default 8).
    """

    starts: int = 3
    max_iter: int = 300
    tol: float = 1e-10
    exchange_rounds: int = 8

    def __post_init__(self) -> None:
        for name, lo, hi in (("starts", 1, 8), ("max_iter", 1, 100_000),
                             ("exchange_rounds", 0, 50)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ParameterError(
                    f"solver option {name} must be an integer in [{lo}, {hi}], got {short_repr(v)}."
                )
        tol = as_real("tol", self.tol)
        if not _TOL_RANGE[0] <= tol <= _TOL_RANGE[1]:
            raise ParameterError(
                f"solver option tol must be in [{format_number(_TOL_RANGE[0])}, "
                f"{format_number(_TOL_RANGE[1])}], got {tol!r}."
            )
        object.__setattr__(self, "tol", tol)


@dataclass(frozen=True, slots=True)
class Problem:
    """A robust gain-synthesis problem.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    interval : StiffnessInterval
        Sole-stiffness interval; ``K_min`` must exceed the robot's Mgl.
    bounds : GainBounds, optional
        Gain ranges.
    solver : SolverOptions, optional
        Options of the NLP.
    name : str, optional
        A label for reports.
    uncertainty : UncertaintyBox or None, optional
        Box of uncertain robot parameters (the ``[uncertainty]`` table). When given, ``robot``
        is a nominal robot inside it (from a file: the box centre) and ``K_min`` must exceed
        the largest Mgl of the box.
    foot : Foot or None, optional
        Extent of the sole about the ankle (the ``[foot]`` table); used by the time-response
        analysis (largest push and tilt that keep the ZMP on the sole), not by the synthesis.
    implementation : Implementation or None, optional
        Sampled-data implementation (the ``[implementation]`` table): control period, delay
        and hold. ``None`` is a continuous-time controller.
    goals : Goals or None, optional
        Design goals (the ``[goals]`` table): gain tolerance, damping, frequency, objective.
    actuator : Lag or None, optional
        First-order lag of the actuator (the ``[actuator]`` table): the actual body
        acceleration follows its command with time constant ``ta`` (a value or an interval).
    sensor : Lag or None, optional
        First-order low-pass of the torque sensor (the ``[sensor]`` table), time constant
        ``ts``.
    """

    robot: Robot
    interval: StiffnessInterval
    bounds: GainBounds = field(default_factory=GainBounds)
    solver: SolverOptions = field(default_factory=SolverOptions)
    name: str = "problem"
    uncertainty: UncertaintyBox | None = field(default=None, metadata={"table": "uncertainty"})
    foot: Foot | None = field(default=None, metadata={"table": "foot"})
    implementation: Implementation | None = field(default=None,
                                                  metadata={"table": "implementation"})
    goals: Goals | None = field(default=None, metadata={"table": "goals"})
    actuator: Lag | None = field(default=None, metadata={"table": "actuator"})
    sensor: Lag | None = field(default=None, metadata={"table": "sensor"})

    def __post_init__(self) -> None:
        for attr, cls in (("robot", Robot), ("interval", StiffnessInterval),
                          ("bounds", GainBounds), ("solver", SolverOptions)):
            if not isinstance(getattr(self, attr), cls):
                raise ParameterError(
                    f"Problem.{attr} must be a {cls.__name__}, got "
                    f"{type(getattr(self, attr)).__name__}."
                )
        self.interval.check_feasible(self.robot)
        if self.uncertainty is not None:
            if not isinstance(self.uncertainty, UncertaintyBox):
                raise ParameterError(
                    "Problem.uncertainty must be an UncertaintyBox or None, got "
                    f"{type(self.uncertainty).__name__}."
                )
            if not self.uncertainty.contains(self.robot):
                raise ParameterError(
                    f"Problem.robot {self.robot!r} lies outside its uncertainty box "
                    f"{self.uncertainty!r}. Use the box centre, uncertainty.nominal()."
                )
            self.uncertainty.check_feasible(self.interval)
        if self.foot is not None and not isinstance(self.foot, Foot):
            raise ParameterError(
                f"Problem.foot must be a Foot or None, got {type(self.foot).__name__}."
            )
        if self.implementation is not None and not isinstance(self.implementation,
                                                              Implementation):
            raise ParameterError(
                "Problem.implementation must be an Implementation or None, got "
                f"{type(self.implementation).__name__}."
            )
        if self.goals is not None and not isinstance(self.goals, Goals):
            raise ParameterError(
                f"Problem.goals must be a Goals or None, got {type(self.goals).__name__}."
            )
        for name in ("actuator", "sensor"):
            lag = getattr(self, name)
            if lag is not None and not (isinstance(lag, Lag) and lag.table == name):
                raise ParameterError(
                    f"Problem.{name} must be a Lag(table={name!r}) or None, got {lag!r}.")
        self._check_scales()

    def _check_scales(self) -> None:
        """Refuse combinations of tables that no arithmetic can serve (docs/input.md)."""
        goals, imp = self.goals, self.implementation
        if (goals is not None and goals.min_decay is not None and imp is None
                and self.actuator is None and self.sensor is None):  # w(K_min) is proven here
            bound = self.decay_bound
            if goals.min_decay > bound:
                raise ParameterError(
                    f"[goals] min_decay = {goals.min_decay!r} 1/s exceeds w(K_min) = "
                    f"{bound:.6g} 1/s, the largest worst-case decay rate any gains reach on "
                    "this interval (docs/theory.md section 3). Give min_decay below it."
                )
        if imp is not None:
            check_period(imp.period)
            J = self.robot.J if self.uncertainty is None else self.uncertainty.J[0]
            w_max = math.sqrt(self.interval.K_max / J)
            if imp.period * w_max > MAX_PERIOD_FREQUENCY:
                raise ParameterError(
                    f"[implementation] period = {imp.period!r} s is {imp.period * w_max:.3g} "
                    f"radians of the sole's fastest mode (sqrt(K_max/J) = {w_max:.4g} rad/s); "
                    f"at most {MAX_PERIOD_FREQUENCY:g} is supported, and a stabilising period "
                    "is far shorter. Periods are in seconds: 5 ms is period = 0.005."
                )

    @property
    def loop(self) -> Loop:
        """The closed loop the problem states, at its nominal parameter values.

        The paper's loop of :attr:`robot` (the box centre with ``[uncertainty]``), with the
        actuator and sensor lags when stated (an interval's middle for nominal views; the
        certificates cover the whole interval, see :attr:`lag_ranges`).
        """
        return Loop.compliant_sole(
            self.robot, actuator=None if self.actuator is None else self.actuator.nominal,
            sensor=None if self.sensor is None else self.sensor.nominal)

    @property
    def lag_ranges(self) -> dict[str, tuple[float, float]]:
        """Loop parameters given as intervals by the lag tables: ``{"ta": (lo, hi), ...}``."""
        return {lag.parameter: lag.range for lag in (self.actuator, self.sensor)
                if lag is not None and not lag.fixed}

    @property
    def tables(self) -> tuple[str, ...]:
        """Names of the optional tables this problem states (for example ``("uncertainty",)``).

        Every synthesis method and certificate checks this against the tables it honours, so a
        table is never silently ignored.
        """
        return tuple(table for name, table in _table_fields()
                     if getattr(self, name) is not None)

    @property
    def decay_bound(self) -> float:
        """The foot-mode bound: no gains reach a larger worst-case decay rate, 1/s.

        ``w(K_min) = sqrt((K_min - Mgl)/J)`` for one robot; with an uncertainty box, its smallest
        value over the box (``docs/theory.md`` section 3).
        """
        if self.uncertainty is not None:
            return self.uncertainty.foot_mode_bound(self.interval)
        return self.robot.foot_mode(self.interval.K_min)

    @classmethod
    def paper(cls) -> Problem:
        """The seed paper's robot (Table 1) on K in [1000, 10000] N m/rad.

        Returns
        -------
        Problem
            Named ``paper_table1``.
        """
        return cls(Robot.paper(), StiffnessInterval(1000.0, 10000.0), name="paper_table1")

    def with_interval(self, K_min: float, K_max: float) -> Problem:
        """Copy of the problem on another stiffness interval.

        Parameters
        ----------
        K_min, K_max : float
            New interval, N m/rad.

        Returns
        -------
        Problem
            The copy.
        """
        return replace(self, interval=StiffnessInterval(K_min, K_max))


@functools.cache
def _table_fields() -> tuple[tuple[str, str], ...]:
    """``(field name, table name)`` of the optional tables of :class:`Problem`."""
    return tuple((f.name, f.metadata["table"]) for f in fields(Problem) if "table" in f.metadata)


_TABLES: dict[str, tuple[str, ...]] = {
    "robot": tuple(p.name for p in ROBOT_PARAMETERS),
    "stiffness": ("K_min", "K_max"),
    "bounds": tuple(f.name for f in fields(GainBounds)),
    "solver": tuple(f.name for f in fields(SolverOptions)),
    "uncertainty": tuple(p.name for p in ROBOT_PARAMETERS),
    "foot": FOOT_KEYS,
    "implementation": IMPLEMENTATION_KEYS,
    "goals": tuple(f.name for f in fields(Goals)),
    "actuator": ("time_constant",),
    "sensor": ("time_constant",),
}
_REQUIRED = ("robot", "stiffness")
_TOP_KEYS = ("name",)


def _table(data: dict[str, Any], name: str, where: str) -> dict[str, Any]:
    return read_table(data, name, _TABLES[name], where=where, hint=_HINTS.get(name, ""))


_HINTS = {"uncertainty": "(K stays in [stiffness])",
          "foot": "(m, from the ankle to the back and front edges)"}


def _numbers(table: dict[str, Any], specs: dict[str, ParameterSpec], name: str, where: str,
             *, required: bool) -> dict[str, float]:
    out = {}
    for key, spec in specs.items():
        if key not in table:
            if required:
                raise ProblemFileError(
                    f"{where}: missing key {key!r} in [{name}]. Add it, for example "
                    f"{key} = 1.0 ({spec.unit}, supported range {spec.range_text})."
                )
            continue
        out[key] = spec.check(table[key], label=key, where=f"{where} [{name}]")
    return out


_ROBOT_SPECS = {p.name: p for p in ROBOT_PARAMETERS}
_STIFFNESS_SPECS = {"K_min": STIFFNESS, "K_max": STIFFNESS}


def problem_from_dict(data: dict[str, Any], *, where: str = "problem") -> Problem:
    """Build a :class:`Problem` from the parsed contents of a problem file.

    Parameters
    ----------
    data : dict
        Tables ``robot`` and ``stiffness``; optional ``bounds``, ``solver``, ``uncertainty``,
        ``foot``, ``implementation``, ``goals`` and key ``name``. With ``uncertainty``,
        ``robot`` may omit the uncertain parameters.
    where : str, optional
        Source named in error messages.

    Returns
    -------
    Problem
        The validated problem.

    Raises
    ------
    ProblemFileError
        For a missing, unknown or mistyped key.
    ParameterError
        For values out of range, including ``K_min <= Mgl``.
    """
    if not isinstance(data, dict):
        raise ProblemFileError(f"{where}: a problem file holds tables, got "
                               f"{type(data).__name__}.")
    study = [k for k in STUDY_KEYS if k in data]
    if study:
        raise ProblemFileError(
            f"{where} is a study file, not a problem file (it has {study[0]!r}): use "
            "`synth study FILE --out DIR` to run it."
        )
    check_keys(data, (*_TABLES, *_TOP_KEYS), table_name="", where=where,
               hint="Each table is written [name] on its own line.")
    for name in _REQUIRED:
        if name not in data:
            raise ProblemFileError(f"{where}: missing table [{name}].")
    uncertainty = None
    if "uncertainty" in data:
        robot, uncertainty = box_from_tables(_table(data, "robot", where),
                                             _table(data, "uncertainty", where), where=where)
    else:
        robot = Robot(**_numbers(_table(data, "robot", where), _ROBOT_SPECS, "robot", where,
                                 required=True))
    interval = StiffnessInterval(**_numbers(_table(data, "stiffness", where), _STIFFNESS_SPECS,
                                            "stiffness", where, required=True))
    bounds = GainBounds(**_numbers(_table(data, "bounds", where), BOUND_SPECS, "bounds",
                                   where, required=False))
    solver_table = _table(data, "solver", where)
    try:
        solver = SolverOptions(**solver_table)
    except ParameterError as exc:
        raise ParameterError(f"{where} [solver]: {exc}") from None
    foot = Foot.from_table(data["foot"], where=where) if "foot" in data else None
    implementation = None
    if "implementation" in data:
        implementation = Implementation.from_table(data["implementation"], where=where)
    goals = Goals.from_table(data["goals"], where=where) if "goals" in data else None
    lags = {name: Lag.from_table(data[name], name=name, where=where)
            for name in ("actuator", "sensor") if name in data}
    default = Path(where).stem if where != "problem" else "problem"
    name = check_name(data.get("name", default[:MAX_NAME_LENGTH] or "problem"), where=where)
    return Problem(robot=robot, interval=interval, bounds=bounds, solver=solver, name=name,
                   uncertainty=uncertainty, foot=foot, implementation=implementation,
                   goals=goals, **lags)


def load_problem(path: str | Path) -> Problem:
    """Read a problem file (TOML).

    Parameters
    ----------
    path : str or pathlib.Path
        The file.

    Returns
    -------
    Problem
        The validated problem.

    Raises
    ------
    ProblemFileError
        If the file is missing, is not a regular file, is larger than 1 MiB, is not valid TOML
        (or nests deeper than 32 levels), is a study file, or has a missing or unknown key.
    ParameterError
        If a value is outside its supported range (docs/input.md).
    """
    p = Path(path)
    data = load_toml(p, what="problem file")  # regular files of at most 1 MiB only
    return problem_from_dict(data, where=str(p))
