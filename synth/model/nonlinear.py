"""The nonlinear plant of seed Eq. 9-10 under the balance controller, and the plant-level maps
that the time responses need beside the linear model of :mod:`synth.model.plant`.

Equations (``theta`` the body angle relative to the foot, ``phi`` the foot's rotation on the
compliant sole, ``tau`` the ankle torque, ``d`` an external torque on the body)::

    J1 (theta_ddot + phi_ddot) = tau + Mgl sin(theta + phi) + d      (Eq. 9, plus d)
    J2 phi_ddot = -tau - K phi                                         (Eq. 10)
    tau_bar = -K phi                 ground reaction torque, measured  (Eq. 11)
    p = -tau_bar / (M g)             measured ZMP, m                   (Eq. 12)
    theta_ddot = u = -k (tau_bar + f1 theta + f2 theta_dot)            (Eq. 16-17)

The input is the postural acceleration ``u = theta_ddot``; the ankle torque that realises it
follows from Eq. 10, ``tau = -J2 phi_ddot - K phi``. Adding Eq. 9 and Eq. 10 eliminates tau::

    J phi_ddot = Mgl sin(theta + phi) - K phi - J1 u + d,     J = J1 + J2

Linearising (``sin x ~ x``) and writing ``tau_bar = -K phi`` gives Eq. 14 with the corrected
``a2 = (Mgl - K)/J`` and one more input column, ``tau_bar_ddot = ... - (K/J) d``
(:func:`torque_input_matrix`). The linear outputs are rows of :func:`output_map`; the closed
loop matrix itself comes from :func:`synth.model.plant.closed_loop_matrix`.

**With lags** (a :class:`synth.model.loop.Loop` with an actuator lag ``ta u_dot = u_cmd - u``
and/or a sensor low-pass ``ts tau_m_dot = tau_bar - tau_m``, :func:`loop_output_map`,
:func:`loop_nonlinear_rhs`): the same equations with ``theta_ddot = u`` the lagged acceleration
and the controller fed ``tau_m``. They are written in the linear model's coordinates
``[theta, theta_dot, tau_bar, tau_bar_dot, u, tau_m]``, in which Eq. 9-10 are exactly the linear
loop driven by one extra body torque, ``Mgl (sin s - s)`` with ``s = theta + phi = theta -
tau_bar/K`` (:func:`synth.model.held.nonlinear_torque`): adding ``Mgl (sin s - s)`` to the
linearised ``Mgl s`` restores ``Mgl sin s`` in Eq. 9.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from synth.errors import SolverError
from synth.model.held import nonlinear_torque, torque_column
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot
from synth.model.plant import closed_loop_matrix, output_matrix
from synth.model.polynomials import zero_dynamics_coefficients

__all__ = [
    "ATOL_SCALE",
    "LOOP_OUTPUT_NAMES",
    "OUTPUT_NAMES",
    "RTOL",
    "STATE_NAMES",
    "loop_nonlinear_rhs",
    "loop_nonlinear_torque",
    "loop_output_map",
    "nonlinear_equilibrium",
    "nonlinear_outputs",
    "nonlinear_rhs",
    "output_map",
    "simulate_loop_nonlinear",
    "simulate_nonlinear",
    "torque_input_matrix",
]

STATE_NAMES: tuple[str, ...] = ("theta", "theta_dot", "phi", "phi_dot")
"""States of the nonlinear model: rad, rad/s, rad, rad/s."""

OUTPUT_NAMES: tuple[str, ...] = ("theta", "phi", "zmp", "acceleration", "ankle_torque")
"""Outputs of both models: rad, rad, m, rad/s^2, N m."""

LOOP_OUTPUT_NAMES: tuple[str, ...] = (*OUTPUT_NAMES, "command")
"""Outputs of :func:`loop_output_map`: those of :data:`OUTPUT_NAMES` and the commanded body
acceleration ``u_cmd`` (rad/s^2; the actual acceleration lags it with an actuator lag, and a
sampled controller holds it between samples)."""

RTOL = 1e-10
"""Relative tolerance of :func:`simulate_nonlinear` (DOP853). See its docstring."""

ATOL_SCALE = 1e-10
"""Absolute tolerance per state, as a fraction of that state's scale (its linear peak)."""


def torque_input_matrix(robot: Robot, K: float) -> np.ndarray:
    """Input column of an external torque ``d`` on the body in the linear state equation.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    numpy.ndarray
        Shape (4, 1): ``[0, 0, 0, -K/J]``, so that ``x_dot = A_cl x + E d`` with
        ``x = [theta, theta_dot, tau_bar, tau_bar_dot]`` and d in N m.
    """
    return np.array([[0.0], [0.0], [0.0], [-K / robot.J]])


def output_map(robot: Robot, gains: Gains, K: float) -> tuple[np.ndarray, np.ndarray]:
    """Outputs of the linear closed loop as ``y = C x + D d``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    C : numpy.ndarray
        Shape (5, 4); rows give :data:`OUTPUT_NAMES`: ``theta``; ``phi = -tau_bar/K``;
        ``zmp = -tau_bar/(M g)``; ``acceleration = u = -k (f1 theta + f2 theta_dot + tau_bar)``;
        ``ankle_torque = tau_bar + (J2/K) tau_bar_ddot`` (Eq. 10 with ``phi = -tau_bar/K``).
    D : numpy.ndarray
        Shape (5, 1); only the ankle torque feels d directly, through ``tau_bar_ddot``.
    """
    A = closed_loop_matrix(robot, gains, K)
    E = torque_input_matrix(robot, K)
    C = np.zeros((5, 4))
    C[0, 0] = 1.0
    C[1, 2] = -1.0 / K
    C[2, 2] = -1.0 / (robot.M * robot.g)
    C[3] = -gains.k * output_matrix(gains)[0]
    C[4] = (robot.J2 / K) * A[3]
    C[4, 2] += 1.0
    D = np.zeros((5, 1))
    D[4, 0] = (robot.J2 / K) * E[3, 0]
    return C, D


def nonlinear_rhs(robot: Robot, gains: Gains, K: float, *,
                  torque: float = 0.0) -> Callable[[float, np.ndarray], list[float]]:
    """Right-hand side ``x_dot = f(t, x)`` of the nonlinear closed loop.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    torque : float, optional
        Constant external torque d on the body, N m (a step at t = 0).

    Returns
    -------
    callable
        ``f(t, x)`` with ``x = [theta, theta_dot, phi, phi_dot]``; plain-float arithmetic so
        that one call costs about a microsecond.
    """
    Mgl, J, J1 = robot.Mgl, robot.J, robot.J1
    f1, f2, k = gains.f1, gains.f2, gains.k
    K = float(K)
    d = float(torque)
    sin = math.sin

    def rhs(t: float, x: np.ndarray) -> list[float]:
        theta, theta_dot, phi, phi_dot = x
        u = -k * (-K * phi + f1 * theta + f2 * theta_dot)
        return [theta_dot, u, phi_dot, (Mgl * sin(theta + phi) - K * phi - J1 * u + d) / J]

    return rhs


def simulate_nonlinear(robot: Robot, gains: Gains, K: float, x0: np.ndarray, t: np.ndarray, *,
                       torque: float = 0.0, scale: np.ndarray | None = None,
                       rtol: float = RTOL, atol_scale: float = ATOL_SCALE) -> np.ndarray:
    """Integrate the nonlinear closed loop with scipy's ``solve_ivp`` (DOP853).

    Tolerances: the local error of each step is kept below ``rtol |x_i| + atol_i`` with
    ``atol_i = atol_scale * scale_i``, ``scale_i`` the size of state i in this response (the
    caller passes its linear response's peak). The error control is therefore relative to the
    response itself, the same for a push of 1e-4 or of 1 rad/s. The defaults (1e-10) make the
    integration error about 1e-10 of the peak on the paper's robot, far below the nonlinear
    effects this model is there to show (on the paper's robot at K = 1000 they are 2.4e-4 of
    the peak after a 0.05 rad/s push, falling like push^2), at 10-100 ms for a 10 s run.
    tests/test_time_response.py checks that tightening both tolerances a hundredfold changes
    the response by less than 1e-8 of its peak (measured: 2.5e-9 at most).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    x0 : numpy.ndarray
        Initial state ``[theta, theta_dot, phi, phi_dot]``, rad and rad/s.
    t : numpy.ndarray
        Increasing output times from 0, s.
    torque : float, optional
        Constant external torque on the body, N m.
    scale : numpy.ndarray, optional
        Size of each state in this response (4 positive numbers); by default the largest
        of |x0| and 1e-3 rad (or rad/s) for every state.
    rtol : float, optional
        Relative tolerance.
    atol_scale : float, optional
        Absolute tolerance as a fraction of ``scale``.

    Returns
    -------
    numpy.ndarray
        Shape (4, len(t)): the states at ``t``.

    Raises
    ------
    SolverError
        If the integrator fails or returns a non-finite state.
    """
    from scipy.integrate import solve_ivp

    t = np.asarray(t, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    if scale is None:
        scale = np.full(4, max(float(np.max(np.abs(x0))), 1e-3))
    scale = np.asarray(scale, dtype=float)
    if not np.all(np.isfinite(scale)) or np.any(scale <= 0.0):
        raise SolverError(f"state scales for the tolerances must be positive, got {scale!r}.")
    rhs = nonlinear_rhs(robot, gains, K, torque=torque)
    sol = solve_ivp(rhs, (float(t[0]), float(t[-1])), x0, method="DOP853", t_eval=t,
                    rtol=rtol, atol=atol_scale * scale)
    if not sol.success or sol.y.shape != (4, t.size) or not np.all(np.isfinite(sol.y)):
        raise SolverError(
            f"solve_ivp (DOP853) failed on the nonlinear model at K = {K!r} N m/rad: "
            f"{sol.message}. The response may diverge; check that the gains stabilise this K."
        )
    return sol.y


def nonlinear_outputs(robot: Robot, gains: Gains, K: float, states: np.ndarray, *,
                      torque: float = 0.0) -> dict[str, np.ndarray]:
    """Outputs of the nonlinear model from its states.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    states : numpy.ndarray
        Shape (4, n): ``theta, theta_dot, phi, phi_dot``.
    torque : float, optional
        External torque on the body, N m.

    Returns
    -------
    dict of numpy.ndarray
        Keys :data:`OUTPUT_NAMES`: theta (rad), phi (rad), zmp ``= K phi/(M g)`` (m),
        acceleration ``u`` (rad/s^2), ankle_torque ``tau = -J2 phi_ddot - K phi`` (N m).
    """
    theta, theta_dot, phi, _ = states
    tau_bar = -K * phi
    u = -gains.k * (tau_bar + gains.f1 * theta + gains.f2 * theta_dot)
    phi_ddot = (robot.Mgl * np.sin(theta + phi) - K * phi - robot.J1 * u + torque) / robot.J
    return {
        "theta": theta,
        "phi": phi,
        "zmp": -tau_bar / (robot.M * robot.g),
        "acceleration": u,
        "ankle_torque": -robot.J2 * phi_ddot + tau_bar,
    }


def nonlinear_equilibrium(robot: Robot, gains: Gains, K: float, *,
                          torque: float = 0.0) -> tuple[float, float]:
    """Equilibrium ``(theta, phi)`` of the nonlinear loop nearest the linear one.

    At rest ``u = 0`` gives ``K phi = f1 theta`` and Eq. 9-10 give
    ``Mgl sin(theta (1 + f1/K)) - f1 theta + d = 0``, solved by Newton's method from the
    linear equilibrium ``theta = d K / (f1 (K - Mgl) - Mgl K)``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    torque : float, optional
        External torque on the body, N m.

    Returns
    -------
    tuple of float
        ``(theta, phi)``, rad; ``(0, 0)`` without torque.

    Raises
    ------
    SolverError
        If Newton's method does not converge (no equilibrium near the linear one).
    """
    if torque == 0.0:
        return 0.0, 0.0
    Mgl, f1 = robot.Mgl, gains.f1
    c = 1.0 + f1 / K
    denom = zero_dynamics_coefficients(Mgl, robot.J, robot.J1, f1, gains.f2, K)[3]
    theta = torque * K / denom if denom != 0.0 else 0.0
    for _ in range(50):
        g = Mgl * math.sin(c * theta) - f1 * theta + torque
        dg = Mgl * c * math.cos(c * theta) - f1
        if dg == 0.0:
            break
        step = g / dg
        theta -= step
        if abs(step) <= 1e-14 * abs(theta) or abs(g) <= 1e-14 * abs(torque):
            return theta, f1 * theta / K
    raise SolverError(
        f"no equilibrium of the nonlinear loop near the linear one at K = {K!r} N m/rad for an "
        f"external torque of {torque!r} N m: the torque may be too large for these gains."
    )


def loop_output_map(loop: Loop, gains: Gains, K: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outputs of a compliant-sole loop with any lags, before the feedback is closed.

    ``y_out = Cx x + Du u_cmd + Dd d`` with ``x`` the loop's states (``theta, theta_dot, tau_bar,
    tau_bar_dot`` then ``u`` and ``tau_m`` when present), ``u_cmd`` the commanded acceleration
    and ``d`` the external body torque (plus, for the nonlinear model, the torque
    ``Mgl (sin s - s)``). Closing the continuous loop is ``u_cmd = -k C x`` with
    ``C = loop.output_matrix(gains)``; a sampled controller holds ``u_cmd`` instead.

    Parameters
    ----------
    loop : Loop
        A compliant-sole loop (any lags).
    gains : Gains
        Controller gains (unused by the rows; kept for one signature with :func:`output_map`).
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    Cx : numpy.ndarray
        Shape (6, order); rows :data:`LOOP_OUTPUT_NAMES`: theta; ``phi = -tau_bar/K``;
        ``zmp = -tau_bar/(M g)``; acceleration ``theta_ddot`` (the state ``u`` with an actuator
        lag, else ``u_cmd``); ankle torque ``tau_bar + (J2/K) tau_bar_ddot``; ``u_cmd``.
    Du : numpy.ndarray
        Shape (6,): the columns of ``u_cmd``.
    Dd : numpy.ndarray
        Shape (6,): the columns of the body torque (only the ankle torque feels it directly).
    """
    robot = loop.robot
    K = float(K)
    A, B = loop.open_loop_matrices(K)
    E = torque_column(loop, K)
    n = loop.order
    Cx = np.zeros((6, n))
    Du = np.zeros(6)
    Dd = np.zeros(6)
    Cx[0, 0] = 1.0
    Cx[1, 2] = -1.0 / K
    Cx[2, 2] = -1.0 / (robot.M * robot.g)
    if "u" in loop.states:
        Cx[3, loop.states.index("u")] = 1.0
    else:
        Du[3] = 1.0
    Cx[4] = (robot.J2 / K) * A[3]
    Cx[4, 2] += 1.0
    Du[4] = (robot.J2 / K) * B[3, 0]
    Dd[4] = (robot.J2 / K) * E[3]
    Du[5] = 1.0
    return Cx, Du, Dd


def loop_nonlinear_rhs(loop: Loop, gains: Gains, K: float, *,
                       torque: float = 0.0) -> Callable[[float, list[float]], list[float]]:
    """Right-hand side of the nonlinear closed loop with lags (continuous-time controller).

    ``x' = A_cl x + E (d + Mgl (sin s - s))``, ``s = theta - tau_bar/K``, in the linear model's
    coordinates (module docstring): seed Eq. 9-10 with the actuator lag and the sensor low-pass.

    Parameters
    ----------
    loop : Loop
        A compliant-sole loop (any lags).
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    torque : float, optional
        Constant external torque d on the body, N m.

    Returns
    -------
    callable
        ``f(t, x)`` in plain floats.
    """
    K = float(K)
    rows = [list(map(float, row)) for row in loop.state_matrix(gains, K)]
    e3 = float(torque_column(loop, K)[3])
    Mgl = float(loop.Mgl)
    d = float(torque)
    invK = 1.0 / K
    sin = math.sin

    def rhs(t: float, x: list[float]) -> list[float]:
        out = [sum(a * b for a, b in zip(row, x, strict=True)) for row in rows]
        s = x[0] - x[2] * invK
        out[3] += e3 * (d + Mgl * (sin(s) - s))
        return out

    return rhs


def simulate_loop_nonlinear(loop: Loop, gains: Gains, K: float, x0: np.ndarray, t: np.ndarray,
                            *, torque: float = 0.0, scale: np.ndarray,
                            rtol: float = RTOL, atol_scale: float = ATOL_SCALE) -> np.ndarray:
    """Integrate :func:`loop_nonlinear_rhs` with ``solve_ivp`` (DOP853), tolerances as in
    :func:`simulate_nonlinear`.

    Parameters
    ----------
    loop : Loop
        A compliant-sole loop (any lags).
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    x0 : numpy.ndarray
        Initial state (the loop's order), linear-model coordinates.
    t : numpy.ndarray
        Increasing output times from 0, s.
    torque : float, optional
        Constant external torque on the body, N m.
    scale : numpy.ndarray
        Size of each state in this response (positive), for the absolute tolerances.
    rtol : float, optional
        Relative tolerance.
    atol_scale : float, optional
        Absolute tolerance as a fraction of ``scale``.

    Returns
    -------
    numpy.ndarray
        Shape (order, len(t)).

    Raises
    ------
    SolverError
        If the integrator fails or returns a non-finite state.
    """
    from scipy.integrate import solve_ivp

    t = np.asarray(t, dtype=float)
    scale = np.asarray(scale, dtype=float)
    if not np.all(np.isfinite(scale)) or np.any(scale <= 0.0):
        raise SolverError(f"state scales for the tolerances must be positive, got {scale!r}.")
    rhs = loop_nonlinear_rhs(loop, gains, K, torque=torque)
    sol = solve_ivp(rhs, (float(t[0]), float(t[-1])), np.asarray(x0, dtype=float),
                    method="DOP853", t_eval=t, rtol=rtol, atol=atol_scale * scale)
    if (not sol.success or sol.y.shape != (loop.order, t.size)
            or not np.all(np.isfinite(sol.y))):
        raise SolverError(
            f"solve_ivp (DOP853) failed on the nonlinear model at K = {K!r} N m/rad: "
            f"{sol.message}. The response may diverge; check that the gains stabilise this K."
        )
    return sol.y


def loop_nonlinear_torque(loop: Loop, K: float, states: np.ndarray) -> np.ndarray:
    """``Mgl (sin s - s)`` along states in the linear model's coordinates, N m.

    Parameters
    ----------
    loop : Loop
        A compliant-sole loop.
    K : float
        Sole stiffness, N m/rad.
    states : numpy.ndarray
        Shape (order, m).

    Returns
    -------
    numpy.ndarray
        Shape (m,).
    """
    return nonlinear_torque(float(loop.Mgl), states[0] - states[2] / float(K))
