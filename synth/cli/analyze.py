"""``synth analyze PROBLEM.toml --f1 F1 --f2 F2 --k K``: certify gains the user gives."""

from __future__ import annotations

import argparse

HELP = "certify given gains (f1, f2, k) for everything a problem file states"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``synth analyze``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    from synth.cli.common import add_gain_arguments

    parser.add_argument("problem", help="problem file (TOML)")
    add_gain_arguments(parser, required=True)
    parser.add_argument("--json", metavar="OUT", help="also write the result as JSON to OUT")


def run(args: argparse.Namespace) -> int:
    """Execute ``synth analyze``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        0 once the certificate is computed (stable or not; the summary says which).
    """
    from synth.analysis.analyze import analyze
    from synth.cli.common import gains_from_args, output_file
    from synth.problem import load_problem
    from synth.report.summary import analysis_record, format_record, write_json

    problem = load_problem(args.problem)
    gains = gains_from_args(args)
    out = output_file(args.json) if args.json else None
    design = None
    if problem.implementation is not None:  # the comparison the CLI shows: a synthesis
        from synth.errors import SolverError
        from synth.synthesis.sampled import continuous_design

        try:
            design = continuous_design(problem)
        except SolverError:
            design = None
    rec = analysis_record(analyze(problem, gains), continuous_design=design)
    print(format_record(rec))
    if out is not None:
        write_json(rec, out)
    return 0
