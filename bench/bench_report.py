"""Benchmark: `synth report` for every shipped problem (issue 17 target: <= 20 s each on a
2-core machine), against `synth run` of the same problem in the same run.

Run from the repository root::

    .venv/bin/python bench/bench_report.py                      # every problems/*.toml
    .venv/bin/python bench/bench_report.py problems/paper_foot.toml --repeats 2

Each repeat runs the whole command in a fresh process, as a user would, and records its wall
time and the CPU time of the process and its children (user + system; the report draws in two
forked workers). The baseline is `synth run PROBLEM` in a fresh process, run just before: the
synthesis and certificates a report cannot do without. The script prints, per problem, the
median wall and CPU times of both, their ratio, and one PASS/FAIL line for the target judged on
the median wall time. The machine may be shared: the CPU time is the less noisy number, and the
load average is printed with each line.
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


def timed(cmd: list[str]) -> tuple[float, float]:
    """Run ``cmd``; return (wall time, CPU time of it and its children) in s."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
                            env={**os.environ, "MPLBACKEND": "Agg"})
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
    args = parser.parse_args(argv)
    ok = True
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_report_") as tmp:
        for problem in args.problems:
            name = Path(problem).stem
            base, rep = [], []
            for i in range(args.repeats):
                base.append(timed([*_exe(), "run", problem]))
                rep.append(timed([*_exe(), "report", problem, "--out", f"{tmp}/{name}{i}"]))
                load = os.getloadavg()[0]
                print(f"{name} run {i + 1}: synth run {base[-1][0]:.1f} s wall / "
                      f"{base[-1][1]:.1f} s cpu; synth report {rep[-1][0]:.1f} s wall / "
                      f"{rep[-1][1]:.1f} s cpu (load {load:.1f})", flush=True)
            bw = statistics.median(w for w, _ in base)
            bc = statistics.median(c for _, c in base)
            rw = statistics.median(w for w, _ in rep)
            rc = statistics.median(c for _, c in rep)
            rows.append((name, bw, bc, rw, rc))
            ok &= rw <= TARGET_S
    print()
    print("| problem | synth run wall [s] | cpu [s] | synth report wall [s] | cpu [s] | "
          "report / run (wall) | target |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for name, bw, bc, rw, rc in rows:
        print(f"| {name} | {bw:.1f} | {bc:.1f} | {rw:.1f} | {rc:.1f} | {rw / bw:.2f} | "
              f"{'PASS' if rw <= TARGET_S else 'FAIL'} (<= {TARGET_S:g} s) |")
    print(f"\n{'PASS' if ok else 'FAIL'}: every report within {TARGET_S:g} s wall "
          f"(load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
