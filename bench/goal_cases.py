"""Random goal and box problems, and the global baselines they are judged against (issue 16).

Shared by ``bench/bench_goal_search.py`` and the tests. The baselines are scipy's
``differential_evolution`` over ``(log f1, log f2, log k)`` with a Nelder-Mead polish, on a
sampled objective (worst case over the gain-box corners and a geometric stiffness grid, the
pole-region goals as penalties), then judged by synth's own exact certificates
(:func:`synth.analysis.goals.goal_analysis`), exactly like synth's answers.
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import differential_evolution, minimize

from synth.analysis.decay import nominal_optimum
from synth.analysis.goals import goal_analysis, mgl_range
from synth.analysis.pole_regions import mgl_robots, roots_on_grid
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.problem import Problem
from synth.problem.goals import Goals

__all__ = [
    "BaselineAnswer",
    "GoalCase",
    "baseline_goal",
    "baseline_search",
    "random_goal_case",
    "random_robot",
    "sampled_values",
]


def random_robot(rng: random.Random) -> Robot:
    """A random humanoid: M in [20, 120] kg (a few planetary g's), l in [0.5, 1.3] m,
    ``J1 = M l^2 U(0.6, 1.4)``, J2 log-uniform in [0.02, 2] kg m^2.

    Parameters
    ----------
    rng : random.Random
        Source of randomness.

    Returns
    -------
    Robot
        The robot.
    """
    M = rng.uniform(20.0, 120.0)
    g = rng.choice((9.81, 9.81, 9.81, 9.81, 1.62, 3.71))
    l = rng.uniform(0.5, 1.3)
    return Robot(M=M, g=g, l=l, J1=M * l * l * rng.uniform(0.6, 1.4),
                 J2=math.exp(rng.uniform(math.log(0.02), math.log(2.0))))


def random_interval(rng: random.Random, robot: Robot) -> StiffnessInterval:
    """``K_min/Mgl``: a quarter near-degenerate (1.001-1.02), else log-uniform in [1.05, 31];
    ``K_max/K_min`` log-uniform in [1, 1000].

    Parameters
    ----------
    rng : random.Random
        Source of randomness.
    robot : Robot
        The robot.

    Returns
    -------
    StiffnessInterval
        The interval.
    """
    if rng.random() < 0.25:
        lo = robot.Mgl * (1.0 + rng.uniform(0.001, 0.02))
    else:
        lo = robot.Mgl * math.exp(rng.uniform(math.log(1.05), math.log(31.0)))
    hi = lo * math.exp(rng.uniform(0.0, math.log(1000.0)))
    return StiffnessInterval(lo, hi)


@dataclass(frozen=True, slots=True)
class GoalCase:
    """One random goal problem.

    Parameters
    ----------
    name : str
        Label.
    kind : str
        Which goals it states (``"tol"``, ``"tol+damp"``, ``"damp"``, ``"freq"``,
        ``"tol+freq"``, ``"tolerance"``, ``"tolerance+damp"``).
    problem : Problem
        The problem.
    """

    name: str
    kind: str
    problem: Problem


KINDS = ("tol", "tol+damp", "damp", "freq", "tol+freq", "tol+damp+floor", "tolerance",
         "tolerance+damp")


def random_goal_case(rng: random.Random, index: int) -> GoalCase:
    """A random robot and interval with random goals of a random kind.

    Gain tolerance log-uniform in [0.001, 0.05]; damping in [0.1, 0.5]; a largest |s| of
    ``w(K_max) U(1.2, 6)``; objective "tolerance" with ``min_decay = w(K_min) U(0.05, 0.5)``;
    a decay floor ``w(K_min) U(0.05, 0.3)``.

    Parameters
    ----------
    rng : random.Random
        Source of randomness.
    index : int
        Case number (for the name).

    Returns
    -------
    GoalCase
        The case.
    """
    robot = random_robot(rng)
    iv = random_interval(rng, robot)
    kind = KINDS[index % len(KINDS)]
    w_lo, w_hi = robot.foot_mode(iv.K_min), robot.foot_mode(iv.K_max)
    tol = math.exp(rng.uniform(math.log(0.001), math.log(0.05)))
    damp = rng.uniform(0.1, 0.5)
    goals: dict = {}
    if kind.startswith("tolerance"):
        goals = {"objective": "tolerance", "min_decay": w_lo * rng.uniform(0.05, 0.5)}
        if "damp" in kind:
            goals["min_damping"] = damp
    else:
        if "tol" in kind:
            goals["gain_tolerance"] = tol
        if "damp" in kind:
            goals["min_damping"] = damp
        if "freq" in kind:
            goals["max_frequency"] = w_hi * rng.uniform(1.2, 6.0)
        if "floor" in kind:
            goals["min_decay"] = w_lo * rng.uniform(0.05, 0.3)
    problem = Problem(robot, iv, goals=Goals(**goals), name=f"g{index:03d}")
    return GoalCase(f"g{index:03d}", kind, problem)


# --------------------------------------------------------------------------------------------
# Sampled objective and the baseline
# --------------------------------------------------------------------------------------------


def _corners(t: float) -> list[tuple[int, int, int]]:
    if t <= 0:
        return [(0, 0, 0)]
    return [(a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]


def sampled_values(problem: Problem, g: np.ndarray, t: float, K: np.ndarray,
                   robots: list[Robot]) -> tuple[float, float, float]:
    """Worst sampled decay rate, damping and largest |s| over the box corners and ``K``.

    Parameters
    ----------
    problem : Problem
        The problem.
    g : numpy.ndarray
        ``(f1, f2, k)``.
    t : float
        Gain tolerance of the corners.
    K : numpy.ndarray
        Stiffness samples.
    robots : list of Robot
        Robots of the Mgl range.

    Returns
    -------
    tuple of float
        ``(decay, damping, frequency)``.
    """
    f1, f2, k = g
    pts = [Gains(f1 * (1 + a * t), f2 * (1 + b * t), k * (1 + c * t)) for a, b, c in _corners(t)]
    r = np.concatenate([roots_on_grid(rb, pts, K) for rb in robots])
    mod = np.abs(r)
    damping = float(np.min(np.where(mod > 0, -r.real / np.where(mod > 0, mod, 1.0), 0.0)))
    return float(np.min(-r.real)), damping, float(np.max(mod))


def _box(problem: Problem) -> list[tuple[float, float]]:
    iv = problem.interval
    Ks = np.geomspace(iv.K_min, iv.K_max, 9) if not iv.nominal else np.array([iv.K_min])
    logs = np.log([nominal_optimum(problem.robot, float(K)).as_tuple() for K in Ks])
    m = math.log(30.0)
    return [(float(lo - m), float(hi + m)) for lo, hi in zip(logs.min(axis=0), logs.max(axis=0),
                                                             strict=True)]


@dataclass(frozen=True, slots=True)
class BaselineAnswer:
    """The baseline's certified answer on one problem.

    Parameters
    ----------
    gains : Gains or None
        Its best certified-feasible gains (None: none found).
    holds : bool
        Whether synth's certificates prove every goal for ``gains``.
    value : float
        Certified objective (decay rate, 1/s, or gain tolerance) of ``gains``; NaN if none.
    decay : float
        Certified worst-case decay rate of ``gains`` over the box, 1/s (NaN if none).
    best : dict
        For an infeasible case: per failing goal, the best certified value the baseline
        reached with the other goals held.
    time : float
        Wall time, s.
    """

    gains: Gains | None
    holds: bool
    value: float
    decay: float
    best: dict
    time: float


def baseline_search(problem: Problem, objective: str, *, n_K: int = 32, popsize: int = 8,
                    maxiter: int = 50, seed: int = 1, margin: float = 1e-3) -> Gains:
    """Differential evolution + Nelder-Mead on the sampled objective.

    Parameters
    ----------
    problem : Problem
        A problem with goals.
    objective : str
        ``"decay"`` (maximise the worst decay with the goals as penalties), ``"tolerance"``
        (the largest t keeping the goals, by bisection), ``"damping"`` (maximise the worst
        damping with the other goals held) or ``"frequency"`` (minimise the largest |s|).
    n_K : int, optional
        Stiffness samples (geometric, ends included).
    popsize, maxiter : int, optional
        DE budget.
    seed : int, optional
        DE seed.
    margin : float, optional
        Relative margin on the sampled goals.

    Returns
    -------
    Gains
        The best gains found.
    """
    goals, iv = problem.goals, problem.interval
    K = np.geomspace(iv.K_min, iv.K_max, n_K) if not iv.nominal else np.array([iv.K_min])
    robots = mgl_robots(problem.robot, mgl_range(problem))
    w0 = min(rb.foot_mode(iv.K_min) for rb in robots)
    zeta = goals.min_damping
    omega = goals.max_frequency
    floor = goals.min_decay

    def penalties(d: float, z: float, w: float, skip: str = "") -> float:
        p = 0.0
        if zeta is not None and skip != "damping":
            p += max(0.0, zeta * (1 + margin) - z) * 10.0
        if omega is not None and skip != "frequency":
            p += max(0.0, w / (omega * (1 - margin)) - 1.0) * 10.0
        if floor is not None and skip != "decay":
            p += max(0.0, floor * (1 + margin) - d) / w0 * 10.0
        return p

    def largest_t(g: np.ndarray) -> float:
        lo, hi = 0.0, 0.5
        d, z, w = sampled_values(problem, g, 0.0, K, robots)
        if d <= 0 or penalties(d, z, w) > 0:
            return -penalties(d, z, w) - max(0.0, -d) / w0
        for _ in range(8):
            mid = 0.5 * (lo + hi) if lo > 0 else hi / 16.0
            d, z, w = sampled_values(problem, g, mid, K, robots)
            if d > 0 and penalties(d, z, w) == 0.0:
                lo = mid
            else:
                hi = mid
        return lo

    t = goals.tolerance

    def f(x: np.ndarray) -> float:
        g = np.exp(x)
        if objective == "tolerance":
            return -largest_t(g)
        d, z, w = sampled_values(problem, g, t, K, robots)
        if objective == "decay":
            return -(d / w0 - penalties(d, z, w))
        if objective == "damping":
            stable = min(0.0, d) / w0 * 10.0
            return -(z + stable - penalties(d, z, w, skip="damping"))
        # frequency: minimise the largest |s|, stable
        stable = min(0.0, d) / w0 * 10.0
        return -(-w / (omega or 1.0) + stable - penalties(d, z, w, skip="frequency"))

    res = differential_evolution(f, _box(problem), popsize=popsize, maxiter=maxiter, seed=seed,
                                 tol=1e-10, polish=False, init="sobol")
    nm = minimize(f, res.x, method="Nelder-Mead",
                  options={"xatol": 1e-10, "fatol": 1e-12, "maxfev": 300})
    x = nm.x if nm.fun <= res.fun else res.x
    return Gains(*(float(v) for v in np.exp(x)))


def _score(problem: Problem, gains: Gains) -> tuple[bool, float, float, object]:
    a = goal_analysis(problem, gains, fragility=False)
    goals = problem.goals
    d = a.decay.value
    decay = -math.inf if d is None else d
    value = (a.certified_gain_tolerance or 0.0) if goals.objective == "tolerance" else decay
    return a.holds, value, decay, a


def baseline_goal(problem: Problem, *, budget: str = "full") -> BaselineAnswer:
    """The baseline's certified answer: the best certified-feasible gains over a few margins,
    and for an infeasible case the best certified value of each failing goal.

    Parameters
    ----------
    problem : Problem
        A problem with goals.
    budget : str, optional
        ``"full"`` (popsize 8, 50 generations) or ``"quick"`` (5, 20).

    Returns
    -------
    BaselineAnswer
        The answer.
    """
    t0 = time.perf_counter()
    popsize, maxiter = (8, 50) if budget == "full" else (5, 20)
    goals = problem.goals
    best = None
    last = None
    for margin in (1e-3, 1e-2):
        g = baseline_search(problem, goals.objective, popsize=popsize, maxiter=maxiter,
                            margin=margin)
        holds, value, decay, a = _score(problem, g)
        last = (g, a)
        if holds and (best is None or value > best[1]):
            best = (g, value, decay)
        if holds:
            break
    if best is not None:
        return BaselineAnswer(best[0], True, best[1], best[2], {}, time.perf_counter() - t0)
    # infeasible for the baseline: the best value of each failing goal, the others held
    achieved: dict = {}
    failing = [c.name for c in last[1].failures] if last is not None else []
    for name in failing:
        if name == "min_damping":
            g = baseline_search(problem, "damping", popsize=popsize, maxiter=maxiter)
            a = goal_analysis(problem, g, fragility=False)
            achieved[name] = a.damping.value if a.decay.value is not None and \
                a.decay.value > 0 else None
        elif name == "max_frequency":
            g = baseline_search(problem, "frequency", popsize=popsize, maxiter=maxiter)
            a = goal_analysis(problem, g, fragility=False)
            achieved[name] = a.frequency.value if a.decay.value is not None and \
                a.decay.value > 0 else None
        elif name in ("min_decay", "robust_stability"):
            relaxed = replace(problem, goals=replace(goals, min_decay=None, objective="decay"))
            g = baseline_search(relaxed, "decay", popsize=popsize, maxiter=maxiter)
            a = goal_analysis(relaxed, g, fragility=False)
            achieved[name] = a.decay.value
    return BaselineAnswer(None, False, math.nan, math.nan, achieved, time.perf_counter() - t0)
