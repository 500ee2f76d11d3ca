"""Certificate of a decay rate over a box of uncertain parameters (vertex tests and SOS).

Method: Lienard-Chipart conditions with vertex tests and one sum-of-squares certificate
---------------------------------------------------------------------------------------
The closed loop depends on the uncertain parameters through ``p = (K, Mgl, J1, J2)`` (M, g and l
only through their product; see :mod:`synth.problem.uncertainty`). Multiplied by ``J = J1 + J2`` the
closed-loop polynomial (Eq. 31, ``synth.model.polynomials.closed_loop_numerators``) reads::

    J P(s) = J s^4 + J k f2 s^3 + (K - Mgl + J k f1 + k J1 K) s^2
             + k f2 (K - Mgl) s + k f1 (K - Mgl) - k Mgl K

Every coefficient is *multi-affine* in p (affine in each parameter separately), and so is every
coefficient of the shifted polynomial ``Q(s) = J P(s - a)``, because the shift is linear in the
coefficients. With a positive leading coefficient, the quartic ``Q`` is Hurwitz (every root of P
left of ``-a``) iff ``q4, q3, q2, q1, q0 > 0`` and ``D3 = q3 q2 q1 - q4 q1^2 - q3^2 q0 > 0``
(Lienard-Chipart). So, over the box:

* ``q_i > 0`` on the box iff ``q_i > 0`` at its vertices: a multi-affine function takes its
  extreme values at vertices. This part is exact and decided in rational arithmetic.
* ``D3`` is a polynomial in the normalised coordinates ``t in [0, 1]^n`` (degree 2 in (K, Mgl),
  up to 5 when the inertias are uncertain). Its positivity on the box is proved by a
  sum-of-squares identity with Schmuedgen/Putinar-type multipliers (cvxpy, Clarabel)::

      D3(t) - gamma = s0(t) + sum_h s_h(t) h(t),   h in {t_i, 1 - t_i} and their pairwise products

  where ``s0`` and ``s_h`` are SOS (Gram matrices ``G >= 0``); maximising ``gamma`` gives the
  SOS lower bound of ``D3`` on the box. The Gram bases are the monomials of total degree up to
  the order whose degree in coordinate ``i`` is at most ``ceil(deg_i(D3) / 2)``; any basis gives
  a valid proof, and this one keeps the program small when the inertias vary. With K alone,
  ``D3`` is a quadratic in ``t`` and this is Lukacs' theorem: the certificate is then exact, up
  to the bisection tolerance and margins.

A search on the shift ``a`` gives the largest rate this method proves: bisection from the
sampled worst case, then, where that leaves more than :data:`ESCALATE_GAP` of the sampled worst
case unproven, an escalation that does not assume success monotone in ``a`` (the conic solver's
accuracy varies with ``a``; see :func:`certify_box`).

Why this method and not vertex LMIs
    The closed-loop state matrix is not affine in p (``K Mgl / J`` and ``K J1 / J``), and a
    common quadratic Lyapunov function over a stiffness range of 10x cannot follow the
    coalescing roots of an optimised loop, so vertex LMIs lose much of the decay rate. The
    Hurwitz conditions above lose nothing in the coefficients and, for K alone, nothing in D3;
    the only relaxation is the SOS degree for D3 when two or more parameters vary, and it can be
    raised (``order``).

Re-verification (what makes a certificate)
    Any solution Clarabel returns (status ``optimal``, ``optimal_inaccurate``, ...) is a
    candidate, never more. The returned Gram matrices, scalar multipliers and ``gamma`` are
    checked in exact rational arithmetic on the exact binary
    values of the floats: the residual ``r = D3 - gamma - sum(...)`` of the polynomial identity is
    computed exactly; each Gram matrix ``G`` gets a proven eigenvalue lower bound ``mu`` (an exact
    LDL^T factorisation of ``G - mu I`` with positive pivots). On ``[0, 1]^n`` every monomial and
    every ``h`` lies in ``[0, 1]``, so::

        D3(t) >= gamma + sum_G min(mu_G, 0) dim(G) + sum min(lambda, 0) - ||r||_1

    and the certificate holds iff this number is positive. Together with the exact vertex tests
    of ``q_i`` it is a proof that every root lies left of ``-a`` everywhere in the box.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from synth.analysis.box_sampling import sampled_box_decay, unit_vertices
from synth.errors import ParameterError
from synth.formulations.sos_program import SOSProof, solve_sos, sos_program
from synth.model.multipoly import Poly
from synth.model.parameters import Gains, StiffnessInterval
from synth.model.polynomials import closed_loop_numerators, hurwitz_minor, taylor_shift
from synth.problem.uncertainty import COORDINATES, UncertaintyBox

__all__ = [
    "LOOP_BOX_METHOD",
    "METHOD",
    "BoxCertificate",
    "LoopBoxCertificate",
    "box_polynomials",
    "certify_box",
    "certify_loop_box",
    "loop_box_decay_bound",
]

METHOD = "sos-box-lienard-chipart"
"""Name of the method, as reported in ``certificate.method``."""


def box_polynomials(
    box: UncertaintyBox,
    gains: Gains,
    interval: StiffnessInterval,
    a: float,
    *,
    exact: bool = False,
) -> tuple[tuple[str, ...], list[Poly], Poly]:
    """Shifted, scaled Hurwitz data over the box as polynomials in normalised coordinates.

    Coordinate ``i`` is ``x_i = lo_i + t_i (hi_i - lo_i)`` with ``t_i`` in [0, 1], for the
    uncertain coordinates among ``(K, Mgl, J1, J2)``. The polynomial ``Q(w0 z) / (J0 w0^4)`` with
    ``Q(s) = J P(s - a)`` is Hurwitz in z iff every root of P lies left of ``-a``; ``w0`` and
    ``J0`` are positive scales (the box's foot-mode bound and its largest J). The model's own
    :func:`~synth.model.polynomials.closed_loop_numerators` is evaluated on :class:`Poly`
    coordinates, so Eq. 31 is not written again here.

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    a : float
        Shift (decay rate to test), 1/s.
    exact : bool, optional
        Rational arithmetic on the exact binary values of the inputs (default False: floats).

    Returns
    -------
    coords : tuple of str
        Names of the uncertain coordinates, in the order of the polynomial variables.
    q : list of Poly
        Scaled coefficients ``[q4, q3, q2, q1, q0]``.
    d3 : Poly
        ``D3 = q3 q2 q1 - q4 q1^2 - q3^2 q0``.
    """
    conv = Fraction if exact else float
    ranges = box.coordinate_ranges(interval)
    coords = box.coordinates(interval)
    n = len(coords)
    var: dict[str, Poly] = {}
    for name in COORDINATES:
        lo, hi = ranges[name]
        if name == "Mgl":  # the exact product M g l, not its rounded float
            lo = conv(box.M[0]) * conv(box.g[0]) * conv(box.l[0])
            hi = conv(box.M[1]) * conv(box.g[1]) * conv(box.l[1])
        lo, hi = conv(lo), conv(hi)
        var[name] = Poly.affine(lo, hi, coords.index(name), n) if name in coords else (
            Poly.constant(lo, n))
    f1, f2, k = conv(gains.f1), conv(gains.f2), conv(gains.k)
    J = var["J1"] + var["J2"]
    numer = closed_loop_numerators(var["Mgl"], J, var["J1"], k * f1, k * f2, k, var["K"])
    q = taylor_shift(numer, conv(a))
    w0 = conv(box.foot_mode_bound(interval))
    J0 = conv(box.J[1])
    qs = [qi / (J0 * w0**i) for i, qi in enumerate(q)]
    d3 = hurwitz_minor(qs[1], qs[2], qs[3], qs[4], q4=qs[0])
    return coords, qs, d3


def _coefficients_positive(qs: list[Poly], n: int) -> bool:
    """Every multi-affine Hurwitz coefficient positive on the box, from its vertices."""
    for q in qs:
        if any(ei > 1 for e in q.terms for ei in e):  # pragma: no cover - structural guarantee
            raise RuntimeError("a Hurwitz coefficient is not multi-affine; vertex test invalid")
        if not all(q.at_vertex(v) > 0 for v in unit_vertices(n)):
            return False
    return True


def _ldl_positive(G: list[list[Fraction]]) -> bool:
    """Exact test that a symmetric rational matrix is positive definite (LDL^T pivots > 0)."""
    n = len(G)
    A = [row[:] for row in G]
    for k in range(n):
        piv = A[k][k]
        if piv <= 0:
            return False
        for i in range(k + 1, n):
            f = A[i][k] / piv
            if f != 0:
                Ai, Ak = A[i], A[k]
                for j in range(k + 1, i + 1):
                    Ai[j] -= f * Ak[j]
        for i in range(k + 1, n):
            for j in range(k + 1, i):
                A[j][i] = A[i][j]
    return True


def _eig_lower_bound(G: np.ndarray, *, exact: bool) -> Any:
    """A lower bound on the smallest eigenvalue of ``G`` (proven when ``exact``)."""
    lam = float(np.linalg.eigvalsh(G)[0])
    norm = float(np.linalg.norm(G))
    margin = 1e-11 * max(norm, 1e-300) + 1e-300
    cand = lam - margin
    if not exact:
        return cand - 1e3 * G.shape[0] * np.finfo(float).eps * norm
    Gx = [[Fraction(float(x)) for x in row] for row in G]
    for _ in range(8):
        c = Fraction(cand)
        shifted = [[Gx[i][j] - (c if i == j else 0) for j in range(len(Gx))]
                   for i in range(len(Gx))]
        if _ldl_positive(shifted):
            return c
        margin *= 100.0
        cand = lam - margin
    return None


def _verify(d3: Poly, proof: SOSProof, n: int, order: int, *, exact: bool) -> tuple[bool, float,
                                                                                  float]:
    """Check the SOS identity; return (holds, proven lower bound of scaled D3, ||r||_1)."""
    prog = sos_program(n, order, proof.caps)
    conv = Fraction if exact else float
    scale = conv(proof.scale)
    resid: dict[int, Any] = {}
    for e, c in d3.terms.items():
        if e not in prog.index:
            return (False, -math.inf, math.inf)
        resid[prog.index[e]] = (c if exact else float(c)) * scale
    i0 = prog.index[(0,) * n]
    resid[i0] = resid.get(i0, 0) - conv(proof.gamma)
    slack: Any = conv(0)
    abs_terms: float = 0.0
    for k, i in enumerate(prog.scalar):
        lam_k = float(proof.lam[k])
        A = prog.A[i].tocoo()
        lam_x = conv(lam_k)
        for r, v in zip(A.row, A.data, strict=True):
            resid[int(r)] = resid.get(int(r), 0) - int(v) * lam_x
            abs_terms += abs(v * lam_k)
        if lam_k < 0:
            slack += lam_x
    for G, i in zip(proof.grams, prog.gram_blocks, strict=True):
        mu = _eig_lower_bound(G, exact=exact)
        if mu is None:
            return (False, -math.inf, math.inf)
        if mu < 0:
            slack += mu * G.shape[0]
        A = prog.A[i].tocoo()
        gv = G.reshape(-1, order="F")
        if exact:
            gx = [Fraction(float(x)) for x in gv]
            for r, c, v in zip(A.row, A.col, A.data, strict=True):
                resid[int(r)] = resid.get(int(r), 0) - int(v) * gx[c]
        else:
            contrib = A @ gv
            for r in range(len(contrib)):
                if contrib[r] != 0:
                    resid[r] = resid.get(r, 0) - float(contrib[r])
            abs_terms += float(np.sum(np.abs(A) @ np.abs(gv)))
    r1 = sum(abs(v) for v in resid.values())
    if not exact:
        r1 += 1e-13 * (abs_terms + sum(abs(v) for v in d3.terms.values()) * float(scale) + 1.0)
    bound = conv(proof.gamma) + slack - r1
    return (bool(bound > 0), float(bound), float(r1))


@dataclass(frozen=True, slots=True)
class BoxCertificate:
    """Outcome of the convex certificate of fixed gains over a box of uncertain parameters.

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    gains : Gains
        The gains (their exact binary values were certified).
    certified : bool
        Whether some decay rate was proven over the whole box.
    decay_rate : float
        Proven lower bound on the decay rate over the box, 1/s (NaN if not certified).
    sampled_decay_rate : float
        Smallest decay rate found at the box's vertices and centre, 1/s: an upper bound on the
        true robust rate.
    upper_bound : float
        ``min over the box of w = sqrt((K - Mgl)/J)``, 1/s: no gains exceed it.
    coordinates : tuple of str
        Uncertain box coordinates, among ``("K", "Mgl", "J1", "J2")``.
    order : int
        SOS relaxation order (multipliers of degree up to ``2 * order``).
    margin : float
        Proven lower bound of the normalised D3 over the box at ``decay_rate`` (NaN if not
        certified).
    residual : float
        ``||r||_1`` of the exact polynomial-identity residual at ``decay_rate``.
    solves : int
        Conic solves run.
    reason : str
        Why the certificate failed (empty when certified).
    wall_time : float
        Time taken, s.
    method : str
        :data:`METHOD`.
    """

    box: UncertaintyBox
    interval: StiffnessInterval
    gains: Gains
    certified: bool
    decay_rate: float
    sampled_decay_rate: float
    upper_bound: float
    coordinates: tuple[str, ...]
    order: int
    margin: float
    residual: float
    solves: int
    reason: str
    wall_time: float
    method: str = METHOD

    @property
    def robustly_stable(self) -> bool:
        """Whether the gains are proven to stabilise every point of the box."""
        return self.certified and self.decay_rate > 0.0

    @property
    def gap(self) -> float:
        """``upper_bound - decay_rate``, 1/s: how far the proven rate is from the best any gains
        could reach (the same meaning as :attr:`IntervalCertificate.gap`)."""
        return self.upper_bound - self.decay_rate if self.certified else math.nan

    @property
    def sampling_gap(self) -> float:
        """``sampled_decay_rate - decay_rate``, 1/s: how much the proof may leave on the table."""
        return self.sampled_decay_rate - self.decay_rate if self.certified else math.nan


def _default_order(box: UncertaintyBox, interval: StiffnessInterval, gains: Gains) -> int:
    w = box.foot_mode_bound(interval)
    deg = max(box_polynomials(box, gains, interval, a)[2].degree for a in (0.0, 0.37 * w))
    return max(1, math.ceil(deg / 2))


ESCALATE_GAP = 0.005
"""Relative gap ``1 - decay_rate / sampled`` above which :func:`certify_box` searches again."""

ESCALATION_STEPS = (0.002, 0.01, 0.03, 0.1, 0.3)
"""Rates ``sampled * (1 - d)`` the escalation of :func:`certify_box` tries first, from the top."""

ESCALATION_SOLVES = 12
"""Most floating-point SOS solves of the escalation (probes and bisection)."""

ESCALATION_RTOL = 1e-4
"""Bisection tolerance of the escalation, relative to the sampled worst case it starts from."""

ESCALATION_GRID = 5
"""Points per coordinate of the grid whose worst decay rate starts the escalation."""

_EXACT_TRIES = 3


def _check(box: UncertaintyBox, interval: StiffnessInterval, gains: Gains, a: float,
           order: int, *, exact: bool) -> tuple[bool, str, float, float, int]:
    """(holds, reason, margin, residual, solves) for shift ``a``."""
    coords, qs, d3 = box_polynomials(box, gains, interval, a, exact=exact)
    n = len(coords)
    if not _coefficients_positive(qs, n):
        return (False, "a Hurwitz coefficient is not positive at some vertex", math.nan,
                math.nan, 0)
    if n == 0:
        value = d3.terms.get((), 0)
        ok = bool(value > 0)
        return (ok, "" if ok else "D3 is not positive", float(value), 0.0, 0)
    d3f = d3 if not exact else d3.map_coefficients(float)
    _status, proof, reason = solve_sos(d3f, order)
    if proof is None:
        return (False, reason, math.nan, math.nan, 1)
    ok, bound, r1 = _verify(d3, proof, n, order, exact=exact)
    if not ok:
        return (False, f"re-check failed: proven bound {bound:.3g} <= 0", bound, r1, 1)
    return (True, "", bound, r1, 1)


class _RateSearch:
    """The shift tests of one certificate: every floating-point outcome, by rate, and the
    solves spent (floating-point outcomes only guide the search; the exact test decides)."""

    def __init__(self, box: UncertaintyBox, interval: StiffnessInterval, gains: Gains,
                 order: int) -> None:
        self.args = (box, interval, gains)
        self.order = order
        self.solves = 0
        self.reasons: list[str] = []
        self.passed: dict[float, tuple[float, float]] = {}  # float test passed: (margin, r1)
        self.refused: set[float] = set()  # float test failed, or exact test failed

    def float_test(self, a: float, *, note: bool = False) -> bool:
        """Floating-point test of shift ``a`` (remembered; ``note``: keep a failure's reason)."""
        if a in self.passed:
            return True
        if a in self.refused:
            return False
        ok, reason, margin, resid, ns = _check(*self.args, a, self.order, exact=False)
        self.solves += ns
        if ok:
            self.passed[a] = (margin, resid)
        else:
            self.refused.add(a)
            if note:
                self.reasons.append(reason)
        return ok

    def exact_test(self, a: float) -> tuple[float, float] | None:
        """Exact rational test of shift ``a``: (margin, residual) if it holds, else None."""
        ok, reason, margin, resid, ns = _check(*self.args, a, self.order, exact=True)
        self.solves += ns
        if ok:
            return (margin, resid)
        self.reasons.append(f"exact re-check: {reason}")
        self.passed.pop(a, None)
        self.refused.add(a)
        return None


def _bisection(search: _RateSearch, top: float, w_bound: float, rtol: float,
               max_solves: int) -> tuple[float | None, tuple[float, float]]:
    """Downward steps from ``top``, bisection, exact re-check (the search of record before the
    escalation; its answer is kept whenever the escalation proves nothing higher)."""
    a_fail = top
    span = max(0.05 * abs(a_fail), 1e-3 * w_bound)
    a_ok = None
    for _ in range(12):
        a_try = a_fail - span
        if search.float_test(a_try, note=True):
            a_ok = a_try
            break
        a_fail = a_try
        span *= 4.0
    if a_ok is None:
        return None, (math.nan, math.nan)
    while a_fail - a_ok > rtol * w_bound and search.solves < max_solves:
        mid = 0.5 * (a_ok + a_fail)
        if search.float_test(mid):
            a_ok = mid
        else:
            a_fail = mid
    # The proof of record: exact rational re-check, stepping down if rounding bites.
    step = max(a_fail - a_ok, rtol * w_bound)
    for _ in range(6):
        found = search.exact_test(a_ok)
        if found is not None:
            return a_ok, found
        a_ok -= step
        step *= 4.0
    return None, (math.nan, math.nan)


def _escalation(search: _RateSearch, top: float, floor: float, tol: float,
                budget: int) -> tuple[float, tuple[float, float]] | None:
    """A search for a proven rate above ``floor`` that does not assume monotone success.

    Tries ``top * (1 - d)`` for :data:`ESCALATION_STEPS` from the top down to the first that
    passes, bisects between the highest rate that passed anywhere and the lowest refused rate
    above it, then re-checks the passed rates above ``floor`` in exact arithmetic, highest first
    (at most ``_EXACT_TRIES``). Returns the highest exactly proven one, or None.
    """
    limit = search.solves + budget

    def best_passed() -> float:
        return max((a for a in search.passed if a > floor), default=-math.inf)

    for d in ESCALATION_STEPS:
        a = top * (1.0 - d)
        if a <= max(best_passed(), floor) or search.solves >= limit:
            break
        if search.float_test(a):
            break
    lo = best_passed()
    if math.isfinite(lo):
        hi = min((a for a in search.refused if a > lo), default=top)
        while hi - lo > tol and search.solves < limit:
            mid = 0.5 * (lo + hi)
            if search.float_test(mid):
                lo = mid
            else:
                hi = mid
    for a in sorted((a for a in search.passed if a > floor), reverse=True)[:_EXACT_TRIES]:
        found = search.exact_test(a)
        if found is not None:
            return a, found
    return None


def certify_box(
    box: UncertaintyBox,
    gains: Gains,
    interval: StiffnessInterval,
    *,
    order: int | None = None,
    rtol: float = 1e-6,
    max_solves: int = 80,
    escalation_solves: int = ESCALATION_SOLVES,
) -> BoxCertificate:
    """Prove a lower bound on the decay rate of ``gains`` at every point of the box.

    Each step proves (or fails to prove) that every closed-loop root lies left of ``-a`` for
    all parameters in the box, by exact vertex tests of the shifted coefficients and a
    re-verified SOS certificate of D3 (see the module docstring). Any solution the conic solver
    returns (``optimal``, ``optimal_inaccurate``, ...) is a candidate; only the re-check
    decides, and the reported rate passed the re-check in exact rational arithmetic.

    The search: (1) from the sampled worst case, downward steps to a rate that passes, then
    bisection (this assumes success monotone in ``a``); (2) an escalation, only when (1) leaves
    more than :data:`ESCALATE_GAP` of the sampled worst case unproven (the worst of the
    vertices, the centre and a grid of :data:`ESCALATION_GRID` points per coordinate): rates
    :data:`ESCALATION_STEPS` below that worst case from the top down, then bisection between
    the highest rate that passed anywhere and the lowest refused rate above it, to
    :data:`ESCALATION_RTOL` of that worst case (the solver's accuracy makes success
    non-monotone in ``a``). The highest exactly proven rate of either
    wins, so the escalation never lowers (1)'s answer. At most ``max(max_solves, 12) + 6``
    conic solves for (1) and ``escalation_solves + 3`` for (2).

    Parameters
    ----------
    box : UncertaintyBox
        Robot-parameter box.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad; ``K_min`` must exceed the box's largest Mgl.
    order : int, optional
        SOS relaxation order; default ``ceil(deg(D3) / 2)`` (1 for K and Mgl).
    rtol : float, optional
        Bisection tolerance, relative to the foot-mode bound (default 1e-6).
    max_solves : int, optional
        Cap on the conic solves of the bisection (default 80).
    escalation_solves : int, optional
        Cap on the floating-point solves of the escalation (default :data:`ESCALATION_SOLVES`;
        0 turns the escalation off).

    Returns
    -------
    BoxCertificate
        ``certified`` is False when no rate could be proven (no solution from the solver, a
        failed re-check, or gains unstable somewhere in the box).

    Raises
    ------
    InfeasibleIntervalError
        If ``K_min`` does not exceed the largest Mgl in the box.
    """
    t0 = time.perf_counter()
    w_bound = box.foot_mode_bound(interval)
    if order is None:
        order = _default_order(box, interval, gains)
    order = int(order)
    sampled, _ = sampled_box_decay(box, interval, gains)
    coords = box.coordinates(interval)
    search = _RateSearch(box, interval, gains, order)
    proven, best = _bisection(search, min(sampled, w_bound), w_bound, rtol, max_solves)
    if escalation_solves > 0 and coords:
        grid, _ = sampled_box_decay(box, interval, gains, grid=ESCALATION_GRID)
        top = min(sampled, grid, w_bound)
        if top > 0 and (proven is None or proven < (1.0 - ESCALATE_GAP) * top):
            floor = -math.inf if proven is None else proven
            tol = max(rtol * w_bound, ESCALATION_RTOL * top)
            found = _escalation(search, top, floor, tol, int(escalation_solves))
            if found is not None:
                proven, best = found
    certified = proven is not None
    return BoxCertificate(
        box=box,
        interval=interval,
        gains=gains,
        certified=certified,
        decay_rate=float(proven) if certified else math.nan,
        sampled_decay_rate=sampled,
        upper_bound=w_bound,
        coordinates=coords,
        order=order,
        margin=best[0] if certified else math.nan,
        residual=best[1] if certified else math.nan,
        solves=search.solves,
        reason="" if certified else ("; ".join(dict.fromkeys(search.reasons))
                                     or "no rate proven"),
        wall_time=time.perf_counter() - t0,
    )


# --------------------------------------------------------------------------------------------
# Loops of any order over loop coordinates: the Hermite-Bernstein shift test
# --------------------------------------------------------------------------------------------

LOOP_BOX_METHOD = "hermite-bernstein-box/shift"
"""Name of the decay certificate of a loop of any order over a box of loop coordinates (lag
intervals, an ``[uncertainty]`` box with lags), as reported in ``certificate.method``."""


@dataclass(frozen=True, slots=True)
class LoopBoxCertificate:
    """Proven decay rate of fixed gains over a K interval and a box of loop coordinates.

    The decay certificate of a loop with lags (order 5 or 6) whose time constants are
    intervals, or whose robot parameters are uncertain: the Hermite-Bernstein test of
    ``P(z - a)`` over the box of ``(K, Mgl, J1, J2, ta, ts)`` (those that vary), decided in exact
    integer arithmetic (:mod:`synth.analysis.gain_box`). The SOS box certificate
    (:func:`certify_box`) stays the decay certificate of the paper's quartic with
    ``[uncertainty]``.

    Parameters
    ----------
    loop : Loop
        The loop (its fixed parameters' exact binary values were used).
    gains : Gains
        The gains certified (their exact binary values).
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    parameters : tuple
        The uncertain loop coordinates ``((name, lo, hi), ...)`` the rate holds over (Mgl in
        N m/rad, J1 and J2 in kg m^2, ta and ts in s).
    decay_rate : float
        Certified decay rate, 1/s: every root left of ``-decay_rate`` at every point of the
        box (``-inf`` when no rate could be proven).
    sampled_decay_rate : float
        Smallest decay rate at the box's vertices on a K grid, 1/s: an upper bound on the true
        robust rate.
    boxes : int
        Boxes in the exact proof.
    upper_bound : float or None
        A proven bound on any gains' rate over the box, 1/s (the foot mode ``w`` at the
        softest corner for the paper's loop, ``1/(n ta_max)`` with an actuator lag alone), or
        None where none is proven.
    wall_time : float
        Time taken, s.
    uncertainty : UncertaintyBox or None, optional
        The problem's ``[uncertainty]`` box, when it has one (for the records).
    method : str, optional
        :data:`LOOP_BOX_METHOD`.
    """

    loop: Any
    gains: Gains
    interval: StiffnessInterval
    parameters: tuple[tuple[str, float, float], ...]
    decay_rate: float
    sampled_decay_rate: float
    boxes: int
    upper_bound: float | None
    wall_time: float
    uncertainty: UncertaintyBox | None = None
    method: str = LOOP_BOX_METHOD

    @property
    def certified(self) -> bool:
        """Whether some decay rate was proven over the whole box."""
        return math.isfinite(self.decay_rate)

    @property
    def robustly_stable(self) -> bool:
        """Whether the gains are proven to stabilise every point of the box."""
        return self.certified and self.decay_rate > 0.0

    @property
    def gap(self) -> float | None:
        """``upper_bound - decay_rate``, 1/s (None without a proven bound)."""
        return None if self.upper_bound is None else self.upper_bound - self.decay_rate

    @property
    def relative_gap(self) -> float | None:
        """``gap / upper_bound`` (None without a proven bound)."""
        if self.upper_bound is None or self.gap is None:
            return None
        return self.gap / self.upper_bound

    @property
    def sampling_gap(self) -> float:
        """``sampled_decay_rate - decay_rate``, 1/s: how much the proof may leave on the table."""
        return self.sampled_decay_rate - self.decay_rate if self.certified else math.nan

    @property
    def coordinates(self) -> tuple[str, ...]:
        """The box coordinates: ``K`` (when the interval is not one value), then the uncertain
        loop coordinates."""
        k = () if self.interval.nominal else ("K",)
        return (*k, *(n for n, _, _ in self.parameters))


def loop_box_decay_bound(loop: Any, parameters: Any, interval: StiffnessInterval
                         ) -> float | None:
    """A proven upper bound on any gains' worst-case decay rate over a box of loop coordinates.

    The worst case over the box is at most the bound at any of its points, so the smallest
    point bound is one: ``w(K_min) = sqrt((K_min - Mgl)/J)`` at the largest Mgl and J for the
    paper's loop (``docs/theory.md`` section 3), ``1/(n ta)`` at the largest ``ta`` for an
    actuator lag alone (the roots sum to ``-1/ta``); None for other loops.

    Parameters
    ----------
    loop : Loop
        The loop.
    parameters : tuple
        Uncertain loop coordinates ``((name, lo, hi), ...)``.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.

    Returns
    -------
    float or None
        The bound, 1/s.
    """
    from synth.model.loop import CompliantSole

    model = loop.model
    if not isinstance(model, CompliantSole):
        return None
    hi = {n: float(h) for n, _, h in parameters}
    if model.quartic:
        Mgl = hi.get("Mgl", loop.Mgl)
        J = hi.get("J1", loop.value("J1")) + hi.get("J2", loop.value("J2"))
        return math.sqrt(max(interval.K_min - Mgl, 0.0) / J)
    if not model.sensor_lag:
        return 1.0 / (loop.order * hi.get("ta", loop.value("ta")))
    return None


def certify_loop_box(
    loop: Any,
    gains: Gains,
    interval: StiffnessInterval,
    *,
    parameters: Any = None,
    uncertainty: UncertaintyBox | None = None,
    rtol: float | None = None,
) -> LoopBoxCertificate:
    """Prove a lower bound on the decay rate of ``gains`` over the K interval and a box of loop
    coordinates, for a loop of any order (the Hermite-Bernstein shift test).

    Parameters
    ----------
    loop : Loop
        The loop (the values of its coordinates that are not uncertain).
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    parameters : mapping or sequence, optional
        Uncertain loop coordinates, ``{name: (lo, hi)}`` for any of Mgl (N m/rad), J1, J2
        (kg m^2), ta, ts (s) (see :func:`synth.analysis.gain_box.parameter_axes`).
    uncertainty : UncertaintyBox, optional
        The ``[uncertainty]`` box the Mgl, J1, J2 ranges come from, kept for the records.
    rtol : float, optional
        Relative width of the bisection (default 1e-9).

    Returns
    -------
    LoopBoxCertificate
        The proven rate (``-inf`` when nothing could be proven).
    """
    from synth.analysis.gain_box import parameter_axes
    from synth.analysis.pole_regions import certify_decay

    t0 = time.perf_counter()
    extra = parameter_axes(None, parameters)
    cert = certify_decay(loop, gains, interval, rtol=rtol, parameters=extra) if extra else None
    if cert is None or cert.method != LOOP_BOX_METHOD:
        raise ParameterError(
            "certify_loop_box needs at least one uncertain loop coordinate (parameters=); use "
            "synth.analysis.certificate.certify_interval for one loop.")
    return LoopBoxCertificate(
        loop=loop, gains=gains, interval=interval,
        parameters=tuple((n, float(lo), float(hi)) for n, lo, hi in extra),
        decay_rate=float(cert.value), sampled_decay_rate=cert.sampled, boxes=cert.boxes,
        upper_bound=loop_box_decay_bound(loop, extra, interval),
        wall_time=time.perf_counter() - t0, uncertainty=uncertainty)
