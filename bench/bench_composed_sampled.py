"""Soundness benchmark: composed sampled-data certificates against dense eigenvalues.

Run from the repository root::

    .venv/bin/python bench/bench_composed_sampled.py            # 200 problems (slow)
    .venv/bin/python bench/bench_composed_sampled.py --quick    # 6 problems

Each case is a random robot, stiffness interval, period (0.5-20 ms) and delay (0 to one
period), with a random subset of the composed tables: a gain box (``[goals]
gain_tolerance``), an ``[uncertainty]`` box (M, l, J1, J2), an actuator lag and a sensor
low-pass (each fixed or an interval). Gains are a closed-form design of the paper's loop,
perturbed (some cases are not stable: the certificates then claim a negative rate, or no
damping at all).

The certified decay rate, damping ratio and modulus of the equivalent roots ``ln(z)/T`` are
checked against eigenvalues of the plain closed-loop matrix ``Phi_cl`` written independently
here (the plant and lags typed from their equations, a Van Loan exponential of ``[[A, B], [0,
0]]``, numpy eigenvalues), on a K grid at every corner of the gain, parameter and lag boxes,
and at random interior points of the whole box. Where a floating-point value comes within a
margin of the certified one, it is recomputed from 50-digit eigenvalues (mpmath). A
*violation* is a 50-digit value beyond the certified one. Target: zero violations.

The baseline in the same run is the dense grid itself: the ratio of certified to densely
sampled worst case (how tight the certificates are) is printed for each quantity.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import itertools
import json
import math
import random
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from synth.analysis.decay import nominal_optimum
from synth.analysis.sampled_certificate import (
    SampledScope,
    certify_sampled,
    certify_sampled_damping,
    certify_sampled_frequency,
    lift_by_discs,
)
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.problem.implementation import Implementation

# ------------------------------------------------------------------ independent reference

def _plant(p: dict[str, float], K: float, lib: str = "float") -> tuple[list, list, list]:
    """``A, B, C-structure`` of the compliant sole with optional lags, typed from the
    equations (Eq. 14 with the corrected a2; ``ta u' = u_cmd - u``; ``ts m' = tau - m``)."""
    if lib == "mp":
        import mpmath as mp

        f = mp.mpf
    else:
        f = float
    M, g, l, J1, J2 = (f(p[k]) for k in ("M", "g", "l", "J1", "J2"))
    K = f(K)
    Mgl, J = M * g * l, J1 + J2
    ta, ts = p.get("ta"), p.get("ts")
    names = ["th", "thd", "tau", "taud"] + (["u"] if ta is not None else []) + (
        ["m"] if ts is not None else [])
    n = len(names)
    A = [[f(0)] * n for _ in range(n)]
    B = [f(0)] * n
    A[0][1] = f(1)
    A[2][3] = f(1)
    A[3][0] = -K * Mgl / J
    A[3][2] = (Mgl - K) / J
    if ta is not None:
        iu = names.index("u")
        A[1][iu] = f(1)
        A[3][iu] = K * J1 / J
        A[iu][iu] = -1 / f(ta)
        B[iu] = 1 / f(ta)
    else:
        B[1] = f(1)
        B[3] = K * J1 / J
    out = 2
    if ts is not None:
        im = names.index("m")
        A[im][2] = 1 / f(ts)
        A[im][im] = -1 / f(ts)
        out = im
    return A, B, [0, 1, out]


def closed_loop(p: dict[str, float], gains: tuple[float, float, float], K: float, T: float,
                d: float, lib: str = "float") -> object:
    """The plain ``Phi_cl`` on ``[x_k, u_(k-1)]`` (numpy array or mpmath matrix)."""
    A, B, (i0, i1, io) = _plant(p, K, lib)
    n = len(B)
    f1, f2, k = gains
    if lib == "mp":
        import mpmath as mp

        f1, f2, k = mp.mpf(f1), mp.mpf(f2), mp.mpf(k)

        def hold(t):
            V = mp.zeros(n + 1, n + 1)
            for i in range(n):
                for j in range(n):
                    V[i, j] = A[i][j] * t
                V[i, n] = B[i] * t
            E = mp.expm(V)
            return E[0:n, 0:n], E[0:n, n]

        Tm, dm = mp.mpf(T), mp.mpf(d)
        E1, g1 = hold(Tm - dm)
        E2, g2 = hold(dm)
        Phi, G0, G1 = E1 * E2, g1, E1 * g2
        v = [mp.mpf(0)] * n
        v[i0], v[i1], v[io] = k * f1, k * f2, k
        F = mp.zeros(n + 1, n + 1)
        for i in range(n):
            for j in range(n):
                F[i, j] = Phi[i, j] - G0[i] * v[j]
            F[i, n] = G1[i]
            F[n, i] = -v[i]
        return F
    An, Bn = np.array(A, float), np.array(B, float)

    def hold_f(t: float) -> tuple[np.ndarray, np.ndarray]:
        V = np.zeros((n + 1, n + 1))
        V[:n, :n] = An * t
        V[:n, n] = Bn * t
        E = expm(V)
        return E[:n, :n], E[:n, n]

    E1, g1 = hold_f(T - d)
    E2, g2 = hold_f(d)
    v = np.zeros(n)
    v[i0], v[i1], v[io] = k * f1, k * f2, k
    F = np.zeros((n + 1, n + 1))
    F[:n, :n] = E1 @ E2 - np.outer(g1, v)
    F[:n, n] = E1 @ g2
    F[n, :n] = -v
    return F


def equivalent(p: dict[str, float], gains: tuple[float, float, float], K: float, T: float,
               d: float, lib: str = "float") -> list[complex]:
    """Equivalent roots ``ln(z)/T`` of the poles (``z = 0`` of the held input dropped when
    ``d = 0``)."""
    F = closed_loop(p, gains, K, T, d, lib)
    if lib == "mp":
        import mpmath as mp

        with mp.workdps(50):
            F = closed_loop(p, gains, K, T, d, lib)
            n = F.rows - (1 if d == 0 else 0)
            ev = mp.eig(F[0:n, 0:n], left=False, right=False)
            return [complex(mp.log(z) / T) if z != 0 else complex(-math.inf) for z in ev]
    n = F.shape[0] - (1 if d == 0 else 0)
    z = np.linalg.eigvals(F[:n, :n])
    with np.errstate(divide="ignore"):
        return list(np.log(z.astype(complex)) / T)


def measures(s: list[complex]) -> tuple[float, float, float]:
    """``(decay rate, damping, modulus)`` of equivalent roots."""
    fin = [x for x in s if math.isfinite(x.real)]
    rate = -max(x.real for x in s)
    damp = min((-x.real / abs(x) if abs(x) > 0 else 0.0) for x in fin) if fin else 1.0
    mod = max(abs(x) for x in s)
    return rate, damp, mod


# ------------------------------------------------------------------ random cases

@dataclass
class Case:
    seed: int
    params: dict[str, float]
    ranges: dict[str, tuple[float, float]]
    interval: tuple[float, float]
    gains: tuple[float, float, float]
    tolerance: float
    period: float
    delay: float

    def describe(self) -> str:
        tabs = []
        if self.tolerance:
            tabs.append(f"gains+-{100 * self.tolerance:.2g}%")
        tabs += [f"{n}[{lo:.4g},{hi:.4g}]" for n, (lo, hi) in self.ranges.items()]
        tabs += [f"{n}={self.params[n]:.4g}" for n in ("ta", "ts") if n in self.params
                 and n not in self.ranges]
        return (f"seed {self.seed}: K [{self.interval[0]:.5g}, {self.interval[1]:.5g}], "
                f"T {1e3 * self.period:.3g} ms, d {1e3 * self.delay:.3g} ms, "
                + (", ".join(tabs) or "no tables"))


def random_case(seed: int) -> Case:
    rng = random.Random(seed)
    M = rng.uniform(20.0, 120.0)
    l = rng.uniform(0.5, 1.3)
    p = {"M": M, "g": 9.81, "l": l, "J1": M * l * l * rng.uniform(0.8, 1.2),
         "J2": rng.uniform(0.05, 2.0)}
    ranges: dict[str, tuple[float, float]] = {}
    if rng.random() < 0.35:
        for name, w in (("M", 0.05), ("l", 0.03), ("J1", 0.05), ("J2", 0.1)):
            if rng.random() < 0.6:
                ranges[name] = (p[name] * (1 - w * rng.random()), p[name] * (1 + w * rng.random()))
                p[name] = 0.5 * sum(ranges[name])
    if rng.random() < 0.5:
        p["ta"] = rng.uniform(0.003, 0.03)
        if rng.random() < 0.5:
            ranges["ta"] = (p["ta"] * 0.7, p["ta"] * 1.3)
            p["ta"] = 0.5 * sum(ranges["ta"])
    if rng.random() < 0.3:
        p["ts"] = rng.uniform(0.002, 0.02)
        if rng.random() < 0.5:
            ranges["ts"] = (p["ts"] * 0.7, p["ts"] * 1.3)
            p["ts"] = 0.5 * sum(ranges["ts"])
    mgl_hi = 1.0
    for n in ("M", "g", "l"):
        mgl_hi *= ranges.get(n, (p[n], p[n]))[1]
    lo = mgl_hi * rng.uniform(1.4, 5.0)
    hi = lo * math.exp(rng.uniform(0.0, math.log(8.0)))
    robot = Robot(M=p["M"], g=p["g"], l=p["l"], J1=p["J1"], J2=p["J2"])
    g = nominal_optimum(robot, lo * rng.uniform(1.0, 2.0))
    scale = 0.6 if ("ta" in p or "ts" in p) else 1.0
    gains = (g.f1 * rng.uniform(0.9, 1.1), g.f2 * rng.uniform(0.9, 1.1),
             g.k * scale * rng.uniform(0.8, 1.1))
    tol = rng.choice([0.0, 0.0, 0.005, 0.01, 0.02])
    T = math.exp(rng.uniform(math.log(5e-4), math.log(2e-2)))
    d = T * rng.choice([0.0, 1.0, rng.uniform(0.0, 1.0)])
    return Case(seed, p, ranges, (lo, hi), gains, tol, T, d)


def scope_of(case: Case) -> SampledScope:
    p = case.params
    robot = Robot(M=p["M"], g=p["g"], l=p["l"], J1=p["J1"], J2=p["J2"])
    loop = Loop.compliant_sole(robot, actuator=p.get("ta"), sensor=p.get("ts"))
    return SampledScope(loop, StiffnessInterval(*case.interval),
                        Implementation(case.period, case.delay),
                        tuple((n, lo, hi) for n, (lo, hi) in case.ranges.items()))


def sample_points(case: Case, nk: int, interior: int, worst_K: list[float]
                  ) -> list[tuple[dict[str, float], tuple[float, float, float], float]]:
    """Points of the box: every corner on a K grid (with the certificates' worst K), and
    random interior points."""
    rng = random.Random(case.seed + 1)
    lo, hi = case.interval
    Ks = sorted({*np.geomspace(lo, hi, nk).tolist(), lo, hi,
                 *[K for K in worst_K if lo <= K <= hi]})
    names = list(case.ranges)
    axes = [[case.ranges[n][0], case.ranges[n][1]] for n in names]
    t = case.tolerance
    gain_axes = [[x * (1 - t), x * (1 + t)] if t else [x] for x in case.gains]
    out = []
    for corner in itertools.product(*axes):
        p = dict(case.params)
        p.update(zip(names, corner, strict=True))
        for g in itertools.product(*gain_axes):
            for K in Ks:
                out.append((p, g, K))
    for _ in range(interior):
        p = dict(case.params)
        for n in names:
            p[n] = rng.uniform(*case.ranges[n])
        g = tuple(x * (1 + t * rng.uniform(-1, 1)) for x in case.gains)
        out.append((p, g, rng.uniform(lo, hi)))
    return out


def check_case(seed: int, nk: int = 48, interior: int = 48) -> dict:
    case = random_case(seed)
    scope = scope_of(case)
    gains = Gains(*case.gains)
    t0 = time.perf_counter()
    # the decay claim analyze reports: the ball test, or the root-disc bound where it has none
    cert = lift_by_discs(scope, gains, case.tolerance,
                         certify_sampled(scope, gains, tolerance=case.tolerance))
    damp = certify_sampled_damping(scope, gains, tolerance=case.tolerance)
    freq = certify_sampled_frequency(scope, gains, tolerance=case.tolerance)
    elapsed = time.perf_counter() - t0
    pts = sample_points(case, nk, interior, [cert.worst_case_K])
    T, d = case.period, case.delay
    viol: list[str] = []
    worst = [math.inf, math.inf, -math.inf]
    close = []
    for p, g, K in pts:
        r, z, m = measures(equivalent(p, g, K, T, d))
        worst[0], worst[1], worst[2] = min(worst[0], r), min(worst[1], z), max(worst[2], m)
        marg = 1e-7
        if r < cert.decay_rate + marg * max(1.0, abs(r)) or (
                damp.value is not None and z < damp.value + marg) or (
                freq.value is not None and m > freq.value - marg * m):
            close.append((p, g, K))
    for p, g, K in close[:40]:  # recheck with 50-digit eigenvalues
        r, z, m = measures(equivalent(p, g, K, T, d, lib="mp"))
        if r < cert.decay_rate:
            viol.append(f"decay {r!r} < certified {cert.decay_rate!r} at K={K!r}")
        if damp.value is not None and z < damp.value:
            viol.append(f"damping {z!r} < certified {damp.value!r} at K={K!r}")
        if freq.value is not None and m > freq.value:
            viol.append(f"modulus {m!r} > certified {freq.value!r} at K={K!r}")
    return {"seed": seed, "case": case.describe(), "decay": cert.decay_rate,
            "damping": damp.value, "frequency": freq.value, "dense": worst,
            "violations": viol, "points": len(pts), "rechecked": min(len(close), 40),
            "time": elapsed}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="6 problems, small grids")
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", help="JSON-lines file: each finished case is appended, and a "
                    "rerun with the same file skips the cases already in it (resumable)")
    args = ap.parse_args(argv)
    n = 6 if args.quick else args.cases
    nk, interior = (16, 16) if args.quick else (48, 48)
    seeds = list(range(args.seed, args.seed + n))
    t0 = time.perf_counter()
    rows = []
    if args.out and os.path.exists(args.out):
        with open(args.out) as fh:
            done = {r["seed"]: r for r in map(json.loads, fh) if r["seed"] in seeds}
        rows = [done[s] for s in seeds if s in done]
        seeds = [s for s in seeds if s not in done]
        print(f"  resuming: {len(rows)} cases read from {args.out}", flush=True)
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(check_case, s, nk, interior) for s in seeds]
        for fut in as_completed(futures):
            r = fut.result()
            rows.append(r)  # progress as cases finish (a long run can be followed)
            if args.out:
                with open(args.out, "a") as fh:
                    fh.write(json.dumps(r) + "\n")
            print(f"  [{len(rows)}/{n}] seed {r['seed']}: "
                  f"{'VIOLATION' if r['violations'] else 'ok'} ({r['time']:.1f} s)", flush=True)
    rows.sort(key=lambda r: r["seed"])
    bad = [r for r in rows if r["violations"]]
    stable = [r for r in rows if r["decay"] > 0]
    tight_d = [r["decay"] / r["dense"][0] for r in stable if r["dense"][0] > 0]
    tight_z = [r["damping"] / r["dense"][1] for r in rows if r["damping"] and r["dense"][1] > 0]
    tight_w = [r["dense"][2] / r["frequency"] for r in rows if r["frequency"]]
    for r in rows:
        flag = "VIOLATION" if r["violations"] else "ok"
        print(f"{flag:9s} {r['case']}: decay {r['decay']:.6g} (dense {r['dense'][0]:.6g}), "
              f"damping {r['damping']}, |s| {r['frequency']}, {r['points']} points, "
              f"{r['time']:.1f} s")
        for v in r["violations"]:
            print(f"    {v}")
    print(f"\n{n} problems, {len(stable)} certified stable, {sum(r['points'] for r in rows)} "
          f"dense points, {sum(r['rechecked'] for r in rows)} rechecked at 50 digits, "
          f"{time.perf_counter() - t0:.0f} s")
    if tight_d:
        print(f"certified / dense worst: decay median {statistics.median(tight_d):.6f}, "
              f"min {min(tight_d):.6f}")
    if tight_z:
        print(f"certified / dense worst: damping median {statistics.median(tight_z):.6f}, "
              f"min {min(tight_z):.6f}")
    if tight_w:
        print(f"dense / certified modulus: median {statistics.median(tight_w):.6f}, "
              f"min {min(tight_w):.6f}")
    print(f"{'PASS' if not bad else 'FAIL'}: {len(bad)} problems with a violation")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
