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
from typing import Any, Protocol

import numpy as np

from synth.model.parameters import Gains, Robot
from synth.model.polynomials import plant_coefficients


class Implementation(Protocol):
    """What the sampled loop needs of a controller implementation (the ``[implementation]``
    table, :class:`synth.problem.implementation.Implementation`): period and delay, s."""

    @property
    def period(self) -> float:
        """Control period T, s."""

    @property
    def delay(self) -> float:
        """Computation delay, s, in [0, T]."""

__all__ = [
    "DeltaPolynomialData",
    "delta_polynomial_data",
    "hold_matrices",
    "plant_entries",
    "sampled_closed_loop_matrix",
    "sampled_decay_rate",
    "sampled_decay_rates",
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
    return plant_coefficients(M * g * l, J1 + J2, J1, K)


def _scales(robot: Robot, K_ref: float) -> tuple[float, float, float, float]:
    """Diagonal similarity ``x = S x~`` (angle, rate, torque, torque rate), powers of two."""
    w = math.sqrt(max(K_ref, robot.Mgl) / robot.J)
    p2 = lambda x: 2.0 ** round(math.log2(x))  # noqa: E731
    return (1.0, p2(w), p2(K_ref), p2(K_ref) * p2(w))


class _FloatOps:
    """numpy/scipy back end of :func:`_assemble`, batched over N stiffness values: every matrix
    has shape (N, rows, cols). (The ball-arithmetic back ends live in
    :mod:`synth.analysis.sampled_certificate`.)"""

    def __init__(self, n: int) -> None:
        self.n = n

    @staticmethod
    def const(x: float) -> float:
        return float(x)

    def mat(self, rows: list[list[Any]]) -> np.ndarray:
        out = np.empty((self.n, len(rows), len(rows[0])))
        for i, row in enumerate(rows):
            for j, x in enumerate(row):
                out[:, i, j] = x
        return out

    def eye(self, n: int) -> np.ndarray:
        return np.broadcast_to(np.eye(n), (self.n, n, n)).copy()

    def zeros(self, r: int, c: int) -> np.ndarray:
        return np.zeros((self.n, r, c))

    @staticmethod
    def add(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        return X + Y

    @staticmethod
    def scale(X: np.ndarray, t: Any) -> np.ndarray:
        return X * t

    @staticmethod
    def mul(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        return X @ Y

    @staticmethod
    def expm(X: np.ndarray) -> np.ndarray:
        from scipy.linalg import expm

        return expm(X)

    @staticmethod
    def block(X: np.ndarray, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        return X[:, r0:r1, c0:c1]

    def vanloan(self, A: np.ndarray, t: Any) -> tuple[np.ndarray, np.ndarray]:
        n = A.shape[1]
        V = np.zeros((self.n, 2 * n, 2 * n))
        V[:, :n, :n] = A * t
        V[:, :n, n:] = np.eye(n) * t
        X = self.expm(V)
        return X[:, :n, :n], X[:, :n, n:]

    @staticmethod
    def stack(grid: list[list[np.ndarray]]) -> np.ndarray:
        return np.concatenate([np.concatenate(line, axis=2) for line in grid], axis=1)


def _assemble(ops: Any, a: tuple[Any, Any, Any], s: tuple[float, ...], T: Any, d: Any,
              T_minus_d: Any, zero_delay: bool, full_delay: bool, *, want_phi: bool = True
              ) -> tuple[Any, Any, Any, Any]:
    """``(M0, gv, Phi, Gamma)`` in the scaled states, for any back end ``ops``.

    ``G = M0 - gv v~`` and ``Phi_cl = Phi - Gamma v~`` with ``v~ = [k f1 s0, k f2 s1, k s2, 0,
    0]``. ``a = (a1, a2, b1)`` are the entries of :func:`plant_entries` in the back end's
    scalars; ``T``, ``d`` and ``T - d`` are its scalars too. ``ops.vanloan(A, t)`` returns
    ``(e^{A t}, W(t))`` from the exponential of ``[[A, I], [0, 0]] t``. With ``want_phi``
    False, ``Phi`` and ``Gamma`` are None (the certificate needs only the delta form).
    """
    a1, a2, b1 = a
    z = ops.const(0.0)
    A = ops.mat([[z, ops.const(s[1] / s[0]), z, z],
                 [z, z, z, z],
                 [z, z, z, ops.const(s[3] / s[2])],
                 [a1 * (s[0] / s[3]), z, a2 * (s[2] / s[3]), z]])
    B = ops.mat([[z], [ops.const(1.0 / s[1])], [z], [b1 * (1.0 / s[3])]])

    def blocks(t: Any, is_zero: bool) -> tuple[Any, Any]:
        if is_zero:
            return ops.eye(4), ops.zeros(4, 4)
        return ops.vanloan(A, t)

    E1, W1 = blocks(T_minus_d, full_delay)
    E2, W2 = blocks(d, zero_delay)
    WT = ops.add(W1, ops.mul(E1, W2))
    G0 = ops.mul(W1, B)
    G1 = ops.mul(ops.mul(E1, W2), B)
    invT = ops.const(1.0) / T
    M0 = ops.stack([[ops.scale(ops.mul(A, WT), invT), ops.scale(G1, invT)],
                    [ops.zeros(1, 4), ops.mat([[-invT]])]])
    gv = ops.stack([[ops.scale(G0, invT)], [ops.mat([[invT]])]])
    if not want_phi:
        return M0, gv, None, None
    Phi = ops.stack([[ops.mul(E1, E2), G1], [ops.zeros(1, 4), ops.zeros(1, 1)]])
    Gam = ops.stack([[G0], [ops.mat([[ops.const(1.0)]])]])
    return M0, gv, Phi, Gam


def _float_blocks(robot: Robot, K: Any, implementation: Implementation,
                  K_ref: float | None = None) -> tuple[np.ndarray, ...]:
    """Batched float ``(M0, gv, Phi, Gamma, s)`` for an array of stiffness values."""
    Ks = np.atleast_1d(np.asarray(K, dtype=float))
    T, d = implementation.period, implementation.delay
    s = _scales(robot, float(np.sqrt(Ks.min() * Ks.max())) if K_ref is None else K_ref)
    a = plant_entries(robot.M, robot.g, robot.l, robot.J1, robot.J2, Ks)
    M0, gv, Phi, Gam = _assemble(_FloatOps(len(Ks)), a, s, T, d, T - d, d == 0.0, d == T)
    return M0, gv, Phi, Gam, np.array(s)


def _v(gains: Gains, s: np.ndarray) -> np.ndarray:
    return np.array([[gains.k * gains.f1 * s[0], gains.k * gains.f2 * s[1], gains.k * s[2],
                      0.0, 0.0]])


def sampled_decay_rates(robot: Robot, gains: Gains, Ks: Any,
                        implementation: Implementation) -> np.ndarray:
    """:func:`sampled_decay_rate` for many stiffness values at once (floating point).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    Ks : array_like
        Sole stiffness values, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    numpy.ndarray
        Decay rates ``-ln(rho(Phi_cl(K))) / T``, 1/s, one per K. Not a certificate.
    """
    Ks = np.atleast_1d(np.asarray(Ks, dtype=float))
    out = np.empty(len(Ks))
    T = implementation.period
    for i0 in range(0, len(Ks), 256):
        chunk = Ks[i0:i0 + 256]
        M0, gv, _, _, s = _float_blocks(robot, chunk, implementation)
        w = np.linalg.eigvals(M0 - gv @ _v(gains, s))
        # |1 + T w|^2 = 1 + t with t = 2 T Re w + T^2 |w|^2: no cancellation
        t = 2.0 * T * w.real + T * T * np.abs(w) ** 2
        out[i0:i0 + 256] = -np.max(np.log1p(np.maximum(t, -1.0 + 2.0**-52)), axis=1) / (2 * T)
    return out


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
    Phi, Gam = Phi[0], Gam[0]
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
    Fs = Phi[0] - Gam[0] @ _v(gains, s)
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
    return M0[0] - gv[0] @ _v(gains, s)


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
    return float(sampled_decay_rates(robot, gains, [K], implementation)[0])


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
    c, adj = _faddeev(M0[0], gv[0][:, 0])
    n = np.vstack([adj[0] * s[0], adj[1] * s[1], adj[2] * s[2]])
    return DeltaPolynomialData(K=float(K), implementation=implementation, base=c, n=n)
