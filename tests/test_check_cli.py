"""`synth check` exit codes and messages, and synth.testing.assert_goals."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from synth.cli import main
from synth.model.parameters import Gains
from synth.problem import Problem, load_problem
from synth.problem.goals import Goals
from synth.testing import assert_goals, check_goals

REF = ("--f1", "1458.49", "--f2", "619.567", "--k", "0.0203717")
GAINS = Gains(1458.49, 619.567, 0.0203717)

_BASE = """
[robot]
M = 50.0
g = 9.8
l = 1.0
J1 = 50.0
J2 = 0.3
[stiffness]
K_min = 1000.0
K_max = 10000.0
"""


def _problem(tmp_path: Path, goals: str, name: str = "p") -> str:
    path = tmp_path / f"{name}.toml"
    path.write_text(_BASE + goals, encoding="utf-8")
    return str(path)


def test_check_exit_0_when_all_goals_hold(tmp_path, capsys):
    path = _problem(tmp_path, "[goals]\nmin_damping = 0.15\nmax_frequency = 40.0\n")
    assert main(["check", path, *REF]) == 0
    out = capsys.readouterr().out
    assert "min_damping holds" in out and "max_frequency holds" in out
    assert "all goals hold" in out


def test_check_exit_1_names_goal_certified_and_required(tmp_path, capsys):
    path = _problem(tmp_path, "[goals]\nmin_damping = 0.5\nmax_frequency = 10.0\n")
    assert main(["check", path, *REF]) == 1
    err = capsys.readouterr().err
    assert "min_damping FAILS: certified 0.1651" in err and "required 0.5" in err
    assert "max_frequency FAILS: certified 19.27" in err and "required 10.0" in err


def test_check_exit_1_for_unstable_gains_without_goals(tmp_path, capsys):
    path = _problem(tmp_path, "")
    assert main(["check", path, "--f1", "400", "--f2", "600", "--k", "0.02"]) == 1
    assert "robust_stability FAILS" in capsys.readouterr().err


def test_check_over_the_gain_box(tmp_path, capsys):
    path = _problem(tmp_path, "[goals]\ngain_tolerance = 0.01\nmin_decay = 1.7\n")
    assert main(["check", path, *REF]) == 1
    err = capsys.readouterr().err
    assert "min_decay FAILS: certified 1.605" in err and "gain box +-0.01" in err


@pytest.mark.parametrize("args, fragment", [
    (["--f1", "1"], "incomplete gains"),
    ([], "no gains given"),
    (["--gains", "missing.json"], "cannot read"),
])
def test_check_exit_2_for_bad_input(tmp_path, capsys, args, fragment):
    path = _problem(tmp_path, "[goals]\nmin_damping = 0.2\n")
    assert main(["check", path, *args]) == 2
    assert fragment in capsys.readouterr().err


def test_check_exit_2_for_a_bad_goals_table(tmp_path, capsys):
    path = _problem(tmp_path, "[goals]\nmin_damping = 1.5\n")
    assert main(["check", path, *REF]) == 2
    assert "(0, 1)" in capsys.readouterr().err


def test_check_reads_the_json_of_synth_analyze(tmp_path, capsys):
    path = _problem(tmp_path, "[goals]\nmin_damping = 0.15\n")
    out = tmp_path / "a.json"
    assert main(["analyze", path, *REF, "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    for key in ("certified_decay_rate", "certified_min_damping", "certified_max_frequency",
                "fragility", "goals"):
        assert key in rec
    assert rec["goals"]["min_damping"]["holds"] is True
    assert [f["tolerance"] for f in rec["fragility"]] == [0.001, 0.01, 0.05]
    capsys.readouterr()
    assert main(["check", path, "--gains", str(out)]) == 0


def test_assert_goals_raises_with_the_same_message():
    p = replace(Problem.paper(), goals=Goals(min_damping=0.5))
    with pytest.raises(AssertionError, match=r"min_damping FAILS: certified 0\.1651.*0\.5"):
        assert_goals(p, GAINS)
    assert_goals(replace(Problem.paper(), goals=Goals(min_damping=0.1)), GAINS)
    report = check_goals(Problem.paper(), GAINS)
    assert report.holds and report.lines[0].startswith("robust_stability holds")


def test_deployable_problem_file_reads():
    p = load_problem(Path(__file__).parent.parent / "problems" / "paper_deployable.toml")
    assert p.goals == Goals(gain_tolerance=0.01, min_damping=0.3)
