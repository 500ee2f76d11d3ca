"""The exact interval certificate and the single-K bound, against sampling and closed forms."""

from __future__ import annotations

import math
import random
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synth.analysis.certificate import (
    _data,
    certify_interval,
    d3_quadratic,
    shifted_hurwitz_on_interval,
)
from synth.analysis.decay import (
    decay_rate_at,
    decay_rates,
    declustered_optimum,
    nominal_optimum,
    upper_bound,
)
from synth.errors import InfeasibleIntervalError
from synth.model import Gains, Robot, StiffnessInterval, closed_loop_polynomial
from synth.model.polynomials import hurwitz_minor, shift_coefficients
from tests.conftest import random_problem

PAPER_REFERENCE = Gains(f1=1458.49, f2=619.567, k=0.0203717)


@pytest.mark.parametrize("K", [600.0, 1000.0, 3000.0, 10000.0])
def test_nominal_optimum_places_a_quadruple_root(paper_robot, K):
    w = paper_robot.foot_mode(K)
    g = nominal_optimum(paper_robot, K)
    np.testing.assert_allclose(
        closed_loop_polynomial(paper_robot, g, K), np.poly([-w] * 4), rtol=1e-12
    )
    # a quadruple root is ill-conditioned: eigenvalues move by about eps^(1/4)
    assert decay_rate_at(paper_robot, g, K) == pytest.approx(w, rel=1e-3)


@pytest.mark.parametrize("shortfall", [1e-3, 1e-5, 1e-7])
def test_declustered_optimum_known_answer(paper_robot, shortfall):
    K = 3000.0
    w = paper_robot.foot_mode(K)
    g = declustered_optimum(paper_robot, K, shortfall=shortfall, split=3.0)
    a = w * (1 - shortfall)
    # the designed polynomial, coefficient by coefficient
    b1sq = 2 * (w * w - a * a) * 3.0 / 4.0
    b2sq = 2 * (w * w - a * a) / 4.0
    designed = np.polymul([1.0, 2 * a, a * a + b1sq], [1.0, 2 * a, a * a + b2sq])
    np.testing.assert_allclose(closed_loop_polynomial(paper_robot, g, K), designed, rtol=1e-11)
    cert = certify_interval(paper_robot, g, StiffnessInterval(K, K))
    assert cert.decay_rate == pytest.approx(a, rel=1e-7)


def test_paper_foot_mode_value(paper_robot):
    """docs/theory.md §3: w(3000) = 7.0640354 for the paper's robot; w(1000) = 3.184206."""
    assert paper_robot.foot_mode(3000.0) == pytest.approx(7.0640354, abs=5e-8)
    assert upper_bound(paper_robot, StiffnessInterval(1000.0, 10000.0)) == pytest.approx(
        3.184206, abs=5e-7
    )


@settings(max_examples=300, deadline=None)
@given(
    f1=st.floats(1e2, 1e5), f2=st.floats(1.0, 1e4), k=st.floats(1e-5, 1.0),
    ratio=st.floats(1.01, 40.0),
)
def test_no_gains_beat_the_foot_mode(f1, f2, k, ratio):
    robot = Robot.paper()
    K = robot.Mgl * ratio
    assert decay_rate_at(robot, Gains(f1, f2, k), K) <= robot.foot_mode(K) * (1 + 1e-6)


def test_D3_is_quadratic_in_K(paper_robot):
    """q3 does not depend on K, so D3 is a quadratic in K: its third difference vanishes."""
    g, a = PAPER_REFERENCE, Fraction(2.5)
    r = paper_robot
    Mgl = Fraction(r.M) * Fraction(r.g) * Fraction(r.l)
    J, J1 = Fraction(r.J1) + Fraction(r.J2), Fraction(r.J1)
    f1, f2, k = (Fraction(v) for v in g.as_tuple())
    from synth.model.polynomials import closed_loop_coefficients

    vals = [
        hurwitz_minor(*shift_coefficients(*closed_loop_coefficients(
            Mgl, J, J1, k * f1, k * f2, k, Fraction(K)), a))
        for K in (1000, 2000, 3000, 4000)
    ]
    assert vals[3] - 3 * vals[2] + 3 * vals[1] - vals[0] == 0


def test_d3_quadratic_matches_direct_evaluation(paper_robot):
    iv = StiffnessInterval(1000.0, 10000.0)
    lo, hi = _data(paper_robot, PAPER_REFERENCE, iv, exact=True)
    a = Fraction(3)
    q_lo, q_hi = shift_coefficients(*lo, a), shift_coefficients(*hi, a)
    d0, d1, d2 = d3_quadratic(q_lo, q_hi)
    for t in (Fraction(0), Fraction(1, 3), Fraction(1)):
        q = tuple(x + t * (y - x) for x, y in zip(q_lo, q_hi, strict=True))
        assert d0 + d1 * t + d2 * t * t == hurwitz_minor(*q)


def test_reference_case_and_fragility(paper_robot):
    """Rounded reference gains certify lower than the full-precision optimum (docs/theory.md §4)."""
    iv = StiffnessInterval(1000.0, 10000.0)
    cert = certify_interval(paper_robot, PAPER_REFERENCE, iv)
    assert 0 < cert.decay_rate < 3.126414
    assert cert.decay_rate <= cert.refuted_rate
    assert shifted_hurwitz_on_interval(paper_robot, PAPER_REFERENCE, iv, cert.decay_rate)
    assert not shifted_hurwitz_on_interval(paper_robot, PAPER_REFERENCE, iv, cert.refuted_rate)


def _sampled(robot, gains, iv, n=20001):
    K = np.linspace(iv.K_min, iv.K_max, n)
    return decay_rates(robot, gains, K), K


@pytest.mark.parametrize("seed", range(12))
def test_certificate_agrees_with_dense_sampling(seed):
    rng = random.Random(seed)
    prob = random_problem(rng)
    r, iv = prob.robot, prob.interval
    base = nominal_optimum(r, iv.K_min * (iv.K_max / iv.K_min) ** rng.uniform(0, 0.5))
    g = Gains(base.f1 * rng.uniform(0.8, 1.3), base.f2 * rng.uniform(0.8, 1.3),
              base.k * rng.uniform(0.7, 1.5))
    cert = certify_interval(r, g, iv)
    d, _ = _sampled(r, g, iv)
    # never above what sampling sees (eigenvalues of near-double roots carry ~1e-8 error)
    assert cert.decay_rate <= d.min() + 1e-7 * max(1.0, abs(d.min()))
    # and in agreement with it: the dense grid's minimum is close to the certified value
    assert d.min() - cert.decay_rate <= 1e-3 * max(1.0, abs(cert.decay_rate))
    # the worst-case K really is where the decay is smallest
    assert decay_rate_at(r, g, cert.worst_case_K) == pytest.approx(cert.decay_rate, abs=1e-5)


def _interior_worst_cases(seed: int, count: int, tries: int = 300):
    """Random robots and perturbed gains whose certified worst K lies strictly inside."""
    rng = random.Random(seed)
    found = []
    for _ in range(tries):
        prob = random_problem(rng)
        r, iv = prob.robot, prob.interval
        base = nominal_optimum(r, math.sqrt(iv.K_min * iv.K_max))
        g = Gains(base.f1 * rng.uniform(0.5, 2), base.f2 * rng.uniform(0.5, 2),
                  base.k * rng.uniform(0.5, 2))
        cert = certify_interval(r, g, iv)
        if cert.binding == "D3" and iv.K_min < cert.worst_case_K < iv.K_max:
            found.append((r, g, iv, cert))
            if len(found) == count:
                break
    assert found, "no gains with an interior worst case were found"
    return found


def test_certificate_finds_interior_worst_case():
    """A case whose worst K is strictly inside: sampling's argmin is there too."""
    for r, g, iv, cert in _interior_worst_cases(11, 3):
        d, K = _sampled(r, g, iv)
        assert cert.decay_rate <= d.min() + 1e-7 * max(1.0, abs(d.min()))
        assert K[np.argmin(d)] == pytest.approx(cert.worst_case_K,
                                                abs=5 * (K[1] - K[0]) + 1e-3 * K[-1])


def test_sampling_alone_overclaims():
    """docs/theory.md §5: a grid is not evidence. Where the worst K lies between grid points, a
    20-point grid reports a higher worst-case decay rate than the exact test proves."""
    for r, g, iv, cert in _interior_worst_cases(11, 1):
        coarse = decay_rates(r, g, np.linspace(iv.K_min, iv.K_max, 20)).min()
        assert coarse > cert.refuted_rate


def test_unstable_gains_get_a_negative_rate(paper_robot):
    g = Gains(f1=900.0, f2=600.0, k=0.02)  # violates Eq. 20 at K_min = 1000
    cert = certify_interval(paper_robot, g, StiffnessInterval(1000.0, 10000.0))
    assert not cert.robustly_stable
    assert cert.decay_rate < 0


def test_certificate_refuses_infeasible_interval(paper_robot):
    with pytest.raises(InfeasibleIntervalError, match="Mgl"):
        certify_interval(paper_robot, PAPER_REFERENCE, StiffnessInterval(400.0, 2000.0))
