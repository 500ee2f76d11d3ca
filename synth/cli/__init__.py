"""Command-line interface: ``synth run``, ``synth analyze`` and friends.

Each subcommand lives in its own module under :mod:`synth.cli` with ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Those modules import nothing heavy at the
top, so ``synth --help`` stays fast.

Exit codes: 0 done, 1 solver failure (or a certificate that fails), 2 bad input, 3 execution
failure (workers, Dask, results folder), 130 interrupted; always a message, no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

__all__ = ["COMMANDS", "main"]

COMMANDS: tuple[str, ...] = ("run", "analyze", "check", "study", "report", "simulate")
"""Subcommand names; each is a module ``synth.cli.<name>``."""

EXIT_OK, EXIT_SOLVER, EXIT_INPUT, EXIT_EXECUTION = 0, 1, 2, 3


def _parser() -> tuple[argparse.ArgumentParser, dict[str, object]]:
    parser = argparse.ArgumentParser(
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
        modules[name] = module
    return parser, modules


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        The exit code.
    """
    parser, modules = _parser()
    args = parser.parse_args(argv)
    from synth.errors import CertificateError, ExecutionError, SolverError, SynthInputError

    try:
        return int(modules[args.command].run(args))
    except SynthInputError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except SolverError as exc:
        print(f"synth: solver failure: {exc}", file=sys.stderr)
        return EXIT_SOLVER
    except CertificateError as exc:
        print(f"synth: certificate failure: {exc}", file=sys.stderr)
        return EXIT_SOLVER
    except ExecutionError as exc:
        print(f"synth: execution failure: {exc}", file=sys.stderr)
        return EXIT_EXECUTION
    except KeyboardInterrupt:
        print("synth: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
