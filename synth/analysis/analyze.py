"""One analysis call: certify given gains for everything a problem states.

:func:`analyze` picks the certificate from the problem, as :func:`synth.synthesize` picks the
synthesis method: the exact K-interval certificate (:mod:`synth.analysis.certificate`, any
order) for one loop; the SOS box certificate (:func:`~synth.analysis.box_certificate.certify_box`)
for the paper's quartic with an ``[uncertainty]`` table; the Hermite-Bernstein shift test
(:func:`~synth.analysis.box_certificate.certify_loop_box`) for a loop with lags whose time
constants are intervals or whose robot parameters are uncertain. The pole-region certificates
(:mod:`synth.analysis.goals`) cover every continuous-time problem. A table is never ignored: a
problem whose tables no certificate here can honour is refused with a message naming them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from synth.analysis.box_certificate import (
    BoxCertificate,
    LoopBoxCertificate,
    certify_box,
    certify_loop_box,
)
from synth.analysis.certificate import IntervalCertificate, certify_interval
from synth.analysis.conditions import ZeroDynamicsCheck, check_zero_dynamics
from synth.analysis.goals import (
    GoalAnalysis,
    GoalCheck,
    fragility_certificates,
    goal_analysis,
    parameter_ranges,
)
from synth.analysis.sampled_certificate import SampledAnalysis, SampledCertificate
from synth.errors import ParameterError
from synth.model.parameters import Gains, Robot
from synth.problem import Problem
from synth.problem.honour import refuse_combination, refuse_unhonoured

__all__ = [
    "ANALYSED_TABLES",
    "Analysis",
    "DecayCertificate",
    "analyze",
    "with_regions",
    "worst_gravity_robot",
]

ANALYSED_TABLES: frozenset[str] = frozenset({"uncertainty", "foot", "implementation", "goals",
                                           "actuator", "sensor"})
"""Optional problem tables :func:`analyze` honours (combinations: see :func:`analyze`).
``[foot]`` is used by the time-domain validation (:mod:`synth.analysis.time_response`), which a
certificate of the loop's roots does not depend on."""

DecayCertificate = IntervalCertificate | BoxCertificate | LoopBoxCertificate | SampledCertificate
"""The decay-rate certificates an :class:`Analysis` may hold."""


@dataclass(frozen=True, slots=True)
class Analysis:
    """Every certified number synth gives for fixed gains on a problem, computed eagerly.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        The gains analysed (their exact binary values were certified).
    certificate : IntervalCertificate, BoxCertificate, LoopBoxCertificate or SampledCertificate
        Certificate of the worst-case decay rate over everything the problem states (with an
        ``[implementation]`` table: of the sampled-data loop).
    zero_dynamics : ZeroDynamicsCheck or None
        Eq. 20 and Eq. 30 for the gains (with an uncertainty box: for its largest Mgl, where
        both bind); None for a loop whose zero dynamics are not the paper's Eq. 19 (a sensor
        low-pass; an actuator lag leaves them unchanged).
    wall_time : float
        Time taken, s.
    regions : GoalAnalysis or None, optional
        The pole-region certificates of the loop (:func:`synth.analysis.goals.goal_analysis`):
        worst-case decay rate over the gain box of ``[goals] gain_tolerance``, damping ratio,
        largest |s|, fragility under gain error, and the verdict of each ``[goals]`` goal.
        None when they were not asked for (``analyze(..., regions=False)`` on a problem without
        ``[goals]``) or the problem is sampled-data (``[implementation]``).
    sampled : SampledAnalysis or None, optional
        With an ``[implementation]`` table: the continuous-time certificate of the same gains
        and the largest stable period (:mod:`synth.analysis.sampled_certificate`).
    """

    problem: Problem
    gains: Gains
    certificate: DecayCertificate
    zero_dynamics: ZeroDynamicsCheck | None
    wall_time: float
    regions: GoalAnalysis | None = None
    sampled: SampledAnalysis | None = None

    @property
    def goal_checks(self) -> tuple[GoalCheck, ...]:
        """Robust stability and each ``[goals]`` goal with its certified value (empty when
        :attr:`regions` is None)."""
        return () if self.regions is None else self.regions.goals

    @property
    def method(self) -> str:
        """Name of the decay-rate certificate's method."""
        return self.certificate.method

    @property
    def certified_decay_rate(self) -> float:
        """Certified worst-case decay rate, 1/s (NaN if nothing could be certified); with a
        ``[goals]`` gain tolerance, over the gain box as well."""
        g = self.problem.goals
        if g is not None and g.gain_tolerance is not None and self.regions is not None:
            return min(self.certificate.decay_rate, self.regions.decay.value)
        return self.certificate.decay_rate

    @property
    def robustly_stable(self) -> bool:
        """Whether the gains are proven to stabilise everything the problem states."""
        return self.certificate.robustly_stable and self.certified_decay_rate > 0

    @property
    def upper_bound(self) -> float | None:
        """Largest rate any gains could reach on the problem, 1/s, where a bound is proven
        (the foot-mode bound of the paper's loop); None otherwise."""
        return self.certificate.upper_bound

    @property
    def gap(self) -> float | None:
        """``upper_bound - certified_decay_rate``, 1/s (None without a proven bound)."""
        if self.upper_bound is None:
            return None
        return self.upper_bound - self.certified_decay_rate

    @property
    def relative_gap(self) -> float | None:
        """``gap / upper_bound`` (None without a proven bound)."""
        if self.upper_bound is None or self.gap is None:
            return None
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


_LAG_TABLES = ("actuator", "sensor")


def _check_tables(problem: Problem) -> None:
    refuse_unhonoured(problem, ANALYSED_TABLES, by="synth.analyze")
    if "implementation" in problem.tables:
        # the sampled-data certificates honour every combination of the analysed tables:
        # gain box, goals, [uncertainty], lag values and intervals (_analyze_sampled)
        return
    for lag in (t for t in _LAG_TABLES if t in problem.tables):
        refuse_combination(
            problem, (lag, "implementation"), by="synth.analyze",
            reason="the certificates of the [implementation] table do not model the lag's "
                   "extra state yet")
    if problem.lag_ranges and problem.implementation is not None:
        names = ", ".join(f"{n} in [{lo!r}, {hi!r}] s" for n, (lo, hi) in
                          problem.lag_ranges.items())
        raise ParameterError(
            f"{problem.name!r}: synth.analyze cannot yet certify an interval of lag time "
            f"constants ({names}); synth never ignores a table. Give one time constant, or "
            "certify the ends and a few interior values one by one.")


def _regions_modelled(problem: Problem) -> bool:
    """Whether the pole-region certificates model the problem's loop: every continuous-time
    loop (any order, with its parameter box and lag intervals)."""
    return problem.implementation is None


def _decay_kind(problem: Problem) -> type:
    """The decay certificate a continuous-time problem gets."""
    if problem.uncertainty is not None and problem.loop.quartic:
        return BoxCertificate
    if problem.uncertainty is not None or problem.lag_ranges:
        return LoopBoxCertificate
    return IntervalCertificate


def _same_plant(certificate: DecayCertificate, problem: Problem) -> bool:
    if isinstance(certificate, IntervalCertificate):
        return certificate.loop == problem.loop
    if isinstance(certificate, LoopBoxCertificate):
        ranges = tuple((n, float(lo), float(hi)) for n, lo, hi in parameter_ranges(problem))
        return certificate.loop == problem.loop and certificate.parameters == ranges
    return certificate.box == problem.uncertainty


def analyze(problem: Problem, gains: Gains, *,
            certificate: DecayCertificate | None = None,
            regions: GoalAnalysis | bool | None = None) -> Analysis:
    """Certify ``gains`` for everything ``problem`` states.

    Parameters
    ----------
    problem : Problem
        Robot, stiffness interval and optional tables.
    gains : Gains
        Controller gains.
    certificate : DecayCertificate, optional
        A decay-rate certificate already computed for exactly these gains on this problem
        (synthesis methods pass theirs); it is checked to match, then reused.
    regions : GoalAnalysis or bool, optional
        The pole-region certificates (damping, |s|, fragility, goals): a
        :class:`~synth.analysis.goals.GoalAnalysis` already computed for these gains (reused),
        ``True`` (default: compute them wherever the loop is modelled) or ``False`` (only when
        ``[goals]`` needs them: for batch work that wants the decay rate alone).

    Returns
    -------
    Analysis
        The certificates; ``analysis.certified_decay_rate`` is the proven worst case.

    Raises
    ------
    ParameterError
        If the problem has a table (or a combination) no certificate honours, or the gains are
        not Gains.
    """
    if not isinstance(problem, Problem):
        raise ParameterError(f"analyze expects a synth.Problem, got {type(problem).__name__}.")
    if not isinstance(gains, Gains):
        raise ParameterError(f"analyze expects synth.Gains, got {type(gains).__name__}.")
    _check_tables(problem)
    t0 = time.perf_counter()
    if problem.implementation is not None:
        return _analyze_sampled(problem, gains, certificate, t0, regions)
    cert: DecayCertificate
    expected = _decay_kind(problem)
    if certificate is not None:
        if not (isinstance(certificate, expected) and certificate.gains == gains
                and certificate.interval == problem.interval
                and _same_plant(certificate, problem)):
            raise ParameterError(
                f"the certificate passed to analyze is not a {expected.__name__} of these gains "
                "on this problem's interval. Leave certificate out to compute it."
            )
        cert = certificate
    elif expected is BoxCertificate:
        cert = certify_box(problem.uncertainty, gains, problem.interval)
    elif expected is LoopBoxCertificate:
        cert = certify_loop_box(problem.loop, gains, problem.interval,
                                parameters=parameter_ranges(problem),
                                uncertainty=problem.uncertainty)
    else:
        cert = certify_interval(problem.loop, gains, problem.interval)
    zd = _zero_dynamics(problem, gains)
    found: GoalAnalysis | None = None
    if isinstance(regions, GoalAnalysis):
        if regions.gains != gains:
            raise ParameterError("the goal analysis passed to analyze is not of these gains.")
        found = regions
    elif problem.goals is not None or (regions is not False and _regions_modelled(problem)):
        found = goal_analysis(problem, gains)  # refuses what it does not model
    return Analysis(problem=problem, gains=gains, certificate=cert, zero_dynamics=zd,
                    wall_time=time.perf_counter() - t0, regions=found)


def _zero_dynamics(problem: Problem, gains: Gains) -> ZeroDynamicsCheck | None:
    """Eq. 20/30 where the paper's zero dynamics are the loop's: the high-gain limit of the
    characteristic polynomial is Eq. 19 unless the measured torque is low-passed."""
    if problem.sensor is not None:
        return None
    return check_zero_dynamics(worst_gravity_robot(problem), gains, problem.interval)


def with_regions(analysis: Analysis) -> Analysis:
    """``analysis`` with its pole-region certificates, computed now if they are missing.

    The explicit step for callers that show damping, |s| and fragility (``synth run``, the
    report): synthesis methods and studies analyse with ``regions=False`` for speed. A goal
    synthesis certifies its goals and leaves the fragility out (the certificates at +-0.1, 1
    and 5 % gain error, most of a near-degenerate design's time); this step adds it.

    Parameters
    ----------
    analysis : Analysis
        An analysis.

    Returns
    -------
    Analysis
        The same analysis, with :attr:`Analysis.regions` filled where the loop is modelled.
    """
    if not _regions_modelled(analysis.problem):
        return analysis
    from dataclasses import replace

    regions = analysis.regions
    if regions is None:
        return replace(analysis, regions=goal_analysis(analysis.problem, analysis.gains))
    if regions.fragility:
        return analysis
    frag = fragility_certificates(analysis.problem, analysis.gains, reuse=regions.decay)
    return replace(analysis, regions=replace(regions, fragility=frag))


def _analyze_sampled(problem: Problem, gains: Gains, certificate: DecayCertificate | None,
                     t0: float, regions: GoalAnalysis | bool | None = None) -> Analysis:
    """The sampled-data branch: every certificate on the loop that runs (period, delay, hold),
    over the interval, the gain box of ``[goals]``, the ``[uncertainty]`` box and the lags.
    ``regions`` holds the goals of the equivalent roots ``ln(z)/T`` (a
    :class:`~synth.analysis.sampled_certificate.SampledGoalAnalysis`)."""
    from synth.analysis.sampled_certificate import (
        SampledGoalAnalysis,
        analyze_sampled,
        sampled_goal_analysis,
    )

    if certificate is not None and not isinstance(certificate, SampledCertificate):
        raise ParameterError("a problem with [implementation] needs a SampledCertificate; "
                             "leave certificate out to compute it.")
    goals = problem.goals
    t = goals.tolerance if goals is not None and goals.objective == "decay" else 0.0
    found: GoalAnalysis | None = None
    if isinstance(regions, GoalAnalysis):
        if not isinstance(regions, SampledGoalAnalysis) or regions.gains != gains:
            raise ParameterError("the goal analysis passed to analyze is not the sampled-data "
                                 "goal analysis of these gains; leave regions out to compute it.")
        found = regions
    elif goals is not None or regions is not False:
        found = sampled_goal_analysis(problem, gains, fragility=regions is not False,
                                      certificate=certificate)
    if certificate is None and isinstance(found, SampledGoalAnalysis) and \
            found.certificate is not None and found.certificate.tolerance == t:
        certificate = found.certificate
    sampled = analyze_sampled(problem, gains, certificate=certificate)
    zd = check_zero_dynamics(worst_gravity_robot(problem), gains, problem.interval)
    return Analysis(problem=problem, gains=gains, certificate=sampled.certificate,
                    zero_dynamics=zd, wall_time=time.perf_counter() - t0, regions=found,
                    sampled=sampled)
