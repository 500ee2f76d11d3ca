"""Soundness and speed of the composed continuous-time certificates (issue 15).

Run from the repository root::

    .venv/bin/python bench/bench_composed_continuous.py            # 200 problems + timings
    .venv/bin/python bench/bench_composed_continuous.py --cases 20 # a shorter run

1. **Soundness.** Random composed continuous problems: random robots (as
   ``tests/conftest.py::random_problem``), random stiffness intervals, and a random subset of
   ``[goals]`` (gain tolerance 0.1-5 %, min_damping, max_frequency, objective "tolerance"),
   ``[uncertainty]`` (1-2 of M, g, l, J1, J2, +-1-5 %), ``[actuator]`` and ``[sensor]`` (1-50 ms,
   fixed or an interval). For each, :func:`synth.analyze` certifies the decay rate (the
   problem's decay certificate and the one over the gain box), the damping ratio, the largest
   |s| and the fragility numbers. Each certified number is checked against the eigenvalues of
   an independently written closed-loop state matrix (float, numpy) on a K grid (geometric,
   both ends, random interior values) at the corners, the centre and random interior points of
   the gain box, the parameter box and every lag interval; the points closest to a violation
   are re-checked with 50-digit mpmath eigenvalues (roots coalesce at optimised gains, where
   float eigenvalues carry errors of eps^(1/4)). Target: zero violations.
2. **Speed** (baseline in the same run): ``synth check`` of ``problems/paper_deployable.toml``
   and of a lag + damping + tolerance case (the paper's robot, ``[actuator] time_constant =
   0.02``, gain tolerance 0.01, min_damping 0.1), as the command (a subprocess, start-up
   included, median of repeats), each <= 2 s; the baseline is the same command on the code
   before this work (``--before PATH``, default ``/work/main``: a checkout whose ``synth``
   package is imported instead), which refuses the lag case.

Every target prints one PASS/FAIL line; the exit code is 1 if any fails.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import mpmath
import numpy as np

from synth.analysis.analyze import analyze
from synth.analysis.decay import nominal_optimum
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.problem import Problem
from synth.problem.goals import Goals
from synth.problem.lags import Lag
from synth.problem.uncertainty import UncertaintyBox

PAPER_DEPLOYABLE_GAINS = Gains(1436.5999436170105, 567.0099605482609, 0.037826120302736445)
"""The gains ``synth run problems/paper_deployable.toml`` prints (README)."""


# --------------------------------------------------------------------------------------------
# Random composed problems
# --------------------------------------------------------------------------------------------


def random_robot(rng: random.Random) -> Robot:
    """A plausible humanoid, as ``tests/conftest.py::random_robot``."""
    M = rng.uniform(20.0, 120.0)
    l = rng.uniform(0.5, 1.3)
    return Robot(M=M, g=9.81, l=l, J1=M * l * l * rng.uniform(0.8, 1.2), J2=rng.uniform(0.05, 2.0))


def _lag(rng: random.Random, table: str) -> Lag:
    lo = math.exp(rng.uniform(math.log(1e-3), math.log(50e-3)))
    if rng.random() < 0.5:
        return Lag(lo, lo, table)
    hi = min(50e-3, lo * rng.uniform(1.1, 3.0))
    return Lag(lo, max(hi, lo * 1.01), table)


def random_composed(rng: random.Random) -> tuple[Problem, Gains]:
    """A random composed continuous problem and gains that stabilise most of it.

    Parameters
    ----------
    rng : random.Random
        Source of randomness.

    Returns
    -------
    problem : Problem
        Random robot and interval, with a random subset of [goals], [uncertainty], [actuator]
        and [sensor].
    gains : Gains
        The single-K decay optimum of the nominal robot at a random stiffness of the interval,
        detuned, with k lowered while the nominal loop with its lags is unstable at the
        interval's ends (so that most cases are robustly stable; some are not, which the
        certificates must say too).
    """
    robot = random_robot(rng)
    box = None
    if rng.random() < 0.4:
        names = rng.sample(["M", "g", "l", "J1", "J2"], rng.choice([1, 1, 2]))
        widths = {n: rng.uniform(0.01, 0.05) for n in names}
        box = UncertaintyBox.from_robot(
            robot, **{n: (getattr(robot, n) * (1 - w), getattr(robot, n) * (1 + w))
                      for n, w in widths.items()})
        robot = box.nominal()
    mgl_max = box.Mgl[1] if box is not None else robot.Mgl
    lo = mgl_max * rng.uniform(1.1, 5.0)
    hi = lo * math.exp(rng.uniform(0.0, math.log(10.0)))
    iv = StiffnessInterval(lo, hi)
    goals = None
    r = rng.random()
    if r < 0.6:
        kw: dict = {}
        if rng.random() < 0.6:
            kw["gain_tolerance"] = math.exp(rng.uniform(math.log(0.001), math.log(0.05)))
        if rng.random() < 0.4:
            kw["min_damping"] = rng.uniform(0.05, 0.5)
        if rng.random() < 0.3:
            kw["max_frequency"] = rng.uniform(5.0, 200.0)
        if rng.random() < 0.1:
            kw = {k: v for k, v in kw.items() if k != "gain_tolerance"}
            kw.update(objective="tolerance", min_decay=0.05)
        goals = Goals(**kw) if kw else None
    actuator = _lag(rng, "actuator") if rng.random() < 0.5 else None
    sensor = _lag(rng, "sensor") if rng.random() < 0.4 else None
    problem = Problem(robot, iv, uncertainty=box, goals=goals, actuator=actuator, sensor=sensor,
                      name="composed")
    K0 = math.exp(rng.uniform(math.log(lo), math.log(hi)))
    g0 = nominal_optimum(robot, K0)
    gains = Gains(g0.f1 * rng.uniform(1.0, 1.3), g0.f2 * rng.uniform(1.0, 1.3), g0.k)
    loop = problem.loop
    for _ in range(8):
        rates = loop.decay_rates(gains, np.array([lo, hi]))
        if np.all(rates > 0):
            break
        gains = Gains(gains.f1, gains.f2, gains.k * 0.6)
    return problem, gains


# --------------------------------------------------------------------------------------------
# The independent check: eigenvalues of a state matrix written here
# --------------------------------------------------------------------------------------------


def state_matrices(xp: dict, f1, f2, k, *, actuator: bool, sensor: bool, lib=np):
    """Closed-loop state matrices written from the physics (``docs/theory.md`` section 1), not
    from synth's loop code: ``theta_ddot = u``, ``tau_ddot = a1 theta + a2 tau + b1 theta_ddot``
    with ``a1 = -K Mgl / J``, ``a2 = (Mgl - K) / J``, ``b1 = K J1 / J``; an actuator lag
    ``ta u_dot = u_cmd - u``; a sensor low-pass ``ts m_dot = tau - m``; ``u_cmd = -k (f1 theta
    + f2 theta_dot + tau_measured)``.

    Parameters
    ----------
    xp : dict
        Arrays (or mpmath numbers) ``K, Mgl, J1, J2`` and ``ta``, ``ts`` when present.
    f1, f2, k : array or number
        Gains.
    actuator, sensor : bool
        Which lags the loop has.
    lib : module, optional
        ``numpy`` (arrays of points) or ``mpmath`` (one point).

    Returns
    -------
    list of list
        Rows of the state matrix (entries of the inputs' type).
    """
    K, Mgl, J1 = xp["K"], xp["Mgl"], xp["J1"]
    J = J1 + xp["J2"]
    a1, a2, b1 = -K * Mgl / J, (Mgl - K) / J, K * J1 / J
    n = 4 + actuator + sensor
    zero = K * 0
    A = [[zero for _ in range(n)] for _ in range(n)]
    iu, im = 4, 4 + actuator
    y = [f1, f2, zero, zero] + [zero] * (n - 4)
    y[im if sensor else 2] = zero + 1
    ucmd = [-k * c for c in y]
    A[0][1] = zero + 1
    A[2][3] = zero + 1
    if actuator:
        ta = xp["ta"]
        A[1][iu] = zero + 1
        A[3] = [zero] * n
        A[3][0], A[3][2], A[3][iu] = a1, a2, b1
        A[iu] = [c / ta for c in ucmd]
        A[iu][iu] = A[iu][iu] - 1 / ta
    else:
        A[1] = list(ucmd)
        A[3] = [b1 * c for c in ucmd]
        A[3][0] = A[3][0] + a1
        A[3][2] = A[3][2] + a2
    if sensor:
        ts = xp["ts"]
        A[im][2] = 1 / ts
        A[im][im] = -1 / ts
    return A


@dataclass
class Points:
    """Sample points of a problem's sets: arrays of K, coordinates and gains."""

    xp: dict
    f1: np.ndarray
    f2: np.ndarray
    k: np.ndarray


def sample_points(problem: Problem, gains: Gains, t: float, rng: random.Random, *,
                  n_K: int = 40, interior: int = 3) -> Points:
    """Corners, centre and random interior points of the gain box (tolerance t), the parameter
    box and the lag intervals, times a K grid (geometric, both ends, random values).

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Nominal gains.
    t : float
        Gain tolerance.
    rng : random.Random
        Source of the interior points.
    n_K : int, optional
        Geometric K samples.
    interior : int, optional
        Random interior points of each box.

    Returns
    -------
    Points
        Every combination.
    """
    iv = problem.interval
    Ks = [*np.geomspace(iv.K_min, iv.K_max, n_K), iv.K_min, iv.K_max]
    Ks += [rng.uniform(iv.K_min, iv.K_max) for _ in range(10)]
    f1, f2, k = gains.as_tuple()
    gpts = [(f1, f2, k)]
    if t > 0:
        gpts += [(f1 * (1 + a * t), f2 * (1 + b * t), k * (1 + c * t))
                 for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]
        gpts += [(f1 * (1 + rng.uniform(-t, t)), f2 * (1 + rng.uniform(-t, t)),
                  k * (1 + rng.uniform(-t, t))) for _ in range(interior)]
    r = problem.robot
    ranges: dict[str, tuple[float, float]] = {}
    box = problem.uncertainty
    if box is not None:
        for n in box.uncertain:
            ranges[n] = box.range(n)
    ranges.update(problem.lag_ranges)
    fixed = {"M": r.M, "g": r.g, "l": r.l, "J1": r.J1, "J2": r.J2}
    if problem.actuator is not None:
        fixed["ta"] = problem.actuator.nominal
    if problem.sensor is not None:
        fixed["ts"] = problem.sensor.nominal
    names = list(ranges)
    ppts = [dict(zip(names, c, strict=True)) for c in itertools.product(*ranges.values())]
    if names:
        ppts.append({n: 0.5 * (lo + hi) for n, (lo, hi) in ranges.items()})
        ppts += [{n: rng.uniform(lo, hi) for n, (lo, hi) in ranges.items()}
                 for _ in range(interior)]
    rows = []
    for p in ppts:
        v = dict(fixed)
        v.update(p)
        for g in gpts:
            for K in Ks:
                rows.append((K, v["M"] * v["g"] * v["l"], v["J1"], v["J2"], v.get("ta", 1.0),
                             v.get("ts", 1.0), *g))
    a = np.array(rows)
    return Points({"K": a[:, 0], "Mgl": a[:, 1], "J1": a[:, 2], "J2": a[:, 3], "ta": a[:, 4],
                   "ts": a[:, 5]}, a[:, 6], a[:, 7], a[:, 8])


def metrics(problem: Problem, pts: Points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point: decay rate ``-max Re s``, smallest damping ratio and largest |s| (float).

    Parameters
    ----------
    problem : Problem
        The problem (which lags).
    pts : Points
        The points.

    Returns
    -------
    tuple of numpy.ndarray
        Decay (1/s), damping, |s| (rad/s).
    """
    act, sen = problem.actuator is not None, problem.sensor is not None
    A = state_matrices(pts.xp, pts.f1, pts.f2, pts.k, actuator=act, sensor=sen)
    N = len(pts.f1)
    M = np.stack([np.stack([np.broadcast_to(np.asarray(e, float), (N,)) for e in row], -1)
                  for row in A], -2)
    r = np.linalg.eigvals(M)
    mod = np.abs(r)
    damp = np.where(mod > 0, -r.real / np.where(mod > 0, mod, 1.0), 0.0)
    return -np.max(r.real, axis=1), np.min(damp, axis=1), np.max(mod, axis=1)


def mp_metrics(problem: Problem, pts: Points, i: int) -> tuple[float, float, float]:
    """:func:`metrics` of point ``i`` from 50-digit mpmath eigenvalues.

    Parameters
    ----------
    problem : Problem
        The problem.
    pts : Points
        The points.
    i : int
        Index of the point.

    Returns
    -------
    tuple of float
        Decay, damping, |s|.
    """
    mpmath.mp.dps = 50
    mp = mpmath.mpf
    xp = {n: mp(float(v[i])) for n, v in pts.xp.items()}
    act, sen = problem.actuator is not None, problem.sensor is not None
    A = state_matrices(xp, mp(float(pts.f1[i])), mp(float(pts.f2[i])), mp(float(pts.k[i])),
                       actuator=act, sensor=sen, lib=mpmath)
    ev = mpmath.eig(mpmath.matrix(A), left=False, right=False)
    decay = min(-mpmath.re(s) for s in ev)
    damp = min((-mpmath.re(s) / abs(s)) if abs(s) > 0 else mp(0) for s in ev)
    freq = max(abs(s) for s in ev)
    return float(decay), float(damp), float(freq)


@dataclass
class Check:
    """One certified number against the sample."""

    name: str
    certified: float
    worst_float: float
    worst_mp: float | None
    violated: bool


def check_number(problem: Problem, pts: Points, values: np.ndarray, which: int, name: str,
                 certified: float, *, lower: bool, recheck: int = 3) -> Check:
    """Whether a certified bound holds at every sample point (float, then mpmath near it).

    Parameters
    ----------
    problem : Problem
        The problem.
    pts : Points
        The points.
    values : numpy.ndarray
        Float metric per point.
    which : int
        0 decay, 1 damping, 2 |s| (for the mpmath re-check).
    name : str
        Label.
    certified : float
        The certified bound.
    lower : bool
        True: the certificate claims ``value > certified`` everywhere (decay, damping); False:
        ``value < certified`` (|s|).
    recheck : int, optional
        Points closest to a violation re-checked with mpmath.

    Returns
    -------
    Check
        The verdict.
    """
    margin = (values - certified) if lower else (certified - values)
    scale = 1.0 + abs(certified)
    gross = bool(np.any(margin < -1e-3 * scale))
    order = np.argsort(margin)[:recheck]
    worst_mp = None
    bad = gross
    for i in order:
        if margin[i] > 1e-3 * scale:
            break
        v = mp_metrics(problem, pts, int(i))[which]
        m = (v - certified) if lower else (certified - v)
        worst_mp = m if worst_mp is None else min(worst_mp, m)
        if m <= 0:
            bad = True
    return Check(name, certified, float(margin[order[0]]), worst_mp, bad)


def check_problem(problem: Problem, gains: Gains, seed: int, *, fragility: bool = True
                  ) -> tuple[list[Check], float]:
    """Analyse a problem and check every certified number.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        The gains.
    seed : int
        Seed of the sample points.
    fragility : bool, optional
        Also check the fragility numbers.

    Returns
    -------
    checks : list of Check
        One per certified number.
    seconds : float
        Time of the analysis.
    """
    rng = random.Random(seed)
    t0 = time.perf_counter()
    a = analyze(problem, gains, regions=True)
    dt = time.perf_counter() - t0
    reg = a.regions
    checks = []
    cache: dict[float, tuple[Points, tuple]] = {}

    def sample(t: float) -> tuple[Points, tuple]:
        if t not in cache:
            pts = sample_points(problem, gains, t, rng)
            cache[t] = (pts, metrics(problem, pts))
        return cache[t]

    pts0, m0 = sample(0.0)
    cd = a.certificate.decay_rate
    if math.isfinite(cd):
        checks.append(check_number(problem, pts0, m0[0], 0, f"decay ({a.method})", cd,
                                   lower=True))
    t = reg.tolerance
    pts, m = sample(t)
    if reg.decay.value is not None and math.isfinite(reg.decay.value):
        checks.append(check_number(problem, pts, m[0], 0, f"decay over box ({reg.decay.method})",
                                   reg.decay.value, lower=True))
    if reg.damping.value is not None:
        checks.append(check_number(problem, pts, m[1], 1, "damping", reg.damping.value,
                                   lower=True))
    if reg.frequency.value is not None:
        checks.append(check_number(problem, pts, m[2], 2, "|s|", reg.frequency.value,
                                   lower=False))
    for c in reg.fragility if fragility else ():
        if c.value is not None and math.isfinite(c.value):
            p, mm = sample(c.tolerance)
            checks.append(check_number(problem, p, mm[0], 0, f"fragility {c.tolerance:g}",
                                       c.value, lower=True))
    tc = reg.certified_gain_tolerance
    if tc:
        p, mm = sample(tc)
        checks.append(check_number(problem, p, mm[0], 0, "tolerance: min_decay",
                                   problem.goals.min_decay, lower=True))
    return checks, dt


def describe(problem: Problem) -> str:
    """Short description of a composed problem's tables.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    str
        Tables and their key values.
    """
    parts = []
    g = problem.goals
    if g is not None:
        parts.append("goals(" + ", ".join(f"{k}={getattr(g, k):.3g}" if isinstance(
            getattr(g, k), float) else f"{k}={getattr(g, k)}" for k in
            ("gain_tolerance", "min_damping", "max_frequency", "min_decay")
            if getattr(g, k) is not None) + ")")
    if problem.uncertainty is not None:
        parts.append("unc(" + ",".join(problem.uncertainty.uncertain) + ")")
    for lag in (problem.actuator, problem.sensor):
        if lag is not None:
            parts.append(lag.describe())
    return "; ".join(parts) or "plain"


def soundness(cases: int, seed: int, *, verbose: bool = False) -> tuple[int, int, int, float]:
    """Run the soundness check on ``cases`` random composed problems.

    Parameters
    ----------
    cases : int
        Number of problems.
    seed : int
        Seed.
    verbose : bool, optional
        Print one line per problem.

    Returns
    -------
    tuple
        ``(numbers checked, violations, robustly stable problems, total analysis seconds)``.
    """
    rng = random.Random(seed)
    n_checked = n_bad = n_stable = 0
    total = 0.0
    for i in range(cases):
        problem, gains = random_composed(rng)
        checks, dt = check_problem(problem, gains, seed + i)
        total += dt
        bad = [c for c in checks if c.violated]
        n_checked += len(checks)
        n_bad += len(bad)
        n_stable += bool(checks and checks[0].certified > 0)
        if verbose or bad:
            print(f"  case {i:3d} ({dt:5.2f} s) {describe(problem)}: {len(checks)} numbers, "
                  f"{len(bad)} violated" + "".join(
                      f"\n      VIOLATED {c.name}: certified {c.certified!r}, float margin "
                      f"{c.worst_float:.3g}, mp margin {c.worst_mp}" for c in bad))
    return n_checked, n_bad, n_stable, total


# --------------------------------------------------------------------------------------------
# Speed
# --------------------------------------------------------------------------------------------


def lag_case() -> Problem:
    """The paper's robot with an actuator lag of 20 ms, +-1 % gains and damping >= 0.1."""
    return replace(Problem.paper(), name="paper_lag_deployable",
                   goals=Goals(gain_tolerance=0.01, min_damping=0.1),
                   actuator=Lag(0.02, 0.02, "actuator"))


LAG_TOML = """name = "paper_lag_deployable"
[robot]
M = 50.0
g = 9.8
l = 1.0
J1 = 50.0
J2 = 0.3
[stiffness]
K_min = 1000.0
K_max = 10000.0
[actuator]
time_constant = 0.02
[goals]
gain_tolerance = 0.01
min_damping = 0.1
"""
"""The lag + damping + tolerance case as a problem file (:func:`lag_case`)."""


def cli_check(path: str, gains: Gains, root: str, repeats: int) -> tuple[float, float, int]:
    """Median wall and CPU time of ``synth check PATH --f1 .. --f2 .. --k ..`` with the
    ``synth`` package of ``root`` first on the path, and its exit code.

    Parameters
    ----------
    path : str
        Problem file.
    gains : Gains
        Gains to check.
    root : str
        Directory holding the ``synth`` package to run.
    repeats : int
        Timed runs.

    Returns
    -------
    tuple
        ``(wall seconds, CPU seconds of the child, exit code)``.
    """
    import resource

    cmd = [sys.executable, "-m", "synth.cli", "check", path, "--f1", repr(gains.f1),
           "--f2", repr(gains.f2), "--k", repr(gains.k)]
    env = dict(os.environ, PYTHONPATH=root)
    out, cpu, rc = [], [], 0
    for _ in range(repeats):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        rc = subprocess.run(cmd, env=env, capture_output=True, cwd=root, check=False).returncode
        out.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime)
    return statistics.median(out), statistics.median(cpu), rc


def timed(f, repeats: int) -> float:
    """Median wall time of ``f()`` over ``repeats`` calls after one warm-up, s.

    Parameters
    ----------
    f : callable
        The call.
    repeats : int
        Timed calls.

    Returns
    -------
    float
        Median, s.
    """
    f()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark.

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
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--before", default="/work/main",
                    help="checkout of the code before this work (the speed baseline)")
    args = ap.parse_args(argv)
    ok = True

    t0 = time.perf_counter()
    n, bad, stable, total = soundness(args.cases, args.seed, verbose=args.verbose)
    verdict = "PASS" if bad == 0 and args.cases >= 200 else ("FAIL" if bad else "PASS (short)")
    ok &= bad == 0
    print(f"{verdict}: soundness on {args.cases} random composed continuous problems "
          f"({stable} robustly stable): {n} certified numbers, {bad} violations "
          f"(analysis {total:.1f} s, {total / max(args.cases, 1):.2f} s per problem; "
          f"run {time.perf_counter() - t0:.1f} s)")

    lag_file = Path(tempfile.mkdtemp()) / "paper_lag_deployable.toml"
    lag_file.write_text(LAG_TOML, encoding="utf-8")
    g = PAPER_DEPLOYABLE_GAINS
    for name, path in (("paper_deployable", "problems/paper_deployable.toml"),
                       ("paper + 20 ms actuator lag, +-1 %, damping >= 0.1", str(lag_file))):
        tc, cc, rc = cli_check(path, g, os.getcwd(), args.repeats)
        tb, cb, rb = cli_check(path, g, args.before, args.repeats)
        good = min(tc, cc) <= 2.0 and rc in (0, 1)
        ok &= good
        before = (f"{1e3 * tb:.0f} ms wall, {1e3 * cb:.0f} ms CPU (exit {rb})" if rb in (0, 1)
                  else f"refused (exit {rb}) in {1e3 * tb:.0f} ms")
        print(f"{'PASS' if good else 'FAIL'}: synth check {name}: {1e3 * tc:.0f} ms wall, "
              f"{1e3 * cc:.0f} ms CPU, exit {rc} (target <= 2000 ms, start-up included; CPU "
              f"time counts on a loaded machine); before: {before}"
              + (f"; ratio {tc / tb:.2f} wall, {cc / cb:.2f} CPU" if rb in (0, 1) else ""))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
