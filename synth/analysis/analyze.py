"""One analysis call: certify given gains for everything a problem states.

:func:`analyze` picks the certificate from the problem, as :func:`synth.synthesize` picks the
synthesis method: the exact K-interval certificate (:mod:`synth.analysis.certificate`) for one
robot, the box certificate (:mod:`synth.analysis.box_certificate`) when the problem has an
``[uncertainty]`` table. A table is never ignored: a problem whose tables no certificate here
can honour is refused with a message naming them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from synth.analysis.box_certificate import BoxCertificate, certify_box
from synth.analysis.certificate import IntervalCertificate, certify_interval
from synth.analysis.conditions import ZeroDynamicsCheck, check_zero_dynamics
from synth.analysis.goals import GoalAnalysis, goal_analysis
from synth.analysis.sampled_certificate import SampledAnalysis, SampledCertificate
from synth.errors import ParameterError
from synth.model.parameters import Gains, Robot
from synth.problem import Problem

__all__ = ["ANALYSED_TABLES", "Analysis", "DecayCertificate", "analyze", "worst_gravity_robot"]

ANALYSED_TABLES: frozenset[str] = frozenset({"uncertainty", "foot", "implementation", "goals"})
"""Optional problem tables :func:`analyze` honours. ``[foot]`` is used by the time-domain
validation (:mod:`synth.analysis.time_response`), which a certificate of the loop's roots does
not depend on."""

DecayCertificate = IntervalCertificate | BoxCertificate | SampledCertificate
"""The decay-rate certificates an :class:`Analysis` may hold."""


@dataclass(frozen=True, slots=True)
class Analysis:
    """Every certified number synth gives for fixed gains on a problem.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        The gains analysed (their exact binary values were certified).
    certificate : IntervalCertificate, BoxCertificate or SampledCertificate
        Certificate of the worst-case decay rate over everything the problem states (with an
        ``[implementation]`` table: of the sampled-data loop).
    zero_dynamics : ZeroDynamicsCheck
        Eq. 20 and Eq. 30 for the gains (with an uncertainty box: for its largest Mgl, where
        both bind).
    wall_time : float
        Time taken, s.
    sampled : SampledAnalysis or None, optional
        With an ``[implementation]`` table: the continuous-time certificate of the same gains,
        the largest stable period and the continuous design's rate at this period
        (:mod:`synth.analysis.sampled_certificate`).
    goal_cache : list, optional
        Holder of the :class:`~synth.analysis.goals.GoalAnalysis` (see :attr:`goals`): empty
        until it is computed. :func:`analyze` fills it for problems with ``[goals]``.
    """

    problem: Problem
    gains: Gains
    certificate: DecayCertificate
    zero_dynamics: ZeroDynamicsCheck
    wall_time: float
    sampled: SampledAnalysis | None = None
    goal_cache: list = field(default_factory=list, repr=False, compare=False)

    @property
    def goals(self) -> GoalAnalysis | None:
        """Worst-case damping, largest |s|, fragility and each ``[goals]`` goal, certified
        (:func:`synth.analysis.goals.goal_analysis`), over the ``[uncertainty]`` box too when
        only M, g or l are uncertain; None (without ``[goals]``) for boxes with uncertain J1 or
        J2 and for tables these certificates do not model (such as ``[implementation]``).
        Computed on first use (records always use it), then kept."""
        if not self.goal_cache:
            p = self.problem
            box = p.uncertainty
            fixed_j = box is None or not any(n in ("J1", "J2") for n in box.uncertain)
            other = set(p.tables) - {"foot", "goals", "uncertainty"}  # e.g. [implementation]
            self.goal_cache.append(
                goal_analysis(p, self.gains) if p.goals is not None or (fixed_j and not other)
                else None)
        return self.goal_cache[0]

    @property
    def computed_goals(self) -> GoalAnalysis | None:
        """The goal analysis if it has been computed already (always with ``[goals]``), else
        None; unlike :attr:`goals` it never starts the computation."""
        return self.goal_cache[0] if self.goal_cache else None

    @property
    def method(self) -> str:
        """Name of the decay-rate certificate's method."""
        return self.certificate.method

    @property
    def certified_decay_rate(self) -> float:
        """Certified worst-case decay rate, 1/s (NaN if nothing could be certified); with a
        ``[goals]`` gain tolerance, over the gain box as well."""
        g = self.problem.goals
        if g is not None and g.gain_tolerance is not None and self.goals is not None:
            return min(self.certificate.decay_rate, self.goals.decay.value)
        return self.certificate.decay_rate

    @property
    def robustly_stable(self) -> bool:
        """Whether the gains are proven to stabilise everything the problem states."""
        return self.certificate.robustly_stable and self.certified_decay_rate > 0

    @property
    def upper_bound(self) -> float:
        """Largest rate any gains could reach on the problem, 1/s (the foot-mode bound)."""
        return self.certificate.upper_bound

    @property
    def gap(self) -> float:
        """``upper_bound - certified_decay_rate``, 1/s."""
        return self.upper_bound - self.certified_decay_rate

    @property
    def relative_gap(self) -> float:
        """``gap / upper_bound``."""
        return self.gap / self.upper_bound if self.upper_bound > 0 else math.nan


def worst_gravity_robot(problem: Problem) -> Robot:
    """The robot with the largest Mgl the problem allows (the problem's robot without a box).

    Eq. 20 and Eq. 30 bind at the largest Mgl; J1 and J2 do not enter them.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    Robot
        M, g and l at the top of their intervals, J1 and J2 of the nominal robot.
    """
    box, r = problem.uncertainty, problem.robot
    if box is None:
        return r
    return Robot(M=box.M[1], g=box.g[1], l=box.l[1], J1=r.J1, J2=r.J2)


def _check_tables(problem: Problem) -> None:
    extra = [t for t in problem.tables if t not in ANALYSED_TABLES]
    if extra:
        raise ParameterError(
            f"{problem.name!r}: no certificate here honours the [{'], ['.join(extra)}] table(s); "
            "synth never ignores a table. Remove the table, or use a synth version that "
            "supports it."
        )


def analyze(problem: Problem, gains: Gains, *,
            certificate: DecayCertificate | None = None,
            goals: GoalAnalysis | None = None) -> Analysis:
    """Certify ``gains`` for everything ``problem`` states.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval and optional tables.
    gains : Gains
        Controller gains.
    certificate : IntervalCertificate or BoxCertificate, optional
        A decay-rate certificate already computed for exactly these gains on this problem
        (synthesis methods pass theirs); it is checked to match, then reused.
    goals : GoalAnalysis, optional
        A goal analysis already computed for exactly these gains on this problem; reused.
        Without one, it is computed here for problems with ``[goals]``, and on first use of
        ``Analysis.goals`` otherwise (fragility, damping and |s| are always available).

    Returns
    -------
    Analysis
        The certificates; ``analysis.certified_decay_rate`` is the proven worst case.

    Raises
    ------
    ParameterError
        If the problem has a table no certificate honours, or the gains are not Gains.
    """
    if not isinstance(problem, Problem):
        raise ParameterError(f"analyze expects a synth.Problem, got {type(problem).__name__}.")
    if not isinstance(gains, Gains):
        raise ParameterError(f"analyze expects synth.Gains, got {type(gains).__name__}.")
    _check_tables(problem)
    t0 = time.perf_counter()
    if problem.implementation is not None:
        return _analyze_sampled(problem, gains, certificate, t0)
    cert: DecayCertificate
    expected = BoxCertificate if problem.uncertainty is not None else IntervalCertificate
    if certificate is not None:
        same_plant = (certificate.robot == problem.robot
                      if isinstance(certificate, IntervalCertificate)
                      else certificate.box == problem.uncertainty)
        if not (isinstance(certificate, expected) and certificate.gains == gains
                and certificate.interval == problem.interval and same_plant):
            raise ParameterError(
                f"the certificate passed to analyze is not a {expected.__name__} of these gains "
                "on this problem's interval. Leave certificate out to compute it."
            )
        cert = certificate
    elif problem.uncertainty is not None:
        cert = certify_box(problem.uncertainty, gains, problem.interval)
    else:
        cert = certify_interval(problem.robot, gains, problem.interval)
    zd = check_zero_dynamics(worst_gravity_robot(problem), gains, problem.interval)
    if goals is not None and goals.gains != gains:
        raise ParameterError("the goal analysis passed to analyze is not of these gains.")
    if goals is None and problem.goals is not None:
        goals = goal_analysis(problem, gains)  # refuses [uncertainty] with [goals]
    return Analysis(problem=problem, gains=gains, certificate=cert, zero_dynamics=zd,
                    wall_time=time.perf_counter() - t0,
                    goal_cache=[] if goals is None else [goals])


def _analyze_sampled(problem: Problem, gains: Gains, certificate: DecayCertificate | None,
                     t0: float) -> Analysis:
    from synth.analysis.sampled_certificate import analyze_sampled

    if problem.goals is not None:
        raise ParameterError(
            f"{problem.name!r}: [implementation] with [goals] is not supported yet: the "
            "sampled-data certificate proves the decay rate of the loop that runs, but the goal "
            "certificates (gain tolerance, damping, |s|) are continuous-time. Drop one of the "
            "two tables; synth never ignores a table."
        )
    if problem.uncertainty is not None:
        raise ParameterError(
            f"{problem.name!r}: [implementation] with [uncertainty] is not supported: the "
            "sampled-data certificate covers the stiffness interval of one robot, and its matrix "
            "exponentials do not extend to a box of robot parameters. Drop one of the two "
            "tables (or certify the box's corner robots one by one)."
        )
    if certificate is not None and not isinstance(certificate, SampledCertificate):
        raise ParameterError("a problem with [implementation] needs a SampledCertificate; "
                             "leave certificate out to compute it.")
    sampled = analyze_sampled(problem, gains, certificate=certificate)
    zd = check_zero_dynamics(problem.robot, gains, problem.interval)
    return Analysis(problem=problem, gains=gains, certificate=sampled.certificate,
                    zero_dynamics=zd, wall_time=time.perf_counter() - t0, sampled=sampled)
