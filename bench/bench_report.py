"""Benchmark: `synth report` for every shipped problem (issue 17 target: <= 20 s each on a
2-core machine), against `synth run` of the same problem in the same run.

Run from the repository root::

    .venv/bin/python bench/bench_report.py                      # every problems/*.toml
    .venv/bin/python bench/bench_report.py problems/paper_foot.toml --repeats 2

Each repeat runs the whole command in a fresh process, as a user would, and records its wall
time and the CPU time of the process and its children (user + system; the report draws in
forked workers). The baseline is `synth run PROBLEM` in a fresh process, run just before: the
synthesis and certificates a report cannot do without. The script prints, per problem, the
median wall and CPU times of both, their ratio, and one PASS/FAIL line for the target judged on
the median wall time. The machine may be shared: the CPU time is the less noisy number, and the
load average is printed with each line.

With ``--compare OTHER_CHECKOUT`` (for example ``git worktree add /tmp/old dfb2a4c``), each
repeat also runs the other checkout's ``synth report`` just before this one's, and the table
gains its times and the CPU ratio: on a shared machine, where times drift with the load, that
is the fair comparison of two revisions.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 20.0


def _exe() -> list[str]:
    exe = ROOT / ".venv" / "bin" / "synth"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "synth.cli"]


def timed(cmd: list[str], root: Path = ROOT) -> tuple[float, float]:
    """Run ``cmd`` in checkout ``root``; return (wall time, CPU time of it and its children)
    in s."""
    t0 = time.perf_counter()
    env = {**os.environ, "MPLBACKEND": "Agg"}
    if root != ROOT:
        env["PYTHONPATH"] = str(root)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=root,
                            env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"command failed: {' '.join(cmd)}")
    return wall, usage.ru_utime + usage.ru_stime


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    int
        0 when every problem meets the target, 1 otherwise.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problems", nargs="*",
                        default=[str(p) for p in sorted((ROOT / "problems").glob("*.toml"))])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--compare", type=Path, default=None, metavar="OTHER_CHECKOUT",
                        help="also time the report of another checkout, just before this one")
    args = parser.parse_args(argv)
    other = args.compare.resolve() if args.compare is not None else None
    if other is not None and not (other / "synth" / "__init__.py").is_file():
        raise SystemExit(f"--compare expects a synth checkout, got {str(other)!r}.")
    ok = True
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_report_") as tmp:
        for problem in args.problems:
            name = Path(problem).stem
            path = str(Path(problem).resolve())
            base, rep, old = [], [], []
            for i in range(args.repeats):
                base.append(timed([*_exe(), "run", path]))
                if other is not None:
                    old.append(timed([sys.executable, "-m", "synth.cli", "report", path,
                                      "--out", f"{tmp}/{name}{i}-other"], other))
                rep.append(timed([*_exe(), "report", path, "--out", f"{tmp}/{name}{i}"]))
                load = os.getloadavg()[0]
                was = (f"; other checkout's report {old[-1][0]:.1f} s wall / "
                       f"{old[-1][1]:.1f} s cpu" if old else "")
                print(f"{name} run {i + 1}: synth run {base[-1][0]:.1f} s wall / "
                      f"{base[-1][1]:.1f} s cpu; synth report {rep[-1][0]:.1f} s wall / "
                      f"{rep[-1][1]:.1f} s cpu{was} (load {load:.1f})", flush=True)
            bw = statistics.median(w for w, _ in base)
            bc = statistics.median(c for _, c in base)
            rw = statistics.median(w for w, _ in rep)
            rc = statistics.median(c for _, c in rep)
            ow = statistics.median(w for w, _ in old) if old else None
            oc = statistics.median(c for _, c in old) if old else None
            rows.append((name, bw, bc, rw, rc, ow, oc))
            ok &= rw <= TARGET_S
    print()
    extra = " other checkout wall [s] | cpu [s] | cpu / other's |" if other else ""
    print("| problem | synth run wall [s] | cpu [s] | synth report wall [s] | cpu [s] | "
          "report / run (wall) |" + extra + " target |")
    print("|---|---:|---:|---:|---:|---:|" + ("---:|---:|---:|" if other else "") + "---|")
    for name, bw, bc, rw, rc, ow, oc in rows:
        cmp = f" {ow:.1f} | {oc:.1f} | {rc / oc:.2f} |" if oc is not None else ""
        print(f"| {name} | {bw:.1f} | {bc:.1f} | {rw:.1f} | {rc:.1f} | {rw / bw:.2f} |{cmp} "
              f"{'PASS' if rw <= TARGET_S else 'FAIL'} (<= {TARGET_S:g} s) |")
    print(f"\n{'PASS' if ok else 'FAIL'}: every report within {TARGET_S:g} s wall "
          f"(load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
