"""Benchmark: ``synth run`` and ``synth check`` of ``problems/paper_deployed.toml`` (issue 15,
"a composed synthesis of paper_deployed.toml in <= 10 s; a composed synth check in <= 2 s"),
against a baseline in the same run.

Run from the repository root::

    .venv/bin/python bench/bench_deployed.py              # 3 repeats of each case
    .venv/bin/python bench/bench_deployed.py --repeats 1

Cases, each a fresh ``python -m synth.cli`` process (imports and solver construction counted,
as a user sees them):

- ``run deployed``: ``synth run problems/paper_deployed.toml --json OUT`` (gain tolerance 0.01,
  min_damping 0.2, 200 Hz with a one-period delay, actuator lag 20 ms: the composed sampled-data
  synthesis, ball-arithmetic certificates of decay, damping and modulus over the gain box);
- ``check deployed``: ``synth check problems/paper_deployed.toml --gains OUT`` on that output;
- baseline ``run continuous`` / ``check continuous``: the same two commands on the same file
  without its ``[implementation]`` table (the continuous-time loop with the same lag and goals:
  the design the sampled one is compared with).

Printed: median wall and CPU seconds of each case, the ratio deployed / continuous, the
certified numbers, the machine load (the bench shares 2 cores with other jobs: wall times vary
by tens of per cent) and PASS/FAIL for: run <= 10 s wall, check <= 2 s wall, both exit 0, and
the certified decay rate >= 1.1259956338582349 1/s (what commit 6f4f2c6 certified).

Measured (one repeat each, the same minutes, a 2-core machine shared with other jobs at load
4-5, so the processes got about a third of a core: CPU seconds are the fairer number):
commit 6f4f2c6 run 42.2 s wall / 14.1 s CPU, check 12.5 s / 4.16 s (decay 1.125996, damping
0.201995); this bench's commit run 19.3 s / 6.31 s, check 4.54 s / 1.53 s (decay 1.130896,
damping 0.200015); the continuous baseline run 18-19 s / 6.1-6.5 s, check 2.3-3.5 s /
0.8-1.2 s. At load about 3: run 5.9 s wall / 5.2 s CPU, check 1.5 s / 1.4 s.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "problems" / "paper_deployed.toml"
DECAY_FLOOR = 1.1259956338582349
"""Certified decay rate of paper_deployed at commit 6f4f2c6 (before this bench), 1/s."""


def _without_implementation(text: str) -> str:
    out, skip = [], False
    for line in text.splitlines():
        if line.strip().startswith("["):
            skip = line.strip() == "[implementation]"
        if not skip:
            out.append(line)
    return "\n".join(out).replace('name = "paper_deployed"', 'name = "paper_deployed_continuous"')


def _timed(args: list[str]) -> tuple[float, float, int, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "synth.cli", *args], capture_output=True,
                          text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc.returncode, proc.stdout + proc.stderr


def _case(name: str, problem: Path, out: Path, repeats: int) -> dict:
    runs, checks, codes = [], [], []
    for _ in range(repeats):
        runs.append(_timed(["run", str(problem), "--json", str(out)]))
        checks.append(_timed(["check", str(problem), "--gains", str(out)]))
    codes = [r[2] for r in runs] + [c[2] for c in checks]
    data = json.loads(out.read_text()) if out.exists() else {}
    row = {
        "name": name,
        "run_wall": statistics.median(r[0] for r in runs),
        "run_cpu": statistics.median(r[1] for r in runs),
        "check_wall": statistics.median(c[0] for c in checks),
        "check_cpu": statistics.median(c[1] for c in checks),
        "codes": codes,
        "decay": data.get("certified_decay_rate"),
        "damping": data.get("certified_min_damping"),
        "check_out": checks[-1][3],
        "run_out": runs[-1][3],
    }
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        cont = Path(tmp) / "paper_deployed_continuous.toml"
        cont.write_text(_without_implementation(PROBLEM.read_text()))
        new = _case("deployed", PROBLEM, Path(tmp) / "deployed.json", args.repeats)
        base = _case("continuous", cont, Path(tmp) / "continuous.json", args.repeats)
    load1 = os.getloadavg()
    print(f"load average (1, 5, 15 min) before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, "
          f"after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} (2 cores)")
    print(f"{'case':12s} {'run wall':>9s} {'run cpu':>8s} {'check wall':>11s} {'check cpu':>10s}"
          "  certified decay (1/s), damping")
    for r in (new, base):
        print(f"{r['name']:12s} {r['run_wall']:8.2f}s {r['run_cpu']:7.2f}s "
              f"{r['check_wall']:10.2f}s {r['check_cpu']:9.2f}s  {r['decay']!r}, "
              f"{r['damping']!r}")
    print(f"ratio deployed / continuous: run {new['run_wall'] / base['run_wall']:.2f} (wall), "
          f"{new['run_cpu'] / base['run_cpu']:.2f} (cpu); check "
          f"{new['check_wall'] / base['check_wall']:.2f} (wall), "
          f"{new['check_cpu'] / base['check_cpu']:.2f} (cpu)")
    ok = True
    for good, text in (
        (new["run_wall"] <= 10.0, f"synth run paper_deployed {new['run_wall']:.2f} s wall <= 10 s"),
        (new["check_wall"] <= 2.0,
         f"synth check paper_deployed {new['check_wall']:.2f} s wall <= 2 s"),
        (all(c == 0 for c in new["codes"] + base["codes"]),
         f"every run and check exits 0 (deployed {new['codes']}, continuous {base['codes']})"),
        (new["decay"] is not None and new["decay"] >= DECAY_FLOOR,
         f"certified decay {new['decay']!r} >= {DECAY_FLOOR!r} 1/s (commit 6f4f2c6)"),
    ):
        print(f"{'PASS' if good else 'FAIL'}: {text}")
        ok &= good
    if not ok:
        print(new["run_out"][-2000:], new["check_out"][-2000:], sep="\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
