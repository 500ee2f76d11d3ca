"""The report's Markdown, from a :class:`~synth.report.data.ReportData`.

One format per kind of number: gains and the certified rate of the certificate section at full
precision (``repr``, the exact floats certified); every other decay rate as
:func:`fmt_rate` (4 decimals, 1/s), so that the headline rate reads the same in the summary,
the figures and the comparison. Every user string (the problem's name, anything from a file)
goes through :func:`user_text`, which escapes HTML and Markdown. "Gridded" means evaluated on a
grid of K (floating point, not certified); "sampled-data" means the digital controller.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from synth.analysis.areas import AREAS, LETTER_NOTE, REAL_ORDERINGS, RECOMMENDED, AreaPoint
from synth.analysis.roots import loop_description
from synth.report.data import PUSH_DURATION, GainRow, ReportData, simulated_loop
from synth.report.section import ReportSection

__all__ = [
    "DAMPING_FLOOR",
    "FRAGILE_RATIO",
    "METHODS",
    "SECTIONS",
    "Risk",
    "fmt_rate",
    "report_markdown",
    "risks",
    "user_text",
]

FRAGILE_RATIO = 0.75
"""A design is flagged fragile when +-1 % gain error certifies less than this fraction of its
headline rate (or +-0.1 % less than :data:`FRAGILE_RATIO_FINE`)."""

FRAGILE_RATIO_FINE = 0.9
"""Fraction of the headline rate kept under +-0.1 % gain error below which a design is
fragile."""

DAMPING_FLOOR = 0.3
"""Damping ratio below which the worst root is flagged lightly damped (the floor of
``problems/paper_deployable.toml``), unless ``[goals] min_damping`` says otherwise."""

PERIOD_MARGIN = 2.0
"""A sampled-data design is flagged when its largest stable period is less than this multiple
of its period."""

METHODS: dict[str, str] = {
    "exact-interval-lienard-chipart":
        "exact test over the whole K interval: the Lienard-Chipart conditions of P_K(s - a), "
        "decided in rational arithmetic on the binary values of the printed floats (no grid)",
    "exact-interval-sturm":
        "exact test over the whole K interval for a loop of any order: Hurwitz at one K and no "
        "root of the constant coefficient or of the last Hurwitz determinant in the interval "
        "(Sturm counts in rationals)",
    "sos-box-lienard-chipart":
        "box certificate over the [uncertainty] box: exact vertex tests of the Hurwitz "
        "coefficients and a re-verified sum-of-squares certificate of the last Hurwitz minor",
    "hermite-bernstein-box/shift":
        "gain-box certificate of the decay rate: the Hermite matrix of P(s - a) proven "
        "positive definite on sub-boxes of (f1, f2, k, K) by Bernstein bounds, re-checked "
        "exactly",
    "hermite-bernstein-box/rotation":
        "gain-box certificate of the damping ratio: the same test on the polynomial rotated by "
        "the damping angle",
    "hermite-bernstein-box/moebius":
        "gain-box certificate of |s|: the same test after a Moebius map of the disk |s| < w",
    "arb-ball-expm+bilinear+lienard-chipart":
        "sampled-data certificate: the exact discretisation (matrix exponentials with hold and "
        "delay) enclosed in Arb ball arithmetic over pieces covering the K interval, the disk "
        "|z| < exp(-a T) mapped to a half-plane (bilinear map), Lienard-Chipart on the ball "
        "coefficients",
}
"""What each certificate method name means, in words."""


def user_text(s: Any) -> str:
    """A user string (name, anything from a file) as inert Markdown text.

    HTML specials become entities and Markdown specials are backslash-escaped, so that the
    string shows as typed and can neither inject markup nor break a table.

    Parameters
    ----------
    s : object
        The string (converted with ``str``).

    Returns
    -------
    str
        Escaped text.
    """
    text = re.sub(r"([\\`*_{}\[\]()#+\-.!|])", r"\\\1", str(s))
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return text.replace("\n", " ").replace("\r", " ")


def fmt_rate(x: float | None) -> str:
    """A decay rate for reading (4 decimals), 1/s; the one format of rates in the report.

    Parameters
    ----------
    x : float or None
        The rate.

    Returns
    -------
    str
        For example ``"3.1264"``; ``"none"`` for None, NaN or inf spelt out.
    """
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "none"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.4f}"


def _f(x: float | None, digits: int = 6) -> str:
    """A derived quantity, rounded for reading."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def _fixed(x: float, decimals: int) -> str:
    return f"{x:.{decimals}f}" if math.isfinite(x) else _f(x)


def _c(z: complex, digits: int = 6) -> str:
    if not math.isfinite(z.real):
        return "-inf"
    if abs(z.imag) < 1e-15 * max(1.0, abs(z.real)):
        return _f(z.real, digits)
    return f"{_f(z.real, digits)} {'+' if z.imag >= 0 else '-'} {_f(abs(z.imag), digits)}i"


def _method(name: str) -> str:
    return f"`{name}`"


def _settle(t: float) -> str:
    return f"> {PUSH_DURATION:g}" if not math.isfinite(t) else _f(t, 3)


SECTIONS: tuple[tuple[str, str], ...] = (
    ("summary", "Verdict"),
    ("problem", "Problem"),
    ("gains", "Recommended gains and their certificate"),
    ("time-response", "Time response to a push"),
    ("damping", "Damping and frequency of the poles"),
    ("margins", "Gain, phase and delay margins"),
    ("outside", "Outside the design interval"),
    ("guidelines", "Against the paper's guidelines"),
    ("areas", "Where the gains sit on the area map"),
    ("root-loci", "Root loci"),
    ("model", "Model"),
)


def _h2(anchor: str) -> str:
    return f"## {dict(SECTIONS)[anchor]} {{#{anchor}}}"


def _image(name: str, caption: str) -> str:
    return f"[![{caption}]({name})]({name})\n\n*{caption}*"


# --------------------------------------------------------------------------------------------
# Risks and the verdict
# --------------------------------------------------------------------------------------------


class Risk:
    """One line of the verdict: a risk (``flag``) or a check that passed or was not made.

    Parameters
    ----------
    name : str
        What is assessed.
    flag : str
        ``"risk"``, ``"ok"`` or ``"not assessed"``.
    text : str
        The numbers and what they mean.
    """

    __slots__ = ("flag", "name", "text")

    def __init__(self, name: str, flag: str, text: str) -> None:
        self.name, self.flag, self.text = name, flag, text

    def line(self) -> str:
        """The Markdown bullet.

        Returns
        -------
        str
            ``"- **RISK, fragility**: ..."``.
        """
        tag = {"risk": "RISK", "ok": "ok", "not assessed": "not assessed"}[self.flag]
        return f"- **{tag}: {self.name}.** {self.text}"


def _damping_floor(data: ReportData) -> float:
    g = data.problem.goals
    return g.min_damping if g is not None and g.min_damping is not None else DAMPING_FLOOR


def risks(data: ReportData) -> list[Risk]:
    """The risks of the recommended gains, each with its numbers.

    Parameters
    ----------
    data : ReportData
        The report's numbers.

    Returns
    -------
    list of Risk
        Fragility, damping, push limit, digital implementation, then failing goals.
    """
    out: list[Risk] = []
    pr, row, rate = data.problem, data.synthesized, data.rate
    frag = dict((t, v) for t, v in row.fragility)
    tol = pr.goals.gain_tolerance if pr.goals is not None else None
    if frag:
        fine, one = frag.get(0.001), frag.get(0.01)
        pairs = ", ".join(f"+-{100 * t:g} %: {fmt_rate(v)}" for t, v in row.fragility)
        nominal = (row.analysis.certificate.decay_rate if row.analysis is not None else rate)
        fragile = rate > 0 and ((one is not None and one < FRAGILE_RATIO * nominal)
                                or (fine is not None and fine < FRAGILE_RATIO_FINE * nominal))
        if tol:
            text = (f"the headline rate already holds for every gain within +-{100 * tol:g} %; "
                    f"certified decay rate under gain error (1/s): {pairs}.")
        else:
            text = f"certified decay rate when every gain may be off (1/s): {pairs}"
            if fragile and fine is not None:
                text += (f"; an error of 0.1 % on the gains costs "
                         f"{100 * (1 - fine / nominal):.0f} % of the rate "
                         f"({fmt_rate(nominal)} -> {fmt_rate(fine)}).")
            else:
                text += "."
        out.append(Risk("fragility", "risk" if fragile else "ok", text))
    else:
        out.append(Risk("fragility", "not assessed",
                        "the gain-box certificates do not model this loop ("
                        + loop_description(pr) + "); fragility is not certified."))
    floor = _damping_floor(data)
    if row.certified_damping is not None:
        z, how = row.certified_damping, "certified"
    else:
        z, how = row.damping.ratio, f"gridded on {row.damping.n} K, not certified"
    over = f" over gains +-{100 * tol:g} %" if tol and row.certified_damping is not None else ""
    if z is None or not math.isfinite(z):
        out.append(Risk("damping", "risk", "no damping ratio could be certified."))
    else:
        zeta = min(max(z, 0.0), 0.999999)
        overshoot = 100.0 * math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
        text = (f"worst damping ratio {_f(z, 3)} ({how}{over}): the least damped root pair "
                f"overshoots by about {overshoot:.0f} % per swing" if z < 0.999 else
                f"worst damping ratio {_f(z, 3)} ({how}{over}): every root is real, nothing "
                "oscillates")
        if z < floor:
            whose = ("the [goals] floor" if pr.goals and pr.goals.min_damping
                     else "the floor of problems/paper_deployable.toml")
            text += (f", below {floor:g} ({whose}): the ZMP rings after a push (see the time "
                     "response).")
            out.append(Risk("damping", "risk", text))
        else:
            out.append(Risk("damping", "ok", text + "."))
    lim = data.foot_limits
    if lim is not None:
        edge = lim.binding("push")
        way = "forwards (towards the toe)" if edge.direction > 0 else "backwards (towards the heel)"
        text = (f"the largest push kept on the sole for every K is {_f(lim.max_push, 3)} rad/s "
                f"{way}, at K = {_f(edge.K, 5)} N m/rad (the ZMP reaches the {edge.edge}; "
                "gridded over K, linear model; the binding case is simulated below)")
        if lim.max_push < data.push:
            out.append(Risk("push limit", "risk", text + f": a push of {data.push:g} rad/s "
                            "drives the ZMP off the sole."))
        else:
            out.append(Risk("push limit", "ok", text + "."))
    else:
        out.append(Risk("push limit", "not assessed",
                        "the problem has no [foot] table (heel and toe, m from the ankle)."))
    if data.period is not None:
        v = data.period
        ratio = v.max_stable_period / v.design_period if v.design_period > 0 else math.inf
        text = (f"the gains stay certified stable up to T = {_f(1e3 * v.max_stable_period, 4)} ms "
                f"(delay = {v.delay_ratio:.3g} T), {ratio:.2g} x the design period "
                f"{_f(1e3 * v.design_period, 4)} ms (ball-arithmetic certificate)")
        out.append(Risk("sampled-data margin", "risk" if ratio < PERIOD_MARGIN else "ok",
                        text + ("; a slower or later controller loses stability."
                                if ratio < PERIOD_MARGIN else ".")))
    else:
        m = data.margins.get("synthesized")
        dm = m.worst()[2:] if m is not None else (math.nan, math.nan)
        extra = (f" The delay margin at the actuator is {_f(1e3 * dm[0], 3)} ms at K = "
                 f"{_f(dm[1], 5)} N m/rad (gridded)." if math.isfinite(dm[0]) else "")
        out.append(Risk("sampled-data margin", "not assessed",
                        "the certificate is for a continuous-time controller; add an "
                        "[implementation] table (period, delay) to certify the digital loop."
                        + extra))
    for c in row.goal_checks:
        if not c.holds:
            out.append(Risk(f"goal {c.name}", "risk",
                            f"certified {_f(c.certified, 6)}, required {_f(c.required, 6)}."))
    return out


def _safer_design(data: ReportData, links: dict[str, str]) -> str | None:
    flagged = {r.name for r in risks(data) if r.flag == "risk"}
    if data.problem.goals is not None or not ({"fragility", "damping"} & flagged):
        return None
    link = links.get("problems/paper_deployable.toml", "`problems/paper_deployable.toml`")
    rep = links.get("reports/paper_deployable/index.html")
    same = links.get("same_robot") == "yes"
    where = "for this robot and stiffness interval" if same else "for the paper's robot"
    text = (f"- **A safer design:** the recommended gains are the pure decay-rate optimum. "
            f"{link} asks, {where}, for gains that keep their certificate under +-1 % gain "
            "error with damping >= 0.3 (a [goals] table: gain_tolerance = 0.01, "
            "min_damping = 0.3)")
    if rep:
        text += f"; its report: {rep}"
    from dataclasses import replace as _replace

    from synth.problem.goals import Goals
    from synth.report.data import report_refusal

    trial = _replace(data.problem, goals=Goals(gain_tolerance=0.01, min_damping=0.3))
    if report_refusal(trial) is None:
        return text + ". Add such a [goals] table to this problem to get them."
    return (text + ". This problem's other tables cannot be combined with [goals] yet: no "
            "synthesis method honours them together.")


def _bracket_text(data: ReportData) -> str:
    a = data.analysis
    cert = a.certificate
    refuted = getattr(cert, "refuted_rate", None)
    if refuted is None or not math.isfinite(refuted):
        return ""
    width = refuted - cert.decay_rate
    return (f" The certificate proves {fmt_rate(cert.decay_rate)} and refutes "
            f"{_f(refuted, 10)} (a bracket {_f(width, 2)} 1/s wide).")


def _summary(data: ReportData, links: dict[str, str]) -> list[str]:
    pr, row, rate = data.problem, data.synthesized, data.rate
    a = data.analysis
    g = row.gains
    rk = risks(data)
    flagged = [r for r in rk if r.flag == "risk"]
    if not a.robustly_stable:
        verdict = (f"**Verdict: NOT certified stable** over {data.scope}. Do not deploy these "
                   "gains.")
    elif flagged:
        names = ", ".join(r.name for r in flagged)
        verdict = (f"**Verdict: certified stable over {data.scope}, with "
                   f"{len(flagged)} risk{'s' if len(flagged) > 1 else ''}: {names}.**")
    else:
        verdict = f"**Verdict: certified stable over {data.scope}; no risk flagged.**"
    out = [verdict, ""]
    out.append(f"- **Recommended gains** (full precision; these exact floats are the ones "
               f"certified): f1 = `{g.f1!r}` N m/rad, f2 = `{g.f2!r}` N m s/rad, "
               f"k = `{g.k!r}` rad/(N m s^2). Download: [gains.json](gains.json) (the "
               "`synth run --json` record, for `synth check` and `synth.load_gains`) · "
               "[gains.toml](gains.toml).")
    what = loop_description(pr).split(", views at the middle")[0]
    if pr.uncertainty is not None:
        what = what.replace("nominal robot of the [uncertainty] box",
                            "for every robot of the [uncertainty] box")
    line = (f"- **Certified decay rate: {fmt_rate(rate)} 1/s** over {data.scope}: every root "
            f"of the {what} has real part at most -{fmt_rate(rate)} 1/s (method "
            f"{_method(row.method)}, see [the certificate](#gains)).")
    ub = a.upper_bound
    bound = ("1/(n ta) of the actuator lag" if pr.actuator is not None or pr.sensor is not None
             else "w(K_min)")
    if pr.implementation is None and ub is not None and ub > 0:
        line += (f" No gains can beat {bound} = {fmt_rate(ub)} 1/s on this loop; these reach "
                 f"{100 * rate / ub:.1f} % of it.")
    elif ub is not None and ub > 0:
        line += (f" (w(K_min) = {fmt_rate(ub)} 1/s bounds the continuous-time loop only; for "
                 "T > 0 it is a reference, not a bound.)")
    out.append(line)
    out += [r.line() for r in rk]
    safer = _safer_design(data, links)
    if safer:
        out.append(safer)
    best = data.best_guideline()
    if best is not None:
        line = (f"- **Against the paper's guidelines** (each certified on the same loop and "
                f"over the same sets): the best, {best.label}, certifies {fmt_rate(best.rate)} "
                f"1/s against {fmt_rate(rate)} 1/s")
        failed = [c for c in best.goal_checks if not c.holds and c.name != "robust_stability"]
        if failed:
            line += " and fails " + ", ".join(
                f"{c.name} ({_f(c.certified, 3)} < {_f(c.required, 3)})" for c in failed)
        out.append(line + "; see [the comparison](#guidelines).")
    out.append("- A decay rate bounds how fast the slowest mode's envelope shrinks; it does not "
               "alone say how quickly a push is recovered or how far the ZMP travels: the "
               f"[time response](#time-response) shows that ({simulated_loop(pr)}).")
    return out


# --------------------------------------------------------------------------------------------
# Problem: every table
# --------------------------------------------------------------------------------------------

_UNITS = {"M": "kg", "g": "m/s^2", "l": "m", "J1": "kg m^2", "J2": "kg m^2", "Mgl": "N m/rad",
          "K_min": "N m/rad", "K_max": "N m/rad", "k_min": "rad/(N m s^2)",
          "k_max": "rad/(N m s^2)", "f1_min": "N m/rad", "f1_max": "N m/rad",
          "f2_min": "N m s/rad", "f2_max": "N m s/rad", "heel": "m", "toe": "m",
          "period": "s", "delay": "s", "gain_tolerance": "relative", "min_damping": "",
          "max_frequency": "rad/s", "min_decay": "1/s", "time_constant_min": "s",
          "time_constant_max": "s", "tol": "", "max_iter": "", "starts": "",
          "exchange_rounds": ""}


def _value(v: Any) -> str:
    if isinstance(v, float):
        return f"`{v!r}`"
    if isinstance(v, tuple) and len(v) == 2 and all(isinstance(x, float) for x in v):
        return f"[`{v[0]!r}`, `{v[1]!r}`]"
    return user_text(v)


def _table_rows(name: str, obj: Any) -> list[str]:
    rows = []
    for f in fields(obj):
        v = getattr(obj, f.name)
        if v is None or f.name in ("table",):
            continue
        rows.append(f"| [{name}] | {f.name} | {_value(v)} | {_UNITS.get(f.name, '')} |")
    return rows


def _problem(data: ReportData) -> list[str]:
    pr = data.problem
    r, iv = pr.robot, pr.interval
    out = ["Every table of the problem, as synth read it (the report honours each one).", "",
           "| table | key | value | unit |", "|---|---|---|---|"]
    out += [f"| | name | {user_text(pr.name)} | |"]
    robot_rows = []
    box = pr.uncertainty
    for n in ("M", "g", "l", "J1", "J2"):
        if box is not None and n in box.uncertain:
            continue
        robot_rows.append(f"| [robot] | {n} | `{getattr(r, n)!r}` | {_UNITS[n]} |")
    out += robot_rows
    out.append(f"| (derived) | Mgl | {_f(r.Mgl, 10)} | N m/rad |")
    out.append(f"| [stiffness] | K_min | `{iv.K_min!r}` | N m/rad |")
    out.append(f"| [stiffness] | K_max | `{iv.K_max!r}` | N m/rad |")
    b = pr.bounds
    for f in fields(b):
        v = getattr(b, f.name)
        default = f.default
        if v != default:
            out.append(f"| [bounds] | {f.name} | `{v!r}` | {_UNITS.get(f.name, '')} |")
    if not b.active:
        out.append("| [bounds] | (none) | gains unbounded (k > 0, f2 > 0) | |")
    s = pr.solver
    out += [f"| [solver] | {f.name} | `{getattr(s, f.name)!r}` | |" for f in fields(s)]
    if box is not None:
        for n in box.uncertain:
            lo, hi = box.range(n)
            out.append(f"| [uncertainty] | {n} | [`{lo!r}`, `{hi!r}`] | {_UNITS.get(n, '')} |")
    for name in ("foot", "implementation", "goals", "actuator", "sensor"):
        obj = getattr(pr, name, None)
        if obj is not None:
            out += _table_rows(name, obj)
    out += ["", f"Over what every certified number of this report holds: **{data.scope}**."]
    return out


# --------------------------------------------------------------------------------------------
# Certificate
# --------------------------------------------------------------------------------------------


def _area_text(p: AreaPoint | None) -> str:
    if p is None:
        return "outside the map (f1 <= Mgl or f2 <= 0)"
    rec = "recommended by the paper" if p.recommended else "not recommended by the paper"
    return f"{p.area} ({rec})"


def _angles(p: AreaPoint) -> tuple[float, float]:
    """Arrival angles as printed: alpha1 in (-90, 270]; for complex zeros alpha2 = -alpha1."""
    a1, a2 = p.arrival_angles
    return (a1, -a1) if p.complex_zeros else (a1, a2)


def _gains_section(data: ReportData) -> list[str]:
    pr, row = data.problem, data.synthesized
    a = data.analysis
    g, cert, zd = row.gains, a.certificate, row.zero_dynamics
    out = ["Full precision; these exact floats are the ones certified.", "",
           f"- f1 = `{g.f1!r}` N m/rad", f"- f2 = `{g.f2!r}` N m s/rad",
           f"- k = `{g.k!r}` rad/(N m s^2)",
           f"- certified decay rate over {data.scope}: **{fmt_rate(data.rate)} 1/s** "
           f"(exactly `{data.rate!r}`)"]
    if data.rate != cert.decay_rate:
        out.append(f"    - the nominal gains alone certify {fmt_rate(cert.decay_rate)} 1/s "
                   f"(`{cert.method}`); the headline is the gain-box certificate "
                   f"(`{row.method}`), the figures of the nominal gains say so.")
    wK = getattr(cert, "worst_case_K", None)
    if wK is not None:
        out.append(f"    - worst-case K = {_f(wK, 8)} N m/rad")
    refuted = getattr(cert, "refuted_rate", None)
    if refuted is not None and math.isfinite(refuted):
        if pr.implementation is not None:
            T = pr.implementation.period
            out.append(
                f"    - how sure: the sampled-data certificate proves that every eigenvalue of "
                f"the loop that runs at T = {_f(1e3 * T, 4)} ms has modulus at most "
                f"exp(-{fmt_rate(cert.decay_rate)} T) for every K in the interval, and refutes "
                f"{_f(refuted, 8)} 1/s at K = {_f(wK, 6)} N m/rad: the true worst case lies in "
                f"a bracket {_f(refuted - cert.decay_rate, 2)} 1/s wide.")
        else:
            out.append(
                f"    - how sure: the exact test proves that every root has real part at most "
                f"-{fmt_rate(cert.decay_rate)} for every K in the interval, and refutes "
                f"{_f(refuted, 13)} 1/s (some K has a root at or right of minus that): the "
                f"true worst case lies in a bracket {_f(refuted - cert.decay_rate, 2)} 1/s wide.")
    ub = a.upper_bound
    if pr.implementation is None and ub is not None:
        out.append(f"- upper bound w(K_min) = {fmt_rate(ub)} 1/s (no gains do better on this "
                   f"loop); gap {fmt_rate(ub - data.rate)} 1/s")
    if row.certified_damping is not None and a.regions is not None:
        reg = a.regions
        over = f" over gains +-{100 * reg.tolerance:g} %" if reg.tolerance else ""
        out.append(f"- worst damping ratio{over}: {_f(reg.damping.value, 6)} (certified, "
                   f"`{reg.damping.method}`); largest |s|: {_f(reg.frequency.value, 6)} rad/s "
                   f"(certified, `{reg.frequency.method}`)")
    out += [
        f"- Eq. 20: f1 > {_f(zd.f1_bound, 10)} N m/rad (margin {_f(zd.f1_margin, 6)}); "
        f"Eq. 30: zero dynamics unstable below K = {_f(zd.K_boundary, 10)} N m/rad "
        f"(K_min margin {_f(zd.K_margin, 6)} N m/rad)",
        f"- **Area on the map: {_area_text(row.area)}**",
    ]
    p = row.area
    if p is not None:
        a1, a2 = _angles(p)
        out += [
            f"    - rigid-mode zeros (Eq. 23): z1 = {_c(p.z1)}, z2 = {_c(p.z2)} 1/s",
            f"    - compliance-mode poles (Eq. 22): p1 = {_f(p.p1)}, p2 = {_f(p.p2)}, "
            f"p3 = {_f(p.p3)} 1/s",
            f"    - arrival angles (Eq. 29): alpha1 = {_f(a1, 5)} deg, alpha2 = {_f(a2, 5)} deg",
            f"    - ordering: {p.ordering_text}",
        ]
    used = {row.method, cert.method}
    if a.regions is not None:
        used |= {a.regions.damping.method, a.regions.frequency.method}
    out += ["", "What the method names mean:", "",
            "| method | what it proves, and how |", "|---|---|"]
    out += [f"| `{m}` | {METHODS.get(m, 'see docs/').replace('|', chr(92) + '|')} |"
            for m in sorted(used)]
    return out


# --------------------------------------------------------------------------------------------
# Time response
# --------------------------------------------------------------------------------------------


def _leaves(data: ReportData, m: Any) -> str:
    foot = data.problem.foot
    if foot is None:
        return ""
    use = max(m.peak_zmp_front / foot.toe, m.peak_zmp_back / foot.heel)
    edge = "toe" if m.peak_zmp_front / foot.toe >= m.peak_zmp_back / foot.heel else "heel"
    if use > 1.0 + _EDGE_TOL:
        return f"**LEAVES the sole ({edge}, {100 * use:.0f} %)**"
    if use >= 1.0 - _EDGE_TOL:
        return f"at the {edge} ({100 * use:.1f} % of it)"
    return f"on the sole ({100 * use:.0f} % of the {edge})"


_EDGE_TOL = 3e-3
"""A ZMP peak within this fraction of an edge is "at the edge" (the sampled time responses
and the refined limits differ by up to about 0.1 %)."""


def _push_table(data: ReportData, case: str) -> list[str]:
    foot = data.problem.foot
    head = ("| gains | K [N m/rad] | model | push [rad/s] | 2 % settling of theta [s] | "
            "overshoot [%] | peak ZMP front [mm] | peak ZMP back [mm] | peak ankle torque "
            "[N m] | peak theta_ddot [rad/s^2] |" + (" ZMP |" if foot else ""))
    out = [head, "|" + "---|" * (10 + (1 if foot else 0))]
    for r in data.pushes:
        if r.case != case:
            continue
        m = r.response.metrics
        torque = getattr(m, "peak_ankle_torque", math.nan)
        out.append(f"| {r.label} | {_f(r.K)} | {r.model} | {r.push:+.4g} | "
                   f"{_settle(m.settling_time)} | {_fixed(100 * m.overshoot, 2)} | "
                   f"{_fixed(1e3 * m.peak_zmp_front, 2)} | {_fixed(1e3 * m.peak_zmp_back, 2)} | "
                   f"{_f(torque, 4)} | {_f(m.peak_acceleration, 4)} |"
                   + (f" {_leaves(data, m)} |" if foot else ""))
    return out


def _time_response(data: ReportData) -> list[str]:
    pr = data.problem
    out = [f"What is simulated: **{simulated_loop(pr)}**.", ""]
    out.append(
        f"A push: the body starts upright with rate theta_dot(0) = {data.push:g} rad/s, at the "
        "two ends of the stiffness interval, for the recommended gains and each guideline "
        "row's gains. Linear: the closed loop of Eq. 14 (corrected a2). Nonlinear: Eq. 9-10 "
        "with sin(theta + phi) and the foot inertia J2. The ZMP is p = -tau/(M g), positive "
        "towards the toe; the ankle torque is tau = -J2 phi_ddot - K phi.")
    out += ["", _image("time_response.png", "Push responses of theta and the ZMP; solid: linear "
                       "model, dashed: nonlinear model (each panel gives how far apart they "
                       "are)"), "", *_push_table(data, "push"), ""]
    shown = {r.label for r in data.pushes}
    missing = [r.label for r in data.rows if r.label not in shown]
    if missing:
        out += [f"Not simulated: {', '.join(missing)}: the response diverges within "
                f"{PUSH_DURATION:g} s (the gains are unstable on the loop that runs, see "
                "[the guideline comparison](#guidelines)).", ""]
    lim = data.foot_limits
    if lim is not None:
        edge = lim.binding("push")
        out += [
            "### The binding case on the foot", "",
            f"The largest push kept on the sole for every K of the interval is "
            f"**{_f(lim.max_push, 4)} rad/s**, set by a push "
            f"{'forwards' if edge.direction > 0 else 'backwards'} "
            f"at K = {_f(edge.K, 6)} N m/rad, where the ZMP reaches the {edge.edge}. Below, "
            f"every row is pushed with exactly that push ({edge.direction * edge.limit:+.4g} "
            "rad/s) at that K: a row whose ZMP leaves the sole is flagged.", "",
            *_push_table(data, "binding"), "",
            f"Largest tilt kept on the sole: {_f(lim.max_tilt, 4)} rad (worst K = "
            f"{_f(lim.max_tilt_K, 6)} N m/rad). How they are found: {user_text(lim.method)}", ""]
    out.append(f"Settling time: the last time |theta| exceeds 2 % of its peak; \"> "
               f"{PUSH_DURATION:g}\" means not settled within the {PUSH_DURATION:g} s simulated. "
               "Overshoot: the back-swing past zero after the first hump, as a fraction of it.")
    return out


# --------------------------------------------------------------------------------------------
# Damping, margins, outside
# --------------------------------------------------------------------------------------------


def _pole_table(data: ReportData) -> list[str]:
    sampled = data.problem.implementation is not None
    head = "| K [N m/rad] | root s [1/s] |"
    if sampled:
        head += " z = exp(s T) |"
    head += " damping ratio | natural frequency [rad/s] | damped frequency [Hz] |"
    out = [head, "|" + "---|" * (6 if sampled else 5)]
    for pd in data.poles:
        seen: set[tuple[float, float]] = set()
        zs = pd.z if pd.z is not None else [None] * len(pd.roots)
        for s, z, zeta, wn, wd in zip(pd.roots, zs, pd.damping, pd.natural_frequency,
                                      pd.damped_frequency, strict=True):
            if not math.isfinite(s.real):
                if sampled:
                    out.append(f"| {_f(pd.K)} | -inf | 0 (the held input) | 1 | inf | 0 |")
                continue
            key = (round(s.real, 9), round(abs(s.imag), 9))
            if s.imag < 0 and key in seen:
                continue
            seen.add(key)
            root = _c(s, 5).replace(" + ", " ± ") if s.imag > 0 else _c(s, 5)
            cells = f"| {_f(pd.K)} | {root} |"
            if sampled:
                zz = complex(z)
                cells += (f" {_c(zz, 6).replace(' + ', ' ± ')} |" if s.imag > 0
                          else f" {_c(zz, 6)} |")
            out.append(cells + f" {_f(float(zeta), 3)} | {_f(float(wn), 4)} | "
                               f"{_f(float(wd) / (2 * math.pi), 3)} |")
    return out


def _damping(data: ReportData) -> list[str]:
    pr = data.problem
    out = [f"Roots of the {loop_description(pr)}, for the recommended gains at the ends of the "
           "interval and at the certificate's worst K; a complex pair is printed once (±).", "",
           *_pole_table(data), ""]
    out += ["Worst damping ratio of each row: certified where the gain-box certificates model "
            "the loop (over the same sets as the headline), and gridded on the loop that runs "
            "(not certified; between grid points it may be a little smaller).", "",
            "| gains | worst damping ratio, certified | worst damping ratio, gridded | "
            "at K [N m/rad] | root [1/s] |", "|---|---|---|---|---|"]
    for r in data.rows:
        d = r.damping
        cert = _f(r.certified_damping, 4) if r.certified_damping is not None else "not certified"
        out.append(f"| {r.label} | {cert} | {_f(d.ratio, 4)} (n = {d.n}) | {_f(d.K)} | "
                   f"{_c(d.root, 4)} |")
    return out


def _margins(data: ReportData) -> list[str]:
    pr = data.problem
    m0 = data.margins["synthesized"]
    pm, pm_K, dm, dm_K = m0.worst()
    how = ("the exact discretisation with its hold and delay" if pr.implementation
           else "continuous time")
    lags = [lag.describe() for lag in (pr.actuator, pr.sensor) if lag is not None]
    if lags:
        how += ", with " + " and ".join(lags)
    out = [
        f"The loop is broken at the actuator command ({how}). "
        "**None of these margins is certified**: they are evaluated with python-control's "
        "frequency response (crossings refined by Brent's method) at each K of a grid of "
        f"{m0.K.size} stiffness values; the gain margins by bisection on the factor of the loop "
        "gain k of the closed loop's eigenvalues on the same grid. The certified numbers of "
        "this report are the decay rate, damping and |s| (and the largest stable period of a "
        "sampled-data loop).", "",
        _image("margins.png", "Phase and delay margins at the actuator against K (gridded)"),
        "",
        "| gains | phase margin, min [deg] | at K [N m/rad] | delay margin, min [ms] | at K "
        "[N m/rad] | gain can fall by | gain can rise by | K grid |",
        "|---|---|---|---|---|---|---|---|"]
    for label, m in data.margins.items():
        p, pK, d, dK = m.worst()
        down = ("any factor" if m.gain_down == 0.0
                else f"x {_f(m.gain_down, 4)} (at K = {_f(m.gain_down_K, 5)})")
        up = ("any factor" if math.isinf(m.gain_up)
              else f"x {_f(m.gain_up, 4)} (at K = {_f(m.gain_up_K, 5)})")
        out.append(f"| {label} | {_f(p, 4)} | {_f(pK, 5)} | {_f(1e3 * d, 4)} | {_f(dK, 5)} | "
                   f"{down} | {up} | {m.K.size} |")
    out += ["", f"For the recommended gains an extra delay of {_f(1e3 * dm, 3)} ms at the "
            f"actuator (at K = {_f(dm_K, 5)} N m/rad) takes the phase margin "
            f"({_f(pm, 3)} deg at K = {_f(pm_K, 5)} N m/rad) to zero."
            " \"Any factor\": no loss of stability for gain factors in [1e-3, 1e3]."]
    if data.period is not None:
        v = data.period
        out += ["", f"Sampled-data margin (certified, ball arithmetic): the recommended gains stay "
                f"stable up to T = {_f(1e3 * v.max_stable_period, 5)} ms and are proven unstable "
                f"at {_f(1e3 * v.max_stable_refuted, 5)} ms (delay = {v.delay_ratio:.3g} T); "
                f"see [sampled-data](#sampled-data)."]
    return out


def _outside(data: ReportData) -> list[str]:
    pr = data.problem
    iv = pr.interval
    syn = data.outside[0]
    zd = data.synthesized.zero_dynamics
    out = [f"How the gains behave if the sole is softer or stiffer than designed for: the decay "
           f"rate -max Re s of the {loop_description(pr)} (gridded, 1/s) for K from 0.5 K_min "
           "to 2 K_max; negative means unstable. \"Stable down to\" is the stiffness where the "
           "loop loses stability, located by bisection to 1e-9 relative on the eigenvalues (not "
           "certified; the Eq. 30 boundary, where the zero dynamics lose stability, is given "
           "beside it). The last column certifies the interval extended to twice K_max.", ""]
    if syn.boundary_K is None:
        soft = f"every K of the grid down to {_f(syn.K[0], 4)} N m/rad is stable"
    else:
        soft = (f"they stay stable down to K = {_f(syn.boundary_K, 7)} N m/rad "
                f"({100 * syn.boundary_K / iv.K_min:.3g} % of K_min; Eq. 30 boundary "
                f"{_f(zd.K_boundary, 7)} N m/rad)")
    cert = (f" and are certified at {fmt_rate(syn.stiff_rate)} 1/s up to 2 K_max"
            if syn.stiff_rate is not None else "")
    who = "the recommended gains"
    if data.decay_K.nominal_rate is not None:
        who += " (the nominal gains, without the gain box of the headline)"
    if pr.uncertainty is not None:
        who += " (the nominal robot; the certified column covers the box)"
    out += [f"For {who} {soft}{cert}. Their decay rate is "
            f"{fmt_rate(syn.rate_at(0.9 * iv.K_min))} 1/s at 0.9 K_min and "
            f"{fmt_rate(syn.rate_at(iv.K_min))} 1/s at K_min (gridded).", "",
            _image("decay_vs_K.png", "Decay rate against the stiffness K; the shaded band is "
                   "the design interval, the dashed red line the certified rate "
                   f"{fmt_rate(data.rate)} 1/s over {data.scope}. Lower panel: each K's rate "
                   "above it."), ""]
    Ks = [0.5 * iv.K_min, iv.K_min, iv.K_max, 2.0 * iv.K_max]
    head = ("| gains | " + " | ".join(f"K = {_f(K)}" for K in Ks) + " | stable down to K "
            f"[N m/rad] | certified over [{_f(syn.stiff.K_min)}, {_f(syn.stiff.K_max)}] |")
    out += [head, "|" + "---|" * (len(Ks) + 3)]
    for c in data.outside:
        cells = " | ".join(fmt_rate(c.rate_at(K)) for K in Ks)
        soft = ("below " + _f(c.K[0]) if c.boundary_K is None else
                "K_min (none below)" if c.boundary_K >= iv.K_min else _f(c.boundary_K, 7))
        cert = fmt_rate(c.stiff_rate) if c.stiff_rate is not None else "not computed"
        out.append(f"| {c.label} | {cells} | {soft} | {cert} |")
    return out


# --------------------------------------------------------------------------------------------
# Guidelines
# --------------------------------------------------------------------------------------------


def _goal_cell(r: GainRow, name: str) -> str:
    c = next((c for c in r.goal_checks if c.name == name), None)
    if c is None:
        return "not certified"
    return f"{_f(c.certified, 4)} ({'holds' if c.holds else 'FAILS'})"


def _guidelines(data: ReportData) -> list[str]:
    pr = data.problem
    rule = data.guidelines[0].k_rule if data.guidelines else "n/a"
    out = [
        "Guideline rows: a point in each recommended area (A4, B, D, F) with stable zero "
        "dynamics on the whole interval (Eq. 20 at K_min) and inside the gain bounds, chosen "
        "among the area's grid points by the paper's rules on its continuous-time loop. "
        f"k rule: {rule}. **Every row is then certified on the loop this problem states, over "
        f"the same sets as the recommended gains ({data.scope})**, with the same goals.", "",
        "| gains | area | f1 [N m/rad] | f2 [N m s/rad] | k [rad/(N m s^2)] |",
        "|---|---|---|---|---|"]
    for r in data.rows:
        area = r.area.area if r.area is not None else "outside"
        out.append(f"| {r.label} | {area} | `{r.gains.f1!r}` | `{r.gains.f2!r}` | "
                   f"`{r.gains.k!r}` |")
    for gl in data.guidelines:
        if gl.gains is None:
            out.append(f"| guideline {gl.area} | {gl.area} | n/a | n/a | n/a |")
    goal_names = [c.name for c in data.synthesized.goal_checks if c.name != "robust_stability"]
    frag = any(r.fragility for r in data.rows)
    head = "| gains | certified decay rate [1/s] | method | worst-case K [N m/rad] |"
    head += "".join(f" {n} [{_GOAL_UNITS.get(n, '')}] |" for n in goal_names)
    if goal_names:
        head += " all goals |"
    if frag:
        head += " decay under +-1 % gain error [1/s] |"
    head += (" worst damping | settling after the push at K_min [s] | Eq. 30 K boundary "
             "[N m/rad] | Eq. 20 margin [N m/rad] |")
    n_cols = head.count("|") - 1
    out += ["", head, "|" + "---|" * n_cols]
    iv = pr.interval
    for r in data.rows:
        run = next((p for p in data.pushes if p.label == r.label and p.K == iv.K_min
                    and p.model == "linear" and p.case == "push"), None)
        ts = _settle(run.response.metrics.settling_time) if run is not None else "n/a"
        cells = f"| {r.label} | {fmt_rate(r.rate)} | `{r.method}` | {_f(r.worst_K, 7)} |"
        cells += "".join(f" {_goal_cell(r, n)} |" for n in goal_names)
        if goal_names:
            cells += f" {'yes' if r.goals_hold else 'NO'} |"
        if frag:
            v = dict(r.fragility).get(0.01)
            cells += f" {fmt_rate(v) if r.fragility else 'not certified'} |"
        zeta = (f"{_f(r.certified_damping, 3)} (certified)" if r.certified_damping is not None
                else f"{_f(r.damping.ratio, 3)} (gridded)")
        cells += (f" {zeta} | {ts} | {_f(r.zero_dynamics.K_boundary, 7)} | "
                  f"{_f(r.zero_dynamics.f1_margin, 6)} |")
        out.append(cells)
    out += ["", "### What the comparison shows", "", *_comparison(data), "",
            _image("decay_vs_k.png", "Robust decay rate against k with (f1, f2) held, for the "
                   "recommended and guideline (f1, f2), on the loop the problem states; markers: "
                   "the k used")]
    return out


_GOAL_UNITS = {"min_damping": "ratio", "max_frequency": "rad/s", "min_decay": "1/s",
               "gain_tolerance": "relative"}


def _comparison(data: ReportData) -> list[str]:
    syn = data.synthesized
    rate = data.rate
    lines = [f"- The recommended gains lie in area {_area_text(syn.area)}."]
    best = data.best_guideline()
    if best is not None:
        failed = [c for c in best.goal_checks if not c.holds]
        mine_fail = [c for c in syn.goal_checks if not c.holds]
        line = (f"- The best guideline row on this loop is {best.label}: certified "
                f"{fmt_rate(best.rate)} 1/s against {fmt_rate(rate)} 1/s, over the same sets.")
        if failed and not mine_fail:
            names = ", ".join(f"{c.name} (certified {_f(c.certified, 3)}, required "
                              f"{_f(c.required, 3)})" for c in failed)
            line += (f" It fails {names}, which the recommended gains meet: the goals, not "
                     "(f1, f2) alone, set the recommended design apart.")
        elif best.rate > rate:
            line += (" It certifies a higher rate: the recommended gains trade rate for the "
                     "problem's goals.")
        else:
            line += (" Both k are tuned to the same precision (on the paper's loop), so the "
                     "difference comes from (f1, f2).")
        lines.append(line)
        if syn.area is not None and best.area is not None and syn.area.area == best.area.area:
            lines.append(
                f"- The recommended gains are themselves in area {best.area.area}: the area "
                "rule does not pick a point; the guideline rows show what the best point of a "
                "160 x 160 grid per area gives.")
    for gl, r in ((g, data.row(f"guideline {g.area}")) for g in data.guidelines):
        if gl.gains is None:
            lines.append(f"- Area {gl.area}: {user_text(gl.note)}.")
        elif r is not None and r.rate < 0.1 * rate:
            zd = r.zero_dynamics
            verdict = (f"the certified rate is only {fmt_rate(r.rate)} 1/s" if r.rate > 0 else
                       f"it is not certified stable over {data.scope} (rate "
                       f"{fmt_rate(r.rate)} 1/s)")
            lines.append(
                f"- Area {gl.area} meets Eq. 20 at K_min only in a thin wedge: its best point has "
                f"f1 only {_f(zd.f1_margin, 4)} N m/rad above the Eq. 20 bound "
                f"{_f(zd.f1_bound, 7)} N m/rad, so the zero dynamics are barely stable at K_min "
                f"and {verdict}.")
    sw = data.sweeps[0]
    i = int(np.argmax(sw.rate))
    k_peak, r_peak = float(sw.k[i]), float(sw.rate[i])
    k_max = data.problem.bounds.k_max
    kind = "certified" if data.decay_K.certified_each else "gridded"
    if data.decay_K.nominal_rate is not None:
        kind += " (nominal gains, no gain box)"
    if math.isfinite(k_max) and k_peak > k_max * (1.0 + 1e-9):
        lines.append(
            f"- \"k as big as possible\" is cut short by the bound k <= {_f(k_max, 6)}: the "
            f"recommended k is {_f(sw.chosen_k, 6)}. With the same (f1, f2) and no bound the "
            f"{kind} rate would peak at k = {_f(k_peak, 6)} ({fmt_rate(r_peak)} 1/s).")
    else:
        lines.append(
            f"- \"k as big as possible\" stops paying: for the recommended (f1, f2) the {kind} "
            f"rate peaks at k = {_f(k_peak, 6)} ({fmt_rate(r_peak)} 1/s; the recommended k is "
            f"{_f(sw.chosen_k, 6)}) and falls to {fmt_rate(float(sw.rate[-1]))} 1/s at "
            f"k = {_f(float(sw.k[-1]), 4)}, the largest k swept.")
    lines.append(
        "- The synthesis tunes f1, f2 and k together for the loop the problem states; no area "
        "rule finds that point, because it is one point, not an area.")
    return lines


# --------------------------------------------------------------------------------------------
# Areas, loci, model, reproduce, files
# --------------------------------------------------------------------------------------------


def _areas_table(data: ReportData) -> list[str]:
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
    return out


def _paper_loop_note(data: ReportData) -> str:
    pr = data.problem
    if pr.implementation is None and pr.loop.quartic:
        return ""
    return (f"These are the paper's views of its continuous-time loop; the loop this problem "
            f"states is the {loop_description(pr)}. ")


def _areas(data: ReportData) -> list[str]:
    return [
        _paper_loop_note(data) + "The map depends on (f1, f2) and the robot only.", "",
        _image("area_map.png", "Fig. 6 map for this robot. Areas with a star are recommended "
               "by the paper; hatched: f1 below line a at K_min, where the zero dynamics are "
               "unstable at K_min. Star: recommended gains; plus signs: guideline gains. The "
               "right panel is sheared (height above line c) to open the thin areas near the "
               "point where b, c, d and e meet; its inset zooms on that point, and an arrow "
               "points to the recommended gains when they lie outside it."),
        "", "### The ten areas", "",
        "Complex rigid-mode zeros give A1-A4, split by the Eq. 29 arrival angle alpha1 at the "
        "upper zero z1. Real zeros give six areas, one per left-to-right ordering of z2, z1, "
        "p2 and p3 (p1 > 0 is always rightmost). The areas depend on (f1, f2) only, not on K. "
        "Angles: alpha1 in (-90, 270] degrees; for complex zeros alpha2 = -alpha1 "
        "(the zeros are a conjugate pair).",
        "", *_areas_table(data), "",
        "**Letter assignment.** " + LETTER_NOTE + " (More in docs/areas.md.)"]


def _loci(data: ReportData) -> list[str]:
    pr = data.problem
    extra = ""
    if pr.implementation is not None or not pr.loop.quartic:
        extra = (" Gold stars: the roots of the loop that runs at the k used ("
                 f"{loop_description(pr)}): the certificate's line and rays bound those.")
    return [
        _paper_loop_note(data).strip(), "",
        _image("zero_dynamics_loci.png", "Zero-dynamics locus (Eq. 21) over K from 0 (x, Eq. "
               "22) to infinity (o, Eq. 23) at one representative point of each area; arrows "
               "point towards increasing K; red triangles: the roots at the Eq. 30 stiffness, "
               "where one root crosses s = 0; beside each panel a zoom on the grey box."), "",
        _image("closed_loop_loci.png", "Closed-loop locus (Eq. 31) over k at K_min and K_max, "
               "for the recommended (f1, f2) and the best guideline (f1, f2): k -> 0 at Eq. 32 "
               "(x), k -> infinity at the zero dynamics (o); arrows point towards increasing k; "
               "white diamonds: the roots at the k used. Dashed red line: Re s = -(certified "
               f"rate) = -{fmt_rate(data.rate)}; dotted purple rays: the certified worst "
               "damping ratio, where certified." + extra),
    ]


def _model(link: str) -> list[str]:
    return ["synth uses the linearised plant of Eq. 14 with a2 = (Mgl - K)/J; the paper prints "
            "the opposite sign in Eq. 13. The derivation and its checks are in "
            f"{link}."]


def report_markdown(
    data: ReportData,
    *,
    extra_sections: Sequence[ReportSection] = (),
    links: dict[str, str] | None = None,
    provenance: Sequence[str] = (),
    files: Sequence[str] = (),
) -> str:
    """The report as Markdown (images referenced by file name).

    Level-2 headings carry ``{#id}`` anchors (the ``attr_list`` syntax); the writer keeps them
    for the HTML and strips them from ``report.md``.

    Parameters
    ----------
    data : ReportData
        The numbers.
    extra_sections : sequence of ReportSection, optional
        Sections added before the file list (design goals, sampled data, studies).
    links : dict, optional
        Repository path -> Markdown link (relative to the report folder), for the docs and
        problem files the report points to; plain text where absent.
    provenance : sequence of str, optional
        Lines of the "Reproduce" section (version, commit, date, dependencies).
    files : sequence of str, optional
        Every file of the report, for the file list.

    Returns
    -------
    str
        The Markdown text.
    """
    links = dict(links or {})
    pr = data.problem
    toc = list(SECTIONS) + [(s.id, s.title) for s in extra_sections]
    toc += [("reproduce", "Reproduce"), ("files", "Files")]
    parts = [f"# synth report: {user_text(pr.name)}", ""]
    parts += ["**Contents:** " + " · ".join(f"[{t}](#{s})" for s, t in toc), ""]
    parts += [_h2("summary"), "", *_summary(data, links), ""]
    parts += [_h2("problem"), "", *_problem(data), ""]
    parts += [_h2("gains"), "", *_gains_section(data), ""]
    parts += [_h2("time-response"), "", *_time_response(data), ""]
    parts += [_h2("damping"), "", *_damping(data), ""]
    parts += [_h2("margins"), "", *_margins(data), ""]
    parts += [_h2("outside"), "", *_outside(data), ""]
    parts += [_h2("guidelines"), "", *_guidelines(data), ""]
    parts += [_h2("areas"), "", *_areas(data), ""]
    parts += [_h2("root-loci"), "", *_loci(data), ""]
    derivation = links.get("docs/derivation.md", "docs/derivation.md (in the synth repository)")
    parts += [_h2("model"), "", *_model(derivation), ""]
    for sec in extra_sections:
        parts += [f"## {user_text(sec.title)} {{#{sec.id}}}", "", sec.markdown.strip(), ""]
        for name, cap in sec.images:
            parts += [_image(name, cap), ""]
    parts += ["## Reproduce {#reproduce}", ""]
    if data.command:
        parts += ["Regenerate this report with one command, from the repository root:", "",
                  "    " + data.command.replace("\n", " "), ""]
    parts += [*provenance, ""]
    parts += ["## Files {#files}", "", "This report consists of:", ""]
    parts += [f"- [`{n}`]({n})" for n in files]
    return "\n".join(parts) + "\n"
