"""Sampled-data implementation: the [implementation] table, the exact discretisation and the
ball-arithmetic certificate, re-checked against python-control, a fine-step simulation and
50-digit eigenvalues."""

from __future__ import annotations

import math
import random

import mpmath
import numpy as np
import pytest

from synth.analysis.sampled_certificate import (
    METHOD,
    certify_sampled,
    max_stable_period,
    screen_sampled,
)
from synth.errors import ParameterError, ProblemFileError
from synth.model import Gains, Robot, StiffnessInterval, open_loop_matrices, output_matrix
from synth.model.sampled import (
    delta_polynomial_data,
    hold_matrices,
    plant_entries,
    sampled_closed_loop_matrix,
    sampled_decay_rate,
    sampled_decay_rates,
    sampled_delta_matrix,
    sampled_polynomial,
)
from synth.problem import problem_from_dict
from synth.problem.implementation import Implementation
from tests.conftest import random_robot

PAPER_GAINS = Gains(f1=1458.4923664146488, f2=619.5665559732105, k=0.020371711800873698)
PAPER_INTERVAL = StiffnessInterval(1000.0, 10000.0)


# ---------------------------------------------------------------- the [implementation] table

def test_implementation_defaults_and_ratio():
    imp = Implementation(period=0.005)
    assert imp.delay == 0.0 and imp.hold == "zoh" and imp.delay_ratio == 0.0
    assert Implementation(0.004, 0.002).at_period(0.01).delay == pytest.approx(0.005)


@pytest.mark.parametrize("kwargs, match", [
    ({"period": 0.0}, "positive"),
    ({"period": -1e-3}, "positive"),
    ({"period": 1e-3, "delay": 2e-3}, r"\[0, period\]"),
    ({"period": 1e-3, "delay": -1e-4}, r"\[0, period\]"),
    ({"period": 1e-3, "hold": "foh"}, "zoh"),
    ({"period": math.nan}, "finite"),
    ({"period": "5ms"}, "number"),
])
def test_implementation_refuses_bad_values(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        Implementation(**kwargs)


def _file(**impl):
    return {"robot": {"M": 50.0, "g": 9.8, "l": 1.0, "J1": 50.0, "J2": 0.3},
            "stiffness": {"K_min": 1000.0, "K_max": 10000.0}, "implementation": impl}


def test_problem_file_reads_the_table():
    p = problem_from_dict(_file(period=0.005, delay=0.005), where="t.toml")
    assert p.implementation == Implementation(0.005, 0.005)
    assert problem_from_dict({k: v for k, v in _file().items() if k != "implementation"}
                             ).implementation is None


@pytest.mark.parametrize("table, err, match", [
    ({"period": 0.005, "jitter": 1e-4}, ProblemFileError, "unknown key 'jitter'"),
    ({"delay": 0.001}, ProblemFileError, "missing key 'period'"),
    ({"period": 0.005, "delay": 0.01}, ParameterError, r"t.toml \[implementation\]"),
    ({"period": True}, ParameterError, "number"),
])
def test_problem_file_refuses_bad_tables(table, err, match):
    with pytest.raises(err, match=match):
        problem_from_dict(_file(**table), where="t.toml")


# ---------------------------------------------------------------- the exact discretisation

def test_plant_entries_match_eq14(paper_robot):
    A, B = open_loop_matrices(paper_robot, 3000.0)
    a1, a2, b1 = plant_entries(50.0, 9.8, 1.0, 50.0, 0.3, 3000.0)
    np.testing.assert_allclose([a1, a2, b1], [A[3, 0], A[3, 2], B[3, 0]], rtol=1e-15)


@pytest.mark.parametrize("K", [1000.0, 4000.0, 10000.0])
@pytest.mark.parametrize("T", [1e-3, 5e-3, 2e-2])
def test_zero_delay_matches_python_control_c2d(paper_robot, K, T):
    import control

    A, B = open_loop_matrices(paper_robot, K)
    C = output_matrix(PAPER_GAINS)
    sysd = control.c2d(control.ss(A, B, C, 0.0), T, method="zoh")
    imp = Implementation(T)
    Phi, G0, G1 = hold_matrices(paper_robot, K, imp)
    np.testing.assert_allclose(Phi, sysd.A, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(G0, sysd.B, rtol=1e-10, atol=1e-14)
    assert np.all(G1 == 0.0)
    ref = np.linalg.eigvals(sysd.A - PAPER_GAINS.k * sysd.B @ sysd.C)
    got = np.linalg.eigvals(sampled_closed_loop_matrix(paper_robot, PAPER_GAINS, K, imp))
    got = got[np.argsort(np.abs(got))][1:]  # the held input adds the eigenvalue 0
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(ref), rtol=1e-9)


@pytest.mark.parametrize("ratio", [0.0, 0.3, 1.0])
def test_matches_fine_step_simulation_with_delayed_held_input(paper_robot, ratio):
    from scipy.integrate import solve_ivp

    K, T = 2500.0, 0.01
    imp = Implementation(T, ratio * T)
    A, B = open_loop_matrices(paper_robot, K)
    C = output_matrix(PAPER_GAINS)
    x = np.array([0.01, -0.02, 3.0, -5.0])
    u_prev = 0.7
    z = np.array([*x, u_prev])
    F = sampled_closed_loop_matrix(paper_robot, PAPER_GAINS, K, imp)
    for _ in range(5):
        u_new = float(-PAPER_GAINS.k * (C @ x)[0])
        for t0, t1, u in ((0.0, imp.delay, u_prev), (imp.delay, T, u_new)):
            if t1 > t0:
                x = solve_ivp(lambda t, y, u=u: A @ y + B[:, 0] * u, (t0, t1), x,
                              rtol=1e-12, atol=1e-14, method="DOP853").y[:, -1]
        u_prev = u_new
        z = F @ z
        np.testing.assert_allclose(z[:4], x, rtol=1e-7, atol=1e-9)
        assert z[4] == pytest.approx(u_prev, rel=1e-9)


@pytest.mark.parametrize("d", [0.0, 0.002, 0.005])
def test_polynomials_and_affine_structure(paper_robot, d):
    imp = Implementation(0.005, d)
    rng = np.random.default_rng(1)
    data = delta_polynomial_data(paper_robot, 3000.0, imp)
    for _ in range(3):
        g = Gains(*(np.array(PAPER_GAINS.as_tuple()) * rng.uniform(0.5, 1.5, 3)))
        F = sampled_closed_loop_matrix(paper_robot, g, 3000.0, imp)
        np.testing.assert_allclose(sampled_polynomial(paper_robot, g, 3000.0, imp), np.poly(F),
                                   rtol=1e-8, atol=1e-12)
        G = sampled_delta_matrix(paper_robot, g, 3000.0, imp)
        np.testing.assert_allclose(data.polynomial(g), np.poly(G), rtol=1e-9)
        np.testing.assert_allclose(np.sort_complex(1 + 0.005 * np.linalg.eigvals(G)),
                                   np.sort_complex(np.linalg.eigvals(F)), atol=1e-12)


def test_batched_rates_match_single(paper_robot):
    imp = Implementation(0.005, 0.005)
    Ks = np.array([1000.0, 2000.0, 7000.0])
    np.testing.assert_allclose(
        sampled_decay_rates(paper_robot, PAPER_GAINS, Ks, imp),
        [sampled_decay_rate(paper_robot, PAPER_GAINS, K, imp) for K in Ks], rtol=1e-13)


def test_small_period_tends_to_the_continuous_rate(paper_robot):
    from synth.analysis.decay import decay_rate_at

    imp = Implementation(1e-6)
    for K in (1000.0, 5000.0):
        assert sampled_decay_rate(paper_robot, PAPER_GAINS, K, imp) == pytest.approx(
            decay_rate_at(paper_robot, PAPER_GAINS, K), rel=1e-3)


# ---------------------------------------------------------------- independent 50-digit check

def _mp_rate(robot: Robot, gains: Gains, K: float, T: float, d: float) -> mpmath.mpf:
    """Decay rate from 50-digit eigenvalues, written independently of synth.model.sampled."""
    mp = mpmath.mp
    with mpmath.workdps(50):
        M, g, l, J1, J2 = (mp.mpf(x) for x in (robot.M, robot.g, robot.l, robot.J1, robot.J2))
        K = mp.mpf(K)
        Mgl, J = M * g * l, J1 + J2
        A = mp.matrix([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1],
                       [-K * Mgl / J, 0, (Mgl - K) / J, 0]])
        B = mp.matrix([[0], [1], [0], [K * J1 / J]])

        def hold(t):
            V = mp.zeros(5, 5)
            for i in range(4):
                for j in range(4):
                    V[i, j] = A[i, j] * t
                V[i, 4] = B[i, 0] * t
            E = mp.expm(V)
            return E[0:4, 0:4], E[0:4, 4]

        T, d = mp.mpf(T), mp.mpf(d)
        E1, g1 = hold(T - d)
        E2, g2 = hold(d)
        Phi, G0, G1 = E1 * E2, g1, E1 * g2
        v = mp.mpf(gains.k) * mp.matrix([[mp.mpf(gains.f1), mp.mpf(gains.f2), 1, 0]])
        F = mp.zeros(5, 5)
        top = Phi - G0 * v
        for i in range(4):
            for j in range(4):
                F[i, j] = top[i, j]
            F[i, 4] = G1[i]
            F[4, i] = -v[0, i]
        ev = mp.eig(F, left=False, right=False)
        rho = max(abs(z) for z in ev)
        return -mp.log(rho) / T


@pytest.mark.parametrize("T, d, table", [(1e-3, 0.0, 2.658), (5e-3, 5e-3, 2.200),
                                         (1e-2, 1e-2, 2.066)])
def test_certificate_reproduces_the_issue_table(paper_robot, T, d, table):
    cert = certify_sampled(paper_robot, PAPER_GAINS, PAPER_INTERVAL, Implementation(T, d))
    assert cert.method == METHOD
    assert cert.robustly_stable
    assert cert.decay_rate == pytest.approx(table, abs=6e-4)
    assert cert.decay_rate < cert.refuted_rate <= cert.decay_rate + 1e-4
    # independent re-check: 50-digit eigenvalues on dense K, the worst K included
    Ks = [*np.linspace(1000.0, 10000.0, 24), cert.worst_case_K]
    worst = min(_mp_rate(paper_robot, PAPER_GAINS, K, T, d) for K in Ks)
    assert cert.decay_rate <= worst
    assert float(worst) - cert.decay_rate < 1e-5


def test_certificate_finds_the_20ms_loop_unstable(paper_robot):
    imp = Implementation(0.02, 0.02)
    cert = certify_sampled(paper_robot, PAPER_GAINS, PAPER_INTERVAL, imp)
    assert not cert.robustly_stable
    assert cert.decay_rate == pytest.approx(-0.131, abs=1e-3)
    assert cert.refuted_rate < 0.0  # proven unstable at worst_case_K
    assert cert.decay_rate <= _mp_rate(paper_robot, PAPER_GAINS, cert.worst_case_K, 0.02, 0.02)


def test_certificate_on_random_robots_never_exceeds_50_digit_worst():
    rng = random.Random(11)
    for _ in range(3):
        robot = random_robot(rng)
        lo = robot.Mgl * rng.uniform(1.5, 4.0)
        iv = StiffnessInterval(lo, lo * rng.uniform(1.5, 8.0))
        from synth.analysis.decay import nominal_optimum

        gains = nominal_optimum(robot, lo * rng.uniform(1.0, 2.0))
        T = rng.uniform(1e-3, 2e-2)
        imp = Implementation(T, T * rng.uniform(0.0, 1.0))
        cert = certify_sampled(robot, gains, iv, imp)
        Ks = [*np.geomspace(iv.K_min, iv.K_max, 12), cert.worst_case_K]
        worst = min(_mp_rate(robot, gains, K, imp.period, imp.delay) for K in Ks)
        assert cert.decay_rate <= worst


def test_screening_is_not_above_the_dense_worst(paper_robot):
    imp = Implementation(0.005, 0.005)
    rate, K = screen_sampled(paper_robot, PAPER_GAINS, PAPER_INTERVAL, imp)
    dense = sampled_decay_rates(paper_robot, PAPER_GAINS, np.linspace(1000, 10000, 2000), imp)
    assert rate <= dense.min() + 1e-9
    assert PAPER_INTERVAL.K_min <= K <= PAPER_INTERVAL.K_max


def test_max_stable_period_brackets_the_loss_of_stability(paper_robot):
    b = max_stable_period(paper_robot, PAPER_GAINS, PAPER_INTERVAL, 1.0)
    assert 0.01 < b.lower < b.upper < 0.02
    assert (b.upper - b.lower) / b.upper < 1e-2
    assert certify_sampled(paper_robot, PAPER_GAINS, PAPER_INTERVAL,
                           Implementation(b.lower, b.lower)).robustly_stable


def test_certificate_refuses_bad_input(paper_robot):
    with pytest.raises(ParameterError):
        certify_sampled(paper_robot, PAPER_GAINS, PAPER_INTERVAL, 0.005)
    with pytest.raises(ParameterError):
        max_stable_period(paper_robot, PAPER_GAINS, PAPER_INTERVAL, 1.5)


@pytest.mark.slow
def test_certificate_against_400_k_of_50_digit_eigenvalues_near_the_worst(paper_robot):
    imp = Implementation(0.005, 0.005)
    cert = certify_sampled(paper_robot, PAPER_GAINS, PAPER_INTERVAL, imp)
    Ks = np.linspace(1000.0, 1200.0, 400)
    worst = min(_mp_rate(paper_robot, PAPER_GAINS, K, 0.005, 0.005) for K in Ks)
    assert cert.decay_rate <= worst


def test_bench_reference_agrees_with_mpmath(paper_robot):
    """bench/bench_sampled.py's 50-digit reference (Arb) and the tests' (mpmath) agree."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "bench" / "bench_sampled.py"
    spec = importlib.util.spec_from_file_location("bench_sampled", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    for K, T, d in ((1000.0, 0.005, 0.005), (7000.0, 0.002, 0.0), (3000.0, 0.01, 0.004)):
        ref = float(_mp_rate(paper_robot, PAPER_GAINS, K, T, d))
        assert module.rate_50_digits(paper_robot, PAPER_GAINS, K, T, d) == pytest.approx(
            ref, rel=1e-12, abs=1e-12)
    cert, worst, _ = module._soundness_case(1000, 5)
    assert cert <= worst
