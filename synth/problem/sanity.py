"""Likely unit slips in a valid problem: values inside the supported ranges that are far from any
robot's, such as a period typed in ms as s or g in cm/s^2.

The command line prints each as a warning on stderr before any expensive work (``--quiet``
silences them); the problem itself is accepted. Thresholds are listed in docs/input.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from synth.problem.problem import Problem

__all__ = ["G_RANGE", "K_MGL_RATIO", "NEAR_MGL", "SLOW_PERIOD", "unit_warnings"]

G_RANGE = (0.1, 30.0)
"""Surface gravities of the bodies a robot stands on lie in this range, m/s^2 (Ceres 0.28,
Pluto 0.62, Moon 1.62, Earth 9.81, Jupiter 24.8)."""

K_MGL_RATIO = 1000.0
"""A K_min this many times Mgl is a nearly rigid sole: more likely N m/rad typed for another
unit, or a robot far lighter than meant."""

NEAR_MGL = 1e-6
"""A K_min less than this (relative) above Mgl leaves a bound w(K_min) lost in rounding."""

SLOW_PERIOD = 0.1
"""A control period at or above this, s, is slower than any balance controller (10 Hz)."""


def unit_warnings(problem: Problem) -> tuple[str, ...]:
    """Likely unit slips of a problem, one line each.

    Parameters
    ----------
    problem : Problem
        A validated problem.

    Returns
    -------
    tuple of str
        The warnings; empty for the shipped problems.
    """
    out = []
    box = problem.uncertainty
    g_lo, g_hi = box.g if box is not None else (problem.robot.g, problem.robot.g)
    for g in dict.fromkeys((g_lo, g_hi)):
        if not G_RANGE[0] <= g <= G_RANGE[1]:
            out.append(
                f"g = {g!r} m/s^2 is far from the surface gravity of any planet or moon "
                "(Moon 1.62, Mars 3.71, Earth 9.81, Jupiter 24.8 m/s^2); g is in m/s^2 "
                f"({g / 100:g} if this is cm/s^2)."
            )
    Mgl = box.Mgl[1] if box is not None else problem.robot.Mgl
    K_min = problem.interval.K_min
    if K_min >= K_MGL_RATIO * Mgl:
        out.append(
            f"K_min = {K_min!r} N m/rad is {K_min / Mgl:.3g} times Mgl = {Mgl:.6g} N m/rad: a "
            "nearly rigid sole. Check the units (K in N m/rad, M in kg, l in m)."
        )
    if K_min < (1.0 + NEAR_MGL) * Mgl:
        out.append(
            f"K_min = {K_min!r} N m/rad is only {K_min / Mgl - 1.0:.2g} above Mgl = {Mgl!r} "
            f"N m/rad (relative): no gains beat w(K_min) = {problem.decay_bound:.3g} 1/s, and "
            "a rate that small is lost in rounding. Check K_min and the robot."
        )
    imp = problem.implementation
    if imp is not None and imp.period >= SLOW_PERIOD:
        out.append(
            f"[implementation] period = {imp.period!r} s ({1 / imp.period:.3g} Hz) is slower "
            f"than any balance controller; periods are in seconds: did you mean "
            f"{imp.period:g} ms (period = {imp.period * 1e-3:g})?"
        )
    foot = problem.foot
    if foot is not None:
        for name in ("heel", "toe"):
            v = getattr(foot, name)
            if v > 1.0:
                out.append(
                    f"[foot] {name} = {v!r} m: a sole edge more than 1 m from the ankle. "
                    f"Distances are in metres (did you mean {v / 100:g} m?)."
                )
    return tuple(out)
