"""Solver status as a closed set with named groups (the cvxpy habit).

IPOPT's return strings are read into one of four outcomes: ``SOLVED``, ``ACCEPTABLE``, ``LIMITED``
(an iteration or time limit stopped it) and ``FAILED``. The groups :data:`CONVERGED` and
:data:`USABLE` say which outcomes a caller may rely on.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["CONVERGED", "USABLE", "SolverStats", "SolverStatus", "from_ipopt"]


class SolverStatus(enum.Enum):
    """Outcome of one nonlinear solve."""

    SOLVED = "solved"
    ACCEPTABLE = "acceptable"
    LIMITED = "limited"
    FAILED = "failed"

    @property
    def converged(self) -> bool:
        """Whether the solver met its optimality tolerances (strict or acceptable)."""
        return self in CONVERGED


CONVERGED = frozenset({SolverStatus.SOLVED, SolverStatus.ACCEPTABLE})
"""Statuses where IPOPT met its (strict or acceptable) tolerances."""

USABLE = frozenset({SolverStatus.SOLVED, SolverStatus.ACCEPTABLE, SolverStatus.LIMITED})
"""Statuses whose iterate is worth certifying. A LIMITED iterate is never called converged."""

_IPOPT = {
    "Solve_Succeeded": SolverStatus.SOLVED,
    "Solved_To_Acceptable_Level": SolverStatus.ACCEPTABLE,
    "Feasible_Point_Found": SolverStatus.ACCEPTABLE,
    "Maximum_Iterations_Exceeded": SolverStatus.LIMITED,
    "Maximum_CpuTime_Exceeded": SolverStatus.LIMITED,
    "Maximum_WallTime_Exceeded": SolverStatus.LIMITED,
}


def from_ipopt(return_status: str) -> SolverStatus:
    """Map an IPOPT ``return_status`` string to a :class:`SolverStatus`.

    Parameters
    ----------
    return_status : str
        The string CasADi reports in ``solver.stats()["return_status"]``.

    Returns
    -------
    SolverStatus
        ``FAILED`` for every string not known to mean success or a limit.
    """
    return _IPOPT.get(return_status, SolverStatus.FAILED)


@dataclass(frozen=True, slots=True)
class SolverStats:
    """What the numerical solvers did to produce a result: one type for every method.

    Parameters
    ----------
    status : SolverStatus
        Outcome of the solve that produced the result.
    return_status : str, optional
        The solver's own return string for that solve (IPOPT's, or a conic solver's).
    solves : int, optional
        Solves run in total (NLP or conic).
    iterations : int, optional
        Solver iterations in total (0 where a solver does not report them).
    wall_time : float, optional
        Wall-clock time of the whole method, s.
    """

    status: SolverStatus
    return_status: str = ""
    solves: int = 0
    iterations: int = 0
    wall_time: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.status, SolverStatus):
            raise TypeError(f"SolverStats.status must be a SolverStatus, got {self.status!r}.")

    @property
    def converged(self) -> bool:
        """Whether the producing solve met its tolerances (strict or acceptable)."""
        return self.status in CONVERGED
