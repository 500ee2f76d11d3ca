"""Certified robust gain synthesis: the NLP, its starts, the exchange loop and the certificate.

Failure policy (the rockit habit): :func:`synthesize` raises :class:`SolverError` unless a
solve converged and its gains are certified robustly stable; :func:`synthesize_limited`
returns the best certified gains even from a solve that hit a limit, marked
``converged=False``. The decay rate a result reports is always the exact certificate of the
exact gains it holds, never the solver's value.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

from synth.analysis.certificate import IntervalCertificate, certify_interval, float_decay_rate
from synth.analysis.conditions import ZeroDynamicsCheck, check_zero_dynamics
from synth.analysis.decay import declustered_optimum, nominal_optimum
from synth.errors import SolverError
from synth.formulations.robust_nlp import NLPSolution, robust_decay_nlp
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.status import CONVERGED, USABLE, SolverStatus

__all__ = ["SynthesisResult", "synthesize", "synthesize_limited"]

_START_FRACTIONS = (0.0, 0.1, 0.4, 0.02, 0.25, 0.7, 1.0, 0.05)
"""Starts: closed-form single-K optima at K = K_min (K_max/K_min)^t for these t."""

_SHORTFALLS = (1e-6, 3e-7, 1e-7, 3e-8, 1e-8)
_SPLITS = (1.5, 3.0, 6.0, 20.0)
"""Nominal designs: the declustered closed-form family tried beside the NLP's answer."""

_EXCHANGE_RTOL = 1e-9
_POLISH_EVALUATIONS = 300
_NODE_MERGE = 0.02


@dataclass(frozen=True, slots=True)
class SynthesisResult:
    """Certified result of a robust synthesis.

    Parameters
    ----------
    problem : Problem
        The problem solved.
    gains : Gains
        Synthesized gains, full precision; these exact floats are what was certified.
    certificate : IntervalCertificate
        Exact certificate of ``gains`` over the interval.
    zero_dynamics : ZeroDynamicsCheck
        Eq. 20 and Eq. 30 evaluated for ``gains``.
    status : SolverStatus
        Status of the solve that produced ``gains``.
    return_status : str
        IPOPT's return string for that solve.
    solver_decay_rate : float
        The NLP's own value of the decay rate, 1/s (for comparison only).
    nodes : tuple of float
        Stiffness nodes of the final NLP, N m/rad.
    source : str
        ``"nlp"``; ``"nlp+polish"`` when a Nelder-Mead polish of the certified rate improved
        the NLP's gains (done only when the certificate fell short of the solver's value);
        ``"closed-form"`` when a nominal design's declustered closed form
        (:func:`synth.analysis.decay.declustered_optimum`) certified higher than the NLP.
    solves : int
        IPOPT solves run in total.
    iterations : int
        IPOPT iterations in total.
    wall_time : float
        Wall-clock time of the synthesis, s.
    """

    problem: Problem
    gains: Gains
    certificate: IntervalCertificate
    zero_dynamics: ZeroDynamicsCheck
    status: SolverStatus
    return_status: str
    solver_decay_rate: float
    nodes: tuple[float, ...]
    source: str
    solves: int
    iterations: int
    wall_time: float

    @property
    def certified_decay_rate(self) -> float:
        """Certified worst-case decay rate over the interval, 1/s."""
        return self.certificate.decay_rate

    @property
    def worst_case_K(self) -> float:
        """Stiffness with the slowest closed-loop root, N m/rad."""
        return self.certificate.worst_case_K

    @property
    def upper_bound(self) -> float:
        """``w(K_min)``: no gains exceed it, 1/s."""
        return self.certificate.upper_bound

    @property
    def gap(self) -> float:
        """``upper_bound - certified_decay_rate``, 1/s."""
        return self.certificate.gap

    @property
    def converged(self) -> bool:
        """Whether the producing solve met IPOPT's tolerances."""
        return self.status in CONVERGED


@dataclass(frozen=True, slots=True)
class _Candidate:
    solution: NLPSolution
    certificate: IntervalCertificate
    nodes: tuple[float, ...]
    source: str = "nlp"


def _starts(problem: Problem, count: int) -> list[Gains]:
    iv = problem.interval
    rho = iv.K_max / iv.K_min
    fractions = (0.0,) if iv.nominal else _START_FRACTIONS[:count]
    return [nominal_optimum(problem.robot, iv.K_min * rho**t) for t in fractions]


def _solve(problem: Problem, nodes: tuple[float, ...], gains: Gains, a: float) -> NLPSolution:
    opts = problem.solver
    nlp = robust_decay_nlp(len(nodes), max_iter=opts.max_iter, tol=opts.tol)
    b = problem.bounds
    x0 = nlp.start(problem.robot, problem.interval, nodes, gains, a)
    sol = nlp.solve(
        problem.robot, problem.interval, nodes, x0,
        f1_range=(b.f1_min, b.f1_max), f2_range=(b.f2_min, b.f2_max),
        k_range=(b.k_min, b.k_max),
    )
    # IPOPT meets a bound only to its tolerance: certify gains that lie exactly within bounds
    return sol if not all(map(math.isfinite, sol.gains.as_tuple())) else replace(
        sol, gains=b.clip(sol.gains))


def _certify(problem: Problem, gains: Gains) -> IntervalCertificate | None:
    if not all(math.isfinite(v) for v in gains.as_tuple()):
        return None
    return certify_interval(problem.robot, gains, problem.interval)


def _start_rate(cert: IntervalCertificate) -> float:
    return cert.decay_rate - 0.05 * abs(cert.decay_rate) - 1e-9 * cert.upper_bound


def _exchange(problem: Problem, start: Gains, counter: list[int]) -> _Candidate | None:
    """Solve from ``start``; add the certificate's worst stiffness as a node until they agree."""
    iv = problem.interval
    nodes: tuple[float, ...] = (0.0,) if iv.nominal else (0.0, 1.0)
    cert0 = _certify(problem, start)
    if cert0 is None:
        return None
    gains, a = start, _start_rate(cert0)
    best: _Candidate | None = None
    for _ in range(problem.solver.exchange_rounds + 1):
        sol = _solve(problem, nodes, gains, a)
        counter[0] += 1
        counter[1] += max(sol.iterations, 0)
        cert = _certify(problem, sol.gains) if sol.status in USABLE else None
        if cert is None:
            break
        cand = _Candidate(sol, cert, tuple(iv.K_min + t * (iv.K_max - iv.K_min) for t in nodes))
        if best is None or cert.decay_rate > best.certificate.decay_rate:
            best = cand
        short = sol.decay_rate - cert.decay_rate
        if short <= _EXCHANGE_RTOL * cert.upper_bound or iv.nominal:
            break
        t_new = (cert.worst_case_K - iv.K_min) / (iv.K_max - iv.K_min)
        interior = [t for t in nodes if 0.0 < t < 1.0]
        near = [t for t in interior if abs(t - t_new) < _NODE_MERGE]
        if cert.binding != "D3" or not 0.0 < t_new < 1.0:
            break
        if near:
            nodes = tuple(sorted(t_new if t == near[0] else t for t in nodes))
        elif len(nodes) < 10:
            nodes = tuple(sorted((*nodes, t_new)))
        else:
            break
        gains, a = sol.gains, _start_rate(cert)
    return best


def _closed_form(problem: Problem, nlp: _Candidate) -> list[_Candidate]:
    """Nominal designs: declustered closed-form gains, which survive rounding far better than
    the quadruple root the NLP converges to. They carry the NLP's status, which vouches that
    the optimum is the closed-form limit (the gains are then within the bounds checked here)."""
    K = problem.interval.K_min
    out = []
    for shortfall in _SHORTFALLS:
        for split in _SPLITS:
            gains = declustered_optimum(problem.robot, K, shortfall=shortfall, split=split)
            if not problem.bounds.contains(gains):
                continue
            cert = certify_interval(problem.robot, gains, problem.interval)
            sol = replace(nlp.solution, gains=gains)
            out.append(_Candidate(sol, cert, nlp.nodes, source="closed-form"))
    return out


def _polish(problem: Problem, cand: _Candidate) -> _Candidate:
    """Nelder-Mead on the log-gains, maximising the float-bisection rate near the optimum.

    Needed only where the certificate of the NLP's gains falls short of the NLP's own value:
    at an optimum with a double root, the solver's residual of ~1e-14 costs ~1e-7 of the rate
    (square-root sensitivity), and a tiny derivative-free move recovers most of it.
    """
    import numpy as np
    from scipy.optimize import minimize

    cert, sol = cand.certificate, cand.solution
    if sol.decay_rate - cert.decay_rate <= _EXCHANGE_RTOL * cert.upper_bound:
        return cand
    robot, iv = problem.robot, problem.interval
    lower = cert.decay_rate - 1e-5 * abs(cert.decay_rate)
    upper = max(sol.decay_rate, cert.refuted_rate) + 1e-6 * abs(cert.decay_rate)

    def objective(x: np.ndarray) -> float:
        gains = Gains(*np.exp(x))
        if not problem.bounds.contains(gains):
            return -lower + abs(lower)
        return -float_decay_rate(robot, gains, iv, lower=lower, upper=upper)

    x0 = np.log(cand.solution.gains.as_tuple())
    simplex = np.vstack([x0, *(x0 + 1e-7 * e for e in np.eye(3))])
    res = minimize(objective, x0, method="Nelder-Mead", options={
        "initial_simplex": simplex, "xatol": 1e-14, "fatol": 1e-16 * abs(cert.decay_rate),
        "maxfev": _POLISH_EVALUATIONS,
    })
    gains = Gains(*(float(v) for v in np.exp(res.x)))
    if not problem.bounds.contains(gains):
        return cand
    polished = certify_interval(robot, gains, iv)
    if polished.decay_rate <= cert.decay_rate:
        return cand
    return _Candidate(replace(sol, gains=gains), polished, cand.nodes, source="nlp+polish")


def _run(problem: Problem, *, strict: bool) -> SynthesisResult:
    if not isinstance(problem, Problem):
        raise TypeError(f"synthesize expects a synth.Problem, got {type(problem).__name__}.")
    t0 = time.perf_counter()
    counter = [0, 0]
    candidates = []
    for start in _starts(problem, problem.solver.starts):
        cand = _exchange(problem, start, counter)
        if cand is not None and problem.bounds.contains(cand.solution.gains):
            candidates.append(cand)
    if problem.interval.nominal and candidates:
        candidates += _closed_form(problem, min(candidates, key=lambda c: c.certificate.gap))
    stable = [c for c in candidates if c.certificate.robustly_stable]
    converged = [c for c in stable if c.solution.status in CONVERGED]
    pool = converged if (strict or converged) else stable
    if not pool:
        statuses = sorted({c.solution.status.value for c in candidates}) or ["failed"]
        raise SolverError(
            f"synthesis found no certified robustly stabilising gains for {problem.name!r} "
            f"(solver outcomes: {', '.join(statuses)}). Widen the gain bounds, narrow the "
            "stiffness interval, or raise [solver] max_iter / starts.",
            status=SolverStatus.FAILED,
        )
    best = max(pool, key=lambda c: c.certificate.decay_rate)
    if best.source == "nlp":
        best = _polish(problem, best)
    return SynthesisResult(
        problem=problem,
        gains=best.solution.gains,
        certificate=best.certificate,
        zero_dynamics=check_zero_dynamics(problem.robot, best.solution.gains, problem.interval),
        status=best.solution.status,
        return_status=best.solution.return_status,
        solver_decay_rate=best.solution.decay_rate,
        nodes=best.nodes,
        source=best.source,
        solves=counter[0],
        iterations=counter[1],
        wall_time=time.perf_counter() - t0,
    )


def synthesize(problem: Problem) -> SynthesisResult:
    """Synthesize gains that maximise the certified worst-case decay rate over the interval.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval, gain bounds and solver options.

    Returns
    -------
    SynthesisResult
        Gains from a converged solve, with their exact certificate.

    Raises
    ------
    SolverError
        If no converged solve gives certified robustly stabilising gains.
    """
    return _run(problem, strict=True)


def synthesize_limited(problem: Problem) -> SynthesisResult:
    """Like :func:`synthesize`, but accept gains from a solve that hit an iteration limit.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval, gain bounds and solver options.

    Returns
    -------
    SynthesisResult
        The best certified gains; ``result.converged`` says whether the solve converged.

    Raises
    ------
    SolverError
        If no solve gives certified robustly stabilising gains at all.
    """
    return _run(problem, strict=False)
