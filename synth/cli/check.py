"""``synth check PROBLEM.toml --f1 F1 --f2 F2 --k K``: do these gains meet every goal?

Certifies robust stability and every goal of the problem's ``[goals]`` table for the given
gains, exactly. Exit 0 if all hold, 1 if any fails (each failing goal is named with its
certified and required value), 2 for bad input. For a robot team's CI.
"""

from __future__ import annotations

import argparse
import sys

HELP = "certify that given gains meet robust stability and every goal of a problem file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``synth check``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    from synth.cli.common import add_gain_arguments

    parser.add_argument("problem", help="problem file (TOML)")
    add_gain_arguments(parser, required=True)


def run(args: argparse.Namespace) -> int:
    """Execute ``synth check``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        0 if every goal holds, 1 if any fails.
    """
    import time

    from synth.cli.common import gains_from_args
    from synth.problem import load_problem
    from synth.testing import check_goals

    problem = load_problem(args.problem)
    gains = gains_from_args(args)
    t0 = time.perf_counter()
    report = check_goals(problem, gains)
    elapsed = time.perf_counter() - t0
    print(f"synth check: {problem.name}, gains (f1, f2, k) = {gains.as_tuple()!r}")
    for line in report.lines:
        print(f"  {line}")
    if report.holds:
        print(f"  all goals hold (certified in {1e3 * elapsed:.0f} ms)")
        return 0
    print(f"synth check: FAILED:\n{report.message}", file=sys.stderr)
    return 1
