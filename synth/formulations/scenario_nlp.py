"""CasADi NLP: maximise the decay rate at a finite set of scenario points of a parameter box.

The formulation is that of :mod:`synth.formulations.robust_nlp`, with one change: each scenario
``j`` has its own ``(K_j, Mgl_j, J1_j, J_j)`` instead of a stiffness node on one robot. At every
scenario the shifted polynomial ``Q_j(s) = P_j(s - a)``, scaled by a reference frequency
``w0``, is written as a product of two quadratics with nonnegative coefficients::

    Q_j(w0 z) / w0^4 = (z^2 + b1 z + e1)(z^2 + b2 z + e2),   b, e >= 0

which is exactly the closure of the Hurwitz quartics and stays regular where roots coalesce.
Variables ``y1 = k f1 / w0^2``, ``y3 = k f2 / w0``, ``yk = k / k_s``, ``alpha = a / w0``; the
objective is ``-alpha``. Nothing is assumed between scenarios: :mod:`synth.box_synthesis` adds
the worst points it finds and certifies the result with the convex certificate.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from synth.formulations.robust_nlp import (
    factor_residuals,
    ipopt_options,
    quadratic_factors,
    range_bounds,
    range_constraints,
    variable_bounds,
)
from synth.model.parameters import Gains
from synth.model.polynomials import closed_loop_coefficients, shift_coefficients
from synth.status import SolverStatus, from_ipopt

__all__ = ["ScenarioNLP", "ScenarioSolution", "scenario_nlp"]

_N_GAIN = 4
_N_REF = 3  # w0, k_s, Mgl_ref
_N_SCEN = 4  # K, Mgl, J1, J


@dataclass(frozen=True, slots=True)
class ScenarioSolution:
    """One IPOPT solve of :class:`ScenarioNLP`.

    Parameters
    ----------
    gains : Gains
        Gains at the final iterate.
    decay_rate : float
        The solver's decay rate at the scenarios, 1/s. Not a certificate.
    status : SolverStatus
        Outcome class of IPOPT's return status.
    return_status : str
        IPOPT's return string.
    iterations : int
        IPOPT iterations.
    """

    gains: Gains
    decay_rate: float
    status: SolverStatus
    return_status: str
    iterations: int


class ScenarioNLP:
    """The scenario decay-rate NLP with ``n`` scenarios, built once, solved often.

    Parameters
    ----------
    n : int
        Number of scenario points.
    max_iter : int, optional
        IPOPT iteration limit (default 300).
    tol : float, optional
        IPOPT tolerance (default 1e-10).
    """

    def __init__(self, n: int, *, max_iter: int = 300, tol: float = 1e-10) -> None:
        import casadi as ca

        self.n = int(n)
        x = ca.SX.sym("x", _N_GAIN + 4 * self.n)
        p = ca.SX.sym("p", _N_REF + _N_SCEN * self.n)
        y1, y3, yk, alpha = (x[i] for i in range(_N_GAIN))
        w0, ks, Mref = p[0], p[1], p[2]
        kf1, kf2, k = y1 * w0 * w0, y3 * w0, yk * ks
        a = alpha * w0
        g = []
        for j in range(self.n):
            K, Mgl, J1, J = (p[_N_REF + _N_SCEN * j + i] for i in range(_N_SCEN))
            c = closed_loop_coefficients(Mgl, J, J1, kf1, kf2, k, K)
            q = [qi / w0 ** (i + 1) for i, qi in enumerate(shift_coefficients(*c, a))]
            g += factor_residuals(q, [x[_N_GAIN + 4 * j + i] for i in range(4)])
        g += range_constraints(kf1, kf2, k, Mref)
        opts = ipopt_options(max_iter, tol)
        self._solver = ca.nlpsol(f"scenario_decay_{self.n}", "ipopt",
                                 {"x": x, "p": p, "f": -alpha, "g": ca.vertcat(*g)}, opts)

    def solve(
        self,
        points: np.ndarray,
        start: Gains,
        a0: float,
        *,
        w0: float,
        k_scale: float,
        Mgl_ref: float,
        f1_range: tuple[float, float] = (-math.inf, math.inf),
        f2_range: tuple[float, float] = (0.0, math.inf),
        k_range: tuple[float, float] = (0.0, math.inf),
    ) -> ScenarioSolution:
        """Solve from ``start`` at the scenario points.

        Parameters
        ----------
        points : numpy.ndarray
            Shape (n, 4): K (N m/rad), Mgl (N m/rad), J1 and J2 (kg m^2) per scenario.
        start : Gains
            Starting gains.
        a0 : float
            Starting decay rate, 1/s.
        w0 : float
            Reference frequency, 1/s (the box's foot-mode bound).
        k_scale : float
            Scale of k, rad/(N m s^2).
        Mgl_ref : float
            Scale of the f1 and f2 bounds, N m/rad.
        f1_range : tuple of float, optional
            Allowed f1, N m/rad.
        f2_range : tuple of float, optional
            Allowed f2, N m s/rad (lower end raised to 0).
        k_range : tuple of float, optional
            Allowed k, rad/(N m s^2) (lower end raised to 0).

        Returns
        -------
        ScenarioSolution
            Gains, the solver's rate and its status.
        """
        pts = np.asarray(points, dtype=float).reshape(self.n, 4)
        kf1, kf2, k = start.k * start.f1, start.k * start.f2, start.k
        x0 = [kf1 / w0 ** 2, kf2 / w0, k / k_scale, a0 / w0]
        par = [w0, k_scale, Mgl_ref]
        for K, Mgl, J1, J2 in pts:
            J = J1 + J2
            par += [K, Mgl, J1, J]
            q = shift_coefficients(*closed_loop_coefficients(Mgl, J, J1, kf1, kf2, k, K), a0)
            x0 += quadratic_factors(tuple(qi / w0 ** (i + 1) for i, qi in enumerate(q)))
        lbx, ubx = variable_bounds(4 * self.n, k_range, k_scale)
        lo, hi = range_bounds(f1_range, f2_range, Mgl_ref)
        eq = [0.0] * (4 * self.n)
        lbg, ubg = [*eq, *lo], [*eq, *hi]
        sol = self._solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self._solver.stats()
        x = [float(v) for v in np.asarray(sol["x"]).ravel()]
        rs = str(stats.get("return_status", "unknown"))
        status = from_ipopt(rs)
        kk = x[2] * k_scale
        if not all(math.isfinite(v) for v in x) or kk <= 0.0:
            return ScenarioSolution(Gains(math.nan, math.nan, math.nan), math.nan,
                                    SolverStatus.FAILED, rs, int(stats.get("iter_count", -1)))
        gains = Gains(f1=x[0] * w0 ** 2 / kk, f2=x[1] * w0 / kk, k=kk)
        return ScenarioSolution(gains, x[3] * w0, status, rs, int(stats.get("iter_count", -1)))


@functools.lru_cache(maxsize=64)
def scenario_nlp(n: int, *, max_iter: int = 300, tol: float = 1e-10) -> ScenarioNLP:
    """The process-wide :class:`ScenarioNLP` for this scenario count and options.

    Parameters
    ----------
    n : int
        Number of scenarios.
    max_iter : int, optional
        IPOPT iteration limit.
    tol : float, optional
        IPOPT tolerance.

    Returns
    -------
    ScenarioNLP
        A cached solver.
    """
    return ScenarioNLP(n, max_iter=max_iter, tol=tol)
