"""The report: files, decision sections, figures, escaping, the Eq. 13 sign and ``synth report``."""

from __future__ import annotations

import dataclasses
import io
import math
import random
import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest

from synth.analysis import areas
from synth.cli import main
from synth.errors import ParameterError
from synth.model.parameters import Gains, Robot
from synth.model.plant import closed_loop_matrix
from synth.problem import Problem, load_problem
from synth.report import document, figures, text
from synth.report.data import compute_report

matplotlib.use("Agg")
import matplotlib.pyplot as plt

ROOT = Path(__file__).resolve().parents[1]
PAPER = Robot.paper()
FOOT = ROOT / "problems" / "paper_foot.toml"
HOSTILE = "<script>alert(1)</script><img src=x onerror=alert(2)> *a* [l](javascript:x) | #"


def light_robot(rng: random.Random) -> Robot:
    """A humanoid with J1 near M l^2 and a light foot."""
    M = rng.uniform(20.0, 120.0)
    length = rng.uniform(0.5, 1.3)
    return Robot(M=M, g=9.81, l=length, J1=M * length**2 * rng.uniform(0.8, 1.2),
                 J2=rng.uniform(0.05, 2.0))


EXTRA = document.ReportSection("Study " + HOSTILE, "A study **section** " + HOSTILE,
                               (("study.png", "a study"),))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """One report, shared: the paper's robot with a [foot] table, and an extra section."""
    out = tmp_path_factory.mktemp("report")
    before = plt.get_fignums()
    WAITED.clear()
    data = compute_report(load_problem(FOOT), command="synth report x --out y",
                          while_waiting=lambda **kw: WAITED.append(kw))
    fig = figures.plot_margins({})
    figures.save_figure(fig, out / "study.png")
    files = document.write_report(data, out, extra_sections=[EXTRA])
    return data, out, files, before


WAITED: list[dict] = []
"""The calls of compute_report's while_waiting in the fixture."""


def test_compute_report_calls_while_waiting_once_with_what_the_early_figures_need(report):
    data = report[0]
    assert len(WAITED) == 1
    assert WAITED[0]["synthesized"] is data.synthesized
    assert WAITED[0]["representatives"] is data.representatives


def _text(out: Path) -> str:
    return re.sub(r"<[^>]+>", "", (out / "index.html").read_text(encoding="utf-8"))


def test_report_writes_every_file_it_lists(report):
    _, out, files, _ = report
    names = [f.name for f in files]
    assert names[:len(document.REPORT_FILES)] == list(document.REPORT_FILES)
    assert names[-1] == "study.png"
    for f in files:
        assert f.is_file() and f.stat().st_size > 0
    md = (out / "report.md").read_text(encoding="utf-8")
    listed = re.findall(r"^- \[`([^`]+)`\]\(([^)]+)\)$", md.split("## Files", 1)[1], re.M)
    assert [a for a, _ in listed] == names
    for name in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / name).is_file()
    assert "{#" not in md  # heading anchors are for the HTML only
    assert not list(out.glob("*.tmp"))


def test_the_fixture_tells_one_truth(report):
    from test_report_truth import check_one_truth

    check_one_truth(report[1])


def test_html_is_self_contained_with_full_size_links(report):
    _, out, files, _ = report
    page = (out / "index.html").read_text(encoding="utf-8")
    pngs = [f.name for f in files if f.suffix == ".png"]
    srcs = re.findall(r'src="([^"]+)"', page)
    assert len(srcs) == len(pngs)
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "<link" not in page and "<script" not in page
    for name in pngs:
        assert f'<a href="{name}"><img' in page  # each figure opens at full resolution
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in page
    assert page.count('<div class="table"><table>') == page.count("<table>") > 8
    assert "break-all" not in page  # no gain split mid-digit on a phone


def test_html_has_the_decision_sections_and_a_table_of_contents(report):
    _, out, _, _ = report
    page = (out / "index.html").read_text(encoding="utf-8")
    for anchor, _ in text.SECTIONS:
        assert f'id="{anchor}"' in page and f'href="#{anchor}"' in page
    for anchor in ("reproduce", "files"):
        assert f'id="{anchor}"' in page
    assert page.index('id="summary"') < page.index('id="problem"')


def test_verdict_names_the_risks_and_points_to_a_safer_design(report):
    data, out, _, _ = report
    summary = _text(out).split("Verdict", 2)[2].split("Problem", 1)[0]
    assert "RISK: fragility." in summary and "RISK: damping." in summary
    assert "RISK: push limit." in summary  # 0.058 rad/s < the 0.1 rad/s push
    assert "not assessed: sampled-data margin." in summary
    assert "paper_deployable.toml" in summary and "A safer design" in summary
    flagged = [r.name for r in text.risks(data) if r.flag == "risk"]
    assert f"with {len(flagged)} risks" in summary
    lim = data.foot_limits
    assert f"{lim.max_push:.3g} rad/s backwards" in summary


def test_binding_foot_case_is_simulated_at_its_limit(report):
    data, out, _, _ = report
    lim = data.foot_limits
    edge = lim.binding("push")
    assert edge.direction == -1 and edge.edge == "heel"  # the short heel binds
    binding = [r for r in data.pushes if r.case == "binding"]
    assert {r.label for r in binding} == {r.label for r in data.rows}
    for r in binding:
        assert r.push == pytest.approx(-lim.max_push, rel=1e-12) and r.K == edge.K
    syn = next(r for r in binding if r.label == "synthesized" and r.model == "linear")
    assert syn.response.metrics.peak_zmp_back == pytest.approx(data.problem.foot.heel, rel=2e-3)
    md = (out / "report.md").read_text(encoding="utf-8")
    section = md.split("### The binding case on the foot", 1)[1].split("## Damping", 1)[0]
    assert "LEAVES the sole" in section or all(
        r.response.metrics.peak_zmp_back <= data.problem.foot.heel * 1.002 for r in binding)
    assert "peak ankle torque" in md


def test_time_response_says_what_it_simulates(report):
    data, out, _, _ = report
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "What is simulated: **the loop the problem states: the continuous-time loop**" in md
    labels = [label for label, _ in data.gain_sets()]
    standard = [r for r in data.pushes if r.case == "push"]
    assert len(standard) == len(labels) * 2 * 2


def test_damping_outside_and_margins(report):
    data, out, _, _ = report
    iv = data.problem.interval
    assert data.poles[0].K == iv.K_min and data.poles[-1].K == iv.K_max
    for p in data.poles:
        np.testing.assert_allclose(
            np.sort_complex(p.roots),
            np.sort_complex(np.linalg.eigvals(closed_loop_matrix(PAPER, data.result.gains,
                                                                 p.K))), rtol=1e-9, atol=1e-9)
    syn = data.outside[0]
    zd = data.synthesized.zero_dynamics
    # the located boundary is the Eq. 30 stiffness, not a grid point
    assert syn.boundary_K == pytest.approx(zd.K_boundary, rel=1e-7)
    assert syn.stiff_rate <= data.rate
    m = data.margins["synthesized"]
    pm, pm_K, dm, _ = m.worst()
    assert 0 < pm < 90 and pm_K == iv.K_max and 0 < dm < 0.1
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "None of these margins is certified" in md


def test_guideline_rows_are_certified_on_the_same_loop(report):
    data, *_ = report
    for r in data.rows[1:]:
        assert r.analysis is not None and r.analysis.problem == data.problem
        assert r.rate == r.analysis.certified_decay_rate
        assert r.fragility and r.certified_damping is not None


def test_hostile_strings_are_escaped_everywhere(report):
    data, out, _, _ = report
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "<script" not in page and "<img src=x" not in page
    assert 'href="javascript' not in page
    evil = dataclasses.replace(data, problem=dataclasses.replace(data.problem, name=HOSTILE))
    md = text.report_markdown(evil, extra_sections=[EXTRA])
    body = document.markdown_to_html(md)
    html_page = document._page(HOSTILE, body)
    assert "<script" not in html_page and "<img src=x" not in html_page
    assert 'href="javascript' not in html_page and "onerror=alert(2)>" not in html_page
    h1 = re.search(r"<h1>(.*?)</h1>", html_page, re.S).group(1)
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in h1
    assert "<title>synth report: &lt;script&gt;" in html_page


@pytest.mark.parametrize("s", ["a_b*c", "[l](javascript:x)", "x | y", "<b>&amp;</b> #h",
                               "1.0 - 2.0 + `c` \\ !"])
def test_user_text_shows_as_typed(s):
    import html as html_mod

    out = document.markdown_to_html(text.user_text(s))
    shown = html_mod.unescape(re.sub(r"<[^>]+>", "", out)).strip()
    assert shown == s


def test_markdown_to_html_switches_raw_html_off():
    md = ("# T\n\n## Sec {#sec}\n\npara `x` **b** <b>raw</b>\n\n<div>block</div>\n\n- one\n"
          "    - sub\n- two\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n    code <x>\n\n"
          "[![cap](f.png)](f.png)\n")
    out = document.markdown_to_html(md, images={"f.png": "data:image/png;base64,AA"})
    assert '<h2 id="sec">Sec</h2>' in out
    assert "<code>x</code>" in out and "<strong>b</strong>" in out
    assert "&lt;b&gt;raw&lt;/b&gt;" in out and "<div>block" not in out
    assert re.search(r"<li>one\s*<ul>\s*<li>sub</li>", out)
    assert '<div class="table"><table>' in out and "<td>1</td>" in out
    assert "code &lt;x&gt;" in out
    assert '<a href="f.png"><img alt="cap" src="data:image/png;base64,AA"' in out


def test_figures_close_after_use_and_list_their_texts(report):
    data, out, _, before = report
    assert plt.get_fignums() == before
    texts = (out / "figures.json").read_text(encoding="utf-8")
    assert f"certified {text.fmt_rate(data.rate)} 1/s" in texts
    fig = figures.plot_margins(data.margins)
    assert any("phase margin" in t for t in figures.figure_texts(fig))
    figures.save_figure(fig, out / "extra.png")
    assert fig.axes == []
    assert plt.get_fignums() == before


@pytest.fixture(scope="module")
def reps():
    return areas.representative_points(PAPER)


def test_area_map_figure_holds_every_boundary_and_label(reps):
    data = figures.area_map_data(PAPER, reps, K=(math.inf, 1000.0), n=150,
                                 marks=[figures.MapMark("synthesized", 1458.49, 619.567)])
    fig = figures.plot_area_map(data)
    try:
        all_axes = [*fig.axes, *(c for ax in fig.axes for c in ax.child_axes)]
        gids = {ln.get_gid() for ax in all_axes for ln in ax.get_lines()}
        texts = {t.get_gid() for ax in all_axes for t in ax.texts}
        for name in ("a", "a(K=1000)", "b", "c", "d", "e", "A1|A2", "A2|A3", "A3|A4"):
            assert f"boundary:{name}" in gids
        for name in areas.AREAS:
            assert f"area:{name}" in texts or f"inset:{name}" in texts, name
        assert "mark:synthesized" in gids
        assert "offpanel:synthesized" in texts  # the zoom points to the synthesized gains
        assert len(fig.axes) == 2 and len(fig.axes[1].child_axes) == 1
    finally:
        fig.clear()


def test_zero_dynamics_figure_has_three_branches_per_area_and_no_inset(reps):
    loci = figures.zero_dynamics_loci_data(PAPER, reps)
    fig = figures.plot_zero_dynamics_loci(loci, reps)
    try:
        main_axes = [ax for ax in fig.axes if ax.get_visible() and ax.get_title()
                     and "zoom" not in ax.get_title()]
        titled = {ax.get_title().split(":")[0].split(" ")[0]: ax for ax in main_axes}
        assert set(titled) == set(areas.AREAS)
        for ax in titled.values():
            branches = [ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("branch:")]
            assert len(branches) == 3
            assert any(ln.get_gid() == "mark:eq30" for ln in ax.get_lines())
            assert ax.child_axes == []  # zooms sit beside the panel, hiding nothing
    finally:
        fig.clear()


def test_closed_loop_figure_draws_the_certificate():
    g = Gains(1458.49, 619.567, 0.0203717)
    d = Gains(1543.48, 650.46, 0.01989)
    rows = [figures.LociRow("synthesized", figures.closed_loop_loci_data(PAPER, g, [1e3, 1e4]),
                            decay=3.1264, damping=0.165),
            figures.LociRow("guideline D", figures.closed_loop_loci_data(PAPER, d, [1e3, 1e4]))]
    fig = figures.plot_closed_loop_loci(rows, decay_label="decay", damping_label="damping")
    try:
        mains = [ax for ax in fig.axes if ax.get_visible() and "closed loop" in ax.get_title()]
        assert len(mains) == 4
        for ax in mains:
            gids = [ln.get_gid() for ln in ax.get_lines()]
            assert sum(1 for x in gids if (x or "").startswith("branch:")) == 4
            assert {"poles", "zeros", "mark:design"} <= set(gids)
            assert ax.child_axes == []
        first = mains[0]
        gids = {ln.get_gid() for ln in first.get_lines()}
        assert {"decay-line", "damping-ray"} <= gids
        design = next(ln for ln in first.get_lines() if ln.get_gid() == "mark:design")
        assert design.get_markerfacecolor() == "white"  # not red on a coloured branch
    finally:
        fig.clear()


def _closed_loop_figure() -> object:
    g = Gains(1458.49, 619.567, 0.0203717)
    rows = [figures.LociRow("synthesized", figures.closed_loop_loci_data(PAPER, g, [1e3, 1e4]),
                            decay=3.1264, damping=0.165)]
    return figures.plot_closed_loop_loci(rows, title="a title\non two lines",
                                         decay_label="decay", damping_label="damping")


def _sweep_figure() -> object:
    from synth.report.data import KSweep

    k = np.geomspace(1e-4, 1.0, 40)
    sweeps = [KSweep(label, k, rate * np.exp(-np.log(k / 0.02) ** 2), 0.02, rate)
              for label, rate in (("synthesized", 3.1), ("guideline D", 2.0))]
    return figures.plot_decay_vs_k(sweeps, upper_bound=3.16, k_max=0.5, title="k sweep")


@pytest.mark.parametrize("make", [_closed_loop_figure, _sweep_figure])
def test_grid_layout_places_axes_as_constrained_layout_does(make, monkeypatch):
    """The report's one-pass layout (tick labels measured from their strings) puts every axes
    within 4 px of where matplotlib's constrained layout puts it."""
    from synth.report import layout

    boxes = []
    for engine in ("constrained", layout.GridLayout()):
        fig = make()
        try:
            if engine != "constrained":  # no falling back to constrained layout
                monkeypatch.setattr(layout, "ConstrainedLayoutEngine", None)
            fig.set_layout_engine(engine)
            fig.canvas.get_renderer()
            fig.get_layout_engine().execute(fig)
            boxes.append(np.array([ax.get_position().extents for ax in fig.axes])
                         * np.tile(fig.get_size_inches() * fig.dpi, 2))
        finally:
            fig.clear()
    np.testing.assert_allclose(boxes[1], boxes[0], rtol=0, atol=4.0)


def _printed_sign_matrix(robot: Robot, gains: Gains, K: float) -> np.ndarray:
    A = closed_loop_matrix(robot, gains, K)
    A[3, 2] = -(robot.Mgl - K) / robot.J - gains.k * K * robot.J1 / robot.J
    return A


@pytest.mark.parametrize("seed", [None, 1, 2, 3])
def test_eq13_sign_eq31_holds_only_with_the_corrected_a2(seed):
    robot = PAPER if seed is None else light_robot(random.Random(seed))
    rng = random.Random(seed or 0)
    J, J1, Mgl = robot.J, robot.J1, robot.Mgl
    for _ in range(5):
        K = Mgl * rng.uniform(1.2, 20.0)
        g = Gains(Mgl * rng.uniform(1.5, 4.0), rng.uniform(100.0, 800.0),
                  rng.uniform(0.005, 0.1))
        eq31 = (np.array([1.0, 0.0, (K - Mgl) / J, 0.0, 0.0]) + g.k / J * np.array(
            [0.0, g.f2 * J, g.f1 * J + J1 * K, g.f2 * (K - Mgl), g.f1 * (K - Mgl) - Mgl * K]))
        char = np.poly(closed_loop_matrix(robot, g, K))
        np.testing.assert_allclose(char, eq31, rtol=1e-9, atol=1e-9 * np.abs(eq31).max())
        wrong = np.poly(_printed_sign_matrix(robot, g, K))
        assert not np.allclose(wrong, eq31, rtol=1e-6)
        open_loop = np.linalg.eigvals(closed_loop_matrix(robot, Gains(g.f1, g.f2, 0.0), K))
        np.testing.assert_allclose(np.sort(np.abs(open_loop.imag)),
                                   [0, 0, *[math.sqrt((K - Mgl) / J)] * 2], atol=1e-6)


def test_docs_areas_names_every_ordering():
    doc = (ROOT / "docs" / "areas.md").read_text(encoding="utf-8")
    for letter, order in areas.REAL_ORDERINGS.items():
        assert f"| {letter} |" in doc and " < ".join(order) in doc


def test_docs_report_explains_every_method_name():
    doc = (ROOT / "docs" / "report.md").read_text(encoding="utf-8")
    for name in text.METHODS:
        assert name in doc


def test_synth_report_out_folder_that_cannot_be_created_exits_2_before_any_work(
        tmp_path, capsys, monkeypatch):
    import synth

    def boom(*args, **kwargs):
        raise AssertionError("synthesized before checking --out")

    monkeypatch.setattr(synth, "synthesize", boom)
    blocker = tmp_path / "file"
    blocker.write_text("x", encoding="utf-8")
    code = main(["report", str(ROOT / "problems" / "paper_nominal.toml"), "--out",
                 str(blocker / "sub")])
    err = capsys.readouterr().err
    assert code == 2
    assert "cannot create the report folder" in err or "--out" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_report_refuses_what_analyze_refuses(tmp_path, capsys):
    assert document.report_refusal(Problem.paper()) is None
    assert document.report_refusal(load_problem(ROOT / "problems" / "paper_uncertain.toml")) \
        is None  # analyze certifies a box: so does the report
    lagged = tmp_path / "lag.toml"
    lagged.write_text((ROOT / "problems" / "paper_table1.toml").read_text(encoding="utf-8")
                      + "\n[actuator]\ntime_constant = [0.01, 0.03]\n", encoding="utf-8")
    # a lag interval is viewed at its middle and certified over the whole interval
    assert document.report_refusal(load_problem(lagged)) is None


def test_compute_report_refuses_a_result_of_another_problem(report):
    data, *_ = report
    with pytest.raises(ParameterError, match="another problem"):
        compute_report(Problem.paper(), result=data.result)
    with pytest.raises(ParameterError, match="workers"):
        compute_report(Problem.paper(), workers=0)


def test_progress_goes_to_stderr_only_after_a_while(monkeypatch):
    import sys

    from synth.cli.report import Progress

    buf = io.StringIO()
    monkeypatch.setattr(sys, "stderr", buf)
    quick = Progress()
    quick("one")
    assert buf.getvalue() == ""  # a quick report prints nothing
    slow = Progress()
    slow.after = 0.0
    slow("two")
    slow("three")
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("synth report: [") and lines[0].endswith("two")
    assert lines[1].endswith("three")


def test_goals_section_lists_every_goal_with_units():
    import synth

    p = synth.load_problem("problems/paper_deployable.toml")
    analysis = synth.analyze(p, synth.Gains(1458.4923664146488, 619.5665559732105,
                                            0.020371711800873698))
    sec = document.goals_section(analysis.regions)
    assert sec.id == "goals" and sec.title == "Design goals"
    for c in analysis.regions.goals:
        assert f"| {c.name} |" in sec.markdown and c.method in sec.markdown
    assert "| robust_stability | decay rate > 0 1/s |" in sec.markdown
    assert "| NO |" in sec.markdown  # the pure-decay gains miss the deployable goals
