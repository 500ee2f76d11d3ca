"""Benchmark: `synth report` on the paper's robot (issue 10 target: <= 20 s).

Run from the repository root::

    .venv/bin/python bench/bench_report.py                     # problems/paper_table1.toml
    .venv/bin/python bench/bench_report.py problems/paper_foot.toml --repeats 2

Each repeat runs the whole command in a fresh process (``synth report PROBLEM --out TMP``),
as a user would, and prints its wall time and the child's CPU time (user + system). The machine
is shared, so wall time is noisy: compare runs made in one sitting, and read the CPU time as
the less noisy of the two. The script then prints one PASS/FAIL line for the target, judged on
the median wall time, and the certified rate of guideline D read back from ``report.md``
(issue 10: at least 2.0385 1/s once k is tuned; the old coarse sweep gave 2.0113).
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 20.0
GUIDELINE_D_TARGET = 2.0385


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_once(problem: Path, out: Path) -> tuple[float, float]:
    """Run ``synth report`` once; return (wall time, child CPU time) in s."""
    exe = ROOT / ".venv" / "bin" / "synth"
    cmd = [str(exe) if exe.exists() else "synth", "report", str(problem), "--out", str(out)]
    cpu0, t0 = _child_cpu(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT,
                   env={**os.environ, "MPLBACKEND": "Agg"})
    return time.perf_counter() - t0, _child_cpu() - cpu0


def guideline_d_rate(report_md: Path) -> float | None:
    """Certified rate of the guideline D row, read from the guideline section's rate table."""
    text = report_md.read_text(encoding="utf-8")
    section = text.split("## Against the paper's guidelines", 1)[-1].split("\n## ", 1)[0]
    for line in section.splitlines():
        m = re.match(r"^\| guideline D \| ([0-9][0-9.eE+-]*) \| ([0-9.eE+-]+) \| ", line)
        if m:
            return float(m.group(1))
    return None


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    int
        0 when the target is met, 1 otherwise.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problem", nargs="?", default=str(ROOT / "problems" / "paper_table1.toml"))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    walls, cpus = [], []
    with tempfile.TemporaryDirectory(prefix="bench_report_") as tmp:
        for i in range(args.repeats):
            wall, cpu = run_once(Path(args.problem), Path(tmp) / f"r{i}")
            walls.append(wall)
            cpus.append(cpu)
            print(f"run {i + 1}: wall {wall:.2f} s, cpu {cpu:.2f} s", flush=True)
        rate = guideline_d_rate(Path(tmp) / "r0" / "report.md")
    med = statistics.median(walls)
    print(f"synth report {Path(args.problem).name}: median wall {med:.2f} s "
          f"(min {min(walls):.2f} s), median cpu {statistics.median(cpus):.2f} s")
    ok = med <= TARGET_S
    print(f"{'PASS' if ok else 'FAIL'}: median wall time {med:.2f} s <= {TARGET_S:g} s")
    if rate is not None:
        print(f"guideline D certified rate: {rate!r} 1/s "
              f"({'PASS' if rate >= GUIDELINE_D_TARGET else 'FAIL'}: >= {GUIDELINE_D_TARGET})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
