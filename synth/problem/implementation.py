"""The ``[implementation]`` table: how the controller runs on the robot.

A digital controller samples the output ``y = tau + f1 theta + f2 theta_dot`` every ``period``
seconds and applies ``u = -k y`` through a zero-order hold, ``delay`` seconds after the sample
(the computation delay, ``0 <= delay <= period``)::

    [implementation]
    period = 0.005   # s
    delay = 0.005    # s, optional (default 0)
    hold = "zoh"     # optional; the only hold supported

The exact sampled-data loop is :mod:`synth.model.sampled`; its certificate over the stiffness
interval is :mod:`synth.analysis.sampled_certificate`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from synth.errors import ParameterError, ProblemFileError
from synth.model.parameters import ParameterSpec, as_real
from synth.problem.tables import check_keys, short_repr

__all__ = ["HOLDS", "IMPLEMENTATION_KEYS", "PERIOD", "Implementation", "check_period"]

HOLDS = ("zoh",)
"""Supported holds: the zero-order hold only."""

IMPLEMENTATION_KEYS: tuple[str, ...] = ("period", "delay", "hold")
"""Keys of the ``[implementation]`` table."""

PERIOD = ParameterSpec("period", "s", "control period", 1e-6, 1.0)
"""Supported control periods: 1 us (1 MHz) to 1 s (1 Hz). A balance controller runs at 100 Hz
to a few kHz; a period given in ms instead of s (``period = 5``) is refused with a hint."""

_KEYS = IMPLEMENTATION_KEYS


def check_period(period: float) -> float:
    """Hold a control period of a problem to the supported range :data:`PERIOD`.

    Parameters
    ----------
    period : float
        Control period, s.

    Returns
    -------
    float
        ``period``.

    Raises
    ------
    ParameterError
        Outside [1e-6, 1] s; a period that looks like milliseconds typed as seconds gets a
        hint.
    """
    T = as_real("period", period)
    if not PERIOD.lower <= T <= PERIOD.upper:
        hint = (f" Periods are in seconds: did you mean {T:g} ms (period = {T * 1e-3:g})?"
                if 1.0 < T <= 1000.0 else "")
        raise ParameterError(
            f"the control period must be positive, in {PERIOD.range_text}, got period = {T!r}. "
            "Give the sampling period of the controller, for example period = 0.005 for "
            "200 Hz." + hint
        )
    return T


@dataclass(frozen=True, slots=True)
class Implementation:
    """Sampled-data implementation of the controller.

    Parameters
    ----------
    period : float
        Control period T, s; positive (a problem's period lies in [1e-6, 1], :data:`PERIOD`;
        the certificates use others, such as the largest stable period).
    delay : float, optional
        Computation delay from the sample to the application of the new input, s;
        ``0 <= delay <= period`` (default 0).
    hold : str, optional
        The hold between updates; only ``"zoh"`` (zero-order hold).
    """

    period: float
    delay: float = 0.0
    hold: str = "zoh"

    def __post_init__(self) -> None:
        T = as_real("period", self.period)
        if not T > 0.0:
            raise ParameterError(
                f"the control period must be positive (s), got period = {T!r}. Give the "
                "sampling period of the controller, for example period = 0.005 for 200 Hz."
            )
        d = as_real("delay", self.delay)
        if not 0.0 <= d <= T:
            raise ParameterError(
                f"the computation delay must lie in [0, period] = [0, {T!r}] s, got "
                f"delay = {d!r}. A delay longer than one period is not supported."
            )
        if not isinstance(self.hold, str) or self.hold not in HOLDS:
            raise ParameterError(
                f"hold must be one of {', '.join(map(repr, HOLDS))}, got {short_repr(self.hold)}."
            )
        object.__setattr__(self, "period", T)
        object.__setattr__(self, "delay", d)

    @property
    def delay_ratio(self) -> float:
        """``delay / period``, in [0, 1]."""
        return self.delay / self.period

    def at_period(self, period: float) -> Implementation:
        """The same hold and delay ratio at another period.

        Parameters
        ----------
        period : float
            New control period, s.

        Returns
        -------
        Implementation
            ``delay = delay_ratio * period`` (clipped to the period against rounding).
        """
        T = as_real("period", period)
        return Implementation(period=T, delay=min(self.delay_ratio * T, T), hold=self.hold)

    @classmethod
    def from_table(cls, table: dict[str, Any], *, where: str) -> Implementation:
        """Read the ``[implementation]`` table of a problem file.

        Parameters
        ----------
        table : dict
            The parsed table: ``period`` (required), ``delay``, ``hold``.
        where : str
            Source named in error messages (file name).

        Returns
        -------
        Implementation
            The validated implementation.

        Raises
        ------
        ProblemFileError
            For a table of the wrong shape, an unknown or a missing key.
        ParameterError
            For values out of range.
        """
        if not isinstance(table, dict):
            raise ProblemFileError(
                f"{where}: [implementation] must be a table, got {short_repr(table)}."
            )
        check_keys(table, _KEYS, table_name="implementation", where=where)
        if "period" not in table:
            raise ProblemFileError(
                f"{where}: missing key 'period' in [implementation]. Add the control period "
                "in seconds, for example period = 0.005."
            )
        place = f"{where} [implementation]"
        period = as_real("period", table["period"], where=place)
        try:
            check_period(period)
        except ParameterError as exc:
            raise ParameterError(f"{place}: {exc}") from None
        delay = as_real("delay", table.get("delay", 0.0), where=place)
        hold = table.get("hold", "zoh")
        try:
            return cls(period=period, delay=delay, hold=hold)
        except ParameterError as exc:
            raise ParameterError(f"{place}: {exc}") from None

    def describe(self) -> str:
        """One line for reports: period and delay in ms and the hold.

        Returns
        -------
        str
            For example ``"T = 5 ms, delay = 5 ms, zoh"``.
        """
        return (f"T = {self.period * 1e3:.6g} ms, delay = {self.delay * 1e3:.6g} ms, "
                f"{self.hold}")
