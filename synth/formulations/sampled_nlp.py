"""CasADi NLPs of the sampled-data loop: the decay rate at stiffness nodes, and the goals
(damping, modulus, gain tolerance) at scenarios of the whole box.

At each node (a stiffness and, for a box, a point of the parameter, lag and gain boxes) the
delta-form characteristic polynomial of the sampled loop of order N
(:func:`synth.model.sampled.delta_polynomial_data`) is, exactly,

    g_j(w) = w^N + sum_i (B_ji + (k f1) N1_ji + (k f2) N2_ji + k N3_ji) w^i

with numbers ``B, N1, N2, N3`` computed outside CasADi from matrix exponentials and passed as
parameters: the coefficients are affine in the gain products. The roots ``z = 1 + T w`` must lie
inside the radius ``r = exp(-alpha T)``. The bilinear map of :mod:`synth.analysis.
sampled_certificate` (``sigma = w + alpha`` to first order in T) turns this into "``h_j(sigma)``
is Hurwitz", which is written, as in :mod:`synth.formulations.robust_nlp`, as a product with
nonnegative coefficients::

    h_j(sigma) = L_j (sigma + c) prod_i (sigma^2 + b_i sigma + e_i)    (the linear factor if N odd)

(the closure of the Hurwitz polynomials; ``L_j`` is the leading coefficient, kept positive).
Variables are those of the continuous NLP (``y1 = k f1 / w0^2``, ``y3 = k f2 / w0``,
``yk = k / k_scale``, ``alpha / w0``) plus N factor variables per node; ``sigma`` is scaled by
``w0 = w(K_min)``.

**Goals on the equivalent roots** (:class:`SampledGoalNLP`). The roots of a factor
``sigma^2 + b sigma + e`` are ``sigma = -b/2 +- sqrt(b^2/4 - e)``; with ``x = T sigma / 2``
(``P = T b / 4``, ``u = T^2 (e - b^2/4) / 4``) the poles are ``z = r (1 + x)/(1 - x)`` and their
equivalent roots ``T s = ln z`` are the roots of ``(T s + a)^2 + m = 0`` with::

    a = alpha T + ln(((1 + P)^2 + u) / ((1 - P)^2 + u)) / 2
    m = u G(u)^2,  G(u) = atan2(2 sqrt(u), 1 - P^2 - u) / sqrt(u)   (u > 0; atanh for u < 0)

(``m = (omega T)^2`` for a complex pair; ``m < 0`` for real roots ``-a +- sqrt(-m)``; ``G`` is
analytic through ``u = 0``). Then, exactly for every factor:

- damping ``zeta``: ``a^2 - c^2 m >= 0``, ``c = zeta / sqrt(1 - zeta^2)``;
- modulus ``Omega``: ``a^2 + m <= (Omega T)^2``, ``a <= Omega T``, ``(Omega T - a)^2 + m >= 0``.

The linear factor's root is a real pole ``z = r (1 - T c/2)/(1 + T c/2)``; negative ``z`` (an
equivalent root on the branch line ``Im s = pi/T``) must satisfy ``|z| <= exp(-c pi)``, and the
modulus goal keeps it positive and fast enough. A scenario puts the gains at a point ``e`` of
the unit cube of the gain box, ``f1 (1 + e1 t), f2 (1 + e2 t), k (1 + e3 t)``, with the gain
tolerance ``t`` a variable (fixed by its bounds, or maximised with objective "tolerance").
Between scenarios nothing is assumed: the synthesis certifies the result in ball arithmetic
and adds the worst point as a scenario (an exchange loop).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.formulations.robust_nlp import (
    NLPSolution,
    ipopt_options,
    range_bounds,
    range_constraints,
    variable_bounds,
)
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.sampled import as_loop, delta_polynomial_data
from synth.problem.implementation import Implementation
from synth.status import SolverStatus, from_ipopt

__all__ = [
    "SampledDecayNLP",
    "SampledGoalNLP",
    "SampledGoalSolution",
    "SampledScenario",
    "equivalent_pair",
    "mobius_coefficients",
    "node_data",
    "sampled_decay_nlp",
    "sampled_goal_nlp",
]

_N_GAIN = 4
_N_PAR = 4  # T w0, w0, k_scale, Mgl
_LEAD_MIN = 1e-6
_TINY = 1e-30


def _polymul(p: list[Any], q: list[Any]) -> list[Any]:
    out: list[Any] = [0.0] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        for j, b in enumerate(q):
            out[i + j] = out[i + j] + a * b
    return out


def mobius_coefficients(g: list[Any], T: Any, beta: Any) -> list[Any]:
    """Coefficients (low to high) of ``h(sigma) = (1 - T sigma/2)^n g(w(sigma))``, any type.

    ``w(sigma) = ((1 - T beta/2) sigma - beta) / (1 - T sigma/2)``: roots ``w`` of ``g`` with
    ``|1 + T w| < 1 - T beta`` map to roots of ``h`` with negative real part.

    Parameters
    ----------
    g : list
        Coefficients of ``g(w)``, low to high (floats or CasADi expressions).
    T : number
        Period (scaled), s.
    beta : number
        ``-expm1(-alpha T) / T``, 1/s.

    Returns
    -------
    list
        ``n + 1`` coefficients of ``h``, low to high.
    """
    n = len(g) - 1
    P = [-beta, 1 - T * beta / 2]
    Q = [1.0, -T / 2]
    Ppow: list[list[Any]] = [[1.0]]
    Qpow: list[list[Any]] = [[1.0]]
    for _ in range(n):
        Ppow.append(_polymul(Ppow[-1], P))
        Qpow.append(_polymul(Qpow[-1], Q))
    h: list[Any] = [0.0] * (n + 1)
    for j, c in enumerate(g):
        term = _polymul(Ppow[j], Qpow[n - j])
        for i, t in enumerate(term):
            h[i] = h[i] + c * t
    return h


def node_data(plant: Robot | Loop, K: float, implementation: Implementation, w0: float,
              k_scale: float, *, coordinates: Mapping[str, float] | None = None,
              poles_only: bool = False) -> list[float]:
    """The ``4 N`` parameters of one node: scaled ``B, N1, N2, N3`` (low to high, no w^N).

    Parameters
    ----------
    plant : Loop or Robot
        The loop (a Robot: its paper loop).
    K : float
        Node stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    w0 : float
        Frequency scale, 1/s.
    k_scale : float
        ``k = yk * k_scale``, rad/(N m s^2).
    coordinates : mapping, optional
        Other loop coordinates of the node (``Mgl``, ``J1``, ``J2``, ``ta``, ``ts``).
    poles_only : bool, optional
        Without a delay, leave out the exact factor of the held input's ``z = 0``.

    Returns
    -------
    list of float
        ``[B_0..B_(N-1), N1_0.., N2_0.., N3_0..]`` in the scaled variables.
    """
    data = delta_polynomial_data(plant, K, implementation, coordinates=coordinates,
                                 poles_only=poles_only)
    base = data.base[::-1]  # low to high
    n = data.n[:, ::-1]
    N = len(base) - 1
    sc = np.array([w0 ** (N - i) for i in range(N)])
    out = list(base[:N] / sc)
    for row, f in zip(n, (w0 * w0, w0, k_scale), strict=True):
        out += list(row[:N] * f / sc)
    return [float(x) for x in out]


def _scaled_g(d: list[Any], y1: Any, y3: Any, yk: Any, N: int) -> list[Any]:
    return [d[i] + y1 * d[N + i] + y3 * d[2 * N + i] + yk * d[3 * N + i]
            for i in range(N)] + [1.0]


def _factor_product(f: list[Any], N: int) -> list[Any]:
    """``(sigma + c) prod (sigma^2 + b_i sigma + e_i)`` from ``[b1, e1, ..., (c)]``."""
    q = N // 2
    out: list[Any] = [f[2 * q], 1.0] if N % 2 else [1.0]
    for i in range(q):
        out = _polymul(out, [f[2 * i + 1], f[2 * i], 1.0])
    return out


def _factor_start(h: np.ndarray, N: int) -> list[float]:
    """``[b1, e1, ..., (c)]`` from the roots of ``h`` (low to high); clipped positive."""
    roots = np.roots(np.asarray(h, dtype=float)[::-1])
    tol = 1e-9
    cplx = sorted((r for r in roots if r.imag > tol * max(1.0, abs(r))), key=lambda r: r.real)
    real = sorted(float(r.real) for r in roots if abs(r.imag) <= tol * max(1.0, abs(r)))
    c = -real.pop(0) if (N % 2 and real) else 1.0
    pairs = [(complex(r), complex(r).conjugate()) for r in cplx]
    pairs += [(complex(real[i]), complex(real[i + 1])) for i in range(0, len(real) - 1, 2)]
    out: list[float] = []
    q = N // 2
    for r1, r2 in pairs[:q]:
        out += [max(float(-(r1 + r2).real), 1e-6), max(float((r1 * r2).real), 1e-6)]
    while len(out) < 2 * q:
        out += [1e-6, 1e-6]
    return [*out, max(c, 1e-6)] if N % 2 else out


def _scaling(robot: Robot, interval: StiffnessInterval) -> tuple[float, float]:
    w0 = robot.foot_mode(interval.K_min)
    return w0, w0 * w0 * robot.J / (interval.K_min * robot.J1)


class SampledDecayNLP:
    """The sampled-data decay-rate NLP with ``n_nodes`` stiffness nodes, built once.

    Parameters
    ----------
    n_nodes : int
        Number of stiffness nodes.
    degree : int, optional
        Degree N of the sampled loop's polynomial (default 5: the paper's loop with the held
        input).
    max_iter : int, optional
        IPOPT iteration limit (default 300).
    tol : float, optional
        IPOPT tolerance (default 1e-10).
    """

    def __init__(self, n_nodes: int, *, degree: int = 5, max_iter: int = 300,
                 tol: float = 1e-10) -> None:
        import casadi as ca

        n = int(n_nodes)
        N = int(degree)
        self.n_nodes, self.degree = n, N
        n_data = 4 * N
        x = ca.SX.sym("x", _N_GAIN + N * n)
        p = ca.SX.sym("p", _N_PAR + n_data * n)
        y1, y3, yk, alpha = (x[i] for i in range(_N_GAIN))
        Tt, w0, ks, Mgl = (p[i] for i in range(_N_PAR))  # scaled period T w0, scales, Mgl
        beta = -ca.expm1(-alpha * Tt) / Tt
        g: list[Any] = []
        leads = []
        for j in range(n):
            d = [p[_N_PAR + n_data * j + i] for i in range(n_data)]
            h = mobius_coefficients(_scaled_g(d, y1, y3, yk, N), Tt, beta)
            f = [x[_N_GAIN + N * j + i] for i in range(N)]
            prod = _factor_product(f, N)
            g += [h[i] - h[N] * prod[i] for i in range(N)]
            leads.append(h[N])
        self.n_equalities = N * n
        g += leads
        g += range_constraints(y1 * w0 * w0, y3 * w0, yk * ks, Mgl)
        nlp = {"x": x, "p": p, "f": -alpha, "g": ca.vertcat(*g)}
        self._solver = ca.nlpsol(f"sampled_decay_{n}_{N}", "ipopt", nlp,
                                 ipopt_options(int(max_iter), float(tol)))

    @staticmethod
    def scaling(robot: Robot | Loop, interval: StiffnessInterval) -> tuple[float, float]:
        """Return ``(w0, k_scale)`` with ``k = yk * k_scale`` (as the continuous NLP).

        Parameters
        ----------
        robot : Robot or Loop
            Robot parameters (a Loop: its robot).
        interval : StiffnessInterval
            Stiffness interval.

        Returns
        -------
        tuple of float
            ``w0 = w(K_min)`` in 1/s and ``k_scale = w0^2 J / (K_min J1)``.
        """
        return _scaling(as_loop(robot).robot, interval)

    def parameters(self, robot: Robot | Loop, interval: StiffnessInterval,
                   implementation: Implementation, nodes: tuple[float, ...]) -> list[float]:
        """Numeric parameters: scaled period, range scale and the data of every node.

        Parameters
        ----------
        robot : Robot or Loop
            The loop (a Robot: its paper loop).
        interval : StiffnessInterval
            Stiffness interval.
        implementation : Implementation
            Period, delay and hold.
        nodes : tuple of float
            Node stiffness values, N m/rad (exactly ``n_nodes``).

        Returns
        -------
        list of float
            The parameter vector.
        """
        loop = as_loop(robot)
        w0, ks = self.scaling(loop, interval)
        p = [implementation.period * w0, w0, ks, loop.robot.Mgl]
        for K in nodes:
            p += node_data(loop, K, implementation, w0, ks)
        return p

    def start(self, robot: Robot | Loop, interval: StiffnessInterval,
              implementation: Implementation, nodes: tuple[float, ...], gains: Gains,
              a: float) -> list[float]:
        """Starting variables for ``gains`` and decay rate ``a`` (1/s) at the nodes.

        Parameters
        ----------
        robot : Robot or Loop
            The loop (a Robot: its paper loop).
        interval : StiffnessInterval
            Stiffness interval.
        implementation : Implementation
            Period, delay and hold.
        nodes : tuple of float
            Node stiffness values, N m/rad.
        gains : Gains
            Starting gains.
        a : float
            Starting decay rate, 1/s; best a little below the sampled rate of ``gains``.

        Returns
        -------
        list of float
            The full variable vector.
        """
        loop = as_loop(robot)
        w0, ks = self.scaling(loop, interval)
        y = [gains.k * gains.f1 / w0**2, gains.k * gains.f2 / w0, gains.k / ks, a / w0]
        Tt = implementation.period * w0
        beta = -math.expm1(-y[3] * Tt) / Tt
        x = list(y)
        N = self.degree
        for K in nodes:
            d = node_data(loop, K, implementation, w0, ks)
            h = np.array(mobius_coefficients(_scaled_g(d, *y[:3], N), Tt, beta), float)
            x += _factor_start(h, N)
        return x

    def solve(self, robot: Robot | Loop, interval: StiffnessInterval,
              implementation: Implementation, nodes: tuple[float, ...], x0: list[float], *,
              f1_range: tuple[float, float] = (-math.inf, math.inf),
              f2_range: tuple[float, float] = (0.0, math.inf),
              k_range: tuple[float, float] = (0.0, math.inf)) -> NLPSolution:
        """Solve from ``x0`` (see :meth:`start`).

        Parameters
        ----------
        robot : Robot or Loop
            The loop (a Robot: its paper loop).
        interval : StiffnessInterval
            Stiffness interval.
        implementation : Implementation
            Period, delay and hold.
        nodes : tuple of float
            Node stiffness values, N m/rad.
        x0 : list of float
            Starting variables.
        f1_range : tuple of float, optional
            Allowed f1, N m/rad.
        f2_range : tuple of float, optional
            Allowed f2, N m s/rad.
        k_range : tuple of float, optional
            Allowed k, rad/(N m s^2).

        Returns
        -------
        NLPSolution
            Gains, the solver's decay rate (not a certificate) and its status.
        """
        loop = as_loop(robot)
        w0, ks = self.scaling(loop, interval)
        lbx, ubx = variable_bounds(self.degree * self.n_nodes, k_range, ks)
        lo, hi = range_bounds(f1_range, f2_range, loop.robot.Mgl)
        eq = [0.0] * self.n_equalities
        lbg = [*eq, *([_LEAD_MIN] * self.n_nodes), *lo]
        ubg = [*eq, *([math.inf] * self.n_nodes), *hi]
        p = self.parameters(loop, interval, implementation, nodes)
        sol = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self._solver.stats()
        x = tuple(float(v) for v in np.asarray(sol["x"]).ravel())
        k = x[2] * ks
        return_status = str(stats.get("return_status", "unknown"))
        status = from_ipopt(return_status)
        gains: Gains | None = None
        if not all(math.isfinite(v) for v in x) or k <= 0.0:
            status = SolverStatus.FAILED
        else:
            gains = Gains(f1=x[0] * w0**2 / k, f2=x[1] * w0 / k, k=k)
        return NLPSolution(gains=gains, decay_rate=x[3] * w0, status=status,
                           return_status=return_status,
                           iterations=int(stats.get("iter_count", -1)))


@functools.lru_cache(maxsize=32)
def sampled_decay_nlp(n_nodes: int, *, degree: int = 5, max_iter: int = 300,
                      tol: float = 1e-10) -> SampledDecayNLP:
    """The process-wide :class:`SampledDecayNLP` for this node count and options.

    Parameters
    ----------
    n_nodes : int
        Number of stiffness nodes.
    degree : int, optional
        Degree of the sampled loop's polynomial (default 5).
    max_iter : int, optional
        IPOPT iteration limit.
    tol : float, optional
        IPOPT tolerance.

    Returns
    -------
    SampledDecayNLP
        A cached solver.
    """
    return SampledDecayNLP(n_nodes, degree=degree, max_iter=max_iter, tol=tol)


# --------------------------------------------------------------------------------------------
# Goals: damping, modulus, gain tolerance, at scenarios of the whole box
# --------------------------------------------------------------------------------------------


def _sqrt_safe(ca: Any, u: Any) -> Any:
    return ca.sqrt(ca.fmax(u, _TINY))


def equivalent_pair(b: Any, e: Any, Tt: Any, aT: Any, *, ca: Any = None) -> tuple[Any, Any]:
    """``(a, m)`` of the equivalent roots of the factor ``sigma^2 + b sigma + e`` of ``h``:
    ``T s`` solves ``(T s + a)^2 + m = 0`` (see the module docstring), any number type.

    Parameters
    ----------
    b, e : number
        Factor coefficients (sigma scaled by w0).
    Tt : number
        Scaled period ``T w0``.
    aT : number
        ``alpha T`` (the radius ``r = exp(-alpha T)`` of the bilinear map).
    ca : module, optional
        ``casadi`` for symbolic arguments (default: floats with math).

    Returns
    -------
    tuple
        ``a`` (``-T Re s`` of the pair's centre) and ``m`` (``(T Im s)^2``, negative for a real
        pair).
    """
    if ca is None:
        import casadi as ca_mod

        ca = ca_mod
    P = Tt * b / 4
    u = Tt * Tt * (e - b * b / 4) / 4
    num = ca.fmax((1 + P) * (1 + P) + u, _TINY)
    den = ca.fmax((1 - P) * (1 - P) + u, _TINY)
    a = aT + 0.5 * ca.log(num / den)
    D = 1 - P * P - u
    sp = _sqrt_safe(ca, u)
    sn = _sqrt_safe(ca, -u)
    g_pos = ca.atan2(2 * sp, D) / sp
    arg = ca.fmin(2 * sn / ca.fmax(D, 1e-9), 1 - 1e-12)
    g_neg = ca.atanh(arg) / sn
    G = ca.if_else(u >= 0, g_pos, g_neg)
    return a, u * G * G


@dataclass(frozen=True, slots=True)
class SampledScenario:
    """A node of the goal NLP: a stiffness, loop coordinates and a point of the gain box.

    Parameters
    ----------
    K : float
        Stiffness, N m/rad.
    coordinates : tuple of (str, float), optional
        Loop coordinates other than K (``Mgl``, ``J1``, ``J2``, ``ta``, ``ts``) where they
        differ from the loop's values.
    e : tuple of float, optional
        ``(e1, e2, e3)`` in [-1, 1]^3: gains ``f1 (1 + e1 t), f2 (1 + e2 t), k (1 + e3 t)``.
    """

    K: float
    coordinates: tuple[tuple[str, float], ...] = ()
    e: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def plant_key(self) -> tuple[Any, ...]:
        """The plant part, for caching node data.

        Returns
        -------
        tuple
            ``(K, coordinates)``.
        """
        return (self.K, self.coordinates)


@dataclass(frozen=True, slots=True)
class SampledGoalSolution:
    """One IPOPT solve of :class:`SampledGoalNLP`.

    Parameters
    ----------
    gains : Gains or None
        Nominal gains at the final iterate (None if not finite or ``k <= 0``).
    decay_rate : float
        The solver's decay rate, 1/s (not a certificate).
    tolerance : float
        The solver's gain tolerance (not a certificate).
    status : SolverStatus
        Outcome class.
    return_status : str
        IPOPT's return string.
    iterations : int
        IPOPT iterations.
    x : tuple of float
        The final iterate (to start the next solve from).
    """

    gains: Gains | None
    decay_rate: float
    tolerance: float
    status: SolverStatus
    return_status: str
    iterations: int
    x: tuple[float, ...] = ()


_GOAL_PAR = 7  # T w0, w0, k_scale, Mgl, c^2, Omega T, exp(-c pi)


class SampledGoalNLP:
    """Decay rate or gain tolerance of the sampled loop with damping and modulus goals on the
    equivalent roots, robust over ``n_slots`` scenarios (built once per structure).

    Parameters
    ----------
    n_slots : int
        Scenario slots (unused slots repeat a scenario: each has its own factor variables, so a
        repeat adds no degenerate constraint).
    degree : int
        Degree N of the sampled loop's polynomial.
    damping : bool
        Whether the damping constraints are present.
    frequency : bool
        Whether the modulus constraints are present.
    objective : str, optional
        ``"decay"`` (maximise alpha, default) or ``"tolerance"`` (maximise t).
    max_iter : int, optional
        IPOPT iteration limit (default 300).
    tol : float, optional
        IPOPT tolerance (default 1e-10).
    """

    def __init__(self, n_slots: int, degree: int, damping: bool, frequency: bool, *,
                 objective: str = "decay", max_iter: int = 300, tol: float = 1e-10) -> None:
        import casadi as ca

        n, N = int(n_slots), int(degree)
        self.n_slots, self.degree, self.damping, self.frequency = n, N, damping, frequency
        n_data = 4 * N + 3
        self.n_data = n_data
        x = ca.SX.sym("x", 5 + N * n)
        p = ca.SX.sym("p", _GOAL_PAR + n_data * n)
        y1, y3, yk, alpha, t = (x[i] for i in range(5))
        Tt, w0, ks, Mgl, c2, OT, emc = (p[i] for i in range(_GOAL_PAR))
        beta = -ca.expm1(-alpha * Tt) / Tt
        aT = alpha * Tt
        eqs: list[Any] = []
        ineq: list[Any] = []
        q = N // 2
        for j in range(n):
            base = _GOAL_PAR + n_data * j
            d = [p[base + i] for i in range(4 * N)]
            e1, e2, e3 = (p[base + 4 * N + i] for i in range(3))
            m3 = 1 + e3 * t
            g = _scaled_g(d, y1 * (1 + e1 * t) * m3, y3 * (1 + e2 * t) * m3, yk * m3, N)
            h = mobius_coefficients(g, Tt, beta)
            f = [x[5 + N * j + i] for i in range(N)]
            prod = _factor_product(f, N)
            eqs += [h[i] - h[N] * prod[i] for i in range(N)]
            ineq.append(h[N] - _LEAD_MIN)
            for i in range(q):
                a, m = equivalent_pair(f[2 * i], f[2 * i + 1], Tt, aT, ca=ca)
                if damping:
                    ineq.append(a * a - c2 * m)
                if frequency:
                    ineq += [OT * OT - a * a - m, OT - a, (OT - a) * (OT - a) + m]
            if N % 2:
                c = f[2 * q]
                if damping:
                    ineq.append(ca.exp(-aT) * (1 - Tt * c / 2) + emc * (1 + Tt * c / 2))
                if frequency:
                    ineq.append(ca.tanh((OT - aT) / 2) - Tt * c / 2)
        self.n_equalities = len(eqs)
        self.n_inequalities = len(ineq)
        g_all = [*eqs, *ineq, *range_constraints(y1 * w0 * w0, y3 * w0, yk * ks, Mgl)]
        self._x = x
        self._p = p
        self._alpha, self._t = alpha, t
        if objective not in ("decay", "tolerance"):
            raise ValueError(f"objective must be 'decay' or 'tolerance', got {objective!r}.")
        self.objective = objective
        nlp = {"x": x, "p": p, "f": -alpha if objective == "decay" else -t,
               "g": ca.vertcat(*g_all)}
        self._solver = ca.nlpsol(
            f"sampled_goal_{objective[0]}_{n}_{N}_{int(damping)}{int(frequency)}", "ipopt",
            nlp, ipopt_options(int(max_iter), float(tol)))

    def parameters(self, loop: Loop, interval: StiffnessInterval,
                   implementation: Implementation, data: Sequence[Sequence[float]],
                   es: Sequence[tuple[float, float, float]], *, zeta: float | None,
                   omega: float | None) -> list[float]:
        """The parameter vector from per-scenario node data (:func:`node_data`).

        Parameters
        ----------
        loop : Loop
            The nominal loop (scales).
        interval : StiffnessInterval
            Stiffness interval (scales).
        implementation : Implementation
            Period and delay.
        data : sequence of sequence of float
            ``4 N`` numbers per scenario (at most ``n_slots``; the rest repeat the first).
        es : sequence of tuple
            Gain-box points of the scenarios.
        zeta : float or None
            Damping goal.
        omega : float or None
            Modulus goal, rad/s.

        Returns
        -------
        list of float
            The parameters.
        """
        w0, ks = _scaling(loop.robot, interval)
        T = implementation.period
        c2 = 0.0 if zeta is None else zeta * zeta / (1 - zeta * zeta)
        emc = 0.0 if zeta is None else math.exp(-math.sqrt(c2) * math.pi)
        OT = 1e6 if omega is None else omega * T
        p = [T * w0, w0, ks, loop.robot.Mgl, c2, OT, emc]
        n = len(data)
        for j in range(self.n_slots):
            i = j if j < n else 0
            p += list(data[i]) + list(es[i])
        return p

    def start(self, loop: Loop, interval: StiffnessInterval, implementation: Implementation,
              data: Sequence[Sequence[float]], es: Sequence[tuple[float, float, float]],
              gains: Gains, a: float, t: float) -> list[float]:
        """Starting variables for ``gains``, decay rate ``a`` (1/s) and tolerance ``t``.

        Parameters
        ----------
        loop : Loop
            The nominal loop (scales).
        interval : StiffnessInterval
            Stiffness interval.
        implementation : Implementation
            Period and delay.
        data : sequence of sequence of float
            Node data per scenario.
        es : sequence of tuple
            Gain-box points of the scenarios.
        gains : Gains
            Starting gains.
        a : float
            Starting decay rate, 1/s (a little below the gains' worst rate).
        t : float
            Starting gain tolerance.

        Returns
        -------
        list of float
            The variable vector.
        """
        w0, ks = _scaling(loop.robot, interval)
        y = [gains.k * gains.f1 / w0**2, gains.k * gains.f2 / w0, gains.k / ks, a / w0, t]
        Tt = implementation.period * w0
        beta = -math.expm1(-y[3] * Tt) / Tt
        N = self.degree
        x = list(y)
        n = len(data)
        for j in range(self.n_slots):
            i = j if j < n else 0
            e1, e2, e3 = es[i]
            m3 = 1 + e3 * t
            g = _scaled_g(list(data[i]), y[0] * (1 + e1 * t) * m3, y[1] * (1 + e2 * t) * m3,
                          y[2] * m3, N)
            h = np.array(mobius_coefficients(g, Tt, beta), float)
            x += _factor_start(h, N)
        return x

    def solve(self, loop: Loop, interval: StiffnessInterval, p: list[float], x0: list[float],
              *, tolerance: tuple[float, float] = (0.0, 0.0),
              min_decay: float | None = None,
              f1_range: tuple[float, float] = (-math.inf, math.inf),
              f2_range: tuple[float, float] = (0.0, math.inf),
              k_range: tuple[float, float] = (0.0, math.inf)) -> SampledGoalSolution:
        """Solve from ``x0`` with parameters ``p`` (see :meth:`parameters`).

        Parameters
        ----------
        loop : Loop
            The nominal loop (scales).
        interval : StiffnessInterval
            Stiffness interval.
        p : list of float
            Parameters.
        x0 : list of float
            Starting variables.
        tolerance : tuple of float, optional
            Bounds of t (equal ends fix it).
        min_decay : float, optional
            Lower bound of the decay rate, 1/s.
        f1_range : tuple of float, optional
            Allowed f1, N m/rad.
        f2_range : tuple of float, optional
            Allowed f2, N m s/rad.
        k_range : tuple of float, optional
            Allowed k, rad/(N m s^2).

        Returns
        -------
        SampledGoalSolution
            Gains and the solver's values (not certificates).
        """
        w0, ks = _scaling(loop.robot, interval)
        lbx, ubx = variable_bounds(self.degree * self.n_slots, k_range, ks)
        lbx = [*lbx[:4], float(tolerance[0]), *lbx[4:]]
        ubx = [*ubx[:4], float(tolerance[1]), *ubx[4:]]
        if min_decay is not None:
            lbx[3] = min_decay / w0
        lo, hi = range_bounds(f1_range, f2_range, loop.robot.Mgl)
        lbg = [*([0.0] * self.n_equalities), *([0.0] * self.n_inequalities), *lo]
        ubg = [*([0.0] * self.n_equalities), *([math.inf] * self.n_inequalities), *hi]
        x0 = list(x0)
        x0[4] = min(max(x0[4], lbx[4]), ubx[4])
        if min_decay is not None:
            x0[3] = max(x0[3], lbx[3])
        solver = self._solver
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        x = tuple(float(v) for v in np.asarray(sol["x"]).ravel())
        k = x[2] * ks
        return_status = str(stats.get("return_status", "unknown"))
        status = from_ipopt(return_status)
        gains: Gains | None = None
        if not all(math.isfinite(v) for v in x) or k <= 0.0:
            status = SolverStatus.FAILED
        else:
            gains = Gains(f1=x[0] * w0**2 / k, f2=x[1] * w0 / k, k=k)
        return SampledGoalSolution(gains=gains, decay_rate=x[3] * w0, tolerance=x[4],
                                   status=status, return_status=return_status,
                                   iterations=int(stats.get("iter_count", -1)), x=x)


@functools.lru_cache(maxsize=32)
def sampled_goal_nlp(n_slots: int, degree: int, damping: bool, frequency: bool, *,
                     objective: str = "decay", max_iter: int = 300, tol: float = 1e-10
                     ) -> SampledGoalNLP:
    """The process-wide :class:`SampledGoalNLP` of this structure.

    Parameters
    ----------
    n_slots : int
        Scenario slots.
    degree : int
        Degree of the sampled loop's polynomial.
    damping : bool
        With damping constraints.
    frequency : bool
        With modulus constraints.
    objective : str, optional
        ``"decay"`` or ``"tolerance"``.
    max_iter : int, optional
        IPOPT iteration limit.
    tol : float, optional
        IPOPT tolerance.

    Returns
    -------
    SampledGoalNLP
        A cached solver.
    """
    return SampledGoalNLP(n_slots, degree, damping, frequency, objective=objective,
                          max_iter=max_iter, tol=tol)
