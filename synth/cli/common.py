"""Pieces shared by the subcommands: the front door of the command line.

Numbers, output paths and gain files are checked here before any expensive work, with
messages that say how to fix the input; output files are written atomically; standard output
is written through :func:`emit`, which survives a closed pipe (``synth analyze ... | head -1``);
and :class:`Capture` keeps solver, numpy, scipy and CasADi warnings off the terminal unless
``--verbose`` is given. Every rule is listed in docs/input.md.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import stat
import sys
import warnings
from pathlib import Path
from typing import Any, TextIO

__all__ = [
    "USEFUL_RATE",
    "Capture",
    "GainsFile",
    "add_gain_arguments",
    "emit",
    "finite_number",
    "gains_from_args",
    "gains_outside_bounds",
    "gains_source",
    "load",
    "number",
    "output_dir",
    "output_file",
    "prepare_outputs",
    "read_gains_file",
    "real_stderr",
    "record_json",
    "stdout_closed",
    "usefulness_line",
    "warn",
    "write_text",
]


# ---------------------------------------------------------------------------------------------
# Streams: stdout that survives a closed pipe, stderr that stays the terminal's


_STATE: dict[str, Any] = {"stderr": None, "stdout_closed": False, "quiet": False}


def real_stderr() -> TextIO:
    """The standard error of the terminal, also while :class:`Capture` holds ``sys.stderr``.

    Returns
    -------
    TextIO
        The stream the one-line messages and warnings of the CLI go to.
    """
    return _STATE["stderr"] or sys.stderr


def emit(text: str) -> None:
    """Write ``text`` (and a newline) to standard output; a closed pipe is not an error.

    After a :class:`BrokenPipeError` (the reader of a pipe exited, as ``head -1`` does) nothing
    more is written, standard output is pointed at ``/dev/null`` so that the interpreter's last
    flush stays silent, and the command goes on to end with its own exit code.

    Parameters
    ----------
    text : str
        The text, without its final newline.
    """
    if _STATE["stdout_closed"]:
        return
    try:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        stdout_closed()


def stdout_closed() -> None:
    """Record that standard output is a closed pipe and silence it for the rest of the run."""
    _STATE["stdout_closed"] = True
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
    finally:
        os.close(devnull)


def warn(text: str) -> None:
    """Print ``synth: warning: TEXT`` on the terminal's standard error (not with ``--quiet``).

    Parameters
    ----------
    text : str
        One line.
    """
    if not _STATE["quiet"]:
        print(f"synth: warning: {text}", file=real_stderr())


class _Sink(io.TextIOBase):
    """A text stream that keeps at most 64 KiB of what is written to it."""

    def __init__(self) -> None:
        super().__init__()
        self.parts: list[str] = []
        self.size = 0

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        if self.size < 1 << 16:
            self.parts.append(text)
            self.size += len(text)
        return len(text)

    @property
    def text(self) -> str:
        return "".join(self.parts)


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: TextIO | None = None, line: str | None = None) -> None:
    text = warnings.formatwarning(message, category, filename, lineno, line)
    real_stderr().write(text)


class Capture:
    """Hold warnings and library output (solver, numpy, scipy, CasADi) while a command runs.

    Without ``verbose``, ``sys.stderr`` is a buffer while the command runs (CasADi writes its
    warnings, such as "NaN detected", there) and Python warnings are recorded, not printed;
    both are dropped, so that a failure ends in exactly one line. The CLI's own messages go to
    :func:`real_stderr`. With ``verbose``, nothing is held.

    Parameters
    ----------
    verbose : bool
        Show everything as it happens.
    quiet : bool, optional
        Also silence the CLI's own warnings (:func:`warn`).
    """

    def __init__(self, verbose: bool, *, quiet: bool = False) -> None:
        self.verbose = verbose
        self.quiet = quiet
        self.sink = _Sink()
        self.recorded: list[warnings.WarningMessage] = []
        self._warnings: Any = None
        self._saved: dict[str, Any] = {}

    def __enter__(self) -> Capture:
        self._saved = dict(_STATE)
        _STATE["stderr"] = sys.stderr
        _STATE["quiet"] = self.quiet
        self._warnings = warnings.catch_warnings(record=not self.verbose)
        recorded = self._warnings.__enter__()
        if self.verbose:  # shown as they happen, on the terminal, whoever else listens
            warnings.showwarning = _show_warning
        else:
            self.recorded = recorded
            sys.stderr = self.sink
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.verbose:
            sys.stderr = _STATE["stderr"]
        self._warnings.__exit__(None, None, None)
        closed = _STATE["stdout_closed"]
        _STATE.update(self._saved)
        _STATE["stdout_closed"] = closed and self._saved.get("stdout_closed", False)

    @property
    def held(self) -> int:
        """How many warnings and output lines were held back."""
        return len(self.recorded) + len(self.sink.text.splitlines())


# ---------------------------------------------------------------------------------------------
# Numbers


def number(text: str) -> float:
    """An argparse type: a float, or an error that names the text.

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    float
        The number (infinities and NaN are kept, for the range checks to name).
    """
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text[:60]!r}") from None


def finite_number(text: str) -> float:
    """An argparse type: a finite float.

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    float
        The number.
    """
    x = number(text)
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text[:60]!r}")
    return x


def _input_error(message: str) -> Exception:
    from synth.errors import ParameterError

    return ParameterError(message)


# ---------------------------------------------------------------------------------------------
# Output files and folders


def _kind(mode: int) -> str:
    from synth.problem.reading import file_kind

    return file_kind(mode)


def _probe(folder: Path, option: str, shown: str) -> None:
    """Create and delete a file in ``folder``: the only sure test that it can be written."""
    import tempfile

    try:
        fd, name = tempfile.mkstemp(prefix=".synth-probe-", dir=folder)
    except OSError as exc:
        raise _input_error(f"{option} {shown}: cannot write in the folder {str(folder)!r} "
                           f"({exc.strerror}). Give a path in a folder you can write.") from None
    os.close(fd)
    os.unlink(name)


def output_file(path: str | os.PathLike[str], *, option: str = "--json",
                create: bool = True) -> Path:
    """Make sure ``path`` can be written: create its folder, or refuse before any work.

    A path that exists must be a regular file (a symbolic link is followed): a folder,
    ``/dev/full`` or a FIFO is refused. The folder must accept a new file (tested by creating
    and deleting one), since the file is written atomically beside its final name.

    Parameters
    ----------
    path : str or path-like
        The file to write later.
    option : str, optional
        The option that named it, for the message.
    create : bool, optional
        Create the folder if it is missing (default); otherwise a missing folder is refused.

    Returns
    -------
    pathlib.Path
        The path to write (a symbolic link resolved to its target).

    Raises
    ------
    ParameterError
        If the path is empty, names something other than a regular file, or its folder cannot
        be created or written.
    """
    text = os.fspath(path)
    if text.strip() == "":
        raise _input_error(f"{option} is empty: give a file name, e.g. {option} result.json.")
    p = Path(text)
    shown = repr(text if len(text) <= 200 else text[:197] + "...")
    if text.endswith(("/", os.sep)):
        raise _input_error(f"{option} {shown} names a folder; give a file name, e.g. "
                           f"{str(p / 'result.json')!r}.")
    target = Path(os.path.realpath(p))
    try:
        st = os.stat(target)
    except (OSError, ValueError):  # missing, or under a file: creating its folder says why
        st = None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise _input_error(f"{option} {shown} is a folder; give a file name, e.g. "
                           f"{str(p / 'result.json')!r}.")
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise _input_error(f"{option} {shown} is {_kind(st.st_mode)}, not a regular file; "
                           "give the path of a file in a folder you can write.")
    folder = target.parent
    if not create and not folder.is_dir():
        raise _input_error(f"{option} {shown}: the folder {str(folder)!r} does not exist. "
                           "Create it first, or give a path in an existing folder.")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise _input_error(f"{option} {shown}: cannot create its folder {str(folder)!r} "
                           f"({reason}). Give a path in a folder you can write.") from None
    _probe(folder, option, shown)
    return target


def output_dir(path: str | os.PathLike[str], *, option: str = "--out",
               files: tuple[str, ...] = ()) -> Path:
    """Create the output folder ``path`` (and its parents), or refuse before any work.

    Parameters
    ----------
    path : str or path-like
        The folder.
    option : str, optional
        The option that named it, for the message.
    files : tuple of str, optional
        Names (relative paths) of the files the command will write into the folder; each that
        exists must be a regular file, and each subfolder must be a folder.

    Returns
    -------
    pathlib.Path
        The folder, which exists and accepts new files.

    Raises
    ------
    ParameterError
        If it is empty, cannot be created or written, or a file to write is a folder or a
        special file.
    """
    text = os.fspath(path)
    if text.strip() == "":
        raise _input_error(f"{option} is empty: give a folder, e.g. {option} out.")
    p = Path(text)
    shown = repr(text if len(text) <= 200 else text[:197] + "...")
    if p.exists() and not p.is_dir():
        raise _input_error(f"{option} {shown} exists and is not a folder. Give a folder path.")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise _input_error(f"{option} {shown}: cannot create the folder ({reason}). Give a "
                           "folder you can write.") from None
    _probe(p, option, shown)
    for name in files:
        f = p / name
        try:
            st = os.lstat(f)
        except FileNotFoundError:
            parent = f.parent
            if parent != p and parent.exists() and not parent.is_dir():
                raise _input_error(f"{option} {shown}: {str(parent)!r} is not a folder, and "
                                   f"{name!r} must be written inside it. Remove it or give "
                                   "another folder.") from None
            continue
        except OSError as exc:
            raise _input_error(f"{option} {shown}: cannot use {name!r} ({exc.strerror}).") from None
        if stat.S_ISLNK(st.st_mode):
            raise _input_error(f"{option} {shown}: {name!r} is a symbolic link; synth writes "
                               "only regular files inside the folder. Remove it or give "
                               "another folder.")
        if not stat.S_ISREG(st.st_mode):
            raise _input_error(f"{option} {shown}: {name!r} exists and is {_kind(st.st_mode)}, "
                               "not a file synth can overwrite. Remove it or give another "
                               "folder.")
    return p


def prepare_outputs(args: argparse.Namespace, *, json_option: str = "json") -> Path | None:
    """The checked ``--json`` path of a command, or None when it was not given.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    json_option : str, optional
        The attribute holding the path.

    Returns
    -------
    pathlib.Path or None
        The path (``--json ""`` is refused, not ignored).
    """
    value = getattr(args, json_option, None)
    return None if value is None else output_file(value, option=f"--{json_option}")


def write_text(path: Path, text: str, *, option: str) -> None:
    """Write ``text`` to ``path`` atomically: a temporary file beside it, then a rename.

    A reader never sees half a file, and a failure (a full disk) leaves the old file intact.

    Parameters
    ----------
    path : pathlib.Path
        The file (checked earlier by :func:`output_file` or :func:`output_dir`).
    text : str
        The contents.
    option : str
        The option that named it, for the message.

    Raises
    ------
    ParameterError
        If it cannot be written.
    """
    import tempfile

    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise _input_error(f"{option}: cannot write {str(path)!r} ({exc.strerror}).") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise _input_error(f"{option}: cannot write {str(path)!r} ({exc.strerror}).") from None


# ---------------------------------------------------------------------------------------------
# Gains


def add_gain_arguments(parser: argparse.ArgumentParser, *, required: bool) -> None:
    """Add ``--f1 F1 --f2 F2 --k K`` and ``--gains RESULT.json`` to a parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    required : bool
        Whether gains must be given (one of the two forms).
    """
    parser.add_argument("--f1", type=number, help="angle gain f1, N m/rad")
    parser.add_argument("--f2", type=number, help="rate gain f2, N m s/rad")
    parser.add_argument("--k", type=number, help="ZMP gain k, rad/(N m s^2)")
    parser.add_argument("--gains", metavar="RESULT.json",
                        help="read f1, f2, k from a file written by `synth run --json`"
                        + ("" if required else " (default: synthesize first)"))
    parser.set_defaults(_gains_required=required)


class GainsFile:
    """Gains read from a ``synth run --json`` (or ``synth analyze --json``) file.

    Parameters
    ----------
    path : str
        The file.
    gains : Gains
        The gains at full precision.
    problem : str or None
        The ``problem`` name the file records, if any.
    robot : dict or None
        Its ``robot`` record (M, g, l, J1, J2), if any.
    stiffness : dict or None
        Its ``stiffness`` record (K_min, K_max), if any.
    """

    def __init__(self, path: str, gains: Any, problem: str | None, robot: dict | None,
                 stiffness: dict | None) -> None:
        self.path = path
        self.gains = gains
        self.problem = problem
        self.robot = robot
        self.stiffness = stiffness

    def differences(self, problem: Any) -> tuple[list[str], list[str]]:
        """How the problem the file was written for differs from ``problem``.

        Parameters
        ----------
        problem : Problem
            The problem the gains are given to.

        Returns
        -------
        plant : list of str
            Robot parameters and stiffness ends that differ (the gains were designed for
            another plant).
        name : list of str
            ``["name 'x'"]`` when only the problem's name differs.
        """
        plant = []
        robot = problem.robot
        if isinstance(self.robot, dict):
            for key in ("M", "g", "l", "J1", "J2"):
                v = self.robot.get(key)
                if isinstance(v, int | float) and not isinstance(v, bool) and v != getattr(
                        robot, key):
                    plant.append(f"{key} = {v!r} (here {getattr(robot, key)!r})")
        if isinstance(self.stiffness, dict):
            for key in ("K_min", "K_max"):
                v = self.stiffness.get(key)
                if isinstance(v, int | float) and not isinstance(v, bool) and v != getattr(
                        problem.interval, key):
                    plant.append(f"{key} = {v!r} (here {getattr(problem.interval, key)!r})")
        name = []
        if isinstance(self.problem, str) and self.problem != problem.name:
            name.append(f"problem {self.problem[:80]!r} (here {problem.name[:80]!r})")
        return plant, name


def read_gains_file(path: str) -> GainsFile:
    """Read the gains from a ``synth run --json`` file (keys ``gains.f1``, ``gains.f2``,
    ``gains.k``), with the problem it names.

    The file must be a regular file of at most 1 MiB (``synth.problem.reading``).

    Parameters
    ----------
    path : str
        The JSON file.

    Returns
    -------
    GainsFile
        The gains and the problem, robot and stiffness the file records.

    Raises
    ------
    ProblemFileError
        If the file is missing, unreadable, not a regular file, too large, or not JSON.
    ParameterError
        If it lacks numeric gains, or a gain is outside its supported range.
    """
    from synth.errors import ParameterError
    from synth.model.parameters import Gains, check_gains
    from synth.problem.reading import load_json

    data = load_json(path, what="--gains file")
    shown = repr(path if len(path) <= 200 else path[:197] + "...")
    g = data.get("gains") if isinstance(data, dict) else None
    if not isinstance(g, dict) or any(n not in g for n in ("f1", "f2", "k")):
        raise _input_error(f"--gains file {shown} has no gains.f1, gains.f2 and gains.k. "
                           "Give the file `synth run --json OUT` writes, or --f1 F1 --f2 F2 "
                           "--k K.")
    try:
        gains = check_gains(Gains(f1=g["f1"], f2=g["f2"], k=g["k"]))
    except ParameterError as exc:
        raise _input_error(f"--gains file {shown}: {exc}") from None
    problem = data.get("problem")
    return GainsFile(path, gains, problem if isinstance(problem, str) else None,
                     data.get("robot") if isinstance(data.get("robot"), dict) else None,
                     data.get("stiffness") if isinstance(data.get("stiffness"), dict) else None)


def gains_from_args(args: argparse.Namespace) -> Any:
    """The gains given on the command line, or None when none are given and none are needed.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of a parser set up with :func:`add_gain_arguments`.

    Returns
    -------
    Gains or None
        The gains.

    Raises
    ------
    ParameterError
        If both forms, a partial set, or an unreadable or malformed gains file is given, or a
        gain is outside its supported range (docs/input.md).
    """
    source = gains_source(args)
    return None if source is None else source[0]


def gains_source(args: argparse.Namespace) -> tuple[Any, str, GainsFile | None] | None:
    """The gains given on the command line, where they came from, and the gains file.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of a parser set up with :func:`add_gain_arguments`.

    Returns
    -------
    tuple or None
        ``(gains, source, gains_file)``, source ``"command line"`` or ``"file PATH"``; None when
        none are given and none are required.

    Raises
    ------
    ParameterError
        As :func:`gains_from_args`.
    """
    from synth.errors import ParameterError
    from synth.model.parameters import Gains, check_gains

    direct = {n: getattr(args, n) for n in ("f1", "f2", "k")}
    given = [n for n, v in direct.items() if v is not None]
    if args.gains is not None and given:
        raise _input_error("give the gains either as --f1/--f2/--k or as --gains FILE, not both.")
    if args.gains is not None:
        f = read_gains_file(args.gains)
        return f.gains, f"file {args.gains}", f
    if given and len(given) < 3:
        missing = ", ".join(f"--{n}" for n in direct if direct[n] is None)
        raise _input_error(f"incomplete gains: give all three gains or none (also give "
                           f"{missing}), or use --gains FILE.")
    if given:
        try:
            return check_gains(Gains(**direct)), "command line", None
        except ParameterError as exc:
            raise _input_error(f"--f1/--f2/--k: {exc}") from None
    if args._gains_required:
        raise _input_error("no gains given: add --f1 F1 --f2 F2 --k K, or --gains RESULT.json.")
    return None


def gains_outside_bounds(problem: Any, gains: Any) -> list[str]:
    """The gains that lie outside the problem's ``[bounds]``, as text.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        The gains.

    Returns
    -------
    list of str
        For example ``["f1 = 6000.0 > f1_max = 5000.0"]``; empty when all lie within.
    """
    b = problem.bounds
    out = []
    for name in ("f1", "f2", "k"):
        v, lo, hi = getattr(gains, name), getattr(b, f"{name}_min"), getattr(b, f"{name}_max")
        if v < lo:
            out.append(f"{name} = {v!r} < {name}_min = {lo!r}")
        elif v > hi:
            out.append(f"{name} = {v!r} > {name}_max = {hi!r}")
    return out


# ---------------------------------------------------------------------------------------------
# Problems and records


def load(path: str) -> Any:
    """Read a problem file and print its likely unit slips as warnings (before any work).

    Parameters
    ----------
    path : str
        The problem file.

    Returns
    -------
    Problem
        The validated problem.

    Raises
    ------
    ProblemFileError
        As :func:`synth.problem.load_problem`.
    ParameterError
        As :func:`synth.problem.load_problem`.
    """
    from synth.problem import load_problem
    from synth.problem.sanity import unit_warnings

    problem = load_problem(path)
    for text in unit_warnings(problem):
        warn(text)
    return problem


USEFUL_RATE = 1e-9
"""A certified rate below this fraction of the bound w(K_min) is called out as not useful."""


def usefulness_line(rec: dict[str, Any]) -> str | None:
    """A line calling out a certified rate too small, relative to its bound, to mean anything.

    Parameters
    ----------
    rec : dict
        A record of :func:`synth.report.summary.analysis_record`.

    Returns
    -------
    str or None
        The line, or None when the rate is 0 or less (not stable, said elsewhere) or useful.
    """
    rate, bound = rec.get("certified_decay_rate"), rec.get("upper_bound")
    if not (isinstance(rate, float) and isinstance(bound, float)) or not rate > 0.0:
        return None
    if not (math.isfinite(bound) and bound > 0.0) or rate >= USEFUL_RATE * bound:
        return None
    return (f"  NOT A USEFUL CERTIFICATE: the certified rate {rate:.3g} 1/s is "
            f"{rate / bound:.2g} of the bound w(K_min) = {bound:.6g} 1/s (below "
            f"{USEFUL_RATE:.0e}): the slowest root sits on the imaginary axis to within rounding. "
            "Raise K_min further above Mgl, or choose other gains.")


def record_json(rec: dict[str, Any]) -> str:
    """A record as JSON text (floats at full precision), as ``synth run --json`` writes it.

    Parameters
    ----------
    rec : dict
        The record.

    Returns
    -------
    str
        The JSON text with a final newline.
    """
    import json

    return json.dumps(rec, indent=2, allow_nan=True) + "\n"
