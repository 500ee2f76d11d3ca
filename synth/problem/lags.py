"""The ``[actuator]`` and ``[sensor]`` tables: first-order lags of the loop that runs.

The seed paper assumes the body acceleration follows its command at once and the ankle torque
is measured without filtering. Real stabilizers do neither::

    [actuator]              # ta u_dot = u_cmd - u: the actual body acceleration u lags its command
    time_constant = 0.02    # s; or an interval [0.01, 0.03]

    [sensor]                # ts tau_m_dot = tau - tau_m: the measured torque is low-passed
    time_constant = 0.01    # s; or an interval

Each adds one state to the loop (:class:`synth.model.loop.CompliantSole`, orders 5 and 6). An
interval is a range the certificates cover entirely, like ``[uncertainty]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from synth.errors import ParameterError, ProblemFileError
from synth.model.loop import ACTUATOR_LAG, SENSOR_LAG
from synth.model.parameters import ParameterSpec, as_real
from synth.problem.tables import check_keys

__all__ = ["LAG_TABLES", "MAX_TIME_CONSTANT", "MIN_TIME_CONSTANT", "Lag"]

MAX_TIME_CONSTANT = 1.0
"""Largest time constant accepted, s. Balance controllers run at 100 Hz-1 kHz; a lag of a
second is a unit slip (milliseconds typed as seconds) far more often than a real actuator."""

MIN_TIME_CONSTANT = 1e-6
"""Smallest time constant accepted, s: below a microsecond the lag does not exist for this
loop (remove the table)."""

LAG_TABLES: dict[str, ParameterSpec] = {"actuator": ACTUATOR_LAG, "sensor": SENSOR_LAG}
"""The lag tables and the loop parameter each sets."""

_KEYS = ("time_constant",)


def _check(value: float, table: str, where: str) -> float:
    place = f"{where} [{table}] " if where else f"[{table}] "
    if value <= 0.0:
        raise ParameterError(
            f"{place}time_constant must be positive (s), got {value!r}. Remove the [{table}] "
            "table for a loop without this lag.")
    if value > MAX_TIME_CONSTANT:
        raise ParameterError(
            f"{place}time_constant = {value!r} s is longer than {MAX_TIME_CONSTANT:g} s. Time "
            f"constants are in seconds: did you mean {value / 1000:g} s ({value:g} ms)?")
    if value < MIN_TIME_CONSTANT:
        raise ParameterError(
            f"{place}time_constant = {value!r} s is below {MIN_TIME_CONSTANT:g} s, which is no "
            f"lag for this loop. Remove the [{table}] table, or give the time constant in s.")
    return value


@dataclass(frozen=True, slots=True)
class Lag:
    """A first-order lag: a time constant, or an interval of them that the proofs cover.

    Parameters
    ----------
    time_constant_min : float
        Smallest time constant, s.
    time_constant_max : float, optional
        Largest time constant, s (default: ``time_constant_min``, a known lag).
    table : str, optional
        ``"actuator"`` or ``"sensor"`` (for messages and the loop parameter).
    """

    time_constant_min: float
    time_constant_max: float | None = None
    table: str = "actuator"

    def __post_init__(self) -> None:
        if self.table not in LAG_TABLES:
            raise ParameterError(
                f"Lag.table must be one of {', '.join(LAG_TABLES)}, got {self.table!r}.")
        lo = _check(as_real("time_constant", self.time_constant_min), self.table, "")
        hi = lo if self.time_constant_max is None else _check(
            as_real("time_constant", self.time_constant_max), self.table, "")
        if lo > hi:
            raise ParameterError(
                f"[{self.table}] time_constant interval is inverted: [{lo!r}, {hi!r}] s. Give "
                f"[lo, hi] with lo <= hi, for example [{hi!r}, {lo!r}].")
        object.__setattr__(self, "time_constant_min", lo)
        object.__setattr__(self, "time_constant_max", hi)

    @property
    def parameter(self) -> str:
        """The loop parameter this lag sets (``"ta"`` or ``"ts"``)."""
        return LAG_TABLES[self.table].name

    @property
    def fixed(self) -> bool:
        """Whether the time constant is known exactly (not an interval)."""
        return self.time_constant_min == self.time_constant_max

    @property
    def range(self) -> tuple[float, float]:
        """``(min, max)`` time constant, s."""
        hi = self.time_constant_max
        return (self.time_constant_min, self.time_constant_min if hi is None else hi)

    @property
    def nominal(self) -> float:
        """The time constant for nominal views: the value, or the middle of the interval, s."""
        lo, hi = self.range
        return lo if lo == hi else 0.5 * (lo + hi)

    def describe(self) -> str:
        """One line for reports: the time constant (or interval) in ms.

        Returns
        -------
        str
            For example ``"actuator lag 20 ms"`` or ``"actuator lag 10-30 ms"``.
        """
        lo, hi = self.range
        what = "actuator lag" if self.table == "actuator" else "sensor low-pass"
        if lo == hi:
            return f"{what} {lo * 1e3:.6g} ms"
        return f"{what} {lo * 1e3:.6g}-{hi * 1e3:.6g} ms"

    @classmethod
    def from_table(cls, table: Any, *, name: str, where: str) -> Lag:
        """Read an ``[actuator]`` or ``[sensor]`` table.

        Parameters
        ----------
        table : dict
            ``time_constant``: a number or ``[min, max]``, s.
        name : str
            ``"actuator"`` or ``"sensor"``.
        where : str
            Source named in messages.

        Returns
        -------
        Lag
            The validated lag.

        Raises
        ------
        ProblemFileError
            For a table of the wrong shape, an unknown or a missing key.
        ParameterError
            For values out of range.
        """
        if not isinstance(table, dict):
            raise ProblemFileError(f"{where}: [{name}] must be a table, got {table!r}.")
        check_keys(table, _KEYS, table_name=name, where=where)
        if "time_constant" not in table:
            raise ProblemFileError(
                f"{where}: missing key 'time_constant' in [{name}]. Add the lag's time constant "
                "in seconds, for example time_constant = 0.02, or an interval [0.01, 0.03].")
        value = table["time_constant"]
        place = f"{where} [{name}]"
        if isinstance(value, list | tuple):
            if len(value) != 2:
                raise ParameterError(
                    f"{place}: time_constant must be a number or an interval [min, max] of two "
                    f"numbers (s), got {value!r}.")
            lo = as_real("time_constant[0]", value[0], where=place)
            hi = as_real("time_constant[1]", value[1], where=place)
        else:
            lo = hi = as_real("time_constant", value, where=place)
        for v in (lo, hi):
            if not math.isfinite(v):
                raise ParameterError(f"{place}: time_constant must be finite, got {v!r}.")
        try:
            _check(lo, name, where)
            _check(hi, name, where)
            return cls(lo, hi, name)
        except ParameterError as exc:
            msg = str(exc)
            raise ParameterError(msg if msg.startswith(where) else f"{place}: {msg}") from None
