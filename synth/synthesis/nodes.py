"""The stiffness-node policy every method shares over one robot's K interval.

A method's NLP holds stiffness nodes, starting at ``K_min`` and ``K_max``; the evaluation of
each solution names the worst K, which joins the nodes (:mod:`synth.synthesis.exchange`).
A node is a scenario of the problem's loop (:attr:`synth.problem.Problem.loop`): its
coordinates ``(K, Mgl, J1, J2)``, then ``ta`` and ``ts`` when the loop has lags. With a lag
stated as an interval (``[actuator] time_constant = [lo, hi]``) the nodes start at every
corner of the K interval times the lag intervals, and the worst ``(K, ta)`` joins them.
"""

from __future__ import annotations

import itertools

from synth.problem import Problem
from synth.synthesis.exchange import Evaluation, Point

__all__ = ["StiffnessNodes"]

_NODE_MERGE = 0.02
_NARROW = 1e-13
_MAX_NODES = 10
_MAX_LAG_NODES = 16


class StiffnessNodes:
    """The stiffness-node policy of every method over one robot's K interval.

    Nodes start at ``K_min`` and ``K_max`` (one node for an interval narrower than 1e-13
    relative: two nodes one ulp apart would make the NLP singular, and the certificate still
    covers the whole interval), times the ends of every lag interval. A worst point the
    evaluation names joins the nodes, or replaces a node added earlier within ``merge`` of it
    (in ``t = (K - K_min)/(K_max - K_min)`` and the same for each lag interval, largest
    difference), up to ``max_nodes``; one that repeats a node stops the loop. Methods subclass
    it and add their ``solve`` and ``evaluate``.

    Parameters
    ----------
    problem : Problem
        The problem (its loop, interval, lag ranges and solver options are used).
    merge : float, optional
        Distance in t within which a new node replaces an added one (default 0.02).
    max_nodes : int, optional
        Most nodes (default 10; 16 with lag intervals).
    """

    def __init__(self, problem: Problem, *, merge: float = _NODE_MERGE,
                 max_nodes: int | None = None) -> None:
        self.problem, self.merge = problem, merge
        self.loop = problem.loop
        self.coordinates = tuple(self.loop.model.coordinates)
        self.lag_ranges = dict(problem.lag_ranges)
        if max_nodes is None:
            max_nodes = _MAX_LAG_NODES if self.lag_ranges else _MAX_NODES
        self.max_nodes = max_nodes
        iv = problem.interval
        self.upper = self.loop.rate_scale(iv)
        self.narrow = iv.K_max - iv.K_min <= _NARROW * iv.K_min
        nodes = (iv.K_min,) if self.narrow else (iv.K_min, iv.K_max)
        corners = [dict(zip(self.lag_ranges, c, strict=True)) for c in
                   itertools.product(*self.lag_ranges.values())] or [{}]
        self.initial_points = tuple(self.point(K, lags) for K in nodes for lags in corners)

    def point(self, K: float, lags: dict[str, float] | None = None) -> Point:
        """The scenario of stiffness ``K`` (and lag time constants) for the problem's loop.

        Parameters
        ----------
        K : float
            Stiffness, N m/rad.
        lags : dict, optional
            Lag time constants by coordinate name (``"ta"``, ``"ts"``), s; default: the
            loop's nominal values.

        Returns
        -------
        tuple of float
            The loop's coordinates, ``(K, Mgl, J1, J2)`` first.
        """
        if self.loop.quartic:
            r = self.problem.robot
            return (float(K), r.Mgl, r.J1, r.J2)
        x = self.loop.coordinates(float(K))
        if lags:
            x.update({n: float(v) for n, v in lags.items()})
        return tuple(float(x[c]) for c in self.coordinates)

    def t(self, K: float) -> float:
        """Position of ``K`` in the interval, 0 at ``K_min`` and 1 at ``K_max``.

        Parameters
        ----------
        K : float
            Stiffness, N m/rad.

        Returns
        -------
        float
            ``(K - K_min) / (K_max - K_min)``.
        """
        iv = self.problem.interval
        return (K - iv.K_min) / (iv.K_max - iv.K_min)

    def _position(self, p: Point) -> tuple[float, ...]:
        """Normalised position of a node: K, then each lag interval, in [0, 1]."""
        out = [self.t(p[0]) if not self.narrow else 0.0]
        for name, (lo, hi) in self.lag_ranges.items():
            v = p[self.coordinates.index(name)]
            out.append((v - lo) / (hi - lo) if hi > lo else 0.0)
        return tuple(out)

    def add_point(self, points: tuple[Point, ...], ev: Evaluation) -> tuple[Point, ...] | None:
        """The next nodes after an evaluation, or None to stop.

        Parameters
        ----------
        points : tuple of tuple of float
            Current nodes.
        ev : Evaluation
            Evaluation of the last solve; ``ev.point`` is its worst point or None.

        Returns
        -------
        tuple of tuple of float or None
            The nodes, sorted.
        """
        if ev.point is None or (self.narrow and not self.lag_ranges):
            return None
        new = tuple(float(v) for v in ev.point)
        if any(all(abs(a - b) <= _NARROW * max(abs(b), 1e-300) for a, b in zip(new, p,
                                                                             strict=True))
               for p in points):
            return None
        pos = self._position(new)
        added = [p for p in points if p not in self.initial_points]
        near = [p for p in added if max(abs(a - b) for a, b in
                                        zip(self._position(p), pos, strict=True)) < self.merge]
        if near:
            out = [new if p == near[0] else p for p in points]
        elif len(points) < self.max_nodes:
            out = [*points, new]
        else:
            return None
        return tuple(sorted(out))

    def start_rate(self, ev: Evaluation) -> float:
        """Starting rate of the next solve: a little below the evaluation, 1/s.

        Parameters
        ----------
        ev : Evaluation
            The evaluation.

        Returns
        -------
        float
            ``rate - 5 % |rate| - 1e-9 w(K_min)``.
        """
        return ev.rate - 0.05 * abs(ev.rate) - 1e-9 * self.upper
