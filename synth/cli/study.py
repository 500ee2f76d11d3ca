"""``synth study STUDY.toml --out DIR [--workers N | --scheduler ADDRESS]``: run a batch study.

Runs every case of a study file on all local cores (or ``N`` processes, or an existing Dask
cluster), streams one row per case to ``DIR``, and ends with a summary table and figures.
Re-running the same command resumes an interrupted study.
"""

from __future__ import annotations

import argparse

HELP = "run a batch study (grid or Monte Carlo) locally or on a Dask cluster, resumably"


def _count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {n}")
    return n


MAX_WORKERS = 256
"""Most local worker processes ``--workers`` starts."""


def _workers(text: str) -> int:
    n = _count(text)
    if n > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"expected at most {MAX_WORKERS} workers, got {n}")
    return n


def _address(text: str) -> str:
    if not text.strip() or any(c.isspace() for c in text) or len(text) > 300:
        raise argparse.ArgumentTypeError(
            f"expected a Dask scheduler address such as tcp://127.0.0.1:8786, got {text[:60]!r}")
    return text


def _positive(text: str) -> int:
    n = _count(text)
    if n == 0:
        raise argparse.ArgumentTypeError("expected a number >= 1, got 0")
    return n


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
    where.add_argument("--workers", metavar="N", type=_workers, default=None,
                       help="local worker processes (default: all cores; 0 = in this process)")
    where.add_argument("--scheduler", metavar="ADDRESS", type=_address, default=None,
                       help="run on an existing Dask cluster, e.g. tcp://127.0.0.1:8786")
    parser.add_argument("--chunk-size", metavar="N", type=_positive, default=None,
                        help="cases per task (default: chosen so that no task is tiny)")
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
        0 once every case has a row (failed and crashed cases included); 1 if some case still
        has no row; 130 if interrupted. Execution failures (results folder locked or not
        writable, Dask scheduler unreachable or a Dask task failed, workers that cannot start)
        raise :class:`~synth.errors.ExecutionError`, which :func:`synth.cli.main` turns into 3.
    """
    import signal

    from tqdm import tqdm

    from synth.cli.common import emit, real_stderr
    from synth.errors import ParameterError, SynthInputError
    from synth.studies.figures import write_figures
    from synth.studies.runner import run_study
    from synth.studies.spec import load_study
    from synth.studies.summary import format_summary, summarize_dir, write_summary

    if not args.out.strip():
        raise ParameterError("--out is empty: give the results folder, e.g. --out runs/study.")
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

    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        result = run_study(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                           chunk_size=args.chunk_size, on_start=on_start,
                           progress=lambda n: bar[0].update(n))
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
    if not result.complete:
        print(f"synth: {spec.n_cases - result.n_skipped - result.n_run} cases have no row yet; "
              "run the same command again to finish.", file=err)
        return 1
    return 0
