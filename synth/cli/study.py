"""``synth study STUDY.toml --out DIR [--workers N | --scheduler ADDRESS]``: run a batch study.

Runs every case of a study file on all local cores (or ``N`` processes, or an existing Dask
cluster), streams one row per case to ``DIR``, and ends with a summary table and figures.
Re-running the same command resumes an interrupted study.
"""

from __future__ import annotations

import argparse

HELP = "run a batch study (grid or Monte Carlo) locally or on a Dask cluster, resumably"


def _count(option: str, text: str | None, *, least: int) -> int | None:
    """A whole-number option, checked when the command runs (one-line message, exit 2)."""
    from synth.errors import ParameterError

    if text is None:
        return None
    try:
        n = int(text)
    except ValueError:
        raise ParameterError(f"{option} expects a whole number, got {text!r}.") from None
    if not least <= n <= 1_000_000:
        raise ParameterError(f"{option} expects a number in [{least}, 1000000], got {text!r}.")
    return n


MAX_WORKERS = 256
"""Most local worker processes ``--workers`` starts."""


def _seconds(option: str, text: str | None) -> float | None:
    from synth.errors import ParameterError

    if text is None:
        return None
    try:
        x = float(text)
    except ValueError:
        raise ParameterError(f"{option} expects a time in seconds, got {text!r}; give for "
                             f"example {option} 30.") from None
    if not 0.0 < x <= 1e6:  # also NaN
        raise ParameterError(f"{option} expects a time in seconds, > 0 and <= 1e6, got "
                             f"{text!r}.")
    return x


def _folder(text: str) -> str:
    from synth.errors import ParameterError

    if not text.strip() or "\x00" in text:
        raise ParameterError(f"--out expects a folder name, got {text!r}; give for example "
                             "--out out/my_study.")
    return text


def _quiet_dask_logs() -> None:
    """Keep distributed's own log records (tracebacks of a lost connection) off stderr: the
    run ends with one message that says what happened."""
    import logging

    import distributed  # noqa: F401 - configures its loggers

    for name in list(logging.root.manager.loggerDict):
        if name.split(".")[0] in ("distributed", "tornado"):
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``synth study``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("study", help="study file (TOML), e.g. problems/studies/*.toml")
    parser.add_argument("--out", metavar="DIR", required=True,
                        help="results directory (re-use it to resume an interrupted study)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", metavar="N", default=None,
                       help="local worker processes (default: all cores; 0 = in this process)")
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="run on an existing Dask cluster, e.g. tcp://127.0.0.1:8786")
    parser.add_argument("--chunk-size", metavar="N", default=None,
                        help="cases per task (default: chosen so that no task is tiny)")
    parser.add_argument("--case-timeout", metavar="SECONDS", default=None,
                        help="time limit per case; a case that runs longer gets status "
                             "'timeout' (default: [run] case_timeout of the study file, or none)")
    parser.add_argument("--no-figures", action="store_true", help="skip the summary figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _on_sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    """Execute ``synth study``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        0 once every case has a row (failed, timed-out and crashed cases included); 1 if some
        case still has no row; 130 if interrupted. Execution failures (results folder locked
        or not writable, Dask scheduler unreachable or lost, a Dask task failed, workers that
        cannot start) raise :class:`~synth.errors.ExecutionError`, which
        :func:`synth.cli.main` turns into 3. Bad input (the study file, the options, a
        malformed scheduler address, a results folder synth did not write) raises
        :class:`~synth.errors.SynthInputError`: exit 2.
    """
    import signal

    from tqdm import tqdm

    from synth.cli.common import emit, real_stderr
    from synth.errors import ParameterError, SynthInputError
    from synth.studies.figures import write_figures
    from synth.studies.runner import run_study
    from synth.studies.spec import load_study
    from synth.studies.summary import format_summary, summarize_dir, write_summary

    out = _folder(args.out)
    workers = _count("--workers", args.workers, least=0)
    if workers is not None and workers > MAX_WORKERS:
        raise ParameterError(f"--workers expects at most {MAX_WORKERS} worker processes, got "
                             f"{workers}.")
    chunk_size = _count("--chunk-size", args.chunk_size, least=1)
    case_timeout = _seconds("--case-timeout", args.case_timeout)
    spec = load_study(args.study)  # every study-file error is raised here, before any work
    err = real_stderr()
    bar: list[tqdm] = []

    def on_start(n_pending: int, n_done: int) -> None:
        if n_done:
            print(f"resuming {spec.name!r}: {n_done} of {spec.n_cases} cases already in "
                  f"{args.out}", file=err)
        bar.append(tqdm(total=n_pending, unit="case", desc=spec.name, dynamic_ncols=True,
                        disable=args.no_progress or n_pending == 0, file=err,
                        smoothing=0.1))

    def on_notice(text: str) -> None:
        print(f"synth: warning: {text}", file=err)

    if args.scheduler is not None:
        _quiet_dask_logs()
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        result = run_study(spec, out, workers=workers, scheduler=args.scheduler,
                           chunk_size=chunk_size, on_start=on_start,
                           progress=lambda n: bar[0].update(n),
                           case_timeout=case_timeout, on_notice=on_notice)
    except KeyboardInterrupt:
        for b in bar:
            b.close()
        try:
            done = summarize_dir(args.out).n_rows
        except SynthInputError:
            done = 0
        print(f"synth: interrupted; {done} of {spec.n_cases} cases are saved in {args.out}. "
              "Run the same command again to resume.", file=err)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        for b in bar:  # before any error message
            b.close()
    figures = () if args.no_figures else write_figures(args.out)
    md, js = write_summary(args.out, figures=tuple(f"figures/{p.name}" for p in figures))
    lines = [format_summary(summarize_dir(args.out)), ""]
    ran = (f"ran {result.n_run} cases in {result.wall_time:.1f} s ({result.rate:.1f} cases/s) on "
           f"{result.executor}, {result.n_tasks} tasks of <= {result.chunk_size}")
    if result.n_skipped:
        ran += f"; {result.n_skipped} were already done"
    lines.append(ran)
    lines.append(f"results: {args.out}/results.parquet; summary: {md}, {js}")
    lines += [f"figure: {p}" for p in figures]
    emit("\n".join(lines))
    if result.n_crashed:
        print(f"synth: {result.n_crashed} cases killed their worker process twice and are "
              "recorded with status 'crashed' (see their error column).", file=err)
    if result.n_timeout:
        print(f"synth: {result.n_timeout} cases ran past the time limit of "
              f"{result.case_timeout:g} s and are recorded with status 'timeout'.",
              file=err)
    if not result.complete:
        print(f"synth: {spec.n_cases - result.n_skipped - result.n_run} cases have no row yet; "
              "run the same command again to finish.", file=err)
        return 1
    return 0
