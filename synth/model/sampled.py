"""The exact sampled-data closed loop: zero-order hold, control period T and computation delay d.

The output ``y = tau + f1 theta + f2 theta_dot`` is sampled at ``t_k = k T``; the input
``u = theta_ddot = -k y(t_k)`` is applied from ``t_k + d`` until ``t_{k+1} + d`` (0 <= d <= T).
Over one period the plant of Eq. 14 (``x' = A x + B u``) integrates exactly to::

    x_{k+1} = Phi x_k + Gamma0 u_k + Gamma1 u_{k-1}
    Phi = e^{A T},  Gamma0 = W(T - d) B,  Gamma1 = e^{A (T - d)} W(d) B,  W(t) = int_0^t e^{A s} ds

With the held previous input as a fifth state, ``z_k = [x_k, u_{k-1}]`` and
``v = k [f1, f2, 1, 0]`` (so ``u_k = -v x_k``), the closed loop is ``z_{k+1} = Phi_cl z_k``::

    Phi_cl = [[Phi - Gamma0 v, Gamma1],
              [-v,             0     ]]

For ``d = 0``, ``Gamma1 = 0`` and the fifth eigenvalue is exactly 0; for ``d = T``,
``Gamma0 = 0``. Both matrices ``e^{A t}`` and ``W(t)`` come from one exponential of the
augmented matrix ``[[A, I], [0, 0]] t`` (Van Loan), so nothing is integrated numerically.

To avoid the cancellation in ``Phi_cl - I`` (its eigenvalues are ``e^{lambda T}``, close to 1
for small T), the loop is also written in the *delta* form ``G = (Phi_cl - I) / T``, whose
eigenvalues ``w = (z - 1)/T`` tend to the continuous closed-loop roots as T -> 0. ``G`` is
assembled from ``A W(T) / T = (Phi - I) / T`` without subtracting the identity. Its
characteristic polynomial is affine in ``(k f1, k f2, k)`` for fixed K (``v`` has rank one)::

    det(w I - G) = det(w I - G0) + (k f1) n1(w) + (k f2) n2(w) + k n3(w)

(:func:`delta_polynomial_data`). The same assembly serves floats (numpy/scipy) and rigorous
ball arithmetic (python-flint ``arb_mat``), see :mod:`synth.analysis.sampled_certificate`.
The states are rescaled by a diagonal similarity (angle, rate, torque, torque rate), which
changes no eigenvalue but keeps the matrix entries of order one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.model.parameters import Gains, Robot
from synth.problem.implementation import Implementation

__all__ = [
    "DeltaPolynomialData",
    "delta_polynomial_data",
    "hold_matrices",
    "plant_entries",
    "sampled_closed_loop_matrix",
    "sampled_decay_rate",
    "sampled_delta_matrix",
    "sampled_polynomial",
    "sampled_spectral_radius",
]

N_STATES = 5
"""Plant states plus the held previous input."""


def plant_entries(M: Any, g: Any, l: Any, J1: Any, J2: Any, K: Any) -> tuple[Any, Any, Any]:
    """The K-dependent entries of Eq. 14 (corrected a2) for any number type.

    The float form is :func:`synth.model.plant.open_loop_matrices`; this one takes the
    robot's parameters separately so that ball arithmetic can use their exact values.

    Parameters
    ----------
    M, g, l, J1, J2 : number
        Robot parameters (kg, m/s^2, m, kg m^2, kg m^2).
    K : number
        Sole stiffness, N m/rad (a ball for the certificate).

    Returns
    -------
    tuple
        ``(a1, a2, b1) = (-K Mgl / J, (Mgl - K) / J, K J1 / J)``.
    """
    Mgl = M * g * l
    J = J1 + J2
    return -K * Mgl / J, (Mgl - K) / J, K * J1 / J


def _scales(robot: Robot, K_ref: float) -> tuple[float, float, float, float]:
    """Diagonal similarity ``x = S x~`` (angle, rate, torque, torque rate), powers of two."""
    w = math.sqrt(max(K_ref, robot.Mgl) / robot.J)
    p2 = lambda x: 2.0 ** round(math.log2(x))  # noqa: E731
    return (1.0, p2(w), p2(K_ref), p2(K_ref) * p2(w))


class _FloatOps:
    """numpy/scipy back end of :func:`_assemble`."""

    @staticmethod
    def num(x: float) -> float:
        return float(x)

    @staticmethod
    def zeros(r: int, c: int) -> np.ndarray:
        return np.zeros((r, c))

    @staticmethod
    def mul(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        return X @ Y

    @staticmethod
    def expm(X: np.ndarray) -> np.ndarray:
        from scipy.linalg import expm

        return expm(X)


def _assemble(ops: Any, a: tuple[Any, Any, Any], s: tuple[float, ...], T: Any, d: Any,
              T_minus_d: Any, zero_delay: bool, full_delay: bool) -> tuple[Any, Any, Any, Any]:
    """``(M0, gv, Phi, Gamma)``: ``G = M0 - gv v~`` and ``Phi_cl = Phi - Gamma v~`` in the
    scaled states, with ``v~ = [k f1 s0, k f2 s1, k s2, 0, 0]``."""
    a1, a2, b1 = a
    A = ops.zeros(4, 4)
    A[0, 1] = ops.num(s[1] / s[0])
    A[2, 3] = ops.num(s[3] / s[2])
    A[3, 0] = a1 * ops.num(s[0] / s[3])
    A[3, 2] = a2 * ops.num(s[2] / s[3])
    B = ops.zeros(4, 1)
    B[1, 0] = ops.num(1.0 / s[1])
    B[3, 0] = b1 * ops.num(1.0 / s[3])

    def blocks(t: Any, is_zero: bool) -> tuple[Any, Any]:
        E = ops.zeros(4, 4)
        W = ops.zeros(4, 4)
        if is_zero:
            for i in range(4):
                E[i, i] = ops.num(1.0)
            return E, W
        V = ops.zeros(8, 8)
        for i in range(4):
            for j in range(4):
                V[i, j] = A[i, j] * t
            V[i, 4 + i] = t
        X = ops.expm(V)
        for i in range(4):
            for j in range(4):
                E[i, j] = X[i, j]
                W[i, j] = X[i, 4 + j]
        return E, W

    E1, W1 = blocks(T_minus_d, full_delay)
    E2, W2 = blocks(d, zero_delay)
    WT = W1 + ops.mul(E1, W2)
    Phi4 = ops.mul(E1, E2)
    G0 = ops.mul(W1, B)
    G1 = ops.mul(ops.mul(E1, W2), B)
    AW = ops.mul(A, WT)
    M0 = ops.zeros(5, 5)
    gv = ops.zeros(5, 1)
    Phi = ops.zeros(5, 5)
    Gam = ops.zeros(5, 1)
    for i in range(4):
        for j in range(4):
            M0[i, j] = AW[i, j] / T
            Phi[i, j] = Phi4[i, j]
        M0[i, 4] = G1[i, 0] / T
        Phi[i, 4] = G1[i, 0]
        gv[i, 0] = G0[i, 0] / T
        Gam[i, 0] = G0[i, 0]
    M0[4, 4] = ops.num(-1.0) / T
    gv[4, 0] = ops.num(1.0) / T
    Gam[4, 0] = ops.num(1.0)
    return M0, gv, Phi, Gam


def _float_blocks(robot: Robot, K: float, implementation: Implementation,
                  K_ref: float | None = None) -> tuple[np.ndarray, ...]:
    T, d = implementation.period, implementation.delay
    s = _scales(robot, K if K_ref is None else K_ref)
    a = plant_entries(robot.M, robot.g, robot.l, robot.J1, robot.J2, float(K))
    M0, gv, Phi, Gam = _assemble(_FloatOps, a, s, T, d, T - d, d == 0.0, d == T)
    return M0, gv, Phi, Gam, np.array(s)


def _v(gains: Gains, s: np.ndarray) -> np.ndarray:
    return np.array([[gains.k * gains.f1 * s[0], gains.k * gains.f2 * s[1], gains.k * s[2],
                      0.0, 0.0]])


def hold_matrices(robot: Robot, K: float, implementation: Implementation
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Phi, Gamma0, Gamma1)`` of the exact discretisation, in the plant's own states.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    Phi : numpy.ndarray
        ``e^{A T}``, shape (4, 4).
    Gamma0, Gamma1 : numpy.ndarray
        Input matrices of ``u_k`` and ``u_{k-1}``, shape (4, 1).
    """
    _, _, Phi, Gam, s = _float_blocks(robot, K, implementation)
    S = np.diag(s)
    Si = np.diag(1.0 / s)
    return (S @ Phi[:4, :4] @ Si, S @ Gam[:4, :1], S @ Phi[:4, 4:5])


def sampled_closed_loop_matrix(robot: Robot, gains: Gains, K: float,
                               implementation: Implementation) -> np.ndarray:
    """Closed-loop matrix ``Phi_cl`` (5x5) on ``z_k = [theta, theta_dot, tau, tau_dot, u_{k-1}]``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    numpy.ndarray
        Shape (5, 5), in the plant's own units.
    """
    _, _, Phi, Gam, s = _float_blocks(robot, K, implementation)
    Fs = Phi - Gam @ _v(gains, s)
    S = np.diag([*s, 1.0])
    return S @ Fs @ np.diag(1.0 / np.array([*s, 1.0]))


def sampled_delta_matrix(robot: Robot, gains: Gains, K: float,
                         implementation: Implementation) -> np.ndarray:
    """Delta-form matrix ``G = (Phi_cl - I) / T`` (5x5, scaled states), without cancellation.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    numpy.ndarray
        Shape (5, 5); eigenvalues ``(z - 1)/T`` for the eigenvalues z of ``Phi_cl``, 1/s.
    """
    M0, gv, _, _, s = _float_blocks(robot, K, implementation)
    return M0 - gv @ _v(gains, s)


def sampled_spectral_radius(robot: Robot, gains: Gains, K: float,
                            implementation: Implementation) -> float:
    """Spectral radius of ``Phi_cl`` (floating point, not a certificate).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    float
        ``max |z|`` over the eigenvalues of ``Phi_cl``; below 1 iff the loop is stable at K.
    """
    G = sampled_delta_matrix(robot, gains, K, implementation)
    z = 1.0 + implementation.period * np.linalg.eigvals(G)
    return float(np.max(np.abs(z)))


def sampled_decay_rate(robot: Robot, gains: Gains, K: float,
                       implementation: Implementation) -> float:
    """Equivalent decay rate ``-ln(rho) / T`` of the sampled loop at one K (floating point).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    float
        1/s; positive iff the loop is stable at K. Not a certificate.
    """
    G = sampled_delta_matrix(robot, gains, K, implementation)
    T = implementation.period
    w = np.linalg.eigvals(G)
    # |1 + T w|^2 = 1 + 2 T Re w + T^2 |w|^2, computed without cancellation
    t = 2.0 * T * w.real + T * T * np.abs(w) ** 2
    return float(-np.max(np.log1p(np.maximum(t, -1.0 + 2.0**-52))) / (2.0 * T))


def sampled_polynomial(robot: Robot, gains: Gains, K: float,
                       implementation: Implementation) -> np.ndarray:
    """Characteristic polynomial ``det(z I - Phi_cl)`` (monic, degree 5, highest power first).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    numpy.ndarray
        Six coefficients; equal to ``base + (k f1) n1 + (k f2) n2 + k n3`` of
        :func:`delta_polynomial_data` mapped by ``z = 1 + T w``.
    """
    data = delta_polynomial_data(robot, K, implementation)
    g = data.polynomial(gains)  # in w, highest first
    T = implementation.period
    # det(zI - Phi_cl) = T^5 det(wI - G) with w = (z - 1)/T: sum_j g_j T^j (z - 1)^(5 - j)
    out = np.zeros(6)
    for j, c in enumerate(g):
        out[j:] += c * T**j * np.poly(np.ones(5 - j))
    return out


@dataclass(frozen=True, slots=True)
class DeltaPolynomialData:
    """``det(w I - G) = base + (k f1) n1 + (k f2) n2 + k n3`` at one stiffness (w in 1/s).

    Parameters
    ----------
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    base : numpy.ndarray
        Monic ``det(w I - G0)``, six coefficients, highest power first.
    n : numpy.ndarray
        Shape (3, 6): the coefficients multiplying ``k f1``, ``k f2`` and ``k`` (leading 0).
    """

    K: float
    implementation: Implementation
    base: np.ndarray
    n: np.ndarray

    def polynomial(self, gains: Gains) -> np.ndarray:
        """Coefficients of ``det(w I - G)`` for these gains, highest power first.

        Parameters
        ----------
        gains : Gains
            Controller gains.

        Returns
        -------
        numpy.ndarray
            Six coefficients, monic.
        """
        v = np.array([gains.k * gains.f1, gains.k * gains.f2, gains.k])
        return self.base + v @ self.n


def _faddeev(M: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Charpoly of M and the rows of ``adj(w I - M) b`` (Faddeev-LeVerrier), highest first."""
    n = M.shape[0]
    c = np.zeros(n + 1)
    c[0] = 1.0
    N = np.eye(n)
    adj = np.zeros((n, n + 1))  # adj(wI - M) b = sum_k w^(n-1-k) N_k b
    for k in range(1, n + 1):
        adj[:, k] = N @ b
        MN = M @ N
        c[k] = -np.trace(MN) / k
        N = MN + c[k] * np.eye(n)
    return c, adj


def delta_polynomial_data(robot: Robot, K: float,
                          implementation: Implementation) -> DeltaPolynomialData:
    """The affine structure of ``det(w I - G)`` in ``(k f1, k f2, k)`` at one stiffness.

    ``G = G0 - gv v`` with ``v`` of rank one, so
    ``det(w I - G) = det(w I - G0) + v adj(w I - G0) gv``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    DeltaPolynomialData
        Base polynomial and the three gain-product polynomials (floating point).
    """
    M0, gv, _, _, s = _float_blocks(robot, K, implementation)
    c, adj = _faddeev(M0, gv[:, 0])
    n = np.vstack([adj[0] * s[0], adj[1] * s[1], adj[2] * s[2]])
    return DeltaPolynomialData(K=float(K), implementation=implementation, base=c, n=n)
