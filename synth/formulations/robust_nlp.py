"""CasADi NLP: maximise the closed-loop decay rate robustly over a stiffness interval.

Decision variables (nondimensional, of order one at the optimum)::

    y1 = k f1 / w0^2,  y3 = k f2 / w0,  yk = k K_min J1 / (J w0^2),  alpha = a / w0

with ``w0 = w(K_min) = sqrt((K_min - Mgl)/J)``, plus four factor variables per stiffness node.
In these variables the closed-loop coefficients (Eq. 31) are affine and the shifted
coefficients of ``Q_K(s) = P_K(s - a)`` are polynomial.

At each node ``K_j = K_min + t_j (K_max - K_min)`` the shifted polynomial is written as a product
of two quadratics with nonnegative coefficients::

    Q_{K_j}(s) / w0^4 = (s^2 + b1 s + e1)(s^2 + b2 s + e2),   b1, e1, b2, e2 >= 0

which describes exactly the closure of the Hurwitz quartics. Unlike the Lienard-Chipart
inequalities, it stays regular where roots meet at the optimum (a double root is
``b1 = e1 = 0``, a pair on the shifted axis is ``b1 = 0``). Between nodes nothing is assumed:
:func:`synth.synthesis.synthesize` certifies the result exactly and adds the worst stiffness
as a node when the certificate falls short (an exchange loop).

Further constraints: Eq. 20 at ``K_min`` (``f1 > Mgl K_min / (K_min - Mgl)``), ``f2 > 0``, and
optional ranges on f1, f2 and k. The objective is ``-alpha``. Robot, interval, node positions and
bounds are solver inputs, so one solver per node count serves every problem and is built once
per process.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients, shift_coefficients
from synth.status import SolverStatus, from_ipopt

__all__ = [
    "NLPSolution",
    "RobustDecayNLP",
    "factor_residuals",
    "ipopt_options",
    "quadratic_factors",
    "range_bounds",
    "range_constraints",
    "robust_decay_nlp",
    "variable_bounds",
]

_N_GAIN = 4  # y1, y3, yk, alpha
_N_PAR = 5  # Mgl, J, J1, K_min, K_max


@dataclass(frozen=True, slots=True)
class NLPSolution:
    """One IPOPT solve of :class:`RobustDecayNLP`, mapped back to physical units.

    Parameters
    ----------
    gains : Gains
        Gains at the solver's final iterate.
    decay_rate : float
        The solver's value of the decay rate ``a``, 1/s. Not a certificate.
    status : SolverStatus
        Outcome class of IPOPT's return status.
    return_status : str
        IPOPT's own return string.
    iterations : int
        IPOPT iterations.
    """

    gains: Gains
    decay_rate: float
    status: SolverStatus
    return_status: str
    iterations: int


def quadratic_factors(q: tuple[float, float, float, float]) -> list[float]:
    """Split a monic quartic into quadratics ``s^2 + b s + e``; return ``[b1, e1, b2, e2]``.

    Complex roots are paired with their conjugates, real roots with their neighbours. Used only
    to build starting points; the result is clipped to be nonnegative.

    Parameters
    ----------
    q : tuple of float
        ``(q3, q2, q1, q0)``.

    Returns
    -------
    list of float
        Factor coefficients, each at least a small positive number.
    """
    roots = np.roots([1.0, *q])
    cplx = sorted((r for r in roots if r.imag > 1e-12 * max(1.0, abs(r))), key=lambda r: r.real)
    real = sorted(r.real for r in roots if abs(r.imag) <= 1e-12 * max(1.0, abs(r)))
    pairs = [(r, r.conjugate()) for r in cplx]
    pairs += [(complex(real[i]), complex(real[i + 1])) for i in range(0, len(real) - 1, 2)]
    out: list[float] = []
    for r1, r2 in pairs[:2]:
        out += [max(float(-(r1 + r2).real), 1e-6), max(float((r1 * r2).real), 1e-6)]
    while len(out) < 4:
        out += [1e-6, 1e-6]
    return out


def factor_residuals(q: list[Any], factors: list[Any]) -> list[Any]:
    """Equalities ``q = (z^2 + b1 z + e1)(z^2 + b2 z + e2)`` for scaled ``q = [q3, q2, q1, q0]``.

    Parameters
    ----------
    q : list
        Scaled shifted coefficients (CasADi expressions).
    factors : list
        ``[b1, e1, b2, e2]`` (CasADi variables, bounded below by 0).

    Returns
    -------
    list
        Four residuals, zero at a feasible point.
    """
    b1, e1, b2, e2 = factors
    return [q[0] - (b1 + b2), q[1] - (e1 + e2 + b1 * b2), q[2] - (b1 * e2 + b2 * e1),
            q[3] - e1 * e2]


def range_constraints(kf1: Any, kf2: Any, k: Any, Mgl_ref: Any) -> list[Any]:
    """Constraint expressions ``[f1 / Mgl_ref, f2 / Mgl_ref]`` whose bounds are the gain ranges
    (see :func:`range_bounds`).

    Parameters
    ----------
    kf1, kf2, k : CasADi expression
        ``k f1`` (1/s^2), ``k f2`` (1/s) and ``k`` (rad/(N m s^2)).
    Mgl_ref : CasADi expression or float
        Scale, N m/rad.

    Returns
    -------
    list
        Two expressions.
    """
    return [(kf1 / k) / Mgl_ref, (kf2 / k) / Mgl_ref]


def range_bounds(
    f1_range: tuple[float, float], f2_range: tuple[float, float], Mgl_ref: float
) -> tuple[list[float], list[float]]:
    """Lower and upper bounds of :func:`range_constraints` (the f2 lower end raised to 0).

    Parameters
    ----------
    f1_range : tuple of float
        Allowed f1, N m/rad.
    f2_range : tuple of float
        Allowed f2, N m s/rad.
    Mgl_ref : float
        The scale used in :func:`range_constraints`, N m/rad.

    Returns
    -------
    lbg, ubg : list of float
        Two entries each.
    """
    return ([f1_range[0] / Mgl_ref, max(f2_range[0], 0.0) / Mgl_ref],
            [f1_range[1] / Mgl_ref, f2_range[1] / Mgl_ref])


def variable_bounds(
    n_factors: int, k_range: tuple[float, float], k_scale: float
) -> tuple[list[float], list[float]]:
    """Bounds on ``[y1, y3, yk, alpha]`` and the factor variables (k and f2 positive).

    Parameters
    ----------
    n_factors : int
        Number of factor variables (four per node or scenario).
    k_range : tuple of float
        Allowed k, rad/(N m s^2); the lower end is raised to 0.
    k_scale : float
        ``k = yk * k_scale``, rad/(N m s^2).

    Returns
    -------
    lbx, ubx : list of float
        The bounds.
    """
    inf = math.inf
    return ([-inf, 0.0, max(k_range[0], 0.0) / k_scale, -inf] + [0.0] * n_factors,
            [inf, inf, k_range[1] / k_scale, inf] + [inf] * n_factors)


def ipopt_options(max_iter: int, tol: float) -> dict[str, Any]:
    """IPOPT options shared by the NLPs: silent, strict bounds, acceptable level 1e-8.

    Parameters
    ----------
    max_iter : int
        Iteration limit.
    tol : float
        Tolerance.

    Returns
    -------
    dict
        Options for ``casadi.nlpsol``.
    """
    return {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.max_iter": int(max_iter),
        "ipopt.tol": float(tol),
        "ipopt.acceptable_tol": 1e-8,
        "ipopt.acceptable_iter": 10,
        "ipopt.bound_relax_factor": 0.0,
        "error_on_fail": False,
    }


class RobustDecayNLP:
    """The robust decay-rate NLP with ``n_nodes`` stiffness nodes, built once, solved often.

    Parameters
    ----------
    n_nodes : int
        Number of stiffness nodes (1 for a nominal design, at least 2 for an interval).
    max_iter : int, optional
        IPOPT iteration limit (default 300).
    tol : float, optional
        IPOPT tolerance (default 1e-10).
    """

    def __init__(self, n_nodes: int, *, max_iter: int = 300, tol: float = 1e-10) -> None:
        import casadi as ca

        n = int(n_nodes)
        self.n_nodes = n
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        x = ca.SX.sym("x", _N_GAIN + 4 * n)
        p = ca.SX.sym("p", _N_PAR + n)
        y1, y3, yk, alpha = (x[i] for i in range(_N_GAIN))
        Mgl, J, J1, K_lo, K_hi = (p[i] for i in range(_N_PAR))
        w0sq = (K_lo - Mgl) / J
        w0 = ca.sqrt(w0sq)
        kf1, kf2 = y1 * w0sq, y3 * w0
        k = yk * w0sq * J / (K_lo * J1)
        a = alpha * w0
        scale = (w0, w0sq, w0sq * w0, w0sq * w0sq)
        g = []
        for j in range(n):
            K = K_lo + p[_N_PAR + j] * (K_hi - K_lo)
            c = closed_loop_coefficients(Mgl, J, J1, kf1, kf2, k, K)
            q = [qi / si for qi, si in zip(shift_coefficients(*c, a), scale, strict=True)]
            g += factor_residuals(q, [x[_N_GAIN + 4 * j + i] for i in range(4)])
        c0_lo = (kf1 * (K_lo - Mgl) - k * Mgl * K_lo) / (J * w0sq * w0sq)
        g += [c0_lo, *range_constraints(kf1, kf2, k, Mgl)]
        self.n_equalities = 4 * n
        nlp = {"x": x, "p": p, "f": -alpha, "g": ca.vertcat(*g)}
        self._solver = ca.nlpsol(f"robust_decay_{n}", "ipopt", nlp,
                                 ipopt_options(self.max_iter, self.tol))

    @staticmethod
    def scaling(robot: Robot, interval: StiffnessInterval) -> tuple[float, float]:
        """Return ``(w0, k_scale)`` with ``k = yk * k_scale``.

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

    def start(
        self,
        robot: Robot,
        interval: StiffnessInterval,
        nodes: tuple[float, ...],
        gains: Gains,
        a: float,
    ) -> list[float]:
        """Starting variables for ``gains`` and decay rate ``a`` at the given nodes.

        Parameters
        ----------
        robot : Robot
            Robot parameters.
        interval : StiffnessInterval
            Stiffness interval.
        nodes : tuple of float
            Node positions ``t_j`` in [0, 1].
        gains : Gains
            Starting gains.
        a : float
            Starting decay rate, 1/s; best a little below the certified rate of ``gains``.

        Returns
        -------
        list of float
            The full variable vector.
        """
        w0, ks = self.scaling(robot, interval)
        kf1, kf2, k = gains.k * gains.f1, gains.k * gains.f2, gains.k
        x = [kf1 / w0**2, kf2 / w0, k / ks, a / w0]
        for t in nodes:
            K = interval.K_min + t * (interval.K_max - interval.K_min)
            c = closed_loop_coefficients(robot.Mgl, robot.J, robot.J1, kf1, kf2, k, K)
            q = shift_coefficients(*c, a)
            x += quadratic_factors(tuple(qi / w0 ** (i + 1) for i, qi in enumerate(q)))
        return x

    def solve(
        self,
        robot: Robot,
        interval: StiffnessInterval,
        nodes: tuple[float, ...],
        x0: list[float],
        *,
        f1_range: tuple[float, float] = (-math.inf, math.inf),
        f2_range: tuple[float, float] = (0.0, math.inf),
        k_range: tuple[float, float] = (0.0, math.inf),
    ) -> NLPSolution:
        """Solve from ``x0`` (see :meth:`start`).

        Parameters
        ----------
        robot : Robot
            Robot parameters.
        interval : StiffnessInterval
            Stiffness interval.
        nodes : tuple of float
            Node positions ``t_j`` in [0, 1]; exactly ``n_nodes`` of them.
        x0 : list of float
            Starting variables.
        f1_range : tuple of float, optional
            Allowed f1, N m/rad.
        f2_range : tuple of float, optional
            Allowed f2, N m s/rad; the lower end is raised to 0 (Eq. 20).
        k_range : tuple of float, optional
            Allowed k, rad/(N m s^2); the lower end is raised to 0.

        Returns
        -------
        NLPSolution
            Gains, the solver's decay rate and its status.
        """
        w0, ks = self.scaling(robot, interval)
        Mgl = robot.Mgl
        lbx, ubx = variable_bounds(4 * self.n_nodes, k_range, ks)
        lo, hi = range_bounds(f1_range, f2_range, Mgl)
        eq = [0.0] * self.n_equalities
        lbg = [*eq, 0.0, *lo]
        ubg = [*eq, math.inf, *hi]
        p = [Mgl, robot.J, robot.J1, interval.K_min, interval.K_max, *nodes]
        sol = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self._solver.stats()
        x = tuple(float(v) for v in np.asarray(sol["x"]).ravel())
        k = x[2] * ks
        return_status = str(stats.get("return_status", "unknown"))
        status = from_ipopt(return_status)
        if not all(math.isfinite(v) for v in x) or k <= 0.0:
            status = SolverStatus.FAILED
            gains = Gains(f1=math.nan, f2=math.nan, k=math.nan)
        else:
            gains = Gains(f1=x[0] * w0**2 / k, f2=x[1] * w0 / k, k=k)
        return NLPSolution(
            gains=gains,
            decay_rate=x[3] * w0,
            status=status,
            return_status=return_status,
            iterations=int(stats.get("iter_count", -1)),
        )


@functools.lru_cache(maxsize=32)
def robust_decay_nlp(n_nodes: int, *, max_iter: int = 300, tol: float = 1e-10) -> RobustDecayNLP:
    """The process-wide :class:`RobustDecayNLP` for this node count and options.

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
    RobustDecayNLP
        A cached solver; building costs tens of milliseconds, a solve a few.
    """
    return RobustDecayNLP(n_nodes, max_iter=max_iter, tol=tol)
