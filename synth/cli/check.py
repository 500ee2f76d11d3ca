"""``synth check PROBLEM.toml --f1 F1 --f2 F2 --k K``: do these gains meet every goal?

Certifies robust stability and every goal of the problem's ``[goals]`` table for the given
gains, exactly. Exit 0 if all hold, 1 if any fails (each failing goal is named with its
certified and required value), 2 for bad input. For a robot team's CI.
"""

from __future__ import annotations

import argparse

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

    from synth.cli.common import (
        emit,
        gains_outside_bounds,
        gains_source,
        load,
        real_stderr,
        usefulness_line,
        warn,
    )
    from synth.errors import ParameterError
    from synth.testing import check_goals

    problem = load(args.problem)
    gains, _, gfile = gains_source(args)
    if gfile is not None:
        plant, name = gfile.differences(problem)
        if plant:
            raise ParameterError(
                f"--gains {args.gains!r} was written for another plant: {'; '.join(plant)}. "
                f"Checking them against {problem.name} would test gains designed for another "
                "robot or sole; give them as --f1 F1 --f2 F2 --k K to check them anyway."
            )
        if name:
            warn(f"--gains {args.gains!r} was written for {name[0]}; same robot and stiffness, "
                 "checking them against this problem's goals.")
    t0 = time.perf_counter()
    report = check_goals(problem, gains)
    elapsed = time.perf_counter() - t0
    lines = list(report.lines)
    failures = [report.message.replace("\n", "; ")] if report.message else []
    outside = gains_outside_bounds(problem, gains)
    if outside:
        line = f"bounds FAILS: {', '.join(outside)} ([bounds] of the problem)"
        lines.append(line)
        failures.append(line)
    useless = usefulness_line({"certified_decay_rate": report.decay_rate,
                               "upper_bound": problem.decay_bound})
    if useless is not None:
        lines.append(useless.strip())
    text = [f"synth check: {problem.name}, gains (f1, f2, k) = {gains.as_tuple()!r}"]
    text += [f"  {line}" for line in lines]
    if not failures:
        text.append(f"  all goals hold (certified in {1e3 * elapsed:.0f} ms)")
        emit("\n".join(text))
        return 0
    emit("\n".join(text))
    print(f"synth check: FAILED: {'; '.join(failures)}", file=real_stderr())
    return 1

