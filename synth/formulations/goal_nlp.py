"""CasADi NLP for design goals: decay rate or gain tolerance, with damping and |s| constraints,
robust over stiffness nodes and gain-box scenarios.

Variables, scaled as in :mod:`synth.formulations.robust_nlp` (``w0 = w(K_min)``)::

    y1 = k f1 / w0^2,  y3 = k f2 / w0,  yk = k K_min J1 / (J w0^2),  alpha = a / w0,  t

where ``t`` is the relative gain tolerance, plus four factor variables per scenario. A scenario
is a stiffness ``K_j = K_min + tau_j (K_max - K_min)`` and a point ``e`` of the unit cube that
puts the gains at ``f1 (1 + e1 t), f2 (1 + e2 t), k (1 + e3 t)`` (the 8 corners ``e = +-1``
first; worst interior points are added by the exchange loop). At each scenario the shifted
polynomial ``Q(z) = P(z - a)`` (scaled by ``w0``) is a product of two quadratics
``(z^2 + b z + e)`` with ``b, e >= 0`` (:func:`~synth.formulations.robust_nlp.factor_residuals`).
The factors of ``P`` itself are ``s^2 + B s + C`` with ``B = 2 alpha + b`` and
``C = alpha^2 + alpha b + e``, and the goals act on them:

- damping ``zeta``: ``B^2 - 4 zeta^2 C >= 0`` (a complex pair has ratio ``B / (2 sqrt(C))``;
  a pair of real roots meets it for every ``zeta < 1``);
- frequency ``Omega = omega / w0``: ``C <= Omega^2`` and ``Omega B <= Omega^2 + C`` (scaled
  Schur-Cohn conditions of the quadratic for the disk of radius ``Omega``).

Objective ``"decay"``: maximise ``alpha`` with ``t`` fixed. Objective ``"tolerance"``: maximise
``t`` with ``alpha`` fixed at the required decay rate.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from synth.formulations.robust_nlp import (
    NLPScaling,
    factor_residuals,
    ipopt_options,
    quadratic_factors,
    range_bounds,
    range_constraints,
    variable_bounds,
)
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import (
    closed_loop_coefficients,
    plant_coefficients,
    shift_coefficients,
)
from synth.status import SolverStatus, from_ipopt

__all__ = ["GoalNLP", "GoalNLPSolution", "Scenario", "corner_scenarios", "goal_nlp"]

_N_VAR = 5  # y1, y3, yk, alpha, t
_N_PAR = 9  # Mgl, J, J1, K_min, K_max, zeta^2, 1/Omega, w_alpha, w_t
_N_SC = 5  # per scenario: tau, e1, e2, e3, Mgl


@dataclass(frozen=True, slots=True)
class Scenario:
    """A stiffness node and a point of the gain box.

    Parameters
    ----------
    tau : float
        Node position in [0, 1]: ``K = K_min + tau (K_max - K_min)``.
    e : tuple of float
        ``(e1, e2, e3)`` in [-1, 1]^3: gains ``f1 (1 + e1 t), f2 (1 + e2 t), k (1 + e3 t)``.
    mgl : float or None, optional
        Gravity stiffness M g l of the scenario, N m/rad (an ``[uncertainty]`` box in M, g,
        l); None: the robot's.
    """

    tau: float
    e: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mgl: float | None = None


def corner_scenarios(taus: tuple[float, ...], box: bool,
                     mgls: tuple[float | None, ...] = (None,)) -> tuple[Scenario, ...]:
    """Scenarios at each node: the 8 box corners (``box``) or the nominal gains, at each Mgl.

    Parameters
    ----------
    taus : tuple of float
        Node positions in [0, 1].
    box : bool
        Whether the gain box is active.
    mgls : tuple, optional
        Gravity stiffnesses, N m/rad (None: the robot's).

    Returns
    -------
    tuple of Scenario
        The scenarios.
    """
    corners = [(s1, s2, s3) for s1 in (-1.0, 1.0) for s2 in (-1.0, 1.0) for s3 in (-1.0, 1.0)]
    es = corners if box else [(0.0, 0.0, 0.0)]
    return tuple(Scenario(t, e, m) for m in mgls for t in taus for e in es)


@dataclass(frozen=True, slots=True)
class GoalNLPSolution:
    """One IPOPT solve of :class:`GoalNLP`.

    Parameters
    ----------
    gains : Gains
        Nominal gains at the final iterate.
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
    """

    gains: Gains
    decay_rate: float
    tolerance: float
    status: SolverStatus
    return_status: str
    iterations: int


class GoalNLP:
    """The goal NLP with ``n`` scenarios, built once, solved often.

    Parameters
    ----------
    n_scenarios : int
        Number of scenarios.
    max_iter : int, optional
        IPOPT iteration limit (default 500).
    tol : float, optional
        IPOPT tolerance (default 1e-10).
    """

    def __init__(self, n_scenarios: int, *, max_iter: int = 500, tol: float = 1e-10) -> None:
        import casadi as ca

        n = int(n_scenarios)
        self.n = n
        x = ca.SX.sym("x", _N_VAR + 4 * n)
        p = ca.SX.sym("p", _N_PAR + _N_SC * n)
        y1, y3, yk, alpha, t = (x[i] for i in range(_N_VAR))
        Mgl, J, J1, K_lo, K_hi, zeta2, inv_omega, w_alpha, w_t = (p[i] for i in range(_N_PAR))
        w0sq = -plant_coefficients(Mgl, J, J1, K_lo)[1]  # the foot mode w(K_min)^2
        w0 = ca.sqrt(w0sq)
        kf1, kf2 = y1 * w0sq, y3 * w0
        k = yk * w0sq * J / (K_lo * J1)
        a = alpha * w0
        scale = (w0, w0sq, w0sq * w0, w0sq * w0sq)
        eq, ineq = [], []
        for j in range(n):
            tau, e1, e2, e3, mgl_j = (p[_N_PAR + _N_SC * j + i] for i in range(_N_SC))
            K = K_lo + tau * (K_hi - K_lo)
            m1, m2, m3 = 1 + e1 * t, 1 + e2 * t, 1 + e3 * t
            c = closed_loop_coefficients(mgl_j, J, J1, kf1 * m1 * m3, kf2 * m2 * m3, k * m3, K)
            q = [qi / si for qi, si in zip(shift_coefficients(*c, a), scale, strict=True)]
            fac = [x[_N_VAR + 4 * j + i] for i in range(4)]
            eq += factor_residuals(q, fac)
            for b, e in ((fac[0], fac[1]), (fac[2], fac[3])):
                B = 2 * alpha + b
                C = alpha * alpha + alpha * b + e
                ineq += [B * B - 4 * zeta2 * C,            # >= 0
                         C * inv_omega * inv_omega,         # <= 1
                         (B - C * inv_omega) * inv_omega]   # <= 1
        c0_lo = closed_loop_coefficients(Mgl, J, J1, kf1, kf2, k, K_lo)[3] / (w0sq * w0sq)
        g = [*eq, *ineq, c0_lo, *range_constraints(kf1, kf2, k, Mgl)]
        self.n_eq, self.n_ineq = len(eq), len(ineq)
        nlp = {"x": x, "p": p, "f": -(w_alpha * alpha + w_t * t), "g": ca.vertcat(*g)}
        self._solver = ca.nlpsol(f"goal_nlp_{n}", "ipopt", nlp, ipopt_options(max_iter, tol))

    def start(self, robot: Robot, interval: StiffnessInterval, scenarios: tuple[Scenario, ...],
              gains: Gains, a: float, t: float) -> list[float]:
        """Starting variables for ``gains``, decay rate ``a`` and tolerance ``t``.

        Parameters
        ----------
        robot : Robot
            Robot parameters.
        interval : StiffnessInterval
            Stiffness interval.
        scenarios : tuple of Scenario
            The scenarios (``n_scenarios`` of them).
        gains : Gains
            Starting gains.
        a : float
            Starting decay rate, 1/s.
        t : float
            Starting gain tolerance.

        Returns
        -------
        list of float
            The variable vector.
        """
        sc = NLPScaling.for_robot(robot, interval)
        w0, ks = sc.w0, sc.k_scale
        x = [gains.k * gains.f1 / w0**2, gains.k * gains.f2 / w0, gains.k / ks, a / w0, t]
        for sc in scenarios:
            K = interval.K_min + sc.tau * (interval.K_max - interval.K_min)
            m1, m2, m3 = (1 + ei * t for ei in sc.e)
            k = gains.k * m3
            mgl = robot.Mgl if sc.mgl is None else sc.mgl
            c = closed_loop_coefficients(mgl, robot.J, robot.J1, k * gains.f1 * m1,
                                         k * gains.f2 * m2, k, K)
            q = shift_coefficients(*c, a)
            x += quadratic_factors(tuple(qi / w0 ** (i + 1) for i, qi in enumerate(q)))
        return x

    def solve(
        self,
        robot: Robot,
        interval: StiffnessInterval,
        scenarios: tuple[Scenario, ...],
        x0: list[float],
        *,
        objective: str,
        decay: float | None,
        tolerance: float,
        min_damping: float | None,
        max_frequency: float | None,
        f1_range: tuple[float, float] = (-math.inf, math.inf),
        f2_range: tuple[float, float] = (0.0, math.inf),
        k_range: tuple[float, float] = (0.0, math.inf),
    ) -> GoalNLPSolution:
        """Solve from ``x0``.

        Parameters
        ----------
        robot : Robot
            Robot parameters.
        interval : StiffnessInterval
            Stiffness interval.
        scenarios : tuple of Scenario
            The scenarios.
        x0 : list of float
            Starting variables (see :meth:`start`).
        objective : str
            ``"decay"`` (maximise the decay rate at gain tolerance ``tolerance``) or
            ``"tolerance"`` (maximise t at decay rate ``decay``).
        decay : float or None
            The fixed decay rate for ``"tolerance"``, 1/s.
        tolerance : float
            The fixed gain tolerance for ``"decay"``.
        min_damping : float or None
            Damping ratio every root must reach.
        max_frequency : float or None
            Largest |s| allowed, rad/s.
        f1_range, f2_range, k_range : tuple of float, optional
            Gain ranges.

        Returns
        -------
        GoalNLPSolution
            Gains, the solver's decay rate and tolerance, status.
        """
        sc = NLPScaling.for_robot(robot, interval)
        w0, ks = sc.w0, sc.k_scale
        Mgl = robot.Mgl
        lbx, ubx = variable_bounds(4 * self.n, k_range, ks)
        if objective == "decay":
            t_lo = t_hi = float(tolerance)
            w_alpha, w_t = 1.0, 0.0
        else:
            alpha = float(decay) / w0
            lbx[3] = ubx[3] = alpha
            t_lo, t_hi = 0.0, 0.5
            w_alpha, w_t = 0.0, 1.0
        lbx.insert(4, t_lo)
        ubx.insert(4, t_hi)
        lo, hi = range_bounds(f1_range, f2_range, Mgl)
        inf = math.inf
        lbg = [0.0] * self.n_eq + [0.0, -inf, -inf] * (self.n_ineq // 3) + [0.0, *lo]
        ubg = [0.0] * self.n_eq + [inf, 1.0, 1.0] * (self.n_ineq // 3) + [inf, *hi]
        zeta2 = 0.0 if min_damping is None else float(min_damping) ** 2
        inv_omega = 0.0 if max_frequency is None else w0 / float(max_frequency)
        p = [Mgl, robot.J, robot.J1, interval.K_min, interval.K_max, zeta2, inv_omega,
             w_alpha, w_t]
        for sc in scenarios:
            p += [sc.tau, *sc.e, Mgl if sc.mgl is None else sc.mgl]
        x0 = list(x0)
        x0[4] = min(max(x0[4], t_lo), t_hi)
        if objective != "decay":
            x0[3] = lbx[3]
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
        return GoalNLPSolution(gains=gains, decay_rate=x[3] * w0, tolerance=x[4], status=status,
                               return_status=return_status,
                               iterations=int(stats.get("iter_count", -1)))


@functools.lru_cache(maxsize=64)
def goal_nlp(n_scenarios: int, *, max_iter: int = 500, tol: float = 1e-10) -> GoalNLP:
    """The process-wide :class:`GoalNLP` for this scenario count and options.

    Parameters
    ----------
    n_scenarios : int
        Number of scenarios.
    max_iter : int, optional
        IPOPT iteration limit.
    tol : float, optional
        IPOPT tolerance.

    Returns
    -------
    GoalNLP
        A cached solver.
    """
    return GoalNLP(n_scenarios, max_iter=max_iter, tol=tol)
