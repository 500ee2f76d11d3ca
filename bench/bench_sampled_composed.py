"""Benchmark: the composed sampled-data loop (goals x implementation x lags), baselines in the
same run.

Run from the repository root::

    .venv/bin/python bench/bench_sampled_composed.py               # full run (long)
    .venv/bin/python bench/bench_sampled_composed.py --quick       # smoke run

1. **Quality, composed vs one departure ignored.** The paper's robot on K in [1000, 10000]
   N m/rad with ``[goals] gain_tolerance = 0.01, min_damping = 0.3`` and ``[implementation]``
   5 ms + 5 ms. Three designs, each certified on the composed loop (ball arithmetic, the
   sampled loop's equivalent roots over the gain box):
   the composed design (``synth.synthesize``), the ``[goals]``-only design (the continuous
   goal synthesis, run at 5 ms + 5 ms) and the ``[implementation]``-only design (the sampled
   synthesis without goals). Target: only the composed design meets every goal.
   **Baseline**: differential evolution over ``(log f1, log f2, log k)`` maximising the
   sampled worst decay over the 8 gain-box corners and a dense K grid with a penalty below
   damping 0.3 (plus a small margin), Nelder-Mead polish, then the same certificates.
   Target: composed certified decay >= 0.98 x the baseline's.
2. **Speed.** ``synth.synthesize`` of ``problems/paper_deployed.toml`` (<= 10 s) and the
   certification ``synth check`` runs on it (:func:`synth.testing.check_goals`, <= 2 s).
3. **Random sampled-data problems** (issue 16): random robots (HRP-4-like included), K
   intervals, periods 0.5-20 ms and delays 0 to one period. ``synth.synthesize`` against a DE
   baseline judged by the same certificate (:func:`synth.analysis.sampled_certificate.
   certify_sampled`). Targets: wherever the baseline certifies stable gains, synth's
   certified rate >= 0.99 x the baseline's in >= 99 % of cases; synthesis median <= 2 s, max
   <= 10 s; no CasADi "NaN detected" on stderr.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import contextlib
import io
import math
import random
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution, minimize

import synth
from synth.analysis.sampled_certificate import (
    SampledScope,
    certify_sampled,
    sample_equivalent_roots,
    sampled_goal_analysis,
)
from synth.errors import SolverError
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.problem import Problem, load_problem
from synth.problem.goals import Goals
from synth.problem.implementation import Implementation
from synth.testing import check_goals

ROOT = Path(__file__).resolve().parents[1]
HRP4 = Robot(M=39.0, g=9.81, l=0.75, J1=23.0, J2=0.02)


def _verdict(ok: bool, text: str) -> bool:
    print(f"{'PASS' if ok else 'FAIL'}: {text}")
    return ok


# ------------------------------------------------------------------ baselines

def _measures(scope: SampledScope, gains: Gains, t: float, nk: int) -> tuple[float, float]:
    _, r = sample_equivalent_roots(scope, gains, tolerance=t, points=nk)
    fin = np.isfinite(r.real)
    mod = np.abs(r)
    with np.errstate(all="ignore"):
        z = np.where(fin & (mod > 0), -r.real / np.where(mod > 0, mod, 1.0), 1.0)
    return float(np.min(-np.max(r.real, axis=1))), float(np.min(z))


def de_baseline(scope: SampledScope, t: float, zeta: float | None, *, nk: int, maxiter: int,
                seed: int, x0: tuple[float, float, float] | None = None) -> Gains:
    """DE + Nelder-Mead on the sampled worst decay rate (penalty below ``zeta``)."""
    w0 = scope.robot.foot_mode(scope.interval.K_min)

    def objective(x: np.ndarray, n: int = nk) -> float:
        rate, z = _measures(scope, Gains(*np.exp(x)), t, n)
        pen = 0.0 if zeta is None else 50.0 * w0 * max(0.0, zeta - z)
        return -(rate - pen)

    K0 = scope.interval.K_min
    bounds = [(math.log(0.5 * scope.robot.Mgl), math.log(200.0 * K0)),
              (math.log(1e-2 * K0 / w0), math.log(10.0 * K0)),
              (math.log(1e-3 / K0 * scope.robot.J), math.log(100.0 / K0 * scope.robot.J))]
    res = differential_evolution(objective, bounds, seed=seed, maxiter=maxiter, popsize=15,
                                 tol=1e-12, polish=False,
                                 x0=None if x0 is None else np.log(x0))
    pol = minimize(lambda x: objective(x, 2 * nk), res.x, method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-12, "maxfev": 400})
    return Gains(*(float(v) for v in np.exp(pol.x)))


# ------------------------------------------------------------------ 1. quality

def paper_composed_problem() -> Problem:
    return replace(Problem.paper(), name="paper_goals_5ms",
                   goals=Goals(gain_tolerance=0.01, min_damping=0.3),
                   implementation=Implementation(0.005, 0.005))


def quality(quick: bool) -> bool:
    p = paper_composed_problem()
    t0 = time.perf_counter()
    comp = synth.synthesize(p)
    t_comp = time.perf_counter() - t0
    goals_only = synth.synthesize(replace(p, implementation=None)).gains
    imp_only = synth.synthesize(replace(p, goals=None)).gains
    rows = []
    for name, g in (("composed", comp.gains), ("[goals]-only", goals_only),
                    ("[implementation]-only", imp_only)):
        ga = sampled_goal_analysis(p, g)
        rows.append((name, g, ga))
        print(f"  {name:22s} decay {ga.decay.value!r:>22} 1/s, damping {ga.damping.value!r}"
              f" (sampled {ga.damping.sampled:.6g}), goals hold: {ga.holds}")
    print(f"  composed synthesis: {t_comp:.1f} s")
    scope = SampledScope.from_problem(p)
    tb = time.perf_counter()
    bg = de_baseline(scope, 0.01, 0.3 * (1 + 2e-3), nk=24 if quick else 64,
                     maxiter=15 if quick else 80, seed=3)
    bga = sampled_goal_analysis(p, bg)
    print(f"  DE baseline {bg.as_tuple()!r}: decay {bga.decay.value!r}, damping "
          f"{bga.damping.value!r}, goals hold: {bga.holds} ({time.perf_counter() - tb:.0f} s)")
    ok = _verdict(rows[0][2].holds, "the composed design meets every goal on the composed loop")
    ok &= _verdict(not rows[1][2].holds and not rows[2][2].holds,
                   f"designs that ignore one departure do not (damping "
                   f"{rows[1][2].damping.value:.4g} and {rows[2][2].damping.value:.4g})")
    ratio = rows[0][2].decay.value / bga.decay.value if bga.holds else math.inf
    ok &= _verdict(ratio >= 0.98, f"composed certified decay / DE baseline's = {ratio:.4f} "
                   ">= 0.98" + ("" if bga.holds else " (the baseline misses a goal)"))
    return ok


# ------------------------------------------------------------------ 2. speed

def speed(quick: bool) -> bool:
    p = load_problem(ROOT / "problems" / "paper_deployed.toml")
    times, outcome = [], ""
    gains = None
    for _ in range(1 if quick else 3):
        t0 = time.perf_counter()
        try:
            r = synth.synthesize(p)
            gains, outcome = r.gains, "certified"
        except SolverError as exc:
            outcome = "infeasible: " + str(exc).split("(solver outcomes")[1][:220]
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    ok = _verdict(med <= 10.0, f"synthesis of paper_deployed.toml {med:.2f} s median "
                  f"<= 10 s ({outcome})")
    if gains is None:  # the goals are not met: check the best achievable gains instead
        gains = Gains(1252.6283794783249, 975.6047102337963, 0.030914295150951645)
    ct = []
    for _ in range(1 if quick else 3):
        t0 = time.perf_counter()
        rep = check_goals(p, gains)
        ct.append(time.perf_counter() - t0)
    ok &= _verdict(statistics.median(ct) <= 2.0, f"synth check (check_goals) of "
                   f"paper_deployed.toml {statistics.median(ct):.2f} s median <= 2 s "
                   f"(holds: {rep.holds})")
    return ok


# ------------------------------------------------------------------ 3. random problems

def random_problem(seed: int) -> Problem:
    rng = random.Random(seed)
    if seed % 5 == 0:
        robot = HRP4
        lo, hi = 345.0, 5740.0
    else:
        M = rng.uniform(20.0, 120.0)
        l = rng.uniform(0.5, 1.3)
        robot = Robot(M=M, g=9.81, l=l, J1=M * l * l * rng.uniform(0.8, 1.2),
                      J2=rng.uniform(0.02, 2.0))
        lo = robot.Mgl * rng.uniform(1.1, 5.0)
        hi = lo * math.exp(rng.uniform(0.0, math.log(20.0)))
    T = math.exp(rng.uniform(math.log(5e-4), math.log(2e-2)))
    d = T * rng.choice([0.0, 1.0, rng.uniform(0.0, 1.0)])
    return Problem(robot, StiffnessInterval(lo, hi), name=f"random_{seed}",
                   implementation=Implementation(T, d))


def random_case(seed: int, nk: int, maxiter: int) -> dict:
    p = random_problem(seed)
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err):
        try:
            r = synth.synthesize(p)
            ours, gains = r.certified_decay_rate, r.gains
        except SolverError:
            ours, gains = -math.inf, None
    t_ours = time.perf_counter() - t0
    scope = SampledScope.from_problem(p)
    x0 = None if gains is None else gains.as_tuple()
    bg = de_baseline(scope, 0.0, None, nk=nk, maxiter=maxiter, seed=seed, x0=x0)
    base = certify_sampled(scope, bg).decay_rate
    return {"seed": seed, "ours": ours, "base": base, "time": t_ours,
            "nan": "NaN detected" in err.getvalue(), "T": p.implementation.period,
            "d": p.implementation.delay}


def random_set(quick: bool, cases: int, workers: int) -> bool:
    n = 4 if quick else cases
    nk, maxiter = (24, 10) if quick else (64, 60)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as pool:
        rows = list(pool.map(random_case, range(n), [nk] * n, [maxiter] * n))
    judged = [r for r in rows if r["base"] > 0]
    good = [r for r in judged if r["ours"] >= 0.99 * r["base"]]
    for r in rows:
        flag = "ok " if r["ours"] >= 0.99 * r["base"] or r["base"] <= 0 else "LOW"
        print(f"  {flag} seed {r['seed']:3d}: T {1e3 * r['T']:.3g} ms, d {1e3 * r['d']:.3g} "
              f"ms: synth {r['ours']:.6g}, DE {r['base']:.6g} 1/s, {r['time']:.1f} s")
    times = [r["time"] for r in rows]
    share = len(good) / max(len(judged), 1)
    print(f"  {n} problems in {time.perf_counter() - t0:.0f} s")
    ok = _verdict(share >= 0.99, f"synth >= 0.99 x DE's certified rate in {len(good)}/"
                  f"{len(judged)} = {100 * share:.1f} % of the cases the baseline certifies "
                  "(>= 99 %)")
    ok &= _verdict(statistics.median(times) <= 2.0 and max(times) <= 10.0,
                   f"synthesis median {statistics.median(times):.2f} s <= 2 s, max "
                   f"{max(times):.2f} s <= 10 s")
    ok &= _verdict(not any(r["nan"] for r in rows), "no CasADi 'NaN detected' on stderr")
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", choices=("quality", "speed", "random"), default=None)
    args = ap.parse_args(argv)
    ok = True
    if args.only in (None, "quality"):
        print("1. quality, paper robot, gain tolerance 0.01, min_damping 0.3, 5 ms + 5 ms")
        ok &= quality(args.quick)
    if args.only in (None, "speed"):
        print("2. speed")
        ok &= speed(args.quick)
    if args.only in (None, "random"):
        print("3. random sampled-data problems against differential evolution")
        ok &= random_set(args.quick, args.cases, args.workers)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
