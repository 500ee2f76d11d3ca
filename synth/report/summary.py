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
    from synth.synthesis import SynthesisResult

__all__ = ["analysis_record", "format_record", "synthesis_record", "write_json"]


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
