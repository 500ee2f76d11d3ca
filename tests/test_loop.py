"""The loop object (synth/model/loop.py) and the any-order exact K-interval certificate.

- The division-free characteristic polynomial of every compliant-sole loop (orders 4, 5, 6)
  equals Faddeev-LeVerrier on its state matrix, exactly (rationals), and python-control's
  feedback of the lag transfer functions (floats); every number type agrees.
- The quartic fast path of the certificate and the generic Sturm path give the same rate on
  random robots (hypothesis).
- The generic certificate is sound for orders 3 to 6 (a user's MatrixModel of order 3 and the
  lag loops) against 50-digit eigenvalues on dense K grids.
"""

from __future__ import annotations

import math
import random

import mpmath
import numpy as np
import pytest
from gmpy2 import mpq
from hypothesis import given, settings
from hypothesis import strategies as st

from synth.analysis.certificate import GENERIC_METHOD, METHOD, certify_interval
from synth.analysis.decay import nominal_optimum
from synth.analysis.hurwitz import (
    bareiss_determinant,
    has_root_in,
    hurwitz_determinant,
    lienard_chipart_failure,
    taylor_shift_matrix,
)
from synth.errors import InfeasibleIntervalError, ParameterError
from synth.model.loop import (
    CompliantSole,
    Loop,
    MatrixModel,
    damping_ratios,
    decay_rates_of,
    faddeev_leverrier,
    polynomial_roots,
)
from synth.model.parameters import Gains, ParameterSpec, Robot, StiffnessInterval
from synth.model.polynomials import taylor_shift
from tests.conftest import random_robot

PAPER_GAINS = Gains(1458.4923667137575, 619.5665561646837, 0.02037171178816546)
PAPER_IV = StiffnessInterval(1000.0, 10000.0)
LAGS = [(None, None), (0.02, None), (None, 0.01), (0.02, 0.01)]


def _gains(robot: Robot, rng: random.Random) -> Gains:
    g = nominal_optimum(robot, robot.Mgl * rng.uniform(1.2, 8.0))
    return Gains(g.f1 * rng.uniform(0.7, 1.3), g.f2 * rng.uniform(0.7, 1.3),
                 g.k * rng.uniform(0.7, 1.3))


# ------------------------------------------------------------------------------------------
# The model: one polynomial, every path
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("ta", "ts"), LAGS)
def test_order_and_states(ta, ts):
    loop = Loop.compliant_sole(Robot.paper(), actuator=ta, sensor=ts)
    assert loop.order == 4 + (ta is not None) + (ts is not None)
    assert loop.states[:4] == ("theta", "theta_dot", "tau", "tau_dot")
    assert loop.quartic == (ta is None and ts is None)
    assert len(loop.numerators(PAPER_GAINS, 1000.0)) == loop.order + 1


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(LAGS))
def test_numerators_equal_faddeev_leverrier_exactly(seed, lags):
    rng = random.Random(seed)
    robot = random_robot(rng)
    gains = _gains(robot, rng)
    loop = Loop.compliant_sole(robot, actuator=lags[0], sensor=lags[1])
    K = mpq(robot.Mgl * rng.uniform(1.05, 20.0))
    x = loop.coordinates(K, convert=mpq)
    fl = faddeev_leverrier(loop.model.closed_loop_matrix(x, *(mpq(v) for v in gains.as_tuple())))
    nu = loop.numerators(gains, K, convert=mpq)
    assert [c / nu[0] for c in nu] == list(fl)


@pytest.mark.parametrize(("ta", "ts"), LAGS)
@pytest.mark.parametrize("K", [600.0, 1000.0, 10000.0])
def test_roots_match_python_control_feedback(ta, ts, K):
    import control

    r = Robot.paper()
    loop = Loop.compliant_sole(r, actuator=ta, sensor=ts)
    s = control.tf("s")
    a1, a2, b1 = -K * r.Mgl / r.J, (r.Mgl - K) / r.J, K * r.J1 / r.J
    torque = (a1 + b1 * s**2) / (s**2 * (s**2 - a2))
    Fa = 1 / (ta * s + 1) if ta else 1
    Fs = 1 / (ts * s + 1) if ts else 1
    L = PAPER_GAINS.k * Fa * ((PAPER_GAINS.f1 + PAPER_GAINS.f2 * s) / s**2 + Fs * torque)
    poles = control.poles(control.minreal(control.feedback(L, 1), verbose=False))
    ours = loop.roots(PAPER_GAINS, K)
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(ours), rtol=1e-9,
                               atol=1e-9)
    eig = np.linalg.eigvals(loop.state_matrix(PAPER_GAINS, K))
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(ours), rtol=1e-9, atol=1e-9)
    ss = loop.ss(PAPER_GAINS, K)
    assert ss.nstates == loop.order and list(ss.state_labels) == list(loop.states)


@pytest.mark.parametrize(("ta", "ts"), LAGS)
def test_number_types_agree(ta, ts):
    """floats, numpy arrays, gmpy2 and flint rationals, CasADi and box polynomials."""
    import casadi as ca
    from flint import fmpq

    from synth.model.multipoly import Poly

    loop = Loop.compliant_sole(Robot.paper(), actuator=ta, sensor=ts)
    K = 3000.0
    ref = np.array(loop.numerators(PAPER_GAINS, K), dtype=float)
    arr = np.array([np.broadcast_to(np.asarray(c, float), (2,))[1] for c in loop.numerators(
        PAPER_GAINS, np.array([1000.0, K]))])
    exact = np.array([float(c) for c in loop.numerators(PAPER_GAINS, mpq(K), convert=mpq)])
    flint = np.array([float(c.p) / float(c.q) for c in loop.numerators(
        PAPER_GAINS, fmpq(3000), convert=lambda v: fmpq(*float(v).as_integer_ratio()))])
    sym = ca.SX.sym("K")
    f = ca.Function("f", [sym], [ca.vertcat(*loop.numerators(PAPER_GAINS, sym))])
    cas = np.array(f(K)).ravel()
    x = loop.coordinates(Poly.affine(K, 2 * K, 0, 1), convert=lambda v: Poly.constant(v, 1))
    f1, f2, k = PAPER_GAINS.as_tuple()
    box = np.array([float(p.at_vertex((0,))) for p in loop.model.numerators(
        x, k * f1, k * f2, k)])
    for other in (arr, exact, flint, cas, box):
        np.testing.assert_allclose(other, ref, rtol=1e-13)


def test_quartic_fast_path_is_the_generic_model():
    """The paper's loop takes polynomials.closed_loop_numerators; the lag formula with no lag
    factor gives the same coefficients."""
    loop = Loop.paper()
    x = loop.coordinates(mpq(2500), convert=mpq)
    f1, f2, k = (mpq(v) for v in PAPER_GAINS.as_tuple())
    fast = loop.model.numerators(x, k * f1, k * f2, k)
    fl = faddeev_leverrier(loop.model.closed_loop_matrix(x, f1, f2, k))
    assert [c / fast[0] for c in fast] == list(fl)


def test_roots_decay_damping_one_convention():
    r = np.array([[-1.0 + 0j, 0.0 + 0j, 2.0 + 0j, -1.0 + 1.0j]])
    np.testing.assert_allclose(damping_ratios(r), [[1.0, 0.0, -1.0, 1 / math.sqrt(2)]])
    assert decay_rates_of(r)[0] == -2.0
    c = np.poly([-1.0, -2.0, -3.0])
    np.testing.assert_allclose(np.sort(polynomial_roots(c).real), [-3.0, -2.0, -1.0])


def test_decay_bounds():
    loop = Loop.paper()
    assert loop.decay_bound(PAPER_IV) == pytest.approx(3.184205554, rel=1e-9)
    lag = Loop.compliant_sole(Robot.paper(), actuator=0.02)
    assert lag.decay_bound(PAPER_IV) == pytest.approx(1 / (5 * 0.02))
    assert Loop.compliant_sole(Robot.paper(), sensor=0.01).decay_bound(PAPER_IV) is None


def test_loop_validation():
    with pytest.raises(ParameterError, match="needs values"):
        Loop(CompliantSole(actuator_lag=True), (("M", 1.0),))
    with pytest.raises(ParameterError, match="positive"):
        Loop.compliant_sole(Robot.paper(), actuator=-0.01)
    with pytest.raises(InfeasibleIntervalError, match="Mgl"):
        certify_interval(Loop.compliant_sole(Robot.paper(), actuator=0.01), PAPER_GAINS,
                         StiffnessInterval(400.0, 1000.0))


# ------------------------------------------------------------------------------------------
# Hurwitz tools
# ------------------------------------------------------------------------------------------


def test_hurwitz_tools_known_answers():
    from flint import fmpq_poly

    q = [1, 3, 5, 4, 2]  # a quartic: D3 = q3 q2 q1 - q1^2 - q3^2 q0
    assert hurwitz_determinant([mpq(c) for c in q], 3) == 3 * 5 * 4 - 16 - 9 * 2
    assert lienard_chipart_failure([mpq(c) for c in q]) is None
    assert lienard_chipart_failure([mpq(c) for c in (1, 1, 1, 5)]) == "D2"
    assert bareiss_determinant([[mpq(0), mpq(1)], [mpq(1), mpq(0)]]) == -1
    np.testing.assert_allclose(taylor_shift_matrix(4, 0.7) @ np.array(q, float),
                               taylor_shift(tuple(float(c) for c in q), 0.7))
    t = fmpq_poly([0, 1])
    assert has_root_in((t - fmpq_poly([1]) / 3) * (t - fmpq_poly([2]) / 3) + fmpq_poly([1]) / 100)
    assert not has_root_in((t - fmpq_poly([1]) / 2) ** 2 + fmpq_poly([1]) / 10**12)
    assert has_root_in((t - fmpq_poly([1]) / 2) ** 2)


# ------------------------------------------------------------------------------------------
# The certificate: generic path = quartic fast path, and sound for orders 3 to 6
# ------------------------------------------------------------------------------------------


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_generic_certificate_equals_the_quartic_fast_path(seed):
    rng = random.Random(seed)
    robot = random_robot(rng)
    lo = robot.Mgl * rng.uniform(1.05, 5.0)
    iv = StiffnessInterval(lo, lo * math.exp(rng.uniform(0.0, math.log(30.0))))
    gains = _gains(robot, rng)
    fast = certify_interval(robot, gains, iv)
    generic = certify_interval(robot, gains, iv, path="generic")
    assert fast.method == METHOD and generic.method == GENERIC_METHOD
    # both brackets hold the true worst-case rate: they overlap, and each is 1e-13 wide
    scale = abs(fast.decay_rate) + robot.foot_mode(iv.K_min)
    assert generic.decay_rate <= fast.refuted_rate and fast.decay_rate <= generic.refuted_rate
    assert generic.decay_rate == pytest.approx(fast.decay_rate, abs=1e-11 * scale)


def _order3_model() -> MatrixModel:
    """A user's loop: a third-order plant with entries polynomial in (K, p) and the gains."""

    def matrix(x, f1, f2, k):
        K, p, q = x["K"], x["p"], x["q"]
        return [[0 * K, 1 + 0 * K, 0 * K],
                [0 * K, 0 * K, 1 + 0 * K],
                [-k * f1 * K, -k * f2 - p, -k - q * K]]

    return MatrixModel(name="user-third-order", state_names=("x1", "x2", "x3"),
                       parameter_specs=(
                           ParameterSpec("p", "1/s", "a damping", 1e-6, 1e6),
                           ParameterSpec("q", "1/(N m s)", "a stiffness leak", 1e-9, 1.0)),
                       matrix=matrix, K_degree_bound=1)


def _polyroots(c: list) -> list:
    """50-digit roots of the polynomial with coefficients ``c`` (highest power first)."""
    try:
        return mpmath.polyroots(c[::-1], maxsteps=400, extraprec=200, asc=True)
    except TypeError:  # mpmath < 1.4 takes the highest power first only
        return mpmath.polyroots(c, maxsteps=400, extraprec=200)


def _mp_worst(loop: Loop, gains: Gains, Ks: np.ndarray) -> float:
    """Worst decay rate over the K grid from 50-digit roots of the exact coefficients."""
    worst = math.inf
    with mpmath.workdps(50):
        for K in Ks:
            c = [mpmath.mpf(float(v.numerator)) / mpmath.mpf(float(v.denominator))
                 if hasattr(v, "numerator") else mpmath.mpf(v)
                 for v in loop.numerators(gains, mpq(float(K)), convert=mpq)]
            roots = _polyroots(c)
            worst = min(worst, float(-max(mpmath.re(z) for z in roots)))
    return worst


def _soundness(case: str, n_K: int) -> None:
    rng = random.Random(hash(case) % 2**32)
    if case == "order3":
        loop = Loop.of(_order3_model(), {"p": 2.0, "q": 0.001})
        gains = Gains(3.0, 2.0, 1.5)
        iv = StiffnessInterval(0.5, 5.0)
    else:
        ta = {"order4": None, "order5a": 0.015, "order5s": None, "order6": 0.01}[case]
        ts = {"order4": None, "order5a": None, "order5s": 0.01, "order6": 0.005}[case]
        loop = Loop.compliant_sole(Robot.paper(), actuator=ta, sensor=ts)
        gains = Gains(*(v * rng.uniform(0.9, 1.1) for v in PAPER_GAINS.as_tuple()))
        iv = PAPER_IV
    cert = certify_interval(loop, gains, iv, path="generic")
    assert cert.loop == loop and cert.method == GENERIC_METHOD
    Ks = np.unique(np.concatenate([np.linspace(iv.K_min, iv.K_max, n_K),
                                   [cert.worst_case_K]]))
    worst = _mp_worst(loop, gains, Ks)
    assert cert.decay_rate <= worst + 1e-12 * (1 + abs(worst))
    # and it is tight: the refuted rate is within the bracket of the sampled worst
    assert cert.refuted_rate >= cert.decay_rate
    assert worst - cert.decay_rate <= 1e-3 * (1 + abs(worst))


CASES = ["order3", "order4", "order5a", "order5s", "order6"]


@pytest.mark.parametrize("case", CASES)
def test_generic_certificate_never_beats_50_digit_roots(case):
    _soundness(case, 12)


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_generic_certificate_never_beats_50_digit_roots_dense(case):
    _soundness(case, 400)


@pytest.mark.parametrize(("ta", "expected"), [(0.002, 2.44), (0.01, 2.14), (0.02, 1.25),
                                              (0.03, 0.06), (0.055, -1.6)])
def test_actuator_lag_erodes_the_paper_optimum(ta, expected):
    """The numbers of the issue: the 3.126 optimum with a first-order actuator lag."""
    cert = certify_interval(Loop.compliant_sole(Robot.paper(), actuator=ta), PAPER_GAINS,
                            PAPER_IV)
    assert cert.decay_rate == pytest.approx(expected, abs=0.01)
    assert cert.robustly_stable == (expected > 0)


@pytest.mark.parametrize(("ts", "expected"), [(0.01, 1.98), (0.03, 0.52)])
def test_sensor_lag_erodes_the_paper_optimum(ts, expected):
    cert = certify_interval(Loop.compliant_sole(Robot.paper(), sensor=ts), PAPER_GAINS,
                            PAPER_IV)
    assert cert.decay_rate == pytest.approx(expected, abs=0.01)


def test_generic_nominal_interval():
    loop = Loop.compliant_sole(Robot.paper(), actuator=0.01)
    cert = certify_interval(loop, PAPER_GAINS, StiffnessInterval(3000.0, 3000.0))
    rate = float(np.min(loop.decay_rates(PAPER_GAINS, [3000.0])))
    assert cert.decay_rate == pytest.approx(rate, rel=1e-9)
