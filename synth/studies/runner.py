"""Run a study: chunk the cases, farm them out, stream the rows to disk, resume.

Executors
---------
* **local** (default): ``workers`` processes (default: every core this process may use),
  forked from a fork server (``spawn`` where there is none) so that no solver state or
  thread is inherited from the parent, and a new worker starts in milliseconds. Each
  runs one chunk at a time over its own pipe and says which case it starts, so a worker that
  dies (a crash in native code, the kernel's out-of-memory killer) names its case: that case
  runs again alone in a new worker, is retried once and then recorded with status
  ``crashed``, and the rest of its chunk and of the study goes on. Workers end with the
  process that started them, even on ``kill -9`` (``PR_SET_PDEATHSIG`` on Linux, and a thread
  that watches the parent everywhere).
* **dask**: ``scheduler="tcp://host:8786"`` submits the same chunks to an existing
  ``dask.distributed`` cluster and collects them with ``as_completed``. The workers need
  ``synth`` installed. Each Dask worker thread runs its chunks in a synth worker process of
  its own (:func:`_dask_chunk`), so crashes and hung cases are isolated exactly as on the
  local pool and never kill the Dask worker.
* **inline**: ``workers=0`` runs the chunks in the calling process (debugging, benchmarks).

Time limits
-----------
With ``case_timeout`` (``[run] case_timeout`` of the study file), a case still running at
the limit is stopped at its next Python instruction by a watchdog thread and gets a row with
status ``timeout``; on the local pool and under Dask a worker stuck in one native call is
also stopped by its parent shortly after (:func:`_hard_limit`).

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
import contextlib
import functools
import importlib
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
from synth.studies.spec import StudySpec, case_inputs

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
        ``(index, M, g, l, J1, J2, K_min, K_max, period, delay, ta, ts)`` per case (units as
        in :class:`~synth.studies.spec.Case`; period and delay NaN for a continuous
        controller, ta and ts NaN for the base problem's lags).
    case_timeout : float or None, optional
        Time limit per case, s; None (default) for none. A case that runs longer gets a row
        with status ``timeout`` (see :func:`run_chunk`).
    """

    mode: str
    allow_limited: bool
    base: Problem
    gains: tuple[float, float, float] | None
    cases: tuple[tuple[Any, ...], ...]
    case_timeout: float | None = None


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
    n_timeout : int
        Cases of this call recorded as ``timeout``: they ran past ``case_timeout``.
    case_timeout : float or None
        The time limit per case of this call, s (None: none).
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
    n_timeout: int = 0
    case_timeout: float | None = None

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
    idx, M, g, l, J1, J2, K_min, K_max, period, delay, ta, ts = case_inputs(case)
    nan = math.nan
    return {
        "case": int(idx), "status": "error", "M": M, "g": g, "l": l, "J1": J1, "J2": J2,
        "K_min": K_min, "K_max": K_max, "period": period, "delay": delay, "ta": ta, "ts": ts,
        "Mgl": M * g * l,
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


def _upper_bound(problem: Problem) -> float:
    """The proven bound on any gains' rate for a case, 1/s, before any analysis: ``w(K_min)``
    for the paper's loop (over the box with ``[uncertainty]``), the loop's own bound with lags
    of one time constant each (:meth:`synth.model.loop.Loop.decay_bound`), NaN otherwise."""
    if problem.actuator is None and problem.sensor is None:
        return problem.decay_bound
    if problem.lag_ranges:
        return math.nan
    return _num(problem.loop.decay_bound(problem.interval))


def _fill(row: dict[str, Any], analysis: Any) -> None:
    """Row values from an analysis: the decay certificate always; the goal columns when the
    analysis holds a goal analysis (a base problem with ``[goals]``)."""
    from synth.report.summary import analysis_record

    rec = analysis_record(analysis, sections=False)
    g = rec["gains"]
    row.update(f1=g["f1"], f2=g["f2"], k=g["k"],
               certified_decay_rate=rec["certified_decay_rate"],
               refuted_decay_rate=rec.get("refuted_decay_rate", math.nan),
               worst_case_K=rec.get("worst_case_K", math.nan),
               upper_bound=_num(rec["upper_bound"]), gap=_num(rec["gap"]),
               binding=rec.get("binding_condition", ""))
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
        row["upper_bound"] = _upper_bound(problem)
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


class _CaseTimeout(BaseException):
    """Raised inside a case's thread when the case runs past its time limit.

    A BaseException, so that no ``except Exception`` in the code the case runs swallows it.
    """


def _async_raise(thread_id: int, exc: type[BaseException] | None) -> None:
    """Raise ``exc`` in another thread at its next Python instruction (None: cancel)."""
    import ctypes

    ctypes.pythonapi.PyThreadState_SetAsyncExc(
        ctypes.c_ulong(thread_id), ctypes.py_object(exc) if exc is not None else None)


class _Watchdog:
    """One daemon thread per process that stops cases which run past their time limit.

    :meth:`arm` starts a deadline for the calling thread; when it passes, the watchdog raises
    :class:`_CaseTimeout` in that thread, which happens at the thread's next Python
    instruction (a native call such as one IPOPT solve finishes first). :meth:`disarm` ends
    the deadline and says whether it fired.
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._armed: dict[int, tuple[float, int]] = {}
        self._fired: set[int] = set()
        self._count = 0
        self._thread: threading.Thread | None = None

    def arm(self, limit: float) -> int:
        with self._cond:
            self._count += 1
            token = self._count
            self._armed[token] = (time.monotonic() + limit, threading.get_ident())
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._watch, name="synth-case-timeout",
                                                daemon=True)
                self._thread.start()
            self._cond.notify()
        return token

    def disarm(self, token: int) -> bool:
        with self._cond:
            self._armed.pop(token, None)
            fired = token in self._fired
            if fired:
                self._fired.discard(token)
                _async_raise(threading.get_ident(), None)  # cancel it if not raised yet
        return fired

    def _watch(self) -> None:
        with self._cond:
            while True:
                now = time.monotonic()
                for token, (deadline, thread_id) in list(self._armed.items()):
                    if deadline <= now:
                        del self._armed[token]
                        self._fired.add(token)
                        _async_raise(thread_id, _CaseTimeout)
                nxt = min((d for d, _ in self._armed.values()), default=None)
                self._cond.wait(None if nxt is None else max(0.0, nxt - time.monotonic()))


_WATCHDOG = _Watchdog()
_GUARDED = threading.local()
"""``depth``: > 0 while this thread runs a case under a time limit (a case runner that calls
:func:`run_chunk` itself does not start a second limit)."""


def _timeout_row(case: tuple[Any, ...], limit: float, wall: float, cpu: float,
                 worker: str | None = None) -> dict[str, Any]:
    row = _nan_row(case)
    row.update(status="timeout", wall_time=wall, cpu_time=cpu,
               error=f"the case ran longer than its time limit of {limit:g} s and was stopped "
                     f"after {wall:.3g} s")
    if worker is not None:
        row["worker"] = worker
    return row


def _run_limited(run: CaseRunner, task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Run one case under ``task.case_timeout``; a ``timeout`` row if it runs past it."""
    limit = task.case_timeout
    if limit is None or getattr(_GUARDED, "depth", 0):
        return run(task, case)
    t0, c0 = time.perf_counter(), time.thread_time()
    fired = False
    _GUARDED.depth = 1
    try:
        token = _WATCHDOG.arm(limit)
        try:
            row = run(task, case)
        finally:
            fired = _WATCHDOG.disarm(token)
    except _CaseTimeout:
        fired = True
    except Exception:
        if not fired:  # a case runner that raises on its own; else our stop, re-wrapped
            raise
    finally:
        _GUARDED.depth = 0
    if fired:
        return _timeout_row(case, limit, time.perf_counter() - t0, time.thread_time() - c0)
    return row


def _run_cases(task: ChunkTask, case_runner: CaseRunner | None,
               on_case: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    run = _run_case if case_runner is None else case_runner
    rows = []
    for c in task.cases:
        if on_case is not None:
            on_case(int(c[0]))
        rows.append(_run_limited(run, task, c))
    return rows


def run_chunk(task: ChunkTask, *, case_runner: CaseRunner | None = None) -> list[dict[str, Any]]:
    """Run every case of a chunk; one row per case, failures included.

    This is the function workers execute. It never raises for a failing case: the row records
    the status and the error text. With ``task.case_timeout``, a case still running at its
    limit is stopped at its next Python instruction and gets a ``timeout`` row (on the local
    pool and under Dask, a case stuck in one native call is also ended, by its worker process
    being stopped, shortly after the limit).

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
    return _run_cases(task, case_runner)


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
                               tuple(pending[i:i + size]), spec.case_timeout))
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
_IDLE_EXIT_S = 300.0
"""A worker started for Dask ends itself after waiting this long for work (its pool retires
it after half that, so a worker never ends while handed a task)."""


def _hard_limit(limit: float) -> float:
    """Seconds after a case starts at which its worker process is stopped, s.

    The worker stops the case itself at ``limit`` (at its next Python instruction); this is
    for a case stuck in one native call.
    """
    return limit + max(1.0, 0.25 * limit)


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (a zombie not yet reaped counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by someone else
        return True
    return True


def _die_with_parent(parent_pid: int, *, pdeathsig: bool = True) -> None:
    """Make this worker end when the process that started it ends, even on ``kill -9``.

    ``parent_pid`` is the process that runs the study. A worker forked by the fork server
    (:func:`_context`) has the fork server as its parent, which ends when that process ends.
    On Linux the kernel sends SIGKILL at the parent's death (``prctl(PR_SET_PDEATHSIG)``;
    ``pdeathsig=False`` skips it); the study's process is checked right after, in case it died
    before the call. Linux sends it when the *thread* that started the worker ends, so workers
    are started and stopped in the thread that called :func:`run_study` (or in the fork
    server's only thread). Everywhere, a daemon thread also polls ``os.getppid()`` and the
    study's process, and exits once either is gone.
    """
    if pdeathsig and sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the thread below still watches
            pass
    starter = os.getppid()
    # reparented to init already (the fork server ended), unless the study itself is init
    if (starter == 1 and parent_pid != 1) or not _pid_alive(parent_pid):
        os._exit(1)

    def watch() -> None:
        while os.getppid() == starter and _pid_alive(parent_pid):
            time.sleep(_PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="synth-parent-watch", daemon=True).start()


def _worker_main(conn: Any, parent_pid: int, runner: bytes,
                 idle_exit: float | None = None,
                 setting: tuple[dict[str, str], str, list[str]] | None = None) -> None:
    """Body of a local worker process: run the chunks it receives until told to stop.

    It says ``("start", case)`` before each case, so that the parent knows which case a
    worker that dies (or runs past the time limit) was running. ``runner`` is the pickled case
    runner (or None), loaded once ``setting`` (the parent's environment, working folder and
    ``sys.path`` when it started this worker) is in place: a worker forked by the fork server
    would otherwise see the fork server's, taken when it started.
    """
    if setting is not None:
        environ, cwd, path = setting
        os.environ.clear()
        os.environ.update(environ)
        if cwd:
            with contextlib.suppress(OSError):  # a folder removed since: stay where we are
                os.chdir(cwd)
        sys.path[:] = path
    # Ctrl-C reaches the whole process group; the parent handles it and stops the workers.
    # The parent started this process with SIGINT blocked (so that a Ctrl-C while it imports
    # prints nothing); once ignored, it is unblocked and a pending one is dropped.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    # SIG_IGN and blocked signals survive fork and exec: a parent started with SIGTERM ignored
    # (nohup-like launchers, some job runners) would hand that on. SIGTERM must end a worker.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
    _die_with_parent(parent_pid)

    def send(message: tuple[str, Any]) -> None:
        try:
            conn.send(message)
        except OSError:  # the parent is gone
            os._exit(1)

    case_runner: CaseRunner | None = pickle.loads(runner)  # fails here: "die while starting"
    send(("ready", os.getpid()))
    _warm_up()  # while the parent sends the first chunk; before any case's clock starts
    while True:
        try:
            if idle_exit is not None and not conn.poll(idle_exit):
                return
            task = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if task is None:
            return
        try:
            reply = ("rows", _run_cases(task, case_runner, lambda i: send(("start", i))))
        except Exception as exc:  # a case runner that raises: report, do not die silently
            reply = ("error", _one_line(exc))
        send(reply)


_PRELOAD = ("synth.analysis.analyze", "synth.report.summary", "synth.studies.spec",
            "synth.synthesis", "synth.studies.runner")
"""Modules a case needs: the fork server imports them once (:func:`_context`), and each
worker imports them (at no cost when forked) before its first case."""


def _warm_up() -> None:
    """Import what a case needs before a worker takes its first case, so that the first
    case's time (and time limit) does not include the imports."""
    for name in _PRELOAD:
        importlib.import_module(name)


def _context() -> Any:
    """The multiprocessing context of local workers: ``forkserver`` where it exists, else
    ``spawn``.

    The fork server is a fresh process, started once (by the first worker) from a clean
    interpreter that imports :data:`_PRELOAD` and nothing else; each worker is a fork of it.
    So, as with ``spawn``, no solver state or thread of the study's process reaches a worker,
    but a new worker (the first ones, and every one that replaces a worker a case killed)
    starts in milliseconds instead of importing synth anew (about 1 CPU s each).
    """
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(_PRELOAD))
    return ctx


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
    case: int | None = None
    """The case it runs now (from its last ``start``), None between chunks."""
    since: float = 0.0
    """``time.monotonic()`` when that case started, or when the worker last became idle."""


def _crashed_row(case: tuple[Any, ...], error: str, worker: str) -> dict[str, Any]:
    row = _nan_row(case)
    row.update(status="crashed", worker=worker, error=error)
    return row


@contextlib.contextmanager
def _starting_worker() -> Generator[None, None, None]:
    """Start a worker process with SIGINT blocked in it, undisturbed by Ctrl-C here, and
    allowed in a daemonic process.

    The new process inherits the signal mask: a Ctrl-C while it still imports stays pending
    there until the worker ignores SIGINT (:func:`_worker_main`), instead of printing a
    KeyboardInterrupt traceback from multiprocessing's start-up code. In this process (main
    thread), SIGINT and SIGTERM that arrive during the start are held and handled right after
    it: any thread may receive them, and an interruption halfway through starting a process
    would leave it waiting for data that never comes (and print a traceback). Dask runs its
    workers as daemonic processes, which multiprocessing does not let have children; synth's
    workers end with their parent by themselves (:func:`_die_with_parent`), so the flag is
    lifted while one starts.
    """
    import multiprocessing
    from multiprocessing import resource_tracker

    # Started on the first start of a process, the resource tracker unblocks SIGINT when it is
    # up: start it first, outside the blocked stretch (it ignores SIGINT itself).
    resource_tracker.ensure_running()
    held: list[int] = []
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(sig)
            if callable(handler):
                previous[sig] = signal.signal(sig, lambda signum, frame: held.append(signum))
    config = getattr(multiprocessing.current_process(), "_config", {})
    daemonic = bool(config.get("daemon"))
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    if daemonic:
        config["daemon"] = False
    try:
        yield
    finally:
        if daemonic:
            config["daemon"] = True
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(held):  # now handle what arrived meanwhile
            previous[sig](sig, None)


class _Pool:
    """Worker processes (:func:`_context`) that run chunks and isolate the cases that kill them.

    A worker runs one chunk at a time and says which case it starts, so a dead worker names
    its case: that case is queued alone (first in line) and the rest of its chunk after it; a
    single case that kills its worker is retried once, then yields a ``crashed`` row. A case
    that runs past ``_hard_limit(case_timeout)`` has its worker stopped and yields a
    ``timeout`` row. A new worker replaces each dead one. Workers stay up between calls of
    :meth:`run` until :meth:`close`.
    """

    def __init__(self, size: int, case_runner: CaseRunner | None, *,
                 idle_exit: float | None = None) -> None:
        self._ctx = _context()
        self.size = size
        self.case_runner = case_runner
        self.idle_exit = idle_exit
        self.workers: list[_Worker] = []
        self.start_failures = 0

    def _spawn(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        # Not daemonic, so that a case may start processes of its own; close(),
        # PR_SET_PDEATHSIG and the parent watcher end every worker.
        try:
            cwd = os.getcwd()
        except OSError:  # the working folder was removed: the worker keeps its own
            cwd = ""
        setting = (dict(os.environ), cwd, list(sys.path))
        proc = self._ctx.Process(target=_worker_main,
                                 args=(child, os.getpid(), pickle.dumps(self.case_runner),
                                       self.idle_exit, setting),
                                 name="synth-study-worker")
        with _starting_worker():
            proc.start()
            child.close()
            self.workers.append(_Worker(proc, parent, since=time.monotonic()))

    def _drop(self, w: _Worker, *, kill: bool = False) -> None:
        self.workers.remove(w)
        if kill and w.proc.is_alive():
            w.proc.kill()
        w.proc.join(_STOP_TIMEOUT_S)
        w.conn.close()

    def _overdue(self, w: _Worker, now: float) -> bool:
        if w.unit is None or w.case is None or w.unit[0].case_timeout is None:
            return False
        return now - w.since > _hard_limit(w.unit[0].case_timeout)

    def _next_deadline(self, now: float) -> float | None:
        waits = [w.since + _hard_limit(w.unit[0].case_timeout) - now for w in self.workers
                 if w.unit is not None and w.case is not None
                 and w.unit[0].case_timeout is not None]
        return max(0.0, min(waits)) + 0.01 if waits else None

    def run(self, tasks: list[ChunkTask], *,
            retries: int = 1) -> Generator[list[dict[str, Any]], None, None]:
        """Run ``tasks``; yield the rows of each chunk (or of each crashed or stopped case).

        ``retries``: times a single case that killed its worker is run again before its row
        says ``crashed`` (1, or 0 for a case known to have killed a worker elsewhere).
        """
        from multiprocessing.connection import wait

        # (task, deaths): deaths counts workers this single-case task has killed already.
        first = 1 - retries
        queue: collections.deque[tuple[ChunkTask, int]] = collections.deque(
            (t, first if len(t.cases) == 1 else 0) for t in tasks)
        n_crashed = n_rows = 0
        host = socket.gethostname()
        for w in list(self.workers):  # idle workers of an earlier call
            idle = time.monotonic() - w.since
            if not w.proc.is_alive() or (self.idle_exit is not None
                                         and idle > 0.5 * self.idle_exit):
                with contextlib.suppress(OSError):
                    w.conn.send(None)
                self._drop(w, kill=not w.proc.is_alive())

        def busy() -> int:
            return sum(w.unit is not None for w in self.workers)

        def feed(w: _Worker) -> bool:
            """Send ``w`` the next unit; False if ``w`` is gone (the unit stays queued)."""
            if queue:
                unit = queue.popleft()
                try:
                    w.conn.send(unit[0])
                except OSError:
                    queue.appendleft(unit)
                    return False
                w.unit, w.case = unit, None
            return True

        def requeue_around(task: ChunkTask, index: int) -> tuple[Any, ...]:
            """Queue the other cases of ``task`` first in line; return case ``index``."""
            case = next(c for c in task.cases if c[0] == index)
            rest = tuple(c for c in task.cases if c[0] != index)
            if rest:
                queue.appendleft((replace(task, cases=rest), 0))
            return case

        def bury(w: _Worker) -> list[dict[str, Any]]:
            """Handle the death of ``w``; return the rows of cases it proved to crash."""
            nonlocal n_crashed
            self._drop(w)
            why = _describe_exit(w.proc.exitcode)
            rows: list[dict[str, Any]] = []
            if not w.ready:
                self.start_failures += 1
                if self.start_failures >= _MAX_START_FAILURES:
                    raise ExecutionError(
                        f"worker processes die while starting ({why}, {self.start_failures} "
                        "times). Check that synth imports in a fresh python; a script that "
                        "starts a study must guard it with if __name__ == '__main__':. "
                        "Finished chunks are saved; run again to resume, or use --workers 0."
                    )
            elif w.unit is not None:
                task, deaths = w.unit
                if len(task.cases) > 1:
                    if w.case is not None:  # it names its case: that one alone, first
                        case = requeue_around(task, w.case)
                        queue.appendleft((replace(task, cases=(case,)), 0))
                    else:  # find the case: run this chunk's cases one by one
                        queue.extendleft(
                            (replace(task, cases=(c,)), 0) for c in reversed(task.cases))
                elif deaths == 0:  # retry once
                    queue.appendleft((task, 1))
                else:
                    rows.append(_crashed_row(
                        task.cases[0], f"worker process died ({why}) "
                        f"{'twice ' if retries else ''}running this case alone",
                        f"{host}:{w.proc.pid}"))
                    n_crashed += 1
            if queue and len(self.workers) < self.size:
                self._spawn()
            return rows

        def expire(w: _Worker, now: float) -> list[dict[str, Any]]:
            """Stop ``w``, whose case ran past its hard limit; return that case's row."""
            if w.unit is None or w.case is None:  # not running a case: nothing to stop
                return []
            task, elapsed = w.unit[0], now - w.since
            self._drop(w, kill=True)
            case = requeue_around(task, w.case)
            if queue and len(self.workers) < self.size:
                self._spawn()
            return [_timeout_row(case, float(task.case_timeout or 0.0), elapsed, math.nan,
                                 f"{host}:{w.proc.pid}")]

        while len(self.workers) < min(self.size, len(queue)):
            self._spawn()
        for w in self.workers:
            if w.ready and w.unit is None and not feed(w):
                break
        while queue or busy():
            if not self.workers:
                self._spawn()
            ready = wait([w.conn for w in self.workers] + [w.proc.sentinel for w in self.workers],
                         self._next_deadline(time.monotonic()))
            now = time.monotonic()
            for w in list(self.workers):
                if w.conn not in ready and w.proc.sentinel not in ready and self._overdue(w, now):
                    rows = expire(w, now)
                    n_rows += len(rows)
                    yield rows
            for w in list(self.workers):
                if w not in self.workers or (w.conn not in ready and w.proc.sentinel not in ready):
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
                if kind == "start":
                    w.case, w.since = int(payload), time.monotonic()
                    continue
                if kind == "error":
                    raise ExecutionError(
                        f"a worker process failed running a chunk ({payload}): the case "
                        "runner raised instead of recording the case. Finished chunks are "
                        "saved; run the same command again to resume.")
                if kind == "ready":
                    w.ready, self.start_failures = True, 0
                else:
                    w.unit, w.case, w.since = None, None, time.monotonic()
                # Keep the worker busy while the rows are written.
                alive = feed(w)
                if kind == "rows":
                    n_rows += len(payload)
                    yield payload
                if not alive:
                    bury(w)

    def close(self, *, graceful: bool) -> None:
        """Stop every worker: ask idle ones to end (``graceful``), terminate the others."""
        for w in self.workers:
            if graceful and w.proc.is_alive() and w.unit is None:
                try:
                    w.conn.send(None)
                except OSError:
                    w.proc.terminate()
            else:
                # Interrupted or failed: stop now instead of finishing queued chunks (their
                # rows would be thrown away anyway).
                w.proc.terminate()
        for w in self.workers:
            w.proc.join(_STOP_TIMEOUT_S)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join()
            w.conn.close()
        self.workers.clear()


def _local(tasks: list[ChunkTask], workers: int,
           case_runner: CaseRunner | None) -> Generator[list[dict[str, Any]], None, None]:
    """Run chunks on ``workers`` spawned processes (:class:`_Pool`), stopped at the end."""
    pool = _Pool(workers, case_runner)
    finished = False
    try:
        yield from pool.run(tasks)
        finished = True
    finally:
        pool.close(graceful=finished)


# ---------------------------------------------------------------- Dask

_CONNECT_TIMEOUT = "10s"
_CLOSE_TIMEOUT_S = 2.0
_OWN_POOL = threading.local()
"""``pool``: the :class:`_Pool` of one worker process that this Dask worker thread runs its
chunks in."""
_OWN_POOLS: list[_Pool] = []
_OWN_POOLS_LOCK = threading.Lock()


def _close_own_pools() -> None:
    with _OWN_POOLS_LOCK:
        pools = list(_OWN_POOLS)
        _OWN_POOLS.clear()
    for pool in pools:
        with contextlib.suppress(Exception):
            pool.close(graceful=True)


def _forget_pool(pool: _Pool) -> None:
    with _OWN_POOLS_LOCK:
        if pool in _OWN_POOLS:
            _OWN_POOLS.remove(pool)
    if getattr(_OWN_POOL, "pool", None) is pool:
        _OWN_POOL.pool = None


def _dask_chunk(task: ChunkTask, case_runner: CaseRunner | None = None) -> list[dict[str, Any]]:
    """Body of a Dask task: run a chunk in a worker process of this Dask worker thread's own.

    The cases never run in the Dask worker itself, so a case that crashes ends only that
    process: the chunk's cases are isolated exactly as on the local pool (the case alone,
    retried once, then a ``crashed`` row), and Dask never sees a dead worker or retries the
    task. A case past its time limit has that process stopped too. The process stays up for
    the thread's next task (solvers are built once) and ends with the Dask worker.
    """
    pool = getattr(_OWN_POOL, "pool", None)
    if pool is not None and pool.case_runner is not case_runner:
        _forget_pool(pool)
        pool.close(graceful=True)
        pool = None
    if pool is None:
        import atexit

        pool = _Pool(1, case_runner, idle_exit=_IDLE_EXIT_S)
        with _OWN_POOLS_LOCK:
            if not _OWN_POOLS:
                atexit.register(_close_own_pools)  # before multiprocessing joins children
            _OWN_POOLS.append(pool)
        _OWN_POOL.pool = pool
    rows: list[dict[str, Any]] = []
    try:
        for chunk in pool.run([task]):
            rows.extend(chunk)
    except BaseException:
        _forget_pool(pool)
        pool.close(graceful=False)
        raise
    return rows


def _check_address(address: str) -> None:
    """Refuse a scheduler address that cannot be one (before any connection attempt)."""
    from distributed.comm import registry
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        if not address.strip():
            raise ValueError("it is empty")
        scheme, location = parse_address(address, strict=True)
        if scheme not in registry.backends:
            raise ValueError(f"unknown scheme {scheme!r}; known: "
                             f"{', '.join(sorted(registry.backends))}")
        if scheme in ("tcp", "tls", "ws", "wss", "ucx"):
            _, port = parse_host_port(location)
            if not 0 < int(port) < 65536:
                raise ValueError(f"port {port} is not in 1-65535")
    except (ValueError, TypeError) as exc:
        reason = str(exc).rstrip(".") or type(exc).__name__
        raise ParameterError(
            f"the Dask scheduler address {address!r} is not valid ({reason}). Give one like "
            "tcp://127.0.0.1:8786, or drop --scheduler to run on local processes."
        ) from None


@functools.lru_cache(maxsize=1)
def _client_class() -> type:
    from distributed import Client

    class _StudyClient(Client):
        """A Client that, if it cannot connect, stops at once: a plain Client would try to
        close in ``__del__`` and print a TimeoutError 20 s later."""

        def start(self, **kwargs: Any) -> Any:
            try:
                return super().start(**kwargs)
            except BaseException:
                with contextlib.suppress(Exception):
                    self.status = "closed"
                    self._loop_runner.stop()
                raise

    return _StudyClient


def _connect(scheduler: Any) -> tuple[Any, bool]:
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler, False
    if not isinstance(scheduler, str):
        raise ParameterError(f"scheduler must be an address such as tcp://127.0.0.1:8786 or a "
                             f"distributed.Client, got {type(scheduler).__name__}.")
    _check_address(scheduler)
    try:
        return _client_class()(scheduler, set_as_default=False, timeout=_CONNECT_TIMEOUT), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise ExecutionError(
            f"cannot reach the Dask scheduler at {scheduler!r} ({_one_line(exc)}). "
            "Check the address (for example tcp://127.0.0.1:8786) and that `dask scheduler` "
            "runs there and is reachable from here, or drop --scheduler to run on local "
            "processes."
        ) from None


def _close_client(client: Any) -> None:
    with contextlib.suppress(Exception):
        client.close(timeout=_CLOSE_TIMEOUT_S)


def _one_line(exc: BaseException, limit: int = 300) -> str:
    """``Type: message`` of an exception on one line, at most ``limit`` characters."""
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _killed_worker() -> type[BaseException]:
    try:
        from distributed.scheduler import KilledWorker
    except ImportError:  # pragma: no cover - moved in some future version
        from distributed import KilledWorker  # type: ignore[attr-defined,no-redef]
    return KilledWorker


def _dask(tasks: list[ChunkTask], client: Any,
          case_runner: CaseRunner | None) -> Generator[list[dict[str, Any]], None, None]:
    import asyncio

    from distributed import as_completed

    killed = _killed_worker()
    address = client.scheduler.address
    futures = client.map(_dask_chunk, tasks, case_runner=case_runner, pure=False)
    task_of = {f.key: (t, 0) for f, t in zip(futures, tasks, strict=True)}
    live = list(futures)
    done = as_completed(futures, loop=client.loop)

    def submit(units: list[tuple[ChunkTask, int]]) -> None:
        more = client.map(_dask_chunk, [t for t, _ in units], case_runner=case_runner,
                          pure=False)
        task_of.update((f.key, u) for f, u in zip(more, units, strict=True))
        live.extend(more)
        done.update(more)

    here: _Pool | None = None
    try:
        for fut in done:
            task, _ = task_of.pop(fut.key)
            try:
                rows = fut.result()
            except killed as exc:
                # The Dask worker itself died (not synth's process inside it), as often as
                # the scheduler allows. Find the case alone; a single case is retried once
                # more, alone, here in a worker process of this machine (on the cluster it
                # could again share a dying worker with the case that kills it), and
                # recorded crashed if it kills that process too.
                if len(task.cases) > 1:
                    submit([(replace(task, cases=(c,)), 0) for c in task.cases])
                    continue
                if here is None:
                    here = _Pool(1, case_runner)
                rows = [r for chunk in here.run([task], retries=0) for r in chunk]
                for r in rows:
                    if r["status"] == "crashed":
                        r["error"] = (f"Dask workers died running this case alone "
                                      f"({_one_line(exc)}), and {r['error']} on this machine")
            except (Exception, asyncio.CancelledError) as exc:  # raised on the worker, or lost
                if isinstance(exc, asyncio.CancelledError) or client.status != "running":
                    raise ExecutionError(
                        f"lost the Dask scheduler at {address} ({_one_line(exc)}). Finished "
                        "chunks are saved; check the cluster and run the same command again "
                        "to resume."
                    ) from None
                raise ExecutionError(
                    f"a Dask task failed on the cluster ({_one_line(exc)}). Finished "
                    "chunks are saved; check that the workers have synth installed and that "
                    "none ran out of memory, then run the same command again to resume."
                ) from None
            yield rows
    finally:
        if here is not None:
            here.close(graceful=True)
        if client.status == "running":
            with contextlib.suppress(Exception):
                client.cancel(live)


def _inline(tasks: list[ChunkTask],
            case_runner: CaseRunner | None) -> Generator[list[dict[str, Any]], None, None]:
    if any(t.case_timeout is not None for t in tasks):
        _warm_up()  # the first case's limit should not pay for the imports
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
    case_timeout: float | None = None,
    on_notice: Callable[[str], None] | None = None,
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
    case_timeout : float, optional
        Time limit per case, s, instead of the study's own (``spec.case_timeout``, from
        ``[run] case_timeout``). A case that runs longer gets a row with status ``timeout``.
    on_notice : callable, optional
        Called with one line of text for each file of ``out_dir`` that was set aside (a
        damaged part, a part of another study); by default a :class:`UserWarning`.

    Returns
    -------
    StudyRun
        Counts, executor and timing.

    Raises
    ------
    ProblemFileError
        If ``out_dir`` holds another study.
    ParameterError
        For a bad ``workers``, ``chunk_size``, ``case_timeout``, ``case_runner`` or scheduler
        address, or an empty ``out_dir``.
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
    if str(out_dir).strip() == "" or "\x00" in str(out_dir):
        raise ParameterError(f"the results folder {str(out_dir)!r} is not a folder name. Give "
                             "one, for example --out out/my_study.")
    from synth.studies.spec import check_case_timeout

    limit = check_case_timeout(case_timeout if case_timeout is not None else spec.case_timeout,
                               where="case_timeout")
    if limit != spec.case_timeout:
        spec = replace(spec, case_timeout=limit)
    import numpy as np

    from synth.studies.results import ResultStore  # not at the top: workers need no pyarrow

    t0 = time.perf_counter()
    n_workers = default_workers() if workers is None else workers
    _check_case_runner(case_runner, portable=scheduler is not None or n_workers > 0)
    meta = {"name": spec.name, "mode": spec.mode, "method": spec.method,
            "varied": list(spec.varied), "n_cases": spec.n_cases, "seed": spec.seed,
            "fingerprint": spec.fingerprint(), "source": spec.source,
            "description": spec.description,
            "lags": {lag.parameter: list(lag.range) for lag in (spec.base.actuator,
                                                                spec.base.sensor) if lag}}
    out = Path(out_dir)
    client, own_client = _connect(scheduler) if scheduler is not None else (None, False)
    n_crashed = n_timeout = 0
    try:
        expected = np.array([c.as_tuple()[1:] for c in spec.cases], dtype=float)
        with ResultStore(out, meta, expected=expected) as store:
            for note in store.notices:
                if on_notice is not None:
                    on_notice(note)
                else:
                    import warnings

                    warnings.warn(f"{out}: {note}", UserWarning, stacklevel=2)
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
                        n_timeout += sum(r["status"] == "timeout" for r in rows)
                        if progress is not None:
                            progress(len(rows))
                finally:
                    stream.close()
            n_run = store.n_done - len(skip)
            complete = store.finalize()
    finally:
        if own_client:
            _close_client(client)
    return StudyRun(out_dir=out, n_cases=spec.n_cases, n_skipped=len(skip), n_run=n_run,
                    complete=complete, executor=executor, chunk_size=size, n_tasks=len(tasks),
                    wall_time=time.perf_counter() - t0, n_crashed=n_crashed,
                    n_timeout=n_timeout, case_timeout=spec.case_timeout)
