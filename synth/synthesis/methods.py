"""The synthesis methods and how one is picked for a problem (the cvxpy habit: the problem
says what it needs, and a method that can honour all of it is chosen).

Each :class:`Method` names the optional problem tables it honours. :func:`select_method`
returns the first method in :data:`METHODS` that honours every table the problem states; a
problem no method can honour is refused with every method's reason. A table is never ignored.
To add a method: write its algorithm in its own module of :mod:`synth.synthesis`, returning a
:class:`~synth.synthesis.result.SynthesisResult`, and add a :class:`Method` here, before any
method that would accept the same problems less well.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from synth.errors import ParameterError
from synth.problem import Problem
from synth.problem.honour import tables_text, unhonoured
from synth.synthesis import box, goals, interval, sampled
from synth.synthesis.result import SynthesisResult

__all__ = ["METHODS", "Method", "select_method"]


@dataclass(frozen=True)
class Method:
    """A synthesis method the entry point can pick.

    Parameters
    ----------
    name : str
        The method's name (``result.method``).
    tables : frozenset of str
        Optional problem tables it honours.
    requires : frozenset of str
        Tables a problem must state for this method to apply (e.g. ``{"uncertainty"}``).
    run : callable
        ``run(problem, strict=...) -> SynthesisResult``.
    call : str
        The public function, named in messages.
    """

    name: str
    tables: frozenset[str]
    requires: frozenset[str]
    run: Callable[..., SynthesisResult]
    call: str

    def accepts(self, problem: Problem) -> str | None:
        """Why this method cannot honour ``problem``, or None if it can.

        Parameters
        ----------
        problem : Problem
            The problem.

        Returns
        -------
        str or None
            The reason, naming the tables.
        """
        missing = sorted(self.requires - set(problem.tables))
        if missing:
            return f"{self.call} needs {tables_text(missing)}"
        extra = unhonoured(problem, self.tables)
        if extra:
            return f"{self.call} cannot honour {tables_text(extra)}"
        return None


METHODS: tuple[Method, ...] = (
    Method(sampled.METHOD, sampled.TABLES, frozenset({"implementation"}),
           sampled.synthesize_sampled, "synth.synthesis.sampled.synthesize_sampled"),
    Method(box.METHOD, box.TABLES, frozenset({"uncertainty"}), box.synthesize_box,
           "synth.synthesis.box.synthesize_box"),
    Method(goals.METHOD, goals.TABLES, frozenset({"goals"}), goals.synthesize_goals,
           "synth.synthesis.goals.synthesize_goals"),
    Method(interval.METHOD, interval.TABLES, frozenset(), interval.synthesize_interval,
           "synth.synthesis.interval.synthesize_interval"),
)
"""Methods in the order they are tried."""


def select_method(problem: Problem) -> Method:
    """The first method of :data:`METHODS` that honours every table of ``problem``.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    Method
        The method to run.

    Raises
    ------
    ParameterError
        If no method honours the problem; the message gives each method's reason.
    """
    if not isinstance(problem, Problem):
        raise ParameterError(f"synthesize expects a synth.Problem, got {type(problem).__name__}.")
    reasons = []
    for method in METHODS:
        why = method.accepts(problem)
        if why is None:
            return method
        reasons.append(why)
    tables = tables_text(problem.tables) or "no optional tables"
    raise ParameterError(
        f"no synthesis method honours every table of {problem.name!r} ({tables}): "
        + "; ".join(reasons) + ". Remove or change a table; synth never ignores one."
    )
