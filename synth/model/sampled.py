"""The exact sampled-data closed loop of any :class:`~synth.model.loop.Loop`: zero-order hold,
control period T and computation delay d.

The loop's continuous plant ``x' = A x + B u_cmd`` (order n: the compliant sole, and the
actuator lag and sensor low-pass states when the loop has them, all discretised exactly) is
measured by ``y = C x`` (``C = loop.output_row(f1, f2)``) at ``t_k = k T``; the command
``u_k = -k y(t_k)`` is applied from ``t_k + d`` until ``t_{k+1} + d`` (0 <= d <= T). Over one
period the plant integrates exactly to::

    x_{k+1} = Phi x_k + Gamma0 u_k + Gamma1 u_{k-1}
    Phi = e^{A T},  Gamma0 = W(T - d) B,  Gamma1 = e^{A (T - d)} W(d) B,  W(t) = int_0^t e^{A s} ds

With the held previous input as the extra state, ``z_k = [x_k, u_{k-1}]`` (order n + 1) and
``v = k C`` (so ``u_k = -v x_k``), the closed loop is ``z_{k+1} = Phi_cl z_k``::

    Phi_cl = [[Phi - Gamma0 v, Gamma1],
              [-v,             0     ]]

For ``d = 0``, ``Gamma1 = 0`` and the extra eigenvalue is exactly 0 (it is no pole of the loop:
the certificates drop it); for ``d = T``, ``Gamma0 = 0``. Both matrices ``e^{A t}`` and ``W(t)``
come from one exponential of the augmented matrix ``[[A, I], [0, 0]] t`` (Van Loan), so nothing
is integrated numerically.

To avoid the cancellation in ``Phi_cl - I`` (its eigenvalues are ``e^{lambda T}``, close to 1
for small T), the loop is also written in the *delta* form ``G = (Phi_cl - I) / T``, whose
eigenvalues ``w = (z - 1)/T`` tend to the continuous closed-loop roots as T -> 0. ``G`` is
assembled from ``A W(T) / T = (Phi - I) / T`` without subtracting the identity. Its
characteristic polynomial is affine in ``(k f1, k f2, k)`` for fixed plant parameters (``v`` has
rank one)::

    det(w I - G) = det(w I - G0) + (k f1) n1(w) + (k f2) n2(w) + k n3(w)

(:func:`delta_polynomial_data`). The same assembly (:func:`_assemble`) serves floats
(numpy/scipy, batched over many parameter points) and rigorous ball arithmetic (python-flint
``arb_mat``), see :mod:`synth.analysis.sampled_certificate`. The states are rescaled by a
diagonal similarity of powers of two (angle, rate, torque, torque rate, and the lag states:
acceleration, measured torque), which changes no eigenvalue but keeps the entries of order one.

The *equivalent roots* of the sampled loop are ``s = ln(z) / T`` (principal branch,
``|Im s| <= pi / T``) for the eigenvalues z of ``Phi_cl``: the decay rate, damping ratio and
modulus goals of a sampled loop are defined on them (``docs/sampled_data.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from synth.errors import ParameterError
from synth.model.loop import CompliantSole, Loop, damping_ratios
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
    "as_loop",
    "delta_blocks",
    "delta_matrices",
    "delta_polynomial_data",
    "equivalent_roots",
    "expm_batch",
    "feedback_rows",
    "hold_matrices",
    "plant_entries",
    "sampled_closed_loop_matrix",
    "sampled_damping",
    "sampled_decay_rate",
    "sampled_decay_rates",
    "sampled_delta_matrix",
    "sampled_equivalent_roots",
    "sampled_order",
    "sampled_polynomial",
    "sampled_spectral_radius",
    "sampled_state_scales",
]

Plant = Robot | Loop
"""A sampled loop is built from a :class:`Loop` (a :class:`Robot` means its paper loop)."""


def as_loop(plant: Plant) -> Loop:
    """The loop of ``plant``: a :class:`Loop` itself, or the paper's loop of a :class:`Robot`.

    Parameters
    ----------
    plant : Loop or Robot
        The plant.

    Returns
    -------
    Loop
        A compliant-sole loop (the sampled loop needs its open-loop matrices).
    """
    if isinstance(plant, Robot):
        return Loop.compliant_sole(plant)
    if isinstance(plant, Loop):
        if not isinstance(plant.model, CompliantSole):
            raise ParameterError(
                f"the sampled-data loop needs the open-loop matrices of its plant; loop "
                f"{plant.model.name!r} gives only its closed-loop matrix. Use a compliant-sole "
                "loop (Loop.compliant_sole).")
        return plant
    raise ParameterError(f"expected a Robot or a Loop, got {type(plant).__name__}.")


def sampled_order(loop: Loop, implementation: Implementation) -> int:
    """Degree of the sampled loop's characteristic polynomial that the certificates use.

    Parameters
    ----------
    loop : Loop
        The continuous loop (order n).
    implementation : Implementation
        Period and delay.

    Returns
    -------
    int
        ``n + 1`` (the held input is a state) with a delay, ``n`` without one (the extra
        eigenvalue is exactly 0 and no pole of the loop).
    """
    return loop.order + (0 if implementation.delay == 0.0 else 1)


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


def sampled_state_scales(loop: Loop, K_ref: float, *, Mgl: float | None = None,
                         J: float | None = None) -> tuple[float, ...]:
    """Diagonal similarity ``x = S x~`` of the plant states, powers of two.

    Angle 1, rate ``w``, torque ``K``, torque rate ``K w``, actuator state (an acceleration)
    ``w^2``, measured torque ``K`` (``w = sqrt(max(K_ref, Mgl) / J)``, each rounded to a power
    of two so that the similarity is exact).

    Parameters
    ----------
    loop : Loop
        The loop (its states).
    K_ref : float
        Reference stiffness, N m/rad.
    Mgl, J : float, optional
        Gravity stiffness (N m/rad) and inertia (kg m^2) of the scale (default the loop's).

    Returns
    -------
    tuple of float
        One scale per plant state.
    """
    robot = loop.robot
    Mgl = robot.Mgl if Mgl is None else Mgl
    J = robot.J if J is None else J
    w = math.sqrt(max(K_ref, Mgl) / J)
    p2 = lambda x: 2.0 ** round(math.log2(x))  # noqa: E731
    per = {"theta": 1.0, "theta_dot": p2(w), "tau": p2(K_ref), "tau_dot": p2(K_ref) * p2(w),
           "u": p2(w) * p2(w), "tau_m": p2(K_ref)}
    return tuple(per[name] for name in loop.states)


# Pade approximants of exp (Higham 2005, "The scaling and squaring method for the matrix
# exponential revisited"): the degree m serves 1-norms up to theta_m in double precision.
_PADE = {
    3: (1.495585217958292e-2, (120.0, 60.0, 12.0, 1.0)),
    5: (2.539398330063230e-1, (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0)),
    7: (9.504178996162932e-1, (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0,
                               56.0, 1.0)),
    9: (2.097847961257068, (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                            30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0)),
    13: (5.371920351148152, (64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                             1187353796428800.0, 129060195264000.0, 10559470521600.0,
                             670442572800.0, 33522128640.0, 1323241920.0, 40840800.0,
                             960960.0, 16380.0, 182.0, 1.0)),
}


def expm_batch(X: Any) -> np.ndarray:
    """Matrix exponentials of a stack of square matrices (floating point, numpy only).

    Scaling and squaring with a diagonal Pade approximant (Higham 2005): one degree for the
    stack (the smallest that serves its largest 1-norm), the scaling per matrix. Vectorised
    over the stack, and free of the threaded BLAS calls that make one small exponential at a
    time slow on a busy machine. Not a certificate (the ball exponentials are Arb's).

    Parameters
    ----------
    X : array_like
        Shape ``(N, m, m)``.

    Returns
    -------
    numpy.ndarray
        ``exp(X[i])`` for each i, shape ``(N, m, m)``.
    """
    X = np.array(X, dtype=float, ndmin=3)
    N, m, _ = X.shape
    if N == 0:
        return X.copy()
    norm = np.abs(X).sum(axis=1).max(axis=1)  # 1-norm: the largest column sum
    top = float(np.max(norm)) if np.all(np.isfinite(norm)) else math.inf
    deg = next((d for d in (3, 5, 7, 9) if top <= _PADE[d][0]), 13)
    theta, b = _PADE[deg]
    if deg == 13 and math.isfinite(top):
        s = np.maximum(np.ceil(np.log2(np.maximum(norm, theta) / theta)), 0.0).astype(int)
        X = X / (2.0 ** s)[:, None, None]
    else:
        s = np.zeros(N, dtype=int)
    eye = np.broadcast_to(np.eye(m), X.shape)
    X2 = X @ X
    if deg == 13:
        X4 = X2 @ X2
        X6 = X4 @ X2
        U = X @ (X6 @ (b[13] * X6 + b[11] * X4 + b[9] * X2)
                 + b[7] * X6 + b[5] * X4 + b[3] * X2 + b[1] * eye)
        V = (X6 @ (b[12] * X6 + b[10] * X4 + b[8] * X2)
             + b[6] * X6 + b[4] * X4 + b[2] * X2 + b[0] * eye)
    else:
        powers = [eye, X2]
        while len(powers) < (deg + 1) // 2:
            powers.append(powers[-1] @ X2)
        U = X @ sum(b[2 * j + 1] * P for j, P in enumerate(powers))
        V = sum(b[2 * j] * P for j, P in enumerate(powers))
    R = np.linalg.solve(V - U, V + U)
    for j in range(int(s.max())):
        sel = s > j
        R[sel] = R[sel] @ R[sel]
    return R


class _FloatOps:
    """numpy/scipy back end of :func:`_assemble`, batched over N parameter points: every
    matrix has shape (N, rows, cols). (The ball-arithmetic back ends live in
    :mod:`synth.analysis.sampled_certificate`.)"""

    def __init__(self, n: int) -> None:
        self.n = n

    @staticmethod
    def const(x: float) -> float:
        return float(x)

    @staticmethod
    def is_zero(x: Any) -> bool:
        return not np.any(np.asarray(x) != 0)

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

    def vanloan(self, A: np.ndarray, t: Any) -> tuple[np.ndarray, np.ndarray]:
        n = A.shape[1]
        V = np.zeros((self.n, 2 * n, 2 * n))
        V[:, :n, :n] = A * t
        V[:, :n, n:] = np.eye(n) * t
        X = expm_batch(V)
        return X[:, :n, :n], X[:, :n, n:]

    @staticmethod
    def stack(grid: list[list[np.ndarray]]) -> np.ndarray:
        return np.concatenate([np.concatenate(line, axis=2) for line in grid], axis=1)


def _assemble(ops: Any, A: list[list[Any]], B: list[Any], s: tuple[float, ...], T: Any,
              d: Any, T_minus_d: Any, zero_delay: bool, full_delay: bool, *,
              want_phi: bool = True) -> tuple[Any, Any, Any, Any]:
    """``(M0, gv, Phi, Gamma)`` in the scaled states, for any back end ``ops``.

    ``G = M0 - gv v~`` and ``Phi_cl = Phi - Gamma v~`` with ``v~ = [k C_j s_j, ..., 0]``.
    ``A`` (n x n) and ``B`` (n) are the loop's open-loop entries in the back end's scalars
    (unscaled); ``s`` the state scales; ``T``, ``d`` and ``T - d`` back-end scalars.
    ``ops.vanloan(A, t)`` returns ``(e^{A t}, W(t))`` from the exponential of
    ``[[A, I], [0, 0]] t``. With ``want_phi`` False, ``Phi`` and ``Gamma`` are None (the
    certificate needs only the delta form).
    """
    n = len(B)
    z = ops.const(0.0)
    At = ops.mat([[z if ops.is_zero(A[i][j]) else A[i][j] * (s[j] / s[i]) for j in range(n)]
                  for i in range(n)])
    Bt = ops.mat([[z if ops.is_zero(B[i]) else B[i] * (1.0 / s[i])] for i in range(n)])

    def blocks(t: Any, is_zero: bool) -> tuple[Any, Any]:
        if is_zero:
            return ops.eye(n), ops.zeros(n, n)
        return ops.vanloan(At, t)

    E1, W1 = blocks(T_minus_d, full_delay)
    E2, W2 = blocks(d, zero_delay)
    WT = ops.add(W1, ops.mul(E1, W2))
    G0 = ops.mul(W1, Bt)
    G1 = ops.mul(ops.mul(E1, W2), Bt)
    invT = ops.const(1.0) / T
    M0 = ops.stack([[ops.scale(ops.mul(At, WT), invT), ops.scale(G1, invT)],
                    [ops.zeros(1, n), ops.mat([[-invT]])]])
    gv = ops.stack([[ops.scale(G0, invT)], [ops.mat([[invT]])]])
    if not want_phi:
        return M0, gv, None, None
    Phi = ops.stack([[ops.mul(E1, E2), G1], [ops.zeros(1, n), ops.zeros(1, 1)]])
    Gam = ops.stack([[G0], [ops.mat([[ops.const(1.0)]])]])
    return M0, gv, Phi, Gam


def _coordinate_arrays(loop: Loop, X: Mapping[str, Any] | None, K: Any) -> dict[str, Any]:
    """Coordinates of the loop at stiffness values ``K`` (arrays), with overrides ``X``."""
    Ks = np.atleast_1d(np.asarray(K, dtype=float))
    x = loop.coordinates(Ks)
    for name, value in (X or {}).items():
        if name not in x:
            raise ParameterError(
                f"loop {loop.model.name!r} has no coordinate {name!r}; its coordinates are "
                f"{', '.join(loop.model.coordinates)}.")
        x[name] = np.broadcast_to(np.asarray(value, dtype=float), Ks.shape)
    return x


def _float_blocks(loop: Loop, x: Mapping[str, Any], implementation: Implementation,
                  K_ref: float | None = None) -> tuple[np.ndarray, ...]:
    """Batched float ``(M0, gv, Phi, Gamma, s)`` at the coordinate arrays ``x``."""
    Ks = np.asarray(x["K"], dtype=float)
    T, d = implementation.period, implementation.delay
    s = sampled_state_scales(loop, float(np.sqrt(Ks.min() * Ks.max())) if K_ref is None
                             else K_ref)
    A, B = loop.model.open_loop(x)
    M0, gv, Phi, Gam = _assemble(_FloatOps(len(Ks)), A, B, s, T, d, T - d, d == 0.0, d == T)
    return M0, gv, Phi, Gam, np.array(s)


def _gain_arrays(gains: Gains | Any, N: int) -> np.ndarray:
    if isinstance(gains, Gains):
        return np.broadcast_to(np.array(gains.as_tuple(), dtype=float), (N, 3))
    g = np.asarray(gains, dtype=float)
    if g.shape[-1] != 3:
        raise ParameterError(f"gains must be Gains or an array (..., 3) of (f1, f2, k), "
                             f"got shape {g.shape}.")
    return np.broadcast_to(g, (N, 3))


def _v(loop: Loop, gains: Gains | Any, s: np.ndarray, N: int) -> np.ndarray:
    """Rows ``v~ = k [C_j s_j] + [0]`` of the scaled loop, shape (N, 1, n + 1)."""
    g = _gain_arrays(gains, N)
    f1, f2, k = g[:, 0], g[:, 1], g[:, 2]
    C = loop.model.output_row(f1, f2)
    n = loop.order
    out = np.zeros((N, 1, n + 1))
    for j in range(n):
        out[:, 0, j] = k * C[j] * s[j]
    return out


def delta_matrices(plant: Plant, gains: Gains | Any, K: Any, implementation: Implementation,
                   *, coordinates: Mapping[str, Any] | None = None,
                   K_ref: float | None = None) -> np.ndarray:
    """Delta-form matrices ``G = (Phi_cl - I)/T`` (scaled states) at many points at once.

    Parameters
    ----------
    plant : Loop or Robot
        The loop.
    gains : Gains or array_like
        Gains, or an array ``(N, 3)`` of ``(f1, f2, k)`` (one row per point).
    K : array_like
        Stiffness values, N m/rad (N points).
    implementation : Implementation
        Period and delay.
    coordinates : mapping, optional
        Other loop coordinates per point (``Mgl``, ``J1``, ``J2``, ``ta``, ``ts``; arrays of N or
        scalars), overriding the loop's values.
    K_ref : float, optional
        Reference stiffness of the state scales (default the geometric mean of K).

    Returns
    -------
    numpy.ndarray
        Shape ``(N, n + 1, n + 1)``; eigenvalues ``(z - 1)/T`` of ``Phi_cl``, 1/s.
    """
    loop = as_loop(plant)
    x = _coordinate_arrays(loop, coordinates, K)
    M0, gv, _, _, s = _float_blocks(loop, x, implementation, K_ref)
    return M0 - gv @ _v(loop, gains, s, M0.shape[0])


def delta_blocks(plant: Plant, K: Any, implementation: Implementation, *,
                 coordinates: Mapping[str, Any] | None = None, K_ref: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The gain-free parts of the delta form at many plant points: ``G = M0 - gv v~``.

    Parameters
    ----------
    plant : Loop or Robot
        The loop.
    K : array_like
        Stiffness values, N m/rad (N points).
    implementation : Implementation
        Period and delay.
    coordinates : mapping, optional
        Other loop coordinates per point (see :func:`delta_matrices`).
    K_ref : float, optional
        Reference stiffness of the state scales (default the geometric mean of K).

    Returns
    -------
    M0 : numpy.ndarray
        Shape ``(N, n + 1, n + 1)``.
    gv : numpy.ndarray
        Shape ``(N, n + 1, 1)``.
    scales : numpy.ndarray
        The state scales (``n``), for :func:`feedback_rows`.
    """
    loop = as_loop(plant)
    x = _coordinate_arrays(loop, coordinates, K)
    M0, gv, _, _, s = _float_blocks(loop, x, implementation, K_ref)
    return M0, gv, s


def feedback_rows(plant: Plant, gains: Any, scales: np.ndarray) -> np.ndarray:
    """Rows ``v~`` of the scaled delta form for many gains (see :func:`delta_blocks`).

    Parameters
    ----------
    plant : Loop or Robot
        The loop.
    gains : array_like
        Shape ``(N, 3)``: ``(f1, f2, k)`` per point.
    scales : numpy.ndarray
        The state scales of :func:`delta_blocks`.

    Returns
    -------
    numpy.ndarray
        Shape ``(N, 1, n + 1)``.
    """
    g = np.asarray(gains, dtype=float)
    return _v(as_loop(plant), g, scales, g.shape[0])


def equivalent_roots(w: Any, period: float) -> np.ndarray:
    """Equivalent roots ``s = ln(1 + T w) / T`` of delta-form eigenvalues (principal branch).

    Parameters
    ----------
    w : array_like
        Eigenvalues ``(z - 1)/T`` of the delta form, 1/s.
    period : float
        Control period T, s.

    Returns
    -------
    numpy.ndarray
        Complex ``s``, 1/s; ``Im s`` in ``(-pi/T, pi/T]``; ``-inf`` real part where ``z = 0``.
    """
    w = np.asarray(w, dtype=complex)
    T = float(period)
    z = 1.0 + T * w
    # ln|z| = log1p(2 T Re w + T^2 |w|^2) / 2: no cancellation for small T w
    t = 2.0 * T * w.real + T * T * np.abs(w) ** 2
    with np.errstate(divide="ignore"):
        re = np.where(np.abs(z) > 0, 0.5 * np.log1p(np.maximum(t, -1.0)), -np.inf)
    out = np.empty(z.shape, dtype=complex)
    out.real = re / T
    out.imag = np.angle(z) / T
    return out


def sampled_equivalent_roots(plant: Plant, gains: Gains | Any, K: Any,
                             implementation: Implementation, *,
                             coordinates: Mapping[str, Any] | None = None) -> np.ndarray:
    """Equivalent roots ``ln(z)/T`` of the sampled loop's poles at many points (floating point).

    Without a delay the extra eigenvalue ``z = 0`` of the held input is no pole and is left
    out (``n`` roots per point); with a delay there are ``n + 1``.

    Parameters
    ----------
    plant : Loop or Robot
        The loop.
    gains : Gains or array_like
        Gains, or an array ``(N, 3)``.
    K : array_like
        Stiffness values, N m/rad.
    implementation : Implementation
        Period and delay.
    coordinates : mapping, optional
        Other loop coordinates per point (see :func:`delta_matrices`).

    Returns
    -------
    numpy.ndarray
        Complex, shape ``(N, n)`` or ``(N, n + 1)``, 1/s. Not a certificate.
    """
    loop = as_loop(plant)
    G = delta_matrices(loop, gains, K, implementation, coordinates=coordinates)
    m = sampled_order(loop, implementation)
    return equivalent_roots(np.linalg.eigvals(G[:, :m, :m]), implementation.period)


def _rates_from_delta(G: np.ndarray, T: float) -> np.ndarray:
    w = np.linalg.eigvals(G)
    # |1 + T w|^2 = 1 + t with t = 2 T Re w + T^2 |w|^2: no cancellation
    t = 2.0 * T * w.real + T * T * np.abs(w) ** 2
    return -np.max(np.log1p(np.maximum(t, -1.0 + 2.0**-52)), axis=1) / (2 * T)


def sampled_decay_rates(plant: Plant, gains: Gains | Any, Ks: Any,
                        implementation: Implementation, *,
                        coordinates: Mapping[str, Any] | None = None) -> np.ndarray:
    """:func:`sampled_decay_rate` for many points at once (floating point).

    Parameters
    ----------
    plant : Loop or Robot
        The loop (a Robot: its paper loop).
    gains : Gains or array_like
        Controller gains, or an array ``(N, 3)`` of ``(f1, f2, k)`` per point.
    Ks : array_like
        Sole stiffness values, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    coordinates : mapping, optional
        Other loop coordinates per point (``Mgl``, ``J1``, ``J2``, ``ta``, ``ts``).

    Returns
    -------
    numpy.ndarray
        Decay rates ``-ln(rho(Phi_cl)) / T``, 1/s, one per point. Not a certificate.
    """
    loop = as_loop(plant)
    Ks = np.atleast_1d(np.asarray(Ks, dtype=float))
    N = len(Ks)
    g = _gain_arrays(gains, N)
    coords = {n: np.broadcast_to(np.asarray(v, dtype=float), Ks.shape)
              for n, v in (coordinates or {}).items()}
    out = np.empty(N)
    T = implementation.period
    for i0 in range(0, N, 256):
        sl = slice(i0, i0 + 256)
        G = delta_matrices(loop, g[sl], Ks[sl], implementation,
                           coordinates={n: v[sl] for n, v in coords.items()})
        out[sl] = _rates_from_delta(G, T)
    return out


def hold_matrices(plant: Plant, K: float, implementation: Implementation
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Phi, Gamma0, Gamma1)`` of the exact discretisation, in the plant's own states.

    Parameters
    ----------
    plant : Loop or Robot
        The loop (a Robot: its paper loop).
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    Phi : numpy.ndarray
        ``e^{A T}``, shape (n, n).
    Gamma0, Gamma1 : numpy.ndarray
        Input matrices of ``u_k`` and ``u_{k-1}``, shape (n, 1).
    """
    loop = as_loop(plant)
    n = loop.order
    _, _, Phi, Gam, s = _float_blocks(loop, _coordinate_arrays(loop, None, K), implementation)
    Phi, Gam = Phi[0], Gam[0]
    S = np.diag(s)
    Si = np.diag(1.0 / s)
    return (S @ Phi[:n, :n] @ Si, S @ Gam[:n, :1], S @ Phi[:n, n:n + 1])


def sampled_closed_loop_matrix(plant: Plant, gains: Gains, K: float,
                               implementation: Implementation) -> np.ndarray:
    """Closed-loop matrix ``Phi_cl`` on ``z_k = [x_k, u_{k-1}]`` (order n + 1).

    Parameters
    ----------
    plant : Loop or Robot
        The loop (a Robot: its paper loop, states ``theta, theta_dot, tau, tau_dot``).
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    numpy.ndarray
        Shape (n + 1, n + 1), in the plant's own units.
    """
    loop = as_loop(plant)
    _, _, Phi, Gam, s = _float_blocks(loop, _coordinate_arrays(loop, None, K), implementation)
    Fs = Phi[0] - Gam[0] @ _v(loop, gains, s, 1)[0]
    S = np.array([*s, 1.0])
    return (S[:, None] * Fs) / S[None, :]


def sampled_delta_matrix(plant: Plant, gains: Gains, K: float,
                         implementation: Implementation) -> np.ndarray:
    """Delta-form matrix ``G = (Phi_cl - I) / T`` (scaled states), without cancellation.

    Parameters
    ----------
    plant : Loop or Robot
        The loop (a Robot: its paper loop).
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    numpy.ndarray
        Shape (n + 1, n + 1); eigenvalues ``(z - 1)/T`` for the eigenvalues z of ``Phi_cl``,
        1/s.
    """
    return delta_matrices(plant, gains, [K], implementation)[0]


def sampled_spectral_radius(plant: Plant, gains: Gains, K: float,
                            implementation: Implementation) -> float:
    """Spectral radius of ``Phi_cl`` (floating point, not a certificate).

    Parameters
    ----------
    plant : Loop or Robot
        The loop (a Robot: its paper loop).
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
    G = sampled_delta_matrix(plant, gains, K, implementation)
    z = 1.0 + implementation.period * np.linalg.eigvals(G)
    return float(np.max(np.abs(z)))


def sampled_decay_rate(plant: Plant, gains: Gains, K: float,
                       implementation: Implementation) -> float:
    """Equivalent decay rate ``-ln(rho) / T`` of the sampled loop at one K (floating point).

    Parameters
    ----------
    plant : Loop or Robot
        The loop (a Robot: its paper loop).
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
    return float(sampled_decay_rates(plant, gains, [K], implementation)[0])


def sampled_polynomial(plant: Plant, gains: Gains, K: float,
                       implementation: Implementation) -> np.ndarray:
    """Characteristic polynomial ``det(z I - Phi_cl)`` (monic, degree n + 1, highest first).

    Parameters
    ----------
    plant : Loop or Robot
        The loop (a Robot: its paper loop).
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.

    Returns
    -------
    numpy.ndarray
        ``n + 2`` coefficients; equal to ``base + (k f1) n1 + (k f2) n2 + k n3`` of
        :func:`delta_polynomial_data` mapped by ``z = 1 + T w``.
    """
    data = delta_polynomial_data(plant, K, implementation)
    g = data.polynomial(gains)  # in w, highest first
    T = implementation.period
    m = len(g) - 1
    # det(zI - Phi_cl) = T^m det(wI - G) with w = (z - 1)/T: sum_j g_j T^j (z - 1)^(m - j)
    out = np.zeros(m + 1)
    for j, c in enumerate(g):
        out[j:] += c * T**j * np.poly(np.ones(m - j))
    return out


@dataclass(frozen=True, slots=True)
class DeltaPolynomialData:
    """``det(w I - G) = base + (k f1) n1 + (k f2) n2 + k n3`` at one point (w in 1/s).

    Parameters
    ----------
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    base : numpy.ndarray
        Monic ``det(w I - G0)``, ``n + 2`` coefficients, highest power first.
    n : numpy.ndarray
        Shape (3, n + 2): the coefficients multiplying ``k f1``, ``k f2`` and ``k`` (leading 0).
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
            ``n + 2`` coefficients, monic.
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


def delta_polynomial_data(plant: Plant, K: float, implementation: Implementation, *,
                          coordinates: Mapping[str, float] | None = None,
                          poles_only: bool = False) -> DeltaPolynomialData:
    """The affine structure of ``det(w I - G)`` in ``(k f1, k f2, k)`` at one point.

    ``G = G0 - gv v`` with ``v`` of rank one, so
    ``det(w I - G) = det(w I - G0) + v adj(w I - G0) gv``.

    Parameters
    ----------
    plant : Loop or Robot
        The loop (a Robot: its paper loop).
    K : float
        Sole stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    coordinates : mapping, optional
        Other loop coordinates (``Mgl``, ``J1``, ``J2``, ``ta``, ``ts``), overriding the loop's.
    poles_only : bool, optional
        Without a delay, leave out the exact factor ``w + 1/T`` of the held input (its
        eigenvalue ``z = 0`` is no pole): degree n instead of n + 1.

    Returns
    -------
    DeltaPolynomialData
        Base polynomial and the three gain-product polynomials (floating point).
    """
    loop = as_loop(plant)
    x = _coordinate_arrays(loop, coordinates, K)
    M0, gv, _, _, s = _float_blocks(loop, x, implementation)
    m = sampled_order(loop, implementation) if poles_only else loop.order + 1
    c, adj = _faddeev(M0[0][:m, :m], gv[0][:m, 0])
    # v = k f1 C_theta + k f2 C_theta_dot + k C_out with C the output row (f1, f2 factored out)
    out = loop.states.index("tau_m") if "tau_m" in loop.states else loop.states.index("tau")
    n = np.vstack([adj[0] * s[0], adj[1] * s[1], adj[out] * s[out]])
    return DeltaPolynomialData(K=float(K), implementation=implementation, base=c, n=n)


def sampled_damping(roots: Any) -> np.ndarray:
    """Damping ratios of equivalent roots (the one convention of :func:`damping_ratios`).

    Parameters
    ----------
    roots : array_like
        Equivalent roots ``ln(z)/T``, 1/s.

    Returns
    -------
    numpy.ndarray
        ``-Re s / |s|`` (1 for a root at ``-inf``).
    """
    r = np.asarray(roots, dtype=complex)
    fin = np.isfinite(r.real)
    return np.where(fin, damping_ratios(np.where(fin, r, -1.0)), 1.0)
