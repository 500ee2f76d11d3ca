"""Command-line interface: ``synth run``, ``synth analyze`` and friends.

Each subcommand lives in its own module under :mod:`synth.cli` with ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Those modules import nothing heavy at the
top, so ``synth --help`` stays fast.

Exit codes: 0 done, 1 solver failure (or a certificate that fails, or an internal error), 2 bad
input, 3 execution failure (workers, Dask, results folder), 130 interrupted, 141 standard output
closed before the result was written; always one line of message, no traceback. ``--verbose``
shows the library warnings that are otherwise held back (docs/input.md).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import re
import sys
from collections.abc import Sequence

__all__ = ["COMMANDS", "main"]

COMMANDS: tuple[str, ...] = ("run", "analyze", "check", "study", "report", "simulate")
"""Subcommand names; each is a module ``synth.cli.<name>``."""

EXIT_OK, EXIT_SOLVER, EXIT_INPUT, EXIT_EXECUTION, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_PIPE = 141
"""Standard output closed before the command had written its result (128 + SIGPIPE)."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line usage error (``synth: error: synth run: ... (see --help)``) that
    reads ``-1e18``, ``-inf`` and ``-nan`` as numbers, not as options."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)

    def error(self, message: str) -> None:  # type: ignore[override]
        text = " ".join(message.split())
        self.exit(EXIT_INPUT, f"synth: error: {self.prog}: {text[:500]} (see `{self.prog} "
                              "--help`)\n")


def _parser() -> tuple[argparse.ArgumentParser, dict[str, object]]:
    parser = _Parser(
        prog="synth",
        description="Certified robust gain synthesis for ZMP balance control of humanoid robots "
        "with compliant soles.",
    )
    from synth.version import __version__

    parser.add_argument("--version", action="version", version=f"synth {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    modules = {}
    for name in COMMANDS:
        module = importlib.import_module(f"synth.cli.{name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.add_argument("--verbose", action="store_true",
                       help="show solver, numpy, scipy and CasADi warnings as they happen, and "
                       "the traceback of an internal error")
        p.add_argument("--quiet", action="store_true",
                       help="do not print synth's own warnings (likely unit slips, gains "
                       "outside [bounds] or from another problem)")
        modules[name] = module
    return parser, modules


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Every failure ends in one line on stderr and the exit code of the contract (README, "Exit
    codes"); warnings of the libraries are held back unless ``--verbose`` is given.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        The exit code.
    """
    from synth.cli.common import Capture, real_stderr, stdout_closed

    try:  # Ctrl-C while the subcommands import ends in one line too
        parser, modules = _parser()
        args = parser.parse_args(argv)
    except BrokenPipeError:  # `synth --help | head -1`
        stdout_closed()
        return EXIT_OK
    except KeyboardInterrupt:
        with contextlib.suppress(OSError):
            print("synth: interrupted", file=real_stderr())
        return EXIT_INTERRUPTED

    verbose = bool(getattr(args, "verbose", False))
    capture = Capture(verbose, quiet=bool(getattr(args, "quiet", False)))
    with capture:
        code, message = _dispatch(modules[args.command], args, verbose)
    if message:
        with contextlib.suppress(OSError):  # a closed stderr too
            print(message, file=real_stderr())
    return code


def _dispatch(module: object, args: argparse.Namespace, verbose: bool) -> tuple[int, str]:
    """Run one subcommand; map every exception to ``(exit code, one-line message)``."""
    from synth.cli.common import stdout_closed
    from synth.errors import CertificateError, ExecutionError, SolverError, SynthInputError

    try:
        return int(module.run(args)), ""  # type: ignore[attr-defined]
    except SynthInputError as exc:
        return EXIT_INPUT, f"synth: error: {_one_line(exc)}"
    except SolverError as exc:
        return EXIT_SOLVER, f"synth: solver failure: {_one_line(exc)}"
    except CertificateError as exc:
        return EXIT_SOLVER, f"synth: certificate failure: {_one_line(exc)}"
    except ExecutionError as exc:
        return EXIT_EXECUTION, f"synth: execution failure: {_one_line(exc)}"
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED, "synth: interrupted"
    except BrokenPipeError:
        stdout_closed()
        return EXIT_PIPE, ""
    except Exception as exc:  # a bug: still one line, the traceback only with --verbose
        if verbose:
            import traceback

            traceback.print_exc()
        return EXIT_SOLVER, (f"synth: internal error: {type(exc).__name__}: {_one_line(exc)} "
                             "(a bug in synth; run again with --verbose for the traceback and "
                             "report it)")


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 2000 else text[:1997] + "..."


if __name__ == "__main__":
    sys.exit(main())
