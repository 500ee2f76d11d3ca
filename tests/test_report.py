"""The report: files, decision sections, figures, the Eq. 13 sign and ``synth report``."""

from __future__ import annotations

import dataclasses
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
from synth.report import document, figures

matplotlib.use("Agg")
import matplotlib.pyplot as plt

ROOT = Path(__file__).resolve().parents[1]
PAPER = Robot.paper()


def light_robot(rng: random.Random) -> Robot:
    """A humanoid with J1 near M l^2 and a light foot."""
    M = rng.uniform(20.0, 120.0)
    length = rng.uniform(0.5, 1.3)
    return Robot(M=M, g=9.81, l=length, J1=M * length**2 * rng.uniform(0.8, 1.2),
                 J2=rng.uniform(0.05, 2.0))


FOOT = ROOT / "problems" / "paper_foot.toml"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """One computed report, shared: the paper's robot with a [foot] table."""
    out = tmp_path_factory.mktemp("report")
    before = plt.get_fignums()
    data = document.compute_report(load_problem(FOOT), command="synth report x --out y")
    # An extra section (the study hook) rides along, so the figures are drawn only once.
    fig = figures.plot_decay_vs_k([figures.KSweep("s", np.array([1.0, 2.0]),
                                                  np.array([0.1, 0.2]), 1.0, 0.1)],
                                  upper_bound=1.0)
    figures.save_figure(fig, out / "study.png")
    files = document.write_report(data, out, extra_sections=[EXTRA])
    return data, out, files, before


EXTRA = document.ReportSection("Study", "A study **section**.", (("study.png", "a study"),))
NAMES = [*document.REPORT_FILES, "study.png"]


def _text(out: Path) -> str:
    return re.sub(r"<[^>]+>", "", (out / "index.html").read_text(encoding="utf-8"))


def test_report_writes_every_file_it_lists(report):
    _, out, files, _ = report
    assert [f.name for f in files] == NAMES
    for f in files:
        assert f.is_file() and f.stat().st_size > 0
    md = (out / "report.md").read_text(encoding="utf-8")
    listed = re.findall(r"^- \[`([^`]+)`\]\(([^)]+)\)$", md.split("## Files", 1)[1], re.M)
    assert [a for a, _ in listed] == NAMES
    assert all(a == b for a, b in listed)  # the file list is links
    for name in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / name).is_file()
    assert "{#" not in md  # heading anchors are for the HTML only


def test_html_names_the_area_of_the_synthesized_gains(report):
    data, out, _, _ = report
    g = data.result.gains
    area = areas.classify_area(PAPER, g.f1, g.f2).area
    assert data.area.area == area
    assert f"Area on the map: {area} (recommended by the paper)" in _text(out)
    assert area in areas.RECOMMENDED


def test_html_is_self_contained_with_full_size_links(report):
    _, out, _, _ = report
    page = (out / "index.html").read_text(encoding="utf-8")
    srcs = re.findall(r'src="([^"]+)"', page)
    assert len(srcs) == len(NAMES) - 2
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "<link" not in page and "<script" not in page
    for name in NAMES[2:]:
        assert f'<a href="{name}"><img' in page  # each figure opens at full resolution
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in page
    assert page.count('<div class="table"><table>') == page.count("<table>") > 5


def test_html_has_the_decision_sections_and_a_table_of_contents(report):
    _, out, _, _ = report
    page = (out / "index.html").read_text(encoding="utf-8")
    for anchor in ("summary", "time-response", "damping", "outside", "guidelines", "files"):
        assert f'id="{anchor}"' in page
        assert f'href="#{anchor}"' in page
    assert page.index('id="summary"') < page.index('id="problem"')


def test_summary_states_the_decision_numbers(report):
    data, out, _, _ = report
    text = _text(out)
    summary = text.split("Summary", 2)[2].split("Problem", 1)[0]
    g = data.result.gains
    for x in (g.f1, g.f2, g.k, data.result.certified_decay_rate):
        assert repr(x) in summary
    # certified damping and fragility come from the design-goals certificates of the analysis
    goals = data.result.analysis.regions
    assert "Worst-case damping ratio" in summary and "(certified)" in summary
    assert data.certified_damping == goals.damping.value
    assert f"{goals.damping.value:.4g}" in summary
    lim = data.foot_limits
    assert lim is not None and f"{lim.max_push:.4g} rad/s" in summary
    assert "best guideline area (D" in summary
    assert "Fragility" in summary and "not computed" not in summary
    assert [t for t, _ in data.fragility] == [0.001, 0.01, 0.05]
    d = data.damping["synthesized"]  # the sampled check agrees with the certified value
    assert d.ratio >= goals.damping.value * (1 - 1e-6)
    assert 0.0 < d.ratio < 1.0


def test_no_wording_equates_a_higher_rate_with_faster_recovery(report):
    _, out, _, _ = report
    md = (out / "report.md").read_text(encoding="utf-8").lower()
    assert "faster" not in md
    assert "quicker recovery here" in md or "quicker recovery" not in md


def test_time_response_section_has_every_run(report):
    data, out, _, _ = report
    iv = data.problem.interval
    labels = [label for label, _ in data.gain_sets()]
    assert len(data.pushes) == len(labels) * 2 * 2
    assert {(r.label, r.K, r.model) for r in data.pushes} == {
        (lab, K, m) for lab in labels for K in (iv.K_min, iv.K_max)
        for m in ("linear", "nonlinear")}
    md = (out / "report.md").read_text(encoding="utf-8")
    section = md.split("## Time response to a push", 1)[1].split("## Damping", 1)[0]
    for r in data.pushes:
        assert f"| {r.label} | {r.K:.6g} | {r.model} |" in section
    syn = [r for r in data.pushes if r.label == "synthesized" and r.model == "linear"]
    for r in syn:  # the linear push response settles and its ZMP peaks are finite
        assert math.isfinite(r.response.metrics.settling_time)
    assert "How:" in section  # the foot-limit method is explained


def test_damping_and_outside_sections(report):
    data, out, _, _ = report
    iv = data.problem.interval
    assert [p.K for p in data.poles] == [iv.K_min, iv.K_max]
    for p in data.poles:
        np.testing.assert_allclose(
            np.sort_complex(p.roots),
            np.sort_complex(np.linalg.eigvals(closed_loop_matrix(PAPER, data.result.gains,
                                                                 p.K))), rtol=1e-9, atol=1e-9)
    syn = data.outside[0]
    assert syn.K[0] == pytest.approx(0.5 * iv.K_min) and syn.K[-1] == pytest.approx(2 * iv.K_max)
    assert syn.stiff_rate <= data.result.certified_decay_rate
    assert syn.rate_at(iv.K_min) >= data.result.certified_decay_rate - 1e-9
    assert iv.K_min * 0.5 <= syn.softest_stable_K <= iv.K_min
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "stable down to K" in md


def test_derived_numbers_are_formatted_and_gains_are_full_precision(report):
    data, out, _, _ = report
    md = (out / "report.md").read_text(encoding="utf-8")
    assert PAPER.Mgl != 490.0 and repr(PAPER.Mgl) not in md
    assert "| 490 |" in md
    assert repr(data.result.gains.k) in md
    assert "refutes the rate" in md and "true worst-case rate lies between" in md


def test_arrival_angles_are_printed_as_a_conjugate_pair(report):
    data, out, _, _ = report
    md = (out / "report.md").read_text(encoding="utf-8")
    for name in ("A2", "A3", "A4"):
        p = data.representatives[name]
        a1 = p.arrival_angles[0]
        assert f"| {name} | complex zeros" in md
        row = next(line for line in md.splitlines() if line.startswith(f"| {name} |"))
        assert f"{a1:.4g}, {-a1:.4g}" in row


def test_report_links_to_the_one_derivation(report):
    _, out, _, _ = report
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "a2 = (Mgl - K)/J" in md
    assert "Linearising Eq. 9-10" not in md  # not repeated
    assert re.search(r"\[docs/derivation\.md\]\(([^)]+)\)", md)
    inside = ROOT / "reports" / "_test_link"
    assert document._derivation_link(inside) == "../../docs/derivation.md"


def test_fragility_and_certified_damping_are_shown_when_given(report):
    data, *_ = report
    given = dataclasses.replace(data, fragility=((0.01, 2.5), (0.05, 1.25)),
                                certified_damping=0.16)
    md = document.report_markdown(given)
    summary = md.split("## Problem", 1)[0]
    assert "gains off by up to 1 %: 2.5 1/s" in summary
    assert "gains off by up to 5 %: 1.25 1/s" in summary
    assert "0.16 (certified)" in summary and "sampled" not in summary.split("damping ratio")[1][:40]
    bare = dataclasses.replace(data, foot_limits=None, problem=Problem.paper())
    assert "no `[foot]` table" in document.report_markdown(bare)


def test_compute_report_refuses_bad_fragility():
    with pytest.raises(ParameterError, match="fragility"):
        document.compute_report(Problem.paper(), fragility=[(0.01, math.nan)])


def test_figures_close_after_use(report):
    *_, before = report
    assert plt.get_fignums() == before
    fig = figures.plot_decay_vs_k([figures.KSweep("s", np.array([1.0, 2.0]),
                                                  np.array([0.1, 0.2]), 1.0, 0.1)],
                                  upper_bound=1.0)
    figures.save_figure(fig, Path(report[1]) / "extra.png")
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
        for c in data.lines + data.angles:
            assert c.present
        for name in areas.AREAS:
            assert f"area:{name}" in texts or f"inset:{name}" in texts, name
        assert "mark:synthesized" in gids
        assert len(fig.axes) == 2  # full map and zoom
        assert len(fig.axes[1].child_axes) == 1  # the inset at the meeting point
        inset_labels = {t.get_gid() for t in fig.axes[1].child_axes[0].texts}
        assert {"inset:B", "inset:F", "inset:C"} <= inset_labels
    finally:
        fig.clear()


def test_zero_dynamics_figure_has_three_branches_per_area(reps):
    loci = figures.zero_dynamics_loci_data(PAPER, reps)
    fig = figures.plot_zero_dynamics_loci(loci, reps)
    try:
        main_axes = [ax for ax in fig.axes if ax.get_visible() and ax.get_title()]
        titled = {ax.get_title().split(":")[0].split(" ")[0]: ax for ax in main_axes}
        assert set(titled) == set(areas.AREAS)
        for ax in titled.values():
            branches = [ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("branch:")]
            assert len(branches) == 3
            assert any(ln.get_gid() == "mark:eq30" for ln in ax.get_lines())
    finally:
        fig.clear()


def test_closed_loop_figure_has_four_branches_per_stiffness_and_gain_set():
    g = Gains(1458.49, 619.567, 0.0203717)
    d = Gains(1543.48, 650.46, 0.01989)
    rows = [("synthesized", figures.closed_loop_loci_data(PAPER, g, [1e3, 1e4])),
            ("guideline D", figures.closed_loop_loci_data(PAPER, d, [1e3, 1e4]))]
    fig = figures.plot_closed_loop_loci(rows)
    try:
        assert len(fig.axes) == 4
        for ax in fig.axes:
            gids = [ln.get_gid() for ln in ax.get_lines()]
            assert sum(1 for x in gids if (x or "").startswith("branch:")) == 4
            assert {"poles", "zeros", "mark:design"} <= set(gids)
            assert any(t.get_gid() == "arrow" for t in ax.texts)  # increasing k
            lo, hi = ax.get_ylim()
            for ln in ax.get_lines():  # no branch between the end points is clipped
                if (ln.get_gid() or "").startswith("branch:"):
                    y = ln.get_ydata()
                    x = ln.get_xdata()
                    near = (x > ax.get_xlim()[0]) & (x < ax.get_xlim()[1])
                    assert np.all(np.abs(y[near]) <= max(abs(lo), abs(hi)) * (1 + 1e-9))
        assert len(fig.axes[1].child_axes) == 1  # the K_max panel has its inset
    finally:
        fig.clear()


def test_decay_vs_K_figure_marks_the_worst_case(paper_problem):
    g = Gains(1458.4923666407617, 619.5665561197425, 0.020371711791149338)
    data = figures.decay_vs_K_data(paper_problem, g, n=30)
    assert data.worst_case_K in data.K
    assert np.all(data.rate >= data.robust_rate - 1e-9)
    assert np.all(data.rate <= data.bound + 1e-9)
    fig = figures.plot_decay_vs_K(data)
    try:
        gids = {ln.get_gid() for ln in fig.axes[0].get_lines()}
        assert {"rate", "bound", "robust", "worst"} <= gids
    finally:
        fig.clear()


def test_markdown_to_html_uses_the_markdown_package():
    md = ("# T\n\n## Sec {#sec}\n\npara `x` **b**\n\n- one\n    - sub\n- two\n\n"
          "| a | b |\n|---|---|\n| 1 | 2 |\n\n    code <x>\n\n[![cap](f.png)](f.png)\n")
    out = document.markdown_to_html(md, images={"f.png": "data:image/png;base64,AA"})
    assert '<h2 id="sec">Sec</h2>' in out
    assert "<code>x</code>" in out and "<strong>b</strong>" in out
    assert re.search(r"<li>one\s*<ul>\s*<li>sub</li>", out)
    assert '<div class="table"><table>' in out and "<td>1</td>" in out
    assert "code &lt;x&gt;" in out
    assert '<a href="f.png"><img alt="cap" src="data:image/png;base64,AA"' in out


def test_extra_sections_hook(report, tmp_path):
    data, out, files, _ = report
    assert files[-1].name == "study.png"
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "## Study" in md and "- [`study.png`](study.png)" in md
    assert 'href="#study"' in (out / "index.html").read_text(encoding="utf-8")
    with pytest.raises(ParameterError, match="missing"):
        document.write_report(data, tmp_path / "other",
                              extra_sections=[document.ReportSection("S", "x", (("no.png", "c"),))])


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
        # Eq. 32: the k -> 0 poles are 0, 0, +-i w with the corrected sign only.
        open_loop = np.linalg.eigvals(closed_loop_matrix(robot, Gains(g.f1, g.f2, 0.0), K))
        np.testing.assert_allclose(np.sort(np.abs(open_loop.imag)),
                                   [0, 0, *[math.sqrt((K - Mgl) / J)] * 2], atol=1e-6)


def test_docs_areas_names_every_ordering():
    text = (ROOT / "docs" / "areas.md").read_text(encoding="utf-8")
    for letter, order in areas.REAL_ORDERINGS.items():
        assert f"| {letter} |" in text and " < ".join(order) in text


def test_synth_report_command(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(ROOT / "problems" / "paper_nominal.toml"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for name in document.REPORT_FILES:
        assert (out / name).is_file()
        assert name in printed
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "Area on the map:" in page
    assert "no <code>[foot]</code> table" in page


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
    assert "cannot create the report folder" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_report_refusal_names_unsupported_tables():
    assert document.report_refusal(Problem.paper()) is None
    problem = load_problem(ROOT / "problems" / "paper_uncertain.toml")
    reason = document.report_refusal(problem)
    assert reason is not None and "[uncertainty]" in reason
    with pytest.raises(ParameterError, match=r"\[uncertainty\]"):
        document.compute_report(problem)


def test_synth_report_bad_problem_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nM = 1\n", encoding="utf-8")
    assert main(["report", str(bad), "--out", str(tmp_path / "x")]) == 2
    assert "error" in capsys.readouterr().err


def test_decay_vs_k_figure_marks_the_k_bound():
    sweep = figures.KSweep("s", np.array([1e-3, 1e-2, 1e-1]), np.array([0.1, 0.3, 0.2]),
                           1e-2, 0.3)
    fig = figures.plot_decay_vs_k([sweep], upper_bound=1.0, k_max=0.015)
    try:
        gids = {ln.get_gid() for ln in fig.axes[0].get_lines()}
        assert {"sweep:s", "k_max"} <= gids
    finally:
        fig.clear()


def test_goals_section_lists_every_goal():
    import synth
    from synth.report.document import goals_section

    p = synth.load_problem("problems/paper_deployable.toml")
    analysis = synth.analyze(p, synth.Gains(1458.4923664146488, 619.5665559732105,
                                            0.020371711800873698))
    sec = goals_section(analysis.regions)
    assert sec.id == "goals" and sec.title == "Design goals"
    for c in analysis.regions.goals:
        assert f"| {c.name} |" in sec.markdown and c.method in sec.markdown
    assert "| NO |" in sec.markdown  # the pure-decay gains miss the deployable goals


@pytest.mark.slow
@pytest.mark.parametrize(("problem", "anchor"), [("paper_deployable", 'id="goals"'),
                                                 ("paper_sampled_5ms", 'id="sampled-data"')])
def test_report_honours_goals_and_implementation(tmp_path, problem, anchor):
    from synth.cli import main

    assert main(["report", f"problems/{problem}.toml", "--out", str(tmp_path)]) == 0
    assert anchor in (tmp_path / "index.html").read_text(encoding="utf-8")
