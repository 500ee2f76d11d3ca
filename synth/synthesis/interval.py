"""Robust synthesis over a stiffness interval for one robot: NLP, exchange loop, exact proof.

The NLP (:mod:`synth.formulations.robust_nlp`) holds stiffness nodes, starting at ``K_min`` and
``K_max``; each solution is certified exactly over the whole interval
(:func:`synth.analysis.certificate.certify_interval`), and while the certificate falls short of
the NLP's value the certificate's worst K becomes a node (:mod:`synth.synthesis.exchange`).

**Loops of any order.** The loop is the problem's (:attr:`synth.problem.Problem.loop`): the
paper's quartic, or the quartic with an ``[actuator]`` lag and a ``[sensor]`` low-pass (orders 5
and 6). A lag stated as an interval of time constants is searched over: the nodes start at the
corners of the K interval times the lag intervals, each candidate is certified over the K
interval at the lag interval's ends and interior points (a search measure, never reported), and
the worst ``(K, ta)`` joins the nodes. The reported certificate is :func:`synth.analyze`'s.

**Starts and escalation.** The first start is the closed-form single-K optimum at ``K_min``,
the second at ``K = K_min (K_max/K_min)^0.25`` (:data:`INTERVAL_START_FRACTIONS`); for a loop
with lags the paper-loop design of the same robot comes first. For the paper's loop, when the
first exchange settles (a converged solve whose certificate meets the NLP's value) the other
starts are skipped; otherwise, and always for a loop with lags (at least four closed-form
starts there, each with its full exchange: lags make the landscape multimodal), they run. Then
all eight closed-form starts with ten times the iteration limit
(:func:`escalated_iterations`: a limit set below IPOPT's default is kept), then a global phase
(a differential evolution of the sampled worst-case rate over log-gains) whose best gains start
one more exchange. Only when all of that finds no certified stabilising gains does the method
fail. A certified rate below :data:`WEAK_RATE` of the rate scale ``w(K_min)`` escalates in the
same way: on intervals that start just above Mgl every closed-form start can run away to
``k -> 0``, ``f1 -> inf``, a converged solve certified at about 1e-12 1/s where the global phase
finds rates ten orders of magnitude higher (24 of 2,000 problems with ``K_min`` within 0.1-2 %
of Mgl, ``bench/bench_near_degenerate.py``). Both stages run then (each finds the better
design on some of those problems), and the best certified candidate of every stage wins.

Failure policy (the rockit habit): with ``strict=True`` the method raises
:class:`~synth.errors.SolverError` unless a solve converged and its gains are certified robustly
stable; ``strict=False`` accepts gains from a solve that hit a limit, marked
``converged=False``. The decay rate a result reports is always the exact certificate of the exact
gains it holds.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, overload

import numpy as np

from synth.analysis.analyze import analyze
from synth.analysis.certificate import IntervalCertificate, certify_interval, float_interval_rate
from synth.analysis.decay import declustered_optimum, nominal_optimum
from synth.errors import CertificateError, SolverError
from synth.formulations.robust_nlp import NLPScaling, NLPSolution, decay_nlp
from synth.model.loop import Loop
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.problem.honour import refuse_unhonoured
from synth.problem.problem import SolverOptions
from synth.status import CONVERGED, SolverStats, SolverStatus
from synth.synthesis.exchange import (
    Candidate,
    Evaluation,
    Exchange,
    ExchangeRun,
    Point,
    merge_runs,
    multi_start,
)
from synth.synthesis.global_search import log_gain_box
from synth.synthesis.nodes import StiffnessNodes
from synth.synthesis.polish import polish_candidates
from synth.synthesis.result import SynthesisResult

__all__ = ["INTERVAL_START_FRACTIONS", "METHOD", "TABLES", "IntervalSearch", "interval_search",
           "synthesize_interval"]

METHOD = "interval-nlp-exchange"
"""Name of the method, as reported in ``result.method``."""

TABLES: frozenset[str] = frozenset({"foot", "actuator", "sensor"})
"""Optional problem tables this method honours (``[foot]`` concerns validation only;
``[actuator]`` and ``[sensor]`` add their lag to the loop, as a value or an interval)."""

INTERVAL_START_FRACTIONS: tuple[float, ...] = (0.0, 0.25, 0.1, 0.4, 0.02, 0.7, 1.0, 0.05)
"""Starts: closed-form single-K optima at ``K = K_min (K_max/K_min)^t`` for these ``t``.
Measured on 120 random problems with ``K_max/K_min`` up to 100, each start alone with its full
exchange: ``t = 0.25`` never trailed the best of all eight by more than 1e-6, ``t = 0`` did
three times, twice without settling (so the next start runs) and once settled at a local
optimum 1.7e-4 below (as the previous default of three starts did). ``t = 0`` stays first: it
reproduces the paper case's gains to the last bit."""

_SHORTFALLS = (1e-6, 3e-7, 1e-7, 3e-8, 1e-8)
_SPLITS = (1.5, 3.0, 6.0, 20.0)
"""Nominal designs: the declustered closed-form family tried beside the NLP's answer."""

_EXCHANGE_RTOL = 1e-9
_SCREEN_ITER = 40
"""Iteration cap of the screening solve of every start after the first (screening solves that
converge take 10-40 iterations on the benchmark robots; a start heading for a poor local
optimum runs into IPOPT's limit of 300)."""
_ESCALATE_ITER = 3000
_LAG_SAMPLES = 5
"""Lag time constants per lag interval at which the search certifies a candidate (the ends and
evenly spaced interior values)."""
_LAG_STARTS = 4

WEAK_RATE = 1e-3
"""A certified rate below this fraction of the rate scale ``w(K_min)`` is no answer yet: the
search escalates (more starts and iterations, the global phase) and keeps the best of all."""
_GLOBAL_POP = 24
_GLOBAL_GEN = 60
_GLOBAL_K = 48


@dataclass(frozen=True, slots=True)
class _Judged:
    """What the search knows about one candidate: its worst certificate over the lag values
    searched (the certificate itself for fixed lags)."""

    certificate: IntervalCertificate
    rate: float
    lags: dict[str, float]
    exact: bool


class _IntervalExchange(StiffnessNodes):
    """Nodes, certificate and NLP of the K-interval problem."""

    def __init__(self, problem: Problem) -> None:
        super().__init__(problem)
        self.scaling = NLPScaling.for_loop(self.loop, problem.interval)
        self.model = self.loop.model
        grids = [np.linspace(lo, hi, _LAG_SAMPLES) for lo, hi in self.lag_ranges.values()]
        self.lag_values = [dict(zip(self.lag_ranges, c, strict=True))
                           for c in itertools.product(*grids)] or [{}]
        self._loops = {tuple(lv.items()): self._loop_at(lv) for lv in self.lag_values}
        self.certificate_failures = 0

    def _loop_at(self, lags: dict[str, float]) -> Loop:
        if not lags:
            return self.loop
        values = dict(self.loop.values)
        values.update(lags)
        return Loop.of(self.loop.model, values)

    def solve(self, points: tuple[Point, ...], gains: Gains, a: float, *,
              max_iter: int | None = None) -> NLPSolution:
        p = self.problem
        warm = len(points) > len(self.initial_points)  # an exchange round: a near-optimal start
        nlp = decay_nlp(len(points), model=self.model, max_iter=max_iter or p.solver.max_iter,
                        tol=p.solver.tol, warm=warm)
        b = p.bounds
        sol = nlp.solve(np.array(points), gains, a, scaling=self.scaling,
                        f1_range=(b.f1_min, b.f1_max), f2_range=(b.f2_min, b.f2_max),
                        k_range=(b.k_min, b.k_max))
        # IPOPT meets a bound only to its tolerance: certify gains exactly within the bounds
        return sol if sol.gains is None else replace(sol, gains=b.clip(sol.gains))

    def screen(self, points: tuple[Point, ...], gains: Gains, a: float) -> NLPSolution:
        cap = min(_SCREEN_ITER, self.problem.solver.max_iter)
        return self.solve(points, gains, a, max_iter=cap)

    def judge(self, gains: Gains) -> _Judged | None:
        """The worst exact K-interval certificate over the lag values searched; None if the
        exact test could not settle these gains (a CertificateError: another candidate)."""
        worst: _Judged | None = None
        for lv in self.lag_values:
            try:
                cert = certify_interval(self._loops[tuple(lv.items())], gains,
                                        self.problem.interval)
            except CertificateError:
                self.certificate_failures += 1
                return None
            if worst is None or cert.decay_rate < worst.rate:
                worst = _Judged(cert, cert.decay_rate, lv, exact=not self.lag_ranges)
        return worst

    def evaluate(self, gains: Gains) -> Evaluation:
        judged = self.judge(gains)
        if judged is None:
            return Evaluation(-math.inf, None, None)
        cert, iv = judged.certificate, self.problem.interval
        if self.lag_ranges:
            point = self.point(cert.worst_case_K, judged.lags)
        else:
            quartic_interior = cert.binding == "D3" and iv.K_min < cert.worst_case_K < iv.K_max
            generic = (not self.loop.quartic and cert.binding.startswith("D")
                       and iv.K_min < cert.worst_case_K < iv.K_max)
            point = self.point(cert.worst_case_K) if (quartic_interior or generic) else None
        return Evaluation(judged.rate, point, judged)

    def start_evaluate(self, gains: Gains) -> Evaluation:
        """The starting rate of a start: the float stage of the certificate (the exact test
        would confirm the same number; only ``start_rate`` uses it)."""
        if self.lag_ranges or not self.loop.quartic:
            return self.evaluate(gains)
        rate = float_interval_rate(self.loop, gains, self.problem.interval)
        return Evaluation(rate, None, None)

    def settled(self, candidates: list[Candidate]) -> bool:
        """Whether a converged, certified-stable candidate meets its NLP value and is the best
        certified so far (an exchange round that ends at a poorer local optimum than an earlier
        round's certificate settles nothing: on near-degenerate robots a round can fall from a
        certified 9e-4 1/s to a converged 4e-7)."""
        best = max((c.evaluation.rate for c in candidates if c.evaluation.payload is not None),
                   default=-math.inf)
        for c in candidates:
            ev = c.evaluation
            if (c.solution.status in CONVERGED and ev.payload is not None and ev.rate > 0.0
                    and c.solution.decay_rate - ev.rate <= 1e-6 * self.upper + 1e-6 * abs(
                        ev.rate) and ev.rate >= best - 1e-6 * abs(best)):
                return True
        return False

    def exchange(self, *, screen: bool = True, max_iter: int | None = None) -> Exchange:
        def solve(points: tuple[Point, ...], gains: Gains, a: float) -> NLPSolution:
            return self.solve(points, gains, a, max_iter=max_iter)

        return Exchange(
            initial_points=self.initial_points, solve=solve, evaluate=self.evaluate,
            add_point=self.add_point, start_rate=self.start_rate,
            tolerance=_EXCHANGE_RTOL * self.upper, rounds=self.problem.solver.exchange_rounds,
            screen=self.screen if (screen and self.loop.quartic) else None,
            settled=self.settled if self.loop.quartic else None, rerun=False,
            start_evaluate=self.start_evaluate,
        )


def _judged(c: Candidate) -> _Judged:
    return c.evaluation.payload


def _cert(c: Candidate) -> IntervalCertificate:
    return _judged(c).certificate


def closed_form_starts(problem: Problem, fractions: tuple[float, ...]) -> list[Gains]:
    """Closed-form single-K optima of the problem's robot at ``K_min (K_max/K_min)^t``.

    Parameters
    ----------
    problem : Problem
        The problem.
    fractions : tuple of float
        The ``t`` values.

    Returns
    -------
    list of Gains
        One start per fraction (one for a nominal interval).
    """
    iv = problem.interval
    rho = iv.K_max / iv.K_min
    fr = (0.0,) if iv.nominal else fractions
    return [nominal_optimum(problem.robot, iv.K_min * rho**t) for t in fr]


def _closed_form(problem: Problem, ix: _IntervalExchange,
                 nlp: Candidate) -> list[tuple[Candidate, str]]:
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
            judged = ix.judge(gains)
            if judged is None:
                continue
            sol = replace(nlp.solution, gains=gains)
            out.append((Candidate(sol, Evaluation(judged.rate, None, judged), nlp.points),
                        "closed-form"))
    return out


def _polish(problem: Problem, ix: _IntervalExchange, cand: Candidate) -> tuple[Candidate, str]:
    """A batched compass search on the gains near the NLP's optimum, maximising the float
    certified rate, then the exact certificate of the best few (paper's loop only).

    Needed only where the certificate of the NLP's gains falls short of the NLP's own value:
    at an optimum with a double root, the solver's residual of ~1e-14 costs ~1e-7 of the rate
    (square-root sensitivity: a perturbation splits the double root into two real roots or a
    complex pair, depending on its direction). Moving each gain by a relative step of 1e-8 down
    to 1e-15, both ways, finds floats whose roots split the harmless way. The search stops
    once a round's best float rate reaches the NLP's own rate, and the candidates are
    certified best first until the exact test confirms one at its float rate.
    """
    cert, sol = _cert(cand), cand.solution
    if not ix.loop.quartic or (sol.decay_rate - cert.decay_rate
                               <= _EXCHANGE_RTOL * ix.upper):
        return cand, "nlp"
    # only rates above the certificate matter, and none exceeds the NLP's optimum
    lower = cert.decay_rate
    upper = max(sol.decay_rate, cert.refuted_rate) + 1e-9 * abs(cert.decay_rate)
    b = problem.bounds
    found = polish_candidates(problem.robot, cand.gains, problem.interval, lower=lower,
                              upper=upper, bounds=(np.array([b.f1_min, b.f2_min, b.k_min]),
                                                   np.array([b.f1_max, b.f2_max, b.k_max])),
                              target=sol.decay_rate, centre_rate=cert.decay_rate, rtol=1e-13)
    best, best_cert = cand, cert
    for gains, rate in found:
        if gains == cand.gains:
            continue
        judged = ix.judge(gains)
        if judged is not None and judged.rate > best_cert.decay_rate:
            best_cert = judged.certificate
            best = Candidate(replace(sol, gains=gains), Evaluation(judged.rate, None, judged),
                             cand.points)
            if judged.rate >= rate - 1e-12 * abs(rate):
                break  # the exact test confirms the float ranking's best: the rest rank lower
    return (best, "nlp+polish") if best is not cand else (cand, "nlp")


def _sampled_rates(loop: Loop, G: np.ndarray, Ks: np.ndarray) -> np.ndarray:
    """Worst sampled decay rate over ``Ks`` of each row of gains ``G`` (float roots)."""
    from synth.model.loop import decay_rates_of, polynomial_roots

    out = np.empty(len(G))
    for i, g in enumerate(G):
        c = loop.coefficients(Gains(*g), Ks)
        out[i] = float(np.min(decay_rates_of(polynomial_roots(c))))
    return out


def global_start(problem: Problem, loops: list[Loop], starts: list[Gains], *,
                 seed: int = 0) -> Gains | None:
    """A global phase: differential evolution of the worst sampled decay rate over log-gains
    (the stiffness interval on a geometric grid, every loop given), seeded with the starts.

    Parameters
    ----------
    problem : Problem
        The problem (interval and gain bounds).
    loops : list of Loop
        Loops the gains must hold on (one, or one per lag value searched).
    starts : list of Gains
        Gains that span the search box (each side widened by 100).
    seed : int, optional
        Seed.

    Returns
    -------
    Gains or None
        The best gains found, or None if none was stable at the samples.
    """
    from scipy.optimize import differential_evolution

    iv, b = problem.interval, problem.bounds
    Ks = np.geomspace(iv.K_min, iv.K_max, _GLOBAL_K) if not iv.nominal else np.array([iv.K_min])
    box = log_gain_box(starts, spread=100.0)

    def objective(x: np.ndarray) -> float:
        g = np.exp(x)
        gains = Gains(*(float(v) for v in g))
        if not b.contains(gains):
            return 1e6
        return -float(min(_sampled_rates(lp, g[None], Ks)[0] for lp in loops))

    res = differential_evolution(objective, box, popsize=_GLOBAL_POP // 3 + 1,
                                 maxiter=_GLOBAL_GEN, seed=seed, tol=1e-10, polish=False,
                                 init="sobol")
    if not np.all(np.isfinite(res.x)) or -res.fun <= 0.0:
        return None
    return b.clip(Gains(*(float(v) for v in np.exp(res.x))))


@dataclass(frozen=True, slots=True)
class IntervalSearch:
    """The search's answer before the reported analysis: gains and the search's own judge.

    Parameters
    ----------
    candidate : Candidate
        The chosen candidate (its solve and evaluation).
    source : str
        ``"nlp"``, ``"nlp+polish"`` or ``"closed-form"``.
    certificate : IntervalCertificate
        The worst exact K-interval certificate over the lag values searched (for fixed lags:
        the certificate itself; for lag intervals a search measure, not a proof over the lag
        interval).
    run_solves : int
        NLP solves run.
    run_iterations : int
        IPOPT iterations.
    escalated : tuple of str
        Escalation stages run (``"starts"``, ``"iterations"``, ``"global"``).
    wall_time : float
        Time taken, s.
    """

    candidate: Candidate
    source: str
    certificate: IntervalCertificate
    run_solves: int
    run_iterations: int
    escalated: tuple[str, ...]
    wall_time: float

    @property
    def gains(self) -> Gains:
        """The gains found."""
        return self.candidate.gains

    @property
    def decay_rate(self) -> float:
        """The search's worst certified rate over the K interval and lag values searched."""
        return _judged(self.candidate).rate


class _LazyStarts(Sequence[Gains]):
    """The closed-form starts, each computed when first asked for: a first start whose exchange
    settles leaves the others unused."""

    def __init__(self, problem: Problem, fractions: tuple[float, ...]) -> None:
        iv = problem.interval
        self._robot, self._K_min, self._rho = problem.robot, iv.K_min, iv.K_max / iv.K_min
        self._fractions = (0.0,) if iv.nominal else fractions
        self._made: dict[int, Gains] = {}

    def __len__(self) -> int:
        return len(self._fractions)

    def _start(self, i: int) -> Gains:
        if i not in self._made:
            t = self._fractions[i]
            self._made[i] = nominal_optimum(self._robot, self._K_min * self._rho**t)
        return self._made[i]

    @overload
    def __getitem__(self, i: int) -> Gains: ...

    @overload
    def __getitem__(self, i: slice) -> list[Gains]: ...

    def __getitem__(self, i: int | slice) -> Gains | list[Gains]:
        if isinstance(i, slice):
            return [self._start(j) for j in range(len(self))[i]]
        return self._start(range(len(self))[i])


def _starts(problem: Problem, ix: _IntervalExchange, count: int) -> Sequence[Gains]:
    if ix.loop.quartic:
        return _LazyStarts(problem, INTERVAL_START_FRACTIONS[:count])
    # lags make the landscape multimodal (on the paper's robot with ta in [0.01, 0.03] s half
    # the closed-form starts end at 1.688 1/s, half at 1.789): every start runs
    starts = closed_form_starts(problem, INTERVAL_START_FRACTIONS[:max(count, _LAG_STARTS)])
    # a loop with lags: the paper-loop design of the same robot first (its gains are close for
    # short lags, and a continuation start for long ones), then the closed forms
    base = replace(problem, actuator=None, sensor=None)
    try:
        design = interval_search(base, strict=False).gains
    except SolverError:
        return starts
    return [design, *starts]


def _chosen(problem: Problem, ix: _IntervalExchange, run: ExchangeRun,
            strict: bool) -> list[tuple[Candidate, str]]:
    pool: list[tuple[Candidate, str]] = [
        (c, "nlp") for c in run.candidates
        if c.evaluation.payload is not None and problem.bounds.contains(c.gains)]
    if ix.narrow and pool and ix.loop.quartic:
        # a nominal design, or nearly: try the declustered closed forms
        pool += _closed_form(problem, ix, max((c for c, _ in pool),
                                              key=lambda c: c.evaluation.rate))
    stable = [(c, s) for c, s in pool if c.evaluation.rate > 0.0]
    converged = [(c, s) for c, s in stable if c.solution.status in CONVERGED]
    return converged if (strict or converged) else stable


def interval_search(problem: Problem, *, strict: bool = True) -> IntervalSearch:
    """The search of :func:`synthesize_interval` without the reported analysis.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval, gain bounds, solver options, optional lags.
    strict : bool, optional
        Only gains from converged solves (default).

    Returns
    -------
    IntervalSearch
        The gains and the search's judge of them.

    Raises
    ------
    SolverError
        If every stage, escalation included, finds no certified stabilising gains.
    """
    t0 = time.perf_counter()
    ix = _IntervalExchange(problem)
    opts = problem.solver
    starts = _starts(problem, ix, opts.starts)
    run = multi_start(ix.exchange(), starts)
    escalated: list[str] = []
    chosen = _chosen(problem, ix, run, strict)
    cap = escalated_iterations(opts)
    if _weak(chosen, ix):
        # escalate on our own before any failure: every start, ten times the iterations
        escalated += ["starts"] + (["iterations"] if cap > opts.max_iter else [])
        more = closed_form_starts(problem, INTERVAL_START_FRACTIONS)
        run = merge_runs(run, multi_start(ix.exchange(screen=False, max_iter=cap), more))
        chosen = _chosen(problem, ix, run, strict)
    if _weak(chosen, ix):
        escalated.append("global")
        g = global_start(problem, list(ix._loops.values()),
                         closed_form_starts(problem, INTERVAL_START_FRACTIONS))
        if g is not None:
            run = merge_runs(run, multi_start(ix.exchange(screen=False, max_iter=cap), [g]))
            chosen = _chosen(problem, ix, run, strict)
            if not chosen and not strict:
                judged = ix.judge(g)
                if judged is not None and judged.rate > 0.0:
                    sol = NLPSolution(g, judged.rate, SolverStatus.LIMITED, "global phase", 0)
                    chosen = [(Candidate(sol, Evaluation(judged.rate, None, judged),
                                         ix.initial_points), "global")]
    if not chosen:
        statuses = ", ".join(sorted(set(run.statuses))) or "failed"
        raise SolverError(no_gains_message(problem, statuses, ix.certificate_failures),
                          status=SolverStatus.FAILED)
    best, source = max(chosen, key=lambda cs: cs[0].evaluation.rate)
    if source == "nlp":
        best, source = _polish(problem, ix, best)
    return IntervalSearch(best, source, _cert(best), run.solves, run.iterations,
                          tuple(escalated), time.perf_counter() - t0)


def _weak(chosen: list[tuple[Candidate, str]], ix: _IntervalExchange) -> bool:
    """No candidate, or none certified above :data:`WEAK_RATE` of the rate scale."""
    return not chosen or max(c.evaluation.rate for c, _ in chosen) < WEAK_RATE * ix.upper


def escalated_iterations(options: SolverOptions) -> int:
    """Iteration limit of the escalation stages.

    Ten times the default limit (3000) when the problem keeps IPOPT's default of 300 or more;
    a limit set below the default is the user's cap and is kept.

    Parameters
    ----------
    options : SolverOptions
        The problem's solver options.

    Returns
    -------
    int
        The limit.
    """
    if options.max_iter < SolverOptions().max_iter:
        return options.max_iter
    return max(_ESCALATE_ITER, 10 * options.max_iter)


def no_gains_message(problem: Problem, statuses: str, certificate_failures: int = 0) -> str:
    """The failure message of the interval synthesis, after every escalation stage.

    It suggests only remedies that can help: the gain bounds when they are stated, and
    otherwise says what was tried (narrowing or widening the interval is never suggested:
    a search that fails on one interval may succeed on a wider one).

    Parameters
    ----------
    problem : Problem
        The problem.
    statuses : str
        Solver outcomes seen.
    certificate_failures : int, optional
        Candidates the exact test could not settle.

    Returns
    -------
    str
        The message.
    """
    cap = escalated_iterations(problem.solver)
    limit = (f"up to {cap} iterations a solve" if cap > problem.solver.max_iter else
             f"your limit of {cap} iterations a solve ([solver] max_iter; raise it or leave it "
             "at its default to let synth escalate)")
    tried = ("every closed-form start with " + limit + " and a global differential-evolution "
             "phase were tried")
    extra = (f"; the exact test could not settle {certificate_failures} candidate(s)"
             if certificate_failures else "")
    remedy = ("Widen the gain bounds in [bounds]: they may exclude every stabilising gain."
              if problem.bounds.active else
              "Please report this problem: stabilising gains may exist that synth did not "
              "find.")
    return (f"synthesis found no certified robustly stabilising gains for {problem.name!r} "
            f"(solver outcomes: {statuses}; {tried}{extra}). {remedy}")


def synthesize_interval(problem: Problem, *, strict: bool = True) -> SynthesisResult:
    """Maximise the certified worst-case decay rate over the stiffness interval of one robot.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval, gain bounds and solver options, optional ``[actuator]`` and
        ``[sensor]`` lags; no ``[uncertainty]`` (use :func:`synth.synthesize`, which picks the
        method from the problem).
    strict : bool, optional
        Raise unless a solve converged (default). ``False`` also accepts gains from a solve
        that hit a limit (``result.converged`` is then False).

    Returns
    -------
    SynthesisResult
        Gains with their exact certificate (:func:`synth.analyze` of the problem).

    Raises
    ------
    ParameterError
        If the problem has a table this method cannot honour (or, for a lag interval, while
        :func:`synth.analyze` cannot certify one).
    SolverError
        If no (converged, with ``strict``) solve gives certified robustly stabilising gains.
    """
    refuse_unhonoured(problem, TABLES, by="synthesize_interval",
                      use="synth.synthesize(problem), which picks the method from the problem")
    t0 = time.perf_counter()
    found = interval_search(problem, strict=strict)
    best = found.candidate
    # fixed lags: the search's exact certificate is the problem's; lag intervals: analyze's
    cert: Any = None if problem.lag_ranges else found.certificate
    analysis = analyze(problem, best.gains, certificate=cert, regions=False)
    stats = SolverStats(status=best.solution.status, return_status=best.solution.return_status,
                        solves=found.run_solves, iterations=found.run_iterations,
                        wall_time=time.perf_counter() - t0)
    return SynthesisResult(problem=problem, gains=best.gains, analysis=analysis, method=METHOD,
                           stats=stats, source=found.source,
                           solver_decay_rate=best.solution.decay_rate, points=best.points)
