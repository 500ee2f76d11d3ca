"""CasADi NLP: maximise the closed-loop decay rate robustly over a finite set of scenarios.

A *scenario* is one point ``(K, Mgl, J1, J2)`` of the plant's parameters. A stiffness node of
the K-interval problem is a scenario with the problem's fixed robot; a point of an
``[uncertainty]`` box is a scenario with another robot. One formulation serves both.

Decision variables (nondimensional, of order one at the optimum)::

    y1 = k f1 / w0^2,  y3 = k f2 / w0,  yk = k / k_s,  alpha = a / w0

with a reference frequency ``w0`` (the foot-mode bound ``w(K_min)`` of the problem), a gain scale
``k_s = w0^2 J / (K_min J1)`` and a stiffness scale ``Mgl_ref`` for the f1 and f2 ranges (an
:class:`NLPScaling`), plus four factor variables per scenario. In these variables the
closed-loop coefficients (Eq. 31, :func:`synth.model.polynomials.closed_loop_coefficients`) are
affine and the shifted coefficients of ``Q(s) = P(s - a)`` are polynomial.

At each scenario ``j`` the shifted polynomial is written as a product of two quadratics with
nonnegative coefficients::

    Q_j(w0 z) / w0^4 = (z^2 + b1 z + e1)(z^2 + b2 z + e2),   b1, e1, b2, e2 >= 0

which describes exactly the closure of the Hurwitz quartics. Unlike the Lienard-Chipart
inequalities, it stays regular where roots meet at the optimum (a double root is
``b1 = e1 = 0``, a pair on the shifted axis is ``b1 = 0``). Between scenarios nothing is
assumed: the synthesis algorithms (:mod:`synth.synthesis`) certify the result and add the worst
point as a scenario when the certificate falls short (an exchange loop).

Further constraints: ``c0 >= 0`` at every scenario (Eq. 20: ``f1 > Mgl K / (K - Mgl)``),
``k > 0``, ``f2 > 0`` and optional ranges on f1, f2 and k. The objective is ``-alpha``. Scenario
data, scales and bounds are solver inputs, so one solver per scenario count serves every problem
and is built once per process.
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
    "DecayNLP",
    "NLPScaling",
    "NLPSolution",
    "decay_nlp",
    "factor_residuals",
    "ipopt_options",
    "quadratic_factors",
    "range_bounds",
    "range_constraints",
    "variable_bounds",
]

_N_GAIN = 4  # y1, y3, yk, alpha
_N_REF = 3  # w0, k_s, Mgl_ref
_N_SCEN = 4  # K, Mgl, J1, J


@dataclass(frozen=True, slots=True)
class NLPScaling:
    """Reference scales of the NLP variables.

    Parameters
    ----------
    w0 : float
        Reference frequency, 1/s: ``a = alpha w0``, ``k f1 = y1 w0^2``, ``k f2 = y3 w0``.
    k_scale : float
        Gain scale, rad/(N m s^2): ``k = yk k_scale``.
    Mgl_ref : float
        Scale of the f1 and f2 range constraints, N m/rad.
    """

    w0: float
    k_scale: float
    Mgl_ref: float

    def __post_init__(self) -> None:
        for name in ("w0", "k_scale", "Mgl_ref"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"NLPScaling.{name} must be a positive finite number, got {v!r}.")

    @classmethod
    def for_robot(cls, robot: Robot, interval: StiffnessInterval) -> NLPScaling:
        """Scales for one robot on a stiffness interval.

        Parameters
        ----------
        robot : Robot
            Robot parameters.
        interval : StiffnessInterval
            Stiffness interval; ``K_min`` must exceed Mgl.

        Returns
        -------
        NLPScaling
            ``w0 = w(K_min)``, ``k_scale = w0^2 J / (K_min J1)``, ``Mgl_ref = Mgl``.
        """
        w0 = robot.foot_mode(interval.K_min)
        return cls(w0, w0 * w0 * robot.J / (interval.K_min * robot.J1), robot.Mgl)


@dataclass(frozen=True, slots=True)
class NLPSolution:
    """One IPOPT solve, mapped back to physical units.

    Parameters
    ----------
    gains : Gains or None
        Gains at the solver's final iterate; None when the iterate is not finite or has
        ``k <= 0`` (then ``status`` is FAILED).
    decay_rate : float
        The solver's value of the decay rate ``a``, 1/s. Not a certificate.
    status : SolverStatus
        Outcome class of IPOPT's return status.
    return_status : str
        IPOPT's own return string.
    iterations : int
        IPOPT iterations.
    """

    gains: Gains | None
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


def ipopt_options(max_iter: int, tol: float, *, warm: bool = False) -> dict[str, Any]:
    """IPOPT options shared by the NLPs: silent, strict bounds, acceptable level 1e-8.

    Parameters
    ----------
    max_iter : int
        Iteration limit.
    tol : float
        Tolerance.
    warm : bool, optional
        For a re-solve from a nearly optimal point (an exchange round): start the barrier
        parameter at 1e-5 instead of IPOPT's 0.1, so the solver does not first wander away
        from the start (measured: 3-5x fewer iterations on such re-solves).

    Returns
    -------
    dict
        Options for ``casadi.nlpsol``.
    """
    extra = {"ipopt.mu_init": 1e-5} if warm else {}
    return {**extra,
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


class DecayNLP:
    """The decay-rate NLP with ``n`` scenarios, built once, solved often.

    Parameters
    ----------
    n : int
        Number of scenarios (1 for a nominal design).
    max_iter : int, optional
        IPOPT iteration limit (default 300).
    tol : float, optional
        IPOPT tolerance (default 1e-10).
    warm : bool, optional
        Options for re-solves from a nearly optimal point (see :func:`ipopt_options`).
    """

    def __init__(self, n: int, *, max_iter: int = 300, tol: float = 1e-10,
                 warm: bool = False) -> None:
        import casadi as ca

        self.n = int(n)
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        x = ca.SX.sym("x", _N_GAIN + 4 * self.n)
        p = ca.SX.sym("p", _N_REF + _N_SCEN * self.n)
        y1, y3, yk, alpha = (x[i] for i in range(_N_GAIN))
        w0, ks, Mref = p[0], p[1], p[2]
        kf1, kf2, k = y1 * w0 * w0, y3 * w0, yk * ks
        a = alpha * w0
        g = []
        c0s = []
        for j in range(self.n):
            K, Mgl, J1, J = (p[_N_REF + _N_SCEN * j + i] for i in range(_N_SCEN))
            c = closed_loop_coefficients(Mgl, J, J1, kf1, kf2, k, K)
            q = [qi / w0 ** (i + 1) for i, qi in enumerate(shift_coefficients(*c, a))]
            g += factor_residuals(q, [x[_N_GAIN + 4 * j + i] for i in range(4)])
            c0s.append(c[3] / w0**4)
        g += [*c0s, *range_constraints(kf1, kf2, k, Mref)]
        self._solver = ca.nlpsol(f"decay_{self.n}", "ipopt",
                                 {"x": x, "p": p, "f": -alpha, "g": ca.vertcat(*g)},
                                 ipopt_options(self.max_iter, self.tol, warm=warm))

    def solve(
        self,
        points: np.ndarray,
        start: Gains,
        a0: float,
        *,
        scaling: NLPScaling,
        f1_range: tuple[float, float] = (-math.inf, math.inf),
        f2_range: tuple[float, float] = (0.0, math.inf),
        k_range: tuple[float, float] = (0.0, math.inf),
    ) -> NLPSolution:
        """Solve from ``start`` at the scenarios.

        Parameters
        ----------
        points : numpy.ndarray
            Shape (n, 4): K (N m/rad), Mgl (N m/rad), J1 and J2 (kg m^2) per scenario.
        start : Gains
            Starting gains.
        a0 : float
            Starting decay rate, 1/s; best a little below the certified rate of ``start``.
        scaling : NLPScaling
            Reference scales.
        f1_range : tuple of float, optional
            Allowed f1, N m/rad.
        f2_range : tuple of float, optional
            Allowed f2, N m s/rad (lower end raised to 0).
        k_range : tuple of float, optional
            Allowed k, rad/(N m s^2) (lower end raised to 0).

        Returns
        -------
        NLPSolution
            Gains, the solver's rate and its status.
        """
        pts = np.asarray(points, dtype=float).reshape(self.n, 4)
        if not (math.isfinite(a0) and np.all(np.isfinite(pts))):
            return NLPSolution(None, math.nan, SolverStatus.FAILED, "non-finite start", 0)
        w0, k_scale = scaling.w0, scaling.k_scale
        kf1, kf2, k = start.k * start.f1, start.k * start.f2, start.k
        x0 = [kf1 / w0**2, kf2 / w0, k / k_scale, a0 / w0]
        par = [w0, k_scale, scaling.Mgl_ref]
        for K, Mgl, J1, J2 in pts:
            J = J1 + J2
            par += [K, Mgl, J1, J]
            q = shift_coefficients(*closed_loop_coefficients(Mgl, J, J1, kf1, kf2, k, K), a0)
            x0 += quadratic_factors(tuple(qi / w0 ** (i + 1) for i, qi in enumerate(q)))
        lbx, ubx = variable_bounds(4 * self.n, k_range, k_scale)
        lo, hi = range_bounds(f1_range, f2_range, scaling.Mgl_ref)
        eq = [0.0] * (4 * self.n)
        lbg = [*eq, *([0.0] * self.n), *lo]
        ubg = [*eq, *([math.inf] * self.n), *hi]
        sol = self._solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self._solver.stats()
        x = [float(v) for v in np.asarray(sol["x"]).ravel()]
        rs = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", -1))
        kk = x[2] * k_scale
        f1, f2 = (x[0] * w0**2 / kk, x[1] * w0 / kk) if kk > 0.0 else (math.nan, math.nan)
        rate = x[3] * w0
        if not (kk > 0.0 and all(map(math.isfinite, (f1, f2, kk, rate)))):
            # A non-finite or non-positive iterate is the solver's failure, never the user's
            # input: no Gains are built from it.
            return NLPSolution(None, math.nan, SolverStatus.FAILED, rs, iterations)
        return NLPSolution(Gains(f1=f1, f2=f2, k=kk), rate, from_ipopt(rs), rs, iterations)


@functools.lru_cache(maxsize=128)
def decay_nlp(n: int, *, max_iter: int = 300, tol: float = 1e-10, warm: bool = False) -> DecayNLP:
    """The process-wide :class:`DecayNLP` for this scenario count and options.

    Parameters
    ----------
    n : int
        Number of scenarios.
    max_iter : int, optional
        IPOPT iteration limit.
    tol : float, optional
        IPOPT tolerance.
    warm : bool, optional
        Re-solve options (see :func:`ipopt_options`).

    Returns
    -------
    DecayNLP
        A cached solver; building costs tens of milliseconds, a solve a few.
    """
    return DecayNLP(n, max_iter=max_iter, tol=tol, warm=warm)
