"""Case runners for the tests of :mod:`synth.studies.runner` (test code only).

They are module-level functions of an importable module because local worker processes are
started with ``spawn`` and import them by name; the tests put this folder on ``sys.path``,
which spawned workers inherit.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import replace
from typing import Any

from synth.studies.runner import ChunkTask, run_chunk

CRASH_CASE = 3
"""The case that :func:`exit_on_case_3` and :func:`segfault_on_case_3` never survive."""


def _real(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    return run_chunk(replace(task, cases=(case,)))[0]


def exit_on_case_3(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Kill the worker with ``os._exit(7)`` on case 3, run every other case normally."""
    if case[0] == CRASH_CASE:
        os._exit(7)
    return _real(task, case)


def segfault_on_case_3(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Kill the worker with SIGSEGV on case 3, run every other case normally."""
    if case[0] == CRASH_CASE:
        os.kill(os.getpid(), signal.SIGSEGV)
    return _real(task, case)


def slow(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Each case takes at least 0.3 s, so that workers are busy when the test acts."""
    time.sleep(0.3)
    return _real(task, case)


def raise_on_case_3(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Raise out of the chunk on case 3 (a broken case runner, not a failing case)."""
    if case[0] == CRASH_CASE:
        raise RuntimeError("boom in the case runner")
    return _real(task, case)


def watch_parent_without_prctl(parent_pid: int) -> None:
    """Body of a child process kept alive only by the portable parent watcher."""
    from synth.studies import runner

    runner._die_with_parent(parent_pid, pdeathsig=False)
    time.sleep(120.0)


def hang_after_case_1(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Run cases 0 and 1, then hang for ten minutes on every later case (a stuck worker)."""
    if case[0] > 1:
        time.sleep(600.0)
    return _real(task, case)


def exit_always(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Kill the worker on every case (a broken worker, not a bad case)."""
    os._exit(9)


def exit_twice_on_case_3(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Kill the worker the first two times case 3 runs, then run it normally (a flaky crash).

    The count lives in the file named by the environment variable ``SYNTH_TEST_CRASH_COUNT``
    (test code only), which spawned workers inherit.
    """
    if case[0] == CRASH_CASE:
        path = os.environ["SYNTH_TEST_CRASH_COUNT"]
        with open(path, "a+", encoding="utf-8") as fh:
            fh.seek(0)
            n = len(fh.read())
            if n < 2:
                fh.write("x")
                fh.flush()
                os._exit(5)
    return _real(task, case)


SLOW_CASE = 2
"""The case that :func:`spin_on_case_2` and :func:`sleep_on_case_2` never finish."""


def spin_on_case_2(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Run Python code for ten minutes on case 2 (stoppable at any instruction)."""
    if case[0] == SLOW_CASE:
        end = time.monotonic() + 600.0
        while time.monotonic() < end:
            time.sleep(0.01)
    return _real(task, case)


def sleep_on_case_2(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """Sit in one native call for ten minutes on case 2 (only stopping the process ends it)."""
    if case[0] == SLOW_CASE:
        time.sleep(600.0)
    return _real(task, case)


def kill_dask_worker_on_case_3(task: ChunkTask, case: tuple[Any, ...]) -> dict[str, Any]:
    """On case 3, kill the process that started this one if that is a Dask worker (itself a
    multiprocessing child); anywhere else (the study's own machine), exit with code 7."""
    if case[0] == CRASH_CASE:
        starter = os.getppid()
        with open(f"/proc/{starter}/cmdline", "rb") as fh:
            parent = fh.read()
        if b"forkserver" in parent:  # forked by the fork server: its parent started us
            with open(f"/proc/{starter}/status", encoding="utf-8") as fh:
                starter = int(next(x for x in fh if x.startswith("PPid:")).split()[1])
            with open(f"/proc/{starter}/cmdline", "rb") as fh:
                parent = fh.read()
        if b"multiprocessing" in parent:
            os.kill(starter, signal.SIGKILL)
            time.sleep(60.0)
        os._exit(7)
    return _real(task, case)
