"""One rule for "which tables does this honour": a table is never ignored.

Every consumer of a :class:`~synth.problem.problem.Problem` (a synthesis method, :func:`synth.
analyze`, the report, a study) declares the optional tables it honours and calls
:func:`refuse_unhonoured` (or :func:`unhonoured`, to collect reasons without raising). The
message is the same everywhere: what cannot be honoured, by whom, and what can.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from synth.errors import ParameterError

__all__ = ["refuse_combination", "refuse_unhonoured", "tables_text", "unhonoured"]


def tables_text(tables: Iterable[str]) -> str:
    """``[a], [b]`` for table names.

    Parameters
    ----------
    tables : iterable of str
        Table names.

    Returns
    -------
    str
        The names in brackets, comma separated.
    """
    return ", ".join(f"[{t}]" for t in tables)


def unhonoured(problem: Any, honoured: Iterable[str]) -> list[str]:
    """The optional tables of ``problem`` outside ``honoured``, in the problem's order.

    Parameters
    ----------
    problem : Problem
        The problem.
    honoured : iterable of str
        Table names the consumer honours.

    Returns
    -------
    list of str
        Table names (empty when every table is honoured).
    """
    allowed = set(honoured)
    return [t for t in problem.tables if t not in allowed]


def _check_problem(problem: Any, by: str) -> None:
    from synth.problem.problem import Problem

    if not isinstance(problem, Problem):
        raise ParameterError(f"{by} expects a synth.Problem, got {type(problem).__name__}.")


def refuse_unhonoured(problem: Any, honoured: Iterable[str], *, by: str,
                      use: str | None = None) -> None:
    """Raise :class:`ParameterError` if ``problem`` states a table ``by`` cannot honour.

    Parameters
    ----------
    problem : Problem
        The problem.
    honoured : iterable of str
        Optional tables ``by`` honours.
    by : str
        Who refuses (a function or command), for the message.
    use : str, optional
        What can honour the problem, for the message.
    """
    _check_problem(problem, by)
    extra = unhonoured(problem, honoured)
    if extra:
        raise ParameterError(
            f"{problem.name!r}: {by} cannot honour the {tables_text(extra)} table"
            f"{'s' if len(extra) > 1 else ''}, and synth never ignores a table. "
            + (f"Use {use}." if use else "Remove the table, or use a synth version that "
               "supports it."))


def refuse_combination(problem: Any, tables: Iterable[str], *, by: str, reason: str,
                       use: str | None = None) -> None:
    """Raise :class:`ParameterError` if ``problem`` states every table of ``tables`` together.

    Parameters
    ----------
    problem : Problem
        The problem.
    tables : iterable of str
        Tables that ``by`` honours one at a time but not together.
    by : str
        Who refuses, for the message.
    reason : str
        Why the combination is not supported.
    use : str, optional
        What to do instead.
    """
    _check_problem(problem, by)
    combo = [t for t in tables]
    if all(t in problem.tables for t in combo):
        raise ParameterError(
            f"{problem.name!r}: {by} cannot honour {tables_text(combo)} together: {reason}; "
            "synth never ignores a table. " + (f"{use}." if use else "Drop one of them."))
