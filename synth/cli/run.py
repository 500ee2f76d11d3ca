"""``synth run PROBLEM.toml [--json OUT]``: synthesize and certify gains for a problem."""

from __future__ import annotations

import argparse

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
        0 when the gains are certified for everything the problem states, 1 when the
        certificate does not prove them robustly stable.
    """
    from synth.cli.common import (
        emit,
        load,
        prepare_outputs,
        record_json,
        usefulness_line,
        write_text,
    )
    from synth.report.summary import format_record, synthesis_record
    from synth.synthesis import synthesize, synthesize_limited

    problem = load(args.problem)
    out = prepare_outputs(args)  # refuse a bad path (also --json "") before solving
    result = (synthesize_limited if args.allow_limited else synthesize)(problem).with_regions()
    rec = synthesis_record(result)
    text = format_record(rec)
    useless = usefulness_line(rec)
    if useless is not None:
        rec["useful_certificate"] = False
        text += "\n" + useless
    if out is not None:
        write_text(out, record_json(rec), option="--json")  # files first: a closed pipe
    emit(text)                                              # cannot lose them
    return 0 if result.analysis.robustly_stable else 1
