"""Batch studies: study files, case generation, runners (inline, local pool, Dask), resume,
failure recording, summaries and figures."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from synth.cli import main
from synth.errors import ExecutionError, ParameterError, ProblemFileError
from synth.studies.results import SCHEMA, ResultStore, read_metadata, read_results
from synth.studies.runner import make_tasks, run_chunk, run_study
from synth.studies.spec import load_study, study_from_dict
from synth.studies.summary import format_summary, study_report_section, summarize_dir
from synth.studies.verify import recertify

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "problems" / "paper_table1.toml")
STUDIES = ROOT / "problems" / "studies"
VOLATILE = ("wall_time", "cpu_time", "worker")
GAINS = {"f1": 1458.4923666407617, "f2": 619.5665561197425, "k": 0.020371711791149338}


def _study(**parts: object) -> dict:
    return {"name": "t", "base": PAPER, **parts}


def _rows(out: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in VOLATILE}
            for r in read_results(out).to_pylist()]


def _same(a: list[dict], b: list[dict]) -> bool:
    """Rows equal, NaN == NaN."""
    def norm(rows: list[dict]) -> list[dict]:
        return [{k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
                 for k, v in r.items()} for r in rows]
    return norm(a) == norm(b)


# ---------------------------------------------------------------- case generation


def test_grid_counts_order_and_centre_width() -> None:
    spec = study_from_dict(_study(grid={
        "M": [45.0, 50.0, 55.0],
        "K_centre": 5500.0,
        "K_width": {"start": 0.0, "stop": 9000.0, "num": 4},
    }))
    assert spec.n_cases == 3 * 1 * 4
    assert spec.varied == ("M", "K_centre", "K_width")
    assert [c.index for c in spec.cases] == list(range(12))
    # product order: the last axis varies fastest
    assert [c.M for c in spec.cases[:5]] == [45.0] * 4 + [50.0]
    widths = [c.K_max - c.K_min for c in spec.cases[:4]]
    assert widths == [0.0, 3000.0, 6000.0, 9000.0]
    last = spec.cases[-1]
    assert (last.K_min, last.K_max) == (1000.0, 10000.0)
    assert all(c.J1 == 50.0 and c.g == 9.8 for c in spec.cases)


def test_grid_step_and_log_ranges() -> None:
    spec = study_from_dict(_study(grid={
        "K_max": {"start": 2000.0, "stop": 4000.0, "step": 500.0},
        "l": {"start": 0.5, "stop": 2.0, "num": 3, "spacing": "log"},
    }))
    assert spec.n_cases == 5 * 3
    assert sorted({c.K_max for c in spec.cases}) == [2000.0, 2500.0, 3000.0, 3500.0, 4000.0]
    ls = sorted({c.l for c in spec.cases})
    assert ls[0] == 0.5 and ls[-1] == 2.0 and ls[1] == pytest.approx(1.0)


def test_monte_carlo_counts_seed_and_truncation() -> None:
    mc = {"samples": 300, "seed": 7,
          "M": {"distribution": "normal", "mean": 50.0, "std": 10.0, "low": 40.0, "high": 60.0},
          "l": {"distribution": "uniform", "low": 0.9, "high": 1.1},
          "J2": {"distribution": "lognormal", "median": 0.3, "sigma": 0.2}}
    a = study_from_dict(_study(monte_carlo=mc))
    b = study_from_dict(_study(monte_carlo=mc))
    c = study_from_dict(_study(monte_carlo={**mc, "seed": 8}))
    assert a.n_cases == 300 and a.method == "monte_carlo"
    assert a.cases == b.cases and a.fingerprint() == b.fingerprint()
    assert a.cases != c.cases and a.fingerprint() != c.fingerprint()
    assert all(40.0 <= x.M <= 60.0 and 0.9 <= x.l <= 1.1 and x.J2 > 0 for x in a.cases)
    assert len({x.M for x in a.cases}) == 300
    # each parameter has its own stream: dropping one does not change the others
    d = study_from_dict(_study(monte_carlo={k: v for k, v in mc.items() if k != "J2"}))
    assert [x.M for x in d.cases] == [x.M for x in a.cases]


def test_shipped_study_files_load() -> None:
    files = sorted(STUDIES.glob("*.toml"))
    specs = {f.stem: load_study(f) for f in files}
    assert {"paper_width_tradeoff", "fleet_monte_carlo", "fleet_fixed_gains"} <= set(specs)
    trade = specs["paper_width_tradeoff"]
    assert trade.mode == "synthesize" and "K_width" in trade.varied
    assert trade.cases[-1].K_min == 1000.0 and trade.cases[-1].K_max == 10000.0
    fleet, fixed = specs["fleet_monte_carlo"], specs["fleet_fixed_gains"]
    assert fleet.n_cases == 1000 and fleet.mode == "synthesize"
    assert fixed.mode == "evaluate" and fixed.gains is not None
    assert [c.as_tuple() for c in fixed.cases] == [c.as_tuple() for c in fleet.cases]


# ---------------------------------------------------------------- bad study files

BAD = [
    ("unknown parameter", _study(grid={"mass": [1.0]}), ProblemFileError, "unknown parameter"),
    ("unknown mc parameter", _study(monte_carlo={
        "samples": 3, "seed": 1, "Kmin": {"distribution": "uniform", "low": 1, "high": 2}}),
     ProblemFileError, "unknown parameter 'Kmin'"),
    ("empty list", _study(grid={"M": []}), ProblemFileError, "empty"),
    ("empty num", _study(grid={"M": {"start": 40.0, "stop": 60.0, "num": 0}}),
     ProblemFileError, "empty range"),
    ("empty step range", _study(grid={"M": {"start": 60.0, "stop": 40.0, "step": 5.0}}),
     ProblemFileError, "empty range"),
    ("degenerate range", _study(grid={"M": {"start": 50.0, "stop": 50.0, "num": 3}}),
     ProblemFileError, "empty range"),
    ("empty uniform", _study(monte_carlo={
        "samples": 3, "seed": 1, "M": {"distribution": "uniform", "low": 5.0, "high": 5.0}}),
     ProblemFileError, "empty range"),
    ("negative value", _study(grid={"M": [50.0, -1.0]}), ParameterError, "not positive"),
    ("negative range", _study(grid={"J2": {"start": -0.1, "stop": 0.3, "num": 3}}),
     ParameterError, "not positive"),
    ("negative width", _study(grid={"K_width": [-10.0]}), ParameterError, "negative"),
    ("negative truncation", _study(monte_carlo={
        "samples": 3, "seed": 1,
        "l": {"distribution": "normal", "mean": 1.0, "std": 0.1, "low": -1.0}}),
     ParameterError, "cannot be negative"),
    ("negative draws", _study(monte_carlo={
        "samples": 200, "seed": 1, "J2": {"distribution": "normal", "mean": 0.3, "std": 0.3}}),
     ParameterError, "Truncate"),
    ("unknown distribution", _study(monte_carlo={
        "samples": 3, "seed": 1, "M": {"distribution": "gaussian", "mean": 1.0}}),
     ProblemFileError, "unknown distribution 'gaussian'"),
    ("missing distribution key", _study(monte_carlo={
        "samples": 3, "seed": 1, "M": {"distribution": "normal", "mean": 50.0}}),
     ProblemFileError, "needs 'std'"),
    ("no seed", _study(monte_carlo={
        "samples": 3, "M": {"distribution": "uniform", "low": 1.0, "high": 2.0}}),
     ProblemFileError, "seed"),
    ("grid and mc", _study(grid={"M": [50.0]}, monte_carlo={"samples": 1, "seed": 1}),
     ProblemFileError, "exactly one"),
    ("nothing varied", _study(grid={}), ProblemFileError, "varies no parameter"),
    ("centre and ends", _study(grid={"K_min": [1000.0], "K_width": [10.0]}),
     ProblemFileError, "not both"),
    ("evaluate without gains", _study(mode="evaluate", grid={"M": [50.0]}),
     ProblemFileError, "[gains]"),
    ("gains in synthesize", _study(gains=GAINS, grid={"M": [50.0]}),
     ProblemFileError, "only used with mode"),
    ("unknown mode", _study(mode="optimise", grid={"M": [50.0]}), ProblemFileError, "mode"),
    ("unknown top key", _study(sweep={"M": [1.0]}), ProblemFileError, "unknown key"),
    ("missing base", {"name": "t", "base": "/nonexistent/p.toml", "grid": {"M": [50.0]}},
     ProblemFileError, "cannot read base problem"),
    ("no base at all", {"name": "t", "grid": {"M": [50.0]}}, ProblemFileError, "no base"),
    ("bad inline key", _study(robot={"mass": 3.0}, grid={"M": [50.0]}),
     ProblemFileError, "unknown key 'mass'"),
]


@pytest.mark.parametrize(("data", "exc", "text"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_study_files_are_refused(data: dict, exc: type, text: str) -> None:
    with pytest.raises(exc, match=None) as info:
        study_from_dict(data)
    assert text in str(info.value)


def test_cli_bad_study_exits_2_before_any_work(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(f'base = "{PAPER}"\n[grid]\nM = [50.0, -3.0]\n', encoding="utf-8")
    out = tmp_path / "out"
    assert main(["study", str(bad), "--out", str(out)]) == 2
    assert "not positive" in capsys.readouterr().err
    assert not out.exists()
    bad.write_text('base = "nope.toml"\n[grid]\nM = [50.0]\n', encoding="utf-8")
    assert main(["study", str(bad), "--out", str(out)]) == 2
    assert "nope.toml" in capsys.readouterr().err
    assert not out.exists()


def test_relative_base_resolves_against_study_file(tmp_path: Path) -> None:
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "robot.toml").write_text(Path(PAPER).read_text(encoding="utf-8"),
                                               encoding="utf-8")
    f = tmp_path / "s.toml"
    f.write_text('base = "p/robot.toml"\n[stiffness]\nK_max = 5000.0\n[grid]\nM = [40.0]\n',
                 encoding="utf-8")
    spec = load_study(f)
    assert spec.cases[0].K_max == 5000.0 and spec.cases[0].M == 40.0


# ---------------------------------------------------------------- running


def _small_synth() -> dict:
    return _study(grid={"K_centre": 4000.0,
                        "K_width": {"start": 0.0, "stop": 5000.0, "num": 6}})


def test_local_pool_and_dask_give_identical_rows(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = study_from_dict(_small_synth())
    inline = run_study(spec, tmp_path / "inline", workers=0, chunk_size=2)
    local = run_study(spec, tmp_path / "local", workers=2, chunk_size=2)
    assert inline.complete and local.complete and local.executor == "local:2"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        dask = run_study(spec, tmp_path / "dask", scheduler=cluster.scheduler_address,
                         chunk_size=2)
    assert dask.complete and dask.executor.startswith("dask:") and dask.n_tasks == 3
    rows = _rows(tmp_path / "local")
    assert len(rows) == 6 and [r["case"] for r in rows] == list(range(6))
    assert all(r["status"] == "certified" for r in rows)
    assert _same(rows, _rows(tmp_path / "dask"))
    assert _same(rows, _rows(tmp_path / "inline"))
    assert recertify(read_results(tmp_path / "dask")).ok


def test_failed_cases_are_recorded_and_the_study_goes_on(tmp_path: Path) -> None:
    spec = study_from_dict(_study(bounds={"f1_max": 1500.0},
                                  solver={"max_iter": 100, "starts": 1},
                                  grid={"K_min": [300.0, 600.0, 1000.0, 20000.0]}))
    run = run_study(spec, tmp_path / "o", workers=0)
    assert run.complete
    rows = read_results(tmp_path / "o").to_pylist()
    status = [r["status"] for r in rows]
    assert status == ["infeasible", "failed", "certified", "invalid"]
    assert "Mgl" in rows[0]["error"] and "490" in rows[0]["error"]
    assert "no stabilising gains exist" in rows[1]["error"] and math.isnan(rows[1]["f1"])
    assert math.isfinite(rows[1]["upper_bound"])
    assert rows[2]["certified_decay_rate"] > 3.0 and rows[2]["error"] == ""
    assert "K_min <= K_max" in rows[3]["error"]
    s = summarize_dir(tmp_path / "o")
    assert dict(s.counts) == {"certified": 1, "failed": 1, "infeasible": 1, "invalid": 1}


def test_chunk_worker_catches_everything() -> None:
    spec = study_from_dict(_study(mode="evaluate", gains=GAINS, grid={"M": [50.0, 80.0]}))
    (task,) = make_tasks(spec, chunk_size=10)
    rows = run_chunk(task)
    assert [r["status"] for r in rows] == ["certified", "unstable"]
    assert rows[1]["certified_decay_rate"] <= 0.0


def _wait_for_parts(out: Path, n: int, proc: subprocess.Popen, timeout: float) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if len(list((out / "parts").glob("part-*.parquet"))) >= n:
            return
        if proc.poll() is not None:
            pytest.fail(f"the study ended before it could be killed (rc {proc.returncode})")
        time.sleep(0.05)
    pytest.fail("no parts appeared in time")


def test_resume_after_kill_loses_and_duplicates_nothing(tmp_path: Path) -> None:
    study = tmp_path / "s.toml"
    study.write_text(
        f'name = "resume"\nbase = "{PAPER}"\n[grid]\nK_centre = 6000.0\n'
        'K_width = { start = 0.0, stop = 8000.0, num = 40 }\n', encoding="utf-8")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "synth.cli", "study", str(study), "--out", str(out),
           "--workers", "1", "--chunk-size", "2", "--no-progress", "--no-figures"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        _wait_for_parts(out, 3, proc, timeout=60)
        os.killpg(proc.pid, signal.SIGKILL)  # kill -9 the runner and its workers
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    # Everything left behind is readable, and nothing is complete yet.
    parts = sorted((out / "parts").glob("part-*.parquet"))
    before = {r["case"]: r for r in read_results(out).to_pylist()}
    assert 0 < len(before) < 40 and not (out / "results.parquet").exists()
    for p in parts:
        pq.read_table(p)
    # Simulate a writer interrupted mid-file too: a stray temporary and a truncated part.
    (out / "parts" / ".part-x.parquet.dead.tmp").write_bytes(b"PAR1 half")
    victim = parts[0]
    lost = set(pq.read_table(victim).column("case").to_pylist())
    victim.write_bytes(victim.read_bytes()[:100])
    spec = load_study(study)
    run = run_study(spec, out, workers=0)
    assert run.complete and run.n_skipped == len(before) - len(lost)
    rows = read_results(out).to_pylist()
    cases = [r["case"] for r in rows]
    assert cases == list(range(40))  # none lost, none duplicated
    for r in rows:  # rows that survived the kill are kept as they were
        if r["case"] in before and r["case"] not in lost:
            assert r["wall_time"] == before[r["case"]]["wall_time"]
    assert all(r["status"] == "certified" for r in rows)
    assert not list((out / "parts").glob("*.tmp"))
    # A further re-run has nothing to do.
    again = run_study(spec, out, workers=0)
    assert again.n_run == 0 and again.n_skipped == 40 and again.complete


def test_sigterm_stops_cleanly_with_a_readable_file(tmp_path: Path) -> None:
    study = tmp_path / "s.toml"
    study.write_text(
        f'name = "term"\nbase = "{PAPER}"\n[grid]\nK_centre = 6000.0\n'
        'K_width = { start = 0.0, stop = 8000.0, num = 60 }\n', encoding="utf-8")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "synth.cli", "study", str(study), "--out", str(out),
           "--workers", "1", "--chunk-size", "2", "--no-progress", "--no-figures"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        _wait_for_parts(out, 2, proc, timeout=60)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Run the same command again to resume" in err
    n = read_results(out).num_rows
    assert 0 < n < 60 and f"{n} of 60 cases are saved" in err


def test_results_dir_of_another_study_is_refused(tmp_path: Path) -> None:
    a = study_from_dict(_study(mode="evaluate", gains=GAINS, grid={"M": [50.0]}))
    b = study_from_dict(_study(mode="evaluate", gains=GAINS, grid={"M": [51.0]}))
    run_study(a, tmp_path, workers=0)
    with pytest.raises(ProblemFileError, match="different study"):
        run_study(b, tmp_path, workers=0)
    meta = read_metadata(tmp_path)
    assert meta["fingerprint"] == a.fingerprint() and meta["n_cases"] == 1


def test_store_lock_and_duplicate_guard(tmp_path: Path) -> None:
    meta = {"fingerprint": "x", "n_cases": 2, "name": "t"}
    row = dict.fromkeys(SCHEMA.names, 0.0) | {"case": 0, "status": "certified", "binding": "",
                                               "solver_status": "", "error": "", "worker": "",
                                               "goals_hold": None, "goals_failed": ""}
    with ResultStore(tmp_path, meta) as store:
        with pytest.raises(ExecutionError, match="locked by another synth study"):
            ResultStore(tmp_path, meta).open()
        store.write([row])
        with pytest.raises(ExecutionError, match=r"duplicate rows for cases \[0\]"):
            store.write([row])
        with pytest.raises(ExecutionError, match=r"duplicate rows for cases \[1\]"):
            store.write([row | {"case": 1}, row | {"case": 1}])
        assert not store.finalize()
    with ResultStore(tmp_path, meta) as store:
        assert store.done == frozenset({0})


# ---------------------------------------------------------------- CLI, summary, figures


def test_cli_evaluate_study_summary_figures_and_report(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "fleet.toml"
    f.write_text(
        f'name = "fleet"\nmode = "evaluate"\nbase = "{PAPER}"\n'
        f'[gains]\nf1 = {GAINS["f1"]!r}\nf2 = {GAINS["f2"]!r}\nk = {GAINS["k"]!r}\n'
        '[monte_carlo]\nsamples = 60\nseed = 3\n'
        'M = { distribution = "uniform", low = 40.0, high = 75.0 }\n'
        'K_width = { distribution = "uniform", low = 1000.0, high = 9000.0 }\n',
        encoding="utf-8")
    out = tmp_path / "out"
    assert main(["study", str(f), "--out", str(out), "--workers", "0", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "certified" in text and "certified decay rate" in text and "cases/s" in text
    figs = {p.name for p in (out / "figures").glob("*.png")}
    assert figs == {"decay_histogram.png", "decay_vs_M.png", "decay_vs_K_width.png",
                    "tradeoff_width.png"}
    assert (out / "summary.md").exists() and (out / "summary.json").exists()
    table = read_results(out)
    assert table.num_rows == 60
    assert set(table.column("status").to_pylist()) <= {"certified", "unstable", "infeasible"}
    report = recertify(table)
    assert report.ok and report.checked == 60 - table.column("status").to_pylist().count(
        "infeasible")
    md, html, paths = study_report_section(out, relative_to=tmp_path)
    assert md.startswith("## Study: fleet") and "| certified |" in md
    assert "<table>" in html and "<img" in html
    assert len(paths) == 4 and all(p.exists() for p in paths)
    assert "out/figures/decay_histogram.png" in md
    bare, _, same = study_report_section(out, embed=False, heading=False)
    assert "![" not in bare and not bare.startswith("#") and same == paths
    # re-running a finished study only re-summarizes
    assert main(["study", str(f), "--out", str(out), "--workers", "0", "--no-progress"]) == 0
    assert "ran 0 cases" in capsys.readouterr().out


def test_cli_module_imports_nothing_heavy() -> None:
    code = ("import sys, synth.cli.study, synth.cli; "
            "heavy = {'numpy', 'dask', 'distributed', 'pyarrow', 'casadi', 'tqdm'} "
            "& set(sys.modules); print(sorted(heavy)); sys.exit(1 if heavy else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=False)
    assert res.returncode == 0, res.stdout + res.stderr


def test_benchmark_script_smoke(capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util

    path = ROOT / "bench" / "bench_studies.py"
    spec = importlib.util.spec_from_file_location("bench_studies", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--cases", "4", "--inline-cases", "2", "--no-dask"]) == 0
    out = capsys.readouterr().out
    assert "cases/s" in out and "backed by the exact test: True" in out


# ---------------------------------------------------------------- execution failures

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:  # spawned workers inherit sys.path and import the helpers
    sys.path.insert(0, str(TESTS))
import study_case_runners as runners  # noqa: E402


def _eval_study(n: int) -> dict:
    return _study(mode="evaluate", gains=GAINS, grid={"M": [40.0 + i for i in range(n)]})


@pytest.mark.parametrize(("case_runner", "how"), [
    (runners.exit_on_case_3, "exit code 7"),
    (runners.segfault_on_case_3, "killed by signal SIGSEGV"),
])
def test_case_that_kills_its_worker_is_recorded_crashed_and_the_study_goes_on(
        tmp_path: Path, case_runner: object, how: str) -> None:
    spec = study_from_dict(_eval_study(10))
    run = run_study(spec, tmp_path / "o", workers=2, chunk_size=4, case_runner=case_runner)
    assert run.complete and run.n_run == 10 and run.n_crashed == 1
    rows = read_results(tmp_path / "o").to_pylist()
    assert [r["case"] for r in rows] == list(range(10))
    crashed = rows[runners.CRASH_CASE]
    assert crashed["status"] == "crashed" and math.isnan(crashed["f1"])
    assert f"worker process died ({how}) twice" in crashed["error"]
    assert crashed["M"] == 43.0 and math.isclose(crashed["Mgl"], 43.0 * 9.81 * 1.0, rel_tol=0.1)
    # Every other case has the row an inline run gives it.
    inline = run_study(spec, tmp_path / "inline", workers=0)
    assert inline.complete and inline.n_crashed == 0
    others = [r for r in _rows(tmp_path / "o") if r["case"] != runners.CRASH_CASE]
    assert _same(others, [r for r in _rows(tmp_path / "inline")
                          if r["case"] != runners.CRASH_CASE])
    s = summarize_dir(tmp_path / "o")
    assert s.count("crashed") == 1 and s.count("certified") + s.count("unstable") == 9
    assert "crashed" in format_summary(s)


def test_case_that_crashes_in_its_chunk_and_once_alone_gets_its_row_on_the_retry(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    count = tmp_path / "crashes"
    monkeypatch.setenv("SYNTH_TEST_CRASH_COUNT", str(count))
    spec = study_from_dict(_eval_study(6))
    run = run_study(spec, tmp_path / "o", workers=1, chunk_size=6,
                    case_runner=runners.exit_twice_on_case_3)
    assert count.read_text(encoding="utf-8") == "xx"  # died in the chunk, then alone once
    assert run.complete and run.n_crashed == 0
    inline = run_study(spec, tmp_path / "inline", workers=0)
    assert inline.complete and _same(_rows(tmp_path / "o"), _rows(tmp_path / "inline"))


def test_cli_records_a_crashing_case_and_exits_0(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import synth.studies.runner as runner_module

    real = runner_module.run_study
    monkeypatch.setattr(runner_module, "run_study", lambda *a, **kw: real(
        *a, **kw, case_runner=runners.exit_on_case_3))
    f = tmp_path / "s.toml"
    f.write_text(f'name = "crash"\nmode = "evaluate"\nbase = "{PAPER}"\n'
                 f'[gains]\nf1 = {GAINS["f1"]!r}\nf2 = {GAINS["f2"]!r}\nk = {GAINS["k"]!r}\n'
                 '[grid]\nM = [40.0, 41.0, 42.0, 43.0, 44.0]\n', encoding="utf-8")
    code = main(["study", str(f), "--out", str(tmp_path / "o"), "--workers", "1",
                 "--no-progress", "--no-figures"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "1 cases killed their worker process twice" in captured.err
    assert "crashed" in captured.out


def test_workers_that_cannot_start_are_an_execution_failure(tmp_path: Path) -> None:
    # A case runner the parent can import but spawned workers cannot: every worker dies
    # while starting, which no retry can fix.
    mod = tmp_path / "gone_after_import.py"
    mod.write_text("import study_case_runners\n\n\ndef run(task, case):\n"
                   "    return study_case_runners.slow(task, case)\n", encoding="utf-8")
    sys.path.insert(0, str(tmp_path))
    try:
        import gone_after_import
    finally:
        sys.path.remove(str(tmp_path))
    mod.unlink()
    try:
        spec = study_from_dict(_eval_study(4))
        with pytest.raises(ExecutionError, match=r"die while starting .*exit code 1"):
            run_study(spec, tmp_path / "o", workers=2, chunk_size=1,
                      case_runner=gone_after_import.run)
    finally:
        sys.modules.pop("gone_after_import", None)
    assert read_results(tmp_path / "o").num_rows == 0


def test_workers_that_die_on_every_case_are_an_execution_failure(tmp_path: Path) -> None:
    spec = study_from_dict(_eval_study(8))
    with pytest.raises(ExecutionError, match=r"every case so far killed its worker.*exit code 9"):
        run_study(spec, tmp_path / "o", workers=1, chunk_size=8,
                  case_runner=runners.exit_always)
    # the cases proven to crash are kept; the study stops instead of killing 3 workers per case
    assert read_results(tmp_path / "o").column("status").to_pylist() == ["crashed"] * 3


def test_case_runner_must_be_importable_for_workers(tmp_path: Path) -> None:
    spec = study_from_dict(_eval_study(2))
    with pytest.raises(ParameterError, match="module-level function"):
        run_study(spec, tmp_path, workers=1, case_runner=lambda task, case: {})
    # inline, anything callable goes
    run = run_study(spec, tmp_path, workers=0, case_runner=lambda t, c: runners.slow(t, c))
    assert run.complete


def test_locked_or_unwritable_results_folder_is_an_execution_failure(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.toml"
    f.write_text(f'name = "lock"\nmode = "evaluate"\nbase = "{PAPER}"\n'
                 f'[gains]\nf1 = {GAINS["f1"]!r}\nf2 = {GAINS["f2"]!r}\nk = {GAINS["k"]!r}\n'
                 '[grid]\nM = [40.0]\n', encoding="utf-8")
    out = tmp_path / "out"
    spec = load_study(f)
    with ResultStore(out, {"fingerprint": spec.fingerprint(), "n_cases": 1, "name": "lock"}):
        code = main(["study", str(f), "--out", str(out), "--workers", "0", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 3 and err.startswith("synth: execution failure: ")
    assert "locked by another synth study" in err and "Traceback" not in err
    blocker = tmp_path / "a_file"
    blocker.write_text("", encoding="utf-8")
    code = main(["study", str(f), "--out", str(blocker / "sub"), "--workers", "0",
                 "--no-progress"])
    err = capsys.readouterr().err
    assert code == 3 and "cannot create the results folder" in err


def test_part_that_cannot_be_written_is_an_execution_failure(tmp_path: Path) -> None:
    meta = {"fingerprint": "x", "n_cases": 2, "name": "t"}
    row = dict.fromkeys(SCHEMA.names, 0.0) | {"case": 0, "status": "certified", "binding": "",
                                               "solver_status": "", "error": "", "worker": "",
                                               "goals_hold": None, "goals_failed": ""}
    with ResultStore(tmp_path, meta) as store:
        (tmp_path / "parts").rmdir()
        with pytest.raises(ExecutionError, match=r"cannot write .*finished chunks are saved"):
            store.write([row])


def test_unreachable_scheduler_is_an_execution_failure(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    import socket

    import synth.studies.runner as runner_module

    monkeypatch.setattr(runner_module, "_CONNECT_TIMEOUT", "1s")
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    f = tmp_path / "s.toml"
    f.write_text(f'name = "t"\nbase = "{PAPER}"\n[grid]\nK_centre = 4000.0\n', encoding="utf-8")
    code = main(["study", str(f), "--out", str(tmp_path / "o"), "--scheduler", address,
                 "--no-progress"])
    err = capsys.readouterr().err
    assert code == 3 and err.startswith("synth: execution failure: cannot reach the Dask "
                                        f"scheduler at '{address}'")
    assert "dask scheduler" in err and "Traceback" not in err


def test_failed_dask_task_is_an_execution_failure_naming_its_exception(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = study_from_dict(_eval_study(6))
    failed = pytest.raises(ExecutionError,
                           match=r"Dask task failed .*RuntimeError: boom in the case runner")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, failed:
        run_study(spec, tmp_path / "o", scheduler=cluster.scheduler_address, chunk_size=2,
                  case_runner=runners.raise_on_case_3)
    rows = read_results(tmp_path / "o").to_pylist()
    assert runners.CRASH_CASE not in [r["case"] for r in rows]  # finished chunks are kept


def test_local_case_runner_that_raises_is_an_execution_failure(tmp_path: Path) -> None:
    spec = study_from_dict(_eval_study(6))
    with pytest.raises(ExecutionError, match="RuntimeError: boom in the case runner"):
        run_study(spec, tmp_path / "o", workers=1, chunk_size=2,
                  case_runner=runners.raise_on_case_3)


def _children(pid: int) -> list[int]:
    """Pids of the processes whose parent is ``pid`` (psutil if installed, else /proc)."""
    try:
        import psutil
    except ImportError:
        kids = []
        for status in Path("/proc").glob("[0-9]*/status"):
            try:
                text = status.read_text()
            except OSError:
                continue
            if f"\nPPid:\t{pid}\n" in text:
                kids.append(int(status.parent.name))
        return kids
    try:
        return [p.pid for p in psutil.Process(pid).children()]
    except psutil.NoSuchProcess:
        return []


def _descendants(pid: int) -> list[int]:
    """Pids of the children of ``pid``, their children, and so on."""
    out, todo = [], [pid]
    while todo:
        kids = _children(todo.pop())
        out += kids
        todo += kids
    return out


def _study_workers(pid: int) -> list[int]:
    """Pids of the study workers of the process ``pid``: forked by its fork server (whose
    command line it shares), or spawned."""
    def cmdline(p: int) -> str:
        try:
            return Path(f"/proc/{p}/cmdline").read_text()
        except OSError:
            return ""

    workers = []
    for p in _children(pid):
        if "spawn_main" in cmdline(p):
            workers.append(p)
        elif "forkserver" in cmdline(p):
            workers += [w for w in _children(p) if _alive(w)]
    return workers


def _alive(pid: int) -> bool:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in text  # a zombie has ended


def _wait_until(what: str, ok: object, timeout: float) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if ok():
            return
        time.sleep(0.05)
    pytest.fail(f"{what} within {timeout} s")


_ORPHAN_SCRIPT = """
import signal, sys
sys.path.insert(0, {tests!r})
signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a launcher that ignores SIGTERM (inherited)
from synth.studies.runner import run_study
from synth.studies.spec import study_from_dict
import study_case_runners

if __name__ == "__main__":
    spec = study_from_dict({study!r})
    run_study(spec, {out!r}, workers=2, chunk_size=1,
              case_runner=study_case_runners.hang_after_case_1)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_end_with_their_parent_on_kill_9_and_obey_sigterm(tmp_path: Path) -> None:
    script = tmp_path / "parent.py"
    script.write_text(_ORPHAN_SCRIPT.format(tests=str(TESTS), study=_eval_study(20),
                                            out=str(tmp_path / "o")), encoding="utf-8")
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    kids: list[int] = []
    try:
        _wait_for_parts(tmp_path / "o", 2, proc, timeout=60)  # now both workers hang
        kids = _descendants(proc.pid)
        workers = _study_workers(proc.pid)
        assert len(workers) == 2, kids
        for p in workers:  # SIGTERM is neither ignored nor blocked, whatever the parent had
            status = Path(f"/proc/{p}/status").read_text()
            masks = dict(line.split(":\t") for line in status.splitlines()
                         if line.startswith(("SigIgn", "SigBlk")))
            assert not int(masks["SigIgn"], 16) & (1 << (signal.SIGTERM - 1)), masks
            assert not int(masks["SigBlk"], 16) & (1 << (signal.SIGTERM - 1)), masks
        os.kill(workers[0], signal.SIGTERM)
        _wait_until("SIGTERM ended the worker", lambda: not _alive(workers[0]), 5.0)
        _wait_until("a new worker replaced it", lambda: len(
            [p for p in _study_workers(proc.pid) if p not in kids]) >= 1, 30.0)
        kids = _descendants(proc.pid)
        assert proc.poll() is None
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        _wait_until(f"every child of the killed parent ended (left: {kids})",
                    lambda: not any(_alive(p) for p in kids), 5.0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        for p in kids:
            if _alive(p):
                os.kill(p, signal.SIGKILL)


_WATCH_SCRIPT = """
import multiprocessing, os, sys, time
sys.path.insert(0, {tests!r})
import study_case_runners

if __name__ == "__main__":
    child = multiprocessing.get_context("spawn").Process(
        target=study_case_runners.watch_parent_without_prctl, args=(os.getpid(),))
    child.start()
    print(child.pid, flush=True)
    time.sleep(120)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_parent_watcher_alone_ends_an_orphan(tmp_path: Path) -> None:
    script = tmp_path / "parent.py"
    script.write_text(_WATCH_SCRIPT.format(tests=str(TESTS)), encoding="utf-8")
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    child = int(proc.stdout.readline())
    try:
        time.sleep(1.0)  # let the child start its watcher
        assert _alive(child)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        _wait_until("the watcher ended the orphan", lambda: not _alive(child), 5.0)
    finally:
        if _alive(child):
            os.kill(child, signal.SIGKILL)
        proc.stdout.close()


def test_a_study_keeps_the_base_problems_tables(tmp_path):
    """A base problem with an [uncertainty] box: every case is certified over its box (the
    runner calls the entry points and never drops a table)."""
    from synth.studies.results import read_results
    from synth.studies.runner import run_study
    from synth.studies.spec import case_problem, study_from_dict

    root = Path(__file__).parents[1] / "problems"
    spec = study_from_dict({"name": "box", "base": "paper_uncertain.toml",
                            "grid": {"K_max": [5000.0, 10000.0]}}, root=root)
    assert spec.base.uncertainty is not None
    p = case_problem(spec.base, spec.cases[0].as_tuple())
    assert p.uncertainty == spec.base.uncertainty and p.interval.K_max == 5000.0
    run_study(spec, tmp_path / "out", workers=0)
    rows = read_results(tmp_path / "out").to_pylist()
    assert [r["status"] for r in rows] == ["certified", "certified"]
    for r in rows:
        import synth

        prob = case_problem(spec.base, spec.cases[r["case"]].as_tuple())
        again = synth.analyze(prob, synth.Gains(r["f1"], r["f2"], r["k"]))
        assert again.certified_decay_rate == pytest.approx(r["certified_decay_rate"], rel=1e-6)
        assert again.certificate.method == "sos-box-lienard-chipart"


def test_a_study_may_not_vary_an_uncertain_parameter():
    from synth.errors import ProblemFileError
    from synth.studies.spec import study_from_dict

    root = Path(__file__).parents[1] / "problems"
    with pytest.raises(ProblemFileError, match="varies M, which the base problem's"):
        study_from_dict({"name": "box", "base": "paper_uncertain.toml",
                         "grid": {"M": [40.0, 60.0]}}, root=root)


def test_a_study_records_each_goals_certified_value(tmp_path):
    """Issue 9: a base problem with [goals] gives each case its goals' certified values."""
    from synth.studies.results import read_results
    from synth.studies.runner import run_study
    from synth.studies.spec import study_from_dict

    spec = study_from_dict({
        "name": "goals", "mode": "evaluate",
        "gains": {"f1": 1458.4923664146488, "f2": 619.5665559732105, "k": 0.020371711800873698},
        "robot": {"M": 50.0, "g": 9.8, "l": 1.0, "J1": 50.0, "J2": 0.3},
        "stiffness": {"K_min": 1000.0, "K_max": 10000.0},
        "goals": {"min_damping": 0.3},
        "grid": {"K_max": [5000.0, 10000.0]},
    })
    run_study(spec, tmp_path / "out", workers=0)
    rows = read_results(tmp_path / "out").to_pylist()
    for r in rows:
        assert 0.0 < r["certified_min_damping"] < 0.3 and r["goals_hold"] is False
        assert r["goals_failed"] == "min_damping"
        assert math.isfinite(r["certified_max_frequency"])
    plain = read_results(tmp_path / "out").column("certified_gain_tolerance").to_pylist()
    assert all(math.isnan(v) for v in plain)
