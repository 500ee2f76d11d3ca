"""Benchmark: synth against a scipy differential-evolution baseline (issue 2, section 8).

Run from the repository root::

    .venv/bin/python bench/bench_synthesis.py              # full run: paper case + 20 random
    .venv/bin/python bench/bench_synthesis.py --quick      # smoke run, small DE budget
    .venv/bin/python bench/bench_synthesis.py --compare /tmp/base   # CPU against a checkout

With ``--compare OTHER_CHECKOUT`` (``git worktree add --detach /tmp/base REV``) only synth is
timed: alternating fresh processes of the other checkout and this one, CPU and wall medians per
case, their ratio, IPOPT iterations and the certified rates (this one's must be at least the
other's minus 1e-9 relative). On a shared machine the CPU ratio is the fair measure.

For every case (the seed paper's robot on K in [1000, 10000] N m/rad, and random robots and
intervals drawn with a fixed seed) the script

1. times :func:`synth.synthesize` in the main process, with nothing else running: one untimed
   warm-up call (it builds the CasADi solvers), then the median of ``--repeats`` calls;
2. runs the baseline once synth's timings are done (the paper's case alone in the main
   process, the random cases in a pool of ``--workers`` processes):
   :func:`scipy.optimize.differential_evolution` over ``(log f1, log f2, log k)`` maximising the
   minimum eigenvalue decay rate over ``--nk`` sampled stiffness values, a Nelder-Mead polish
   of the same objective, and the same exact certificate synth uses
   (:func:`synth.analysis.certificate.certify_interval`);
3. prints both certified decay rates, the relative gap ``(synth - baseline) / baseline``, the
   single-K upper bound ``w(K_min)``, the times and the wall-time ratio ``baseline / synth``.

It then checks the targets of issue 2 and prints one PASS/FAIL line for each: quality (synth
at least the baseline minus 1e-6 relative on every case, and >= 3.126413 on the paper's case),
speed (paper case <= 25 ms median, every case <= 100 ms, and the paper case >= 100 times faster
than the baseline), quality against the previous release (every case at least its certified rate
minus 1e-9 relative), ``synth --help``
<= 0.3 s, and honesty (no certified rate above the decay rate sampled densely in K).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import random
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution, minimize

from synth.analysis.certificate import certify_interval
from synth.analysis.decay import decay_rates, nominal_optimum
from synth.errors import SolverError
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.problem import Problem
from synth.synthesis import synthesize

__all__ = [
    "PAPER_TARGET",
    "BaselineConfig",
    "BaselineResult",
    "Case",
    "CaseRow",
    "SynthTiming",
    "TargetCheck",
    "build_cases",
    "certificate_holds",
    "check_targets",
    "compare_checkouts",
    "format_table",
    "gain_box",
    "main",
    "random_problem",
    "routh_hurwitz_shifted",
    "run_baseline",
    "run_baselines",
    "sampled_objective",
    "synth_revision",
    "time_help",
    "time_synth",
]

PAPER_TARGET = 3.126413
"""Certified robust decay rate synth must reach on the paper's case, 1/s."""

QUALITY_RTOL = 1e-6
"""synth may trail the baseline's certified rate by at most this much, relative."""

SPEED_LIMIT = 0.025
"""Median in-process synthesis time allowed on the paper's case, s (issue 8)."""

CASE_LIMIT = 0.100
"""Median in-process synthesis time allowed on every case, s (issue 8)."""

REFERENCE_RTOL = 1e-9
"""synth may trail the previous release's certified rate by at most this much, relative."""

REFERENCE_RATES: dict[str, float] = {
    'paper': 3.126413805148676,
    'r01': 1.4280844527430345,
    'r02': 3.509039508903613,
    'r03': 1.6193226107397232,
    'r04': 2.4518828903647467,
    'r05': 3.0542943515989656,
    'r06': 4.051948272125473,
    'r07': 4.317110625699909,
    'r08': 4.167286676472425,
    'r09': 3.6936931327118074,
    'r10': 1.1046568359198454,
    'r11': 4.312297355437036,
    'r12': 3.8637000740449565,
    'r13': 3.7086892076673648,
    'r14': 2.910633003122819,
    'r15': 3.3745375286281756,
    'r16': 3.8938870720224426,
    'r17': 1.3090777058475809,
    'r18': 4.084216432686473,
    'r19': 1.8381767229257329,
    'r20': 4.118297623850358,
}
"""Certified rates of the previous release (commit 2411cf3) on the 21 cases, full precision:
the consolidation of issue 8 must not lose quality."""

SPEED_RATIO = 100.0
"""Smallest baseline/synth wall-time ratio allowed on the paper's case."""

HELP_LIMIT = 0.3
"""Median wall time allowed for ``synth --help``, s."""

HONESTY_SAMPLES = 4001
"""Stiffness values at which each certified rate is checked against the eigenvalues."""


# --------------------------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Case:
    """One benchmark case.

    Parameters
    ----------
    name : str
        Label printed in the table.
    problem : Problem
        Robot and stiffness interval (default gain bounds and solver options).
    """

    name: str
    problem: Problem


def random_problem(rng: random.Random, *, max_ratio: float = 30.0) -> Problem:
    """Draw a random robot on a random feasible stiffness interval.

    The same families as ``tests/conftest.py`` (``random_robot`` / ``random_problem``), drawn in
    the same order, so one seed gives the same problems in the tests and here (the smoke test
    checks this): M in [20, 120] kg, l in [0.5, 1.3] m, ``J1 = M l^2 U(0.8, 1.2)``,
    J2 in [0.05, 2] kg m^2, g = 9.81; ``K_min = Mgl U(1.05, 5)`` and
    ``K_max / K_min = exp(U(0, log max_ratio))``.

    Parameters
    ----------
    rng : random.Random
        Source of randomness.
    max_ratio : float, optional
        Largest ``K_max / K_min`` (default 30).

    Returns
    -------
    Problem
        The problem, named ``"random"``.
    """
    M = rng.uniform(20.0, 120.0)
    height = rng.uniform(0.5, 1.3)
    robot = Robot(M=M, g=9.81, l=height, J1=M * height * height * rng.uniform(0.8, 1.2),
                  J2=rng.uniform(0.05, 2.0))
    lo = robot.Mgl * rng.uniform(1.05, 5.0)
    hi = lo * math.exp(rng.uniform(0.0, math.log(max_ratio)))
    return Problem(robot, StiffnessInterval(lo, hi), name="random")


def build_cases(n_random: int, seed: int) -> list[Case]:
    """The paper's case followed by ``n_random`` random cases drawn with ``seed``.

    Parameters
    ----------
    n_random : int
        Number of random robots and intervals.
    seed : int
        Seed of :class:`random.Random`.

    Returns
    -------
    list of Case
        ``"paper"`` first, then ``"r01"``, ``"r02"``, ...
    """
    rng = random.Random(seed)
    cases = [Case("paper", Problem.paper())]
    for i in range(n_random):
        cases.append(Case(f"r{i + 1:02d}", random_problem(rng)))
    return cases


# --------------------------------------------------------------------------------------------
# Independent check of a certificate: exact Routh test at the tight sampled K
# --------------------------------------------------------------------------------------------


def routh_hurwitz_shifted(robot: Robot, gains: Gains, K: float, a: float) -> bool:
    """Decide exactly whether every root of Eq. 31 at one K lies left of ``-a``.

    Builds ``P_K(s - a)`` by its own binomial expansion and runs a Routh array, both in exact
    rational arithmetic on the binary values of the floats: an independent code path from the
    interval certificate's Lienard-Chipart test.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    a : float
        Decay rate to test, 1/s.

    Returns
    -------
    bool
        True iff the first column of the Routh array of ``P_K(s - a)`` is positive.
    """
    M, g, l, J1, J2, f1, f2, k, Kx, ax = (Fraction(v) for v in (
        robot.M, robot.g, robot.l, robot.J1, robot.J2, gains.f1, gains.f2, gains.k, K, a))
    Mgl, J = M * g * l, J1 + J2
    w2 = (Kx - Mgl) / J
    p = [Fraction(1), k * f2, w2 + k * (f1 + J1 * Kx / J), k * f2 * w2,
         k * (f1 * (Kx - Mgl) - Mgl * Kx) / J]  # descending powers of s
    n = len(p) - 1
    # P(s - a) = sum_i p_i (s - a)^(n - i); collect descending powers of s.
    q = [Fraction(0)] * (n + 1)
    for i, c in enumerate(p):
        m = n - i
        for j in range(m + 1):  # term C(m, j) s^(m - j) (-a)^j
            q[n - m + j] += c * math.comb(m, j) * (-ax) ** j
    rows = [q[0::2], q[1::2]]
    while len(rows) < n + 1:
        top, bot = rows[-2], rows[-1]
        if bot[0] <= 0:
            return False
        bot = [*bot, Fraction(0)]
        rows.append([(bot[0] * top[j + 1] - top[0] * bot[j + 1]) / bot[0]
                     for j in range(len(top) - 1)] or [Fraction(0)])
    return all(r[0] > 0 for r in rows)


def certificate_holds(robot: Robot, gains: Gains, interval: StiffnessInterval,
                      certified: float, worst_case_K: float | None = None) -> bool:
    """Check a certified rate exactly at the stiffness values where it is tightest.

    Float eigenvalues at ``HONESTY_SAMPLES`` evenly spaced K select the candidates: both ends,
    ``worst_case_K``, the sample with the smallest decay rate and up to 200 samples within
    1e-3 relative of ``certified``. At each, :func:`routh_hurwitz_shifted` decides the rate
    exactly (float eigenvalues cannot: near coalesced roots they are off by ~1e-7 relative).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Gains that were certified.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    certified : float
        The certified rate to check, 1/s.
    worst_case_K : float, optional
        The certificate's worst-case stiffness, N m/rad.

    Returns
    -------
    bool
        True iff every candidate K has all its roots left of ``-certified``.
    """
    Ks = np.linspace(interval.K_min, interval.K_max, HONESTY_SAMPLES)
    rates = decay_rates(robot, gains, Ks)
    order = np.argsort(rates)
    near = [float(Ks[i]) for i in order[:200] if rates[i] <= certified + 1e-3 * abs(certified)]
    extra = [interval.K_min, interval.K_max, float(Ks[order[0]])]
    if worst_case_K is not None and math.isfinite(worst_case_K):
        extra.append(worst_case_K)
    return all(routh_hurwitz_shifted(robot, gains, K, certified) for K in sorted({*near, *extra}))


# --------------------------------------------------------------------------------------------
# Baseline: differential evolution + Nelder-Mead on sampled K, then the exact certificate
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class BaselineConfig:
    """Budget of the baseline.

    Parameters
    ----------
    n_K : int
        Sampled stiffness values (evenly spaced, ends included).
    popsize : int
        ``differential_evolution`` population multiplier (population ``3 * popsize``).
    maxiter : int
        Generations at most.
    tol : float
        Relative convergence tolerance of the population's objective spread.
    widen : float
        Factor by which the gain box extends beyond the closed-form nominal optima.
    nm_maxfev : int
        Objective evaluations of the Nelder-Mead polish at most.
    seed : int
        Seed of the differential evolution.
    """

    n_K: int = 300
    popsize: int = 15
    maxiter: int = 1000
    tol: float = 1e-10
    widen: float = 10.0
    nm_maxfev: int = 4000
    seed: int = 1


@dataclass(frozen=True, slots=True)
class BaselineResult:
    """Outcome of the baseline on one case.

    Parameters
    ----------
    gains : Gains
        Polished gains (full precision), as certified.
    certified_decay_rate : float
        Exact certificate of ``gains`` over the interval, 1/s.
    sampled_decay_rate : float
        Minimum decay rate over the sampled K after the polish, 1/s.
    de_decay_rate : float
        The same before the polish, 1/s.
    certificate_checked : bool
        :func:`certificate_holds` for ``gains`` (not part of ``time``).
    nfev : int
        Objective evaluations (differential evolution + Nelder-Mead).
    de_iterations : int
        Generations run.
    time : float
        Wall time of differential evolution, polish and certificate, s.
    de_time : float
        Wall time of the differential evolution alone, s.
    """

    gains: Gains
    certified_decay_rate: float
    sampled_decay_rate: float
    de_decay_rate: float
    certificate_checked: bool
    nfev: int
    de_iterations: int
    time: float
    de_time: float


def gain_box(problem: Problem, widen: float = 10.0) -> list[tuple[float, float]]:
    """Search box in ``(log f1, log f2, log k)`` built from the closed-form nominal optima.

    The single-K optima (docs/theory.md §3) at nine stiffness values spread geometrically over the
    interval span a box; each side is then extended by the factor ``widen``.

    Parameters
    ----------
    problem : Problem
        The case.
    widen : float, optional
        Multiplicative margin on each side (default 10).

    Returns
    -------
    list of tuple of float
        ``[(lo, hi)]`` for ``log f1``, ``log f2`` and ``log k``.
    """
    iv = problem.interval
    Ks = np.geomspace(iv.K_min, iv.K_max, 9) if not iv.nominal else np.array([iv.K_min])
    logs = np.log([nominal_optimum(problem.robot, float(K)).as_tuple() for K in Ks])
    margin = math.log(widen)
    return [(float(lo - margin), float(hi + margin))
            for lo, hi in zip(logs.min(axis=0), logs.max(axis=0), strict=True)]


def sampled_objective(problem: Problem, n_K: int = 300) -> Callable[[np.ndarray], float]:
    """Minus the minimum eigenvalue decay rate over ``n_K`` evenly spaced K, in log gains.

    Parameters
    ----------
    problem : Problem
        The case.
    n_K : int, optional
        Stiffness samples, ends included (default 300).

    Returns
    -------
    callable
        ``f(x)`` with ``x = (log f1, log f2, log k)``; to be minimised.
    """
    robot, iv = problem.robot, problem.interval
    Ks = np.linspace(iv.K_min, iv.K_max, n_K)

    def objective(x: np.ndarray) -> float:
        gains = Gains(*(float(v) for v in np.exp(x)))
        return -float(np.min(decay_rates(robot, gains, Ks)))

    return objective


def run_baseline(problem: Problem, config: BaselineConfig = BaselineConfig()) -> BaselineResult:
    """Differential evolution, Nelder-Mead polish and exact certificate on one case.

    Parameters
    ----------
    problem : Problem
        The case.
    config : BaselineConfig, optional
        Budget (default: 300 K, popsize 15, up to 1000 generations, tol 1e-10).

    Returns
    -------
    BaselineResult
        Gains, certified and sampled decay rates, evaluation counts and times.
    """
    objective = sampled_objective(problem, config.n_K)
    t0 = time.perf_counter()
    de = differential_evolution(
        objective, gain_box(problem, config.widen), popsize=config.popsize,
        maxiter=config.maxiter, tol=config.tol, seed=config.seed, polish=False,
        init="sobol", workers=1,
    )
    t_de = time.perf_counter() - t0
    nm = minimize(
        objective, de.x, method="Nelder-Mead",
        options={"xatol": 1e-12, "fatol": 1e-13, "maxfev": config.nm_maxfev,
                 "maxiter": config.nm_maxfev},
    )
    x = nm.x if nm.fun <= de.fun else de.x
    gains = Gains(*(float(v) for v in np.exp(x)))
    cert = certify_interval(problem.robot, gains, problem.interval)
    elapsed = time.perf_counter() - t0
    checked = certificate_holds(problem.robot, gains, problem.interval, cert.decay_rate,
                                cert.worst_case_K)
    return BaselineResult(
        gains=gains,
        certified_decay_rate=cert.decay_rate,
        sampled_decay_rate=-float(min(nm.fun, de.fun)),
        de_decay_rate=-float(de.fun),
        certificate_checked=checked,
        nfev=int(de.nfev + nm.nfev),
        de_iterations=int(de.nit),
        time=elapsed,
        de_time=t_de,
    )


def run_baselines(problems: Sequence[Problem], config: BaselineConfig,
                  workers: int = 1) -> list[BaselineResult]:
    """Run the baseline on every problem: the first alone, the rest in a process pool.

    The first problem (the paper's case, whose time enters the speed target) runs in this
    process with nothing else running; the others share ``workers`` spawned processes, each
    limited to one BLAS thread.

    Parameters
    ----------
    problems : sequence of Problem
        The cases, in order.
    config : BaselineConfig
        Budget.
    workers : int, optional
        Processes for the remaining cases (default 1: run them here, one after another).

    Returns
    -------
    list of BaselineResult
        In the order of ``problems``.
    """
    if not problems:
        return []
    first = run_baseline(problems[0], config)
    rest = list(problems[1:])
    if workers > 1 and len(rest) > 1:
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")  # inherited by the spawned workers
        ctx = multiprocessing.get_context("spawn")  # no fork of the CasADi state
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            others = list(pool.map(run_baseline, rest, [config] * len(rest)))
    else:
        others = [run_baseline(p, config) for p in rest]
    return [first, *others]


# --------------------------------------------------------------------------------------------
# synth timings
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SynthTiming:
    """synth's result on one case and its in-process timings.

    Parameters
    ----------
    gains : Gains or None
        Synthesized gains (``None`` if synthesis raised).
    certified_decay_rate : float
        synth's certified rate, 1/s (NaN if synthesis raised).
    recertified_decay_rate : float
        The bench's own call of the exact certificate on ``gains``, 1/s.
    certificate_checked : bool
        :func:`certificate_holds` for ``gains`` and synth's certified rate.
    worst_case_K : float
        synth's worst-case stiffness, N m/rad.
    upper_bound : float
        ``w(K_min)``, 1/s.
    median : float
        Median wall time over the timed calls, s.
    times : tuple of float
        Every timed call, s.
    error : str
        The error message if synthesis raised, else ``""``.
    """

    gains: Gains | None
    certified_decay_rate: float
    recertified_decay_rate: float
    certificate_checked: bool
    worst_case_K: float
    upper_bound: float
    median: float
    times: tuple[float, ...]
    error: str = ""


def time_synth(problem: Problem, repeats: int = 7) -> SynthTiming:
    """Run synth once untimed (warm-up), then ``repeats`` timed calls; check its certificate.

    Parameters
    ----------
    problem : Problem
        The case.
    repeats : int, optional
        Timed calls (default 7).

    Returns
    -------
    SynthTiming
        The result of the last call, the median and all times.
    """
    w = problem.robot.foot_mode(problem.interval.K_min)
    try:
        result = synthesize(problem)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            result = synthesize(problem)
            times.append(time.perf_counter() - t0)
    except SolverError as exc:
        return SynthTiming(None, math.nan, math.nan, False, math.nan, w, math.nan, (), str(exc))
    iv = problem.interval
    recert = certify_interval(problem.robot, result.gains, iv).decay_rate
    checked = certificate_holds(problem.robot, result.gains, iv,
                                result.certified_decay_rate, result.certificate.worst_case_K)
    return SynthTiming(
        gains=result.gains,
        certified_decay_rate=result.certified_decay_rate,
        recertified_decay_rate=recert,
        certificate_checked=checked,
        worst_case_K=result.certificate.worst_case_K,
        upper_bound=result.upper_bound,
        median=statistics.median(times),
        times=tuple(times),
    )


def time_help(runs: int = 7) -> float:
    """Median wall time of ``synth --help`` in a subprocess, s.

    Parameters
    ----------
    runs : int, optional
        Runs (default 7), after one untimed run that warms the file cache.

    Returns
    -------
    float
        Median wall time, s; NaN if the ``synth`` script is not found.
    """
    exe = Path(sys.executable).with_name("synth")
    cmd = str(exe) if exe.exists() else shutil.which("synth")
    if cmd is None:
        return math.nan
    subprocess.run([cmd, "--help"], check=True, capture_output=True)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([cmd, "--help"], check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


# --------------------------------------------------------------------------------------------
# Rows, targets, table
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CaseRow:
    """One line of the benchmark table.

    Parameters
    ----------
    case : Case
        The case.
    synth : SynthTiming
        synth's result and timings.
    baseline : BaselineResult
        The baseline's result.
    """

    case: Case
    synth: SynthTiming
    baseline: BaselineResult

    @property
    def relative_gap(self) -> float:
        """``(synth - baseline) / |baseline|`` of the certified rates (NaN if baseline is 0)."""
        b = self.baseline.certified_decay_rate
        if b == 0.0:
            return math.nan
        return (self.synth.certified_decay_rate - b) / abs(b)

    @property
    def speedup(self) -> float:
        """Wall-time ratio ``baseline / synth``."""
        return self.baseline.time / self.synth.median

    @property
    def quality_ok(self) -> bool:
        """synth's certified rate is at least the baseline's minus ``QUALITY_RTOL`` relative."""
        s, b = self.synth.certified_decay_rate, self.baseline.certified_decay_rate
        return bool(s >= b - QUALITY_RTOL * abs(b))

    @property
    def honest(self) -> bool:
        """Both certificates pass the exact Routh test at the tight sampled K.

        synth's certificate must also be reproduced by the bench's own call of
        :func:`~synth.analysis.certificate.certify_interval`.
        """
        s, b = self.synth, self.baseline
        return bool(s.recertified_decay_rate == s.certified_decay_rate
                    and s.certificate_checked and b.certificate_checked)


@dataclass(frozen=True, slots=True)
class TargetCheck:
    """Verdict on one target.

    Parameters
    ----------
    name : str
        Target name.
    passed : bool
        Whether it is met.
    detail : str
        The numbers behind the verdict.
    """

    name: str
    passed: bool
    detail: str

    def line(self) -> str:
        """``"PASS name: detail"`` or ``"FAIL name: detail"``."""
        return f"{'PASS' if self.passed else 'FAIL'} {self.name}: {self.detail}"


def check_targets(rows: Sequence[CaseRow], help_time: float) -> list[TargetCheck]:
    """Check the targets of issue 2 on the benchmark rows.

    Parameters
    ----------
    rows : sequence of CaseRow
        Rows; the one named ``"paper"`` is the paper's case.
    help_time : float
        Median wall time of ``synth --help``, s.

    Returns
    -------
    list of TargetCheck
        quality (all cases), quality (paper), speed (paper, absolute), speed (paper, ratio),
        ``synth --help``, honesty.
    """
    losers = [r.case.name for r in rows if not r.quality_ok]
    worst = min(rows, key=lambda r: r.relative_gap if math.isfinite(r.relative_gap) else -math.inf)
    checks = [TargetCheck(
        "quality, every case",
        not losers,
        f"synth >= baseline*(1-{QUALITY_RTOL:g}) on {len(rows) - len(losers)}/{len(rows)} cases; "
        f"smallest relative gap {worst.relative_gap:+.3e} ({worst.case.name})"
        + (f"; lost on {', '.join(losers)}" if losers else ""),
    )]
    paper = [r for r in rows if r.case.name == "paper"]
    if paper:
        p = paper[0]
        checks += [
            TargetCheck("quality, paper case", p.synth.certified_decay_rate >= PAPER_TARGET,
                        f"{p.synth.certified_decay_rate:.9f} >= {PAPER_TARGET}"),
            TargetCheck("speed, paper case median", p.synth.median <= SPEED_LIMIT,
                        f"{1e3 * p.synth.median:.1f} ms <= {1e3 * SPEED_LIMIT:.0f} ms"),
            TargetCheck("speed, paper case vs baseline", p.speedup >= SPEED_RATIO,
                        f"{p.speedup:.0f}x >= {SPEED_RATIO:.0f}x "
                        f"(baseline {p.baseline.time:.2f} s)"),
        ]
    slow = [r.case.name for r in rows if not r.synth.median <= CASE_LIMIT]
    slowest = max(rows, key=lambda r: r.synth.median)
    checks.append(TargetCheck(
        "speed, every case median", not slow,
        f"slowest {slowest.case.name} {1e3 * slowest.synth.median:.1f} ms <= "
        f"{1e3 * CASE_LIMIT:.0f} ms" + (f"; over on {', '.join(slow)}" if slow else "")))
    known = [r for r in rows if r.case.name in REFERENCE_RATES]
    behind = [r.case.name for r in known if not r.synth.certified_decay_rate >= REFERENCE_RATES[
        r.case.name] * (1 - REFERENCE_RTOL)]
    if known:
        worst_ref = min(known, key=lambda r: (r.synth.certified_decay_rate - REFERENCE_RATES[
            r.case.name]) / REFERENCE_RATES[r.case.name])
        rel = ((worst_ref.synth.certified_decay_rate - REFERENCE_RATES[worst_ref.case.name])
               / REFERENCE_RATES[worst_ref.case.name])
        checks.append(TargetCheck(
            "quality, vs previous release", not behind,
            f"synth >= reference*(1-{REFERENCE_RTOL:g}) on {len(known) - len(behind)}/"
            f"{len(known)} cases; smallest relative change {rel:+.3e} ({worst_ref.case.name})"
            + (f"; behind on {', '.join(behind)}" if behind else "")))
    checks.append(TargetCheck("synth --help", help_time <= HELP_LIMIT,
                              f"{help_time:.3f} s <= {HELP_LIMIT} s"))
    dishonest = [r.case.name for r in rows if not r.honest]
    checks.append(TargetCheck(
        "honesty", not dishonest,
        "exact Routh test confirms both certified rates at the tight K of "
        f"{HONESTY_SAMPLES} samples on "
        f"{len(rows) - len(dishonest)}/{len(rows)} cases"
        + (f"; failed on {', '.join(dishonest)}" if dishonest else ""),
    ))
    return checks


def format_table(rows: Sequence[CaseRow]) -> str:
    """Markdown table of the rows.

    Parameters
    ----------
    rows : sequence of CaseRow
        Rows to show.

    Returns
    -------
    str
        One header, one separator and one line per row.
    """
    head = ("| case | Mgl | K_min | K_max | w(K_min) | synth rate | baseline rate | rel. gap "
            "| synth median (ms) | baseline (s) | ratio |")
    sep = "|" + "|".join(["---"] + ["---:"] * 10) + "|"
    lines = [head, sep]
    for r in rows:
        iv = r.case.problem.interval
        lines.append(
            f"| {r.case.name} | {r.case.problem.robot.Mgl:.1f} | {iv.K_min:.1f} | {iv.K_max:.1f} "
            f"| {r.synth.upper_bound:.6f} | {r.synth.certified_decay_rate:.9f} "
            f"| {r.baseline.certified_decay_rate:.9f} | {r.relative_gap:+.2e} "
            f"| {1e3 * r.synth.median:.1f} | {r.baseline.time:.2f} | {r.speedup:.0f} |"
        )
    return "\n".join(lines)


def _row_record(row: CaseRow) -> dict:
    p = row.case.problem
    return {
        "case": row.case.name,
        "robot": asdict(p.robot),
        "interval": asdict(p.interval),
        "synth": {**asdict(row.synth), "gains": None if row.synth.gains is None
                  else asdict(row.synth.gains)},
        "baseline": {**asdict(row.baseline), "gains": asdict(row.baseline.gains)},
        "relative_gap": row.relative_gap,
        "speedup": row.speedup,
        "quality_ok": row.quality_ok,
        "honest": row.honest,
    }


def _loser_report(row: CaseRow) -> str:
    p, s, b = row.case.problem, row.synth, row.baseline
    return (f"  {row.case.name}: robot {p.robot!r}, interval {p.interval!r}\n"
            f"    synth    {s.gains!r} -> {s.certified_decay_rate!r} {s.error}\n"
            f"    baseline {b.gains!r} -> {b.certified_decay_rate!r}")


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------


def synth_revision() -> str:
    """The git commit of the working tree, with ``+dirty`` if ``synth/`` has local changes.

    Returns
    -------
    str
        For example ``"f566782"`` or ``"f566782+dirty"``; ``"unknown"`` outside a git checkout.
    """
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, check=True,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "synth"],
            cwd=root, check=True, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=None,
                    help="random cases besides the paper's (default 20, or 4 with --quick)")
    ap.add_argument("--seed", type=int, default=2026, help="seed of the random cases")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: fewer cases and a small DE budget (not for the README)")
    ap.add_argument("--repeats", type=int, default=7, help="timed synth calls per case")
    ap.add_argument("--nk", type=int, default=300, help="sampled K of the baseline")
    ap.add_argument("--popsize", type=int, default=None, help="DE popsize (default 15, quick 6)")
    ap.add_argument("--maxiter", type=int, default=None,
                    help="DE generations at most (default 1000, quick 40)")
    ap.add_argument("--de-seed", type=int, default=1, help="seed of the differential evolution")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                    help="processes for the baseline cases (default: up to 2)")
    ap.add_argument("--help-runs", type=int, default=7, help="timed runs of synth --help")
    ap.add_argument("--json", type=Path, default=None, help="write every number to this file")
    ap.add_argument("--compare", type=Path, default=None, metavar="OTHER_CHECKOUT",
                    help="only time synth here against another checkout (CPU, alternating "
                         "fresh processes) and compare rates and IPOPT iterations")
    ap.add_argument("--rounds", type=int, default=3,
                    help="alternating rounds of --compare (default 3)")
    return ap


_COMPARE_WORKER = """
import json, statistics, sys, time
sys.path.insert(0, sys.argv[1])
sys.path.insert(0, sys.argv[2])
from bench_synthesis import build_cases
from synth.synthesis import synthesize
out = {}
for case in build_cases(int(sys.argv[3]), int(sys.argv[4])):
    r = synthesize(case.problem)
    cpu, wall = [], []
    for _ in range(int(sys.argv[5])):
        t0, c0 = time.perf_counter(), time.process_time()
        r = synthesize(case.problem)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
    out[case.name] = [statistics.median(cpu), statistics.median(wall),
                      r.certified_decay_rate, r.stats.iterations]
print(json.dumps(out))
"""


def compare_checkouts(other: Path, n_random: int, seed: int, repeats: int,
                      rounds: int) -> int:
    """Time synth in this checkout and in ``other`` in alternating fresh processes.

    Each round runs one process per checkout (the other first), each timing every case
    (one warm-up call, then the median of ``repeats`` calls, CPU and wall). The CPU ratio
    (this / other, the median over rounds) is the fair comparison on a shared machine.

    Parameters
    ----------
    other : pathlib.Path
        Root of another synth checkout (e.g. ``git worktree add /tmp/base REV``).
    n_random, seed : int
        The cases (as :func:`build_cases`).
    repeats : int
        Timed calls per case and process.
    rounds : int
        Alternating rounds.

    Returns
    -------
    int
        0 if every case's rate here is at least the other's minus 1e-9 relative.
    """
    here = Path(__file__).resolve().parents[1]
    bench = str(Path(__file__).resolve().parent)
    runs: dict[str, list[dict]] = {"other": [], "here": []}
    for _ in range(rounds):
        for label, root in (("other", other), ("here", here)):
            env = {**os.environ, "PYTHONPATH": str(root), "OPENBLAS_NUM_THREADS": "1"}
            res = subprocess.run([sys.executable, "-c", _COMPARE_WORKER, str(root), bench,
                                  str(n_random), str(seed), str(repeats)], env=env,
                                 capture_output=True, text=True, check=True, cwd=root)
            runs[label].append(json.loads(res.stdout.strip().splitlines()[-1]))
    names = list(runs["here"][0])

    def med(label: str, name: str, i: int) -> float:
        return statistics.median(r[name][i] for r in runs[label])

    print(f"synth {synth_revision()} vs {other}: {len(names)} cases, {rounds} alternating "
          f"rounds of fresh processes, median of {repeats} calls each")
    print(f"{'case':<7}{'cpu ms':>9}{'other':>9}{'ratio':>7}{'wall ms':>9}{'other':>9}"
          f"{'iters':>7}{'other':>7}{'rate rel. diff':>16}")
    ok = True
    tot_h = tot_o = 0.0
    for n in names:
        ch, co = med("here", n, 0), med("other", n, 0)
        tot_h, tot_o = tot_h + ch, tot_o + co
        rh, ro = runs["here"][0][n][2], runs["other"][0][n][2]
        rel = (rh - ro) / abs(ro)
        ok = ok and rel >= -REFERENCE_RTOL
        print(f"{n:<7}{1e3 * ch:9.2f}{1e3 * co:9.2f}{ch / co:7.3f}{1e3 * med('here', n, 1):9.2f}"
              f"{1e3 * med('other', n, 1):9.2f}{runs['here'][0][n][3]:7d}"
              f"{runs['other'][0][n][3]:7d}{rel:+16.1e}")
    print(f"{'all':<7}{1e3 * tot_h:9.2f}{1e3 * tot_o:9.2f}{tot_h / tot_o:7.3f}")
    print(f"rates here >= other - {REFERENCE_RTOL:g} relative on every case: "
          f"{'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the table and the target verdicts.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 if every target passed, 1 otherwise.
    """
    args = _parser().parse_args(argv)
    n_random = args.cases if args.cases is not None else (4 if args.quick else 20)
    config = BaselineConfig(
        n_K=args.nk,
        popsize=args.popsize or (6 if args.quick else 15),
        maxiter=args.maxiter or (40 if args.quick else 1000),
        seed=args.de_seed,
    )
    if args.compare is not None:
        if not (args.compare / "synth" / "__init__.py").is_file():
            raise SystemExit(f"--compare expects a synth checkout, got {str(args.compare)!r}.")
        return compare_checkouts(args.compare.resolve(), n_random, args.seed, args.repeats,
                                 args.rounds)
    cases = build_cases(n_random, args.seed)
    revision = synth_revision()
    print(f"synth {revision} vs differential_evolution: {len(cases)} cases (seed {args.seed}); "
          "baseline "
          f"{config.n_K} K, popsize {config.popsize}, maxiter {config.maxiter}, tol {config.tol:g},"
          f" box x{config.widen:g} around the nominal optima, Nelder-Mead polish"
          + (" [QUICK: not for the README]" if args.quick else ""), flush=True)

    # synth first, alone in this process, so nothing competes with its timings.
    timings = []
    for case in cases:
        t = time_synth(case.problem, args.repeats)
        timings.append(t)
        print(f"  synth {case.name}: {t.certified_decay_rate:.9f} in {1e3 * t.median:.1f} ms"
              + (f" [{t.error}]" if t.error else ""), flush=True)
    help_time = time_help(args.help_runs)

    baselines = run_baselines([c.problem for c in cases], config, args.workers)

    rows = [CaseRow(c, s, b) for c, s, b in zip(cases, timings, baselines, strict=True)]
    print()
    print(format_table(rows))
    print()
    print(f"synth --help: median {1e3 * help_time:.0f} ms over {args.help_runs} runs")
    checks = check_targets(rows, help_time)
    for check in checks:
        print(check.line())
    losers = [r for r in rows if not r.quality_ok]
    if losers:
        print("cases where synth trails the baseline by more than "
              f"{QUALITY_RTOL:g} relative:")
        for r in losers:
            print(_loser_report(r))
    if args.json is not None:
        args.json.write_text(json.dumps({
            "config": asdict(config), "seed": args.seed, "revision": revision,
            "help_time": help_time,
            "rows": [_row_record(r) for r in rows],
            "targets": [asdict(c) for c in checks],
        }, indent=2))
    return 0 if all(c.passed for c in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
