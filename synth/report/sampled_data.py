"""Sampled-data implementation in the records and the report.

- :func:`sampled_data_keys` / :func:`sampled_data_lines`: the ``sampled_data`` part of the
  records of ``synth run`` and ``synth analyze`` (registered in
  :data:`synth.report.summary.SECTIONS`);
- :func:`certificate_keys` / :func:`certificate_lines`: the keys and lines of the decay
  certificate itself when it is the sampled-data one;
- :func:`sampled_data_section`, the report section ``id="sampled-data"``: the certified decay
  rate against the control period for the continuous design and the sampled-data designs
  (the data: :func:`synth.synthesis.sampled.period_sweep`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from synth.analysis.analyze import Analysis
from synth.analysis.sampled_certificate import METHOD, SampledCertificate

__all__ = [
    "SECTION_ID",
    "certificate_keys",
    "certificate_lines",
    "continuous_design_keys",
    "sampled_data_keys",
    "sampled_data_lines",
    "sampled_data_section",
]

SECTION_ID = "sampled-data"
"""Id of the report section."""


def certificate_keys(cert: SampledCertificate) -> dict[str, Any]:
    """Record keys of a sampled-data decay certificate (the record's ``certificate`` part).

    Parameters
    ----------
    cert : SampledCertificate
        The certificate.

    Returns
    -------
    dict
        ``refuted_decay_rate``, ``worst_case_K``, ``spectral_radius_bound``, ``certificate``
        (with the coordinates the proof covers as intervals, the scope it holds over, and
        whether its budget stopped the tightening: ``limited``, ``undecided_decay_rate``,
        ``pieces_total``, ``cpu_time_s``).
    """
    return {
        "refuted_decay_rate": cert.refuted_rate,
        "worst_case_K": cert.worst_case_K,
        "spectral_radius_bound": cert.spectral_radius_bound,
        "certificate": {"method": cert.method, "arithmetic": "ball (Arb, python-flint)",
                        "parameters": list(cert.parameters) or ["K"],
                        "pieces": cert.pieces,
                        "screened_decay_rate": cert.screened_rate,
                        "gain_tolerance": cert.tolerance,
                        "ranges": {n: [lo, hi] for n, lo, hi in cert.ranges},
                        "scope": cert.scope.describe(),
                        "wall_time_s": cert.wall_time,
                        "decay_rate": cert.decay_rate,
                        "limited": cert.limited,
                        "undecided_decay_rate": cert.undecided_rate,
                        "pieces_total": cert.pieces_total,
                        "cpu_time_s": cert.cpu_time},
    }


def certificate_lines(rec: dict[str, Any]) -> list[str]:
    """Summary lines of a sampled-data decay certificate.

    Parameters
    ----------
    rec : dict
        A record with the keys of :func:`certificate_keys`.

    Returns
    -------
    list of str
        Lines of text.
    """
    sd = rec.get("sampled_data", {})
    scope = rec.get("certificate", {}).get("scope")
    over = "for every K" if not scope else f"over {scope}"
    tol = rec.get("certificate", {}).get("gain_tolerance") or 0.0
    if tol:
        over += f", gains +-{100 * tol:g} %"
    return [
        f"    (sampled-data loop at T = {sd.get('period', math.nan)!r} s, delay ="
        f" {sd.get('delay', math.nan)!r} s: spectral radius <= exp(-rate T) ="
        f" {rec['spectral_radius_bound']:.12g} {over})",
        f"    ball test refutes {rec['refuted_decay_rate']!r} 1/s at K ="
        f" {rec['worst_case_K']!r} N m/rad",
        *([f"    (the certificate's budget stopped the tightening: certified >="
           f" {rec['certificate'].get('decay_rate', math.nan)!r} 1/s; the floating-point worst case"
           f" of the screening is {rec['certificate'].get('screened_decay_rate', math.nan)!r}"
           " 1/s, not a proof)"] if rec.get("certificate", {}).get("limited") else []),
    ]


def sampled_data_keys(analysis: Analysis) -> dict[str, Any]:
    """The ``sampled_data`` record keys of an analysis (empty without ``[implementation]``).

    Parameters
    ----------
    analysis : Analysis
        From :func:`synth.analyze` (or a synthesis result's ``analysis``).

    Returns
    -------
    dict
        ``{"sampled_data": {...}}`` with ``period``, ``delay``, ``certified_decay_rate``,
        ``continuous_design_decay_rate``, ``max_stable_period`` and details.
    """
    s = analysis.sampled
    if s is None:
        return {}
    imp, b = s.implementation, s.max_stable_period
    cont = s.continuous_certificate
    return {"sampled_data": {
        "period": imp.period,
        "delay": imp.delay,
        "hold": imp.hold,
        "delay_ratio": imp.delay_ratio,
        "certified_decay_rate": s.certified_decay_rate,
        "robustly_stable": s.certificate.robustly_stable,
        "continuous_time_decay_rate": math.nan if cont is None else cont.decay_rate,
        "max_stable_period": b.lower,
        "max_stable_period_refuted": b.upper,
        "method": s.certificate.method,
        "scope": s.scope_text,
    }}


def continuous_design_keys(design: Any) -> dict[str, Any]:
    """The keys of the continuous design's comparison, for a record's ``sampled_data`` part.

    Parameters
    ----------
    design : ContinuousDesign or None
        From :func:`synth.synthesis.sampled.continuous_design` (None: the synthesis failed).

    Returns
    -------
    dict
        ``continuous_design_decay_rate`` (NaN without a design) and ``continuous_design_gains``.
    """
    if design is None:
        return {"continuous_design_decay_rate": math.nan, "continuous_design_gains": None}
    g = design.gains
    return {"continuous_design_decay_rate": design.decay_rate,
            "continuous_design_gains": {"f1": g.f1, "f2": g.f2, "k": g.k}}


def sampled_data_lines(rec: dict[str, Any]) -> list[str]:
    """Summary lines of the ``sampled_data`` keys (none when absent).

    Parameters
    ----------
    rec : dict
        A record.

    Returns
    -------
    list of str
        Lines of text.
    """
    sd = rec.get("sampled_data")
    if sd is None:
        return []
    verdict = "" if sd["robustly_stable"] else "  (NOT robustly stable)"
    cont = sd["continuous_time_decay_rate"]
    scope = sd.get("scope")
    return [
        f"  sampled-data: T = {sd['period']!r} s, delay = {sd['delay']!r} s, {sd['hold']}",
        *([f"    every number below holds over {scope}"] if scope else []),
        f"    certified decay rate of these gains: {sd['certified_decay_rate']!r} 1/s{verdict}",
        (f"    continuous-time certificate of these gains: {cont!r} 1/s"
         if cont == cont else "    continuous-time certificate: none models this problem"),
        *([f"    continuous design run at this period: {sd['continuous_design_decay_rate']!r}"
           " 1/s"] if sd.get("continuous_design_decay_rate", math.nan) == sd.get(
               "continuous_design_decay_rate", math.nan) else []),
        f"    largest period certified stable (delay/period = {sd['delay_ratio']:.6g}):"
        f" {sd['max_stable_period']:.6g} s (unstable at {sd['max_stable_period_refuted']:.6g} s)",
        "    upper bound w(K_min) is the continuous loop's; the sampled loop is compared with it",
    ]


def sampled_data_section(problem: Any, out_dir: str | Path, *, periods: Any = None) -> Any:
    """The report section ``id="sampled-data"``: decay rate against the period.

    Parameters
    ----------
    problem : Problem
        A problem with an ``[implementation]`` table.
    out_dir : str or pathlib.Path
        Report folder; the figure ``sampled_data_period.png`` is written there.
    periods : sequence of float, optional
        Periods, s (see :func:`period_sweep`).

    Returns
    -------
    synth.report.section.ReportSection
        Title, Markdown and the image (with ``id="sampled-data"`` when the section type has
        an ``id`` field).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from synth.report.section import ReportSection
    from synth.synthesis.sampled import period_sweep

    sweep = period_sweep(problem, periods)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    sweep.plot(ax)
    fig.tight_layout()
    name = "sampled_data_period.png"
    fig.savefig(out / name, dpi=120)
    plt.close(fig)
    rows = "\n".join(f"| {1e3 * T:.4g} | {c:.6g} | {s:.6g} |"
                     for T, c, s in zip(sweep.periods, sweep.continuous, sweep.sampled,
                                        strict=True))
    imp = problem.implementation
    md = (
        f"The controller runs at period T with a computation delay of {imp.delay_ratio:.3g} T "
        "and a zero-order hold. Rates are certified for every K in the interval with ball "
        f"arithmetic (method `{METHOD}`, docs/sampled_data.md).\n\n"
        "| T (ms) | continuous design (1/s) | sampled-data design (1/s) |\n"
        "|---|---|---|\n" + rows + "\n"
    )
    kwargs: dict[str, Any] = {}
    if "id" in getattr(ReportSection, "__dataclass_fields__", {}):
        kwargs["id"] = SECTION_ID
    return ReportSection(title="Sampled-data implementation", markdown=md,
                         images=((name, "Certified decay rate against the control period"),),
                         **kwargs)
