"""Problem files and parameters: every bad input gets a clear error, never a traceback."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import synth
from synth.errors import InfeasibleIntervalError, ParameterError, ProblemFileError
from synth.model import Gains, Robot, StiffnessInterval
from synth.problem import GainBounds, Problem, SolverOptions, load_problem

ROOT = Path(__file__).resolve().parents[1]

GOOD = """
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


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "p.toml"
    path.write_text(text)
    return path


def test_paper_file_loads():
    p = load_problem(ROOT / "problems" / "paper_table1.toml")
    assert p.robot == Robot.paper()
    assert (p.interval.K_min, p.interval.K_max) == (1000.0, 10000.0)
    assert p == Problem.paper()
    assert isinstance(synth.load_problem, type(load_problem))


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "problems").glob("*.toml")))
def test_every_shipped_problem_loads(name):
    load_problem(ROOT / "problems" / name)


@pytest.mark.parametrize(
    ("old", "new", "error", "match"),
    [
        ("M = 50.0", "M = -50.0", ParameterError, r"M must be positive.*-50\.0"),
        ("M = 50.0", "M = nan", ParameterError, "M .*must be finite"),
        ("J2 = 0.3", "J2 = inf", ParameterError, "J2 .*must be finite"),
        ("K_min = 1000.0", "K_min = 20000.0", ParameterError, "K_min <= K_max"),
        ("K_min = 1000.0", "K_min = 490.0", InfeasibleIntervalError, r"Mgl = M\*g\*l = 490"),
        ("K_min = 1000.0", "K_min = 300.0", InfeasibleIntervalError, "No gains stabilise"),
        ("J1 = 50.0\n", "", ProblemFileError, "missing key 'J1' in \\[robot\\]"),
        ("J1 = 50.0", "J1 = 50.0\nJ3 = 1.0", ProblemFileError, "unknown key 'J3' in \\[robot\\]"),
        ("[stiffness]", "[stiffnes]", ProblemFileError,
         "unknown key or table 'stiffnes' at the top level"),
        ("M = 50.0", 'M = "heavy"', ParameterError, "M in .* must be a number, got 'heavy'"),
        ("M = 50.0", "M = true", ParameterError, "M in .* must be a number"),
        ("M = 50.0", "M = [50.0]", ParameterError, "must be a number"),
        ("M = 50.0", "M = = 5", ProblemFileError, "not valid TOML"),
    ],
)
def test_bad_problem_files(tmp_path, old, new, error, match):
    text = GOOD.replace(old, new, 1)
    assert text != GOOD
    with pytest.raises(error, match=match):
        load_problem(_write(tmp_path, text))


def test_missing_table(tmp_path):
    with pytest.raises(ProblemFileError, match=r"missing table \[stiffness\]"):
        load_problem(_write(tmp_path, GOOD.split("[stiffness]")[0]))


def test_missing_file():
    with pytest.raises(ProblemFileError, match="cannot read problem file"):
        load_problem("does/not/exist.toml")


@pytest.mark.parametrize(
    ("table", "error", "match"),
    [
        ("[bounds]\nk_max = 0.01\nk_min = 0.02", ParameterError, "bounds on k are empty"),
        ("[bounds]\nkmax = 0.01", ProblemFileError, "unknown key 'kmax' in \\[bounds\\]"),
        ("[bounds]\nk_max = -1.0", ParameterError, "bounds on k are empty"),
        ("[bounds]\nk_min = -5.0\nk_max = -1.0", ParameterError, "k_max and f2_max must be"),
        ("[solver]\nstarts = 0", ParameterError, "starts must be an integer in"),
        ("[solver]\nstarts = 2.5", ParameterError, "starts must be an integer"),
        ("[solver]\ntol = 2.0", ParameterError, "tol must be in"),
        ("[solver]\nipopt = 1", ProblemFileError, "unknown key 'ipopt' in \\[solver\\]"),
    ],
)
def test_bad_optional_tables(tmp_path, table, error, match):
    with pytest.raises(error, match=match):
        load_problem(_write(tmp_path, GOOD + table + "\n"))


def test_optional_tables_are_read(tmp_path):
    p = load_problem(_write(tmp_path, GOOD + "[bounds]\nk_max = 0.05\n[solver]\nstarts = 2\n"))
    assert p.bounds == GainBounds(k_max=0.05)
    assert p.solver == SolverOptions(starts=2)


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: Robot(M=-1.0, g=9.8, l=1.0, J1=1.0, J2=1.0), "M must be positive"),
        (lambda: Robot(M=math.nan, g=9.8, l=1.0, J1=1.0, J2=1.0), "M must be finite"),
        (lambda: Robot(M="5", g=9.8, l=1.0, J1=1.0, J2=1.0), "M must be a number"),
        (lambda: StiffnessInterval(2000.0, 1000.0), "K_min <= K_max"),
        (lambda: Gains(f1=math.inf, f2=1.0, k=1.0), "f1 must be finite"),
        (lambda: Problem(Robot.paper(), StiffnessInterval(100.0, 1000.0)), "Mgl"),
    ],
)
def test_bad_values_in_code(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_errors_are_value_and_runtime_errors():
    assert issubclass(ProblemFileError, ValueError)
    assert issubclass(InfeasibleIntervalError, ParameterError)
    assert issubclass(synth.errors.SolverError, RuntimeError)


def test_problems_are_frozen():
    p = Problem.paper()
    with pytest.raises(AttributeError):
        p.robot = None  # type: ignore[misc]
    assert p.with_interval(1200.0, 3000.0).interval == StiffnessInterval(1200.0, 3000.0)
