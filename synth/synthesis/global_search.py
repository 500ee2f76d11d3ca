"""Global phases of the searches: the one log-gain box every global phase searches
(:func:`log_gain_box`, :func:`gains_from_log`), and the sampled-data global phase, a short
differential evolution over the log-gains on a batched floating-point screen, whose best
point starts the NLP.

The NLP methods start from closed-form optima of the continuous-time loop. Sampling, a delay
or a lag can move the sampled-data optimum far from them (on random robots the decay optimum
often has a several times smaller f1): from those starts the NLP then converges to a poor
local optimum or to nothing. The sampled-data global phase looks at the whole gain space the
closed forms span (their envelope over the K interval, widened by a factor of 30 each way in
every gain, within the problem's gain bounds and the gains synth accepts) with
:func:`scipy.optimize.differential_evolution` on a cheap screen:

- :class:`SampledRootScreen` holds the gain-free blocks of the delta form at a fixed sample of
  the scope (a geometric K grid times the parameter box's worst-guess corner and centre), so
  the equivalent roots ``ln(z)/T`` of a whole population of gains take one batched
  eigenvalue call (the gains enter only the rank-one feedback);
- the score is the goal shortfall (damping, |s|, min_decay, stability) first and the worst
  decay rate second, as the composed search ranks its starts;
- the population scores the gains alone, and a short Nelder-Mead from its best member the
  corners of the gain box (with a gain tolerance): the population finds the basin, the polish
  its top for the whole box.

Its result is a start, never an answer: the NLP refines it and the ball-arithmetic
certificates judge what the NLP returns. The phase is deterministic (a fixed seed) and
screens about 1,600 gains (0.2-0.6 CPU s on the benchmark robots).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from synth.analysis.decay import nominal_optimum
from synth.errors import ParameterError
from synth.model.loop import damping_ratios
from synth.model.parameters import GAIN_LIMIT, K_GAIN_LIMIT, Gains, Robot
from synth.model.sampled import delta_blocks, equivalent_roots, feedback_rows, sampled_order
from synth.problem.problem import GainBounds

if TYPE_CHECKING:  # the certificate module (python-flint) is imported where a screen is built
    from synth.analysis.sampled_certificate import SampledScope

__all__ = ["GlobalStart", "SampledRootScreen", "closed_forms", "gains_from_log", "global_start",
           "log_gain_box"]

SPREAD = 30.0
"""Factor by which the search box extends the closed-form optima's envelope, each way."""
POPULATION = 8
"""Population per gain (scipy's ``popsize``: 24 members for the three gains)."""
GENERATIONS = 60
"""Generations of the differential evolution."""
K_POINTS = 12
"""Geometric K grid of the screen."""
_LOG_FLOOR = math.log(1e-200)
"""Lowest log-gain searched (the exponential stays a normal float)."""
POLISH = 150
"""Nelder-Mead evaluations that refine the best member."""


class SampledRootScreen:
    """Equivalent roots of many gains at once over a fixed sample of a sampled-data scope.

    Parameters
    ----------
    scope : SampledScope
        Loop, stiffness interval, implementation and parameter/lag ranges.
    tolerance : float, optional
        Relative gain error t: each gain row is screened at the 8 corners of
        ``g (1 +- t)`` (default 0: the gains themselves).
    points : int, optional
        Largest size of the geometric K grid (default :data:`K_POINTS`; a narrow interval
        takes fewer: about 4 per decade, at least 2).

    Notes
    -----
    The sample is the K grid times the parameter box's worst-guess corner (every range at its
    top) and centre; without ranges, the K grid alone. Floating point, not a certificate.
    """

    def __init__(self, scope: SampledScope, *, tolerance: float = 0.0,
                 points: int = K_POINTS) -> None:
        from synth.analysis.sampled_certificate import SampledScope

        if not isinstance(scope, SampledScope):
            raise ParameterError(f"scope must be a SampledScope, got {type(scope).__name__}.")
        if isinstance(points, bool) or not isinstance(points, int) or points < 2:
            raise ParameterError(f"points must be an integer >= 2, got {points!r}.")
        if not 0.0 <= tolerance < 1.0:
            raise ParameterError(f"tolerance must be in [0, 1), got {tolerance!r}.")
        iv = scope.interval
        decades = math.log10(iv.K_max / iv.K_min)
        Ks = (np.array([iv.K_min]) if iv.K_max <= iv.K_min
              else np.geomspace(iv.K_min, iv.K_max,
                                min(points, max(2, math.ceil(4.0 * decades) + 1))))
        self.corners = (np.ones((1, 3)) if tolerance == 0.0 else
                        1.0 + tolerance * np.array([(a, b, c) for a in (-1.0, 1.0)
                                                    for b in (-1.0, 1.0) for c in (-1.0, 1.0)]))
        corners = scope.corner_coordinates()
        if len(corners) > 2:
            corners = [corners[-2], corners[-1]]  # worst-guess corner and centre
        names = sorted(corners[0])
        Kc = np.repeat(Ks, len(corners))
        coords = {n: np.tile([c[n] for c in corners], len(Ks)) for n in names}
        self.loop = scope.loop
        self.period = scope.implementation.period
        self.order = sampled_order(self.loop, scope.implementation)
        self.M0, self.gv, self.scales = delta_blocks(
            self.loop, Kc, scope.implementation, K_ref=math.sqrt(iv.K_min * iv.K_max),
            coordinates=coords)

    @property
    def size(self) -> int:
        """Number of plant points of the sample."""
        return int(self.M0.shape[0])

    def roots(self, gains: Any, *, box: bool = True) -> np.ndarray:
        """Equivalent roots of every gain row at every plant point.

        Parameters
        ----------
        gains : array_like
            Shape ``(N, 3)``: ``(f1, f2, k)`` per row.
        box : bool, optional
            Screen the gain-box corners of each row (default); False: the rows alone.

        Returns
        -------
        numpy.ndarray
            Complex, shape ``(N, c x size, order)`` with ``c`` the number of gain corners (1
            without a tolerance or with ``box=False``), 1/s (``-inf`` real part for a root at
            z = 0).
        """
        g = np.asarray(gains, dtype=float).reshape(-1, 3)
        corners = self.corners if box else np.ones((1, 3))
        c = len(corners)
        g = (g[:, None, :] * corners[None]).reshape(-1, 3)
        v = feedback_rows(self.loop, g, self.scales)
        G = self.M0[None] - self.gv[None] @ v[:, None]
        m = self.order
        with np.errstate(all="ignore"):
            r = equivalent_roots(np.linalg.eigvals(G[..., :m, :m]), self.period)
        return r.reshape(-1, c * self.size, m)


def closed_forms(robot: Robot, interval: Any, count: int = 9) -> list[Gains]:
    """The closed-form single-K optima at ``count`` geometric stiffnesses of the interval.

    Parameters
    ----------
    robot : Robot
        Robot (for a box: its heaviest, largest-inertia robot).
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    count : int, optional
        Number of stiffnesses (default 9; a nominal interval gives one).

    Returns
    -------
    list of Gains
        ``nominal_optimum(robot, K)`` for each K.
    """
    Ks = ([interval.K_min] if interval.K_max <= interval.K_min
          else np.geomspace(interval.K_min, interval.K_max, count))
    return [nominal_optimum(robot, float(K)) for K in Ks]


def log_gain_box(starts: Sequence[Gains], *, spread: float = SPREAD,
                 bounds: GainBounds | None = None) -> list[tuple[float, float]]:
    """Search box of the log-gains: the envelope of ``starts``, widened by ``spread`` each way,
    within the gain bounds. The one box of every global phase of synth.

    Parameters
    ----------
    starts : sequence of Gains
        Gains the box must hold (e.g. :func:`closed_forms`).
    spread : float, optional
        Widening factor (default :data:`SPREAD`).
    bounds : GainBounds, optional
        The problem's gain bounds (default: none).

    Returns
    -------
    list of (float, float)
        ``(lo, hi)`` of ``ln f1``, ``ln f2``, ``ln k``.
    """
    logs = np.log([g.as_tuple() for g in starts])
    w = math.log(spread)
    out = []
    for j, name in enumerate(("f1", "f2", "k")):
        lo, hi = float(logs[:, j].min() - w), float(logs[:, j].max() + w)
        # within the gains synth accepts (a closed form near K = Mgl can be huge)
        top = math.log(0.1 * (K_GAIN_LIMIT if name == "k" else GAIN_LIMIT))
        lo, hi = max(lo, _LOG_FLOOR), min(hi, top)
        if not lo < hi:
            lo = hi - 2.0 * w
        if bounds is not None:
            b_lo, b_hi = getattr(bounds, f"{name}_min"), getattr(bounds, f"{name}_max")
            lb = math.log(b_lo) if b_lo > 0.0 else -math.inf
            ub = math.log(b_hi) if math.isfinite(b_hi) else math.inf
            if ub <= lo:  # the bounds lie below the envelope: their top 2 spreads
                lo, hi = max(lb, ub - 2.0 * w), ub
            elif lb >= hi:  # above it: their bottom 2 spreads
                lo, hi = lb, min(ub, lb + 2.0 * w)
            else:
                lo, hi = max(lo, lb), min(hi, ub)
            if not lo < hi:  # one value left: a sliver below it
                lo = hi - 1e-9
        out.append((lo, hi))
    return out


def gains_from_log(x: Any) -> Gains:
    """Gains from log-gains ``(ln f1, ln f2, ln k)``, each within what synth accepts (a
    derivative-free search in log-gains, unbounded, can run off beyond it).

    Parameters
    ----------
    x : array_like
        Three log-gains.

    Returns
    -------
    Gains
        ``exp(x)``, each capped at a tenth of :data:`~synth.model.parameters.GAIN_LIMIT`
        (``f1``, ``f2``) or :data:`~synth.model.parameters.K_GAIN_LIMIT` (``k``).
    """
    caps = np.array([0.1 * GAIN_LIMIT, 0.1 * GAIN_LIMIT, 0.1 * K_GAIN_LIMIT])
    g = np.minimum(np.exp(np.minimum(np.asarray(x, dtype=float), 700.0)), caps)
    return Gains(*(float(v) for v in g))


@dataclass(frozen=True, slots=True)
class GlobalStart:
    """The global phase's best point.

    Parameters
    ----------
    gains : Gains
        Best gains found.
    rate : float
        Their worst screened decay rate, 1/s (not certified).
    damping : float
        Their worst screened damping ratio.
    modulus : float
        Their largest screened |s|, rad/s.
    shortfall : float
        How far the screened values miss the goals (0: every goal met on the screen).
    evaluations : int
        Gains screened.
    """

    gains: Gains
    rate: float
    damping: float
    modulus: float
    shortfall: float
    evaluations: int


def _measures(roots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    re = roots.real
    rate = -np.max(re, axis=(1, 2))
    fin = np.isfinite(re)
    damp = np.min(np.where(fin, damping_ratios(np.where(fin, roots, -1.0)), 1.0), axis=(1, 2))
    mod = np.max(np.where(fin, np.abs(roots), 0.0), axis=(1, 2))
    return rate, damp, mod


def _shortfall(rate: np.ndarray, damp: np.ndarray, mod: np.ndarray, *, w0: float,
               zeta: float | None, omega: float | None, min_decay: float | None,
               margin: float) -> np.ndarray:
    short = np.zeros_like(rate)
    if zeta is not None:
        short += np.maximum(0.0, zeta * (1.0 + margin) - damp)
    if omega is not None:
        short += np.maximum(0.0, mod / (omega * (1.0 - margin)) - 1.0)
    if min_decay is not None:
        short += np.maximum(0.0, min_decay * (1.0 + margin) - rate) / w0
    short += np.where(rate <= 0.0, 1.0 - rate / w0, 0.0)
    return np.where(np.isfinite(short), short, 1e3)


def global_start(screen: SampledRootScreen, box: list[tuple[float, float]], *, w0: float,
                 zeta: float | None = None, omega: float | None = None,
                 min_decay: float | None = None, margin: float = 0.01,
                 population: int = POPULATION, generations: int = GENERATIONS,
                 seed: int = 0) -> GlobalStart:
    """Differential evolution over the log-gains: the goals first, then the decay rate.

    Parameters
    ----------
    screen : SampledRootScreen
        The batched screen.
    box : list of (float, float)
        Log-gain box (:func:`log_gain_box`).
    w0 : float
        Rate scale, 1/s (the foot mode at K_min): decay rates enter the score as ``rate/w0``.
    zeta, omega, min_decay : float, optional
        Goals: least damping ratio, largest |s| (rad/s), least decay rate (1/s).
    margin : float, optional
        Relative margin each goal is aimed at (default 0.01).
    population, generations : int, optional
        Budget (scipy's ``popsize`` and ``maxiter``).
    seed : int, optional
        Seed (the phase is deterministic).

    Returns
    -------
    GlobalStart
        The best point and its screened values.
    """
    from scipy.optimize import differential_evolution, minimize

    count = [0]

    def score(X: np.ndarray, corners: bool) -> np.ndarray:
        G = np.exp(np.atleast_2d(X.T))
        count[0] += G.shape[0]
        rate, damp, mod = _measures(screen.roots(G, box=corners))
        short = _shortfall(rate, damp, mod, w0=w0, zeta=zeta, omega=omega,
                           min_decay=min_decay, margin=margin)
        val = 10.0 * short - np.where(np.isfinite(rate), rate, -1e3 * w0) / w0
        return np.where(np.isfinite(val), val, 1e3)

    # the population on the gains alone (the basin), the polish on the gain box (its top)
    res = differential_evolution(score, box, args=(False,), popsize=population,
                                 maxiter=generations, seed=seed, tol=1e-8, polish=False,
                                 init="latinhypercube", vectorized=True, updating="deferred")
    lo, hi = np.array([b[0] for b in box]), np.array([b[1] for b in box])

    def polish(x: np.ndarray) -> float:
        return float(score(np.clip(x, lo, hi)[:, None], True)[0])

    nm = minimize(polish, res.x, method="Nelder-Mead",
                  options={"maxfev": POLISH, "xatol": 1e-6, "fatol": 1e-9,
                           "initial_simplex": np.vstack([res.x, *(res.x + 0.02 * e
                                                                  for e in np.eye(3))])})
    x = np.clip(nm.x, lo, hi) if nm.fun < polish(res.x) else res.x
    g = np.exp(x)
    rate, damp, mod = _measures(screen.roots(g[None]))
    short = _shortfall(rate, damp, mod, w0=w0, zeta=zeta, omega=omega, min_decay=min_decay,
                       margin=0.0)
    return GlobalStart(Gains(*(float(v) for v in g)), float(rate[0]), float(damp[0]),
                       float(mod[0]), float(short[0]), count[0])
