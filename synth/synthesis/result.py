"""The one result type of every synthesis method."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from synth.analysis.analyze import Analysis, DecayCertificate
from synth.analysis.conditions import ZeroDynamicsCheck
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.status import SolverStats

__all__ = ["SynthesisResult"]


@dataclass(frozen=True, slots=True)
class SynthesisResult:
    """Certified result of a synthesis, whatever the method.

    Every number a result reports comes from :attr:`analysis`, the certification of exactly
    the floats in :attr:`gains` (:func:`synth.analyze`), never from a solver's own value.

    Parameters
    ----------
    problem : Problem
        The problem solved.
    gains : Gains
        Synthesized gains, full precision.
    analysis : Analysis
        Certificates of ``gains`` for everything the problem states.
    method : str
        Name of the synthesis method (see :data:`synth.synthesis.methods.METHODS`).
    stats : SolverStats
        What the solvers did: status of the producing solve, solves, iterations, wall time.
    source : str, optional
        Where the gains came from within the method: ``"nlp"``; ``"nlp+polish"`` after a
        derivative-free polish of the certified rate; ``"global"`` for the global phase's
        point itself (sampled data); ``"closed-form"`` for a nominal design's
        declustered closed form; ``"lmi"`` or ``"start"`` for the inner approximation;
        ``"best-achievable"`` for a composed sampled-data design found by maximising a
        failing goal with the others held (a derivative-free search, certified like any).
    solver_decay_rate : float, optional
        The solver's own value of the decay rate, 1/s (for comparison only; NaN if none).
    points : tuple of tuple of float, optional
        Scenarios of the final NLP, each ``(K, Mgl, J1, J2)`` (N m/rad, N m/rad, kg m^2,
        kg m^2): the stiffness nodes of a K-interval problem, or box points.
    sampled_decay_rate : float, optional
        Smallest decay rate found by sampling and local search, 1/s: an upper bound on the true
        robust rate (NaN when the method does not sample).
    continuous_design : ContinuousDesign or None, optional
        For a sampled-data problem: the continuous-time design run at the problem's period
        (:func:`synth.synthesis.sampled.continuous_design`), the comparison the method made.
    """

    problem: Problem
    gains: Gains
    analysis: Analysis
    method: str
    stats: SolverStats
    source: str = "nlp"
    solver_decay_rate: float = math.nan
    points: tuple[tuple[float, ...], ...] = ()
    sampled_decay_rate: float = math.nan
    continuous_design: Any = None

    @property
    def certificate(self) -> DecayCertificate:
        """The decay-rate certificate of :attr:`gains` (``analysis.certificate``)."""
        return self.analysis.certificate

    @property
    def certified_decay_rate(self) -> float:
        """Certified worst-case decay rate, 1/s."""
        return self.analysis.certified_decay_rate

    @property
    def upper_bound(self) -> float:
        """Largest rate any gains could reach on the problem, 1/s."""
        return self.analysis.upper_bound

    @property
    def gap(self) -> float:
        """``upper_bound - certified_decay_rate``, 1/s."""
        return self.analysis.gap

    @property
    def zero_dynamics(self) -> ZeroDynamicsCheck | None:
        """Eq. 20 and Eq. 30 for :attr:`gains`."""
        return self.analysis.zero_dynamics

    def with_regions(self) -> SynthesisResult:
        """The result with the pole-region certificates of its gains (damping, |s|,
        fragility; :func:`synth.analysis.analyze.with_regions`), computed now if missing.

        Returns
        -------
        SynthesisResult
            A copy whose ``analysis.regions`` is filled where the loop is modelled.
        """
        from dataclasses import replace

        from synth.analysis.analyze import with_regions

        return replace(self, analysis=with_regions(self.analysis))

    @property
    def converged(self) -> bool:
        """Whether the producing solve met its tolerances."""
        return self.stats.converged
