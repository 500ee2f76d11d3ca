"""Pieces shared by the subcommands: numbers, output paths and gain files, checked before any
expensive work, with messages that say how to fix the input."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

__all__ = ["add_gain_arguments", "gains_from_args", "number", "output_dir", "output_file"]


def number(text: str) -> float:
    """An argparse type: a float, or an error that names the text.

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    float
        The number.
    """
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _input_error(message: str) -> Exception:
    from synth.errors import ParameterError

    return ParameterError(message)


def output_file(path: str | os.PathLike[str], *, option: str = "--json") -> Path:
    """Make sure ``path`` can be written: create its folder, or refuse before any work.

    Parameters
    ----------
    path : str or path-like
        The file to write later.
    option : str, optional
        The option that named it, for the message.

    Returns
    -------
    pathlib.Path
        The path.

    Raises
    ------
    ParameterError
        If the folder cannot be created or the path is a folder.
    """
    p = Path(path)
    if p.is_dir():
        raise _input_error(f"{option} {str(p)!r} is a folder; give a file name, e.g. "
                           f"{str(p / 'result.json')!r}.")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _input_error(f"{option} {str(p)!r}: cannot create its folder {str(p.parent)!r} "
                           f"({exc.strerror}). Give a path in a folder you can write.") from None
    if not os.access(p.parent, os.W_OK):
        raise _input_error(f"{option} {str(p)!r}: the folder {str(p.parent)!r} is not "
                           "writable. Give a path in a folder you can write.")
    return p


def output_dir(path: str | os.PathLike[str], *, option: str = "--out") -> Path:
    """Create the output folder ``path`` (and its parents), or refuse before any work.

    Parameters
    ----------
    path : str or path-like
        The folder.
    option : str, optional
        The option that named it, for the message.

    Returns
    -------
    pathlib.Path
        The folder, which exists and is writable.

    Raises
    ------
    ParameterError
        If it cannot be created or written.
    """
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _input_error(f"{option} {str(p)!r}: cannot create the folder "
                           f"({exc.strerror}). Give a folder you can write.") from None
    if not os.access(p, os.W_OK):
        raise _input_error(f"{option} {str(p)!r} is not writable. Give a folder you can write.")
    return p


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
        If both forms, a partial set, or an unreadable or malformed gains file is given.
    """
    from synth.model.parameters import Gains

    direct = {n: getattr(args, n) for n in ("f1", "f2", "k")}
    given = [n for n, v in direct.items() if v is not None]
    if args.gains is not None and given:
        raise _input_error("give the gains either as --f1/--f2/--k or as --gains FILE, not both.")
    if args.gains is not None:
        path = Path(args.gains)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise _input_error(f"--gains {str(path)!r}: cannot read it ({exc.strerror}).") from None
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _input_error(f"--gains {str(path)!r} is not a JSON file ({exc}). Give the "
                               "file `synth run --json OUT` writes.") from None
        g = data.get("gains") if isinstance(data, dict) else None
        if not isinstance(g, dict) or any(n not in g for n in ("f1", "f2", "k")):
            raise _input_error(f"--gains {str(path)!r} has no gains.f1, gains.f2 and gains.k. "
                               "Give the file `synth run --json OUT` writes.")
        return Gains(f1=g["f1"], f2=g["f2"], k=g["k"])
    if given and len(given) < 3:
        missing = ", ".join(f"--{n}" for n in direct if direct[n] is None)
        raise _input_error(f"incomplete gains: also give {missing} (or use --gains FILE).")
    if given:
        return Gains(**direct)
    if args._gains_required:
        raise _input_error("no gains given: add --f1 F1 --f2 F2 --k K, or --gains RESULT.json.")
    return None
