"""The plant and its polynomials against independent computations."""

from __future__ import annotations

import math
import random

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synth.analysis.conditions import check_zero_dynamics, eq20_f1_bound, routh_hurwitz_stable
from synth.model import (
    Gains,
    Robot,
    closed_loop_matrix,
    closed_loop_polynomial,
    closed_loop_ss,
    compliance_mode_poles,
    open_loop_matrices,
    open_loop_poles,
    open_loop_ss,
    rigid_mode_zeros,
    zero_dynamics_polynomial,
)
from tests.conftest import random_robot

robots = st.builds(
    Robot,
    M=st.floats(10, 150),
    g=st.floats(9.0, 10.0),
    l=st.floats(0.3, 1.5),
    J1=st.floats(5, 300),
    J2=st.floats(0.01, 5),
)
gains_st = st.builds(
    Gains, f1=st.floats(1.0, 5e4), f2=st.floats(1.0, 5e3), k=st.floats(1e-4, 0.5)
)


def _sorted(z: np.ndarray) -> np.ndarray:
    return np.array(sorted(np.asarray(z, complex), key=lambda c: (round(c.real, 6), c.imag)))


@settings(max_examples=60, deadline=None)
@given(robot=robots, gains=gains_st, ratio=st.floats(1.01, 30.0))
def test_characteristic_polynomial_matches_closed_loop_matrix(robot, gains, ratio):
    K = robot.Mgl * ratio
    A = closed_loop_matrix(robot, gains, K)
    expected = np.poly(A)
    got = closed_loop_polynomial(robot, gains, K)
    scale = np.abs(expected) + 1.0
    np.testing.assert_allclose(got / scale, expected / scale, rtol=0, atol=1e-9)


@pytest.mark.parametrize("K", [600.0, 1000.0, 3000.0, 10000.0])
def test_polynomial_roots_match_python_control_poles(paper_robot, K):
    gains = Gains(f1=1458.49, f2=619.567, k=0.0203717)
    poles = control.poles(closed_loop_ss(paper_robot, gains, K))
    roots = np.roots(closed_loop_polynomial(paper_robot, gains, K))
    eig = np.linalg.eigvals(closed_loop_matrix(paper_robot, gains, K))
    np.testing.assert_allclose(_sorted(poles), _sorted(roots), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(_sorted(eig), _sorted(roots), rtol=1e-7, atol=1e-9)


def test_open_loop_poles_are_eq32(paper_robot):
    K = 2500.0
    A, _ = open_loop_matrices(paper_robot, K)
    np.testing.assert_allclose(
        _sorted(np.linalg.eigvals(A)), _sorted(open_loop_poles(paper_robot, K)), atol=1e-9
    )
    sys = open_loop_ss(paper_robot, Gains(1500.0, 600.0, 0.02), K)
    assert sys.nstates == 4 and sys.ninputs == 1 and sys.noutputs == 1


def test_corrected_sign_of_a2(paper_robot):
    """a2 = (Mgl - K)/J (docs/theory.md §1): with the printed sign Eq. 32 would not hold."""
    K = 4000.0
    A, B = open_loop_matrices(paper_robot, K)
    J, Mgl = paper_robot.J, paper_robot.Mgl
    assert A[3, 2] == pytest.approx((Mgl - K) / J, rel=1e-15)
    assert A[3, 0] == pytest.approx(-K * Mgl / J, rel=1e-15)
    assert B[3, 0] == pytest.approx(K * paper_robot.J1 / J, rel=1e-15)
    w2 = (K - Mgl) / J
    np.testing.assert_allclose(np.poly(A), [1.0, 0.0, w2, 0.0, 0.0], atol=1e-9)


def test_c1_is_c3_times_w2(paper_robot):
    rng = random.Random(3)
    for _ in range(20):
        g = Gains(rng.uniform(500, 5000), rng.uniform(10, 2000), rng.uniform(1e-3, 0.1))
        K = rng.uniform(600, 20000)
        _, c3, _, c1, _ = closed_loop_polynomial(paper_robot, g, K)
        assert c1 == pytest.approx(c3 * (K - paper_robot.Mgl) / paper_robot.J, rel=1e-13)


@settings(max_examples=200, deadline=None)
@given(robot=robots, f1=st.floats(-2e4, 2e4), f2=st.floats(-3e3, 3e3), ratio=st.floats(1.01, 50))
def test_eq20_matches_routh_hurwitz(robot, f1, f2, ratio):
    K = robot.Mgl * ratio
    g = Gains(f1=f1, f2=f2, k=0.01)
    coeffs = zero_dynamics_polynomial(robot, g, K)
    bound = eq20_f1_bound(robot, K)
    if abs(f1 - bound) < 1e-6 * bound or abs(f2) < 1e-9:
        return  # on the boundary the numeric test is not decisive
    eq20 = f1 > bound and f2 > 0
    assert routh_hurwitz_stable(tuple(coeffs)) == eq20


@pytest.mark.parametrize("seed", range(5))
def test_routh_hurwitz_against_roots(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        c = np.concatenate([[1.0], rng.normal(size=rng.integers(2, 5))])
        roots = np.roots(c)
        if np.min(np.abs(roots.real)) < 1e-6:
            continue
        assert routh_hurwitz_stable(tuple(c)) == bool(np.all(roots.real < 0))


def test_eq22_is_the_limit_K_to_zero(paper_robot):
    g = Gains(f1=1600.0, f2=500.0, k=0.02)
    roots = np.roots(zero_dynamics_polynomial(paper_robot, g, 1e-9))
    np.testing.assert_allclose(
        _sorted(roots), _sorted(compliance_mode_poles(paper_robot, g)), rtol=1e-6, atol=1e-8
    )


@pytest.mark.parametrize("gains", [Gains(1600.0, 500.0, 0.02), Gains(20000.0, 300.0, 0.02)])
def test_eq23_is_the_limit_K_to_infinity(paper_robot, gains):
    roots = np.roots(zero_dynamics_polynomial(paper_robot, gains, 1e12))
    finite = roots[np.abs(roots) < 1e3]
    assert finite.size == 2
    np.testing.assert_allclose(
        _sorted(finite), _sorted(rigid_mode_zeros(paper_robot, gains)), rtol=1e-6, atol=1e-8
    )
    assert np.min(roots.real) < -1e6  # the third root leaves to -infinity


def test_zero_dynamics_check_numbers(paper_robot):
    from synth.model import StiffnessInterval

    g = Gains(f1=1458.49, f2=619.567, k=0.0203717)
    zd = check_zero_dynamics(paper_robot, g, StiffnessInterval(1000.0, 10000.0))
    Mgl = paper_robot.Mgl
    assert zd.f1_bound == pytest.approx(Mgl * 1000.0 / (1000.0 - Mgl), rel=1e-14)
    assert zd.K_boundary == pytest.approx(g.f1 * Mgl / (g.f1 - Mgl), rel=1e-14)
    assert zd.eq20 and zd.eq30
    bad = check_zero_dynamics(paper_robot, Gains(900.0, 600.0, 0.02),
                              StiffnessInterval(1000.0, 10000.0))
    assert not bad.eq20 and not bad.eq30
    assert math.isinf(check_zero_dynamics(paper_robot, Gains(400.0, 1.0, 0.02),
                                          StiffnessInterval(1000.0, 2000.0)).K_boundary)


def test_random_robot_builder_is_valid():
    rng = random.Random(0)
    for _ in range(10):
        r = random_robot(rng)
        assert r.Mgl > 0 and r.J > r.J1
