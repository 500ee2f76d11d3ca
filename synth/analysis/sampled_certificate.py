"""Rigorous certificate of the sampled-data loop over a stiffness interval (ball arithmetic).

Claim certified: for every K in ``[K_min, K_max]``, every eigenvalue z of the sampled closed
loop ``Phi_cl(K)`` (:mod:`synth.model.sampled`) satisfies ``|z| < r = exp(-alpha T)``. The
reported ``decay_rate`` is that ``alpha``; ``alpha <= 0`` means not certified stable.

Method (``METHOD``):

1. **Enclosure.** The K interval is split into pieces; on each piece K is an arb ball and the
   delta-form matrix ``G = (Phi_cl - I)/T`` is enclosed with python-flint's ``arb_mat``: the
   matrix exponential of the Van Loan block ``[[A, I], [0, 0]] t`` is rigorous (Arb's
   exponential has guaranteed error bounds and the inclusion property: the output ball
   contains ``exp`` of every matrix inside the input balls), and so are the products and the
   characteristic polynomial ``g(w) = det(w I - G)``. Robot parameters, gains, T and d enter as
   their exact binary values.
2. **Schur test via a bilinear map.** ``|z| < r`` iff ``Re s < 0`` for ``s = (z - r)/(z + r)``.
   With ``z = 1 + T w`` and ``sigma = 2 s / T``, the polynomial
   ``h(sigma) = (1 - T sigma/2)^5 g(w(sigma))``, ``w = ((1 - T beta/2) sigma - beta) /
   (1 - T sigma/2)``, ``beta = -expm1(-alpha T)/T``, has its roots left of the imaginary axis
   iff every z lies inside the radius r (and ``h`` keeps degree 5). The map is close to the
   shift ``sigma = w + alpha``, so no cancellation arises as T -> 0.
3. **Lienard-Chipart on ball coefficients.** ``h`` (quintic) is Hurwitz iff all coefficients
   have the sign of the leading one and the Hurwitz determinants ``D2, D4 > 0``. Evaluated in
   ball arithmetic, "> 0" means the whole ball is positive, so the conclusion holds for every
   polynomial in the coefficient enclosure, hence for every K of the piece. A piece whose test
   is undecided is split in two (refinement where the test fails); a piece where some
   condition is proven negative *refutes* the rate.
4. **Bisection on alpha.** Floating-point eigenvalues on a K grid (screening) give a candidate;
   the rigorous test confirms the lower end of the final bracket and refutes the upper end
   (at a single K, as a point ball). Enclosures of ``g`` do not depend on alpha and are
   cached across bisection steps.

No claim rests on sampling: the grid only chooses which alpha to test.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from synth.errors import CertificateError, ParameterError
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.sampled import (
    _assemble,
    _scales,
    plant_entries,
    sampled_decay_rate,
    sampled_decay_rates,
)
from synth.problem.implementation import Implementation

try:  # python-flint: Arb ball arithmetic (a dependency; imported here, not in hot loops)
    from flint import arb, arb_mat, arb_poly, ctx
except ImportError:  # pragma: no cover - reported when the certificate is used
    arb = arb_mat = arb_poly = ctx = None

__all__ = [
    "METHOD",
    "PeriodBracket",
    "SampledAnalysis",
    "SampledCertificate",
    "analyze_sampled",
    "certify_sampled",
    "max_stable_period",
    "screen_sampled",
]

METHOD = "arb-ball-expm+bilinear+lienard-chipart"
"""Name of the method: Arb ball enclosure of the exact discretisation over K pieces, bilinear
map of the radius-r disk to the left half plane, Lienard-Chipart on ball coefficients."""

_PREC = 64
_SCREEN = 96
_MAX_PIECES = 6000
_PIECE_BUDGET = 8000  # per certify_sampled or max_stable_period call: bounded time
_SPENT: list[int] = []  # pieces spent by the call in progress (a stack: calls may nest)
_MIN_REL_WIDTH = 2.0**-36


def _arb(x: Any) -> Any:
    return x if isinstance(x, arb) else arb(x)


def _split(X: Any, r0: int, r1: int, c0: int, c1: int) -> Any:
    Y = arb_mat(r1 - r0, c1 - c0)
    for i in range(r0, r1):
        for j in range(c0, c1):
            Y[i - r0, j - c0] = X[i, j]
    return Y


def _join(grid: list[list[Any]]) -> Any:
    rows = [line[0].nrows() for line in grid]
    cols = [blk.ncols() for blk in grid[0]]
    Y = arb_mat(sum(rows), sum(cols))
    r = 0
    for i, line in enumerate(grid):
        c = 0
        for j, blk in enumerate(line):
            for p in range(rows[i]):
                for q in range(cols[j]):
                    Y[r + p, c + q] = blk[p, q]
            c += cols[j]
        r += rows[i]
    return Y


def _eye(n: int) -> Any:
    X = arb_mat(n, n)
    for i in range(n):
        X[i, i] = 1
    return X


class _ArbOps:
    """python-flint back end of :func:`synth.model.sampled._assemble` (rigorous balls)."""

    const = staticmethod(_arb)
    eye = staticmethod(_eye)
    block = staticmethod(_split)
    stack = staticmethod(_join)

    @staticmethod
    def mat(rows: list[list[Any]]) -> Any:
        return arb_mat([[_arb(x) for x in row] for row in rows])

    @staticmethod
    def zeros(r: int, c: int) -> Any:
        return arb_mat(r, c)

    @staticmethod
    def add(X: Any, Y: Any) -> Any:
        return X + Y

    @staticmethod
    def scale(X: Any, t: Any) -> Any:
        return X * t

    @staticmethod
    def mul(X: Any, Y: Any) -> Any:
        return X * Y

    @staticmethod
    def expm(X: Any) -> Any:
        return X.exp()

    @staticmethod
    def vanloan(A: Any, t: Any) -> tuple[Any, Any]:
        n = A.nrows()
        V = arb_mat(2 * n, 2 * n)
        for i in range(n):
            for j in range(n):
                x = A[i, j]
                if not x.is_zero():
                    V[i, j] = x * t
            V[i, n + i] = t
        X = V.exp()
        return _split(X, 0, n, 0, n), _split(X, 0, n, n, 2 * n)


class _Dual:
    """A ball and its derivative with respect to K (forward mode)."""

    __slots__ = ("d", "x")

    def __init__(self, x: Any, d: Any) -> None:
        self.x, self.d = x, d

    def __neg__(self) -> _Dual:
        return _Dual(-self.x, -self.d)

    def __add__(self, o: Any) -> _Dual:
        if isinstance(o, _Dual):
            return _Dual(self.x + o.x, self.d + o.d)
        return _Dual(self.x + o, self.d)

    __radd__ = __add__

    def __sub__(self, o: Any) -> _Dual:
        return self + (-o)

    def __rsub__(self, o: Any) -> _Dual:
        return (-self) + o

    def __mul__(self, o: Any) -> _Dual:
        if isinstance(o, _Dual):
            return _Dual(self.x * o.x, self.x * o.d + self.d * o.x)
        return _Dual(self.x * o, self.d * o)

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> _Dual:
        if isinstance(o, _Dual):
            raise TypeError("division by a K-dependent quantity is not needed here")
        return _Dual(self.x / o, self.d / o)


class _DualOps:
    """Back end of :func:`synth.model.sampled._assemble` on (value, d/dK) pairs of ball
    matrices; the exponential's derivative is the Van Loan block ``exp([[V, dV], [0, V]])``."""

    @staticmethod
    def const(x: Any) -> _Dual:
        if isinstance(x, _Dual):
            return x
        return _Dual(_arb(x), _arb(0.0))

    @staticmethod
    def mat(rows: list[list[Any]]) -> tuple[Any, Any]:
        rows = [[_DualOps.const(x) for x in row] for row in rows]
        return (arb_mat([[x.x for x in row] for row in rows]),
                arb_mat([[x.d for x in row] for row in rows]))

    @staticmethod
    def eye(n: int) -> tuple[Any, Any]:
        return _eye(n), arb_mat(n, n)

    @staticmethod
    def zeros(r: int, c: int) -> tuple[Any, Any]:
        return arb_mat(r, c), arb_mat(r, c)

    @staticmethod
    def add(X: tuple, Y: tuple) -> tuple[Any, Any]:
        return X[0] + Y[0], X[1] + Y[1]

    @staticmethod
    def scale(X: tuple, t: Any) -> tuple[Any, Any]:
        if isinstance(t, _Dual):
            return X[0] * t.x, X[1] * t.x + X[0] * t.d
        return X[0] * t, X[1] * t

    @staticmethod
    def mul(X: tuple, Y: tuple) -> tuple[Any, Any]:
        return X[0] * Y[0], X[0] * Y[1] + X[1] * Y[0]

    @staticmethod
    def expm(X: tuple) -> tuple[Any, Any]:
        n = X[0].nrows()
        E = _join([[X[0], X[1]], [arb_mat(n, n), X[0]]]).exp()
        return _split(E, 0, n, 0, n), _split(E, 0, n, n, 2 * n)

    @staticmethod
    def block(X: tuple, r0: int, r1: int, c0: int, c1: int) -> tuple[Any, Any]:
        return _split(X[0], r0, r1, c0, c1), _split(X[1], r0, r1, c0, c1)

    @staticmethod
    def vanloan(A: tuple, t: Any) -> tuple[tuple[Any, Any], tuple[Any, Any]]:
        # exp of [[V, dV], [0, V]] with V = [[A t, I t], [0, 0]]: blocks of e^{At}, W(t) and
        # their K-derivatives
        n = A[0].nrows()
        m = 2 * n
        V = arb_mat(2 * m, 2 * m)
        for i in range(n):
            for j in range(n):
                x, dx = A[0][i, j], A[1][i, j]
                if not x.is_zero():
                    V[i, j] = x * t
                    V[m + i, m + j] = x * t
                if not dx.is_zero():
                    V[i, m + j] = dx * t
            V[i, n + i] = t
            V[m + i, m + n + i] = t
        X = V.exp()
        return ((_split(X, 0, n, 0, n), _split(X, 0, n, m, m + n)),
                (_split(X, 0, n, n, m), _split(X, 0, n, m + n, 2 * m)))

    @staticmethod
    def stack(grid: list[list[tuple]]) -> tuple[Any, Any]:
        return (_join([[b[0] for b in line] for line in grid]),
                _join([[b[1] for b in line] for line in grid]))


def _ball(lo: float, hi: float) -> Any:
    return arb(lo) if lo == hi else arb(lo).union(arb(hi))


def _balance(X: Any, dvec: tuple[float, ...]) -> Any:
    """``D^-1 X D`` for ``D = diag(dvec)`` (powers of two: exact)."""
    n = X.nrows()
    Y = X * 1
    for i in range(n):
        for j in range(n):
            if dvec[j] != dvec[i]:
                Y[i, j] = X[i, j] * (dvec[j] / dvec[i])
    return Y


def _dual_charpoly(X: Any, dX: Any) -> tuple[list[Any], list[Any]]:
    """Faddeev-LeVerrier on (value, derivative) ball matrices: coefficients low to high."""
    n = X.nrows()
    N, dN = _eye(n), X * 0
    c, dc = [_arb(1.0)], [_arb(0.0)]
    for k in range(1, n + 1):
        MN = X * N
        dMN = X * dN + dX * N
        ck = -MN.trace() / k
        dck = -dMN.trace() / k
        c.append(ck)
        dc.append(dck)
        N = MN + _eye(n) * ck
        dN = dMN + _eye(n) * dck
    return c[::-1], dc[::-1]


class _Enclosure:
    """Ball data of one problem: robot, gains and implementation as exact arb points."""

    def __init__(self, robot: Robot, gains: Gains, interval: StiffnessInterval,
                 implementation: Implementation) -> None:
        from scipy.linalg import matrix_balance

        from synth.model.sampled import sampled_delta_matrix

        self.robot = robot
        self.p = tuple(arb(x) for x in (robot.M, robot.g, robot.l, robot.J1, robot.J2))
        self.T = arb(implementation.period)
        self.d = arb(implementation.delay)
        self.Tmd = self.T - self.d
        self.zero = implementation.delay == 0.0
        self.full = implementation.delay == implementation.period
        self.n = 4 if self.zero else 5
        K_ref = math.sqrt(interval.K_min * interval.K_max)
        self.s = _scales(robot, K_ref)
        f1, f2, k = (arb(x) for x in gains.as_tuple())
        v = arb_mat(1, 5)
        v[0, 0] = k * f1 * self.s[0]
        v[0, 1] = k * f2 * self.s[1]
        v[0, 2] = k * self.s[2]
        self.v = v
        G = sampled_delta_matrix(robot, gains, K_ref, implementation)
        _, (D, _) = matrix_balance(G, permute=False, separate=True)
        self.dvec = tuple(float(x) for x in D)
        self.cache: dict[tuple[float, float], list[Any]] = {}

    def _G(self, ops: Any, K: Any) -> Any:
        a = plant_entries(*self.p, K)
        M0, gv, _, _ = _assemble(ops, a, self.s, self.T, self.d, self.Tmd, self.zero, self.full,
                                 want_phi=False)
        n = 4 if self.zero else 5  # delay 0: the held input adds the exact eigenvalue z = 0
        if ops is _ArbOps:
            return _balance(_split(M0 - gv * self.v, 0, n, 0, n), self.dvec[:n])
        G, dG = _DualOps.add(M0, _DualOps.scale(_DualOps.mul(gv, (self.v, self.v * 0)),
                                                _arb(-1.0)))
        return (_balance(_split(G, 0, n, 0, n), self.dvec[:n]),
                _balance(_split(dG, 0, n, 0, n), self.dvec[:n]))

    def piece(self, lo: float, hi: float) -> tuple[Any, ...]:
        """``(g(m), g([lo, hi]), g'([lo, hi]), [lo, hi] - m)``: ball coefficients (low to high)
        of ``det(w I - G)`` at the midpoint m, and value and K-derivative enclosures over the
        piece (``None`` for a single K)."""
        key = (lo, hi)
        got = self.cache.get(key)
        if got is not None:
            return got
        if lo == hi:
            out = (self._G(_ArbOps, _arb(lo)).charpoly().coeffs(), None, None, None)
        else:
            m = 0.5 * (lo + hi)
            at_m = self._G(_ArbOps, _arb(m)).charpoly().coeffs()
            G, dG = self._G(_DualOps, _Dual(_ball(lo, hi), _arb(1.0)))
            c, dc = _dual_charpoly(G, dG)
            delta = _ball(lo, hi) - m
            # values over the piece: the mean-value form, intersected with the direct enclosure
            tight = []
            for x, naive, dx in zip(at_m, c, dc, strict=True):
                mv = x + dx * delta
                tight.append(mv.intersection(naive) if mv.overlaps(naive) else mv)
            out = (at_m, tight, dc, delta)
        self.cache[key] = out
        return out


def _mobius(T: Any, alpha: float, n: int) -> list[list[Any]]:
    """Matrix ``R`` with ``h_i = sum_j R[j][i] g_j`` (coefficients low to high) of
    ``h(sigma) = (1 - T sigma/2)^n g(w(sigma))`` (see the module docstring)."""
    beta = -(arb(-alpha) * T).expm1() / T
    P = arb_poly([-beta, 1 - T * beta / 2])
    Q = arb_poly([arb(1), -T / 2])
    Ppow = [arb_poly([1])]
    Qpow = [arb_poly([1])]
    for _ in range(n):
        Ppow.append(Ppow[-1] * P)
        Qpow.append(Qpow[-1] * Q)
    rows = []
    for j in range(n + 1):
        c = (Ppow[j] * Qpow[n - j]).coeffs()
        rows.append(c + [arb(0)] * (n + 1 - len(c)))
    return rows


def _apply(R: list[list[Any]], g: list[Any]) -> list[Any]:
    n = len(g) - 1
    return [sum((g[j] * R[j][i] for j in range(n + 1)), arb(0)) for i in range(n + 1)]


def _conditions(a: list[Any]) -> list[Any]:
    """Lienard-Chipart quantities of ``sum a_i sigma^i`` (degree 4 or 5), for any number type:
    the polynomial is Hurwitz iff all are positive, given a positive leading coefficient."""
    n = len(a) - 1
    c = [a[n - i] for i in range(n + 1)]  # c0 s^n + c1 s^(n-1) + ...
    if n == 4:
        d3 = c[1] * c[2] * c[3] - c[1] * c[1] * c[4] - c[0] * c[3] * c[3]
        return [*c[1:], d3]
    d2 = c[1] * c[2] - c[0] * c[3]
    e = c[1] * c[4] - c[0] * c[5]
    d4 = d2 * (c[3] * c[4] - c[2] * c[5]) - e * e
    return [*c[1:], d2, d4]


def _verdict(piece: tuple[Any, ...], R: list[list[Any]]) -> int:
    """+1 if proven Schur (radius r) on the whole piece, -1 if refuted, 0 undecided.

    Mean-value form on each Lienard-Chipart quantity ``q``: ``q(K) in q(m) + q'([K]) (K - m)``,
    with ``q'`` enclosed by forward-mode derivatives of ball arithmetic over the piece.
    """
    at_m, ball, dball, delta = piece
    h_m = _apply(R, at_m)
    lead = h_m[-1]
    if ball is not None:
        h_b = _apply(R, ball)
        dh_b = _apply(R, dball)
        lead_b = h_b[-1].intersection(lead + dh_b[-1] * delta) if h_b[-1].overlaps(
            lead + dh_b[-1] * delta) else lead + dh_b[-1] * delta
    else:
        lead_b = lead
    if lead_b > 0:
        sign = 1
    elif lead_b < 0:
        sign = -1
    else:
        return 0
    q_m = _conditions([sign * x for x in h_m])
    if ball is None:
        q = q_m
    else:
        duals = _conditions([_Dual(sign * x, sign * dx) for x, dx in zip(h_b, dh_b,
                                                                          strict=True)])
        q = []
        for qm, qd in zip(q_m, duals, strict=True):
            mv = qm + qd.d * delta
            q.append(mv.intersection(qd.x) if mv.overlaps(qd.x) else mv)
    if all(x > 0 for x in q):
        return 1
    if any(x < 0 for x in q):
        return -1
    return 0


@dataclass(frozen=True, slots=True)
class _Outcome:
    verdict: int  # +1 proven, -1 refuted on a piece, 0 undecided (resolution exhausted)
    K: float  # where it failed (nan when proven)
    pieces: int


def _test(enc: _Enclosure, interval: StiffnessInterval, alpha: float, *,
          n0: int = 64) -> _Outcome:
    """Rigorous test of ``rho(Phi_cl(K)) < exp(-alpha T)`` for every K in the interval."""
    lo, hi = interval.K_min, interval.K_max
    if lo == hi:
        stack = [(lo, hi)]
    else:
        edges = [lo + (hi - lo) * i / n0 for i in range(n0 + 1)]
        edges[-1] = hi
        stack = [(edges[i], edges[i + 1]) for i in range(n0)][::-1]
    min_width = _MIN_REL_WIDTH * max(hi - lo, abs(hi))
    pieces = 0
    R = _mobius(enc.T, alpha, enc.n)
    while stack:
        a, b = stack.pop()
        pieces += 1
        _charge()
        verdict = _verdict(enc.piece(a, b), R)
        if verdict == 1:
            continue
        mid = 0.5 * (a + b)
        if verdict == -1:
            return _Outcome(-1, mid, pieces)
        if b - a <= min_width or pieces > _MAX_PIECES or not a < mid < b:
            return _Outcome(0, mid, pieces)
        stack += [(mid, b), (a, mid)]
    return _Outcome(1, math.nan, pieces)


def _charge() -> None:
    """Count one piece against the budget of the call in progress (bounded time, always)."""
    if _SPENT:
        _SPENT[-1] += 1
        if _SPENT[-1] > _PIECE_BUDGET:
            raise CertificateError(
                f"the ball-arithmetic test of the sampled-data loop found no verdict within "
                f"{_PIECE_BUDGET} pieces of the stiffness interval: the loop's slowest roots lie "
                "within rounding of the circle the test draws (gains at the edge of stability, "
                "such as zero feedback). These gains are not certifiably stable at this period.")


def _budgeted(fn: Any) -> Any:
    """Give each call of ``fn`` its own piece budget (see :func:`_charge`)."""
    import functools

    @functools.wraps(fn)
    def call(*args: Any, **kwargs: Any) -> Any:
        _SPENT.append(0)
        try:
            return fn(*args, **kwargs)
        finally:
            _SPENT.pop()

    return call


def _point_refutes(enc: _Enclosure, K: float, alpha: float) -> bool:
    return _verdict(enc.piece(K, K), _mobius(enc.T, alpha, enc.n)) == -1


@dataclass(frozen=True, slots=True)
class SampledCertificate:
    """Proven bracket on the worst-case decay rate of the sampled-data loop over an interval.

    Parameters
    ----------
    robot : Robot
        Robot parameters the proof used (their exact binary values).
    gains : Gains
        The gains certified (their exact binary values).
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    decay_rate : float
        Certified rate alpha, 1/s: for every K, the spectral radius of ``Phi_cl(K)`` is below
        ``exp(-alpha T)``. At most 0 when stability is not certified.
    refuted_rate : float
        A rate proven wrong at ``worst_case_K``, 1/s (``inf`` if no refutation was found).
    worst_case_K : float
        Stiffness where the screening found the slowest mode, N m/rad.
    screened_rate : float
        The floating-point worst case over the screening grid, 1/s (not a certificate).
    pieces : int
        K pieces of the final rigorous test.
    method : str
        :data:`METHOD`.
    wall_time : float
        Seconds spent.
    """

    robot: Robot
    gains: Gains
    interval: StiffnessInterval
    implementation: Implementation
    decay_rate: float
    refuted_rate: float
    worst_case_K: float
    screened_rate: float
    pieces: int
    method: str
    wall_time: float

    @property
    def stable(self) -> bool:
        """Whether stability is certified for every K (``decay_rate > 0``)."""
        return self.decay_rate > 0.0

    @property
    def robustly_stable(self) -> bool:
        """Same as :attr:`stable` (the name every decay certificate shares)."""
        return self.stable

    @property
    def spectral_radius_bound(self) -> float:
        """``exp(-decay_rate T)``: proven bound on the spectral radius over the interval."""
        return math.exp(-self.decay_rate * self.implementation.period)

    @property
    def upper_bound(self) -> float:
        """``w(K_min)``, 1/s: the bound of the continuous loop (no gains exceed it there), the
        limit of the sampled loop as T -> 0. For T > 0 it is a reference, not a proven bound."""
        return self.robot.foot_mode(self.interval.K_min)

    @property
    def gap(self) -> float:
        """``upper_bound - decay_rate``, 1/s."""
        return self.upper_bound - self.decay_rate

    @property
    def bracket_width(self) -> float:
        """``refuted_rate - decay_rate``, 1/s: the width of the proven bracket."""
        return self.refuted_rate - self.decay_rate


def screen_sampled(robot: Robot, gains: Gains, interval: StiffnessInterval,
                   implementation: Implementation, *, points: int = _SCREEN
                   ) -> tuple[float, float]:
    """Floating-point worst case over a K grid, refined by a bounded scalar search.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    points : int, optional
        Grid size (default 96).

    Returns
    -------
    tuple of float
        ``(rate, K)``: smallest decay rate found (1/s) and where (N m/rad). Not a certificate.
    """
    from scipy.optimize import minimize_scalar

    lo, hi = interval.K_min, interval.K_max
    if lo == hi:
        return sampled_decay_rate(robot, gains, lo, implementation), lo
    Ks = np.unique(np.concatenate([np.linspace(lo, hi, points // 2),
                                   np.geomspace(lo, hi, points - points // 2)]))
    rates = sampled_decay_rates(robot, gains, Ks, implementation)
    i = int(np.argmin(rates))
    best, K_best = float(rates[i]), float(Ks[i])
    a, b = float(Ks[max(i - 1, 0)]), float(Ks[min(i + 1, len(Ks) - 1)])
    if b > a:
        res = minimize_scalar(lambda K: sampled_decay_rate(robot, gains, K, implementation),
                              bounds=(a, b), method="bounded",
                              options={"xatol": 1e-9 * (b - a)})
        if res.fun < best:
            best, K_best = float(res.fun), float(res.x)
    return best, K_best


def _check(robot: Robot, gains: Gains, interval: StiffnessInterval,
           implementation: Implementation) -> None:
    for name, obj, cls in (("robot", robot, Robot), ("gains", gains, Gains),
                           ("interval", interval, StiffnessInterval),
                           ("implementation", implementation, Implementation)):
        if not isinstance(obj, cls):
            raise ParameterError(f"{name} must be a {cls.__name__}, got {type(obj).__name__}.")
    interval.check_feasible(robot)


@_budgeted
def certify_sampled(robot: Robot, gains: Gains, interval: StiffnessInterval,
                    implementation: Implementation, *, rtol: float = 1e-6,
                    bisections: int = 6) -> SampledCertificate:
    """Certify the worst-case decay rate of the sampled-data loop over ``interval``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval; ``K_min`` must exceed Mgl.
    implementation : Implementation
        Period, delay and hold.
    rtol : float, optional
        Distance of the first rate tried below the screened worst case, relative to
        ``max(1, |rate|)`` (default 1e-6).
    bisections : int, optional
        Rigorous bisection steps when the first rate tried is not proven (default 6).

    Returns
    -------
    SampledCertificate
        The proven bracket ``[decay_rate, refuted_rate)``.

    Raises
    ------
    CertificateError
        If no rate at all could be proven or refuted (it should not happen).
    """
    _check(robot, gains, interval, implementation)
    t0 = time.perf_counter()
    old = ctx.prec
    ctx.prec = _PREC
    try:
        screened, K_w = screen_sampled(robot, gains, interval, implementation)
        if not math.isfinite(screened):
            raise CertificateError(
                f"the sampled loop of gains {gains.as_tuple()!r} gave a non-finite decay rate "
                "in floating point; please report this case.")
        enc = _Enclosure(robot, gains, interval, implementation)
        scale = max(1.0, abs(screened))
        # refute the upper end at the screened worst K (a point ball)
        step = 1e-9 * scale
        refuted = math.inf
        for _ in range(12):
            if _point_refutes(enc, K_w, screened + step):
                refuted = screened + step
                break
            step *= 8.0
        # prove the lower end, moving down until the rigorous test passes
        step = rtol * scale
        fail = math.inf
        alpha = screened - step
        for _ in range(40):
            out = _test(enc, interval, alpha)
            if out.verdict == 1:
                break
            fail = alpha
            if out.verdict == -1 and out.K == out.K and refuted == math.inf:
                refuted = alpha
            step *= 4.0
            alpha = screened - step
        else:
            raise CertificateError(
                f"the ball-arithmetic test proved no decay rate for gains {gains.as_tuple()!r}; "
                "please report this case.")
        pieces = out.pieces
        if fail < math.inf and fail - alpha > rtol * scale:
            lo, hi = alpha, fail
            for _ in range(bisections):
                mid = 0.5 * (lo + hi)
                out = _test(enc, interval, mid)
                if out.verdict == 1:
                    lo, pieces = mid, out.pieces
                else:
                    hi = mid
            alpha = lo
    finally:
        ctx.prec = old
    return SampledCertificate(
        robot=robot, gains=gains, interval=interval, implementation=implementation,
        decay_rate=float(alpha), refuted_rate=float(refuted), worst_case_K=float(K_w),
        screened_rate=float(screened), pieces=int(pieces), method=METHOD,
        wall_time=time.perf_counter() - t0,
    )


@dataclass(frozen=True, slots=True)
class PeriodBracket:
    """Largest period at a fixed delay ratio at which the gains stay certified stable.

    Parameters
    ----------
    lower : float
        Period proven stable over the whole interval (ball-arithmetic test at alpha = 0), s;
        0 if none was proven.
    upper : float
        Period proven unstable at some K (``inf`` if none was found up to the search cap), s.
    delay_ratio : float
        ``delay / period`` kept along the search.
    method : str
        :data:`METHOD`.
    """

    lower: float
    upper: float
    delay_ratio: float
    method: str


def _stable_at(robot: Robot, gains: Gains, interval: StiffnessInterval, ratio: float,
               T: float, *, rigorous: bool) -> tuple[bool, float]:
    imp = Implementation(period=T, delay=min(ratio * T, T))
    rate, K = screen_sampled(robot, gains, interval, imp, points=48)
    if not rigorous:
        return rate > 0.0, K
    enc = _Enclosure(robot, gains, interval, imp)
    return _test(enc, interval, 0.0).verdict == 1, K


@_budgeted
def max_stable_period(robot: Robot, gains: Gains, interval: StiffnessInterval,
                      delay_ratio: float, *, rtol: float = 1e-3, t_max: float = 10.0
                      ) -> PeriodBracket:
    """Largest control period, at ``delay = delay_ratio * period``, keeping the loop stable.

    Periods grow from 0.1 ms by doubling until the floating-point screening finds an unstable
    K; the crossing is then bisected (relative width ``rtol``), the lower end proven stable
    over the whole interval and the upper end proven unstable at one K, both in ball
    arithmetic. Stability at periods below the lower end is screened, not proven.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    delay_ratio : float
        ``delay / period`` in [0, 1].
    rtol : float, optional
        Relative width of the final bracket (default 1e-3).
    t_max : float, optional
        Largest period searched, s (default 10).

    Returns
    -------
    PeriodBracket
        ``lower`` (certified stable) and ``upper`` (refuted) periods, s.
    """
    ratio = float(delay_ratio)
    if not 0.0 <= ratio <= 1.0:
        raise ParameterError(f"delay_ratio must lie in [0, 1], got {delay_ratio!r}.")
    _check(robot, gains, interval, Implementation(period=1e-3, delay=ratio * 1e-3))
    old = ctx.prec
    ctx.prec = _PREC
    try:
        lo, hi = 0.0, 1e-4
        while hi <= t_max and _stable_at(robot, gains, interval, ratio, hi, rigorous=False)[0]:
            lo, hi = hi, 2.0 * hi
        if hi > t_max:
            proven = _stable_at(robot, gains, interval, ratio, lo, rigorous=True)[0]
            return PeriodBracket(lower=lo if proven else 0.0, upper=math.inf,
                                 delay_ratio=ratio, method=METHOD)
        screened_stable = lo > 0.0
        if lo == 0.0:
            lo = hi / 1024.0
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            if _stable_at(robot, gains, interval, ratio, mid, rigorous=False)[0]:
                lo, screened_stable = mid, True
            else:
                hi = mid
        if not (screened_stable
                or _stable_at(robot, gains, interval, ratio, lo, rigorous=False)[0]):
            lo = 0.0  # no period screened stable: nothing to prove (bounded time)
        # rigorous ends: move down until proven, up until refuted
        for _ in range(30 if lo > 0.0 else 0):
            if _stable_at(robot, gains, interval, ratio, lo, rigorous=True)[0]:
                break
            lo *= 1.0 - 4.0 * rtol
        else:
            lo = 0.0
        upper = math.inf
        T = hi
        for _ in range(30):
            imp = Implementation(period=T, delay=min(ratio * T, T))
            _, K = screen_sampled(robot, gains, interval, imp, points=48)
            if _point_refutes(_Enclosure(robot, gains, interval, imp), K, 0.0):
                upper = T
                break
            T *= 1.0 + 4.0 * rtol
    finally:
        ctx.prec = old
    return PeriodBracket(lower=lo, upper=upper, delay_ratio=ratio, method=METHOD)


@dataclass(frozen=True, slots=True)
class SampledAnalysis:
    """What :func:`synth.analyze` adds for a problem with an ``[implementation]`` table.

    Parameters
    ----------
    implementation : Implementation
        Period, delay and hold.
    certificate : SampledCertificate
        Ball-arithmetic certificate of the analysed gains at this period and delay.
    continuous_certificate : IntervalCertificate
        Exact certificate of the same gains for the continuous-time loop.
    max_stable_period : PeriodBracket
        Largest period, at the same delay ratio, at which the gains stay certified stable.
    """

    implementation: Implementation
    certificate: SampledCertificate
    continuous_certificate: Any
    max_stable_period: PeriodBracket

    @property
    def certified_decay_rate(self) -> float:
        """Certified sampled-data decay rate of the analysed gains, 1/s."""
        return self.certificate.decay_rate


def analyze_sampled(problem: Any, gains: Gains, *,
                    certificate: SampledCertificate | None = None,
                    continuous_certificate: Any = None) -> SampledAnalysis:
    """The sampled-data part of :func:`synth.analyze` for a problem with ``[implementation]``.

    Pure analysis of the given gains: the comparison with the continuous-time design of the
    problem is a synthesis (:func:`synth.synthesis.sampled.continuous_design`), run by the
    callers that show it.

    Parameters
    ----------
    problem : Problem
        The problem; ``problem.implementation`` must be set.
    gains : Gains
        Controller gains.
    certificate : SampledCertificate, optional
        Already computed for exactly these gains, problem and implementation (reused).
    continuous_certificate : IntervalCertificate, optional
        The exact continuous-time certificate of the gains (computed if omitted).

    Returns
    -------
    SampledAnalysis
        Certificates and the largest stable period.
    """
    from synth.analysis.certificate import certify_interval

    imp = problem.implementation
    if imp is None:
        raise ParameterError("analyze_sampled needs a problem with an [implementation] table.")
    robot, iv = problem.robot, problem.interval
    if certificate is None:
        certificate = certify_sampled(robot, gains, iv, imp)
    elif not (certificate.gains == gains and certificate.robot == robot
              and certificate.interval == iv and certificate.implementation == imp):
        raise ParameterError("the sampled-data certificate passed in is not one of these gains "
                             "on this problem; leave it out to compute it.")
    if continuous_certificate is None:
        continuous_certificate = certify_interval(robot, gains, iv)
    bracket = max_stable_period(robot, gains, iv, imp.delay_ratio)
    return SampledAnalysis(implementation=imp, certificate=certificate,
                           continuous_certificate=continuous_certificate,
                           max_stable_period=bracket)
