"""Benchmark: the speed of the composed sampled-data certificates (issue 15, "a composed
``synth check`` in <= 2 s"), against a baseline revision in the same run.

Run from the repository root::

    .venv/bin/python bench/bench_sampled_check.py                      # vs 74e2cc4
    .venv/bin/python bench/bench_sampled_check.py --baseline-rev HEAD~3
    .venv/bin/python bench/bench_sampled_check.py --no-baseline --quick

Cases (each a fresh process, so that every import the call needs is counted once):

- ``check_deployed``: ``synth check problems/paper_deployed.toml`` at the continuous design of
  its loop (``f1, f2, k = 1582.63, 689.650, 0.0581101``): decay, damping and modulus of the
  equivalent roots over K, the +-1 % gain box, T = 5 ms, delay 5 ms, actuator lag 20 ms
  (:func:`synth.testing.check_goals`);
- ``goals_paper``: :func:`~synth.analysis.sampled_certificate.sampled_goal_analysis` of the
  paper's robot with ``gain_tolerance = 0.01, min_damping = 0.3`` at 5 ms + 5 ms;
- ``damping_deployed`` (not with ``--quick``): ``certify_sampled_damping`` on paper_deployed at
  ``(1252.63, 975.605, 0.0309143)``, tolerance 0.01.

The baseline is the package of ``--baseline-rev`` (``git archive`` into a temporary directory,
nothing in the work tree changes), timed the same way in the same run; the table gives wall
and CPU seconds, the ratio baseline/new, and the certified numbers of both (they must agree
or be tighter: larger decay and damping lower bounds, smaller modulus upper bounds).

Numbers before this work (74e2cc4, this machine, 2 cores shared with other jobs, so wall
times vary by +-30 % and more): ``synth check`` of paper_deployed 7.7-13 s wall;
``goals_paper`` 13.5 s under cProfile; ``damping_deployed`` ~18 s. Runs of this bench after it
(wall seconds, new vs 74e2cc4 in the same run, load 1.5-3 on 2 cores):
check_deployed 3.8 vs 8.7 (2.3x) and 5.6 vs 7.6; goals_paper 3.5 vs 7.6 (2.2x) and 3.8 vs
10.5; damping_deployed 27.8 vs 34.0 (1.2x; budget-bound, 1500 pieces, same certified value).
Where the rest goes (paper_deployed, CPU s): imports 0.7, decay certificate 1.1-1.2 (310
pieces), damping 1.1-1.3 (180 pieces), modulus 0.02 (8 pieces).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    "check_deployed": """
from synth.problem import load_problem
from synth.model.parameters import Gains
from synth.testing import check_goals
p = load_problem(ROOT + "/problems/paper_deployed.toml")
r = check_goals(p, Gains(1582.6342432539363, 689.6499250179347, 0.05811005222103944))
out = {"holds": r.holds, "lines": list(r.lines)}
""",
    "goals_paper": """
from dataclasses import replace
from synth.problem import Problem
from synth.problem.goals import Goals
from synth.problem.implementation import Implementation
from synth.model.parameters import Gains
from synth.analysis.sampled_certificate import sampled_goal_analysis
p = replace(Problem.paper(), goals=Goals(gain_tolerance=0.01, min_damping=0.3),
            implementation=Implementation(0.005, 0.005))
ga = sampled_goal_analysis(p, Gains(1426.1219833618497, 557.7292261974486,
                                    0.04180303992851693))
out = {"decay": ga.decay.value, "damping": ga.damping.value, "frequency": ga.frequency.value}
""",
    "damping_deployed": """
from synth.problem import load_problem
from synth.model.parameters import Gains
from synth.analysis.sampled_certificate import SampledScope, certify_sampled_damping
p = load_problem(ROOT + "/problems/paper_deployed.toml")
c = certify_sampled_damping(SampledScope.from_problem(p),
                            Gains(1252.6283794783249, 975.6047102337963, 0.030914295150951645),
                            tolerance=0.01)
out = {"damping": c.value, "boxes": c.boxes}
""",
}

RUNNER = """
import json, sys, time
t0, c0 = time.perf_counter(), time.process_time()
import synth.analysis.sampled_certificate as _sc
ROOT = {root!r}
{body}
out["wall"] = time.perf_counter() - t0
out["cpu"] = time.process_time() - c0
out["module"] = _sc.__file__
print("BENCH" + json.dumps(out))
"""


def _run(case: str, path: Path) -> dict:
    code = RUNNER.format(root=str(ROOT), body=CASES[case])
    env = dict(os.environ, PYTHONPATH=str(path))
    t0 = time.perf_counter()
    # cwd = the package root: "python -c" puts the working directory first on sys.path
    res = subprocess.run([sys.executable, "-c", code], env=env, cwd=str(path),
                         capture_output=True, text=True,
                         check=False)
    wall = time.perf_counter() - t0
    line = next((x for x in res.stdout.splitlines() if x.startswith("BENCH")), None)
    if line is None:
        raise RuntimeError(f"{case} failed under {path}:\n{res.stderr[-2000:]}")
    out = json.loads(line[5:])
    out["process_wall"] = wall
    return out


def _baseline(rev: str, tmp: Path) -> Path:
    tar = tmp / "base.tar"
    with tar.open("wb") as fh:
        subprocess.run(["git", "-C", str(ROOT), "archive", rev, "synth"], stdout=fh, check=True)
    with tarfile.open(tar) as tf:
        tf.extractall(tmp / "base", filter="data")
    return tmp / "base"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-rev", default="74e2cc4")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--quick", action="store_true", help="leave out damping_deployed")
    args = ap.parse_args()
    cases = [c for c in CASES if not (args.quick and c == "damping_deployed")]
    with tempfile.TemporaryDirectory() as td:
        base = None if args.no_baseline else _baseline(args.baseline_rev, Path(td))
        print(f"{'case':18s} {'new wall':>9s} {'new cpu':>8s} {'base wall':>9s} "
              f"{'base cpu':>8s} {'ratio':>6s}")
        walls = {}
        for case in cases:
            new = _run(case, ROOT)
            walls[case] = new["process_wall"]
            old = _run(case, base) if base is not None else None
            ratio = "" if old is None else f"{old['process_wall'] / new['process_wall']:6.2f}"
            print(f"{case:18s} {new['process_wall']:9.2f} {new['cpu']:8.2f} "
                  + (f"{old['process_wall']:9.2f} {old['cpu']:8.2f} " if old else " " * 19)
                  + ratio)
            for tag, r in (("new", new), ("base", old)):
                if r is None:
                    continue
                shown = {k: v for k, v in r.items() if k not in ("wall", "cpu", "process_wall")}
                print(f"    {tag}: {shown}")
        if "check_deployed" in walls:
            w = walls["check_deployed"]
            print(f"target: check_deployed <= 2 s wall: {w:.2f} s "
                  f"({'met' if w <= 2.0 else 'not met'})")


if __name__ == "__main__":
    main()
