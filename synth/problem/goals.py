"""Design goals beyond the decay rate: the optional ``[goals]`` table of a problem file.

::

    [goals]
    gain_tolerance = 0.01    # each of f1, f2, k may be off by +-1 %, independently
    min_damping = 0.5        # every closed-loop root has damping ratio >= 0.5
    max_frequency = 40.0     # every closed-loop root has |s| <= 40 rad/s
    objective = "decay"      # or "tolerance" (then min_decay, and no gain_tolerance)
    min_decay = 1.5          # 1/s: a floor on the decay rate (the target of "tolerance")

Every certified number of a problem with ``gain_tolerance`` holds for every gain in the box
``f1 (1 +- t) x f2 (1 +- t) x k (1 +- t)`` and every K in the stiffness interval.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from synth.errors import ParameterError, ProblemFileError
from synth.model.parameters import as_real
from synth.problem.tables import check_keys, short_repr

__all__ = ["GOAL_RANGES", "OBJECTIVES", "Goals"]

OBJECTIVES = ("decay", "tolerance")
"""Objectives a ``[goals]`` table may name."""

_MAX_TOLERANCE = 0.5
_MIN_GOAL = 1e-9  # smaller tolerances and damping ratios are lost in rounding

GOAL_RANGES: dict[str, tuple[float, float]] = {
    "max_frequency": (1e-6, 1e12),
    "min_decay": (1e-9, 1e12),
}
"""Supported ranges of the goals measured in 1/s and rad/s (ends included); gain_tolerance is in
[1e-9, 0.5] and min_damping in [1e-9, 1). A min_decay is also at most w(K_min) (checked by
:class:`~synth.problem.problem.Problem`)."""


def _number(name: str, value: object, where: str) -> float:
    place = f"{where}: " if where else ""
    try:
        return as_real(f"goal {name}", value)
    except ParameterError as exc:
        raise ParameterError(f"{place}{exc}") from None


def _within(name: str, x: float) -> bool:
    lo, hi = GOAL_RANGES[name]
    return lo <= x <= hi


@dataclass(frozen=True, slots=True)
class Goals:
    """Design goals of a problem (the ``[goals]`` table). Unset goals are None.

    Parameters
    ----------
    gain_tolerance : float or None, optional
        Relative error t in [1e-9, 0.5] that each of f1, f2 and k may carry independently; every
        certified number then holds over the gain box ``g (1 +- t)``.
    min_damping : float or None, optional
        Smallest damping ratio in [1e-9, 1) allowed for any closed-loop root.
    max_frequency : float or None, optional
        Largest modulus |s| of any closed-loop root, rad/s, in [1e-6, 1e12].
    objective : str, optional
        ``"decay"`` (default): maximise the certified worst-case decay rate subject to the
        goals. ``"tolerance"``: maximise the certified gain tolerance subject to
        ``decay >= min_decay`` and the other goals.
    min_decay : float or None, optional
        Smallest worst-case decay rate allowed, 1/s, in [1e-9, 1e12]. Required by
        ``"tolerance"``.
    """

    gain_tolerance: float | None = None
    min_damping: float | None = None
    max_frequency: float | None = None
    objective: str = "decay"
    min_decay: float | None = None

    def __post_init__(self) -> None:
        self._validate("")

    def _validate(self, where: str) -> None:
        place = f"{where}: " if where else ""
        checks = (
            ("gain_tolerance", lambda x: _MIN_GOAL <= x <= _MAX_TOLERANCE,
             f"in (0, {_MAX_TOLERANCE}] (a relative error: 0.01 is +-1 %), at least 1e-9"),
            ("min_damping", lambda x: _MIN_GOAL <= x < 1.0,
             "in (0, 1) (a damping ratio), at least 1e-9"),
            ("max_frequency", lambda x: _within("max_frequency", x), "> 0 rad/s, in [1e-6, 1e12]"),
            ("min_decay", lambda x: _within("min_decay", x), "> 0 1/s, in [1e-9, 1e12]"),
        )
        for name, ok, text in checks:
            v = getattr(self, name)
            if v is None:
                continue
            x = _number(name, v, where)
            if not ok(x):
                raise ParameterError(f"{place}goal {name} must be {text}, got {x!r}.")
            object.__setattr__(self, name, x)
        if self.objective not in OBJECTIVES:
            raise ParameterError(
                f"{place}goal objective must be one of {', '.join(map(repr, OBJECTIVES))}, "
                f"got {short_repr(self.objective)}."
            )
        if self.objective == "tolerance":
            if self.min_decay is None:
                raise ParameterError(
                    f"{place}objective = \"tolerance\" needs min_decay > 0 (1/s): the decay "
                    "rate the largest gain tolerance must keep. Add, for example, "
                    "min_decay = 1.5."
                )
            if self.gain_tolerance is not None:
                raise ParameterError(
                    f"{place}objective = \"tolerance\" computes the gain tolerance; remove "
                    f"gain_tolerance = {self.gain_tolerance!r}, or use objective = \"decay\"."
                )

    @classmethod
    def from_table(cls, table: dict[str, Any], *, where: str) -> Goals:
        """Read a ``[goals]`` table.

        Parameters
        ----------
        table : dict
            The parsed table.
        where : str
            Source named in error messages (a file name).

        Returns
        -------
        Goals
            The validated goals.

        Raises
        ------
        ProblemFileError
            For a table that is not a table, or an unknown key.
        ParameterError
            For a value out of range.
        """
        if not isinstance(table, dict):
            raise ProblemFileError(f"{where}: [goals] must be a table, got {short_repr(table)}.")
        check_keys(table, tuple(f.name for f in fields(cls)), table_name="goals", where=where)
        objective = table.get("objective", "decay")
        if not isinstance(objective, str):
            raise ParameterError(
                f"{where}: goal objective must be a string (\"decay\" or \"tolerance\"), got "
                f"{short_repr(objective)}."
            )
        values = {}
        for name in ("gain_tolerance", "min_damping", "max_frequency", "min_decay"):
            if name in table:
                values[name] = _number(name, table[name], where)
        goals = object.__new__(cls)
        for f in fields(cls):
            object.__setattr__(goals, f.name, values.get(f.name, f.default))
        object.__setattr__(goals, "objective", objective)
        goals._validate(where)
        return goals

    @property
    def tolerance(self) -> float:
        """The gain tolerance the certificates use: ``gain_tolerance`` or 0."""
        return 0.0 if self.gain_tolerance is None else self.gain_tolerance
