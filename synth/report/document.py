"""The report: a decision document for one problem's synthesized gains.

:func:`compute_report` does every computation and returns a :class:`ReportData`;
:func:`write_report` draws the figures and writes ``index.html`` (self-contained, images
embedded, each opening at full resolution from the file beside it) and ``report.md`` (its
Markdown twin). The HTML comes from the Markdown through the ``markdown`` package. Extra
sections (for example a study) are passed as :class:`ReportSection` objects.

The report takes its gains from :func:`synth.synthesize` and reads only ``result.gains``,
``result.certified_decay_rate``, ``result.upper_bound`` and ``result.certificate``; everything
else it computes from the gains. :func:`report_refusal` says which problem tables it cannot
honour yet.
"""

from __future__ import annotations

import base64
import html
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from synth.analysis.areas import (
    AREAS,
    LETTER_NOTE,
    REAL_ORDERINGS,
    RECOMMENDED,
    AreaPoint,
    classify_area,
    representative_points,
)
from synth.analysis.conditions import ZeroDynamicsCheck, check_zero_dynamics
from synth.analysis.decay import nominal_optimum
from synth.analysis.goals import GoalAnalysis
from synth.analysis.guidelines import GuidelinePoint, certified_k_sweep, guideline_gains
from synth.errors import ParameterError
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.report.decision import (
    DampingSample,
    OutsideCurve,
    PoleData,
    outside_curve,
    poles_at,
    worst_damping,
)
from synth.report.section import ReportSection

if TYPE_CHECKING:
    from synth.synthesis import SynthesisResult

__all__ = [
    "REPORTED_TABLES",
    "REPORT_FILES",
    "REPORT_PUSH",
    "PushRun",
    "ReportData",
    "ReportSection",
    "build_report",
    "check_report",
    "compute_report",
    "goals_section",
    "markdown_to_html",
    "prepare_output_dir",
    "report_markdown",
    "report_refusal",
    "write_report",
]

REPORT_FILES: tuple[str, ...] = (
    "index.html",
    "report.md",
    "time_response.png",
    "decay_vs_K.png",
    "decay_vs_k.png",
    "area_map.png",
    "zero_dynamics_loci.png",
    "closed_loop_loci.png",
)
"""Files :func:`write_report` writes (before those of extra sections)."""

REPORTED_TABLES: frozenset[str] = frozenset({"foot", "goals", "implementation"})
"""Optional problem tables the report honours (every other optional table set is refused):
``[foot]`` in the time-response section, ``[goals]`` in a design-goals section and the summary,
``[implementation]`` in the sampled-data section (``id="sampled-data"``)."""

REPORT_PUSH = 0.1
"""The push of the time-response section: an initial body rate theta_dot(0), rad/s."""

DERIVATION_DOC = "docs/derivation.md"
"""The one copy of the Eq. 13 sign derivation, relative to the repository root."""

_REPO_ROOT = Path(__file__).resolve().parents[2]


def report_refusal(problem: Problem) -> str | None:
    """Why the report cannot honour ``problem`` yet, or None if it can.

    The report analyses one robot over a stiffness interval. Each optional table the problem
    states (:attr:`synth.problem.Problem.tables`) that is not in :data:`REPORTED_TABLES` is
    named, so that no table is silently ignored.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    str or None
        A one-line reason naming the tables, or None.
    """
    unsupported = [t for t in problem.tables if t not in REPORTED_TABLES]
    if not unsupported:
        return None
    tables = ", ".join(f"[{n}]" for n in unsupported)
    return (f"the report analyses one robot over a stiffness interval and cannot yet honour the "
            f"{tables} table{'s' if len(unsupported) > 1 else ''} of problem {problem.name!r}; "
            "a report would silently show less than the problem states. Use `synth run` for "
            f"the synthesis and its certificate, or remove {tables} to report on the nominal "
            "robot.")


def prepare_output_dir(path: str | Path) -> Path:
    """Create the report folder (with parents) and check that it is writable.

    Parameters
    ----------
    path : str or pathlib.Path
        The folder.

    Returns
    -------
    pathlib.Path
        The folder.

    Raises
    ------
    ParameterError
        If it cannot be created or written to (the message names the folder and the reason).
    """
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(
            f"cannot create the report folder {str(out)!r}: {exc.strerror or exc}. Give an "
            "--out folder whose parent exists and is writable."
        ) from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ParameterError(
            f"the report folder {str(out)!r} is not writable. Give an --out folder you can "
            "write to."
        )
    return out


def check_report(problem: Problem, out_dir: str | Path) -> Path:
    """Everything that can go wrong before any work: the problem's tables and the folder.

    Parameters
    ----------
    problem : Problem
        The problem.
    out_dir : str or pathlib.Path
        The report folder; created if missing.

    Returns
    -------
    pathlib.Path
        The folder.

    Raises
    ------
    ParameterError
        With :func:`report_refusal`'s reason, or when the folder cannot be created or written.
    """
    reason = report_refusal(problem)
    if reason is not None:
        raise ParameterError(reason)
    return prepare_output_dir(out_dir)


@dataclass(frozen=True, slots=True)
class PushRun:
    """One push response of the time-response section.

    Parameters
    ----------
    label : str
        Which gains (``"synthesized"`` or ``"guideline D"``, ...).
    gains : Gains
        The gains.
    K : float
        Stiffness, N m/rad.
    model : str
        ``"linear"`` or ``"nonlinear"``.
    response : object
        The :class:`synth.analysis.time_response.TimeResponse`.
    """

    label: str
    gains: Gains
    K: float
    model: str
    response: Any


@dataclass(frozen=True, slots=True)
class ReportData:
    """Every number the report prints or plots.

    Parameters
    ----------
    problem : Problem
        The problem.
    result : SynthesisResult
        The certified synthesis.
    zero_dynamics : ZeroDynamicsCheck
        Eq. 20 and Eq. 30 for the synthesized gains.
    area : AreaPoint or None
        Area of the synthesized (f1, f2); None if they lie outside the map.
    representatives : dict
        Area name -> :class:`AreaPoint`, one well inside each area.
    guidelines : tuple of GuidelinePoint
        Gains built by the paper's rules in A4, B, D and F.
    k_sweep : numpy.ndarray
        k values of the synthesized (f1, f2) sweep, rad/(N m s^2); it ignores the k bounds,
        to show where a larger k stops paying.
    k_rates : numpy.ndarray
        Certified robust decay rate at each, 1/s.
    poles : tuple of PoleData
        Closed-loop roots of the synthesized gains at K_min and K_max.
    damping : dict
        Label -> :class:`DampingSample` (sampled worst damping) for the synthesized gains
        and each guideline.
    certified_damping : float or None
        A certified worst-case damping ratio passed in, shown instead of the sample.
    outside : tuple of OutsideCurve
        Decay rate from 0.5 K_min to 2 K_max, synthesized gains first.
    pushes : tuple of PushRun
        Push responses at K_min and K_max, linear and nonlinear.
    foot_limits : object or None
        :class:`synth.analysis.time_response.FootLimits` of the synthesized gains when the
        problem has a ``[foot]`` table.
    fragility : tuple of (float, float) or None
        ``(relative gain tolerance, certified rate)`` pairs passed in, or None.
    command : str
        The command that regenerates the report.
    """

    problem: Problem
    result: SynthesisResult
    zero_dynamics: ZeroDynamicsCheck
    area: AreaPoint | None
    representatives: dict[str, AreaPoint]
    guidelines: tuple[GuidelinePoint, ...]
    k_sweep: np.ndarray
    k_rates: np.ndarray
    poles: tuple[PoleData, ...]
    damping: dict[str, DampingSample]
    certified_damping: float | None
    outside: tuple[OutsideCurve, ...]
    pushes: tuple[PushRun, ...]
    foot_limits: Any
    fragility: tuple[tuple[float, float], ...] | None
    command: str

    def gain_sets(self) -> list[tuple[str, Gains]]:
        """``(label, gains)`` of the synthesized gains and each non-empty guideline row.

        Returns
        -------
        list of (str, Gains)
            Synthesized first.
        """
        out = [("synthesized", self.result.gains)]
        out += [(f"guideline {g.area}", g.gains) for g in self.guidelines if g.gains is not None]
        return out


def _push_runs(problem: Problem, sets: Sequence[tuple[str, Gains]]) -> tuple[PushRun, ...]:
    from synth.analysis.time_response import Disturbance, time_response

    iv = problem.interval
    Ks = (iv.K_min,) if iv.nominal else (iv.K_min, iv.K_max)
    runs = []
    for label, gains in sets:
        for K in Ks:
            for model in ("linear", "nonlinear"):
                resp = time_response(problem, gains, K,
                                     disturbance=Disturbance(push=REPORT_PUSH), model=model,
                                     duration=PUSH_DURATION)
                runs.append(PushRun(label, gains, K, model, resp))
    return tuple(runs)


PUSH_DURATION = 8.0
"""Length of the push simulations, s."""


def compute_report(
    problem: Problem,
    *,
    result: SynthesisResult | None = None,
    command: str = "",
    fragility: Sequence[tuple[float, float]] | None = None,
    certified_damping: float | None = None,
) -> ReportData:
    """Synthesize (unless given a result) and compute every number of the report.

    Parameters
    ----------
    problem : Problem
        The problem; :func:`report_refusal` must accept it.
    result : SynthesisResult, optional
        A synthesis of ``problem`` to use instead of running :func:`synth.synthesize`.
    command : str, optional
        The command that regenerates the report, printed in it.
    fragility : sequence of (float, float), optional
        ``(relative gain tolerance, certified robust decay rate in 1/s)`` pairs from the
        design-goals fragility analysis, shown in the summary when given.
    certified_damping : float, optional
        A certified worst-case damping ratio of the synthesized gains over the interval; when
        given the summary prints it instead of the sampled one.

    Returns
    -------
    ReportData
        The numbers.
    """
    from synth.synthesis import synthesize

    reason = report_refusal(problem)
    if reason is not None:
        raise ParameterError(reason)
    frag = None
    if fragility is not None:
        frag = tuple((float(t), float(r)) for t, r in fragility)
        if not all(math.isfinite(t) and t >= 0.0 and math.isfinite(r) for t, r in frag):
            raise ParameterError(
                "fragility must be (tolerance >= 0, finite certified rate in 1/s) pairs, got "
                f"{fragility!r}."
            )
    if certified_damping is not None and not math.isfinite(certified_damping):
        raise ParameterError(f"certified_damping must be finite, got {certified_damping!r}.")
    if result is None:
        result = synthesize(problem)
    elif result.problem != problem:
        raise ParameterError("the synthesis result given is for another problem.")
    result = result.with_regions()
    goals = result.analysis.regions  # fragility, damping and |s| (None where not modelled)
    if goals is not None:
        if frag is None and goals.fragility:
            frag = tuple((c.tolerance, c.value) for c in goals.fragility if c.value is not None)
        if certified_damping is None and goals.damping.value is not None:
            certified_damping = goals.damping.value
    robot, iv, g = problem.robot, problem.interval, result.gains
    try:
        area = classify_area(robot, g.f1, g.f2)
    except ParameterError:
        area = None
    # The sweep ignores the k bounds on purpose: it shows where a larger k stops paying.
    k_ref = nominal_optimum(robot, iv.K_min).k
    extra = [g.k] + ([problem.bounds.k_max] if math.isfinite(problem.bounds.k_max) else [])
    ks = np.unique(np.concatenate([k_ref * np.logspace(-2.0, 3.0, 31),
                                   g.k * np.logspace(-0.4, 0.4, 41), extra]))
    rates = certified_k_sweep(problem, g.f1, g.f2, ks)
    guides = guideline_gains(problem)
    sets = [("synthesized", g)] + [(f"guideline {gl.area}", gl.gains) for gl in guides
                                   if gl.gains is not None]
    poles = tuple(poles_at(robot, g, K) for K in ((iv.K_min,) if iv.nominal
                                                   else (iv.K_min, iv.K_max)))
    damping = {label: worst_damping(robot, gs, iv) for label, gs in sets}
    outside = tuple(outside_curve(robot, gs, iv, label=label) for label, gs in sets)
    limits = None
    foot = getattr(problem, "foot", None)
    if foot is not None:
        from synth.analysis.time_response import foot_limits

        limits = foot_limits(problem, g)
    return ReportData(problem, result, check_zero_dynamics(robot, g, iv), area,
                      representative_points(robot), guides, ks, rates, poles, damping,
                      certified_damping, outside, _push_runs(problem, sets), limits, frag,
                      command)


def _f(x: float | None, digits: int = 6) -> str:
    """A derived quantity, rounded for reading (gains and certified rates use ``repr``)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def _fixed(x: float, decimals: int) -> str:
    """Fixed decimals, for quantities where a value below the last decimal reads as 0."""
    return f"{x:.{decimals}f}" if math.isfinite(x) else _f(x)


def _c(z: complex, digits: int = 6) -> str:
    if abs(z.imag) < 1e-15 * max(1.0, abs(z.real)):
        return _f(z.real, digits)
    return f"{_f(z.real, digits)} {'+' if z.imag >= 0 else '-'} {_f(abs(z.imag), digits)}i"


def _angles(p: AreaPoint) -> tuple[float, float]:
    """Arrival angles as printed: alpha1 in (-90, 270]; for complex zeros alpha2 = -alpha1."""
    a1, a2 = p.arrival_angles
    return (a1, -a1) if p.complex_zeros else (a1, a2)


def _area_text(p: AreaPoint | None) -> str:
    if p is None:
        return "outside the map (f1 <= Mgl or f2 <= 0)"
    rec = "recommended by the paper" if p.recommended else "not recommended by the paper"
    return f"{p.area} ({rec})"


def _method(cert: Any) -> str:
    return str(cert.method)


def _settle(t: float) -> str:
    return f"> {PUSH_DURATION:g}" if not math.isfinite(t) else _f(t, 3)


def _run(data: ReportData, label: str, K: float, model: str) -> PushRun | None:
    for r in data.pushes:
        if r.label == label and r.K == K and r.model == model:
            return r
    return None


def _best_guideline(data: ReportData) -> GuidelinePoint | None:
    rows = [g for g in data.guidelines if g.certificate is not None]
    return max(rows, key=lambda g: g.certificate.decay_rate) if rows else None


def _summary(data: ReportData) -> list[str]:
    pr, res = data.problem, data.result
    iv, g = pr.interval, res.gains
    rate, w = res.certified_decay_rate, res.upper_bound
    out = [
        f"- **Recommended gains** (full precision; these exact floats are the ones certified): "
        f"f1 = `{g.f1!r}` N m/rad, f2 = `{g.f2!r}` N m s/rad, k = `{g.k!r}` rad/(N m s^2).",
        f"- **Certified robust decay rate: `{rate!r}` 1/s** for every sole stiffness K in "
        f"[{_f(iv.K_min)}, {_f(iv.K_max)}] N m/rad: every closed-loop root has real part at most "
        f"-{_f(rate, 8)} 1/s (exact check of these floats, {_method(res.certificate)}). That is "
        f"{100 * rate / w:.2f} % of w(K_min) = {_f(w, 7)} 1/s, which no gains can beat.",
    ]
    if data.fragility:
        pairs = "; ".join(f"gains off by up to {100 * t:.3g} %: {_f(r, 6)} 1/s"
                          for t, r in data.fragility)
        out.append(f"- **Fragility** (certified rate when every gain may be off by the given "
                   f"fraction): {pairs}.")
    else:
        out.append("- **Fragility**: not computed for this report (the design-goals fragility "
                   "analysis supplies it).")
    d = data.damping["synthesized"]
    if data.certified_damping is not None:
        out.append(f"- **Worst-case damping ratio** over the interval: "
                   f"{_f(data.certified_damping, 4)} (certified).")
    else:
        out.append(f"- **Worst-case damping ratio** over the interval: {_f(d.ratio, 3)} "
                   f"(root {_c(d.root, 4)} 1/s at K = {_f(d.K)} N m/rad); *sampled* on {d.n} "
                   "stiffness values, not certified.")
    lim = data.foot_limits
    foot = getattr(pr, "foot", None)
    if lim is not None:
        out.append(
            f"- **Largest push kept in the foot** (ZMP inside [-{_f(foot.heel, 4)}, "
            f"{_f(foot.toe, 4)}] m for every K of the interval): initial body rate "
            f"{_f(lim.max_push, 4)} rad/s in either direction (worst K = "
            f"{_f(lim.max_push_K)} N m/rad); largest initial tilt {_f(lim.max_tilt, 4)} rad "
            f"(worst K = {_f(lim.max_tilt_K)} N m/rad); "
            "how they are found: [time response](#time-response).")
    else:
        out.append("- **Largest push kept in the foot**: the problem has no `[foot]` table; add "
                   "`heel` and `toe` (m from the ankle) to get the largest push and tilt that "
                   "keep the ZMP on the sole.")
    best = _best_guideline(data)
    if best is not None:
        br = best.certificate.decay_rate
        line = (f"- **Against the best guideline area** ({best.area}, k tuned as finely as the "
                f"synthesized k): certified {_f(br, 5)} 1/s against {_f(rate, 5)} 1/s for the "
                "synthesized gains.")
        mine = _run(data, "synthesized", iv.K_min, "linear")
        theirs = _run(data, f"guideline {best.area}", iv.K_min, "linear")
        if mine is not None and theirs is not None:
            ts, tg = mine.response.metrics.settling_time, theirs.response.metrics.settling_time
            line += (f" After a push of {REPORT_PUSH:g} rad/s at K_min, theta settles to 2 % in "
                     f"{_settle(ts)} s with the synthesized gains and {_settle(tg)} s with "
                     f"guideline {best.area}")
            if math.isfinite(ts) and math.isfinite(tg) and ts > tg:
                line += ": the higher certified rate does not mean a quicker recovery here."
            else:
                line += "."
        out.append(line)
    out.append("- A decay rate bounds how fast the slowest closed-loop mode's envelope shrinks; "
               "it does not alone say how quickly a push is recovered or how far the ZMP "
               "travels. The [time response](#time-response) shows that directly.")
    return out


def _comparison(data: ReportData) -> str:
    res = data.result
    rate = res.certified_decay_rate
    lines = [f"- The synthesized gains lie in area {_area_text(data.area)}."]
    best = _best_guideline(data)
    if best is not None:
        br = best.certificate.decay_rate
        lines.append(
            f"- The best guideline row is area {best.area}: certified {_f(br, 7)} 1/s, "
            f"{_f(rate - br, 4)} 1/s below the synthesized {_f(rate, 7)} 1/s. Both k are tuned "
            "to the same precision, so the difference comes from (f1, f2).")
        if data.area is not None and data.area.area == best.area:
            lines.append(
                f"- The synthesized gains are themselves in area {best.area}: the area rule "
                "does not pick a point, and a finer candidate grid moves the guideline row "
                "towards the synthesized gains. The guideline rows show what the best point of "
                "a 160 x 160 grid per area gives.")
    for g in data.guidelines:
        if g.certificate is not None and g.certificate.decay_rate < 0.1 * rate:
            zd = g.zero_dynamics
            lines.append(
                f"- Area {g.area} meets Eq. 20 at K_min only in a thin wedge: its best point has "
                f"f1 only {_f(zd.f1_margin, 4)} N m/rad above the Eq. 20 bound "
                f"{_f(zd.f1_bound, 7)} N m/rad, so the zero dynamics are barely stable at K_min "
                f"and the certified rate is only {_f(g.certificate.decay_rate, 4)} 1/s.")
    for g in data.guidelines:
        if g.certificate is None:
            lines.append(f"- Area {g.area}: {g.note}.")
    ks, kr = data.k_sweep, data.k_rates
    i_best = int(np.argmax(kr))
    k_syn, k_max = res.gains.k, data.problem.bounds.k_max
    k_peak, r_peak = float(ks[i_best]), float(kr[i_best])
    if math.isfinite(k_max) and k_peak > k_max * (1.0 + 1e-9):
        lines.append(
            f"- \"k as big as possible\" is cut short by the bound k <= {_f(k_max, 6)}: the "
            f"synthesized k is {_f(k_syn, 6)}. With the same (f1, f2) and no bound the certified "
            f"rate would peak at k = {_f(k_peak, 6)} ({_f(r_peak, 7)} 1/s) and fall to "
            f"{_f(float(kr[-1]), 4)} 1/s at k = {_f(float(ks[-1]), 4)}.")
    else:
        lines.append(
            f"- \"k as big as possible\" stops paying: for the synthesized (f1, f2) the "
            f"certified rate peaks at k = {_f(k_peak, 6)} ({_f(r_peak, 7)} 1/s; the synthesized "
            f"k is {_f(k_syn, 6)}) and falls to {_f(float(kr[-1]), 4)} 1/s at "
            f"k = {_f(float(ks[-1]), 4)}, the largest k swept. As k grows the closed loop "
            "approaches its zero dynamics, whose slowest root is slower than the best closed "
            "loop's.")
    lines.append(
        "- The synthesis tunes f1, f2 and k together and ends where several closed-loop roots "
        "coalesce; no area rule finds that point, because it is one point, not an area.")
    return "\n".join(lines)


def _areas_table(data: ReportData) -> str:
    out = ["| area | ordering on the real axis, or Eq. 29 angle at z1 | arrival angles "
           "(z1, z2) [deg] | recommended | representative (f1, f2) |",
           "|---|---|---|---|---|"]
    quadrant = {"A1": "complex zeros, -90 < alpha1 < 0", "A2": "complex zeros, 0 < alpha1 < 90",
                "A3": "complex zeros, 90 < alpha1 < 180",
                "A4": "complex zeros, 180 < alpha1 < 270"}
    for name in (*AREAS, "H"):
        p = data.representatives.get(name)
        if name == "H" and p is None:
            continue
        what = quadrant.get(name) or " < ".join(REAL_ORDERINGS[name]) + " < 0 < p1"
        if name == "H":
            what += " (not in the paper)"
        ang = "n/a"
        if p is not None:
            a1, a2 = _angles(p)
            ang = f"{_f(a1, 4)}, {_f(a2, 4)}"
        rep = f"({_f(p.f1, 6)}, {_f(p.f2, 6)})" if p else "not found on the scan"
        out.append(f"| {name} | {what} | {ang} | {'yes' if name in RECOMMENDED else 'no'} | "
                   f"{rep} |")
    return "\n".join(out)


def _image(name: str, caption: str) -> str:
    return f"[![{caption}]({name})]({name})\n\n*{caption}*"


def _gains_rows(data: ReportData) -> list[str]:
    a = data.area
    rows = [f"| synthesized | {a.area if a else 'outside'} | `{data.result.gains.f1!r}` | "
            f"`{data.result.gains.f2!r}` | `{data.result.gains.k!r}` |"]
    for gl in data.guidelines:
        if gl.gains is None:
            rows.append(f"| guideline {gl.area} | {gl.area} | n/a | n/a | n/a |")
        else:
            rows.append(f"| guideline {gl.area} | {gl.point.area} | `{gl.gains.f1!r}` | "
                        f"`{gl.gains.f2!r}` | `{gl.gains.k!r}` |")
    return rows


def _rate_rows(data: ReportData) -> list[str]:
    iv = data.problem.interval
    rows = []
    entries = [("synthesized", data.result.certified_decay_rate,
                getattr(data.result.certificate, "worst_case_K", math.nan), data.zero_dynamics)]
    entries += [(f"guideline {g.area}", g.certificate.decay_rate, g.certificate.worst_case_K,
                 g.zero_dynamics) for g in data.guidelines if g.certificate is not None]
    for label, rate, wK, zd in entries:
        d = data.damping.get(label)
        run = _run(data, label, iv.K_min, "linear")
        ts = _settle(run.response.metrics.settling_time) if run is not None else "n/a"
        rows.append(f"| {label} | {_f(rate, 7)} | {_f(wK, 7)} | "
                    f"{_f(d.ratio, 3) if d else 'n/a'} | {ts} | {_f(zd.K_boundary, 7)} | "
                    f"{_f(zd.f1_margin, 6)} |")
    return rows


def _push_table(data: ReportData) -> list[str]:
    out = ["| gains | K [N m/rad] | model | 2 % settling time of theta [s] | overshoot of theta "
           "[%] | peak ZMP front [mm] | peak ZMP back [mm] | peak theta_ddot [rad/s^2] |",
           "|---|---|---|---|---|---|---|---|"]
    for r in data.pushes:
        m = r.response.metrics
        out.append(f"| {r.label} | {_f(r.K)} | {r.model} | {_settle(m.settling_time)} | "
                   f"{_fixed(100 * m.overshoot, 2)} | {_fixed(1e3 * m.peak_zmp_front, 2)} | "
                   f"{_fixed(1e3 * m.peak_zmp_back, 2)} | {_f(m.peak_acceleration, 4)} |")
    return out


def _pole_table(data: ReportData) -> list[str]:
    out = ["| K [N m/rad] | root s [1/s] | damping ratio | natural frequency [rad/s] | damped "
           "frequency [Hz] |", "|---|---|---|---|---|"]
    for pd in data.poles:
        seen: set[tuple[float, float]] = set()
        for s, z, wn, wd in zip(pd.roots, pd.damping, pd.natural_frequency,
                                pd.damped_frequency, strict=True):
            key = (round(s.real, 9), round(abs(s.imag), 9))
            if s.imag < 0 and key in seen:
                continue
            seen.add(key)
            root = _c(s, 5).replace(" + ", " ± ") if s.imag > 0 else _c(s, 5)
            out.append(f"| {_f(pd.K)} | {root} | {_f(float(z), 3)} | {_f(float(wn), 4)} | "
                       f"{_f(float(wd) / (2 * math.pi), 3)} |")
    return out


def _outside_table(data: ReportData) -> list[str]:
    iv = data.problem.interval
    Ks = [0.5 * iv.K_min, iv.K_min, iv.K_max, 2.0 * iv.K_max]
    stiff = data.outside[0].stiff
    head = ("| gains | " + " | ".join(f"K = {_f(K)}" for K in Ks) + " | stable down to K "
            f"[N m/rad] | certified over [{_f(stiff.K_min)}, {_f(stiff.K_max)}] |")
    out = [head, "|" + "---|" * (len(Ks) + 3)]
    for c in data.outside:
        cells = " | ".join(_f(c.rate_at(K), 4) for K in Ks)
        soft = (f"below {_f(c.K[0])}" if c.softest_stable_K <= c.K[0] else
                "K_min (none below)" if c.softest_stable_K >= iv.K_min
                else _f(c.softest_stable_K, 4))
        out.append(f"| {c.label} | {cells} | {soft} | {_f(c.stiff_rate, 5)} |")
    return out


_SECTIONS: tuple[tuple[str, str], ...] = (
    ("summary", "Summary"),
    ("problem", "Problem"),
    ("gains", "Synthesized gains and their certificate"),
    ("time-response", "Time response to a push"),
    ("damping", "Damping and frequency of the poles"),
    ("outside", "Outside the design interval"),
    ("guidelines", "Against the paper's guidelines"),
    ("areas", "Where the gains sit on the area map"),
    ("root-loci", "Root loci"),
    ("model", "Model"),
)


def _h2(anchor: str) -> str:
    return f"## {dict(_SECTIONS)[anchor]} {{#{anchor}}}"


def report_markdown(
    data: ReportData,
    *,
    extra_sections: Sequence[ReportSection] = (),
    derivation_link: str = DERIVATION_DOC,
) -> str:
    """The report as Markdown (images referenced by file name).

    Level-2 headings carry ``{#id}`` anchors (the ``attr_list`` syntax); :func:`write_report`
    keeps them for the HTML and strips them from ``report.md``.

    Parameters
    ----------
    data : ReportData
        From :func:`compute_report`.
    extra_sections : sequence of ReportSection, optional
        Sections appended before the file list.
    derivation_link : str, optional
        Link target of the Eq. 13 derivation (default the repository path).

    Returns
    -------
    str
        The Markdown text.
    """
    pr, res = data.problem, data.result
    r, iv, g = pr.robot, pr.interval, res.gains
    cert, zd = res.certificate, data.zero_dynamics
    a = data.area
    toc = [(anchor, title) for anchor, title in _SECTIONS]
    toc += [(s.id, s.title) for s in extra_sections] + [("files", "Files")]
    parts = [f"# synth report: {pr.name}", ""]
    if data.command:
        parts += [f"Regenerate this report with one command (from the repository root): "
                  f"`{data.command}`", ""]
    parts += ["**Contents:** " + " · ".join(f"[{t}](#{s})" for s, t in toc), ""]
    parts += [_h2("summary"), "", *_summary(data), ""]
    parts += [
        _h2("problem"), "",
        "| M [kg] | g [m/s^2] | l [m] | J1 [kg m^2] | J2 [kg m^2] | Mgl [N m/rad] | "
        "K_min [N m/rad] | K_max [N m/rad] |",
        "|---|---|---|---|---|---|---|---|",
        f"| {r.M!r} | {r.g!r} | {r.l!r} | {r.J1!r} | {r.J2!r} | {_f(r.Mgl, 10)} | "
        f"{iv.K_min!r} | {iv.K_max!r} |", "",
        f"Gain bounds: {'as in the problem file' if pr.bounds.active else 'none'} "
        f"(k in [{_f(pr.bounds.k_min)}, {_f(pr.bounds.k_max)}], f1 in [{_f(pr.bounds.f1_min)}, "
        f"{_f(pr.bounds.f1_max)}], f2 in [{_f(pr.bounds.f2_min)}, {_f(pr.bounds.f2_max)}]).",
    ]
    foot = getattr(pr, "foot", None)
    if foot is not None:
        parts.append(f"Foot: heel {_f(foot.heel, 6)} m and toe {_f(foot.toe, 6)} m from the "
                     "ankle.")
    parts += ["", _h2("gains"), "",
              "Full precision; these exact floats are the ones certified.", "",
              f"- f1 = `{g.f1!r}` N m/rad",
              f"- f2 = `{g.f2!r}` N m s/rad",
              f"- k = `{g.k!r}` rad/(N m s^2)",
              f"- certified robust decay rate: **`{cert.decay_rate!r}` 1/s**, worst-case "
              f"K = {_f(cert.worst_case_K, 10)} N m/rad"]
    refuted = getattr(cert, "refuted_rate", None)
    sampled_data = res.problem.implementation is not None
    if refuted is not None and sampled_data:
        T = res.problem.implementation.period
        parts.append(
            f"    - how sure: the sampled-data certificate ({_method(cert)}: rigorous ball "
            "arithmetic on these floats, over pieces covering the whole interval) proves that "
            f"every eigenvalue of the loop that runs at T = {_f(1e3 * T, 4)} ms has modulus at "
            f"most exp(-{cert.decay_rate!r} T) for every K in the interval, and it refutes the "
            f"rate `{refuted!r}` at some K; the continuous-time sections below describe the "
            "same gains without the sampling.")
    elif refuted is not None:
        parts.append(
            f"    - how sure: the exact test ({_method(cert)}, rational arithmetic on these "
            f"floats) proves that every root has real part at most -{cert.decay_rate!r} for "
            f"every K in the interval, and it refutes the rate `{refuted!r}`: at some K a root "
            "has real part at or right of minus that. So the true worst-case rate lies between "
            f"the two, a bracket {_f(refuted - cert.decay_rate, 2)} 1/s wide.")
    parts += [
        f"- upper bound w(K_min) = {_f(res.upper_bound, 10)} 1/s (no gains do better); gap "
        f"{_f(res.upper_bound - res.certified_decay_rate, 4)} 1/s",
        f"- Eq. 20: f1 > {_f(zd.f1_bound, 10)} N m/rad (margin {_f(zd.f1_margin, 6)}); "
        f"Eq. 30: zero dynamics unstable below K = {_f(zd.K_boundary, 10)} N m/rad "
        f"(K_min margin {_f(zd.K_margin, 6)} N m/rad)",
        f"- **Area on the map: {_area_text(a)}**",
    ]
    if a is not None:
        a1, a2 = _angles(a)
        parts += [
            f"    - rigid-mode zeros (Eq. 23): z1 = {_c(a.z1)}, z2 = {_c(a.z2)} 1/s",
            f"    - compliance-mode poles (Eq. 22): p1 = {_f(a.p1)}, p2 = {_f(a.p2)}, "
            f"p3 = {_f(a.p3)} 1/s",
            f"    - arrival angles (Eq. 29): alpha1 = {_f(a1, 5)} deg, alpha2 = {_f(a2, 5)} deg",
            f"    - ordering: {a.ordering_text}",
        ]
    parts += ["", _h2("time-response"), ""]
    if data.pushes:
        parts += [
            f"A push: the body starts upright with rate theta_dot(0) = {REPORT_PUSH:g} rad/s, at "
            "the two ends of the stiffness interval, for the synthesized gains and each "
            "guideline row's gains. Linear: the closed loop of Eq. 14 (corrected a2). "
            "Nonlinear: Eq. 9-10 with sin(theta + phi) and the foot inertia J2. The ZMP is "
            "p = -tau/(M g), positive towards the toe.", "",
            _image("time_response.png", "Push responses of theta and the ZMP at K_min and K_max; "
                   "solid: linear model, dashed: nonlinear model."), "",
            *_push_table(data), "",
            f"Settling time: the last time |theta| exceeds 2 % of its peak; \"> "
            f"{PUSH_DURATION:g}\" means not settled within the {PUSH_DURATION:g} s simulated. "
            "Overshoot: the back-swing past zero after the first hump, as a fraction of it.",
        ]
        lim = data.foot_limits
        if lim is not None:
            parts += ["", f"**Largest push and tilt kept in the foot** (synthesized gains): push "
                      f"{_f(lim.max_push, 5)} rad/s (worst K = {_f(lim.max_push_K)} N m/rad), "
                      f"tilt {_f(lim.max_tilt, 5)} rad (worst K = {_f(lim.max_tilt_K)} N m/rad). "
                      f"How: {lim.method}"]
    else:
        parts.append("No push responses were computed.")
    parts += [
        "", _h2("damping"), "",
        "Closed-loop roots (Eq. 31) of the synthesized gains at the ends of the interval; a "
        "complex pair is printed once (±).", "",
        *_pole_table(data), "",
        "Smallest damping ratio of the closed-loop roots over the interval, *sampled* on "
        f"{data.damping['synthesized'].n} log-spaced stiffness values (not certified):", "",
        "| gains | worst damping ratio | at K [N m/rad] | root [1/s] |", "|---|---|---|---|",
    ]
    for label, d in data.damping.items():
        parts.append(f"| {label} | {_f(d.ratio, 3)} | {_f(d.K)} | {_c(d.root, 4)} |")
    syn = data.outside[0]
    parts += [
        "", _h2("outside"), "",
        "How the gains behave if the sole is softer or stiffer than designed for: the decay "
        "rate -max Re s of the closed-loop roots (floating-point eigenvalues, 1/s) for K from "
        "0.5 K_min to 2 K_max; negative means unstable. \"Stable down to\" is the softest "
        "sampled K from which every sampled K up to K_min is stable. The last column is an "
        "exact certificate over the interval extended to twice K_max.", "",
        f"The synthesized gains stay stable down to K = {_f(syn.softest_stable_K, 4)} N m/rad "
        f"({100 * syn.softest_stable_K / iv.K_min:.3g} % of K_min) and are certified at "
        f"{_f(syn.stiff_rate, 6)} 1/s up to 2 K_max. Their decay rate is "
        f"{_f(syn.rate_at(0.9 * iv.K_min), 4)} 1/s at 0.9 K_min and "
        f"{_f(syn.rate_at(iv.K_min), 4)} 1/s at K_min.", "",
        _image("decay_vs_K.png", "Decay rate against the stiffness K; the shaded band is the "
               "design interval. Lower panel: the certified rate at each K of the interval "
               "above the certified robust rate."), "",
        *_outside_table(data),
        "", _h2("guidelines"), "",
        "Guideline rows: a point in each recommended area (A4, B, D, F) with stable zero "
        "dynamics on the whole interval (Eq. 20 at K_min) and inside the gain bounds, chosen "
        "among the area's grid points by sampled robust rate. "
        f"k rule: {data.guidelines[0].k_rule if data.guidelines else 'n/a'}. Every rate below "
        "is certified by the exact interval test (no sampling).", "",
        "| gains | area | f1 [N m/rad] | f2 [N m s/rad] | k [rad/(N m s^2)] |",
        "|---|---|---|---|---|",
        *_gains_rows(data), "",
        "| gains | certified robust decay rate [1/s] | worst-case K [N m/rad] | worst damping "
        "ratio (sampled) | settling after the push at K_min [s] | Eq. 30 K boundary [N m/rad] "
        "| Eq. 20 margin, f1 - bound [N m/rad] |",
        "|---|---|---|---|---|---|---|",
        *_rate_rows(data), "",
        "### What the comparison shows", "", _comparison(data), "",
        _image("decay_vs_k.png", "Certified robust decay rate against k with (f1, f2) held, for "
               "the synthesized and guideline (f1, f2); dots mark the k used."),
        "", _h2("areas"), "",
        _image("area_map.png", "Fig. 6 map for this robot. Areas with a star are recommended "
               "by the paper; hatched: f1 below line a at K_min, where the zero dynamics are "
               "unstable at K_min. Star: synthesized gains; plus signs: guideline gains. The "
               "right panel is sheared (height above line c) to open the thin areas near the "
               "point where b, c, d and e meet; its inset zooms on that point."),
        "", "### The ten areas", "",
        "Complex rigid-mode zeros give A1-A4, split by the Eq. 29 arrival angle alpha1 at the "
        "upper zero z1. Real zeros give six areas, one per left-to-right ordering of z2, z1, "
        "p2 and p3 (p1 > 0 is always rightmost). The areas depend on (f1, f2) only, not on K. "
        "Angles: alpha1 in (-90, 270] degrees; for complex zeros alpha2 = -alpha1 "
        "(the zeros are a conjugate pair).",
        "", _areas_table(data), "",
        "**Letter assignment.** " + LETTER_NOTE + " (More in `docs/areas.md`.)",
        "", _h2("root-loci"), "",
        _image("zero_dynamics_loci.png", "Zero-dynamics locus (Eq. 21) over K from 0 (x, Eq. "
               "22) to infinity (o, Eq. 23) at one representative point of each area; arrows "
               "point towards increasing K; red triangles: the roots at the Eq. 30 stiffness, "
               "where one root crosses s = 0."),
        "",
        _image("closed_loop_loci.png", "Closed-loop locus (Eq. 31) over k at K_min and K_max, "
               "for the synthesized (f1, f2) and the best guideline (f1, f2): k -> 0 at Eq. 32 "
               "(x), k -> infinity at the zero dynamics (o); arrows point towards increasing k; "
               "diamonds: the k used."),
        "", _h2("model"), "",
        "synth uses the linearised plant of Eq. 14 with a2 = (Mgl - K)/J; the paper prints the "
        "opposite sign in Eq. 13. The derivation and its checks are in "
        f"[{DERIVATION_DOC}]({derivation_link}).", "",
    ]
    for sec in extra_sections:
        parts += [f"## {sec.title} {{#{sec.id}}}", "", sec.markdown.strip(), ""]
        for name, cap in sec.images:
            parts += [_image(name, cap), ""]
    files = list(REPORT_FILES) + [n for s in extra_sections for n, _ in s.images]
    parts += ["## Files {#files}", "", "This report consists of:", ""]
    parts += [f"- [`{n}`]({n})" for n in files]
    return "\n".join(parts) + "\n"




_ANCHOR = re.compile(r"^(#{1,6} .*?) \{#[A-Za-z0-9_-]+\}$", re.M)


def markdown_to_html(md: str, *, images: dict[str, str] | None = None) -> str:
    """Convert the report's Markdown to HTML body text with the ``markdown`` package.

    Extensions: ``tables``, ``attr_list`` (heading anchors ``{#id}``) and ``sane_lists``.
    Tables are wrapped in a scrolling ``div`` so that a narrow window scrolls the table, not
    the page.

    Parameters
    ----------
    md : str
        The Markdown.
    images : dict, optional
        File name -> ``src`` to use for ``<img>`` (for example a ``data:`` URI); links keep
        the file name, so a click opens the file at full resolution.

    Returns
    -------
    str
        HTML.
    """
    import markdown

    body = markdown.markdown(md, extensions=["tables", "attr_list", "sane_lists"],
                             output_format="html")
    for name, src in (images or {}).items():
        body = body.replace(f'src="{html.escape(name)}"', f'src="{src}"')
    body = body.replace("<table>", '<div class="table"><table>').replace(
        "</table>", "</table></div>")
    return body


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1250px; margin: 1.5em auto;
       padding: 0 1em; line-height: 1.45; color: #222; overflow-wrap: break-word; }
h1 { border-bottom: 2px solid #ccc; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #ddd; margin-top: 1.6em; }
div.table { max-width: 100%; overflow-x: auto; margin: .8em 0; }
table { border-collapse: collapse; font-size: .86em; }
th, td { border: 1px solid #ccc; padding: .25em .45em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
tr:nth-child(even) td { background: #fafafa; }
td code { word-break: break-all; }
code { background: #f4f4f4; padding: 0 .2em; border-radius: 3px; font-size: .92em; }
pre { background: #f7f7f7; padding: .6em .8em; overflow-x: auto; border-radius: 4px; }
img { max-width: 100%; height: auto; border: 1px solid #eee; margin-top: .6em; }
a img { cursor: zoom-in; }
em { color: #555; }
"""


def _derivation_link(out: Path) -> str:
    doc = _REPO_ROOT / DERIVATION_DOC
    try:
        out.resolve().relative_to(_REPO_ROOT)
    except ValueError:
        return doc.as_uri() if doc.is_file() else DERIVATION_DOC
    return Path(os.path.relpath(doc, out.resolve())).as_posix()


def write_report(
    data: ReportData, out_dir: str | Path, *, extra_sections: Sequence[ReportSection] = ()
) -> tuple[Path, ...]:
    """Draw the figures and write ``index.html`` and ``report.md`` into ``out_dir``.

    Parameters
    ----------
    data : ReportData
        From :func:`compute_report`.
    out_dir : str or pathlib.Path
        Output folder; created if missing (see :func:`prepare_output_dir`).
    extra_sections : sequence of ReportSection, optional
        Sections appended to the report; their image files must already be in ``out_dir``.

    Returns
    -------
    tuple of pathlib.Path
        Every file written or referenced, in the order of the report's file list.
    """
    from synth.report import figures as figs

    out = prepare_output_dir(out_dir)
    for sec in extra_sections:
        for name, _ in sec.images:
            if not (out / name).is_file():
                raise ParameterError(f"section {sec.title!r} lists {name!r}, missing in {out}.")
    pr, res = data.problem, data.result
    robot, iv = pr.robot, pr.interval
    sets = data.gain_sets()
    colours = figs.gain_colours([label for label, _ in sets])
    strong = ["synthesized"] + [f"guideline {g.area}" for g in data.guidelines
                                if g.certificate is not None
                                and g.certificate.decay_rate >= 0.1 * res.certified_decay_rate]
    figs.save_figure(figs.plot_push_responses(data.pushes, colours=colours,
                                              foot=getattr(pr, "foot", None), focus=strong),
                     out / "time_response.png")
    figs.save_figure(figs.plot_decay_vs_K(figs.decay_vs_K_data(pr, res.gains), data.outside,
                                          colours=colours), out / "decay_vs_K.png")
    sweeps = [figs.KSweep("synthesized (f1, f2)", data.k_sweep, data.k_rates, res.gains.k,
                          res.certified_decay_rate, colours["synthesized"])]
    for gl in data.guidelines:
        if gl.gains is not None:
            sweeps.append(figs.KSweep(f"guideline {gl.area} (f1, f2)", gl.k_sweep, gl.k_rates,
                                      gl.gains.k, gl.certificate.decay_rate,
                                      colours[f"guideline {gl.area}"]))
    figs.save_figure(figs.plot_decay_vs_k(sweeps, upper_bound=res.upper_bound,
                                          k_max=pr.bounds.k_max), out / "decay_vs_k.png")
    marks = [figs.MapMark(label, gs.f1, gs.f2, "*" if label == "synthesized" else "P",
                          colours[label]) for label, gs in sets]
    K_lines = (math.inf, iv.K_min)
    figs.save_figure(figs.plot_area_map(figs.area_map_data(robot, data.representatives, K=K_lines,
                                                           marks=marks)), out / "area_map.png")
    loci = figs.zero_dynamics_loci_data(robot, data.representatives)
    figs.save_figure(figs.plot_zero_dynamics_loci(loci, data.representatives),
                     out / "zero_dynamics_loci.png")
    Ks = [iv.K_min] if iv.nominal else [iv.K_min, iv.K_max]
    cl = [("synthesized", figs.closed_loop_loci_data(robot, res.gains, Ks))]
    best = _best_guideline(data)
    if best is not None:
        cl.append((f"guideline {best.area}", figs.closed_loop_loci_data(robot, best.gains, Ks)))
    figs.save_figure(figs.plot_closed_loop_loci(cl), out / "closed_loop_loci.png")
    md = report_markdown(data, extra_sections=extra_sections,
                         derivation_link=_derivation_link(out))
    (out / "report.md").write_text(_ANCHOR.sub(r"\1", md), encoding="utf-8")
    names = list(REPORT_FILES[2:]) + [n for s in extra_sections for n, _ in s.images]
    uris = {}
    for name in names:
        kind = "svg+xml" if name.endswith(".svg") else "png"
        uris[name] = (f"data:image/{kind};base64,"
                      + base64.b64encode((out / name).read_bytes()).decode("ascii"))
    body = markdown_to_html(md, images=uris)
    page = ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>synth report: {html.escape(pr.name)}</title>\n<style>{_CSS}</style>\n"
            f"</head>\n<body>\n{body}\n</body>\n</html>\n")
    (out / "index.html").write_text(page, encoding="utf-8")
    return tuple(out / n for n in ("index.html", "report.md", *names))


def build_report(
    problem: Problem,
    out_dir: str | Path,
    *,
    command: str = "",
    extra_sections: Sequence[ReportSection] = (),
) -> tuple[Path, ...]:
    """Synthesize, analyse and write the report in one call.

    Parameters
    ----------
    problem : Problem
        The problem; :func:`report_refusal` must accept it.
    out_dir : str or pathlib.Path
        Output folder.
    command : str, optional
        The command that regenerates the report, printed in it.
    extra_sections : sequence of ReportSection, optional
        Extra sections (for example from a study).

    Returns
    -------
    tuple of pathlib.Path
        The files of the report.
    """
    check_report(problem, out_dir)
    data = compute_report(problem, command=command)
    own: list[ReportSection] = []
    goals = data.result.analysis.regions
    if problem.goals is not None and goals is not None:
        own.append(goals_section(goals))
    if problem.implementation is not None:
        from synth.report.sampled_data import sampled_data_section

        own.append(sampled_data_section(problem, out_dir))
    return write_report(data, out_dir, extra_sections=(*own, *extra_sections))


def goals_section(goals: GoalAnalysis) -> ReportSection:
    """The design-goals section: each goal of the problem, its certified value and method.

    Parameters
    ----------
    goals : GoalAnalysis
        The goal analysis of the synthesized gains.

    Returns
    -------
    ReportSection
        Titled "Design goals" (``id="goals"``).
    """
    rows = ["| goal | required | certified | holds | method |", "|---|---:|---:|---|---|"]
    for c in goals.goals:
        cert = "none" if c.certified is None else f"{c.certified:.6g}"
        rows.append(f"| {c.name} | {c.required:.6g} | {cert} | {'yes' if c.holds else 'NO'} "
                    f"| {c.method} |")
    over = (f" Every certified number holds for every gain within +-{100 * goals.tolerance:g} % "
            "of the printed value and every K in the interval." if goals.tolerance else "")
    md = ("The goals of the problem file, each proven over the whole stiffness interval (exact "
          "re-check on the printed floats; the methods are described in docs/goals.md)." + over
          + "\n\n" + "\n".join(rows))
    return ReportSection(title="Design goals", markdown=md, id="goals")
