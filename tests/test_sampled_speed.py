"""The fast paths of the sampled-data certificates (issue 15 speed): the numpy exponentials,
the scipy-free search and balancing (step for step those of scipy), the worst-face decay test
and the mean-value form for a root on the negative real z axis, each against the path it
replaces or an independent reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flint import ctx
from scipy.linalg import expm, matrix_balance
from scipy.optimize import minimize_scalar

import synth.analysis.sampled_certificate as sc
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.sampled import delta_matrices, expm_batch, sampled_equivalent_roots
from synth.problem import load_problem
from synth.problem.implementation import Implementation

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
DEPLOYED_GAINS = Gains(1582.6342432539363, 689.6499250179347, 0.05811005222103944)


@pytest.mark.parametrize("scale", [1e-3, 0.1, 0.9, 2.0, 5.0, 30.0])
def test_expm_batch_matches_scipy(scale):
    rng = np.random.default_rng(int(scale * 1000))
    X = rng.standard_normal((40, 9, 9)) * scale
    got = expm_batch(X)
    ref = np.array([expm(x) for x in X])
    err = np.abs(got - ref).max(axis=(1, 2)) / np.abs(ref).max(axis=(1, 2))
    assert np.all(err < 1e-11 * max(1.0, scale) ** 2), err.max()


def test_expm_batch_of_a_van_loan_block_integrates():
    # [[a, 1], [0, 0]] t: exp gives e^(a t) and (e^(a t) - 1)/a
    a = np.array([-3.0, -0.5, 0.2, 7.0])
    X = np.zeros((4, 2, 2))
    X[:, 0, 0] = a * 0.3
    X[:, 0, 1] = 0.3
    E = expm_batch(X)
    np.testing.assert_allclose(E[:, 0, 0], np.exp(a * 0.3), rtol=1e-14, atol=0)
    np.testing.assert_allclose(E[:, 0, 1], np.expm1(a * 0.3) / a, rtol=1e-13, atol=0)


def test_fminbound_is_scipys_bounded_search_step_for_step():
    rng = np.random.default_rng(3)
    for _ in range(60):
        c = rng.uniform(-3, 3, 5)
        a, b = sorted(rng.uniform(-2, 2, 2))
        f = lambda x, c=c: float(np.polyval(c, x) + math.sin(3 * x))  # noqa: E731
        ref = minimize_scalar(f, bounds=(a, b), method="bounded",
                              options={"xatol": 1e-9 * (b - a)})
        x, fx = sc._fminbound(f, a, b, 1e-9 * (b - a))
        assert (x, fx) == (ref.x, ref.fun)


def test_balancing_is_lapack_gebal():
    rng = np.random.default_rng(4)
    mats = [delta_matrices(Robot.paper(), Gains(*g), [3162.0], Implementation(T, d * T))[0]
            for g in rng.uniform([300, 100, 0.005], [3000, 2000, 0.2], (10, 3))
            for T, d in ((0.001, 0.0), (0.005, 1.0), (0.02, 0.5))]
    for _ in range(100):
        n = int(rng.integers(2, 8))
        A = rng.standard_normal((n, n)) * np.exp(rng.uniform(-10, 10, (n, n)))
        A[rng.random((n, n)) < 0.3] = 0.0
        mats.append(A)
    for A in mats:
        _, (D, _) = matrix_balance(A, permute=False, separate=True)
        assert sc._balancing(A) == tuple(float(x) for x in D)


@pytest.fixture(scope="module")
def deployed_scope():
    return sc.SampledScope.from_problem(load_problem(ROOT / "problems" / "paper_deployed.toml"))


def test_worst_face_decay_test_agrees_and_needs_fewer_pieces(deployed_scope):
    old = ctx.prec
    ctx.prec = 64
    try:
        screened, _ = sc._screen(deployed_scope, DEPLOYED_GAINS, 0.01)
        for alpha, want in ((screened - 1e-2, 1), (screened + 1e-2, -1)):
            new = sc._test(sc._Encloser(deployed_scope, DEPLOYED_GAINS, 0.01), alpha,
                           max_pieces=200)
            ref = sc._test(sc._Encloser(deployed_scope, DEPLOYED_GAINS, 0.01), alpha,
                           max_pieces=200, faces=False)
            # the faces decide at least what the pieces alone decide (a refutation on a face
            # is a proven negative quantity at points of the box), with fewer pieces
            assert new.verdict == want and ref.verdict in (want, 0)
            assert new.pieces <= ref.pieces
    finally:
        ctx.prec = old


def test_modulus_of_a_root_on_the_negative_real_axis_is_bounded_tightly(deployed_scope):
    """paper_deployed's fastest equivalent root sits on the branch cut (z < 0, |Im s| = pi/T):
    the bound converges to the dense-grid worst case instead of running out of pieces."""
    w = sc.certify_sampled_frequency(deployed_scope, DEPLOYED_GAINS, tolerance=0.01,
                                     budget=150)
    Ks = np.linspace(1000.0, 10000.0, 200)
    g = DEPLOYED_GAINS.as_tuple()
    worst = 0.0
    for e in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
        gains = Gains(*(x * (1 + 0.01 * s) for x, s in zip(g, e, strict=True)))
        s = sampled_equivalent_roots(deployed_scope.loop, gains, Ks,
                                     deployed_scope.implementation)
        worst = max(worst, float(np.max(np.abs(s))))
    # a float sample may exceed the true value by its rounding (about 1e-13 relative here)
    assert w.value >= worst * (1 - 1e-12)
    assert w.value <= worst * (1 + 1e-6)
    assert w.value > math.pi / deployed_scope.implementation.period


def test_cut_form_refuses_a_disc_off_the_real_axis():
    ctx.prec = 64
    T = sc.arb(0.005)
    disc = sc._Disc(complex(-250.0, 1.0), 1.0, 1)
    cf = sc._Coefficients([sc.arb(1)] * 3, [sc.arb(1)] * 3, [], [])
    assert sc._mean_value_bounds_cut(cf, disc, disc, T) is None
    # a real disc reaching z >= 0 (w >= -1/T) is refused too
    disc = sc._Disc(complex(-199.0, 0.0), 5.0, 1)
    assert sc._mean_value_bounds_cut(cf, disc, sc._Disc(complex(-199.0, 0.0), 1e-9, 1),
                                     T) is None


def test_interval_of_a_point_scope_still_works():
    scope = sc.SampledScope(Robot.paper(), StiffnessInterval(2000.0, 2000.0),
                            Implementation(0.005, 0.005))
    cert = sc.certify_sampled(scope, Gains(1458.49, 619.57, 0.0203717))
    assert cert.decay_rate > 0 and cert.refuted_rate < math.inf
