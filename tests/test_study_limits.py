"""Per-case time limits and crash isolation of studies: inline, on the local pool and under
Dask (issue 16)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

from synth.studies.results import read_results
from synth.studies.runner import _hard_limit, run_study
from synth.studies.spec import study_from_dict
from synth.studies.summary import summarize_dir

sys.path.insert(0, str(Path(__file__).parent))  # spawned workers import the runners by name
import study_case_runners as runners

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "problems" / "paper_table1.toml")
GAINS = {"f1": 1458.4923666407617, "f2": 619.5665561197425, "k": 0.020371711791149338}
VOLATILE = ("wall_time", "cpu_time", "worker")


def _spec(n: int = 6, **run: float) -> object:
    return study_from_dict({"name": "t", "base": PAPER, "mode": "evaluate", "gains": GAINS,
                            "grid": {"M": [40.0 + i for i in range(n)]},
                            **({"run": run} if run else {})})


def _rows(out: Path) -> list[dict]:
    """Rows without the volatile columns, NaN as the text "nan" (so that rows compare)."""
    return [{k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
             for k, v in r.items() if k not in VOLATILE}
            for r in read_results(out).to_pylist()]


def _check_timeout_rows(out: Path, limit: float, slow: set[int], *, hard: bool) -> None:
    rows = read_results(out).to_pylist()
    assert [r["case"] for r in rows] == list(range(len(rows)))
    for r in rows:
        if r["case"] in slow:
            assert r["status"] == "timeout", r
            assert f"time limit of {limit:g} s" in r["error"]
            assert limit <= r["wall_time"] <= (_hard_limit(limit) + 1.0 if hard
                                               else limit + 0.5)
            assert math.isnan(r["f1"]) and math.isnan(r["certified_decay_rate"])
            assert r["M"] == 40.0 + r["case"]
        else:
            assert r["status"] == "certified", r


def test_inline_case_past_its_limit_gets_a_timeout_row(tmp_path: Path) -> None:
    plain = run_study(_spec(), tmp_path / "plain", workers=0)
    assert plain.n_timeout == 0
    spec = _spec(case_timeout=1.0)
    run = run_study(spec, tmp_path / "o", workers=0, case_runner=runners.spin_on_case_2)
    assert run.complete and run.n_timeout == 1 and run.case_timeout == 1.0
    _check_timeout_rows(tmp_path / "o", 1.0, {runners.SLOW_CASE}, hard=False)
    assert summarize_dir(tmp_path / "o").count("timeout") == 1
    # the other rows are those of a run without a limit
    assert ([r for r in _rows(tmp_path / "o") if r["case"] != runners.SLOW_CASE]
            == [r for r in _rows(tmp_path / "plain") if r["case"] != runners.SLOW_CASE])


def test_local_worker_stuck_in_a_native_call_is_stopped(tmp_path: Path) -> None:
    """time.sleep(600) never returns to Python: the parent stops the worker shortly after the
    limit, records the case and runs the rest of its chunk in a new worker."""
    spec = _spec()
    run = run_study(spec, tmp_path / "o", workers=1, chunk_size=6, case_timeout=1.0,
                    case_runner=runners.sleep_on_case_2)
    assert run.complete and run.n_timeout == 1 and run.n_crashed == 0
    _check_timeout_rows(tmp_path / "o", 1.0, {runners.SLOW_CASE}, hard=True)


def test_the_limit_is_not_part_of_the_fingerprint(tmp_path: Path) -> None:
    """A resume may change the limit (it says how cases run, not what they compute)."""
    a, b = _spec(3, case_timeout=30.0), _spec(3)
    assert a.fingerprint() == b.fingerprint()
    seen = []

    def stop(n: int) -> None:
        seen.append(n)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(a, tmp_path / "o", workers=0, chunk_size=1, progress=stop)
    run = run_study(b, tmp_path / "o", workers=0, case_timeout=60.0)
    assert run.complete and run.n_skipped == 1 and run.case_timeout == 60.0


def test_bad_limits_are_refused() -> None:
    from synth.errors import ParameterError

    for bad in (0.0, -1.0, math.nan, math.inf, 2e6, "30", True):
        with pytest.raises(ParameterError):
            run_study(_spec(1), "unused", workers=0, case_timeout=bad)


# ---------------------------------------------------------------- Dask

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded Dask worker processes, each under a nanny (as `dask worker`)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as c:
        yield c


def _workers(cluster) -> set[str]:
    with distributed.Client(cluster.scheduler_address, set_as_default=False) as c:
        return set(c.scheduler_info()["workers"])


@pytest.mark.slow
@pytest.mark.parametrize(("case_runner", "how"), [
    (runners.exit_on_case_3, "exit code 7"),
    (runners.segfault_on_case_3, "killed by signal SIGSEGV"),
])
def test_dask_case_that_crashes_is_isolated_not_retried_by_dask(
        tmp_path: Path, cluster, case_runner: object, how: str) -> None:
    before = _workers(cluster)
    spec = _spec(8)
    run = run_study(spec, tmp_path / "o", scheduler=cluster.scheduler_address, chunk_size=4,
                    case_runner=case_runner)
    assert run.complete and run.n_crashed == 1
    rows = read_results(tmp_path / "o").to_pylist()
    assert [r["case"] for r in rows] == list(range(8))
    crashed = rows[runners.CRASH_CASE]
    assert crashed["status"] == "crashed"
    assert f"worker process died ({how}) twice running this case alone" in crashed["error"]
    assert all(r["status"] == "certified" for r in rows if r["case"] != runners.CRASH_CASE)
    assert _workers(cluster) == before  # no Dask worker died, so Dask retried nothing


@pytest.mark.slow
@pytest.mark.parametrize("case_runner", [runners.spin_on_case_2, runners.sleep_on_case_2])
def test_dask_case_past_its_limit_gets_a_timeout_row(tmp_path: Path, cluster,
                                                     case_runner: object) -> None:
    spec = _spec(6, case_timeout=1.0)
    # warm the workers' own processes first, so the limit does not pay for their start-up
    run_study(_spec(2), tmp_path / "warm", scheduler=cluster.scheduler_address, chunk_size=1,
              case_runner=case_runner)
    run = run_study(spec, tmp_path / "o", scheduler=cluster.scheduler_address, chunk_size=3,
                    case_runner=case_runner)
    assert run.complete and run.n_timeout == 1
    _check_timeout_rows(tmp_path / "o", 1.0, {runners.SLOW_CASE},
                        hard=case_runner is runners.sleep_on_case_2)


@pytest.mark.slow
def test_dask_worker_killed_by_a_case_gives_a_crashed_row(tmp_path: Path) -> None:
    """A case that kills the Dask worker process itself (not synth's process in it): the
    chunk's KilledWorker is split into single cases; the case's own KilledWorker is retried
    alone on this machine, where it crashes again and is recorded as ``crashed``."""
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=None) as c:
        run = run_study(_spec(6), tmp_path / "o", scheduler=c.scheduler_address, chunk_size=3,
                        case_runner=runners.kill_dask_worker_on_case_3)
    assert run.complete and run.n_crashed == 1
    rows = read_results(tmp_path / "o").to_pylist()
    assert rows[runners.CRASH_CASE]["status"] == "crashed"
    error = rows[runners.CRASH_CASE]["error"]
    assert "KilledWorker" in error and "(exit code 7) running this case alone on this" in error
    assert all(r["status"] == "certified" for r in rows if r["case"] != runners.CRASH_CASE)


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_fault_bench_holds(capsys: pytest.CaptureFixture[str]) -> None:
    """bench/bench_study_faults.py --quick: workers and the parent killed during a study,
    then resumed: one row per case, backed by the exact test, equal to a clean run where
    not crashed, a foreign part set aside, no worker outliving a killed parent."""
    import importlib.util

    path = ROOT / "bench" / "bench_study_faults.py"
    spec = importlib.util.spec_from_file_location("bench_study_faults", path)
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench  # dataclasses look their module up
    spec.loader.exec_module(bench)
    assert bench.main(["--quick", "--min-age", "0.3"]) == 0, capsys.readouterr().out
