"""Benchmark: goal synthesis on random goal problems against a global baseline (issue 16).

Run from the repository root::

    .venv/bin/python bench/bench_goal_search.py                 # 304 random goal problems
    .venv/bin/python bench/bench_goal_search.py --quick         # 16 problems, small DE budget
    .venv/bin/python bench/bench_goal_search.py --out r.jsonl   # keep every row (resumable;
                                                                # synth's rows in r.jsonl.synth)

The problems (``bench/goal_cases.py``: random robots; a quarter with ``K_min`` within 0.1-2 %
of Mgl, the rest up to 31 Mgl; ``K_max/K_min`` up to 1000; eight kinds of goals: gain
tolerance, tolerance plus damping, damping, |s|, tolerance plus |s|, tolerance plus damping
plus a decay floor, objective "tolerance", objective "tolerance" plus damping) are solved by

1. :func:`synth.synthesize` in this process (timed, nothing else of this run competing), and
2. the baseline (``goal_cases.baseline_goal``: differential evolution + Nelder-Mead on the
   sampled objective with penalties, judged by synth's own exact certificates; for a problem
   where it finds no certified-feasible gains, the same search maximising each failing goal
   with the others held) in a pool of ``--workers`` processes.

It prints one line per problem and the verdicts of issue 16:

- where the baseline finds gains that certify the goals, synth finds certified gains at
  >= 0.99 of the baseline's certified objective in >= 99 % of those cases;
- every case neither finds ends with ``GoalsNotMetError`` (exit 1 of ``synth run``) and, for
  each failing goal, a best-achievable value >= 0.95 of the baseline's best for that goal;
- no false claims: every certified decay rate, damping and |s| of synth's answers holds
  against dense float eigenvalues (the gain-box corners and 64 random interior points on 2049
  stiffnesses, with a 1e-9 relative float margin); a point that misses a claim in floats is
  recomputed from 50-digit roots (mpmath), and only a 50-digit miss is a false claim (float
  roots of a nearly double root err by about sqrt(eps));
- goal syntheses median <= 1 s and max <= 10 s (wall time in this process).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import random
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from goal_cases import GoalCase, baseline_goal, random_goal_case

from synth.analysis.goals import mgl_range
from synth.analysis.pole_regions import mgl_robots, roots_on_grid
from synth.errors import GoalsNotMetError, SolverError
from synth.model.parameters import Gains
from synth.synthesis import synthesize

QUALITY = 0.99
SHARE = 0.99
ACHIEVABLE = 0.95
MEDIAN_LIMIT = 1.0
MAX_LIMIT = 10.0


def dense_check(case: GoalCase, gains: Gains, decay: float | None, damping: float | None,
                frequency: float | None, tolerance: float) -> bool:
    """Whether synth's certified numbers hold against dense float eigenvalues (1e-9 margin)."""
    p = case.problem
    iv = p.interval
    K = np.linspace(iv.K_min, iv.K_max, 2049) if not iv.nominal else np.array([iv.K_min])
    rng = np.random.default_rng(7)
    t = tolerance
    es = [(0.0, 0.0, 0.0)]
    if t > 0:
        es += [(a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]
        es += [tuple(v) for v in rng.uniform(-1, 1, size=(64, 3))]
    pts = [Gains(gains.f1 * (1 + e[0] * t), gains.f2 * (1 + e[1] * t), gains.k * (1 + e[2] * t))
           for e in es]
    robots = mgl_robots(p.robot, mgl_range(p))
    r = np.concatenate([roots_on_grid(rb, pts, K) for rb in robots])
    # row i: robot i // (len(pts) len(K)), gains (i // len(K)) % len(pts), K i % len(K)
    where = [(rb, g, float(k)) for rb in robots for g in pts for k in K]
    values = _values(r)
    bad: set[int] = set()
    for j, (claim, lower) in enumerate(((decay, True), (damping, True), (frequency, False))):
        if claim is None:
            continue
        v = values[:, j]
        miss = (v < claim * (1 - 1e-9) - 1e-12) if lower else (v > claim * (1 + 1e-9) + 1e-12)
        bad |= set(np.flatnonzero(miss).tolist())
    if len(bad) > RECHECK:
        return False
    # float roots of a nearly double root err by about sqrt(eps): the claims are judged on
    # 50-digit roots there (g079: 1.10234634560 in floats, 1.10234636910 at 50 digits, against
    # a claim of 1.10234636898)
    for i in sorted(bad):
        rb, g, k = where[i]
        v = _values(np.array([_roots_50(rb, g, k)]))[0]
        if (decay is not None and v[0] < decay) or (damping is not None and v[1] < damping) \
                or (frequency is not None and v[2] > frequency):
            return False
    return True


RECHECK = 40
"""Most float violations of one answer recomputed at 50 digits (more: a false claim)."""


def _values(r: np.ndarray) -> np.ndarray:
    """Per row of roots: decay rate (1/s), damping ratio and largest |s| (rad/s)."""
    mod = np.abs(r)
    z = np.where(mod > 0, -r.real / np.where(mod > 0, mod, 1.0), 0.0)
    return np.stack([np.min(-r.real, axis=1), np.min(z, axis=1), np.max(mod, axis=1)], axis=1)


def _roots_50(robot, gains: Gains, K: float) -> list[complex]:
    """Closed-loop roots at 50 digits (mpmath) from the exact rational coefficients."""
    from fractions import Fraction

    import mpmath as mp

    from synth.model.loop import Loop

    with mp.workdps(50):
        num = Loop.compliant_sole(robot).numerators(
            gains, K, convert=lambda v: mp.mpf(Fraction(v)))
        roots = mp.polyroots([mp.mpf(c) for c in num], maxsteps=400, extraprec=200)
        return [complex(x) for x in roots]


def run_synth(case: GoalCase) -> dict:
    """synth on one case: verdict, certified objective, best-achievable values, time."""
    t0 = time.perf_counter()
    c0 = time.process_time()
    row: dict = {"case": case.name, "kind": case.kind}
    goals = case.problem.goals
    def _stop() -> None:  # synth's own time: the dense checks below are the bench's
        row["time"] = time.perf_counter() - t0
        row["cpu"] = time.process_time() - c0

    try:
        res = synthesize(case.problem)
        _stop()
        g = res.analysis.regions
        row.update(status="met", decay=g.decay.value, damping=g.damping.value,
                   frequency=g.frequency.value, tolerance=g.certified_gain_tolerance,
                   gains=list(res.gains.as_tuple()))
        row["value"] = (g.certified_gain_tolerance if goals.objective == "tolerance"
                        else g.decay.value)
        row["honest"] = dense_check(case, res.gains, g.decay.value, g.damping.value,
                                    g.frequency.value, g.tolerance)
    except GoalsNotMetError as exc:
        _stop()
        row.update(status="not met", achievable={a.goal: a.value for a in exc.achievable})
        honest = True
        for a in exc.achievable:
            if a.gains is None or a.value is None:
                continue
            t = goals.tolerance
            args = {"decay": a.decay_rate, "damping": None, "frequency": None}
            if a.goal == "min_damping":
                args["damping"] = a.value
            elif a.goal == "max_frequency":
                args["frequency"] = a.value
            honest &= dense_check(case, a.gains, args["decay"], args["damping"],
                                  args["frequency"], t)
        row["honest"] = honest
    except SolverError as exc:
        _stop()
        row.update(status="error", error=str(exc)[:300], honest=True)
    return row


def run_baseline(case: GoalCase, budget: str) -> dict:
    """The baseline on one case (run in a worker)."""
    b = baseline_goal(case.problem, budget=budget)
    return {"case": case.name, "holds": b.holds, "value": b.value, "decay": b.decay,
            "best": b.best, "time": b.time,
            "gains": None if b.gains is None else list(b.gains.as_tuple())}


def verdicts(rows: list[dict]) -> list[tuple[str, bool, str]]:
    """The issue's verdicts from the joined rows."""
    out = []
    feasible = [r for r in rows if r["baseline"]["holds"]]
    good = [r for r in feasible if r["synth"]["status"] == "met"
            and r["synth"]["value"] is not None
            and r["synth"]["value"] >= QUALITY * r["baseline"]["value"]]
    share = len(good) / len(feasible) if feasible else 1.0
    out.append((f"synth >= {QUALITY} x baseline where the baseline certifies the goals",
                share >= SHARE, f"{len(good)}/{len(feasible)} = {100 * share:.1f} % "
                f"(target >= {100 * SHARE:.0f} %)"))
    bonus = [r for r in rows if not r["baseline"]["holds"] and r["synth"]["status"] == "met"]
    out.append(("cases synth certifies where the baseline does not", True, str(len(bonus))))
    infeasible = [r for r in rows if not r["baseline"]["holds"]
                  and r["synth"]["status"] != "met"]
    bad = []
    for r in infeasible:
        if r["synth"]["status"] != "not met":
            bad.append(r["case"])
            continue
        ach = r["synth"].get("achievable", {})
        for goal, bval in r["baseline"]["best"].items():
            if bval is None:
                continue
            sval = ach.get(goal)
            if sval is None:
                bad.append(r["case"])
                break
            ratio = (bval / sval) if goal == "max_frequency" else (sval / bval)
            if not ratio >= ACHIEVABLE:
                bad.append(r["case"])
                break
    out.append((f"every infeasible case: exit 1 and best achievable >= {ACHIEVABLE} x baseline",
                not bad, f"{len(infeasible) - len(bad)}/{len(infeasible)}"
                + (f"; short on {', '.join(bad)}" if bad else "")))
    dishonest = [r["case"] for r in rows if not r["synth"].get("honest", True)]
    out.append(("no false claims (dense float eigenvalues)", not dishonest,
                f"{len(rows) - len(dishonest)}/{len(rows)}"
                + (f"; failed on {', '.join(dishonest)}" if dishonest else "")))
    times = [r["synth"]["time"] for r in rows]
    med, mx = statistics.median(times), max(times)
    out.append((f"goal synthesis median <= {MEDIAN_LIMIT} s", med <= MEDIAN_LIMIT,
                f"{med:.2f} s (cpu {statistics.median(r['synth']['cpu'] for r in rows):.2f} s)"))
    out.append((f"goal synthesis max <= {MAX_LIMIT} s", mx <= MAX_LIMIT,
                f"{mx:.2f} s ({max(rows, key=lambda r: r['synth']['time'])['case']})"))
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    int
        0 if every verdict passes, else 1.
    """
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="16 problems, small DE budget")
    ap.add_argument("--cases", type=int, default=None, help="number of problems (default 304)")
    ap.add_argument("--seed", type=int, default=16, help="seed of the problems")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", type=Path, default=None, help="JSON-lines file of every row")
    ap.add_argument("--skip-baseline", action="store_true",
                    help="synth only (no verdicts against the baseline)")
    ap.add_argument("--overlap", action="store_true",
                    help="run the baseline pool while synth runs (rows sooner; synth's wall "
                         "times then share the machine with the pool, its cpu times do not)")
    args = ap.parse_args(argv)
    n = args.cases if args.cases is not None else (16 if args.quick else 304)
    budget = "quick" if args.quick else "full"
    rng = random.Random(args.seed)
    cases = [random_goal_case(rng, i) for i in range(n)]
    done: dict[str, dict] = {}
    if args.out is not None and args.out.exists():
        for line in args.out.read_text().splitlines():
            r = json.loads(line)
            done[r["case"]] = r
    print(f"goal search benchmark: {n} problems (seed {args.seed}), baseline budget {budget}"
          + (" [QUICK]" if args.quick else ""), flush=True)
    todo = [c for c in cases if c.name not in done]
    base_rows: dict[str, dict] = {name: r["baseline"] for name, r in done.items()}
    pool = None
    futures: dict = {}

    def start_baseline() -> None:
        nonlocal pool
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
        ctx = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=args.workers, mp_context=ctx)
        futures.update({c.name: pool.submit(run_baseline, c, budget) for c in todo})

    written: set[str] = set()

    def flush(wait: bool) -> None:
        """Join and write every case whose synth row and baseline are both done."""
        for c in todo:
            if c.name in written or c.name not in synth_rows or c.name not in futures:
                continue
            fut = futures[c.name]
            if not wait and not fut.done():
                continue
            b = fut.result()
            base_rows[c.name] = b
            written.add(c.name)
            row = {"case": c.name, "kind": c.kind, "synth": synth_rows[c.name], "baseline": b}
            if args.out is not None:
                with args.out.open("a") as fh:
                    fh.write(json.dumps(row) + "\n")
            print(f"  baseline {c.name} holds {b['holds']} value {b['value']} best "
                  f"{b['best']} {b['time']:.1f} s", flush=True)

    if todo and args.overlap and not args.skip_baseline:
        start_baseline()
    synth_rows = {}
    # synth's rows are kept as they come (a run stopped before its baseline phase resumes)
    side = None if args.out is None else args.out.with_name(args.out.name + ".synth")
    if side is not None and side.exists():
        for line in side.read_text().splitlines():
            r = json.loads(line)
            synth_rows[r["case"]] = r
    for c in cases:
        if c.name in done:
            synth_rows[c.name] = done[c.name]["synth"]
            continue
        if c.name in synth_rows:
            continue
        synth_rows[c.name] = run_synth(c)
        if side is not None:
            with side.open("a") as fh:
                fh.write(json.dumps(synth_rows[c.name]) + "\n")
        s = synth_rows[c.name]
        print(f"  synth {c.name} {c.kind:16s} {s['status']:8s} value {s.get('value')} "
              f"{s['time']:.2f} s (cpu {s['cpu']:.2f} s)", flush=True)
        flush(False)
    if args.skip_baseline:
        return 0
    if todo:
        if pool is None:
            start_baseline()
        flush(True)
        pool.shutdown()
    rows = [{"case": c.name, "kind": c.kind, "synth": synth_rows[c.name],
             "baseline": base_rows[c.name]} for c in cases]
    print()
    print("| case | kind | synth | synth value | baseline value | ratio | synth s |")
    print("|---|---|---|---:|---:|---:|---:|")
    for r in rows:
        s, b = r["synth"], r["baseline"]
        ratio = (s.get("value") / b["value"]) if (s.get("value") and b["holds"]
                                                   and b["value"]) else math.nan
        print(f"| {r['case']} | {r['kind']} | {s['status']} | {s.get('value')} | "
              f"{b['value'] if b['holds'] else 'infeasible ' + str(b['best'])} | {ratio:.4f} "
              f"| {s['time']:.2f} |")
    print()
    checks = verdicts(rows)
    for name, ok, detail in checks:
        print(f"{'PASS' if ok else 'FAIL'} {name}: {detail}")
    return 0 if all(ok for _, ok, _ in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
