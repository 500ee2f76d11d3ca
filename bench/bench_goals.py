"""Benchmark of design goals (issue 9): goal synthesis against differential-evolution baselines.

Run from the repository root::

    .venv/bin/python bench/bench_goals.py            # full run
    .venv/bin/python bench/bench_goals.py --quick    # smoke run, small DE budget

On the seed paper's robot (K in [1000, 10000] N m/rad):

1. **Tolerance design** (``gain_tolerance = 0.01``): :func:`synth.synthesize` against a scipy
   differential evolution over ``(log f1, log f2, log k)`` that maximises the minimum sampled
   decay rate over the 8 gain-box corners and ``--nk`` stiffness values, polished by
   Nelder-Mead, then certified by the same exact box certificate
   (:func:`synth.analysis.pole_regions.certify_decay`). Targets: synth >= baseline, and
   >= 1.3 x 1.605 1/s (the +-1 % worst case of the pure-decay gains).
2. **Damping design** (``min_damping = 0.5``): the same kind of baseline on the nominal gains,
   with the sampled damping constraint as a penalty (margins 1e-7 to 1e-4; the best one whose
   gains pass the exact damping certificate counts). Target: synth >= baseline - 1e-6
   relative.
3. **Time**: each goal synthesis <= 2 s (median of ``--repeats`` after one warm-up);
   ``synth check`` (:func:`synth.testing.check_goals`) <= 0.5 s for goals on the K interval and
   <= 2 s with a gain box, after start-up.

Every target prints one PASS/FAIL line; the exit code is 1 if any fails.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace

import numpy as np
from scipy.optimize import differential_evolution, minimize

from synth import synthesize
from synth.analysis.pole_regions import certify_decay, certify_min_damping, roots_on_grid
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.problem.goals import Goals
from synth.testing import check_goals

PURE_DECAY_1PCT = 1.605
"""Certified +-1 % worst case of the pure-decay gains (1/s, the issue's table)."""


def _points(g: Gains, t: float) -> list[Gains]:
    if t == 0:
        return [g]
    return [Gains(g.f1 * (1 + a * t), g.f2 * (1 + b * t), g.k * (1 + c * t))
            for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]


def _sampled(problem: Problem, g: Gains, t: float, K: np.ndarray) -> tuple[float, float]:
    r = roots_on_grid(problem.robot, _points(g, t), K)
    mod = np.abs(r)
    return float(np.min(-r.real)), float(np.min(-r.real / np.where(mod > 0, mod, 1.0)))


def baseline(problem: Problem, *, tolerance: float, min_damping: float | None, n_K: int,
             popsize: int, maxiter: int, seed: int = 1, margin: float = 1e-4
             ) -> tuple[Gains, float]:
    """Differential evolution (+ Nelder-Mead) on sampled corners and stiffnesses.

    Parameters
    ----------
    problem : Problem
        The problem (robot and interval).
    tolerance : float
        Gain tolerance of the corners.
    min_damping : float or None
        Damping constraint (penalty), or None.
    n_K : int
        Stiffness samples.
    popsize, maxiter : int
        DE budget.
    seed : int, optional
        DE seed.
    margin : float, optional
        Added to ``min_damping`` in the penalty (sampled K miss the worst case in between).

    Returns
    -------
    tuple
        The gains and the wall time, s.
    """
    iv = problem.interval
    K = np.geomspace(iv.K_min, iv.K_max, n_K)
    zeta = None if min_damping is None else min_damping + margin

    def objective(x: np.ndarray) -> float:
        g = Gains(*np.exp(x))
        d, z = _sampled(problem, g, tolerance, K)
        if zeta is not None and z < zeta:
            d -= 100.0 * (zeta - z)
        return -d

    t0 = time.perf_counter()
    bounds = [(np.log(500.0), np.log(2e4)), (np.log(10.0), np.log(1e4)),
              (np.log(1e-4), np.log(1.0))]
    res = differential_evolution(objective, bounds, popsize=popsize, maxiter=maxiter, seed=seed,
                                 tol=1e-12, polish=False)
    res = minimize(objective, res.x, method="Nelder-Mead",
                   options={"xatol": 1e-12, "fatol": 1e-14, "maxfev": 2000})
    return Gains(*(float(v) for v in np.exp(res.x))), time.perf_counter() - t0


def _timed(fn, repeats: int) -> tuple[object, float]:
    fn()  # warm-up (builds the CasADi solvers)
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print PASS/FAIL per target.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    int
        0 if every target passes, else 1.
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small DE budget (smoke run)")
    ap.add_argument("--nk", type=int, default=120, help="stiffness samples of the baselines")
    ap.add_argument("--repeats", type=int, default=3, help="timed synthesis runs")
    args = ap.parse_args(argv)
    popsize, maxiter = (6, 15) if args.quick else (20, 150)
    paper = Problem.paper()
    verdicts: list[tuple[str, bool, str]] = []

    # 1. tolerance design
    tol_problem = replace(paper, goals=Goals(gain_tolerance=0.01))
    r_tol, t_tol = _timed(lambda: synthesize(tol_problem), args.repeats)
    synth_tol = r_tol.analysis.regions.decay.value
    g_b, t_b = baseline(paper, tolerance=0.01, min_damping=None, n_K=args.nk, popsize=popsize,
                        maxiter=maxiter)
    base_tol = certify_decay(paper.robot, g_b, paper.interval, tolerance=0.01).value
    print(f"tolerance design (+-1 %): synth {synth_tol!r} 1/s in {t_tol:.3f} s "
          f"{r_tol.gains.as_tuple()!r}")
    print(f"  baseline DE (8 corners x {args.nk} K): certified {base_tol!r} 1/s in {t_b:.1f} s "
          f"{g_b.as_tuple()!r}")
    verdicts.append(("tolerance design >= DE baseline", synth_tol >= base_tol,
                     f"{synth_tol:.9g} vs {base_tol:.9g}"))
    verdicts.append(("tolerance design >= 1.3 x 1.605 1/s",
                     synth_tol >= 1.3 * PURE_DECAY_1PCT,
                     f"{synth_tol:.9g} vs {1.3 * PURE_DECAY_1PCT:.9g}"))
    verdicts.append(("tolerance synthesis <= 2 s", t_tol <= 2.0, f"{t_tol:.3f} s"))

    # 2. damping design
    damp_problem = replace(paper, goals=Goals(min_damping=0.5))
    r_d, t_d = _timed(lambda: synthesize(damp_problem), args.repeats)
    synth_d = r_d.analysis.regions.decay.value
    best = None  # the best baseline whose certified damping meets the goal, over margins
    t_bd = 0.0
    for margin in (1e-7, 1e-6, 1e-5, 1e-4):
        g_m, t_m = baseline(paper, tolerance=0.0, min_damping=0.5, n_K=args.nk,
                            popsize=popsize, maxiter=maxiter, margin=margin)
        t_bd += t_m
        d_m = certify_decay(paper.robot, g_m, paper.interval).value
        z_m = certify_min_damping(paper.robot, g_m, paper.interval).value
        ok_m = z_m is not None and z_m >= 0.5
        print(f"  baseline margin {margin:g}: certified {d_m!r} 1/s, damping {z_m!r}"
              f" ({'meets' if ok_m else 'MISSES'} 0.5)")
        if best is None or (ok_m, d_m) > (best[2], best[0]):
            best = (d_m, z_m, ok_m)
    base_d, base_z, feasible = best
    print(f"damping design (zeta >= 0.5): synth {synth_d!r} 1/s (damping "
          f"{r_d.analysis.regions.damping.value!r}) in {t_d:.3f} s {r_d.gains.as_tuple()!r}")
    print(f"  baseline DE ({args.nk} K, damping penalty), best feasible: certified {base_d!r} "
          f"1/s, damping {base_z!r} in {t_bd:.1f} s")
    verdicts.append(("damping design >= DE baseline - 1e-6 rel",
                     synth_d >= base_d * (1 - 1e-6) or not feasible,
                     f"{synth_d:.9g} vs {base_d:.9g}" + ("" if feasible else
                                                         " (baseline infeasible)")))
    verdicts.append(("damping synthesis <= 2 s", t_d <= 2.0, f"{t_d:.3f} s"))

    # 3. synth check
    k_goals = replace(paper, goals=Goals(min_damping=0.15, max_frequency=40.0))
    box_goals = replace(paper, goals=Goals(gain_tolerance=0.01, min_damping=0.1))
    ref = Gains(1458.49, 619.567, 0.0203717)
    _, t_ck = _timed(lambda: check_goals(k_goals, ref), args.repeats)
    _, t_cb = _timed(lambda: check_goals(box_goals, r_tol.gains), args.repeats)
    print(f"synth check: K-interval goals {1e3 * t_ck:.0f} ms, gain-box goals {1e3 * t_cb:.0f} ms")
    verdicts.append(("check, K-interval goals <= 0.5 s", t_ck <= 0.5, f"{t_ck:.3f} s"))
    verdicts.append(("check, gain box <= 2 s", t_cb <= 2.0, f"{t_cb:.3f} s"))

    print()
    for name, ok, detail in verdicts:
        print(f"{'PASS' if ok else 'FAIL'}  {name}: {detail}")
    return 0 if all(ok for _, ok, _ in verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
