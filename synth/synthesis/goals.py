"""Synthesis with design goals: the goal NLP, an exchange loop over scenarios, exact goals, and
an answer when the goals cannot be met.

Registered in :mod:`synth.synthesis.methods` for problems with a ``[goals]`` table.

**Starts that respect the goals.** The reference design is the problem's decay-rate design
without goals (:func:`synth.synthesis.interval.interval_search`, robustly stable by its
certificate); with ``min_damping`` a damping-feasible family of closed forms is added (at one
stiffness K, ``(s^2 + 2 zeta w s + w^2)^2`` with ``w = w(K)`` is reachable by the gains, since
``c1 = c3 w^2``: its roots have damping ``zeta`` exactly); then the closed-form single-K optima.

**Search.** Each start solves :class:`~synth.formulations.goal_nlp.GoalNLP` on the 8 gain-box
corners (or the nominal gains) at both ends of the interval (and every corner of a lag
interval or an Mgl range); the worst sampled point of the box and interval (corners, centre
and random interior gains on a stiffness grid) is added as a scenario while it falls short of
the solver's values (an exchange). The gain variables stay within a factor 1000 of the
reference design's, which keeps the NLP away from the edges of the gain space. Candidates are
ranked by a sampled check and the best judged by the exact certificates
(:func:`synth.analysis.goals.goal_analysis`). The NLP's goals carry a margin (1e-6 relative,
then 1e-4, then 1e-2) so that the exact certificate of the rounded solution meets them; a
candidate that misses a pole-region goal narrowly is solved again from its own gains with the
margin raised past the miss.

**Escalation.** When no candidate holds: more starts and iterations, then a global phase (a
differential evolution of the sampled objective with the goals as penalties), whose best gains
start the NLP again and are judged themselves.

**When the goals cannot be met** the method raises :class:`~synth.errors.GoalsNotMetError`
(``synth run`` exits 1) with, for each failing goal, the best certified value reached with the
other goals held (that goal maximised by the NLP, the others kept) and the certified decay rate
there. It never reports gains that are not robustly stable while stabilising gains exist.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from synth.analysis.analyze import analyze
from synth.analysis.decay import gains_for_coefficients, nominal_optimum
from synth.analysis.goals import (
    GoalAnalysis,
    goal_analysis,
    goal_checks,
    mgl_range,
)
from synth.analysis.pole_regions import mgl_robots, roots_on_grid
from synth.errors import CertificateError, GoalsNotMetError, ParameterError, SolverError
from synth.formulations.goal_nlp import (
    GoalNLPSolution,
    Scenario,
    corner_scenarios,
    goal_nlp,
)
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot
from synth.problem import Problem
from synth.problem.goals import Goals
from synth.problem.honour import refuse_unhonoured
from synth.status import CONVERGED, USABLE, SolverStats, SolverStatus
from synth.synthesis.global_search import gains_from_log, log_gain_box
from synth.synthesis.result import SynthesisResult

__all__ = ["DEFAULT_TIME_LIMIT", "METHOD", "TABLES", "Achievable", "GoalCandidate", "GoalSearch",
           "goal_candidates", "goal_search", "synthesize_goals"]

METHOD = "goal-nlp-exchange"
"""Name of the method, as reported in ``result.method``."""

TABLES: frozenset[str] = frozenset({"goals", "foot", "uncertainty", "actuator", "sensor"})
"""Optional problem tables this method honours (``[foot]`` concerns validation only).
``[uncertainty]`` is honoured for boxes in M, g and l (Mgl is one more multi-affine coordinate;
boxes with uncertain J1 or J2 are refused); ``[actuator]`` and ``[sensor]`` add their lag to
the loop (judged by :func:`synth.analyze`'s certificates, which refuse what they do not model);
``[implementation]`` is refused: the goal certificates are for the continuous-time loop."""

_MARGINS = (1e-6, 1e-4, 1e-2)
_INTERIOR = 24
_GRID = 97
_ROUNDS = 6
_TRIES = 3  # starts tried before giving up on a stage when none gets near
_ENOUGH = 2  # starts that reach a converged, sampled-feasible design before the rest are skipped
_MAX_ITER = 200
_GAIN_BOX = 1e3
_POLISH_K = 32
_POLISH_MARGIN = 1e-4
_POLISH_EVALUATIONS = 120
_GLOBAL_POP = 8
_GLOBAL_GEN = 40
_GLOBAL_K = 24
_LAG_SAMPLES = 3
_NEAR = 0.02  # sampled shortfall beyond which an NLP answer is not judged exactly in the search
_COARSE_RTOL = 3e-3  # certificates of the best-achievable report: looser, quicker, still proven
_COARSE_BRACKET = 2e-2
_REPORT_SHARE = 0.4  # share of the time limit kept for the best-achievable report

DEFAULT_TIME_LIMIT = 8.0
"""Default time budget of :func:`goal_search`, CPU seconds of this process (see its
``time_limit``)."""


class _Clock:
    """The time budget of one search (shared by its inner searches) and the exact
    certificates it has computed (reused across stages: the same gains are judged once).

    Time is this process's CPU time: on an idle machine the wall time, and the same search,
    hence the same answer, on a machine loaded by other work."""

    __slots__ = ("cache", "cost", "hit", "limit", "start")

    def __init__(self, limit: float | None) -> None:
        self.start = time.process_time()
        self.limit = limit
        self.hit = False
        self.cache: dict = {}
        self.cost = 0.0  # the longest exact judgement so far, s

    def affords(self, seconds: float) -> bool:
        """Whether ``seconds`` more fit in the budget (remembered like :meth:`out`)."""
        if self.limit is None or self.elapsed() + seconds <= self.limit:
            return True
        self.hit = True
        return False

    def elapsed(self) -> float:
        return time.process_time() - self.start

    def out(self, reserve: float = 0.0) -> bool:
        """Whether the budget (less ``reserve`` of it) is spent; a True answer means some work
        is skipped, and is remembered (the failure message says so)."""
        if self.limit is None or self.elapsed() < self.limit * (1.0 - reserve):
            return False
        self.hit = True
        return True


# --------------------------------------------------------------------------------------------
# What the problem asks, in the search's terms
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Spec:
    problem: Problem
    goals: Goals
    robots: tuple[Robot, ...]
    mgls: tuple[float | None, ...]
    loops: tuple[tuple[Loop, float | None, tuple[tuple[str, float], ...]], ...]
    lag_corners: tuple[tuple[tuple[str, float], ...], ...]
    model: Any
    quartic: bool
    reference: Gains | None = None
    reference_rate: float = math.nan
    extra: dict = field(default_factory=dict)
    clock: _Clock = field(default_factory=lambda: _Clock(None))

    @property
    def tolerance_objective(self) -> bool:
        return self.goals.objective == "tolerance"


def _spec(problem: Problem, clock: _Clock) -> _Spec:
    goals = problem.goals
    robots = tuple(mgl_robots(problem.robot, mgl_range(problem)))
    mgls: tuple[float | None, ...] = (None,) if len(robots) == 1 else tuple(
        rb.Mgl for rb in robots)
    loop = problem.loop
    ranges = problem.lag_ranges
    fixed = {n: v for n, v in loop.values if n in ("ta", "ts")}
    if ranges:
        grids = {n: np.linspace(lo, hi, _LAG_SAMPLES) for n, (lo, hi) in ranges.items()}
        import itertools

        lag_grid = [dict(zip(grids, c, strict=True)) for c in itertools.product(
            *grids.values())]
        corners = [dict(zip(ranges, c, strict=True)) for c in itertools.product(
            *ranges.values())]
    else:
        lag_grid, corners = [{}], [{}]

    def lag_tuple(d: dict) -> tuple[tuple[str, float], ...]:
        full = {**fixed, **d}
        return tuple((n, float(full[n])) for n in loop.model.coordinates if n in full)

    loops = []
    for rb, m in zip(robots, mgls, strict=True):
        for lv in lag_grid:
            lt = lag_tuple(lv)
            d = dict(lt)
            loops.append((Loop.compliant_sole(rb, actuator=d.get("ta"), sensor=d.get("ts")),
                          m, lt))
    return _Spec(problem=problem, goals=goals, robots=robots, mgls=mgls, loops=tuple(loops),
                 lag_corners=tuple(lag_tuple(c) for c in corners), model=loop.model,
                 quartic=loop.quartic, clock=clock)


def _roots(spec: _Spec, gains_list: list[Gains], K: np.ndarray) -> np.ndarray:
    """Roots of every sampling loop for every gain set and stiffness: (L, G, nK, n)."""
    out = []
    for lp, _, _ in spec.loops:
        if lp.quartic:
            r = roots_on_grid(lp.robot, gains_list, K).reshape(len(gains_list), len(K), 4)
        else:
            r = np.stack([lp.roots(g, K) for g in gains_list])
        out.append(r)
    return np.stack(out)


def _grid(problem: Problem, n: int) -> np.ndarray:
    iv = problem.interval
    if iv.nominal:
        return np.array([iv.K_min])
    K = np.geomspace(iv.K_min, iv.K_max, n)
    K[0], K[-1] = iv.K_min, iv.K_max
    return K


# --------------------------------------------------------------------------------------------
# Candidates
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class GoalCandidate:
    """A solved, exactly analysed candidate of the goal synthesis.

    Parameters
    ----------
    solution : GoalNLPSolution
        The NLP's final solve (or the polish's or global phase's gains with the status of the
        solve they came from).
    analysis : GoalAnalysis
        Exact certificates of ``solution.gains``.
    scenarios : tuple of Scenario
        Scenarios of the final NLP.
    solves : int
        IPOPT solves.
    iterations : int
        IPOPT iterations.
    """

    solution: GoalNLPSolution
    analysis: GoalAnalysis
    scenarios: tuple[Scenario, ...]
    solves: int
    iterations: int

    def score(self, objective: str) -> float:
        """The certified objective (decay rate, or gain tolerance).

        Parameters
        ----------
        objective : str
            ``"decay"`` or ``"tolerance"``.

        Returns
        -------
        float
            The certified value; ``-inf`` if nothing is certified.
        """
        if objective == "tolerance":
            return self.analysis.certified_gain_tolerance or 0.0
        d = self.analysis.decay.value
        return -math.inf if d is None else d


@dataclass(frozen=True, slots=True)
class _Solved:
    """An NLP answer before exact judging."""

    solution: GoalNLPSolution
    scenarios: tuple[Scenario, ...]
    ok: bool  # sampled-feasible
    score: float  # sampled objective
    solves: int
    iterations: int


def _worst(spec: _Spec, gains: Gains, t: float, rng: np.random.Generator,
           n_K: int = _GRID) -> dict:
    """Worst sampled scenario per quantity: ``{name: (value, Scenario)}``."""
    iv = spec.problem.interval
    es = [(0.0, 0.0, 0.0)]
    if t > 0:
        es += [(s1, s2, s3) for s1 in (-1.0, 1.0) for s2 in (-1.0, 1.0) for s3 in (-1.0, 1.0)]
        es += [tuple(v) for v in rng.uniform(-1.0, 1.0, size=(_INTERIOR, 3))]
    K = _grid(spec.problem, n_K)
    pts = [Gains(gains.f1 * (1 + e[0] * t), gains.f2 * (1 + e[1] * t), gains.k * (1 + e[2] * t))
           for e in es]
    r = _roots(spec, pts, K)  # (L, G, nK, n)
    decay = np.min(-r.real, axis=-1)
    mod = np.abs(r)
    damping = np.min(np.where(mod > 0, -r.real / np.where(mod > 0, mod, 1.0), 0.0), axis=-1)
    freq = np.max(mod, axis=-1)
    width = iv.K_max - iv.K_min
    out = {}
    for name, arr, pick in (("decay", decay, np.argmin), ("damping", damping, np.argmin),
                            ("frequency", freq, np.argmax)):
        li, gi, ki = np.unravel_index(pick(arr), arr.shape)
        tau = 0.0 if iv.nominal else float((K[ki] - iv.K_min) / width)
        _, m, lags = spec.loops[li]
        out[name] = (float(arr[li, gi, ki]),
                     Scenario(min(max(tau, 0.0), 1.0), tuple(es[gi]), m,
                              lags if not spec.quartic else ()))
    return out


def _sampled_ok(spec: _Spec, w: dict, *, margin: float = 0.0,
                goals: Goals | None = None) -> bool:
    goals = goals or spec.goals
    ok = w["decay"][0] > 0
    if goals.min_damping is not None:
        ok = ok and w["damping"][0] >= goals.min_damping * (1 + margin)
    if goals.max_frequency is not None:
        ok = ok and w["frequency"][0] <= goals.max_frequency * (1 - margin)
    if goals.min_decay is not None:
        ok = ok and w["decay"][0] >= goals.min_decay * (1 + margin)
    return ok


def _sampled_miss(goals: Goals, w: dict) -> float | None:
    """Largest relative shortfall of the sampled worst values from the pole-region goals and
    the decay floor (0: none); None if the sample is not even stable. The exact worst case is
    never better than a sampled point, so a large shortfall cannot be certified away."""
    if not w["decay"][0] > 0:
        return None
    miss = 0.0
    if goals.min_damping is not None:
        miss = max(miss, (goals.min_damping - w["damping"][0]) / goals.min_damping)
    if goals.max_frequency is not None:
        miss = max(miss, (w["frequency"][0] - goals.max_frequency) / goals.max_frequency)
    if goals.min_decay is not None:
        miss = max(miss, (goals.min_decay - w["decay"][0]) / goals.min_decay)
    return miss


def _solve_start(spec: _Spec, start: Gains, margin: float, rng: np.random.Generator,
                 counter: list[int], *, max_iter: int | None = None,
                 objective: str | None = None, goals: Goals | None = None,
                 decay_floor: float | None = None) -> tuple[GoalNLPSolution,
                                                            tuple[Scenario, ...]] | None:
    """The goal NLP and its sampled exchange from one start (``objective`` overrides the
    problem's: ``"damping"`` / ``"frequency"`` for the best-achievable report)."""
    problem = spec.problem
    goals = goals or spec.goals
    iv, b, opts = problem.interval, problem.bounds, problem.solver
    objective = objective or goals.objective
    tolerance_objective = objective == "tolerance"
    t_fixed = goals.tolerance * (1 + margin)
    box = tolerance_objective or t_fixed > 0
    taus = (0.0,) if iv.nominal else (0.0, 1.0)
    scenarios = corner_scenarios(taus, box, spec.mgls,
                                 spec.lag_corners if not spec.quartic else ((),))
    zeta = None if goals.min_damping is None else min(goals.min_damping * (1 + margin), 0.999)
    omega = None if goals.max_frequency is None else goals.max_frequency * (1 - margin)
    decay = None
    if tolerance_objective:
        decay = goals.min_decay * (1 + margin)
    elif objective in ("damping", "frequency"):
        decay = decay_floor
    start_rate = _sampled_worst_decay(spec, start)
    a = start_rate - 0.05 * abs(start_rate) if not tolerance_objective else decay
    t = t_fixed if not tolerance_objective else 0.005
    if tolerance_objective and start_rate < decay:
        t = 0.0  # the start misses the floor: grow the box from nothing
    gains = start
    best = None
    cap = min(max_iter or opts.max_iter, max_iter or _MAX_ITER)
    for round_ in range(_ROUNDS):
        if round_ > 0 and spec.clock.out():
            break
        padded = _padded(scenarios)
        nlp = goal_nlp(len(padded), model=spec.model, max_iter=cap, tol=opts.tol)
        x0 = nlp.start(problem.robot, iv, padded, gains, a, t)
        sol = nlp.solve(problem.robot, iv, padded, x0, objective=objective,
                        decay=decay, tolerance=t_fixed, min_damping=zeta, max_frequency=omega,
                        f1_range=(b.f1_min, b.f1_max), f2_range=(b.f2_min, b.f2_max),
                        k_range=(b.k_min, b.k_max),
                        gain_box=None if spec.reference is None else (spec.reference,
                                                                      _GAIN_BOX))
        counter[0] += 1
        counter[1] += max(sol.iterations, 0)
        if sol.status not in USABLE:
            break
        sol = replace(sol, gains=b.clip(sol.gains))
        best = (sol, scenarios)
        t_sol = sol.tolerance
        worst = _worst(spec, sol.gains, t_sol, rng)
        slack = 1e-9 * max(1.0, abs(sol.decay_rate))
        new = []
        if worst["decay"][0] < sol.decay_rate - slack:
            new.append(worst["decay"][1])
        target_zeta = sol.damping if objective == "damping" else goals.min_damping
        if target_zeta is not None and worst["damping"][0] < target_zeta * (1 - 1e-9):
            new.append(worst["damping"][1])
        target_omega = sol.frequency if objective == "frequency" else goals.max_frequency
        if target_omega is not None and worst["frequency"][0] > target_omega * (1 + 1e-9):
            new.append(worst["frequency"][1])
        new = [s for s in new if s not in scenarios]
        if not new:
            break
        scenarios = (*scenarios, *new)
        gains, a, t = sol.gains, sol.decay_rate, t_sol
    if best is not None:
        spec.extra.setdefault("pool", []).append(best[0].gains)
    return best


def _padded(scenarios: tuple[Scenario, ...]) -> tuple[Scenario, ...]:
    """Scenarios padded (repeating the last) to a multiple of 8 beyond the first 16, so that
    a handful of NLP sizes serve every exchange (building a solver costs a solve's time)."""
    n = len(scenarios)
    if n <= 16:
        return scenarios
    m = 16 + 8 * math.ceil((n - 16) / 8)
    return scenarios + (scenarios[-1],) * (m - n)


def _floor(spec: _Spec, margin: float) -> float:
    """The decay rate a feasibility phase keeps: the floor, or a small positive rate."""
    goals = spec.goals
    if goals.min_decay is not None:
        return goals.min_decay * (1 + margin)
    return 1e-3 * min(rb.foot_mode(spec.problem.interval.K_min) for rb in spec.robots)


def _probe(spec: _Spec, goal: str, res: tuple[GoalNLPSolution, tuple[Scenario, ...]] | None
           ) -> None:
    """Remember a feasibility phase's level (the NLP's best damping or |s| from one start)."""
    if res is None or res[0].status not in CONVERGED:
        return
    level = res[0].damping if goal == "min_damping" else res[0].frequency
    if math.isfinite(level):
        spec.extra.setdefault(goal, []).append((level, res[0].gains))


def _reachable(spec: _Spec) -> bool | None:
    """Whether the feasibility phases reached every pole-region goal from some start (None:
    no phase ran)."""
    goals = spec.goals
    verdicts = []
    for goal, req in (("min_damping", goals.min_damping), ("max_frequency",
                                                           goals.max_frequency)):
        probes = spec.extra.get(goal)
        if req is None or not probes:
            continue
        best = max(p[0] for p in probes) if goal == "min_damping" else min(p[0] for p in probes)
        verdicts.append(best >= req if goal == "min_damping" else best <= req)
    return None if not verdicts else all(verdicts)


def _two_phase(spec: _Spec, start: Gains, margin: float, rng: np.random.Generator,
               counter: list[int], *, max_iter: int | None = None
               ) -> tuple[GoalNLPSolution, tuple[Scenario, ...]] | None:
    """A start made to respect the goals first. Phase 1 is always feasible: it maximises the
    damping level (or minimises the |s| level) at the nominal gains, the decay rate kept
    above the floor; when that reaches the goal, phase 2 solves the problem's own NLP from
    there (a gain box then grows from a design that already meets the pole-region goals, and
    with objective "tolerance" the fixed decay rate is reachable)."""
    goals = spec.goals
    nominal = replace(goals, gain_tolerance=None, objective="decay", min_decay=None)
    floor = _floor(spec, margin)
    if goals.min_damping is not None:
        first = _solve_start(spec, start, margin, rng, counter, max_iter=max_iter,
                             objective="damping", goals=replace(nominal, min_damping=None),
                             decay_floor=floor)
        _probe(spec, "min_damping", first)
        if first is None or first[0].status not in CONVERGED or not (
                first[0].damping >= goals.min_damping * (1 + margin)):
            return None
    elif goals.max_frequency is not None:
        first = _solve_start(spec, start, margin, rng, counter, max_iter=max_iter,
                             objective="frequency", goals=replace(nominal, max_frequency=None),
                             decay_floor=floor)
        _probe(spec, "max_frequency", first)
        if first is None or first[0].status not in CONVERGED or not (
                first[0].frequency <= goals.max_frequency * (1 - margin)):
            return None
    else:
        first = _solve_start(spec, start, margin, rng, counter, max_iter=max_iter,
                             goals=nominal)
        if first is None or first[0].status not in CONVERGED or first[0].decay_rate < floor:
            return None
    return _solve_start(spec, first[0].gains, margin, rng, counter, max_iter=max_iter)


def _sampled_worst_decay(spec: _Spec, gains: Gains) -> float:
    K = _grid(spec.problem, 33)
    r = _roots(spec, [gains], K)
    return float(np.min(-r.real))


def _sampled_score(spec: _Spec, sol: GoalNLPSolution, rng: np.random.Generator
                   ) -> tuple[bool, float]:
    goals = spec.goals
    t = sol.tolerance if goals.objective == "tolerance" else goals.tolerance
    w = _worst(spec, sol.gains, t, rng)
    return _sampled_ok(spec, w), (t if goals.objective == "tolerance" else w["decay"][0])


# --------------------------------------------------------------------------------------------
# Exact judging
# --------------------------------------------------------------------------------------------


def _judge(spec: _Spec, gains: Gains, goals: Goals | None = None, *,
           coarse: bool = False) -> GoalAnalysis | None:
    """The exact certificates (fragility off) of ``gains`` for ``goals`` (default: the
    problem's); None if they cannot be computed for these gains.

    The certificates are computed once per gains and gain tolerance (the goals' verdicts are
    judged again for other goals). ``coarse``: bisections to 0.3 % only (the best-achievable
    report's hopeless candidates); a full certificate serves a coarse request."""
    problem = spec.problem if goals is None else replace(spec.problem, goals=goals)
    goals = problem.goals
    own = goals.objective == "tolerance"  # the certified tolerance depends on the goals
    base = (gains.as_tuple(), goals if own else goals.tolerance)
    cache = spec.clock.cache
    for key in ((*base, False), (*base, True)) if coarse else ((*base, False),):
        hit = cache.get(key)
        if hit is not None:
            was, a = hit
            if was == goals:
                return a
            return replace(a, goals=tuple(goal_checks(goals, a.decay, a.damping, a.frequency,
                                                      None, tolerance_method="")))
    precision = {"rtol": _COARSE_RTOL, "bracket": _COARSE_BRACKET} if coarse else {}
    t0 = time.process_time()
    try:
        a = goal_analysis(problem, gains, fragility=False, **precision)
    except (CertificateError, ZeroDivisionError, OverflowError):
        return None
    finally:
        spec.clock.cost = max(spec.clock.cost, time.process_time() - t0)
    cache[(*base, coarse)] = (goals, a)
    return a


# --------------------------------------------------------------------------------------------
# Starts
# --------------------------------------------------------------------------------------------


def damped_closed_form(robot: Robot, K: float, zeta: float) -> Gains:
    """Gains placing the closed loop at stiffness K at ``(s^2 + 2 zeta w s + w^2)^2``,
    ``w = w(K)``: every root has damping ratio ``zeta`` and decay ``zeta w``.

    Reachable for every zeta: Eq. 31 fixes ``c1 = c3 w^2`` for all gains, and this polynomial
    has ``c3 = 4 zeta w``, ``c1 = 4 zeta w^3``.

    Parameters
    ----------
    robot : Robot
        Robot parameters (the paper's loop).
    K : float
        Stiffness, N m/rad; must exceed Mgl.
    zeta : float
        Damping ratio in (0, 1].

    Returns
    -------
    Gains
        The gains.
    """
    w = robot.foot_mode(K)
    return gains_for_coefficients(robot, K, c3=4.0 * zeta * w,
                                  c2=(2.0 + 4.0 * zeta * zeta) * w * w, c0=w**4)


def _reference(problem: Problem, spec: _Spec) -> tuple[Gains | None, float, SolverStatus]:
    """The decay-rate design of the problem without goals (the heaviest robot of an Mgl box),
    its search rate and the status of the solve that produced it."""
    from synth.synthesis.interval import interval_search

    base = replace(problem, goals=None, uncertainty=None, robot=spec.robots[-1])
    try:
        found = interval_search(base, strict=False)
    except (SolverError, ParameterError):
        return None, math.nan, SolverStatus.FAILED
    return found.gains, found.decay_rate, found.candidate.solution.status


def _starts(spec: _Spec) -> list[Gains]:
    problem, goals = spec.problem, spec.goals
    robot = spec.robots[-1]
    iv = problem.interval
    rho = iv.K_max / iv.K_min
    fr = (0.0,) if iv.nominal else (0.0, 0.25)
    out: list[Gains] = []
    if spec.reference is not None:
        out.append(spec.reference)
    if goals.min_damping is not None:
        zeta = min(goals.min_damping * 1.05 + 0.02, 0.95)
        for t in ((0.0,) if iv.nominal else (0.0, 0.25, 0.5)):
            try:
                out.append(damped_closed_form(robot, iv.K_min * rho**t, zeta))
            except (ParameterError, ZeroDivisionError):
                continue
    for t in fr:
        out.append(nominal_optimum(robot, iv.K_min * rho**t))
    return [g for g in out if problem.bounds.contains(g)] or out


# --------------------------------------------------------------------------------------------
# Polish and the global phase
# --------------------------------------------------------------------------------------------


def _penalised(spec: _Spec, K: np.ndarray, t: float, *, margin: float,
               objective: str = "decay") -> Any:
    goals = spec.goals
    corners = [(a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)] if t > 0 \
        else [(0, 0, 0)]
    zeta = None if goals.min_damping is None else goals.min_damping * (1 + margin)
    omega = None if goals.max_frequency is None else goals.max_frequency * (1 - margin)
    floor = None if goals.min_decay is None else goals.min_decay * (1 + margin)
    scale = min(rb.foot_mode(spec.problem.interval.K_min) for rb in spec.robots)
    bounds = spec.problem.bounds

    def value(x: np.ndarray) -> float:
        f1, f2, k = np.exp(x)
        g = Gains(float(f1), float(f2), float(k))
        if not bounds.contains(g):
            return 1e6
        pts = [Gains(f1 * (1 + a * t), f2 * (1 + b * t), k * (1 + c * t)) for a, b, c in corners]
        r = _roots(spec, pts, K)
        mod = np.abs(r)
        d = float(np.min(-r.real))
        z = float(np.min(np.where(mod > 0, -r.real / np.where(mod > 0, mod, 1.0), 0.0)))
        w = float(np.max(mod))
        pen = 0.0
        if zeta is not None:
            pen += 100.0 * max(0.0, zeta - z)
        if omega is not None:
            pen += 100.0 * max(0.0, w / omega - 1.0)
        if floor is not None:
            pen += 100.0 * max(0.0, floor - d) / scale
        return -(d / scale - pen)

    return value


def _polish(spec: _Spec, gains: Gains) -> Gains:
    """Nelder-Mead on the log-gains: maximise the sampled worst-case decay rate over the
    gain-box corners and a stiffness grid, with the pole-region goals as penalties (margin
    1e-4 relative). The goal NLP has local optima when a gain box meets a damping or |s|
    goal; this derivative-free step leaves them (it is judged like any candidate)."""
    from scipy.optimize import minimize

    objective = _penalised(spec, _grid(spec.problem, _POLISH_K), spec.goals.tolerance,
                           margin=_POLISH_MARGIN)
    x0 = np.log(gains.as_tuple())
    simplex = np.vstack([x0, *(x0 + 0.05 * e for e in np.eye(3))])
    res = minimize(objective, x0, method="Nelder-Mead", options={
        "initial_simplex": simplex, "maxfev": _POLISH_EVALUATIONS, "xatol": 1e-10,
        "fatol": 1e-12})
    return spec.problem.bounds.clip(gains_from_log(res.x))


def _global(spec: _Spec, starts: list[Gains], *, margin: float = 1e-3, seed: int = 0
            ) -> Gains | None:
    """A global phase: differential evolution of the penalised sampled objective over
    log-gains (a box spanning the starts, widened 30 times each way)."""
    from scipy.optimize import differential_evolution

    if spec.tolerance_objective:
        return None
    objective = _penalised(spec, _grid(spec.problem, _GLOBAL_K), spec.goals.tolerance,
                           margin=margin)
    box = log_gain_box(starts)
    clock = spec.clock
    res = differential_evolution(objective, box, popsize=_GLOBAL_POP, maxiter=_GLOBAL_GEN,
                                 seed=seed, tol=1e-8, polish=False, init="sobol",
                                 x0=np.log(starts[0].as_tuple()),
                                 callback=lambda intermediate_result: clock.out(_REPORT_SHARE))
    if not np.all(np.isfinite(res.x)):
        return None
    return spec.problem.bounds.clip(gains_from_log(res.x))


# --------------------------------------------------------------------------------------------
# The search
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Achievable:
    """The best certified value of a goal that cannot be met, the other goals held.

    Parameters
    ----------
    goal : str
        ``"min_damping"``, ``"max_frequency"``, ``"min_decay"``, ``"robust_stability"`` or
        ``"gain_tolerance"``.
    required : float
        The goal's required value.
    value : float or None
        The best certified value found (None: no robustly stable design with the other goals).
    decay_rate : float or None
        Certified worst-case decay rate of those gains over the box, 1/s.
    gains : Gains or None
        The gains.
    held : str
        The other goals that were held, in words.
    dropped : str, optional
        The other goals that could not be held with it, in words (no gains found that hold
        them): ``value`` is then the best found with robust stability alone. Empty (default)
        when every other goal was held.
    """

    goal: str
    required: float
    value: float | None
    decay_rate: float | None
    gains: Gains | None
    held: str
    dropped: str = ""

    @property
    def meets(self) -> bool:
        """Whether the value reached meets the goal with the other goals held (the search then
        has a feasible start)."""
        if self.value is None or self.dropped:
            return False
        if self.goal == "max_frequency":
            return self.value <= self.required
        if self.goal == "robust_stability":
            return self.value > 0.0
        return self.value >= self.required

    def describe(self, tolerance: float) -> str:
        """One line for the failure message.

        Parameters
        ----------
        tolerance : float
            The gain tolerance of the problem (0: none).

        Returns
        -------
        str
            For example ``"min_damping: largest certified damping at gain tolerance 0.01:
            0.247 (certified decay there 0.61 1/s)"``.
        """
        what = {"min_damping": "largest certified damping",
                "max_frequency": "smallest certified largest |s| (rad/s)",
                "min_decay": "largest certified decay rate (1/s)",
                "robust_stability": "largest certified decay rate (1/s)",
                "gain_tolerance": "largest certified gain tolerance"}[self.goal]
        where = f" at gain tolerance {tolerance!r}" if tolerance > 0 else ""
        held = f", {self.held} held" if self.held else ""
        if self.dropped and self.value is not None:
            dec = "" if self.decay_rate is None else \
                f" (certified decay there {self.decay_rate!r} 1/s)"
            return (f"{self.goal} (required {self.required!r}): no gains found{where} that hold "
                    f"{self.dropped} with it; with robust stability alone, {what}: "
                    f"{self.value!r}{dec}")
        if self.value is None:
            return (f"{self.goal} (required {self.required!r}): no robustly stable gains found"
                    f"{where}{held}")
        dec = "" if self.decay_rate is None else \
            f" (certified decay there {self.decay_rate!r} 1/s)"
        return f"{self.goal} (required {self.required!r}): {what}{where}{held}: " \
               f"{self.value!r}{dec}"


@dataclass(frozen=True, slots=True)
class GoalSearch:
    """Everything the goal search found.

    Parameters
    ----------
    candidates : tuple of GoalCandidate
        Exactly judged candidates, best first (those meeting every goal first).
    achievable : tuple of Achievable
        For goals that no candidate meets: the best certified value of each (empty when the
        goals are met).
    solves : int
        IPOPT solves.
    iterations : int
        IPOPT iterations.
    stages : tuple of str
        Stages run (``"local"``, ``"achievable"``, ``"margins"``, ``"iterations"``,
        ``"global"``).
    timed_out : bool, optional
        Whether the time limit cut the search short (a start, stage or inner search skipped).
    time_limit : float or None, optional
        The time limit, s (None: none).
    """

    candidates: tuple[GoalCandidate, ...]
    achievable: tuple[Achievable, ...]
    solves: int
    iterations: int
    stages: tuple[str, ...]
    timed_out: bool = False
    time_limit: float | None = None

    def best(self, strict: bool) -> GoalCandidate | None:
        """The best candidate meeting every goal (from a converged solve, with ``strict``).

        Parameters
        ----------
        strict : bool
            Only candidates from converged solves.

        Returns
        -------
        GoalCandidate or None
            The candidate.
        """
        for c in self.candidates:
            if c.analysis.holds and (c.solution.status in CONVERGED or not strict):
                return c
        return None


def _candidate(spec: _Spec, solved: _Solved) -> GoalCandidate | None:
    analysis = _judge(spec, solved.solution.gains)
    if analysis is None:
        return None
    return GoalCandidate(solved.solution, analysis, solved.scenarios, solved.solves,
                         solved.iterations)


def _shortfall(spec: _Spec, analysis: GoalAnalysis) -> float | None:
    """Relative amount by which the failing pole-region or floor goals miss (None if another
    goal fails, or by more than 2 %): a margin that large would make them hold."""
    goals = spec.goals
    worst = 0.0
    for g in analysis.failures:
        if g.certified is None or g.name not in ("min_damping", "max_frequency", "min_decay"):
            return None
        worst = max(worst, abs(g.certified - g.required) / max(abs(g.required), 1e-300))
    del goals
    return worst if 0.0 < worst <= 0.02 else None


def _run_starts(spec: _Spec, starts: list[Gains], margin: float, rng: np.random.Generator,
                totals: list[int], *, max_iter: int | None = None) -> list[_Solved]:
    """The NLP from each start (directly, then goal-respecting first where that fails), best
    first. Starts after the first are skipped once the time limit, less the report's share,
    is spent."""
    solved: list[_Solved] = []
    good = 0
    goals = spec.goals
    staged = (goals.min_damping is not None or goals.max_frequency is not None
              or goals.objective == "tolerance" or goals.tolerance > 0)
    for i, start in enumerate(starts):
        if good >= _ENOUGH or (i >= _TRIES and not any(s.ok for s in solved)):
            break
        if i > 0 and spec.clock.out(_REPORT_SHARE):
            break
        counter = [0, 0]
        res = _solve_start(spec, start, margin, rng, counter, max_iter=max_iter)
        ok, score = (False, -math.inf)
        if res is not None and spec.problem.bounds.contains(res[0].gains):
            ok, score = _sampled_score(spec, res[0], rng)
        if staged and not (ok and res[0].status in CONVERGED):
            # not there from this start directly: respect the goals first, then the rest
            res2 = _two_phase(spec, start, margin, rng, counter, max_iter=max_iter)
            if res2 is not None and spec.problem.bounds.contains(res2[0].gains):
                ok2, score2 = _sampled_score(spec, res2[0], rng)
                if (ok2, res2[0].status in CONVERGED, score2) > (
                        ok, res is not None and res[0].status in CONVERGED, score):
                    res, ok, score = res2, ok2, score2
        totals[0] += counter[0]
        totals[1] += counter[1]
        if res is None or not spec.problem.bounds.contains(res[0].gains):
            continue
        solved.append(_Solved(res[0], res[1], ok, score, counter[0], counter[1]))
        good += ok and res[0].status in CONVERGED
    solved.sort(key=lambda s: (s.ok, s.solution.status in CONVERGED, s.score), reverse=True)
    return solved


def _judge_ranked(spec: _Spec, solved: list[_Solved], out: list[GoalCandidate],
                  certify: int, *, margin: float = 0.0, rng: np.random.Generator | None = None,
                  totals: list[int] | None = None) -> bool:
    """Judge the best sampled-feasible answers in order until one holds; True if one did.

    A candidate whose exact certificates miss a pole-region goal or the decay floor narrowly
    (rounding, or the worst case between the NLP's scenarios) is solved again from its own
    gains with the margin raised past the miss, and judged again (twice at most).

    An answer whose sampled values miss a goal by more than 2 % is not judged (its exact
    worst case can only be worse): its gains stay in the best-achievable report's pool. Once
    the time limit is spent only the first sampled-feasible answer is judged."""
    for tried, s in enumerate(solved):
        if tried >= certify or (not s.ok and tried > 0):
            break
        if tried > 0 and spec.clock.out():
            break
        if not s.ok and not _near(spec, s, rng or np.random.default_rng(0)):
            continue
        cand = _candidate(spec, s)
        for _ in range(2):
            if cand is None or cand.analysis.holds or rng is None:
                break
            miss = _shortfall(spec, cand.analysis)
            if miss is None:
                break
            out.append(cand)
            margin = max(10.0 * margin, 3.0 * miss, 1e-5)
            counter = [0, 0]
            res = _solve_start(spec, cand.solution.gains, margin, rng, counter)
            if totals is not None:
                totals[0] += counter[0]
                totals[1] += counter[1]
            if res is None or res[0].status not in CONVERGED:
                cand = None
                break
            cand = _candidate(spec, _Solved(res[0], res[1], True, 0.0, s.solves + counter[0],
                                            s.iterations + counter[1]))
        if cand is not None:
            out.append(cand)
            if cand.analysis.holds:
                return True
    return False


def goal_search(problem: Problem, *, certify: int = 3, achievable: bool = True,
                time_limit: float | None = DEFAULT_TIME_LIMIT) -> GoalSearch:
    """Search for gains that meet every goal and optimise the objective; when none exist,
    the best certified value of each failing goal.

    Parameters
    ----------
    problem : Problem
        A problem with goals.
    certify : int, optional
        Candidates judged exactly per stage at most (default 3).
    achievable : bool, optional
        Find the best achievable value of each failing goal when nothing holds (default);
        False for an inner search that only needs a design (bounded work: no nested
        best-achievable searches).
    time_limit : float or None, optional
        Time budget of the search, CPU seconds of this process (default
        :data:`DEFAULT_TIME_LIMIT`, 8 s; None: no limit): on an idle machine its wall time,
        and independent of other load, so that the answer is too. Once it is spent no further
        start, escalation stage or inner search begins (the last 40 % of it is kept for the
        best-achievable report); the certificates of what is reported are always completed,
        so a search can overrun it by about one certificate. ``GoalSearch.timed_out`` says
        whether it cut the search short.

    Returns
    -------
    GoalSearch
        The judged candidates and, when no candidate meets every goal, what is achievable.

    Raises
    ------
    ParameterError
        If ``time_limit`` is not a positive number of seconds or None.
    """
    if time_limit is not None and (isinstance(time_limit, bool) or not isinstance(
            time_limit, (int, float)) or not time_limit > 0 or not math.isfinite(time_limit)):
        raise ParameterError(
            f"goal_search time_limit must be a positive number of seconds or None, got "
            f"{time_limit!r}; pass for example time_limit=8.0.")
    clock = _Clock(None if time_limit is None else float(time_limit))
    search = _search(problem, certify=certify, want_achievable=achievable, clock=clock)
    return replace(search, timed_out=clock.hit, time_limit=clock.limit)


def _search(problem: Problem, *, certify: int, want_achievable: bool,
            clock: _Clock) -> GoalSearch:
    spec = _spec(problem, clock)
    goals = problem.goals
    ref, ref_rate, ref_status = _reference(problem, spec)
    spec = replace(spec, reference=ref, reference_rate=ref_rate)
    rng = np.random.default_rng(0)
    totals = [0, 0]
    out: list[GoalCandidate] = []
    pool: list[Gains] = spec.extra.setdefault("pool", [])  # every NLP answer's gains
    stages = ["local"]
    starts = _starts(spec)
    pole = goals.min_damping is not None or goals.max_frequency is not None
    # the reference design itself may already meet the goals: judged only if no NLP answer
    # does (it is the first start, so the NLP from it can only improve on it)
    fallback: _Solved | None = None
    if ref is not None:
        pool.append(ref)
    if ref is not None and not spec.tolerance_objective:
        w = _worst(spec, ref, goals.tolerance, rng)
        if _sampled_ok(spec, w, margin=1e-6):
            sol = GoalNLPSolution(ref, w["decay"][0], goals.tolerance, ref_status,
                                  "reference design (no goals)", -1)
            fallback = _Solved(sol, (), True, w["decay"][0], 0, 0)

    def nlp_holds() -> bool:
        return any(c.analysis.holds and c.solution.status in CONVERGED
                   and c.solution.iterations >= 0 for c in out)

    def holds() -> bool:
        return any(c.analysis.holds for c in out)

    solved = _run_starts(spec, starts, _MARGINS[0], rng, totals)
    _judge_ranked(spec, solved, out, certify, margin=_MARGINS[0], rng=rng, totals=totals)
    limited = any(s.solution.status not in CONVERGED for s in solved)
    achievable: tuple[Achievable, ...] = ()
    if not nlp_holds():
        # escalate while it can help. First each failing goal optimised with the others held
        # (the answer to report if nothing holds, and a feasible start if one reaches its goal)
        stages.append("achievable")
        achievable = _achievable(spec, out, pool, rng, totals) if want_achievable else ()
        met = [a.gains for a in achievable if a.gains is not None and a.meets]
        near = met + [s.solution.gains for s in solved if s.ok][:2]
        if near and not clock.out(_REPORT_SHARE):
            stages.append("margins")
            for margin in _MARGINS[1:]:
                solved = _run_starts(spec, near, margin, rng, totals)
                _judge_ranked(spec, solved, out, certify, margin=margin, rng=rng,
                              totals=totals)
                limited = limited or any(s.solution.status not in CONVERGED for s in solved)
                if nlp_holds() or clock.out(_REPORT_SHARE):
                    break
        if not nlp_holds() and limited and not clock.out(_REPORT_SHARE):
            stages.append("iterations")
            solved = _run_starts(spec, (near or starts)[:3], _MARGINS[1], rng, totals,
                                 max_iter=1000)
            _judge_ranked(spec, solved, out, certify, margin=_MARGINS[1], rng=rng,
                          totals=totals)
        lost = not achievable or any(a.value is None or a.dropped for a in achievable)
        if not holds() and (met or lost) and not clock.out(_REPORT_SHARE):
            # the local search found nothing to report with the other goals held, or a goal
            # looked reachable: a global phase
            stages.append("global")
            g = _global(spec, [*starts, *(c.solution.gains for c in out)])
            if g is not None:
                pool.append(g)
                solved = _run_starts(spec, [g], _MARGINS[1], rng, totals)
                _judge_ranked(spec, solved, out, certify, margin=_MARGINS[1], rng=rng,
                              totals=totals)
                if not holds():
                    sol = GoalNLPSolution(g, math.nan, goals.tolerance, SolverStatus.LIMITED,
                                          "global phase", 0)
                    s = _Solved(sol, (), True, 0.0, 0, 0)
                    if _near(spec, s, rng):
                        cand = _candidate(spec, s)
                        if cand is not None:
                            out.append(cand)
                if lost and not holds() and want_achievable:
                    # the report again, from what the global phase added (no new solves)
                    achievable = _achievable(spec, out, pool, rng, totals, solve=False,
                                             previous=achievable)
        for a in achievable:
            if a.gains is not None and a.meets and not holds():
                cand = _candidate(spec, _Solved(GoalNLPSolution(
                    a.gains, math.nan, goals.tolerance, SolverStatus.SOLVED,
                    "best achievable", 0), (), True, 0.0, 0, 0))
                if cand is not None:
                    out.append(cand)
    if fallback is not None and not holds():
        cand = _candidate(spec, fallback)
        if cand is not None:
            out.append(cand)
    ok = [c for c in out if c.analysis.holds]
    if ok and pole and goals.tolerance > 0 and not spec.tolerance_objective:
        # the NLP has local optima where a gain box meets a pole-region goal: polish
        best = max(ok, key=lambda c: c.score(goals.objective))
        gains = _polish(spec, best.solution.gains)
        # certified only if its sampled worst-case decay rate beats the start's (a
        # certificate costs seconds on a near-degenerate interval; the polish often returns
        # the start to the last digits)
        w_new = _worst(spec, gains, goals.tolerance, rng)
        w_old = _worst(spec, best.solution.gains, goals.tolerance, rng)
        if _sampled_ok(spec, w_new) and w_new["decay"][0] > w_old["decay"][0] + 1e-9 * abs(
                w_old["decay"][0]):
            s = _Solved(replace(best.solution, gains=gains), best.scenarios, True, 0.0, 0, 0)
            cand = _candidate(spec, s)
            if cand is not None:
                out.append(cand)
    if not holds() and not spec.tolerance_objective:
        # the certified answers of the report are candidates too (the message shows the best
        # robustly stable one)
        seen = {c.solution.gains.as_tuple() for c in out}
        for a in achievable:
            if a.gains is not None and a.gains.as_tuple() not in seen:
                seen.add(a.gains.as_tuple())
                an = _judge(spec, a.gains, coarse=True)
                if an is not None:
                    out.append(GoalCandidate(GoalNLPSolution(
                        a.gains, math.nan, goals.tolerance, SolverStatus.SOLVED,
                        "best achievable", 0), an, (), 0, 0))
    out.sort(key=lambda c: (c.analysis.holds, c.solution.status in CONVERGED,
                            c.score(goals.objective)), reverse=True)
    if holds():
        achievable = ()
    return GoalSearch(tuple(out), achievable, totals[0], totals[1], tuple(stages))


def _near(spec: _Spec, s: _Solved, rng: np.random.Generator) -> bool:
    """Whether an answer's sampled values come within 2 % of every goal (worth judging)."""
    t = s.solution.tolerance if spec.tolerance_objective else spec.goals.tolerance
    miss = _sampled_miss(spec.goals, _worst(spec, s.solution.gains, t, rng))
    return miss is not None and miss <= _NEAR


def goal_candidates(problem: Problem, *, certify: int = 3,
                    totals: list[int] | None = None) -> list[GoalCandidate]:
    """The judged candidates of :func:`goal_search`, best first (those meeting every goal
    first).

    Parameters
    ----------
    problem : Problem
        A problem with ``goals``.
    certify : int, optional
        Candidates judged exactly per stage at most (default 3).
    totals : list of int, optional
        ``[solves, iterations]`` accumulated over every solve (updated in place).

    Returns
    -------
    list of GoalCandidate
        The candidates.
    """
    search = goal_search(problem, certify=certify)
    if totals is not None:
        totals[0] += search.solves
        totals[1] += search.iterations
    return list(search.candidates)


# --------------------------------------------------------------------------------------------
# Best achievable
# --------------------------------------------------------------------------------------------


def _failing(spec: _Spec, cands: list[GoalCandidate]) -> list[str]:
    """The goals to report on: those the best judged candidate fails and, with objective
    "decay", every other stated pole-region goal and decay floor (no design holds them all,
    so each is reported with the others held)."""
    goals = spec.goals
    best = max(cands, key=lambda c: (c.analysis.decay.value or -math.inf), default=None)
    stated = [n for n, v in (("min_decay", goals.min_decay), ("min_damping", goals.min_damping),
                             ("max_frequency", goals.max_frequency)) if v is not None]
    if best is not None:
        names = [g.name for g in best.analysis.failures]
        if goals.objective != "tolerance":
            names += [n for n in stated if n not in names]
    else:
        names = stated or ["robust_stability"]
    if "robust_stability" in names and "min_decay" in names:
        names.remove("robust_stability")  # the decay floor's report says it
    if goals.objective == "tolerance" and "gain_tolerance" in names and len(names) > 1:
        names.remove("gain_tolerance")
    return names


def _held(goals: Goals, skip: str) -> str:
    parts = []
    if goals.min_damping is not None and skip != "min_damping":
        parts.append(f"min_damping {goals.min_damping!r}")
    if goals.max_frequency is not None and skip != "max_frequency":
        parts.append(f"max_frequency {goals.max_frequency!r} rad/s")
    if goals.min_decay is not None and skip not in ("min_decay", "robust_stability"):
        parts.append(f"min_decay {goals.min_decay!r} 1/s")
    return ", ".join(parts)


_QUANTITY = {"min_damping": "damping", "max_frequency": "frequency", "min_decay": "decay",
             "robust_stability": "decay"}


def _value(name: str, a: GoalAnalysis) -> float | None:
    return {"damping": a.damping.value, "frequency": a.frequency.value,
            "decay": a.decay.value}[_QUANTITY[name]]


def _represent(spec: _Spec, name: str, relaxed: Goals, seen: list[Gains],
               rng: np.random.Generator, *, fallback: bool = True) -> Achievable:
    """The best certified value of goal ``name`` among the gains ``seen``, the other goals
    (``relaxed``) held; if none holds them, the best robustly stable value with those goals
    dropped (said so in ``Achievable.dropped``).

    The gains are ranked by their sampled worst values and the best one or two certified
    (coarsely, unless they look like they meet every goal of the problem): every value
    reported is proven for the gains reported."""
    goals = spec.goals
    required = {"min_damping": goals.min_damping, "max_frequency": goals.max_frequency,
                "min_decay": goals.min_decay}.get(name) or 0.0
    held_text = _held(goals, name)
    bare = replace(relaxed, min_damping=None, max_frequency=None, min_decay=None)
    q = _QUANTITY[name]
    sign = -1.0 if q == "frequency" else 1.0
    rows = []
    unique: dict = {}
    for g in seen:
        if g is not None and all(map(math.isfinite, g.as_tuple())) and \
                spec.problem.bounds.contains(g):
            unique.setdefault(g.as_tuple(), g)
    memo = spec.extra.setdefault("worst", {})
    for g in unique.values():
        key = (g.as_tuple(), relaxed.tolerance)
        if key not in memo:
            memo[key] = _worst(spec, g, relaxed.tolerance, rng)
        w = memo[key]
        if not w["decay"][0] > 0:
            continue
        rows.append((_sampled_ok(spec, w, goals=relaxed), sign * w[q][0],
                     _sampled_ok(spec, w), g))
    cache = spec.clock.cache
    t_key = relaxed.tolerance

    def certified(g: Gains) -> bool:
        return any((g.as_tuple(), t_key, c) in cache for c in (False, True))

    for with_others in (True, False) if fallback else (True,):
        group = [r for r in rows if r[0]] if with_others else list(rows)
        group.sort(key=lambda r: r[1], reverse=True)
        if group:
            # gains already certified whose sampled value is within 3 % of the best come
            # first (free); otherwise the best is certified even past the time limit (one
            # certificate per goal: the report's values are its point)
            top = group[0][1]
            cheap = [r for r in group if certified(r[3]) and r[1] >= top - 0.03 * abs(top)]
            group = cheap[:1] + [r for r in group if r not in cheap[:1]]
        judge_goals = relaxed if with_others else bare
        for i, (_, _, all_ok, g) in enumerate(group):
            if i >= 2 or (i > 0 and not spec.clock.affords(spec.clock.cost)):
                break
            a = _judge(spec, g, judge_goals, coarse=not all_ok)
            if a is None or not a.holds:
                continue
            v = _value(name, a)
            if v is None:
                continue
            return Achievable(name, required, v, a.decay.value, g,
                              held_text if with_others else "",
                              "" if with_others or not held_text else held_text)
    return Achievable(name, required, None, None, None, held_text)


def _best_held(spec: _Spec, relaxed: Goals, seen: list[Gains], rng: np.random.Generator
               ) -> Gains | None:
    """The design of ``seen`` with the largest sampled decay rate among those whose sample
    holds the goals ``relaxed`` (None if none does): a start that holds them already."""
    memo = spec.extra.setdefault("worst", {})
    best = None
    for g in seen:
        if g is None or not all(map(math.isfinite, g.as_tuple())) or \
                not spec.problem.bounds.contains(g):
            continue
        key = (g.as_tuple(), relaxed.tolerance)
        if key not in memo:
            memo[key] = _worst(spec, g, relaxed.tolerance, rng)
        w = memo[key]
        if _sampled_ok(spec, w, goals=relaxed) and (best is None or w["decay"][0] > best[0]):
            best = (w["decay"][0], g)
    return None if best is None else best[1]


def _achievable(spec: _Spec, cands: list[GoalCandidate], pool: list[Gains],
                rng: np.random.Generator, totals: list[int], *, solve: bool = True,
                previous: tuple[Achievable, ...] = ()) -> tuple[Achievable, ...]:
    """For each failing goal: that goal optimised with the others held, judged exactly.

    The material is every design the search produced (``pool``, the judged candidates),
    plus, for a damping or |s| goal, that goal maximised by the NLP with the others held, and
    for the decay floor with objective "tolerance", an inner decay search (with objective
    "decay" the search's own NLP already maximised the decay rate with the others held).
    When no design holds the other goals, the goal is maximised with robust stability alone
    (reported as such). ``solve=False``: no new solves (the report again after the global
    phase).

    With objective "tolerance" the goals are judged at the nominal gains (t = 0, the decay
    floor kept): a gain tolerance exists as soon as they hold strictly there."""
    goals = spec.goals
    tolerance_objective = goals.objective == "tolerance"
    if tolerance_objective:
        goals = replace(goals, objective="decay", gain_tolerance=None)
        spec = replace(spec, goals=goals, problem=replace(spec.problem, goals=goals))
    clock = spec.clock
    out = []
    seen = [*pool, *(c.solution.gains for c in cands),
            *(a.gains for a in previous if a.gains is not None)]
    starts = _starts(spec) + [c.solution.gains for c in cands
                              if c.analysis.decay.value is not None
                              and c.analysis.decay.value > 0][:2]
    floor_scale = 1e-3 * min(rb.foot_mode(spec.problem.interval.K_min) for rb in spec.robots)
    bare = replace(goals, min_damping=None, max_frequency=None, min_decay=None)

    def solve_one(start: Gains, **kw: Any) -> GoalNLPSolution | None:
        counter = [0, 0]
        res = _solve_start(spec, start, 1e-6, rng, counter, **kw)
        totals[0] += counter[0]
        totals[1] += counter[1]
        if res is None:
            return None
        seen.append(res[0].gains)
        return res[0]

    def stable_material() -> None:
        """The decay rate maximised with robust stability alone (once, from the starts until
        one converges to a sampled-stable design): the fallback's material."""
        if not solve or "bare" in spec.extra or bare == goals:
            return
        spec.extra["bare"] = True
        # the reference, then the single-K optima (the damped closed forms last)
        for i, start in enumerate([starts[0], *reversed(starts[1:])][:3]):
            if i > 0 and clock.out():
                break
            sol = solve_one(start, goals=bare)
            if sol is not None and sol.status in CONVERGED and _sampled_worst_decay(
                    spec, sol.gains) > 0:
                break

    names = _failing(spec, cands)
    relaxed_of = {}
    for name in names:
        if name in ("min_damping", "max_frequency"):
            relaxed_of[name] = replace(goals, **{name: None})
        elif name in ("min_decay", "robust_stability"):
            relaxed_of[name] = replace(goals, min_decay=None, objective="decay",
                                       gain_tolerance=goals.gain_tolerance)
    # the material first (NLP solves: cheap), then the certificates (dear)
    if any(relaxed_of[n] != goals for n in relaxed_of):
        stable_material()  # the fallback, and often a start that holds a decay floor
    for name in names if solve else ():
        relaxed = relaxed_of.get(name)
        if name in ("min_damping", "max_frequency"):
            objective = "damping" if name == "min_damping" else "frequency"
            floor = goals.min_decay * (1 + 1e-4) if goals.min_decay is not None \
                else floor_scale
            probes = sorted(spec.extra.get(name, []), key=lambda p: p[0],
                            reverse=name == "min_damping")
            tries = [p[1] for p in probes[:2]] or starts[:3]
            held = _best_held(spec, relaxed, seen, rng)
            if held is not None:
                tries = [held, *tries[:1]]  # a design that holds the others already
            for i, start in enumerate(tries):
                if i > 0 and clock.out(_REPORT_SHARE / 2):
                    break
                solve_one(start, objective=objective, goals=relaxed, decay_floor=floor)
            if goals.min_decay is not None and _best_held(spec, relaxed, seen, rng) is None \
                    and not clock.out():
                # the other goals cannot be held with this one (as far as found): maximise
                # it with robust stability alone
                solve_one((tries or starts)[0], objective=objective,
                          goals=replace(relaxed, min_decay=None), decay_floor=floor_scale)
        elif name in ("min_decay", "robust_stability") and tolerance_objective and \
                relaxed != goals and _best_held(spec, relaxed, seen, rng) is None and \
                not clock.out(_REPORT_SHARE):
            sub = replace(spec.problem, goals=relaxed)
            inner = _search(sub, certify=3, want_achievable=False, clock=clock)
            totals[0] += inner.solves
            totals[1] += inner.iterations
            seen += [c.solution.gains for c in inner.candidates]
    for name in names:
        if name in relaxed_of:
            out.append(_represent(spec, name, relaxed_of[name], seen, rng))
        elif name == "gain_tolerance":
            out.append(Achievable(name, 0.0, 0.0, None, None, _held(goals, name)))
    return tuple(out)


# --------------------------------------------------------------------------------------------
# The method
# --------------------------------------------------------------------------------------------


def not_met_message(problem: Problem, search: GoalSearch) -> str:
    """The failure message: each failing goal's best certified value, the others held.

    Parameters
    ----------
    problem : Problem
        The problem.
    search : GoalSearch
        The search's answer.

    Returns
    -------
    str
        The message.
    """
    goals = problem.goals
    done = {"margins": "every margin", "iterations": "more iterations",
            "global": "a global phase"}
    tried = ["local search from the goal-respecting starts"] + [
        done[s] for s in search.stages if s in done]
    lines = [f"no gains found that meet every goal of {problem.name!r} ("
             + ", ".join(tried[:-1]) + (" and " if len(tried) > 1 else "") + tried[-1]
             + " tried). Best achievable, each failing goal optimised with the others held "
             "(certified):"]
    for a in search.achievable:
        lines.append("  " + a.describe(goals.tolerance))
    stable = [c for c in search.candidates if c.analysis.decay.value is not None
              and c.analysis.decay.value > 0]
    if stable:
        best = max(stable, key=lambda c: c.analysis.decay.value)
        lines.append(f"The best robustly stable candidate (f1, f2, k) = "
                     f"{best.solution.gains.as_tuple()!r} misses:")
        lines.append(best.analysis.message())
    if search.timed_out:
        lines.append(f"The search stopped at its time limit of {search.time_limit:g} CPU s, so "
                     "the values above are certified but may not be the best achievable (pass "
                     "a larger time_limit to synthesize_goals to search longer).")
    remedy = "Relax the failing goals to at most the values above"
    if problem.bounds.active:
        remedy += ", or widen the gain bounds"
    lines.append(remedy + ".")
    return "\n".join(lines)


def synthesize_goals(problem: Problem, *, strict: bool = True,
                     time_limit: float | None = DEFAULT_TIME_LIMIT) -> SynthesisResult:
    """Synthesize gains that meet every goal of ``problem.goals`` and optimise its objective.

    Parameters
    ----------
    problem : Problem
        A problem with a ``[goals]`` table.
    strict : bool, optional
        Require a converged solve (default); ``False`` also accepts iteration-limited ones.
    time_limit : float or None, optional
        Time budget of the search, CPU seconds (default 8 s; None: none; see
        :func:`goal_search`).

    Returns
    -------
    SynthesisResult
        Gains whose exact certificates (``result.analysis.regions``) meet every goal; the
        fragility glance is added by ``result.with_regions()``.

    Raises
    ------
    ParameterError
        If the problem has no ``[goals]``, or a table this method cannot honour.
    GoalsNotMetError
        If no candidate meets every goal; the message names each failing goal with the best
        certified value reached with the other goals held, and the decay rate there.
    """
    refuse_unhonoured(problem, TABLES, by="synthesize_goals",
                      use="synth.synthesize(problem), which picks the method from the problem")
    mgl_range(problem)  # refuses boxes with uncertain J1 or J2
    if problem.goals is None:
        raise ParameterError(
            f"synthesize_goals needs a [goals] table in {problem.name!r}; use "
            "synth.synthesize(problem) for a pure decay-rate design.")
    t0 = time.perf_counter()
    search = goal_search(problem, time_limit=time_limit)
    best = search.best(strict)
    if best is None:
        raise GoalsNotMetError(not_met_message(problem, search), achievable=search.achievable,
                               status=SolverStatus.FAILED)
    # the fragility glance is left to result.with_regions() (synth run, the report)
    analysis = analyze(problem, best.solution.gains, regions=best.analysis)
    stats = SolverStats(status=best.solution.status, return_status=best.solution.return_status,
                        solves=search.solves, iterations=search.iterations,
                        wall_time=time.perf_counter() - t0)
    iv = problem.interval
    r = problem.robot
    points = tuple((iv.K_min + s.tau * (iv.K_max - iv.K_min), r.Mgl, r.J1, r.J2)
                   for s in best.scenarios)
    return SynthesisResult(problem=problem, gains=best.solution.gains, analysis=analysis,
                           method=METHOD, stats=stats, source="nlp",
                           solver_decay_rate=best.solution.decay_rate, points=points)
