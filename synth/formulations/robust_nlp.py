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

**Any order.** For a loop of order n (:class:`synth.model.loop.Loop`: actuator and sensor lags,
user loops) the coefficients come from the loop's own formulas
(``loop.model.numerators`` on CasADi symbols), a scenario is a point of the loop's coordinates
(``loop.model.coordinates``: ``K, Mgl, J1, J2`` and ``ta``, ``ts`` when present), and the
shifted polynomial, made monic and scaled by ``w0``, is a product of ``floor(n/2)`` quadratics
times ``(z + c)`` for odd n, all coefficients nonnegative: again exactly the closure of the
Hurwitz polynomials of degree n. The paper's quartic keeps its hand-written coefficients (the
fast path; identical numbers).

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

from synth.model.loop import CompliantSole, Loop, LoopModel
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients, shift_coefficients, taylor_shift
from synth.status import CONVERGED, SolverStatus, from_ipopt

__all__ = [
    "DECAY_SOLVER_OPTIONS",
    "ORDER_ACTIVE",
    "ORDER_MIN_MARGIN",
    "SYMMETRIC_SPLIT",
    "DecayNLP",
    "NLPScaling",
    "NLPSolution",
    "decay_nlp",
    "factor_count",
    "factor_product",
    "factor_residuals",
    "ipopt_options",
    "order_safe",
    "polynomial_factors",
    "quadratic_factors",
    "range_bounds",
    "range_constraints",
    "scaled_shifted",
    "split_symmetric",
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

    @classmethod
    def for_loop(cls, loop: Loop, interval: StiffnessInterval) -> NLPScaling:
        """Scales for a loop: those of its robot for compliant-sole loops (lags included),
        unit scales for a loop without a robot.

        Parameters
        ----------
        loop : Loop
            The loop.
        interval : StiffnessInterval
            Stiffness interval.

        Returns
        -------
        NLPScaling
            The scales.
        """
        if isinstance(loop.model, CompliantSole):
            return cls.for_robot(loop.robot, interval)
        return cls(1.0, 1.0, 1.0)


def factor_count(order: int) -> tuple[int, int]:
    """How a degree-``order`` polynomial is factored: ``(quadratics, linear factors)``.

    Parameters
    ----------
    order : int
        Degree n >= 1.

    Returns
    -------
    tuple of int
        ``(n // 2, n % 2)``.
    """
    return order // 2, order % 2


def factor_product(factors: list[Any], order: int) -> list[Any]:
    """Coefficients ``[q_1, ..., q_n]`` (leading 1 omitted) of
    ``prod_i (z^2 + b_i z + e_i) * (z + c)`` for ``factors = [b1, e1, b2, e2, ..., (c)]``.

    Parameters
    ----------
    factors : list
        ``2 (n // 2)`` quadratic coefficients, then ``c`` for odd n.
    order : int
        Degree n.

    Returns
    -------
    list
        ``n`` coefficients, highest power first after the leading 1.
    """
    quads, lin = factor_count(order)
    poly: list[Any] = [1.0]
    for i in range(quads):
        poly = _polymul(poly, [1.0, factors[2 * i], factors[2 * i + 1]])
    if lin:
        poly = _polymul(poly, [1.0, factors[2 * quads]])
    return poly[1:]


def _polymul(p: list[Any], q: list[Any]) -> list[Any]:
    out: list[Any] = [0.0] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        for j, b in enumerate(q):
            out[i + j] = out[i + j] + a * b
    return out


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

def _monic_roots(q: tuple[float, ...]) -> np.ndarray:
    """``numpy.roots([1, *q])``: the same companion matrix and eigenvalue call without the
    general wrapper (trailing zero or non-finite coefficients go through numpy.roots)."""
    n = len(q)
    if q[-1] == 0.0 or not all(map(math.isfinite, q)):
        return np.roots([1.0, *q])
    A = np.diag(np.ones(n - 1), -1)
    A[0, :] = [-float(v) for v in q]
    return np.linalg.eigvals(A)


def polynomial_factors(q: tuple[float, ...]) -> list[float]:
    """Split a monic polynomial of degree n into quadratics ``z^2 + b z + e`` (and ``z + c``
    for odd n); return ``[b1, e1, b2, e2, ..., (c)]``.

    Complex roots are paired with their conjugates, real roots with their neighbours; for odd
    n the leftmost real root forms the linear factor. Used only to build starting points; the
    result is clipped to be nonnegative.

    Parameters
    ----------
    q : tuple of float
        ``(q_{n-1}, ..., q_0)``: the coefficients after the leading 1.

    Returns
    -------
    list of float
        Factor coefficients, each at least a small positive number.
    """
    n = len(q)
    roots = _monic_roots(q) if n else np.zeros(0)
    if not np.all(np.isfinite(roots)):
        roots = -np.ones(n)
    cplx = sorted((r for r in roots if r.imag > 1e-12 * max(1.0, abs(r))), key=lambda r: r.real)
    real = sorted(r.real for r in roots if abs(r.imag) <= 1e-12 * max(1.0, abs(r)))
    quads, lin = factor_count(n)
    linear = None
    if lin and real:
        linear = real.pop(0)
    pairs = [(r, r.conjugate()) for r in cplx]
    pairs += [(complex(real[i]), complex(real[i + 1])) for i in range(0, len(real) - 1, 2)]
    out: list[float] = []
    for r1, r2 in pairs[:quads]:
        out += [max(float(-(r1 + r2).real), 1e-6), max(float((r1 * r2).real), 1e-6)]
    while len(out) < 2 * quads:
        out += [1e-6, 1e-6]
    if lin:
        out.append(max(-linear, 1e-6) if linear is not None else 1e-6)
    return out


SYMMETRIC_SPLIT = 0.3
"""Relative antisymmetric split of two identical starting quadratic factors (see
:func:`split_symmetric`)."""


def split_symmetric(factors: list[float], *, split: float = SYMMETRIC_SPLIT) -> list[float]:
    """Starting factors ``[b1, e1, b2, e2]`` of a quartic with the two quadratics made distinct.

    The closed-form start places a quadruple root at ``K_min``: its two quadratic factors are
    equal. That point is a saddle of the factorised NLP (swapping the factors is a symmetry, and
    the Jacobian of the product map is singular there), and IPOPT drifts along the symmetric
    subspace before it leaves it: on the paper's robot it passes a saddle at ``a = 0.98183 w0``
    on its way to the optimum at ``0.98185 w0``. Moving the two factors apart,
    ``(b (1 - s), e (1 + s))`` and ``(b (1 + s), e (1 - s))`` (one pair towards the axis, one
    towards two real roots; the product changes only at second order), breaks the symmetry.
    Measured on the 81 benchmark robots (bench/bench_synthesis.py and 60 more with
    ``K_max/K_min`` up to 100): 4069 -> 2226 IPOPT iterations, every certified rate the same to
    1e-9. Factors that differ by more than 1e-3 relative are returned unchanged.

    Parameters
    ----------
    factors : list of float
        ``[b1, e1, b2, e2]`` (from :func:`polynomial_factors`).
    split : float, optional
        Relative split ``s`` (default :data:`SYMMETRIC_SPLIT`).

    Returns
    -------
    list of float
        The factors, split when the two quadratics agree to 1e-3 relative.
    """
    b1, e1, b2, e2 = factors
    if (abs(b1 - b2) <= 1e-3 * max(abs(b1), abs(b2))
            and abs(e1 - e2) <= 1e-3 * max(abs(e1), abs(e2))):
        b, e = 0.5 * (b1 + b2), 0.5 * (e1 + e2)
        return [b * (1.0 - split), e * (1.0 + split), b * (1.0 + split), e * (1.0 - split)]
    return list(factors)


def quadratic_factors(q: tuple[float, float, float, float]) -> list[float]:
    """Split a monic quartic into quadratics ``s^2 + b s + e``; return ``[b1, e1, b2, e2]``.

    The quartic case of :func:`polynomial_factors`.

    Parameters
    ----------
    q : tuple of float
        ``(q3, q2, q1, q0)``.

    Returns
    -------
    list of float
        Factor coefficients, each at least a small positive number.
    """
    return polynomial_factors(tuple(q))


def factor_residuals(q: list[Any], factors: list[Any]) -> list[Any]:
    """Equalities ``q = prod (z^2 + b_i z + e_i) (z + c)`` for scaled monic ``q``.

    Parameters
    ----------
    q : list
        Scaled shifted coefficients after the leading 1 (CasADi expressions), n of them.
    factors : list
        ``[b1, e1, b2, e2, ..., (c)]`` (CasADi variables, bounded below by 0), n of them.

    Returns
    -------
    list
        n residuals, zero at a feasible point.
    """
    if len(q) == 4:
        b1, e1, b2, e2 = factors
        return [q[0] - (b1 + b2), q[1] - (e1 + e2 + b1 * b2), q[2] - (b1 * e2 + b2 * e1),
                q[3] - e1 * e2]
    return [qi - pi for qi, pi in zip(q, factor_product(factors, len(q)), strict=True)]


def scaled_shifted(model: LoopModel | None, x: dict[str, Any], kf1: Any, kf2: Any, k: Any,
                   a: Any, w0: Any) -> tuple[list[Any], Any]:
    """The shifted characteristic polynomial, monic in ``z = s / w0``, and the scaled constant
    coefficient of the unshifted one.

    Parameters
    ----------
    model : LoopModel or None
        The loop's structure (None: the paper's quartic).
    x : dict
        A value per coordinate (for the quartic: ``K, Mgl, J1, J``).
    kf1, kf2, k : number
        Gain products and the gain.
    a : number
        Shift, 1/s.
    w0 : number
        Frequency scale, 1/s.

    Returns
    -------
    q : list
        ``n`` coefficients of ``P(w0 z - a) / (lead w0^n)`` after the leading 1.
    c0 : number
        ``P(0) / (lead w0^n)``.
    """
    if model is None or model.quartic:
        c = closed_loop_coefficients(x["Mgl"], x["J"], x["J1"], kf1, kf2, k, x["K"])
        q = [qi / w0 ** (i + 1) for i, qi in enumerate(shift_coefficients(*c, a))]
        return q, c[3] / w0**4
    num = model.numerators(x, kf1, kf2, k)
    n = len(num) - 1
    lead = num[0]
    sh = taylor_shift(tuple(num), a)
    q = [sh[i] / (lead * w0**i) for i in range(1, n + 1)]
    return q, num[n] / (lead * w0**n)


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


ORDER_ACTIVE = 1e-6
"""The quartic NLP orders the two quadratic factors of every scenario, ``b1 <= b2`` (a
constraint row), which keeps IPOPT off the swap-symmetric saddle the factorisation has (two
equal quadratics; see :func:`split_symmetric`): on the paper's robot 31 -> 22 iterations.
Labels are arbitrary, so no solution is cut off, but a path that would cross ``b1 = b2`` is
held there: when a solve ends with some ``b2 - b1`` at most this and a multiplier of the row
above 1e-6, it is finished without the ordering from its end point; a solve that does not
converge is redone without the ordering from its start.

The ordering serves only the first solve of a start (the closed-form starts sit on the
saddle), never an exchange round (``warm``: its start is the previous optimum, and the rows
only lengthen its path: on the first 40 robots of ``fleet_monte_carlo`` ordering every solve
took 1252 iterations, ordering the first solves only 936, the unordered NLP 1225), and only
where :func:`order_safe` holds. Measured against the unordered NLP: the 21 cases of
``bench/bench_synthesis.py`` 504 -> 410 iterations, certified rates the same to 3e-11; 60
more random robots (``K_max/K_min`` up to 100) the same to 1e-9 but one (8e-8 lower: a
double root whose rounding the polish recovers to 1.4e-7 of the NLP's value before, 2.2e-7
now); the shipped problems' certified decay rates the same to 1e-13."""


def _held(x: list[float], lam: np.ndarray, nf: int) -> bool:
    """Whether an ordering row is active at the end of a solve: ``b2 - b1`` at most
    :data:`ORDER_ACTIVE` with a multiplier of at least 1e-6 (an inactive row's multiplier is
    ``mu / (b2 - b1)``, about 1e-11 / (b2 - b1))."""
    return any(x[_N_GAIN + nf * j + 2] - x[_N_GAIN + nf * j] <= ORDER_ACTIVE
               and abs(float(m)) >= 1e-6 for j, m in enumerate(lam))


ORDER_MIN_MARGIN = 1.05
"""The ordering rows are used only where every scenario has ``K >= ORDER_MIN_MARGIN Mgl``
(:func:`order_safe`); nearer Mgl the unordered NLP is solved, as before the ordering."""


def order_safe(points: np.ndarray) -> bool:
    """Whether the quartic NLP at these scenarios is solved with the ordering rows: every
    scenario's stiffness at least :data:`ORDER_MIN_MARGIN` times its Mgl.

    Near Mgl the decay landscape has many local optima (the runaway ``k -> 0`` and the
    ``c0 >= 0`` boundary), and any change of IPOPT's path moves some problems to another one:
    on 150 robots with ``K_min`` within 0.1-2 % of Mgl the ordering moved 8 to a certified rate
    lower by more than 1 % (c27 of ``bench_near_degenerate`` seed 7: 0.0063 -> 0.0009 1/s)
    and 11 to a higher one. The benchmark robots (``K_min`` 1.05-5 Mgl) and the shipped
    problems keep their certified rates to 1e-9 with it, in fewer iterations.

    Parameters
    ----------
    points : numpy.ndarray
        Shape (n, 4): rows ``(K, Mgl, J1, J2)``, N m/rad and kg m^2.

    Returns
    -------
    bool
        True where the ordering is used.
    """
    pts = np.asarray(points, dtype=float)
    return bool(np.all(pts[:, 0] >= ORDER_MIN_MARGIN * pts[:, 1]))


DECAY_SOLVER_OPTIONS: dict[str, Any] = {
    "ipopt.min_refinement_steps": 0,
    "calc_lam_p": False,
    "bound_consistency": False,
}
"""Options the quartic decay NLP adds to :func:`ipopt_options`: no iterative refinement unless the
residual asks for it (IPOPT checks it on every solve), and none of the multiplier bookkeeping
the NLP does not use (sensitivities to the parameters, bound consistency of multipliers; with
``bound_relax_factor = 0`` the iterates are within the bounds). Measured on the paper case:
32.4 -> 28.9 million instructions a solve (valgrind), the same 31 iterations; on the 81
benchmark robots the same certified rates to 1e-9 but one (4.2e-9 lower: a double root whose
rounding the polish cannot fully recover, as with several other start variants). Not for
loops with lags: their landscape is multimodal, and any change of IPOPT's path moves some
starts to the other optimum (paper_actuator_lag: 1.789 -> 1.688 1/s with these options)."""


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
        parameter at 1e-5. Every other solve starts it at 1e-4 instead of IPOPT's 0.1: the
        starts are feasible points a little inside the feasible set, and a large barrier
        parameter first pulls the solver away from them (measured on the 21 benchmark robots:
        2347 -> 1689 IPOPT iterations in total at the same certified rates).

    Returns
    -------
    dict
        Options for ``casadi.nlpsol``.
    """
    return {
        "ipopt.mu_init": 1e-5 if warm else 1e-4,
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
    model : LoopModel, optional
        The loop's structure (default: the paper's quartic; scenarios ``(K, Mgl, J1, J2)``).
        For another model a scenario is a point of ``model.coordinates``.
    max_iter : int, optional
        IPOPT iteration limit (default 300).
    tol : float, optional
        IPOPT tolerance (default 1e-10).
    warm : bool, optional
        Options for re-solves from a nearly optimal point (see :func:`ipopt_options`), and the
        NLP without the ordering rows of :data:`ORDER_ACTIVE`.
    """

    def __init__(self, n: int, *, model: LoopModel | None = None, max_iter: int = 300,
                 tol: float = 1e-10, warm: bool = False) -> None:
        import casadi as ca

        self.n = int(n)
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.model = None if model is None or model.quartic else model
        self.coordinates = ("K", "Mgl", "J1", "J2") if self.model is None \
            else tuple(self.model.coordinates)
        self.order = 4 if self.model is None else self.model.order
        nc, nf = len(self.coordinates), self.order
        self._nc, self._nf = nc, nf
        x = ca.SX.sym("x", _N_GAIN + nf * self.n)
        p = ca.SX.sym("p", _N_REF + nc * self.n)
        y1, y3, yk, alpha = (x[i] for i in range(_N_GAIN))
        w0, ks, Mref = p[0], p[1], p[2]
        kf1, kf2, k = y1 * w0 * w0, y3 * w0, yk * ks
        a = alpha * w0
        g = []
        c0s = []
        for j in range(self.n):
            vals = [p[_N_REF + nc * j + i] for i in range(nc)]
            if self.model is None:
                K, Mgl, J1, J = vals  # the quartic takes J = J1 + J2 (computed outside)
                xs = {"K": K, "Mgl": Mgl, "J1": J1, "J": J}
            else:
                xs = dict(zip(self.coordinates, vals, strict=True))
            q, c0 = scaled_shifted(self.model, xs, kf1, kf2, k, a, w0)
            g += factor_residuals(q, [x[_N_GAIN + nf * j + i] for i in range(nf)])
            c0s.append(c0)
        g += [*c0s, *range_constraints(kf1, kf2, k, Mref)]
        name = f"decay_{self.n}" if self.model is None else f"decay_{self.model.name}_{self.n}"
        name = name.replace("+", "_").replace("-", "_")
        opts = {**ipopt_options(self.max_iter, self.tol, warm=warm),
                **(DECAY_SOLVER_OPTIONS if self.model is None else {})}
        # the quartic's first solves order the two quadratics of every scenario, b1 <= b2
        # (see ORDER_ACTIVE); an exchange round's NLP is the unordered one
        self.ordered = self.model is None and not warm
        order = [x[_N_GAIN + nf * j + 2] - x[_N_GAIN + nf * j] for j in range(self.n)] \
            if self.ordered else []
        self._solver = ca.nlpsol(name, "ipopt", {"x": x, "p": p, "f": -alpha,
                                                 "g": ca.vertcat(*g, *order)}, opts)
        self._plain_nlp = ({"x": x, "p": p, "f": -alpha, "g": ca.vertcat(*g)}, name, opts)
        self._plain: Any = None if self.ordered else self._solver

    def _solve_plain(self, x0: list[float], par: list[float], lbx: list[float],
                     ubx: list[float], lbg: list[float],
                     ubg: list[float]) -> tuple[list[float], str, int]:
        """The NLP without the ordering rows from ``x0``: end point, IPOPT status and
        iterations (the solver is built on first use)."""
        if self._plain is None:
            import casadi as ca

            nlp, name, opts = self._plain_nlp
            self._plain = ca.nlpsol(name + "_plain", "ipopt", nlp, opts)
        sol = self._plain(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self._plain.stats()
        return ([float(v) for v in np.asarray(sol["x"]).ravel()],
                str(stats.get("return_status", "unknown")), int(stats.get("iter_count", -1)))

    def _scenario(self, point: Any) -> tuple[list[float], dict[str, float]]:
        """Parameter entries of one scenario and its coordinates for the start's factors."""
        vals = [float(v) for v in point]
        if self.model is None:
            K, Mgl, J1, J2 = vals
            return [K, Mgl, J1, J1 + J2], {"K": K, "Mgl": Mgl, "J1": J1, "J": J1 + J2}
        return vals, dict(zip(self.coordinates, vals, strict=True))

    def start_factors(self, point: Any, gains: Gains, a0: float, w0: float, *,
                      ordered: bool = True) -> list[float]:
        """Factor variables of one scenario for starting gains and rate.

        Parameters
        ----------
        point : sequence of float
            The scenario's coordinates.
        gains : Gains
            Starting gains.
        a0 : float
            Starting rate, 1/s.
        w0 : float
            Frequency scale, 1/s.
        ordered : bool, optional
            For the quartic: label the quadratics so that ``b1 <= b2`` (default; the ordered
            NLP's start), else in the order :func:`polynomial_factors` gives them.

        Returns
        -------
        list of float
            ``order`` factor coefficients.
        """
        _, xs = self._scenario(point)
        kf1, kf2, k = gains.k * gains.f1, gains.k * gains.f2, gains.k
        q, _ = scaled_shifted(self.model, xs, kf1, kf2, k, a0, w0)
        factors = polynomial_factors(tuple(float(v) for v in q))
        if self.model is not None:
            return factors
        if not ordered:
            return split_symmetric(factors)
        b1, e1, b2, e2 = factors
        return split_symmetric([b1, e1, b2, e2] if b1 <= b2 else [b2, e2, b1, e1])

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
            Shape (n, c): one row of coordinates per scenario (the quartic: K in N m/rad, Mgl
            in N m/rad, J1 and J2 in kg m^2; otherwise ``model.coordinates``).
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
        pts = np.asarray(points, dtype=float).reshape(self.n, self._nc)
        if not (math.isfinite(a0) and np.all(np.isfinite(pts))):
            return NLPSolution(None, math.nan, SolverStatus.FAILED, "non-finite start", 0)
        w0, k_scale = scaling.w0, scaling.k_scale
        kf1, kf2, k = start.k * start.f1, start.k * start.f2, start.k
        x0 = [kf1 / w0**2, kf2 / w0, k / k_scale, a0 / w0]
        par = [w0, k_scale, scaling.Mgl_ref]
        ordered = self.ordered and order_safe(pts)
        for point in pts:
            entries, _ = self._scenario(point)
            par += entries
            x0 += self.start_factors(point, start, a0, w0, ordered=ordered)
        nf = self._nf
        lbx, ubx = variable_bounds(nf * self.n, k_range, k_scale)
        lo, hi = range_bounds(f1_range, f2_range, scaling.Mgl_ref)
        eq = [0.0] * (nf * self.n)
        lbg = [*eq, *([0.0] * self.n), *lo]
        ubg = [*eq, *([math.inf] * self.n), *hi]
        if not ordered:
            x, rs, iterations = self._solve_plain(x0, par, lbx, ubx, lbg, ubg)
            return self._solution(x, rs, iterations, w0, k_scale)
        order = [0.0] * self.n
        sol = self._solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=[*lbg, *order],
                           ubg=[*ubg, *([math.inf] * len(order))])
        stats = self._solver.stats()
        x = [float(v) for v in np.asarray(sol["x"]).ravel()]
        rs = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", -1))
        if from_ipopt(rs) not in CONVERGED:
            # the ordered path did not converge: the unordered solve from the same start (on
            # near-degenerate robots an ordered exchange round wandered to its iteration limit
            # where the unordered one converged; see ORDER_ACTIVE)
            x, rs, its = self._solve_plain(x0, par, lbx, ubx, lbg, ubg)
            iterations += its
        elif _held(x, np.asarray(sol["lam_g"]).ravel()[len(lbg):], nf):
            # the ordering holds the solve at b1 = b2 somewhere: finish without it from there
            x, rs, its = self._solve_plain(x, par, lbx, ubx, lbg, ubg)
            iterations += its
        return self._solution(x, rs, iterations, w0, k_scale)

    @staticmethod
    def _solution(x: list[float], rs: str, iterations: int, w0: float,
                  k_scale: float) -> NLPSolution:
        """The solution in physical units from the solver's end point."""
        kk = x[2] * k_scale
        f1, f2 = (x[0] * w0**2 / kk, x[1] * w0 / kk) if kk > 0.0 else (math.nan, math.nan)
        rate = x[3] * w0
        if not (kk > 0.0 and all(map(math.isfinite, (f1, f2, kk, rate)))):
            # A non-finite or non-positive iterate is the solver's failure, never the user's
            # input: no Gains are built from it.
            return NLPSolution(None, math.nan, SolverStatus.FAILED, rs, iterations)
        return NLPSolution(Gains(f1=f1, f2=f2, k=kk), rate, from_ipopt(rs), rs, iterations)


@functools.lru_cache(maxsize=128)
def decay_nlp(n: int, *, model: LoopModel | None = None, max_iter: int = 300,
              tol: float = 1e-10, warm: bool = False) -> DecayNLP:
    """The process-wide :class:`DecayNLP` for this scenario count, model and options.

    Parameters
    ----------
    n : int
        Number of scenarios.
    model : LoopModel, optional
        The loop's structure (default: the paper's quartic). Models are compared by value
        (:class:`~synth.model.loop.CompliantSole` with the same lags share one solver).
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
    if model is not None and model.quartic:
        model = None
    return DecayNLP(n, model=model, max_iter=max_iter, tol=tol, warm=warm)
