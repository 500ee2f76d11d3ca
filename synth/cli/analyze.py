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
    from synth.cli.common import (
        emit,
        gains_outside_bounds,
        gains_source,
        load,
        prepare_outputs,
        record_json,
        usefulness_line,
        warn,
        write_text,
    )
    from synth.report.summary import analysis_record, format_record

    problem = load(args.problem)
    gains, _, gfile = gains_source(args)
    if gfile is not None:
        plant, name = gfile.differences(problem)
        if plant or name:
            warn(f"--gains {args.gains!r} was written for another problem: "
                 f"{'; '.join(plant + name)}. Certifying the gains for {problem.name} as given.")
    outside = gains_outside_bounds(problem, gains)
    if outside:
        warn(f"the gains lie outside [bounds] of {problem.name}: {', '.join(outside)}; "
             "certifying them as given.")
    out = prepare_outputs(args)
    design = None
    if problem.implementation is not None:  # the comparison the CLI shows: a synthesis
        from synth.errors import SolverError
        from synth.synthesis.sampled import continuous_design

        try:
            design = continuous_design(problem)
        except SolverError:
            design = None
    rec = analysis_record(analyze(problem, gains), continuous_design=design)
    text = format_record(rec)
    useless = usefulness_line(rec)
    if useless is not None:
        rec["useful_certificate"] = False
        text += "\n" + useless
    if out is not None:
        write_text(out, record_json(rec), option="--json")
    emit(text)
    return 0
