"""Readable and machine-readable summaries of a synthesis or an analysis.

Gains and rates are written with ``repr``, the shortest string that reads back to the same
float, so the numbers printed are exactly the numbers certified. Derived quantities (Mgl,
margins, gaps) are rounded for reading.

One record builder serves every problem: :func:`analysis_record` writes the keys every
analysis has, then the keys of its decay certificate (one writer per certificate type), then
those of each entry of :data:`SECTIONS` (the hook later parts such as design goals use), so that
``synth run`` and ``synth analyze`` never branch on the kind of problem.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from synth.analysis.analyze import Analysis
from synth.analysis.box_certificate import LOOP_BOX_METHOD, BoxCertificate, LoopBoxCertificate
from synth.analysis.certificate import IntervalCertificate
from synth.analysis.sampled_certificate import METHOD as SAMPLED_METHOD
from synth.analysis.sampled_certificate import SampledCertificate
from synth.problem.scope import scope_text
from synth.report import sampled_data
from synth.report.goals import goals_lines, goals_section_keys
from synth.synthesis.result import SynthesisResult

__all__ = [
    "SECTIONS",
    "RecordSection",
    "analysis_record",
    "format_record",
    "synthesis_record",
    "write_json",
]


@dataclass(frozen=True)
class RecordSection:
    """An optional part of a record: its keys and its lines of text.

    Parameters
    ----------
    keys : callable
        ``keys(analysis) -> dict``: keys to add to the record (an empty dict when the part does
        not apply to this analysis).
    lines : callable
        ``lines(record) -> list of str``: lines of the readable summary (empty when the part's
        keys are absent).
    """

    keys: Callable[[Analysis], dict[str, Any]]
    lines: Callable[[dict[str, Any]], list[str]]


def _interval_keys(cert: IntervalCertificate) -> dict[str, Any]:
    return {
        "refuted_decay_rate": cert.refuted_rate,
        "worst_case_K": cert.worst_case_K,
        "binding_condition": cert.binding,
        "certificate": {"method": cert.method, "arithmetic": "rational", "parameters": ["K"]},
    }


def _box_keys(cert: BoxCertificate) -> dict[str, Any]:
    box, iv = cert.box, cert.interval
    return {
        "certified": cert.certified,
        "uncertainty": {n: list(box.range(n)) for n in box.uncertain},
        "parameter_box": {n: list(v) for n, v in box.coordinate_ranges(iv).items()},
        "sampled_decay_rate": cert.sampled_decay_rate,
        "sampling_gap": cert.sampling_gap,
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


def _loop_box_keys(cert: LoopBoxCertificate) -> dict[str, Any]:
    rec: dict[str, Any] = {
        "certified": cert.certified,
        "parameter_box": {"K": [cert.interval.K_min, cert.interval.K_max],
                          **{n: [lo, hi] for n, lo, hi in cert.parameters}},
        "sampled_decay_rate": cert.sampled_decay_rate,
        "sampling_gap": cert.sampling_gap,
        "certificate": {
            "method": cert.method,
            "arithmetic": "exact integer",
            "parameters": list(cert.coordinates),
            "boxes": cert.boxes,
            "wall_time_s": cert.wall_time,
        },
    }
    if cert.uncertainty is not None:
        box = cert.uncertainty
        rec["uncertainty"] = {n: list(box.range(n)) for n in box.uncertain}
    return rec


_CERTIFICATE_KEYS: dict[type, Callable[[Any], dict[str, Any]]] = {
    IntervalCertificate: _interval_keys,
    BoxCertificate: _box_keys,
    LoopBoxCertificate: _loop_box_keys,
    SampledCertificate: sampled_data.certificate_keys,
}


def _interval_lines(rec: dict[str, Any]) -> list[str]:
    return [
        f"    exact test refutes {rec['refuted_decay_rate']!r} 1/s (some K has a root at or right"
        f" of -{rec['refuted_decay_rate']:.10g}); binding condition"
        f" {rec['binding_condition']}",
        f"  worst-case K: {rec['worst_case_K']!r} N m/rad",
    ]


def _box_lines(rec: dict[str, Any]) -> list[str]:
    c = rec["certificate"]
    unc = ", ".join(f"{n} in [{lo:.6g}, {hi:.6g}]" for n, (lo, hi) in rec["uncertainty"].items())
    mgl = rec["parameter_box"]["Mgl"]
    out = [
        f"  uncertain parameters: {unc}; Mgl in [{mgl[0]:.6g}, {mgl[1]:.6g}] N m/rad",
        f"  sampled worst-case decay rate: {rec['sampled_decay_rate']!r} 1/s"
        f" (an upper bound; sampled - certified = {rec['sampling_gap']:.3g} 1/s)",
    ]
    if not rec["certified"]:
        out.append(f"  box certificate failed: {c['reason']}")
    return out


def _loop_box_lines(rec: dict[str, Any]) -> list[str]:
    box = ", ".join(f"{n} in [{lo:.6g}, {hi:.6g}]" for n, (lo, hi) in rec["parameter_box"].items())
    out = [f"  holds over the box {box} (K in N m/rad, Mgl in N m/rad, J1 and J2 in kg m^2, "
           "ta and ts in s)",
           f"  sampled worst-case decay rate: {rec['sampled_decay_rate']!r} 1/s"
           f" (an upper bound; sampled - certified = {rec['sampling_gap']:.3g} 1/s)"]
    if not rec["certified"]:
        out.append("  box certificate failed: no decay rate could be proven")
    return out


_CERTIFICATE_LINES: dict[str, Callable[[dict[str, Any]], list[str]]] = {
    LOOP_BOX_METHOD: _loop_box_lines,
    "exact-interval-lienard-chipart": _interval_lines,
    "exact-interval-sturm": _interval_lines,
    "sos-box-lienard-chipart": _box_lines,
    SAMPLED_METHOD: sampled_data.certificate_lines,
}

SECTIONS: list[RecordSection] = [
    RecordSection(goals_section_keys, goals_lines),
    RecordSection(sampled_data.sampled_data_keys, sampled_data.sampled_data_lines),
]
"""Optional record parts, in order (later issues register theirs here)."""


def analysis_record(analysis: Analysis, *, mode: str = "analyze",
                    sections: bool = True, continuous_design: Any = None) -> dict[str, Any]:
    """Machine-readable record of an analysis.

    Parameters
    ----------
    analysis : Analysis
        The analysis (from :func:`synth.analyze`).
    mode : str, optional
        ``"analyze"`` (default) or ``"synthesize"``.
    sections : bool, optional
        Add the keys of :data:`SECTIONS` (default). ``False`` gives only the keys of the decay
        certificate.
    continuous_design : ContinuousDesign, optional
        For a sampled-data problem, the continuous design's comparison
        (:func:`synth.synthesis.sampled.continuous_design`) to add to the ``sampled_data`` keys.

    Returns
    -------
    dict
        JSON-serialisable; floats at full precision.
    """
    p, r, iv, g, zd = (analysis.problem, analysis.problem.robot, analysis.problem.interval,
                       analysis.gains, analysis.zero_dynamics)
    rec: dict[str, Any] = {
        "problem": p.name,
        "mode": mode,
        "tables": list(p.tables),
        "robot": {"M": r.M, "g": r.g, "l": r.l, "J1": r.J1, "J2": r.J2, "Mgl": r.Mgl},
        "stiffness": {"K_min": iv.K_min, "K_max": iv.K_max},
        "loop_order": p.loop.order,
        "loop": p.loop.model.name,
        "holds_over": scope_text(p),
        "gains": {"f1": g.f1, "f2": g.f2, "k": g.k},
        "certified_decay_rate": analysis.certified_decay_rate,
        "robustly_stable": analysis.robustly_stable,
        "upper_bound": analysis.upper_bound,
        "gap": analysis.gap,
        "relative_gap": analysis.relative_gap,
    }
    rec.update(_CERTIFICATE_KEYS[type(analysis.certificate)](analysis.certificate))
    rec["zero_dynamics"] = None if zd is None else {
        "eq20_f1_bound": zd.f1_bound,
        "eq20_f1_margin": zd.f1_margin,
        "eq20_f2_positive": zd.f2_positive,
        "eq20_holds": zd.eq20,
        "eq30_K_boundary": zd.K_boundary,
        "eq30_K_margin": zd.K_margin,
        "eq30_holds": zd.eq30,
    }
    for section in SECTIONS if sections else ():
        rec.update(section.keys(analysis))
    if "sampled_data" in rec and continuous_design is not None:
        rec["sampled_data"].update(sampled_data.continuous_design_keys(continuous_design))
    rec["wall_time_s"] = analysis.wall_time
    return rec


def synthesis_record(result: SynthesisResult) -> dict[str, Any]:
    """Machine-readable record of a synthesis result.

    Parameters
    ----------
    result : SynthesisResult
        The result.

    Returns
    -------
    dict
        :func:`analysis_record` of ``result.analysis`` plus the method and solver statistics.
    """
    rec = analysis_record(result.analysis, mode="synthesize")
    if "sampled_data" in rec:
        rec["sampled_data"].update(sampled_data.continuous_design_keys(result.continuous_design))
    st = result.stats
    rec["method"] = result.method
    rec["solver"] = {
        "status": st.status.value,
        "source": result.source,
        "return_status": st.return_status,
        "converged": result.converged,
        "solver_decay_rate": result.solver_decay_rate,
        "solves": st.solves,
        "iterations": st.iterations,
        "points": [list(p) for p in result.points],
        "nodes_K": [p[0] for p in result.points],
    }
    if not math.isnan(result.sampled_decay_rate):
        rec["sampled_decay_rate"] = result.sampled_decay_rate
        if rec.get("certified", True):
            rec["sampling_gap"] = result.sampled_decay_rate - result.certified_decay_rate
    rec["wall_time_s"] = st.wall_time
    return rec


def _bound_line(rec: dict[str, Any]) -> str:
    if rec.get("upper_bound") is None:
        return "  upper bound: no proven bound for this loop (no gap is given)"
    if "sampled_data" in rec:
        return ("  upper bound: none proven for the sampled loop (the continuous loop's foot-mode"
                f" bound w(K_min) = {rec['upper_bound']:.10g} 1/s, for comparison only)")
    lags = {"actuator", "sensor"} & set(rec.get("tables", ()))
    what = "1/(n ta) of the actuator lag" if lags else "foot mode w at K_min"
    return (f"  upper bound ({what}): {rec['upper_bound']:.10g} 1/s;"
            f" gap {rec['gap']:.6g} 1/s ({100 * rec['relative_gap']:.4g} %)")


def _zero_dynamics_lines(zd: dict[str, Any] | None) -> list[str]:
    if zd is None:
        return ["  Eq. 20/30: the paper's zero dynamics (Eq. 19) are not this loop's (the sensor"
                " low-pass changes them); the certificate above covers stability"]
    return [
        f"  Eq. 20: f1 > {zd['eq20_f1_bound']:.10g} and f2 > 0: {_yes(zd['eq20_holds'])}"
        f" (f1 margin {zd['eq20_f1_margin']:.6g} N m/rad)",
        f"  Eq. 30: zero dynamics unstable below K = {zd['eq30_K_boundary']:.10g} N m/rad:"
        f" {_yes(zd['eq30_holds'])} (K_min margin {zd['eq30_K_margin']:.6g} N m/rad)",
    ]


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
    g, s, zd, c = rec["gains"], rec["stiffness"], rec["zero_dynamics"], rec["certificate"]
    tables = f" [{'], ['.join(rec['tables'])}]" if rec["tables"] else ""
    if rec.get("certified", True):
        rate = f"{rec['certified_decay_rate']!r} 1/s" + (
            "" if rec["robustly_stable"] else "  (NOT robustly stable)")
    else:
        rate = "NOT CERTIFIED"
    lines = [
        f"synth {rec['mode']}: {rec['problem']}{tables}",
        f"  stiffness K in [{s['K_min']!r}, {s['K_max']!r}] N m/rad"
        f" (Mgl = {rec['robot']['Mgl']:.10g} N m/rad)",
        "  gains (full precision, exactly as certified):",
        f"    f1 = {g['f1']!r}  N m/rad",
        f"    f2 = {g['f2']!r}  N m s/rad",
        f"    k  = {g['k']!r}  rad/(N m s^2)",
        f"  certified robust decay rate: {rate}",
        *([f"    over {rec['holds_over']} (loop {rec['loop']}, order {rec['loop_order']})"]
          if rec.get("loop_order", 4) != 4 or rec.get("holds_over", "").count(",") else []),
        *_CERTIFICATE_LINES.get(c["method"], lambda _r: [])(rec),
        _bound_line(rec),
        *_zero_dynamics_lines(zd),
        f"  certificate: {c['method']} over ({', '.join(c['parameters'])}), {c['arithmetic']}"
        " arithmetic, no sampling",
    ]
    for section in SECTIONS:
        lines += section.lines(rec)
    if "solver" in rec:
        sv = rec["solver"]
        lines.append(
            f"  solver: {sv['status']} ({sv['return_status']}), {sv['solves']} solves,"
            f" {sv['iterations']} iterations, {len(sv['points'])} scenario points;"
            f" method {rec['method']}"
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
        Output file; its folder is created if missing.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rec, indent=2, allow_nan=True) + "\n", encoding="utf-8")
