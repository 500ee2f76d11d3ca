"""The stiffness-node policy every method shares over one robot's K interval.

A method's NLP holds stiffness nodes, starting at ``K_min`` and ``K_max``; the evaluation of
each solution names the worst K, which joins the nodes (:mod:`synth.synthesis.exchange`).
"""

from __future__ import annotations

from synth.problem import Problem
from synth.synthesis.exchange import Evaluation, Point

__all__ = ["StiffnessNodes"]

_NODE_MERGE = 0.02
_NARROW = 1e-13
_MAX_NODES = 10


class StiffnessNodes:
    """The stiffness-node policy of every method over one robot's K interval.

    Nodes start at ``K_min`` and ``K_max`` (one node for an interval narrower than 1e-13
    relative: two nodes one ulp apart would make the NLP singular, and the certificate still
    covers the whole interval). A worst K the evaluation names joins the nodes, or replaces an
    interior node within ``merge`` of it (in ``t = (K - K_min)/(K_max - K_min)``), up to
    ``max_nodes``; one that repeats a node stops the loop. Methods subclass it and add their
    ``solve`` and ``evaluate``.

    Parameters
    ----------
    problem : Problem
        The problem (its robot, interval and solver options are used).
    merge : float, optional
        Distance in t within which a new node replaces an interior one (default 0.02).
    max_nodes : int, optional
        Most nodes (default 10).
    """

    def __init__(self, problem: Problem, *, merge: float = _NODE_MERGE,
                 max_nodes: int = _MAX_NODES) -> None:
        self.problem, self.merge, self.max_nodes = problem, merge, max_nodes
        iv = problem.interval
        self.upper = problem.robot.foot_mode(iv.K_min)
        self.narrow = iv.K_max - iv.K_min <= _NARROW * iv.K_min
        nodes = (iv.K_min,) if self.narrow else (iv.K_min, iv.K_max)
        self.initial_points = tuple(self.point(K) for K in nodes)

    def point(self, K: float) -> Point:
        """The scenario of stiffness ``K`` for the problem's robot.

        Parameters
        ----------
        K : float
            Stiffness, N m/rad.

        Returns
        -------
        tuple of float
            ``(K, Mgl, J1, J2)``.
        """
        r = self.problem.robot
        return (float(K), r.Mgl, r.J1, r.J2)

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

    def add_point(self, points: tuple[Point, ...], ev: Evaluation) -> tuple[Point, ...] | None:
        """The next nodes after an evaluation, or None to stop.

        Parameters
        ----------
        points : tuple of tuple of float
            Current nodes.
        ev : Evaluation
            Evaluation of the last solve; ``ev.point`` is its worst K or None.

        Returns
        -------
        tuple of tuple of float or None
            The nodes, sorted by K.
        """
        if ev.point is None or self.narrow or any(
                abs(ev.point[0] - p[0]) <= _NARROW * p[0] for p in points):
            return None
        t_new = self.t(ev.point[0])
        interior = [p for p in points if 0.0 < self.t(p[0]) < 1.0]
        near = [p for p in interior if abs(self.t(p[0]) - t_new) < self.merge]
        if near:
            out = [ev.point if p == near[0] else p for p in points]
        elif len(points) < self.max_nodes:
            out = [*points, ev.point]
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
