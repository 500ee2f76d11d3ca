"""The sole's extent: the optional ``[foot]`` table of a problem file.

::

    [foot]
    heel = 0.05   # m, from the ankle back to the heel edge
    toe = 0.15    # m, from the ankle forward to the toe edge

The ZMP ``p = -tau/(M g)`` is measured from the ankle, positive in the direction of positive
``theta`` ("front", towards the toe). It stays inside the sole while ``-heel <= p <= toe``.
With a ``[foot]`` table, :func:`synth.analysis.time_response.foot_limits` finds the largest
push and tilt that keep it there for every stiffness of the interval (docs/time_response.md).

This module imports nothing heavy, so problem files can be read without numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from synth.errors import ParameterError, ProblemFileError
from synth.model.parameters import as_real
from synth.problem.tables import check_keys, short_repr

__all__ = ["FOOT_KEYS", "MAX_EDGE", "MIN_EDGE", "Foot"]

FOOT_KEYS: tuple[str, ...] = ("heel", "toe")
"""Keys of the ``[foot]`` table (both required)."""

MAX_EDGE = 5.0
"""Largest accepted distance from the ankle to a sole edge, m (a larger one is a unit slip)."""

MIN_EDGE = 1e-3
"""Smallest accepted distance from the ankle to a sole edge, m (1 mm). The largest push is
proportional to it; below 1 mm it is lost in the tolerances of the time responses."""


@dataclass(frozen=True, slots=True)
class Foot:
    """Extent of the sole about the ankle.

    Parameters
    ----------
    heel : float
        Distance from the ankle back to the heel edge, m; in [0.001, 5].
    toe : float
        Distance from the ankle forward to the toe edge, m; in [0.001, 5].
    """

    heel: float
    toe: float

    def __post_init__(self) -> None:
        for name in FOOT_KEYS:
            x = as_real(name, getattr(self, name), where="[foot]")
            if not MIN_EDGE <= x <= MAX_EDGE:
                raise ParameterError(
                    f"[foot] {name} must be a distance in [{MIN_EDGE:g}, {MAX_EDGE:g}] m from "
                    "the ankle to "
                    f"the sole's {'back' if name == 'heel' else 'front'} edge, got {x!r}. "
                    "Give it in metres, for example heel = 0.05."
                )
            object.__setattr__(self, name, x)

    @property
    def length(self) -> float:
        """Sole length heel + toe, m."""
        return self.heel + self.toe

    def contains(self, zmp: float) -> bool:
        """Whether a ZMP position lies on the sole, edges included.

        Parameters
        ----------
        zmp : float
            ZMP position from the ankle, m, positive towards the toe.

        Returns
        -------
        bool
            True iff ``-heel <= zmp <= toe``.
        """
        return -self.heel <= zmp <= self.toe

    @classmethod
    def from_table(cls, table: dict[str, Any], *, where: str = "problem") -> Foot:
        """Read a ``[foot]`` table.

        Parameters
        ----------
        table : dict
            ``heel`` and ``toe``, m.
        where : str, optional
            Source named in error messages.

        Returns
        -------
        Foot
            The validated foot.

        Raises
        ------
        ProblemFileError
            If the table is not a table, or has an unknown or a missing key.
        ParameterError
            If a value is not a number in [0.001, 5] m.
        """
        if not isinstance(table, dict):
            raise ProblemFileError(f"{where}: [foot] must be a table, got {short_repr(table)}.")
        check_keys(table, FOOT_KEYS, table_name="foot", where=where,
                   hint="(m, from the ankle to the back and front edges)")
        for key in FOOT_KEYS:
            if key not in table:
                raise ProblemFileError(
                    f"{where}: missing key {key!r} in [foot]. Give both edges, for example "
                    "heel = 0.05 and toe = 0.15 (m from the ankle)."
                )
        try:
            return cls(heel=table["heel"], toe=table["toe"])
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from None
