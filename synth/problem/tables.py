"""Key checks shared by every table reader: one message for an unknown key everywhere.

Every table of a problem file (``[robot]``, ``[stiffness]``, ``[bounds]``, ``[solver]``,
``[uncertainty]``, ``[foot]``, ``[implementation]``, ``[goals]``) and the top level of a study
file is read through :func:`check_keys` (or :func:`read_table`), so a typo is always reported
the same way: the key, the table, and the keys that are allowed.

This module imports nothing heavy.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from synth.errors import ProblemFileError

__all__ = ["check_keys", "read_table", "short_repr"]


def check_keys(table: Mapping[str, Any], allowed: Iterable[str], *, table_name: str,
               where: str, hint: str = "") -> None:
    """Refuse a table with a key that is not allowed.

    Parameters
    ----------
    table : mapping
        The parsed table.
    allowed : iterable of str
        The keys the table may hold, in the order the message lists them.
    table_name : str
        The table's name without brackets (``"robot"``), or ``""`` for the top level of a file.
    where : str
        Source named in the message (a file name).
    hint : str, optional
        Text appended to the message (for example units or where a key belongs instead).

    Raises
    ------
    ProblemFileError
        ``"{where}: unknown key 'x' in [table]. Allowed keys: a, b, c."`` (at the top level:
        ``"unknown key or table 'x' at the top level. Allowed: ..."``) for the first unknown
        key in sorted order.
    """
    allowed = tuple(allowed)
    unknown = sorted(str(k) for k in set(table) - set(allowed))
    if not unknown:
        return
    unknown[0] = short_repr(unknown[0])[1:-1] if len(unknown[0]) > 60 else unknown[0]
    listed = ", ".join(allowed) if allowed else "none"
    extra = f" {hint}" if hint else ""
    if not table_name:
        raise ProblemFileError(
            f"{where}: unknown key or table {unknown[0]!r} at the top level. Allowed: "
            f"{listed}.{extra}"
        )
    raise ProblemFileError(
        f"{where}: unknown key {unknown[0]!r} in [{table_name}]. Allowed keys: {listed}.{extra}"
    )


def read_table(data: Mapping[str, Any], name: str, allowed: Iterable[str], *, where: str,
               hint: str = "") -> dict[str, Any]:
    """The table ``data[name]`` (empty if absent), checked to be a table with allowed keys only.

    Parameters
    ----------
    data : mapping
        The parsed file (or the enclosing table).
    name : str
        The table's name.
    allowed : iterable of str
        Keys the table may hold.
    where : str
        Source named in messages.
    hint : str, optional
        Text appended to the unknown-key message.

    Returns
    -------
    dict
        The table (``{}`` when ``name`` is absent).

    Raises
    ------
    ProblemFileError
        If ``data[name]`` is not a table, or has a key that is not allowed.
    """
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ProblemFileError(
            f"{where}: [{name}] must be a table, got {short_repr(table)} ({type(table).__name__})."
        )
    check_keys(table, allowed, table_name=name, where=where, hint=hint)
    return table


def short_repr(value: object, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, so a hostile value stays a short line.

    Parameters
    ----------
    value : object
        The value.
    limit : int, optional
        Longest text returned (default 60).

    Returns
    -------
    str
        The representation, ending in ``...`` when cut.
    """
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**limit:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
