"""CasADi NLP for design goals: decay rate or gain tolerance, with damping and |s| constraints,
robust over stiffness nodes and gain-box scenarios, for a loop of any order.

Variables, scaled as in :mod:`synth.formulations.robust_nlp` (``w0 = w(K_min)``)::

    y1 = k f1 / w0^2,  y3 = k f2 / w0,  yk = k K_min J1 / (J w0^2),  alpha = a / w0,  t

where ``t`` is the relative gain tolerance, plus ``n`` factor variables per scenario (n the
loop's order). A scenario is a stiffness ``K_j = K_min + tau_j (K_max - K_min)``, a point ``e``
of the unit cube that puts the gains at ``f1 (1 + e1 t), f2 (1 + e2 t), k (1 + e3 t)`` (the 8
corners ``e = +-1`` first; worst interior points are added by the exchange loop), a gravity
stiffness Mgl (an ``[uncertainty]`` box in M, g, l) and, for a loop with lags, the lag time
constants. At each scenario the shifted polynomial ``Q(z) = P(z - a)`` (monic, scaled by
``w0``) is a product of ``floor(n/2)`` quadratics ``(z^2 + b z + e)`` times ``(z + c)`` for odd
n, all coefficients nonnegative (:func:`~synth.formulations.robust_nlp.factor_residuals`). The
factors of ``P`` itself are ``s^2 + B s + C`` with ``B = 2 alpha + b`` and
``C = alpha^2 + alpha b + e`` (and ``s + alpha + c``), and the goals act on them:

- damping ``zeta``: ``B^2 - 4 zeta^2 C >= 0`` (a complex pair has ratio ``B / (2 sqrt(C))``;
  a pair of real roots, and a real root, meet it for every ``zeta < 1``);
- frequency ``Omega = omega / w0``: ``C <= Omega^2`` and ``Omega B <= Omega^2 + C`` (scaled
  Schur-Cohn conditions of the quadratic for the disk of radius ``Omega``), and
  ``alpha + c <= Omega`` for a real root.

Objective ``"decay"``: maximise ``alpha`` with ``t`` fixed. Objective ``"tolerance"``: maximise
``t`` with ``alpha`` fixed at the required decay rate. Objectives ``"damping"`` and
``"frequency"`` (the best achievable value of a goal that cannot be met, the others held)
maximise ``zeta`` or minimise ``Omega``, both then variables, with ``alpha`` at least a given
floor.

The gain variables may be boxed around a reference design (``gain_box`` of :meth:`GoalNLP.solve`:
a factor of 1000 each way by default in :mod:`synth.synthesis.goals`), which keeps the solver
away from the edges of the gain space where ``k -> 0`` and ``f1 -> inf`` leave the foot mode
undamped (issue 16: a search that ran to ``(1.4e11, 561, 6.2e-12)``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.formulations.robust_nlp import (
    NLPScaling,
    factor_count,
    factor_residuals,
    ipopt_options,
    polynomial_factors,
    range_bounds,
    range_constraints,
    scaled_shifted,
    variable_bounds,
)
from synth.model.loop import LoopModel
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients, plant_coefficients
from synth.status import SolverStatus, from_ipopt

__all__ = ["OBJECTIVES", "GoalNLP", "GoalNLPSolution", "Scenario", "corner_scenarios",
           "goal_nlp"]

OBJECTIVES = ("decay", "tolerance", "damping", "frequency")
"""What :meth:`GoalNLP.solve` can optimise."""

_N_VAR = 7  # y1, y3, yk, alpha, t, zeta, omega_inv
_N_PAR = 8  # Mgl, J, J1, K_min, K_max, w_alpha, w_t, w_zeta
_SCALE_SPAN = 10.0
_N_SC = 6  # per scenario: tau, e1, e2, e3, Mgl, factor scale (then the lag values)


@dataclass(frozen=True, slots=True)
class Scenario:
    """A stiffness node, a point of the gain box, a gravity stiffness and lag values.

    Parameters
    ----------
    tau : float
        Node position in [0, 1]: ``K = K_min + tau (K_max - K_min)``.
    e : tuple of float
        ``(e1, e2, e3)`` in [-1, 1]^3: gains ``f1 (1 + e1 t), f2 (1 + e2 t), k (1 + e3 t)``.
    mgl : float or None, optional
        Gravity stiffness M g l of the scenario, N m/rad (an ``[uncertainty]`` box in M, g,
        l); None: the robot's.
    lags : tuple of (str, float), optional
        Lag time constants of the scenario (``("ta", 0.02)``, ...), s; empty: the loop's own.
    """

    tau: float
    e: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mgl: float | None = None
    lags: tuple[tuple[str, float], ...] = ()


def corner_scenarios(taus: tuple[float, ...], box: bool,
                     mgls: tuple[float | None, ...] = (None,),
                     lags: tuple[tuple[tuple[str, float], ...], ...] = ((),)
                     ) -> tuple[Scenario, ...]:
    """Scenarios at each node: the 8 box corners (``box``) or the nominal gains, at each Mgl
    and each lag corner.

    Parameters
    ----------
    taus : tuple of float
        Node positions in [0, 1].
    box : bool
        Whether the gain box is active.
    mgls : tuple, optional
        Gravity stiffnesses, N m/rad (None: the robot's).
    lags : tuple, optional
        Lag values of each lag corner (``((),)``: the loop's own).

    Returns
    -------
    tuple of Scenario
        The scenarios.
    """
    corners = [(s1, s2, s3) for s1 in (-1.0, 1.0) for s2 in (-1.0, 1.0) for s3 in (-1.0, 1.0)]
    es = corners if box else [(0.0, 0.0, 0.0)]
    return tuple(Scenario(t, e, m, lg) for lg in lags for m in mgls for t in taus for e in es)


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
    damping : float, optional
        The solver's damping level (objective "damping"), else NaN.
    frequency : float, optional
        The solver's |s| level, rad/s (objective "frequency"), else NaN.
    """

    gains: Gains
    decay_rate: float
    tolerance: float
    status: SolverStatus
    return_status: str
    iterations: int
    damping: float = math.nan
    frequency: float = math.nan


class GoalNLP:
    """The goal NLP with ``n`` scenarios, built once, solved often.

    Parameters
    ----------
    n_scenarios : int
        Number of scenarios.
    model : LoopModel, optional
        The loop's structure (default: the paper's quartic).
    max_iter : int, optional
        IPOPT iteration limit (default 500).
    tol : float, optional
        IPOPT tolerance (default 1e-10).
    """

    def __init__(self, n_scenarios: int, *, model: LoopModel | None = None,
                 max_iter: int = 500, tol: float = 1e-10) -> None:
        import casadi as ca

        n = int(n_scenarios)
        self.n = n
        self.model = None if model is None or model.quartic else model
        self.order = 4 if self.model is None else self.model.order
        self.lag_names = () if self.model is None else tuple(
            c for c in self.model.coordinates if c not in ("K", "Mgl", "J1", "J2"))
        nf = self.order
        nsc = _N_SC + len(self.lag_names)
        self._nf, self._nsc = nf, nsc
        quads, lin = factor_count(nf)
        x = ca.SX.sym("x", _N_VAR + nf * n)
        p = ca.SX.sym("p", _N_PAR + nsc * n)
        y1, y3, yk, alpha, t, zeta, inv_omega = (x[i] for i in range(_N_VAR))
        Mgl, J, J1, K_lo, K_hi, w_alpha, w_t, w_zeta = (p[i] for i in range(_N_PAR))
        w0sq = -plant_coefficients(Mgl, J, J1, K_lo)[1]  # the foot mode w(K_min)^2
        w0 = ca.sqrt(w0sq)
        kf1, kf2 = y1 * w0sq, y3 * w0
        k = yk * w0sq * J / (K_lo * J1)
        a = alpha * w0
        eq, ineq, ineq_lo, ineq_hi = [], [], [], []
        inf = math.inf
        for j in range(n):
            base = _N_PAR + nsc * j
            tau, e1, e2, e3, mgl_j, sf = (p[base + i] for i in range(_N_SC))
            K = K_lo + tau * (K_hi - K_lo)
            m1, m2, m3 = 1 + e1 * t, 1 + e2 * t, 1 + e3 * t
            if self.model is None:
                xs = {"K": K, "Mgl": mgl_j, "J1": J1, "J": J}
            else:
                xs = {"K": K, "Mgl": mgl_j, "J1": J1, "J2": J - J1}
                xs.update({name: p[base + _N_SC + i] for i, name in enumerate(self.lag_names)})
            q, _ = scaled_shifted(self.model, xs, kf1 * m1 * m3, kf2 * m2 * m3, k * m3, a, w0)
            # factor variables scaled by the scenario's own frequency (z^2 + sf b' z + sf^2 e')
            raw = [x[_N_VAR + nf * j + i] for i in range(nf)]
            fac = [raw[i] * (sf if i % 2 == 0 or i == 2 * quads else sf * sf)
                   for i in range(nf)]
            eq += factor_residuals(q, fac)
            for i in range(quads):
                b, e = fac[2 * i], fac[2 * i + 1]
                B = 2 * alpha + b
                C = alpha * alpha + alpha * b + e
                ineq += [B * B - 4 * zeta * zeta * C,       # >= 0
                         C * inv_omega * inv_omega,         # <= 1
                         (B - C * inv_omega) * inv_omega]   # <= 1
                ineq_lo += [0.0, -inf, -inf]
                ineq_hi += [inf, 1.0, 1.0]
            if lin:  # the real root -(alpha + c) w0: within the disk
                ineq.append((alpha + fac[2 * quads]) * inv_omega)
                ineq_lo.append(-inf)
                ineq_hi.append(1.0)
        c0_lo = closed_loop_coefficients(Mgl, J, J1, kf1, kf2, k, K_lo)[3] / (w0sq * w0sq)
        g = [*eq, *ineq, c0_lo, *range_constraints(kf1, kf2, k, Mgl)]
        self.n_eq, self.n_ineq = len(eq), len(ineq)
        self._ineq_lo, self._ineq_hi = ineq_lo, ineq_hi
        f = -(w_alpha * alpha + w_t * t + w_zeta * zeta) + (1 - w_alpha - w_t - w_zeta) * (
            -inv_omega)
        nlp = {"x": x, "p": p, "f": f, "g": ca.vertcat(*g)}
        name = f"goal_nlp_{n}" if self.model is None else f"goal_nlp_{self.model.name}_{n}"
        self._solver = ca.nlpsol(name.replace("+", "_").replace("-", "_"), "ipopt", nlp,
                                 ipopt_options(max_iter, tol))

    def _scenario_values(self, robot: Robot, interval: StiffnessInterval,
                         sc: Scenario) -> list[float]:
        lags = dict(sc.lags)
        out = [sc.tau, *sc.e, robot.Mgl if sc.mgl is None else sc.mgl,
               self.factor_scale(robot, interval, sc)]
        for name in self.lag_names:
            if name not in lags:
                raise ValueError(f"scenario {sc!r} gives no value for the lag {name!r}.")
            out.append(float(lags[name]))
        return out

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
        sc0 = NLPScaling.for_robot(robot, interval)
        w0, ks = sc0.w0, sc0.k_scale
        x = [gains.k * gains.f1 / w0**2, gains.k * gains.f2 / w0, gains.k / ks, a / w0, t,
             0.0, 0.0]
        for sc in scenarios:
            K = interval.K_min + sc.tau * (interval.K_max - interval.K_min)
            m1, m2, m3 = (1 + ei * t for ei in sc.e)
            k = gains.k * m3
            mgl = robot.Mgl if sc.mgl is None else sc.mgl
            if self.model is None:
                xs = {"K": K, "Mgl": mgl, "J1": robot.J1, "J": robot.J}
            else:
                xs = {"K": K, "Mgl": mgl, "J1": robot.J1, "J2": robot.J2, **dict(sc.lags)}
            q, _ = scaled_shifted(self.model, xs, k * gains.f1 * m1, k * gains.f2 * m2, k, a,
                                  w0)
            fac = polynomial_factors(tuple(float(v) for v in q))
            sf = self.factor_scale(robot, interval, sc)
            quads, _ = factor_count(self.order)
            x += [v / (sf if i % 2 == 0 or i == 2 * quads else sf * sf)
                  for i, v in enumerate(fac)]
        return x

    def factor_scale(self, robot: Robot, interval: StiffnessInterval, sc: Scenario) -> float:
        """Scale of a scenario's factor variables: its foot-mode frequency over ``w(K_min)``
        when the interval spans more than a decade of it (1 otherwise, as before).

        Parameters
        ----------
        robot : Robot
            Robot parameters.
        interval : StiffnessInterval
            Stiffness interval.
        sc : Scenario
            The scenario.

        Returns
        -------
        float
            The scale (at least 1).
        """
        w_lo = robot.foot_mode(interval.K_min)
        if robot.foot_mode(interval.K_max) <= _SCALE_SPAN * w_lo:
            return 1.0
        K = interval.K_min + sc.tau * (interval.K_max - interval.K_min)
        return max(1.0, math.sqrt(max(K - robot.Mgl, 0.0) / robot.J) / w_lo)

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
        gain_box: tuple[Gains, float] | None = None,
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
            ``"decay"`` (maximise the decay rate at gain tolerance ``tolerance``),
            ``"tolerance"`` (maximise t at decay rate ``decay``), ``"damping"`` (maximise the
            damping level, decay at least ``decay``, tolerance ``tolerance``) or
            ``"frequency"`` (minimise the |s| level, likewise).
        decay : float or None
            The fixed decay rate for ``"tolerance"``, the floor for ``"damping"`` and
            ``"frequency"``, 1/s.
        tolerance : float
            The fixed gain tolerance for ``"decay"``, ``"damping"`` and ``"frequency"``.
        min_damping : float or None
            Damping ratio every root must reach (ignored by ``"damping"``).
        max_frequency : float or None
            Largest |s| allowed, rad/s (ignored by ``"frequency"``).
        f1_range, f2_range, k_range : tuple of float, optional
            Gain ranges.
        gain_box : tuple of (Gains, float), optional
            A reference design and a factor F: each gain product ``k f1``, ``k f2`` and ``k``
            stays within a factor F of the reference's.

        Returns
        -------
        GoalNLPSolution
            Gains, the solver's decay rate, tolerance and levels, status.
        """
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}.")
        sc0 = NLPScaling.for_robot(robot, interval)
        w0, ks = sc0.w0, sc0.k_scale
        Mgl = robot.Mgl
        lbx, ubx = variable_bounds(self._nf * self.n, k_range, ks)
        if gain_box is not None:
            ref, factor = gain_box
            y_ref = (ref.k * ref.f1 / w0**2, ref.k * ref.f2 / w0, ref.k / ks)
            for i, y in enumerate(y_ref):
                if y > 0 and math.isfinite(y):
                    lbx[i] = max(lbx[i], y / factor)
                    ubx[i] = min(ubx[i], y * factor)
        zeta_fixed = 0.0 if min_damping is None else float(min_damping)
        inv_omega_fixed = 0.0 if max_frequency is None else w0 / float(max_frequency)
        w_alpha = w_t = w_zeta = 0.0
        if objective == "decay":
            t_lo = t_hi = float(tolerance)
            w_alpha = 1.0
        elif objective == "tolerance":
            lbx[3] = ubx[3] = float(decay) / w0
            t_lo, t_hi = 0.0, 0.5
            w_t = 1.0
        else:
            t_lo = t_hi = float(tolerance)
            lbx[3] = -math.inf if decay is None else float(decay) / w0
        zeta_lo = zeta_hi = zeta_fixed
        om_lo = om_hi = inv_omega_fixed
        if objective == "damping":
            zeta_lo, zeta_hi = 0.0, 0.999
            w_zeta = 1.0
        if objective == "frequency":
            # minimise Omega = 1/inv_omega: maximise inv_omega (the weight left over)
            om_lo, om_hi = 1e-6, 1e6
        lbx[4:4] = [t_lo, zeta_lo, om_lo]
        ubx[4:4] = [t_hi, zeta_hi, om_hi]
        lo, hi = range_bounds(f1_range, f2_range, Mgl)
        lbg = [0.0] * self.n_eq + self._ineq_lo + [0.0, *lo]
        ubg = [0.0] * self.n_eq + self._ineq_hi + [math.inf, *hi]
        p = [Mgl, robot.J, robot.J1, interval.K_min, interval.K_max, w_alpha, w_t, w_zeta]
        for sc in scenarios:
            p += self._scenario_values(robot, interval, sc)
        x0 = list(x0)
        x0[4] = min(max(x0[4], t_lo), t_hi)
        if objective == "tolerance":
            x0[3] = lbx[3]
        elif objective in ("damping", "frequency") and math.isfinite(lbx[3]):
            x0[3] = max(x0[3], lbx[3])
        x0[5] = min(max(zeta_fixed if objective != "damping" else 0.5 * zeta_hi, zeta_lo),
                    zeta_hi)
        x0[6] = min(max(inv_omega_fixed if objective != "frequency" else 1.0, om_lo), om_hi)
        for i in range(3):
            x0[i] = min(max(x0[i], lbx[i]), ubx[i])
        sol = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self._solver.stats()
        x = tuple(float(v) for v in np.asarray(sol["x"]).ravel())
        k = x[2] * ks
        return_status = str(stats.get("return_status", "unknown"))
        status = from_ipopt(return_status)
        if not all(math.isfinite(v) for v in x) or k <= 0.0 or x[0] <= 0.0:
            status = SolverStatus.FAILED
            gains = Gains(f1=math.nan, f2=math.nan, k=math.nan)
        else:
            gains = Gains(f1=x[0] * w0**2 / k, f2=x[1] * w0 / k, k=k)
        freq = w0 / x[6] if x[6] > 0 else math.inf
        return GoalNLPSolution(gains=gains, decay_rate=x[3] * w0, tolerance=x[4], status=status,
                               return_status=return_status,
                               iterations=int(stats.get("iter_count", -1)),
                               damping=x[5] if objective == "damping" else math.nan,
                               frequency=freq if objective == "frequency" else math.nan)


@functools.lru_cache(maxsize=64)
def goal_nlp(n_scenarios: int, *, model: Any = None, max_iter: int = 500,
             tol: float = 1e-10) -> GoalNLP:
    """The process-wide :class:`GoalNLP` for this scenario count, model and options.

    Parameters
    ----------
    n_scenarios : int
        Number of scenarios.
    model : LoopModel, optional
        The loop's structure (default: the paper's quartic).
    max_iter : int, optional
        IPOPT iteration limit.
    tol : float, optional
        IPOPT tolerance.

    Returns
    -------
    GoalNLP
        A cached solver.
    """
    if model is not None and model.quartic:
        model = None
    return GoalNLP(n_scenarios, model=model, max_iter=max_iter, tol=tol)
