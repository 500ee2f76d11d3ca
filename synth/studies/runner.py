"""Run a study: chunk the cases, farm them out, stream the rows to disk, resume.

Executors
---------
* **local** (default): a :class:`concurrent.futures.ProcessPoolExecutor` with ``workers``
  processes (default: every core this process may use), started with ``spawn`` so that no
  solver state or thread is inherited from the parent.
* **dask**: ``scheduler="tcp://host:8786"`` submits the same chunks to an existing
  ``dask.distributed`` cluster and collects them with ``as_completed``. The workers need
  ``synth`` installed; nothing else changes.
* **inline**: ``workers=0`` runs the chunks in the calling process (debugging, benchmarks).

What travels
------------
A task is a :class:`ChunkTask`: the mode, gain bounds, solver options, fixed gains and a tuple
of plain case tuples -- a few hundred bytes per case, never a solver. Each worker process builds
its CasADi solvers on first use and keeps them (``functools.lru_cache`` in
:func:`synth.formulations.robust_nlp.decay_nlp`), so a solver is built once per worker
and node count, not once per task.

Chunking
--------
A synthesis takes 20-80 ms and a certificate about 1 ms, while a task costs milliseconds to
schedule (more through Dask). Chunks therefore hold at least ``8`` syntheses or ``200``
certifications, and otherwise about ``1/16`` of a worker's share (at most 32 syntheses or
5000 certifications), so that the work still balances, the progress bar moves and an
interrupted run loses little.

Rows are written by the calling process only, one Parquet part per finished chunk
(:class:`~synth.studies.results.ResultStore`), so an interrupted run leaves every finished
chunk on disk and re-running the same call does the rest.
"""

from __future__ import annotations

import math
import os
import socket
import threading
import time
from collections.abc import Callable, Generator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from synth.errors import (
    InfeasibleIntervalError,
    ParameterError,
    ProblemFileError,
    SolverError,
)
from synth.problem import GainBounds, SolverOptions
from synth.studies.results import ResultStore
from synth.studies.spec import StudySpec

__all__ = ["ChunkTask", "StudyRun", "default_workers", "make_tasks", "run_chunk", "run_study"]

_MIN_CHUNK = {"synthesize": 8, "evaluate": 200}
_MAX_CHUNK = {"synthesize": 32, "evaluate": 5000}
_CHUNKS_PER_WORKER = 16
_SOLVE_LOCK = threading.Lock()
"""Serialises solves within one process: a Dask worker may run tasks in several threads, and
the cached CasADi solver objects are shared by them."""


@dataclass(frozen=True, slots=True)
class ChunkTask:
    """A chunk of cases and everything needed to run them; plain data, cheap to pickle.

    Parameters
    ----------
    mode : str
        ``"synthesize"`` or ``"evaluate"``.
    allow_limited : bool
        Accept gains from solves that hit the iteration limit (``synthesize`` only).
    bounds : tuple of float
        :class:`~synth.problem.GainBounds` field values, in field order.
    solver : tuple
        :class:`~synth.problem.SolverOptions` field values, in field order.
    gains : tuple of float or None
        ``(f1, f2, k)`` for ``evaluate``; None for ``synthesize``.
    cases : tuple of tuple
        ``(index, M, g, l, J1, J2, K_min, K_max)`` per case (units as in
        :class:`~synth.studies.spec.Case`).
    """

    mode: str
    allow_limited: bool
    bounds: tuple[float, ...]
    solver: tuple[Any, ...]
    gains: tuple[float, float, float] | None
    cases: tuple[tuple[Any, ...], ...]


@dataclass(frozen=True, slots=True)
class StudyRun:
    """What a call of :func:`run_study` did.

    Parameters
    ----------
    out_dir : pathlib.Path
        The results directory.
    n_cases : int
        Cases in the study.
    n_skipped : int
        Cases already on disk from an earlier run, not run again.
    n_run : int
        Cases run by this call.
    complete : bool
        Whether every case now has a row (``results.parquet`` written).
    executor : str
        ``"inline"``, ``"local:N"`` or ``"dask:ADDRESS"``.
    chunk_size : int
        Cases per task.
    n_tasks : int
        Tasks submitted.
    wall_time : float
        Wall-clock time of the call, s.
    """

    out_dir: Path
    n_cases: int
    n_skipped: int
    n_run: int
    complete: bool
    executor: str
    chunk_size: int
    n_tasks: int
    wall_time: float

    @property
    def rate(self) -> float:
        """Cases run per second of wall time (0 if none ran)."""
        return self.n_run / self.wall_time if self.n_run and self.wall_time > 0 else 0.0


def default_workers() -> int:
    """Number of cores this process may use (at least 1).

    Returns
    -------
    int
        ``len(os.sched_getaffinity(0))`` where available, else ``os.cpu_count()``.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def _nan_row(case: tuple[Any, ...]) -> dict[str, Any]:
    idx, M, g, l, J1, J2, K_min, K_max = case
    nan = math.nan
    return {
        "case": int(idx), "status": "error", "M": M, "g": g, "l": l, "J1": J1, "J2": J2,
        "K_min": K_min, "K_max": K_max, "Mgl": M * g * l, "K_centre": 0.5 * (K_min + K_max),
        "K_width": K_max - K_min, "f1": nan, "f2": nan, "k": nan, "certified_decay_rate": nan,
        "refuted_decay_rate": nan, "worst_case_K": nan, "upper_bound": nan, "gap": nan,
        "binding": "", "solver_status": "", "error": "", "wall_time": nan, "cpu_time": nan,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }


def _fill(row: dict[str, Any], analysis: Any) -> None:
    from synth.report.summary import analysis_record

    rec = analysis_record(analysis)
    g = rec["gains"]
    row.update(f1=g["f1"], f2=g["f2"], k=g["k"],
               certified_decay_rate=rec["certified_decay_rate"],
               refuted_decay_rate=rec.get("refuted_decay_rate", math.nan),
               worst_case_K=rec.get("worst_case_K", math.nan), upper_bound=rec["upper_bound"],
               gap=rec["gap"], binding=rec.get("binding_condition", ""))


def _run_case(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    from synth.analysis.analyze import analyze
    from synth.model.parameters import Gains, Robot, StiffnessInterval
    from synth.problem import Problem
    from synth.synthesis import synthesize, synthesize_limited

    row = _nan_row(case)
    t0, c0 = time.perf_counter(), time.thread_time()
    _, M, g, l, J1, J2, K_min, K_max = case
    try:
        robot = Robot(M=M, g=g, l=l, J1=J1, J2=J2)
        row["Mgl"] = robot.Mgl
        if K_min <= robot.Mgl:
            raise InfeasibleIntervalError(
                f"K_min = {K_min!r} N m/rad is not above Mgl = M*g*l = {robot.Mgl!r} N m/rad: "
                "no gains stabilise a sole with K <= Mgl."
            )
        row["upper_bound"] = robot.foot_mode(K_min)
        problem = Problem(robot, StiffnessInterval(K_min, K_max), bounds=GainBounds(*task.bounds),
                          solver=SolverOptions(*task.solver), name=f"case {case[0]}")
        if task.mode == "synthesize":
            with _SOLVE_LOCK:
                result = (synthesize_limited if task.allow_limited else synthesize)(problem)
            _fill(row, result.analysis)
            row["solver_status"] = result.stats.status.value
            row["status"] = "certified" if result.converged else "limited"
        else:
            if task.gains is None:
                raise ParameterError("evaluate mode needs fixed gains (f1, f2, k).")
            analysis = analyze(problem, Gains(*task.gains))
            _fill(row, analysis)
            row["status"] = "certified" if analysis.robustly_stable else "unstable"
    except InfeasibleIntervalError as exc:
        row.update(status="infeasible", error=str(exc))
    except ParameterError as exc:
        row.update(status="invalid", error=str(exc))
    except SolverError as exc:
        status = getattr(exc.status, "value", exc.status)
        row.update(status="failed", error=str(exc), solver_status=str(status or ""))
    except Exception as exc:  # a study records any failure of one case and goes on
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
    row["wall_time"] = time.perf_counter() - t0
    row["cpu_time"] = time.thread_time() - c0
    return row


def run_chunk(task: ChunkTask) -> list[dict[str, Any]]:
    """Run every case of a chunk; one row per case, failures included.

    This is the function workers execute. It never raises for a failing case: the row records
    the status and the error text.

    Parameters
    ----------
    task : ChunkTask
        The chunk.

    Returns
    -------
    list of dict
        Rows with the columns of :data:`synth.studies.results.SCHEMA`, in case order.
    """
    return [_run_case(task, c) for c in task.cases]


def _chunk_size(mode: str, n_pending: int, workers: int, requested: int | None) -> int:
    if requested is not None:
        return requested
    share = math.ceil(n_pending / max(1, workers * _CHUNKS_PER_WORKER))
    return max(_MIN_CHUNK[mode], min(_MAX_CHUNK[mode], share))


def make_tasks(spec: StudySpec, *, skip: frozenset[int] = frozenset(),
               chunk_size: int) -> list[ChunkTask]:
    """Split the study's pending cases into tasks.

    Parameters
    ----------
    spec : StudySpec
        The study.
    skip : frozenset of int, optional
        Case indices already done.
    chunk_size : int
        Cases per task, >= 1.

    Returns
    -------
    list of ChunkTask
        Tasks in case order.
    """
    b, s = spec.base.bounds, spec.base.solver
    bounds = tuple(getattr(b, f.name) for f in fields(GainBounds))
    solver = tuple(getattr(s, f.name) for f in fields(SolverOptions))
    gains = spec.gains.as_tuple() if spec.gains is not None else None
    pending = [c.as_tuple() for c in spec.cases if c.index not in skip]
    return [ChunkTask(spec.mode, spec.allow_limited, bounds, solver, gains,
                      tuple(pending[i:i + chunk_size]))
            for i in range(0, len(pending), chunk_size)]


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _local(tasks: list[ChunkTask], workers: int) -> Generator[list[dict[str, Any]], None, None]:
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    before = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx,
                               initializer=_ignore_sigint)
    finished_all = False
    try:
        pending = {pool.submit(run_chunk, t) for t in tasks}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                yield fut.result()
        finished_all = True
    except BrokenProcessPool as exc:
        raise SolverError(
            f"a worker process died ({exc}). Finished chunks are saved; run the same command "
            "again to resume, or use --workers 0 to find the case. (A script that starts a "
            "study must guard it with if __name__ == '__main__':.)"
        ) from None
    finally:
        if not finished_all:
            # Interrupted or failed: stop the workers now instead of letting them finish the
            # queued chunks (their rows would be thrown away anyway).
            for proc in set(multiprocessing.active_children()) - before:
                proc.terminate()
        pool.shutdown(wait=finished_all, cancel_futures=True)


def _connect(scheduler: Any) -> tuple[Any, bool]:
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        return Client(scheduler, set_as_default=False, timeout="10s"), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise ProblemFileError(
            f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}. Check the address "
            "(for example tcp://127.0.0.1:8786) and that the scheduler is running."
        ) from None


def _dask(tasks: list[ChunkTask], client: Any) -> Generator[list[dict[str, Any]], None, None]:
    from distributed import as_completed

    futures = client.map(run_chunk, tasks, pure=False)
    try:
        for fut in as_completed(futures, loop=client.loop):
            try:
                rows = fut.result()
            except Exception as exc:  # raised on the worker, e.g. synth missing there
                raise SolverError(
                    f"a Dask task failed on the cluster ({type(exc).__name__}: {exc}). Finished "
                    "chunks are saved; check that the workers have synth installed, then run "
                    "the same command again to resume."
                ) from exc
            yield rows
    finally:
        client.cancel(futures)


def _inline(tasks: list[ChunkTask]) -> Generator[list[dict[str, Any]], None, None]:
    for t in tasks:
        yield run_chunk(t)


def run_study(
    spec: StudySpec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: Any = None,
    chunk_size: int | None = None,
    progress: Callable[[int], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> StudyRun:
    """Run the pending cases of a study and stream their rows to ``out_dir``.

    Parameters
    ----------
    spec : StudySpec
        The study (from :func:`~synth.studies.spec.load_study`).
    out_dir : str or pathlib.Path
        Results directory. If it holds an earlier run of the same study, finished cases are
        skipped; a different study there is an error.
    workers : int, optional
        Local worker processes; default every usable core. ``0`` runs inline in this process.
        Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        Address of an existing Dask scheduler (or a connected client) to run on instead.
    chunk_size : int, optional
        Cases per task; by default chosen so that no task is tiny (see the module docstring).
    progress : callable, optional
        Called with the number of cases just finished, after each chunk is on disk.
    on_start : callable, optional
        Called once with ``(n_pending, n_done)`` before any work, e.g. to size a progress bar.

    Returns
    -------
    StudyRun
        Counts, executor and timing.

    Raises
    ------
    ProblemFileError
        If ``out_dir`` holds another study or is in use, or the scheduler is unreachable.
    ParameterError
        For a bad ``workers`` or ``chunk_size``.
    SolverError
        If a worker process dies (finished chunks stay saved).
    KeyboardInterrupt
        Passed on after cancelling pending work; the finished chunks stay saved.
    """
    if not isinstance(spec, StudySpec):
        raise TypeError(f"run_study expects a StudySpec, got {type(spec).__name__}.")
    for name, val in (("workers", workers), ("chunk_size", chunk_size)):
        if val is not None and (isinstance(val, bool) or not isinstance(val, int) or val < 0
                                or (name == "chunk_size" and val == 0)):
            kind = "positive" if name == "chunk_size" else "non-negative"
            raise ParameterError(f"{name} must be a {kind} integer, got {val!r}.")
    t0 = time.perf_counter()
    n_workers = default_workers() if workers is None else workers
    meta = {"name": spec.name, "mode": spec.mode, "method": spec.method,
            "varied": list(spec.varied), "n_cases": spec.n_cases, "seed": spec.seed,
            "fingerprint": spec.fingerprint(), "source": spec.source,
            "description": spec.description}
    out = Path(out_dir)
    client, own_client = _connect(scheduler) if scheduler is not None else (None, False)
    try:
        with ResultStore(out, meta) as store:
            skip = store.done
            n_pending = spec.n_cases - len(skip)
            if client is not None:
                executor = f"dask:{client.scheduler.address}"
                slots = sum(client.nthreads().values()) or 1
            elif n_workers == 0:
                executor, slots = "inline", 1
            else:
                executor, slots = f"local:{n_workers}", n_workers
            size = _chunk_size(spec.mode, n_pending, slots, chunk_size)
            tasks = make_tasks(spec, skip=skip, chunk_size=size)
            if on_start is not None:
                on_start(n_pending, len(skip))
            if tasks:
                if client is not None:
                    stream = _dask(tasks, client)
                elif n_workers == 0:
                    stream = _inline(tasks)
                else:
                    stream = _local(tasks, n_workers)
                try:
                    for rows in stream:
                        store.write(rows)
                        if progress is not None:
                            progress(len(rows))
                finally:
                    stream.close()
            n_run = store.n_done - len(skip)
            complete = store.finalize()
    finally:
        if own_client:
            client.close()
    return StudyRun(out_dir=out, n_cases=spec.n_cases, n_skipped=len(skip), n_run=n_run,
                    complete=complete, executor=executor, chunk_size=size, n_tasks=len(tasks),
                    wall_time=time.perf_counter() - t0)
