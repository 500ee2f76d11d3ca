"""Synthesis algorithms and the one entry point.

:func:`synthesize` picks the method from the problem (:func:`synth.synthesis.methods.
select_method`) and returns a :class:`SynthesisResult` whose numbers are the certificates of
exactly the gains it holds. The methods stay public for experts; each refuses a problem it
cannot honour, naming the call that can:

- :func:`synth.synthesis.interval.synthesize_interval`: one robot, a K interval;
- :func:`synth.synthesis.box.synthesize_box`: an ``[uncertainty]`` box;
- :func:`synth.synthesis.inner.inner_synthesis`: the convex inner approximation (no NLP).

Failure policy (the rockit habit): :func:`synthesize` raises :class:`~synth.errors.SolverError`
unless a converged solve gives certified gains; :func:`synthesize_limited` also returns gains
from a solve that hit a limit, marked ``result.converged == False``.
"""

from __future__ import annotations

import math

from synth.analysis.conditions import eq20_f1_bound
from synth.errors import SolverError
from synth.problem import Problem
from synth.status import SolverStatus
from synth.synthesis.methods import METHODS, Method, select_method
from synth.synthesis.result import SynthesisResult

__all__ = ["METHODS", "Method", "SynthesisResult", "refuse_unstabilisable_bounds",
           "select_method", "synthesize", "synthesize_limited"]


def synthesize(problem: Problem) -> SynthesisResult:
    """Synthesize gains that maximise the certified worst-case decay rate of ``problem``.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval, gain bounds, solver options and optional tables.

    Returns
    -------
    SynthesisResult
        Gains from a converged solve, with their certificates.

    Raises
    ------
    ParameterError
        If no method honours every table of the problem.
    SolverError
        If no converged solve gives certified gains.
    """
    method = select_method(problem)
    refuse_unstabilisable_bounds(problem)
    return method.run(problem, strict=True)


def synthesize_limited(problem: Problem) -> SynthesisResult:
    """Like :func:`synthesize`, but accept gains from a solve that hit an iteration limit.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval, gain bounds, solver options and optional tables.

    Returns
    -------
    SynthesisResult
        The best certified gains; ``result.converged`` says whether the solve converged.

    Raises
    ------
    ParameterError
        If no method honours every table of the problem.
    SolverError
        If no solve gives certified gains at all.
    """
    method = select_method(problem)
    refuse_unstabilisable_bounds(problem)
    return method.run(problem, strict=False)


def refuse_unstabilisable_bounds(problem: Problem) -> None:
    """Fail at once when the gain bounds exclude every stabilising gain (Eq. 20 at ``K_min``).

    Every loop synth builds (continuous or sampled-data, with or without lags) has the
    constant characteristic coefficient of the paper's quartic, ``k (a1 - a2 f1)`` up to a
    positive factor, and a stable loop needs it positive (for a sampled-data loop, the
    characteristic polynomial at z = 1 has its sign). With ``k >= 0`` that is Eq. 20,
    ``f1 > Mgl K / (K - Mgl)``, whose bound is largest at ``K_min``. So if ``f1_max`` does not
    exceed the bound at ``K_min`` of the nominal robot (a point every certificate covers), no
    gains within the bounds are robustly stable, and the escalated search would only confirm it
    slowly.

    Parameters
    ----------
    problem : Problem
        The problem.

    Raises
    ------
    SolverError
        If ``[bounds] f1_max`` is below the Eq. 20 bound at ``K_min`` (by more than its
        rounding, 1e-12 relative).
    """
    f1_max = problem.bounds.f1_max
    if math.isinf(f1_max):
        return
    K_min = problem.interval.K_min
    need = eq20_f1_bound(problem.robot, K_min)
    # a margin for the rounding of the bound: never refuse bounds that admit gains a hair above
    if f1_max <= need * (1.0 - 1e-12):
        raise SolverError(
            f"no stabilising gains exist within the gain bounds of {problem.name!r}: at "
            f"K = K_min = {K_min:g} N m/rad the zero dynamics need f1 > Mgl K/(K - Mgl) = "
            f"{need:.6g} N m/rad (Eq. 20; a stable loop needs its constant characteristic "
            f"coefficient k (a1 - a2 f1) > 0), but [bounds] f1_max = {f1_max:g}. Raise f1_max "
            f"above {need:.6g} N m/rad, or raise K_min.",
            status=SolverStatus.FAILED,
        )
