"""Time responses (issue 10): the linear path against independent solutions, the nonlinear model
against its linearisation, metrics on closed forms, the [foot] table and the foot limits against
a brute-force scan over K."""

from __future__ import annotations

import itertools
import math
import random

import numpy as np
import pytest

from synth.analysis.time_response import (
    Disturbance,
    FootLimits,
    ResponseMetrics,
    TimeResponse,
    expm_stack,
    foot_limits,
    lag_corners,
    linear_states,
    loop_foot_limits,
    loop_response,
    lti_response,
    response_metrics,
    time_response,
)
from synth.errors import ParameterError, ProblemFileError, SolverError
from synth.model.loop import Loop
from synth.model.nonlinear import (
    nonlinear_equilibrium,
    nonlinear_rhs,
    simulate_loop_nonlinear,
    simulate_nonlinear,
    torque_input_matrix,
)
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.plant import closed_loop_matrix
from synth.problem import Problem, load_problem, problem_from_dict
from synth.problem.foot import Foot
from tests.conftest import random_problem

PAPER = Robot.paper()
PROBLEM = Problem.paper()
LOOP = Loop.paper()
BEST = Gains(f1=1458.4923664146488, f2=619.5665559732105, k=0.020371711800873698)
"""The synthesized gains of the paper's case (certified 3.126414 1/s on [1000, 10000])."""
INTERIOR = Gains(f1=3000.0, f2=600.0, k=0.01)
"""Gains whose worst push lies inside [1000, 1e5] (about K = 14800), not at an end."""
FOOT = Foot(heel=0.05, toe=0.15)

DISTURBANCES = [Disturbance(push=0.1), Disturbance(tilt=0.02), Disturbance(torque=10.0),
                Disturbance(push=-0.05, tilt=0.01, torque=-5.0)]


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# --- disturbances and arguments ---------------------------------------------------------------

def test_disturbance_defaults_and_validation():
    d = Disturbance()
    assert d.is_zero and d.push == d.tilt == d.torque == 0.0
    assert Disturbance(push=1).push == 1.0
    np.testing.assert_array_equal(Disturbance(push=0.2, tilt=0.1).initial_state(),
                                  [0.1, 0.2, 0.0, 0.0])
    assert Disturbance(push=0.1, torque=2.0).scaled(2.0) == Disturbance(push=0.2, torque=4.0)
    with pytest.raises(ParameterError, match="push"):
        Disturbance(push="fast")
    with pytest.raises(ParameterError, match="finite"):
        Disturbance(tilt=math.inf)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"model": "exact"}, "model must be one of"),
    ({"duration": 0.0}, "duration"),
    ({"duration": math.nan}, "duration"),
    ({"samples": 1}, "samples"),
    ({"samples": 10.0}, "samples"),
    ({"disturbance": 0.1}, "Disturbance"),
])
def test_time_response_rejects_bad_arguments(kwargs, match):
    args = {"disturbance": Disturbance(push=0.1), **kwargs}
    with pytest.raises(ParameterError, match=match):
        time_response(PROBLEM, BEST, 1000.0, **args)


def test_time_response_rejects_bad_K_and_types():
    with pytest.raises(ParameterError, match="positive"):
        time_response(PROBLEM, BEST, 0.0, disturbance=Disturbance(push=0.1))
    with pytest.raises(ParameterError, match="takes a Problem first, got str"):
        time_response("paper", BEST, 1000.0, disturbance=Disturbance(push=0.1))
    with pytest.raises(ParameterError, match="Gains"):
        time_response(PROBLEM, (1.0, 2.0, 3.0), 1000.0, disturbance=Disturbance(push=0.1))
    with pytest.raises(TypeError):
        time_response(PROBLEM, BEST, 1000.0, disturbance=Disturbance(push=0.1), rtol=1e-3)


def test_result_is_frozen_and_read_only():
    r = time_response(PROBLEM, BEST, 1000.0, disturbance=Disturbance(push=0.1), samples=101)
    assert isinstance(r, TimeResponse) and isinstance(r.metrics, ResponseMetrics)
    with pytest.raises(ValueError, match="read-only"):
        r.theta[0] = 1.0
    with pytest.raises(AttributeError):
        r.K = 2.0
    assert r.t.shape == r.theta.shape == r.zmp.shape == (101,)
    assert set(r.columns()) == {"t", "theta", "phi", "zmp", "acceleration", "ankle_torque",
                                "command"}
    np.testing.assert_array_equal(r.command, r.acceleration)   # continuous, no actuator lag
    rec = r.summary()
    assert rec["K"] == 1000.0 and rec["model"] == "linear" and rec["push"] == 0.1
    assert rec["peak_zmp_front"] == r.metrics.peak_zmp_front
    assert rec["period"] is None and rec["ta"] is None and rec["ts"] is None
    assert rec["holds_over"] == "continuous controller" and not r.sampled
    assert rec["decay_rate"] == pytest.approx(3.126414, abs=1e-6)   # at K_min, the worst K


def test_zero_disturbance_is_zero():
    r = time_response(PROBLEM, BEST, 3000.0, disturbance=Disturbance(), model="nonlinear",
                      samples=11)
    assert not np.any(r.theta) and not np.any(r.zmp)
    assert r.metrics.settling_time == 0.0 and r.metrics.overshoot == 0.0


# --- the linear path ------------------------------------------------------------------------

@pytest.mark.parametrize("K", [1000.0, 3000.0, 10000.0])
@pytest.mark.parametrize("dist", DISTURBANCES, ids=["push", "tilt", "torque", "mixed"])
def test_linear_matches_matrix_exponential_to_1e_8(K, dist):
    """python-control's response against ``expm`` evaluated at each sample (no stepping)."""
    r = time_response(PROBLEM, BEST, K, disturbance=dist, duration=10.0, samples=2001)
    x = linear_states(LOOP, BEST, K, dist, r.t)
    assert _rel(r.theta, x[0]) < 1e-8
    assert _rel(r.zmp, -x[2] / (PAPER.M * PAPER.g)) < 1e-8
    assert _rel(r.phi, -x[2] / K) < 1e-8
    u = -BEST.k * (BEST.f1 * x[0] + BEST.f2 * x[1] + x[2])
    assert _rel(r.acceleration, u) < 1e-8


@pytest.mark.parametrize("order", [4, 5, 6])
@pytest.mark.parametrize("u", [0.0, -3.5])
def test_lti_response_is_python_controls_algorithm_to_the_bit(order, u):
    """The report's linear simulation (no python-control import) against python-control's
    ``initial_response`` / ``forced_response``: the same numbers, bit for bit."""
    import control

    rng = np.random.default_rng(order)
    A = rng.normal(size=(order, order)) - 2.0 * np.eye(order)
    B, C, D = rng.normal(size=(order, 1)), rng.normal(size=(3, order)), rng.normal(size=(3, 1))
    t, x0 = np.linspace(0.0, 5.0, 1001), rng.normal(size=order)
    sys = control.ss(A, B, C, D)
    ref = (control.initial_response(sys, T=t, X0=x0) if u == 0.0 else
           control.forced_response(sys, T=t, U=np.full(t.size, u), X0=x0))
    y, x = lti_response(A, B, C, D, t, x0, u)
    assert np.array_equal(y, np.asarray(ref.outputs).reshape(3, t.size))
    assert np.array_equal(x, np.asarray(ref.states).reshape(order, t.size))


@pytest.mark.parametrize("dist", DISTURBANCES[:3], ids=["push", "tilt", "torque"])
def test_linear_matches_solve_ivp_to_1e_8(dist):
    """python-control against a Runge-Kutta integration of x' = A x + E d at rtol 1e-13."""
    from scipy.integrate import solve_ivp

    K = 10000.0
    A = closed_loop_matrix(PAPER, BEST, K)
    e = torque_input_matrix(PAPER, K)[:, 0] * dist.torque
    r = time_response(PROBLEM, BEST, K, disturbance=dist, duration=6.0, samples=1201)
    sol = solve_ivp(lambda t, x: A @ x + e, (0.0, 6.0), dist.initial_state(), method="DOP853",
                    t_eval=r.t, rtol=1e-13, atol=1e-16)
    assert _rel(r.theta, sol.y[0]) < 1e-8
    assert _rel(r.zmp, -sol.y[2] / (PAPER.M * PAPER.g)) < 1e-8


def test_linear_matches_on_random_robots():
    rng = random.Random(3)
    from synth.analysis.decay import nominal_optimum

    for _ in range(4):
        problem = random_problem(rng)
        K = problem.interval.K_min
        gains = nominal_optimum(problem.robot, K)
        dist = Disturbance(push=0.1, torque=1.0)
        r = time_response(problem, gains, K, disturbance=dist, duration=5.0, samples=501)
        x = linear_states(problem.loop, gains, K, dist, r.t)
        assert _rel(r.theta, x[0]) < 1e-8


def test_linear_ankle_torque_and_final_value():
    """Ankle torque tau = tau_bar + (J2/K) tau_bar_ddot, checked by differentiating tau_bar;
    the torque step's final theta is d K / (f1 (K - Mgl) - Mgl K)."""
    K, d = 3000.0, 10.0
    r = time_response(PROBLEM, BEST, K, disturbance=Disturbance(torque=d), duration=10.0,
                      samples=20001)
    tau_bar = -r.zmp * PAPER.M * PAPER.g
    dd = np.gradient(np.gradient(tau_bar, r.t), r.t)
    expected = tau_bar + PAPER.J2 / K * dd
    inner = slice(10, -10)
    assert np.max(np.abs(r.ankle_torque[inner] - expected[inner])) < 1e-4 * np.max(
        np.abs(r.ankle_torque))
    theta_final = d * K / (BEST.f1 * (K - PAPER.Mgl) - PAPER.Mgl * K)
    assert r.metrics.theta_final == pytest.approx(theta_final, rel=1e-12)
    assert r.theta[-1] == pytest.approx(theta_final, rel=1e-9)


def test_paper_push_settles_as_reported():
    """The issue's numbers: a 0.1 rad/s push settles to 2 % at K_min in 3.43 s."""
    r = time_response(PROBLEM, BEST, 1000.0, disturbance=Disturbance(push=0.1))
    assert r.metrics.settling_time == pytest.approx(3.434, abs=2e-3)
    assert r.metrics.peak_acceleration == pytest.approx(BEST.k * BEST.f2 * 0.1, rel=1e-12)


# --- the nonlinear model --------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(4))
def test_nonlinear_linearises_to_eq_14_on_random_robots(seed):
    """The same check on random robots, at a random K of their interval."""
    from synth.analysis.decay import nominal_optimum

    rng = random.Random(100 + seed)
    problem = random_problem(rng)
    robot = problem.robot
    K = rng.uniform(problem.interval.K_min, problem.interval.K_max)
    gains = nominal_optimum(robot, problem.interval.K_min)
    rhs = nonlinear_rhs(robot, gains, K)
    h = 1e-7
    jac = np.column_stack([(np.array(rhs(0.0, h * e)) - np.array(rhs(0.0, -h * e))) / (2 * h)
                           for e in np.eye(4)])
    T = np.diag([1.0, 1.0, -K, -K])
    A = closed_loop_matrix(robot, gains, K)
    np.testing.assert_allclose(T @ jac @ np.linalg.inv(T), A, rtol=1e-6,
                               atol=1e-6 * np.abs(A).max())


@pytest.mark.parametrize("K", [1000.0, 10000.0])
def test_nonlinear_linearises_to_eq_14(K):
    """Finite-difference Jacobian of Eq. 9-10 at rest, in coordinates (theta, theta_dot,
    tau_bar = -K phi, tau_bar_dot), equals the closed-loop matrix of Eq. 14 (a2 corrected),
    and the torque column equals torque_input_matrix."""
    rhs = nonlinear_rhs(PAPER, BEST, K)
    h = 1e-7
    jac = np.column_stack([(np.array(rhs(0.0, h * e)) - np.array(rhs(0.0, -h * e))) / (2 * h)
                           for e in np.eye(4)])
    T = np.diag([1.0, 1.0, -K, -K])
    A = closed_loop_matrix(PAPER, BEST, K)
    np.testing.assert_allclose(T @ jac @ np.linalg.inv(T), A, rtol=1e-6,
                               atol=1e-6 * np.abs(A).max())
    col = (np.array(nonlinear_rhs(PAPER, BEST, K, torque=1.0)(0.0, np.zeros(4)))
           - np.array(rhs(0.0, np.zeros(4))))
    np.testing.assert_allclose(T @ col, torque_input_matrix(PAPER, K)[:, 0], rtol=1e-12)


@pytest.mark.parametrize("K", [1000.0, 10000.0])
def test_nonlinear_tolerances_are_converged(K):
    """Default tolerances (1e-10) against a hundredfold tighter run: same response to 1e-8."""
    dist = Disturbance(push=0.1)
    t = np.linspace(0.0, 10.0, 2001)
    lin = time_response(PROBLEM, BEST, K, disturbance=dist, model="linear")
    scale = np.array([np.abs(lin.theta).max(), 0.1, np.abs(lin.phi).max(),
                      np.abs(np.gradient(lin.phi, lin.t)).max()])
    x0 = dist.initial_state()
    default = simulate_nonlinear(PAPER, BEST, K, x0, t, scale=scale)
    tight = simulate_nonlinear(PAPER, BEST, K, x0, t, scale=scale, rtol=1e-12,
                               atol_scale=1e-12)
    for i in range(4):
        assert _rel(default[i], tight[i]) < 1e-8
    r = time_response(PROBLEM, BEST, K, disturbance=dist, model="nonlinear")
    assert _rel(r.theta, tight[0]) < 1e-8


@pytest.mark.parametrize("K", [1000.0, 10000.0])
@pytest.mark.parametrize("kind", ["push", "tilt"])
def test_nonlinear_converges_to_linear_like_push_squared(K, kind):
    """Relative gap max|nl - lin| / max|lin| at three sizes v, v/2, v/4: it shrinks, by a factor
    4 +- 10 % per halving (the sin x - x term is cubic, so the relative error is O(v^2))."""
    base = {"push": 0.2, "tilt": 0.06}[kind]
    errors = []
    for v in (base, base / 2, base / 4):
        dist = Disturbance(**{kind: v})
        lin = time_response(PROBLEM, BEST, K, disturbance=dist)
        nl = time_response(PROBLEM, BEST, K, disturbance=dist, model="nonlinear")
        errors.append(max(_rel(nl.theta, lin.theta), _rel(nl.zmp, lin.zmp)))
    assert errors[0] > errors[1] > errors[2] > 0.0
    for a, b in itertools.pairwise(errors):
        assert 3.6 < a / b < 4.4
    assert errors[0] < 0.05


def test_nonlinear_torque_step_settles_at_its_equilibrium():
    K, d = 3000.0, 40.0
    r = time_response(PROBLEM, BEST, K, disturbance=Disturbance(torque=d), model="nonlinear",
                      duration=15.0)
    theta, phi = nonlinear_equilibrium(PAPER, BEST, K, torque=d)
    assert r.metrics.theta_final == theta
    assert r.theta[-1] == pytest.approx(theta, rel=1e-7)
    assert PAPER.Mgl * math.sin(theta + phi) - K * phi + d == pytest.approx(0.0, abs=1e-9)
    assert phi == pytest.approx(BEST.f1 * theta / K, rel=1e-14)
    assert nonlinear_equilibrium(PAPER, BEST, K) == (0.0, 0.0)


def test_nonlinear_failure_is_a_solver_error():
    with pytest.raises(SolverError, match="scales"):
        simulate_nonlinear(PAPER, BEST, 1000.0, np.zeros(4), np.linspace(0, 1, 3),
                           scale=np.array([1.0, 0.0, 1.0, 1.0]))
    unstable = Gains(f1=100.0, f2=10.0, k=0.02)
    with pytest.raises(SolverError, match="not finite"), np.errstate(all="ignore"):
        time_response(PROBLEM, unstable, 1000.0, disturbance=Disturbance(push=0.5),
                      duration=1e4, samples=1001)


# --- metrics on closed forms ----------------------------------------------------------------

def test_first_order_settling_time():
    """e^{-t/T} from its peak at t = 0: 2 % settling at T ln 50, no overshoot."""
    T = 0.7
    t = np.linspace(0.0, 10.0, 100001)
    m = response_metrics(t, np.exp(-t / T), np.zeros_like(t), np.zeros_like(t))
    assert m.settling_time == pytest.approx(T * math.log(50.0), abs=1e-7)
    assert m.overshoot == 0.0


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.7])
def test_second_order_step_overshoot(zeta):
    """Step response of w^2/(s^2 + 2 zeta w s + w^2): overshoot exp(-pi zeta / sqrt(1-zeta^2));
    its 2 % settling time lies inside the envelope bound ln(50 / sqrt(1 - zeta^2)) / (zeta w)."""
    w = 2.0
    wd = w * math.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 60.0, 200001)
    y = 1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                     * np.sin(wd * t))
    m = response_metrics(t, y, np.zeros_like(t), np.zeros_like(t), theta_final=1.0)
    assert m.overshoot == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)),
                                        rel=1e-6)
    bound = math.log(50.0 / math.sqrt(1 - zeta**2)) / (zeta * w)
    assert bound - math.pi / wd < m.settling_time <= bound
    # the response is inside the band after the settling time and outside just before
    after = t > m.settling_time + 1e-3
    assert np.all(np.abs(y[after] - 1.0) <= 0.02)


def test_peaks_of_a_damped_sine():
    """zmp = 0.1 e^{-a t} sin t: front peak at tan t = 1/a, back peak one half-period later;
    peaks refined between coarse samples (dt = 0.05) to 1e-5, ten times
    better than the bare samples."""
    a = 0.3
    t = np.linspace(0.0, 30.0, 601)
    zmp = 0.1 * np.exp(-a * t) * np.sin(t)
    t1 = math.atan(1 / a)
    front = 0.1 * math.exp(-a * t1) * math.sin(t1)
    back = 0.1 * math.exp(-a * (t1 + math.pi)) * math.sin(t1)
    acc = -3.0 * np.exp(-t)
    m = response_metrics(t, np.zeros_like(t), zmp, acc)
    assert m.peak_zmp_front == pytest.approx(front, rel=1e-5)
    assert m.peak_zmp_back == pytest.approx(back, rel=1e-5)
    assert abs(m.peak_zmp_front - front) < 0.1 * abs(zmp.max() - front)
    assert m.peak_acceleration == 3.0
    assert m.settling_time == 0.0


def test_push_like_overshoot_and_not_settled():
    """A hump then a back-swing of a third of it; a response still outside the band at the end
    has not settled (inf)."""
    t = np.linspace(0.0, 20.0, 20001)
    theta = np.exp(-0.5 * t) * np.sin(t) * (t < math.pi) + (t >= math.pi) * (
        -np.exp(-0.5 * t) * np.sin(t - math.pi) / 3.0 * math.exp(0.5 * math.pi))
    m = response_metrics(t, theta, np.zeros_like(t), np.zeros_like(t))
    t1 = math.atan(2.0)
    hump = math.exp(-0.5 * t1) * math.sin(t1)
    swing = math.exp(-0.5 * t1) * math.sin(t1) / 3.0
    assert m.overshoot == pytest.approx(swing / hump, rel=1e-4)
    growing = response_metrics(t, np.exp(0.1 * t), np.zeros_like(t), np.zeros_like(t))
    assert growing.settling_time == math.inf
    assert ResponseMetrics(1.0, 0.0, 0.1, 0.0, 2.0).as_dict()["peak_zmp_front"] == 0.1


# --- plotting -------------------------------------------------------------------------------

def test_plot_returns_a_figure_and_overlays():
    import matplotlib

    matplotlib.use("Agg")
    r = time_response(PROBLEM, BEST, 1000.0, disturbance=Disturbance(push=0.1), samples=201)
    fig = r.plot(foot=FOOT)
    assert len(fig.axes) == 2
    nl = time_response(PROBLEM, BEST, 1000.0, disturbance=Disturbance(push=0.1), samples=201,
                       model="nonlinear")
    assert nl.plot(ax=fig.axes) is fig
    assert len(fig.axes[0].lines) == 2
    fig3 = r.plot(quantities=("phi", "acceleration", "ankle_torque"))
    assert len(fig3.axes) == 3
    with pytest.raises(ParameterError, match="quantities"):
        r.plot(quantities=("speed",))
    with pytest.raises(ParameterError, match="one Axes per quantity"):
        r.plot(ax=fig.axes[:1])
    import matplotlib.pyplot as plt

    plt.close("all")


# --- the [foot] table -----------------------------------------------------------------------

TABLES = {"robot": {"M": 50.0, "g": 9.8, "l": 1.0, "J1": 50.0, "J2": 0.3},
          "stiffness": {"K_min": 1000.0, "K_max": 10000.0}}


def test_foot_table_is_read():
    p = problem_from_dict({**TABLES, "foot": {"heel": 0.05, "toe": 0.15}})
    assert p.foot == FOOT
    assert problem_from_dict(TABLES).foot is None
    assert FOOT.length == pytest.approx(0.2)
    assert FOOT.contains(0.15) and FOOT.contains(-0.05) and not FOOT.contains(-0.0500001)
    paper_foot = load_problem("problems/paper_foot.toml")
    assert paper_foot.foot == FOOT and paper_foot.interval == Problem.paper().interval
    assert paper_foot.robot == PAPER


@pytest.mark.parametrize(("table", "error", "match"), [
    ({"heel": 0.05}, ProblemFileError, "missing key 'toe'"),
    ({"toe": 0.05}, ProblemFileError, "missing key 'heel'"),
    ({"heel": 0.05, "toe": 0.15, "width": 0.1}, ProblemFileError, "unknown key 'width'"),
    ({"heel": 0.0, "toe": 0.15}, ParameterError, r"heel must be a distance in \[0.001, 5\] m"),
    ({"heel": 0.05, "toe": -0.1}, ParameterError, r"toe must be a distance in \[0.001, 5\] m"),
    ({"heel": 0.05, "toe": 15.0}, ParameterError, r"in \[0.001, 5\] m"),
    ({"heel": "5 cm", "toe": 0.15}, ParameterError, "must be a number"),
    ({"heel": True, "toe": 0.15}, ParameterError, "must be a number"),
    ({"heel": math.nan, "toe": 0.15}, ParameterError, "finite"),
    (0.2, ProblemFileError, r"\[foot\] must be a table"),
])
def test_foot_table_errors(table, error, match):
    with pytest.raises(error, match=match):
        problem_from_dict({**TABLES, "foot": table}, where="f.toml")


def test_problem_foot_must_be_a_foot():
    with pytest.raises(ParameterError, match="Foot"):
        Problem(PAPER, StiffnessInterval(1000.0, 10000.0), foot=(0.05, 0.15))


# --- foot limits ----------------------------------------------------------------------------

def _brute_force(robot, gains, Ks, foot, horizon, dt):
    """Per-direction limits on a dense K grid from bare samples every ``dt`` of the exact
    one-step propagator (no refinement in t or K): at most optimistic by the sampling error."""
    T = np.stack([np.diag([1.0, 1.0, K, K]) for K in Ks])
    A = np.stack([closed_loop_matrix(robot, gains, K) for K in Ks])
    step = expm_stack(np.linalg.inv(T) @ A @ T * dt)
    Z = np.zeros((len(Ks), 4, 2))
    Z[:, 1, 0] = 1.0   # unit push
    Z[:, 0, 1] = 1.0   # unit tilt
    front = np.zeros((len(Ks), 2))
    back = np.zeros((len(Ks), 2))
    for _ in range(math.ceil(horizon / dt)):
        Z = step @ Z
        zmp = -Z[:, 2, :] * Ks[:, None] / (robot.M * robot.g)
        front = np.maximum(front, zmp)
        back = np.maximum(back, -zmp)
    with np.errstate(divide="ignore"):
        cols = []
        for c in range(2):
            F, B = front[:, c], back[:, c]
            cols += [np.minimum(foot.toe / F, foot.heel / B),
                     np.minimum(foot.toe / B, foot.heel / F)]
    return np.column_stack(cols)


def test_expm_stack_matches_scipy():
    from scipy.linalg import expm

    rng = np.random.default_rng(5)
    M = rng.normal(size=(6, 5, 5)) * np.array([0.01, 0.3, 1.0, 3.0, 10.0, 30.0])[:, None, None]
    ref = np.stack([expm(m) for m in M])
    np.testing.assert_allclose(expm_stack(M), ref, rtol=1e-11, atol=1e-13 * np.abs(ref).max())


@pytest.fixture(scope="module")
def paper_limits() -> FootLimits:
    return loop_foot_limits(LOOP, BEST, StiffnessInterval(1000.0, 10000.0), FOOT)


@pytest.fixture(scope="module")
def interior_limits() -> FootLimits:
    return loop_foot_limits(LOOP, INTERIOR, StiffnessInterval(1000.0, 100000.0), FOOT,
                       confirm_nonlinear=False)


@pytest.mark.parametrize("case", ["paper", pytest.param("interior", marks=pytest.mark.slow)])
def test_foot_limits_match_brute_force(case, request):
    """A 5x denser K grid (1001 points) with bare samples every 0.5 ms: no K of it is worse
    than the reported limit (beyond 1e-6), and the worst of them is within 1e-4 of it (the
    samples' own optimism is below 3e-5)."""
    fl = request.getfixturevalue(f"{case}_limits")  # the interior one only when it runs
    gains, iv = ((BEST, StiffnessInterval(1000.0, 10000.0)) if case == "paper"
                 else (INTERIOR, StiffnessInterval(1000.0, 100000.0)))
    Ks = np.geomspace(iv.K_min, iv.K_max, 1001)
    brute = _brute_force(PAPER, gains, Ks, FOOT, fl.horizon, 5e-4)
    for col, e in enumerate(fl.limits):
        worst = brute[:, col].min()
        assert e.limit <= worst * (1 + 1e-6), (e, worst)
        assert e.limit >= worst * (1 - 1e-4), (e, worst)
        if case == "interior" and e.kind == "push" and e.direction == -1:
            assert iv.K_min * 2 < e.K < iv.K_max / 2
            assert e.K == pytest.approx(Ks[np.argmin(brute[:, col])], rel=0.02)
    assert fl.max_push == min(e.limit for e in fl.limits[:2])
    assert fl.max_tilt == min(e.limit for e in fl.limits[2:])


def test_foot_limits_paper_case(paper_limits):
    """The limit is exact at its K: a push of that size reaches the edge, 1 % more leaves."""
    fl = paper_limits
    e = fl.binding("push")
    assert (e.kind, e.direction, e.edge, e.K) == ("push", -1, "heel", 10000.0)
    assert fl.max_push == e.limit and fl.max_push_K == e.K
    assert fl.max_push == pytest.approx(FOOT.heel / e.front_per_unit, rel=1e-12)
    r = time_response(PROBLEM, BEST, e.K, disturbance=Disturbance(push=-e.limit),
                      duration=fl.horizon, samples=40001)
    assert r.metrics.peak_zmp_back == pytest.approx(FOOT.heel, rel=1e-7)
    assert r.metrics.peak_zmp_back <= FOOT.heel * (1 + 1e-9)
    r = time_response(PROBLEM, BEST, e.K, disturbance=Disturbance(push=-1.01 * e.limit),
                      duration=fl.horizon, samples=4001)
    assert r.metrics.peak_zmp_back > FOOT.heel
    assert fl.max_push == pytest.approx(0.0578544, rel=1e-5)
    assert fl.max_tilt == pytest.approx(0.0184809, rel=1e-5)
    assert "Proven" in fl.method and "Brent" in fl.method
    assert fl.scan_K.size == 201 and fl.scan_push.shape == (201,)
    assert np.all(fl.scan_push >= fl.max_push * (1 - 1e-6))


def test_foot_limits_nonlinear_confirmation(paper_limits):
    """The nonlinear model at the linear limit keeps the ZMP within 1e-3 of the edge, and its
    own limit at that K differs from the linear one by less than 1e-3 (the tilt towards the toe,
    0.055 rad, is the most nonlinear: 2.3e-4)."""
    for e in paper_limits.limits:
        use = e.nonlinear_usage(FOOT)
        assert use is not None and abs(use - 1.0) < 1e-3
        assert e.nonlinear_limit == pytest.approx(e.limit, rel=1e-3)
        f, b = (e.nonlinear_front, e.nonlinear_back)
        r = time_response(PROBLEM, BEST, e.K, model="nonlinear", duration=paper_limits.horizon,
                          disturbance=Disturbance(**{e.kind: e.direction * e.nonlinear_limit}),
                          samples=20001)
        assert max(r.metrics.peak_zmp_front / FOOT.toe,
                   r.metrics.peak_zmp_back / FOOT.heel) == pytest.approx(1.0, abs=1e-6)
        assert f >= 0.0 and b >= 0.0
    rec = paper_limits.as_dict()
    assert set(rec) >= {"max_push", "max_push_K", "max_tilt", "max_tilt_K", "method", "limits"}
    assert len(rec["limits"]) == 4 and rec["limits"][0]["nonlinear_usage"] is not None


def test_foot_limits_nominal_interval_and_unstable_gains():
    fl = loop_foot_limits(LOOP, BEST, StiffnessInterval(3000.0, 3000.0), FOOT,
                     confirm_nonlinear=False)
    assert fl.max_push_K == fl.max_tilt_K == 3000.0 and fl.scan_K.size == 1
    assert fl.limits[0].nonlinear_front is None and fl.limits[0].nonlinear_usage(FOOT) is None
    bad = loop_foot_limits(LOOP, Gains(f1=100.0, f2=10.0, k=0.02),
                           StiffnessInterval(1000.0, 2000.0), FOOT)
    assert bad.max_push == bad.max_tilt == 0.0 and "unstable" in bad.method
    with pytest.raises(ParameterError, match="Foot"):
        loop_foot_limits(LOOP, BEST, StiffnessInterval(1000.0, 2000.0), (0.05, 0.15))
    with pytest.raises(ParameterError, match="points"):
        loop_foot_limits(LOOP, BEST, StiffnessInterval(1000.0, 2000.0), FOOT, points=1)
    with pytest.raises(ParameterError, match="kind"):
        fl.binding("torque")


def test_foot_limits_plot(paper_limits):
    import matplotlib

    matplotlib.use("Agg")
    fig = paper_limits.plot()
    assert len(fig.axes) == 2
    import matplotlib.pyplot as plt

    plt.close("all")


@pytest.mark.slow
def test_bench_runs_and_passes(capsys):
    """The benchmark script, quick mode: every section prints a verdict and all pass."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "bench" / "bench_time_response.py"
    spec = importlib.util.spec_from_file_location("bench_time_response", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    code = module.main(["--quick", "--repeats", "1"])
    text = capsys.readouterr().out
    assert sum(line.startswith(("PASS ", "FAIL ")) for line in text.splitlines()) == 14
    assert code == 0, text


# --- the loop that runs: sampled controller, lags, the problem-first API ----------------------

S5 = Gains(f1=1433.6722827585988, f2=605.6447693059298, k=0.020723527156118714)
"""``synth run problems/paper_sampled_5ms.toml`` gains: certified 2.7497026548265806 1/s for the
sampled loop (T = 5 ms, delay 5 ms), ball test refuting 2.7497054 at K = 1003.7159 N m/rad."""
S5_RATE, S5_WORST_K = 2.7497026548265806, 1003.7159051303345
LAG_SETS = [{}, {"actuator": 0.02}, {"actuator": 0.02, "sensor": 0.01}]
LAG_IDS = ["no-lag", "actuator", "actuator+sensor"]


def _c2d_reference(loop, gains, K, T, d, x0, torque, periods):
    """States ``[x(t_k), u_{k-1}]`` at the sample instants by python-control: ``c2d`` (zoh) of
    the open loop over ``T - d`` and ``d`` gives ``Phi = e^{AT}``, ``Gamma0 = W(T - d) B`` and
    ``Gamma1 = e^{A(T - d)} W(d) B``; the closed loop with the held previous input as a state is
    then simulated by ``forced_response`` with the torque as input."""
    import control

    from synth.model.held import torque_column

    A, B = loop.open_loop_matrices(K)
    E = torque_column(loop, K)[:, None]
    C = loop.output_matrix(gains)
    n = loop.order

    def zoh(h):
        if h == 0.0:
            return np.eye(n), np.zeros((n, 2))
        sysd = control.c2d(control.ss(A, np.hstack([B, E]), C, 0.0), h, "zoh")
        return sysd.A, sysd.B

    Pa, Ga = zoh(T - d)
    Pb, Gb = zoh(d)
    G1 = Pa @ Gb
    Acl = np.zeros((n + 1, n + 1))
    Acl[:n, :n] = Pa @ Pb - gains.k * Ga[:, :1] @ C
    Acl[:n, n] = G1[:, 0]
    Acl[n, :n] = -gains.k * C[0]
    Bd = np.zeros((n + 1, 1))
    Bd[:n, 0] = Ga[:, 1] + G1[:, 1]
    sysd = control.ss(Acl, Bd, np.eye(n + 1), 0.0, T)
    resp = control.forced_response(sysd, T=np.arange(periods) * T, U=np.full(periods, torque),
                                   X0=np.append(x0, 0.0))
    return np.asarray(resp.states)


@pytest.mark.parametrize("lags", LAG_SETS, ids=LAG_IDS)
@pytest.mark.parametrize("delay", [0.0, 0.002, 0.005])
def test_sampled_linear_matches_c2d_at_the_samples(lags, delay):
    """The exact sampled simulation at t_k equals python-control's c2d + forced_response to
    1e-11 of each state's peak (measured: 1.3e-14), with and without lags, for a delay of 0,
    a fraction of and a whole period, after a tilt and a torque step."""
    from synth.model.held import HeldLoop

    loop = Loop.compliant_sole(PAPER, **lags)
    T, K = 0.005, 3000.0
    dist = Disturbance(tilt=0.02, push=-0.05, torque=10.0)
    x0 = dist.initial_state(loop.order)
    run = HeldLoop.of(loop, BEST, K, T, delay).simulate(x0, 3.0, torque=dist.torque)
    periods = run.pre.shape[0]
    ref = _c2d_reference(loop, BEST, K, T, delay, x0, dist.torque, periods)
    z, _ = run.at(np.arange(periods) * T)
    n = loop.order
    mine = np.vstack([z[:n], z[n]])
    rows = n if delay == 0.0 else n + 1   # with d = 0 the hold at t_k already carries u_k
    err = np.max(np.abs(mine - ref)[:rows], axis=1) / np.max(np.abs(ref)[:rows], axis=1)
    assert err.max() < 1e-11


def _held_reference(robot, gains, K, T, d, dist, ta, ts, t_out, *, nonlinear):
    """Seed Eq. 9-10 (or their linearisation) in the original coordinates ``theta, theta_dot,
    phi, phi_dot, u, tau_m``, integrated by DOP853 at rtol 1e-12 from event to event with the
    held command (the input is constant on each stretch, so the integrator never meets a
    discontinuity)."""
    from scipy.integrate import solve_ivp

    Mgl, J, J1 = robot.Mgl, robot.J, robot.J1
    sin = math.sin if nonlinear else (lambda x: x)

    def rhs(t, x, ucmd):
        th, thd, ph, phd, u, tm = x
        ua = u if ta else ucmd
        phdd = (Mgl * sin(th + ph) - K * ph - J1 * ua + dist.torque) / J
        return [thd, ua, phd, phdd, (ucmd - u) / ta if ta else 0.0,
                (-K * ph - tm) / ts if ts else 0.0]

    x = np.array([dist.tilt, dist.push, 0.0, 0.0, 0.0, 0.0])
    held = 0.0
    X = np.full((6, len(t_out)), np.nan)
    for k in range(int(t_out[-1] / T + 1e-9) + 1):
        tk = k * T
        pending = -gains.k * (gains.f1 * x[0] + gains.f2 * x[1] + (x[5] if ts else -K * x[2]))
        for a, b, u in ((tk, tk + d, held), (tk + d, tk + T, pending)):
            if b > a:
                sol = solve_ivp(rhs, (a, b), x, args=(u,), method="DOP853", rtol=1e-12,
                                atol=1e-15, dense_output=True)
                sel = np.flatnonzero((t_out >= a - 1e-12) & (t_out < b - 1e-12))
                if sel.size:
                    X[:, sel] = sol.sol(t_out[sel])
                x = sol.y[:, -1]
        held = pending
    return X


@pytest.mark.parametrize(("lags", "delay"), [({}, 0.002), ({"actuator": 0.02}, 0.005),
                                             ({"actuator": 0.02, "sensor": 0.01}, 0.0)],
                         ids=["no-lag-fraction", "actuator-period", "both-zero"])
@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_sampled_matches_piecewise_solve_ivp_between_samples(lags, delay, model):
    """Between samples (a grid that does not fall on the samples), the linear and the nonlinear
    sampled loop against DOP853 at rtol 1e-12 with the held input: 1e-9 of the peak
    (measured: 2e-14; the nonlinear torque's exponential collocation costs nothing visible)."""
    from synth.problem.implementation import Implementation

    loop = Loop.compliant_sole(PAPER, **lags)
    dist = Disturbance(push=0.2, torque=5.0)
    K, T = 1000.0, 0.005
    r = loop_response(loop, BEST, K, disturbance=dist, model=model,
                      implementation=Implementation(T, delay), duration=0.8, samples=123)
    X = _held_reference(PAPER, BEST, K, T, delay, dist, lags.get("actuator"),
                        lags.get("sensor"), r.t, nonlinear=model == "nonlinear")
    assert _rel(r.theta, X[0]) < 1e-9
    assert _rel(r.phi, X[2]) < 1e-9
    if "actuator" in lags:
        assert _rel(r.acceleration, X[4]) < 1e-9


def test_sampled_hold_is_a_staircase():
    """The command is held: constant from each switch (t_k + d) to the next, equal to
    -k y(t_k); u_{-1} = 0 until the first command takes effect. Default grid: at least four
    samples per period (8001 over 10 s at 5 ms)."""
    problem = load_problem("problems/paper_sampled_5ms.toml")
    r = time_response(problem, S5, 1000.0, disturbance=Disturbance(push=0.1))
    T, d = 0.005, 0.005
    assert r.sampled and r.t.size == 8001 and r.holds_over.startswith("sampled T = 5 ms")
    np.testing.assert_allclose(np.diff(r.hold_t), T, rtol=1e-12)
    assert r.hold_t[0] == 0.0 and r.hold_u[0] == 0.0 and r.hold_t[1] == pytest.approx(d)
    y0 = S5.f2 * 0.1   # the first sample sees only the push
    assert r.hold_u[1] == pytest.approx(-S5.k * y0, rel=1e-14)
    i = np.searchsorted(r.hold_t, r.t + 1e-9 * T, side="right") - 1   # right-continuous
    np.testing.assert_allclose(r.command, r.hold_u[i], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(r.acceleration, r.command)   # no actuator lag
    assert np.all(r.command[:4] == 0.0) and r.command[4] != 0.0
    rec = r.summary()
    assert rec["period"] == T and rec["delay"] == d and rec["decay_rate"] > S5_RATE


def test_sampled_decay_matches_the_certified_rate():
    """The envelope. At the certificate's worst K, the one-period map identified from the
    simulated samples (least squares over 60 periods of one push response) has the certified
    sampled-data decay rate: inside the certificate's proven bracket [2.7497027, 2.7497054)
    (measured 2.74970541, 1e-9 from the true rate at that K). At every K of a grid the
    simulated state times e^{alpha t}, alpha the certified rate, does not grow over 20 s. The
    period map equals synth.model.sampled's discretisation to 1e-9."""
    from synth.model.held import HeldLoop
    from synth.model.sampled import sampled_decay_rate
    from synth.problem.implementation import Implementation

    imp = Implementation(0.005, 0.005)
    refuted = 2.7497054265296286
    held = HeldLoop.of(LOOP, S5, S5_WORST_K, imp.period, imp.delay)
    assert held.decay_rate() == pytest.approx(sampled_decay_rate(PAPER, S5, S5_WORST_K, imp),
                                              rel=1e-9)
    run = held.simulate(Disturbance(push=0.1).initial_state(), 1.0)
    Z = run.pre[:, :5].T   # scaled [x(t_k), u_{k-1}]
    F = Z[:, 1:61] @ np.linalg.pinv(Z[:, :60])
    rate = -math.log(float(np.max(np.abs(np.linalg.eigvals(F))))) / imp.period
    assert S5_RATE * (1 - 1e-9) <= rate <= refuted * (1 + 1e-8)
    for K in (S5_WORST_K, 2000.0, 5000.0, 10000.0):
        run = HeldLoop.of(LOOP, S5, K, imp.period, imp.delay).simulate(
            Disturbance(push=0.1).initial_state(), 20.0)
        t = np.arange(run.pre.shape[0]) * imp.period
        weighted = np.linalg.norm(run.pre[:, :5], axis=1) * np.exp(S5_RATE * t)
        assert weighted[t >= 13.0].max() <= 2.0 * weighted[t < 7.0].max()


@pytest.mark.parametrize("lags", [*LAG_SETS[1:], {"sensor": 0.01}],
                         ids=["actuator", "actuator+sensor", "sensor"])
@pytest.mark.parametrize("K", [1000.0, 10000.0])
def test_lag_loop_matches_python_control_ss(lags, K):
    """A continuous controller with lags: the response against python-control's
    initial_response of ``Loop.ss`` (to 1e-12) and against the matrix exponential at each
    sample (to 1e-9); the nonlinear model against DOP853 at rtol 1e-12 in the original
    coordinates of Eq. 9-10 (to 1e-9; measured 2e-11)."""
    import control
    from scipy.integrate import solve_ivp

    loop = Loop.compliant_sole(PAPER, **lags)
    dist = Disturbance(push=0.1, tilt=0.01)
    r = loop_response(loop, BEST, K, disturbance=dist, duration=4.0, samples=801)
    resp = control.initial_response(loop.ss(BEST, K), T=r.t, X0=dist.initial_state(loop.order))
    x = np.asarray(resp.states)
    mg = PAPER.M * PAPER.g
    assert _rel(r.theta, x[0]) < 1e-12 and _rel(r.zmp, -x[2] / mg) < 1e-12
    xs = linear_states(loop, BEST, K, dist, r.t)
    assert _rel(r.theta, xs[0]) < 1e-9 and _rel(r.zmp, -xs[2] / mg) < 1e-9
    assert r.decay_rate == pytest.approx(float(loop.decay_rates(BEST, K)), rel=1e-9)
    ta, ts = lags.get("actuator"), lags.get("sensor")
    if ta:
        np.testing.assert_allclose(r.acceleration, x[loop.states.index("u")],
                                   atol=1e-12 * np.abs(x[1]).max() * 100)
    Mgl, J, J1 = PAPER.Mgl, PAPER.J, PAPER.J1

    def rhs(t, z):
        th, thd, ph, phd, u, tm = z
        ucmd = -BEST.k * (BEST.f1 * th + BEST.f2 * thd + (tm if ts else -K * ph))
        ua = u if ta else ucmd
        return [thd, ua, phd, (Mgl * math.sin(th + ph) - K * ph - J1 * ua) / J,
                (ucmd - u) / ta if ta else 0.0, (-K * ph - tm) / ts if ts else 0.0]

    nl = loop_response(loop, BEST, K, disturbance=dist, model="nonlinear", duration=4.0,
                       samples=801)
    sol = solve_ivp(rhs, (0.0, 4.0), [0.01, 0.1, 0.0, 0.0, 0.0, 0.0], method="DOP853",
                    rtol=1e-12, atol=1e-15, t_eval=nl.t)
    assert _rel(nl.theta, sol.y[0]) < 1e-9 and _rel(nl.phi, sol.y[2]) < 1e-9
    # the library's own DOP853 path (linear-model coordinates, Mgl (sin s - s) as a torque)
    dop = simulate_loop_nonlinear(loop, BEST, K, dist.initial_state(loop.order), nl.t,
                                  scale=np.maximum(np.abs(xs).max(axis=1), 1e-12))
    assert _rel(nl.theta, dop[0]) < 1e-8


def test_lag_ankle_torque_and_final_value():
    """With lags the ankle torque is still tau_bar + (J2/K) tau_bar_ddot (checked by
    differentiating the ZMP twice) and a torque step settles where the loop without lags does
    (the lags hold no steady state: u = u_cmd = 0, tau_m = tau_bar)."""
    loop = Loop.compliant_sole(PAPER, actuator=0.02, sensor=0.01)
    K, d = 3000.0, 10.0
    r = loop_response(loop, BEST, K, disturbance=Disturbance(torque=d), duration=12.0,
                      samples=24001)
    tau_bar = -r.zmp * PAPER.M * PAPER.g
    dd = np.gradient(np.gradient(tau_bar, r.t), r.t)
    inner = slice(10, -10)
    expected = tau_bar + PAPER.J2 / K * dd
    assert np.max(np.abs(r.ankle_torque[inner] - expected[inner])) < 1e-4 * np.max(
        np.abs(r.ankle_torque))
    theta_final = d * K / (BEST.f1 * (K - PAPER.Mgl) - PAPER.Mgl * K)
    assert r.metrics.theta_final == pytest.approx(theta_final, rel=1e-9)
    assert r.theta[-1] == pytest.approx(theta_final, rel=1e-6)


@pytest.mark.parametrize(("lags", "period"), [({"actuator": 0.02}, 0.005),
                                              ({"sensor": 0.01}, None),
                                              ({"actuator": 0.02, "sensor": 0.01}, 0.005)],
                         ids=["sampled+actuator", "continuous+sensor", "sampled+both"])
def test_nonlinear_converges_to_linear_like_push_squared_in_the_loop_that_runs(lags, period):
    """The 4x-per-halving check with lags and a sampled controller: the relative gap between
    the nonlinear and the linear response shrinks by 4 +- 10 % when the push halves."""
    from synth.problem.implementation import Implementation

    loop = Loop.compliant_sole(PAPER, **lags)
    imp = None if period is None else Implementation(period, period)
    errors = []
    for v in (0.2, 0.1, 0.05):
        dist = Disturbance(push=v)
        lin = loop_response(loop, BEST, 1000.0, disturbance=dist, implementation=imp)
        nl = loop_response(loop, BEST, 1000.0, disturbance=dist, model="nonlinear",
                           implementation=imp)
        errors.append(max(_rel(nl.theta, lin.theta), _rel(nl.zmp, lin.zmp)))
    assert errors[0] > errors[1] > errors[2] > 0.0
    for a, b in itertools.pairwise(errors):
        assert 3.6 < a / b < 4.4
    assert errors[0] < 0.05


def test_collocation_nodes_are_converged(monkeypatch):
    """Three Gauss nodes per stretch against five: the nonlinear sampled response after a large
    push (0.4 rad/s) changes by less than 1e-11 of its peak."""
    import synth.model.held as held_module
    from synth.problem.implementation import Implementation

    loop = Loop.compliant_sole(PAPER, actuator=0.02)
    args = {"disturbance": Disturbance(push=0.4), "model": "nonlinear",
            "implementation": Implementation(0.005, 0.0025), "duration": 5.0}
    three = loop_response(loop, BEST, 1000.0, **args)
    monkeypatch.setattr(held_module, "NODES", 5)
    five = loop_response(loop, BEST, 1000.0, **args)
    assert _rel(three.theta, five.theta) < 1e-11 and _rel(three.zmp, five.zmp) < 1e-11


def test_global_and_sequential_collocation_agree():
    """The whole-run fixed-point sweeps and the stretch-by-stretch iteration solve the same
    equations (the latter is the fallback when the sweeps do not contract)."""
    from synth.model.held import HeldLoop

    held = HeldLoop.of(Loop.compliant_sole(PAPER, sensor=0.01), BEST, 1000.0, 0.005, 0.002)
    x0 = Disturbance(push=0.3).initial_state(5)
    run = held.simulate(x0, 4.0, nonlinear=True)
    seq = held._sequential_collocation(np.append(x0 / held.scale[:5], [0.0, 0.0]),
                                       run.pre.shape[0], held._stretch(0.002, True),
                                       held._stretch(0.003, True))
    np.testing.assert_allclose(seq[0], run.pre, rtol=0, atol=1e-13 * np.abs(run.pre).max())
    np.testing.assert_allclose(seq[2], run.r_pre, rtol=0, atol=1e-11 * np.abs(run.r_pre).max())


def test_problem_first_api_and_its_errors():
    """time_response and foot_limits take the problem first; a Robot there is a clear error
    that names both ways out; lags must be the problem's and inside its interval."""
    import dataclasses

    from synth.problem.lags import Lag

    with pytest.raises(ParameterError, match=r"takes the problem first.*got a Robot"):
        time_response(PAPER, BEST, 1000.0, disturbance=Disturbance(push=0.1))
    with pytest.raises(ParameterError, match=r"takes the problem first.*loop_foot_limits"):
        foot_limits(PAPER, BEST)
    with pytest.raises(ParameterError, match="takes the loop first, got a Robot"):
        loop_response(PAPER, BEST, 1000.0, disturbance=Disturbance(push=0.1))
    with pytest.raises(ParameterError, match=r"no \[foot\] table"):
        foot_limits(PROBLEM, BEST)
    with pytest.raises(ParameterError, match="'ta' is not a lag of paper_table1"):
        time_response(PROBLEM, BEST, 1000.0, disturbance=Disturbance(push=0.1),
                      lags={"ta": 0.02})
    lagged = dataclasses.replace(PROBLEM, actuator=Lag(0.01, 0.03, "actuator"))
    with pytest.raises(ParameterError, match="outside the \\[actuator\\] time constant"):
        time_response(lagged, BEST, 1000.0, disturbance=Disturbance(push=0.1),
                      lags={"ta": 0.05})
    assert lag_corners(PROBLEM) == ({},)
    assert lag_corners(lagged) == ({"ta": 0.01}, {"ta": 0.03})
    middle = time_response(lagged, BEST, 1000.0, disturbance=Disturbance(push=0.1),
                           samples=101)
    assert middle.lags == {"ta": 0.02} and "actuator lag 20 ms" in middle.holds_over
    end = time_response(lagged, BEST, 1000.0, disturbance=Disturbance(push=0.1), samples=101,
                        lags={"ta": 0.03})
    assert end.summary()["ta"] == 0.03 and end.label.endswith("ta = 30 ms")
    with pytest.raises(ParameterError, match="implementation must be"):
        loop_response(LOOP, BEST, 1000.0, disturbance=Disturbance(push=0.1),
                      implementation=(0.005, 0.0))


@pytest.fixture(scope="module")
def sampled_foot_limits() -> FootLimits:
    import dataclasses

    from synth.problem.implementation import Implementation

    problem = dataclasses.replace(load_problem("problems/paper_foot.toml"),
                                  implementation=Implementation(0.005, 0.005))
    return foot_limits(problem, S5)


def test_sampled_foot_limits_are_exact_at_their_K(sampled_foot_limits):
    """The linear scaling holds for the sampled loop: a push of the limit at its K brings the
    ZMP to the heel (1e-7), 1 % more leaves the sole; the nonlinear sampled loop agrees within
    1e-3; and a scan of 21 K with samples every T/20 on the exact solution finds no K worse."""
    import dataclasses

    from synth.model.held import HeldLoop
    from synth.problem.implementation import Implementation

    fl = sampled_foot_limits
    problem = dataclasses.replace(load_problem("problems/paper_foot.toml"),
                                  implementation=Implementation(0.005, 0.005))
    assert fl.implementation == problem.implementation and fl.over.startswith("sampled T = 5")
    assert "Linear sampled loop" in fl.method
    e = fl.binding("push")
    assert (e.kind, e.direction, e.edge) == ("push", -1, "heel")
    r = time_response(problem, S5, e.K, disturbance=Disturbance(push=-e.limit),
                      duration=fl.horizon, samples=40001)
    assert r.metrics.peak_zmp_back == pytest.approx(FOOT.heel, rel=1e-7)
    r = time_response(problem, S5, e.K, disturbance=Disturbance(push=-1.01 * e.limit),
                      duration=fl.horizon)
    assert r.metrics.peak_zmp_back > FOOT.heel
    for lim in fl.limits:
        assert abs(lim.nonlinear_usage(FOOT) - 1.0) < 1e-3
        assert lim.nonlinear_limit == pytest.approx(lim.limit, rel=1e-3)
    mg = PAPER.M * PAPER.g
    for K in np.geomspace(1000.0, 10000.0, 21):
        held = HeldLoop.of(LOOP, S5, float(K), 0.005, 0.005)
        t = np.arange(0.0, fl.horizon, 0.005 / 20)
        peaks = []
        for dist in (Disturbance(push=1.0), Disturbance(tilt=1.0)):
            z, _ = held.simulate(dist.initial_state(), fl.horizon).at(t)
            zmp = -z[2] / mg
            peaks += [max(zmp.max(), 0.0), max(-zmp.min(), 0.0)]
        brute = _limits_from_peaks_reference(np.array(peaks))
        for col, lim in enumerate(fl.limits):
            assert lim.limit <= brute[col] * (1 + 1e-6)
    # the sampled controller's limits differ from the continuous loop's (0.0578544 rad/s)
    assert fl.max_push == pytest.approx(0.0549402, rel=1e-5)
    assert fl.max_tilt == pytest.approx(0.0176288, rel=1e-5)


def _limits_from_peaks_reference(p):
    """Push toe, push heel, tilt toe, tilt heel from (front, back) peaks per unit of each."""
    out = []
    with np.errstate(divide="ignore"):
        for c in range(2):
            F, B = p[2 * c], p[2 * c + 1]
            out += [min(FOOT.toe / F, FOOT.heel / B), min(FOOT.toe / B, FOOT.heel / F)]
    return out


def test_foot_limits_over_a_lag_interval_take_both_ends():
    """A lag interval is examined at both ends: each limit is the smaller of the two ends'
    (loop_foot_limits), with the end where it is reached, and the text says so."""
    import dataclasses

    from synth.problem.lags import Lag

    problem = dataclasses.replace(load_problem("problems/paper_foot.toml"),
                                  actuator=Lag(0.005, 0.02, "actuator")).with_interval(
                                      3000.0, 3000.0)
    fl = foot_limits(problem, BEST, confirm_nonlinear=False)
    ends = [loop_foot_limits(Loop.compliant_sole(PAPER, actuator=ta), BEST, problem.interval,
                             FOOT, confirm_nonlinear=False) for ta in (0.005, 0.02)]
    assert ends[0].max_push != ends[1].max_push
    for col, e in enumerate(fl.limits):
        assert e.limit == min(x.limits[col].limit for x in ends)
        assert dict(e.lags)["ta"] in (0.005, 0.02)
    assert fl.max_push == min(x.max_push for x in ends)
    assert "actuator lag at 5 and 20 ms (the ends of the interval" in fl.over
    assert "combinations of the lag intervals' ends" in fl.method
    rec = fl.as_dict()
    assert rec["limits"][0]["lags"] in ({"ta": 0.005}, {"ta": 0.02})
    assert rec["period"] is None and rec["holds_over"] == fl.over
