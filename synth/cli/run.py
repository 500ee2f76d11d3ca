"""``synth run PROBLEM.toml [--json OUT]``: synthesize and certify gains for a problem."""

from __future__ import annotations

import argparse
import sys

HELP = "synthesize certified robust gains for a problem file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``synth run``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("problem", help="problem file (TOML)")
    parser.add_argument("--json", metavar="OUT", help="also write the result as JSON to OUT")
    parser.add_argument(
        "--allow-limited", action="store_true",
        help="accept gains from a solve that hit its iteration limit (marked not converged)",
    )


def run(args: argparse.Namespace) -> int:
    """Execute ``synth run``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        0 when certified gains were found (with ``[uncertainty]``: 1 if the convex certificate
        does not prove them robustly stable).
    """
    from synth.problem import load_problem
    from synth.report.summary import format_record, synthesis_record, write_json
    from synth.synthesis import synthesize, synthesize_limited

    problem = load_problem(args.problem)
    if problem.uncertainty is not None:
        from synth.box_synthesis import synthesize_box
        from synth.report.summary import box_synthesis_record

        box_result = synthesize_box(problem)
        rec = box_synthesis_record(box_result)
        print(format_record(rec))
        if args.json:
            write_json(rec, args.json)
        sys.stdout.flush()
        return 0 if box_result.certificate.robustly_stable else 1
    result = (synthesize_limited if args.allow_limited else synthesize)(problem)
    rec = synthesis_record(result)
    print(format_record(rec))
    if args.json:
        write_json(rec, args.json)
    sys.stdout.flush()
    return 0
