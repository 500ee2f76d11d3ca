"""Smoke test of ``bench/bench_synthesis.py``: its functions run and its output keeps its shape.

The budget is tiny, so no target is checked here; the benchmark itself measures them.
"""

from __future__ import annotations

import importlib.util
import math
import random
import sys
from pathlib import Path

import pytest

from synth.analysis.certificate import certify_interval
from synth.analysis.decay import nominal_optimum
from synth.problem import Problem
from tests.conftest import random_problem as conftest_random_problem

BENCH = Path(__file__).resolve().parents[1] / "bench" / "bench_synthesis.py"


@pytest.fixture(scope="module")
def bench():
    """The benchmark script, imported as a module."""
    spec = importlib.util.spec_from_file_location("bench_synthesis", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


TINY = {"n_K": 40, "popsize": 4, "maxiter": 5, "nm_maxfev": 60}


def test_random_cases_match_conftest(bench):
    """The bench draws the same random problems as the tests' shared builder."""
    a, b = random.Random(7), random.Random(7)
    for _ in range(5):
        mine, theirs = bench.random_problem(a), conftest_random_problem(b)
        assert mine.robot == theirs.robot
        assert mine.interval == theirs.interval


def test_build_cases(bench):
    cases = bench.build_cases(3, seed=11)
    assert [c.name for c in cases] == ["paper", "r01", "r02", "r03"]
    assert cases[0].problem.interval == Problem.paper().interval
    assert bench.build_cases(3, seed=11) == cases


def test_gain_box_contains_nominal_optima(bench):
    problem = Problem.paper()
    box = bench.gain_box(problem, widen=10.0)
    for K in (problem.interval.K_min, problem.interval.K_max):
        for x, (lo, hi) in zip(nominal_optimum(problem.robot, K).as_tuple(), box, strict=True):
            assert lo < math.log(x) < hi


def test_routh_check_agrees_with_certificate(bench):
    problem = Problem.paper()
    gains = nominal_optimum(problem.robot, 3000.0)
    cert = certify_interval(problem.robot, gains, problem.interval)
    assert bench.routh_hurwitz_shifted(problem.robot, gains, cert.worst_case_K, cert.decay_rate)
    assert not bench.routh_hurwitz_shifted(problem.robot, gains, cert.worst_case_K,
                                           cert.refuted_rate)
    assert bench.certificate_holds(problem.robot, gains, problem.interval, cert.decay_rate,
                                   cert.worst_case_K)
    assert not bench.certificate_holds(problem.robot, gains, problem.interval,
                                       cert.refuted_rate, cert.worst_case_K)


def test_rows_table_and_targets_on_paper_case(bench):
    problem = Problem.paper()
    config = bench.BaselineConfig(**TINY)
    base = bench.run_baseline(problem, config)
    assert base.certified_decay_rate == certify_interval(
        problem.robot, base.gains, problem.interval).decay_rate
    assert base.certified_decay_rate <= base.sampled_decay_rate + 1e-6
    assert base.time > 0.0 and base.nfev > 0
    timing = bench.time_synth(problem, repeats=1)
    assert not timing.error and len(timing.times) == 1
    assert timing.recertified_decay_rate == timing.certified_decay_rate
    assert timing.certificate_checked

    row = bench.CaseRow(bench.build_cases(0, seed=0)[0], timing, base)
    assert row.quality_ok and row.honest
    assert row.speedup == pytest.approx(base.time / timing.median)

    table = bench.format_table([row]).splitlines()
    assert len(table) == 3
    assert table[0].count("|") == table[1].count("|") == table[2].count("|") == 12
    assert table[2].startswith("| paper |")

    checks = bench.check_targets([row], help_time=0.05)
    names = [c.name for c in checks]
    assert names == ["quality, every case", "quality, paper case", "speed, paper case median",
                     "speed, paper case vs baseline", "speed, every case median",
                     "quality, vs previous release", "synth --help", "honesty"]
    for check in checks:
        assert check.line().startswith(("PASS ", "FAIL "))


def test_main_prints_table_and_verdicts(bench, capsys, tmp_path):
    out = tmp_path / "bench.json"
    code = bench.main(["--cases", "0", "--nk", "40", "--popsize", "4", "--maxiter", "3",
                       "--repeats", "1", "--workers", "1", "--help-runs", "1",
                       "--json", str(out)])
    text = capsys.readouterr().out
    assert code in (0, 1)
    assert "| case |" in text and "| paper |" in text
    assert sum(line.startswith(("PASS ", "FAIL ")) for line in text.splitlines()) == 8
    assert "synth --help: median" in text
    assert out.exists()
