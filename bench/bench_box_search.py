"""Benchmark: box synthesis (``[uncertainty]``) on random boxes against a global baseline.

Run from the repository root::

    .venv/bin/python bench/bench_box_search.py            # 100 random box problems
    .venv/bin/python bench/bench_box_search.py --quick    # 8 problems, small DE budget
    .venv/bin/python bench/bench_box_search.py --only b005,b015 --baseline-cache box.jsonl

The baseline does not depend on synth's search, so its rows can be cached: ``--baseline-cache
FILE`` reads rows keyed by the case definition (robot, box, stiffness interval, DE budget and
the baseline's version, :func:`case_key`) and appends the rows it computes.
``--import-log LOG`` adds to that cache the baseline rows (certified rate and time) printed by
an earlier run of this bench with the same seed and budget. ``bench/box_baseline_cache.jsonl``
holds the rows b000-b039 of the full run with seed 161 (imported from its log; recomputing
b005, b015 and b026 gave the same certified rates to all printed digits).
Those rows were certified by the box certificate before its escalation (the search that does
not assume monotone success, ``synth.analysis.box_certificate.certify_box``): it raises some
baseline rates too (b005 0.588 -> 1.221, b015 7.829 -> 7.832 1/s), so ratios against cached
rows of the cases it changes are too kind; run without the cache for the same judge.

Each problem is a random robot (as in ``bench/goal_cases.py``) with some of M, l, J1 and J2
uncertain (each with probability 1/2, half-width 2-20 %), on a stiffness interval whose
``K_min`` is 1.001-1.02 times the box's largest Mgl for a quarter of the problems (else up to 31
times) with ``K_max/K_min`` up to 1000. synth (:func:`synth.synthesize`, the method
``box-scenario-nlp-exchange``) runs in this process; the baseline is scipy's
``differential_evolution`` + Nelder-Mead over log-gains maximising the sampled worst-case decay
rate over the box's vertices, its centre and 64 random points times a geometric stiffness grid,
judged by the same box certificate (:func:`synth.analysis.box_certificate.certify_box`).

Verdicts (issue 16): where the baseline's gains certify robust stability over the box, synth's
certified decay rate is >= 0.99 of the baseline's in >= 99 % of those cases; a case where
neither certifies anything ends with a SolverError (exit 1); synth's certified rate never
exceeds its own sampled worst case (honesty).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import multiprocessing
import os
import random
import re
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution, minimize

sys.path.insert(0, str(Path(__file__).resolve().parent))

from goal_cases import random_robot

from synth.analysis.box_certificate import certify_box
from synth.analysis.box_sampling import box_points, point_decay_rates, unit_samples
from synth.analysis.decay import nominal_optimum
from synth.errors import SolverError
from synth.model.parameters import Gains, StiffnessInterval
from synth.problem import Problem
from synth.problem.uncertainty import UncertaintyBox
from synth.synthesis import synthesize

QUALITY = 0.99
SHARE = 0.99
BASELINE_VERSION = 1
"""Bump when :func:`baseline_box` changes: cached rows of other versions are ignored."""


def random_box_problem(rng: random.Random, index: int) -> Problem:
    """A random robot with a random box of uncertain parameters and a random interval.

    Parameters
    ----------
    rng : random.Random
        Source of randomness.
    index : int
        Problem number (for the name).

    Returns
    -------
    Problem
        The problem, named ``b<index>``.
    """
    robot = random_robot(rng)
    intervals = {}
    for name in ("M", "l", "J1", "J2"):
        if rng.random() < 0.5 or (name == "J2" and not intervals):
            w = rng.uniform(0.02, 0.2)
            v = getattr(robot, name)
            intervals[name] = (v * (1 - w), v * (1 + w))
    box = UncertaintyBox.from_robot(robot, **intervals)
    mgl_hi = box.range("Mgl")[1]
    if rng.random() < 0.25:
        lo = mgl_hi * (1.0 + rng.uniform(0.001, 0.02))
    else:
        lo = mgl_hi * math.exp(rng.uniform(math.log(1.05), math.log(31.0)))
    hi = lo * math.exp(rng.uniform(0.0, math.log(1000.0)))
    return Problem(robot, StiffnessInterval(lo, hi), uncertainty=box, name=f"b{index:03d}")


def baseline_box(problem: Problem, *, popsize: int = 8, maxiter: int = 50, n_K: int = 24,
                 samples: int = 64, seed: int = 1) -> dict:
    """DE + Nelder-Mead on the sampled worst-case box decay, then the box certificate.

    Parameters
    ----------
    problem : Problem
        A problem with an uncertainty box.
    popsize, maxiter : int, optional
        DE budget.
    n_K : int, optional
        Stiffness samples.
    samples : int, optional
        Random box points besides the vertices and centre.
    seed : int, optional
        Seed.

    Returns
    -------
    dict
        ``gains``, ``certified`` (1/s), ``time`` (s).
    """
    t0 = time.perf_counter()
    box, iv = problem.uncertainty, problem.interval
    coords = box.coordinates(iv)
    n = len(coords)
    t = unit_samples(n, samples=samples, seed=seed)
    pts = box_points(box, iv, t, coords)
    # replace the K coordinate by a geometric grid for each sample
    Ks = np.geomspace(iv.K_min, iv.K_max, n_K) if not iv.nominal else np.array([iv.K_min])
    full = np.repeat(pts, len(Ks), axis=0)
    full[:, 0] = np.tile(Ks, len(pts))

    def f(x: np.ndarray) -> float:
        g = Gains(*(float(v) for v in np.exp(x)))
        return -float(np.min(point_decay_rates(g, full)))

    heavy = Problem(type(problem.robot)(M=box.M[1], g=box.g[1], l=box.l[1], J1=box.J1[1],
                                        J2=box.J2[1]), iv)
    Kg = np.geomspace(iv.K_min, iv.K_max, 9) if not iv.nominal else np.array([iv.K_min])
    logs = np.log([nominal_optimum(heavy.robot, float(K)).as_tuple() for K in Kg])
    m = math.log(30.0)
    bounds = [(float(lo - m), float(hi + m)) for lo, hi in zip(logs.min(axis=0),
                                                               logs.max(axis=0), strict=True)]
    res = differential_evolution(f, bounds, popsize=popsize, maxiter=maxiter, seed=seed,
                                 tol=1e-10, polish=False, init="sobol")
    nm = minimize(f, res.x, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12,
                                                            "maxfev": 400})
    x = nm.x if nm.fun <= res.fun else res.x
    gains = Gains(*(float(v) for v in np.exp(x)))
    try:
        cert = certify_box(box, gains, iv).decay_rate
    except SolverError:
        cert = -math.inf
    return {"gains": list(gains.as_tuple()), "certified": cert, "sampled": -float(min(
        nm.fun, res.fun)), "time": time.perf_counter() - t0}


def case_key(problem: Problem, budget: dict) -> str:
    """Cache key of a baseline row: the case definition, the DE budget and the baseline version.

    Parameters
    ----------
    problem : Problem
        A box problem.
    budget : dict
        Keyword arguments given to :func:`baseline_box`.

    Returns
    -------
    str
        A SHA-256 hex digest of the exact floats (``repr``) of the definition.
    """
    box, iv = problem.uncertainty, problem.interval
    definition = {
        "robot": [repr(getattr(problem.robot, n)) for n in ("M", "g", "l", "J1", "J2")],
        "box": [[repr(v) for v in getattr(box, n)] for n in ("M", "g", "l", "J1", "J2")],
        "interval": [repr(iv.K_min), repr(iv.K_max)],
        "budget": sorted(budget.items()),
        "version": BASELINE_VERSION,
    }
    return hashlib.sha256(json.dumps(definition, sort_keys=True).encode()).hexdigest()


def read_cache(path: Path | None) -> dict[str, dict]:
    """Baseline rows of a JSON-lines cache by key (empty if there is no file)."""
    if path is None or not path.exists():
        return {}
    rows = {}
    for line in path.read_text().splitlines():
        if line.strip():
            row = json.loads(line)
            rows[row["key"]] = row
    return rows


def append_cache(path: Path | None, row: dict) -> None:
    """Append one baseline row to the cache."""
    if path is not None:
        with path.open("a") as fh:
            fh.write(json.dumps(row) + "\n")


def import_log(log: Path, problems: list[Problem], budget: dict, cache: Path) -> int:
    """Add the baseline rows printed in an earlier run's log to the cache.

    Parameters
    ----------
    log : Path
        Output of an earlier run with the same seed and budget (``baseline bNNN rate time s``).
    problems : list of Problem
        This run's problems (the names map log rows to case definitions).
    budget : dict
        The DE budget of that run.
    cache : Path
        Cache to append to.

    Returns
    -------
    int
        Rows imported.
    """
    by_name = {p.name: p for p in problems}
    have = read_cache(cache)
    count = 0
    for m in re.finditer(r"^\s*baseline (b\d+) (\S+) (\S+) s$", log.read_text(), re.M):
        p = by_name.get(m.group(1))
        if p is None:
            continue
        key = case_key(p, budget)
        if key in have:
            continue
        row = {"key": key, "name": p.name, "certified": float(m.group(2)),
               "time": float(m.group(3)), "source": f"log {log.name}"}
        append_cache(cache, row)
        have[key] = row
        count += 1
    return count


def run_synth(problem: Problem) -> dict:
    """synth on one box problem."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        r = synthesize(problem)
        out = {"status": "ok", "certified": r.certified_decay_rate,
               "sampled": r.sampled_decay_rate, "gains": list(r.gains.as_tuple())}
        out["honest"] = not (r.certified_decay_rate > r.sampled_decay_rate * (1 + 1e-9) + 1e-12)
    except SolverError as exc:
        out = {"status": "error", "certified": -math.inf, "error": str(exc)[:200],
               "honest": True}
    out["time"] = time.perf_counter() - t0
    out["cpu"] = time.process_time() - c0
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
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cases", type=int, default=None)
    ap.add_argument("--seed", type=int, default=161)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--only", default=None,
                    help="comma-separated case names (e.g. b005,b015) of the seeded set")
    ap.add_argument("--baseline-cache", type=Path, default=None,
                    help="JSON-lines cache of baseline rows keyed by case definition")
    ap.add_argument("--import-log", type=Path, default=None,
                    help="add the baseline rows of an earlier run's log to --baseline-cache")
    args = ap.parse_args(argv)
    n = args.cases if args.cases is not None else (8 if args.quick else 100)
    rng = random.Random(args.seed)
    problems = [random_box_problem(rng, i) for i in range(n)]
    budget = {"popsize": 5, "maxiter": 20} if args.quick else {}
    if args.import_log is not None:
        if args.baseline_cache is None:
            ap.error("--import-log needs --baseline-cache")
        k = import_log(args.import_log, problems, budget, args.baseline_cache)
        print(f"imported {k} baseline rows from {args.import_log}", flush=True)
    if args.only:
        wanted = set(args.only.split(","))
        problems = [p for p in problems if p.name in wanted]
        n = len(problems)
    print(f"box search benchmark: {n} problems (seed {args.seed})", flush=True)
    synth_rows = []
    for p in problems:
        s = run_synth(p)
        synth_rows.append(s)
        print(f"  synth {p.name} {s['status']} {s['certified']:.6g} {s['time']:.2f} s "
              f"(cpu {s['cpu']:.2f} s)", flush=True)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    cache = read_cache(args.baseline_cache)  # read now: another run may have added rows
    ctx = multiprocessing.get_context("spawn")
    keys = [case_key(p, budget) for p in problems]
    with ProcessPoolExecutor(max_workers=args.workers, mp_context=ctx) as pool:
        futs = [None if k in cache else pool.submit(baseline_box, p, **budget)
                for p, k in zip(problems, keys, strict=True)]
        base_rows = []
        for p, k, fut in zip(problems, keys, futs, strict=True):
            if fut is None:
                b, tag = cache[k], " (cached)"
            else:
                b, tag = fut.result(), ""
                append_cache(args.baseline_cache, {"key": k, "name": p.name, **b})
            base_rows.append(b)
            print(f"  baseline {p.name} {b['certified']:.6g} {b['time']:.1f} s{tag}",
                  flush=True)
    print()
    print("| case | uncertain | K_min/Mgl_max | K_max/K_min | synth | baseline | ratio | s |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for p, s, b in zip(problems, synth_rows, base_rows, strict=True):
        ratio = s["certified"] / b["certified"] if b["certified"] > 0 else math.nan
        box = p.uncertainty
        print(f"| {p.name} | {','.join(box.uncertain)} | "
              f"{p.interval.K_min / box.range('Mgl')[1]:.3f} | "
              f"{p.interval.K_max / p.interval.K_min:.0f} | {s['certified']:.6g} | "
              f"{b['certified']:.6g} | {ratio:.4f} | {s['time']:.2f} |")
    feasible = [(s, b) for s, b in zip(synth_rows, base_rows, strict=True) if b["certified"] > 0]
    good = [1 for s, b in feasible if s["certified"] >= QUALITY * b["certified"]]
    share = len(good) / len(feasible) if feasible else 1.0
    neither = [(p, s) for p, s, b in zip(problems, synth_rows, base_rows, strict=True)
               if b["certified"] <= 0 and s["certified"] <= 0]
    bad_exit = [p.name for p, s in neither if s["status"] != "error"]
    dishonest = [p.name for p, s in zip(problems, synth_rows, strict=True) if not s["honest"]]
    times = [s["time"] for s in synth_rows]
    cpus = [s["cpu"] for s in synth_rows]
    checks = [
        (f"synth >= {QUALITY} x baseline where the baseline certifies", share >= SHARE,
         f"{len(good)}/{len(feasible)} = {100 * share:.1f} %"),
        ("every case neither certifies ends with a SolverError", not bad_exit,
         f"{len(neither) - len(bad_exit)}/{len(neither)}"),
        ("honesty: certified <= sampled", not dishonest, f"{n - len(dishonest)}/{n}"),
        ("time (informative)", True,
         f"median {statistics.median(times):.2f} s, max {max(times):.2f} s (CPU median "
         f"{statistics.median(cpus):.2f} s, max {max(cpus):.2f} s)"),
    ]
    for name, ok, detail in checks:
        print(f"{'PASS' if ok else 'FAIL'} {name}: {detail}")
    return 0 if all(ok for _, ok, _ in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
