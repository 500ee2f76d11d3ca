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

from synth.problem import Problem
from synth.synthesis.methods import METHODS, Method, select_method
from synth.synthesis.result import SynthesisResult

__all__ = ["METHODS", "Method", "SynthesisResult", "select_method", "synthesize",
           "synthesize_limited"]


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
    return select_method(problem).run(problem, strict=True)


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
    return select_method(problem).run(problem, strict=False)
