"""``synth analyze PROBLEM.toml --f1 F1 --f2 F2 --k K``: certify gains the user gives."""

from __future__ import annotations

import argparse

HELP = "certify given gains (f1, f2, k) over a problem's stiffness interval"


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``synth analyze``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("problem", help="problem file (TOML)")
    parser.add_argument("--f1", type=_number, required=True, help="angle gain f1, N m/rad")
    parser.add_argument("--f2", type=_number, required=True, help="rate gain f2, N m s/rad")
    parser.add_argument("--k", type=_number, required=True, help="ZMP gain k, rad/(N m s^2)")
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
    import time

    from synth.analysis.certificate import certify_interval
    from synth.analysis.conditions import check_zero_dynamics
    from synth.model.parameters import Gains
    from synth.problem import load_problem
    from synth.report.summary import analysis_record, format_record, write_json

    problem = load_problem(args.problem)
    gains = Gains(f1=args.f1, f2=args.f2, k=args.k)
    t0 = time.perf_counter()
    if problem.uncertainty is not None:
        from synth.formulations.convex_certificate import certify_box
        from synth.report.summary import box_analysis_record

        box_cert = certify_box(problem.uncertainty, problem.interval, gains)
        rec = box_analysis_record(problem, box_cert, time.perf_counter() - t0)
        print(format_record(rec))
        if args.json:
            write_json(rec, args.json)
        return 0
    cert = certify_interval(problem.robot, gains, problem.interval)
    zd = check_zero_dynamics(problem.robot, gains, problem.interval)
    rec = analysis_record(problem, cert, zd, time.perf_counter() - t0)
    print(format_record(rec))
    if args.json:
        write_json(rec, args.json)
    return 0
