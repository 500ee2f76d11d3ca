"""Readable and machine-readable summaries of a synthesis or a certification.

Gains and rates are written with ``repr``, the shortest string that reads back to the same
float, so the numbers printed are exactly the numbers certified.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from synth.analysis.certificate import IntervalCertificate
from synth.analysis.conditions import ZeroDynamicsCheck
from synth.problem import Problem

if TYPE_CHECKING:
    from synth.box_synthesis import BoxSynthesisResult
    from synth.formulations.convex_certificate import BoxCertificate
    from synth.synthesis import SynthesisResult

__all__ = [
    "analysis_record",
    "box_analysis_record",
    "box_synthesis_record",
    "format_record",
    "synthesis_record",
    "write_json",
]


def _base(problem: Problem, cert: IntervalCertificate, zd: ZeroDynamicsCheck) -> dict[str, Any]:
    r, iv = problem.robot, problem.interval
    return {
        "problem": problem.name,
        "robot": {"M": r.M, "g": r.g, "l": r.l, "J1": r.J1, "J2": r.J2, "Mgl": r.Mgl},
        "stiffness": {"K_min": iv.K_min, "K_max": iv.K_max},
        "gains": {"f1": cert.gains.f1, "f2": cert.gains.f2, "k": cert.gains.k},
        "certified_decay_rate": cert.decay_rate,
        "refuted_decay_rate": cert.refuted_rate,
        "robustly_stable": cert.robustly_stable,
        "worst_case_K": cert.worst_case_K,
        "binding_condition": cert.binding,
        "upper_bound": cert.upper_bound,
        "gap": cert.gap,
        "relative_gap": cert.relative_gap,
        "certificate": {
            "method": "exact-interval-lienard-chipart",
            "arithmetic": "rational",
            "parameters": ["K"],
        },
        "zero_dynamics": {
            "eq20_f1_bound": zd.f1_bound,
            "eq20_f1_margin": zd.f1_margin,
            "eq20_f2_positive": zd.f2_positive,
            "eq20_holds": zd.eq20,
            "eq30_K_boundary": zd.K_boundary,
            "eq30_K_margin": zd.K_margin,
            "eq30_holds": zd.eq30,
        },
    }


def synthesis_record(result: SynthesisResult) -> dict[str, Any]:
    """Machine-readable record of a synthesis result.

    Parameters
    ----------
    result : SynthesisResult
        The result.

    Returns
    -------
    dict
        JSON-serialisable; floats at full precision.
    """
    rec = _base(result.problem, result.certificate, result.zero_dynamics)
    rec["mode"] = "synthesize"
    rec["solver"] = {
        "status": result.status.value,
        "source": result.source,
        "return_status": result.return_status,
        "converged": result.converged,
        "solver_decay_rate": result.solver_decay_rate,
        "solves": result.solves,
        "iterations": result.iterations,
        "nodes_K": list(result.nodes),
    }
    rec["wall_time_s"] = result.wall_time
    return rec


def analysis_record(
    problem: Problem, cert: IntervalCertificate, zd: ZeroDynamicsCheck, wall_time: float
) -> dict[str, Any]:
    """Machine-readable record of the certification of given gains.

    Parameters
    ----------
    problem : Problem
        The problem the gains were certified on.
    cert : IntervalCertificate
        The exact certificate.
    zd : ZeroDynamicsCheck
        Eq. 20 and Eq. 30 for the gains.
    wall_time : float
        Time taken, s.

    Returns
    -------
    dict
        JSON-serialisable; floats at full precision.
    """
    rec = _base(problem, cert, zd)
    rec["mode"] = "analyze"
    rec["wall_time_s"] = wall_time
    return rec


def _yes(flag: bool) -> str:
    return "holds" if flag else "VIOLATED"


def format_record(rec: dict[str, Any]) -> str:
    """Readable multi-line summary of a record from :func:`synthesis_record` or
    :func:`analysis_record`.

    Parameters
    ----------
    rec : dict
        The record.

    Returns
    -------
    str
        The summary, without a trailing newline.
    """
    if rec.get("box"):
        return _format_box(rec)
    g, s, zd = rec["gains"], rec["stiffness"], rec["zero_dynamics"]
    stable = rec["robustly_stable"]
    lines = [
        f"synth {rec['mode']}: {rec['problem']}",
        f"  stiffness K in [{s['K_min']!r}, {s['K_max']!r}] N m/rad"
        f" (Mgl = {rec['robot']['Mgl']!r} N m/rad)",
        "  gains (full precision, exactly as certified):",
        f"    f1 = {g['f1']!r}  N m/rad",
        f"    f2 = {g['f2']!r}  N m s/rad",
        f"    k  = {g['k']!r}  rad/(N m s^2)",
        f"  certified robust decay rate: {rec['certified_decay_rate']!r} 1/s"
        + ("" if stable else "  (NOT robustly stable)"),
        f"    exact test refutes {rec['refuted_decay_rate']!r} 1/s;"
        f" binding condition {rec['binding_condition']}",
        f"  worst-case K: {rec['worst_case_K']!r} N m/rad",
        f"  upper bound w(K_min): {rec['upper_bound']!r} 1/s;"
        f" gap {rec['gap']:.6g} 1/s ({100 * rec['relative_gap']:.4g} %)",
        f"  Eq. 20: f1 > {zd['eq20_f1_bound']:.10g} and f2 > 0: {_yes(zd['eq20_holds'])}"
        f" (f1 margin {zd['eq20_f1_margin']:.6g} N m/rad)",
        f"  Eq. 30: zero dynamics unstable below K = {zd['eq30_K_boundary']:.10g} N m/rad:"
        f" {_yes(zd['eq30_holds'])} (K_min margin {zd['eq30_K_margin']:.6g} N m/rad)",
        f"  certificate: {rec['certificate']['method']} ({rec['certificate']['arithmetic']}"
        " arithmetic, no sampling)",
    ]
    if "solver" in rec:
        sv = rec["solver"]
        lines.append(
            f"  solver: {sv['status']} ({sv['return_status']}), {sv['solves']} IPOPT solves,"
            f" {sv['iterations']} iterations, {len(sv['nodes_K'])} stiffness nodes"
        )
        if sv["source"] == "closed-form":
            lines.append(
                "  gains from the declustered closed form: it certifies higher than the NLP's"
                " quadruple root, which rounding to floats degrades"
            )
    lines.append(f"  time: {1e3 * rec['wall_time_s']:.1f} ms")
    return "\n".join(lines)


def _box_base(problem: Problem, cert: BoxCertificate) -> dict[str, Any]:
    box, iv, g = cert.box, cert.interval, cert.gains
    r = problem.robot
    return {
        "problem": problem.name,
        "box": True,
        "robot": {"M": r.M, "g": r.g, "l": r.l, "J1": r.J1, "J2": r.J2, "Mgl": r.Mgl,
                  "nominal": "box centre"},
        "uncertainty": {n: list(box.range(n)) for n in box.uncertain},
        "parameter_box": {n: list(v) for n, v in box.coordinate_ranges(iv).items()},
        "stiffness": {"K_min": iv.K_min, "K_max": iv.K_max},
        "gains": {"f1": g.f1, "f2": g.f2, "k": g.k},
        "certified": cert.certified,
        "certified_decay_rate": cert.decay_rate,
        "robustly_stable": cert.robustly_stable,
        "sampled_decay_rate": cert.sampled_decay_rate,
        "gap": cert.gap,
        "upper_bound": cert.upper_bound,
        "certificate": {
            "method": cert.method,
            "arithmetic": "rational re-check",
            "parameters": list(cert.coordinates),
            "sos_order": cert.order,
            "margin": cert.margin,
            "residual_l1": cert.residual,
            "solves": cert.solves,
            "reason": cert.reason,
            "wall_time_s": cert.wall_time,
        },
    }


def box_analysis_record(problem: Problem, cert: BoxCertificate, wall_time: float) -> dict[str, Any]:
    """Machine-readable record of the convex certification of given gains over a box.

    Parameters
    ----------
    problem : Problem
        The problem (with ``uncertainty``).
    cert : BoxCertificate
        The convex certificate.
    wall_time : float
        Time taken, s.

    Returns
    -------
    dict
        JSON-serialisable; ``sampled_decay_rate`` is the vertices-and-centre value here.
    """
    rec = _box_base(problem, cert)
    rec["mode"] = "analyze"
    rec["wall_time_s"] = wall_time
    return rec


def box_synthesis_record(result: BoxSynthesisResult) -> dict[str, Any]:
    """Machine-readable record of a box synthesis: sampled worst case and certified bound.

    Parameters
    ----------
    result : BoxSynthesisResult
        The result.

    Returns
    -------
    dict
        JSON-serialisable; floats at full precision.
    """
    rec = _box_base(result.problem, result.certificate)
    rec["mode"] = "synthesize"
    rec["sampled_decay_rate"] = result.sampled_decay_rate
    rec["gap"] = result.gap
    rec["worst_point"] = dict(zip(("K", "Mgl", "J1", "J2"), result.worst_point, strict=True))
    rec["solver"] = {
        "status": result.status.value,
        "return_status": result.return_status,
        "converged": result.converged,
        "solver_decay_rate": result.solver_decay_rate,
        "solves": result.solves,
        "scenarios": [list(p) for p in result.scenarios],
    }
    rec["wall_time_s"] = result.wall_time
    return rec


def _format_box(rec: dict[str, Any]) -> str:
    g, s, c = rec["gains"], rec["stiffness"], rec["certificate"]
    unc = ", ".join(f"{n} in [{lo!r}, {hi!r}]" for n, (lo, hi) in rec["uncertainty"].items())
    mgl = rec["parameter_box"]["Mgl"]
    if rec["certified"]:
        cert_line = f"{rec['certified_decay_rate']!r} 1/s" + (
            "" if rec["robustly_stable"] else "  (NOT robustly stable)")
    else:
        cert_line = f"NOT CERTIFIED ({c['reason']})"
    lines = [
        f"synth {rec['mode']}: {rec['problem']} (uncertain parameters)",
        f"  stiffness K in [{s['K_min']!r}, {s['K_max']!r}] N m/rad; {unc}",
        f"  Mgl in [{mgl[0]!r}, {mgl[1]!r}] N m/rad",
        "  gains (full precision, exactly as certified):",
        f"    f1 = {g['f1']!r}  N m/rad",
        f"    f2 = {g['f2']!r}  N m s/rad",
        f"    k  = {g['k']!r}  rad/(N m s^2)",
        f"  certified decay rate over the box:  {cert_line}",
        f"  sampled worst-case decay rate:      {rec['sampled_decay_rate']!r} 1/s",
        f"  gap (sampled - certified):          {rec['gap']:.6g} 1/s",
        f"  upper bound min w over the box:     {rec['upper_bound']!r} 1/s",
    ]
    if "worst_point" in rec:
        wp = rec["worst_point"]
        lines.append(f"  sampled worst point: K = {wp['K']!r}, Mgl = {wp['Mgl']!r},"
                     f" J1 = {wp['J1']!r}, J2 = {wp['J2']!r}")
    lines.append(f"  certificate: {c['method']} over ({', '.join(c['parameters'])}),"
                 f" SOS order {c['sos_order']}, {c['solves']} conic solves ({c['arithmetic']})")
    if "solver" in rec:
        sv = rec["solver"]
        lines.append(f"  solver: {sv['status']} ({sv['return_status']}), {sv['solves']} IPOPT"
                     f" solves, {len(sv['scenarios'])} scenario points")
    lines.append(f"  time: {1e3 * rec['wall_time_s']:.1f} ms")
    return "\n".join(lines)


def write_json(rec: dict[str, Any], path: str | Path) -> None:
    """Write a record as JSON (floats at full precision).

    Parameters
    ----------
    rec : dict
        The record.
    path : str or pathlib.Path
        Output file; its folder must exist.
    """
    Path(path).write_text(json.dumps(rec, indent=2, allow_nan=True) + "\n", encoding="utf-8")
