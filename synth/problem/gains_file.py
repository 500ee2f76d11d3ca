"""Gains files: the JSON ``synth run --json`` writes, and the TOML beside a report.

:func:`load_gains` reads either and returns validated :class:`~synth.model.parameters.Gains`
at full precision; every failure is a one-line error that says what was expected. A JSON
record names its problem (``"problem"``); with ``problem=`` the name is checked, so gains from
another problem are not used by mistake. The TOML form (``gains.toml`` of ``synth report``)::

    problem = "paper_table1"
    [gains]
    f1 = 1458.4923667137575   # N m/rad
    f2 = 619.5665561646837    # N m s/rad
    k = 0.02037171178816546   # rad/(N m s^2)
"""

from __future__ import annotations

import json
import math
import stat
import tomllib
from pathlib import Path
from typing import Any

from synth.errors import ParameterError, ProblemFileError
from synth.model.parameters import Gains

__all__ = ["MAX_BYTES", "gains_toml", "load_gains"]

MAX_BYTES = 1 << 20
"""Largest gains file read, bytes."""

_FIX = "Give the file `synth run --json OUT` writes (or the gains.toml of `synth report`)."


def _read(p: Path) -> str:
    shown = repr(str(p) if len(str(p)) <= 200 else str(p)[:197] + "...")
    try:
        st = p.stat()
    except OSError as exc:
        raise ProblemFileError(f"gains file {shown}: cannot read it ({exc.strerror}).") from None
    if not stat.S_ISREG(st.st_mode):
        raise ProblemFileError(f"gains file {shown} is not a regular file. {_FIX}")
    if st.st_size > MAX_BYTES:
        raise ProblemFileError(f"gains file {shown} is {st.st_size} bytes, more than the "
                               f"{MAX_BYTES} a gains file can be. {_FIX}")
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
        return raw.decode("utf-8")
    except OSError as exc:
        raise ProblemFileError(f"gains file {shown}: cannot read it ({exc.strerror}).") from None
    except UnicodeDecodeError:
        raise ProblemFileError(f"gains file {shown} is not UTF-8 text. {_FIX}") from None


def _number(name: str, value: Any, shown: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"gains file {shown}: gains.{name} must be a number, got "
                             f"{type(value).__name__}. {_FIX}")
    if isinstance(value, int) and abs(value) > 1e308:
        raise ParameterError(f"gains file {shown}: gains.{name} is too large for a float.")
    x = float(value)
    if not math.isfinite(x):
        raise ParameterError(f"gains file {shown}: gains.{name} must be finite, got {value!r}.")
    return x


def load_gains(path: str | Path, *, problem: Any = None) -> Gains:
    """Read the gains of a ``synth run --json`` file (or of a report's ``gains.toml``).

    Parameters
    ----------
    path : str or pathlib.Path
        The file: JSON with ``gains.f1``, ``gains.f2`` and ``gains.k``, or TOML with a
        ``[gains]`` table of the same keys (chosen by the ``.toml`` suffix).
    problem : Problem or str, optional
        The problem the gains are meant for (or its name): a file that names another problem
        is refused.

    Returns
    -------
    Gains
        The gains at full precision (the exact floats of the file).

    Raises
    ------
    ProblemFileError
        If the file is missing, not a regular file, larger than :data:`MAX_BYTES`, or not
        valid JSON or TOML.
    ParameterError
        If it lacks numeric finite gains, or names another problem than ``problem``.
    """
    p = Path(path)
    shown = repr(str(p) if len(str(p)) <= 200 else str(p)[:197] + "...")
    text = _read(p)
    try:
        data = tomllib.loads(text) if p.suffix.lower() == ".toml" else json.loads(text)
    except (ValueError, RecursionError) as exc:
        kind = "TOML" if p.suffix.lower() == ".toml" else "JSON"
        reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise ProblemFileError(f"gains file {shown} is not valid {kind} ({reason}). "
                               f"{_FIX}") from None
    g = data.get("gains") if isinstance(data, dict) else None
    if not isinstance(g, dict) or any(n not in g for n in ("f1", "f2", "k")):
        raise ParameterError(f"gains file {shown} has no gains.f1, gains.f2 and gains.k. {_FIX}")
    values = {n: _number(n, g[n], shown) for n in ("f1", "f2", "k")}
    if problem is not None:
        want = problem if isinstance(problem, str) else getattr(problem, "name", None)
        named = data.get("problem")
        if isinstance(named, str) and want is not None and named != want:
            raise ParameterError(
                f"gains file {shown} holds gains for problem {named!r}, not {want!r}. Use the "
                f"gains of {want!r}, or pass problem=None to use them anyway.")
    return Gains(**values)


def gains_toml(gains: Gains, *, problem: str, comment: str = "") -> str:
    """The TOML text of a gains file (full-precision floats; :func:`load_gains` reads it).

    Parameters
    ----------
    gains : Gains
        The gains.
    problem : str
        The problem's name.
    comment : str, optional
        Comment lines written at the top (each prefixed with ``#``).

    Returns
    -------
    str
        The file's text.
    """
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    return (f"{head}problem = {json.dumps(problem)}\n\n[gains]\n"
            f"f1 = {gains.f1!r}   # N m/rad\n"
            f"f2 = {gains.f2!r}   # N m s/rad\n"
            f"k = {gains.k!r}   # rad/(N m s^2)\n")
