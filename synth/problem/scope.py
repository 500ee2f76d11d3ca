"""Over what a certified number holds: one line that names every set the proof covers."""

from __future__ import annotations

from typing import Any

__all__ = ["scope_text"]


def scope_text(problem: Any, *, gain_tolerance: float | None = None) -> str:
    """The sets a certificate of ``problem`` covers, for messages and reports.

    Parameters
    ----------
    problem : Problem
        The problem.
    gain_tolerance : float, optional
        Relative gain error of the gain box the number holds over (None or 0: the gains alone).

    Returns
    -------
    str
        For example ``"K in [1000, 10000] N m/rad, gains +-1 %, T = 5 ms, delay = 5 ms, zoh"``.
    """
    iv = problem.interval
    parts = [f"K = {iv.K_min:.6g} N m/rad" if iv.nominal
             else f"K in [{iv.K_min:.6g}, {iv.K_max:.6g}] N m/rad"]
    if gain_tolerance:
        parts.append(f"gains +-{100 * gain_tolerance:g} %")
    box = problem.uncertainty
    if box is not None:
        parts += [f"{n} in [{box.range(n)[0]:.6g}, {box.range(n)[1]:.6g}]" for n in box.uncertain]
    for lag in (problem.actuator, problem.sensor):
        if lag is not None:
            parts.append(lag.describe())
    if problem.implementation is not None:
        parts.append(problem.implementation.describe())
    return ", ".join(parts)
