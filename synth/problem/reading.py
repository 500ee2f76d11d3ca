"""Bounded reads of every input file: problem and study files (TOML) and gains files (JSON).

Every file synth reads goes through :func:`read_text`, which refuses before opening for a read
anything that is not a regular file (a folder, a FIFO, a device such as ``/dev/zero``, a
socket) and reads at most :data:`MAX_FILE_BYTES`. The parsers (:func:`parse_toml`,
:func:`parse_json`) turn every way a hostile file can break ``tomllib`` and ``json`` (invalid
syntax, integers of more than 4300 digits, nesting deep enough to exhaust the stack) into a
one-line :class:`~synth.errors.ProblemFileError`, and refuse values nested deeper than
:data:`MAX_DEPTH`. See docs/input.md.

This module imports nothing heavy.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

from synth.errors import ProblemFileError

__all__ = [
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "check_nesting",
    "load_json",
    "load_toml",
    "parse_json",
    "parse_toml",
    "read_text",
]

MAX_FILE_BYTES = 1 << 20
"""Largest input file synth reads, bytes (1 MiB; the shipped problem files are under 2 KiB)."""

MAX_DEPTH = 32
"""Deepest nesting of tables and arrays accepted in an input file (a problem file needs 3)."""

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def file_kind(mode: int) -> str:
    """What a ``st_mode`` names, for messages: ``"a regular file"``, ``"a FIFO (named pipe)"``, ...

    Parameters
    ----------
    mode : int
        ``os.stat(...).st_mode``.

    Returns
    -------
    str
        The kind, with its article.
    """
    for test, text in _KINDS:
        if test(mode):
            return text
    return "a regular file" if stat.S_ISREG(mode) else "a special file"


def _name(path: Path) -> str:
    text = str(path)
    return repr(text if len(text) <= 200 else text[:197] + "...")


def read_text(path: str | os.PathLike[str], *, what: str = "input file",
              limit: int = MAX_FILE_BYTES) -> str:
    """The text of a regular UTF-8 file of at most ``limit`` bytes.

    The file is examined with ``stat`` before it is opened: a folder, FIFO, device or socket is
    refused without a read, so ``/dev/zero`` cannot exhaust memory and a FIFO cannot block.
    It is then opened non-blocking and checked again on the open descriptor (against a file
    swapped in between), and at most ``limit + 1`` bytes are read.

    Parameters
    ----------
    path : str or path-like
        The file.
    what : str, optional
        What the file is, for messages (``"problem file"``, ``"--gains file"``).
    limit : int, optional
        Largest size accepted, bytes (default :data:`MAX_FILE_BYTES`).

    Returns
    -------
    str
        The decoded text.

    Raises
    ------
    ProblemFileError
        If the file is missing, unreadable, not a regular file, larger than ``limit`` or not
        UTF-8.
    """
    p = Path(path)
    name = _name(p)
    if str(path) == "":
        raise ProblemFileError(f"{what}: the path is empty. Give the path of the file.")
    try:
        st = os.stat(p)
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ProblemFileError(f"cannot read {what} {name}: {reason} (check the path; synth "
                               "cannot read it as given).") from None
    if not stat.S_ISREG(st.st_mode):
        raise ProblemFileError(
            f"{what} {name} is {file_kind(st.st_mode)}, not a regular file; synth reads input "
            "only from regular files. Give the path of the file itself."
        )
    too_big = (f"{what} {name} is larger than {limit} bytes ({limit >> 10} KiB), the largest "
               "input synth reads. Give the file itself, not a data dump.")
    if st.st_size > limit:
        raise ProblemFileError(too_big)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(p, flags)
    except OSError as exc:
        raise ProblemFileError(f"cannot read {what} {name}: {exc.strerror}.") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ProblemFileError(
                f"{what} {name} is {file_kind(st.st_mode)}, not a regular file. Give the path "
                "of the file itself."
            )
        chunks = []
        size = 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 16, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ProblemFileError(f"cannot read {what} {name}: {exc.strerror}.") from None
    finally:
        os.close(fd)
    if size > limit:
        raise ProblemFileError(too_big)
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProblemFileError(
            f"{what} {name} is not a UTF-8 text file (byte {exc.start} cannot be decoded). "
            "Save it as UTF-8 text."
        ) from None


def check_nesting(value: Any, *, where: str, limit: int = MAX_DEPTH) -> None:
    """Refuse tables and arrays nested deeper than ``limit`` (iteratively: no recursion).

    Parameters
    ----------
    value : object
        Parsed TOML or JSON.
    where : str
        Source named in the message.
    limit : int, optional
        Deepest nesting accepted (default :data:`MAX_DEPTH`).

    Raises
    ------
    ProblemFileError
        If some value is nested deeper.
    """
    stack = [(value, 0)]
    while stack:
        v, depth = stack.pop()
        if isinstance(v, dict):
            children = v.values()
        elif isinstance(v, list | tuple):
            children = v
        else:
            continue
        if depth >= limit:
            raise ProblemFileError(
                f"{where}: tables and arrays are nested more than {limit} deep; synth's input "
                "files need at most 3 levels. Remove the extra nesting."
            )
        stack.extend((c, depth + 1) for c in children)


def _parse_failure(exc: BaseException, where: str, kind: str) -> ProblemFileError:
    if isinstance(exc, RecursionError):
        return ProblemFileError(
            f"{where}: not valid {kind} for synth: values are nested too deeply to read (at "
            f"most {MAX_DEPTH} levels are accepted). Remove the extra nesting."
        )
    text = str(exc)
    if "integer string conversion" in text or "digits" in text:
        return ProblemFileError(
            f"{where}: a number has more than 4300 digits, far outside every supported range "
            "(docs/input.md). Write it in exponent notation within the range, e.g. 1.5e3."
        )
    first = text.splitlines()[0] if text else type(exc).__name__
    return ProblemFileError(f"{where}: not valid {kind} ({first[:300]}).")


def parse_toml(text: str, *, where: str) -> dict[str, Any]:
    """Parse TOML text into a dict, with every parser failure a one-line error.

    Parameters
    ----------
    text : str
        The TOML text.
    where : str
        Source named in messages.

    Returns
    -------
    dict
        The parsed tables.

    Raises
    ------
    ProblemFileError
        Invalid TOML, a number of more than 4300 digits, or nesting deeper than
        :data:`MAX_DEPTH`.
    """
    import tomllib

    try:
        data = tomllib.loads(text)
    except (ValueError, RecursionError) as exc:  # TOMLDecodeError is a ValueError
        raise _parse_failure(exc, where, "TOML") from None
    check_nesting(data, where=where)
    return data


def parse_json(text: str, *, where: str) -> Any:
    """Parse JSON text, with every parser failure a one-line error.

    Parameters
    ----------
    text : str
        The JSON text.
    where : str
        Source named in messages.

    Returns
    -------
    object
        The parsed value.

    Raises
    ------
    ProblemFileError
        Invalid JSON, a number of more than 4300 digits, or nesting deeper than
        :data:`MAX_DEPTH`.
    """
    import json

    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise _parse_failure(exc, where, "JSON") from None
    check_nesting(data, where=where)
    return data


def load_toml(path: str | os.PathLike[str], *, what: str = "problem file") -> dict[str, Any]:
    """Read and parse a TOML file with :func:`read_text` and :func:`parse_toml`.

    Parameters
    ----------
    path : str or path-like
        The file.
    what : str, optional
        What the file is, for messages.

    Returns
    -------
    dict
        The parsed tables.

    Raises
    ------
    ProblemFileError
        For any failure to read or parse it.
    """
    return parse_toml(read_text(path, what=what), where=str(path))


def load_json(path: str | os.PathLike[str], *, what: str = "--gains file") -> Any:
    """Read and parse a JSON file with :func:`read_text` and :func:`parse_json`.

    Parameters
    ----------
    path : str or path-like
        The file.
    what : str, optional
        What the file is, for messages.

    Returns
    -------
    object
        The parsed value.

    Raises
    ------
    ProblemFileError
        For any failure to read or parse it.
    """
    return parse_json(read_text(path, what=what), where=f"{what} {str(path)!r}")
