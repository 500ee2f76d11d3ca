"""Linux process-tree helpers for the study fault benchmark and the study tests (``/proc``).

A study's workers are the children of its fork server (multiprocessing's ``forkserver``, whose
command line names it) or, where there is none, its spawned children (``spawn_main``);
multiprocessing's resource tracker is neither.
"""

from __future__ import annotations

import os

__all__ = ["alive", "children", "cmdline", "descendants", "study_workers"]


def children(pid: int) -> list[int]:
    """Pids of the processes whose parent is ``pid``."""
    kids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(entry))
    return kids


def descendants(pid: int) -> list[int]:
    """Pids of the children of ``pid``, their children, and so on."""
    out, todo = [], [pid]
    while todo:
        kids = children(todo.pop())
        out += kids
        todo += kids
    return out


def cmdline(pid: int) -> str:
    """The command line of ``pid``, arguments joined by spaces ("" once it has ended)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode("utf-8", "replace")
    except OSError:
        return ""


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie has ended)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def study_workers(pid: int) -> list[int]:
    """Pids of the study workers of the process ``pid`` (the children of its fork server, or
    its spawned children)."""
    out = []
    for k in children(pid):
        if "spawn_main" in cmdline(k):
            out.append(k)
        elif "forkserver" in cmdline(k):
            out += [w for w in children(k) if alive(w)]
    return out
