"""Benchmark: sampled-data synthesis and certificate (issue 11), baselines in the same run.

Run from the repository root::

    .venv/bin/python bench/bench_sampled.py                 # full run (several minutes)
    .venv/bin/python bench/bench_sampled.py --quick         # smoke run, small budgets

1. **Design quality**, paper robot on K in [1000, 10000] N m/rad, T = 5 ms, delay = 5 ms:
   :func:`synth.synthesize` with ``[implementation]`` against a baseline,
   :func:`scipy.optimize.differential_evolution` over ``(log f1, log f2, log k)`` maximising the
   worst sampled decay rate ``-ln(rho(Phi_cl(K)))/T`` over ``--nk`` (>= 60) stiffness values,
   then a Nelder-Mead polish, then the same ball-arithmetic certificate
   (:func:`synth.analysis.sampled_certificate.certify_sampled`). Targets: synth >= baseline,
   and synth >= 1.2 x 2.20 1/s (the continuous design at this period).
2. **Soundness**: ``--robots`` random robots, gains, periods and delays; the certified rate
   never exceeds the worst over ``--nk-sound`` values of K of 50-digit eigenvalues (Arb at
   170 bits on the plain 5x5 closed-loop matrix ``Phi_cl``, a computation independent of the
   certificate's delta form, bilinear map and Lienard-Chipart test). Runs in a process pool.
3. **Time**: the certificate <= 2 s and the sampled-data synthesis <= 10 s on the paper case
   (median wall time after a warm-up, and CPU time, in the main process).

BLAS threads are pinned to one (``OPENBLAS_NUM_THREADS=1``) before numpy loads: the matrices
are 5x5 to 16x16 and threads only add noise on a shared machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import math
import random
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np
from scipy.optimize import differential_evolution, minimize

import synth
from synth.analysis.decay import nominal_optimum
from synth.analysis.sampled_certificate import certify_sampled
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.sampled import sampled_decay_rates
from synth.problem import Problem
from synth.problem.implementation import Implementation

PAPER_GAINS = Gains(f1=1458.4923664146488, f2=619.5665559732105, k=0.020371711800873698)
CONTINUOUS_AT_5MS = 2.20


def _verdict(ok: bool, text: str) -> bool:
    print(f"{'PASS' if ok else 'FAIL'}: {text}")
    return ok


# ------------------------------------------------------------------ 50-digit reference

def rate_50_digits(robot: Robot, gains: Gains, K: float, T: float, d: float) -> float:
    """Decay rate ``-ln(rho)/T`` from eigenvalues of ``Phi_cl`` computed at 170 bits (Arb).

    Independent of the certificate's formulation: Van Loan 5x5 exponentials, the plain
    closed-loop matrix, Arb's eigenvalue solver.
    """
    from flint import arb, arb_mat, ctx

    old = ctx.prec
    ctx.prec = 170
    try:
        M, g, l, J1, J2 = (arb(x) for x in (robot.M, robot.g, robot.l, robot.J1, robot.J2))
        Kb = arb(K)
        Mgl, J = M * g * l, J1 + J2

        def hold(t):
            V = arb_mat(5, 5)
            V[0, 1] = t
            V[2, 3] = t
            V[3, 0] = -Kb * Mgl / J * t
            V[3, 2] = (Mgl - Kb) / J * t
            V[1, 4] = t
            V[3, 4] = Kb * J1 / J * t
            return V.exp()

        Tb, db = arb(T), arb(d)
        E1, E2 = hold(Tb - db), hold(db)
        F = arb_mat(5, 5)
        v = [arb(gains.k) * arb(gains.f1), arb(gains.k) * arb(gains.f2), arb(gains.k), arb(0)]
        for i in range(4):
            phi = [sum((E1[i, m] * E2[m, j] for m in range(4)), arb(0)) for j in range(4)]
            g0 = E1[i, 4]
            g1 = sum((E1[i, m] * E2[m, 4] for m in range(4)), arb(0))
            for j in range(4):
                F[i, j] = phi[j] - g0 * v[j]
            F[i, 4] = g1
        for j in range(4):
            F[4, j] = -v[j]
        rho = max(abs(z).mid() for z in F.eig())
        return -float((rho.log() / Tb).mid()) if rho > 0 else math.inf
    finally:
        ctx.prec = old


def _soundness_case(seed: int, nk: int) -> tuple[float, float, float]:
    rng = random.Random(seed)
    M = rng.uniform(20.0, 120.0)
    l = rng.uniform(0.5, 1.3)
    robot = Robot(M=M, g=9.81, l=l, J1=M * l * l * rng.uniform(0.8, 1.2),
                  J2=rng.uniform(0.05, 2.0))
    lo = robot.Mgl * rng.uniform(1.3, 5.0)
    iv = StiffnessInterval(lo, lo * math.exp(rng.uniform(0.0, math.log(15.0))))
    g = nominal_optimum(robot, lo * rng.uniform(1.0, 2.5))
    gains = Gains(*(x * rng.uniform(0.8, 1.25) for x in g.as_tuple()))
    T = math.exp(rng.uniform(math.log(5e-4), math.log(2e-2)))
    imp = Implementation(T, T * rng.choice([0.0, 1.0, rng.uniform(0.0, 1.0)]))
    t0 = time.perf_counter()
    cert = certify_sampled(robot, gains, iv, imp)
    t_cert = time.perf_counter() - t0
    Ks = [*np.linspace(iv.K_min, iv.K_max, nk - 1), cert.worst_case_K]
    worst = min(rate_50_digits(robot, gains, K, imp.period, imp.delay) for K in Ks)
    return cert.decay_rate, worst, t_cert


# ------------------------------------------------------------------ baseline

def baseline_de(problem: Problem, nk: int, maxiter: int, seed: int) -> tuple[Gains, float]:
    """DE + Nelder-Mead on the sampled worst decay rate over ``nk`` values of K."""
    iv, imp, r = problem.interval, problem.implementation, problem.robot
    Ks = np.unique(np.concatenate([np.linspace(iv.K_min, iv.K_max, nk // 2),
                                   np.geomspace(iv.K_min, iv.K_max, nk - nk // 2)]))

    def objective(x: np.ndarray) -> float:
        gains = Gains(*np.exp(x))
        rates = sampled_decay_rates(r, gains, Ks, imp)
        return -float(np.min(rates)) if np.all(np.isfinite(rates)) else 1e3

    centre = np.log(PAPER_GAINS.as_tuple())
    bounds = [(c - 1.5, c + 1.5) for c in centre]
    res = differential_evolution(objective, bounds, maxiter=maxiter, popsize=15, seed=seed,
                                 tol=1e-12, polish=False)
    pol = minimize(objective, res.x, method="Nelder-Mead",
                   options={"xatol": 1e-12, "fatol": 1e-14, "maxfev": 2000})
    x = pol.x if pol.fun < res.fun else res.x
    return Gains(*(float(v) for v in np.exp(x))), -float(min(pol.fun, res.fun))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small budgets (smoke run)")
    ap.add_argument("--nk", type=int, default=64, help="K values of the DE baseline (>= 60)")
    ap.add_argument("--robots", type=int, default=200, help="random cases for soundness")
    ap.add_argument("--nk-sound", type=int, default=2000, help="K values per soundness case")
    ap.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 1)),
                    help="processes for the soundness check")
    ap.add_argument("--de-iter", type=int, default=150, help="DE generations")
    args = ap.parse_args()
    if args.quick:
        args.robots, args.nk_sound, args.de_iter = 8, 200, 15
    ok = True
    problem = replace(Problem.paper(), name="paper_5ms",
                      implementation=Implementation(0.005, 0.005))

    # --- time and quality of synth (main process, warm-up first)
    synth.synthesize(problem)
    walls, cpus = [], []
    for _ in range(1 if args.quick else 3):
        t0, c0 = time.perf_counter(), time.process_time()
        res = synth.synthesize(problem)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    rate = res.certified_decay_rate
    cont = res.continuous_design.decay_rate
    print(f"synth sampled-data design: {res.gains} certified {rate!r} 1/s "
          f"(continuous design at this period: {cont!r} 1/s); synthesis median "
          f"{statistics.median(walls):.2f} s wall, {statistics.median(cpus):.2f} s CPU "
          "(includes the continuous design it starts from and the largest stable period)")
    cw, cc = [], []
    for gains in (res.gains, PAPER_GAINS, res.gains):
        t0, c0 = time.perf_counter(), time.process_time()
        cert = certify_sampled(problem.robot, gains, problem.interval, problem.implementation)
        cw.append(time.perf_counter() - t0)
        cc.append(time.process_time() - c0)
    print(f"certificate: median {statistics.median(cw):.2f} s wall, "
          f"{statistics.median(cc):.2f} s CPU ({cert.pieces} K pieces, {cert.method})")

    # --- baseline
    t0 = time.perf_counter()
    bg, b_sampled = baseline_de(problem, max(args.nk, 60), args.de_iter, seed=11)
    b_cert = certify_sampled(problem.robot, bg, problem.interval, problem.implementation)
    t_b = time.perf_counter() - t0
    print(f"baseline DE ({max(args.nk, 60)} K, {args.de_iter} generations): {bg} sampled "
          f"{b_sampled!r}, certified {b_cert.decay_rate!r} 1/s in {t_b:.1f} s")
    ok &= _verdict(rate >= b_cert.decay_rate,
                   f"quality: synth {rate:.6f} >= DE baseline {b_cert.decay_rate:.6f} 1/s "
                   "(both certified the same way)")
    ok &= _verdict(rate >= 1.2 * CONTINUOUS_AT_5MS,
                   f"quality: synth {rate:.6f} >= 1.2 x {CONTINUOUS_AT_5MS} = "
                   f"{1.2 * CONTINUOUS_AT_5MS:.3f} 1/s")
    ok &= _verdict(statistics.median(cw) <= 2.0,
                   f"time: certificate {statistics.median(cw):.2f} s wall <= 2 s "
                   f"(CPU {statistics.median(cc):.2f} s)")
    ok &= _verdict(statistics.median(walls) <= 10.0,
                   f"time: sampled-data synthesis {statistics.median(walls):.2f} s wall <= 10 s "
                   f"(CPU {statistics.median(cpus):.2f} s)")

    # --- soundness
    t0 = time.perf_counter()
    seeds = list(range(1000, 1000 + args.robots))
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            out = list(pool.map(_soundness_case, seeds, [args.nk_sound] * len(seeds)))
    else:
        out = [_soundness_case(s, args.nk_sound) for s in seeds]
    t_s = time.perf_counter() - t0
    bad = [(s, c, w) for s, (c, w, _) in zip(seeds, out, strict=True) if c > w]
    margins = [w - c for c, w, _ in out]
    stable = sum(c > 0 for c, _, _ in out)
    print(f"soundness: {len(out)} cases ({stable} certified stable), {args.nk_sound} K each at "
          f"50 digits, {t_s:.1f} s on {args.workers} workers; 50-digit worst - certified: "
          f"min {min(margins):.3g}, median {statistics.median(margins):.3g} 1/s; certificate "
          f"time median {statistics.median(t for _, _, t in out):.2f} s, max "
          f"{max(t for _, _, t in out):.2f} s")
    ok &= _verdict(not bad, f"soundness: certified rate never above the 50-digit worst over "
                            f"{args.nk_sound} K ({len(bad)} violations)")
    print("ALL PASS" if ok else "SOME FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
