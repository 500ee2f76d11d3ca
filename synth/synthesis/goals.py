"""Synthesis with design goals: the goal NLP, an exchange loop over scenarios, exact goals.

Registered in :mod:`synth.synthesis.methods` for problems with a ``[goals]`` table. Starts are
closed-form single-K optima (:func:`synth.synthesis.exchange.start_gains`). Each start solves
:class:`~synth.formulations.goal_nlp.GoalNLP` on the 8 gain-box corners (or the nominal gains)
at both ends of the interval; the worst sampled point of the box and interval (corners, centre
and random interior gains on a stiffness grid) is added as a scenario while it falls short of
the solver's values (an exchange). The best candidates are then certified by
:func:`synth.analysis.goals.goal_analysis` (exact); the reported numbers are the certificate's,
never the solver's. NLP goals carry a small margin (1e-6 relative, then 1e-4, then 1e-2), so
that the exact certificate of the rounded solution meets them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from synth.analysis.analyze import analyze
from synth.analysis.certificate import certify_interval
from synth.analysis.goals import GoalAnalysis, fragility_certificates, goal_analysis, mgl_range
from synth.analysis.pole_regions import mgl_robots, roots_on_grid
from synth.errors import SolverError
from synth.formulations.goal_nlp import GoalNLPSolution, Scenario, corner_scenarios, goal_nlp
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.problem.honour import refuse_unhonoured
from synth.status import CONVERGED, USABLE, SolverStats, SolverStatus
from synth.synthesis.exchange import start_gains
from synth.synthesis.result import SynthesisResult

__all__ = ["METHOD", "TABLES", "GoalCandidate", "goal_candidates", "synthesize_goals"]

METHOD = "goal-nlp-exchange"
"""Name of the method, as reported in ``result.method``."""

TABLES: frozenset[str] = frozenset({"goals", "foot", "uncertainty"})
"""Optional problem tables this method honours (``[foot]`` concerns validation only).
``[uncertainty]`` is honoured for boxes in M, g and l (Mgl is one more multi-affine coordinate;
boxes with uncertain J1 or J2 are refused); ``[implementation]`` is refused: the goal
certificates are for the continuous-time loop."""

_MARGINS = (1e-6, 1e-4, 1e-2)
_INTERIOR = 24
_GRID = 129
_ROUNDS = 6
_ENOUGH = 2  # starts that reach a converged, sampled-feasible design before the rest are skipped
_MAX_ITER = 200
_POLISH_K = 32
_POLISH_MARGIN = 1e-4
_POLISH_EVALUATIONS = 300


@dataclass(frozen=True, slots=True)
class GoalCandidate:
    """A solved, exactly analysed candidate of the goal synthesis.

    Parameters
    ----------
    solution : GoalNLPSolution
        The NLP's final solve.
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


def _worst(problem: Problem, gains: Gains, t: float, rng: np.random.Generator) -> dict:
    """Worst sampled scenario per quantity: ``{name: (value, Scenario)}``."""
    iv = problem.interval
    es = [(0.0, 0.0, 0.0)]
    if t > 0:
        es += [(s1, s2, s3) for s1 in (-1.0, 1.0) for s2 in (-1.0, 1.0) for s3 in (-1.0, 1.0)]
        es += [tuple(v) for v in rng.uniform(-1.0, 1.0, size=(_INTERIOR, 3))]
    if iv.nominal:
        K = np.array([iv.K_min])
    else:
        K = np.geomspace(iv.K_min, iv.K_max, _GRID)
        K[0], K[-1] = iv.K_min, iv.K_max
    pts = [Gains(gains.f1 * (1 + e[0] * t), gains.f2 * (1 + e[1] * t), gains.k * (1 + e[2] * t))
           for e in es]
    robots = mgl_robots(problem.robot, mgl_range(problem))
    mgls = [None] if len(robots) == 1 else [rb.Mgl for rb in robots]
    es = [e for _ in robots for e in es]
    r = np.concatenate([roots_on_grid(rb, pts, K) for rb in robots]).reshape(len(es), len(K), 4)
    decay = np.min(-r.real, axis=2)
    mod = np.abs(r)
    damping = np.min(-r.real / np.where(mod > 0, mod, 1.0), axis=2)
    freq = np.max(mod, axis=2)
    width = iv.K_max - iv.K_min
    out = {}
    for name, arr, pick in (("decay", decay, np.argmin), ("damping", damping, np.argmin),
                            ("frequency", freq, np.argmax)):
        i, j = np.unravel_index(pick(arr), arr.shape)
        tau = 0.0 if iv.nominal else float((K[j] - iv.K_min) / width)
        m = mgls[i // (len(es) // len(mgls))]
        out[name] = (float(arr[i, j]), Scenario(min(max(tau, 0.0), 1.0), tuple(es[i]), m))
    return out


def _solve_start(problem: Problem, start: Gains, margin: float, rng: np.random.Generator,
                 counter: list[int]) -> tuple[GoalNLPSolution, tuple[Scenario, ...]] | None:
    goals = problem.goals
    iv, b, opts = problem.interval, problem.bounds, problem.solver
    tolerance_objective = goals.objective == "tolerance"
    t_fixed = goals.tolerance * (1 + margin)
    box = tolerance_objective or t_fixed > 0
    taus = (0.0,) if iv.nominal else (0.0, 1.0)
    robots = mgl_robots(problem.robot, mgl_range(problem))
    scenarios = corner_scenarios(taus, box, (None,) if len(robots) == 1
                                 else tuple(rb.Mgl for rb in robots))
    zeta = None if goals.min_damping is None else min(goals.min_damping * (1 + margin), 0.999)
    omega = None if goals.max_frequency is None else goals.max_frequency * (1 - margin)
    decay = None if not tolerance_objective else goals.min_decay * (1 + margin)
    cert0 = certify_interval(robots[-1], start, iv)
    a = cert0.decay_rate - 0.05 * abs(cert0.decay_rate) if not tolerance_objective else decay
    t = t_fixed if not tolerance_objective else 0.005
    gains = start
    best = None
    for _ in range(_ROUNDS):
        nlp = goal_nlp(len(scenarios), max_iter=min(opts.max_iter, _MAX_ITER), tol=opts.tol)
        x0 = nlp.start(problem.robot, iv, scenarios, gains, a, t)
        sol = nlp.solve(problem.robot, iv, scenarios, x0, objective=goals.objective,
                        decay=decay, tolerance=t_fixed, min_damping=zeta, max_frequency=omega,
                        f1_range=(b.f1_min, b.f1_max), f2_range=(b.f2_min, b.f2_max),
                        k_range=(b.k_min, b.k_max))
        counter[0] += 1
        counter[1] += max(sol.iterations, 0)
        if sol.status not in USABLE:
            break
        sol = replace(sol, gains=b.clip(sol.gains))
        best = (sol, scenarios)
        t_sol = sol.tolerance
        worst = _worst(problem, sol.gains, t_sol, rng)
        slack = 1e-9 * max(1.0, abs(sol.decay_rate))
        new = []
        if worst["decay"][0] < sol.decay_rate - slack:
            new.append(worst["decay"][1])
        if zeta is not None and worst["damping"][0] < goals.min_damping:
            new.append(worst["damping"][1])
        if omega is not None and worst["frequency"][0] > goals.max_frequency:
            new.append(worst["frequency"][1])
        new = [s for s in new if s not in scenarios]
        if not new:
            break
        scenarios = (*scenarios, *new)
        gains, a, t = sol.gains, sol.decay_rate, t_sol
    return best


def _sampled_score(problem: Problem, sol: GoalNLPSolution, rng: np.random.Generator
                   ) -> tuple[bool, float]:
    goals = problem.goals
    t = sol.tolerance if goals.objective == "tolerance" else goals.tolerance
    w = _worst(problem, sol.gains, t, rng)
    ok = w["decay"][0] > 0
    if goals.min_damping is not None:
        ok = ok and w["damping"][0] >= goals.min_damping
    if goals.max_frequency is not None:
        ok = ok and w["frequency"][0] <= goals.max_frequency
    if goals.min_decay is not None:
        ok = ok and w["decay"][0] >= goals.min_decay
    return ok, (t if goals.objective == "tolerance" else w["decay"][0])


def _polish(problem: Problem, gains: Gains) -> Gains:
    """Nelder-Mead on the log-gains: maximise the sampled worst-case decay rate over the
    gain-box corners and a stiffness grid, with the pole-region goals as penalties (margin
    1e-4 relative). The goal NLP has local optima when a gain box meets a damping or |s|
    goal; this derivative-free step leaves them (it is certified like any candidate)."""
    from scipy.optimize import minimize

    goals, iv = problem.goals, problem.interval
    t = goals.tolerance
    K = np.array([iv.K_min]) if iv.nominal else np.geomspace(iv.K_min, iv.K_max, _POLISH_K)
    corners = [(a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)] if t > 0 \
        else [(0, 0, 0)]
    robots = mgl_robots(problem.robot, mgl_range(problem))
    zeta = None if goals.min_damping is None else goals.min_damping * (1 + _POLISH_MARGIN)
    omega = None if goals.max_frequency is None else goals.max_frequency * (1 - _POLISH_MARGIN)

    def objective(x: np.ndarray) -> float:
        f1, f2, k = np.exp(x)
        pts = [Gains(f1 * (1 + a * t), f2 * (1 + b * t), k * (1 + c * t)) for a, b, c in corners]
        r = np.concatenate([roots_on_grid(rb, pts, K) for rb in robots])
        mod = np.abs(r)
        value = float(np.min(-r.real))
        if zeta is not None:
            value -= 100.0 * max(0.0, zeta - float(np.min(-r.real / mod)))
        if omega is not None:
            value -= 100.0 * max(0.0, float(np.max(mod)) / omega - 1.0)
        return -value

    x0 = np.log(gains.as_tuple())
    simplex = np.vstack([x0, *(x0 + 0.05 * e for e in np.eye(3))])
    res = minimize(objective, x0, method="Nelder-Mead", options={
        "initial_simplex": simplex, "maxfev": _POLISH_EVALUATIONS, "xatol": 1e-10,
        "fatol": 1e-12})
    return problem.bounds.clip(Gains(*(float(v) for v in np.exp(res.x))))


def goal_candidates(problem: Problem, *, certify: int = 3,
                    totals: list[int] | None = None) -> list[GoalCandidate]:
    """Solve the goal NLP from every start (and margin) and certify the best few exactly.

    Candidates are ranked by a sampled estimate; the best ``certify`` are certified in that
    order until one meets every goal.

    Parameters
    ----------
    problem : Problem
        A problem with ``goals``.
    certify : int, optional
        Candidates certified at most (default 3).
    totals : list of int, optional
        ``[solves, iterations]`` accumulated over every solve (updated in place).

    Returns
    -------
    list of GoalCandidate
        The certified candidates, best first (those meeting every goal first).
    """
    goals = problem.goals
    heaviest = mgl_robots(problem.robot, mgl_range(problem))[-1]
    starts = start_gains(heaviest, problem.interval, problem.solver.starts)
    rng = np.random.default_rng(0)
    totals = [0, 0] if totals is None else totals
    out: list[GoalCandidate] = []
    relaxed_solved = []
    if goals.min_damping is not None or goals.max_frequency is not None:
        # the design without the pole-region goals is a candidate if it happens to meet them;
        # the pole-region NLP itself starts best from the stiffest closed-form optimum
        relaxed = replace(problem, goals=replace(goals, min_damping=None, max_frequency=None))
        counter = totals
        res = _solve_start(relaxed, starts[0], 0.0, rng, counter)
        if res is not None and problem.bounds.contains(res[0].gains):
            ok, score = _sampled_score(problem, res[0], rng)
            if ok:
                relaxed_solved.append((ok, res[0].status in CONVERGED, score, res, list(counter)))
        starts = starts[::-1]
    for margin in _MARGINS:
        solved = list(relaxed_solved)
        good = 0
        for start in starts:
            if good >= _ENOUGH:
                break
            counter = [0, 0]
            res = _solve_start(problem, start, margin, rng, counter)
            totals[0] += counter[0]
            totals[1] += counter[1]
            if res is None or not problem.bounds.contains(res[0].gains):
                continue
            ok, score = _sampled_score(problem, res[0], rng)
            solved.append((ok, res[0].status in CONVERGED, score, res, counter))
            good += ok and res[0].status in CONVERGED
        solved.sort(key=lambda x: (x[0], x[1], x[2]), reverse=True)
        for _, _, _, (sol, scenarios), counter in solved[:certify]:
            analysis = goal_analysis(problem, sol.gains, fragility=False)
            out.append(GoalCandidate(sol, analysis, scenarios, counter[0], counter[1]))
            if analysis.holds:
                break
        if any(c.analysis.holds and c.solution.status in CONVERGED for c in out):
            break
        if not any(ok for ok, *_ in solved):
            break  # the goals miss by more than a margin could fix: infeasible from here
    polish = (goals.objective == "decay" and goals.tolerance > 0
              and (goals.min_damping is not None or goals.max_frequency is not None))
    if polish and out:
        best = max(out, key=lambda c: (c.analysis.holds, c.score(goals.objective)))
        gains = _polish(problem, best.solution.gains)
        analysis = goal_analysis(problem, gains, fragility=False)
        out.append(GoalCandidate(replace(best.solution, gains=gains), analysis, best.scenarios,
                                 0, 0))
    out.sort(key=lambda c: (c.analysis.holds, c.score(goals.objective)), reverse=True)
    return out


def synthesize_goals(problem: Problem, *, strict: bool = True) -> SynthesisResult:
    """Synthesize gains that meet every goal of ``problem.goals`` and optimise its objective.

    Parameters
    ----------
    problem : Problem
        A problem with a ``[goals]`` table.
    strict : bool, optional
        Require a converged solve (default); ``False`` also accepts iteration-limited ones.

    Returns
    -------
    SynthesisResult
        Gains whose exact certificates (``result.analysis.regions``) meet every goal.

    Raises
    ------
    ParameterError
        If the problem has no ``[goals]``, or a table this method cannot honour.
    SolverError
        If no candidate meets every goal; the message names each failing goal with its
        certified and required value.
    """
    refuse_unhonoured(problem, TABLES, by="synthesize_goals",
                      use="synth.synthesize(problem), which picks the method from the problem")
    mgl_range(problem)  # refuses boxes with uncertain J1 or J2
    if problem.goals is None:
        from synth.errors import ParameterError

        raise ParameterError(
            f"synthesize_goals needs a [goals] table in {problem.name!r}; use "
            "synth.synthesize(problem) for a pure decay-rate design.")
    t0 = time.perf_counter()
    totals = [0, 0]
    cands = goal_candidates(problem, totals=totals)
    pool = [c for c in cands if c.analysis.holds
            and (c.solution.status in CONVERGED or not strict)]
    solves, iterations = totals
    if not pool:
        if not cands:
            raise SolverError(
                f"synthesis with goals found no usable solve for {problem.name!r}; the goals "
                "may be infeasible together. Relax min_damping, max_frequency or "
                "gain_tolerance.", status=SolverStatus.FAILED)
        best = cands[0]
        raise SolverError(
            f"no gains found that meet every goal of {problem.name!r}. The best candidate "
            f"(f1, f2, k) = {best.solution.gains.as_tuple()!r} misses:\n"
            f"{best.analysis.message()}\nRelax the failing goals (or widen the gain bounds).",
            status=best.solution.status)
    best = pool[0]
    goals = replace(best.analysis, fragility=fragility_certificates(
        problem, best.solution.gains, reuse=best.analysis.decay))
    analysis = analyze(problem, best.solution.gains, regions=goals)
    stats = SolverStats(status=best.solution.status, return_status=best.solution.return_status,
                        solves=solves, iterations=iterations, wall_time=time.perf_counter() - t0)
    iv = problem.interval
    r = problem.robot
    points = tuple((iv.K_min + s.tau * (iv.K_max - iv.K_min), r.Mgl, r.J1, r.J2)
                   for s in best.scenarios)
    return SynthesisResult(problem=problem, gains=best.solution.gains, analysis=analysis,
                           method=METHOD, stats=stats, source="nlp",
                           solver_decay_rate=best.solution.decay_rate, points=points)
