"""Studies that vary the lag time constants ``ta`` (actuator) and ``ts`` (sensor low-pass)
(issue 15, item 4): case generation, validation, the runner's rows against the entry points,
the base problem's lags, resume, summary, figures and re-certification."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import synth
from synth.cli import main
from synth.errors import ParameterError, ProblemFileError
from synth.problem import load_problem
from synth.problem.lags import Lag
from synth.studies.figures import figure_data
from synth.studies.results import FINGERPRINT_KEY, read_metadata, read_results
from synth.studies.runner import run_study
from synth.studies.spec import (
    PARAMETERS,
    case_inputs,
    case_problem,
    load_study,
    study_from_dict,
)
from synth.studies.summary import summarize_dir
from synth.studies.verify import recertify

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
PAPER = str(PROBLEMS / "paper_table1.toml")
LAG_INTERVAL = str(PROBLEMS / "paper_actuator_lag.toml")
GAINS = {"f1": 1458.4923666407617, "f2": 619.5665561197425, "k": 0.020371711791149338}


def _study(**parts: object) -> dict:
    return {"name": "lags", "base": PAPER, **parts}


def _evaluate(**parts: object) -> dict:
    return _study(mode="evaluate", gains=GAINS, **parts)


# ---------------------------------------------------------------- cases


def test_ta_and_ts_are_study_parameters_in_seconds() -> None:
    assert {"ta", "ts", "period", "delay"} <= set(PARAMETERS)
    spec = study_from_dict(_study(grid={"ta": [0.01, 0.02], "ts": {"start": 0.002,
                                                                  "stop": 0.004, "num": 2}}))
    assert [(c.ta, c.ts) for c in spec.cases] == [(0.01, 0.002), (0.01, 0.004), (0.02, 0.002),
                                                  (0.02, 0.004)]
    assert spec.cases[0].as_tuple()[-2:] == (0.01, 0.002)
    p = case_problem(spec.base, spec.cases[1].as_tuple())
    assert p.actuator == Lag(0.01, table="actuator") and p.sensor == Lag(0.004, table="sensor")
    assert p.loop.order == 6 and p.implementation is None


def test_a_case_without_lags_keeps_the_older_tuple_form() -> None:
    plain = study_from_dict(_study(grid={"M": [50.0]}))
    c = plain.cases[0]
    assert math.isnan(c.ta) and math.isnan(c.ts)
    old = c.as_tuple()[:10]  # (index, ..., period, delay): a tuple from before lags varied
    assert case_inputs(old)[:10] == old and all(math.isnan(x) for x in case_inputs(old)[10:])
    assert case_problem(plain.base, old) == case_problem(plain.base, c.as_tuple())
    with pytest.raises(ParameterError, match="got 9 values"):
        case_inputs(old[:9])


def test_the_base_problems_lag_is_kept_when_the_study_does_not_vary_it() -> None:
    # one time constant: each case carries it (and its row shows it)
    fixed = study_from_dict(_study(actuator={"time_constant": 0.02}, grid={"M": [48.0, 52.0]}))
    assert fixed.base.actuator == Lag(0.02, table="actuator")
    assert [c.ta for c in fixed.cases] == [0.02, 0.02] and math.isnan(fixed.cases[0].ts)
    for c in fixed.cases:
        p = case_problem(fixed.base, c.as_tuple())
        assert p.actuator == fixed.base.actuator and p.robot.M == c.M and p.loop.order == 5
    # a study value replaces it
    varied = study_from_dict(_study(actuator={"time_constant": 0.02}, grid={"ta": [0.01]}))
    assert case_problem(varied.base, varied.cases[0].as_tuple()).actuator.time_constant_min == 0.01
    # an interval: the case keeps it whole (NaN in the case), and the study may not vary it
    interval = study_from_dict(_study(base=LAG_INTERVAL, grid={"M": [50.0], "ts": [0.005]}))
    c = interval.cases[0]
    assert math.isnan(c.ta) and c.ts == 0.005
    p = case_problem(interval.base, c.as_tuple())
    assert p.actuator == load_problem(LAG_INTERVAL).actuator and p.lag_ranges == {
        "ta": (0.01, 0.03)}
    assert p.sensor == Lag(0.005, table="sensor")
    with pytest.raises(ProblemFileError, match=r"varies ta, which the base problem's \[actuator\]"):
        study_from_dict(_study(base=LAG_INTERVAL, grid={"ta": [0.01, 0.02]}))


def test_the_fingerprint_sees_the_time_constants() -> None:
    a = study_from_dict(_evaluate(grid={"ts": [0.01]}))
    b = study_from_dict(_evaluate(grid={"ts": [0.02]}))
    c = study_from_dict(_evaluate(sensor={"time_constant": 0.01}, grid={"M": [50.0]}))
    none = study_from_dict(_evaluate(grid={"M": [50.0]}))
    assert len({a.fingerprint(), b.fingerprint(), c.fingerprint(), none.fingerprint()}) == 4
    assert a.fingerprint() == study_from_dict(_evaluate(grid={"ts": [0.01]})).fingerprint()


# ---------------------------------------------------------------- bad values

BAD = [
    ("zero", {"grid": {"ta": [0.0, 0.01]}}, ParameterError, "ta = 0.0 is not positive"),
    ("negative", {"grid": {"ts": [-0.01]}}, ParameterError, "not positive"),
    ("ms as s", {"grid": {"ta": [20.0]}}, ParameterError, "did you mean 0.02 s (20 ms)?"),
    ("ms range", {"grid": {"ts": {"start": 5.0, "stop": 40.0, "num": 3}}}, ParameterError,
     "did you mean 0.005 s (5 ms)?"),
    ("no lag", {"grid": {"ta": [1e-9]}}, ParameterError, "which is no lag"),
    ("mc ms", {"monte_carlo": {"samples": 5, "seed": 1, "ta": {
        "distribution": "uniform", "low": 10.0, "high": 30.0}}}, ParameterError,
     "did you mean 0.01 s (10 ms)?"),
    ("mc mean ms", {"monte_carlo": {"samples": 5, "seed": 1, "ts": {
        "distribution": "normal", "mean": 20.0, "std": 1.0}}}, ParameterError,
     "mean = 20.0 s is longer than 1 s"),
    ("mc negative draws", {"monte_carlo": {"samples": 50, "seed": 1, "ta": {
        "distribution": "normal", "mean": 0.01, "std": 0.01}}}, ParameterError,
     "not a valid time constant in [1e-06, 1] s"),
]


@pytest.mark.parametrize(("data", "exc", "text"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_time_constants_are_refused_in_one_line(data: dict, exc: type, text: str) -> None:
    with pytest.raises(exc) as info:
        study_from_dict(_study(**data))
    assert text in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize(("line", "text"), [
    ("ta = [0.01, 20.0]", "did you mean 0.02 s (20 ms)?"),
    ("ts = 0.0", "not positive"),
])
def test_cli_refuses_a_bad_time_constant_with_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str, text: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(f'base = "{PAPER}"\n[grid]\n{line}\n', encoding="utf-8")
    out = tmp_path / "out"
    assert main(["study", str(f), "--out", str(out), "--workers", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert text in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


# ---------------------------------------------------------------- running


def test_a_grid_over_ta_matches_the_entry_points(tmp_path: Path) -> None:
    """Three actuator lags on the paper's robot: each row's gains and certified rate are those
    of synth.synthesize / synth.analyze on the problem built directly, and the rate falls as
    the lag grows."""
    tas = [0.005, 0.015, 0.03]
    spec = study_from_dict(_study(grid={"ta": tas}))
    run = run_study(spec, tmp_path / "out", workers=0)
    assert run.complete
    rows = read_results(tmp_path / "out").to_pylist()
    assert [r["status"] for r in rows] == ["certified"] * 3
    assert [r["ta"] for r in rows] == tas and all(math.isnan(r["ts"]) for r in rows)
    rates = [r["certified_decay_rate"] for r in rows]
    assert rates[0] > rates[1] > rates[2] > 0.0
    assert rates[0] < 3.13  # the lag costs rate: 3.126 1/s without it
    for r, ta in zip(rows, tas, strict=True):
        problem = replace(synth.Problem.paper(), actuator=Lag(ta, table="actuator"))
        gains = synth.Gains(r["f1"], r["f2"], r["k"])
        again = synth.analyze(problem, gains, regions=False)
        assert again.certificate.decay_rate == pytest.approx(r["certified_decay_rate"],
                                                             rel=1e-12, abs=0.0)
        assert again.certificate.loop.order == 5
        assert r["upper_bound"] == pytest.approx(1.0 / (5 * ta), rel=1e-15)  # roots sum -1/ta
    direct = synth.synthesize(replace(synth.Problem.paper(),
                                      actuator=Lag(0.015, table="actuator")))
    assert direct.analysis.certificate.decay_rate == pytest.approx(rates[1], rel=1e-9, abs=0.0)
    report = recertify(read_results(tmp_path / "out"))
    assert report.ok and report.checked == 3
    # summary and figures: w(K_min) bounds the paper's loop only, never a lagged one
    meta = read_metadata(tmp_path / "out")
    assert meta["varied"] == ["ta"] and meta["lags"] == {}
    data = figure_data(read_results(tmp_path / "out"), meta)
    assert np.all(np.isnan(data.bound)) and np.array_equal(data.params["ta"], tas)
    s = summarize_dir(tmp_path / "out")
    assert s.count("certified") == 3 and s.ratio is None
    assert s.decay is not None and s.decay.maximum == rates[0]


def test_a_study_varying_ts_in_both_modes(tmp_path: Path) -> None:
    tss = [0.002, 0.01, 0.02]
    spec = study_from_dict(_evaluate(grid={"ts": tss}))
    run_study(spec, tmp_path / "eval", workers=0)
    rows = read_results(tmp_path / "eval").to_pylist()
    rates = [r["certified_decay_rate"] for r in rows]
    assert [r["status"] for r in rows] == ["certified"] * 3 and rates[0] > rates[1] > rates[2]
    for r, ts in zip(rows, tss, strict=True):
        problem = replace(synth.Problem.paper(), sensor=Lag(ts, table="sensor"))
        again = synth.analyze(problem, synth.Gains(**GAINS), regions=False)
        assert again.certificate.decay_rate == pytest.approx(r["certified_decay_rate"],
                                                             rel=1e-12, abs=0.0)
        assert math.isnan(r["upper_bound"])  # no bound is proven with a sensor low-pass
    assert recertify(read_results(tmp_path / "eval")).ok
    # synthesize: a redesign for the filtered loop beats the paper's gains on it
    one = study_from_dict(_study(grid={"ts": [0.01]}))
    run_study(one, tmp_path / "synth", workers=0)
    (row,) = read_results(tmp_path / "synth").to_pylist()
    assert row["status"] == "certified" and row["ts"] == 0.01
    assert row["certified_decay_rate"] > rates[1]
    assert recertify(read_results(tmp_path / "synth")).ok


def test_a_base_lag_interval_reaches_every_row(tmp_path: Path) -> None:
    spec = study_from_dict(_evaluate(base=LAG_INTERVAL, grid={"M": [48.0, 52.0]}))
    run_study(spec, tmp_path / "out", workers=0)
    table = read_results(tmp_path / "out")
    meta = read_metadata(tmp_path / "out")
    assert meta["lags"] == {"ta": [0.01, 0.03]}
    for r, c in zip(table.to_pylist(), spec.cases, strict=True):
        assert math.isnan(r["ta"]) and r["status"] == "certified"
        again = synth.analyze(case_problem(spec.base, c.as_tuple()), synth.Gains(**GAINS),
                              regions=False)
        assert again.certificate.decay_rate == r["certified_decay_rate"]
    assert np.all(np.isnan(figure_data(table, meta).bound))
    assert summarize_dir(tmp_path / "out").ratio is None


def test_resume_refuses_other_time_constants_and_accepts_older_parts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    f = tmp_path / "s.toml"
    gains = "".join(f"{k} = {v!r}\n" for k, v in GAINS.items())
    f.write_text(f'name = "s"\nmode = "evaluate"\nbase = "{PAPER}"\n[gains]\n{gains}'
                 "[grid]\nts = [0.01]\n", encoding="utf-8")
    assert main(["study", str(f), "--out", str(out), "--workers", "0", "--no-progress"]) == 0
    f.write_text(f.read_text(encoding="utf-8").replace("ts = [0.01]", "ts = [0.02]"),
                 encoding="utf-8")
    assert main(["study", str(f), "--out", str(out), "--workers", "0", "--no-progress"]) == 2
    assert "holds results of a different study" in capsys.readouterr().err
    # a folder written before ta and ts were columns (no lags) still resumes
    plain = _load_text(tmp_path, f'name = "p"\nmode = "evaluate"\nbase = "{PAPER}"\n'
                                      f"[gains]\n{gains}[grid]\nM = [48.0, 50.0]\n")
    old = tmp_path / "old"
    run_study(plain, old, workers=0)
    final = old / "results.parquet"
    table = pq.read_table(final)
    fp = table.schema.metadata[FINGERPRINT_KEY]
    older = table.drop_columns(["ta", "ts"]).replace_schema_metadata({FINGERPRINT_KEY: fp})
    part = old / "parts" / "part-000000000-0ld.parquet"
    pq.write_table(older, part)
    final.unlink()
    again = run_study(plain, old, workers=0, on_notice=lambda note: pytest.fail(note))
    assert again.n_skipped == 2 and again.n_run == 0 and again.complete
    assert all(math.isnan(x) for x in read_results(old).column("ta").to_numpy(
        zero_copy_only=False))


def _load_text(folder: Path, text: str):
    f = folder / "study.toml"
    f.write_text(text, encoding="utf-8")
    return load_study(f)


def test_shipped_lag_study_loads() -> None:
    spec = load_study(PROBLEMS / "studies" / "paper_lag_tradeoff.toml")
    assert spec.varied == ("ta",) and spec.mode == "synthesize"
    assert [c.ta for c in spec.cases] == [0.005, 0.01, 0.015, 0.02, 0.025, 0.03, 0.035, 0.04]
