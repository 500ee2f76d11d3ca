"""Benchmark: continuous syntheses on random near-degenerate problems (issue 16).

Run from the repository root::

    .venv/bin/python bench/bench_near_degenerate.py               # 2000 problems
    .venv/bin/python bench/bench_near_degenerate.py --cases 100   # a quick look
    .venv/bin/python bench/bench_near_degenerate.py --out r.jsonl # keep every row (resumable)
    .venv/bin/python bench/bench_near_degenerate.py --cases 200 --compare /tmp/base
                                                  # the same problems with another checkout

Each problem is a random robot (``goal_cases.random_robot``: M 20-120 kg, l 0.5-1.3 m, the
Earth, Mars or the Moon) with ``K_min`` within 0.1-2 % of Mgl (log-uniform) and ``K_max/K_min``
log-uniform in [1, 1000]: valid problems (``K_min > Mgl``), so stabilising gains exist for every
one of them (theory.md section 3). :func:`synth.synthesize` is called on each; the verdicts are

- **0 failures**: every problem ends with certified gains (no ``SolverError``, no other
  exception);
- **no false claims**: every certified decay rate holds against dense float eigenvalues
  (4097 stiffnesses, geometric, ends included) with a 1e-9 relative float margin, and stays
  below the proven bound w(K_min);
- **no runaway**: no certified rate below 1e-3 of w(K_min) (every closed-form start can run
  away to ``k -> 0`` on these intervals; synth must escalate instead of settling);
- **the baseline in the same run**: the certified rate is at least the rate of the closed-form
  nominal optimum at ``K_min`` judged by the same exact test over the interval (the gains a user
  without synth would take; ``None`` where that design is not robustly stable), reported as a
  ratio.

Timing is reported (median, 95th percentile, max) but judged only relative to the closed-form
baseline: the machine is shared.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from goal_cases import random_robot

from synth.analysis.certificate import certify_interval
from synth.analysis.decay import nominal_optimum
from synth.errors import SynthError
from synth.model.loop import Loop
from synth.model.parameters import StiffnessInterval
from synth.problem import Problem
from synth.synthesis import synthesize

MARGIN = 1e-9


def case(seed: int, index: int) -> Problem:
    """The random near-degenerate problem number ``index``.

    Parameters
    ----------
    seed : int
        Seed of the set.
    index : int
        Case number.

    Returns
    -------
    Problem
        The problem.
    """
    rng = random.Random(seed * 1_000_003 + index)
    robot = random_robot(rng)
    lo = robot.Mgl * (1.0 + math.exp(rng.uniform(math.log(0.001), math.log(0.02))))
    hi = lo * math.exp(rng.uniform(0.0, math.log(1000.0)))
    return Problem(robot, StiffnessInterval(lo, hi), name=f"nd{index:04d}")


def dense_rate(problem: Problem, gains, n: int = 4097) -> float:
    """Worst float decay rate over a geometric K grid (ends included), 1/s."""
    iv = problem.interval
    Ks = np.geomspace(iv.K_min, iv.K_max, n) if iv.K_max > iv.K_min else np.array([iv.K_min])
    loop = Loop.compliant_sole(problem.robot)
    return float(np.min(loop.decay_rates(gains, Ks)))


def run_case(problem: Problem) -> dict:
    """Synthesize, time and judge one problem."""
    row: dict = {"name": problem.name, "K_min/Mgl": problem.interval.K_min / problem.robot.Mgl,
                 "K_max/K_min": problem.interval.K_max / problem.interval.K_min}
    t0 = time.perf_counter()
    try:
        res = synthesize(problem)
    except SynthError as exc:
        row.update(status="failed", error=str(exc)[:300], time=time.perf_counter() - t0)
        return row
    except Exception as exc:  # a bench records every crash
        row.update(status="crashed", error=f"{type(exc).__name__}: {exc}"[:300],
                   time=time.perf_counter() - t0)
        return row
    row["time"] = time.perf_counter() - t0
    rate = res.certified_decay_rate
    dense = dense_rate(problem, res.gains)
    bound = problem.robot.foot_mode(problem.interval.K_min)
    false = dense < rate - MARGIN * max(1.0, abs(rate)) or rate > bound * (1 + MARGIN)
    t1 = time.perf_counter()
    try:
        base = certify_interval(problem.robot, nominal_optimum(problem.robot,
                                                               problem.interval.K_min),
                                problem.interval).decay_rate
    except SynthError:
        base = None
    row.update(status="false" if false else "certified", rate=rate, dense=dense, bound=bound,
               baseline=base, baseline_time=time.perf_counter() - t1,
               gains=[res.gains.f1, res.gains.f2, res.gains.k])
    return row


def main(argv: list[str] | None = None) -> int:
    """Run the bench; exit 0 when every verdict passes."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=2000, help="number of problems (2000)")
    ap.add_argument("--seed", type=int, default=16, help="seed of the set")
    ap.add_argument("--out", type=Path, default=None, help="JSON-lines file (resumable)")
    ap.add_argument("--compare", type=Path, default=None, metavar="OTHER_CHECKOUT",
                    help="also run the same problems with another checkout's synth (a "
                         "subprocess) and compare the certified rates case by case")
    args = ap.parse_args(argv)
    if args.compare is not None and not (args.compare / "synth" / "__init__.py").is_file():
        raise SystemExit(f"--compare expects a synth checkout, got {str(args.compare)!r}.")
    done: dict[str, dict] = {}
    if args.out is not None and args.out.exists():
        for line in args.out.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[r["name"]] = r
    rows = []
    sink = args.out.open("a") if args.out is not None else None
    try:
        for i in range(args.cases):
            p = case(args.seed, i)
            r = done.get(p.name)
            if r is None:
                r = run_case(p)
                if sink is not None:
                    sink.write(json.dumps(r) + "\n")
                    sink.flush()
            rows.append(r)
            if r["status"] != "certified" or i % 100 == 0:
                print(f"{r['name']} K_min/Mgl {r['K_min/Mgl']:.5f} ratio {r['K_max/K_min']:8.1f} "
                      f"{r['status']:9s} {r.get('rate', float('nan')):.6g} 1/s "
                      f"{r['time']:.2f} s {r.get('error', '')}", flush=True)
    finally:
        if sink is not None:
            sink.close()
    n = len(rows)
    bad = [r for r in rows if r["status"] in ("failed", "crashed")]
    false = [r for r in rows if r["status"] == "false"]
    times = sorted(r["time"] for r in rows)
    ok = [r for r in rows if r["status"] == "certified"]
    based = [r for r in ok if r["baseline"] is not None and r["baseline"] > 0]
    ratios = [r["rate"] / r["baseline"] for r in based]
    print(f"\n{n} near-degenerate problems (K_min/Mgl 1.001-1.02, K_max/K_min 1-1000)")
    print(f"  failures: {len(bad)}  [{'PASS' if not bad else 'FAIL'}: 0 wanted]")
    print(f"  false claims against {4097} dense float eigenvalues: {len(false)}  "
          f"[{'PASS' if not false else 'FAIL'}]")
    print(f"  time: median {statistics.median(times):.3f} s, "
          f"p95 {times[int(0.95 * (n - 1))]:.3f} s, max {times[-1]:.3f} s")
    weak = [r for r in ok if r["rate"] < 1e-3 * r["bound"]]
    print(f"  answers below 1e-3 w(K_min) (a runaway, not an optimum): {len(weak)}  "
          f"[{'PASS' if not weak else 'FAIL'}]")
    if ratios:
        print(f"  baseline (closed-form nominal optimum at K_min) robustly stable on "
              f"{len(based)} of {len(ok)}; synth / baseline: min {min(ratios):.3f}, "
              f"median {statistics.median(ratios):.3f}")
    if args.compare is not None:
        compare(rows, args.compare.resolve(), args.cases, args.seed)
    return 0 if not bad and not false and not weak else 1


def compare(rows: list[dict], other: Path, cases: int, seed: int) -> None:
    """Run the same problems with another checkout's synth and print the rate ratios.

    Parameters
    ----------
    rows : list of dict
        This checkout's rows.
    other : pathlib.Path
        Root of the other checkout.
    cases, seed : int
        The set.
    """
    import os
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory(prefix="near_degenerate_") as tmp:
        out = Path(tmp) / "other.jsonl"
        env = {**os.environ, "PYTHONPATH": str(other)}
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--cases", str(cases),
                        "--seed", str(seed), "--out", str(out)], env=env, cwd=other,
                       check=False, capture_output=True)
        theirs = {r["name"]: r for r in map(json.loads, out.read_text().splitlines())}
    ratios = []
    for r in rows:
        o = theirs.get(r["name"])
        if o is None or r["status"] != "certified" or o["status"] != "certified":
            continue
        ratios.append((r["rate"] / o["rate"], r["name"]))
    if not ratios:
        print(f"compare with {other}: no case certified by both")
        return
    geo = math.exp(statistics.fmean(math.log(q) for q, _ in ratios))
    lower = [n for q, n in ratios if q < 0.99]
    higher = [n for q, n in ratios if q > 1.01]
    same = sum(1 for q, _ in ratios if abs(q - 1.0) <= 1e-9)
    worst, best = min(ratios), max(ratios)
    failed = sum(1 for o in theirs.values() if o["status"] in ("failed", "crashed"))
    print(f"compare with {other} ({len(ratios)} cases certified by both, {failed} failures "
          f"there): rate / other geometric mean {geo:.4f}; within 1e-9 on {same}; lower by "
          f"> 1 % on {len(lower)} {lower[:8]}, higher by > 1 % on {len(higher)}; worst "
          f"{worst[0]:.4f} ({worst[1]}), best {best[0]:.4f} ({best[1]})")


if __name__ == "__main__":
    raise SystemExit(main())
