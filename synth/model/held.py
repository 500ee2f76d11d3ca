"""The loop that runs between samples: exact simulation of a sampled loop with its zero-order
hold and computation delay, for any loop order, linear or with the nonlinear body torque.

A digital controller samples the output ``y = C x`` at ``t_k = k T`` and applies the command
``u_k = -k y(t_k)`` from ``t_k + d`` until ``t_{k+1} + d`` (zero-order hold, ``0 <= d <= T``);
before the first sample's command takes effect the hold carries ``u_{-1} = 0``. Between these
events the plant integrates with a constant input::

    x' = A x + B u_held + E (d_ext + r(x))

with ``(A, B)`` the open loop of :meth:`synth.model.loop.Loop.open_loop_matrices` (input
``u_cmd``: the body acceleration, or its command with an actuator lag), ``E`` the column of an
external body torque ``d_ext`` (N m), and ``r`` the nonlinear remainder of seed Eq. 9-10 written
in the linear model's coordinates (:func:`nonlinear_torque`): ``r = 0`` for the linear model.

**Linear model: exact.** With the held input and the torque as two constant states, each stretch
between events is one matrix exponential of the augmented matrix ``[[A, B, E], [0, 0, 0]]``
(Van Loan), so the states at every event and at every output time are exact up to rounding.

**Nonlinear model: exponential collocation.** The linear part is still propagated exactly; only
the scalar remainder ``r(t)`` is approximated on each stretch, by its interpolant through
:data:`NODES` Gauss-Legendre nodes whose values are solved by fixed-point iteration (the
iteration contracts by ``~ h^2 Mgl / J``, about 1e-4 at h = 5 ms). The forced response to each
interpolation basis polynomial is again one matrix exponential (a chain of integrators appended
to the augmented matrix). The error is a fraction of ``r`` itself, which is already of order
``theta^3`` against the response's ``theta``: far below the nonlinear effect the model is run
to show (``tests/test_time_response.py`` compares with ``solve_ivp`` at rtol 1e-12 between
events).

The states are rescaled by ``diag(1, 1, K, K, 1, K)`` (angle, rate, torque, torque rate,
acceleration, measured torque), which keeps every matrix entry of the order of the squared
closed-loop frequencies.

This is a local discretisation built from ``loop.open_loop_matrices`` and ``loop.output_matrix``
only, so it holds for any loop order; :mod:`synth.model.sampled` holds the discretisation the
sampled-data certificate uses (the same ``Phi``, ``Gamma0``, ``Gamma1``).
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from synth.errors import ParameterError, SolverError
from synth.model.loop import CompliantSole, Loop
from synth.model.parameters import Gains

__all__ = [
    "NODES",
    "HeldLoop",
    "HeldTrajectory",
    "expm_stack",
    "nonlinear_torque",
    "state_scales",
    "torque_column",
]

NODES = 3
"""Gauss-Legendre collocation nodes per stretch between events (nonlinear model)."""

_SNAP = 1e-9
"""Output times within this fraction of a period of an event are taken at the event (the
value after it: the hold is right-continuous)."""


def expm_stack(M: np.ndarray) -> np.ndarray:
    """Matrix exponentials of a stack of small matrices by scaling and squaring of a Taylor
    polynomial, in plain numpy (no LAPACK call, so no thread start-up per matrix).

    Each matrix is divided by ``2^s`` with ``s`` the least integer making its 1-norm at most
    1/4, the exponential of that is summed to degree 16 (truncation below 1e-24 of the norm),
    and the result squared ``s`` times.

    Parameters
    ----------
    M : numpy.ndarray
        Shape (..., n, n).

    Returns
    -------
    numpy.ndarray
        ``expm(M)``, same shape.
    """
    M = np.asarray(M, dtype=float)
    norms = np.abs(M).sum(axis=-2).max(axis=-1)
    with np.errstate(divide="ignore"):
        s = np.ceil(np.log2(np.maximum(norms, 1e-300) / 0.25))
    s = np.clip(s, 0, 1000).astype(int)
    X = M / np.ldexp(1.0, s)[..., None, None]
    eye = np.broadcast_to(np.eye(M.shape[-1]), M.shape)
    E = eye + X / 16.0
    for k in range(15, 0, -1):
        E = eye + (X @ E) / k
    for j in range(int(s.max(initial=0))):
        more = s > j
        E = np.where(more[..., None, None], E @ E, E)
    return E


def _compliant(loop: Loop) -> CompliantSole:
    if not isinstance(loop, Loop):
        raise ParameterError(f"loop must be a synth.model.loop.Loop, got {type(loop).__name__}.")
    if not isinstance(loop.model, CompliantSole):
        raise ParameterError(
            f"time responses need a compliant-sole loop (states theta, theta_dot, tau, tau_dot, "
            f"...), got the loop {loop.model.name!r}.")
    return loop.model


def state_scales(loop: Loop, K: float) -> np.ndarray:
    """Diagonal state scaling of a compliant-sole loop: 1 for angles, rates and accelerations,
    ``K`` for torques (``tau``, ``tau_dot``, ``tau_m``).

    Parameters
    ----------
    loop : Loop
        A compliant-sole loop (any lags).
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    numpy.ndarray
        Shape ``(order,)``.
    """
    _compliant(loop)
    return np.array([K if name.startswith("tau") else 1.0 for name in loop.states])


def torque_column(loop: Loop, K: float) -> np.ndarray:
    """Column of an external body torque in ``x' = A x + B u + E d`` (any lags).

    Parameters
    ----------
    loop : Loop
        A compliant-sole loop.
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    numpy.ndarray
        Shape ``(order,)``: ``-K/J`` on ``tau_dot``, zero elsewhere.
    """
    _compliant(loop)
    robot = loop.robot
    e = np.zeros(loop.order)
    e[3] = -float(K) / robot.J
    return e


def nonlinear_torque(Mgl: float, s: Any) -> Any:
    """The nonlinear remainder of seed Eq. 9, as a body torque: ``Mgl (sin s - s)``, N m.

    With ``s = theta + phi = theta - tau/K``, seed Eq. 9-10 are the linear model of Eq. 14
    driven by this extra external torque.

    Parameters
    ----------
    Mgl : float
        Gravity stiffness, N m/rad.
    s : float or numpy.ndarray
        ``theta + phi``, rad.

    Returns
    -------
    float or numpy.ndarray
        N m; of order ``-Mgl s^3 / 6``.
    """
    return Mgl * (np.sin(s) - s)


def _gauss(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes on [0, 1] and the matrix ``L`` with ``ell_j(s) = sum_p L[p, j] s^p``
    (the Lagrange basis through them)."""
    x, _ = np.polynomial.legendre.leggauss(m)
    c = 0.5 * (x + 1.0)
    V = np.vander(c, m, increasing=True)  # V[j, p] = c_j^p
    return c, np.linalg.inv(V)


@dataclass(frozen=True)
class HeldTrajectory:
    """A simulated run of a :class:`HeldLoop`: the states at every event, from which the state
    at any time follows exactly (linear) or by the collocation polynomial (nonlinear).

    Parameters
    ----------
    loop : HeldLoop
        The loop simulated.
    nonlinear : bool
        Whether the nonlinear torque was included.
    pre : numpy.ndarray
        Scaled augmented states at ``t_k`` before the hold switches, shape (P, N).
    post : numpy.ndarray
        Scaled augmented states at ``t_k + d`` just after the switch, shape (P, N).
    r_pre, r_post : numpy.ndarray
        Collocation values of the nonlinear torque on the stretches after ``pre`` and after
        ``post``, shape (P, NODES) (zeros for the linear model), N m.
    hold_t : numpy.ndarray
        Times at which the held command changes (0 first), s.
    hold_u : numpy.ndarray
        The command held from each of ``hold_t`` on, rad/s^2.
    """

    loop: HeldLoop
    nonlinear: bool
    pre: np.ndarray
    post: np.ndarray
    r_pre: np.ndarray
    r_post: np.ndarray
    hold_t: np.ndarray
    hold_u: np.ndarray

    def at(self, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """States at times ``t`` (unscaled) and the nonlinear torque there.

        Parameters
        ----------
        t : array_like
            Times in ``[0, P T]``, s.

        Returns
        -------
        states : numpy.ndarray
            Shape ``(N, len(t))``: the loop's states, then the held command (rad/s^2) and the
            external torque (N m).
        r : numpy.ndarray
            Nonlinear torque ``Mgl (sin s - s)`` at each time (0 for the linear model), N m.
        """
        h = self.loop
        t = np.atleast_1d(np.asarray(t, dtype=float))
        T, d = h.period, h.delay
        q = t / T
        k = np.floor(q + _SNAP).astype(int)
        if np.any(k < 0) or np.any(k >= self.pre.shape[0]):
            raise ParameterError(
                f"times must lie in [0, {self.pre.shape[0] * T!r}] s, got "
                f"[{t.min()!r}, {t.max()!r}].")
        off = np.maximum(t - k * T, 0.0)
        use_post = (off >= d - _SNAP * T) if d > 0.0 else np.ones(t.shape, dtype=bool)
        if d == T:
            use_post[:] = False
        tau = np.where(use_post, np.maximum(off - d, 0.0), off)
        N = h.size
        z = np.empty((t.size, N))
        for flag, base, rr, length in ((False, self.pre, self.r_pre, d),
                                       (True, self.post, self.r_post, T - d)):
            sel = np.flatnonzero(use_post == flag)
            if sel.size == 0:
                continue
            taus, inv = np.unique(np.round(tau[sel] / T, 12), return_inverse=True)
            Phi, W = h.propagators(taus * T, length if self.nonlinear else None)
            if taus.size <= 64:
                # few distinct offsets (a grid commensurate with the period): one product each
                order = np.argsort(inv, kind="stable")
                bounds = np.searchsorted(inv[order], np.arange(taus.size + 1))
                for u in range(taus.size):
                    rows = sel[order[bounds[u]:bounds[u + 1]]]
                    z[rows] = base[k[rows]] @ Phi[u].T
                    if self.nonlinear:
                        z[rows] += rr[k[rows]] @ W[u].T
            else:
                z[sel] = np.einsum("jab,jb->ja", Phi[inv], base[k[sel]])
                if self.nonlinear:
                    z[sel] += np.einsum("jab,jb->ja", W[inv], rr[k[sel]])
        r = (nonlinear_torque(h.Mgl, z[:, 0] - z[:, 2]) if self.nonlinear
             else np.zeros(t.size))
        return (z * h.scale).T, r


@dataclass(frozen=True)
class HeldLoop:
    """A compliant-sole loop (any lags) under a sampled controller, at one stiffness.

    Build it with :meth:`of`. Augmented state ``z = [x, u_held, d_ext]`` (the loop's states, the
    command the hold carries, the external torque), scaled by :attr:`scale`.

    Parameters
    ----------
    M : numpy.ndarray
        Scaled augmented matrix ``[[A, B, E], [0, 0, 0], [0, 0, 0]]``, shape (N, N).
    C : numpy.ndarray
        Scaled output row of ``y``, shape (N,) (zero on the last two states).
    k : float
        Controller gain, ``u_k = -k y(t_k)``.
    period : float
        Control period T, s.
    delay : float
        Computation delay, s, in ``[0, T]``.
    scale : numpy.ndarray
        Scale of each augmented state (``z = scale * z~``), shape (N,).
    Mgl : float
        Gravity stiffness, N m/rad (for the nonlinear torque).
    """

    M: np.ndarray
    C: np.ndarray
    k: float
    period: float
    delay: float
    scale: np.ndarray
    Mgl: float
    _cache: dict[Any, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def of(cls, loop: Loop, gains: Gains, K: float, period: float, delay: float) -> HeldLoop:
        """The sampled loop of ``loop`` with these gains at stiffness ``K``.

        Parameters
        ----------
        loop : Loop
            A compliant-sole loop (any lags).
        gains : Gains
            Controller gains.
        K : float
            Sole stiffness, N m/rad.
        period : float
            Control period T, s (positive).
        delay : float
            Computation delay, s, in ``[0, T]``.

        Returns
        -------
        HeldLoop
            The loop.
        """
        _compliant(loop)
        T, d = float(period), float(delay)
        if not (math.isfinite(T) and T > 0.0 and 0.0 <= d <= T):
            raise ParameterError(
                f"the sampled loop needs a period T > 0 and a delay in [0, T] (s), got "
                f"T = {period!r}, delay = {delay!r}.")
        K = float(K)
        A, B = loop.open_loop_matrices(K)
        return cls._build(loop, K, A, B[:, 0], loop.output_matrix(gains)[0], float(gains.k),
                          T, d)

    @classmethod
    def continuous(cls, loop: Loop, gains: Gains, K: float, step: float) -> HeldLoop:
        """The continuous closed loop ``x' = A_cl x + E (d + r)`` cut into stretches of length
        ``step`` (no hold: the command is ``-k C x`` at every instant), for the exponential
        collocation of the nonlinear torque of a continuous controller.

        Parameters
        ----------
        loop : Loop
            A compliant-sole loop (any lags).
        gains : Gains
            Controller gains.
        K : float
            Sole stiffness, N m/rad.
        step : float
            Length of a stretch, s (positive).

        Returns
        -------
        HeldLoop
            A loop whose "held command" is always 0 (period ``step``, delay 0).
        """
        _compliant(loop)
        K = float(K)
        n = loop.order
        return cls._build(loop, K, loop.state_matrix(gains, K), np.zeros(n), np.zeros(n), 0.0,
                          float(step), 0.0)

    @classmethod
    def _build(cls, loop: Loop, K: float, A: np.ndarray, B: np.ndarray, C: np.ndarray,
               k: float, T: float, d: float) -> HeldLoop:
        n = loop.order
        N = n + 2
        Mx = np.zeros((N, N))
        Mx[:n, :n] = A
        Mx[:n, n] = B
        Mx[:n, n + 1] = torque_column(loop, K)
        scale = np.concatenate([state_scales(loop, K), [1.0, 1.0]])
        Ms = Mx * scale[None, :] / scale[:, None]
        Cs = np.zeros(N)
        Cs[:n] = C * scale[:n]
        return cls(Ms, Cs, k, T, d, scale, float(loop.Mgl))

    @property
    def size(self) -> int:
        """N: the loop's order plus the held command and the external torque."""
        return self.M.shape[0]

    @property
    def order(self) -> int:
        """The loop's order n."""
        return self.size - 2

    # matrices -----------------------------------------------------------------------------

    def _big(self, h: float | None) -> np.ndarray:
        """The augmented matrix, with a chain of NODES integrators of time scale h appended
        (the forced response to ``(t/h)^p / p!`` on the torque column) when h is given."""
        if h is None:
            return self.M
        N, m = self.size, NODES
        G = np.zeros((N + m, N + m))
        G[:N, :N] = self.M
        G[:N, N] = self.M[:, N - 1]  # the torque column (scaled)
        for p in range(m - 1):
            G[N + p, N + p + 1] = 1.0 / h
        return G

    def propagators(self, taus: np.ndarray, h: float | None) -> tuple[np.ndarray, np.ndarray]:
        """``Phi(tau) = e^{M tau}`` and, with a stretch length h, ``W(tau)``: the response at
        tau to a unit collocation value at each node (Lagrange basis on [0, h]).

        Parameters
        ----------
        taus : numpy.ndarray
            Offsets from the start of a stretch, s.
        h : float or None
            Length of the stretch (None: linear model, W is None).

        Returns
        -------
        Phi : numpy.ndarray
            Shape (len(taus), N, N).
        W : numpy.ndarray or None
            Shape (len(taus), N, NODES).
        """
        N = self.size
        X = expm_stack(np.asarray(taus, dtype=float)[:, None, None] * self._big(h))
        if h is None:
            return X[:, :N, :N], None
        _, L = _gauss(NODES)
        fact = np.array([math.factorial(p) for p in range(NODES)], dtype=float)
        return X[:, :N, :N], (X[:, :N, N:] * fact) @ L

    def _stretch(self, h: float, nonlinear: bool) -> tuple[Any, ...]:
        """``(Phi(h), W(h), P, Q)`` for one stretch: P maps the start state to ``s`` at the nodes
        (linear part), Q the node torques to ``s`` at the nodes."""
        key = (round(h / self.period, 12), nonlinear)
        if key in self._cache:
            return self._cache[key]
        N = self.size
        if not nonlinear:
            out = (expm_stack(self.M * h), None, None, None)
        else:
            c, L = _gauss(NODES)
            fact = np.array([math.factorial(p) for p in range(NODES)], dtype=float)
            big = self._big(h)
            mats = expm_stack(np.array([*(c * h), h])[:, None, None] * big)
            sel = np.zeros(N)
            sel[0], sel[2] = 1.0, -1.0  # s = theta - tau/K in scaled states
            P = np.array([sel @ X[:N, :N] for X in mats[:-1]])
            Q = np.array([sel @ ((X[:N, N:] * fact) @ L) for X in mats[:-1]])
            out = (mats[-1][:N, :N], (mats[-1][:N, N:] * fact) @ L, P, Q)
        self._cache[key] = out
        return out

    def period_map(self) -> np.ndarray:
        """Closed-loop map of one period on ``[x(t_k), u_held(t_k)]`` (unscaled), without torque.

        Its eigenvalues are those of :func:`synth.model.sampled.sampled_closed_loop_matrix` for
        the paper's loop (the held state is the previous command ``u_{k-1}``).

        Returns
        -------
        numpy.ndarray
            Shape (n + 1, n + 1).
        """
        n1 = self.order + 1
        F = self._period_map()[:n1, :n1]
        s = self.scale[:n1]
        return F * s[:, None] / s[None, :]

    def _period_map(self) -> np.ndarray:
        """Scaled one-period map ``z(t_k) -> z(t_{k+1})`` (torque included as a state)."""
        T, d = self.period, self.delay
        eye = np.eye(self.size)
        pre = self._stretch(d, False)[0] if d > 0.0 else eye
        post = self._stretch(T - d, False)[0] if d < T else eye
        # the command is computed from z(t_k) and switched in at t_k + d
        N = self.size
        F1 = pre.copy()
        F1[N - 2] = -self.k * self.C
        return post @ F1

    def decay_rate(self) -> float:
        """Equivalent decay rate ``-ln(rho(F)) / T`` of the period map, 1/s (floating point,
        not a certificate; negative when unstable).

        Returns
        -------
        float
            1/s.
        """
        z = np.linalg.eigvals(self.period_map())
        rho = float(np.max(np.abs(z)))
        return math.inf if rho == 0.0 else -math.log(rho) / self.period

    # simulation ---------------------------------------------------------------------------

    def simulate(self, x0: np.ndarray, duration: float, *, torque: float = 0.0,
                 nonlinear: bool = False) -> HeldTrajectory:
        """Run the sampled loop from ``x0`` (held command 0) over ``[0, duration]``.

        The recursion over the periods, ``z_{k+1} = F z_k + g_k``, is evaluated for all periods
        at once by a prefix scan (``log2(P)`` batched products with ``F^(2^j)``). For the
        nonlinear model the node torques of every stretch are found by a global fixed-point
        iteration on the whole run (each sweep one scan; it contracts by the loop's gain from
        a body torque to ``theta + phi`` times ``Mgl (1 - cos s)``, about 1e-4 for a push of
        0.1 rad/s); if it does not contract, the stretches are solved one after the other,
        each by its own fixed-point iteration (plain floats; it always contracts).

        Parameters
        ----------
        x0 : numpy.ndarray
            Initial state of the loop (its order), unscaled.
        duration : float
            Length of the run, s.
        torque : float, optional
            Constant external torque on the body from t = 0, N m.
        nonlinear : bool, optional
            Include the nonlinear torque of seed Eq. 9 (exponential collocation).

        Returns
        -------
        HeldTrajectory
            States at every event; :meth:`HeldTrajectory.at` evaluates any time.

        Raises
        ------
        SolverError
            If the collocation iteration does not converge or the state is not finite.
        """
        T, d = self.period, self.delay
        N, n = self.size, self.order
        P = math.floor(duration / T + _SNAP) + 1
        z0 = np.zeros(N)
        z0[:n] = np.asarray(x0, dtype=float) / self.scale[:n]
        z0[N - 1] = torque
        first = self._stretch(d, nonlinear) if d > 0.0 else None
        second = self._stretch(T - d, nonlinear) if d < T else None
        eye = np.eye(N)
        F1 = (first[0] if first is not None else eye).copy()
        F1[N - 2] = -self.k * self.C
        Phi2 = second[0] if second is not None else eye
        F = Phi2 @ F1
        zeros = np.zeros((P, NODES))
        r_pre, r_post = zeros, zeros
        with np.errstate(over="ignore", invalid="ignore"):
            pre = _affine_scan(F, z0, np.zeros((P - 1, N)))
            post = pre @ F1.T
            if nonlinear:
                got = self._global_collocation(pre, post, z0, F, F1, Phi2, first, second)
                if got is None:
                    got = self._sequential_collocation(z0, P, first, second)
                pre, post, r_pre, r_post = got
        if not (np.all(np.isfinite(pre)) and np.all(np.isfinite(post))):
            raise SolverError(
                "the sampled loop's state is not finite: the gains may leave this stiffness "
                "unstable. Shorten the duration or check the gains.")
        times = np.arange(P) * T + d
        held = post[:, N - 2].copy()
        if d > 0.0:
            hold_t, hold_u = np.concatenate([[0.0], times]), np.concatenate([[0.0], held])
        else:
            hold_t, hold_u = times, held
        return HeldTrajectory(self, nonlinear, pre, post, r_pre, r_post, hold_t, hold_u)

    def _global_collocation(self, pre: np.ndarray, post: np.ndarray, z0: np.ndarray,
                            F: np.ndarray, F1: np.ndarray, Phi2: np.ndarray,
                            first: Any, second: Any) -> tuple[np.ndarray, ...] | None:
        """Fixed-point sweeps over the whole run; None if they do not contract."""
        Mgl = self.Mgl
        P, N = pre.shape
        r_pre = np.zeros((P, NODES))
        r_post = np.zeros((P, NODES))
        last = math.inf
        scale = Mgl * max(float(np.max(np.abs(pre[:, 0] - pre[:, 2]))), 1e-300)
        for sweep in range(60):
            new_pre = new_post = None
            change = 0.0
            if first is not None:
                s = pre @ first[2].T + r_pre @ first[3].T
                new_pre = Mgl * (np.sin(s) - s)
                change = max(change, float(np.max(np.abs(new_pre - r_pre))))
            if second is not None:
                s = post @ second[2].T + r_post @ second[3].T
                new_post = Mgl * (np.sin(s) - s)
                change = max(change, float(np.max(np.abs(new_post - r_post))))
            if not math.isfinite(change) or (sweep >= 3 and change > 0.5 * last):
                return None
            if new_pre is not None:
                r_pre = new_pre
            if new_post is not None:
                r_post = new_post
            g1 = r_pre @ first[1].T if first is not None else np.zeros((P, N))
            g2 = r_post @ second[1].T if second is not None else np.zeros((P, N))
            pre = _affine_scan(F, z0, (g1 @ Phi2.T + g2)[:-1])
            post = pre @ F1.T + g1
            if change <= 1e-13 * scale:
                return pre, post, r_pre, r_post
            last = change
        return None

    def _sequential_collocation(self, z0: np.ndarray, P: int, first: Any, second: Any
                                ) -> tuple[np.ndarray, ...]:
        """One stretch after the other, each solved by its own fixed-point iteration."""
        N = self.size
        z = [float(v) for v in z0]
        lists = [None if st is None else
                 tuple([list(map(float, row)) for row in X] for X in st) for st in (first, second)]
        C = [float(v) for v in self.C]
        k, Mgl = self.k, self.Mgl
        pre: list[list[float]] = []
        post: list[list[float]] = []
        r_pre: list[list[float]] = []
        r_post: list[list[float]] = []
        zero = [0.0] * NODES
        mul = operator.mul
        for _ in range(P):
            pending = -k * sum(map(mul, C, z))
            pre.append(z)
            if lists[0] is not None:
                z, r = _advance(z, lists[0], Mgl, mul)
                r_pre.append(r)
            else:
                r_pre.append(zero)
            z = list(z)
            z[N - 2] = pending
            post.append(z)
            if lists[1] is not None:
                z, r = _advance(z, lists[1], Mgl, mul)
                r_post.append(r)
            else:
                r_post.append(zero)
            if not math.isfinite(z[0]):
                raise SolverError(
                    "the sampled loop's state is not finite: the gains may leave this "
                    "stiffness unstable. Shorten the duration or check the gains.")
        return np.array(pre), np.array(post), np.array(r_pre), np.array(r_post)


def _affine_scan(F: np.ndarray, z0: np.ndarray, g: np.ndarray) -> np.ndarray:
    """All states of ``z_{k+1} = F z_k + g_k`` from ``z_0`` at once (Hillis-Steele prefix scan:
    after the sweep with ``F^(2^j)`` each entry sums the last ``2^(j+1)`` contributions)."""
    a = np.empty((g.shape[0] + 1, z0.size))
    a[0] = z0
    a[1:] = g
    Fp = F
    step = 1
    while step < a.shape[0]:
        a[step:] = a[step:] + a[:-step] @ Fp.T
        Fp = Fp @ Fp
        step *= 2
    return a


def _advance(z: list[float], stretch: tuple[Any, ...], Mgl: float,
             mul: Any) -> tuple[list[float], list[float]]:
    """One stretch between events in plain floats: ``z -> Phi z + W r``, with the node torques
    r of the collocation solved by fixed-point iteration."""
    Phi, W, P, Q = stretch
    sin = math.sin
    s0 = [sum(map(mul, row, z)) for row in P]
    r = [Mgl * (sin(v) - v) for v in s0]
    for _ in range(40):
        new = []
        for v, row in zip(s0, Q, strict=True):
            s = v + sum(map(mul, row, r))
            new.append(Mgl * (sin(s) - s))
        change = max(abs(a - b) for a, b in zip(new, r, strict=True))
        r = new
        if change <= 1e-13 * max(abs(v) for v in r) or change == 0.0:
            break
    else:
        raise SolverError(
            "the collocation of the nonlinear torque did not converge on a stretch between "
            "samples: the disturbance may be far beyond the model's range.")
    return [sum(map(mul, a, z)) + sum(map(mul, b, r)) for a, b in zip(Phi, W, strict=True)], r
