"""``synth report --study``: a study's summary and figures become a section of the report."""

from __future__ import annotations

from pathlib import Path

import pytest

from synth.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "problems" / "paper_table1.toml"


@pytest.mark.slow  # long (a whole report or synthesis); runs with -m slow
def test_report_includes_a_study(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(
        f'name = "widths"\nbase = "{PAPER}"\n[grid]\nK_centre = 5000.0\n'
        "K_width = [0.0, 2000.0, 8000.0]\n", encoding="utf-8")
    runs = tmp_path / "runs"
    assert main(["study", str(study), "--out", str(runs), "--workers", "0", "--no-progress"]) == 0
    capsys.readouterr()
    out = tmp_path / "report"
    assert main(["report", str(PAPER), "--out", str(out), "--study", str(runs)]) == 0
    listed = [Path(line.strip()) for line in capsys.readouterr().out.splitlines()
              if line.startswith("  ")]
    studies = [p for p in listed if p.name.startswith("study_widths_")]
    assert studies, "the study's figures are listed"
    for p in listed:
        assert p.is_file() and p.stat().st_size > 0
    md = (out / "report.md").read_text(encoding="utf-8")
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "## Study: widths" in md
    assert "Study: widths" in html and "certified" in html
    for p in studies:
        assert f"`{p.name}`" in md  # in the file list
    assert "--study" in md  # the regenerate command names the study


def test_report_refuses_a_folder_without_a_study(tmp_path, capsys):
    code = main(["report", str(PAPER), "--out", str(tmp_path / "r"), "--study", str(tmp_path)])
    assert code == 2
    assert "not a study results folder" in capsys.readouterr().err


def test_report_honours_what_analyze_honours(tmp_path):
    lagged = tmp_path / "lag.toml"
    lagged.write_text(PAPER.read_text(encoding="utf-8")
                      + "\n[actuator]\ntime_constant = [0.01, 0.03]\n", encoding="utf-8")
    from synth.problem import load_problem
    from synth.report.data import report_refusal

    assert report_refusal(load_problem(lagged)) is None  # honoured: viewed at its middle
