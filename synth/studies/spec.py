"""Study files: what to vary, how, and the cases that come out.

A study file is TOML. It names a base problem, a mode, and either a grid or a Monte Carlo
draw over some of the parameters ``M, g, l, J1, J2, K_min, K_max`` -- or ``K_centre`` and
``K_width``, which set ``K_min = K_centre - K_width/2`` and ``K_max = K_centre + K_width/2``
-- and of the loop that runs: ``period`` and ``delay`` of a sampled-data implementation, ``ta``
(the actuator lag's time constant) and ``ts`` (the sensor low-pass time constant)::

    name = "paper_width_tradeoff"
    mode = "synthesize"              # or "evaluate" (then a [gains] table is required)
    base = "../paper_table1.toml"    # relative to this file; optional if inline tables suffice

    [stiffness]                      # optional inline tables override the base problem
    K_min = 1000.0                   # ([robot], [stiffness], [bounds], [solver], ...)

    [grid]                           # Cartesian product, in file order
    K_centre = 5500.0                                   # one value
    K_width = { start = 0.0, stop = 9000.0, num = 31 }  # or step = ..., spacing = "log"
    M = [45.0, 50.0, 55.0]                              # or a list

    # ... or, instead of [grid]:
    [monte_carlo]
    samples = 1000
    seed = 20261213
    M = { distribution = "normal", mean = 50.0, std = 5.0, low = 35.0, high = 65.0 }
    l = { distribution = "uniform", low = 0.85, high = 1.15 }

A ``[run]`` table says how cases run, not what they compute: ``case_timeout = 30.0`` (s)
stops a case that runs longer and records it with status ``timeout``.

Distributions: ``uniform(low, high)``, ``loguniform(low, high)``, ``normal(mean, std)`` and
``lognormal(median, sigma)``; the last two accept optional truncation bounds ``low`` and
``high`` (resampled, not clipped). Each parameter draws from its own stream, seeded from
``(seed, crc32(name))``, so the same seed gives the same cases and adding a parameter does not
change the draws of the others.

A varied ``ta`` or ``ts`` gives every case a lag of that one time constant (the case's
``[actuator]`` or ``[sensor]`` table); a lag the study does not vary is the base problem's, as
it is (a value or an interval). A study cannot vary a time constant that the base problem gives
as an interval, as it cannot vary a parameter of an ``[uncertainty]`` box.

Every error in a study file -- an unknown key or parameter, an empty range, a non-positive
value, an unknown distribution, a sampled value that is not positive, a time constant that is
no lag (``> 1 s``: milliseconds typed as seconds; ``< 1e-6 s``), a study whose cases no
synthesis method can run (a lag with a sampled-data implementation, say) -- is raised by
:func:`load_study` as :class:`~synth.errors.ProblemFileError` or
:class:`~synth.errors.ParameterError`, before any work starts. A case whose interval has no
stabilising gains (``K_min <= M g l``) is not an error: the runner records it as
``infeasible``.

Units: M in kg, g in m/s^2, l in m, J1 and J2 in kg m^2, K in N m/rad, period, delay, ta and
ts in s.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from synth.errors import ParameterError, ProblemFileError
from synth.model.parameters import (
    ROBOT_PARAMETERS,
    STIFFNESS,
    Gains,
    Robot,
    StiffnessInterval,
    as_real,
)
from synth.problem import GainBounds, Problem, SolverOptions, problem_from_dict
from synth.problem.lags import MAX_TIME_CONSTANT, MIN_TIME_CONSTANT, Lag

__all__ = [
    "DISTRIBUTIONS",
    "LAGS",
    "MAX_CASE_TIMEOUT",
    "MODES",
    "PARAMETERS",
    "RUN_OPTIONS",
    "Case",
    "Distribution",
    "GridAxis",
    "StudySpec",
    "case_inputs",
    "case_problem",
    "check_case_timeout",
    "grid_cases",
    "load_study",
    "monte_carlo_cases",
    "study_from_dict",
]

PARAMETERS: tuple[str, ...] = (*(p.name for p in ROBOT_PARAMETERS), "K_min", "K_max",
                               "K_centre", "K_width", "period", "delay", "ta", "ts")
"""Names a study may vary (``period`` and ``delay`` in s: the sampled-data implementation;
``ta`` and ``ts`` in s: the time constants of the actuator lag and the sensor low-pass)."""

LAGS: dict[str, str] = {"ta": "actuator", "ts": "sensor"}
"""The lag parameters a study may vary and the problem table (:class:`~synth.problem.lags.Lag`)
each sets."""

MODES: tuple[str, ...] = ("synthesize", "evaluate")
"""``synthesize`` runs a synthesis per case; ``evaluate`` certifies fixed gains per case."""

DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("low", "high"), ()),
    "loguniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ("low", "high")),
    "lognormal": (("median", "sigma"), ("low", "high")),
}
"""Named distributions: required and optional keys of each."""

_ROBOT_KEYS = tuple(p.name for p in ROBOT_PARAMETERS)
_UNITS = {**{p.name: p.unit for p in ROBOT_PARAMETERS},
          **dict.fromkeys(("K_min", "K_max", "K_centre", "K_width"), STIFFNESS.unit),
          "period": "s", "delay": "s", "ta": "s", "ts": "s"}
_PROBLEM_TABLES = ("robot", "stiffness", "bounds", "solver", "uncertainty", "goals",
                   "implementation", "foot", "actuator", "sensor")
"""Problem tables a study file may give inline (each overrides the base problem's table)."""
_TOP_KEYS = ("name", "description", "mode", "base", "allow_limited", *_PROBLEM_TABLES, "gains",
             "grid", "monte_carlo", "run")
_MAX_CASES = 1_000_000
"""Most cases in one study. Counted before any value is made: a study generates all its cases
(and their fingerprint) before it runs, about 40 s and 1.5 GB per million cases."""
RUN_OPTIONS: tuple[str, ...] = ("case_timeout",)
"""Keys of a study file's ``[run]`` table: how cases run, not what they compute."""
MAX_CASE_TIMEOUT = 1e6
"""Longest per-case time limit, s (11.6 days)."""
_MAX_NAME = 200
_MAX_FILE_BYTES = 16 << 20
_MAX_SEED = 2**128


@dataclass(frozen=True, slots=True)
class Case:
    """One fully resolved case of a study.

    Parameters
    ----------
    index : int
        Position of the case in the study (0-based); the key used for resuming.
    M, g, l, J1, J2 : float
        Robot parameters (kg, m/s^2, m, kg m^2, kg m^2).
    K_min, K_max : float
        Stiffness interval, N m/rad. Not validated here: a case with ``K_min <= M g l`` or
        ``K_min > K_max`` is recorded by the runner with its reason.
    period, delay : float, optional
        Sampled-data implementation, s (NaN: a continuous-time controller). A delay outside
        ``[0, period]`` is recorded by the runner with its reason.
    ta, ts : float, optional
        Time constants of the actuator lag and the sensor low-pass, s. NaN (default): the base
        problem's ``[actuator]`` / ``[sensor]`` table as it is -- none, or an interval; a study
        resolves a base lag of one time constant to that number.
    """

    index: int
    M: float
    g: float
    l: float
    J1: float
    J2: float
    K_min: float
    K_max: float
    period: float = math.nan
    delay: float = math.nan
    ta: float = math.nan
    ts: float = math.nan

    def as_tuple(self) -> tuple[Any, ...]:
        """The case as plain numbers, the form sent to workers.

        Returns
        -------
        tuple
            ``(index, M, g, l, J1, J2, K_min, K_max, period, delay, ta, ts)``.
        """
        return (self.index, self.M, self.g, self.l, self.J1, self.J2, self.K_min, self.K_max,
                self.period, self.delay, self.ta, self.ts)


def case_inputs(case: Sequence[Any]) -> tuple[Any, ...]:
    """The twelve entries of a case tuple, lags included.

    Parameters
    ----------
    case : sequence
        ``(index, M, g, l, J1, J2, K_min, K_max, period, delay, ta, ts)``
        (:meth:`Case.as_tuple`), or the same without ``ta, ts`` (the form before lags could
        vary: the base problem's lags).

    Returns
    -------
    tuple
        ``(index, M, g, l, J1, J2, K_min, K_max, period, delay, ta, ts)``, NaN lags added.

    Raises
    ------
    ParameterError
        For a tuple of another length.
    """
    values = tuple(case)
    if len(values) == 10:
        return (*values, math.nan, math.nan)
    if len(values) != 12:
        raise ParameterError(
            f"a case is (index, M, g, l, J1, J2, K_min, K_max, period, delay, ta, ts), got "
            f"{len(values)} values.")
    return values


@dataclass(frozen=True, slots=True)
class GridAxis:
    """Values of one parameter on a grid.

    Parameters
    ----------
    name : str
        Parameter name, one of :data:`PARAMETERS`.
    values : tuple of float
        The values, in the unit of the parameter; at least one.
    """

    name: str
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        _check_name(self.name, "grid")
        vals = tuple(_check_value(self.name, v, "grid") for v in self.values)
        if not vals:
            raise ProblemFileError(f"[grid] {self.name}: the list of values is empty. Give at "
                                   "least one value.")
        object.__setattr__(self, "values", vals)


@dataclass(frozen=True, slots=True)
class Distribution:
    """A named distribution of one parameter for Monte Carlo studies.

    Parameters
    ----------
    name : str
        Parameter name, one of :data:`PARAMETERS`.
    kind : str
        One of :data:`DISTRIBUTIONS`.
    args : tuple of (str, float)
        The distribution's parameters, in the unit of the parameter (``sigma`` of ``lognormal``
        is in log units). Optional truncation bounds ``low``/``high`` of ``normal`` and
        ``lognormal`` may be omitted.
    """

    name: str
    kind: str
    args: tuple[tuple[str, float], ...]

    def __post_init__(self) -> None:
        where = f"[monte_carlo] {self.name}"
        _check_name(self.name, "monte_carlo")
        if self.kind not in DISTRIBUTIONS:
            raise ProblemFileError(
                f"{where}: unknown distribution {self.kind!r}. Known: "
                f"{', '.join(DISTRIBUTIONS)}."
            )
        required, optional = DISTRIBUTIONS[self.kind]
        args = dict(self.args)
        unknown = sorted(set(args) - set(required) - set(optional))
        if unknown:
            raise ProblemFileError(
                f"{where}: unknown key {unknown[0]!r} for distribution {self.kind!r}. Allowed: "
                f"{', '.join((*required, *optional))}."
            )
        missing = [k for k in required if k not in args]
        if missing:
            raise ProblemFileError(
                f"{where}: distribution {self.kind!r} needs {missing[0]!r} "
                f"(keys: {', '.join(required)})."
            )
        args = {k: _real(k, v, where=where) for k, v in args.items()}
        self._validate(where, args)
        object.__setattr__(self, "args", tuple(args.items()))

    def _validate(self, where: str, a: dict[str, float]) -> None:
        lo, hi = a.get("low", -math.inf), a.get("high", math.inf)
        if self.kind in ("uniform", "loguniform") and not lo < hi:
            raise ProblemFileError(
                f"{where}: empty range, low = {lo!r} is not below high = {hi!r}."
            )
        if self.kind == "normal" and a["std"] <= 0.0:
            raise ParameterError(f"{where}: std must be positive, got {a['std']!r}.")
        if self.kind == "lognormal" and (a["median"] <= 0.0 or a["sigma"] <= 0.0):
            raise ParameterError(
                f"{where}: lognormal needs median > 0 and sigma > 0, got median = "
                f"{a['median']!r}, sigma = {a['sigma']!r}."
            )
        if not lo < hi:
            raise ProblemFileError(
                f"{where}: empty truncation range, low = {lo!r} is not below high = {hi!r}."
            )
        floor = 0.0 if self.name in ("K_width", "delay") else None
        for key in ("low", "high"):
            if key in a and (a[key] < 0.0 if floor is not None else a[key] <= 0.0):
                raise ParameterError(
                    f"{where}: {key} = {a[key]!r} is not {'>= 0' if floor is not None else '> 0'}"
                    f"; {self.name} ({_UNITS[self.name]}) cannot be negative."
                )
        if self.kind == "loguniform" and lo <= 0.0:
            raise ParameterError(f"{where}: loguniform needs low > 0, got {lo!r}.")
        if self.name in LAGS:  # the unit slip (ms typed as s) is caught before any draw
            for key in ("low", "high", "mean", "median"):
                if key in a:
                    _check_lag(self.name, a[key], f"{where}: {key} = {a[key]!r}",
                               slip_only=key in ("mean", "median"))
        if self.kind in ("normal", "lognormal") and self._kept(a) < 1e-3:
            raise ParameterError(
                f"{where}: the truncation [{lo!r}, {hi!r}] keeps less than 0.1 % of the "
                f"{self.kind} distribution. Move the bounds or the centre."
            )

    def _kept(self, a: dict[str, float]) -> float:
        lo, hi = a.get("low", -math.inf), a.get("high", math.inf)
        if self.kind == "normal":
            mu, sd = a["mean"], a["std"]
        else:
            mu, sd = math.log(a["median"]), a["sigma"]
            lo = math.log(lo) if lo > 0.0 else -math.inf
            hi = math.log(hi) if hi < math.inf else math.inf

        def cdf(x: float) -> float:
            return 0.5 * (1.0 + math.erf((x - mu) / (sd * math.sqrt(2.0))))

        return cdf(hi) - cdf(lo)

    def sample(self, seed: int, n: int) -> np.ndarray:
        """Draw ``n`` values from this parameter's own stream.

        Parameters
        ----------
        seed : int
            The study's seed; combined with ``crc32(name)`` to seed the stream.
        n : int
            Number of samples.

        Returns
        -------
        numpy.ndarray
            ``n`` float64 values, in the unit of the parameter.
        """
        rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(self.name.encode())]))
        a = dict(self.args)
        lo, hi = a.get("low", -math.inf), a.get("high", math.inf)

        def draw(m: int) -> np.ndarray:
            if self.kind == "uniform":
                return rng.uniform(a["low"], a["high"], m)
            if self.kind == "loguniform":
                return np.exp(rng.uniform(math.log(a["low"]), math.log(a["high"]), m))
            if self.kind == "normal":
                return rng.normal(a["mean"], a["std"], m)
            return np.exp(rng.normal(math.log(a["median"]), a["sigma"], m))

        if self.kind in ("uniform", "loguniform"):
            return draw(n)
        out = np.empty(0)
        while out.size < n:
            x = draw(max(2 * (n - out.size), 16))
            out = np.concatenate([out, x[(x >= lo) & (x <= hi)]])
        return out[:n]


@dataclass(frozen=True, slots=True)
class StudySpec:
    """A parsed, validated study with its cases.

    Parameters
    ----------
    name : str
        Study name.
    mode : str
        ``"synthesize"`` or ``"evaluate"``.
    base : Problem
        The base problem; varied parameters replace its values case by case.
    method : str
        ``"grid"`` or ``"monte_carlo"``.
    varied : tuple of str
        Parameters the study varies, in file order.
    cases : tuple of Case
        Every case, indexed 0..n-1.
    gains : Gains or None, optional
        Fixed gains for ``evaluate`` mode; ``None`` for ``synthesize``.
    seed : int or None, optional
        Monte Carlo seed.
    allow_limited : bool, optional
        In ``synthesize`` mode, accept gains from a solve that hit its iteration limit
        (recorded with status ``limited``). Default ``False``.
    description : str, optional
        Free text.
    source : str, optional
        The file the study came from.
    case_timeout : float or None, optional
        Per-case time limit, s (``[run] case_timeout``); a case that runs longer is stopped
        and recorded with status ``timeout``. None (default): no limit. How cases run, not
        what they compute: it is not part of :meth:`fingerprint`, so a resume may change it.
    """

    name: str
    mode: str
    base: Problem
    method: str
    varied: tuple[str, ...]
    cases: tuple[Case, ...]
    gains: Gains | None = None
    seed: int | None = None
    allow_limited: bool = False
    description: str = ""
    source: str = ""
    case_timeout: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "case_timeout", check_case_timeout(self.case_timeout))
        if self.mode not in MODES:
            raise ProblemFileError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}.")
        if self.method not in ("grid", "monte_carlo"):
            raise ProblemFileError(f"method must be grid or monte_carlo, got {self.method!r}.")
        if (self.mode == "evaluate") != (self.gains is not None):
            raise ProblemFileError(
                "evaluate mode needs fixed gains ([gains] f1, f2, k); synthesize mode takes none."
            )
        if not self.cases:
            raise ProblemFileError(f"study {self.name!r} has no cases.")

    @property
    def n_cases(self) -> int:
        """Number of cases."""
        return len(self.cases)

    def fingerprint(self) -> str:
        """SHA-256 of everything that determines the rows: mode, options, gains and cases.

        Returns
        -------
        str
            Hex digest. Two specs with the same fingerprint produce the same rows, so a results
            directory written by one can be resumed by the other (comments or names may differ).
        """
        b = self.base
        payload = {
            "mode": self.mode,
            "allow_limited": self.allow_limited,
            "gains": None if self.gains is None else [x.hex() for x in self.gains.as_tuple()],
            "bounds": [getattr(b.bounds, f.name).hex() for f in fields(GainBounds)],
            "tables": {t: repr(getattr(b, t)) for t in b.tables},
            "solver": [repr(getattr(b.solver, f.name)) for f in fields(SolverOptions)],
        }
        # The digest of json.dumps({**payload, "cases": [[x.hex() for x in inputs], ...]}),
        # streamed: the same bytes without building the whole text (a million cases).
        text = json.dumps(payload)
        digest = hashlib.sha256(text[:-1].encode())
        digest.update(b', "cases": [')
        cache: dict[float, str] = {}
        buf: list[str] = []
        for i, c in enumerate(self.cases):
            hexes = []
            inputs = (c.M, c.g, c.l, c.J1, c.J2, c.K_min, c.K_max, c.period, c.delay)
            if not (math.isnan(c.ta) and math.isnan(c.ts)):  # without lags: the digest of
                inputs += (c.ta, c.ts)                        # before, so old folders resume
            for x in inputs:
                h = cache.get(x) if x else None  # 0.0 and -0.0 compare equal: never cached
                if h is None:
                    h = float(x).hex()
                    if x:
                        cache[x] = h
                hexes.append(h)
            buf.append(('["' if i == 0 else ', ["') + '", "'.join(hexes) + '"]')
            if len(buf) >= 4096:
                digest.update("".join(buf).encode())
                buf.clear()
        digest.update(("".join(buf) + "]}").encode())
        return digest.hexdigest()


def _real(name: str, value: object, *, where: str) -> float:
    """:func:`~synth.model.parameters.as_real`, and an integer too large for a float refused
    with a message instead of an OverflowError."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 1e308:
        raise ParameterError(
            f"{name} in {where} is an integer of about {int(value.bit_length() * 0.30103)} "
            "digits, beyond the range of a float (about 1.8e308). Give a number in range."
        )
    return as_real(name, value, where=where)


def check_case_timeout(value: object, *, where: str = "[run] case_timeout") -> float | None:
    """Validate a per-case time limit.

    Parameters
    ----------
    value : object
        The limit, s, or None for no limit.
    where : str, optional
        Where it came from, for the message.

    Returns
    -------
    float or None
        The limit, s.

    Raises
    ------
    ParameterError
        Unless ``value`` is None or a number in ``(0, MAX_CASE_TIMEOUT]``.
    """
    if value is None:
        return None
    x = _real("case_timeout", value, where=where)
    if not 0.0 < x <= MAX_CASE_TIMEOUT:
        raise ParameterError(
            f"{where} = {x!r} is out of range; give a time limit per case in seconds, "
            f"> 0 and <= {MAX_CASE_TIMEOUT:g} (for example case_timeout = 30.0)."
        )
    return x


def _check_text(where: str, key: str, value: object, *, one_line: bool) -> str:
    if not isinstance(value, str):
        raise ProblemFileError(f"{where}: {key} must be text, got {value!r:.60}.")
    if one_line and (len(value) > _MAX_NAME
                     or any(not ch.isprintable() for ch in value)):
        raise ProblemFileError(
            f"{where}: {key} must be one line of printable text of at most {_MAX_NAME} "
            f"characters, got {value!r:.80}. Shorten it or drop the control characters."
        )
    return value


def _check_name(name: str, table: str) -> None:
    if name not in PARAMETERS:
        raise ProblemFileError(
            f"[{table}]: unknown parameter {name!r}. A study can vary: {', '.join(PARAMETERS)}."
        )


def _check_lag(name: str, x: float, subject: str, *, slip_only: bool = False) -> float:
    """A time constant of a lag (``ta``, ``ts``), s, with the hints of the lag tables.

    ``subject`` starts the message (``"[grid] ta = 0.02"``); ``slip_only`` checks only the
    unit slip (a value above :data:`~synth.problem.lags.MAX_TIME_CONSTANT`)."""
    what = "actuator lag" if LAGS[name] == "actuator" else "sensor low-pass"
    if x > MAX_TIME_CONSTANT:
        raise ParameterError(
            f"{subject} s is longer than {MAX_TIME_CONSTANT:g} s, the longest {what} time "
            f"constant. Time constants are in seconds: did you mean {x / 1000:g} s "
            f"({x:g} ms)?")
    if slip_only:
        return x
    if x <= 0.0:
        raise ParameterError(
            f"{subject} is not positive; {name}, the {what} time constant (s), must be > 0. "
            f"Drop {name} from the study for a loop without this lag.")
    if x < MIN_TIME_CONSTANT:
        raise ParameterError(
            f"{subject} s is below {MIN_TIME_CONSTANT:g} s, which is no lag for this loop. "
            f"Drop {name} from the study, or give the time constant in s.")
    return x


def _check_value(name: str, value: object, table: str) -> float:
    x = _real(name, value, where=f"[{table}]")
    if name in LAGS:
        return _check_lag(name, x, f"[{table}] {name} = {x!r}")
    if name in ("K_width", "delay"):
        if x < 0.0:
            raise ParameterError(
                f"[{table}] {name} = {x!r} is negative; {name} ({_UNITS[name]}) must be >= 0."
            )
    elif x <= 0.0:
        raise ParameterError(
            f"[{table}] {name} = {x!r} is not positive; {name} ({_UNITS[name]}) must be > 0."
        )
    return x


def _range_values(name: str, spec: dict[str, Any]) -> tuple[float, ...]:
    where = f"[grid] {name}"
    allowed = ("start", "stop", "num", "step", "spacing")
    unknown = sorted(set(spec) - set(allowed))
    if unknown:
        raise ProblemFileError(f"{where}: unknown key {unknown[0]!r}. Allowed: "
                               f"{', '.join(allowed)}.")
    for key in ("start", "stop"):
        if key not in spec:
            raise ProblemFileError(f"{where}: a range needs start and stop (missing {key!r}).")
    start = _check_value(name, spec["start"], "grid")
    stop = _check_value(name, spec["stop"], "grid")
    spacing = spec.get("spacing", "linear")
    if spacing not in ("linear", "log"):
        raise ProblemFileError(f"{where}: spacing must be 'linear' or 'log', got {spacing!r}.")
    if ("num" in spec) == ("step" in spec):
        raise ProblemFileError(f"{where}: give exactly one of num (a count) or step.")
    if "num" in spec:
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int):
            raise ProblemFileError(f"{where}: num must be an integer, got {num!r}.")
        if num < 1:
            raise ProblemFileError(f"{where}: empty range (num = {num}). Give num >= 1.")
        if num > _MAX_CASES:
            raise ProblemFileError(f"{where}: num = {num} values; a study has at most "
                                   f"{_MAX_CASES} cases. Give fewer values.")
        if num > 1 and start == stop:
            raise ProblemFileError(
                f"{where}: empty range, start = stop = {start!r} with num = {num}. Give "
                "start < stop, or a single value."
            )
        if spacing == "log":
            if start <= 0.0:
                raise ParameterError(f"{where}: log spacing needs start > 0, got {start!r}.")
            vals = np.geomspace(start, stop, num)
        else:
            vals = np.linspace(start, stop, num)
        vals[0] = start  # exact ends, whatever the rounding of linspace/geomspace
        if num > 1:
            vals[-1] = stop
        return tuple(float(v) for v in vals)
    if spacing != "linear":
        raise ProblemFileError(f"{where}: step works with linear spacing only; use num for log.")
    step = _real("step", spec["step"], where=where)
    if step <= 0.0:
        raise ProblemFileError(f"{where}: step must be positive, got {step!r}.")
    if stop < start:
        raise ProblemFileError(
            f"{where}: empty range, stop = {stop!r} is below start = {start!r}."
        )
    span = (stop - start) / step * (1 + 1e-12)  # counted before any value is made
    if not span < _MAX_CASES:  # also inf
        raise ProblemFileError(
            f"{where}: start = {start!r}, stop = {stop!r}, step = {step!r} make "
            f"{'too many' if math.isinf(span) else f'{span + 1:.3g}'} values; a study has at "
            f"most {_MAX_CASES} cases. Give a larger step."
        )
    n = math.floor(span) + 1
    return tuple(start + i * step for i in range(n))


def _axis(name: str, value: object) -> GridAxis:
    _check_name(name, "grid")
    if isinstance(value, dict):
        return GridAxis(name, _range_values(name, value))
    if isinstance(value, list):
        if not value:
            raise ProblemFileError(f"[grid] {name}: empty list of values. Give at least one.")
        if len(value) > _MAX_CASES:
            raise ProblemFileError(f"[grid] {name}: {len(value)} values; a study has at most "
                                   f"{_MAX_CASES} cases.")
        return GridAxis(name, tuple(value))
    return GridAxis(name, (value,))


def _check_varied(names: list[str], table: str) -> None:
    centre = {"K_centre", "K_width"} & set(names)
    ends = {"K_min", "K_max"} & set(names)
    if centre and ends:
        raise ProblemFileError(
            f"[{table}] varies {sorted(ends)[0]} and {sorted(centre)[0]} together. Describe the "
            "interval either by K_min/K_max or by K_centre/K_width, not both."
        )
    if not names:
        raise ProblemFileError(f"[{table}] varies no parameter. Add at least one of "
                               f"{', '.join(PARAMETERS)}.")


def _resolve_all(base: Problem, names: list[str],
                 rows: Iterable[Sequence[float]]) -> tuple[Case, ...]:
    """Cases from the varied values (one sequence per case, in the order of ``names``); the
    base problem fills every parameter not varied."""
    r, iv = base.robot, base.interval
    fixed = {"M": r.M, "g": r.g, "l": r.l, "J1": r.J1, "J2": r.J2,
             "K_min": iv.K_min, "K_max": iv.K_max}
    imp = getattr(base, "implementation", None)
    base_period = imp.period if imp is not None else math.nan
    base_delay = imp.delay if imp is not None else 0.0
    if math.isnan(base_period) and "delay" in names and "period" not in names:
        raise ProblemFileError(
            "a study that varies delay needs a period: vary period too, or give the base "
            "problem an [implementation] table with period = ... (s)."
        )
    at = {n: i for i, n in enumerate(names)}
    direct = [(key, at[key]) for key in (*_ROBOT_KEYS, "K_min", "K_max") if key in at]
    ic, iw = at.get("K_centre"), at.get("K_width")
    centre0, width0 = 0.5 * (iv.K_min + iv.K_max), iv.K_max - iv.K_min
    ip, idl = at.get("period"), at.get("delay")
    ita, its = at.get("ta"), at.get("ts")
    ta0, ts0 = (_base_lag(getattr(base, LAGS[n])) for n in ("ta", "ts"))
    cases = []
    for index, vals in enumerate(rows):
        d = dict(fixed)
        for key, k in direct:
            d[key] = float(vals[k])
        if ic is not None or iw is not None:
            c = float(vals[ic]) if ic is not None else centre0
            w = float(vals[iw]) if iw is not None else width0
            d["K_min"], d["K_max"] = c - 0.5 * w, c + 0.5 * w
        period = float(vals[ip]) if ip is not None else base_period
        delay = float(vals[idl]) if idl is not None else base_delay
        if math.isnan(period):
            delay = math.nan
        ta = float(vals[ita]) if ita is not None else ta0
        ts = float(vals[its]) if its is not None else ts0
        cases.append(Case(index, d["M"], d["g"], d["l"], d["J1"], d["J2"], d["K_min"],
                          d["K_max"], period, delay, ta, ts))
    return tuple(cases)


def _base_lag(lag: Lag | None) -> float:
    """A case's time constant where the study does not vary it: the base problem's one value,
    or NaN (no lag, or an interval the case keeps)."""
    return lag.time_constant_min if lag is not None and lag.fixed else math.nan


def grid_cases(base: Problem, axes: tuple[GridAxis, ...]) -> tuple[Case, ...]:
    """Cartesian product of the axes, the last axis varying fastest.

    Parameters
    ----------
    base : Problem
        Base problem whose values fill every parameter the grid does not vary.
    axes : tuple of GridAxis
        The varied parameters and their values.

    Returns
    -------
    tuple of Case
        ``prod(len(axis.values))`` cases, indexed in product order.
    """
    names = [a.name for a in axes]
    _check_varied(names, "grid")
    if len(set(names)) != len(names):
        raise ProblemFileError("[grid] names a parameter twice.")
    n = math.prod(len(a.values) for a in axes)
    if n > _MAX_CASES:
        raise ProblemFileError(
            f"[grid] has {' x '.join(str(len(a.values)) for a in axes)} = {n} cases; a study "
            f"has at most {_MAX_CASES}. Use fewer values, or split the study."
        )
    return _resolve_all(base, names, itertools.product(*(a.values for a in axes)))


def monte_carlo_cases(base: Problem, distributions: tuple[Distribution, ...], *, samples: int,
                      seed: int) -> tuple[Case, ...]:
    """Draw ``samples`` cases.

    Parameters
    ----------
    base : Problem
        Base problem whose values fill every parameter not drawn.
    distributions : tuple of Distribution
        The drawn parameters.
    samples : int
        Number of cases, >= 1.
    seed : int
        Seed, >= 0. The same seed gives the same cases.

    Returns
    -------
    tuple of Case
        The cases, indexed 0..samples-1.

    Raises
    ------
    ParameterError
        If a drawn value is not positive (``K_width``: negative); truncate the distribution.
    """
    names = [d.name for d in distributions]
    _check_varied(names, "monte_carlo")
    if len(set(names)) != len(names):
        raise ProblemFileError("[monte_carlo] names a parameter twice.")
    draws = {d.name: d.sample(seed, samples) for d in distributions}
    for name, x in draws.items():
        if name in LAGS:
            bad = np.flatnonzero(~((x >= MIN_TIME_CONSTANT) & (x <= MAX_TIME_CONSTANT)))
            valid = f"time constant in [{MIN_TIME_CONSTANT:g}, {MAX_TIME_CONSTANT:g}] s"
        else:
            bad = np.flatnonzero(x < 0.0 if name in ("K_width", "delay") else x <= 0.0)
            valid = f"{name} ({_UNITS[name]})"
        if bad.size:
            raise ParameterError(
                f"[monte_carlo] {name}: case {int(bad[0])} drew {float(x[bad[0]])!r}, which is "
                f"not a valid {valid}; {bad.size} of {samples} draws are. "
                "Truncate the distribution with low = ... (and high = ...)."
            )
    return _resolve_all(base, names, zip(*(draws[n].tolist() for n in names), strict=True))


def _table(data: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    t = data[key]
    if not isinstance(t, dict):
        raise ProblemFileError(f"{where}: [{key}] must be a table, got {t!r}.")
    return t


def _read_toml(path: Path, what: str) -> dict[str, Any]:
    from synth.problem.reading import load_toml

    return load_toml(path, what=what)  # regular files of at most 1 MiB, bounded nesting


def _base_problem(data: dict[str, Any], where: str, root: Path) -> Problem:
    merged: dict[str, Any] = {}
    if "base" in data:
        ref = data["base"]
        if not isinstance(ref, str):
            raise ProblemFileError(f"{where}: base must be a path to a problem file, got {ref!r}.")
        path = (root / ref) if not Path(ref).is_absolute() else Path(ref)
        merged = _read_toml(path, "base problem file")
        where_base = f"{where} (base {path})"
    else:
        where_base = where
    for key in _PROBLEM_TABLES:
        if key in data:
            inline = _table(data, key, where)
            sub = merged.get(key, {})
            merged[key] = {**(sub if isinstance(sub, dict) else {}), **inline}
    if "robot" not in merged or "stiffness" not in merged:
        raise ProblemFileError(
            f"{where}: no base problem. Give base = \"problem.toml\" (relative to the study "
            "file), or inline [robot] and [stiffness] tables."
        )
    merged["name"] = str(data.get("name", "study"))
    return problem_from_dict(merged, where=where_base)


def _check_box(base: Problem, varied: tuple[str, ...], where: str) -> None:
    """A study may not vary a parameter the base problem's box already makes uncertain."""
    box = base.uncertainty
    if box is None:
        return
    both = [n for n in varied if n in box.uncertain]
    if both:
        raise ProblemFileError(
            f"{where}: the study varies {both[0]}, which the base problem's [uncertainty] box "
            f"already gives as an interval {list(box.range(both[0]))!r}. Vary it in one place: "
            f"drop it from the study, or give {both[0]} a fixed value in [robot]."
        )
    gravity = ("M", "g", "l")
    via = [n for n in box.uncertain if n in gravity]
    if via:
        both = [n for n in varied if n in gravity]
        if both:
            raise ProblemFileError(
                f"{where}: the study varies {both[0]}, but the base problem's [uncertainty] "
                f"box makes Mgl = M g l uncertain (through {', '.join(via)}: Mgl in "
                f"{list(box.Mgl)!r} N m/rad), and {both[0]} enters the loop only through Mgl. "
                f"Vary it in one place: drop {both[0]} from the study, or fix "
                f"{', '.join(via)} in [robot]."
            )


def _check_lag_tables(base: Problem, varied: tuple[str, ...], where: str) -> None:
    """A study may not vary a time constant the base problem gives as an interval."""
    for name in varied:
        lag = getattr(base, LAGS[name]) if name in LAGS else None
        if lag is not None and not lag.fixed:
            raise ProblemFileError(
                f"{where}: the study varies {name}, which the base problem's [{LAGS[name]}] "
                f"table gives as an interval {list(lag.range)!r} s. Vary it in one place: drop "
                f"{name} from the study, or give [{LAGS[name]}] time_constant one value.")


def _check_runnable(spec: StudySpec, where: str) -> None:
    """Refuse a synthesize study whose cases no synthesis method can run (the tables of its
    cases, say a lag with a sampled-data implementation), before any case runs."""
    if spec.mode != "synthesize":
        return  # evaluate: synth.analyze refuses such a case, recorded as invalid
    case = spec.cases[0]
    b = spec.base
    try:  # the case's tables on the base robot and interval (its numbers may be infeasible)
        probe = case_problem(b, (case.index, *(getattr(b.robot, k) for k in _ROBOT_KEYS),
                                 b.interval.K_min, b.interval.K_max, *case.as_tuple()[8:]))
    except ParameterError:
        return  # a bad delay or time constant: the runner records the case with its reason
    from synth.synthesis.methods import select_method

    try:
        select_method(probe)
    except ParameterError as exc:
        text = str(exc).replace(f"{probe.name!r}", "the study's cases", 1)
        raise ProblemFileError(f"{where}: {text}") from None


def case_problem(base: Problem, case: tuple[Any, ...]) -> Problem:
    """The problem of one case: the base problem with the case's robot and interval.

    Every optional table of the base problem is kept (a study never drops one). With an
    ``[uncertainty]`` box, the case's values replace the box's fixed parameters; the study file
    reader refuses varying a parameter the box makes uncertain. A time constant ``ta`` or
    ``ts`` sets the case's ``[actuator]`` or ``[sensor]`` table to a lag of that one value.

    Parameters
    ----------
    base : Problem
        The study's base problem.
    case : tuple
        ``(index, M, g, l, J1, J2, K_min, K_max, period, delay, ta, ts)``
        (:meth:`Case.as_tuple`; a NaN period means a continuous-time controller, a NaN time
        constant the base problem's lag table as it is). The older form without ``ta, ts`` is
        accepted (:func:`case_inputs`).

    Returns
    -------
    Problem
        Named ``"case INDEX"``.

    Raises
    ------
    ParameterError
        For a robot or interval the case cannot have (e.g. ``K_min <= Mgl``, as
        :class:`~synth.errors.InfeasibleIntervalError`).
    """
    from synth.problem.implementation import Implementation

    index, *robot_values, K_min, K_max, period, delay, ta, ts = case_inputs(case)
    values = dict(zip(_ROBOT_KEYS, robot_values, strict=True))
    implementation = None
    if not math.isnan(period):
        implementation = (Implementation(period=period, delay=delay) if base.implementation is None
                          else replace(base.implementation, period=period, delay=delay))
    lags = {LAGS[name]: Lag(float(x), table=LAGS[name])
            for name, x in (("ta", ta), ("ts", ts)) if not math.isnan(x)}
    box = base.uncertainty
    if box is not None:
        values = {n: (getattr(base.robot, n) if n in box.uncertain else v)
                  for n, v in values.items()}
        box = replace(box, **{n: (v, v) for n, v in values.items() if n not in box.uncertain})
    return replace(base, robot=Robot(**values), interval=StiffnessInterval(K_min, K_max),
                   uncertainty=box, implementation=implementation, name=f"case {index}",
                   **lags)


def _gains(data: dict[str, Any], mode: str, where: str) -> Gains | None:
    if mode == "synthesize":
        if "gains" in data:
            raise ProblemFileError(
                f"{where}: [gains] is only used with mode = \"evaluate\"; synthesize chooses "
                "the gains. Remove [gains] or set mode = \"evaluate\"."
            )
        return None
    if "gains" not in data:
        raise ProblemFileError(f"{where}: mode = \"evaluate\" needs a [gains] table with f1, f2, "
                               "k.")
    t = _table(data, "gains", where)
    unknown = sorted(set(t) - {"f1", "f2", "k"})
    if unknown:
        raise ProblemFileError(f"{where}: unknown key {unknown[0]!r} in [gains]. Allowed: "
                               "f1, f2, k.")
    for key in ("f1", "f2", "k"):
        if key not in t:
            raise ProblemFileError(f"{where}: missing key {key!r} in [gains].")
    return Gains(f1=_real("f1", t["f1"], where=f"{where} [gains]"),
                 f2=_real("f2", t["f2"], where=f"{where} [gains]"),
                 k=_real("k", t["k"], where=f"{where} [gains]"))


def _run_options(data: dict[str, Any], where: str) -> float | None:
    """The ``[run]`` table: ``case_timeout`` (s)."""
    if "run" not in data:
        return None
    t = _table(data, "run", where)
    unknown = sorted(set(t) - set(RUN_OPTIONS))
    if unknown:
        raise ProblemFileError(f"{where}: unknown key {unknown[0]!r} in [run]. Allowed: "
                               f"{', '.join(RUN_OPTIONS)}.")
    return check_case_timeout(t.get("case_timeout"), where=f"{where} [run] case_timeout")


def _check_cases(cases: tuple[Case, ...], where: str) -> None:
    seen: set[tuple[float, ...]] = set()
    for c in cases:
        key = (c.M, c.g, c.l, c.J1, c.J2)
        if key in seen:
            continue
        try:
            Robot(*key)
        except ParameterError as exc:
            raise ParameterError(f"{where}: case {c.index}: {exc}") from None
        seen.add(key)


def study_from_dict(data: dict[str, Any], *, where: str = "study",
                    root: str | Path = ".") -> StudySpec:
    """Build a :class:`StudySpec` from the parsed contents of a study file.

    Parameters
    ----------
    data : dict
        Parsed TOML (see the module docstring for the layout).
    where : str, optional
        Source named in error messages.
    root : str or pathlib.Path, optional
        Directory that a relative ``base`` path is resolved against (the study file's folder).

    Returns
    -------
    StudySpec
        The validated study with all its cases.

    Raises
    ------
    ProblemFileError
        For an unknown, missing or mistyped key, an unknown parameter or distribution, or an
        empty range.
    ParameterError
        For a value out of range (for example a negative mass or width).
    """
    from synth.problem.tables import check_keys

    check_keys(data, _TOP_KEYS, table_name="", where=where)
    mode = data.get("mode", "synthesize")
    if mode not in MODES:
        raise ProblemFileError(f"{where}: mode must be one of {', '.join(MODES)}, got {mode!r}.")
    allow_limited = data.get("allow_limited", False)
    if not isinstance(allow_limited, bool):
        raise ProblemFileError(f"{where}: allow_limited must be true or false.")
    name = _check_text(where, "name",
                       data.get("name", Path(where).stem if where != "study" else "study"),
                       one_line=True)
    description = _check_text(where, "description", data.get("description", ""),
                              one_line=False)
    case_timeout = _run_options(data, where)
    has_grid, has_mc = "grid" in data, "monte_carlo" in data
    if has_grid == has_mc:
        raise ProblemFileError(
            f"{where}: give exactly one of [grid] or [monte_carlo] "
            f"({'both' if has_grid else 'neither'} found)."
        )
    gains = _gains(data, mode, where)
    # Parse the variation before touching the base file, so typos are reported first.
    if has_grid:
        grid = _table(data, "grid", where)
        axes = tuple(_axis(k, v) for k, v in grid.items())
        _check_varied([a.name for a in axes], "grid")
        base = _base_problem(data, where, Path(root))
        _check_box(base, tuple(a.name for a in axes), where)
        _check_lag_tables(base, tuple(a.name for a in axes), where)
        cases = grid_cases(base, axes)
        varied, seed, method = tuple(a.name for a in axes), None, "grid"
    else:
        mc = dict(_table(data, "monte_carlo", where))
        samples, seed = mc.pop("samples", None), mc.pop("seed", None)
        for key, val in (("samples", samples), ("seed", seed)):
            if isinstance(val, bool) or not isinstance(val, int):
                raise ProblemFileError(
                    f"{where}: [monte_carlo] needs an integer {key} (got {val!r})."
                )
        if samples < 1 or samples > _MAX_CASES:
            raise ProblemFileError(f"{where}: [monte_carlo] samples must be in [1, "
                                   f"{_MAX_CASES}], got {samples}.")
        if not 0 <= seed < _MAX_SEED:
            raise ProblemFileError(f"{where}: [monte_carlo] seed must be in [0, 2**128), got "
                                   f"{seed if seed.bit_length() < 200 else 'a huge number'}.")
        dists = []
        for key, val in mc.items():
            _check_name(key, "monte_carlo")
            if not isinstance(val, dict) or "distribution" not in val:
                raise ProblemFileError(
                    f"{where}: [monte_carlo] {key} must be a table with a distribution, for "
                    f"example {key} = {{ distribution = \"uniform\", low = 1.0, high = 2.0 }}."
                )
            args = {k: v for k, v in val.items() if k != "distribution"}
            dists.append(Distribution(key, str(val["distribution"]), tuple(args.items())))
        _check_varied([d.name for d in dists], "monte_carlo")
        base = _base_problem(data, where, Path(root))
        _check_box(base, tuple(d.name for d in dists), where)
        _check_lag_tables(base, tuple(d.name for d in dists), where)
        cases = monte_carlo_cases(base, tuple(dists), samples=samples, seed=seed)
        varied, method = tuple(d.name for d in dists), "monte_carlo"
    _check_cases(cases, where)
    spec = StudySpec(name=name, mode=mode, base=base, method=method, varied=varied,
                     cases=cases, gains=gains, seed=seed, allow_limited=allow_limited,
                     description=description, source=where, case_timeout=case_timeout)
    _check_runnable(spec, where)
    return spec


def load_study(path: str | Path) -> StudySpec:
    """Read and validate a study file (TOML), generating all its cases.

    Parameters
    ----------
    path : str or pathlib.Path
        The study file. A relative ``base`` inside it is resolved against its folder.

    Returns
    -------
    StudySpec
        The validated study.

    Raises
    ------
    ProblemFileError
        If the file or its base problem is missing, not TOML, or has a wrong key or shape.
    ParameterError
        If a value is out of range.
    """
    p = Path(path)
    data = _read_toml(p, "study file")
    return study_from_dict(data, where=str(p), root=p.parent)
