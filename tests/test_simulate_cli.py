"""``synth simulate``: exit codes, files and the JSON summary."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from synth.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "problems" / "paper_table1.toml")
PAPER_FOOT = str(ROOT / "problems" / "paper_foot.toml")
GAINS = ["--f1", "1458.4923664146488", "--f2", "619.5665559732105", "--k", "0.020371711800873698"]
RUN_KEYS = {"K", "model", "push", "tilt", "settling_time", "overshoot", "peak_zmp_front",
            "peak_zmp_back", "peak_acceleration"}


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text(encoding="utf-8"))


def test_simulate_is_registered_and_documented():
    assert "simulate" in COMMANDS
    out = subprocess.run([sys.executable, "-m", "synth.cli", "simulate", "--help"],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0
    for flag in ("--f1", "--gains", "--push", "--tilt", "--K", "--nonlinear", "--duration",
                 "--out", "--json"):
        assert flag in out.stdout


def test_simulate_with_foot_writes_everything(tmp_path, capsys):
    out = tmp_path / "sim"
    extra = tmp_path / "copy.json"
    code = main(["simulate", PAPER_FOOT, *GAINS, "--nonlinear", "--out", str(out),
                 "--json", str(extra)])
    assert code == 0
    text = capsys.readouterr().out
    assert "largest push" in text and "nonlinear" in text
    for name in ("trajectories.csv", "responses.png", "summary.json"):
        assert (out / name).stat().st_size > 0
    rec = _summary(out)
    assert json.loads(extra.read_text(encoding="utf-8")) == rec
    runs = rec["runs"]
    assert [(r["K"], r["model"]) for r in runs] == [
        (1000.0, "linear"), (1000.0, "nonlinear"), (10000.0, "linear"), (10000.0, "nonlinear")]
    for r in runs:
        assert RUN_KEYS <= set(r)
        assert r["push"] == 0.1 and r["tilt"] == 0.0
        assert r["inside_foot"] is True
    assert runs[0]["settling_time"] == pytest.approx(3.434, abs=2e-3)
    assert rec["max_push"] == pytest.approx(0.0578544, rel=1e-5)
    assert rec["max_push_K"] == 10000.0
    assert rec["max_tilt"] == pytest.approx(0.0184809, rel=1e-5)
    assert rec["max_tilt_K"] == 10000.0
    assert rec["gains"]["f1"] == 1458.4923664146488 and rec["gains_source"] == "command line"
    assert len(rec["foot_limits"]["limits"]) == 4
    with (out / "trajectories.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 * 2001
    assert {r["model"] for r in rows} == {"linear", "nonlinear"}
    assert float(rows[1]["t"]) == pytest.approx(0.005)


def test_simulate_tilt_only_custom_K_without_foot(tmp_path):
    out = tmp_path / "a" / "b"
    assert main(["simulate", PAPER, *GAINS, "--tilt", "0.02", "--K", "2000", "3000",
                 "--duration", "4", "--out", str(out)]) == 0
    rec = _summary(out)
    assert [r["K"] for r in rec["runs"]] == [2000.0, 3000.0]
    assert all(r["tilt"] == 0.02 and r["push"] == 0.0 for r in rec["runs"])
    assert "max_push" not in rec and "foot_limits" not in rec
    assert rec["duration"] == 4.0


def test_simulate_not_settled_is_null(tmp_path):
    out = tmp_path / "short"
    assert main(["simulate", PAPER, *GAINS, "--push", "0.1", "--K", "1000", "--duration", "1",
                 "--out", str(out)]) == 0
    text = (out / "summary.json").read_text(encoding="utf-8")
    assert "Infinity" not in text
    assert _summary(out)["runs"][0]["settling_time"] is None


def test_simulate_reads_a_gains_file(tmp_path):
    gains = tmp_path / "result.json"
    gains.write_text(json.dumps({"gains": {"f1": 1458.4923664146488, "f2": 619.5665559732105,
                                           "k": 0.020371711800873698}}), encoding="utf-8")
    out = tmp_path / "g"
    assert main(["simulate", PAPER, "--gains", str(gains), "--torque", "5", "--K", "3000",
                 "--out", str(out)]) == 0
    rec = _summary(out)
    assert rec["gains"]["k"] == 0.020371711800873698
    assert rec["runs"][0]["torque"] == 5.0 and rec["runs"][0]["push"] == 0.0


def test_simulate_synthesizes_without_gains(tmp_path):
    out = tmp_path / "s"
    assert main(["simulate", PAPER, "--K", "1000", "--duration", "5", "--out", str(out)]) == 0
    rec = _summary(out)
    assert rec["gains_source"] == "synthesized"
    assert rec["certified_decay_rate"] == pytest.approx(3.126414, abs=1e-6)


def _bad_gains(tmp_path: Path, content: str | None) -> str:
    path = tmp_path / "bad.json"
    if content is not None:
        path.write_text(content, encoding="utf-8")
    return str(path)


@pytest.mark.parametrize(("content", "match"), [
    (None, "cannot read --gains file"),
    ("{not json", "not valid JSON"),
    ('{"gains": {"f1": 1.0, "f2": 2.0}}', "has no gains.f1, gains.f2 and gains.k"),
    ('[1, 2, 3]', "has no gains.f1"),
    ('{"gains": {"f1": "a", "f2": 2.0, "k": 0.1}}', "must be a number"),
])
def test_bad_gains_file_is_an_input_error(tmp_path, capsys, content, match):
    path = _bad_gains(tmp_path, content)
    code = main(["simulate", PAPER, "--gains", path, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert match in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize(("args", "match"), [
    (["--f1", "1000"], "give all three gains or none"),
    ([*GAINS, "--gains", "x.json"], "not both"),
    ([*GAINS, "--duration", "0"], "--duration"),
    ([*GAINS, "--K", "0"], "--K values must be positive"),
])
def test_bad_arguments_are_input_errors(tmp_path, capsys, args, match):
    code = main(["simulate", PAPER, *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and match in err
    assert not (tmp_path / "o").exists()


def test_out_that_cannot_be_created_is_refused_before_any_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x", encoding="utf-8")
    for out in (blocker, blocker / "sub"):
        code = main(["simulate", PAPER, "--out", str(out)])   # would synthesize otherwise
        err = capsys.readouterr().err
        assert code == 2 and "--out" in err


def test_missing_problem_and_bad_json_folder(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "none.toml"), *GAINS,
                 "--out", str(tmp_path / "o")]) == 2
    assert "cannot read problem file" in capsys.readouterr().err
    assert main(["simulate", PAPER, *GAINS, "--out", str(tmp_path / "o"),
                 "--json", str(tmp_path / "no" / "x.json")]) == 2
    assert "--json" in capsys.readouterr().err


def test_argparse_rejects_non_numbers(tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", PAPER, "--push", "fast", "--out", str(tmp_path)])
    assert exc.value.code == 2


@pytest.mark.parametrize(("foot", "match"), [
    ("heel = -0.05\ntoe = 0.15", r"heel must be a distance in \[0.001, 5\] m"),
    ("heel = 0.05", "missing key 'toe' in \\[foot\\]"),
    ("heel = 0.05\ntoe = 0.15\nwidth = 0.1", "unknown key 'width' in \\[foot\\]"),
])
def test_bad_foot_table_is_an_input_error(tmp_path, capsys, foot, match):
    text = Path(PAPER).read_text(encoding="utf-8") + f"\n[foot]\n{foot}\n"
    problem = tmp_path / "foot.toml"
    problem.write_text(text, encoding="utf-8")
    code = main(["simulate", str(problem), *GAINS, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    import re

    assert re.search(match, err)


SAMPLED = str(ROOT / "problems" / "paper_sampled_5ms.toml")
S5 = ["--f1", "1433.6722827585988", "--f2", "605.6447693059298", "--k", "0.020723527156118714"]


def test_simulate_runs_the_sampled_loop_with_its_hold(tmp_path, capsys):
    """[implementation]: the sampled loop is simulated (not refused, not the continuous one);
    the hold shows in the command column as a staircase; the title and summary say what the
    run holds over."""
    out = tmp_path / "s"
    assert main(["simulate", SAMPLED, *S5, "--K", "1000", "--duration", "2", "--nonlinear",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "loop simulated: sampled T = 5 ms, delay = 5 ms, zoh" in text
    rec = _summary(out)
    assert rec["implementation"] == {"period": 0.005, "delay": 0.005, "hold": "zoh"}
    assert rec["holds_over"] == "sampled T = 5 ms, delay = 5 ms, zoh"
    assert rec["loop"] == "compliant-sole"
    for run in rec["runs"]:
        assert run["period"] == 0.005 and run["delay"] == 0.005 and run["stable"] is True
        assert run["decay_rate"] > 2.7497
    with (out / "trajectories.csv").open(encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r["model"] == "linear"]
    assert len(rows) == 2001   # 2001 samples, at least four per 5 ms period
    t = [float(r["t"]) for r in rows]
    u = [float(r["command"]) for r in rows]
    period = [int(x / 0.005 + 1e-9) for x in t]
    assert all(v == 0.0 for v, k in zip(u, period, strict=True) if k == 0)   # u_{-1} = 0
    held = {}
    for v, k in zip(u, period, strict=True):   # one value per period: a staircase
        assert held.setdefault(k, v) == v
    assert len(set(held.values())) > 390


def test_simulate_runs_both_ends_of_a_lag_interval_and_flags_unstable_runs(tmp_path, capsys):
    """[actuator] given as an interval: every K is run at both ends (the table has a ta
    column); the sampled design is unstable with 30 ms at K = 10000, which the table flags, and
    a ZMP off the sole is flagged too (a nominal K keeps the foot limits quick)."""
    problem = tmp_path / "lag.toml"
    base = Path(SAMPLED).read_text(encoding="utf-8").replace("K_min = 1000.0", "K_min = 10000.0")
    problem.write_text(base + "\n[actuator]\ntime_constant = [0.01, 0.03]\n"
                       + "\n[foot]\nheel = 0.05\ntoe = 0.15\n", encoding="utf-8")
    out = tmp_path / "l"
    assert main(["simulate", str(problem), *S5, "--duration", "3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "actuator lag at both ends of [10, 30] ms" in text and "ta [ms]" in text
    rec = _summary(out)
    assert [(r["K"], r["ta"]) for r in rec["runs"]] == [(10000.0, 0.01), (10000.0, 0.03)]
    assert [r["stable"] for r in rec["runs"]] == [True, False]
    assert rec["runs"][1]["inside_foot"] is False
    assert rec["lags"] == {"ta": [0.01, 0.03]}
    assert "UNSTABLE" in text and "ZMP OFF THE SOLE" in text
    assert rec["max_push"] == 0.0   # unstable somewhere: nothing is kept on the sole


def test_simulate_K_is_repeatable_and_K_below_Mgl_is_refused(tmp_path, capsys):
    out = tmp_path / "k"
    assert main(["simulate", PAPER, *GAINS, "--K", "1000", "--K", "5000", "--duration", "1",
                 "--out", str(out)]) == 0
    assert [r["K"] for r in _summary(out)["runs"]] == [1000.0, 5000.0]
    capsys.readouterr()
    code = main(["simulate", PAPER, *GAINS, "--K", "200", "--out", str(tmp_path / "low")])
    err = capsys.readouterr().err
    assert code == 2 and "not above Mgl = 490" in err
