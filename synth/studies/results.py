"""Study results on disk: one row per case, streamed as Parquet parts, resumable.

Layout of a results directory ``DIR``::

    DIR/study.json                 what was run: name, mode, varied parameters, case count and
                                   a fingerprint of every input (see StudySpec.fingerprint)
    DIR/parts/part-*.parquet       one file per finished chunk, while the study runs
    DIR/results.parquet            every row, sorted by case, once the study is complete
    DIR/.lock                      held while a run writes to DIR

Every part and ``results.parquet`` carry the study's fingerprint in their Parquet metadata
(key ``synth.fingerprint``). A part whose fingerprint, case numbers or inputs do not match the
study in ``study.json`` (a part copied in from another study, another seed, a hand-made file)
does not belong: readers skip it, and the next run moves it aside as ``*.foreign`` and runs its
cases again. Parts written before fingerprints were recorded are accepted when their inputs
match the study's cases.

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
import re
import stat
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import pyarrow as pa
import pyarrow.parquet as pq

from synth.errors import ExecutionError, ProblemFileError

__all__ = [
    "FINGERPRINT_KEY",
    "FORMAT",
    "INPUTS",
    "SCHEMA",
    "STATUSES",
    "ResultStore",
    "atomic_write",
    "lagged_rows",
    "read_metadata",
    "read_results",
    "safe_name",
    "study_complete",
]

FORMAT = "synth-study-results/1"
"""Format tag written to ``study.json``."""

STATUSES: tuple[str, ...] = (
    "certified", "limited", "unstable", "failed", "infeasible", "invalid", "error", "timeout",
    "crashed",
)
"""Row statuses.

``certified``: gains robustly stable on the whole interval, rate proven by the exact test
(in ``synthesize`` mode from a converged solve). ``limited``: as certified, but from a solve that
hit its iteration limit (only with ``allow_limited``). ``unstable``: ``evaluate`` mode, the
fixed gains are not robustly stable (the certified rate is <= 0). ``failed``: the synthesis
found no certified gains (:class:`~synth.errors.SolverError`). ``infeasible``:
``K_min <= M g l``, so no gains exist. ``invalid``: other unusable inputs (e.g.
``K_min > K_max``). ``error``: any other exception; its text is in ``error``. ``timeout``: the
case ran longer than the study's per-case time limit and was stopped; ``wall_time`` is the time
it ran. ``crashed``: the case killed its worker process (a crash in native code, the
out-of-memory killer) when run in a chunk, and again when retried alone; ``error`` says how the
worker died.

Two of these words are also :class:`~synth.status.SolverStatus` values with other meanings
(``limited`` and ``failed`` describe a whole case here, one solve there; the solve's own
outcome is in the ``solver_status`` column). They are kept so that results folders written
before stay readable and resumable.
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
    pa.field("ta", pa.float64()),
    pa.field("ts", pa.float64()),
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
delay s (NaN for a continuous-time controller), ta and ts s (the time constants of the
actuator lag and the sensor low-pass; NaN for none, or for the base problem's interval, which
``study.json`` gives as ``lags``), f1 N m/rad,
f2 N m s/rad, k rad/(N m s^2), rates and upper_bound 1/s (the proven bound on any gains' rate:
``w(K_min)`` for the paper's loop, NaN when ``K_min <= Mgl``; with lags the loop's own bound,
:meth:`synth.model.loop.Loop.decay_bound`, NaN where none is proven), wall_time and cpu_time
(CPU time of the worker thread) s. Gains and rates are NaN when the case produced none. A file
written before ``ta`` and ``ts`` existed reads them as null (NaN): no lags.
"""

INPUTS: tuple[str, ...] = ("M", "g", "l", "J1", "J2", "K_min", "K_max", "period", "delay",
                           "ta", "ts")
"""Input columns of a row: together with ``case`` they say which case of the study it is."""

FINGERPRINT_KEY = b"synth.fingerprint"
"""Parquet metadata key that holds the study's fingerprint in every part and results file."""

_RESULTS = "results.parquet"
_PARTS = "parts"
_META = "study.json"
_LOCK = ".lock"
_MAX_META_BYTES = 1 << 20
_MAX_NAME = 200
_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def lagged_rows(table: pa.Table, metadata: dict[str, Any]) -> Any:
    """Which rows' loops have an actuator or sensor lag (orders 5 and 6).

    Parameters
    ----------
    table : pyarrow.Table
        Rows (columns of :data:`SCHEMA`).
    metadata : dict
        The study's ``study.json``. Its ``lags`` are the base problem's lag tables, which every
        case has; a row gives a lag's time constant in ``ta``/``ts`` unless it is an interval.

    Returns
    -------
    numpy.ndarray of bool
        True for a row whose loop has a lag: ``w(K_min)`` is not a proven bound there.
    """
    import numpy as np

    if metadata.get("lags"):
        return np.ones(table.num_rows, dtype=bool)
    out = np.zeros(table.num_rows, dtype=bool)
    for c in ("ta", "ts"):
        if c in table.column_names:
            out |= np.isfinite(np.asarray(table.column(c).to_numpy(zero_copy_only=False),
                                          dtype=float))
    return out


def safe_name(text: str, *, limit: int = 60) -> str:
    """A file-name-safe form of a user string (a study name, say), never a path.

    Parameters
    ----------
    text : str
        Any text.
    limit : int, optional
        Longest result, characters (default 60).

    Returns
    -------
    str
        Letters, digits, ``.``, ``_`` and ``-`` only, not starting with ``.`` or ``-``, at most
        ``limit`` characters, never empty (``"study"``). When ``text`` had to be changed, a
        short hash of it is appended so that two different names stay different.
    """
    clean = _SAFE.sub("_", str(text)).lstrip(".-_")[:limit].rstrip("._-")
    if clean == text and clean:
        return clean
    import hashlib

    digest = hashlib.sha256(str(text).encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{clean or 'study'}-{digest}"


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Path], Any]) -> None:
    """Write a file through ``write(tmp_path)`` to a temporary name, fsync, rename to ``path``.

    A reader sees the old file or the new one, never a part. A symbolic link at ``path`` is
    replaced, never written through.

    Parameters
    ----------
    path : pathlib.Path
        The file to write.
    write : callable
        ``write(tmp_path)`` writes the contents to ``tmp_path``.

    Raises
    ------
    ExecutionError
        If the file cannot be written (disk full, permissions, folder removed, ``path`` is a
        directory).
    """
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        if path.is_dir() and not path.is_symlink():
            raise IsADirectoryError(21, "it is a directory")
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


def _not_a_record(path: Path, why: str) -> ProblemFileError:
    return ProblemFileError(
        f"{str(path.parent)!r} is not a synth study results folder: {path.name} {why}. Give the "
        "--out folder of a `synth study` run (or delete this folder and run the study again)."
    )


def _check_metadata_record(meta: object, path: Path) -> dict[str, Any]:
    """Refuse a ``study.json`` that synth did not write: wrong shape, type or range."""
    from synth.studies.spec import _MAX_CASES, MODES, PARAMETERS

    if not isinstance(meta, dict):
        raise _not_a_record(path, f"holds a JSON {type(meta).__name__}, not an object")
    for key in ("fingerprint", "n_cases"):
        if key not in meta:
            raise _not_a_record(path, f"has no {key!r}")
    fp, n = meta["fingerprint"], meta["n_cases"]
    if not isinstance(fp, str) or not re.fullmatch(r"[0-9A-Za-z]{1,128}", fp):
        raise _not_a_record(path, f"has a fingerprint that is not a hex digest ({fp!r:.40})")
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= _MAX_CASES:
        raise _not_a_record(path, f"has n_cases = {n!r:.40}, expected a whole number in "
                                  f"[1, {_MAX_CASES}]")
    if "format" in meta and meta["format"] != FORMAT:
        raise _not_a_record(path, f"has format {meta['format']!r:.40}; this synth reads "
                                  f"{FORMAT!r}")
    for key in ("name", "source", "description", "created"):
        if key in meta and not isinstance(meta[key], str):
            raise _not_a_record(path, f"has a {key} that is not text ({meta[key]!r:.40})")
    if len(meta.get("name", "")) > _MAX_NAME:
        raise _not_a_record(path, f"has a name longer than {_MAX_NAME} characters")
    if "mode" in meta and meta["mode"] not in MODES:
        raise _not_a_record(path, f"has mode {meta['mode']!r:.40}, expected one of "
                                  f"{', '.join(MODES)}")
    if "method" in meta and meta["method"] not in ("grid", "monte_carlo"):
        raise _not_a_record(path, f"has method {meta['method']!r:.40}, expected grid or "
                                  "monte_carlo")
    varied = meta.get("varied", [])
    if (not isinstance(varied, list) or len(set(map(str, varied))) != len(varied)
            or not all(isinstance(v, str) and v in PARAMETERS for v in varied)):
        raise _not_a_record(path, f"has varied = {varied!r:.60}, expected a list of distinct "
                                  f"parameter names ({', '.join(PARAMETERS)})")
    seed = meta.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise _not_a_record(path, f"has seed = {seed!r:.40}, expected a whole number")
    lags = meta.get("lags", {})
    if not isinstance(lags, dict) or not all(
            k in ("ta", "ts") and isinstance(v, list) and len(v) == 2
            and all(isinstance(x, int | float) and not isinstance(x, bool) and 0.0 < x < 1e300
                    for x in v) for k, v in lags.items()):
        raise _not_a_record(path, f"has lags = {lags!r:.60}, expected {{\"ta\": [min, max], "
                                  "\"ts\": [min, max]}} in s")
    return meta


def read_metadata(out_dir: str | Path) -> dict[str, Any]:
    """Read and check ``study.json`` of a results directory.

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
        If the directory holds no study results, or a ``study.json`` that synth did not write
        (not a JSON object, a missing fingerprint or case count, a wrong type or value).
    """
    path = Path(out_dir) / _META
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise _not_a_record(path, "is not a regular file")
        if info.st_size > _MAX_META_BYTES:
            raise _not_a_record(path, f"is larger than {_MAX_META_BYTES // 1024} KiB")
        with open(path, "rb") as fh:
            raw = fh.read(_MAX_META_BYTES + 1)
        if len(raw) > _MAX_META_BYTES:
            raise _not_a_record(path, f"is larger than {_MAX_META_BYTES // 1024} KiB")
        meta = json.loads(raw.decode("utf-8"))
    except ProblemFileError:
        raise
    except FileNotFoundError:
        raise ProblemFileError(f"{str(out_dir)!r} holds no study results (no {_META}). Give "
                               "the --out folder of a `synth study` run.") from None
    except NotADirectoryError:
        raise ProblemFileError(f"{str(out_dir)!r} is not a folder. Give the --out folder of a "
                               "`synth study` run.") from None
    except OSError as exc:
        raise ProblemFileError(f"cannot read {str(path)!r}: {exc.strerror or exc}.") from None
    except UnicodeDecodeError:
        raise _not_a_record(path, "is not UTF-8 text") from None
    except ValueError as exc:
        if "null" in str(exc):  # os.stat of a path with a NUL character
            raise ProblemFileError(f"{str(out_dir)!r} is not a valid path.") from None
        raise _not_a_record(path, "is not valid JSON") from None
    except RecursionError:  # deep nesting
        raise _not_a_record(path, "is not valid JSON") from None
    return _check_metadata_record(meta, path)


def _part_files(out_dir: Path) -> list[Path]:
    parts = out_dir / _PARTS
    if not parts.is_dir() or parts.is_symlink():
        return []
    return sorted(f for f in parts.glob("part-*.parquet") if f.is_file() and not f.is_symlink())


def _read_file(path: Path) -> tuple[pa.Table, bytes | None]:
    """Read a results file with :data:`SCHEMA`; return it and its fingerprint (or None)."""
    table = pq.read_table(path, schema=SCHEMA)
    meta = pq.read_schema(path).metadata or {}
    return table, meta.get(FINGERPRINT_KEY)


def _same_inputs(table: pa.Table, expected: Sequence[Sequence[float]]) -> bool:
    """Whether each row's inputs are bit for bit those of its case (NaN equal to NaN)."""
    import numpy as np

    cases = np.asarray(table.column("case").to_numpy(zero_copy_only=False), dtype=np.int64)
    got = np.column_stack([np.asarray(table.column(c).to_numpy(zero_copy_only=False),
                                      dtype=float) for c in INPUTS])
    want = np.asarray(expected, dtype=float)[cases].reshape(got.shape)
    return bool(np.all((got == want) | (np.isnan(got) & np.isnan(want))))


def _foreign(table: pa.Table, fingerprint: bytes | None, meta: dict[str, Any],
             expected: Sequence[Sequence[float]] | None) -> str | None:
    """Why the rows of one file do not belong to the study of ``meta`` (None: they do)."""
    if fingerprint is not None and fingerprint.decode("utf-8", "replace") != meta["fingerprint"]:
        return "written by another study (its fingerprint differs)"
    cases = table.column("case").to_pylist()
    n = int(meta["n_cases"])
    if any(c is None or not 0 <= c < n for c in cases):
        return f"has case numbers outside 0..{n - 1}"
    if len(set(cases)) != len(cases):
        return "holds a case twice"
    if not set(table.column("status").to_pylist()) <= set(STATUSES):
        return "has row statuses synth does not write"
    if expected is not None and not _same_inputs(table, expected):
        return "has inputs that are not this study's cases"
    return None


@dataclass(frozen=True, slots=True)
class _Scan:
    table: pa.Table
    corrupt: tuple[Path, ...]
    foreign: tuple[tuple[Path, str], ...]
    duplicate: tuple[Path, ...]


def _scan_parts(files: list[Path], meta: dict[str, Any],
                expected: Sequence[Sequence[float]] | None) -> _Scan:
    """Read parts; keep those that belong, in file order, and no case twice."""
    tables, corrupt, foreign, duplicate = [], [], [], []
    seen: set[int] = set()
    for f in files:
        try:
            table, fp = _read_file(f)
        except (OSError, pa.ArrowException, ValueError):
            corrupt.append(f)
            continue
        why = _foreign(table, fp, meta, expected)
        if why is not None:
            foreign.append((f, why))
            continue
        cases = set(table.column("case").to_pylist())
        if cases & seen:
            duplicate.append(f)
            continue
        seen |= cases
        tables.append(table)
    table = pa.concat_tables(tables) if tables else SCHEMA.empty_table()
    return _Scan(table, tuple(corrupt), tuple(foreign), tuple(duplicate))


def _sorted(table: pa.Table) -> pa.Table:
    return table.sort_by("case") if table.num_rows else table


def _final_problem(out: Path, meta: dict[str, Any],
                   expected: Sequence[Sequence[float]] | None) -> tuple[pa.Table | None, str]:
    """Read ``results.parquet``; return ``(table, "")`` or ``(None, why it is unusable)``."""
    final = out / _RESULTS
    try:
        table, fp = _read_file(final)
    except (OSError, pa.ArrowException, ValueError):
        return None, "cannot be read (truncated or not a Parquet file)"
    why = _foreign(table, fp, meta, expected)
    if why is None and table.num_rows != int(meta["n_cases"]):
        why = f"has {table.num_rows} rows for {meta['n_cases']} cases"
    return (None, why) if why is not None else (table, "")


def _final_kind(out: Path) -> str:
    """``"file"``, ``"none"`` or ``"other"`` (a directory, a FIFO, a dangling link...)."""
    final = out / _RESULTS
    if final.is_symlink():
        return "other"
    try:
        mode = os.stat(final).st_mode
    except FileNotFoundError:
        return "none"
    except OSError:
        return "other"
    return "file" if stat.S_ISREG(mode) else "other"


def read_results(out_dir: str | Path) -> pa.Table:
    """All rows written so far, sorted by case.

    Works on a complete study (``results.parquet``) and on one that is running or was
    interrupted (the finished parts). Parts that cannot be read, or that do not belong to this
    study (another fingerprint, case numbers out of range, a case already read from another
    part), are skipped; the next run sets them aside and redoes their cases.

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
        If the directory holds no study results, or its ``results.parquet`` is damaged or
        belongs to another study.
    """
    out = Path(out_dir)
    meta = read_metadata(out)
    kind = _final_kind(out)
    if kind == "other":
        raise ProblemFileError(
            f"{str(out / _RESULTS)!r} is not a regular file. Remove it and run the same "
            "`synth study` command again to rebuild it."
        )
    if kind == "file":
        table, why = _final_problem(out, meta, None)
        if table is None:
            raise ProblemFileError(
                f"{str(out / _RESULTS)!r} {why}. Run the same `synth study` command again: it "
                "sets the file aside and runs the study's cases again."
            )
        return table
    return _sorted(_scan_parts(_part_files(out), meta, None).table)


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
    return _final_kind(Path(out_dir)) == "file"


def _set_aside(path: Path, suffix: str) -> Path:
    target = path.with_name(f"{path.name}.{suffix}")
    if target.exists() or target.is_symlink():
        target = path.with_name(f"{path.name}.{uuid.uuid4().hex[:8]}.{suffix}")
    path.rename(target)
    return target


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
    expected : array_like, optional
        The inputs (:data:`INPUTS`) of every case, by case number, shape ``(n_cases, 11)``
        (a numpy array is used without a copy). When given, a stored row whose inputs differ
        from its case's does not belong to this study.

    Notes
    -----
    Only the process that runs the study writes; workers return rows to it. Opening the store
    removes temporary files left by a killed writer and moves aside the files whose rows cannot
    be used, so that their cases run again: unreadable ones as ``*.corrupt``, parts of another
    study as ``*.foreign``, a part repeating cases of another part as ``*.duplicate``.
    :attr:`notices` says what was moved.
    """

    out_dir: Path
    metadata: dict[str, Any]
    expected: Sequence[Sequence[float]] | None = None
    done: frozenset[int] = field(default=frozenset(), init=False)
    quarantined: tuple[Path, ...] = field(default=(), init=False)
    notices: tuple[str, ...] = field(default=(), init=False)
    _lock: IO[str] | None = field(default=None, init=False, repr=False)
    _meta: dict[str, Any] = field(default_factory=dict, init=False, repr=False)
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
            If the directory holds a different study, or files synth cannot use in place of
            its own (a ``parts`` or ``results.parquet`` that is a link or a directory).
        ExecutionError
            If the directory cannot be created or written, or another run holds its lock.
        """
        out = Path(self.out_dir)
        if str(self.out_dir) == "":
            raise ProblemFileError("the results folder is empty text. Give a folder name, for "
                                   "example --out out/my_study.")
        for sub in (_PARTS, _RESULTS, _META, _LOCK):
            if (out / sub).is_symlink():
                raise ProblemFileError(
                    f"{str(out / sub)!r} is a symbolic link; synth writes only inside the "
                    "results folder. Remove the link, or use another --out."
                )
        try:
            out.mkdir(parents=True, exist_ok=True)
            (out / _PARTS).mkdir(exist_ok=True)
            fd = os.open(out / _LOCK, os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC
                         | getattr(os, "O_NOFOLLOW", 0), 0o644)
            lock = os.fdopen(fd, "w")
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
        if meta_path.exists() or meta_path.is_symlink():
            old = read_metadata(out)
            if old.get("fingerprint") != self.metadata["fingerprint"]:
                raise ProblemFileError(
                    f"{str(out)!r} holds results of a different study ({old.get('name')!r}, "
                    f"{old.get('n_cases')} cases, other inputs). Use another --out, or delete "
                    "that directory to start again."
                )
            self._meta = old
            return
        meta = {"format": FORMAT, **self.metadata,
                "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
        atomic_write(meta_path, lambda p: p.write_text(json.dumps(meta, indent=2) + "\n",
                                                        encoding="utf-8"))
        self._meta = meta

    def _remove_temporaries(self, folder: Path) -> None:
        for tmp in folder.glob(".*.tmp"):
            if tmp.is_file() and not tmp.is_symlink():
                with contextlib.suppress(OSError):
                    tmp.unlink()

    def _scan(self, out: Path) -> None:
        self._remove_temporaries(out)
        self._remove_temporaries(out / _PARTS)
        notices: list[str] = []
        kind = _final_kind(out)
        if kind == "other":
            raise ProblemFileError(
                f"{str(out / _RESULTS)!r} is not a regular file (a directory?), so synth "
                "cannot write the merged results there. Remove it and run the same command "
                "again, or use another --out."
            )
        table = None
        if kind == "file":
            table, why = _final_problem(out, self._meta, self.expected)
            if table is None:
                moved = _set_aside(out / _RESULTS, "corrupt" if "cannot be read" in why
                                   else "foreign")
                notices.append(f"{_RESULTS} {why}; moved it aside as {moved.name} and running "
                               "its cases again")
            else:
                # A merge finished; leftover parts (a kill between merge and clean-up) are
                # copies.
                for f in _part_files(out):
                    f.unlink()
        if table is None:
            scan = _scan_parts(_part_files(out), self._meta, self.expected)
            table = scan.table
            for f in scan.corrupt:
                notices.append(f"part {f.name} cannot be read; moved it aside as "
                               f"{_set_aside(f, 'corrupt').name} and running its cases again")
            for f, why in scan.foreign:
                notices.append(f"part {f.name} {why}; moved it aside as "
                               f"{_set_aside(f, 'foreign').name} and running its cases again")
            for f in scan.duplicate:
                notices.append(f"part {f.name} repeats cases of another part; moved it aside "
                               f"as {_set_aside(f, 'duplicate').name}")
            self.quarantined = scan.corrupt
        self.notices = tuple(notices)
        self.done = frozenset(table.column("case").to_pylist())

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
        table = self._stamp(pa.Table.from_pylist(rows, schema=SCHEMA))
        path = Path(self.out_dir) / _PARTS / f"part-{min(cases):09d}-{uuid.uuid4().hex[:8]}.parquet"
        atomic_write(path, lambda p: pq.write_table(table, p))
        self._new.update(cases)
        return path

    def _stamp(self, table: pa.Table) -> pa.Table:
        fp = str(self.metadata["fingerprint"]).encode("utf-8")
        return table.replace_schema_metadata({**(table.schema.metadata or {}),
                                              FINGERPRINT_KEY: fp})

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
        if _final_kind(out) == "file":
            return True
        n = int(self.metadata["n_cases"])
        if self.n_done < n:
            return False
        scan = _scan_parts(_part_files(out), self._meta, self.expected)
        table = scan.table
        if scan.corrupt or scan.foreign or scan.duplicate or table.num_rows != n:
            return False
        table = self._stamp(_sorted(table))
        atomic_write(out / _RESULTS, lambda p: pq.write_table(table, p))
        for f in _part_files(out):
            f.unlink()
        return True

    def close(self) -> None:
        """Release the lock."""
        if self._lock is not None:
            fcntl.flock(self._lock.fileno(), fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None
