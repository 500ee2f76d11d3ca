"""CasADi NLP: maximise the decay rate of the sampled-data loop at stiffness nodes.

At each node ``K_j`` the delta-form characteristic polynomial of the sampled loop
(:func:`synth.model.sampled.delta_polynomial_data`) is, exactly,

    g_j(w) = w^5 + sum_i (B_ji + (k f1) N1_ji + (k f2) N2_ji + k N3_ji) w^i

with numbers ``B, N1, N2, N3`` computed outside CasADi from matrix exponentials and passed as
parameters: the coefficients are affine in the gain products. The roots ``z = 1 + T w`` must lie
inside the radius ``r = exp(-alpha T)``. The bilinear map of :mod:`synth.analysis.
sampled_certificate` (``sigma = w + alpha`` to first order in T) turns this into "the quintic
``h_j(sigma)`` is Hurwitz", which is written, as in :mod:`synth.formulations.robust_nlp`, as a
product with nonnegative coefficients::

    h_j(sigma) = L_j (sigma + c)(sigma^2 + b1 sigma + e1)(sigma^2 + b2 sigma + e2)

(the closure of the Hurwitz quintics; ``L_j`` is the leading coefficient, kept positive).
Variables are those of the continuous NLP (``y1 = k f1 / w0^2``, ``y3 = k f2 / w0``,
``yk = k / k_scale``, ``alpha / w0``) plus five factor variables per node; ``sigma`` is scaled
by ``w0 = w(K_min)``. Between nodes nothing is assumed: the synthesis certifies the result
with ball arithmetic and adds the worst stiffness as a node (an exchange loop).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from synth.formulations.robust_nlp import (
    NLPSolution,
    ipopt_options,
    range_bounds,
    range_constraints,
    variable_bounds,
)
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.sampled import delta_polynomial_data
from synth.problem.implementation import Implementation
from synth.status import SolverStatus, from_ipopt

__all__ = ["SampledDecayNLP", "mobius_coefficients", "node_data", "sampled_decay_nlp"]

_N_GAIN = 4
_N_FACTOR = 5
_N_DATA = 20  # B, N1, N2, N3: five coefficients each
_N_PAR = 4  # T w0, w0, k_scale, Mgl
_LEAD_MIN = 1e-6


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


def node_data(robot: Robot, K: float, implementation: Implementation, w0: float,
              k_scale: float) -> list[float]:
    """The 20 parameters of one node: scaled ``B, N1, N2, N3`` (low to high, without w^5).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    K : float
        Node stiffness, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    w0 : float
        Frequency scale, 1/s.
    k_scale : float
        ``k = yk * k_scale``, rad/(N m s^2).

    Returns
    -------
    list of float
        ``[B_0..B_4, N1_0..N1_4, N2_0..N2_4, N3_0..N3_4]`` in the scaled variables.
    """
    data = delta_polynomial_data(robot, K, implementation)
    base = data.base[::-1]  # low to high
    n = data.n[:, ::-1]
    sc = np.array([w0 ** (5 - i) for i in range(5)])
    out = list(base[:5] / sc)
    for row, f in zip(n, (w0 * w0, w0, k_scale), strict=True):
        out += list(row[:5] * f / sc)
    return [float(x) for x in out]


def _scaled_g(d: list[Any], y1: Any, y3: Any, yk: Any) -> list[Any]:
    return [d[i] + y1 * d[5 + i] + y3 * d[10 + i] + yk * d[15 + i] for i in range(5)] + [1.0]


def _factor_product(f: list[Any]) -> list[Any]:
    b1, e1, b2, e2, c = f
    return _polymul(_polymul([c, 1.0], [e1, b1, 1.0]), [e2, b2, 1.0])


def _factor_start(h: np.ndarray) -> list[float]:
    """``[b1, e1, b2, e2, c]`` from the roots of ``h`` (low to high); clipped positive."""
    roots = np.roots(h[::-1])
    tol = 1e-9
    cplx = sorted((r for r in roots if r.imag > tol * max(1.0, abs(r))), key=lambda r: r.real)
    real = sorted(float(r.real) for r in roots if abs(r.imag) <= tol * max(1.0, abs(r)))
    c = -real.pop(0) if real else 1.0
    pairs = [(complex(r), complex(r).conjugate()) for r in cplx]
    pairs += [(complex(real[i]), complex(real[i + 1])) for i in range(0, len(real) - 1, 2)]
    out: list[float] = []
    for r1, r2 in pairs[:2]:
        out += [max(float(-(r1 + r2).real), 1e-6), max(float((r1 * r2).real), 1e-6)]
    while len(out) < 4:
        out += [1e-6, 1e-6]
    return [*out, max(c, 1e-6)]


class SampledDecayNLP:
    """The sampled-data decay-rate NLP with ``n_nodes`` stiffness nodes, built once.

    Parameters
    ----------
    n_nodes : int
        Number of stiffness nodes.
    max_iter : int, optional
        IPOPT iteration limit (default 300).
    tol : float, optional
        IPOPT tolerance (default 1e-10).
    """

    def __init__(self, n_nodes: int, *, max_iter: int = 300, tol: float = 1e-10) -> None:
        import casadi as ca

        n = int(n_nodes)
        self.n_nodes = n
        x = ca.SX.sym("x", _N_GAIN + _N_FACTOR * n)
        p = ca.SX.sym("p", _N_PAR + _N_DATA * n)
        y1, y3, yk, alpha = (x[i] for i in range(_N_GAIN))
        Tt, w0, ks, Mgl = (p[i] for i in range(_N_PAR))  # scaled period T w0, scales, Mgl
        beta = -ca.expm1(-alpha * Tt) / Tt
        g: list[Any] = []
        leads = []
        for j in range(n):
            d = [p[_N_PAR + _N_DATA * j + i] for i in range(_N_DATA)]
            h = mobius_coefficients(_scaled_g(d, y1, y3, yk), Tt, beta)
            f = [x[_N_GAIN + _N_FACTOR * j + i] for i in range(_N_FACTOR)]
            prod = _factor_product(f)
            g += [h[i] - h[5] * prod[i] for i in range(5)]
            leads.append(h[5])
        self.n_equalities = 5 * n
        g += leads
        g += range_constraints(y1 * w0 * w0, y3 * w0, yk * ks, Mgl)
        nlp = {"x": x, "p": p, "f": -alpha, "g": ca.vertcat(*g)}
        self._solver = ca.nlpsol(f"sampled_decay_{n}", "ipopt", nlp,
                                 ipopt_options(int(max_iter), float(tol)))

    @staticmethod
    def scaling(robot: Robot, interval: StiffnessInterval) -> tuple[float, float]:
        """Return ``(w0, k_scale)`` with ``k = yk * k_scale`` (as the continuous NLP).

        Parameters
        ----------
        robot : Robot
            Robot parameters.
        interval : StiffnessInterval
            Stiffness interval.

        Returns
        -------
        tuple of float
            ``w0 = w(K_min)`` in 1/s and ``k_scale = w0^2 J / (K_min J1)``.
        """
        w0 = robot.foot_mode(interval.K_min)
        return w0, w0 * w0 * robot.J / (interval.K_min * robot.J1)

    def parameters(self, robot: Robot, interval: StiffnessInterval,
                   implementation: Implementation, nodes: tuple[float, ...]) -> list[float]:
        """Numeric parameters: scaled period, range scale and the data of every node.

        Parameters
        ----------
        robot : Robot
            Robot parameters.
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
        w0, ks = self.scaling(robot, interval)
        p = [implementation.period * w0, w0, ks, robot.Mgl]
        for K in nodes:
            p += node_data(robot, K, implementation, w0, ks)
        return p

    def start(self, robot: Robot, interval: StiffnessInterval, implementation: Implementation,
              nodes: tuple[float, ...], gains: Gains, a: float) -> list[float]:
        """Starting variables for ``gains`` and decay rate ``a`` (1/s) at the nodes.

        Parameters
        ----------
        robot : Robot
            Robot parameters.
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
        w0, ks = self.scaling(robot, interval)
        y = [gains.k * gains.f1 / w0**2, gains.k * gains.f2 / w0, gains.k / ks, a / w0]
        Tt = implementation.period * w0
        beta = -math.expm1(-y[3] * Tt) / Tt
        x = list(y)
        for K in nodes:
            d = node_data(robot, K, implementation, w0, ks)
            h = np.array(mobius_coefficients(_scaled_g(d, *y[:3]), Tt, beta), float)
            x += _factor_start(h)
        return x

    def solve(self, robot: Robot, interval: StiffnessInterval, implementation: Implementation,
              nodes: tuple[float, ...], x0: list[float], *,
              f1_range: tuple[float, float] = (-math.inf, math.inf),
              f2_range: tuple[float, float] = (0.0, math.inf),
              k_range: tuple[float, float] = (0.0, math.inf)) -> NLPSolution:
        """Solve from ``x0`` (see :meth:`start`).

        Parameters
        ----------
        robot : Robot
            Robot parameters.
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
        w0, ks = self.scaling(robot, interval)
        lbx, ubx = variable_bounds(_N_FACTOR * self.n_nodes, k_range, ks)
        lo, hi = range_bounds(f1_range, f2_range, robot.Mgl)
        eq = [0.0] * self.n_equalities
        lbg = [*eq, *([_LEAD_MIN] * self.n_nodes), *lo]
        ubg = [*eq, *([math.inf] * self.n_nodes), *hi]
        p = self.parameters(robot, interval, implementation, nodes)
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
def sampled_decay_nlp(n_nodes: int, *, max_iter: int = 300, tol: float = 1e-10
                      ) -> SampledDecayNLP:
    """The process-wide :class:`SampledDecayNLP` for this node count and options.

    Parameters
    ----------
    n_nodes : int
        Number of stiffness nodes.
    max_iter : int, optional
        IPOPT iteration limit.
    tol : float, optional
        IPOPT tolerance.

    Returns
    -------
    SampledDecayNLP
        A cached solver.
    """
    return SampledDecayNLP(n_nodes, max_iter=max_iter, tol=tol)
