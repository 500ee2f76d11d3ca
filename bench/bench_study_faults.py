"""Fault injection on a running study: workers and the parent killed, then resumed.

Runs one synthesis study (the first ``--cases`` robots of problems/studies/fleet_monte_carlo.toml)
through ``synth study`` as a separate process, five ways:

1. **clean**: on the local pool with ``--workers 2``, no fault; the baseline of rows and time;
2. **workers killed**: the oldest worker process that has been up ``--min-age`` seconds is
   sent SIGKILL every ``--kill-every`` seconds for the whole run (a case whose worker is
   killed twice gets the row ``crashed``, as it would for a real crash);
3. **parent killed**: the ``synth study`` process is sent SIGKILL, SIGTERM or SIGINT (in
   turn) once a few more parts are on disk, then the same command is run again, until the
   study is complete; after every SIGKILL the bench checks how long its workers outlive it;
4. **both**: workers killed all along and the parent killed and resumed;
5. **foreign part**: a part of the same study with another seed is copied into the study's
   results folder before it runs (then the parent is killed once and the study resumed).

After each, the results folder must hold exactly one row per case (no case missing, none
twice), every row must be backed by the exact test (synth.studies.verify.recertify), and every
row that is not ``crashed`` must equal the clean run's row (wall time and worker aside). It
prints one line per scenario with the ratios to the clean run.

Usage::

    .venv/bin/python bench/bench_study_faults.py [--cases N] [--kill-every S] [--quick]

``--quick`` (used by the slow test) runs 40 cases and fewer faults. The kill rate must leave a
new worker time to start, build its solvers and finish a case: if every case so far has
killed its worker (3 of them), synth stops with "the workers are broken, not the cases"
(exit 3), which the bench reports as a failure. Workers fork from a fork server and start in
milliseconds, so a study of 40-200 robots takes a few seconds: the defaults (a kill every
0.5 s, of a worker up 0.5 s) kill several workers per run. A scenario that meant to kill
workers and killed none fails (the run ended before any worker was old enough: lower
``--min-age``).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLEET = ROOT / "problems" / "studies" / "fleet_monte_carlo.toml"
VOLATILE = ("wall_time", "cpu_time", "worker")


def _children(pid: int) -> list[int]:
    """Pids of the processes whose parent is ``pid`` (Linux /proc)."""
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


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode("utf-8", "replace")
    except OSError:
        return ""


def _workers(pid: int) -> list[int]:
    """The study workers of a ``synth study`` process (not multiprocessing's tracker): the
    children of its fork server, or its spawned children."""
    out = []
    for k in _children(pid):
        if "spawn_main" in _cmdline(k):
            out.append(k)
        elif "forkserver" in _cmdline(k):
            out += [w for w in _children(k) if _alive(w)]
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def write_study(folder: Path, cases: int, seed: int | None = None) -> Path:
    """The fleet study cut to ``cases`` robots (and optionally another seed)."""
    text = FLEET.read_text(encoding="utf-8")
    text = text.replace('base = "../paper_table1.toml"',
                        f'base = "{ROOT / "problems" / "paper_table1.toml"}"')
    lines = []
    for line in text.splitlines():
        if line.strip().startswith("samples"):
            line = f"samples = {cases}"
        if seed is not None and line.strip().startswith("seed"):
            line = f"seed = {seed}"
        lines.append(line)
    path = folder / (f"fleet_{cases}.toml" if seed is None else f"fleet_{cases}_{seed}.toml")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@dataclass
class Outcome:
    """One scenario: what was done to it and what its folder holds."""

    label: str
    wall: float = 0.0
    runs: int = 0
    worker_kills: int = 0
    parent_kills: dict[str, int] = field(default_factory=dict)
    orphan_s: float = 0.0
    rows: int = 0
    unique: int = 0
    statuses: dict[str, int] = field(default_factory=dict)
    same_as_clean: int = 0
    compared: int = 0
    backed: bool = False
    foreign_set_aside: int = 0


def _command(study: Path, out: Path, chunk: int) -> list[str]:
    return [sys.executable, "-m", "synth.cli", "study", str(study), "--out", str(out),
            "--workers", "2", "--chunk-size", str(chunk), "--no-progress", "--no-figures"]


def _age(pid: int) -> float:
    """Seconds since process ``pid`` started."""
    with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
        start = int(fh.read().rsplit(")", 1)[1].split()[19])
    with open("/proc/uptime", encoding="ascii") as fh:
        up = float(fh.read().split()[0])
    return up - start / os.sysconf("SC_CLK_TCK")


def _killer(proc: subprocess.Popen, every: float, stop: threading.Event,
            counter: list[int], min_age: float) -> None:
    """SIGKILL one worker of ``proc`` every ``every`` s, the oldest that has been up for
    ``min_age`` s (a crash happens in a worker that runs cases, not in one still starting)."""
    while not stop.wait(every):
        workers = []
        for w in _workers(proc.pid):
            try:
                if _age(w) >= min_age:
                    workers.append((_age(w), w))
            except (OSError, IndexError, ValueError):
                continue
        if not workers:
            continue
        victim = max(workers)[1]
        try:
            os.kill(victim, signal.SIGKILL)
            counter[0] += 1
        except ProcessLookupError:
            pass


def _parts(out: Path) -> int:
    return len(list((out / "parts").glob("part-*.parquet")))


def run_scenario(label: str, study: Path, out: Path, *, chunk: int, kill_every: float | None,
                 parent_faults: int, fault_after_parts: int, timeout: float,
                 min_age: float = 6.0,
                 before_resume: Callable[[Path], None] | None = None) -> Outcome:
    """Run ``synth study`` until complete, injecting the faults the arguments ask for."""
    outcome = Outcome(label)
    signals = [signal.SIGKILL, signal.SIGTERM, signal.SIGINT]
    t0 = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    faults_left = parent_faults
    while True:
        outcome.runs += 1
        if outcome.runs > parent_faults + 5:
            raise RuntimeError(f"{label}: the study did not complete in {outcome.runs} runs")
        proc = subprocess.Popen(_command(study, out, chunk), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True, env=env,
                                start_new_session=True)
        stop, counter = threading.Event(), [0]
        killer = None
        if kill_every is not None:
            killer = threading.Thread(target=_killer, daemon=True,
                                      args=(proc, kill_every, stop, counter, min_age))
            killer.start()
        try:
            if faults_left:
                target = _parts(out) + fault_after_parts
                deadline = time.monotonic() + timeout
                while _parts(out) < target and proc.poll() is None:
                    if time.monotonic() > deadline:
                        raise RuntimeError(f"{label}: no progress in {timeout} s")
                    time.sleep(0.05)
                if proc.poll() is None:
                    sig = signals[(parent_faults - faults_left) % len(signals)]
                    workers = _workers(proc.pid)
                    if sig == signal.SIGKILL:
                        os.kill(proc.pid, sig)  # the parent alone, not its group
                        t_kill = time.monotonic()
                        while any(_alive(w) for w in workers) and time.monotonic() - t_kill < 10:
                            time.sleep(0.01)
                        outcome.orphan_s = max(outcome.orphan_s, time.monotonic() - t_kill)
                        if any(_alive(w) for w in workers):
                            raise RuntimeError(f"{label}: workers outlived their parent by 10 s")
                    else:
                        os.killpg(proc.pid, sig)  # as a terminal or a job runner would
                    name = signal.Signals(sig).name
                    outcome.parent_kills[name] = outcome.parent_kills.get(name, 0) + 1
                    faults_left -= 1
            _, err = proc.communicate(timeout=timeout)
        finally:
            stop.set()
            if killer is not None:
                killer.join()
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            outcome.worker_kills += counter[0]
        if "Traceback" in (err or ""):
            raise RuntimeError(f"{label}: a traceback on stderr:\n{err}")
        if proc.returncode == 0 and (out / "results.parquet").exists():
            break
        if proc.returncode not in (0, 1, 130, -signal.SIGKILL):
            raise RuntimeError(f"{label}: exit {proc.returncode}: {err}")
        if before_resume is not None:
            before_resume(out)
            before_resume = None
    outcome.wall = time.perf_counter() - t0
    return outcome


def check(outcome: Outcome, out: Path, n_cases: int, clean: dict[int, tuple] | None) -> None:
    """Fill in what the folder holds and compare it with the clean run."""
    from synth.studies.results import read_results
    from synth.studies.verify import recertify

    table = read_results(out)
    cases = table.column("case").to_pylist()
    outcome.rows, outcome.unique = len(cases), len(set(cases))
    if sorted(set(cases)) != list(range(n_cases)) or outcome.rows != n_cases:
        raise RuntimeError(f"{outcome.label}: {outcome.rows} rows, {outcome.unique} unique, "
                           f"for {n_cases} cases")
    status = table.column("status").to_pylist()
    outcome.statuses = {s: status.count(s) for s in sorted(set(status))}
    outcome.backed = recertify(table).ok
    outcome.foreign_set_aside = len(list((out / "parts").glob("*.foreign")))
    if clean is not None:
        for case, row in rows_of(out).items():
            if row[1] == "crashed":
                continue
            outcome.compared += 1
            outcome.same_as_clean += row == clean[case]


def rows_of(out: Path) -> dict[int, tuple]:
    from synth.studies.results import read_results

    table = read_results(out)
    keep = [n for n in table.column_names if n not in VOLATILE]
    return {r["case"]: tuple("nan" if isinstance(v, float) and math.isnan(v) else v
                             for v in r.values())
            for r in table.select(keep).to_pylist()}


def main(argv: list[str] | None = None) -> int:
    """Run the scenarios and print the table; 0 if every check held.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 when every scenario ends with one certified-or-crashed row per case, backed by the
        exact test, and equal to the clean run where not crashed; 1 otherwise.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=None,
                        help="robots of the fleet study (default 200; 40 with --quick)")
    parser.add_argument("--kill-every", type=float, default=0.5,
                        help="seconds between worker kills (default 0.5)")
    parser.add_argument("--min-age", type=float, default=0.5,
                        help="kill only workers up this long, s (default 0.5)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    if not sys.platform.startswith("linux"):
        print("bench_study_faults needs Linux (/proc)")
        return 1
    cases = args.cases or (40 if args.quick else 200)
    chunk, faults, timeout = 4, (2 if args.quick else 6), 600.0
    every, min_age = args.kill_every, args.min_age
    ok = True
    with tempfile.TemporaryDirectory(prefix="synth-faults-") as tmp:
        d = Path(tmp)
        study, other = write_study(d, cases), write_study(d, cases, seed=777)
        outcomes = []
        clean = run_scenario("clean", study, d / "clean", chunk=chunk, kill_every=None,
                             parent_faults=0, fault_after_parts=0, timeout=timeout)
        check(clean, d / "clean", cases, None)
        base = rows_of(d / "clean")
        outcomes.append(clean)
        # parts of the same study with another seed, for the foreign-part scenario
        run_scenario("other seed", other, d / "other", chunk=chunk, kill_every=None,
                     parent_faults=0, fault_after_parts=0, timeout=timeout)
        from synth.studies.results import ResultStore, read_metadata, read_results

        foreign_rows = read_results(d / "other").to_pylist()[:chunk]
        foreign_meta = read_metadata(d / "other")

        from synth.studies.spec import load_study

        mine = load_study(study)

        def copy_foreign(out: Path) -> None:
            """A results folder of this study holding only a part of the other seed's."""
            scratch = d / "scratch"
            shutil.rmtree(scratch, ignore_errors=True)
            with ResultStore(scratch, {k: foreign_meta[k] for k in
                                       ("fingerprint", "n_cases", "name")}) as store:
                part = store.write(foreign_rows)
            with ResultStore(out, {"fingerprint": mine.fingerprint(), "n_cases": mine.n_cases,
                                   "name": mine.name}):
                pass
            shutil.copyfile(part, out / "parts" / ("part-000000000-foreign0.parquet"))

        for label, kill_every, n_faults, hook in (
                ("workers killed", every, 0, None),
                ("parent killed", None, faults, None),
                ("both", every, faults, None),
                ("foreign part", None, 1, copy_foreign)):
            out = d / label.replace(" ", "_")
            if hook is not None:  # before the first run: no timing involved
                hook(out)
                hook = None
            o = run_scenario(label, study, out, chunk=chunk, kill_every=kill_every,
                             parent_faults=n_faults, fault_after_parts=2, timeout=timeout,
                             before_resume=hook, min_age=min_age)
            check(o, out, cases, base)
            outcomes.append(o)
    print(f"{'scenario':<16}{'runs':>5}{'worker':>8}{'parent':>20}{'orphan s':>9}{'rows':>6}"
          f"{'unique':>7}{'certified':>10}{'crashed':>8}{'same':>10}{'backed':>7}"
          f"{'wall s':>8}{'x clean':>8}")
    for o in outcomes:
        parent = ",".join(f"{k[3:]}{v}" for k, v in sorted(o.parent_kills.items())) or "-"
        same = f"{o.same_as_clean}/{o.compared}" if o.compared else "-"
        print(f"{o.label:<16}{o.runs:>5}{o.worker_kills:>8}{parent:>20}{o.orphan_s:>9.2f}"
              f"{o.rows:>6}{o.unique:>7}{o.statuses.get('certified', 0):>10}"
              f"{o.statuses.get('crashed', 0):>8}{same:>10}{'yes' if o.backed else 'NO':>7}"
              f"{o.wall:>8.1f}{o.wall / clean.wall:>8.2f}")
        ok &= o.backed and o.rows == o.unique == cases and o.same_as_clean == o.compared
        ok &= o.orphan_s < 1.0
        if o.label in ("workers killed", "both") and not o.worker_kills:
            print(f"{o.label}: no worker was killed (none was up {min_age} s before the run "
                  "ended): lower --min-age")
            ok = False
    foreign = outcomes[-1]
    ok &= foreign.foreign_set_aside == 1
    orphan = max(o.orphan_s for o in outcomes)
    print(f"foreign part set aside: {foreign.foreign_set_aside} (expected 1); workers gone "
          f"after kill -9 of the parent within {orphan:.2f} s")
    print("all checks held" if ok else "CHECKS FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
