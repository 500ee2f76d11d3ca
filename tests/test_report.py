"""The report: files, content, figures, the Eq. 13 note and the ``synth report`` command."""

from __future__ import annotations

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
from synth.problem import Problem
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


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    before = plt.get_fignums()
    data = document.compute_report(Problem.paper(), command="synth report x --out y")
    files = document.write_report(data, out)
    return data, out, files, before


def test_report_writes_every_file_it_lists(report):
    _, out, files, _ = report
    assert [f.name for f in files] == list(document.REPORT_FILES)
    for f in files:
        assert f.is_file() and f.stat().st_size > 0
    md = (out / "report.md").read_text(encoding="utf-8")
    listed = re.findall(r"^- `([^`]+)`$", md.split("## Files", 1)[1], re.M)
    assert listed == list(document.REPORT_FILES)
    for name in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / name).is_file()


def test_html_names_the_area_of_the_synthesized_gains(report):
    data, out, _, _ = report
    g = data.result.gains
    area = areas.classify_area(PAPER, g.f1, g.f2).area
    assert data.area.area == area
    page = (out / "index.html").read_text(encoding="utf-8")
    text = re.sub(r"<[^>]+>", "", page)
    assert f"Area on the map: {area} (recommended by the paper)" in text
    assert area in areas.RECOMMENDED


def test_html_is_self_contained(report):
    _, out, _, _ = report
    page = (out / "index.html").read_text(encoding="utf-8")
    srcs = re.findall(r'src="([^"]+)"', page)
    assert len(srcs) == 5
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "<link" not in page and "<script" not in page


def test_report_holds_the_comparison_with_numbers(report):
    data, out, _, _ = report
    md = (out / "report.md").read_text(encoding="utf-8")
    assert repr(data.result.gains.f1) in md and repr(data.result.gains.k) in md
    for g in data.guidelines:
        assert f"| guideline {g.area} | {g.area} |" in md
        assert repr(g.gains.f1) in md
    assert "What the comparison shows" in md
    assert f"{data.result.certified_decay_rate:.7g}" in md
    assert "one command (from the repository root): `synth report x --out y`" in md
    for letter, order in areas.REAL_ORDERINGS.items():
        if letter != "H":
            assert " < ".join(order) in md
    assert "a2 = (Mgl - K)/J" in md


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
        titled = {ax.get_title().split("\n")[0].split(" ")[0]: ax for ax in main_axes}
        assert set(titled) == set(areas.AREAS)
        for ax in titled.values():
            branches = [ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("branch:")]
            assert len(branches) == 3
            assert any(ln.get_gid() == "mark:eq30" for ln in ax.get_lines())
    finally:
        fig.clear()


def test_closed_loop_figure_has_four_branches_per_stiffness():
    g = Gains(1458.49, 619.567, 0.0203717)
    fig = figures.plot_closed_loop_loci(figures.closed_loop_loci_data(PAPER, g, [1e3, 1e4]))
    try:
        assert len(fig.axes) == 2
        for ax in fig.axes:
            gids = [ln.get_gid() for ln in ax.get_lines()]
            assert sum(1 for x in gids if (x or "").startswith("branch:")) == 4
            assert {"poles", "zeros", "mark:design"} <= set(gids)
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


def test_markdown_to_html_subset():
    md = "# T\n\npara `x` **b**\n\n- one\n  - sub\n- two\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n" \
         "    code <x>\n\n![cap](f.png)\n"
    out = document.markdown_to_html(md, images={"f.png": "data:image/png;base64,AA"})
    assert '<h1 id="t">T</h1>' in out
    assert "<code>x</code>" in out and "<strong>b</strong>" in out
    assert "<li>one<ul><li>sub</li></ul></li>" in out
    assert "<td>1</td><td>2</td>" in out
    assert "<pre>code &lt;x&gt;</pre>" in out
    assert 'src="data:image/png;base64,AA"' in out


def test_extra_sections_hook(report, tmp_path):
    data, out, _, _ = report
    (tmp_path / "study.png").write_bytes((out / "decay_vs_k.png").read_bytes())
    sec = document.ReportSection("Study", "A study **section**.", (("study.png", "a study"),))
    files = document.write_report(data, tmp_path, extra_sections=[sec])
    assert files[-1].name == "study.png"
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "## Study" in md and "- `study.png`" in md
    with pytest.raises(ParameterError, match="missing"):
        document.write_report(data, tmp_path / "other",
                              extra_sections=[document.ReportSection("S", "x", (("no.png", "c"),))])


def test_derivation_note_is_the_docs_file():
    assert (ROOT / "docs" / "derivation.md").read_text(encoding="utf-8") == \
        document.DERIVATION_NOTE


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
