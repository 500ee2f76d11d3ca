"""Study results on disk: one row per case, streamed as Parquet parts, resumable.

Layout of a results directory ``DIR``::

    DIR/study.json                 what was run: name, mode, varied parameters, case count and
                                   a fingerprint of every input (see StudySpec.fingerprint)
    DIR/parts/part-*.parquet       one file per finished chunk, while the study runs
    DIR/results.parquet            every row, sorted by case, once the study is complete
    DIR/.lock                      held while a run writes to DIR

Why Parquet and not CSV
-----------------------
* **A kill never leaves a broken file.** Each chunk is written to a temporary name, flushed,
  ``fsync``-ed and renamed into ``parts/`` (an atomic rename on POSIX). A part is therefore
  either complete or absent; Ctrl-C, ``kill -9`` or a power cut between chunks lose at most the
  chunks in flight, and every file in ``DIR`` stays readable. An appended CSV would instead
  leave a half-written last line that every reader, and the resume logic, must detect and cut.
* **Resume is exact.** The set of finished cases is the union of the ``case`` columns of the
  parts; each case lives in exactly one part, so re-running skips exactly those and neither
  loses nor duplicates a row.
* **Floats are stored bit for bit.** Gains and certified rates are float64 columns, so the
  numbers read back are exactly the numbers the exact test certified (docs/theory.md section 4:
  rounding gains lowers the certified rate). CSV would depend on every writer and reader
  using a shortest round-trip format.
* **Typed, compact, fast.** Status and text columns stay strings, NaN stays NaN, and the
  summary and figures load a 1,000-row study in milliseconds with :mod:`pyarrow`.

The cost is that Parquet is binary: use :func:`read_results` (or ``pyarrow.parquet``, pandas,
polars, DuckDB) to look inside. ``docs/studies.md`` shows a one-line CSV export.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import json
import os
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import pyarrow as pa
import pyarrow.parquet as pq

from synth.errors import ExecutionError, ProblemFileError

__all__ = [
    "FORMAT",
    "SCHEMA",
    "STATUSES",
    "ResultStore",
    "read_metadata",
    "read_results",
    "study_complete",
]

FORMAT = "synth-study-results/1"
"""Format tag written to ``study.json``."""

STATUSES: tuple[str, ...] = (
    "certified", "limited", "unstable", "failed", "infeasible", "invalid", "error", "crashed",
)
"""Row statuses.

``certified``: gains robustly stable on the whole interval, rate proven by the exact test
(in ``synthesize`` mode from a converged solve). ``limited``: as certified, but from a solve that
hit its iteration limit (only with ``allow_limited``). ``unstable``: ``evaluate`` mode, the
fixed gains are not robustly stable (the certified rate is <= 0). ``failed``: the synthesis
found no certified gains (:class:`~synth.errors.SolverError`). ``infeasible``:
``K_min <= M g l``, so no gains exist. ``invalid``: other unusable inputs (e.g.
``K_min > K_max``). ``error``: any other exception; its text is in ``error``. ``crashed``: the
case killed its worker process (a crash in native code, the out-of-memory killer) when run in a
chunk, and again when retried alone; ``error`` says how the worker died.
"""

SCHEMA = pa.schema([
    pa.field("case", pa.int64()),
    pa.field("status", pa.string()),
    pa.field("M", pa.float64()),
    pa.field("g", pa.float64()),
    pa.field("l", pa.float64()),
    pa.field("J1", pa.float64()),
    pa.field("J2", pa.float64()),
    pa.field("K_min", pa.float64()),
    pa.field("K_max", pa.float64()),
    pa.field("period", pa.float64()),
    pa.field("delay", pa.float64()),
    pa.field("Mgl", pa.float64()),
    pa.field("K_centre", pa.float64()),
    pa.field("K_width", pa.float64()),
    pa.field("f1", pa.float64()),
    pa.field("f2", pa.float64()),
    pa.field("k", pa.float64()),
    pa.field("certified_decay_rate", pa.float64()),
    pa.field("refuted_decay_rate", pa.float64()),
    pa.field("worst_case_K", pa.float64()),
    pa.field("upper_bound", pa.float64()),
    pa.field("gap", pa.float64()),
    pa.field("binding", pa.string()),
    pa.field("certified_min_damping", pa.float64()),
    pa.field("certified_max_frequency", pa.float64()),
    pa.field("certified_gain_tolerance", pa.float64()),
    pa.field("goals_hold", pa.bool_()),
    pa.field("goals_failed", pa.string()),
    pa.field("solver_status", pa.string()),
    pa.field("error", pa.string()),
    pa.field("wall_time", pa.float64()),
    pa.field("cpu_time", pa.float64()),
    pa.field("worker", pa.string()),
])
"""Columns of a results file.

Units: M kg, g m/s^2, l m, J1 and J2 kg m^2, K_* and Mgl and worst_case_K N m/rad, period and
delay s (NaN for a continuous-time controller), f1 N m/rad,
f2 N m s/rad, k rad/(N m s^2), rates and upper_bound 1/s (``upper_bound = w(K_min)``, NaN when
``K_min <= Mgl``), wall_time and cpu_time (CPU time of the worker thread) s. Gains and rates
are NaN when the case produced none.
"""

_RESULTS = "results.parquet"
_PARTS = "parts"
_META = "study.json"
_LOCK = ".lock"


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write(path: Path, write: Any) -> None:
    """Write through ``write(tmp_path)`` to a temporary name, fsync, and rename to ``path``.

    Raises
    ------
    ExecutionError
        If the file cannot be written (disk full, permissions, folder removed).
    """
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except OSError as exc:
        raise ExecutionError(
            f"cannot write {str(path)!r}: {exc.strerror or exc}. Check the free space and the "
            "permissions of the results folder; finished chunks are saved, and running the "
            "same command again resumes."
        ) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def read_metadata(out_dir: str | Path) -> dict[str, Any]:
    """Read ``study.json`` of a results directory.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The results directory.

    Returns
    -------
    dict
        The metadata (format, name, mode, method, varied, n_cases, fingerprint, ...).

    Raises
    ------
    ProblemFileError
        If the directory holds no study results.
    """
    path = Path(out_dir) / _META
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ProblemFileError(f"{str(out_dir)!r} holds no study results (no {_META}).") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ProblemFileError(f"cannot read {path}: {exc}.") from None


def _part_files(out_dir: Path) -> list[Path]:
    parts = out_dir / _PARTS
    return sorted(parts.glob("part-*.parquet")) if parts.is_dir() else []


def _read_parts(files: list[Path]) -> tuple[pa.Table, list[Path]]:
    """Read part files; return the table and the files that could not be read."""
    tables, bad = [], []
    for f in files:
        try:
            tables.append(pq.read_table(f, schema=SCHEMA))
        except (OSError, pa.ArrowException):
            bad.append(f)
    table = pa.concat_tables(tables) if tables else SCHEMA.empty_table()
    return table, bad


def _sorted(table: pa.Table) -> pa.Table:
    return table.sort_by("case") if table.num_rows else table


def read_results(out_dir: str | Path) -> pa.Table:
    """All rows written so far, sorted by case.

    Works on a complete study (``results.parquet``) and on one that is running or was
    interrupted (the finished parts). Parts that cannot be read are skipped; the next run
    quarantines them and redoes their cases.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The results directory.

    Returns
    -------
    pyarrow.Table
        Columns as in :data:`SCHEMA`.

    Raises
    ------
    ProblemFileError
        If the directory holds no study results.
    """
    out = Path(out_dir)
    read_metadata(out)
    final = out / _RESULTS
    if final.exists():
        return pq.read_table(final, schema=SCHEMA)
    table, _ = _read_parts(_part_files(out))
    return _sorted(table)


def study_complete(out_dir: str | Path) -> bool:
    """Whether the results directory holds a complete study (``results.parquet``).

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The results directory.

    Returns
    -------
    bool
        True once every case has a row and the parts were merged.
    """
    return (Path(out_dir) / _RESULTS).exists()


@dataclass
class ResultStore:
    """Writer of one results directory; a context manager that holds its lock.

    Parameters
    ----------
    out_dir : pathlib.Path
        The results directory (created if missing).
    metadata : dict
        Metadata of the study to write; must contain ``fingerprint`` and ``n_cases``. If the
        directory already holds a study, its fingerprint must match (then the run resumes).

    Notes
    -----
    Only the process that runs the study writes; workers return rows to it. Opening the store
    removes temporary files left by a killed writer and moves unreadable parts aside
    (``*.parquet.corrupt``) so that their cases run again.
    """

    out_dir: Path
    metadata: dict[str, Any]
    done: frozenset[int] = field(default=frozenset(), init=False)
    quarantined: tuple[Path, ...] = field(default=(), init=False)
    _lock: IO[str] | None = field(default=None, init=False, repr=False)
    _new: set[int] = field(default_factory=set, init=False, repr=False)

    def __enter__(self) -> ResultStore:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        """Lock the directory, check or write ``study.json`` and find the finished cases.

        Raises
        ------
        ProblemFileError
            If the directory holds a different study.
        ExecutionError
            If the directory cannot be created or written, or another run holds its lock.
        """
        out = Path(self.out_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
            (out / _PARTS).mkdir(exist_ok=True)
            lock = open(out / _LOCK, "w")  # noqa: SIM115 - held until close()
        except OSError as exc:
            raise ExecutionError(
                f"cannot create the results folder {str(out)!r}: {exc.strerror or exc}. Give "
                "an --out in a folder you can write to."
            ) from None
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            raise ExecutionError(
                f"the results folder {str(out)!r} is locked by another synth study that is "
                "writing to it. Wait for that run to end, or use another --out."
            ) from None
        self._lock = lock
        try:
            self._check_metadata(out)
            self._scan(out)
        except BaseException:
            self.close()
            raise

    def _check_metadata(self, out: Path) -> None:
        meta_path = out / _META
        if meta_path.exists():
            old = read_metadata(out)
            if old.get("fingerprint") != self.metadata["fingerprint"]:
                raise ProblemFileError(
                    f"{str(out)!r} holds results of a different study ({old.get('name')!r}, "
                    f"{old.get('n_cases')} cases, other inputs). Use another --out, or delete "
                    "that directory to start again."
                )
            return
        meta = {"format": FORMAT, **self.metadata,
                "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
        _atomic_write(meta_path, lambda p: p.write_text(json.dumps(meta, indent=2) + "\n",
                                                         encoding="utf-8"))

    def _scan(self, out: Path) -> None:
        for tmp in out.glob(".*.tmp"):
            tmp.unlink()
        for tmp in (out / _PARTS).glob(".*.tmp"):
            tmp.unlink()
        if (out / _RESULTS).exists():
            # A merge finished; leftover parts (a kill between merge and clean-up) are copies.
            for f in _part_files(out):
                f.unlink()
            table = pq.read_table(out / _RESULTS, columns=["case"])
        else:
            table, bad = _read_parts(_part_files(out))
            for f in bad:
                f.rename(f.with_name(f.name + ".corrupt"))
            self.quarantined = tuple(bad)
        cases = table.column("case").to_pylist()
        if len(set(cases)) != len(cases):
            raise ProblemFileError(f"{str(out)!r} has duplicate rows; it was not written by "
                                   "synth study. Delete it and run again.")
        self.done = frozenset(cases)

    def write(self, rows: list[dict[str, Any]]) -> Path | None:
        """Write one chunk of rows as a new part, atomically.

        Parameters
        ----------
        rows : list of dict
            Rows with the columns of :data:`SCHEMA`; no case may already be stored.

        Returns
        -------
        pathlib.Path or None
            The part written, or None for no rows.

        Raises
        ------
        ExecutionError
            If a case is already stored or the part cannot be written.
        """
        if not rows:
            return None
        cases = [int(r["case"]) for r in rows]
        stored, seen, clash = self.done | self._new, set(), set()
        for c in cases:
            if c in stored or c in seen:
                clash.add(c)
            seen.add(c)
        if clash:
            raise ExecutionError(f"refusing to write duplicate rows for cases {sorted(clash)}.")
        table = pa.Table.from_pylist(rows, schema=SCHEMA)
        path = Path(self.out_dir) / _PARTS / f"part-{min(cases):09d}-{uuid.uuid4().hex[:8]}.parquet"
        _atomic_write(path, lambda p: pq.write_table(table, p))
        self._new.update(cases)
        return path

    @property
    def n_done(self) -> int:
        """Cases stored, including those of this run."""
        return len(self.done) + len(self._new)

    def finalize(self) -> bool:
        """Merge the parts into ``results.parquet`` if every case has a row.

        Returns
        -------
        bool
            True if the study is complete (merged now or before).
        """
        out = Path(self.out_dir)
        if (out / _RESULTS).exists():
            return True
        if self.n_done < int(self.metadata["n_cases"]):
            return False
        table, bad = _read_parts(_part_files(out))
        if bad or table.num_rows != int(self.metadata["n_cases"]):
            return False
        table = _sorted(table)
        _atomic_write(out / _RESULTS, lambda p: pq.write_table(table, p))
        for f in _part_files(out):
            f.unlink()
        return True

    def close(self) -> None:
        """Release the lock."""
        if self._lock is not None:
            fcntl.flock(self._lock.fileno(), fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None
