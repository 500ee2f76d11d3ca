"""The linearised plant (seed Eq. 14, sign corrected), its closed loop and its modes.

State ``x = [theta, theta_dot, tau, tau_dot]``, input ``u = theta_ddot``, output
``y = f1 theta + f2 theta_dot + tau`` (Eq. 17-18), feedback ``u = -k y``.

Linearising Eq. 9-10 with ``tau = -K phi`` (Eq. 11) gives::

    tau_ddot = -(K Mgl / J) theta + ((Mgl - K) / J) tau + (K J1 / J) theta_ddot

so ``a2 = (Mgl - K)/J``; the printed Eq. 13/14 has the opposite sign. See ``docs/derivation.md``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from synth.model.parameters import Gains, Robot
from synth.model.polynomials import (
    closed_loop_coefficients,
    plant_coefficients,
    zero_dynamics_coefficients,
)

if TYPE_CHECKING:
    import control

__all__ = [
    "closed_loop_matrix",
    "closed_loop_polynomial",
    "closed_loop_ss",
    "compliance_mode_poles",
    "open_loop_matrices",
    "open_loop_poles",
    "open_loop_ss",
    "output_matrix",
    "rigid_mode_zeros",
    "zero_dynamics_polynomial",
]


def open_loop_matrices(robot: Robot, K: float) -> tuple[np.ndarray, np.ndarray]:
    """State matrix A (4x4) and input matrix B (4x1) of Eq. 14 with the corrected a2.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    A, B : numpy.ndarray
        ``a1 = -K Mgl / J``, ``a2 = (Mgl - K) / J``, ``b1 = K J1 / J``
        (:func:`synth.model.polynomials.plant_coefficients`).
    """
    a1, a2, b1 = plant_coefficients(robot.Mgl, robot.J, robot.J1, K)
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [a1, 0.0, a2, 0.0],
        ]
    )
    B = np.array([[0.0], [1.0], [0.0], [b1]])
    return A, B


def output_matrix(gains: Gains) -> np.ndarray:
    """Output matrix ``C = [f1, f2, 1, 0]`` (1x4) of Eq. 18.

    Parameters
    ----------
    gains : Gains
        Controller gains; only f1 and f2 enter C.

    Returns
    -------
    numpy.ndarray
        Shape (1, 4).
    """
    return np.array([[gains.f1, gains.f2, 1.0, 0.0]])


def closed_loop_matrix(robot: Robot, gains: Gains, K: float) -> np.ndarray:
    """Closed-loop state matrix ``A - k B C``.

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
    numpy.ndarray
        Shape (4, 4).
    """
    A, B = open_loop_matrices(robot, K)
    return A - gains.k * (B @ output_matrix(gains))


def closed_loop_polynomial(robot: Robot, gains: Gains, K: float) -> np.ndarray:
    """Monic closed-loop characteristic polynomial (Eq. 31), highest power first.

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
    numpy.ndarray
        ``[1, c3, c2, c1, c0]``.
    """
    c = closed_loop_coefficients(
        robot.Mgl, robot.J, robot.J1, gains.k * gains.f1, gains.k * gains.f2, gains.k, K
    )
    return np.array([1.0, *c])


def zero_dynamics_polynomial(robot: Robot, gains: Gains, K: float) -> np.ndarray:
    """Zero-dynamics cubic of Eq. 19, highest power first (not normalised).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains; k does not enter.
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    numpy.ndarray
        Four coefficients.
    """
    return np.array(
        zero_dynamics_coefficients(robot.Mgl, robot.J, robot.J1, gains.f1, gains.f2, K), float
    )


def compliance_mode_poles(robot: Robot, gains: Gains) -> np.ndarray:
    """Zero-dynamics roots in the limit K -> 0 (Eq. 22): ``-f1/f2, +sqrt(Mgl/J), -sqrt(Mgl/J)``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains; f2 must be nonzero.

    Returns
    -------
    numpy.ndarray
        ``[p1, p2, p3] = [+sqrt(Mgl/J), -sqrt(Mgl/J), -f1/f2]``, 1/s.
    """
    r = np.sqrt(robot.Mgl / robot.J)
    return np.array([r, -r, -gains.f1 / gains.f2])


def rigid_mode_zeros(robot: Robot, gains: Gains) -> np.ndarray:
    """Zero-dynamics roots in the limit K -> infinity (Eq. 23): roots of J1 s^2 + f2 s + f1 - Mgl.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.

    Returns
    -------
    numpy.ndarray
        ``[z1, z2]`` (complex), with ``z1`` the one with the larger real part, then larger imag.
    """
    disc = complex(gains.f2**2 - 4.0 * robot.J1 * (gains.f1 - robot.Mgl))
    root = np.sqrt(disc)
    z1 = (-gains.f2 + root) / (2.0 * robot.J1)
    z2 = (-gains.f2 - root) / (2.0 * robot.J1)
    return np.array([z1, z2])


def open_loop_poles(robot: Robot, K: float) -> np.ndarray:
    """Closed-loop roots in the limit k -> 0 (Eq. 32): ``0, 0, +i w, -i w``, w = sqrt((K-Mgl)/J).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    numpy.ndarray
        Four complex roots, 1/s.
    """
    w = np.sqrt(complex((K - robot.Mgl) / robot.J))
    return np.array([0.0, 0.0, 1j * w, -1j * w], dtype=complex)


def open_loop_ss(robot: Robot, gains: Gains, K: float) -> control.StateSpace:
    """Open loop of Eq. 18 from ``u = theta_ddot`` to ``y = xi`` as a python-control system.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains; f1 and f2 define the output.
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    control.StateSpace
        States theta, theta_dot, tau, tau_dot.
    """
    import control

    A, B = open_loop_matrices(robot, K)
    return control.ss(
        A, B, output_matrix(gains), [[0.0]],
        states=["theta", "theta_dot", "tau", "tau_dot"], inputs=["u"], outputs=["y"],
    )


def closed_loop_ss(robot: Robot, gains: Gains, K: float) -> control.StateSpace:
    """Closed loop ``u = -k (y - r)`` as a python-control system from r to y.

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
    control.StateSpace
        Its poles are the roots of :func:`closed_loop_polynomial`.
    """
    import control

    return control.feedback(open_loop_ss(robot, gains, K), gains.k)
