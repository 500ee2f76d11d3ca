"""Exact robust-stability certificate over a stiffness interval, no sampling.

For gains and a shift ``a``, the shifted polynomial ``Q_K(s) = P_K(s - a)`` has coefficients
affine in K. It is Hurwitz iff ``q3, q2, q1, q0 > 0`` and ``D3 = q3 q2 q1 - q1^2 - q3^2 q0 > 0``
(Lienard-Chipart). Positivity of an affine function on an interval is decided at its ends.
Since ``q3 = k f2 - 4a`` does not depend on K, ``D3`` is a *quadratic* in K, whose minimum on
the interval is at an end or at its vertex. So "every root left of ``-a`` for every K in the
interval" is decided by a handful of evaluations.

The final test runs in exact rational arithmetic (GMP rationals, :class:`gmpy2.mpq`) on the exact
binary values of the floats involved, so a certified rate is proven for the printed numbers.
Bisection on ``a`` in floating point finds the rate; the rational test confirms it.

**Any order.** That D3 test is the fast path of the paper's quartic. For a loop of any order n
(:class:`synth.model.loop.Loop`: actuator and sensor lags, user loops) whose coefficients are
polynomials in K, ``P_K(s - a)`` is Hurwitz on the whole interval iff it is Hurwitz at ``K_min``
and neither its constant coefficient nor its Hurwitz determinant ``Delta_(n-1)`` has a root in
the interval (:mod:`synth.analysis.hurwitz`). The generic certificate decides that exactly, with
the coefficients as rational polynomials in K and a Sturm count (python-flint), and finds the
rate with a bracketing secant search on a continuous float margin. A test proves the two paths
give the same rate on random robots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from gmpy2 import mpq

from synth.analysis.hurwitz import (
    has_root_in,
    hurwitz_determinant,
    lienard_chipart_failure,
    taylor_shift_matrix,
)
from synth.errors import CertificateError, ParameterError
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients, shift_coefficients, taylor_shift

__all__ = [
    "GENERIC_METHOD",
    "METHOD",
    "IntervalCertificate",
    "as_loop",
    "certify_interval",
    "d3_quadratic",
    "float_decay_rate",
    "float_interval_rate",
    "shifted_hurwitz_on_interval",
]


METHOD = "exact-interval-lienard-chipart"
"""Name of the method, as reported in ``certificate.method``."""

GENERIC_METHOD = "exact-interval-sturm"
"""Name of the any-order method: Hurwitz at K_min, and no root of the constant coefficient or of
``Delta_(n-1)`` in the interval, decided by Sturm sequences in exact rational arithmetic."""


def as_loop(plant: Robot | Loop) -> Loop:
    """The loop of ``plant``: a :class:`Loop` itself, or the paper's loop of a :class:`Robot`.

    Parameters
    ----------
    plant : Robot or Loop
        The plant.

    Returns
    -------
    Loop
        The loop.
    """
    if isinstance(plant, Loop):
        return plant
    if isinstance(plant, Robot):
        return Loop.compliant_sole(plant)
    raise ParameterError(f"expected a synth Robot or Loop, got {type(plant).__name__}.")


def d3_quadratic(q_lo: tuple[Any, ...], q_hi: tuple[Any, ...]) -> tuple[Any, Any, Any]:
    """Coefficients of ``D3(t) = d0 + d1 t + d2 t^2`` along ``K = K_min + t (K_max - K_min)``.

    Parameters
    ----------
    q_lo, q_hi : tuple
        Shifted coefficients ``(q3, q2, q1, q0)`` at ``K_min`` and ``K_max``; ``q3`` must agree.

    Returns
    -------
    tuple
        ``(d0, d1, d2)``; ``d0 = D3(K_min)`` and ``d0 + d1 + d2 = D3(K_max)``.
    """
    q3 = q_lo[0]
    A2, A1, A0 = q_lo[1], q_lo[2], q_lo[3]
    B2, B1, B0 = q_hi[1] - A2, q_hi[2] - A1, q_hi[3] - A0
    d0 = q3 * A2 * A1 - A1 * A1 - q3 * q3 * A0
    d1 = q3 * (A2 * B1 + B2 * A1) - 2 * A1 * B1 - q3 * q3 * B0
    d2 = q3 * B2 * B1 - B1 * B1
    return d0, d1, d2


def _data(robot: Robot, gains: Gains, interval: StiffnessInterval, exact: bool) -> tuple:
    conv = mpq if exact else float
    M, g, l = conv(robot.M), conv(robot.g), conv(robot.l)
    J1, J2 = conv(robot.J1), conv(robot.J2)
    f1, f2, k = conv(gains.f1), conv(gains.f2), conv(gains.k)
    Mgl, J = M * g * l, J1 + J2
    lo = closed_loop_coefficients(Mgl, J, J1, k * f1, k * f2, k, conv(interval.K_min))
    hi = closed_loop_coefficients(Mgl, J, J1, k * f1, k * f2, k, conv(interval.K_max))
    return lo, hi


def _failure(lo: tuple, hi: tuple, a: Any) -> tuple[str, float] | None:
    """Return ``None`` if Q is Hurwitz on the whole interval, else (condition, t of failure)."""
    q_lo = shift_coefficients(*lo, a)
    q_hi = shift_coefficients(*hi, a)
    if q_lo[0] <= 0:
        return ("q3", math.nan)
    for name, i in (("q2", 1), ("q1", 2), ("q0", 3)):
        if q_lo[i] <= 0:
            return (name, 0.0)
        if q_hi[i] <= 0:
            return (name, 1.0)
    d0, d1, d2 = d3_quadratic(q_lo, q_hi)
    if d0 <= 0:
        return ("D3", 0.0)
    if d0 + d1 + d2 <= 0:
        return ("D3", 1.0)
    if d2 > 0 and 0 < -d1 < 2 * d2 and 4 * d0 * d2 - d1 * d1 <= 0:
        return ("D3", float(-d1 / (2 * d2)))
    return None


def shifted_hurwitz_on_interval(
    robot: Robot, gains: Gains, interval: StiffnessInterval, a: float, *, exact: bool = True
) -> bool:
    """Decide whether every closed-loop root lies left of ``-a`` for every K in the interval.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    a : float
        Decay rate to test, 1/s.
    exact : bool, optional
        Use exact rational arithmetic (default). ``False`` uses floats, for speed.

    Returns
    -------
    bool
        True iff ``P_K(s - a)`` is Hurwitz for all K in ``[K_min, K_max]``.
    """
    lo, hi = _data(robot, gains, interval, exact)
    return _failure(lo, hi, mpq(a) if exact else float(a)) is None


def float_decay_rate(
    robot: Robot,
    gains: Gains,
    interval: StiffnessInterval,
    *,
    lower: float,
    upper: float,
    iterations: int = 45,
) -> float:
    """Worst-case decay rate by floating-point bisection inside ``[lower, upper]``: fast, *not*
    a certificate (use :func:`certify_interval` for the numbers you report).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    lower, upper : float
        Bracket, 1/s. If the test fails at ``lower``, ``lower - |lower|`` is returned.
    iterations : int, optional
        Bisection steps (default 45).

    Returns
    -------
    float
        The lower end of the final bracket, 1/s.
    """
    lo, hi = _data(robot, gains, interval, exact=False)
    if _failure(lo, hi, lower) is not None:
        return lower - abs(lower)
    return _bisect(lo, hi, lower, upper, rtol=0.0, max_iter=iterations)[0]


def _passes_float(lo: tuple, hi: tuple, a: float) -> bool:
    """``_failure(lo, hi, a) is None`` for floats, inlined (the bisection's inner loop): the
    same expressions in the same order as :func:`shift_coefficients` and :func:`d3_quadratic`,
    so the same decisions to the last bit."""
    c3, c2, c1, c0 = lo
    q3 = c3 - 4 * a
    if q3 <= 0:
        return False
    A2 = c2 - 3 * a * c3 + 6 * a * a
    A1 = c1 - 2 * a * c2 + 3 * a * a * c3 - 4 * a * a * a
    A0 = c0 - a * c1 + a * a * c2 - a * a * a * c3 + a * a * a * a
    if A2 <= 0 or A1 <= 0 or A0 <= 0:
        return False
    h3, h2, h1, h0 = hi
    p2 = h2 - 3 * a * h3 + 6 * a * a
    p1 = h1 - 2 * a * h2 + 3 * a * a * h3 - 4 * a * a * a
    p0 = h0 - a * h1 + a * a * h2 - a * a * a * h3 + a * a * a * a
    if p2 <= 0 or p1 <= 0 or p0 <= 0:
        return False
    B2, B1, B0 = p2 - A2, p1 - A1, p0 - A0
    d0 = q3 * A2 * A1 - A1 * A1 - q3 * q3 * A0
    d1 = q3 * (A2 * B1 + B2 * A1) - 2 * A1 * B1 - q3 * q3 * B0
    d2 = q3 * B2 * B1 - B1 * B1
    if d0 <= 0 or d0 + d1 + d2 <= 0:
        return False
    return not (d2 > 0 and 0 < -d1 < 2 * d2 and 4 * d0 * d2 - d1 * d1 <= 0)


def _bisect(lo: tuple, hi: tuple, a_lo: float, a_hi: float, *, rtol: float,
            max_iter: int) -> tuple[float, float]:
    """Float bisection of the shift: the test passes at ``a_lo`` and fails at ``a_hi``."""
    for _ in range(max_iter):
        if a_hi - a_lo <= rtol * max(abs(a_lo), abs(a_hi), 1e-300):
            break
        mid = 0.5 * (a_lo + a_hi)
        if _passes_float(lo, hi, mid):
            a_lo = mid
        else:
            a_hi = mid
    return a_lo, a_hi


@dataclass(frozen=True, slots=True)
class IntervalCertificate:
    """Proven bracket on the worst-case decay rate of fixed gains over a stiffness interval.

    Parameters
    ----------
    loop : Loop
        The loop the proof is about (its parameters' exact binary values were used).
    gains : Gains
        The gains certified (their exact binary values).
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    decay_rate : float
        Certified decay rate, 1/s: the exact test proved every root left of ``-decay_rate``
        for every K in the interval. Negative when the loop is not robustly stable.
    refuted_rate : float
        A rate the exact test refuted, 1/s: some K has a root at or right of ``-refuted_rate``.
        The true worst-case decay rate lies in ``[decay_rate, refuted_rate)``.
    worst_case_K : float
        Stiffness where the test at ``refuted_rate`` fails, N m/rad.
    binding : str
        Hurwitz condition that fails there: ``"q<i>"`` (the coefficient of ``s^i``) or
        ``"D<k>"`` (the Hurwitz determinant of order k; ``"D3"`` for the quartic).
    upper_bound : float or None
        The proven bound on any gains' rate on this interval, 1/s (``w(K_min)`` for the paper's
        loop; :meth:`synth.model.loop.Loop.decay_bound`); None where none is proven.
    method : str, optional
        :data:`METHOD` (the quartic fast path) or :data:`GENERIC_METHOD`.
    """

    loop: Loop
    gains: Gains
    interval: StiffnessInterval
    decay_rate: float
    refuted_rate: float
    worst_case_K: float
    binding: str
    upper_bound: float | None
    method: str = METHOD

    @property
    def robot(self) -> Robot:
        """The robot of the loop."""
        return self.loop.robot

    @property
    def robustly_stable(self) -> bool:
        """Whether the gains are proven to stabilise every K in the interval."""
        return self.decay_rate > 0.0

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


def _root_radius(lo: tuple, hi: tuple) -> float:
    """Cauchy bound on the root modulus, valid for every K in the interval."""
    return 1.0 + max(max(abs(x), abs(y)) for x, y in zip(lo, hi, strict=True))


def float_interval_rate(loop: Loop, gains: Gains, interval: StiffnessInterval, *,
                        rtol: float = 1e-13, max_iter: int = 200) -> float:
    """The float stage of :func:`certify_interval` alone: the rate it proposes before the exact
    test confirms it (the same bisection, so the same number whenever the exact test agrees,
    which it does unless rounding misled the float test). Not a certificate: a starting value
    for searches. Loops other than the paper's quartic get the certificate's rate.

    Parameters
    ----------
    loop : Loop
        The loop.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval; ``K_min`` must exceed Mgl.
    rtol : float, optional
        Relative width of the final bracket (default 1e-13, as :func:`certify_interval`).
    max_iter : int, optional
        Bisection steps at most (default 200).

    Returns
    -------
    float
        The rate, 1/s.
    """
    loop.check_feasible(interval)
    if not loop.quartic:
        return certify_interval(loop, gains, interval, rtol=rtol, max_iter=max_iter).decay_rate
    robot = loop.robot
    lo_f, hi_f = _data(robot, gains, interval, exact=False)
    return _bisect(lo_f, hi_f, -_root_radius(lo_f, hi_f), robot.foot_mode(interval.K_min),
                   rtol=rtol, max_iter=max_iter)[0]


def certify_interval(
    plant: Robot | Loop,
    gains: Gains,
    interval: StiffnessInterval,
    *,
    rtol: float = 1e-13,
    max_iter: int = 200,
    path: str = "auto",
) -> IntervalCertificate:
    """Certify the worst-case decay rate of ``gains`` over ``interval`` exactly.

    Bisection on the shift ``a`` uses the floating-point test; the lower end is then confirmed,
    and the upper end refuted, in exact rational arithmetic. If rounding made the float test
    wrong, the bracket is widened until the exact test agrees.

    Parameters
    ----------
    plant : Robot or Loop
        The loop (a Robot stands for the paper's loop of that robot).
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval; ``K_min`` must exceed Mgl.
    rtol : float, optional
        Relative width of the final bracket (default 1e-13).
    max_iter : int, optional
        Bisection steps at most (default 200).
    path : {"auto", "quartic", "generic"}, optional
        ``"auto"`` (default) takes the quartic D3 fast path for the paper's loop and the
        any-order test otherwise; ``"generic"`` forces the any-order test (for checks).

    Returns
    -------
    IntervalCertificate
        The proven bracket, the worst-case K and the binding condition.

    Raises
    ------
    InfeasibleIntervalError
        If ``K_min <= Mgl``.
    CertificateError
        If the exact test cannot confirm any bracket (it should never happen).
    """
    loop = as_loop(plant)
    if path not in ("auto", "quartic", "generic"):
        raise ParameterError(f"path must be 'auto', 'quartic' or 'generic', got {path!r}.")
    if path == "quartic" and not loop.quartic:
        raise ParameterError(f"the quartic path needs the paper's loop, got {loop.model.name!r}.")
    loop.check_feasible(interval)
    if path == "generic" or not loop.quartic:
        return _certify_generic(loop, gains, interval, rtol=rtol, max_iter=max_iter)
    robot = loop.robot
    w = robot.foot_mode(interval.K_min)
    lo_f, hi_f = _data(robot, gains, interval, exact=False)
    a_lo, a_hi = _bisect(lo_f, hi_f, -_root_radius(lo_f, hi_f), w, rtol=rtol, max_iter=max_iter)
    lo_x, hi_x = _data(robot, gains, interval, exact=True)
    width = max(a_hi - a_lo, rtol * max(abs(a_lo), 1e-300))
    for _ in range(60):
        if _failure(lo_x, hi_x, mpq(a_lo)) is None:
            break
        a_lo -= width
        width *= 2.0
    else:
        raise CertificateError(
            "the exact test could not confirm any decay rate for gains "
            f"{gains.as_tuple()!r}; please report this case."
        )
    width = max(a_hi - a_lo, rtol * max(abs(a_hi), 1e-300))
    for _ in range(60):
        fail = _failure(lo_x, hi_x, mpq(a_hi))
        if fail is not None:
            break
        a_hi += width
        width *= 2.0
    else:
        raise CertificateError(
            f"the exact test could not refute any decay rate for gains {gains.as_tuple()!r}."
        )
    binding, t = fail
    if binding == "q3":
        worst_K = interval.K_min
    else:
        worst_K = interval.K_min + t * (interval.K_max - interval.K_min)
    return IntervalCertificate(
        loop=loop,
        gains=gains,
        interval=interval,
        decay_rate=float(a_lo),
        refuted_rate=float(a_hi),
        worst_case_K=float(worst_K),
        binding=binding,
        upper_bound=w,
    )


# --------------------------------------------------------------------------------------------
# Any order: Hurwitz at K_min, and no root of q_0 or Delta_(n-1) in the interval
# --------------------------------------------------------------------------------------------


def _fmpq(x: float) -> Any:
    from flint import fmpq

    return fmpq(*float(x).as_integer_ratio())


class _GenericData:
    """The characteristic coefficients of fixed gains as polynomials in the normalised stiffness
    ``t = (K - K_min)/(K_max - K_min)``: exact (python-flint) and at float Chebyshev nodes."""

    def __init__(self, loop: Loop, gains: Gains, interval: StiffnessInterval) -> None:
        from flint import fmpq_poly

        self.loop, self.gains, self.interval = loop, gains, interval
        self.n = loop.order
        lo, hi = interval.K_min, interval.K_max
        self.nominal = lo == hi
        T = fmpq_poly([0, 1])
        K_exact = _fmpq(lo) + (_fmpq(hi) - _fmpq(lo)) * T
        self.exact = tuple(fmpq_poly(c) if not isinstance(c, fmpq_poly) else c
                           for c in loop.numerators(gains, K_exact, convert=_fmpq))
        d = max(c.degree() for c in self.exact)
        self.linear_in_K = d <= 1
        self.degree = max(d, 0) * max(self.n - 1, 1)  # bound on deg Delta_(n-1) in t
        m = 1 if self.nominal else max(self.degree + 1, 2)
        # Chebyshev-Lobatto nodes in [0, 1] (both ends included), and the matrix taking values
        # at them to power coefficients in t
        j = np.arange(m)
        self.nodes = 0.5 - 0.5 * np.cos(np.pi * j / (m - 1)) if m > 1 else np.array([0.0])
        if m > 1:
            self.nodes[0], self.nodes[-1] = 0.0, 1.0
        self.V_inv = np.linalg.inv(np.vander(self.nodes, m, increasing=True)) if m > 1 else None
        Ks = lo + (hi - lo) * self.nodes
        if m > 1:
            Ks[0], Ks[-1] = lo, hi
        self.C_nodes = self._float_coefficients(Ks)
        self.C_lo, self.C_hi = self.C_nodes[0], self.C_nodes[-1]
        self._index: dict[int, np.ndarray] = {}
        self._pw = np.arange(m)
        self._G = self._GRID[:, None] ** self._pw[None, :]

    def _float_coefficients(self, Ks: np.ndarray) -> np.ndarray:
        c = self.loop.numerators(self.gains, Ks)
        return np.stack([np.broadcast_to(np.asarray(ci, float), Ks.shape) for ci in c], axis=-1)

    # floating point ---------------------------------------------------------------------

    def _hurwitz_index(self, k: int) -> np.ndarray:
        if k not in self._index:
            i = np.arange(1, k + 1)[:, None]
            j = np.arange(1, k + 1)[None, :]
            m = 2 * j - i
            self._index[k] = np.where((m >= 0) & (m <= self.n), m, self.n + 1)
        return self._index[k]

    def margins(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A continuous float margin for each shift of ``a``: positive iff (up to rounding) the
        shifted polynomial is Hurwitz on the whole interval; and the t where it is smallest.

        The margin is the smallest of: the coefficients at ``K_min``, the Hurwitz minors
        ``Delta_(n-3), Delta_(n-5), ...`` at ``K_min``, and the minima over the interval of the
        constant coefficient and of ``Delta_(n-1)``, each over a magnitude of its terms."""
        a = np.atleast_1d(np.asarray(a, dtype=float))
        n = self.n
        S = taylor_shift_matrix(n, a)  # (B, n+1, n+1)
        Q = np.einsum("bij,mj->bmi", S, self.C_nodes)  # (B, m, n+1); node 0 is K_min
        sc = np.einsum("bij,mj->bmi", np.abs(S), np.abs(self.C_nodes)).max(axis=1) + 1e-300
        out = np.min(Q[:, 0, 1:] / sc[:, 1:], axis=1)
        where = np.zeros_like(a)
        if n < 2:
            return out, where
        idx = self._hurwitz_index(n - 1)
        pad = np.zeros((len(a), Q.shape[1], 1))
        H = np.concatenate([Q, pad], axis=-1)[..., idx]  # (B, m, n-1, n-1)
        rows = np.concatenate([sc, pad[:, 0]], axis=-1)[..., idx].sum(axis=-1)  # (B, n-1)
        for k in range(n - 3, 1, -2):  # the other Lienard-Chipart minors, at K_min
            minor = np.linalg.det(H[:, 0, :k, :k]) / np.prod(rows[:, :k], axis=1)
            out = np.minimum(out, minor)
        dets = np.linalg.det(H) / np.prod(rows, axis=1)[:, None]  # (B, m)
        if self.nominal:
            return np.minimum(out, dets[:, 0]), where
        if self.linear_in_K:
            m0 = np.minimum(Q[:, 0, -1], Q[:, -1, -1]) / sc[:, -1]
            t0 = np.where(Q[:, 0, -1] <= Q[:, -1, -1], 0.0, 1.0)
        else:
            m0, t0 = self._poly_min(Q[:, :, -1] / sc[:, -1:])
        m1, t1 = self._poly_min(dets)
        for m_, t_ in ((m0, t0), (m1, t1)):
            better = m_ < out
            out = np.where(better, m_, out)
            where = np.where(better, t_, where)
        return out, where

    def margin(self, a: float) -> tuple[float, float]:
        """:meth:`margins` of one shift."""
        m, t = self.margins(np.array([a]))
        return float(m[0]), float(t[0])

    _GRID = np.linspace(0.0, 1.0, 65)

    def _poly_min(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smallest value on [0, 1] (and where) of the polynomials interpolating each row of
        ``values`` at the nodes: a grid, then Newton steps on the derivative."""
        c = values @ self.V_inv.T  # ascending power coefficients, (B, m)
        m = c.shape[1]
        pw = self._pw
        v = c @ self._G.T  # on the grid, (B, G)
        i = np.argmin(v, axis=1)
        rows = np.arange(len(c))
        vmin = v[rows, i]
        if m <= 2:  # affine: the grid's ends are exact
            return vmin, self._GRID[i]
        t = self._GRID[i]
        d1 = c[:, 1:] * pw[1:]
        d2 = d1[:, 1:] * pw[1:-1]
        for _ in range(3):
            T = t[:, None] ** pw[None, :-1]
            p1 = np.einsum("bi,bi->b", d1, T)
            p2 = np.einsum("bi,bi->b", d2, T[:, :-1])
            ok = p2 > 0
            t = np.clip(t - np.where(ok, p1 / np.where(ok, p2, 1.0), 0.0), 0.0, 1.0)
        vt = np.einsum("bi,bi->b", c, t[:, None] ** pw[None, :])
        better = vt < vmin
        return np.where(better, vt, vmin), np.where(better, t, self._GRID[i])

    # exact ------------------------------------------------------------------------------

    def failure(self, a: float) -> tuple[str, float] | None:
        """None if the exact test proves ``P_K(s - a)`` Hurwitz for every K of the interval;
        else the failing condition and the t in [0, 1] near which it fails."""
        from flint import fmpq

        q = taylor_shift(self.exact, _fmpq(a))
        q_lo = [c(fmpq(0)) for c in q]
        if not q_lo[0] > 0:
            return (f"q{self.n}", 0.0)
        fail = lienard_chipart_failure(q_lo)
        if fail is not None:
            return (fail, 0.0)
        if self.nominal:
            return None
        if has_root_in(q[0]):
            return (f"q{self.n}", 0.0)
        if has_root_in(q[-1]):
            c0, c1 = float(q[-1](fmpq(0))), float(q[-1](fmpq(1)))
            return ("q0", 0.0 if c0 <= c1 else 1.0)
        delta = hurwitz_determinant(list(q), self.n - 1, divide=lambda x, y: x // y)
        if has_root_in(delta):
            return (f"D{self.n - 1}", self._worst_t(a))
        return None

    def refutes_at(self, a: float, t: float) -> str | None:
        """The Lienard-Chipart condition of ``P_K(s - a)`` that fails at the one stiffness
        ``K(t)`` (exact rationals), or None if it holds there: a cheap exact refutation."""
        from flint import fmpq

        tq = _fmpq(min(max(float(t), 0.0), 1.0))
        q = taylor_shift(tuple(c(tq) if hasattr(c, "degree") else fmpq(c) for c in self.exact),
                         _fmpq(a))
        if not q[0] > 0:
            return f"q{self.n}"
        return lienard_chipart_failure(list(q))

    def _worst_t(self, a: float) -> float:
        """Where ``Delta_(n-1)`` of the shift ``a`` is smallest on [0, 1]."""
        S = taylor_shift_matrix(self.n, np.array([a]))
        Q = np.einsum("bij,mj->bmi", S, self.C_nodes)
        idx = self._hurwitz_index(self.n - 1)
        H = np.concatenate([Q, np.zeros((1, Q.shape[1], 1))], axis=-1)[..., idx]
        dets = np.linalg.det(H)
        return float(self._poly_min(dets / (np.max(np.abs(dets)) + 1e-300))[1][0])


def _search(margins: Any, a_lo: float, a_hi: float, *, rtol: float, max_iter: int,
            batch: int = 32, guess: float | None = None) -> tuple[float, float, float]:
    """Batched search for the sign change of ``margins`` (positive at ``a_lo``, not positive
    at ``a_hi``): each round evaluates ``batch`` shifts inside the bracket at once, evenly
    spaced, or, once the margins around the change are known, tightly around their linear
    interpolation (the margin is smooth in the shift; ``guess`` is a first one). Returns the
    final bracket and the t where the margin of its upper end is smallest (NaN if never
    evaluated)."""
    t_hi = math.nan
    for _ in range(max_iter):
        tol = rtol * max(abs(a_lo), abs(a_hi), 1e-300)
        if a_hi - a_lo <= tol:
            break
        if guess is not None and a_lo < guess < a_hi:
            offsets = 0.45 * tol * np.array([-8.0, -4.0, -2.0, -1.0, 1.0, 2.0, 4.0, 8.0])
            xs = np.unique(np.clip(guess + offsets, a_lo, a_hi))
            xs = xs[(xs > a_lo) & (xs < a_hi)]
            if not len(xs):
                xs = np.linspace(a_lo, a_hi, batch + 2)[1:-1]
        else:
            xs = np.linspace(a_lo, a_hi, batch + 2)[1:-1]
        m, where = margins(xs)
        ok = m > 0
        bad = np.nonzero(~ok)[0]
        first_bad = int(bad[0]) if len(bad) else len(xs)
        guess = None
        if first_bad > 0:
            a_lo = float(xs[first_bad - 1])
        if first_bad < len(xs):
            a_hi, t_hi = float(xs[first_bad]), float(where[first_bad])
            if first_bad > 0:
                m0, m1 = float(m[first_bad - 1]), float(m[first_bad])
                if m0 > m1:
                    guess = a_lo + (a_hi - a_lo) * m0 / (m0 - m1)
        elif len(xs) >= 2 and m[-2] > m[-1]:  # the change lies above the last shift: extrapolate
            guess = float(xs[-1] + (xs[-1] - xs[-2]) * m[-1] / (m[-2] - m[-1]))
    return a_lo, a_hi, t_hi


def _bracket(margins: Any, est: float, step: float, radius: float
             ) -> tuple[float, float, float | None]:
    """A bracket around the sign change of ``margins`` near ``est``, in one batched call (and
    more while the change lies outside), and the linear interpolation of the change inside it
    (None if unknown)."""
    offsets = step * np.concatenate([-(4.0 ** np.arange(16))[::-1], [0.0], 4.0 ** np.arange(16)])
    for _ in range(4):
        xs = np.clip(est + offsets, -radius, radius)
        m = margins(xs)[0]
        ok = m > 0
        bad = np.nonzero(~ok)[0]
        if len(bad) and bad[0] > 0:
            i = int(bad[0])
            m0, m1 = float(m[i - 1]), float(m[i])
            guess = (float(xs[i - 1] + (xs[i] - xs[i - 1]) * m0 / (m0 - m1))
                     if m0 > m1 and math.isfinite(m0 - m1) else None)
            return float(xs[i - 1]), float(xs[i]), guess
        if not len(bad):  # passes everywhere up to the radius: should not happen
            est, step = est + offsets[-1], step * 4.0**16
        else:  # fails everywhere down to -radius
            return -radius, float(xs[0]), None
    return -radius, radius, None


def _certify_generic(loop: Loop, gains: Gains, interval: StiffnessInterval, *, rtol: float,
                     max_iter: int) -> IntervalCertificate:
    data = _GenericData(loop, gains, interval)

    scale = loop.rate_scale(interval)
    radius = 1.0 + float(np.max(np.abs(np.vstack([data.C_lo, data.C_hi])[:, 1:]
                                       / np.vstack([data.C_lo, data.C_hi])[:, :1])))
    # the float search: bracket from the roots at the nodes, then a secant search on the margin
    from synth.model.loop import decay_rates_of, polynomial_roots

    grid = interval.K_min + (interval.K_max - interval.K_min) * np.linspace(0.0, 1.0, 33)
    est = float(np.min(decay_rates_of(polynomial_roots(data._float_coefficients(grid)))))
    a_lo, a_hi, guess = _bracket(data.margins, est, 1e-9 * (abs(est) + scale), radius)
    a_lo, a_hi, t_hi = _search(data.margins, a_lo, a_hi, rtol=rtol, max_iter=max_iter,
                               guess=guess)
    # the exact test: confirm the lower end, refute the upper end
    width = max(a_hi - a_lo, rtol * max(abs(a_lo), 1e-300))
    for _ in range(60):
        if data.failure(a_lo) is None:
            break
        a_lo -= width
        width *= 2.0
    else:
        raise CertificateError(
            "the exact test could not confirm any decay rate for gains "
            f"{gains.as_tuple()!r}; please report this case.")
    width = max(a_hi - a_lo, rtol * max(abs(a_hi), 1e-300))
    # the cheap exact refutation first: the full test at the one K where the float margin of
    # a_hi is smallest (a refutation at one K refutes the interval)
    if not math.isfinite(t_hi):
        t_hi = data.margin(a_hi)[1]
    cond = data.refutes_at(a_hi, t_hi)
    fail = (cond, t_hi) if cond is not None else None
    for _ in range(60):
        if fail is not None:
            break
        fail = data.failure(a_hi)
        if fail is not None:
            break
        a_hi += width
        width *= 2.0
    if fail is None:
        raise CertificateError(
            f"the exact test could not refute any decay rate for gains {gains.as_tuple()!r}.")
    binding, t = fail
    worst_K = interval.K_min + t * (interval.K_max - interval.K_min)
    return IntervalCertificate(
        loop=loop, gains=gains, interval=interval, decay_rate=float(a_lo),
        refuted_rate=float(a_hi), worst_case_K=float(min(max(worst_K, interval.K_min),
                                                           interval.K_max)),
        binding=binding, upper_bound=loop.decay_bound(interval), method=GENERIC_METHOD)
