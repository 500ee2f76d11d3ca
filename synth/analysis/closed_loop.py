"""The loop a problem states, as python-control systems with named signals.

:func:`closed_loop` is the closed loop with the disturbances as inputs and the quantities an
engineer looks at as outputs; :func:`loop_transfer` is the loop broken at the actuator command,
for margins. Both follow the problem:

- continuous time, with its actuator and sensor lags (:attr:`synth.problem.Problem.loop`,
  order 4, 5 or 6);
- with an ``[implementation]`` table, a discrete-time system of period T built from the exact
  discretisation of :mod:`synth.model.sampled` (zero-order hold, computation delay, the held
  previous input as the fifth state ``u_prev``); its signals are the values at the sampling
  instants ``t_k = k T``.

Inputs of :func:`closed_loop`:

- ``push``: an impulse of body rate, rad/s per unit impulse (a push of v rad/s is an impulse of
  area v: ``theta_dot`` jumps by v). In discrete time it arrives just after a sample.
- ``torque``: an external torque on the body, N m (held over each period in discrete time).

Outputs: ``theta`` (body angle, rad), ``theta_dot`` (rad/s), ``phi`` (foot rotation on the sole
``-tau/K``, rad), ``zmp`` (``-tau/(M g)``, m, positive towards the toe), ``ankle_torque`` (N m,
``tau + (J2/K) tau_ddot``), ``u`` (the commanded body acceleration ``-k y``, rad/s^2) and ``y``
(the measured combination ``f1 theta + f2 theta_dot + tau``, with the sensor's low-pass when it
has one, N m).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from synth.errors import ParameterError
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot, as_real
from synth.model.sampled import hold_matrices, sampled_closed_loop_matrix
from synth.problem import Problem

if TYPE_CHECKING:
    import control

__all__ = ["INPUTS", "OUTPUTS", "closed_loop", "loop_polynomials", "loop_transfer"]

INPUTS: tuple[str, ...] = ("push", "torque")
"""Inputs of :func:`closed_loop`."""

OUTPUTS: tuple[str, ...] = ("theta", "theta_dot", "phi", "zmp", "ankle_torque", "u", "y")
"""Outputs of :func:`closed_loop`."""


def _resolve(problem: Problem, gains: Gains, K: Any,
             parameters: Mapping[str, float] | None) -> tuple[Loop, float]:
    """The loop at the problem's values (boxes and lag intervals resolved by ``parameters``)."""
    if not isinstance(problem, Problem):
        raise ParameterError(f"expected a synth.Problem, got {type(problem).__name__}.")
    if not isinstance(gains, Gains):
        raise ParameterError(f"expected synth.Gains, got {type(gains).__name__}.")
    K = as_real("K", K)
    if not K > 0.0:
        raise ParameterError(f"K must be a positive stiffness (N m/rad), got {K!r}.")
    given = dict(parameters or {})
    ranges: dict[str, tuple[float, float]] = dict(problem.lag_ranges)
    box = problem.uncertainty
    if box is not None:
        ranges.update({n: tuple(box.range(n)) for n in box.uncertain})
    unknown = sorted(set(given) - set(ranges))
    if unknown:
        raise ParameterError(
            f"parameters {unknown} are not intervals of problem {problem.name!r}; give values "
            f"only for {sorted(ranges) or 'none (every value is fixed)'}.")
    missing = sorted(set(ranges) - set(given))
    if missing:
        spans = ", ".join(f"{n} in [{ranges[n][0]:.6g}, {ranges[n][1]:.6g}]" for n in missing)
        raise ParameterError(
            f"problem {problem.name!r} states intervals ({spans}): one loop needs one value of "
            f"each. Pass parameters={{{', '.join(repr(n) + ': ...' for n in missing)}}}.")
    values = {}
    for n, v in given.items():
        x = as_real(n, v)
        lo, hi = ranges[n]
        if not lo <= x <= hi:
            raise ParameterError(f"{n} = {x!r} lies outside the problem's interval "
                                 f"[{lo!r}, {hi!r}].")
        values[n] = x
    r = problem.robot
    robot = Robot(**{n: values.get(n, getattr(r, n)) for n in ("M", "g", "l", "J1", "J2")})
    ta = values.get("ta", problem.actuator.nominal if problem.actuator is not None else None)
    ts = values.get("ts", problem.sensor.nominal if problem.sensor is not None else None)
    loop = Loop.compliant_sole(robot, actuator=ta, sensor=ts)
    return loop, K


def _name(problem: Problem, what: str) -> str:
    """A python-control system name (no dots) from the problem's name."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", problem.name)[:60] + "_" + what


def _van_loan_input(A: np.ndarray, E: np.ndarray, T: float) -> np.ndarray:
    """``int_0^T e^{A s} ds E`` (the response to an input held over one period)."""
    from scipy.linalg import expm

    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n] = E[:, 0]
    return expm(M * T)[:n, n:]


def closed_loop(problem: Problem, gains: Gains, K: float, *,
                parameters: Mapping[str, float] | None = None) -> control.StateSpace:
    """The closed loop the problem states at one stiffness, as a python-control system.

    Parameters
    ----------
    problem : Problem
        The problem: its robot, lags and ``[implementation]`` decide the loop.
    gains : Gains
        Controller gains ``u = -k (f1 theta + f2 theta_dot + tau)``.
    K : float
        Sole stiffness, N m/rad (inside the design interval or not).
    parameters : mapping, optional
        A value for each parameter the problem states as an interval (``[uncertainty]`` box:
        M, g, l, J1, J2; lag intervals: ``ta``, ``ts``); required for those, refused for others.

    Returns
    -------
    control.StateSpace
        Inputs :data:`INPUTS`, outputs :data:`OUTPUTS`, named states (the loop's, and
        ``u_prev`` for a sampled loop). Continuous time, or discrete time with ``dt = T`` for a
        problem with ``[implementation]``.

    Raises
    ------
    ParameterError
        For a bad argument, or a missing or out-of-range interval value.
    """
    import control

    loop, K = _resolve(problem, gains, K, parameters)
    robot = loop.robot
    n = loop.order
    A_ol, B_ol = loop.open_loop_matrices(K)
    C_meas = loop.output_matrix(gains)
    E = np.zeros((n, 1))
    E[3, 0] = -K / robot.J  # torque d on the body enters tau_ddot (docs/time_response.md)
    push = np.zeros((n, 1))
    push[1, 0] = 1.0
    imp = problem.implementation
    if imp is None:
        A = loop.state_matrix(gains, K)
        C = np.zeros((len(OUTPUTS), n))
        D = np.zeros((len(OUTPUTS), 2))
        C[0, 0] = C[1, 1] = 1.0
        C[2, 2] = -1.0 / K
        C[3, 2] = -1.0 / (robot.M * robot.g)
        C[4] = (robot.J2 / K) * A[3]
        C[4, 2] += 1.0
        D[4, 1] = (robot.J2 / K) * E[3, 0]
        C[5] = -gains.k * C_meas[0]
        C[6] = C_meas[0]
        return control.ss(A, np.hstack([push, E]), C, D, states=list(loop.states),
                          inputs=list(INPUTS), outputs=list(OUTPUTS),
                          name=_name(problem, "closed_loop"))
    T = imp.period
    Phi_cl = sampled_closed_loop_matrix(loop, gains, K, imp)
    Phi, _, _ = hold_matrices(loop, K, imp)
    B = np.zeros((n + 1, 2))
    B[:n, 0] = Phi[:, 1]  # a push just after the sample, carried over the period
    B[:n, 1] = _van_loan_input(A_ol, E, T)[:, 0]
    v = gains.k * np.append(C_meas[0], 0.0)  # u_k = -v z_k
    C = np.zeros((len(OUTPUTS), n + 1))
    D = np.zeros((len(OUTPUTS), 2))
    C[0, 0] = C[1, 1] = 1.0
    C[2, 2] = -1.0 / K
    C[3, 2] = -1.0 / (robot.M * robot.g)
    # tau_ddot at t_k: the input acting then is u_{k-1} while the delay lasts, else u_k
    acc = np.append(A_ol[3], 0.0)
    if imp.delay > 0.0:
        acc[n] += B_ol[3, 0]
    else:
        acc -= B_ol[3, 0] * v
    C[4] = (robot.J2 / K) * acc
    C[4, 2] += 1.0
    D[4, 1] = (robot.J2 / K) * E[3, 0]
    C[5] = -v
    C[6, :n] = C_meas[0]
    return control.ss(Phi_cl, B, C, D, dt=T, states=[*loop.states, "u_prev"],
                      inputs=list(INPUTS), outputs=list(OUTPUTS),
                      name=_name(problem, "sampled_closed_loop"))


def _loop_matrices(problem: Problem, gains: Gains, K: float,
                   parameters: Mapping[str, float] | None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, Loop]:
    """``(A, B, C, dt, loop)`` of the loop broken at the actuator (``dt = 0``: continuous)."""
    loop, K = _resolve(problem, gains, K, parameters)
    A, B = loop.open_loop_matrices(K)
    C = gains.k * loop.output_matrix(gains)
    imp = problem.implementation
    if imp is None:
        return A, B, C, 0.0, loop
    Phi, G0, G1 = hold_matrices(loop, K, imp)
    n = loop.order
    Ad = np.zeros((n + 1, n + 1))
    Ad[:n, :n], Ad[:n, n:] = Phi, G1
    Bd = np.vstack([G0, [[1.0]]])
    Cd = np.hstack([C, [[0.0]]])
    return Ad, Bd, Cd, imp.period, loop


def loop_polynomials(problem: Problem, gains: Gains, K: float, *,
                     parameters: Mapping[str, float] | None = None
                     ) -> tuple[np.ndarray, np.ndarray, float]:
    """``L = N / D`` of :func:`loop_transfer` as polynomials (fast: no system object).

    By the matrix determinant lemma ``det(x I - A + B C) = det(x I - A) (1 + L(x))`` for the
    rank-one loop, so ``D = det(x I - A)`` and ``N = det(x I - (A - B C)) - D``.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    parameters : mapping, optional
        Values of interval parameters, as for :func:`closed_loop`.

    Returns
    -------
    num, den : numpy.ndarray
        Coefficients in s (or z), highest power first, same length.
    dt : float
        0 for continuous time, else the period T, s.
    """
    A, B, C, dt, _ = _loop_matrices(problem, gains, K, parameters)
    den = np.poly(A)
    return np.poly(A - B @ C) - den, den, dt


def loop_transfer(problem: Problem, gains: Gains, K: float, *,
                  parameters: Mapping[str, float] | None = None) -> control.StateSpace:
    """The loop broken at the actuator command: ``L`` with ``u = -L u`` closing it.

    Negative feedback ``u_cmd = -k y`` closes ``L = k C (s I - A)^-1 B`` (continuous time) or
    its exact discretisation with hold and delay (states ``x`` and ``u_prev``), so the gain,
    phase and delay margins of python-control (:func:`control.stability_margins`) are those of
    the loop that runs, measured at the actuator.

    Parameters
    ----------
    problem : Problem
        The problem.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    parameters : mapping, optional
        Values of interval parameters, as for :func:`closed_loop`.

    Returns
    -------
    control.StateSpace
        SISO, input ``u_cmd``, output ``k_y``; discrete time with ``dt = T`` for a sampled loop.
    """
    import control

    A, B, C, dt, loop = _loop_matrices(problem, gains, K, parameters)
    if not dt:
        return control.ss(A, B, C, [[0.0]], states=list(loop.states), inputs=["u_cmd"],
                          outputs=["k_y"], name=_name(problem, "loop"))
    return control.ss(A, B, C, [[0.0]], dt=dt, states=[*loop.states, "u_prev"],
                      inputs=["u_cmd"], outputs=["k_y"], name=_name(problem, "sampled_loop"))
