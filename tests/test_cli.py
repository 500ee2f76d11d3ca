"""The command line end to end, as a user runs it (subprocesses of the installed script)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from synth.analysis.certificate import certify_interval
from synth.model import Gains
from synth.problem import load_problem

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "problems" / "paper_table1.toml"


SCRIPT = Path(sys.executable).with_name("synth")


def synth_cli(*args: str) -> subprocess.CompletedProcess:
    """Run the installed ``synth`` console script (``python -m synth.cli`` if it is absent)."""
    cmd = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "synth.cli"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, cwd=ROOT, timeout=300)


def test_help_lists_commands():
    out = synth_cli("--help")
    assert out.returncode == 0
    for cmd in ("run", "analyze"):
        assert cmd in out.stdout


def test_help_does_not_import_heavy_libraries():
    code = (
        "import sys; from synth.cli import _parser; _parser();"
        "heavy = [m for m in ('numpy', 'casadi', 'cvxpy', 'control', 'matplotlib', 'dask',"
        " 'scipy', 'pyarrow') if m in sys.modules]; print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""


def test_run_paper_case_with_json(tmp_path):
    out_json = tmp_path / "out.json"
    out = synth_cli("run", str(PAPER), "--json", str(out_json))
    assert out.returncode == 0, out.stderr
    rec = json.loads(out_json.read_text())
    for key in ("certified_decay_rate", "worst_case_K", "upper_bound"):
        assert isinstance(rec[key], float)
    g = rec["gains"]
    assert rec["certified_decay_rate"] >= 3.126413
    # full precision: the printed floats certify to exactly the printed rate
    problem = load_problem(PAPER)
    cert = certify_interval(problem.robot, Gains(g["f1"], g["f2"], g["k"]), problem.interval)
    assert cert.decay_rate == rec["certified_decay_rate"]
    assert repr(g["f1"]) in out.stdout and repr(g["k"]) in out.stdout
    assert repr(rec["certified_decay_rate"]) in out.stdout
    for text in ("worst-case K", "upper bound", "Eq. 20", "Eq. 30", "solver: solved", "time:"):
        assert text in out.stdout
    assert rec["solver"]["status"] in ("solved", "acceptable")


def test_analyze_certifies_given_gains(tmp_path):
    out_json = tmp_path / "a.json"
    out = synth_cli("analyze", str(PAPER), "--f1", "1458.49", "--f2", "619.567", "--k",
                    "0.0203717", "--json", str(out_json))
    assert out.returncode == 0, out.stderr
    rec = json.loads(out_json.read_text())
    assert rec["gains"] == {"f1": 1458.49, "f2": 619.567, "k": 0.0203717}
    assert 3.1 < rec["certified_decay_rate"] < 3.126414
    assert rec["certificate"]["method"]


def test_analyze_reports_unstable_gains():
    out = synth_cli("analyze", str(PAPER), "--f1", "900", "--f2", "600", "--k", "0.02")
    assert out.returncode == 0
    assert "NOT robustly stable" in out.stdout and "VIOLATED" in out.stdout


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("run", "missing.toml"), "cannot read problem file"),
        (("analyze", str(PAPER), "--f1", "abc", "--f2", "1", "--k", "1"), "expected a number"),
        (("analyze", str(PAPER), "--f1", "nan", "--f2", "1", "--k", "1"), "f1 must be finite"),
        (("run",), "the following arguments are required"),
    ],
)
def test_bad_input_exits_2_without_traceback(args, match):
    out = synth_cli(*args)
    assert out.returncode == 2
    assert match in out.stderr
    assert "Traceback" not in out.stderr


def test_bad_problem_file_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text().replace("K_min = 1000.0", "K_min = 400.0"))
    out = synth_cli("run", str(bad))
    assert out.returncode == 2
    assert "Mgl" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow  # the search escalates before it fails (12 s); the library test is quick
def test_solver_failure_exits_1(tmp_path):
    bad = tmp_path / "tight.toml"
    bad.write_text(PAPER.read_text() + "\n[bounds]\nf1_max = 900.0\n")
    out = synth_cli("run", str(bad))
    assert out.returncode == 1
    assert "solver failure" in out.stderr and "Traceback" not in out.stderr
