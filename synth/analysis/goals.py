"""Every design goal of a problem, certified for given gains; fragility always on.

:func:`goal_analysis` certifies, for the gains given, over the stiffness interval and (with
``gain_tolerance``) the gain box: the worst-case decay rate, damping ratio and largest |s|
(:mod:`synth.analysis.pole_regions`), the decay rate under +-0.1 %, +-1 % and +-5 % gain error
(fragility), and each goal of the ``[goals]`` table. With ``objective = "tolerance"`` it also
certifies the largest gain tolerance that keeps every goal.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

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

__all__ = [
    "FRAGILITY_TOLERANCES",
    "GoalAnalysis",
    "GoalCheck",
    "fragility_certificates",
    "goal_analysis",
    "goals_lines",
    "goals_record",
    "goals_section_keys",
    "largest_tolerance",
    "mgl_range",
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
        where = (f" over the gain box +-{self.tolerance!r}" if self.tolerance > 0 else "")
        return "\n".join(f"{g.describe()}{where}" for g in self.failures)


def mgl_range(problem: Problem) -> tuple[Fraction, Fraction] | None:
    """Exact range of M g l over the problem's ``[uncertainty]`` box (None without one).

    The closed-loop coefficients are affine in Mgl, so an uncertain M, g or l is one more
    multi-affine box coordinate; uncertain J1 or J2 (which enter through 1/J) are refused.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    tuple of Fraction or None
        ``(Mgl_min, Mgl_max)``, N m/rad.

    Raises
    ------
    ParameterError
        If J1 or J2 is uncertain.
    """
    box = problem.uncertainty
    if box is None:
        return None
    bad = [n for n in box.uncertain if n in ("J1", "J2")]
    if bad:
        raise ParameterError(
            f"{problem.name}: the goal, damping, |s| and fragility certificates take the gains, "
            "K and Mgl = M g l as box coordinates (the closed-loop coefficients are affine in "
            f"each), but {' and '.join(bad)} enter through 1/J. Fix {', '.join(bad)} in [robot] "
            "to use [goals] with [uncertainty] (an uncertain M, g or l is supported)."
        )
    lo = Fraction(box.M[0]) * Fraction(box.g[0]) * Fraction(box.l[0])
    hi = Fraction(box.M[1]) * Fraction(box.g[1]) * Fraction(box.l[1])
    return (lo, hi)


def _reject(problem: Problem) -> None:
    if getattr(problem, "implementation", None) is not None:
        raise ParameterError(
            f"{problem.name}: [goals] certificates are for the continuous-time loop; "
            "[implementation] (sampled-data) with [goals] is not supported yet."
        )


def _level_ok(problem: Problem, gains: Gains, t: float, *, exact: bool) -> bool:
    goals = problem.goals
    robot, iv = problem.robot, problem.interval
    checks = [("decay_rate", goals.min_decay)]
    if goals.min_damping is not None:
        checks.append(("min_damping", goals.min_damping))
    if goals.max_frequency is not None:
        checks.append(("max_frequency", goals.max_frequency))
    mgl = mgl_range(problem)
    return all(region_holds(robot, gains, iv, q, v, tolerance=t, exact=exact, mgl=mgl)
               for q, v in checks)


def largest_tolerance(problem: Problem, gains: Gains) -> float:
    """Largest certified gain tolerance t (to about 0.1 % of t) keeping every goal:
    decay >= ``min_decay`` and the damping and |s| goals, over the box ``g (1 +- t)``.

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
    if _level_ok(problem, gains, hi, exact=False):
        lo = hi
    while hi - lo > _TOL_RTOL * max(lo, 1e-6) and lo < 0.5:
        mid = 0.5 * (lo + hi) if lo > 0 else hi / 8.0
        if _level_ok(problem, gains, mid, exact=False):
            lo = mid
        else:
            hi = mid
    # exact confirmation; step down if rounding fooled the float search
    for _ in range(40):
        if lo <= 0.0:
            return 0.0
        if _level_ok(problem, gains, lo, exact=True):
            return lo
        lo *= 0.99
    return 0.0


def fragility_certificates(problem: Problem, gains: Gains, *,
                           reuse: RegionCertificate | None = None
                           ) -> tuple[RegionCertificate, ...]:
    """Certified worst-case decay rate under each gain error of :data:`FRAGILITY_TOLERANCES`
    (bisection to 1e-5 relative: a glance, each number proven).

    Parameters
    ----------
    problem : Problem
        Robot and interval.
    gains : Gains
        Nominal gains.
    reuse : RegionCertificate, optional
        A decay certificate of these gains already computed at one of the tolerances.

    Returns
    -------
    tuple of RegionCertificate
        One per tolerance.
    """
    mgl = mgl_range(problem)
    return tuple(
        reuse if reuse is not None and reuse.tolerance == tf
        else certify_decay(problem.robot, gains, problem.interval, tolerance=tf,
                           rtol=_FRAGILITY_RTOL, mgl=mgl)
        for tf in FRAGILITY_TOLERANCES)


def goal_analysis(problem: Problem, gains: Gains, *, fragility: bool = True) -> GoalAnalysis:
    """Certify every goal of ``problem`` for ``gains``, plus damping, |s| and fragility.

    Parameters
    ----------
    problem : Problem
        Robot, interval and (optionally) goals.
    gains : Gains
        The gains, used exactly as given.
    fragility : bool, optional
        Also certify the decay rate under +-0.1 %, +-1 % and +-5 % gain error (default).

    Returns
    -------
    GoalAnalysis
        The certificates and the verdict of each goal.

    Raises
    ------
    ParameterError
        For an ``[uncertainty]`` box with uncertain J1 or J2, or ``[implementation]``
        (not supported).
    """
    _reject(problem)
    t0 = time.perf_counter()
    robot, iv, goals = problem.robot, problem.interval, problem.goals
    t_cert = None
    t = 0.0
    if goals is not None and goals.objective == "tolerance":
        t_cert = largest_tolerance(problem, gains)
        t = t_cert
    elif goals is not None:
        t = goals.tolerance
    mgl = mgl_range(problem)
    sampled = sample_regions(robot, gains, iv, tolerance=t, mgl=mgl)
    decay = certify_decay(robot, gains, iv, tolerance=t, sampled=sampled, mgl=mgl)
    damping = certify_min_damping(robot, gains, iv, tolerance=t, sampled=sampled, mgl=mgl)
    freq = certify_max_frequency(robot, gains, iv, tolerance=t, sampled=sampled, mgl=mgl)
    frag = fragility_certificates(problem, gains, reuse=decay) if fragility else ()
    d = decay.value
    checks = [GoalCheck("robust_stability", 0.0, d, bool(d is not None and d > 0.0),
                        decay.method)]
    if goals is not None:
        if goals.min_decay is not None:
            checks.append(GoalCheck("min_decay", goals.min_decay, d,
                                    bool(d is not None and d >= goals.min_decay), decay.method))
        if goals.min_damping is not None:
            z = damping.value
            checks.append(GoalCheck("min_damping", goals.min_damping, z,
                                    bool(z is not None and z >= goals.min_damping),
                                    damping.method))
        if goals.max_frequency is not None:
            w = freq.value
            checks.append(GoalCheck("max_frequency", goals.max_frequency, w,
                                    bool(w is not None and w <= goals.max_frequency),
                                    freq.method))
        if t_cert is not None:
            checks.append(GoalCheck("gain_tolerance", 0.0, t_cert, t_cert > 0.0,
                                    "bisection on t, exact box tests at the result"))
    return GoalAnalysis(gains=gains, tolerance=t, decay=decay, damping=damping, frequency=freq,
                        fragility=frag, goals=tuple(checks), certified_gain_tolerance=t_cert,
                        wall_time=time.perf_counter() - t0)


def _finite(x: float | None) -> float | None:
    return x if x is None or math.isfinite(x) else None


def goals_record(analysis: GoalAnalysis | None) -> dict[str, Any]:
    """The stable JSON keys of the goal certificates.

    Parameters
    ----------
    analysis : GoalAnalysis or None
        The analysis (None: no goal certificates, e.g. an ``[uncertainty]`` problem).

    Returns
    -------
    dict
        ``certified_decay_rate`` (with a ``gain_tolerance``: over the gain box),
        ``certified_min_damping``, ``certified_max_frequency``,
        ``fragility``, ``goals``, ``gain_tolerance`` and, with objective "tolerance",
        ``certified_gain_tolerance``; empty for None.
    """
    if analysis is None:
        return {}
    rec: dict[str, Any] = {}
    if analysis.tolerance > 0 and analysis.certified_gain_tolerance is None:
        rec["certified_decay_rate"] = _finite(analysis.decay.value)
    rec |= {
        "certified_min_damping": analysis.damping.value,
        "certified_max_frequency": analysis.frequency.value,
        "gain_tolerance": analysis.tolerance,
        "fragility": [{"tolerance": c.tolerance, "certified_decay_rate": _finite(c.value)}
                      for c in analysis.fragility],
        "goals": {g.name: {"required": g.required, "certified": _finite(g.certified),
                           "holds": g.holds, "method": g.method}
                  for g in analysis.goals if g.name != "robust_stability"},
        "goal_certificates": {
            c.quantity: {"method": c.method, "certified": _finite(c.value),
                         "sampled_worst": c.sampled, "boxes": c.boxes}
            for c in (analysis.decay, analysis.damping, analysis.frequency)
        },
        "goals_hold": analysis.holds,
    }
    if analysis.certified_gain_tolerance is not None:
        rec["certified_gain_tolerance"] = analysis.certified_gain_tolerance
    return rec


def goals_section_keys(analysis: Any) -> dict[str, Any]:
    """The goal keys of an :class:`~synth.analysis.analyze.Analysis` (its ``goals`` field).

    Parameters
    ----------
    analysis : Analysis
        The analysis.

    Returns
    -------
    dict
        :func:`goals_record` of ``analysis.goals`` (empty when None).
    """
    rec = goals_record(getattr(analysis, "goals", None))
    if "certified_decay_rate" in rec:
        rec["nominal_certified_decay_rate"] = analysis.certificate.decay_rate
    return rec


def goals_lines(rec: dict[str, Any]) -> list[str]:
    """Readable lines for the keys of :func:`goals_record`.

    Parameters
    ----------
    rec : dict
        A record holding those keys.

    Returns
    -------
    list of str
        Lines (empty if the record has no goal keys).
    """
    if "certified_min_damping" not in rec:
        return []
    t = rec.get("gain_tolerance", 0.0)
    over = f" (over gains +-{100 * t:g} %)" if t else ""
    z, w = rec["certified_min_damping"], rec["certified_max_frequency"]
    lines = []
    if t and "nominal_certified_decay_rate" in rec:
        lines.append(
            f"  the certified robust decay rate above holds over gains +-{100 * t:g} % "
            f"({rec['goal_certificates']['decay_rate']['method']}); the refuted rate and "
            f"worst-case K are those of the nominal gains, certified at "
            f"{rec['nominal_certified_decay_rate']!r} 1/s")
    if z is None:  # a positive certified rate is robust stability: the two lines must agree
        stable = rec.get("robustly_stable") and rec.get("certified_decay_rate", 0.0) > 0.0
        z_text = ("not certified (the roots are too close to the imaginary axis for the "
                  "damping certificate)" if stable and not t else "none (not robustly stable)")
    else:
        z_text = f"{z!r} (certified)"
    lines += [
        f"  worst damping ratio{over}: {z_text}",
        f"  largest |s|{over}: " + ("none" if w is None else f"{w!r} rad/s (certified)"),
    ]
    if rec.get("fragility"):
        frag = ", ".join(
            f"+-{100 * f['tolerance']:g} %: {f['certified_decay_rate']!r}"
            for f in rec["fragility"])
        lines.append(f"  fragility (certified decay under gain error, 1/s): {frag}")
    if "certified_gain_tolerance" in rec:
        lines.append(f"  certified gain tolerance: {rec['certified_gain_tolerance']!r}")
    for name, g in rec.get("goals", {}).items():
        verdict = "holds" if g["holds"] else "FAILS"
        lines.append(f"  goal {name}: {verdict} (certified {g['certified']!r}, required "
                     f"{g['required']!r}; {g['method']})")
    return lines
