"""Benchmark: sampled-data synthesis on random problems against a global baseline (issue 16).

Run from the repository root::

    .venv/bin/python bench/bench_sampled_search.py                  # 100 random problems
    .venv/bin/python bench/bench_sampled_search.py --quick          # 8 problems, small budgets
    .venv/bin/python bench/bench_sampled_search.py --out r.jsonl    # keep every row (resumable)
    .venv/bin/python bench/bench_sampled_search.py --out new.jsonl --baseline-from r.jsonl
                                            # synth again, the baseline rows of an earlier run

Each problem is a random robot (``bench/goal_cases.py``), ``K_min/Mgl`` log-uniform in
[1.05, 30], ``K_max/K_min`` log-uniform in [1, 100], a control period log-uniform in
[0.5, 20] ms and a delay of 0, one period or uniform in between; a quarter of the problems add
an actuator lag (2-20 ms). Kinds, in turn: the plain loop, a gain tolerance (0.1-2 %), the
plain loop, a gain tolerance plus a damping goal (0.1-0.4).

1. :func:`synth.synthesize` on each (CPU time, outcome, certified sampled decay rate).
2. The baseline: :func:`scipy.optimize.differential_evolution` over ``(log f1, log f2, log
   k)`` maximising the sampled worst decay ``-ln(rho(Phi_cl(K)))/T`` over a geometric K grid
   and the gain-box corners (the damping goal as a penalty), with ``Phi_cl`` built
   independently here (the reference plant of ``bench/bench_composed_sampled.py``; the
   closed-loop matrix is affine in ``k (f1, f2, 1)``, so four reference matrices per K give it
   for every gain), polished by Nelder-Mead, then judged by synth's own certificates
   (:func:`synth.analysis.sampled_certificate.certify_sampled`, and
   :func:`~synth.analysis.sampled_certificate.sampled_goal_analysis` for a damping goal). Where
   no gains hold the damping goal, the same search maximises the damping (robustly stable),
   certified the same way.
3. No false claims: synth's certified decay rate (and damping) against the dense reference
   (a K grid of 257 plus the certificate's worst K, every gain-box corner and 32 random
   interior gains); a value within 1e-7 of the claim is recomputed from 50-digit eigenvalues
   (mpmath), and only a 50-digit value beyond the claim is a false claim.

Verdicts: synth >= 0.99 x the baseline's certified decay in >= 99 % of the cases where the
baseline certifies; zero false claims; every case the baseline cannot certify ends in an error
(exit 1) and, for a damping goal, a best-achievable damping >= 0.95 x the baseline's; sampled
synthesis CPU time median <= 2 s and max <= 10 s.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import math
import multiprocessing
import random
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution, minimize

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_composed_sampled import closed_loop, equivalent, measures
from goal_cases import _box, random_robot

from synth.analysis.sampled_certificate import (
    SampledScope,
    certify_sampled,
    sampled_goal_analysis,
)
from synth.errors import GoalsNotMetError, SolverError
from synth.model.parameters import Gains, StiffnessInterval
from synth.problem import Problem
from synth.problem.goals import Goals
from synth.problem.implementation import Implementation
from synth.problem.lags import Lag
from synth.synthesis import synthesize

QUALITY = 0.99
SHARE = 0.99
ACHIEVABLE = 0.95
MEDIAN_LIMIT = 2.0
MAX_LIMIT = 10.0
KINDS = ("plain", "tol", "plain", "tol+damp")


# ------------------------------------------------------------------ random cases

@dataclass(frozen=True, slots=True)
class SampledCase:
    """One random sampled-data problem.

    Parameters
    ----------
    name : str
        Label.
    kind : str
        ``"plain"``, ``"tol"`` or ``"tol+damp"``.
    problem : Problem
        The problem (with ``[implementation]``).
    """

    name: str
    kind: str
    problem: Problem

    @property
    def params(self) -> dict[str, float]:
        """The reference plant's parameters (``bench_composed_sampled._plant``)."""
        r = self.problem.robot
        p = {"M": r.M, "g": r.g, "l": r.l, "J1": r.J1, "J2": r.J2}
        if self.problem.actuator is not None:
            p["ta"] = self.problem.actuator.nominal
        return p

    def describe(self) -> str:
        """One line: interval, period, delay, tables."""
        p, imp = self.problem, self.problem.implementation
        iv, mgl = p.interval, p.robot.Mgl
        g = p.goals
        tabs = [f"ta {1e3 * p.actuator.nominal:.3g} ms"] if p.actuator else []
        if g is not None and g.tolerance:
            tabs.append(f"+-{100 * g.tolerance:.2g}%")
        if g is not None and g.min_damping is not None:
            tabs.append(f"zeta>={g.min_damping:.3g}")
        return (f"K_min/Mgl {iv.K_min / mgl:.3g}, K_max/K_min {iv.K_max / iv.K_min:.3g}, "
                f"T {1e3 * imp.period:.3g} ms, d {1e3 * imp.delay:.3g} ms"
                + (", " + ", ".join(tabs) if tabs else ""))


def random_sampled_case(rng: random.Random, index: int) -> SampledCase:
    """A random robot, interval, period, delay and (by ``index``) goals.

    Parameters
    ----------
    rng : random.Random
        Source of randomness.
    index : int
        Case number (kind and name).

    Returns
    -------
    SampledCase
        The case.
    """
    robot = random_robot(rng)
    lo = robot.Mgl * math.exp(rng.uniform(math.log(1.05), math.log(30.0)))
    hi = lo * math.exp(rng.uniform(0.0, math.log(100.0)))
    T = math.exp(rng.uniform(math.log(5e-4), math.log(2e-2)))
    d = T * rng.choice([0.0, 1.0, rng.uniform(0.0, 1.0)])
    actuator = Lag(rng.uniform(0.002, 0.02)) if rng.random() < 0.25 else None
    kind = KINDS[index % len(KINDS)]
    goals = None
    tol = math.exp(rng.uniform(math.log(0.001), math.log(0.02)))
    damp = rng.uniform(0.1, 0.4)
    if kind == "tol":
        goals = Goals(gain_tolerance=tol)
    elif kind == "tol+damp":
        goals = Goals(gain_tolerance=tol, min_damping=damp)
    name = f"s{index:03d}"
    problem = Problem(robot, StiffnessInterval(lo, hi), goals=goals,
                      implementation=Implementation(T, d), actuator=actuator, name=name)
    return SampledCase(name, kind, problem)


# ------------------------------------------------------------------ independent reference

class Reference:
    """The reference closed-loop matrices of one case on a K grid, for any gains.

    ``Phi_cl`` (``bench_composed_sampled.closed_loop``) is affine in the feedback row
    ``v = k (f1 e_theta + f2 e_theta_dot + e_out)``: four reference matrices per K (gains
    ``(0, 0, 0)``, ``(0, 0, 1)``, ``(1, 0, 1)``, ``(0, 1, 1)``) give it for every gain.

    Parameters
    ----------
    case : SampledCase
        The case.
    Ks : numpy.ndarray
        Stiffnesses, N m/rad.
    """

    def __init__(self, case: SampledCase, Ks: np.ndarray) -> None:
        imp = case.problem.implementation
        self.T, self.d = imp.period, imp.delay
        p = case.params
        self.Ks = np.asarray(Ks, float)
        F = [[closed_loop(p, g, float(K), self.T, self.d) for g in
              ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.0))]
             for K in self.Ks]
        F = np.array(F)  # (nK, 4, n+1, n+1)
        self.F0 = F[:, 0]
        self.Dk = F[:, 1] - F[:, 0]
        self.D1 = F[:, 2] - F[:, 1]
        self.D2 = F[:, 3] - F[:, 1]
        self.n = self.F0.shape[-1] - (1 if self.d == 0 else 0)

    def roots(self, gains: np.ndarray) -> np.ndarray:
        """Equivalent roots ``ln(z)/T`` for gain rows ``(f1, f2, k)``: shape (points, nK, n)."""
        g = np.atleast_2d(gains)
        k = g[:, 2, None, None, None]
        F = (self.F0[None] + k * (self.Dk[None] + g[:, 0, None, None, None] * self.D1[None]
                                  + g[:, 1, None, None, None] * self.D2[None]))
        z = np.linalg.eigvals(F[..., :self.n, :self.n])
        with np.errstate(divide="ignore"):
            return np.log(z.astype(complex)) / self.T

    def values(self, gains: np.ndarray) -> tuple[float, float]:
        """Worst decay rate (1/s) and damping over the gain rows and the grid."""
        s = self.roots(gains)
        fin = np.isfinite(s.real)
        mod = np.abs(s)
        with np.errstate(all="ignore"):
            z = np.where(fin & (mod > 0), -s.real / np.where(mod > 0, mod, 1.0), 1.0)
        return float(-np.max(s.real)), float(np.min(z))


def box_gains(gains: tuple[float, float, float], t: float, interior: int = 0,
              seed: int = 3) -> np.ndarray:
    """The gains, or the 8 corners (and ``interior`` random points) of ``g (1 +- t)``."""
    g = np.asarray(gains, float)
    if t <= 0:
        return g[None]
    e = np.array([(a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    if interior:
        e = np.vstack([e, np.random.default_rng(seed).uniform(-1, 1, size=(interior, 3))])
    return g[None] * (1 + t * e)


# ------------------------------------------------------------------ the baseline

def _judge(case: SampledCase, gains: Gains) -> tuple[bool, float, float | None]:
    """synth's certificates on ``gains``: (goals hold, certified decay, certified damping)."""
    p = case.problem
    try:
        if p.goals is not None and p.goals.min_damping is not None:
            a = sampled_goal_analysis(p, gains)
            return a.holds, a.decay.value if a.decay.value is not None else -math.inf, \
                a.damping.value
        t = p.goals.tolerance if p.goals is not None else 0.0
        c = certify_sampled(SampledScope.from_problem(p), gains, tolerance=t)
        return c.robustly_stable, c.decay_rate, None
    except (SolverError, ArithmeticError):
        return False, -math.inf, None


def baseline_search(case: SampledCase, ref: Reference, objective: str, *, margin: float,
                    popsize: int, maxiter: int, seed: int = 1) -> Gains:
    """DE + Nelder-Mead over log-gains on the reference grid.

    Parameters
    ----------
    case : SampledCase
        The case.
    ref : Reference
        Its reference matrices.
    objective : str
        ``"decay"`` (damping goal as a penalty) or ``"damping"`` (robustly stable).
    margin : float
        Relative margin on the damping goal.
    popsize, maxiter : int
        DE budget.
    seed : int, optional
        DE seed.

    Returns
    -------
    Gains
        The best gains found.
    """
    p = case.problem
    t = p.goals.tolerance if p.goals is not None else 0.0
    zeta = p.goals.min_damping if p.goals is not None else None
    w0 = p.robot.foot_mode(p.interval.K_min)

    def f(x: np.ndarray) -> float:
        rate, z = ref.values(box_gains(tuple(np.exp(x)), t))
        if not math.isfinite(rate):
            return 1e3
        if objective == "damping":
            return -(z + min(0.0, rate) / w0 * 10.0)
        pen = 0.0 if zeta is None else max(0.0, zeta * (1 + margin) - z) * 10.0
        return -(rate / w0 - pen)

    res = differential_evolution(f, _box(p), popsize=popsize, maxiter=maxiter, seed=seed,
                                 tol=1e-10, polish=False, init="sobol")
    nm = minimize(f, res.x, method="Nelder-Mead",
                  options={"xatol": 1e-10, "fatol": 1e-12, "maxfev": 400})
    x = nm.x if nm.fun <= res.fun else res.x
    # within the gains synth accepts (a closed form near K = Mgl can be huge)
    return Gains(*(float(v) for v in np.minimum(np.exp(x), [1e17, 1e17, 1e8])))


def run_baseline(case: SampledCase, *, popsize: int, maxiter: int, n_K: int) -> dict:
    """The baseline's certified answer on one case."""
    t0 = time.process_time()
    iv = case.problem.interval
    ref = Reference(case, np.geomspace(iv.K_min, iv.K_max, n_K))
    out: dict = {"holds": False, "decay": -math.inf, "gains": None, "best": {}}
    for margin in (1e-3, 1e-2):
        g = baseline_search(case, ref, "decay", margin=margin, popsize=popsize, maxiter=maxiter)
        holds, decay, _ = _judge(case, g)
        if holds and decay > out["decay"]:
            out.update(holds=True, decay=decay, gains=list(g.as_tuple()))
        if holds or case.kind != "tol+damp":
            break
    if not out["holds"] and case.kind == "tol+damp":
        g = baseline_search(case, ref, "damping", margin=0.0, popsize=popsize, maxiter=maxiter)
        try:
            a = sampled_goal_analysis(case.problem, g)
            ok = a.decay.value is not None and a.decay.value > 0
            out["best"] = {"min_damping": a.damping.value if ok else None}
        except (SolverError, ArithmeticError):
            out["best"] = {"min_damping": None}
    out["time"] = time.process_time() - t0
    return out


# ------------------------------------------------------------------ synth and its check

def dense_check(case: SampledCase, gains: Gains, decay: float | None, damping: float | None,
                worst_K: float | None, *, n_K: int, interior: int) -> dict:
    """Claims against the dense reference, 50-digit recheck of near values."""
    p = case.problem
    iv = p.interval
    Ks = sorted({*np.geomspace(iv.K_min, iv.K_max, n_K).tolist(),
                 *([worst_K] if worst_K is not None and iv.K_min <= worst_K <= iv.K_max
                   else [])})
    ref = Reference(case, np.array(Ks))
    t = p.goals.tolerance if p.goals is not None else 0.0
    G = box_gains(gains.as_tuple(), t, interior=interior)
    s = ref.roots(G)  # (points, nK, n)
    fin = np.isfinite(s.real)
    mod = np.abs(s)
    with np.errstate(all="ignore"):
        zs = np.where(fin & (mod > 0), -s.real / np.where(mod > 0, mod, 1.0), 1.0)
    rate = -np.max(s.real, axis=2)  # (points, nK)
    damp = np.min(zs, axis=2)
    out = {"dense_decay": float(np.min(rate)), "dense_damping": float(np.min(damp)),
           "false": [], "rechecked": 0}
    close = []
    if decay is not None and math.isfinite(decay):
        for i, j in zip(*np.nonzero(rate < decay + 1e-7 * max(1.0, abs(decay))), strict=True):
            close.append((i, j))
    if damping is not None:
        for i, j in zip(*np.nonzero(damp < damping + 1e-7), strict=True):
            close.append((i, j))
    for i, j in list(dict.fromkeys(close))[:20]:
        r, z, _ = measures(equivalent(case.params, tuple(G[i]), Ks[j], ref.T, ref.d, lib="mp"))
        out["rechecked"] += 1
        if decay is not None and r < decay:
            out["false"].append(f"decay {r!r} < certified {decay!r} at K={Ks[j]!r}")
        if damping is not None and z < damping:
            out["false"].append(f"damping {z!r} < certified {damping!r} at K={Ks[j]!r}")
    return out


def run_synth(case: SampledCase, *, n_K: int, interior: int) -> dict:
    """synth on one case: outcome, certified numbers, CPU time, dense check."""
    t0, c0 = time.perf_counter(), time.process_time()
    row: dict = {}
    try:
        res = synthesize(case.problem)
        cpu = time.process_time() - c0
        reg = res.analysis.regions
        cert = res.analysis.certificate
        damping = reg.damping.value if reg is not None and case.kind == "tol+damp" else None
        row.update(status="met", decay=res.certified_decay_rate, damping=damping,
                   gains=list(res.gains.as_tuple()), source=res.source)
        row.update(dense_check(case, res.gains, res.certified_decay_rate, damping,
                               getattr(cert, "worst_case_K", None), n_K=n_K,
                               interior=interior))
    except GoalsNotMetError as exc:
        cpu = time.process_time() - c0
        row.update(status="not met", decay=-math.inf,
                   achievable={a.goal: a.value for a in exc.achievable}, error=str(exc)[:300],
                   false=[])
        for a in exc.achievable:
            if a.gains is not None and a.value is not None and a.goal == "min_damping":
                chk = dense_check(case, a.gains, a.decay_rate, a.value, None, n_K=n_K,
                                  interior=interior)
                row["false"] += chk["false"]
    except SolverError as exc:
        cpu = time.process_time() - c0
        row.update(status="error", decay=-math.inf, error=str(exc)[:300], false=[])
    row["cpu"] = cpu
    row["time"] = time.perf_counter() - t0
    return row


def run_case(case: SampledCase, budget: dict, baseline: dict | None = None) -> dict:
    """synth, then the baseline (unless given: an earlier run's row), on one case."""
    s = run_synth(case, n_K=budget["dense_K"], interior=budget["interior"])
    b = baseline if baseline is not None else run_baseline(
        case, popsize=budget["popsize"], maxiter=budget["maxiter"], n_K=budget["n_K"])
    return {"case": case.name, "kind": case.kind, "describe": case.describe(), "synth": s,
            "baseline": b}


# ------------------------------------------------------------------ verdicts

def verdicts(rows: list[dict]) -> list[tuple[str, bool, str]]:
    """The issue's verdicts from the rows."""
    out = []
    feasible = [r for r in rows if r["baseline"]["holds"]]
    good = [r for r in feasible if r["synth"]["status"] == "met"
            and r["synth"]["decay"] >= QUALITY * r["baseline"]["decay"]]
    share = len(good) / len(feasible) if feasible else 1.0
    short = [r["case"] for r in feasible if r not in good]
    out.append((f"synth >= {QUALITY} x baseline where the baseline certifies", share >= SHARE,
                f"{len(good)}/{len(feasible)} = {100 * share:.1f} %"
                + (f"; short on {', '.join(short)}" if short else "")))
    bonus = [r for r in rows if not r["baseline"]["holds"] and r["synth"]["status"] == "met"]
    out.append(("cases synth certifies where the baseline does not", True, str(len(bonus))))
    infeasible = [r for r in rows if not r["baseline"]["holds"]
                  and r["synth"]["status"] != "met"]
    bad = []
    for r in infeasible:
        if r["synth"]["status"] not in ("not met", "error"):
            bad.append(r["case"])
            continue
        for goal, bval in r["baseline"]["best"].items():
            sval = r["synth"].get("achievable", {}).get(goal)
            if bval is not None and bval > 0 and (sval is None or sval < ACHIEVABLE * bval):
                bad.append(r["case"])
                break
    out.append((f"every infeasible case: exit 1, best achievable >= {ACHIEVABLE} x baseline",
                not bad, f"{len(infeasible) - len(bad)}/{len(infeasible)}"
                + (f"; short on {', '.join(bad)}" if bad else "")))
    false = [r["case"] for r in rows if r["synth"]["false"]]
    out.append(("no false claims (dense reference, 50-digit recheck)", not false,
                f"{len(rows) - len(false)}/{len(rows)}, "
                f"{sum(r['synth'].get('rechecked', 0) for r in rows)} rechecked"
                + (f"; false on {', '.join(false)}" if false else "")))
    cpu = [r["synth"]["cpu"] for r in rows]
    med, mx = statistics.median(cpu), max(cpu)
    slow = max(rows, key=lambda r: r["synth"]["cpu"])["case"]
    out.append((f"sampled synthesis CPU median <= {MEDIAN_LIMIT} s", med <= MEDIAN_LIMIT,
                f"{med:.2f} s"))
    out.append((f"sampled synthesis CPU max <= {MAX_LIMIT} s", mx <= MAX_LIMIT,
                f"{mx:.2f} s ({slow})"))
    return out


def _rows(path: Path | None) -> dict[str, dict]:
    """The rows of a JSON-lines log by case name (none if there is no log)."""
    if path is None or not path.exists():
        return {}
    rows = (json.loads(line) for line in path.read_text().splitlines() if line.strip())
    return {r["case"]: r for r in rows}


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
    ap.add_argument("--quick", action="store_true", help="8 problems, small budgets")
    ap.add_argument("--cases", type=int, default=None, help="number of problems (default 100)")
    ap.add_argument("--seed", type=int, default=16, help="seed of the problems")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--only", default=None, help="comma-separated case names to run")
    ap.add_argument("--out", type=Path, default=None,
                    help="JSON-lines file: each finished case is appended; a rerun skips them")
    ap.add_argument("--baseline-from", type=Path, default=None,
                    help="JSON-lines log of an earlier run with the same seed and budget: its "
                         "baseline rows are reused (the baseline does not depend on synth)")
    args = ap.parse_args(argv)
    n = args.cases if args.cases is not None else (8 if args.quick else 100)
    budget = ({"popsize": 5, "maxiter": 20, "n_K": 24, "dense_K": 65, "interior": 8}
              if args.quick else
              {"popsize": 8, "maxiter": 50, "n_K": 40, "dense_K": 257, "interior": 32})
    rng = random.Random(args.seed)
    cases = [random_sampled_case(rng, i) for i in range(n)]
    if args.only:
        keep = set(args.only.split(","))
        cases = [c for c in cases if c.name in keep]
    done = _rows(args.out)
    todo = [c for c in cases if c.name not in done]
    reuse = _rows(args.baseline_from)
    reuse = {c.name: reuse[c.name]["baseline"] for c in cases
             if c.name in reuse and reuse[c.name]["describe"] == c.describe()}
    print(f"sampled search benchmark: {len(cases)} problems (seed {args.seed}), "
          f"{len(cases) - len(todo)} read from {args.out}" + (" [QUICK]" if args.quick else ""),
          flush=True)

    def record(r: dict) -> None:
        done[r["case"]] = r
        if args.out is not None:
            with args.out.open("a") as fh:
                fh.write(json.dumps(r) + "\n")
        s, b = r["synth"], r["baseline"]
        ratio = s["decay"] / b["decay"] if b["holds"] and b["decay"] > 0 else math.nan
        print(f"  {r['case']} {r['kind']:8s} synth {s['status']:7s} {s['decay']:.6g} "
              f"({s['cpu']:.2f} s cpu) baseline {b['decay']:.6g} ratio {ratio:.4f} "
              f"[{r['describe']}]", flush=True)

    if args.workers <= 1:
        for c in todo:
            record(run_case(c, budget, reuse.get(c.name)))
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=args.workers, mp_context=ctx) as pool:
            futs = [pool.submit(run_case, c, budget, reuse.get(c.name)) for c in todo]
            for fut in as_completed(futs):
                record(fut.result())
    rows = [done[c.name] for c in cases]
    print()
    print("| case | kind | problem | synth | baseline | ratio | cpu s |")
    print("|---|---|---|---:|---:|---:|---:|")
    for r in rows:
        s, b = r["synth"], r["baseline"]
        ratio = s["decay"] / b["decay"] if b["holds"] and b["decay"] > 0 else math.nan
        bv = f"{b['decay']:.6g}" if b["holds"] else f"none {b['best']}"
        print(f"| {r['case']} | {r['kind']} | {r['describe']} | {s['status']} "
              f"{s['decay']:.6g} | {bv} | {ratio:.4f} | {s['cpu']:.2f} |")
    print()
    checks = verdicts(rows)
    for name, ok, detail in checks:
        print(f"{'PASS' if ok else 'FAIL'} {name}: {detail}")
    return 0 if all(ok for _, ok, _ in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
