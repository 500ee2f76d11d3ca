"""The front door under hostile input: every command, every table, every option.

Each case runs ``synth.cli.main`` in this process under a timeout (or, for a few end-to-end
cases, the installed command in a subprocess) and asserts the contract of docs/input.md:

- the exit code is in the documented set (and the expected one where the case says);
- stderr holds no traceback, no internal error, and exactly one message line when the exit
  code is not 0 (warnings, ``synth: warning: ...``, aside);
- nothing is written anywhere but the outputs the command was given.

The corpus of hostile files is ``tests/hostile/`` (problem files and gains files); special files
(FIFOs, devices, folders, oversized files, symbolic links) are made per test. The default run
takes a quick subset; the full cross product of files, tables, values, options and
subcommands is marked ``slow``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synth.cli import main
from synth.errors import SynthInputError
from synth.model.parameters import GAIN_PARAMETERS, ROBOT_PARAMETERS, STIFFNESS, Gains
from synth.problem import problem_from_dict
from synth.problem.reading import MAX_FILE_BYTES

ROOT = Path(__file__).resolve().parents[1]
HOSTILE = Path(__file__).resolve().parent / "hostile"
PAPER = ROOT / "problems" / "paper_table1.toml"
STUDY = ROOT / "problems" / "studies" / "paper_width_tradeoff.toml"
GAINS = ["--f1", "1458.4923667137575", "--f2", "619.5665561646837", "--k", "0.02037171178816546"]
EXIT_CODES = {0, 1, 2, 3, 130, 141}

BASE = """[robot]
M = 50.0
g = 9.8
l = 1.0
J1 = 50.0
J2 = 0.3
[stiffness]
K_min = 1000.0
K_max = 10000.0
"""


class _Timeout(BaseException):
    """Raised by SIGALRM in the command under test (a BaseException: main() cannot catch it)."""


def _alarm(signum: int, frame: object) -> None:
    raise _Timeout


@dataclass
class Outcome:
    code: int | str
    out: str
    err: str
    seconds: float

    @property
    def messages(self) -> list[str]:
        return [ln for ln in self.err.splitlines() if ln.strip()
                and not ln.startswith("synth: warning:")]


def invoke(argv: list[str], *, timeout: int = 60) -> Outcome:
    """``synth.cli.main(argv)`` in this process, stdout and stderr captured, under a timeout."""
    out, err = io.StringIO(), io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(timeout)
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code: int | str = main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
    except _Timeout:
        code = "timeout"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return Outcome(code, out.getvalue(), err.getvalue(), time.perf_counter() - t0)


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def check_contract(outcome: Outcome, *, codes: set[int], new: set[str],
                   allowed: tuple[str, ...] = (), match: str | None = None) -> None:
    """The documented contract for one command."""
    o = outcome
    assert o.code != "timeout", f"timed out: {o.err[-500:]}"
    assert o.code in EXIT_CODES, f"undocumented exit code {o.code}: {o.err[-500:]}"
    assert o.code in codes, f"exit {o.code}, expected {sorted(codes)}: {o.err[-800:]}"
    assert "Traceback" not in o.err and "internal error" not in o.err, o.err[-2000:]
    if o.code != 0:
        assert len(o.messages) == 1, f"expected one message line, got: {o.err[-2000:]}"
        assert len(o.messages[0]) < 3000
    if match is not None:
        assert match in o.err, o.err
    stray = {p for p in new if not any(p == a or p.startswith(a.rstrip("/") + "/")
                                       for a in allowed)}
    assert not stray, f"wrote outside its outputs: {sorted(stray)[:10]}"


@dataclass
class Case:
    """One command line; ``{tmp}`` in an argument is the test's working folder."""

    id: str
    argv: list[str]
    codes: set[int] = field(default_factory=lambda: {2})
    outputs: tuple[str, ...] = ()
    match: str | None = None
    timeout: int = 60


def run_case(case: Case, tmp: Path, monkeypatch: pytest.MonkeyPatch) -> Outcome:
    monkeypatch.chdir(tmp)
    before = _tree(tmp)
    argv = [a.replace("{tmp}", str(tmp)) for a in case.argv]
    outcome = invoke(argv, timeout=case.timeout)
    check_contract(outcome, codes=case.codes, new=_tree(tmp) - before, allowed=case.outputs,
                   match=case.match)
    return outcome


# ---------------------------------------------------------------------------------------------
# The corpus: hostile problem files and gains files


ACCEPTED = {  # corpus problem files that are valid (odd names are text; g is only warned about)
    "markup_name.toml", "mathtext_name.toml", "path_name.toml", "g_in_cm.toml",
    "duplicate_key.toml",
}
ACCEPTED.discard("duplicate_key.toml")  # TOML forbids a key twice: refused by the parser
PROBLEM_FILES = sorted(p.name for p in (HOSTILE / "problems").iterdir())
GAINS_FILES = sorted(p.name for p in (HOSTILE / "gains").iterdir())
GAINS_ACCEPTED = {"other_name.json", "markup_problem.json"}  # a warning, then the work


def _special(tmp: Path, kind: str) -> str:
    """A special or oversized input made for the test: its path."""
    if kind == "fifo":
        path = tmp / "fifo.toml"
        os.mkfifo(path)
    elif kind == "folder":
        path = tmp / "folder.toml"
        path.mkdir()
    elif kind == "oversize":
        path = tmp / "big.toml"
        path.write_text(BASE + "#" * MAX_FILE_BYTES + "\n", encoding="utf-8")
    elif kind == "symlink_zero":
        path = tmp / "zero.toml"
        path.symlink_to("/dev/zero")
    elif kind == "dangling":
        path = tmp / "dangling.toml"
        path.symlink_to(tmp / "nowhere")
    elif kind == "missing":
        path = tmp / "missing.toml"
    elif kind in ("/dev/zero", "/dev/null", "/dev/stdin", "/proc/self/mem", "/"):
        return kind
    else:
        raise ValueError(kind)
    return str(path)


SPECIAL = ["fifo", "folder", "oversize", "symlink_zero", "dangling", "missing", "/dev/zero",
           "/dev/null", "/dev/stdin", "/proc/self/mem", "/"]


@pytest.mark.parametrize("kind", SPECIAL)
def test_special_files_as_problem_are_refused_without_reading(tmp_path, monkeypatch, kind):
    path = _special(tmp_path, kind)
    case = Case(f"special-{kind}", ["run", path], timeout=10)
    run_case(case, tmp_path, monkeypatch)


@pytest.mark.parametrize("kind", ["fifo", "folder", "oversize", "symlink_zero", "/dev/zero"])
def test_special_files_as_gains_are_refused_without_reading(tmp_path, monkeypatch, kind):
    path = _special(tmp_path, kind)
    for cmd in ("analyze", "check"):
        run_case(Case(f"gains-{kind}", [cmd, str(PAPER), "--gains", path], timeout=10),
                 tmp_path, monkeypatch)


@pytest.mark.parametrize("name", [n for n in PROBLEM_FILES if n not in ACCEPTED])
def test_hostile_problem_files_are_refused(tmp_path, monkeypatch, name):
    path = str(HOSTILE / "problems" / name)
    run_case(Case(name, ["run", path], timeout=20), tmp_path, monkeypatch)


@pytest.mark.parametrize("name", ["markup_name.toml", "mathtext_name.toml", "path_name.toml"])
def test_hostile_names_are_text(tmp_path, monkeypatch, name):
    """Odd names are plain text: checked, and simulated (the figure title is not mathtext)."""
    path = str(HOSTILE / "problems" / name)
    run_case(Case(name, ["check", path, *GAINS], codes={0, 1}), tmp_path, monkeypatch)
    run_case(Case(name, ["simulate", path, *GAINS, "--duration", "1", "--out", "sim"],
                  codes={0}, outputs=("sim",)), tmp_path, monkeypatch)
    assert sorted(os.listdir(tmp_path / "sim")) == ["responses.png", "summary.json",
                                                     "trajectories.csv"]


@pytest.mark.parametrize("name", GAINS_FILES)
def test_hostile_gains_files(tmp_path, monkeypatch, name):
    path = str(HOSTILE / "gains" / name)
    codes = {0} if name in GAINS_ACCEPTED else {2}
    run_case(Case(name, ["check", str(PAPER), "--gains", path], codes=codes, timeout=20),
             tmp_path, monkeypatch)


def test_gains_from_another_robot_are_refused_by_check_and_warned_by_analyze(tmp_path,
                                                                             monkeypatch):
    path = str(HOSTILE / "gains" / "other_robot.json")
    o = run_case(Case("check", ["check", str(PAPER), "--gains", path],
                      match="written for another plant: M = 60.0"), tmp_path, monkeypatch)
    assert "--f1 F1 --f2 F2 --k K" in o.err
    o = run_case(Case("analyze", ["analyze", str(PAPER), "--gains", path], codes={0}),
                 tmp_path, monkeypatch)
    assert "synth: warning: --gains" in o.err and "M = 60.0 (here 50.0)" in o.err
    o = run_case(Case("quiet", ["analyze", str(PAPER), "--gains", path, "--quiet"], codes={0}),
                 tmp_path, monkeypatch)
    assert o.err == ""


# ---------------------------------------------------------------------------------------------
# Every numeric key of every table, with values no arithmetic can carry


HOSTILE_VALUES = {
    "int400": "1" + "0" * 400,
    "neg_int400": "-1" + "0" * 400,
    "huge": "1e308",
    "neg_huge": "-1e308",
    "denormal": "5e-324",
    "zero": "0.0",
    "negative": "-1.0",
    "nan": "nan",
    "inf": "inf",
    "string": '"50"',
    "bool": "true",
    "array": "[1.0, 2.0]",
    "table": "{ lo = 1.0, hi = 2.0 }",
    "date": "1979-05-27",
}

_ROBOT_VALUES = {"M": "50.0", "g": "9.8", "l": "1.0", "J1": "50.0", "J2": "0.3"}


def _table_text(table: str, key: str, value: str) -> str:
    """A problem file whose ``[table] key`` is ``value`` and every other key valid."""
    robot = dict(_ROBOT_VALUES)
    extra = ""
    if table == "robot":
        robot[key] = value
    elif table == "uncertainty":
        lo = 0.9 * float(robot.pop(key))
        extra = f"[uncertainty]\n{key} = [{lo!r}, {value}]\n"
    elif table == "stiffness":
        pass
    elif table == "implementation":
        extra = ("[implementation]\n" + (f"period = {value}\n" if key == "period" else
                                        f"period = 0.005\n{key} = {value}\n"))
    elif table == "foot":
        other = "toe" if key == "heel" else "heel"
        extra = f"[foot]\n{key} = {value}\n{other} = 0.1\n"
    elif table == "goals" and key == "min_decay":
        extra = f"[goals]\nobjective = \"tolerance\"\nmin_decay = {value}\n"
    else:
        extra = f"[{table}]\n{key} = {value}\n"
    stiffness = {"K_min": "1000.0", "K_max": "10000.0"}
    if table == "stiffness":
        stiffness[key] = value
    text = "[robot]\n" + "".join(f"{k} = {v}\n" for k, v in robot.items())
    text += "[stiffness]\n" + "".join(f"{k} = {v}\n" for k, v in stiffness.items())
    return text + extra


TABLE_KEYS = [
    *(("robot", p.name) for p in ROBOT_PARAMETERS),
    ("stiffness", "K_min"), ("stiffness", "K_max"),
    *(("bounds", f"{g}_{e}") for g in ("f1", "f2", "k") for e in ("min", "max")),
    *(("solver", k) for k in ("starts", "max_iter", "tol", "exchange_rounds")),
    *(("uncertainty", p.name) for p in ROBOT_PARAMETERS),
    ("foot", "heel"), ("foot", "toe"),
    ("implementation", "period"), ("implementation", "delay"),
    *(("goals", k) for k in ("gain_tolerance", "min_damping", "max_frequency", "min_decay")),
]

# values a table accepts (a lower bound of 0 or a negative one): these run the work
_VALID = {("bounds", "f1_min", "zero"), ("bounds", "f1_min", "negative"),
          ("bounds", "f1_min", "denormal"), ("bounds", "f2_min", "zero"),
          ("bounds", "f2_min", "negative"), ("bounds", "f2_min", "denormal"),
          ("bounds", "k_min", "zero"), ("bounds", "k_min", "negative"),
          ("bounds", "k_min", "denormal"), ("bounds", "f1_max", "zero"),
          ("bounds", "f1_max", "denormal"), ("bounds", "f2_max", "denormal"),
          ("bounds", "k_max", "denormal"), ("bounds", "f1_max", "negative"),
          ("implementation", "delay", "zero"), ("implementation", "delay", "denormal")}


def _table_cases(keys: list[tuple[str, str]], values: list[str]) -> list[tuple[str, str, str]]:
    return [(t, k, v) for t, k in keys for v in values if (t, k, v) not in _VALID]


def test_every_key_refuses_every_hostile_value_quick(tmp_path, monkeypatch):
    """Each table key with the values that broke the arithmetic (one file per case, synth run)."""
    values = ["int400", "huge", "denormal", "nan", "string", "table"]
    cases = _table_cases(TABLE_KEYS, values)
    t0 = time.perf_counter()
    for table, key, value in cases:
        path = tmp_path / f"{table}_{key}_{value}.toml"
        path.write_text(_table_text(table, key, HOSTILE_VALUES[value]), encoding="utf-8")
        o = run_case(Case(path.name, ["run", str(path)], timeout=20), tmp_path, monkeypatch)
        if table in ("robot", "stiffness", "uncertainty") and value in ("huge", "int400"):
            assert "supported range [" in o.err, o.err  # the message names the range
    assert time.perf_counter() - t0 < 30


@pytest.mark.slow
@pytest.mark.parametrize(("table", "key", "value"),
                         _table_cases(TABLE_KEYS, sorted(HOSTILE_VALUES)))
@pytest.mark.parametrize("command", ["run", "analyze", "check", "simulate", "report"])
def test_every_key_refuses_every_hostile_value(tmp_path, monkeypatch, command, table, key,
                                               value):
    path = tmp_path / "p.toml"
    path.write_text(_table_text(table, key, HOSTILE_VALUES[value]), encoding="utf-8")
    argv = [command, str(path)]
    if command in ("analyze", "check", "simulate"):
        argv += GAINS
    if command in ("simulate", "report"):
        argv += ["--out", "out"]
    run_case(Case(f"{command}-{table}-{key}-{value}", argv, timeout=30, outputs=("out",)),
             tmp_path, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize("table,key,value", sorted(_VALID))
def test_valid_odd_values_run(tmp_path, monkeypatch, table, key, value):
    path = tmp_path / "p.toml"
    path.write_text(_table_text(table, key, HOSTILE_VALUES[value]), encoding="utf-8")
    run_case(Case("valid", ["run", str(path), "--json", "r.json"], codes={0, 1},
                  outputs=("r.json",), timeout=120), tmp_path, monkeypatch)


# ---------------------------------------------------------------------------------------------
# Options of every subcommand


BAD_NUMBERS = ["1e400", "-1e400", "nan", "inf", "1" + "0" * 5000, "0x10", "", " ", "1e308",
               "-1e308", "five"]


@pytest.mark.parametrize("value", BAD_NUMBERS)
@pytest.mark.parametrize("option", ["--f1", "--f2", "--k"])
def test_bad_gain_options(tmp_path, monkeypatch, option, value):
    argv = dict(zip(GAINS[::2], GAINS[1::2], strict=True))
    argv[option] = value
    flat = [x for kv in argv.items() for x in kv]
    for cmd in ("analyze", "check"):
        run_case(Case(f"{cmd}{option}", [cmd, str(PAPER), *flat]), tmp_path, monkeypatch)
    run_case(Case(f"simulate{option}", ["simulate", str(PAPER), *flat, "--out", "o"]),
             tmp_path, monkeypatch)


SIMULATE_BAD = [
    ["--K", "200"], ["--K", "0"], ["--K", "-5"], ["--K", "1e400"], ["--K", "1e16"],
    ["--K", "nan"], ["--duration", "0"], ["--duration", "-1"], ["--duration", "1e5"],
    ["--duration", "nan"], ["--push", "1e308"], ["--tilt", "4"], ["--torque", "inf"],
    ["--push", "nan"], ["--json", ""], ["--json", "/dev/full"],
    ["--json", "/proc/version"], ["--json", "."], ["--json", "{tmp}/no/such/x.json"],
    ["--out", ""], ["--out", "/dev/null"], ["--out", "/proc/sys"], ["--nonlinear",
                                                                   "--duration", "10000"],
    ["--gains", "/dev/zero"],
]


@pytest.mark.parametrize("extra", SIMULATE_BAD, ids=lambda a: " ".join(a)[:40])
def test_bad_simulate_options(tmp_path, monkeypatch, extra):
    gains = [] if "--gains" in extra else GAINS
    argv = ["simulate", str(PAPER), *gains, *extra]
    if "--out" not in extra:
        argv += ["--out", "o"]
    run_case(Case("sim", argv, outputs=("o",), timeout=30), tmp_path, monkeypatch)


@pytest.mark.parametrize("target", ["", "/dev/full", "/proc/version", ".", "sub/",
                                    "symlink_full"])
@pytest.mark.parametrize("command", ["run", "analyze"])
def test_bad_json_outputs_are_refused_before_any_work(tmp_path, monkeypatch, command, target):
    if target == "symlink_full":
        (tmp_path / "full.json").symlink_to("/dev/full")
        target = "full.json"
    argv = [command, str(PAPER), "--json", target] + (GAINS if command == "analyze" else [])
    before = _tree(tmp_path)
    o = run_case(Case("json", argv), tmp_path, monkeypatch)
    assert o.seconds < 5 and _tree(tmp_path) == before


def test_output_files_that_are_folders_are_refused(tmp_path, monkeypatch):
    (tmp_path / "sim" / "summary.json").mkdir(parents=True)
    run_case(Case("sim", ["simulate", str(PAPER), *GAINS, "--out", "sim"],
                  match="'summary.json' exists and is a folder"), tmp_path, monkeypatch)
    (tmp_path / "rep" / "index.html").mkdir(parents=True)
    run_case(Case("rep", ["report", str(PAPER), "--out", "rep"],
                  match="'index.html' exists and is a folder"), tmp_path, monkeypatch)
    (tmp_path / "r.json").mkdir()
    run_case(Case("run", ["run", str(PAPER), "--json", "r.json"], match="is a folder"),
             tmp_path, monkeypatch)


@pytest.mark.parametrize("argv", [
    ["study", str(STUDY), "--out", ""],
    ["study", str(STUDY), "--out", "o", "--workers", "1000000"],
    ["study", str(STUDY), "--out", "o", "--workers", "-1"],
    ["study", str(STUDY), "--out", "o", "--chunk-size", "0"],
    ["study", str(STUDY), "--out", "o", "--scheduler", ""],
    ["study", str(STUDY), "--out", "o", "--scheduler", "not a url at all"],
    ["study", "/dev/zero", "--out", "o"],
    ["study", str(HOSTILE / "problems" / "huge_int_5001_digits.toml"), "--out", "o"],
    ["study", str(HOSTILE / "problems" / "deep_array_5000.toml"), "--out", "o"],
    ["report", str(PAPER), "--out", ""],
    ["report", str(PAPER), "--out", "/dev/null"],
    ["report", str(HOSTILE / "problems" / "huge_float.toml"), "--out", "r"],
    ["report", str(PAPER), "--out", "r", "--study", "{tmp}/no_such_study"],
    ["run", str(PAPER), "--bogus"],
    ["frobnicate"],
    [],
], ids=lambda a: " ".join(a)[-50:])
def test_study_and_report_front_door(tmp_path, monkeypatch, argv):
    run_case(Case("front", argv, outputs=("o", "r"), timeout=30), tmp_path, monkeypatch)


def test_study_base_that_is_a_fifo_is_refused(tmp_path, monkeypatch):
    os.mkfifo(tmp_path / "base.toml")
    study = tmp_path / "s.toml"
    study.write_text('name = "s"\nbase = "base.toml"\n[grid]\nK_centre = 4000.0\n',
                     encoding="utf-8")
    o = run_case(Case("fifo-base", ["study", str(study), "--out", "o"], timeout=10),
                 tmp_path, monkeypatch)
    assert "FIFO" in o.err


# ---------------------------------------------------------------------------------------------
# Accepted nonsense, now refused or called out


def test_study_file_given_to_run(tmp_path, monkeypatch):
    run_case(Case("study", ["run", str(STUDY)], match=["this", "is", "a", "study", "file"][-2]),
             tmp_path, monkeypatch)
    o = invoke(["run", str(STUDY)])
    assert "study file" in o.err and "synth study" in o.err


@pytest.mark.parametrize("problem,said", [
    ("paper_sampled_5ms.toml", "sampled T = 5 ms, delay = 5 ms"),
    ("paper_deployable.toml", "continuous controller"),
    ("paper_uncertain.toml", "nominal robot of [uncertainty]"),
])
def test_simulate_with_given_gains_simulates_the_loop_the_problem_states(tmp_path, monkeypatch,
                                                                         problem, said):
    o = run_case(Case("sim", ["simulate", str(ROOT / "problems" / problem), *GAINS, "--out",
                              "o"], codes={0}, outputs=("o",)), tmp_path, monkeypatch)
    assert "loop simulated: " in o.out and said in o.out
    assert (tmp_path / "o" / "summary.json").is_file()


def test_gains_outside_bounds(tmp_path, monkeypatch):
    bounded = str(ROOT / "problems" / "paper_bounded.toml")
    o = run_case(Case("analyze", ["analyze", bounded, *GAINS], codes={0}), tmp_path,
                 monkeypatch)
    assert "synth: warning: the gains lie outside [bounds]" in o.err and "k_max" in o.err
    o = run_case(Case("check", ["check", bounded, *GAINS], codes={1},
                      match="bounds FAILS: k = 0.02037171178816546 > k_max = 0.015"),
                 tmp_path, monkeypatch)


def test_unit_slips_are_warned_before_work(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "slow.toml"
    p.write_text(BASE + "[implementation]\nperiod = 0.5\n", encoding="utf-8")
    o = invoke(["check", str(p), *GAINS])  # warned before any work, then judged: quick
    assert o.code in (0, 1) and "did you mean 0.5 ms (period = 0.0005)?" in o.err
    assert o.seconds < 30
    o = run_case(Case("ms", ["run", str(HOSTILE / "problems" / "period_in_ms.toml")],
                      match="did you mean 5 ms (period = 0.005)?"), tmp_path, monkeypatch)
    assert o.seconds < 5
    o = invoke(["check", str(HOSTILE / "problems" / "g_in_cm.toml"), *GAINS])
    assert "g = 980.0 m/s^2 is far from the surface gravity" in o.err
    rigid = tmp_path / "rigid.toml"
    rigid.write_text(BASE.replace("K_min = 1000.0", "K_min = 500000.0")
                     .replace("K_max = 10000.0", "K_max = 600000.0"), encoding="utf-8")
    o = invoke(["check", str(rigid), *GAINS, "--quiet"])
    assert "warning" not in o.err
    o = invoke(["check", str(rigid), *GAINS])
    assert "1.02e+03 times Mgl" in o.err


_NEAR_GAINS = ["--f1", "741105771968.6669", "--f2", "1.2622789665824428e+16", "--k",
               "1.4247450318467408e-16"]  # what synth run gives for K_min = Mgl (1 + 1e-9)


def _near_mgl(tmp_path: Path) -> Path:
    p = tmp_path / "near.toml"
    p.write_text(BASE.replace("K_min = 1000.0", f"K_min = {490.0 * (1 + 1e-9)!r}"),
                 encoding="utf-8")
    return p


def test_a_rate_tiny_against_its_bound_is_not_a_useful_certificate(tmp_path, monkeypatch):
    p = _near_mgl(tmp_path)
    o = run_case(Case("near", ["check", str(p), *_NEAR_GAINS], codes={0}), tmp_path,
                 monkeypatch)
    assert "NOT A USEFUL CERTIFICATE" in o.out and "6.9e-11 of the bound" in o.out
    assert "only 1e-09 above Mgl" in o.err


@pytest.mark.slow
def test_tiny_rate_and_damping_lines_agree(tmp_path, monkeypatch):
    p = _near_mgl(tmp_path)
    o = run_case(Case("near", ["analyze", str(p), *_NEAR_GAINS], codes={0}), tmp_path,
                 monkeypatch)
    assert "NOT A USEFUL CERTIFICATE" in o.out
    damping = o.out.split("worst damping ratio")[1].splitlines()[0]
    assert "not robustly stable" not in damping and "not certified" in damping


# ---------------------------------------------------------------------------------------------
# Issue 17: found by a new user


def test_simulate_keeps_every_K(tmp_path, monkeypatch):
    o = run_case(Case("K", ["simulate", str(PAPER), *GAINS, "--K", "1000", "--K", "5000",
                            "--duration", "2", "--out", "o"], codes={0}, outputs=("o",)),
                 tmp_path, monkeypatch)
    runs = json.loads((tmp_path / "o" / "summary.json").read_text())["runs"]
    assert [r["K"] for r in runs] == [1000.0, 5000.0]
    assert "outside" not in o.out


def test_simulate_below_Mgl_is_refused(tmp_path, monkeypatch):
    run_case(Case("K200", ["simulate", str(PAPER), *GAINS, "--K", "200", "--out", "o"],
                  match="not above Mgl = 490"), tmp_path, monkeypatch)
    assert not (tmp_path / "o").exists()


def test_simulate_table_flags_runs_off_the_sole(tmp_path, monkeypatch):
    foot = ROOT / "problems" / "paper_foot.toml"
    o = run_case(Case("off", ["simulate", str(foot), *GAINS, "--push", "-0.1", "--K", "10000",
                              "--K", "20000", "--duration", "3", "--out", "o"], codes={0},
                      outputs=("o",)), tmp_path, monkeypatch)
    rows = [ln for ln in o.out.splitlines() if ln.strip().startswith(("10000", "20000"))]
    assert len(rows) == 2 and "ZMP OFF THE SOLE" in rows[0]
    assert "outside [K_min, K_max]" in rows[1]
    runs = json.loads((tmp_path / "o" / "summary.json").read_text())["runs"]
    assert runs[0]["inside_foot"] is False and runs[1]["in_interval"] is False


def _broken_pipe_run(args: list[str]) -> subprocess.CompletedProcess:
    """Run synth with a stdout pipe that is closed before it writes (as ``| head -1`` does)."""
    cmd = [sys.executable, "-m", "synth.cli", *args]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r, w = os.pipe()
    proc = subprocess.Popen(cmd, stdout=w, stderr=subprocess.PIPE, cwd=ROOT, env=env,
                            text=True)
    os.close(w)
    os.close(r)  # the reader is gone before synth prints anything
    _, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(cmd, proc.returncode, "", err)


def test_closed_stdout_is_not_a_traceback(tmp_path):
    out = tmp_path / "r.json"
    res = _broken_pipe_run(["run", str(PAPER), "--json", str(out)])
    assert res.stderr == "" and res.returncode == 0
    assert json.loads(out.read_text())["certified_decay_rate"] > 3.12  # files come first


def test_head_one_of_analyze():
    cmd = (f"{sys.executable} -m synth.cli analyze {PAPER} {' '.join(GAINS)} | head -1")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, env=env,
                         timeout=120, cwd=ROOT)
    assert res.stdout.startswith("synth analyze:") and res.stdout.count("\n") == 1
    assert res.stderr == ""


def test_fifo_problem_does_not_hang_end_to_end(tmp_path):
    os.mkfifo(tmp_path / "p.toml")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-m", "synth.cli", "run", str(tmp_path / "p.toml")],
                         capture_output=True, text=True, env=env, timeout=60, cwd=tmp_path)
    assert res.returncode == 2 and "FIFO" in res.stderr and res.stderr.count("\n") == 1


def test_verbose_shows_the_library_warnings_that_are_otherwise_held(tmp_path, monkeypatch):
    import warnings

    import synth.cli.check as check

    real = check.run

    def noisy(args):
        warnings.warn("numpy would say this", RuntimeWarning, stacklevel=1)
        print("CasADi - WARNING(NaN detected)", file=sys.stderr)
        return real(args)

    monkeypatch.setattr(check, "run", noisy)
    o = invoke(["check", str(PAPER), *GAINS])
    assert o.code == 0 and o.err == ""
    o = invoke(["check", str(PAPER), *GAINS, "--verbose"])
    assert "numpy would say this" in o.err and "NaN detected" in o.err


def test_an_internal_error_is_one_line(monkeypatch):
    import synth.cli.check as check

    def broken(args):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(check, "run", broken)
    o = invoke(["check", str(PAPER), *GAINS])
    assert o.code == 1 and len(o.messages) == 1 and "internal error" in o.err
    assert "Traceback" not in o.err


# ---------------------------------------------------------------------------------------------
# Hypothesis: the readers and the arithmetic at the edges of the supported ranges


_scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.text(max_size=8), st.booleans(), st.none())
_values = st.recursive(_scalars, lambda c: st.lists(c, max_size=3)
                       | st.dictionaries(st.text(max_size=4), c, max_size=3), max_leaves=6)


def _skeleton() -> dict:
    return {"robot": dict(zip(_ROBOT_VALUES, (50.0, 9.8, 1.0, 50.0, 0.3), strict=True)),
            "stiffness": {"K_min": 1000.0, "K_max": 10000.0}}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(table=st.sampled_from([t for t, _ in TABLE_KEYS] + ["name", "extra"]),
       key=st.sampled_from([k for _, k in TABLE_KEYS] + ["x"]), value=_values)
def test_problem_reader_raises_only_input_errors(table, key, value):
    data = _skeleton()
    if table == "name":
        data["name"] = value
    elif table == "uncertainty":
        data["robot"].pop(key, None)
        data["uncertainty"] = {key: value}
    else:
        data.setdefault(table, {})[key] = value
    try:
        p = problem_from_dict(data, where="h.toml")
    except SynthInputError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 2000
        return
    if table == "robot" and key in _ROBOT_VALUES:
        spec = {s.name: s for s in ROBOT_PARAMETERS}[key]
        assert spec.lower <= getattr(p.robot, key) <= spec.upper


def _log_uniform(lo: float, hi: float):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0 ** e)


@settings(max_examples=60, deadline=None)
@given(f1=st.floats(-2e19, 2e19), f2=st.floats(-2e19, 2e19), k=st.floats(-2e10, 2e10))
def test_any_gains_in_range_give_a_finite_certificate(f1, f2, k):
    """Gains in range are accepted, and certify finitely even at the headroom of Gains."""
    from synth.analysis.certificate import certify_interval
    from synth.model.parameters import GAIN_HEADROOM, Robot, StiffnessInterval, check_gains

    specs = {s.name: s for s in GAIN_PARAMETERS}
    values = (("f1", f1), ("f2", f2), ("k", k))
    inside = all(specs[n].lower <= v <= specs[n].upper for n, v in values)
    hard = all(GAIN_HEADROOM * specs[n].lower <= v <= GAIN_HEADROOM * specs[n].upper
               for n, v in values)
    if not hard:
        with pytest.raises(SynthInputError):
            Gains(f1, f2, k)
        return
    gains = Gains(f1, f2, k)
    if inside:
        check_gains(gains)
    else:
        with pytest.raises(SynthInputError, match="supported range"):
            check_gains(gains)
    c = certify_interval(Robot.paper(), gains, StiffnessInterval(1000.0, 1e4))
    assert math.isfinite(c.decay_rate)


def _robot_strategy():
    return st.builds(
        lambda M, g, l, J1, J2: dict(M=M, g=g, l=l, J1=J1, J2=J2),
        *(_log_uniform(p.lower, p.upper) for p in ROBOT_PARAMETERS))


@settings(max_examples=40, deadline=None)
@given(robot=_robot_strategy(), ratio=_log_uniform(1.001, 1e3), width=_log_uniform(1.0, 100.0))
def test_robots_across_the_ranges_certify_their_closed_form(robot, ratio, width):
    """Over the whole supported box, the closed-form gains of a robot certify finitely."""
    from synth.analysis.certificate import certify_interval
    from synth.analysis.decay import nominal_optimum
    from synth.model.parameters import Robot, StiffnessInterval

    r = Robot(**robot)
    K_min = r.Mgl * ratio
    if not STIFFNESS.lower <= K_min <= STIFFNESS.upper / width:
        return
    iv = StiffnessInterval(K_min, K_min * width)
    gains = nominal_optimum(r, K_min)
    c = certify_interval(r, gains, iv)
    assert math.isfinite(c.decay_rate)


# ---------------------------------------------------------------------------------------------
# The full corpus through every subcommand, and the corners of the supported ranges


COMMANDS = {
    "run": lambda p: ["run", p, "--json", "out/r.json"],
    "analyze": lambda p: ["analyze", p, *GAINS, "--json", "out/a.json"],
    "check": lambda p: ["check", p, *GAINS],
    "simulate": lambda p: ["simulate", p, *GAINS, "--duration", "2", "--out", "out"],
    "report": lambda p: ["report", p, "--out", "out"],
}


@pytest.mark.slow
@pytest.mark.parametrize("name", PROBLEM_FILES)
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_corpus_through_every_command(tmp_path, monkeypatch, command, name):
    codes = {0, 1} if name in ACCEPTED else {2}
    if command == "simulate" and name in ACCEPTED:
        codes = {0}
    path = str(HOSTILE / "problems" / name)
    run_case(Case(name, COMMANDS[command](path), codes=codes, outputs=("out",), timeout=300),
             tmp_path, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize("name", GAINS_FILES)
@pytest.mark.parametrize("command", ["analyze", "check", "simulate"])
def test_gains_corpus_through_every_command(tmp_path, monkeypatch, command, name):
    codes = {0, 1} if name in GAINS_ACCEPTED else {2}
    if name == "other_robot.json" and command != "check":
        codes = {0}  # a warning on stderr, then the work; check refuses another plant
    argv = [command, str(PAPER), "--gains", str(HOSTILE / "gains" / name)]
    if command == "simulate":
        argv += ["--duration", "2", "--out", "out"]
    run_case(Case(name, argv, codes=codes, outputs=("out",), timeout=120), tmp_path,
             monkeypatch)


def _corner_robots() -> list[dict]:
    import itertools

    out = []
    for corner in itertools.product((0, 1), repeat=5):
        out.append({p.name: (p.lower, p.upper)[c] for p, c in zip(ROBOT_PARAMETERS, corner,
                                                                     strict=True)})
    return out


@pytest.mark.slow
@pytest.mark.parametrize("robot", _corner_robots(), ids=lambda r: "-".join(
    "hi" if r[p.name] == p.upper else "lo" for p in ROBOT_PARAMETERS))
@pytest.mark.parametrize("ratio", [1.5, 100.0])
def test_corner_robots_run_analyze_and_simulate(tmp_path, monkeypatch, robot, ratio):
    """At every corner of the supported box the commands end in a documented code, in time."""
    Mgl = robot["M"] * robot["g"] * robot["l"]
    K_min = max(Mgl * ratio, STIFFNESS.lower)
    K_max = min(K_min * 10.0, STIFFNESS.upper)
    if K_min >= STIFFNESS.upper:
        pytest.skip("K_min above the supported stiffness")
    text = ("[robot]\n" + "".join(f"{k} = {v!r}\n" for k, v in robot.items())
            + f"[stiffness]\nK_min = {K_min!r}\nK_max = {K_max!r}\n[foot]\nheel = 0.05\n"
            "toe = 0.15\n")
    path = tmp_path / "corner.toml"
    path.write_text(text, encoding="utf-8")
    o = run_case(Case("run", ["run", str(path), "--json", "r.json", "--quiet"], codes={0, 1},
                      outputs=("r.json",), timeout=300), tmp_path, monkeypatch)
    if o.code == 0:
        rec = json.loads((tmp_path / "r.json").read_text())
        g = rec["gains"]
        gains = ["--f1", repr(g["f1"]), "--f2", repr(g["f2"]), "--k", repr(g["k"])]
        run_case(Case("analyze", ["analyze", str(path), *gains, "--quiet"], codes={0},
                      timeout=300), tmp_path, monkeypatch)
        run_case(Case("simulate", ["simulate", str(path), *gains, "--nonlinear", "--quiet",
                                   "--out", "sim"], codes={0, 2}, outputs=("sim",),
                      timeout=300), tmp_path, monkeypatch)


# ---------------------------------------------------------------------------------------------
# What ships stays inside the supported ranges


@pytest.mark.parametrize("path", sorted((ROOT / "problems").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_problems_are_inside_the_ranges_without_warnings(path):
    from synth.problem import load_problem
    from synth.problem.sanity import unit_warnings

    assert unit_warnings(load_problem(path)) == ()


def test_shipped_studies_load():
    from synth.studies.spec import load_study

    for path in sorted((ROOT / "problems" / "studies").glob("*.toml")):
        assert load_study(path).n_cases > 0


def test_random_robots_of_the_tests_are_inside_the_ranges():
    import random

    from conftest import random_problem

    from synth.problem.sanity import unit_warnings

    rng = random.Random(18)
    for _ in range(500):
        p = random_problem(rng, max_ratio=1000.0)  # constructing it checks every range
        assert unit_warnings(p) == ()
