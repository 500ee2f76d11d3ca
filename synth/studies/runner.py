"""Run a study: chunk the cases, farm them out, stream the rows to disk, resume.

Executors
---------
* **local** (default): ``workers`` processes (default: every core this process may use),
  started with ``spawn`` so that no solver state or thread is inherited from the parent. Each
  runs one chunk at a time over its own pipe, so a worker that dies (a crash in native code,
  the kernel's out-of-memory killer) names the chunk it was running: that chunk's cases are
  run again one by one in a new worker, a case that kills its worker is retried once and then
  recorded with status ``crashed``, and the rest of the study goes on. Workers end with the
  process that started them, even on ``kill -9`` (``PR_SET_PDEATHSIG`` on Linux, and a thread
  that watches the parent everywhere).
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
interrupted run loses little. Towards the end chunks shrink (none holds more than
``1/(2 workers)`` of the cases left, down to 2 syntheses or 50 certifications), so that no
worker idles while another finishes a long last chunk.

Rows are written by the calling process only, one Parquet part per finished chunk
(:class:`~synth.studies.results.ResultStore`), so an interrupted run leaves every finished
chunk on disk and re-running the same call does the rest.
"""

from __future__ import annotations

import collections
import math
import os
import pickle
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from synth.errors import (
    ExecutionError,
    InfeasibleIntervalError,
    ParameterError,
    SolverError,
)
from synth.problem import Problem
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
    base : Problem
        The study's base problem (a small frozen dataclass; every case keeps its tables).
    gains : tuple of float or None
        ``(f1, f2, k)`` for ``evaluate``; None for ``synthesize``.
    cases : tuple of tuple
        ``(index, M, g, l, J1, J2, K_min, K_max, period, delay)`` per case (units as in
        :class:`~synth.studies.spec.Case`; period and delay NaN for a continuous controller).
    """

    mode: str
    allow_limited: bool
    base: Problem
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
    n_crashed : int
        Cases of this call recorded as ``crashed``: they killed their worker process twice.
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
    n_crashed: int = 0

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
    idx, M, g, l, J1, J2, K_min, K_max, period, delay = case
    nan = math.nan
    return {
        "case": int(idx), "status": "error", "M": M, "g": g, "l": l, "J1": J1, "J2": J2,
        "K_min": K_min, "K_max": K_max, "period": period, "delay": delay, "Mgl": M * g * l,
        "K_centre": 0.5 * (K_min + K_max),
        "K_width": K_max - K_min, "f1": nan, "f2": nan, "k": nan, "certified_decay_rate": nan,
        "refuted_decay_rate": nan, "worst_case_K": nan, "upper_bound": nan, "gap": nan,
        "binding": "", "certified_min_damping": nan, "certified_max_frequency": nan,
        "certified_gain_tolerance": nan, "goals_hold": None, "goals_failed": "",
        "solver_status": "", "error": "", "wall_time": nan, "cpu_time": nan,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }


def _num(x: float | None) -> float:
    return math.nan if x is None else float(x)


def _fill(row: dict[str, Any], analysis: Any) -> None:
    """Row values from an analysis: the decay certificate always; the goal columns when the
    analysis holds a goal analysis (a base problem with ``[goals]``)."""
    from synth.report.summary import analysis_record

    rec = analysis_record(analysis, sections=False)
    g = rec["gains"]
    row.update(f1=g["f1"], f2=g["f2"], k=g["k"],
               certified_decay_rate=rec["certified_decay_rate"],
               refuted_decay_rate=rec.get("refuted_decay_rate", math.nan),
               worst_case_K=rec.get("worst_case_K", math.nan), upper_bound=rec["upper_bound"],
               gap=rec["gap"], binding=rec.get("binding_condition", ""))
    goals = analysis.regions
    if goals is not None:
        tol = goals.certified_gain_tolerance
        row.update(certified_min_damping=_num(goals.damping.value),
                   certified_max_frequency=_num(goals.frequency.value),
                   certified_gain_tolerance=_num(tol),
                   goals_hold=goals.holds,
                   goals_failed=", ".join(c.name for c in goals.failures))


def _run_case(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    from synth.analysis.analyze import analyze
    from synth.model.parameters import Gains
    from synth.studies.spec import case_problem
    from synth.synthesis import synthesize, synthesize_limited

    row = _nan_row(case)
    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        problem = case_problem(task.base, case)
        row["Mgl"] = problem.robot.Mgl
        row["upper_bound"] = problem.decay_bound
        if task.mode == "synthesize":
            with _SOLVE_LOCK:
                result = (synthesize_limited if task.allow_limited else synthesize)(problem)
            _fill(row, result.analysis)
            row["solver_status"] = result.stats.status.value
            row["status"] = "certified" if result.converged else "limited"
        else:
            if task.gains is None:
                raise ParameterError("evaluate mode needs fixed gains (f1, f2, k).")
            analysis = analyze(problem, Gains(*task.gains), regions=False)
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


CaseRunner = Callable[[ChunkTask, tuple[Any, ...]], dict[str, Any]]
"""Signature of a case runner: ``(task, case) -> row``, see :func:`run_chunk`."""


def run_chunk(task: ChunkTask, *, case_runner: CaseRunner | None = None) -> list[dict[str, Any]]:
    """Run every case of a chunk; one row per case, failures included.

    This is the function workers execute. It never raises for a failing case: the row records
    the status and the error text.

    Parameters
    ----------
    task : ChunkTask
        The chunk.
    case_runner : callable, optional
        ``case_runner(task, case) -> row`` runs one case; default synth's own (synthesis or
        certification as ``task.mode`` says). For a process pool or Dask it must be an
        importable module-level function.

    Returns
    -------
    list of dict
        Rows with the columns of :data:`synth.studies.results.SCHEMA`, in case order.
    """
    run = _run_case if case_runner is None else case_runner
    return [run(task, c) for c in task.cases]


def _chunk_size(mode: str, n_pending: int, workers: int, requested: int | None) -> int:
    if requested is not None:
        return requested
    share = math.ceil(n_pending / max(1, workers * _CHUNKS_PER_WORKER))
    return max(_MIN_CHUNK[mode], min(_MAX_CHUNK[mode], share))


def make_tasks(spec: StudySpec, *, skip: frozenset[int] = frozenset(),
               chunk_size: int, taper: int = 0) -> list[ChunkTask]:
    """Split the study's pending cases into tasks.

    Parameters
    ----------
    spec : StudySpec
        The study.
    skip : frozenset of int, optional
        Case indices already done.
    chunk_size : int
        Cases per task, >= 1.
    taper : int, optional
        Number of parallel slots; if > 0, no task holds more than ``1/(2 taper)`` of the cases
        not yet handed out (and no fewer than a quarter of the mode's minimum chunk), so that
        the last tasks are small and the slots finish together. 0 (default): all tasks hold
        ``chunk_size`` cases but the last.

    Returns
    -------
    list of ChunkTask
        Tasks in case order.
    """
    gains = spec.gains.as_tuple() if spec.gains is not None else None
    pending = [c.as_tuple() for c in spec.cases if c.index not in skip]
    tail = math.ceil(_MIN_CHUNK[spec.mode] / 4)
    tasks, i = [], 0
    while i < len(pending):
        size = chunk_size
        if taper > 0:
            size = min(size, max(tail, math.ceil((len(pending) - i) / (2 * taper))))
        tasks.append(ChunkTask(spec.mode, spec.allow_limited, spec.base, gains,
                               tuple(pending[i:i + size])))
        i += size
    return tasks


# ---------------------------------------------------------------- local worker processes

_PR_SET_PDEATHSIG = 1
_PARENT_POLL_S = 0.5
_STOP_TIMEOUT_S = 5.0
_MAX_START_FAILURES = 3
"""Workers that die before they are ready, in a row, before the pool gives up."""
_MAX_CRASHES_BEFORE_A_ROW = 3
"""Cases recorded ``crashed`` before any case succeeded, before the pool gives up: then the
workers are broken, not the cases."""


def _die_with_parent(parent_pid: int, *, pdeathsig: bool = True) -> None:
    """Make this worker end when the process that started it ends, even on ``kill -9``.

    On Linux the kernel sends SIGKILL at the parent's death (``prctl(PR_SET_PDEATHSIG)``;
    ``pdeathsig=False`` skips it); the parent is checked right after, in case it died before
    the call. Linux sends it when the *thread* that started the worker ends, so workers are
    started and stopped in the thread that called :func:`run_study`. Everywhere, a daemon
    thread also polls ``os.getppid()`` and exits once the parent is gone.
    """
    if pdeathsig and sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the thread below still watches
            pass
    if os.getppid() != parent_pid:
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(_PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="synth-parent-watch", daemon=True).start()


def _worker_main(conn: Any, parent_pid: int, case_runner: CaseRunner | None) -> None:
    """Body of a local worker process: run the chunks it receives until told to stop."""
    # Ctrl-C reaches the whole process group; the parent handles it and stops the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # SIG_IGN and blocked signals survive fork and exec: a parent started with SIGTERM ignored
    # (nohup-like launchers, some job runners) would hand that on. SIGTERM must end a worker.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
    _die_with_parent(parent_pid)
    conn.send(("ready", os.getpid()))
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if task is None:
            return
        try:
            reply = ("rows", run_chunk(task, case_runner=case_runner))
        except Exception as exc:  # a case runner that raises: report, do not die silently
            reply = ("error", f"{type(exc).__name__}: {exc}")
        conn.send(reply)


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "exit status unknown"
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


@dataclass(slots=True)
class _Worker:
    proc: Any
    conn: Any
    ready: bool = False
    unit: tuple[ChunkTask, int] | None = None


def _crashed_row(case: tuple[Any, ...], why: str, worker: str) -> dict[str, Any]:
    row = _nan_row(case)
    row.update(status="crashed", worker=worker,
               error=f"worker process died ({why}) twice running this case alone")
    return row


def _local(tasks: list[ChunkTask], workers: int,
           case_runner: CaseRunner | None) -> Generator[list[dict[str, Any]], None, None]:
    """Run chunks on ``workers`` spawned processes; isolate cases that kill their worker.

    A worker runs one chunk at a time, so a dead worker names the chunk it was running. That
    chunk's cases are queued again one by one (first in line); a single case that kills its
    worker is retried once, then yields a ``crashed`` row. A new worker replaces each dead one.
    """
    import multiprocessing
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context("spawn")
    # (task, deaths): deaths counts workers this single-case task has killed already.
    queue: collections.deque[tuple[ChunkTask, int]] = collections.deque((t, 0) for t in tasks)
    pool: list[_Worker] = []
    start_failures = n_crashed = n_rows = 0

    def spawn() -> None:
        parent, child = ctx.Pipe(duplex=True)
        # Not daemonic, so that a case may start processes of its own; the finally clause
        # below, PR_SET_PDEATHSIG and the parent watcher end every worker.
        proc = ctx.Process(target=_worker_main, args=(child, os.getpid(), case_runner),
                           name="synth-study-worker")
        proc.start()
        child.close()
        pool.append(_Worker(proc, parent))

    def busy() -> int:
        return sum(w.unit is not None for w in pool)

    def feed(w: _Worker) -> bool:
        """Send ``w`` the next unit; False if ``w`` is gone (the unit stays queued)."""
        if queue:
            unit = queue.popleft()
            try:
                w.conn.send(unit[0])
            except OSError:
                queue.appendleft(unit)
                return False
            w.unit = unit
        return True

    def bury(w: _Worker) -> list[dict[str, Any]]:
        """Handle the death of ``w``; return the rows of cases it proved to crash."""
        nonlocal start_failures, n_crashed
        pool.remove(w)
        w.proc.join(_STOP_TIMEOUT_S)
        why = _describe_exit(w.proc.exitcode)
        w.conn.close()
        rows: list[dict[str, Any]] = []
        if not w.ready:
            start_failures += 1
            if start_failures >= _MAX_START_FAILURES:
                raise ExecutionError(
                    f"worker processes die while starting ({why}, {start_failures} times). "
                    "Check that synth imports in a fresh python; a script that starts a study "
                    "must guard it with if __name__ == '__main__':. Finished chunks are saved; "
                    "run again to resume, or use --workers 0."
                )
        elif w.unit is not None:
            task, deaths = w.unit
            if len(task.cases) > 1:  # find the case: run this chunk's cases one by one
                queue.extendleft(
                    (replace(task, cases=(c,)), 0) for c in reversed(task.cases))
            elif deaths == 0:  # retry once
                queue.appendleft((task, 1))
            else:
                rows.append(_crashed_row(task.cases[0], why,
                                         f"{socket.gethostname()}:{w.proc.pid}"))
                n_crashed += 1
        if queue and len(pool) < workers:
            spawn()
        return rows

    finished = False
    try:
        for _ in range(min(workers, len(queue))):
            spawn()
        while queue or busy():
            if not pool:
                spawn()
            ready = wait([w.conn for w in pool] + [w.proc.sentinel for w in pool])
            for w in list(pool):
                if w not in pool or (w.conn not in ready and w.proc.sentinel not in ready):
                    continue
                try:
                    kind, payload = w.conn.recv()
                except (EOFError, OSError):  # died (its pipe closed)
                    crashed = bury(w)
                    if crashed:
                        yield crashed
                        if n_rows == 0 and n_crashed >= _MAX_CRASHES_BEFORE_A_ROW:
                            raise ExecutionError(
                                f"every case so far killed its worker process "
                                f"({crashed[0]['error']}; {n_crashed} cases), so the workers "
                                "are broken, not the cases. Check that synth runs in a fresh "
                                "python (for example synth run on one case), or use "
                                "--workers 0 to see the crash. The crashed cases are saved."
                            ) from None
                    continue
                if kind == "error":
                    raise ExecutionError(
                        f"a worker process failed running a chunk ({payload}): the case "
                        "runner raised instead of recording the case. Finished chunks are "
                        "saved; run the same command again to resume.")
                if kind == "ready":
                    w.ready, start_failures = True, 0
                else:
                    w.unit = None
                # Keep the worker busy while the rows are written.
                alive = feed(w)
                if kind == "rows":
                    n_rows += len(payload)
                    yield payload
                if not alive:
                    bury(w)
        finished = True
    finally:
        for w in pool:
            if finished and w.proc.is_alive():
                try:
                    w.conn.send(None)
                except OSError:
                    w.proc.terminate()
            else:
                # Interrupted or failed: stop now instead of finishing queued chunks (their
                # rows would be thrown away anyway).
                w.proc.terminate()
        for w in pool:
            w.proc.join(_STOP_TIMEOUT_S)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join()
            w.conn.close()


# ---------------------------------------------------------------- Dask

_CONNECT_TIMEOUT = "10s"


def _connect(scheduler: Any) -> tuple[Any, bool]:
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        return Client(scheduler, set_as_default=False, timeout=_CONNECT_TIMEOUT), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise ExecutionError(
            f"cannot reach the Dask scheduler at {scheduler!r} ({type(exc).__name__}: {exc}). "
            "Check the address (for example tcp://127.0.0.1:8786) and that `dask scheduler` "
            "runs there and is reachable from here, or drop --scheduler to run on local "
            "processes."
        ) from None


def _dask(tasks: list[ChunkTask], client: Any,
          case_runner: CaseRunner | None) -> Generator[list[dict[str, Any]], None, None]:
    from distributed import as_completed

    futures = client.map(run_chunk, tasks, case_runner=case_runner, pure=False)
    try:
        for fut in as_completed(futures, loop=client.loop):
            try:
                rows = fut.result()
            except Exception as exc:  # raised on the worker, e.g. synth missing there
                raise ExecutionError(
                    f"a Dask task failed on the cluster ({type(exc).__name__}: {exc}). Finished "
                    "chunks are saved; check that the workers have synth installed and that "
                    "none ran out of memory, then run the same command again to resume."
                ) from None
            yield rows
    finally:
        client.cancel(futures)


def _inline(tasks: list[ChunkTask],
            case_runner: CaseRunner | None) -> Generator[list[dict[str, Any]], None, None]:
    for t in tasks:
        yield run_chunk(t, case_runner=case_runner)


def _check_case_runner(case_runner: Any, *, portable: bool) -> None:
    if case_runner is None:
        return
    if not callable(case_runner):
        raise ParameterError(f"case_runner must be callable, got {type(case_runner).__name__}.")
    if portable:
        try:
            pickle.dumps(case_runner)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise ParameterError(
                f"case_runner {case_runner!r} cannot be sent to worker processes ({exc}). Give "
                "an importable module-level function, or run with workers=0."
            ) from None


def run_study(
    spec: StudySpec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: Any = None,
    chunk_size: int | None = None,
    progress: Callable[[int], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    case_runner: CaseRunner | None = None,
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
    case_runner : callable, optional
        ``case_runner(task, case) -> row`` instead of synth's own case runner (see
        :func:`run_chunk`); an importable module-level function unless ``workers=0``.

    Returns
    -------
    StudyRun
        Counts, executor and timing.

    Raises
    ------
    ProblemFileError
        If ``out_dir`` holds another study.
    ParameterError
        For a bad ``workers``, ``chunk_size`` or ``case_runner``.
    ExecutionError
        If ``out_dir`` is locked by another run or cannot be written, the Dask scheduler is
        unreachable, a Dask task fails, or local workers cannot start (finished chunks stay
        saved). A case that kills its local worker does not raise: it is retried once alone,
        then recorded with status ``crashed``.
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
    from synth.studies.results import ResultStore  # not at the top: workers need no pyarrow

    t0 = time.perf_counter()
    n_workers = default_workers() if workers is None else workers
    _check_case_runner(case_runner, portable=scheduler is not None or n_workers > 0)
    meta = {"name": spec.name, "mode": spec.mode, "method": spec.method,
            "varied": list(spec.varied), "n_cases": spec.n_cases, "seed": spec.seed,
            "fingerprint": spec.fingerprint(), "source": spec.source,
            "description": spec.description}
    out = Path(out_dir)
    client, own_client = _connect(scheduler) if scheduler is not None else (None, False)
    n_crashed = 0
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
            # Chosen sizes taper off at the end; a size the caller gives is kept as given.
            tasks = make_tasks(spec, skip=skip, chunk_size=size,
                               taper=slots if chunk_size is None else 0)
            if on_start is not None:
                on_start(n_pending, len(skip))
            if tasks:
                if client is not None:
                    stream = _dask(tasks, client, case_runner)
                elif n_workers == 0:
                    stream = _inline(tasks, case_runner)
                else:
                    stream = _local(tasks, n_workers, case_runner)
                try:
                    for rows in stream:
                        store.write(rows)
                        n_crashed += sum(r["status"] == "crashed" for r in rows)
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
                    wall_time=time.perf_counter() - t0, n_crashed=n_crashed)
