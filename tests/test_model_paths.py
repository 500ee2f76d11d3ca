"""Every path that evaluates the model agrees with the eigenvalues of the closed-loop state
matrix, on random robots: floats, exact fractions, numpy arrays, CasADi symbols and the box
polynomials. The plant is written once (synth.model.polynomials.plant_numerators); this test
is what makes a change of sign there a one-line edit that every path follows."""

from __future__ import annotations

import random
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synth.analysis import certificate
from synth.analysis.box_certificate import box_polynomials
from synth.analysis.box_sampling import point_decay_rates
from synth.analysis.decay import decay_rates, nominal_optimum
from synth.model.parameters import Gains, StiffnessInterval
from synth.model.plant import closed_loop_matrix, open_loop_ss
from synth.model.polynomials import closed_loop_coefficients, zero_dynamics_coefficients
from synth.problem.uncertainty import UncertaintyBox
from tests.conftest import random_robot


def _case(seed: int):
    rng = random.Random(seed)
    robot = random_robot(rng)
    K = robot.Mgl * rng.uniform(1.05, 20.0)
    g = nominal_optimum(robot, robot.Mgl * rng.uniform(1.1, 10.0))
    gains = Gains(g.f1 * rng.uniform(0.7, 1.3), g.f2 * rng.uniform(0.7, 1.3),
                  g.k * rng.uniform(0.7, 1.3))
    return robot, gains, K


def _reference(robot, gains, K) -> np.ndarray:
    """Monic characteristic polynomial of A - k B C, from its eigenvalues."""
    return np.real(np.poly(np.linalg.eigvals(closed_loop_matrix(robot, gains, K))))[1:]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_every_formula_path_matches_the_state_matrix(seed):
    robot, gains, K = _case(seed)
    ref = _reference(robot, gains, K)
    scale = np.array([abs(ref[0]) + 1, abs(ref[1]) + 1, abs(ref[2]) + 1, abs(ref[3]) + 1])
    kf1, kf2, k = gains.k * gains.f1, gains.k * gains.f2, gains.k
    paths = {}
    paths["float"] = closed_loop_coefficients(robot.Mgl, robot.J, robot.J1, kf1, kf2, k, K)
    F = Fraction
    Mgl = F(robot.M) * F(robot.g) * F(robot.l)
    paths["fraction"] = [float(c) for c in closed_loop_coefficients(
        Mgl, F(robot.J1) + F(robot.J2), F(robot.J1), F(k) * F(gains.f1), F(k) * F(gains.f2),
        F(k), F(K))]
    lo, _ = certificate._data(robot, gains, StiffnessInterval(K, K), exact=True)
    paths["certificate"] = [float(c) for c in lo]
    arr = closed_loop_coefficients(robot.Mgl, robot.J, robot.J1, kf1, kf2, k, np.array([K, K]))
    paths["numpy"] = [float(np.asarray(c).ravel()[0]) for c in arr]
    import casadi as ca

    x = ca.SX.sym("x", 3)
    f = ca.Function("c", [x], [ca.vertcat(*closed_loop_coefficients(
        robot.Mgl, robot.J, robot.J1, x[0], x[1], x[2], K))])
    paths["casadi"] = [float(v) for v in np.asarray(f([kf1, kf2, k])).ravel()]
    box = UncertaintyBox.from_robot(robot, J1=(robot.J1, robot.J1 * 1.5))
    _, qs, _ = box_polynomials(box, gains, StiffnessInterval(K, K), 0.0)
    q = [float(p.at_vertex((0,))) for p in qs]  # scaled by J0 w0^i, J at the J1-lower vertex
    w0 = box.foot_mode_bound(StiffnessInterval(K, K))
    paths["box polynomial"] = [q[i] * w0**i / q[0] for i in range(1, 5)]
    for name, c in paths.items():
        np.testing.assert_allclose(np.asarray(c) / scale, ref / scale, rtol=0, atol=1e-9,
                                   err_msg=name)
    # decay rates: from the eigenvalues directly, and through both vectorised paths
    direct = -np.max(np.linalg.eigvals(closed_loop_matrix(robot, gains, K)).real)
    d1 = decay_rates(robot, gains, np.array([K]))[0]
    d2 = point_decay_rates(gains, np.array([[K, robot.Mgl, robot.J1, robot.J2]]))[0]
    assert d1 == pytest.approx(direct, rel=1e-6, abs=1e-9)
    assert d2 == pytest.approx(direct, rel=1e-6, abs=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_zero_dynamics_are_the_zeros_of_the_open_loop(seed):
    """Eq. 19's cubic has the transmission zeros of (A, B, C) as its roots."""
    import control

    robot, gains, K = _case(seed)
    zd = np.asarray(zero_dynamics_coefficients(robot.Mgl, robot.J, robot.J1, gains.f1,
                                               gains.f2, K), float)
    zeros = control.zeros(open_loop_ss(robot, gains, K))
    assert len(zeros) == 3
    np.testing.assert_allclose(np.real(np.poly(zeros)), zd / zd[0], rtol=1e-6, atol=1e-9)
