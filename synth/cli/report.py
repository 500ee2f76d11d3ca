"""``synth report PROBLEM.toml --out DIR [--study STUDY_DIR ...]``: write the HTML + Markdown
report with figures, optionally with a section for each finished (or interrupted) study."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from synth.report.section import ReportSection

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
    parser.add_argument("--study", action="append", default=None, metavar="STUDY_DIR",
                        help="results folder of a `synth study` run to include (repeatable)")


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
    from synth.cli.common import emit, load, output_dir
    from synth.errors import ParameterError
    from synth.report.document import REPORT_FILES, build_report, check_report

    problem = load(args.problem)
    if not args.out.strip():  # never the current folder
        raise ParameterError("--out is empty: give the report folder, e.g. --out report.")
    check_report(problem, args.out)  # refused tables and an unusable folder: before any work
    output_dir(args.out, files=REPORT_FILES)  # files it will overwrite: regular files only
    studies = args.study or []
    argv = [args.problem, "--out", args.out]
    for d in studies:
        argv += ["--study", d]
    sections = tuple(study_section(Path(d), Path(args.out)) for d in studies)
    files = build_report(problem, args.out, command="synth report " + shlex.join(argv),
                         extra_sections=sections, progress=Progress())
    emit("\n".join([f"synth report: {problem.name}: wrote {len(files)} files to {args.out}",
                    *(f"  {f}" for f in files)]))
    return 0


class Progress:
    """Progress of a report on standard error: each step with the time so far, once the report
    has run for :attr:`after` seconds (a quick report prints nothing)."""

    after = 2.0

    def __init__(self) -> None:
        import time

        self._clock = time.perf_counter
        self._t0 = self._clock()
        self._pending: list[str] = []

    def __call__(self, step: str) -> None:
        """Report the start of a step.

        Parameters
        ----------
        step : str
            What starts.
        """
        elapsed = self._clock() - self._t0
        self._pending.append(step)
        if elapsed < self.after:
            return
        from synth.cli.common import real_stderr  # the terminal's stderr

        stream = real_stderr()
        for what in self._pending[:-1]:
            stream.write(f"synth report: done: {what}\n")
        stream.write(f"synth report: [{elapsed:5.1f} s] {self._pending[-1]}\n")
        stream.flush()
        self._pending.clear()


def study_section(study_dir: Path, out_dir: Path) -> ReportSection:
    """A report section for a study's results folder; its figures are copied into ``out_dir``.

    Parameters
    ----------
    study_dir : pathlib.Path
        Results folder written by ``synth study``.
    out_dir : pathlib.Path
        The report's output folder.

    Returns
    -------
    ReportSection
        Summary tables and figures of the study.

    Raises
    ------
    ProblemFileError
        If ``study_dir`` holds no study results.
    """
    from synth.errors import ProblemFileError
    from synth.report.document import prepare_output_dir
    from synth.report.section import ReportSection
    from synth.studies.summary import report_parts

    if not (study_dir / "study.json").is_file() and not (study_dir / "parts").is_dir():
        raise ProblemFileError(
            f"--study {str(study_dir)!r} is not a study results folder (no study.json or "
            "parts/). Give the --out folder of a `synth study` run."
        )
    prepare_output_dir(out_dir)
    # The figures are drawn into out_dir under safe names; the study folder is only read.
    title, markdown, images, anchor = report_parts(study_dir, out_dir)
    return ReportSection(title=title, markdown=markdown, images=images, id=anchor)
