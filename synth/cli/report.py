"""``synth report PROBLEM.toml --out DIR``: write the HTML + Markdown report with figures."""

from __future__ import annotations

import argparse
import shlex
import sys

HELP = "write an HTML + Markdown report: synthesized gains against the paper's root-locus areas"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``synth report``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("problem", help="problem file (TOML)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output folder (created if missing); files in it are overwritten")


def run(args: argparse.Namespace) -> int:
    """Execute ``synth report``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        0 when the report was written.
    """
    from synth.problem import load_problem
    from synth.report.document import build_report

    problem = load_problem(args.problem)
    command = "synth report " + shlex.join([args.problem, "--out", args.out])
    files = build_report(problem, args.out, command=command)
    sys.stdout.write(f"synth report: {problem.name}: wrote {len(files)} files to {args.out}\n")
    for f in files:
        sys.stdout.write(f"  {f}\n")
    return 0
