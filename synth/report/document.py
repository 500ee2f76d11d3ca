"""The report: a decision document for one problem's recommended gains.

:func:`synth.report.data.compute_report` does every computation (for the loop the problem
states) and returns a :class:`~synth.report.data.ReportData`; :func:`write_report` draws the
figures and writes ``index.html`` (self-contained, images embedded, each opening at full
resolution from the file beside it), ``report.md`` (its Markdown twin), the gains files
``gains.json`` (the ``synth run --json`` record) and ``gains.toml``, and ``figures.json`` (every
text each figure draws). The HTML comes from the Markdown through the ``markdown`` package with
raw HTML switched off, so no string from a problem or study file can inject markup. Extra
sections (for example a study) are :class:`ReportSection` objects.

:func:`report_refusal` refuses, in one line, what :func:`synth.analyze` cannot honour.
"""

from __future__ import annotations

import base64
import datetime
import html
import json
import math
import os
import platform
import re
import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from synth.analysis.goals import GoalAnalysis
from synth.errors import ParameterError, SynthInputError
from synth.problem import Problem
from synth.problem.gains_file import gains_toml
from synth.report.data import (
    REPORTED_TABLES,
    ReportData,
    compute_report,
    report_refusal,
    simulated_loop,
)
from synth.report.section import ReportSection
from synth.report.text import fmt_rate, report_markdown, user_text

__all__ = [
    "FIGURES",
    "REPORTED_TABLES",
    "REPORT_FILES",
    "ReportSection",
    "build_report",
    "check_report",
    "compute_report",
    "goals_section",
    "markdown_to_html",
    "prepare_output_dir",
    "provenance_lines",
    "report_refusal",
    "write_report",
]

FIGURES: tuple[str, ...] = (
    "time_response.png",
    "decay_vs_K.png",
    "decay_vs_k.png",
    "margins.png",
    "area_map.png",
    "zero_dynamics_loci.png",
    "closed_loop_loci.png",
)
"""Figures of every report (a sampled-data problem adds ``sampled_data_period.png``)."""

REPORT_FILES: tuple[str, ...] = ("index.html", "report.md", "gains.json", "gains.toml",
                                 "figures.json", *FIGURES)
"""Files :func:`write_report` writes (before those of the optional and extra sections)."""

_REPO_ROOT = Path(__file__).resolve().parents[2]

LINKED = ("docs/derivation.md", "docs/goals.md", "docs/sampled_data.md", "docs/report.md",
          "docs/areas.md", "docs/time_response.md", "problems/paper_deployable.toml",
          "reports/paper_deployable/index.html")
"""Repository files the report links to (relative links when the report lies in the
repository)."""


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


# --------------------------------------------------------------------------------------------
# Sections of optional tables
# --------------------------------------------------------------------------------------------

_GOAL_WORDS = {"robust_stability": ("decay rate >", "1/s"), "min_decay": ("decay rate >=", "1/s"),
               "min_damping": ("damping ratio >=", ""),
               "max_frequency": ("|s| <=", "rad/s"),
               "gain_tolerance": ("certified gain tolerance >", "relative")}


def goals_section(goals: GoalAnalysis, *, links: dict[str, str] | None = None) -> ReportSection:
    """The design-goals section: each goal of the problem, its certified value and method.

    Parameters
    ----------
    goals : GoalAnalysis
        The goal analysis of the recommended gains.
    links : dict, optional
        Repository path -> Markdown link (see :func:`synth.report.text.report_markdown`).

    Returns
    -------
    ReportSection
        Titled "Design goals" (``id="goals"``).
    """
    links = links or {}
    rows = ["| goal | requirement | certified | holds | method |", "|---|---|---:|---|---|"]
    for c in goals.goals:
        words, unit = _GOAL_WORDS.get(c.name, ("", ""))
        cert = "none" if c.certified is None else f"{c.certified:.6g}"
        rows.append(f"| {c.name} | {words} {c.required:.6g} {unit} | {cert} {unit} | "
                    f"{'yes' if c.holds else 'NO'} | `{c.method}` |")
    over = (f" Every certified number holds for every gain within +-{100 * goals.tolerance:g} % "
            "of the printed value and every K in the interval." if goals.tolerance else "")
    doc = links.get("docs/goals.md", "docs/goals.md")
    md = ("The goals of the problem file, each proven over the whole stiffness interval (exact "
          f"re-check on the printed floats; the methods are described in {doc})." + over
          + "\n\n" + "\n".join(rows))
    return ReportSection(title="Design goals", markdown=md, id="goals")


def sampled_data_section_from(data: ReportData, *, links: dict[str, str] | None = None
                              ) -> ReportSection:
    """The sampled-data section (``id="sampled-data"``) from the report's period view.

    Parameters
    ----------
    data : ReportData
        The report's numbers; ``data.period`` must be set.
    links : dict, optional
        Repository path -> Markdown link.

    Returns
    -------
    ReportSection
        The section, with the figure ``sampled_data_period.png``.
    """
    from synth.analysis.sampled_certificate import METHOD

    v = data.period
    if v is None:
        raise ParameterError("the report has no sampled-data view (no [implementation]).")
    links = links or {}
    imp = data.problem.implementation
    doc = links.get("docs/sampled_data.md", "docs/sampled_data.md")
    cd = v.continuous_design_gains
    rows = ["| T [ms] | recommended gains [1/s] | continuous design [1/s] | |",
            "|---|---|---|---|"]
    for P, mine, cont in v.table:
        at = P == v.design_period
        rows.append(f"| {1e3 * P:.4g} | {fmt_rate(mine)} | {fmt_rate(cont)} | "
                    f"{'**design period, certified**' if at else 'gridded'} |")
    md = (
        f"The controller runs at period T = {1e3 * imp.period:.4g} ms with a computation delay "
        f"of {imp.delay_ratio:.3g} T and a zero-order hold ({imp.describe()}). Rates at the "
        f"design period are certified for every K in the interval with ball arithmetic "
        f"(method `{METHOD}`, {doc}); the other rows and the curves are gridded (the sampled "
        "loop's eigenvalues on a K grid, not certified).\n\n"
        f"- **Recommended gains** (the sampled-data design for this period): certified "
        f"{fmt_rate(v.certified)} 1/s at T = {1e3 * v.design_period:.4g} ms; stable up to "
        f"T = {1e3 * v.max_stable_period:.5g} ms (certified; proven unstable at "
        f"{1e3 * v.max_stable_refuted:.5g} ms).\n"
        f"- **Continuous design at this period** (the synthesis without [implementation], "
        f"f1 = `{cd.f1!r}`, f2 = `{cd.f2!r}`, k = `{cd.k!r}`): certified "
        f"{fmt_rate(v.continuous_design_rate)} 1/s at T = {1e3 * v.design_period:.4g} ms, "
        f"against {fmt_rate(v.continuous_time_rate)} 1/s in continuous time. The sampled-data "
        f"design keeps {v.certified / v.continuous_design_rate:.3g} x its rate."
        "\n\n" + "\n".join(rows) + "\n")
    return ReportSection(title="Sampled-data implementation", markdown=md,
                         images=(("sampled_data_period.png",
                                  "Decay rate against the control period; the design period "
                                  "marked"),), id="sampled-data")


# --------------------------------------------------------------------------------------------
# HTML
# --------------------------------------------------------------------------------------------

_ANCHOR = re.compile(r"^(#{1,6} .*?) \{#[A-Za-z0-9_-]+\}$", re.M)


def markdown_to_html(md: str, *, images: dict[str, str] | None = None) -> str:
    """Convert the report's Markdown to HTML body text with the ``markdown`` package.

    Extensions: ``tables``, ``attr_list`` (heading anchors ``{#id}``) and ``sane_lists``. Raw
    HTML is switched off (the block and inline HTML processors are removed): any ``<`` in the
    text is shown, never interpreted; links and images keep only relative and http(s)
    targets (``javascript:`` and other schemes become ``#``). Tables are wrapped in a
    scrolling ``div`` so that a narrow window scrolls the table, not the page.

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

    conv = markdown.Markdown(extensions=["tables", "attr_list", "sane_lists"],
                             output_format="html")
    conv.preprocessors.deregister("html_block")
    conv.inlinePatterns.deregister("html")
    body = _SAFE_URL.sub(_neutralise, conv.convert(md))
    body = body.replace("<table>", '<div class="table"><table>').replace(
        "</table>", "</table></div>")
    return _embed_images(body, images or {})


def _embed_images(body: str, images: dict[str, str]) -> str:
    """``body`` with each ``<img src="NAME">`` of ``images`` pointing at its new source."""
    for name, src in images.items():
        body = body.replace(f'src="{html.escape(name)}"', f'src="{src}"')
    return body


_SAFE_URL = re.compile(r'\b(href|src)="([^"]*)"')
_SCHEME = re.compile(r"^\s*([A-Za-z][A-Za-z0-9+.\-]*):")


def _neutralise(m: re.Match[str]) -> str:
    """A link or image source from the Markdown, kept only if it is relative or http(s)."""
    attr, url = m.group(1), m.group(2)
    scheme = _SCHEME.match(html.unescape(url))
    if scheme is None or scheme.group(1).lower() in ("http", "https"):
        return m.group(0)
    return f'{attr}="#"'


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1250px; margin: 1.5em auto;
       padding: 0 1em; line-height: 1.45; color: #222; overflow-wrap: break-word; }
h1 { border-bottom: 2px solid #ccc; padding-bottom: .2em; font-size: 1.7em; }
h2 { border-bottom: 1px solid #ddd; margin-top: 1.6em; }
h2#summary + p { background: #fff8e1; border-left: 5px solid #e69f00; padding: .6em .9em; }
div.table { max-width: 100%; overflow-x: auto; margin: .8em 0; }
table { border-collapse: collapse; font-size: .86em; }
th, td { border: 1px solid #ccc; padding: .25em .45em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
tr:nth-child(even) td { background: #fafafa; }
code { background: #f4f4f4; padding: 0 .2em; border-radius: 3px; font-size: .92em;
       white-space: nowrap; }
pre { background: #f7f7f7; padding: .6em .8em; overflow-x: auto; border-radius: 4px; }
pre code { white-space: pre; background: none; }
img { max-width: 100%; height: auto; border: 1px solid #eee; margin-top: .6em; }
a img { cursor: zoom-in; }
em { color: #555; }
@media (max-width: 600px) { body { padding: 0 .5em; } h1 { font-size: 1.35em; }
  ul { padding-left: 1.2em; } }
"""


def _page(title: str, body: str) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>synth report: {html.escape(title)}</title>\n<style>{_CSS}</style>\n"
            f"</head>\n<body>\n{body}\n</body>\n</html>\n")


# --------------------------------------------------------------------------------------------
# Links and provenance
# --------------------------------------------------------------------------------------------


def _inside_repo(out: Path) -> bool:
    try:
        out.resolve().relative_to(_REPO_ROOT)
    except ValueError:
        return False
    return (_REPO_ROOT / "pyproject.toml").is_file()


def repo_links(out: Path, problem: Problem | None = None) -> dict[str, str]:
    """Markdown links to repository files, relative to the report folder.

    Only when the report folder lies inside the repository (then the links keep working when
    the repository is shared or moved); otherwise each path is named as plain text, never as
    a ``file://`` link.

    Parameters
    ----------
    out : pathlib.Path
        The report folder.
    problem : Problem, optional
        The problem (to say whether the safer design is for the same robot).

    Returns
    -------
    dict
        Repository path -> Markdown text; ``"same_robot"`` -> ``"yes"`` when
        ``problems/paper_deployable.toml`` states this problem's robot and interval.
    """
    links: dict[str, str] = {}
    inside = _inside_repo(out)
    for rel in LINKED:
        target = _REPO_ROOT / rel
        # the committed report of a shipped problem is linked even while it is regenerated
        made = rel.startswith("reports/") and (_REPO_ROOT / "problems" / (
            Path(rel).parent.name + ".toml")).is_file()
        if inside and (target.is_file() or made):
            href = Path(os.path.relpath(target, out.resolve())).as_posix()
            links[rel] = f"[{rel}]({href})"
        elif rel.startswith(("docs/", "problems/")):
            links[rel] = f"{rel} (in the synth repository)"
    dep = _REPO_ROOT / "problems" / "paper_deployable.toml"
    if problem is not None and dep.is_file():
        from synth.problem import load_problem

        try:
            other = load_problem(dep)
        except SynthInputError:
            other = None
        if other is not None and problem.uncertainty is None \
                and other.robot == problem.robot and other.interval == problem.interval:
            links["same_robot"] = "yes"
    return links


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(_REPO_ROOT), *args], capture_output=True,
                             text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


_DEPENDENCIES = ("numpy", "scipy", "matplotlib", "control", "casadi", "cvxpy", "clarabel",
                 "python-flint", "gmpy2", "markdown")


def provenance_lines(data: ReportData) -> list[str]:
    """The "Reproduce" lines: synth version and commit, date, Python, dependencies, timings.

    Parameters
    ----------
    data : ReportData
        The report's numbers (for the step timings).

    Returns
    -------
    list of str
        Markdown bullet lines.
    """
    from importlib.metadata import PackageNotFoundError, version

    from synth.version import __version__

    commit = _git("rev-parse", "HEAD") if (_REPO_ROOT / ".git").exists() else None
    dirty = _git("status", "--porcelain", "--", "synth", "problems") if commit else None
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    deps = []
    for name in _DEPENDENCIES:
        try:
            deps.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            continue
    total = sum(t for _, t in data.timings)
    steps = "; ".join(f"{user_text(what)} {t:.1f} s" for what, t in data.timings if t >= 0.05)
    rev = "not a git checkout" if commit is None else (
        f"`{commit[:12]}`" + (" with uncommitted changes in synth/ or problems/" if dirty
                              else ""))
    return [
        f"- synth {__version__}, commit {rev}",
        f"- generated {when} on Python {platform.python_version()} ({platform.system()} "
        f"{platform.machine()})",
        "- dependencies: " + ", ".join(deps),
        f"- computing took {total:.1f} s: {steps}",
        "- the gains files [gains.json](gains.json) (read by `synth check PROBLEM --gains "
        "gains.json` and `synth.load_gains`) and [gains.toml](gains.toml) hold the recommended "
        "gains at full precision; [figures.json](figures.json) lists every text each figure "
        "draws.",
    ]


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


_TITLE_WIDTH = {"closed_loop_loci.png": 140, "zero_dynamics_loci.png": 130,
                "area_map.png": 140, "time_response.png": 110}
"""Characters per title line of each figure (the others: 88); longer titles wrap."""


def _titles(data: ReportData) -> dict[str, str]:
    return {name: _wrap_title(name, t) for name, t in _raw_titles(data).items()}


def _raw_titles(data: ReportData) -> dict[str, str]:
    pr = data.problem
    syn = data.synthesized
    rate = fmt_rate(data.rate)
    t: dict[str, str] = {}
    runs = [r for r in data.pushes if r.label == "synthesized" and r.model == "linear"
            and r.case == "push"]
    if runs:
        worst = max(runs, key=lambda r: r.response.metrics.peak_zmp_front)
        slow = max(runs, key=lambda r: r.response.metrics.settling_time)
        t["time_response.png"] = (
            f"Push of {data.push:g} rad/s: recommended ZMP peaks at "
            f"{1e3 * worst.response.metrics.peak_zmp_front:.0f} mm (K = {worst.K:g}), theta "
            f"settles within {slow.response.metrics.settling_time:.2g} s"
            + ("" if "WITHOUT" not in simulated_loop(pr) else " (continuous-time simulation)"))
    oc = data.outside[0]
    soft = ("" if oc.boundary_K is None else f"; stable down to K = {oc.boundary_K:.5g}")
    wK = data.decay_K.worst_case_K
    t["decay_vs_K.png"] = (f"Certified {rate} 1/s over {data.scope}"
                           + (f"; worst at K = {wK:.6g}" if wK is not None else "") + soft)
    sw = data.sweeps[0]
    peak = float(sw.k[int(max(range(len(sw.rate)), key=lambda i: sw.rate[i]))])
    where = ("the peak of its (f1, f2)" if abs(math.log(peak / sw.chosen_k)) < 0.05
             else f"below the peak at k = {peak:.4g}")
    t["decay_vs_k.png"] = f"k = {sw.chosen_k:.4g} is {where}; certified {rate} 1/s"
    pm, pm_K, dm, _dm_K = data.margins["synthesized"].worst()
    t["margins.png"] = (f"Smallest phase margin {pm:.1f} deg at K = {pm_K:.5g}: an extra delay "
                        f"of {1e3 * dm:.1f} ms destabilises (gridded, not certified)")
    area = syn.area.area if syn.area is not None else "outside the map"
    t["area_map.png"] = (f"The recommended gains lie in area {area}"
                         + (" (recommended by the paper)" if syn.area is not None
                            and syn.area.recommended else ""))
    t["zero_dynamics_loci.png"] = _zero_dynamics_title(pr, syn)
    t["closed_loop_loci.png"] = (f"At the k used every root of the loop that runs lies left of "
                                 f"Re s = -{rate} (certified over {data.scope})")
    if data.period is not None:
        v = data.period
        t["sampled_data_period.png"] = (
            f"At T = {1e3 * v.design_period:.4g} ms: certified {fmt_rate(v.certified)} 1/s "
            f"against {fmt_rate(v.continuous_design_rate)} 1/s for the continuous design; "
            f"stable up to {1e3 * v.max_stable_period:.4g} ms")
    return t


def _zero_dynamics_title(problem: Problem, synthesized: Any) -> str:
    return ("Zero dynamics over K: in every area one root crosses s = 0 at the Eq. 30 "
            "stiffness (triangles); recommended f1 crosses at K = "
            f"{synthesized.zero_dynamics.K_boundary:.5g} < K_min = "
            f"{problem.interval.K_min:g}")


def _wrap_title(name: str, text: str) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, _TITLE_WIDTH.get(name, 88)))


def _zero_dynamics_job(problem: Problem, synthesized: Any, representatives: dict[str, Any]
                       ) -> Callable[[], Any]:
    """The zero-dynamics figure: it needs only the robot, the areas and the synthesized f1."""

    def draw() -> Any:
        from synth.report import figures as figs

        loci = figs.zero_dynamics_loci_data(problem.robot, representatives)
        return figs.plot_zero_dynamics_loci(
            loci, representatives, title=_wrap_title(
                "zero_dynamics_loci.png", _zero_dynamics_title(problem, synthesized)))

    return draw


def _figures(data: ReportData, out: Path) -> dict[str, Callable[[], Any]]:
    """Figure name -> a function drawing it (a new matplotlib figure)."""
    from synth.analysis.roots import loop_description, poles_at
    from synth.report import figures as figs

    pr = data.problem
    robot, iv = pr.robot, pr.interval
    titles = _titles(data)
    sets = data.gain_sets()
    colours = figs.gain_colours([label for label, _ in sets])
    strong = ["synthesized"] + [r.label for r in data.rows[1:] if r.rate >= 0.1 * data.rate]

    def push() -> Any:
        return figs.plot_push_responses(data.pushes, colours=colours, foot=pr.foot,
                                        focus=strong, title=titles.get("time_response.png", ""))

    def decay_K() -> Any:
        return figs.plot_decay_vs_K(data.decay_K, data.outside, colours=colours,
                                    title=titles["decay_vs_K.png"])

    def decay_k() -> Any:
        sweeps = [figs_sweep(s, colours.get(r.label))
                  for s, r in zip(data.sweeps, data.rows, strict=True)]
        ub = data.analysis.upper_bound if pr.implementation is None else None
        headline = data.rate if data.analysis.certificate.decay_rate != data.rate else None
        kind = "certified" if data.decay_K.certified_each else "gridded (loop that runs)"
        return figs.plot_decay_vs_k(
            sweeps, upper_bound=ub, k_max=pr.bounds.k_max, headline=headline,
            headline_label=f"certified {fmt_rate(data.rate)} 1/s over {data.scope}",
            title=titles["decay_vs_k.png"], rate_label=f"robust decay rate,\n{kind}  [1/s]")

    def margins() -> Any:
        return figs.plot_margins(data.margins, colours=colours, title=titles["margins.png"])

    def area_map() -> Any:
        marks = [figs.MapMark(label, gs.f1, gs.f2, "*" if label == "synthesized" else "P",
                              colours[label]) for label, gs in sets]
        return figs.plot_area_map(figs.area_map_data(
            robot, data.representatives, K=(math.inf, iv.K_min), marks=marks,
            title=titles["area_map.png"]))

    zero_dynamics = _zero_dynamics_job(pr, data.synthesized, data.representatives)

    def closed_loop() -> Any:
        Ks = [iv.K_min] if iv.nominal else [iv.K_min, iv.K_max]
        running = pr.implementation is not None or not pr.loop.quartic
        rows = []
        best = data.best_guideline()
        for r in [data.synthesized] + ([best] if best is not None else []):
            first = r is data.synthesized
            rows.append(figs.LociRow(
                r.label, figs.closed_loop_loci_data(robot, r.gains, Ks),
                decay=r.rate if first else None,
                damping=r.certified_damping if first else None,
                running=tuple(poles_at(pr, r.gains, K).roots for K in Ks) if running else (),
                running_label=f"roots of the loop that runs ({loop_description(pr)})"))
        zeta = data.synthesized.certified_damping
        return figs.plot_closed_loop_loci(
            rows, title=titles["closed_loop_loci.png"],
            decay_label=f"Re s = -{fmt_rate(data.rate)}: certified decay rate",
            damping_label=(f"certified worst damping {zeta:.3g}" if zeta is not None else ""))

    jobs = {"time_response.png": push, "decay_vs_K.png": decay_K, "decay_vs_k.png": decay_k,
            "margins.png": margins, "area_map.png": area_map,
            "zero_dynamics_loci.png": zero_dynamics, "closed_loop_loci.png": closed_loop}
    if data.period is not None:
        jobs["sampled_data_period.png"] = lambda: figs.plot_period(
            data.period, title=titles["sampled_data_period.png"])
    return jobs


def _import_plotting() -> None:
    """Import matplotlib's figure, its Agg canvas and the report's layout now (about a second):
    in the report's own process, so that the figure workers it forks inherit them instead of
    importing them each."""
    import matplotlib.backends.backend_agg
    import matplotlib.figure  # noqa: F401

    import synth.report.layout  # noqa: F401


_JOBS: dict[int, tuple[dict[str, Callable[[], Any]], Path]] = {}
"""The figures being drawn, per :class:`_Drawing` (read by its forked workers)."""


def _draw_one(key: int, name: str) -> list[str]:
    from synth.report import figures as figs

    jobs, out = _JOBS[key]
    fig = jobs[name]()
    texts = figs.figure_texts(fig)
    figs.save_figure(fig, out / name)
    return texts


class _Drawing:
    """Figures being drawn in forked workers (or, with one worker, drawn on :meth:`finish`).

    Parameters
    ----------
    jobs : dict
        Figure name -> a function drawing it.
    out : pathlib.Path
        The folder the PNG files go to.
    workers : int
        Processes.
    """

    def __init__(self, jobs: dict[str, Callable[[], Any]], out: Path, workers: int) -> None:
        from synth.report.data import process_pool

        self.jobs = jobs
        # the largest first, so that two workers finish together
        self.order = sorted(self.jobs, key=lambda n: -_WEIGHT.get(n, 1))
        self.key = max(_JOBS, default=0) + 1
        _JOBS[self.key] = (jobs, out)
        self.pool = (process_pool(min(workers, len(jobs))) if workers >= 2 and jobs
                     else None)
        try:
            self.futures = ([] if self.pool is None
                            else [self.pool.submit(_draw_one, self.key, n) for n in self.order])
        except BaseException:
            self.close()
            raise

    def finish(self) -> dict[str, list[str]]:
        """Wait for every figure; their texts, in the order of the jobs."""
        try:
            if self.pool is None:
                texts = {n: _draw_one(self.key, n) for n in self.order}
            else:
                texts = {n: f.result() for n, f in zip(self.order, self.futures, strict=True)}
        finally:
            self.close()
        return {n: texts[n] for n in self.jobs}

    def close(self) -> None:
        """Stop the workers (cancelling figures not started) and forget the figures."""
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
            self.pool = None
        _JOBS.pop(self.key, None)


_WEIGHT = {"zero_dynamics_loci.png": 5, "area_map.png": 4, "closed_loop_loci.png": 3,
           "time_response.png": 2}


def figs_sweep(s: Any, colour: str | None) -> Any:
    """A k sweep with its figure colour.

    Parameters
    ----------
    s : KSweep
        The sweep.
    colour : str or None
        Colour.

    Returns
    -------
    KSweep
        A copy with the colour.
    """
    from dataclasses import replace

    return replace(s, colour=colour)


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_report(
    data: ReportData, out_dir: str | Path, *, extra_sections: Sequence[ReportSection] = (),
    workers: int | None = None,
) -> tuple[Path, ...]:
    """Draw the figures and write the report's files into ``out_dir``.

    Parameters
    ----------
    data : ReportData
        From :func:`synth.report.data.compute_report`.
    out_dir : str or pathlib.Path
        Output folder; created if missing (see :func:`prepare_output_dir`).
    extra_sections : sequence of ReportSection, optional
        Sections appended to the report (after its own design-goals and sampled-data
        sections); their image files must already be in ``out_dir``.
    workers : int, optional
        Processes drawing the figures (default
        :func:`synth.report.data.default_workers`).

    Returns
    -------
    tuple of pathlib.Path
        Every file written or referenced, in the order of the report's file list.
    """
    return _write_report(data, out_dir, extra_sections=extra_sections, workers=workers)


def _write_report(
    data: ReportData, out_dir: str | Path, *, extra_sections: Sequence[ReportSection] = (),
    workers: int | None = None, early: _Drawing | None = None,
) -> tuple[Path, ...]:
    """:func:`write_report`; ``early`` draws figures started before (their files go to the
    same folder), which are not drawn again."""
    from synth.report.summary import synthesis_record

    out = prepare_output_dir(out_dir)
    for sec in extra_sections:
        for name, _ in sec.images:
            if not (out / name).is_file():
                raise ParameterError(f"section {sec.title!r} lists {name!r}, missing in {out}.")
    pr = data.problem
    from synth.report.data import default_workers

    # the figures draw in the workers (started first) while this process writes the text
    jobs = _figures(data, out)
    done = set(early.jobs) if early is not None else set()
    drawing = _Drawing({n: f for n, f in jobs.items() if n not in done}, out,
                       default_workers() if workers is None else workers)
    try:
        links = repo_links(out, pr)
        own: list[ReportSection] = []
        reg = data.analysis.regions
        if pr.goals is not None and reg is not None:
            own.append(goals_section(reg, links=links))
        if data.period is not None:
            own.append(sampled_data_section_from(data, links=links))
        sections = (*own, *extra_sections)
        rec = synthesis_record(data.result)
        toml = gains_toml(
            data.result.gains, problem=pr.name,
            comment=(f"Recommended gains of synth report for problem {pr.name}\n"
                     f"certified decay rate {data.rate!r} 1/s over {data.scope}\n"
                     "read with synth.load_gains(path)"))
        figures = [n for n in FIGURES] + [n for s in own for n, _ in s.images]
        extra_images = [n for s in extra_sections for n, _ in s.images]
        files = [*REPORT_FILES[:5], *figures, *extra_images]
        md = report_markdown(data, extra_sections=sections, links=links,
                             provenance=provenance_lines(data), files=files)
        body = markdown_to_html(md)
    finally:
        drawn = drawing.finish()
        if early is not None:
            drawn.update(early.finish())
        texts = {n: drawn[n] for n in jobs}
    _write(out / "gains.json", json.dumps(rec, indent=2, allow_nan=True) + "\n")
    _write(out / "gains.toml", toml)
    _write(out / "figures.json", json.dumps(texts, indent=2, ensure_ascii=False) + "\n")
    _write(out / "report.md", _ANCHOR.sub(r"\1", md))
    uris = {}
    for name in figures + extra_images:
        kind = "svg+xml" if name.endswith(".svg") else "png"
        uris[name] = (f"data:image/{kind};base64,"
                      + base64.b64encode((out / name).read_bytes()).decode("ascii"))
    _write(out / "index.html", _page(pr.name, _embed_images(body, uris)))
    return tuple(out / n for n in files)


def build_report(
    problem: Problem,
    out_dir: str | Path,
    *,
    command: str = "",
    extra_sections: Sequence[ReportSection] = (),
    progress: Callable[[str], None] | None = None,
    workers: int | None = None,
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
    progress : callable, optional
        Called with a short description at the start of each step.
    workers : int, optional
        Worker processes (default :func:`synth.report.data.default_workers`).

    Returns
    -------
    tuple of pathlib.Path
        The files of the report.
    """
    from synth.report.data import default_workers

    out = check_report(problem, out_dir)
    n = default_workers() if workers is None else workers
    early: list[_Drawing] = []

    def while_waiting(*, synthesized: Any, representatives: dict[str, Any]) -> None:
        # the zero-dynamics figure needs only the areas and the synthesized f1: drawn in a
        # process of its own from now on, while this one waits for the guideline rows
        _import_plotting()
        early.append(_Drawing({"zero_dynamics_loci.png": _zero_dynamics_job(
            problem, synthesized, representatives)}, out, n))

    try:
        data = compute_report(problem, command=command, progress=progress, workers=workers,
                              while_waiting=while_waiting)
        if progress is not None:
            progress("drawing the figures and writing the files")
        return _write_report(data, out, extra_sections=extra_sections, workers=workers,
                             early=early[0] if early else None)
    finally:
        for d in early:
            d.close()
