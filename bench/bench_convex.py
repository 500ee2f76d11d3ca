"""Benchmark of the convex certificates (issue 5).

Sections:

1. soundness   -- random boxes and gains; every certificate is compared with a dense sample of
                  its box (vertices, a grid, random points and a Nelder-Mead polish). A
                  certified rate above a sampled decay rate is a false certificate.
2. conservatism -- K uncertain only: convex certificate vs the exact interval certificate, on
                  the paper's case (best NLP gains) and on random cases.
3. speed       -- the (K, M) certificate on the paper's robot: first call in the process
                  (includes building the cvxpy program) and warm calls.
4. inner       -- the SPR inner approximation (no NLP) beside the NLP, paper's case and random
                  K-only cases; the NLP must match or beat it.
5. box         -- ``problems/paper_uncertain.toml``: sampled worst case, certified bound, gap.

Run: ``.venv/bin/python bench/bench_convex.py`` (``--cases N`` for the soundness count,
``--quick`` for a short run).
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import time

import numpy as np

from synth.analysis.box_certificate import certify_box
from synth.analysis.box_sampling import sampled_box_decay, worst_point_search
from synth.analysis.certificate import certify_interval
from synth.analysis.decay import nominal_optimum
from synth.errors import SolverError
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.problem import Problem, load_problem
from synth.problem.uncertainty import UncertaintyBox
from synth.synthesis import synthesize
from synth.synthesis.box import synthesize_box
from synth.synthesis.inner import inner_synthesis


def _robot(rng: random.Random) -> Robot:
    M = rng.uniform(20.0, 120.0)
    l = rng.uniform(0.5, 1.3)
    return Robot(M=M, g=9.81, l=l, J1=M * l * l * rng.uniform(0.8, 1.2), J2=rng.uniform(0.05, 2.0))


def _random_case(rng: random.Random, *, inertia: bool) -> tuple[UncertaintyBox, StiffnessInterval,
                                                                 Gains]:
    robot = _robot(rng)
    names = ["M", "l", "g"]
    rng.shuffle(names)
    chosen = names[: rng.randint(1, 2)]
    if inertia:
        chosen.append(rng.choice(["J1", "J2"]))
    iv_box = {}
    for n in chosen:
        v = getattr(robot, n)
        w = rng.uniform(0.005, 0.12)
        iv_box[n] = (v * (1 - w), v * (1 + w))
    box = UncertaintyBox.from_robot(robot, **iv_box)
    lo = box.Mgl[1] * rng.uniform(1.1, 5.0)
    hi = lo * math.exp(rng.uniform(0.0, math.log(10.0))) if rng.random() < 0.9 else lo
    iv = StiffnessInterval(lo, hi)
    K = lo * (hi / lo) ** rng.random()
    g = nominal_optimum(box.nominal(), K)
    gains = Gains(g.f1 * rng.uniform(0.8, 1.25), g.f2 * rng.uniform(0.8, 1.25),
                  g.k * rng.uniform(0.8, 1.25))
    return box, iv, gains


def soundness(cases: int, seed: int, inertia_cases: int) -> None:
    rng = random.Random(seed)
    false, certified, stable, worst_margin, times = 0, 0, 0, math.inf, []
    gaps: list[float] = []
    gaps_w: list[float] = []
    total = cases + inertia_cases
    for i in range(total):
        box, iv, gains = _random_case(rng, inertia=i >= cases)
        t0 = time.perf_counter()
        cert = certify_box(box, gains, iv)
        times.append(time.perf_counter() - t0)
        n = len(box.coordinates(iv))
        grid = max(2, int(200 ** (1 / max(n, 1))))
        dense, _ = sampled_box_decay(box, iv, gains, samples=3000, grid=grid, seed=i)
        polished, _ = worst_point_search(box, iv, gains, samples=500, polish=2, seed=i)
        dense = min(dense, polished)
        if cert.certified:
            certified += 1
            stable += cert.robustly_stable
            slack = dense - cert.decay_rate
            worst_margin = min(worst_margin, slack / cert.upper_bound)
            gaps_w.append(slack / cert.upper_bound)
            if cert.robustly_stable and dense > 0.01 * cert.upper_bound:
                gaps.append(slack / dense)
            if cert.decay_rate > dense + 1e-12 * cert.upper_bound:
                false += 1
                print(f"  FALSE CERTIFICATE case {i}: certified {cert.decay_rate!r} > sampled "
                      f"{dense!r}; box {box}, K in [{iv.K_min}, {iv.K_max}], gains {gains}")
    print(f"soundness: {total} random boxes+gains ({inertia_cases} with an uncertain inertia), "
          f"{certified} certified ({stable} robustly stable), {false} false certificates")
    print(f"  smallest (sampled - certified)/w over certified cases: {worst_margin:.3e}")
    print(f"  conservatism (sampled - certified)/w, all certified cases: median "
          f"{statistics.median(gaps_w):.2e}, max {max(gaps_w):.2e}")
    print(f"  conservatism (sampled - certified)/sampled, {len(gaps)} cases with sampled rate "
          f"> 1 % of w: median {100 * statistics.median(gaps):.2e} %, max "
          f"{100 * max(gaps):.2e} %")
    print(f"  certificate time: median {1e3 * statistics.median(times):.1f} ms, "
          f"max {1e3 * max(times):.1f} ms")


def conservatism(seed: int, n_random: int) -> None:
    prob = Problem.paper()
    res = synthesize(prob)
    exact = res.certificate
    cert = certify_box(UncertaintyBox.from_robot(prob.robot), res.gains, prob.interval)
    rel = (exact.decay_rate - cert.decay_rate) / exact.decay_rate
    print("conservatism, K uncertain only (paper's case, NLP gains):")
    print(f"  exact interval certificate {exact.decay_rate!r} 1/s, convex {cert.decay_rate!r} 1/s"
          f" -> conservatism {100 * rel:.2e} % (target <= 5 %); convex <= exact: "
          f"{cert.decay_rate <= exact.decay_rate}")
    rng = random.Random(seed)
    rels, above = [], 0
    for _ in range(n_random):
        robot = _robot(rng)
        lo = robot.Mgl * rng.uniform(1.05, 5.0)
        iv = StiffnessInterval(lo, lo * math.exp(rng.uniform(0.0, math.log(20.0))))
        g = nominal_optimum(robot, lo * (iv.K_max / lo) ** rng.random())
        ex = certify_interval(robot, g, iv)
        if not ex.robustly_stable:
            continue
        cv = certify_box(UncertaintyBox.from_robot(robot), g, iv)
        above += cv.certified and cv.decay_rate > ex.decay_rate
        if cv.certified:
            rels.append((ex.decay_rate - cv.decay_rate) / ex.decay_rate)
    print(f"  random K-only cases: {len(rels)} stable, convex above exact in {above}; "
          f"conservatism median {100 * statistics.median(rels):.2e} %, "
          f"max {100 * max(rels):.2e} %")


def speed(repeats: int) -> None:
    robot = Robot.paper()
    box = UncertaintyBox.from_robot(robot, M=(45.0, 55.0))
    iv = StiffnessInterval(1000.0, 10000.0)
    gains = Gains(1458.49, 619.567, 0.0203717)
    t0 = time.perf_counter()
    cert = certify_box(box, gains, iv)
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        certify_box(box, gains, iv)
        warm.append(time.perf_counter() - t0)
    print(f"speed, (K, M) certificate on the paper's robot (M in [45, 55] kg): rate "
          f"{cert.decay_rate!r} 1/s, {cert.solves} conic solves")
    print(f"  first call {1e3 * first:.0f} ms (cvxpy import + program build + solves); warm "
          f"median {1e3 * statistics.median(warm):.1f} ms, max {1e3 * max(warm):.1f} ms "
          "(target < 1 s)")


def inner(seed: int, n_random: int) -> None:
    print("inner approximation (SPR LMIs, no NLP) vs NLP, K only:")
    rng = random.Random(seed)
    probs = [Problem.paper()]
    for _ in range(n_random):
        robot = _robot(rng)
        lo = robot.Mgl * rng.uniform(1.05, 5.0)
        probs.append(Problem(robot, StiffnessInterval(lo, lo * math.exp(rng.uniform(
            math.log(1.5), math.log(20.0)))), name="random"))
    worse = 0
    print(f"  {'case':>8} {'inner (best)':>14} {'inner LMI':>14} {'NLP':>14} {'NLP-inner':>11}"
          f" {'NLP-LMI':>11} {'segs':>5} {'t_inner':>8}")
    for i, p in enumerate(probs):
        try:
            inn = inner_synthesis(p)
        except SolverError as exc:
            print(f"  {i:>8} inner failed: {exc}")
            continue
        nlp = synthesize(p)
        lmi = inn.certified_decay_rate if inn.source == "lmi" else math.nan
        d_lmi = nlp.certified_decay_rate - lmi
        d = nlp.certified_decay_rate - inn.certified_decay_rate
        worse += min(d, d_lmi) < -1e-12 * inn.certificate.upper_bound
        tag = "paper" if i == 0 else str(i)
        print(f"  {tag:>8} {inn.certified_decay_rate:14.9f} {lmi:14.9f}"
              f" {nlp.certified_decay_rate:14.9f} {d:11.3e} {d_lmi:11.3e}"
              f" {len(inn.points) - 1:5d} {inn.stats.wall_time:7.2f}s"
              + ("  <-- NLP BELOW INNER" if min(d, d_lmi) < 0 else ""))
    print(f"  cases where the NLP is below the inner approximation: {worse}")


def box_case() -> None:
    prob = load_problem("problems/paper_uncertain.toml")
    t0 = time.perf_counter()
    res = synthesize_box(prob)
    dt = time.perf_counter() - t0
    print("box synthesis, problems/paper_uncertain.toml (M in [45, 55], l in [0.95, 1.05]):")
    print(f"  sampled worst case {res.sampled_decay_rate!r} 1/s, certified "
          f"{res.certified_decay_rate!r} 1/s, sampled - certified "
          f"{res.sampled_decay_rate - res.certified_decay_rate:.3e} 1/s, foot-mode bound "
          f"{res.upper_bound!r}; {res.stats.solves} IPOPT solves, {len(res.points)} scenarios,"
          f" {dt:.2f} s")
    dense, _ = sampled_box_decay(prob.uncertainty, prob.interval, res.gains, samples=20000,
                                 grid=60, seed=7)
    print(f"  independent dense sample (60x60 grid + 20000 random): {dense!r} 1/s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=2000, help="soundness cases (K, Mgl boxes)")
    ap.add_argument("--inertia-cases", type=int, default=100,
                    help="extra soundness cases with an uncertain inertia (order-3 SOS)")
    ap.add_argument("--quick", action="store_true", help="a short run")
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    cases = 100 if args.quick else args.cases
    inertia_cases = 2 if args.quick else args.inertia_cases
    np.seterr(all="ignore")
    t0 = time.perf_counter()
    speed(5 if args.quick else 20)
    conservatism(args.seed, 10 if args.quick else 100)
    inner(args.seed, 3 if args.quick else 12)
    box_case()
    soundness(cases, args.seed, inertia_cases)
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
