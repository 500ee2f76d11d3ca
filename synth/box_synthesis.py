"""Robust synthesis over a box of uncertain parameters: scenario NLP, exchange loop, convex proof.

1. Scenarios start as the vertices of the box in the coordinates ``(K, Mgl, J1, J2)`` that vary.
2. The CasADi scenario NLP (:mod:`synth.formulations.scenario_nlp`) maximises the decay rate at
   the scenarios, from closed-form starts (the single-K optima of the heaviest, largest-inertia
   robot in the box, model-facts §3).
3. The gains are searched for their worst point: vertices, centre, random points, then a
   bounded Nelder-Mead polish from the worst few. If the worst point's decay rate is below the
   NLP's value, that point becomes a scenario and the NLP is solved again (exchange loop).
4. The best gains (by sampled worst case) are certified by the convex certificate of
   :mod:`synth.formulations.convex_certificate`.

The result reports the sampled worst case (an upper bound on the true robust rate) and the
certified bound (a proven lower bound) side by side, and the gap between them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from synth.analysis.decay import nominal_optimum
from synth.errors import ParameterError, SolverError
from synth.formulations.convex_certificate import (
    BoxCertificate,
    box_points,
    certify_box,
    point_decay_rates,
    unit_samples,
    unit_vertices,
)
from synth.formulations.scenario_nlp import ScenarioSolution, scenario_nlp
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.problem import Problem
from synth.problem.uncertainty import UncertaintyBox
from synth.status import CONVERGED, USABLE, SolverStatus

__all__ = ["BoxSynthesisResult", "synthesize_box", "worst_point_search"]

_START_FRACTIONS = (0.0, 0.1, 0.4, 0.02, 0.25, 0.7, 1.0, 0.05)
_MAX_SCENARIOS = 40


@dataclass(frozen=True, slots=True)
class BoxSynthesisResult:
    """Result of a robust synthesis over a parameter box.

    Parameters
    ----------
    problem : Problem
        The problem solved (with ``uncertainty``).
    gains : Gains
        Synthesized gains, full precision; these exact floats were certified.
    certificate : BoxCertificate
        Convex certificate of ``gains`` over the box.
    sampled_decay_rate : float
        Smallest decay rate found by sampling and local search, 1/s: an upper bound on the
        true robust rate.
    worst_point : tuple of float
        Where it occurs: ``(K, Mgl, J1, J2)`` in N m/rad, N m/rad, kg m^2, kg m^2.
    status : SolverStatus
        Status of the NLP solve that produced ``gains``.
    return_status : str
        IPOPT's return string for that solve.
    solver_decay_rate : float
        The NLP's value at its scenarios, 1/s (for comparison only).
    scenarios : tuple of tuple of float
        Scenario points of the final NLP, each ``(K, Mgl, J1, J2)``.
    solves : int
        IPOPT solves in total.
    wall_time : float
        Wall-clock time, s.
    """

    problem: Problem
    gains: Gains
    certificate: BoxCertificate
    sampled_decay_rate: float
    worst_point: tuple[float, float, float, float]
    status: SolverStatus
    return_status: str
    solver_decay_rate: float
    scenarios: tuple[tuple[float, float, float, float], ...]
    solves: int
    wall_time: float

    @property
    def certified(self) -> bool:
        """Whether the convex certificate proved a rate."""
        return self.certificate.certified

    @property
    def certified_decay_rate(self) -> float:
        """Proven lower bound on the decay rate over the box, 1/s (NaN if not certified)."""
        return self.certificate.decay_rate

    @property
    def gap(self) -> float:
        """``sampled_decay_rate - certified_decay_rate``, 1/s."""
        return self.sampled_decay_rate - self.certified_decay_rate

    @property
    def upper_bound(self) -> float:
        """Foot-mode bound of the box, 1/s: no gains exceed it."""
        return self.certificate.upper_bound

    @property
    def converged(self) -> bool:
        """Whether the producing solve met IPOPT's tolerances."""
        return self.status in CONVERGED


def worst_point_search(
    box: UncertaintyBox,
    interval: StiffnessInterval,
    gains: Gains,
    *,
    samples: int = 2000,
    polish: int = 3,
    seed: int = 0,
) -> tuple[float, np.ndarray]:
    """Find a point of the box where the decay rate of ``gains`` is smallest (a local search).

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    gains : Gains
        Controller gains.
    samples : int, optional
        Uniform random points besides the vertices and the centre (default 2000).
    polish : int, optional
        Bounded Nelder-Mead searches started from the worst samples (default 3).
    seed : int, optional
        Seed of the random points.

    Returns
    -------
    rate : float
        Smallest decay rate found, 1/s (an upper bound on the robust rate).
    point : numpy.ndarray
        ``(K, Mgl, J1, J2)`` where it occurs.
    """
    from scipy.optimize import minimize

    coords = box.coordinates(interval)
    n = len(coords)
    t = unit_samples(n, samples=samples, seed=seed)
    rates = point_decay_rates(gains, box_points(box, interval, t, coords))
    order = np.argsort(rates)
    best_t, best_rate = t[order[0]], float(rates[order[0]])
    if n > 0:
        def f(tt: np.ndarray) -> float:
            tt = np.clip(tt, 0.0, 1.0).reshape(1, n)
            return float(point_decay_rates(gains, box_points(box, interval, tt, coords))[0])

        for i in order[:polish]:
            res = minimize(f, t[i], method="Nelder-Mead", bounds=[(0.0, 1.0)] * n,
                           options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 200 * n})
            if res.fun < best_rate:
                best_rate, best_t = float(res.fun), np.clip(res.x, 0.0, 1.0)
    point = box_points(box, interval, best_t.reshape(1, n), coords)[0]
    return best_rate, point


def _heavy_robot(box: UncertaintyBox) -> Robot:
    return Robot(M=box.M[1], g=box.g[1], l=box.l[1], J1=box.J1[1], J2=box.J2[1])


@dataclass(frozen=True, slots=True)
class _Candidate:
    solution: ScenarioSolution
    rate: float
    point: np.ndarray
    scenarios: tuple[tuple[float, float, float, float], ...]


def synthesize_box(problem: Problem, *, samples: int = 2000, seed: int = 0) -> BoxSynthesisResult:
    """Maximise the decay rate over the problem's uncertainty box and certify the result.

    Parameters
    ----------
    problem : Problem
        A problem with ``uncertainty`` (an :class:`UncertaintyBox`).
    samples : int, optional
        Random points per worst-point search (default 2000).
    seed : int, optional
        Seed of the searches.

    Returns
    -------
    BoxSynthesisResult
        The gains, their convex certificate, the sampled worst case and the gap.

    Raises
    ------
    ParameterError
        If the problem has no uncertainty box.
    SolverError
        If no NLP solve gives gains within the bounds that are stable at the sampled points.
    """
    if not isinstance(problem, Problem) or problem.uncertainty is None:
        raise ParameterError(
            "synthesize_box expects a Problem with an [uncertainty] table; got "
            f"{type(problem).__name__} without one. Use synth.synthesize for K-only problems."
        )
    t0 = time.perf_counter()
    box, iv, opts, b = problem.uncertainty, problem.interval, problem.solver, problem.bounds
    coords = box.coordinates(iv)
    n = len(coords)
    w0 = box.foot_mode_bound(iv)
    heavy = _heavy_robot(box)
    k_scale = w0 * w0 * box.J[1] / (iv.K_min * box.J1[1])
    Mgl_ref = box.Mgl[1]
    vertices = box_points(box, iv, np.array(unit_vertices(n), dtype=float).reshape(-1, n), coords)
    rho = iv.K_max / iv.K_min
    starts = [nominal_optimum(heavy, iv.K_min * rho ** t) for t in _START_FRACTIONS[:opts.starts]]
    solves = 0
    candidates: list[_Candidate] = []
    for start in starts:
        scen = [tuple(float(v) for v in p) for p in vertices]
        rate0, _ = worst_point_search(box, iv, start, samples=samples // 4, polish=1, seed=seed)
        gains, a0 = start, rate0 - 0.05 * abs(rate0) - 1e-3 * w0
        for _ in range(opts.exchange_rounds + 1):
            nlp = scenario_nlp(len(scen), max_iter=opts.max_iter, tol=opts.tol)
            sol = nlp.solve(np.array(scen), gains, a0, w0=w0, k_scale=k_scale, Mgl_ref=Mgl_ref,
                            f1_range=(b.f1_min, b.f1_max), f2_range=(b.f2_min, b.f2_max),
                            k_range=(b.k_min, b.k_max))
            solves += 1
            if sol.status not in USABLE or not all(map(math.isfinite, sol.gains.as_tuple())):
                break
            sol = replace(sol, gains=b.clip(sol.gains))  # exactly within the bounds
            rate, point = worst_point_search(box, iv, sol.gains, samples=samples, seed=seed)
            candidates.append(_Candidate(sol, rate, point, tuple(scen)))
            if rate >= sol.decay_rate - 1e-9 * w0 or len(scen) >= _MAX_SCENARIOS:
                break
            scen.append(tuple(float(v) for v in point))
            gains, a0 = sol.gains, rate - 0.02 * abs(rate)
    pool = [c for c in candidates if c.rate > 0 and c.solution.status in CONVERGED]
    pool = pool or [c for c in candidates if c.rate > 0]
    if not pool:
        statuses = sorted({c.solution.status.value for c in candidates}) or ["failed"]
        raise SolverError(
            f"box synthesis found no gains stable at the sampled points for {problem.name!r} "
            f"(solver outcomes: {', '.join(statuses)}). Narrow the uncertainty intervals or the "
            "stiffness interval, widen the gain bounds, or raise [solver] starts.",
            status=SolverStatus.FAILED,
        )
    best = max(pool, key=lambda c: c.rate)
    gains = best.solution.gains
    rate, point = worst_point_search(box, iv, gains, samples=10 * samples, polish=5,
                                     seed=seed + 1)
    if best.rate < rate:
        rate, point = best.rate, best.point
    cert = certify_box(box, iv, gains)
    return BoxSynthesisResult(
        problem=problem,
        gains=gains,
        certificate=cert,
        sampled_decay_rate=min(rate, cert.sampled_decay_rate),
        worst_point=tuple(float(v) for v in point),
        status=best.solution.status,
        return_status=best.solution.return_status,
        solver_decay_rate=best.solution.decay_rate,
        scenarios=best.scenarios,
        solves=solves,
        wall_time=time.perf_counter() - t0,
    )
