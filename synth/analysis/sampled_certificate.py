"""Rigorous certificates of the sampled-data loop over a box (ball arithmetic).

The box: every K of the stiffness interval, every gain of the gain box
``f1 (1 +- t) x f2 (1 +- t) x k (1 +- t)`` (``[goals] gain_tolerance``; ``t = 0``: the gains
alone), every robot of the ``[uncertainty]`` box (M, g and l enter through ``Mgl = M g l``) and
every lag time constant of the ``[actuator]`` and ``[sensor]`` intervals. Every claim below holds
for every point of the box, at the implementation's period and delay.

Claims (the equivalent roots are ``s = ln(z) / T``, principal branch, for the eigenvalues z of
the sampled closed loop ``Phi_cl`` of :mod:`synth.model.sampled`; without a delay the exact
eigenvalue ``z = 0`` of the held input is no pole and is left out):

- **decay rate** ``alpha``: every ``|z| < exp(-alpha T)``, i.e. every ``Re s < -alpha``
  (:func:`certify_sampled`, ``METHOD``);
- **damping ratio** ``zeta``: every equivalent root has ``-Re s / |s| >= zeta``
  (:func:`certify_sampled_damping`, ``METHOD_DAMPING``);
- **modulus** ``omega``: every equivalent root has ``|s| <= omega``
  (:func:`certify_sampled_frequency`, ``METHOD_FREQUENCY``).

Method:

1. **Enclosure.** The box is split into pieces (64 pieces in K to start). On each piece every
   coordinate that varies is an Arb ball (python-flint); robot parameters, gains, lags, T and d
   that are fixed enter as their exact binary values. The delta-form matrix
   ``G = (Phi_cl - I)/T`` is enclosed with ``arb_mat``: the matrix exponential of the Van Loan
   block ``[[A, I], [0, 0]] t`` is rigorous (Arb's exponential has guaranteed error bounds and
   the inclusion property), and so are the products and the characteristic polynomial
   ``g(w) = det(w I - G)``.
2. **Mean-value form in every coordinate that varies.** ``g`` is enclosed at the piece's
   midpoint (point balls) and its gradient over the whole piece by forward-mode
   differentiation in ball arithmetic (the derivative of an exponential is the corner block of
   ``exp([[V, dV], [0, V]])``, again Van Loan; the gains enter only through the rank-one
   feedback row). Every quantity ``q`` below is enclosed as ``q(m) + sum_i q_i'([box])
   ([x_i] - m_i)``, intersected with its direct enclosure (both contain every value, so the
   intersection does).
3. **Decay: bilinear map and Lienard-Chipart.** ``|z| < r`` iff ``Re sigma < 0`` for the
   bilinear image ``h(sigma) = (1 - T sigma/2)^N g(w(sigma))``,
   ``w = ((1 - T beta/2) sigma - beta)/(1 - T sigma/2)``, ``beta = -expm1(-alpha T)/T``; ``h``
   is Hurwitz iff its coefficients have the sign of the leading one and the Lienard-Chipart
   Hurwitz determinants are positive, each proven on ball enclosures. A quantity undecided on
   a piece is tried on the piece's worst face: where its gradient enclosure has a sign in a
   coordinate, the quantity is monotone in it over the piece and smallest at one end, so fixing
   those coordinates there loses nothing (a piece that stays undecided is split along the
   coordinate that contributes most; a piece or face where a condition is proven negative
   refutes the rate). Floating-point eigenvalues on a grid of the box name the
   rate to test; the rigorous test proves the lower end of the final bracket and refutes the
   upper end at one point.
4. **Damping and modulus: Pellet root clusters and a ball logarithm.** On each piece the
   coefficient enclosure of ``g`` (step 2) covers every polynomial of the piece. Around
   approximate roots, discs ``|w - c| < rho`` are proven to hold exactly ``m`` roots of every
   such polynomial by Pellet's theorem on the Taylor coefficients ``b_k`` at ``c`` (Rouche:
   ``|b_m| rho^m > sum_(k != m) |b_k| rho^k``, in ball arithmetic; each ``b_k`` is enclosed from
   the coefficient box and, intersected with it, in mean-value form in the piece's
   coordinates, which keeps how the coefficients move together); roots that coalesce (at an
   optimum they do) share one cluster disc. Pairwise disjoint discs whose counts sum to the
   degree hold every root. Each disc maps to ``z = 1 + T w`` and its logarithm is bounded in
   ball arithmetic (modulus range ``|z0| +- T rho``, argument range
   ``arg z0 +- asin(T rho / |z0|)``, or the whole branch range ``|Im s| <= pi / T`` if the disc
   meets the negative real axis); damping and modulus are then bounded on that annular sector.
   A simple root's damping and modulus also take a mean-value form in the coordinates (its
   derivative ``-(dp/dx_i)/p'`` over the disc), in complex balls off the branch cut and in real
   balls for a real root with ``z < 0`` on it (``|Im s| = pi/T`` there); monotone ones are
   bounded at their worst vertex or face. Off the cut the root's box is first contracted
   (the root over the piece lies in its midpoint disc plus ``sum_i [dr/dx_i] ([x_i] - m_i)``;
   :func:`_contract`), and damping and modulus are also bounded over that box directly.
   Whether a piece keeps every root in the region is also tested on the region's boundary,
   with the polynomial's values there in both forms.
   A branch and bound refines the piece with the worst bound until it is within a tolerance of
   the worst floating-point value seen (an upper bound of the true worst case).

No claim rests on sampling: the grids only choose which levels to test and where to refine.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from synth.analysis.goals import (
    FRAGILITY_TOLERANCES,
    GoalAnalysis,
    check_fragility_tolerances,
    goal_checks,
)
from synth.analysis.pole_regions import RegionCertificate
from synth.errors import CertificateError, ParameterError
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.sampled import (
    _assemble,
    as_loop,
    delta_blocks,
    delta_matrices,
    equivalent_roots,
    feedback_rows,
    sampled_decay_rates,
    sampled_order,
    sampled_state_scales,
)
from synth.problem.implementation import Implementation

try:  # python-flint: Arb ball arithmetic (a dependency; imported here, not in hot loops)
    from flint import acb, acb_poly, arb, arb_mat, arb_poly, ctx
except ImportError:  # pragma: no cover - reported when the certificate is used
    acb = acb_poly = arb = arb_mat = arb_poly = ctx = None

__all__ = [
    "METHOD",
    "METHOD_DAMPING",
    "METHOD_FREQUENCY",
    "PeriodBracket",
    "SampledAnalysis",
    "SampledCertificate",
    "SampledGoalAnalysis",
    "SampledScope",
    "analyze_sampled",
    "certify_sampled",
    "certify_sampled_damping",
    "certify_sampled_frequency",
    "lift_by_discs",
    "max_stable_period",
    "sample_equivalent_roots",
    "sampled_goal_analysis",
    "sampled_level_holds",
    "sampled_regions_sample",
    "screen_sampled",
]

METHOD = "arb-ball-expm+bilinear+lienard-chipart"
"""Decay rate: Arb ball enclosure of the exact discretisation over pieces of the box (mean-value
form in every coordinate), bilinear map of the radius-r disk to the left half plane,
Lienard-Chipart on ball coefficients."""

METHOD_DAMPING = "arb-ball-expm+pellet-clusters+ball-log/sector"
"""Damping ratio of the equivalent roots: Pellet cluster discs of the ball characteristic
polynomial, mapped through a ball logarithm, branch and bound over the box."""

METHOD_DISC_DECAY = "arb-ball-expm+pellet-clusters+ball-log/real-part"
"""Decay rate where the ball test's budget ran out: as :data:`METHOD_DAMPING`, bounding
``Re s`` of every cluster disc's equivalent roots from above (branch and bound over the box)."""
_DISC_BUDGET = 2000
"""Pieces of that branch and bound (bench seed 156: a bound of 1.898 1/s after 1500 pieces,
against a floating-point worst of 1.921, where the ball test proved nothing)."""
_DISC_TIME = 45.0
"""Its CPU-second limit."""
METHOD_FREQUENCY = "arb-ball-expm+pellet-clusters+ball-log/modulus"
"""Largest modulus of the equivalent roots: as :data:`METHOD_DAMPING`, bounding ``|s|``."""

_PREC = 64
_SCREEN = 96
_MAX_PIECES = 6000
"""Most pieces of a rigorous decay test (each bisection step of a certificate)."""
_FIRST_PIECES = 2000
"""Most pieces of the first rigorous tests of a certificate (before any undecided one)."""
_CERT_BUDGET = 8000
"""Default cap on the pieces a decay certificate tests in all (``certify_sampled(budget=)``)."""
_CERT_BUDGET_UNSTABLE = 400
"""The cap when the screening already finds an unstable point."""
_DESCENT_PIECES = 1500
"""Most pieces of each test of the fast descent that follows an undecided test."""
_DESCENT_DROP = 0.02
"""First drop of the descent below the screened rate, relative to ``max(1, |rate|)``."""
_CERT_TIME = 60.0
"""Default backstop on the CPU seconds of a certificate (``time_limit=``): the piece budget
normally binds first."""
_FIRST_SHARE = 0.25
"""Share of the time cap the first rigorous tests (before any undecided one) may use."""
_MIN_REL_WIDTH = 2.0**-36
_GAINS = ("f1", "f2", "k")
_REGION_TOL = 1e-5
_REGION_BUDGET = 1500
_TOL_RTOL = 1e-3


# --------------------------------------------------------------------------------------------
# What a certificate covers
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SampledScope:
    """The set a sampled-data certificate covers, besides the gains.

    Parameters
    ----------
    loop : Loop
        The nominal loop (its model says which lags exist; its values are the nominal
        parameters, the box centre and the middle of a lag interval).
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    ranges : tuple of (str, float, float)
        Parameters given as intervals, ``(name, lo, hi)``: any of ``M, g, l, J1, J2`` (the
        ``[uncertainty]`` box) and ``ta, ts`` (lag intervals). Parameters not listed take the
        loop's value exactly.
    """

    loop: Loop
    interval: StiffnessInterval
    implementation: Implementation
    ranges: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "loop", as_loop(self.loop))
        if not isinstance(self.interval, StiffnessInterval):
            raise ParameterError(
                f"interval must be a StiffnessInterval, got {type(self.interval).__name__}.")
        if not isinstance(self.implementation, Implementation):
            raise ParameterError(f"implementation must be an Implementation, got "
                                 f"{type(self.implementation).__name__}.")
        names = [p.name for p in self.loop.model.parameters]
        out = []
        for item in self.ranges:
            name, lo, hi = item
            if name not in names:
                raise ParameterError(
                    f"loop {self.loop.model.name!r} has no parameter {name!r} to range over; "
                    f"its parameters are {', '.join(names)}.")
            lo, hi = float(lo), float(hi)
            if not 0.0 < lo <= hi or not math.isfinite(hi):
                raise ParameterError(f"the range of {name} must satisfy 0 < lo <= hi, got "
                                     f"[{lo!r}, {hi!r}].")
            if lo < hi:
                out.append((name, lo, hi))
        object.__setattr__(self, "ranges", tuple(sorted(out, key=lambda r: names.index(r[0]))))
        self._mgl_feasible()

    def _mgl_feasible(self) -> None:
        r = dict((n, (lo, hi)) for n, lo, hi in self.ranges)
        top = 1.0
        for p in ("M", "g", "l"):
            top *= r.get(p, (0.0, self.loop.value(p)))[1]
        if self.interval.K_min <= top:
            raise ParameterError(
                f"K_min = {self.interval.K_min!r} N m/rad is not above the largest Mgl = "
                f"{top!r} N m/rad of the box: no gains stabilise K <= Mgl.")

    @classmethod
    def of(cls, plant: Robot | Loop, interval: StiffnessInterval,
           implementation: Implementation, *, uncertainty: Any = None,
           lags: Mapping[str, tuple[float, float]] | None = None) -> SampledScope:
        """A scope from a plant, an optional uncertainty box and lag intervals.

        Parameters
        ----------
        plant : Robot or Loop
            The nominal loop (a Robot: its paper loop).
        interval : StiffnessInterval
            Stiffness interval, N m/rad.
        implementation : Implementation
            Period and delay.
        uncertainty : UncertaintyBox, optional
            Box of robot parameters (its uncertain ones become ranges).
        lags : mapping, optional
            ``{"ta": (lo, hi), "ts": (lo, hi)}``, s.

        Returns
        -------
        SampledScope
            The scope.
        """
        ranges: list[tuple[str, float, float]] = []
        if uncertainty is not None:
            ranges += [(n, *uncertainty.range(n)) for n in uncertainty.uncertain]
        ranges += [(n, lo, hi) for n, (lo, hi) in (lags or {}).items()]
        return cls(as_loop(plant), interval, implementation, tuple(ranges))

    @classmethod
    def from_problem(cls, problem: Any, *, implementation: Implementation | None = None
                     ) -> SampledScope:
        """The scope a problem states: its loop, interval, box, lag intervals and period.

        Parameters
        ----------
        problem : Problem
            A problem with an ``[implementation]`` table (or give ``implementation``).
        implementation : Implementation, optional
            Use this period and delay instead of the problem's.

        Returns
        -------
        SampledScope
            The scope.
        """
        imp = implementation or problem.implementation
        if imp is None:
            raise ParameterError("a sampled-data scope needs an [implementation] table.")
        return cls.of(problem.loop, problem.interval, imp, uncertainty=problem.uncertainty,
                      lags=problem.lag_ranges)

    def at(self, implementation: Implementation) -> SampledScope:
        """The same scope at another period and delay.

        Parameters
        ----------
        implementation : Implementation
            Period and delay.

        Returns
        -------
        SampledScope
            The copy.
        """
        return replace(self, implementation=implementation)

    @property
    def robot(self) -> Robot:
        """The nominal robot."""
        return self.loop.robot

    @property
    def range_dict(self) -> dict[str, tuple[float, float]]:
        """``{name: (lo, hi)}`` of :attr:`ranges`."""
        return {n: (lo, hi) for n, lo, hi in self.ranges}

    def parameter_range(self, name: str) -> tuple[float, float]:
        """The range of one loop parameter (a fixed one: its value twice).

        Parameters
        ----------
        name : str
            Parameter name.

        Returns
        -------
        tuple of float
            ``(lo, hi)``.
        """
        r = self.range_dict
        if name in r:
            return r[name]
        v = self.loop.value(name)
        return (v, v)

    def coordinate_ranges(self) -> dict[str, tuple[float, float]]:
        """Floating-point ranges of the loop coordinates that vary (K first), outward rounded.

        Returns
        -------
        dict
            ``{"K": (K_min, K_max), "Mgl": ..., "J1": ..., "ta": ...}`` for the coordinates
            with a nonzero width.
        """
        iv = self.interval
        out: dict[str, tuple[float, float]] = {}
        if iv.K_min < iv.K_max:
            out["K"] = (iv.K_min, iv.K_max)
        r = self.range_dict
        if any(p in r for p in ("M", "g", "l")):
            old = ctx.prec
            ctx.prec = _PREC
            try:
                lo = hi = arb(1)
                for p in ("M", "g", "l"):
                    a, b = self.parameter_range(p)
                    lo, hi = lo * arb(a), hi * arb(b)
                out["Mgl"] = (_down(lo.lower()), _up(hi.upper()))
            finally:
                ctx.prec = old
        for name in ("J1", "J2", "ta", "ts"):
            if name in r:
                out[name] = r[name]
        return out

    def corner_coordinates(self) -> list[dict[str, float]]:
        """Loop coordinates (without K) at every corner of the parameter box and at its centre.

        Returns
        -------
        list of dict
            Coordinate values (``Mgl``, ``J1``, ``J2``, ``ta``, ``ts`` as varying); the centre
            last. A single empty dict without ranges.
        """
        names = [n for n, _, _ in self.ranges]
        if not names:
            return [{}]
        out = []
        for corner in itertools.product((0, 1), repeat=len(names)):
            vals = {p.name: self.loop.value(p.name) for p in self.loop.model.parameters}
            for n, c in zip(names, corner, strict=True):
                vals[n] = self.parameter_range(n)[c]
            out.append(self._coords(vals))
        vals = {p.name: self.loop.value(p.name) for p in self.loop.model.parameters}
        for n in names:
            lo, hi = self.parameter_range(n)
            vals[n] = 0.5 * (lo + hi)
        out.append(self._coords(vals))
        return out

    def _coords(self, vals: Mapping[str, float]) -> dict[str, float]:
        x = self.loop.model.coordinate_values(vals, 1.0)
        x.pop("K")
        return {n: float(v) for n, v in x.items()}

    def describe(self) -> str:
        """One line: over what a certificate of this scope holds.

        Returns
        -------
        str
            For example ``"K in [1000, 10000] N m/rad, ta in [0.01, 0.03] s, T = 5 ms, ..."``.
        """
        iv = self.interval
        parts = [f"K = {iv.K_min:.6g} N m/rad" if iv.nominal
                 else f"K in [{iv.K_min:.6g}, {iv.K_max:.6g}] N m/rad"]
        parts += [f"{n} in [{lo:.6g}, {hi:.6g}]" for n, lo, hi in self.ranges]
        for name, what in (("ta", "actuator lag"), ("ts", "sensor low-pass")):
            if name in dict((p.name, 0) for p in self.loop.model.parameters) and \
                    name not in self.range_dict:
                parts.append(f"{what} {self.loop.value(name) * 1e3:.6g} ms")
        imp = self.implementation
        parts.append(f"T = {imp.period * 1e3:.6g} ms, delay = {imp.delay * 1e3:.6g} ms, "
                     f"{imp.hold}")
        return ", ".join(parts)


def _down(x: Any) -> float:
    v = float(x.mid())
    return v if arb(v) <= x else math.nextafter(v, -math.inf)


def _up(x: Any) -> float:
    v = float(x.mid())
    return v if arb(v) >= x else math.nextafter(v, math.inf)


def _scope(plant: Any, interval: StiffnessInterval | None,
           implementation: Implementation | None, uncertainty: Any,
           lags: Mapping[str, tuple[float, float]] | None) -> SampledScope:
    if isinstance(plant, SampledScope):
        if interval is not None or implementation is not None or uncertainty is not None \
                or lags:
            raise ParameterError("give either a SampledScope or a plant, interval and "
                                 "implementation, not both.")
        return plant
    if not isinstance(plant, Robot | Loop):
        raise ParameterError(f"expected a Robot, a Loop or a SampledScope, got "
                             f"{type(plant).__name__}.")
    if not isinstance(interval, StiffnessInterval):
        raise ParameterError(
            f"interval must be a StiffnessInterval, got {type(interval).__name__}.")
    if not isinstance(implementation, Implementation):
        raise ParameterError(f"implementation must be an Implementation, got "
                             f"{type(implementation).__name__}.")
    loop = as_loop(plant)
    loop.check_feasible(interval)
    return SampledScope.of(loop, interval, implementation, uncertainty=uncertainty, lags=lags)


def _check_gains(gains: Any, tolerance: float) -> float:
    if not isinstance(gains, Gains):
        raise ParameterError(f"gains must be a Gains, got {type(gains).__name__}.")
    t = float(tolerance)
    if not 0.0 <= t <= 0.5:
        raise ParameterError(f"gain tolerance must lie in [0, 0.5], got {tolerance!r}.")
    return t


# --------------------------------------------------------------------------------------------
# Ball arithmetic with gradients
# --------------------------------------------------------------------------------------------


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
    stack = staticmethod(_join)

    @staticmethod
    def is_zero(x: Any) -> bool:
        return _arb(x).is_zero()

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


class _Grad:
    """A ball and its gradient (a list of balls) in the coordinates that vary (forward mode)."""

    __slots__ = ("d", "x")

    def __init__(self, x: Any, d: list[Any]) -> None:
        self.x, self.d = x, d

    def __neg__(self) -> _Grad:
        return _Grad(-self.x, [-a for a in self.d])

    def __add__(self, o: Any) -> _Grad:
        if isinstance(o, _Grad):
            return _Grad(self.x + o.x, [a + b for a, b in zip(self.d, o.d, strict=True)])
        return _Grad(self.x + o, self.d)

    __radd__ = __add__

    def __sub__(self, o: Any) -> _Grad:
        if isinstance(o, _Grad):
            return _Grad(self.x - o.x, [a - b for a, b in zip(self.d, o.d, strict=True)])
        return _Grad(self.x - o, self.d)

    def __rsub__(self, o: Any) -> _Grad:
        return _Grad(o - self.x, [-a for a in self.d])

    def __mul__(self, o: Any) -> _Grad:
        if isinstance(o, _Grad):
            return _Grad(self.x * o.x, [self.x * b + a * o.x
                                        for a, b in zip(self.d, o.d, strict=True)])
        return _Grad(self.x * o, [a * o for a in self.d])

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> _Grad:
        if isinstance(o, _Grad):
            q = self.x / o.x
            return _Grad(q, [(a - q * b) / o.x for a, b in zip(self.d, o.d, strict=True)])
        return _Grad(self.x / o, [a / o for a in self.d])

    def __rtruediv__(self, o: Any) -> _Grad:
        q = o / self.x
        return _Grad(q, [-(q * a) / self.x for a in self.d])

    def is_zero(self) -> bool:
        return _arb(self.x).is_zero() and all(_arb(a).is_zero() for a in self.d)


class _GradOps:
    """Back end of :func:`synth.model.sampled._assemble` on (value, [d/dx_i]) pairs of ball
    matrices; the exponential's derivative in each direction is the Van Loan block
    ``exp([[V, dV], [0, V]])``."""

    def __init__(self, p: int) -> None:
        self.p = p

    def const(self, x: Any) -> Any:
        return x

    @staticmethod
    def is_zero(x: Any) -> bool:
        return x.is_zero() if isinstance(x, _Grad) else _arb(x).is_zero()

    def mat(self, rows: list[list[Any]]) -> tuple[Any, list[Any]]:
        X = arb_mat([[_arb(x.x if isinstance(x, _Grad) else x) for x in row] for row in rows])
        dX = []
        for i in range(self.p):
            dX.append(arb_mat([[_arb(x.d[i]) if isinstance(x, _Grad) else arb(0) for x in row]
                               for row in rows]))
        return X, dX

    def eye(self, n: int) -> tuple[Any, list[Any]]:
        return _eye(n), [arb_mat(n, n) for _ in range(self.p)]

    def zeros(self, r: int, c: int) -> tuple[Any, list[Any]]:
        return arb_mat(r, c), [arb_mat(r, c) for _ in range(self.p)]

    @staticmethod
    def add(X: tuple, Y: tuple) -> tuple[Any, list[Any]]:
        return X[0] + Y[0], [a + b for a, b in zip(X[1], Y[1], strict=True)]

    @staticmethod
    def scale(X: tuple, t: Any) -> tuple[Any, list[Any]]:
        if isinstance(t, _Grad):
            return X[0] * t.x, [a * t.x + X[0] * b for a, b in zip(X[1], t.d, strict=True)]
        return X[0] * t, [a * t for a in X[1]]

    @staticmethod
    def mul(X: tuple, Y: tuple) -> tuple[Any, list[Any]]:
        return X[0] * Y[0], [X[0] * b + a * Y[0] for a, b in zip(X[1], Y[1], strict=True)]

    def vanloan(self, A: tuple, t: Any) -> tuple[tuple[Any, list[Any]], tuple[Any, list[Any]]]:
        n = A[0].nrows()
        m = 2 * n
        if self.p == 0:
            E, W = _ArbOps.vanloan(A[0], t)
            return (E, []), (W, [])
        dE, dW = [], []
        E = W = None
        zero = [all(A[1][i][r, c].is_zero() for r in range(n) for c in range(n))
                for i in range(self.p)]
        if all(zero):
            E, W = _ArbOps.vanloan(A[0], t)
        for i in range(self.p):
            if zero[i]:  # this coordinate is a point of the piece: no derivative
                dE.append(arb_mat(n, n))
                dW.append(arb_mat(n, n))
                continue
            V = arb_mat(2 * m, 2 * m)
            for r in range(n):
                for c in range(n):
                    x, dx = A[0][r, c], A[1][i][r, c]
                    if not x.is_zero():
                        V[r, c] = x * t
                        V[m + r, m + c] = x * t
                    if not dx.is_zero():
                        V[r, m + c] = dx * t
                V[r, n + r] = t
                V[m + r, m + n + r] = t
            X = V.exp()
            if E is None:
                E, W = _split(X, 0, n, 0, n), _split(X, 0, n, n, m)
            dE.append(_split(X, 0, n, m, m + n))
            dW.append(_split(X, 0, n, m + n, 2 * m))
        return (E, dE), (W, dW)

    def stack(self, grid: list[list[tuple]]) -> tuple[Any, list[Any]]:
        return (_join([[b[0] for b in line] for line in grid]),
                [_join([[b[1][i] for b in line] for line in grid]) for i in range(self.p)])


def _balancing(G: np.ndarray) -> tuple[float, ...]:
    """Diagonal of powers of two that balances ``G`` (LAPACK ``dgebal``, job ``"S"``, step for
    step: ``scipy.linalg.matrix_balance(G, permute=False, separate=True)`` without importing
    scipy.linalg). Any such diagonal is an exact similarity; it only keeps the balls tight."""
    A = np.array(G, dtype=float)
    n = A.shape[0]
    scale = [1.0] * n
    sfmin1 = np.finfo(float).tiny / (np.finfo(float).eps / 2)
    sfmax1 = 1.0 / sfmin1
    sfmin2 = sfmin1 * 2.0
    sfmax2 = 1.0 / sfmin2
    noconv = True
    sweeps = 0
    while noconv and sweeps < 200:  # (LAPACK converges in a few; the cap only guards)
        noconv = False
        sweeps += 1
        for i in range(n):
            c = float(np.sqrt(np.dot(A[:, i], A[:, i])))
            r = float(np.sqrt(np.dot(A[i, :], A[i, :])))
            ca = float(np.max(np.abs(A[:, i])))
            ra = float(np.max(np.abs(A[i, :])))
            if c == 0.0 or r == 0.0:
                continue
            if not math.isfinite(c + ca + r + ra):
                return (1.0,) * n
            g = r / 2.0
            f = 1.0
            s = c + r
            while c < g and max(f, c, ca) < sfmax2 and min(r, g, ra) > sfmin2:
                f, c, ca, r, g, ra = f * 2.0, c * 2.0, ca * 2.0, r / 2.0, g / 2.0, ra / 2.0
            g = c / 2.0
            while g >= r and max(r, ra) < sfmax2 and min(f, c, g, ca) > sfmin2:
                f, c, g, ca, r, ra = f / 2.0, c / 2.0, g / 2.0, ca / 2.0, r * 2.0, ra * 2.0
            if c + r >= 0.95 * s:
                continue
            if f < 1.0 and scale[i] < 1.0 and f * scale[i] <= sfmin1:
                continue
            if f > 1.0 and scale[i] > 1.0 and scale[i] >= sfmax1 / f:
                continue
            scale[i] *= f
            noconv = True
            A[i, :] *= 1.0 / f
            A[:, i] *= f
    return tuple(float(x) for x in scale)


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


def _tight(mid: Any, grads: Sequence[Any], deltas: Sequence[Any], direct: Any) -> Any:
    """Mean-value enclosure ``mid + sum grads_i deltas_i``, intersected with ``direct``."""
    mv = mid
    for g, d in zip(grads, deltas, strict=True):
        mv = mv + g * d
    return mv.intersection(direct) if mv.overlaps(direct) else mv


# --------------------------------------------------------------------------------------------
# The encloser: ball coefficients of det(w I - G) over a piece of the box
# --------------------------------------------------------------------------------------------


Piece = tuple[tuple[float, float], ...]
"""A piece of the box: ``(lo, hi)`` for each coordinate that varies, in the encloser's order."""


@dataclass(frozen=True, slots=True)
class _Coefficients:
    """Ball coefficients (low to high) of ``det(w I - G)`` on a piece."""

    mid: list[Any]  # at the piece's midpoint
    box: list[Any] | None  # over the piece (mean-value form intersected with direct), or None
    grad: list[list[Any]]  # per coordinate: d coefficient / d x_i over the piece
    delta: list[Any]  # per coordinate: [x_i] - m_i


class _Encloser:
    """Ball data of one certificate: scope and gains as exact arb points, the coordinates that
    vary with their ranges, and caches of the enclosures per piece."""

    def __init__(self, scope: SampledScope, gains: Gains, tolerance: float) -> None:
        loop = scope.loop
        self.scope, self.gains, self.tolerance = scope, gains, tolerance
        self.model = loop.model
        imp = scope.implementation
        self.T = arb(imp.period)
        self.d = arb(imp.delay)
        self.Tmd = self.T - self.d
        self.zero = imp.delay == 0.0
        self.full = imp.delay == imp.period
        self.n_loop = loop.order
        self.n = sampled_order(loop, imp)
        iv = scope.interval
        K_ref = math.sqrt(iv.K_min * iv.K_max)
        self.s = sampled_state_scales(loop, K_ref)
        self.out = loop.states.index("tau_m") if "tau_m" in loop.states else loop.states.index(
            "tau")
        # exact balls of the fixed coordinates (Mgl = M g l in ball arithmetic)
        self.fixed = loop.coordinates(arb(iv.K_min), convert=arb)
        ranges = scope.coordinate_ranges()
        self.plant_coords = [c for c in self.model.coordinates if c in ranges]
        self.coords = list(self.plant_coords)
        self.lo = [ranges[c][0] for c in self.plant_coords]
        self.hi = [ranges[c][1] for c in self.plant_coords]
        self.gain_box = tolerance > 0.0
        g0 = gains.as_tuple()
        if self.gain_box:
            for name, g in zip(_GAINS, g0, strict=True):
                lo_b, hi_b = arb(g) * (1 - arb(tolerance)), arb(g) * (1 + arb(tolerance))
                lo_b, hi_b = (lo_b, hi_b) if g > 0 else (hi_b, lo_b)
                self.coords.append(name)
                self.lo.append(_down(lo_b.lower()))
                self.hi.append(_up(hi_b.upper()))
        self.fixed_gains = tuple(arb(g) for g in g0)
        self.p_plant = len(self.plant_coords)
        # over a lag interval the plant block's polynomials are enclosed by peeling the lag
        # states (:func:`_peel`); elsewhere Faddeev-LeVerrier is as tight and cheaper
        self.lag_varies = any(c in ("ta", "ts") for c in self.plant_coords)
        self.p = len(self.coords)
        # balancing similarity of G at the nominal point (powers of two)
        G = delta_matrices(loop, gains, [K_ref], imp)[0]
        self.dvec = _balancing(G)
        self.plant_cache: dict[Piece, Any] = {}
        self.affine_cache: dict[Piece, Any] = {}
        self.cache: dict[Piece, _Coefficients] = {}
        self.samples: dict[tuple[int, int, int], _Sample] = {}  # float grids, this call only
        self.regions: _RegionBounds | None = None  # damping/modulus bounds per piece
        # feedback components of the balanced row v_top D1: (index, s_j d_j) for the gain
        # products k f1, k f2, k
        self._vsc = tuple((j, self.s[j] * self.dvec[j]) for j in (0, 1, self.out))

    # pieces ---------------------------------------------------------------------------------

    def initial_pieces(self, n0: int = 64) -> list[Piece]:
        """The box cut into ``n0`` pieces along K (when K varies), whole in the rest."""
        rest = tuple(zip(self.lo, self.hi, strict=True))
        if not self.coords or self.coords[0] != "K":
            return [rest]
        lo, hi = self.lo[0], self.hi[0]
        edges = [lo + (hi - lo) * i / n0 for i in range(n0 + 1)]
        edges[-1] = hi
        return [((edges[i], edges[i + 1]), *rest[1:]) for i in range(n0)]

    def point(self, values: Mapping[str, float]) -> Piece:
        """The point piece at the given coordinate values (missing ones: the box centre)."""
        out = []
        for c, lo, hi in zip(self.coords, self.lo, self.hi, strict=True):
            v = float(values.get(c, 0.5 * (lo + hi)))
            v = min(max(v, lo), hi)
            out.append((v, v))
        return tuple(out)

    def midpoint(self, piece: Piece) -> dict[str, float]:
        """Coordinate values at the midpoint of a piece."""
        return {c: 0.5 * (a + b) for c, (a, b) in zip(self.coords, piece, strict=True)}

    def can_split(self, piece: Piece, i: int) -> bool:
        a, b = piece[i]
        mid = 0.5 * (a + b)
        width = _MIN_REL_WIDTH * max(self.hi[i] - self.lo[i], abs(self.hi[i]))
        return b - a > width and a < mid < b

    @staticmethod
    def split(piece: Piece, i: int) -> tuple[Piece, Piece]:
        a, b = piece[i]
        mid = 0.5 * (a + b)
        left = (*piece[:i], (a, mid), *piece[i + 1:])
        right = (*piece[:i], (mid, b), *piece[i + 1:])
        return left, right

    # enclosures -----------------------------------------------------------------------------

    def _x(self, values: Sequence[Any]) -> dict[str, Any]:
        x = dict(self.fixed)
        for c, v in zip(self.plant_coords, values, strict=True):
            x[c] = v
        return x

    def _blocks(self, ops: Any, x: Mapping[str, Any]) -> tuple[Any, Any]:
        A, B = self.model.open_loop(x)
        M0, gv, _, _ = _assemble(ops, A, B, self.s, self.T, self.d, self.Tmd, self.zero,
                                 self.full, want_phi=False)
        return M0, gv

    def _plant(self, pkey: Piece) -> tuple[Any, ...]:
        got = self.plant_cache.get(pkey)
        if got is not None:
            return got
        mid = [arb(0.5 * (a + b)) for a, b in pkey]
        M0m, gvm = self._blocks(_ArbOps, self._x(mid))
        if all(a == b for a, b in pkey):
            out = (M0m, gvm, None, [arb(0)] * len(pkey))
        else:
            p = self.p_plant
            vals = []
            for i, (a, b) in enumerate(pkey):
                d = [arb(0)] * p
                if a != b:
                    d[i] = arb(1)
                vals.append(_Grad(_ball(a, b), d))
            M0, gv = self._blocks(_GradOps(p), self._x(vals))
            deltas = [_ball(a, b) - 0.5 * (a + b) for a, b in pkey]
            out = (M0m, gvm, (M0, gv), deltas)
        if len(self.plant_cache) > 20000:
            self.plant_cache.clear()
        self.plant_cache[pkey] = out
        return out

    def _plant_polys(self, pkey: Piece) -> tuple[Any, ...]:
        """Polynomial data of a plant piece, from the plant block ``A11`` of the delta form.

        ``G0 = [[A11, b], [0, -1/T]]`` is block triangular (the held input is the last
        state) and the feedback is the rank-one ``gv v`` with ``v = [v_top, 0]``, so
        (matrix determinant lemma, ``v_top = [k f1 s0, k f2 s1, k s_out]`` on its three
        entries)::

            det(w I - G) = (w + 1/T) (det11 + v_top adj11 gv_top) + v_top adj11 b / T

        with ``det11 = det(w I - A11)`` and ``adj11 = adj(w I - A11)`` from Faddeev-LeVerrier
        on the n x n plant block alone: its eigenvalues are the plant's, not the held input's
        ``-1/T``, which keeps the ball recursion tight. Without a delay ``b = 0`` and the
        factor ``w + 1/T`` (the held input's ``z = 0``) is left out. Returns ``(at_mid,
        over_piece_or_None, deltas)`` with each part ``(det11, [a_gv_j], [a_b_j])`` (and their
        gradients over the piece)."""
        got = self.affine_cache.get(pkey)
        if got is not None:
            return got
        M0m, gvm, box, pdeltas = self._plant(pkey)
        at_m = _plant_poly(*self._blocks11(M0m, gvm), [], [], [], self._vsc)
        if box is None:
            out = (at_m, None, pdeltas)
        else:
            (M0b, dM0), (gvb, dgv) = box
            A, gt, bb = self._blocks11(M0b, gvb)
            dblocks = [self._blocks11(a, c) for a, c in zip(dM0, dgv, strict=True)]
            over = _plant_poly(A, gt, bb, [d[0] for d in dblocks], [d[1] for d in dblocks],
                               [d[2] for d in dblocks], self._vsc, peel=self.lag_varies)
            # values over the piece: mean-value form intersected with the direct enclosure
            vals, grads = over

            def tighten(xm: list[Any], xb: list[Any], pick: Any) -> list[Any]:
                return [_tight(x, [pick(g)[i] for g in grads], pdeltas, y)
                        for i, (x, y) in enumerate(zip(xm, xb, strict=True))]

            tight = (tighten(at_m[0], vals[0], lambda g: g[0]),
                     [tighten(at_m[1][j], vals[1][j], lambda g, j=j: g[1][j])
                      for j in range(len(vals[1]))],
                     [tighten(at_m[2][j], vals[2][j], lambda g, j=j: g[2][j])
                      for j in range(len(vals[2]))])
            out = (at_m, (tight, grads), pdeltas)
        if len(self.affine_cache) > 20000:
            self.affine_cache.clear()
        self.affine_cache[pkey] = out
        return out

    def _blocks11(self, M0: Any, gv: Any) -> tuple[Any, Any, Any]:
        """``(A11, gv_top, b)`` balanced by ``D1 = diag(dvec[:n])``."""
        n = self.n_loop
        A = _balance(_split(M0, 0, n, 0, n), self.dvec[:n])
        gt = arb_mat(n, 1)
        b = arb_mat(n, 1)
        for i in range(n):
            di = self.dvec[i]
            gt[i, 0] = gv[i, 0] / di if di != 1.0 else gv[i, 0]
            b[i, 0] = M0[i, n] / di if di != 1.0 else M0[i, n]
        return A, gt, b

    def coefficients(self, piece: Piece) -> _Coefficients:
        """Ball coefficients (low to high) of the sampled loop's polynomial at the midpoint and
        over the piece, with their gradients in every coordinate that varies."""
        got = self.cache.get(piece)
        if got is not None:
            return got
        pp = self.p_plant
        at_m, over, pdeltas = self._plant_polys(piece[:pp])
        gkey = piece[pp:]
        if self.gain_box:
            gm = [arb(0.5 * (a + b)) for a, b in gkey]
            gb = [_ball(a, b) for a, b in gkey]
            gdeltas = [_ball(a, b) - 0.5 * (a + b) for a, b in gkey]
        else:
            gm = gb = list(self.fixed_gains)
            gdeltas = []
        mid = self._combine(at_m, _gamma(*gm))
        if over is None and not self.gain_box:
            out = _Coefficients(mid, None, [], [])
        else:
            vals, pgrads = over if over is not None else (at_m, [])
            gam = _gamma(*gb)
            naive = self._combine(vals, gam)
            grad = [self._combine(gr, gam) for gr in pgrads]
            if over is None:  # the plant part is a point: zero gradients in its coordinates
                grad = [[arb(0)] * len(mid) for _ in pdeltas]
            if self.gain_box:
                f1, f2, k = gb
                zero = arb(0)
                for dg in ((k, zero, zero), (zero, k, zero), (f1, f2, arb(1))):
                    grad.append(self._combine(vals, dg, with_det=False))
            deltas = [*pdeltas, *gdeltas]
            tight = [_tight(x, [g[i] for g in grad], deltas, naive[i])
                     for i, x in enumerate(mid)]
            tight[-1] = mid[-1]  # monic: exactly 1
            out = _Coefficients(mid, tight, grad, deltas)
        if len(self.cache) > 40000:
            self.cache.clear()
        self.cache[piece] = out
        return out

    def _combine(self, parts: tuple[Any, ...], gam: tuple[Any, Any, Any], *,
                 with_det: bool = True) -> list[Any]:
        """Coefficients (low to high) of the sampled loop's polynomial from plant data
        ``(det11, [a_gv_j], [a_b_j])`` (values, or their derivatives in one coordinate) and
        gain products ``gam`` (or their derivatives in one gain: then ``with_det`` False)."""
        # (sums start at their first term: adding the exact 0 first changes no ball)
        det11, agv, ab = parts
        n = self.n_loop
        g0, g1, g2 = gam
        a0, a1, a2 = agv
        p0 = [g0 * a0[i] + g1 * a1[i] + g2 * a2[i] for i in range(n + 1)]
        if with_det:
            p0 = [d + x for d, x in zip(det11, p0, strict=True)]
        if self.zero:
            return p0
        T = self.T
        invT = 1 / T
        b0, b1, b2 = ab
        out = [invT * p0[0]]
        out += [p0[i - 1] + invT * p0[i] for i in range(1, n + 1)]
        out.append(p0[n])
        for i in range(n):
            out[i] = out[i] + (g0 * b0[i] + g1 * b1[i] + g2 * b2[i]) / T
        return out


def _gamma(f1: Any, f2: Any, k: Any) -> tuple[Any, Any, Any]:
    return (k * f1, k * f2, k)


# Characteristic polynomial and adjugate columns by peeling lag states -----------------------
#
# A (value, gradients) polynomial: coefficients low to high, and per coordinate the same for
# its derivative. Faddeev-LeVerrier turns the radius of a ball entry into a radius of every
# coefficient amplified by |largest eigenvalue|^k / |coefficient| (the Newton identities
# cancel), which over a lag interval (the lag's state has the loop's fastest eigenvalue, and
# its entries vary with 1/ta or 1/ts) makes every enclosure useless. A lag state is a source
# (the actuator: nothing but its own state drives it) or a sink (the sensor: it drives nothing
# of the plant), so the plant block is block triangular in it, and det and adj follow from
# the smaller block's exactly (the block formulas below): the lag's entries then enter only
# through products and sums.


def _gp_pad(v: list[Any], n: int) -> list[Any]:
    return v + [arb(0)] * (n - len(v))


def _gp_add(P: tuple, Q: tuple) -> tuple:
    n = max(len(P[0]), len(Q[0]))
    v = [a + b for a, b in zip(_gp_pad(P[0], n), _gp_pad(Q[0], n), strict=True)]
    d = [[a + b for a, b in zip(_gp_pad(x, n), _gp_pad(y, n), strict=True)]
         for x, y in zip(P[1], Q[1], strict=True)]
    return v, d


def _conv(a: list[Any], b: list[Any]) -> list[Any]:
    out = [arb(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        if x.is_zero():
            continue
        for j, y in enumerate(b):
            out[i + j] = out[i + j] + x * y
    return out


def _gp_mul(P: tuple, Q: tuple) -> tuple:
    v = _conv(P[0], Q[0])
    d = [[a + b for a, b in zip(_conv(dp, Q[0]), _conv(P[0], dq), strict=True)]
         for dp, dq in zip(P[1], Q[1], strict=True)]
    return v, d


def _gp_scalar(x: Any, dx: list[Any]) -> tuple:
    return [x], [[g] for g in dx]


def _fl_full(A: Any, dA: list[Any], vecs: list[Any], dvecs: list[list[Any]]
             ) -> tuple[tuple, list[list[tuple]]]:
    """Faddeev-LeVerrier with gradients: ``det(w I - A)`` and every row of ``adj(w I - A) g``
    for each column ``g`` of ``vecs``."""
    n = A.nrows()
    p = len(dA)
    N, dN = _eye(n), [A * 0 for _ in range(p)]
    c, dc = [_arb(1.0)], [[_arb(0.0)] for _ in range(p)]
    us = [[g] for g in vecs]  # us[v][k] = N_k g
    dus = [[list(dg)] for dg in dvecs]
    for k in range(1, n + 1):
        MN = A * N
        dMN = [A * y + x * N for x, y in zip(dA, dN, strict=True)]
        ck = -MN.trace() / k
        c.append(ck)
        N = MN + _eye(n) * ck
        for i, X in enumerate(dMN):
            dck = -X.trace() / k
            dc[i].append(dck)
            dN[i] = X + _eye(n) * dck
        if k < n:
            for v, g in enumerate(vecs):
                us[v].append(N * g)
                dus[v].append([dN[i] * g + N * dvecs[v][i] for i in range(p)])
    det = (c[::-1], [x[::-1] for x in dc])
    out = []
    for v in range(len(vecs)):
        rows = []
        for r in range(n):
            val = [us[v][n - 1 - i][r, 0] for i in range(n)]
            grads = [[dus[v][n - 1 - i][j][r, 0] for i in range(n)] for j in range(p)]
            rows.append((val, grads))
        out.append(rows)
    return det, out


def _entry_zero(A: Any, dA: list[Any], i: int, j: int) -> bool:
    return A[i, j].is_zero() and all(d[i, j].is_zero() for d in dA)


def _peel(A: Any, dA: list[Any], vecs: list[Any], dvecs: list[list[Any]]
          ) -> tuple[tuple, list[list[tuple]]]:
    """``det(w I - A)`` and the rows of ``adj(w I - A) g`` (with gradients), peeling every
    state that is a source or a sink of ``A`` (in value and every gradient) before
    Faddeev-LeVerrier on what is left."""
    n = A.nrows()
    p = len(dA)
    kind = j = None
    for jj in range(n - 1, -1, -1):
        if all(_entry_zero(A, dA, i, jj) for i in range(n) if i != jj):
            kind, j = "sink", jj  # column jj: only its diagonal
            break
        if all(_entry_zero(A, dA, jj, i) for i in range(n) if i != jj):
            kind, j = "source", jj  # row jj: only its diagonal
            break
    if kind is None or n == 1:
        if n == 1:
            det = ([-A[0, 0], arb(1)], [[-d[0, 0], arb(0)] for d in dA])
            return det, [[_gp_scalar(g[0, 0], [dg[k][0, 0] for k in range(p)])]
                         for g, dg in zip(vecs, dvecs, strict=True)]
        return _fl_full(A, dA, vecs, dvecs)
    o = [i for i in range(n) if i != j]

    def sub(X: Any) -> Any:
        Y = arb_mat(n - 1, n - 1)
        for a, i in enumerate(o):
            for b, k in enumerate(o):
                Y[a, b] = X[i, k]
        return Y

    def col(X: Any, rows: list[int], c: int) -> Any:
        Y = arb_mat(len(rows), 1)
        for a, i in enumerate(rows):
            Y[a, 0] = X[i, c]
        return Y

    def scal(X: Any, dX: list[Any], i: int, c: int) -> tuple:
        return _gp_scalar(X[i, c], [d[i, c] for d in dX])

    P, dP = sub(A), [sub(d) for d in dA]
    sub_vecs = [col(g, o, 0) for g in vecs]
    sub_dvecs = [[col(x, o, 0) for x in dg] for dg in dvecs]
    if kind == "source":  # adj needs adj(X) c too, c the lag's column
        sub_vecs.append(col(A, o, j))
        sub_dvecs.append([col(d, o, j) for d in dA])
    detX, adjs = _peel(P, dP, sub_vecs, sub_dvecs)
    y = ([-A[j, j], arb(1)], [[-d[j, j], arb(0)] for d in dA])  # w - a_jj
    det = _gp_mul(detX, y)
    out = []
    for v, (g, dg) in enumerate(zip(vecs, dvecs, strict=True)):
        u = adjs[v]
        gj = _gp_scalar(g[j, 0], [x[j, 0] for x in dg])
        rows: list[tuple | None] = [None] * n
        if kind == "sink":
            # adj = [[y adj X, 0], [r adj X, det X]], r = A[j, o]
            for a, i in enumerate(o):
                rows[i] = _gp_mul(y, u[a])
            last = _gp_mul(detX, gj)
            for a, i in enumerate(o):
                last = _gp_add(last, _gp_mul(scal(A, dA, j, i), u[a]))
            rows[j] = last
        else:
            # adj = [[y adj X, adj X c], [0, det X]], c = A[o, j]
            wc = adjs[-1]
            for a, i in enumerate(o):
                rows[i] = _gp_add(_gp_mul(y, u[a]), _gp_mul(wc[a], gj))
            rows[j] = _gp_mul(detX, gj)
        out.append(rows)
    return det, out


def _plant_poly(A: Any, gt: Any, b: Any, dA: list[Any], dgt: list[Any], db: list[Any],
                vsc: tuple[tuple[int, float], ...], *, peel: bool = False) -> tuple[Any, ...]:
    """Faddeev-LeVerrier on the plant block ``A`` (n x n) with the adjugate columns
    ``adj(w I - A) gt`` and ``adj(w I - A) b``: returns ``(det, [a_gt_j], [a_b_j])``
    (coefficients low to high; for each feedback component ``(index, scale)`` of ``vsc``,
    ``scale`` times that row), and with derivatives also their gradients:
    ``((values), [per coordinate (values)])``. ``peel``: remove the lag states first
    (:func:`_peel`; the same polynomials, enclosed without Faddeev-LeVerrier's amplification
    over a lag interval)."""
    n = A.nrows()
    p = len(dA)
    det, (ag, ab) = (_peel if peel else _fl_full)(A, dA, [gt, b], [dgt, db])

    def rows(us: list[tuple], which: int) -> list[list[Any]]:
        # coefficient of w^i (low to high) in adj(wI - A) u; w^n: 0
        out = []
        for idx, sc in vsc:
            poly = us[idx]
            seq = poly[0] if which < 0 else poly[1][which]
            out.append([x * sc for x in _gp_pad(seq, n)] + [arb(0)])
        return out

    vals = (_gp_pad(det[0], n + 1), rows(ag, -1), rows(ab, -1))
    if not p:
        return vals
    return vals, [(_gp_pad(det[1][j], n + 1), rows(ag, j), rows(ab, j)) for j in range(p)]


# --------------------------------------------------------------------------------------------
# Decay: bilinear map and Lienard-Chipart
# --------------------------------------------------------------------------------------------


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
    out = []
    for i in range(len(g)):
        acc = g[0] * R[0][i]
        for j in range(1, len(g)):
            acc = acc + g[j] * R[j][i]
        out.append(acc)
    return out


def _det(M: list[list[Any]]) -> Any:
    """Determinant by Laplace expansion over column subsets (division-free, any ring type;
    structural zeros, given as None, are skipped)."""
    n = len(M)
    memo: dict[tuple[int, ...], Any] = {}

    def minor(row: int, cols: tuple[int, ...]) -> Any:
        if row == n:
            return 1
        got = memo.get(cols)
        if got is not None:
            return got
        total = None
        for idx, c in enumerate(cols):
            x = M[row][c]
            if x is None:
                continue
            sub = minor(row + 1, cols[:idx] + cols[idx + 1:])
            if isinstance(sub, int):
                if sub == 0:
                    continue
                term = x  # sub == 1: the last row
            else:
                term = x * sub
            if total is None:
                total = -term if idx % 2 else term
            else:
                total = total - term if idx % 2 else total + term
        out = 0 if total is None else total
        memo[cols] = out
        return out

    return minor(0, tuple(range(n)))


def _conditions(a: list[Any]) -> list[Any]:
    """Lienard-Chipart quantities of ``sum a_i sigma^i`` (any degree >= 1), for any number
    type: the polynomial is Hurwitz iff all are positive, given a positive leading coefficient.
    Coefficients ``c_1..c_n`` and the Hurwitz determinants ``Delta_(n-1), Delta_(n-3), ...``
    (closed forms for degrees 4 and 5)."""
    n = len(a) - 1
    c = [a[n - i] for i in range(n + 1)]  # c0 s^n + c1 s^(n-1) + ...
    if n == 4:
        d3 = c[1] * c[2] * c[3] - c[1] * c[1] * c[4] - c[0] * c[3] * c[3]
        return [*c[1:], d3]
    if n == 5:
        d2 = c[1] * c[2] - c[0] * c[3]
        e = c[1] * c[4] - c[0] * c[5]
        d4 = d2 * (c[3] * c[4] - c[2] * c[5]) - e * e
        return [*c[1:], d2, d4]
    if n == 6:
        # Delta_5 by the last column, its 4 x 4 minors by the first, the 3 x 3 ones by their
        # last row (2 x 2 minors shared); Delta_3 reuses two of them
        c0, c1, c2, c3, c4, c5, c6 = c
        p1, p2, p3 = c4 * c5 - c6 * c3, c2 * c5 - c6 * c1, c2 * c3 - c4 * c1
        q2, q3 = c3 * c5, c3 * c3 - c5 * c1
        A = c0 * p1 - c2 * p2 + c4 * p3
        A1 = c3 * p3 - c1 * p2
        B = c0 * (c5 * c5) - c2 * q2 + c4 * q3
        B1 = c3 * q3 - c1 * q2
        d5 = c5 * (c1 * A - c0 * B) - c6 * (c1 * A1 - c0 * B1)
        d3 = c1 * p3 - c0 * q3
        return [*c[1:], d5, d3]
    out = list(c[1:])
    for k in range(n - 1, 1, -2):
        H = [[c[2 * j - i] if 0 <= 2 * j - i <= n else None for j in range(1, k + 1)]
             for i in range(1, k + 1)]
        out.append(_det(H))
    return out


def _lc_conditions(cf: _Coefficients, R: list[list[Any]]
                   ) -> tuple[int, list[Any], list[Any], list[Any]] | None:
    """Lienard-Chipart quantities of the bilinear image on a piece: ``(sign, q_mid, q, grads)``
    with ``sign`` the proven sign of the leading coefficient, ``q`` the enclosures over the
    piece and ``grads`` their gradients (``_Grad``; empty on a point piece); None when the
    leading coefficient's sign is not proven."""
    h_m = _apply(R, cf.mid)
    lead = h_m[-1]
    if cf.box is not None:
        h_b = _apply(R, cf.box)
        dh = [_apply(R, d) for d in cf.grad]
        lead_b = _tight(lead, [d[-1] for d in dh], cf.delta, h_b[-1])
    else:
        lead_b = lead
    if lead_b > 0:
        sign = 1
    elif lead_b < 0:
        sign = -1
    else:
        return None
    q_m = _conditions([sign * x for x in h_m])
    if cf.box is None:
        return sign, q_m, q_m, []
    p = len(cf.delta)
    grads = _conditions([_Grad(sign * h_b[j], [sign * dh[i][j] for i in range(p)])
                         for j in range(len(h_b))])
    q = [_tight(qm, qd.d, cf.delta, qd.x) for qm, qd in zip(q_m, grads, strict=True)]
    return sign, q_m, q, grads


_FACE_DEPTH = 3
"""How often :func:`_on_faces` may move to a face of a face."""


def _on_faces(enc: _Encloser, R: list[list[Any]], piece: Piece, grad: Sequence[Any], j: int,
              sign: int, depth: int = 0) -> int:
    """Sign of the Lienard-Chipart quantity ``q_j`` over a piece from its worst face.

    Where the gradient enclosure of ``q_j`` over the piece has a proven sign in a coordinate,
    ``q_j`` is monotone in it on the whole piece, so its smallest value lies on the face with
    that coordinate at its low end (gradient > 0) or high end (gradient < 0); with several such
    coordinates, on the face that fixes all of them (a sub-box of the piece). ``+1``: ``q_j > 0``
    is proven on that face, hence on the piece; ``-1``: ``q_j < 0`` is proven on the face (a
    part of the piece: the rate is refuted there); 0: undecided."""
    sub = _collapse(piece, grad, low=True)
    if sub == piece:
        return 0
    got = _lc_conditions(enc.coefficients(sub), R)
    if got is None or got[0] != sign:
        return 0
    _, _, q, grads = got
    if q[j] > 0:
        return 1
    if q[j] < 0:
        return -1
    if not grads or depth + 1 >= _FACE_DEPTH:
        return 0
    return _on_faces(enc, R, sub, grads[j].d, j, sign, depth + 1)


def _decay_verdict(cf: _Coefficients, R: list[list[Any]], enc: _Encloser,
                   piece: Piece | None = None, *, faces: bool = True
                   ) -> tuple[int, int | None]:
    """``(+1, None)`` if proven Schur (radius r) on the whole piece, ``(-1, None)`` if refuted,
    ``(0, i)`` undecided (``i``: the coordinate to split). With ``piece`` and ``faces``, a
    quantity undecided on the piece is tried on its worst face (:func:`_on_faces`)."""
    got = _lc_conditions(cf, R)
    if got is None:
        return 0, _widest(enc, cf)
    sign, q_m, q, grads = got
    if all(x > 0 for x in q):
        return 1, None
    if any(x < 0 for x in q):
        return -1, None
    if faces and piece is not None and grads:
        verdicts = []
        for j, x in enumerate(q):
            if x > 0:
                continue
            v = _on_faces(enc, R, piece, grads[j].d, j, sign)
            if v == -1:
                return -1, None
            verdicts.append(v)
            if v == 0:
                break
        if all(v == 1 for v in verdicts):
            return 1, None
    if cf.box is None or len(cf.delta) == 1:
        return 0, 0
    # split the coordinate that contributes most to the undecided conditions
    score = [0.0] * len(cf.delta)
    for qm, qd, x in zip(q_m, grads, q, strict=True):
        if x > 0:
            continue
        scale = max(abs(float(qm.mid())), float(x.rad()), 1e-300)
        for i, (g, d) in enumerate(zip(qd.d, cf.delta, strict=True)):
            score[i] = max(score[i], float((g * d).abs_upper()) / scale)
    return 0, int(np.argmax(score))


def _widest(enc: _Encloser, cf: _Coefficients) -> int:
    if len(cf.delta) <= 1:
        return 0
    return int(np.argmax([float(d.rad()) / max(h - lo, 1e-300)
                          for d, lo, h in zip(cf.delta, enc.lo, enc.hi, strict=True)]))


@dataclass(frozen=True, slots=True)
class _Outcome:
    verdict: int  # +1 proven, -1 refuted on a piece, 0 undecided (resolution exhausted)
    piece: Piece | None  # where it failed (None when proven)
    pieces: int


def _test(enc: _Encloser, alpha: float, *, n0: int = 64, max_pieces: int = _MAX_PIECES,
          faces: bool = True, deadline: float = math.inf) -> _Outcome:
    """Rigorous test of ``rho(Phi_cl) < exp(-alpha T)`` on the whole box (``faces``: also on
    the worst face of a piece where a quantity is monotone, :func:`_on_faces`). Undecided
    once ``max_pieces`` pieces are tested or the process CPU time passes ``deadline``."""
    stack = enc.initial_pieces(n0)[::-1]
    pieces = 0
    R = _mobius(enc.T, alpha, enc.n)
    while stack:
        # both caps are hard ones: never more than max_pieces, nothing begun after deadline
        if pieces >= max_pieces or (pieces and time.process_time() > deadline):
            return _Outcome(0, stack[-1], pieces)
        piece = stack.pop()
        pieces += 1
        verdict, i = _decay_verdict(enc.coefficients(piece), R, enc, piece, faces=faces)
        if verdict == 1:
            continue
        if verdict == -1:
            return _Outcome(-1, piece, pieces)
        order = [i] + [j for j in range(len(piece)) if j != i] if i is not None else []
        j = next((j for j in order if enc.can_split(piece, j)), None)
        if j is None or pieces > max_pieces:
            return _Outcome(0, piece, pieces)
        left, right = enc.split(piece, j)
        stack += [right, left]
    return _Outcome(1, None, pieces)


def _point_refutes(enc: _Encloser, values: Mapping[str, float], alpha: float) -> bool:
    cf = enc.coefficients(enc.point(values))
    return _decay_verdict(cf, _mobius(enc.T, alpha, enc.n), enc)[0] == -1


# --------------------------------------------------------------------------------------------
# Screening (floating point: chooses the levels to test, never a claim)
# --------------------------------------------------------------------------------------------


def _gain_points(gains: Gains, tolerance: float, interior: int, seed: int
                 ) -> list[tuple[float, float, float]]:
    g = gains.as_tuple()
    if tolerance == 0.0:
        return [g]
    pts = [tuple(x * (1 + e * tolerance) for x, e in zip(g, c, strict=True))
           for c in itertools.product((-1.0, 1.0), repeat=3)]
    pts.append(g)
    if interior:
        rng = np.random.default_rng(seed)
        for e in rng.uniform(-1.0, 1.0, size=(interior, 3)):
            pts.append(tuple(x * (1 + ei * tolerance) for x, ei in zip(g, e, strict=True)))
    return pts


def _grid(interval: StiffnessInterval, points: int) -> np.ndarray:
    lo, hi = interval.K_min, interval.K_max
    if lo == hi:
        return np.array([lo])
    return np.unique(np.concatenate([np.linspace(lo, hi, points // 2),
                                     np.geomspace(lo, hi, points - points // 2)]))


@dataclass(frozen=True, slots=True)
class _Sample:
    """Float equivalent roots on a grid of the box (not a certificate)."""

    points: list[dict[str, float]]  # coordinate values (K, plant coordinates, gains)
    roots: np.ndarray  # (N, m) equivalent roots, 1/s


def _sample(scope: SampledScope, gains: Gains, tolerance: float, *, points: int = _SCREEN,
            interior: int = 0, seed: int = 0, enc: _Encloser | None = None) -> _Sample:
    """Equivalent roots at the corners and centre of the parameter and gain boxes (and
    ``interior`` random gain points) on a K grid. With ``enc`` (an encloser of this very scope,
    gains and tolerance) the grid is computed once per encloser, i.e. once per call of the
    public functions."""
    key = (points, interior, seed)
    if enc is not None and enc.scope == scope and enc.gains == gains \
            and enc.tolerance == tolerance:
        got = enc.samples.get(key)
        if got is None:
            got = enc.samples[key] = _sample(scope, gains, tolerance, points=points,
                                             interior=interior, seed=seed)
        return got
    Ks = _grid(scope.interval, points)
    corners = scope.corner_coordinates()
    gpts = _gain_points(gains, tolerance, interior, seed)
    rows: list[dict[str, float]] = []
    for c in corners:
        for g in gpts:
            for K in Ks:
                rows.append({"K": float(K), **c, "f1": g[0], "f2": g[1], "k": g[2]})
    roots = _roots_at(scope, rows)
    return _Sample(rows, roots)


def sample_equivalent_roots(scope: SampledScope, gains: Gains, *, tolerance: float = 0.0,
                            points: int = _SCREEN, interior: int = 0, seed: int = 0
                            ) -> tuple[list[dict[str, float]], np.ndarray]:
    """Equivalent roots ``ln(z)/T`` on a grid of the box (floating point, not a certificate):
    every corner and the centre of the parameter and lag boxes, the gain-box corners, centre
    and ``interior`` random gains, on a K grid.

    Parameters
    ----------
    scope : SampledScope
        The box.
    gains : Gains
        Nominal gains.
    tolerance : float, optional
        Relative gain error t.
    points : int, optional
        K grid size.
    interior : int, optional
        Random interior gain points.
    seed : int, optional
        Seed of the interior points.

    Returns
    -------
    points : list of dict
        Coordinates of each point (``K``, the loop coordinates that vary, ``f1``, ``f2``,
        ``k``).
    roots : numpy.ndarray
        Complex, shape ``(len(points), m)``, 1/s.
    """
    s = _sample(scope, gains, _check_gains(gains, tolerance), points=points,
                interior=interior, seed=seed)
    return s.points, s.roots


def _roots_at(scope: SampledScope, rows: list[dict[str, float]]) -> np.ndarray:
    """Equivalent roots at many points; the matrix exponentials once per plant point (K and
    coordinates), the gains only in the rank-one feedback."""
    loop = scope.loop
    names = [c for c in loop.model.coordinates if c != "K" and c in rows[0]]
    keys = [(r["K"], *(r[n] for n in names)) for r in rows]
    uniq: dict[tuple[float, ...], int] = {}
    for key in keys:
        uniq.setdefault(key, len(uniq))
    plant = np.array(list(uniq), dtype=float).reshape(len(uniq), 1 + len(names))
    idx = np.array([uniq[k] for k in keys])
    imp = scope.implementation
    iv = scope.interval
    K_ref = math.sqrt(iv.K_min * iv.K_max)
    M0s, gvs = [], []
    s = None
    for i0 in range(0, len(plant), 256):
        sl = slice(i0, i0 + 256)
        M0, gv, s = delta_blocks(loop, plant[sl, 0], imp, K_ref=K_ref,
                                 coordinates={n: plant[sl, 1 + j] for j, n in enumerate(names)})
        M0s.append(M0)
        gvs.append(gv)
    M0 = np.concatenate(M0s)[idx]
    gv = np.concatenate(gvs)[idx]
    G = M0 - gv @ feedback_rows(loop, [[r["f1"], r["f2"], r["k"]] for r in rows], s)
    m = sampled_order(loop, imp)
    return equivalent_roots(np.linalg.eigvals(G[:, :m, :m]), imp.period)


def _rates_at(scope: SampledScope, rows: list[dict[str, float]]) -> np.ndarray:
    return -np.max(_roots_at(scope, rows).real, axis=1)


def screen_sampled(plant: Any, gains: Gains, interval: StiffnessInterval | None = None,
                   implementation: Implementation | None = None, *, points: int = _SCREEN,
                   tolerance: float = 0.0, uncertainty: Any = None,
                   lags: Mapping[str, tuple[float, float]] | None = None
                   ) -> tuple[float, float]:
    """Floating-point worst case over a grid of the box, refined by a bounded search in K.

    Parameters
    ----------
    plant : Robot, Loop or SampledScope
        The loop (a Robot: its paper loop), or a whole scope.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval, optional
        Stiffness interval, N m/rad (with a Robot or Loop).
    implementation : Implementation, optional
        Period, delay and hold (with a Robot or Loop).
    points : int, optional
        Grid size in K (default 96).
    tolerance : float, optional
        Relative gain error t of the gain box (default 0).
    uncertainty : UncertaintyBox, optional
        Box of robot parameters.
    lags : mapping, optional
        Lag intervals ``{"ta": (lo, hi)}``, s.

    Returns
    -------
    tuple of float
        ``(rate, K)``: smallest decay rate found (1/s) and where (N m/rad). Not a certificate.
    """
    scope = _scope(plant, interval, implementation, uncertainty, lags)
    rate, where = _screen(scope, gains, _check_gains(gains, tolerance), points=points)
    return rate, where["K"]


def _sign1(x: float) -> float:
    return 1.0 if x >= 0.0 else -1.0


def _fminbound(f: Any, x1: float, x2: float, xatol: float, maxfun: int = 500
               ) -> tuple[float, float]:
    """``(x, f(x))`` near a local minimum of ``f`` on ``[x1, x2]``: Brent's bounded search,
    step for step that of ``scipy.optimize.minimize_scalar(method="bounded")`` (its import costs
    more than the search; floating point, it only picks where to look)."""
    sqrt_eps = math.sqrt(2.2e-16)
    golden_mean = 0.5 * (3.0 - math.sqrt(5.0))
    a, b = x1, x2
    fulc = a + golden_mean * (b - a)
    nfc, xf = fulc, fulc
    rat = e = 0.0
    fx = f(xf)
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = sqrt_eps * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        if abs(e) > tol1:  # a parabolic fit
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = rat
            if abs(p) < abs(0.5 * q * r) and p > q * (a - xf) and p < q * (b - xf):
                rat = (p + 0.0) / q
                x = xf + rat
                if (x - a) < tol2 or (b - x) < tol2:
                    rat = tol1 * _sign1(xm - xf)
            else:
                golden = True
        if golden:
            e = (a - xf) if xf >= xm else (b - xf)
            rat = golden_mean * e
        x = xf + _sign1(rat) * max(abs(rat), tol1)
        fu = f(x)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if fu <= fnfc or nfc == xf:
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif fu <= ffulc or fulc in (xf, nfc):
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = sqrt_eps * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxfun:
            break
    return xf, fx


def _screen(scope: SampledScope, gains: Gains, tolerance: float, *, points: int = _SCREEN,
            enc: _Encloser | None = None, clear: bool = False
            ) -> tuple[float, dict[str, float]]:
    """Floating-point worst decay rate over a grid of the box and where it is, refined in K.
    ``clear`` (one loop, the gains alone): skip the refinement where the grid's worst rate is
    positive by more than twice its differences to the neighbouring grid points (a stability
    verdict: the search inside the cell cannot then make it negative on any smooth stretch)."""
    iv, imp, loop = scope.interval, scope.implementation, scope.loop
    lo, hi = iv.K_min, iv.K_max
    g = gains.as_tuple()
    base = {"f1": g[0], "f2": g[1], "k": g[2]}
    if not scope.ranges and tolerance == 0.0:
        # one loop, the gains alone: the K grid of the paper's certificate
        if lo == hi:
            return float(sampled_decay_rates(loop, gains, [lo], imp)[0]), {"K": lo, **base}
        Ks = _grid(iv, points)
        rates = sampled_decay_rates(loop, gains, Ks, imp)
        i = int(np.argmin(rates))
        best, K_best = float(rates[i]), float(Ks[i])
        a, b = float(Ks[max(i - 1, 0)]), float(Ks[min(i + 1, len(Ks) - 1)])
        if clear:
            near = max(abs(best - float(rates[j])) for j in (max(i - 1, 0),
                                                             min(i + 1, len(Ks) - 1)))
            if math.isfinite(best) and best > 2.0 * near:
                return best, {"K": K_best, **base}
        if b > a:
            x, fx = _fminbound(lambda K: float(sampled_decay_rates(loop, gains, [K], imp)[0]),
                               a, b, 1e-9 * (b - a))
            if fx < best:
                best, K_best = float(fx), float(x)
        return best, {"K": K_best, **base}
    sample = _sample(scope, gains, tolerance, points=points, enc=enc)
    rates = -np.max(sample.roots.real, axis=1)
    i = int(np.argmin(rates))
    best, where = float(rates[i]), dict(sample.points[i])
    if lo < hi:
        Ks = _grid(iv, points)
        j = int(np.searchsorted(Ks, where["K"]))
        a, b = float(Ks[max(j - 1, 0)]), float(Ks[min(j + 1, len(Ks) - 1)])
        if b > a:
            def f(K: float) -> float:
                return float(_rates_at(scope, [{**where, "K": float(K)}])[0])

            x, fx = _fminbound(f, a, b, 1e-9 * (b - a))
            if fx < best:
                best, where = float(fx), {**where, "K": float(x)}
    return best, where


# --------------------------------------------------------------------------------------------
# The decay certificate
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SampledCertificate:
    """Proven bracket on the worst-case decay rate of the sampled-data loop over a box.

    Parameters
    ----------
    robot : Robot
        Nominal robot (the box centre with an uncertainty box).
    gains : Gains
        The gains certified (their exact binary values; with ``tolerance`` the box centre).
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    implementation : Implementation
        Period, delay and hold.
    decay_rate : float
        Certified rate alpha, 1/s: for every point of the box, the spectral radius of
        ``Phi_cl`` is below ``exp(-alpha T)``. At most 0 when stability is not certified.
    refuted_rate : float
        A rate proven wrong at ``worst_case``, 1/s (``inf`` if no refutation was found).
    worst_case_K : float
        Stiffness where the screening found the slowest mode, N m/rad.
    screened_rate : float
        The floating-point worst case over the screening grid, 1/s (not a certificate).
    pieces : int
        Pieces of the box in the final rigorous test.
    method : str
        :data:`METHOD`.
    wall_time : float
        Seconds spent.
    loop : Loop or None, optional
        The nominal loop (None: the paper's loop of ``robot``).
    tolerance : float, optional
        Relative gain error t of the gain box covered (0: the gains alone).
    ranges : tuple of (str, float, float), optional
        Parameter intervals covered (:attr:`SampledScope.ranges`).
    worst_case : tuple of (str, float), optional
        Coordinates of the screened worst point (K, parameters, gains).
    undecided_rate : float, optional
        The lowest rate tested that the rigorous test left undecided within its caps
        (neither proven nor refuted), 1/s; ``inf`` if none. Finite: the budget (pieces or
        time), not a refutation, stopped the tightening (see :attr:`limited`).
    pieces_total : int, optional
        Pieces tested in all, over every rigorous test (at most ``budget``, or 400 when the
        screening finds an unstable point).
    budget : int, optional
        The cap on ``pieces_total`` the certificate ran with (0: not recorded).
    cpu_time : float, optional
        CPU seconds of the process spent on the certificate (0: not recorded).
    time_limit : float, optional
        The cap on ``cpu_time`` it ran with, s (``inf``: none).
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
    loop: Loop | None = None
    tolerance: float = 0.0
    ranges: tuple[tuple[str, float, float], ...] = ()
    worst_case: tuple[tuple[str, float], ...] = ()
    undecided_rate: float = math.inf
    pieces_total: int = 0
    budget: int = 0
    cpu_time: float = 0.0
    time_limit: float = math.inf

    @property
    def limited(self) -> bool:
        """Whether the budget (pieces or CPU time) stopped the tightening: a rate above
        ``decay_rate`` (at ``undecided_rate``) was left undecided, so ``decay_rate`` is the
        best bound proven within the budget and may lie well below the true worst case
        (``-inf``: nothing proven at all); ``screened_rate`` is the floating-point worst
        case (not a proof)."""
        return math.isfinite(self.undecided_rate)

    @property
    def claim(self) -> str:
        """One truthful sentence: the rate proven, and the screened (floating-point, not a
        proof) worst case when the budget left the bracket open."""
        scr = f"the floating-point worst case on the screening grid is {self.screened_rate:.6g} 1/s"
        if not math.isfinite(self.decay_rate):
            return (f"no decay rate proven within {self.pieces_total} pieces and "
                    f"{self.cpu_time:.3g} CPU s (no claim); {scr} (not a proof)")
        text = f"certified decay rate >= {self.decay_rate:.6g} 1/s"
        if self.limited:
            return (f"{text} (the budget stopped the tightening at {self.pieces_total} "
                    f"pieces and {self.cpu_time:.3g} CPU s; {self.undecided_rate:.6g} 1/s "
                    f"left undecided); {scr} (not a proof)")
        if math.isfinite(self.refuted_rate):
            return f"{text}; {self.refuted_rate:.10g} 1/s is refuted"
        return text

    @property
    def scope(self) -> SampledScope:
        """The set covered (besides the gain box)."""
        return SampledScope(self.loop or Loop.compliant_sole(self.robot), self.interval,
                            self.implementation, self.ranges)

    @property
    def robustly_stable(self) -> bool:
        """Whether stability is certified for every point of the scope (``decay_rate > 0``):
        the name every decay certificate shares (``stable`` alone means one point)."""
        return self.decay_rate > 0.0

    @property
    def spectral_radius_bound(self) -> float:
        """``exp(-decay_rate T)``: proven bound on the spectral radius over the box."""
        return math.exp(-self.decay_rate * self.implementation.period)

    @property
    def upper_bound(self) -> float | None:
        """The continuous loop's bound on any gains' worst-case rate (the limit of the sampled
        loop as T -> 0), 1/s, where one is proven: ``w(K_min)`` for the paper's loop (its
        smallest value over a box of M, g, l, J1, J2); None for a loop with lags. For T > 0 it
        is a reference, not a proven bound."""
        loop = self.loop or Loop.compliant_sole(self.robot)
        if not loop.quartic:
            return None
        sc = self.scope
        Mgl = 1.0
        for p in ("M", "g", "l"):
            Mgl *= sc.parameter_range(p)[1]
        J = sc.parameter_range("J1")[1] + sc.parameter_range("J2")[1]
        return math.sqrt((self.interval.K_min - Mgl) / J)

    @property
    def gap(self) -> float | None:
        """``upper_bound - decay_rate``, 1/s (None without a bound)."""
        ub = self.upper_bound
        return None if ub is None else ub - self.decay_rate

    @property
    def bracket_width(self) -> float:
        """``refuted_rate - decay_rate``, 1/s: the width of the proven bracket."""
        return self.refuted_rate - self.decay_rate

    @property
    def parameters(self) -> tuple[str, ...]:
        """Coordinates the proof covers as intervals (``K``, box and lag parameters, gains)."""
        out = ["K"] if self.interval.K_min < self.interval.K_max else []
        out += [n for n, _, _ in self.ranges]
        if self.tolerance > 0:
            out += list(_GAINS)
        return tuple(out)


def _check_budget(budget: Any) -> int:
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)):
        raise ParameterError(f"budget must be a whole number of pieces, got {budget!r}; "
                             f"pass e.g. budget={_CERT_BUDGET}.")
    if budget < 1:
        raise ParameterError(f"budget must be at least 1 piece, got {budget!r}; pass e.g. "
                             f"budget={_CERT_BUDGET}.")
    return int(budget)


def _check_time_limit(time_limit: Any) -> float:
    if time_limit is None:
        return math.inf
    if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float, np.floating)):
        raise ParameterError(f"time_limit must be a number of CPU seconds or None, got "
                             f"{time_limit!r}; pass e.g. time_limit={_CERT_TIME:g}.")
    t = float(time_limit)
    if not t > 0.0:  # also rejects NaN
        raise ParameterError(f"time_limit must be positive CPU seconds (or None: no limit), "
                             f"got {time_limit!r}; pass e.g. time_limit={_CERT_TIME:g}.")
    return t


def _descent_next(screened: float, alpha: float, drop: float) -> float | None:
    """The next rate of the descent after ``alpha = screened - drop`` failed: a drop 4x
    larger; for a loop that screens stable, rate 0 (plain stability) instead of a negative
    rate, and nothing after it (a negative bound claims nothing asked of such a loop)."""
    if not screened > 0.0:
        return screened - 4.0 * drop
    if alpha <= 0.0:
        return None
    return max(screened - 4.0 * drop, 0.0)


def _descent_tests(screened: float, alpha: float, drop: float) -> int:
    """Tests the descent may still need, this one included (:func:`_descent_next`)."""
    if not screened > 0.0:
        return 2
    n = 1
    while alpha > 0.0:
        alpha = max(screened - 4.0 * drop, 0.0)
        drop *= 4.0
        n += 1
    return n


def _certify(scope: SampledScope, gains: Gains, tolerance: float, *, rtol: float,
             bisections: int, enc: _Encloser | None = None,
             budget: int = _CERT_BUDGET, time_limit: float = _CERT_TIME
             ) -> SampledCertificate:
    t0 = time.perf_counter()
    c0 = time.process_time()
    t_end = c0 + time_limit  # CPU seconds (math.inf: no limit)
    old = ctx.prec
    ctx.prec = _PREC
    try:
        screened, where = _screen(scope, gains, tolerance, enc=enc)
        if not math.isfinite(screened):
            raise CertificateError(
                f"the sampled loop of gains {gains.as_tuple()!r} gave a non-finite decay rate "
                "in floating point; please report this case.")
        enc = enc or _Encloser(scope, gains, tolerance)
        scale = max(1.0, abs(screened))
        # refute the upper end at the screened worst point (a point ball)
        step = 1e-9 * scale
        refuted = math.inf
        for _ in range(12):
            if _point_refutes(enc, where, screened + step):
                refuted = screened + step
                break
            step *= 8.0
        # prove the lower end, moving down until the rigorous test passes: after a refuting
        # test by 4x the step (a worse point was found), after an undecided one (resolution
        # exhausted) by a fast descent with a smaller per-test cap, then bisect upward
        step = rtol * scale
        fail = math.inf  # lowest rate tested and not proven
        undecided = math.inf  # lowest rate left undecided (neither proven nor refuted)
        alpha = screened - step
        left = budget if screened > 0 else min(budget, _CERT_BUDGET_UNSTABLE)
        cap = _FIRST_PIECES
        drop = 0.0  # > 0: in the descent, alpha = screened - drop
        proven = False
        pieces = total = 0
        for _ in range(40):
            now = time.process_time()
            # the descent shares what is left equally among the tests it may still need
            share = (c0 + _FIRST_SHARE * time_limit if drop == 0.0
                     else now + (t_end - now) / _descent_tests(screened, alpha, drop))
            out = _test(enc, alpha, max_pieces=min(cap, max(left, 1)),
                        deadline=min(share, t_end))
            left -= out.pieces
            total += out.pieces
            pieces = out.pieces
            if out.verdict == 1:
                proven = True
                break
            fail = min(fail, alpha)
            if out.verdict == -1:
                if refuted == math.inf:
                    refuted = alpha
                # a refuting piece: its midpoint is worse than the screened worst point
                mid = enc.midpoint(out.piece)
                full = {**where, **mid}
                r_mid = float(_rates_at(scope, [full])[0])
                if r_mid < screened:
                    screened, where = r_mid, full
            else:
                undecided = min(undecided, alpha)
            if left <= 0 or time.process_time() >= t_end:
                break
            if out.verdict == 0 and drop == 0.0:
                drop, cap = max(16.0 * step, _DESCENT_DROP * scale), _DESCENT_PIECES
                alpha = screened - drop
                if alpha < 0.0 < screened:
                    alpha, drop = 0.0, screened
            elif drop > 0.0:
                nxt = _descent_next(screened, alpha, drop)
                if nxt is None:
                    break
                alpha, drop = nxt, screened - nxt
            else:
                step *= 4.0
                alpha = screened - step
        if not proven:
            alpha = -math.inf  # nothing proven within the budget: no claim
        elif fail < math.inf and fail - alpha > rtol * scale:
            lo, hi = alpha, fail
            for _ in range(bisections):
                if left <= 0 or time.process_time() >= t_end:
                    break
                mid_a = 0.5 * (lo + hi)
                # at most half of what is left: an undecided step leaves room for the next
                now = time.process_time()
                out = _test(enc, mid_a, max_pieces=min(_MAX_PIECES, max(left, 1)),
                            deadline=now + 0.5 * (t_end - now))
                left -= out.pieces
                total += out.pieces
                if out.verdict == 1:
                    lo, pieces = mid_a, out.pieces
                else:
                    hi = mid_a
                    if out.verdict == 0:
                        undecided = min(undecided, mid_a)
            alpha = lo
    finally:
        ctx.prec = old
    return SampledCertificate(
        robot=scope.robot, gains=gains, interval=scope.interval,
        implementation=scope.implementation, decay_rate=float(alpha),
        refuted_rate=float(refuted), worst_case_K=float(where["K"]),
        screened_rate=float(screened), pieces=int(pieces), method=METHOD,
        wall_time=time.perf_counter() - t0, loop=scope.loop, tolerance=tolerance,
        ranges=scope.ranges, worst_case=tuple(sorted(where.items())),
        undecided_rate=float(undecided), pieces_total=int(total), budget=int(budget),
        cpu_time=time.process_time() - c0, time_limit=float(time_limit))


def certify_sampled(plant: Any, gains: Gains, interval: StiffnessInterval | None = None,
                    implementation: Implementation | None = None, *, tolerance: float = 0.0,
                    uncertainty: Any = None,
                    lags: Mapping[str, tuple[float, float]] | None = None,
                    rtol: float = 1e-6, bisections: int = 6,
                    budget: int = _CERT_BUDGET,
                    time_limit: float | None = _CERT_TIME) -> SampledCertificate:
    """Certify the worst-case decay rate of the sampled-data loop over the whole box.

    The first rate tried is ``rtol`` below the floating-point worst case (at most 2000
    pieces). A test refuted on a piece moves down by a growing step from the worse point
    found; a test left undecided (resolution exhausted) starts a fast descent
    (``max(16 step, 2 %)`` below the screened rate, then 4x further each time, down to rate
    0 for a loop that screens stable) with at most 1500 pieces a test; bisection upward
    between the proven and the lowest failed rate then uses what is left of ``budget`` and
    ``time_limit``. When either runs out, the best rate proven so far is kept
    (:attr:`SampledCertificate.limited`).

    Parameters
    ----------
    plant : Robot, Loop or SampledScope
        The loop (a Robot: the paper's loop of that robot; a Loop: with its lags), or a whole
        scope (then leave ``interval``, ``implementation``, ``uncertainty`` and ``lags`` out).
    gains : Gains
        Controller gains (the centre of the gain box).
    interval : StiffnessInterval, optional
        Stiffness interval; ``K_min`` must exceed Mgl.
    implementation : Implementation, optional
        Period, delay and hold.
    tolerance : float, optional
        Relative gain error t: certify every gain of ``g (1 +- t)`` (default 0).
    uncertainty : UncertaintyBox, optional
        Box of robot parameters (its uncertain M, g, l, J1, J2 are balls).
    lags : mapping, optional
        Lag intervals ``{"ta": (lo, hi), "ts": (lo, hi)}``, s (the loop must have the lag).
    rtol : float, optional
        Distance of the first rate tried below the screened worst case, relative to
        ``max(1, |rate|)`` (default 1e-6).
    bisections : int, optional
        Rigorous bisection steps when the first rate tried is not proven (default 6).
    budget : int, optional
        Most pieces of the box tested in all, over every rigorous test (default 8000; 400
        when the screening finds an unstable point): the cost cap. A count, so that where it
        stops the tightening the certificate is the same on every machine and at any load.
        A piece costs 0.1 ms (the paper's loop) to about 10 ms (a box of 6-9 coordinates
        with lags), so 8000 pieces are 1-80 s of one core.
    time_limit : float or None, optional
        A backstop on the CPU seconds of this process (default 60; None: none); the piece
        budget normally binds first. The first tests may use a quarter of it, the descent
        shares what is left equally among the tests it may still need, each bisection step
        half of what is left. Where the time limit stops the tightening, the bound proven
        depends on the machine and its load (``limited`` says so).

    Returns
    -------
    SampledCertificate
        The proven bracket ``[decay_rate, refuted_rate)``.

    Raises
    ------
    CertificateError
        If no rate at all could be proven or refuted (it should not happen).
    """
    scope = _scope(plant, interval, implementation, uncertainty, lags)
    t = _check_gains(gains, tolerance)
    return _certify(scope, gains, t, rtol=rtol, bisections=bisections,
                    budget=_check_budget(budget), time_limit=_check_time_limit(time_limit))


# --------------------------------------------------------------------------------------------
# Damping and modulus: Pellet cluster discs and a ball logarithm
# --------------------------------------------------------------------------------------------


def _taylor(coeffs: list[Any], c: Any) -> list[Any]:
    """Coefficients (low to high) of ``p(c + y)`` in complex ball arithmetic (Arb's
    polynomial composition with ``c + y``)."""
    b = acb_poly(coeffs)(acb_poly([c, 1])).coeffs()
    return b + [acb(0)] * (len(coeffs) - len(b))


def _pellet(b: list[Any], m: int, rho_max: float) -> float | None:
    """Smallest radius (about) with ``|b_m| rho^m > sum_(k != m) |b_k| rho^k``, proven in
    ball arithmetic, at most ``rho_max``; None if none was found."""
    up = [float(x.abs_upper()) * (1 + 1e-12) for x in b]
    lo_m = float(b[m].abs_lower()) * (1 - 1e-12)
    if not lo_m > 0 or not all(math.isfinite(u) for u in up):
        return None
    b = [abs(x) for x in b]  # |b_k| as real balls, once for every radius tried
    n = len(b) - 1
    if m == 1 and up[0] > 0:
        # |b1| rho > |b0| + sum_(k>=2) |b_k| rho^k: the smallest root of the convex right
        # side's crossing, by the monotone fixed-point iteration from |b0|/|b1|
        rho = up[0] / lo_m
        for _ in range(60):
            acc = 0.0
            for k in range(2, n + 1):
                acc += up[k] * rho**k
            nxt = (up[0] + acc) / lo_m
            if not nxt < rho_max or not math.isfinite(nxt):
                rho = math.inf
                break
            if nxt <= rho * (1 + 1e-9):
                rho = nxt
                break
            rho = nxt
        if math.isfinite(rho):
            for r_try in (rho * (1 + 1e-6), rho * 1.01, rho * 1.5):
                if r_try > rho_max:
                    break
                if _pellet_holds(b, m, r_try):
                    return r_try

    def phi(r: float) -> float:
        # lo_m - sum_(k != m) up_k r^(k - m), in logs to avoid overflow
        total = 0.0
        lr = math.log(r)
        for k in range(n + 1):
            if k != m and up[k] > 0:
                e = math.log(up[k]) + (k - m) * lr
                if e > 700:
                    return -math.inf
                total += math.exp(e)
        return lo_m - total

    # below r_a a single lower term exceeds |b_m|; above r_b a single upper term does
    r_a = max([(up[k] / lo_m) ** (1.0 / (m - k)) for k in range(m) if up[k] > 0] or [1e-300])
    r_b = min([(lo_m / up[k]) ** (1.0 / (k - m)) for k in range(m + 1, n + 1) if up[k] > 0]
              or [math.inf])
    top = min(r_b, rho_max)
    if not math.isfinite(top):
        top = r_a * 1e12 + 1e-300
    if not r_a < top:
        return None
    la, lb = math.log(r_a), math.log(top)
    hit = None
    prev = la
    for i in range(1, 17):
        x = la + (lb - la) * i / 16
        if phi(math.exp(x)) > 0:
            hit = x
            break
        prev = x
    if hit is None:
        return None
    lo_x, hi_x = prev, hit
    for _ in range(30):
        if hi_x - lo_x < 1e-4:
            break
        mid = 0.5 * (lo_x + hi_x)
        if phi(math.exp(mid)) > 0:
            hi_x = mid
        else:
            lo_x = mid
    hi_r = math.exp(hi_x)
    for rho in (hi_r * (1 + 1e-9), hi_r * 1.001, hi_r * 1.1):
        if rho > rho_max:
            return None
        if _pellet_holds(b, m, rho):
            return rho
    return None


def _pellet_holds(b: list[Any], m: int, rho: float) -> bool:
    """``|b_m| rho^m > sum_(k != m) |b_k| rho^k`` in ball arithmetic (then, by Rouche, every
    polynomial with Taylor coefficients in the balls ``b`` has exactly m roots in the open
    disc of radius rho). ``b`` holds the balls ``|b_k|`` (real)."""
    r = arb(rho)
    rhs = arb(0)
    rp = arb(1)
    lhs = arb(0)
    for k, x in enumerate(b):
        term = x * rp
        if k == m:
            lhs = term
        else:
            rhs = rhs + term
        rp = rp * r
    return bool(lhs - rhs > 0)


@dataclass(frozen=True, slots=True)
class _Disc:
    c: complex
    rho: float
    m: int


def _intersect(x: Any, y: Any) -> Any:
    """The intersection of two complex balls that both hold a value (``x`` if they do not
    overlap, which exact arithmetic rules out)."""
    if not (x.real.overlaps(y.real) and x.imag.overlaps(y.imag)):
        return x
    return acb(x.real.intersection(y.real), x.imag.intersection(y.imag))


def _taylor_piece(coeffs: list[Any], c: Any, cf: _Coefficients | None) -> list[Any]:
    """Taylor coefficients at ``c`` of every polynomial of a piece: those of the coefficient
    box, intersected (with ``cf``) with the mean-value form in the piece's coordinates,
    ``b_k(m) + sum_i [d b_k/d x_i] ([x_i] - m_i)`` (``b_k`` is linear in the coefficients,
    so ``d b_k/d x_i`` are the Taylor coefficients of the coefficient gradients over the
    piece). The second keeps what the coefficient box forgets: how the coefficients move
    together."""
    b = _taylor(coeffs, c)
    if cf is None or cf.box is None or not cf.grad:
        return b
    mv = _taylor(cf.mid, c)
    for g, d in zip(cf.grad, cf.delta, strict=True):
        tg = _taylor(g, c)
        mv = [x + y * d for x, y in zip(mv, tg, strict=True)]
    return [_intersect(x, y) for x, y in zip(b, mv, strict=True)]


def _clusters(coeffs: list[Any], approx: np.ndarray, cf: _Coefficients | None = None
              ) -> list[_Disc] | None:
    """Pairwise disjoint Pellet discs holding every root of every polynomial in the ball
    coefficients (low to high, monic), built around the approximate roots. With ``cf`` (the
    piece whose box ``coeffs`` is), the Taylor coefficients also take the mean-value form in
    the piece's coordinates (:func:`_taylor_piece`)."""
    n = len(coeffs) - 1
    roots = [complex(r) for r in approx]
    groups = [[i] for i in range(n)]
    for _ in range(n + 1):
        discs: list[_Disc | None] = []
        for grp in groups:
            c = sum(roots[i] for i in grp) / len(grp)
            if abs(c.imag) < 1e-14 * max(1.0, abs(c)):
                c = complex(c.real, 0.0)
            others = [abs(roots[j] - c) for j in range(n) if j not in grp]
            rho_max = 0.5 * min(others) if others else math.inf
            spread = max(abs(roots[i] - c) for i in grp)
            if rho_max <= spread:
                discs.append(None)
                continue
            b = _taylor_piece(coeffs, acb(c.real, c.imag), cf)
            rho = _pellet(b, len(grp), rho_max)
            discs.append(None if rho is None else _Disc(c, rho, len(grp)))
        bad = next((i for i, d in enumerate(discs) if d is None), None)
        if bad is None:
            # pairwise disjoint (rigorous: exact centres, radii compared in balls)
            clash = None
            for i, j in itertools.combinations(range(len(discs)), 2):
                di, dj = discs[i], discs[j]
                dist = abs(acb(di.c.real, di.c.imag) - acb(dj.c.real, dj.c.imag))
                if not dist > arb(di.rho) + arb(dj.rho):
                    clash = (i, j)
                    break
            if clash is None:
                return [d for d in discs if d is not None]
            i, j = clash
            groups[i] = groups[i] + groups[j]
            del groups[j]
            continue
        if len(groups) == 1:
            return None
        # merge the failing group with the nearest other group
        cb = sum(roots[i] for i in groups[bad]) / len(groups[bad])
        dist = [abs(sum(roots[i] for i in g) / len(g) - cb) if k != bad else math.inf
                for k, g in enumerate(groups)]
        k = int(np.argmin(dist))
        groups[bad] = groups[bad] + groups[k]
        del groups[k]
    return None


def _disc_bounds(disc: _Disc, T: Any) -> tuple[Any, Any, Any]:
    """Bounds over the equivalent roots ``ln(1 + T w)/T`` of the disc ``|w - c| < rho``:
    ``(sigma_hi, omega_max, sigma_lo)`` as balls: ``Re s <= sigma_hi``, ``|Im s| <=
    omega_max``, ``Re s >= sigma_lo`` (``-inf`` when the disc reaches ``z = 0``)."""
    zr = 1 + T * arb(disc.c.real)
    zi = T * arb(disc.c.imag)
    R = T * arb(disc.rho)
    mod = (zr * zr + zi * zi).sqrt()
    sig_hi = (mod + R).log() / T
    sig_lo = (mod - R).log() / T if mod > R else arb.neg_inf()
    clear = mod > R and (zr > 0 or abs(zi) > R)
    if clear:
        th = abs(arb.atan2(zi, zr)) + (R / mod).asin()
        pi = arb.pi()
        if not th < pi:
            th = pi
    else:
        th = arb.pi()
    return sig_hi, th / T, sig_lo


def _damping_lb(sig_hi: Any, om: Any) -> float:
    if not sig_hi < 0:
        return -1.0
    z = -sig_hi / (sig_hi * sig_hi + om * om).sqrt()
    v = float(z.lower())
    return v if arb(v) <= z else math.nextafter(v, -math.inf)


def _modulus_ub(sig_hi: Any, om: Any, sig_lo: Any) -> float:
    if not sig_lo.is_finite():
        return math.inf
    a = max(abs(sig_hi).upper(), abs(sig_lo).upper())
    v = (a * a + om * om).sqrt().upper()
    out = float(v)
    return out if arb(out) >= v else math.nextafter(out, math.inf)


def _float_roots(coeffs_mid: list[Any]) -> np.ndarray:
    c = np.array([float(x.mid()) for x in coeffs_mid])  # low to high, monic
    n = len(c) - 1
    C = np.zeros((n, n))
    C[0, :] = -c[n - 1::-1] / c[n]
    C[np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.linalg.eigvals(C)


def _horner(coeffs: list[Any], w: Any) -> Any:
    out = acb(0)
    for a in reversed(coeffs):
        out = out * w + a
    return out


def _derivative(coeffs: list[Any]) -> list[Any]:
    return [coeffs[j] * j for j in range(1, len(coeffs))]


def _horner_mv(coeffs: list[Any], c: Any, W: Any, dW: Any) -> Any:
    """``p(W)`` by the mean-value form ``p(c) + p'(W) (W - c)`` (tighter than Horner on a
    wide ball when ``W`` is small next to the scale of p's variation)."""
    return _horner(coeffs, c) + _horner_derivative(coeffs, W) * dW


def _horner_derivative(coeffs: list[Any], w: Any) -> Any:
    out = acb(0)
    n = len(coeffs) - 1
    for j in range(n, 0, -1):
        out = out * w + coeffs[j] * j
    return out


def _boundary_arcs(which: str, level: float, T: Any, Tf: float) -> list[tuple[float, float]]:
    """Parameter ranges of the upper half of the region's boundary (see :func:`_boundary_w`)."""
    if which == "damping":
        return [(0.0, math.pi)]
    if level * Tf <= math.pi:
        return [(0.0, math.pi)]
    phi1 = math.asin(math.pi / (level * Tf))
    return [(0.0, phi1), (math.pi - phi1, math.pi)]


def _boundary_w(which: str, level: Any, T: Any, lo: float, hi: float) -> Any:
    """A complex ball holding ``w = (z - 1)/T`` for the boundary points with parameter in
    ``[lo, hi]``: damping ``zeta``: ``z = exp((-c + i) theta)``, ``c = zeta/sqrt(1 - zeta^2)``
    (the rays of damping ``zeta`` in s); modulus ``omega``: ``z = exp(T omega e^(i phi))``."""
    par = _ball(lo, hi)
    if which == "damping":
        c = level / (1 - level * level).sqrt()
        e = acb(-c * par, par)
    else:
        e = acb(par.cos(), par.sin()) * (T * level)
    return e.expm1() / T


def _excludes(coeffs: list[Any], which: str, level: float, T: Any, Tf: float, *,
              n0: int = 24, depth: int = 9, cf: _Coefficients | None = None) -> bool:
    """Whether no polynomial with these ball coefficients (real, low to high) has a root on
    the boundary of the region (damping >= level, or |s| <= level) in the w-plane; the lower
    half follows by conjugate symmetry. Adaptive subdivision of the boundary; a mean-value form
    in w on each arc."""
    lev = arb(level)
    coord = cf is not None and cf.box is not None and bool(cf.grad)
    P = acb_poly(coeffs)
    dP = P.derivative()
    if coord:
        Pm = acb_poly(cf.mid)
        dPm = Pm.derivative()
        G = [acb_poly(g) for g in cf.grad]
    stack: list[tuple[float, float, int]] = []
    for a, b in _boundary_arcs(which, level, T, Tf):
        edges = [a + (b - a) * i / n0 for i in range(n0 + 1)]
        stack += [(edges[i], edges[i + 1], 0) for i in range(n0)]
    while stack:
        a, b, d = stack.pop()
        W = _boundary_w(which, lev, T, a, b)
        w0 = acb(W.real.mid(), W.imag.mid())
        val = P(w0) + dP(W) * (W - w0)
        if not (val.real.contains(0) and val.imag.contains(0)):
            continue
        if coord:
            # the mean-value form in the piece's coordinates: p(w; m) + sum_i
            # [dp/dx_i](W) ([x_i] - m_i), with p(w; m) itself in mean-value form in w
            val = Pm(w0) + dPm(W) * (W - w0)
            for g, dx in zip(G, cf.delta, strict=True):
                val = val + g(W) * dx
            if not (val.real.contains(0) and val.imag.contains(0)):
                continue
        if d >= depth:
            return False
        m = 0.5 * (a + b)
        stack += [(a, m, d + 1), (m, b, d + 1)]
    return True


def _mean_value_bounds(cf: _Coefficients, disc: _Disc, mids: list[_Disc], T: Any
                       ) -> tuple[float, float, int, int] | None:
    """Second-order bounds on the damping and modulus of a simple root over a piece.

    The root ``r(x)`` is simple in the disc for every point of the piece, hence analytic in
    the coordinates, with ``dr/dx_i = -(dp/dx_i)(r) / p'(r)``, enclosed over the disc and the
    piece. Damping ``zeta(s)`` and modulus ``|s|`` of ``s = log(1 + T r)/T`` then satisfy the
    mean-value form ``F(x) in F(m) + sum_i F_i'([piece]) ([x_i] - m_i)``, with ``F(m)`` from the
    midpoint's root (a tiny Pellet disc of the point coefficients). Returns
    ``(damping_lb, modulus_ub, split_damping, split_modulus)``, or None where it does not
    apply (the disc meets the branch cut, or p' may vanish). A root on the cut itself (real,
    ``z < 0``) has its own real form (:func:`_mean_value_bounds_cut`)."""
    inner = [m for m in mids if m.m == 1 and abs(m.c - disc.c) < disc.rho]
    if len(inner) != 1:
        return None
    mdisc = inner[0]
    if not _clear_of_cut(disc, T) or not _clear_of_cut(mdisc, T):
        return _mean_value_bounds_cut(cf, disc, mdisc, T)
    W = acb(arb(disc.c.real, disc.rho), arb(disc.c.imag, disc.rho))
    c0 = acb(disc.c.real, disc.c.imag)
    dW = W - c0
    der = _derivative(cf.box)
    dp = _horner_mv(der, c0, W, dW)
    if dp.real.contains(0) and dp.imag.contains(0):
        return None
    W, c0, dW, dp = _contract(cf, der, disc, mdisc, W, c0, dW, dp)
    zW = 1 + T * W
    den = dp * zW
    S = zW.log() / T
    sig, om = S.real, S.imag
    mod2 = sig * sig + om * om
    if mod2.contains(0):
        return None
    mod = mod2.sqrt()
    mod3 = mod2 * mod
    dz_ds, dz_dw = -(om * om) / mod3, (sig * om) / mod3
    rm = acb(arb(mdisc.c.real, mdisc.rho), arb(mdisc.c.imag, mdisc.rho))
    Sm = (1 + T * rm).log() / T
    mod_m = abs(Sm)
    z_box = -Sm.real / mod_m
    f_box = mod_m
    gzs, gfs = [], []
    for g in cf.grad:
        ds = -_horner_mv(g, c0, W, dW) / den
        gzs.append(dz_ds * ds.real + dz_dw * ds.imag)
        gfs.append((sig * ds.real + om * ds.imag) / mod)
    out = _mean_value_sum(z_box, f_box, gzs, gfs, cf.delta)
    if out is None:
        return None
    zl, fu, iz, jf = out
    # the direct bounds over the (contracted) root box hold too: keep the better of each
    sh = arb(sig.upper())
    zl = max(zl, _damping_lb(sh, om))
    fu = min(fu, _modulus_ub(sh, om, arb(sig.lower())))
    return zl, fu, iz, jf, gzs, gfs


def _mean_value_sum(z_box: Any, f_box: Any, gzs: list[Any], gfs: list[Any],
                    delta: list[Any]) -> tuple[float, float, int, int] | None:
    """Mean-value enclosures ``z_box + sum gz d`` and ``f_box + sum gf d`` rounded outward to
    floats: ``(damping lower bound, |s| upper bound, the axis that widens each most)``, or None
    when an enclosure is not finite."""
    zsc, fsc = [], []
    for gz, gf, d in zip(gzs, gfs, delta, strict=True):
        z_box = z_box + gz * d
        f_box = f_box + gf * d
        zsc.append(float((gz * d).abs_upper()))
        fsc.append(float((gf * d).abs_upper()))
    if not (z_box.is_finite() and f_box.is_finite()):
        return None
    zl = float(z_box.lower())
    zl = zl if arb(zl) <= z_box else math.nextafter(zl, -math.inf)
    fu = float(f_box.upper())
    fu = fu if arb(fu) >= f_box else math.nextafter(fu, math.inf)
    return zl, fu, int(np.argmax(zsc)), int(np.argmax(fsc))


_CONTRACT_STEPS = 3


def _contract(cf: _Coefficients, der: list[Any], disc: _Disc, mdisc: _Disc, W: Any, c0: Any,
              dW: Any, dp: Any) -> tuple[Any, Any, Any, Any]:
    """A smaller complex box holding the simple root of ``disc`` over the whole piece.

    The root ``r(x)`` stays in ``W`` for every point ``x`` of the (convex) piece and is
    analytic there, so ``r(x) = r(m) + int_0^1 sum_i dr/dx_i (m + u (x - m)) (x_i - m_i) du``
    with every ``dr/dx_i = -(dp/dx_i)(r)/p'(r)`` in its enclosure over ``W``: ``r(x)`` lies in
    ``[r(m)] + sum_i [dr/dx_i](W) ([x_i] - m_i)`` (``[r(m)]``: the midpoint's own Pellet disc,
    proven inside ``disc``), and in its intersection with ``W``. Repeated while the box
    shrinks; the derivative enclosures over the smaller box are then tighter too. Returns
    ``(W, c0, dW, dp)`` for the final box (the given ones when nothing shrinks)."""
    inside = abs(acb(mdisc.c.real, mdisc.c.imag) - acb(disc.c.real, disc.c.imag)) + arb(
        mdisc.rho) < arb(disc.rho)
    if not inside:
        return W, c0, dW, dp
    rm = acb(arb(mdisc.c.real, mdisc.rho), arb(mdisc.c.imag, mdisc.rho))
    for _ in range(_CONTRACT_STEPS):
        Wn = rm
        for g, d in zip(cf.grad, cf.delta, strict=True):
            Wn = Wn - _horner_mv(g, c0, W, dW) / dp * d
        if not (Wn.real.overlaps(W.real) and Wn.imag.overlaps(W.imag)):
            return W, c0, dW, dp  # cannot happen in exact terms: keep what is proven
        W2 = acb(W.real.intersection(Wn.real), W.imag.intersection(Wn.imag))
        old = max(float(W.real.rad()), float(W.imag.rad()))
        new = max(float(W2.real.rad()), float(W2.imag.rad()))
        c2 = acb(W2.real.mid(), W2.imag.mid())
        dW2 = W2 - c2
        dp2 = _horner_mv(der, c2, W2, dW2)
        if dp2.real.contains(0) and dp2.imag.contains(0):
            return W, c0, dW, dp
        W, c0, dW, dp = W2, c2, dW2, dp2
        if not new < 0.7 * old:
            break
    return W, c0, dW, dp


def _rhorner(coeffs: list[Any], w: Any) -> Any:
    out = arb(0)
    for a in reversed(coeffs):
        out = out * w + a
    return out


def _mean_value_bounds_cut(cf: _Coefficients, disc: _Disc, mdisc: _Disc, T: Any
                           ) -> tuple[float, float, int, int, list[Any], list[Any]] | None:
    """:func:`_mean_value_bounds` for a simple root on the negative real z axis.

    A disc centred on the real axis that holds exactly one root of a real polynomial holds a
    real root (a non-real one would bring its conjugate). If the disc maps into ``z < 0``
    (``z = 1 + T w``) for every point of the piece, the root is real and negative in z, so
    ``s = ln(-z)/T + i pi/T`` (``|Im s| = pi/T`` on either side of the cut): ``sigma = ln(-z)/T``
    is analytic in the coordinates with ``d sigma/dx_i = (dr/dx_i) / z`` and ``|Im s|`` is
    constant; damping ``-sigma/|s|`` and modulus ``|s|`` then take the mean-value form in real
    ball arithmetic. The midpoint's root must lie in a disc of its own inside this one (the
    same root). None where this does not apply."""
    if disc.c.imag != 0.0 or mdisc.c.imag != 0.0:
        return None
    if not abs(arb(mdisc.c.real) - arb(disc.c.real)) + arb(mdisc.rho) < arb(disc.rho):
        return None
    W = arb(disc.c.real, disc.rho)
    Wm = arb(mdisc.c.real, mdisc.rho)
    Z, Zm = 1 + T * W, 1 + T * Wm
    if not (Z < 0 and Zm < 0):
        return None
    c0 = arb(disc.c.real)
    dW = W - c0
    der = _derivative(cf.box)
    dp = _rhorner(der, c0) + _rhorner(_derivative(der), W) * dW
    if dp.contains(0):
        return None
    om = arb.pi() / T
    sig = (-Z).log() / T
    mod2 = sig * sig + om * om
    mod = mod2.sqrt()
    dz_ds = -(om * om) / (mod2 * mod)
    sig_m = (-Zm).log() / T
    mod_m = (sig_m * sig_m + om * om).sqrt()
    z_box = -sig_m / mod_m
    f_box = mod_m
    den = dp * Z
    gzs, gfs = [], []
    for g in cf.grad:
        ds = -(_rhorner(g, c0) + _rhorner(_derivative(g), W) * dW) / den
        gzs.append(dz_ds * ds)
        gfs.append(sig * ds / mod)
    out = _mean_value_sum(z_box, f_box, gzs, gfs, cf.delta)
    return None if out is None else (*out, gzs, gfs)


def _collapse(piece: Piece, grads: list[Any], *, low: bool) -> Piece:
    """The piece with every coordinate whose gradient has a proven sign fixed at the end
    where the quantity is lowest (``low``) or highest."""
    out = []
    for g, (a, b) in zip(grads, piece, strict=True):
        if g > 0:
            out.append((a, a) if low else (b, b))
        elif g < 0:
            out.append((b, b) if low else (a, a))
        else:
            out.append((a, b))
    return tuple(out)


def _clear_of_cut(disc: _Disc, T: Any) -> bool:
    """Whether ``z = 1 + T w`` over the disc stays off the closed negative real axis."""
    zr = 1 + T * arb(disc.c.real)
    zi = T * arb(disc.c.imag)
    R = T * arb(disc.rho)
    mod = (zr * zr + zi * zi).sqrt()
    return bool(mod > R and (zr > 0 or abs(zi) > R))


_FAR_DAMPING = 1e-6
"""A disc whose damping bound exceeds the midpoint's worst damping by this much is no worst."""
_FAR_MODULUS = 1e-6
"""The same, relative, for a modulus bound below the midpoint's largest modulus."""


class _RegionBounds:
    """Per-piece bounds of damping and modulus from cluster discs (cached)."""

    def __init__(self, enc: _Encloser) -> None:
        self.enc = enc
        self.T = enc.T
        self.Tf = float(enc.scope.implementation.period)
        self.cache: dict[tuple[Piece, str], tuple[float, float, Any, Any]] = {}
        self.prep: dict[Piece, tuple[_Coefficients, list[tuple[Any, ...]] | None]] = {}
        self.floats: dict[Piece, tuple[float, float]] = {}
        self.mids: dict[Piece, list[_Disc] | None] = {}
        self.vertex_discs: dict[Piece, list[_Disc]] = {}

    def bounds(self, piece: Piece, which: str | None = None
               ) -> tuple[float, float, int | None, int | None]:
        """``(damping_lb, modulus_ub, split_for_damping, split_for_modulus)`` on a piece.

        With ``which`` (``"damping"`` or ``"frequency"``) only that quantity's entries are
        computed (the others are ``-1.0``/``inf``/None, no claim); the discs and mean-value
        forms of a piece are computed once for both."""
        if which is None:
            z, f = self.bounds(piece, "damping"), self.bounds(piece, "frequency")
            return (z[0], f[1], z[2], f[3])
        key = (piece, which)
        got = self.cache.get(key)
        if got is not None:
            return got
        cf, rows = self._prepare(piece)
        if rows is None:
            out = (-1.0 if which != "decay" else -math.inf, math.inf, self._split(cf, None),
                   self._split(cf, None))
            self.cache[key] = out
            return out
        if which == "decay":
            # every equivalent root in a disc has Re s <= sigma_hi: the decay rate is at least
            # -sigma_hi over the piece (rounded down)
            worst, wsplit = math.inf, None
            for d, sh, _, _, _ in rows:
                lb = -sh
                v = float(lb.lower()) if lb.is_finite() else -math.inf
                if math.isfinite(v) and not arb(v) <= lb:
                    v = math.nextafter(v, -math.inf)
                if v < worst:
                    worst, wsplit = v, self._split(cf, d)
            out = (worst, math.inf, wsplit, None)
            self.cache[key] = out
            return out
        zmin, zsplit, fmax, fsplit = math.inf, None, -math.inf, None
        damping = which == "damping"
        # the piece's bound is at most the worst value at its midpoint (floating point, up to
        # rounding): a disc whose cheap bound is clearly beyond it cannot be the worst and is
        # left at that bound (sound either way: every disc's bound is a bound)
        zf, ff = self.sampled(piece)
        run_z, run_f = math.inf, -math.inf  # running worst without the discs left alone
        for k, (d, sh, om, sl, _) in enumerate(rows):
            mv = None
            if damping:
                z = _damping_lb(sh, om)
                zs = None
                far = z > zf + _FAR_DAMPING
            else:
                f = _modulus_ub(sh, om, sl)
                fs = None
                far = f < ff * (1.0 - _FAR_MODULUS)
            if not far:
                mv = self._mv(piece, k)
            if mv is not None:
                zmv, fmv, zs_mv, fs_mv, gz, gf = mv
                if damping:
                    z, zs = max(z, zmv), zs_mv
                    # monotone in every coordinate: the root's worst value over the piece is
                    # its value at one vertex (the gradient enclosures prove the signs)
                    if all(x > 0 or x < 0 for x in gz):
                        vz = self._vertex(piece, gz, d, low=True)
                        if vz is not None:
                            z = max(z, vz[0])
                            zs = None if vz[0] >= zmv else zs
                    elif any(x > 0 or x < 0 for x in gz) and z < run_z:
                        # monotone in some coordinates: collapse them to the worst end
                        sub = _collapse(piece, gz, low=True)
                        if sub != piece:
                            zb = self.bounds(sub, which)
                            if zb[0] > z:
                                # the face's bound rules: split what limits it there (a
                                # coordinate that is not monotone), not a collapsed one
                                z = zb[0]
                                zs = zb[2] if zb[2] is not None else zs
                else:
                    f, fs = min(f, fmv), fs_mv
                    if all(x > 0 or x < 0 for x in gf):
                        vf = self._vertex(piece, gf, d, low=False)
                        if vf is not None:
                            f = min(f, vf[1])
                    elif any(x > 0 or x < 0 for x in gf) and f > run_f:
                        sub = _collapse(piece, gf, low=False)
                        if sub != piece:
                            fb = self.bounds(sub, which)
                            if fb[1] < f:
                                f = fb[1]
                                fs = fb[3] if fb[3] is not None else fs
            if damping and z < zmin:
                zmin, zsplit = z, (zs if zs is not None else self._split(cf, d))
            if not damping and f > fmax:
                fmax, fsplit = f, (fs if fs is not None else self._split(cf, d))
            if not far:
                run_z, run_f = (min(run_z, z), run_f) if damping else (run_z, max(run_f, f))
        out = (zmin, math.inf, zsplit, None) if damping else (-1.0, fmax, None, fsplit)
        self.cache[key] = out
        return out

    def _prepare(self, piece: Piece) -> tuple[_Coefficients, list[tuple[Any, ...]] | None]:
        """Coefficients of a piece and, per cluster disc, its ball-log bounds and mean-value
        form (None: no disjoint discs), computed once per piece."""
        got = self.prep.get(piece)
        if got is not None:
            return got
        cf = self.enc.coefficients(piece)
        coeffs = cf.box if cf.box is not None else cf.mid
        approx = _float_roots(cf.mid)
        discs = _clusters(coeffs, approx, cf)
        if discs is None:
            out = (cf, None)
        else:
            mids = _clusters(cf.mid, approx) if cf.box is not None else discs
            self.mids[piece] = mids
            rows = []
            for d in discs:
                sh, om, sl = _disc_bounds(d, self.T)
                rows.append((d, sh, om, sl, [False, None]))  # mean-value form: on demand
            out = (cf, rows)
        self.prep[piece] = out
        return out

    def _mv(self, piece: Piece, k: int) -> Any:
        """The mean-value bounds of disc ``k`` of a prepared piece (None where they do not
        apply), computed once."""
        cf, rows = self.prep[piece]
        d, _, _, _, slot = rows[k]
        if not slot[0]:
            mids = self.mids.get(piece)
            slot[0] = True
            if d.m == 1 and cf.box is not None and mids is not None:
                slot[1] = _mean_value_bounds(cf, d, mids, self.T)
        return slot[1]

    def _vertex(self, piece: Piece, grads: list[Any], disc: _Disc, *, low: bool
                ) -> tuple[float, float] | None:
        """Damping and modulus bounds of the root in ``disc`` at the vertex of the piece where
        the quantity with these gradients is lowest (``low``) or highest."""
        vert = _collapse(piece, grads, low=low)
        got = self.vertex_discs.get(vert)
        if got is None:
            cf = self.enc.coefficients(vert)
            got = _clusters(cf.mid, _float_roots(cf.mid)) or []
            self.vertex_discs[vert] = got
        inner = [m for m in got if m.m == 1 and abs(m.c - disc.c) < disc.rho]
        if len(inner) != 1:
            return None
        sh, om, sl = _disc_bounds(inner[0], self.T)
        return _damping_lb(sh, om), _modulus_ub(sh, om, sl)

    def inside(self, piece: Piece, which: str, level: float) -> bool:
        """Proof that every polynomial of the piece has every root in the region (damping
        >= level, or |s| <= level): the midpoint's roots lie in it (Pellet discs of its point
        coefficients) and no polynomial of the piece has a root on its boundary; the
        coefficient box is connected and the degree fixed, so no root can leave."""
        if which not in ("damping", "frequency"):
            return False  # the decay rate has its own certificate; here only the discs
        if which == "damping" and not 0.0 < level < 1.0:
            return False
        if which == "frequency" and not level > 0.0:
            return False
        cf = self.enc.coefficients(piece)
        discs = self.mids.get(piece)
        if discs is None:
            discs = _clusters(cf.mid, _float_roots(cf.mid))
        if discs is None:
            return False
        for d in discs:
            sh, om, sl = _disc_bounds(d, self.T)
            if which == "damping" and not _damping_lb(sh, om) >= level:
                return False
            if which == "frequency" and not _modulus_ub(sh, om, sl) <= level:
                return False
        coeffs = cf.box if cf.box is not None else cf.mid
        return _excludes(coeffs, which, level, self.T, self.Tf, cf=cf)

    def _split(self, cf: _Coefficients, disc: _Disc | None) -> int | None:
        if cf.box is None:
            return None
        if len(cf.delta) == 1:
            return 0
        if disc is None:
            return _widest(self.enc, cf)
        r = abs(disc.c)
        score = []
        for g, d in zip(cf.grad, cf.delta, strict=True):
            s = sum(float(gj.abs_upper()) * r**j for j, gj in enumerate(g))
            score.append(s * float(d.rad()))
        return int(np.argmax(score))

    def sampled_decay(self, piece: Piece) -> float:
        """Floating-point decay rate at the piece's midpoint (an upper bound of the worst)."""
        cf = self.enc.coefficients(piece)
        s = equivalent_roots(_float_roots(cf.mid), self.Tf)
        return float(-np.max(s.real))

    def sampled(self, piece: Piece) -> tuple[float, float]:
        """Floating-point damping and modulus at the piece's midpoint (an upper bound of the
        worst damping, a lower bound of the worst modulus)."""
        got = self.floats.get(piece)
        if got is None:
            cf = self.enc.coefficients(piece)
            s = equivalent_roots(_float_roots(cf.mid), self.Tf)
            got = self.floats[piece] = (_float_damping(s), float(np.max(np.abs(s))))
        return got


def _float_damping(s: np.ndarray) -> float:
    s = np.asarray(s)
    fin = np.isfinite(s.real)
    mod = np.abs(s[fin])
    if not len(mod):
        return 1.0
    z = np.where(mod > 0, -s[fin].real / np.where(mod > 0, mod, 1.0), 0.0)
    return float(np.min(z))


@dataclass(frozen=True, slots=True)
class _BranchResult:
    value: float  # the certified bound
    sampled: float  # worst floating-point value seen
    pieces: int
    decided: bool | None  # with a level: True proven, False refuted (float), None undecided


def _branch(rb: _RegionBounds, which: str, *, tol: float, budget: int,
            sampled: float, level: float | None = None, n0: int = 8,
            deadline: float = math.inf) -> _BranchResult:
    """Branch and bound on the worst damping (``which = "damping"``: a minimum) or modulus
    (``"frequency"``: a maximum). With ``level``: stop as soon as it is proven or a sampled
    point violates it. Past ``budget`` pieces or the process CPU time ``deadline`` it stops
    with the worst bound over its pieces (sound at every step: they cover the box)."""
    enc = rb.enc
    lower = which in ("damping", "decay")  # a worst-case minimum (else a maximum)
    sign = 1.0 if lower else -1.0  # heap on the bound to improve first
    heap: list[tuple[float, int, Piece]] = []
    tried: set[Piece] = set()
    counter = itertools.count()
    U = sampled

    def push(piece: Piece) -> None:
        nonlocal U
        zb, fb, _, _ = rb.bounds(piece, which)
        if which == "decay":
            U = min(U, rb.sampled_decay(piece))
            heapq.heappush(heap, (zb, next(counter), piece))
            return
        zs, fs = rb.sampled(piece)
        if which == "damping":
            U = min(U, zs)
            heapq.heappush(heap, (zb, next(counter), piece))
        else:
            U = max(U, fs)
            heapq.heappush(heap, (-fb, next(counter), piece))

    for p in enc.initial_pieces(n0):
        push(p)
    n = len(heap)
    while True:
        key, _, piece = heap[0]
        bound = sign * key
        if level is not None:
            if (lower and bound >= level) or (not lower and bound <= level):
                return _BranchResult(bound, U, n, True)
            if (lower and U < level) or (not lower and U > level):
                return _BranchResult(bound, U, n, False)
        gap = (U - bound) if lower else (bound - U)
        if gap <= tol * (1.0 if which == "damping" else max(abs(U), 1.0)):
            return _BranchResult(bound, U, n, None)
        if n >= budget or time.process_time() > deadline:
            return _BranchResult(bound, U, n, None)
        if piece not in tried:
            # the disc bound is short of what is needed: prove the region directly
            tried.add(piece)
            target = level if level is not None else (
                U - 0.5 * tol * (1.0 if which == "damping" else max(abs(U), 1.0)) if lower
                else U + 0.5 * tol * max(abs(U), 1.0))
            if rb.inside(piece, which, target):
                heapq.heapreplace(heap, (sign * target, next(counter), piece))
                continue
        _, _, sd, sf = rb.bounds(piece, which)
        i = sd if lower else sf
        if i is None:
            return _BranchResult(bound, U, n, None)
        order = [i] + [j for j in range(len(piece)) if j != i]
        j = next((j for j in order if enc.can_split(piece, j)), None)
        if j is None:
            return _BranchResult(bound, U, n, None)
        heapq.heappop(heap)
        for child in enc.split(piece, j):
            push(child)
            n += 1


def sampled_regions_sample(plant: Any, gains: Gains, interval: StiffnessInterval | None = None,
                           implementation: Implementation | None = None, *,
                           tolerance: float = 0.0, uncertainty: Any = None,
                           lags: Mapping[str, tuple[float, float]] | None = None,
                           points: int = 129, interior: int = 0, seed: int = 0
                           ) -> tuple[float, float, float]:
    """Worst decay rate, damping and modulus of the equivalent roots over a grid of the box
    (floating point: an estimate, not a proof).

    Parameters
    ----------
    plant : Robot, Loop or SampledScope
        The loop, or a whole scope.
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval, optional
        Stiffness interval, N m/rad.
    implementation : Implementation, optional
        Period and delay.
    tolerance : float, optional
        Relative gain error t.
    uncertainty : UncertaintyBox, optional
        Box of robot parameters.
    lags : mapping, optional
        Lag intervals, s.
    points : int, optional
        K grid size (default 129).
    interior : int, optional
        Random interior gain points.
    seed : int, optional
        Seed of the interior points.

    Returns
    -------
    tuple of float
        ``(decay_rate 1/s, min_damping, max_frequency rad/s)``.
    """
    scope = _scope(plant, interval, implementation, uncertainty, lags)
    t = _check_gains(gains, tolerance)
    s = _sample(scope, gains, t, points=points, interior=interior, seed=seed).roots
    return (float(np.min(-np.max(s.real, axis=1))), _float_damping(s.ravel()),
            float(np.max(np.abs(s))))


def _region(scope: SampledScope, gains: Gains, tolerance: float, which: str, *,
            tol: float, budget: int, level: float | None = None,
            enc: _Encloser | None = None, time_limit: float = math.inf) -> _BranchResult:
    deadline = time.process_time() + time_limit
    old = ctx.prec
    ctx.prec = _PREC
    try:
        enc = enc or _Encloser(scope, gains, tolerance)
        s = _sample(scope, gains, tolerance, enc=enc).roots
        if which == "decay":
            sampled = float(np.min(-np.max(s.real, axis=1)))
            if not sampled > 0.0:  # not stable at a sampled point: no claim
                return _BranchResult(-math.inf, sampled, 0, None)
        else:
            sampled = _float_damping(s.ravel()) if which == "damping" else float(
                np.max(np.abs(s)))
        if which == "damping" and not sampled > 0.0:
            return _BranchResult(-1.0, sampled, 0, False if level is not None else None)
        if not np.all(np.max(s.real, axis=1) < 0.0):
            budget = min(budget, 300)  # not stable at a sampled point: a glance only
        if enc.regions is None:  # per-piece disc bounds: shared by damping and modulus
            enc.regions = _RegionBounds(enc)
        return _branch(enc.regions, which, tol=tol, budget=budget, sampled=sampled,
                       level=level, deadline=deadline)
    finally:
        ctx.prec = old


def certify_sampled_damping(plant: Any, gains: Gains, interval: StiffnessInterval | None = None,
                            implementation: Implementation | None = None, *,
                            tolerance: float = 0.0, uncertainty: Any = None,
                            lags: Mapping[str, tuple[float, float]] | None = None,
                            tol: float = _REGION_TOL, budget: int = _REGION_BUDGET,
                            time_limit: float | None = _CERT_TIME) -> RegionCertificate:
    """Certified worst-case damping ratio of the sampled loop's equivalent roots over the box.

    Every equivalent root ``s = ln(z)/T`` (principal branch) of every point of the box has
    damping ratio ``-Re s / |s|`` at least the returned value.

    Parameters
    ----------
    plant : Robot, Loop or SampledScope
        The loop (a Robot: its paper loop), or a whole scope.
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval, optional
        Stiffness interval, N m/rad.
    implementation : Implementation, optional
        Period and delay.
    tolerance : float, optional
        Relative gain error t of the gain box.
    uncertainty : UncertaintyBox, optional
        Box of robot parameters.
    lags : mapping, optional
        Lag intervals, s.
    tol : float, optional
        Stop refining when the bound is within ``tol`` of the worst sampled value.
    budget : int, optional
        Most pieces of the branch and bound.
    time_limit : float or None, optional
        Most CPU seconds of the branch and bound (default 60; None: no limit). Where it or
        ``budget`` stops the refinement, the worst bound over the pieces so far is returned
        (sound; possibly below the true worst case, machine-dependent for the time).

    Returns
    -------
    RegionCertificate
        ``quantity = "min_damping"``; ``value`` None when no positive damping is proven and the
        sampled worst is not positive (not stable).
    """
    scope = _scope(plant, interval, implementation, uncertainty, lags)
    t = _check_gains(gains, tolerance)
    res = _region(scope, gains, t, "damping", tol=tol, budget=budget,
                  time_limit=_check_time_limit(time_limit))
    return _damping_certificate(res, t)


def _damping_certificate(res: _BranchResult, t: float) -> RegionCertificate:
    value: float | None = res.value
    if res.value <= 0.0:
        value = 0.0 if res.sampled > 0.0 and res.value > -1.0 else None
    return RegionCertificate("min_damping", value, res.sampled, METHOD_DAMPING, t, res.pieces)


def certify_sampled_frequency(plant: Any, gains: Gains,
                              interval: StiffnessInterval | None = None,
                              implementation: Implementation | None = None, *,
                              tolerance: float = 0.0, uncertainty: Any = None,
                              lags: Mapping[str, tuple[float, float]] | None = None,
                              tol: float = _REGION_TOL, budget: int = _REGION_BUDGET,
                              time_limit: float | None = _CERT_TIME) -> RegionCertificate:
    """Certified largest modulus ``|s|`` of the sampled loop's equivalent roots over the box.

    Parameters
    ----------
    plant : Robot, Loop or SampledScope
        The loop (a Robot: its paper loop), or a whole scope.
    gains : Gains
        Nominal gains.
    interval : StiffnessInterval, optional
        Stiffness interval, N m/rad.
    implementation : Implementation, optional
        Period and delay.
    tolerance : float, optional
        Relative gain error t of the gain box.
    uncertainty : UncertaintyBox, optional
        Box of robot parameters.
    lags : mapping, optional
        Lag intervals, s.
    tol : float, optional
        Relative tolerance of the refinement.
    budget : int, optional
        Most pieces of the branch and bound.
    time_limit : float or None, optional
        Most CPU seconds of the branch and bound (default 60; None: no limit). Where it or
        ``budget`` stops the refinement, the worst bound over the pieces so far is returned
        (sound; possibly below the true worst case, machine-dependent for the time).

    Returns
    -------
    RegionCertificate
        ``quantity = "max_frequency"``, rad/s: every equivalent root has ``|s| <= value``
        (None if unbounded: a pole reaches ``z = 0``).
    """
    scope = _scope(plant, interval, implementation, uncertainty, lags)
    t = _check_gains(gains, tolerance)
    res = _region(scope, gains, t, "frequency", tol=tol, budget=budget,
                  time_limit=_check_time_limit(time_limit))
    return _frequency_certificate(res, t)


def _frequency_certificate(res: _BranchResult, t: float) -> RegionCertificate:
    value = res.value if math.isfinite(res.value) else None
    return RegionCertificate("max_frequency", value, res.sampled, METHOD_FREQUENCY, t,
                             res.pieces)


def sampled_level_holds(plant: Any, gains: Gains, quantity: str, level: float, *,
                        tolerance: float = 0.0, exact: bool = True) -> bool:
    """Test of one level over the box (no search): decay rate, damping or modulus.

    Parameters
    ----------
    plant : SampledScope
        The scope.
    gains : Gains
        Nominal gains.
    quantity : str
        ``"decay_rate"``, ``"min_damping"`` or ``"max_frequency"``.
    level : float
        The level: a (1/s), zeta, or omega (rad/s).
    tolerance : float, optional
        Relative gain error t.
    exact : bool, optional
        Prove it in ball arithmetic (default); ``False``: floating-point screening only (not a
        proof; for searches).

    Returns
    -------
    bool
        True if proven (or, with ``exact=False``, if the screening meets it).
    """
    scope = _scope(plant, None, None, None, None)
    t = _check_gains(gains, tolerance)
    if not exact:
        rate, zeta, omega = sampled_regions_sample(scope, gains, tolerance=t, points=65)
        return {"decay_rate": rate >= level, "min_damping": zeta >= level,
                "max_frequency": omega <= level}[quantity]
    if quantity == "decay_rate":
        old = ctx.prec
        ctx.prec = _PREC
        try:
            return _test(_Encloser(scope, gains, t), level).verdict == 1
        finally:
            ctx.prec = old
    which = {"min_damping": "damping", "max_frequency": "frequency"}.get(quantity)
    if which is None:
        raise ParameterError(f"unknown quantity {quantity!r}; expected decay_rate, "
                             "min_damping or max_frequency.")
    res = _region(scope, gains, t, which, tol=0.0, budget=_REGION_BUDGET, level=level)
    return res.decided is True


# --------------------------------------------------------------------------------------------
# Every goal of a problem on the sampled loop
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SampledGoalAnalysis(GoalAnalysis):
    """:class:`~synth.analysis.goals.GoalAnalysis` of the sampled loop (same interface:
    ``goals``, ``holds``, ``failures``, ``decay``, ``damping``, ``frequency``), with the
    ball-arithmetic decay certificate it rests on.

    Parameters
    ----------
    gains : Gains
        The gains certified (their exact binary values; the centre of the gain box).
    tolerance : float
        Relative gain error t of the box every certificate holds over (with objective
        "tolerance": the certified tolerance).
    decay : RegionCertificate
        Worst-case decay rate of the equivalent roots, 1/s (the ball decay certificate).
    damping : RegionCertificate
        Worst-case damping ratio of the equivalent roots.
    frequency : RegionCertificate
        Largest modulus of the equivalent roots, rad/s.
    fragility : tuple of RegionCertificate
        Decay rate under +-0.1 %, +-1 % and +-5 % gain error (empty if not run).
    goals : tuple of GoalCheck
        Robust stability and each goal of the problem.
    certified_gain_tolerance : float or None
        With objective "tolerance": the largest certified t (0 if none); else None.
    wall_time : float
        Time taken, s.
    parameters : tuple, optional
        The uncertain loop coordinates every certificate also holds over,
        ``((name, lo, hi), ...)``; empty: the loop's own values.
    scope : str, optional
        Over what every number holds, in words (the K interval, the gain box, the parameter
        box, the lag intervals, the period and the delay).
    certificate : SampledCertificate or None, optional
        The decay certificate over the gain box of ``tolerance`` (and the scope).
    """

    certificate: SampledCertificate | None = None


def _level_ok(scope: SampledScope, gains: Gains, goals: Any, t: float, *, exact: bool) -> bool:
    checks = [("decay_rate", goals.min_decay)]
    if goals.min_damping is not None:
        checks.append(("min_damping", goals.min_damping))
    if goals.max_frequency is not None:
        checks.append(("max_frequency", goals.max_frequency))
    return all(sampled_level_holds(scope, gains, q, v, tolerance=t, exact=exact)
               for q, v in checks)


def _largest_tolerance(scope: SampledScope, gains: Gains, goals: Any) -> float:
    if not _level_ok(scope, gains, goals, 0.0, exact=False):
        return 0.0
    lo, hi = 0.0, 0.5
    if _level_ok(scope, gains, goals, hi, exact=False):
        lo = hi
    while hi - lo > _TOL_RTOL * max(lo, 1e-6) and lo < 0.5:
        mid = 0.5 * (lo + hi) if lo > 0 else hi / 8.0
        if _level_ok(scope, gains, goals, mid, exact=False):
            lo = mid
        else:
            hi = mid
    for _ in range(40):
        if lo <= 1e-9:
            return 0.0
        if _level_ok(scope, gains, goals, lo, exact=True):
            return lo
        lo *= 0.99
    return 0.0


def _as_region(cert: SampledCertificate) -> RegionCertificate:
    return RegionCertificate("decay_rate", cert.decay_rate, cert.screened_rate, cert.method,
                             cert.tolerance, cert.pieces)


def lift_by_discs(scope: SampledScope, gains: Gains, tolerance: float,
                  cert: SampledCertificate, *, budget: int = _DISC_BUDGET,
                  time_limit: float = _DISC_TIME) -> SampledCertificate:
    """The decay certificate, or where its ball test proved no positive rate within its budget
    (no claim, or stability alone), a positive decay rate proven from the equivalent roots'
    cluster discs instead: the damping certificate's machinery (Pellet discs of the ball
    characteristic polynomial, a ball logarithm) bounds ``Re s`` of every root of every piece
    from above, refined by branch and bound over the box. Only a positive bound is taken;
    the returned certificate says which method proved it (:data:`METHOD_DISC_DECAY`) and
    counts the pieces of both.

    Parameters
    ----------
    scope : SampledScope
        The box.
    gains : Gains
        The gains of ``cert``.
    tolerance : float
        Relative gain error t of ``cert``.
    cert : SampledCertificate
        The ball test's certificate.
    budget : int, optional
        Most pieces of the disc branch and bound.
    time_limit : float, optional
        Its CPU-second limit.

    Returns
    -------
    SampledCertificate
        ``cert`` itself unless the disc bound proved a positive rate where ``cert`` proved
        none (no claim, or stability alone).
    """
    if cert.decay_rate > 0.0 or not cert.screened_rate > 0.0:
        return cert
    disc = _region(scope, gains, tolerance, "decay", tol=1e-6, budget=budget,
                   time_limit=time_limit)
    if not disc.value > max(cert.decay_rate, 0.0):
        return cert
    return replace(cert, decay_rate=float(disc.value), method=METHOD_DISC_DECAY,
                   undecided_rate=math.inf if cert.undecided_rate <= disc.value
                   else cert.undecided_rate,
                   pieces_total=cert.pieces_total + disc.pieces)


_PROVEN_BUDGET = 300
"""Pieces of the value branch and bound once the level test has proven the goal (the value is
then only the number reported beside a goal already certified)."""


def _goal_region(scope: SampledScope, gains: Gains, t: float, which: str,
                 level: float | None, *, enc: _Encloser, tol: float,
                 budget: int) -> _BranchResult:
    """The damping or modulus branch and bound of a goal analysis. With a goal ``level``,
    the level test runs first: it only has to lift every piece to the level, which it often
    does in a fraction of the pieces the value search needs on its way to the worst sampled
    value (bench case s015: damping >= 0.1615 proven in 200 pieces, where the value search
    stopped at a bound of 0.0053 after 1500). Once the goal is proven, the value search gets
    :data:`_PROVEN_BUDGET` pieces, and the bound reported is the better of the two proofs."""
    if level is None:
        return _region(scope, gains, t, which, tol=tol, budget=budget, enc=enc,
                       time_limit=_CERT_TIME)
    lv = _region(scope, gains, t, which, tol=0.0, budget=budget, level=level, enc=enc,
                 time_limit=_CERT_TIME)
    proven = lv.decided is True
    res = _region(scope, gains, t, which, tol=tol,
                  budget=min(budget, _PROVEN_BUDGET) if proven else budget, enc=enc,
                  time_limit=_CERT_TIME)
    if not proven:
        return res
    damping = which == "damping"
    value = max(res.value, lv.value) if damping else min(res.value, lv.value)
    sampled = min(res.sampled, lv.sampled) if damping else max(res.sampled, lv.sampled)
    return _BranchResult(value, sampled, res.pieces + lv.pieces, None)


def sampled_goal_analysis(problem: Any, gains: Gains, *, fragility: bool = False,
                          fragility_tolerances: Sequence[float] = FRAGILITY_TOLERANCES,
                          certificate: SampledCertificate | None = None,
                          scope: SampledScope | None = None,
                          budget: int = _REGION_BUDGET) -> SampledGoalAnalysis:
    """Certify every goal of a sampled-data problem for ``gains``, on the loop that runs.

    Decay, damping and modulus are those of the equivalent roots ``ln(z)/T`` of the sampled
    loop's poles, over the stiffness interval, the gain box of ``[goals] gain_tolerance``, the
    ``[uncertainty]`` box and the lag intervals. With ``objective = "tolerance"``, the largest
    certified gain tolerance keeping every goal.

    Parameters
    ----------
    problem : Problem
        A problem with an ``[implementation]`` table (``[goals]`` optional).
    gains : Gains
        The gains, used exactly as given.
    fragility : bool, optional
        Also certify the decay rate under +-0.1 %, +-1 % and +-5 % gain error.
    fragility_tolerances : sequence of float, optional
        The gain errors of the fragility certificates (default :data:`FRAGILITY_TOLERANCES`).
    certificate : SampledCertificate, optional
        A decay certificate of these gains over the gain box of the goals (reused).
    scope : SampledScope, optional
        The scope (default: the problem's).
    budget : int, optional
        Most pieces of each damping and modulus branch and bound (the bound reached is
        reported when it runs out: sound, possibly below the true worst case).

    Returns
    -------
    SampledGoalAnalysis
        The certificates and each goal's verdict.
    """
    t0 = time.perf_counter()
    scope = scope or SampledScope.from_problem(problem)
    goals = problem.goals
    t_cert = None
    t = 0.0
    if goals is not None and goals.objective == "tolerance":
        t_cert = _largest_tolerance(scope, gains, goals)
        t = t_cert
    elif goals is not None:
        t = goals.tolerance
    if certificate is not None and (certificate.gains != gains or certificate.tolerance != t):
        certificate = None
    old = ctx.prec
    ctx.prec = _PREC
    try:
        enc = _Encloser(scope, gains, t)
    finally:
        ctx.prec = old
    cert = certificate or lift_by_discs(
        scope, gains, t, _certify(scope, gains, t, rtol=1e-6, bisections=6, enc=enc))
    decay = _as_region(cert)
    need_w = goals is not None and goals.max_frequency is not None
    res_z = _goal_region(scope, gains, t, "damping", None if goals is None
                         else goals.min_damping, enc=enc, tol=_REGION_TOL, budget=budget)
    res_w = _goal_region(scope, gains, t, "frequency", goals.max_frequency if need_w else None,
                         enc=enc, tol=_REGION_TOL if need_w else 1e-4,
                         budget=budget if need_w else 150)
    damping = _damping_certificate(res_z, t)
    freq = _frequency_certificate(res_w, t)
    frag: tuple[RegionCertificate, ...] = ()
    if fragility:
        frag = tuple(decay if tf == t else _as_region(_certify(scope, gains, tf, rtol=1e-5,
                                                               bisections=4))
                     for tf in check_fragility_tolerances(fragility_tolerances))
    checks = goal_checks(goals, decay, damping, freq, t_cert,
                         tolerance_method="bisection on t, ball-arithmetic box tests at the "
                         "result")
    return SampledGoalAnalysis(gains=gains, tolerance=t, decay=decay, damping=damping,
                               frequency=freq, fragility=frag, goals=tuple(checks),
                               certified_gain_tolerance=t_cert,
                               wall_time=time.perf_counter() - t0, certificate=cert,
                               scope=scope.describe())


# --------------------------------------------------------------------------------------------
# Largest stable period
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PeriodBracket:
    """Largest period at a fixed delay ratio at which the gains stay certified stable.

    Parameters
    ----------
    lower : float
        Period proven stable over the whole box (ball-arithmetic test at alpha = 0), s;
        0 if none was proven.
    upper : float
        Period proven unstable at some point (``inf`` if none was found up to the search
        cap), s.
    delay_ratio : float
        ``delay / period`` kept along the search.
    method : str
        :data:`METHOD`.
    """

    lower: float
    upper: float
    delay_ratio: float
    method: str


def _stable_at(scope: SampledScope, gains: Gains, ratio: float, T: float, *,
               rigorous: bool, tolerance: float = 0.0) -> tuple[bool, dict[str, float]]:
    sc = scope.at(Implementation(period=T, delay=min(ratio * T, T)))
    if sc.ranges or tolerance > 0.0:  # a box: the grid alone (the ball test decides the ends)
        sample = _sample(sc, gains, tolerance, points=32)
        rates = -np.max(sample.roots.real, axis=1)
        i = int(np.argmin(rates))
        rate, where = float(rates[i]), dict(sample.points[i])
    else:
        rate, where = _screen(sc, gains, tolerance, points=48, clear=True)
    if not rigorous:
        return rate > 0.0, where
    enc = _Encloser(sc, gains, tolerance)
    return _test(enc, 0.0).verdict == 1, where


def max_stable_period(plant: Any, gains: Gains, interval: StiffnessInterval | None = None,
                      delay_ratio: float = 0.0, *, rtol: float = 1e-3, t_max: float = 10.0,
                      tolerance: float = 0.0) -> PeriodBracket:
    """Largest control period, at ``delay = delay_ratio * period``, keeping the loop stable.

    Periods grow from 0.1 ms by doubling until the floating-point screening finds an unstable
    point; the crossing is then bisected (relative width ``rtol``), the lower end proven stable
    over the whole box and the upper end proven unstable at one point, both in ball
    arithmetic. Stability at periods below the lower end is screened, not proven.

    Parameters
    ----------
    plant : Robot, Loop or SampledScope
        The loop (a Robot: its paper loop), or a scope (its implementation is replaced; give
        ``interval`` None).
    gains : Gains
        Controller gains.
    interval : StiffnessInterval, optional
        Stiffness interval, N m/rad (with a Robot or Loop).
    delay_ratio : float
        ``delay / period`` in [0, 1].
    rtol : float, optional
        Relative width of the final bracket (default 1e-3).
    t_max : float, optional
        Largest period searched, s (default 10).
    tolerance : float, optional
        Relative gain error t of the gain box (default 0).

    Returns
    -------
    PeriodBracket
        ``lower`` (certified stable) and ``upper`` (refuted) periods, s.
    """
    ratio = float(delay_ratio)
    if not 0.0 <= ratio <= 1.0:
        raise ParameterError(f"delay_ratio must lie in [0, 1], got {delay_ratio!r}.")
    probe = Implementation(period=1e-3, delay=ratio * 1e-3)
    if isinstance(plant, SampledScope):
        scope = plant.at(probe)
    else:
        scope = _scope(plant, interval, probe, None, None)
    t = _check_gains(gains, tolerance)
    old = ctx.prec
    ctx.prec = _PREC
    try:
        lo, hi = 0.0, 1e-4
        while hi <= t_max and _stable_at(scope, gains, ratio, hi, rigorous=False,
                                         tolerance=t)[0]:
            lo, hi = hi, 2.0 * hi
        if hi > t_max:
            proven = _stable_at(scope, gains, ratio, lo, rigorous=True, tolerance=t)[0]
            return PeriodBracket(lower=lo if proven else 0.0, upper=math.inf,
                                 delay_ratio=ratio, method=METHOD)
        screened_stable = lo > 0.0
        if lo == 0.0:
            lo = hi / 1024.0
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            if _stable_at(scope, gains, ratio, mid, rigorous=False, tolerance=t)[0]:
                lo, screened_stable = mid, True
            else:
                hi = mid
        if not (screened_stable
                or _stable_at(scope, gains, ratio, lo, rigorous=False, tolerance=t)[0]):
            lo = 0.0  # no period screened stable: nothing to prove (bounded time)
        # rigorous ends: move down until proven, up until refuted
        for _ in range(30 if lo > 0.0 else 0):
            if _stable_at(scope, gains, ratio, lo, rigorous=True, tolerance=t)[0]:
                break
            lo *= 1.0 - 4.0 * rtol
        else:
            lo = 0.0
        upper = math.inf
        T = hi
        for _ in range(30):
            sc = scope.at(Implementation(period=T, delay=min(ratio * T, T)))
            _, where = _stable_at(scope, gains, ratio, T, rigorous=False, tolerance=t)
            if _point_refutes(_Encloser(sc, gains, t), where, 0.0):
                upper = T
                break
            T *= 1.0 + 4.0 * rtol
    finally:
        ctx.prec = old
    return PeriodBracket(lower=lo, upper=upper, delay_ratio=ratio, method=METHOD)


# --------------------------------------------------------------------------------------------
# The sampled-data part of synth.analyze
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SampledAnalysis:
    """What :func:`synth.analyze` adds for a problem with an ``[implementation]`` table.

    Parameters
    ----------
    implementation : Implementation
        Period, delay and hold.
    certificate : SampledCertificate
        Ball-arithmetic certificate of the analysed gains at this period and delay, over the
        problem's box (and the gain box of ``[goals] gain_tolerance``).
    continuous_certificate : IntervalCertificate, BoxCertificate or None
        Certificate of the same gains for the continuous-time loop (None where no continuous
        certificate models the problem, e.g. a lag interval).
    max_stable_period : PeriodBracket
        Largest period, at the same delay ratio, at which the gains stay certified stable over
        the same box.
    scope_text : str, optional
        Over what the numbers hold.
    """

    implementation: Implementation
    certificate: SampledCertificate
    continuous_certificate: Any
    max_stable_period: PeriodBracket
    scope_text: str = field(default="")

    @property
    def certified_decay_rate(self) -> float:
        """Certified sampled-data decay rate of the analysed gains, 1/s."""
        return self.certificate.decay_rate


def _continuous_certificate(problem: Any, gains: Gains) -> Any:
    from synth.analysis.certificate import certify_interval

    if problem.lag_ranges:
        return None
    if problem.uncertainty is not None:
        if not problem.loop.quartic:
            return None
        from synth.analysis.box_certificate import certify_box

        try:
            return certify_box(problem.uncertainty, gains, problem.interval)
        except ParameterError:
            return None
    return certify_interval(problem.loop, gains, problem.interval)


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
        The continuous-time certificate of the gains (computed if omitted).

    Returns
    -------
    SampledAnalysis
        Certificates and the largest stable period.
    """
    imp = problem.implementation
    if imp is None:
        raise ParameterError("analyze_sampled needs a problem with an [implementation] table.")
    scope = SampledScope.from_problem(problem)
    goals = problem.goals
    t = goals.tolerance if goals is not None and goals.objective == "decay" else 0.0
    if certificate is None:
        certificate = lift_by_discs(scope, gains, t,
                                    _certify(scope, gains, t, rtol=1e-6, bisections=6))
    elif not (certificate.gains == gains and certificate.interval == problem.interval
              and certificate.implementation == imp and certificate.tolerance == t
              and certificate.ranges == scope.ranges
              and (certificate.loop or Loop.compliant_sole(certificate.robot)) == scope.loop):
        raise ParameterError("the sampled-data certificate passed in is not one of these gains "
                             "on this problem; leave it out to compute it.")
    if continuous_certificate is None:
        continuous_certificate = _continuous_certificate(problem, gains)
    bracket = max_stable_period(scope, gains, None, imp.delay_ratio, tolerance=t)
    return SampledAnalysis(implementation=imp, certificate=certificate,
                           continuous_certificate=continuous_certificate,
                           max_stable_period=bracket, scope_text=scope.describe())

