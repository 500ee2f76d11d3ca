"""Quick checks of ``bench/bench_sampled_search.py``: its random cases, its reference
closed-loop matrices (affine in the gains) against the plain reference, and its verdicts."""

from __future__ import annotations

import importlib.util
import math
import random
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench" / "bench_sampled_search.py"


@pytest.fixture(scope="module")
def bench():
    """The benchmark script, imported as a module."""
    spec = importlib.util.spec_from_file_location("bench_sampled_search", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_random_cases_in_range_and_repeatable(bench):
    a = [bench.random_sampled_case(random.Random(5), i) for i in range(8)]
    b = [bench.random_sampled_case(random.Random(5), i) for i in range(8)]
    assert [c.problem for c in a] == [c.problem for c in b]
    for c in a:
        p, imp = c.problem, c.problem.implementation
        assert 1.05 <= p.interval.K_min / p.robot.Mgl <= 30.0 + 1e-9
        assert 1.0 <= p.interval.K_max / p.interval.K_min <= 100.0 + 1e-9
        assert 5e-4 <= imp.period <= 2e-2
        assert 0.0 <= imp.delay <= imp.period
        assert c.kind in bench.KINDS


@pytest.mark.parametrize("index", [0, 1, 2, 3, 6])
def test_affine_reference_matches_plain_reference(bench, index):
    """Phi_cl rebuilt from four reference matrices has the eigenvalues of the plain one."""
    from bench_composed_sampled import equivalent

    rng = random.Random(11)
    case = [bench.random_sampled_case(rng, i) for i in range(index + 1)][-1]
    iv, imp = case.problem.interval, case.problem.implementation
    Ks = np.array([iv.K_min, math.sqrt(iv.K_min * iv.K_max), iv.K_max])
    ref = bench.Reference(case, Ks)
    from synth.analysis.decay import nominal_optimum

    g = np.array(nominal_optimum(case.problem.robot, iv.K_min).as_tuple()) * [1.1, 0.9, 0.5]
    G = bench.box_gains(tuple(g), 0.01)
    s = ref.roots(G)
    for i in (0, 5):
        for j, K in enumerate(Ks):
            want = np.sort_complex(np.array(equivalent(case.params, tuple(G[i]), float(K),
                                                       imp.period, imp.delay)))
            got = np.sort_complex(s[i, j])
            fin = np.isfinite(want.real)
            np.testing.assert_allclose(got[fin], want[fin], rtol=1e-7, atol=1e-7)


def test_verdicts_count_shortfalls_and_false_claims(bench):
    def row(name, s, b, status="met", cpu=1.0, false=(), best=None, ach=None):
        return {"case": name, "synth": {"status": status, "decay": s, "cpu": cpu,
                                        "false": list(false), "achievable": ach or {}},
                "baseline": {"holds": b > 0, "decay": b, "best": best or {}}}

    rows = [row("a", 1.0, 1.0), row("b", 0.98, 1.0), row("c", -math.inf, -math.inf,
                                                          status="error"),
            row("d", -math.inf, -math.inf, status="not met", best={"min_damping": 0.3},
                ach={"min_damping": 0.29}), row("e", 2.0, 1.9, cpu=12.0, false=["x"])]
    checks = bench.verdicts(rows)

    def verdict(start):
        return next((ok, detail) for name, ok, detail in checks if name.startswith(start))

    assert verdict("synth >=") == (False, "2/3 = 66.7 %; short on b")
    assert verdict("every infeasible")[0] is True
    assert verdict("no false claims")[0] is False
    assert verdict("sampled synthesis CPU max")[0] is False  # 12 s

def test_verdicts_flag_a_short_best_achievable(bench):
    rows = [{"case": "d", "synth": {"status": "not met", "decay": -math.inf, "cpu": 1.0,
                                    "false": [], "achievable": {"min_damping": 0.2}},
             "baseline": {"holds": False, "decay": -math.inf, "best": {"min_damping": 0.3}}}]
    checks = {name: ok for name, ok, _ in bench.verdicts(rows)}
    assert not checks["every infeasible case: exit 1, best achievable >= 0.95 x baseline"]
