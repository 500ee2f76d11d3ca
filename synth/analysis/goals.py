"""Every design goal of a problem, certified for given gains; fragility always on.

:func:`goal_analysis` certifies, for the gains given, on the loop the problem states (the
paper's quartic, or the order-5 and order-6 loops of ``[actuator]`` and ``[sensor]``), over the
stiffness interval, (with ``gain_tolerance``) the gain box, the ``[uncertainty]`` box (Mgl, J1,
J2 as box coordinates) and every lag interval (ta, ts as box coordinates): the worst-case decay
rate, damping ratio and largest |s| (:mod:`synth.analysis.pole_regions`), the decay rate under
+-0.1 %, +-1 % and +-5 % gain error (fragility), and each goal of the ``[goals]`` table. With
``objective = "tolerance"`` it also certifies the largest gain tolerance that keeps every goal.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction

from synth.analysis.gain_box import ParameterRanges
from synth.analysis.pole_regions import (
    RegionCertificate,
    certify_decay,
    certify_max_frequency,
    certify_min_damping,
    region_holds,
    sample_regions,
)
from synth.errors import ParameterError
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.problem.goals import Goals
from synth.problem.honour import refuse_unhonoured
from synth.problem.scope import scope_text

__all__ = [
    "FRAGILITY_TOLERANCES",
    "GOAL_TABLES",
    "GoalAnalysis",
    "GoalCheck",
    "check_fragility_tolerances",
    "fragility_certificates",
    "goal_analysis",
    "goal_checks",
    "largest_tolerance",
    "mgl_range",
    "parameter_ranges",
]

FRAGILITY_TOLERANCES = (0.001, 0.01, 0.05)
"""Relative gain errors of the always-on fragility report."""

_TOL_RTOL = 1e-3
_FRAGILITY_RTOL = 1e-5


@dataclass(frozen=True, slots=True)
class GoalCheck:
    """One goal, its required and certified values.

    Parameters
    ----------
    name : str
        ``"robust_stability"``, ``"min_decay"``, ``"min_damping"``, ``"max_frequency"`` or
        ``"gain_tolerance"`` (objective "tolerance").
    required : float
        The goal's value (``robust_stability``: decay rate > 0).
    certified : float or None
        The certified value (None: nothing could be certified).
    holds : bool
        Whether the certified value meets the goal.
    method : str
        How the value was certified.
    """

    name: str
    required: float
    certified: float | None
    holds: bool
    method: str

    def describe(self) -> str:
        """One line: the goal, its certified and its required value.

        Returns
        -------
        str
            For example ``"min_damping: certified 0.165 < required 0.5"``.
        """
        if self.name == "max_frequency":
            rel = "<=" if self.holds else ">"
        elif self.name == "robust_stability":
            rel = ">" if self.holds else "<="
        else:
            rel = ">=" if self.holds else "<"
        cert = "none (not robustly stable)" if self.certified is None else repr(self.certified)
        verdict = "holds" if self.holds else "FAILS"
        return f"{self.name} {verdict}: certified {cert} {rel} required {self.required!r}"


@dataclass(frozen=True, slots=True)
class GoalAnalysis:
    """Certified goals and fragility of fixed gains.

    Parameters
    ----------
    gains : Gains
        The gains certified (their exact binary values).
    tolerance : float
        Relative gain error t of the box every certificate below holds over (0: the gains
        alone). With objective "tolerance", the certified tolerance.
    decay : RegionCertificate
        Worst-case decay rate, 1/s.
    damping : RegionCertificate
        Worst-case damping ratio.
    frequency : RegionCertificate
        Largest |s|, rad/s.
    fragility : tuple of RegionCertificate
        Worst-case decay rate under each of :data:`FRAGILITY_TOLERANCES` (empty if not run).
    goals : tuple of GoalCheck
        Robust stability and each goal of the problem.
    certified_gain_tolerance : float or None
        With objective "tolerance": the largest certified t (0 if none); else None.
    wall_time : float
        Time taken, s.
    parameters : tuple, optional
        The uncertain loop coordinates every certificate above also holds over,
        ``((name, lo, hi), ...)`` (Mgl in N m/rad, J1 and J2 in kg m^2, ta and ts in s); empty:
        the loop's own values.
    scope : str, optional
        Over what every number holds, in words (:func:`synth.problem.scope.scope_text`: the K
        interval, the gain box, the parameter box and the lag intervals).
    """

    gains: Gains
    tolerance: float
    decay: RegionCertificate
    damping: RegionCertificate
    frequency: RegionCertificate
    fragility: tuple[RegionCertificate, ...]
    goals: tuple[GoalCheck, ...]
    certified_gain_tolerance: float | None
    wall_time: float
    parameters: tuple[tuple[str, float, float], ...] = ()
    scope: str = ""

    @property
    def holds(self) -> bool:
        """Whether every goal (robust stability included) holds."""
        return all(g.holds for g in self.goals)

    @property
    def failures(self) -> tuple[GoalCheck, ...]:
        """The goals that fail."""
        return tuple(g for g in self.goals if not g.holds)

    def message(self) -> str:
        """The failing goals, one per line (empty if all hold).

        Returns
        -------
        str
            Each failing goal with its certified and required value.
        """
        if self.scope and self.parameters:
            where = f" over {self.scope}"
        else:
            where = (f" over the gain box +-{self.tolerance!r}" if self.tolerance > 0 else "")
        return "\n".join(f"{g.describe()}{where}" for g in self.failures)


def mgl_range(problem: Problem) -> tuple[Fraction, Fraction] | None:
    """Exact range of M g l over the problem's ``[uncertainty]`` box (None without one, or when
    M, g and l are all fixed).

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    tuple of Fraction or None
        ``(Mgl_min, Mgl_max)``, N m/rad: the exact image of the box (every factor positive).
    """
    box = problem.uncertainty
    if box is None:
        return None
    lo = Fraction(box.M[0]) * Fraction(box.g[0]) * Fraction(box.l[0])
    hi = Fraction(box.M[1]) * Fraction(box.g[1]) * Fraction(box.l[1])
    return (lo, hi) if lo < hi else None


def parameter_ranges(problem: Problem) -> ParameterRanges:
    """The uncertain loop coordinates of a problem, with exact ranges: the box coordinates of
    its pole-region certificates beyond the gains and K.

    The division-free characteristic coefficients of the loop are multi-affine in
    ``(Mgl, J1, J2, ta, ts)``, so each uncertain one is a box coordinate: ``Mgl = M g l`` over
    the ``[uncertainty]`` box (the exact image of the M, g, l ranges), ``J1`` and ``J2`` when
    uncertain, and the time constant of each lag given as an interval (``ta`` for
    ``[actuator]``, ``ts`` for ``[sensor]``).

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    tuple
        ``((name, lo, hi), ...)`` with :class:`fractions.Fraction` ends (N m/rad, kg m^2, s),
        in the order ``Mgl, J1, J2, ta, ts``; empty for one loop.
    """
    out: list[tuple[str, Fraction, Fraction]] = []
    mgl = mgl_range(problem)
    if mgl is not None:
        out.append(("Mgl", *mgl))
    box = problem.uncertainty
    if box is not None:
        out += [(n, Fraction(box.range(n)[0]), Fraction(box.range(n)[1]))
                for n in ("J1", "J2") if n in box.uncertain]
    lags = problem.lag_ranges
    out += [(n, Fraction(lags[n][0]), Fraction(lags[n][1])) for n in ("ta", "ts") if n in lags]
    return tuple(out)


GOAL_TABLES: frozenset[str] = frozenset({"goals", "uncertainty", "foot", "actuator", "sensor"})
"""Tables the goal certificates honour: every continuous-time table (``[implementation]``, the
sampled-data loop, is certified by :mod:`synth.analysis.sampled_certificate`)."""


def _level_ok(problem: Problem, gains: Gains, t: float, *, exact: bool) -> bool:
    goals = problem.goals
    loop, iv = problem.loop, problem.interval
    checks = [("decay_rate", goals.min_decay)]
    if goals.min_damping is not None:
        checks.append(("min_damping", goals.min_damping))
    if goals.max_frequency is not None:
        checks.append(("max_frequency", goals.max_frequency))
    extra = parameter_ranges(problem)
    return all(region_holds(loop, gains, iv, q, v, tolerance=t, exact=exact, parameters=extra)
               for q, v in checks)


def _sampled_tolerance(problem: Problem, gains: Gains) -> float:
    """Largest t (to 0.1 %) at which the goals hold on samples of the box (floating point, an
    upper estimate of the certified t; 0.5 if they hold at 0.5, 0 if not at 0)."""
    goals = problem.goals
    loop, iv = problem.loop, problem.interval
    extra = parameter_ranges(problem)

    def ok(t: float) -> bool:
        s = sample_regions(loop, gains, iv, tolerance=t, n_K=65, parameters=extra)
        return (s.decay_rate >= goals.min_decay
                and (goals.min_damping is None or s.min_damping >= goals.min_damping)
                and (goals.max_frequency is None or s.max_frequency <= goals.max_frequency))

    if not ok(0.0):
        return 0.0
    if ok(0.5):
        return 0.5
    return _bisect_tolerance(ok, 0.0, 0.5)


def _bisect_tolerance(ok: Callable[[float], bool], lo: float, hi: float) -> float:
    """The largest t in ``[lo, hi)`` found passing ``ok`` (``ok(lo)`` holds or lo = 0), to
    :data:`_TOL_RTOL` of t: from lo = 0 down by 8x until a pass, then bisection."""
    while hi - lo > _TOL_RTOL * max(lo, 1e-6) and lo < 0.5:
        mid = 0.5 * (lo + hi) if lo > 0 else hi / 8.0
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo


def largest_tolerance(problem: Problem, gains: Gains) -> float:
    """Largest certified gain tolerance t (to about 0.1 % of t) keeping every goal:
    decay >= ``min_decay`` and the damping and |s| goals, over the box ``g (1 +- t)`` (and the
    problem's K interval, parameter box and lag intervals).

    Parameters
    ----------
    problem : Problem
        A problem whose goals have ``min_decay``.
    gains : Gains
        Nominal gains.

    Returns
    -------
    float
        The certified t in [0, 0.5]; 0 if the goals fail for the gains themselves.
    """
    if not _level_ok(problem, gains, 0.0, exact=False):
        return 0.0
    lo, hi = 0.0, 0.5
    est = _sampled_tolerance(problem, gains)
    if 0.0 < est < 0.5:
        # bracket the float box test around the sampled estimate (an upper bound of what the
        # box test can prove: the samples miss the worst points): a few box tests where the
        # descent from 0.5 needs a dozen
        t = est
        for _ in range(6):
            if _level_ok(problem, gains, t, exact=False):
                lo = t
                break
            hi, t = t, t * 0.96
        if lo > 0.0 and _level_ok(problem, gains, min(0.5, lo * 1.004), exact=False):
            lo, hi = min(0.5, lo * 1.004), 0.5
        elif lo > 0.0:
            hi = min(hi, lo * 1.004)
    elif _level_ok(problem, gains, hi, exact=False):
        lo = hi
    lo = _bisect_tolerance(lambda t: _level_ok(problem, gains, t, exact=False), lo, hi)
    # exact confirmation; step down if rounding fooled the float search
    for _ in range(40):
        if lo <= 0.0:
            return 0.0
        if _level_ok(problem, gains, lo, exact=True):
            return lo
        lo *= 0.99
    return 0.0


def check_fragility_tolerances(tolerances: Sequence[float]) -> tuple[float, ...]:
    """The gain errors of a fragility report, checked: each a float in (0, 1).

    Parameters
    ----------
    tolerances : sequence of float
        Relative gain errors (for example :data:`FRAGILITY_TOLERANCES`).

    Returns
    -------
    tuple of float
        The same values.

    Raises
    ------
    ParameterError
        If one is not a number in (0, 1).
    """
    out = tuple(tolerances)
    for t in out:
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0.0 < t < 1.0:
            raise ParameterError(
                f"fragility tolerances must be relative gain errors in (0, 1), got {t!r}; "
                "for example (0.001, 0.01, 0.05).")
    return tuple(float(t) for t in out)


def fragility_certificates(problem: Problem, gains: Gains, *,
                           reuse: RegionCertificate | None = None,
                           tolerances: Sequence[float] = FRAGILITY_TOLERANCES
                           ) -> tuple[RegionCertificate, ...]:
    """Certified worst-case decay rate under each gain error of :data:`FRAGILITY_TOLERANCES`
    (bisection to 1e-5 relative: a glance, each number proven).

    Parameters
    ----------
    problem : Problem
        The loop, interval, parameter box and lag intervals.
    gains : Gains
        Nominal gains.
    reuse : RegionCertificate, optional
        A decay certificate of these gains already computed at one of the tolerances.
    tolerances : sequence of float, optional
        The relative gain errors (default :data:`FRAGILITY_TOLERANCES`; a report's comparison
        rows show only +-1 %).

    Returns
    -------
    tuple of RegionCertificate
        One per tolerance.
    """
    extra = parameter_ranges(problem)
    loop = problem.loop
    return tuple(
        reuse if reuse is not None and reuse.tolerance == tf
        else certify_decay(loop, gains, problem.interval, tolerance=tf,
                           rtol=_FRAGILITY_RTOL, parameters=extra)
        for tf in check_fragility_tolerances(tolerances))


def goal_analysis(problem: Problem, gains: Gains, *, fragility: bool = True,
                  fragility_tolerances: Sequence[float] = FRAGILITY_TOLERANCES,
                  rtol: float | None = None, bracket: float | None = None) -> GoalAnalysis:
    """Certify every goal of ``problem`` for ``gains``, plus damping, |s| and fragility.

    Parameters
    ----------
    problem : Problem
        Robot, interval and (optionally) goals, ``[uncertainty]``, ``[actuator]`` and
        ``[sensor]``: every number holds over the K interval, the gain box, the parameter box
        and the lag intervals (:func:`parameter_ranges`).
    gains : Gains
        The gains, used exactly as given.
    fragility : bool, optional
        Also certify the decay rate under +-0.1 %, +-1 % and +-5 % gain error (default).
    fragility_tolerances : sequence of float, optional
        The gain errors of the fragility certificates (default :data:`FRAGILITY_TOLERANCES`).
    rtol : float, optional
        Relative width of the decay, damping and |s| bisections (default: the certificates'
        own, 1e-9 without a gain box, 1e-6 with one). A search judging hopeless candidates
        passes a larger one: the values are then looser, and still proven.
    bracket : float, optional
        Relative width of their first brackets below the sampled values (default 1e-4).

    Returns
    -------
    GoalAnalysis
        The certificates and the verdict of each goal.

    Raises
    ------
    ParameterError
        For ``[implementation]`` (the sampled-data loop: use :func:`synth.analyze`).
    """
    refuse_unhonoured(problem, GOAL_TABLES, by="synth.analysis.goals.goal_analysis",
                      use="synth.analyze(problem, gains), which picks the certificates")
    t0 = time.perf_counter()
    loop, iv, goals = problem.loop, problem.interval, problem.goals
    t_cert = None
    t = 0.0
    if goals is not None and goals.objective == "tolerance":
        t_cert = largest_tolerance(problem, gains)
        t = t_cert
    elif goals is not None:
        t = goals.tolerance
    extra = parameter_ranges(problem)
    sampled = sample_regions(loop, gains, iv, tolerance=t, parameters=extra)
    precision: dict = {} if rtol is None else {"rtol": rtol}
    if bracket is not None:
        precision["bracket"] = bracket
    decay = certify_decay(loop, gains, iv, tolerance=t, sampled=sampled, parameters=extra,
                          **precision)
    damping = certify_min_damping(loop, gains, iv, tolerance=t, sampled=sampled,
                                  parameters=extra, **precision)
    freq = certify_max_frequency(loop, gains, iv, tolerance=t, sampled=sampled,
                                 parameters=extra, **precision)
    frag = (fragility_certificates(problem, gains, reuse=decay,
                                  tolerances=fragility_tolerances) if fragility else ())
    checks = goal_checks(goals, decay, damping, freq, t_cert,
                         tolerance_method="bisection on t, exact box tests at the result")
    return GoalAnalysis(gains=gains, tolerance=t, decay=decay, damping=damping, frequency=freq,
                        fragility=frag, goals=tuple(checks), certified_gain_tolerance=t_cert,
                        wall_time=time.perf_counter() - t0,
                        parameters=tuple((n, float(lo), float(hi)) for n, lo, hi in extra),
                        scope=scope_text(problem, gain_tolerance=t))


def goal_checks(goals: Goals | None, decay: RegionCertificate, damping: RegionCertificate,
                frequency: RegionCertificate, certified_tolerance: float | None, *,
                tolerance_method: str) -> list[GoalCheck]:
    """Robust stability and each goal of ``goals``, judged on their certified values.

    Parameters
    ----------
    goals : Goals or None
        The problem's goals (None: robust stability only).
    decay, damping, frequency : RegionCertificate
        The certified worst decay rate (1/s), damping ratio and largest |s| (rad/s).
    certified_tolerance : float or None
        The certified gain tolerance (objective "tolerance"), or None.
    tolerance_method : str
        How that tolerance was certified.

    Returns
    -------
    list of GoalCheck
        ``robust_stability`` first, then the goals the problem states.
    """
    d = decay.value
    checks = [GoalCheck("robust_stability", 0.0, d, bool(d is not None and d > 0.0),
                        decay.method)]
    if goals is None:
        return checks
    if goals.min_decay is not None:
        checks.append(GoalCheck("min_decay", goals.min_decay, d,
                                bool(d is not None and d >= goals.min_decay), decay.method))
    if goals.min_damping is not None:
        z = damping.value
        checks.append(GoalCheck("min_damping", goals.min_damping, z,
                                bool(z is not None and z >= goals.min_damping), damping.method))
    if goals.max_frequency is not None:
        w = frequency.value
        checks.append(GoalCheck("max_frequency", goals.max_frequency, w,
                                bool(w is not None and w <= goals.max_frequency),
                                frequency.method))
    if certified_tolerance is not None:
        checks.append(GoalCheck("gain_tolerance", 0.0, certified_tolerance,
                                certified_tolerance > 0.0, tolerance_method))
    return checks
