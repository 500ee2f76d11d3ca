"""The design-goal certificates in the records and the text of ``synth run`` and ``analyze``.

:func:`goals_record` (stable JSON keys of a :class:`~synth.analysis.goals.GoalAnalysis`),
:func:`goals_section_keys` (those of an analysis, registered in
:data:`synth.report.summary.SECTIONS`) and :func:`goals_lines` (the readable lines).
"""

from __future__ import annotations

import math
from typing import Any

from synth.analysis.goals import GoalAnalysis

__all__ = ["goals_lines", "goals_record", "goals_section_keys"]


def _finite(x: float | None) -> float | None:
    return x if x is None or math.isfinite(x) else None


def goals_record(analysis: GoalAnalysis | None) -> dict[str, Any]:
    """The stable JSON keys of the goal certificates.

    Parameters
    ----------
    analysis : GoalAnalysis or None
        The analysis (None: no goal certificates, e.g. an ``[uncertainty]`` problem).

    Returns
    -------
    dict
        ``certified_decay_rate`` (with a ``gain_tolerance``: over the gain box),
        ``certified_min_damping``, ``certified_max_frequency``,
        ``fragility``, ``goals``, ``gain_tolerance``, ``holds_over`` (every set the numbers
        hold over, in words), ``region_parameter_box`` (the uncertain loop coordinates with
        their ranges: Mgl, J1, J2, ta, ts) and, with objective "tolerance",
        ``certified_gain_tolerance``; empty for None.
    """
    if analysis is None:
        return {}
    rec: dict[str, Any] = {}
    if analysis.tolerance > 0 and analysis.certified_gain_tolerance is None:
        rec["certified_decay_rate"] = _finite(analysis.decay.value)
    rec |= {
        "certified_min_damping": analysis.damping.value,
        "certified_max_frequency": analysis.frequency.value,
        "gain_tolerance": analysis.tolerance,
        "fragility": [{"tolerance": c.tolerance, "certified_decay_rate": _finite(c.value)}
                      for c in analysis.fragility],
        "goals": {g.name: {"required": g.required, "certified": _finite(g.certified),
                           "holds": g.holds, "method": g.method}
                  for g in analysis.goals if g.name != "robust_stability"},
        "goal_certificates": {
            c.quantity: {"method": c.method, "certified": _finite(c.value),
                         "sampled_worst": c.sampled, "boxes": c.boxes}
            for c in (analysis.decay, analysis.damping, analysis.frequency)
        },
        "goals_hold": analysis.holds,
        "holds_over": analysis.scope,
        "region_parameter_box": {n: [lo, hi] for n, lo, hi in analysis.parameters},
    }
    if analysis.certified_gain_tolerance is not None:
        rec["certified_gain_tolerance"] = analysis.certified_gain_tolerance
    return rec


def goals_section_keys(analysis: Any) -> dict[str, Any]:
    """The goal keys of an :class:`~synth.analysis.analyze.Analysis` (its ``regions`` field).

    Parameters
    ----------
    analysis : Analysis
        The analysis.

    Returns
    -------
    dict
        :func:`goals_record` of ``analysis.regions`` (empty when None).
    """
    rec = goals_record(getattr(analysis, "regions", None))
    box_certificate = getattr(analysis.certificate, "tolerance", 0.0) > 0.0
    if "certified_decay_rate" in rec and not box_certificate:
        # (a sampled certificate over the gain box is no certificate of the nominal gains)
        rec["nominal_certified_decay_rate"] = analysis.certificate.decay_rate
    return rec


def goals_lines(rec: dict[str, Any]) -> list[str]:
    """Readable lines for the keys of :func:`goals_record`.

    Parameters
    ----------
    rec : dict
        A record holding those keys.

    Returns
    -------
    list of str
        Lines (empty if the record has no goal keys).
    """
    if "certified_min_damping" not in rec:
        return []
    t = rec.get("gain_tolerance", 0.0)
    scope = rec.get("holds_over", "") if rec.get("region_parameter_box") else ""
    over = f" (over {scope})" if scope else (f" (over gains +-{100 * t:g} %)" if t else "")
    z, w = rec["certified_min_damping"], rec["certified_max_frequency"]
    lines = []
    if t and "nominal_certified_decay_rate" in rec:
        where = scope or f"gains +-{100 * t:g} %"
        nominal = ("the refuted rate and worst-case K are those of the nominal gains, "
                   if "refuted_decay_rate" in rec else "the nominal gains are ")
        lines.append(
            f"  the certified robust decay rate above holds over {where} "
            f"({rec['goal_certificates']['decay_rate']['method']}); {nominal}"
            f"certified at {rec['nominal_certified_decay_rate']!r} 1/s")
    if z is None:  # a positive certified rate is robust stability: the two lines must agree
        stable = rec.get("robustly_stable") and rec.get("certified_decay_rate", 0.0) > 0.0
        z_text = ("not certified (the roots are too close to the imaginary axis for the "
                  "damping certificate)" if stable and not t else "none (not robustly stable)")
    else:
        z_text = f"{z!r} (certified)"
    lines += [
        f"  worst damping ratio{over}: {z_text}",
        f"  largest |s|{over}: " + ("none" if w is None else f"{w!r} rad/s (certified)"),
    ]
    if rec.get("fragility"):
        frag = ", ".join(
            f"+-{100 * f['tolerance']:g} %: {f['certified_decay_rate']!r}"
            for f in rec["fragility"])
        extra = rec.get("region_parameter_box")
        also = ("; each also over " + ", ".join(f"{n} in [{lo:.6g}, {hi:.6g}]"
                                                for n, (lo, hi) in extra.items())) if extra else ""
        lines.append(f"  fragility (certified decay under gain error, 1/s{also}): {frag}")
    if "certified_gain_tolerance" in rec:
        lines.append(f"  certified gain tolerance: {rec['certified_gain_tolerance']!r}")
    for name, g in rec.get("goals", {}).items():
        verdict = "holds" if g["holds"] else "FAILS"
        lines.append(f"  goal {name}: {verdict} (certified {g['certified']!r}, required "
                     f"{g['required']!r}; {g['method']})")
    return lines
