"""The report: synthesized gains set beside the paper's root-locus guidelines.

:func:`compute_report` does every computation and returns a :class:`ReportData`;
:func:`write_report` draws the figures and writes ``index.html`` (self-contained, images
embedded) and ``report.md`` (its Markdown twin, images as files). Extra sections (for example a
study) are passed as :class:`ReportSection` objects.
"""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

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
from synth.analysis.decay import nominal_optimum
from synth.analysis.guidelines import GuidelinePoint, certified_k_sweep, guideline_gains
from synth.errors import ParameterError
from synth.model.parameters import Gains
from synth.problem import Problem
from synth.synthesis import SynthesisResult, synthesize

__all__ = [
    "DERIVATION_NOTE",
    "REPORT_FILES",
    "ReportData",
    "ReportSection",
    "build_report",
    "compute_report",
    "markdown_to_html",
    "report_markdown",
    "write_report",
]

REPORT_FILES: tuple[str, ...] = (
    "index.html",
    "report.md",
    "area_map.png",
    "zero_dynamics_loci.png",
    "closed_loop_loci.png",
    "decay_vs_K.png",
    "decay_vs_k.png",
)
"""Files :func:`write_report` writes (before those of extra sections)."""


@dataclass(frozen=True, slots=True)
class ReportSection:
    """An extra section appended to the report (the hook for studies).

    Parameters
    ----------
    title : str
        Section heading.
    markdown : str
        Body in the Markdown subset of :func:`markdown_to_html`.
    images : tuple of (str, str)
        ``(file name in the output folder, caption)`` pairs; the files must already exist there
        when :func:`write_report` runs.
    """

    title: str
    markdown: str
    images: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if not self.title.strip():
            raise ParameterError("a report section needs a title.")
        for item in self.images:
            if len(item) != 2 or "/" in item[0] or "\\" in item[0]:
                raise ParameterError(
                    f"section images are (file name, caption) pairs in the output folder, "
                    f"got {item!r}."
                )
        object.__setattr__(self, "images", tuple(tuple(i) for i in self.images))


@dataclass(frozen=True, slots=True)
class ReportData:
    """Every number the report prints or plots.

    Parameters
    ----------
    problem : Problem
        The problem.
    result : SynthesisResult
        The certified synthesis.
    area : AreaPoint or None
        Area of the synthesized (f1, f2); None if they lie outside the map.
    representatives : dict
        Area name -> :class:`AreaPoint`, one well inside each area.
    guidelines : tuple of GuidelinePoint
        Gains built by the paper's rules in A4, B, D and figs.
    k_sweep : numpy.ndarray
        k values of the synthesized (f1, f2) sweep, rad/(N m s^2); it ignores the k bounds,
        to show where a larger k stops paying.
    k_rates : numpy.ndarray
        Certified robust decay rate at each, 1/s.
    command : str
        The command that regenerates the report.
    """

    problem: Problem
    result: SynthesisResult
    area: AreaPoint | None
    representatives: dict[str, AreaPoint]
    guidelines: tuple[GuidelinePoint, ...]
    k_sweep: np.ndarray
    k_rates: np.ndarray
    command: str


def compute_report(
    problem: Problem, *, result: SynthesisResult | None = None, command: str = ""
) -> ReportData:
    """Synthesize (unless given a result) and compute the area and guideline analysis.

    Parameters
    ----------
    problem : Problem
        The problem.
    result : SynthesisResult, optional
        A synthesis of ``problem`` to use instead of running :func:`synthesize`.
    command : str, optional
        The command that regenerates the report, printed in it.

    Returns
    -------
    ReportData
        The numbers.
    """
    if result is None:
        result = synthesize(problem)
    elif result.problem != problem:
        raise ParameterError("the synthesis result given is for another problem.")
    robot, g = problem.robot, result.gains
    try:
        area = classify_area(robot, g.f1, g.f2)
    except ParameterError:
        area = None
    # The sweep ignores the k bounds on purpose: it shows where a larger k stops paying.
    k_ref = nominal_optimum(robot, problem.interval.K_min).k
    extra = [g.k] + ([problem.bounds.k_max] if math.isfinite(problem.bounds.k_max) else [])
    ks = np.unique(np.concatenate([k_ref * np.logspace(-2.0, 3.0, 31),
                                   g.k * np.logspace(-0.4, 0.4, 41), extra]))
    rates = certified_k_sweep(problem, g.f1, g.f2, ks)
    return ReportData(problem, result, area, representative_points(robot),
                      guideline_gains(problem), ks, rates, command)


def _f(x: float, digits: int = 6) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def _c(z: complex) -> str:
    if abs(z.imag) < 1e-15 * max(1.0, abs(z.real)):
        return _f(z.real, 6)
    return f"{_f(z.real, 6)} {'+' if z.imag >= 0 else '-'} {_f(abs(z.imag), 6)}i"


def _area_text(p: AreaPoint | None) -> str:
    if p is None:
        return "outside the map (f1 <= Mgl or f2 <= 0)"
    rec = "recommended by the paper" if p.recommended else "not recommended by the paper"
    return f"{p.area} ({rec})"


def _row(label: str, area: str, gains: Gains, cert, zd) -> str:
    return (f"| {label} | {area} | {gains.f1!r} | {gains.f2!r} | {gains.k!r} | "
            f"{_f(cert.decay_rate, 7)} | {_f(cert.worst_case_K, 7)} | {_f(zd.K_boundary, 7)} | "
            f"{_f(zd.f1_margin, 6)} |")


def _comparison(data: ReportData) -> str:
    res, iv = data.result, data.problem.interval
    best_syn = res.certified_decay_rate
    w = res.upper_bound
    rows = [g for g in data.guidelines if g.certificate is not None]
    lines = [
        f"- The synthesized gains are certified to decay at {_f(best_syn, 7)} 1/s or faster for "
        f"every K in [{_f(iv.K_min)}, {_f(iv.K_max)}] N m/rad. That is "
        f"{100 * best_syn / w:.2f} % of the bound w(K_min) = {_f(w, 7)} 1/s that no gains can "
        "beat.",
        f"- They lie in area {_area_text(data.area)}.",
    ]
    if rows:
        top = max(rows, key=lambda g: g.certificate.decay_rate)
        rate = top.certificate.decay_rate
        ratio = best_syn / rate if rate > 0 else math.inf
        lines.append(
            f"- The best guideline point is in area {top.area}: {_f(rate, 7)} 1/s. The "
            f"synthesized gains are {_f(best_syn - rate, 4)} 1/s faster "
            f"({_f(ratio, 3)} times the guideline rate)."
        )
        for g in rows:
            zd = g.zero_dynamics
            if g.certificate.decay_rate < 0.1 * best_syn:
                lines.append(
                    f"- Area {g.area} meets Eq. 20 at K_min only in a thin wedge: its best point "
                    f"has f1 only {_f(zd.f1_margin, 4)} N m/rad above the Eq. 20 bound "
                    f"{_f(zd.f1_bound, 7)} N m/rad, so the zero dynamics are barely stable at "
                    f"K_min and the certified rate is only {_f(g.certificate.decay_rate, 4)} 1/s."
                )
    empty = [g for g in data.guidelines if g.certificate is None]
    for g in empty:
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
            f"{_f(float(kr[-1]), 4)} 1/s at k = {_f(float(ks[-1]), 4)}."
        )
    else:
        lines.append(
            f"- \"k as big as possible\" stops paying: for the synthesized (f1, f2) the "
            f"certified rate peaks at k = {_f(k_peak, 6)} ({_f(r_peak, 7)} 1/s; the synthesized "
            f"k is {_f(k_syn, 6)}) and falls to {_f(float(kr[-1]), 4)} 1/s at "
            f"k = {_f(float(ks[-1]), 4)}, the largest k swept. As k grows the closed loop "
            "approaches its zero dynamics, which are slower than the best closed loop."
            + (f" The bound k <= {_f(k_max, 6)} is active, but with these f1, f2 a larger k "
               "would not pay either." if math.isfinite(k_max) and k_syn >= k_max * (1 - 1e-9)
               else "")
        )
    lines.append(
        "- The guideline rows take the best grid point of each area and k by the rule in the "
        "table note, so they are the most favourable reading of the paper's rules. The "
        "synthesis tunes f1, f2 and k together and ends where several closed-loop roots "
        "coalesce; no area rule finds that point, because it is one point, not an area."
    )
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
        ang = f"{_f(p.arrival_angles[0], 4)}, {_f(p.arrival_angles[1], 4)}" if p else "n/a"
        rep = f"({_f(p.f1, 6)}, {_f(p.f2, 6)})" if p else "not found on the scan"
        out.append(f"| {name} | {what} | {ang} | {'yes' if name in RECOMMENDED else 'no'} | "
                   f"{rep} |")
    return "\n".join(out)


def _image(name: str, caption: str) -> str:
    return f"![{caption}]({name})\n\n*{caption}*"


def report_markdown(data: ReportData, *, extra_sections: Sequence[ReportSection] = ()) -> str:
    """The report as Markdown (images referenced by file name).

    Parameters
    ----------
    data : ReportData
        From :func:`compute_report`.
    extra_sections : sequence of ReportSection, optional
        Sections appended before the file list.

    Returns
    -------
    str
        The Markdown text.
    """
    pr, res = data.problem, data.result
    r, iv, g = pr.robot, pr.interval, res.gains
    cert, zd = res.certificate, res.zero_dynamics
    a = data.area
    parts = [f"# synth report: {pr.name}", ""]
    if data.command:
        parts += [f"Regenerate this report with one command (from the repository root): "
                  f"`{data.command}`", ""]
    parts += [
        "## Problem", "",
        "| M [kg] | g [m/s^2] | l [m] | J1 [kg m^2] | J2 [kg m^2] | Mgl [N m/rad] | "
        "K_min [N m/rad] | K_max [N m/rad] |",
        "|---|---|---|---|---|---|---|---|",
        f"| {r.M!r} | {r.g!r} | {r.l!r} | {r.J1!r} | {r.J2!r} | {r.Mgl!r} | {iv.K_min!r} | "
        f"{iv.K_max!r} |", "",
        f"Gain bounds: {'as in the problem file' if pr.bounds.active else 'none'} "
        f"(k in [{_f(pr.bounds.k_min)}, {_f(pr.bounds.k_max)}], f1 in [{_f(pr.bounds.f1_min)}, "
        f"{_f(pr.bounds.f1_max)}], f2 in [{_f(pr.bounds.f2_min)}, {_f(pr.bounds.f2_max)}]).", "",
        "## Synthesized gains", "",
        "Full precision; these exact floats are the ones certified.", "",
        f"- f1 = `{g.f1!r}` N m/rad",
        f"- f2 = `{g.f2!r}` N m s/rad",
        f"- k = `{g.k!r}` rad/(N m s^2)",
        f"- certified robust decay rate: **{cert.decay_rate!r} 1/s** (exact test; it refutes "
        f"{cert.refuted_rate!r}), worst-case K = {cert.worst_case_K!r} N m/rad",
        f"- upper bound w(K_min) = {cert.upper_bound!r} 1/s; gap {_f(cert.gap, 4)} 1/s",
        f"- Eq. 20: f1 > {_f(zd.f1_bound, 10)} N m/rad (margin {_f(zd.f1_margin, 6)}); "
        f"Eq. 30: zero dynamics unstable below K = {_f(zd.K_boundary, 10)} N m/rad "
        f"(K_min margin {_f(zd.K_margin, 6)} N m/rad)",
        f"- **Area on the map: {_area_text(a)}**",
    ]
    if a is not None:
        parts += [
            f"  - rigid-mode zeros (Eq. 23): z1 = {_c(a.z1)}, z2 = {_c(a.z2)} 1/s",
            f"  - compliance-mode poles (Eq. 22): p1 = {_f(a.p1)}, p2 = {_f(a.p2)}, "
            f"p3 = {_f(a.p3)} 1/s",
            f"  - arrival angles (Eq. 29): alpha1 = {_f(a.arrival_angles[0], 5)} deg, "
            f"alpha2 = {_f(a.arrival_angles[1], 5)} deg",
            f"  - ordering: {a.ordering_text}",
        ]
    parts += [
        "", "## Where the gains sit on the area map", "",
        _image("area_map.png", "Fig. 6 map for this robot. Areas with a star are recommended "
               "by the paper. Yellow star: synthesized gains; plus signs: guideline gains. The "
               "right panel is sheared (height above line c) to open the thin areas near the "
               "point where b, c, d and e meet; its inset zooms on that point."),
        "", "### The ten areas", "",
        "Complex rigid-mode zeros give A1-A4, split by the Eq. 29 arrival angle alpha1 at the "
        "upper zero z1. Real zeros give six areas, one per left-to-right ordering of z2, z1, "
        "p2 and p3 (p1 > 0 is always rightmost). The areas depend on (f1, f2) only, not on K.",
        "", _areas_table(data), "",
        "**Letter assignment.** " + LETTER_NOTE + " (More in `docs/areas.md`.)", "",
        "## Synthesized gains against the paper's guidelines", "",
        "Guideline rows: a point in each recommended area (A4, B, D, F) with stable zero "
        "dynamics on the whole interval (Eq. 20 at K_min) and inside the gain bounds; among the "
        "grid points of the area, the one with the best sampled robust rate. "
        f"k rule: {data.guidelines[0].k_rule if data.guidelines else 'n/a'}. Every rate below "
        "is certified by the exact interval test (no sampling).", "",
        "| gains | area | f1 [N m/rad] | f2 [N m s/rad] | k [rad/(N m s^2)] | certified robust "
        "decay rate [1/s] | worst-case K [N m/rad] | Eq. 30 K boundary [N m/rad] | margin to "
        "Eq. 20, f1 - bound [N m/rad] |",
        "|---|---|---|---|---|---|---|---|---|",
        _row("synthesized", a.area if a else "outside", g, cert, zd),
    ]
    for gl in data.guidelines:
        if gl.gains is None:
            parts.append(f"| guideline {gl.area} | {gl.area} | n/a | n/a | n/a | n/a | n/a | "
                         f"n/a | n/a |")
        else:
            parts.append(_row(f"guideline {gl.area}", gl.point.area, gl.gains, gl.certificate,
                              gl.zero_dynamics))
    parts += [
        "", "### What the comparison shows", "", _comparison(data), "",
        "## Root loci", "",
        _image("zero_dynamics_loci.png", "Zero-dynamics locus (Eq. 21) over K from 0 (x, Eq. 22) "
               "to infinity (o, Eq. 23) at one representative point of each area; red triangles: "
               "the roots at the Eq. 30 stiffness, where one root crosses s = 0."),
        "",
        _image("closed_loop_loci.png", "Closed-loop locus (Eq. 31) over k for the synthesized "
               "(f1, f2) at K_min and K_max: k -> 0 at Eq. 32 (x), k -> infinity at the zero "
               "dynamics (o); red diamonds: the synthesized k."),
        "", "## Decay rates", "",
        _image("decay_vs_K.png", "Certified decay rate of the synthesized gains at each K, the "
               "bound w(K), the certified robust rate and the worst-case K."),
        "",
        _image("decay_vs_k.png", "Certified robust decay rate against k with (f1, f2) held, for "
               "the synthesized and guideline (f1, f2); dots mark the k used."),
        "", "## Note on the sign in Eq. 13", "",
        _demote(DERIVATION_NOTE), "",
    ]
    for sec in extra_sections:
        parts += [f"## {sec.title}", "", sec.markdown.strip(), ""]
        for name, cap in sec.images:
            parts += [_image(name, cap), ""]
    files = list(REPORT_FILES) + [n for s in extra_sections for n, _ in s.images]
    parts += ["## Files", "", "This report consists of:", ""]
    parts += [f"- `{n}`" for n in files]
    return "\n".join(parts) + "\n"


def _demote(md: str) -> str:
    """Drop the note's title and push its headings two levels down."""
    lines = md.strip().splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    return "\n".join("### " + ln[3:] if ln.startswith("## ") else ln for ln in lines).strip()


_INLINE = [(re.compile(r"`([^`]+)`"), r"<code>\1</code>"),
           (re.compile(r"\*\*([^*]+)\*\*"), r"<strong>\1</strong>"),
           (re.compile(r"(?<![*\w])\*([^*]+)\*(?!\w)"), r"<em>\1</em>")]


def _inline(text: str) -> str:
    out = html.escape(text, quote=False)
    for pat, rep in _INLINE:
        out = pat.sub(rep, out)
    return out


def markdown_to_html(md: str, *, images: dict[str, str] | None = None) -> str:
    """Convert the report's Markdown subset to HTML body text.

    The subset: ``#`` headings, paragraphs, ``- `` lists (one nesting level by two spaces),
    pipe tables, indented code blocks (4 spaces), images ``![alt](file)``, and inline code,
    bold and italics.

    Parameters
    ----------
    md : str
        The Markdown.
    images : dict, optional
        File name -> ``src`` to use (for example a ``data:`` URI); default the file name.

    Returns
    -------
    str
        HTML.
    """
    images = images or {}
    out: list[str] = []
    lines = md.splitlines()
    i = 0
    while i < len(lines):
        ln = lines[i]
        if not ln.strip():
            i += 1
            continue
        m = re.match(r"^(#{1,6}) (.*)$", ln)
        if m:
            level = len(m.group(1))
            text = m.group(2)
            slug = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")
            out.append(f'<h{level} id="{slug}">{_inline(text)}</h{level}>')
            i += 1
            continue
        m = re.match(r"^!\[(.*)\]\((.*)\)$", ln)
        if m:
            alt, src = m.group(1), m.group(2)
            out.append(f'<img src="{html.escape(images.get(src, src))}" '
                       f'alt="{html.escape(alt)}">')
            i += 1
            continue
        if ln.startswith("    "):
            block = []
            while i < len(lines) and (lines[i].startswith("    ") or not lines[i].strip()):
                block.append(lines[i][4:])
                i += 1
            out.append("<pre>" + html.escape("\n".join(block).rstrip("\n")) + "</pre>")
            continue
        if ln.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            head, body = rows[0], [r for r in rows[1:] if not set("".join(r)) <= set("-: ")]
            t = ["<table>", "<tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head) + "</tr>"]
            t += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body]
            out.append("\n".join([*t, "</table>"]))
            continue
        if ln.startswith("- "):
            items: list[list[str]] = []
            while i < len(lines) and (lines[i].startswith("- ") or lines[i].startswith("  ")):
                if lines[i].startswith("- "):
                    items.append([lines[i][2:], ""])
                elif lines[i].strip().startswith("- "):
                    items[-1][1] += f"<li>{_inline(lines[i].strip()[2:])}</li>"
                else:
                    items[-1][0] += " " + lines[i].strip()
                i += 1
            out.append("<ul>" + "".join(
                f"<li>{_inline(a)}{f'<ul>{b}</ul>' if b else ''}</li>" for a, b in items)
                + "</ul>")
            continue
        para = []
        while i < len(lines) and lines[i].strip() and not re.match(r"^(#|\||- |!\[|    )",
                                                                   lines[i]):
            para.append(lines[i].strip())
            i += 1
        out.append(f"<p>{_inline(' '.join(para))}</p>")
    return "\n".join(out)


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1250px; margin: 1.5em auto;
       padding: 0 1em; line-height: 1.45; color: #222; }
h1 { border-bottom: 2px solid #ccc; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #ddd; margin-top: 1.6em; }
table { border-collapse: collapse; margin: .8em 0; font-size: .88em; }
th, td { border: 1px solid #ccc; padding: .25em .5em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
tr:nth-child(even) td { background: #fafafa; }
code { background: #f4f4f4; padding: 0 .2em; border-radius: 3px; font-size: .92em; }
pre { background: #f7f7f7; padding: .6em .8em; overflow-x: auto; border-radius: 4px; }
img { max-width: 100%; border: 1px solid #eee; margin-top: .6em; }
em { color: #555; }
"""


def write_report(
    data: ReportData, out_dir: str | Path, *, extra_sections: Sequence[ReportSection] = ()
) -> tuple[Path, ...]:
    """Draw the figures and write ``index.html`` and ``report.md`` into ``out_dir``.

    Parameters
    ----------
    data : ReportData
        From :func:`compute_report`.
    out_dir : str or pathlib.Path
        Output folder; created if missing.
    extra_sections : sequence of ReportSection, optional
        Sections appended to the report; their image files must already be in ``out_dir``.

    Returns
    -------
    tuple of pathlib.Path
        Every file written or referenced, in the order of the report's file list.
    """
    from synth.report import figures as figs

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for sec in extra_sections:
        for name, _ in sec.images:
            if not (out / name).is_file():
                raise ParameterError(f"section {sec.title!r} lists {name!r}, missing in {out}.")
    pr, res = data.problem, data.result
    robot, iv = pr.robot, pr.interval
    marks = [figs.MapMark("synthesized", res.gains.f1, res.gains.f2, "*", "#ffd92f")]
    colours = {"A4": "#1b9e77", "B": "#d95f02", "D": "#7570b3", "F": "#e7298a"}
    for gl in data.guidelines:
        if gl.gains is not None:
            marks.append(figs.MapMark(f"guideline {gl.area}", gl.gains.f1, gl.gains.f2, "P",
                                   colours.get(gl.area, "#d62728")))
    K_lines = (math.inf, iv.K_min) if not math.isinf(iv.K_min) else (math.inf,)
    figs.save_figure(figs.plot_area_map(figs.area_map_data(robot, data.representatives, K=K_lines,
                                                  marks=marks)), out / "area_map.png")
    loci = figs.zero_dynamics_loci_data(robot, data.representatives)
    figs.save_figure(figs.plot_zero_dynamics_loci(loci, data.representatives),
                     out / "zero_dynamics_loci.png")
    Ks = [iv.K_min] if iv.nominal else [iv.K_min, iv.K_max]
    cl = figs.closed_loop_loci_data(robot, res.gains, Ks)
    figs.save_figure(figs.plot_closed_loop_loci(cl), out / "closed_loop_loci.png")
    figs.save_figure(figs.plot_decay_vs_K(figs.decay_vs_K_data(pr, res.gains)),
                     out / "decay_vs_K.png")
    sweeps = [figs.KSweep("synthesized (f1, f2)", data.k_sweep, data.k_rates, res.gains.k,
                          res.certified_decay_rate)]
    for gl in data.guidelines:
        if gl.gains is not None:
            sweeps.append(figs.KSweep(f"guideline {gl.area} (f1, f2)", gl.k_sweep, gl.k_rates,
                                      gl.gains.k, gl.certificate.decay_rate))
    figs.save_figure(figs.plot_decay_vs_k(sweeps, upper_bound=res.upper_bound,
                                          k_max=pr.bounds.k_max), out / "decay_vs_k.png")
    md = report_markdown(data, extra_sections=extra_sections)
    (out / "report.md").write_text(md, encoding="utf-8")
    names = list(REPORT_FILES[2:]) + [n for s in extra_sections for n, _ in s.images]
    uris = {}
    for name in names:
        kind = "svg+xml" if name.endswith(".svg") else "png"
        uris[name] = (f"data:image/{kind};base64,"
                      + base64.b64encode((out / name).read_bytes()).decode("ascii"))
    body = markdown_to_html(md, images=uris)
    page = ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>synth report: {html.escape(pr.name)}</title>\n<style>{_CSS}</style>\n"
            f"</head>\n<body>\n{body}\n</body>\n</html>\n")
    (out / "index.html").write_text(page, encoding="utf-8")
    return tuple(out / n for n in (*REPORT_FILES, *names[len(REPORT_FILES) - 2:]))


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
        The problem.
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
    data = compute_report(problem, command=command)
    return write_report(data, out_dir, extra_sections=extra_sections)


DERIVATION_NOTE = """\
# The sign of a2 in Eq. 13-14

The seed paper prints the ground-reaction-torque dynamics (Eq. 13) as

    tau_ddot = -(K Mgl / J) theta - ((Mgl - K) / J) tau + (K J1 / J) theta_ddot

with J = J1 + J2, so that a2 = -(Mgl - K)/J in Eq. 14. The sign of the tau term is wrong.
synth uses a2 = (Mgl - K)/J. Here is the derivation.

## Linearising Eq. 9-10

Eq. 9 (link) and Eq. 10 (foot), with the actuator torque tau_a between them:

    J1 (theta_ddot + phi_ddot) = tau_a + Mgl sin(theta + phi)
    J2 phi_ddot                = -tau_a - K phi

With sin x ~ x and the two equations added, tau_a drops out:

    J1 theta_ddot + J phi_ddot = Mgl theta + (Mgl - K) phi

so

    phi_ddot = ( Mgl theta + (Mgl - K) phi - J1 theta_ddot ) / J.

The measured ground reaction torque is tau = -K phi (Eq. 11), so phi = -tau / K and
tau_ddot = -K phi_ddot:

    tau_ddot = -(K / J) ( Mgl theta - (Mgl - K) tau / K - J1 theta_ddot )
             = -(K Mgl / J) theta + ((Mgl - K) / J) tau + (K J1 / J) theta_ddot.

Hence, in Eq. 14,

    a1 = -K Mgl / J,    a2 = (Mgl - K) / J,    b1 = K J1 / J.

a1 and b1 agree with the paper; a2 has the opposite sign.

## Checks

- Physics: with theta held still, the foot obeys tau_ddot = -((K - Mgl)/J) tau. For a sole
  stiffer than gravity (K > Mgl) that is an oscillation at w = sqrt((K - Mgl)/J). The printed
  sign would make a stiff sole diverge.
- Eq. 32: the open-loop poles are the roots of s^2 (s^2 - a2). With a2 = (Mgl - K)/J they are
  0, 0, +-i sqrt((K - Mgl)/J), exactly Eq. 32. The printed sign gives +-sqrt((K - Mgl)/J), real.
- Eq. 31: with u = -k (f1 theta + f2 theta_dot + tau), det(sI - A + k B C) with the corrected
  a2 equals Eq. 31 term by term:

      s^4 + ((K - Mgl)/J) s^2
          + (k/J) ( f2 J s^3 + (f1 J + J1 K) s^2 + f2 (K - Mgl) s + f1 (K - Mgl) - Mgl K ).

  With the printed sign the s^2 and s terms change and neither Eq. 31 nor Eq. 32 holds.
  `tests/test_report.py` checks both statements numerically against the eigenvalues of the
  closed-loop state matrix, for the paper's robot and for random robots.

Eq. 19-32 of the paper, and everything synth computes, follow from the corrected a2.
"""
"""The note on the Eq. 13 sign with its derivation; ``docs/derivation.md`` holds the same text."""
