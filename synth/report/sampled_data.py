"""Sampled-data implementation in the records and the report.

- :func:`sampled_data_keys` / :func:`sampled_data_lines`: the ``sampled_data`` part of the
  records of ``synth run`` and ``synth analyze`` (registered in
  :data:`synth.report.summary.SECTIONS`);
- :func:`certificate_keys` / :func:`certificate_lines`: the keys and lines of the decay
  certificate itself when it is the sampled-data one;
- :func:`period_sweep` (data) and :meth:`PeriodSweep.plot` (drawing), and
  :func:`sampled_data_section`, the report section ``id="sampled-data"``: the certified decay
  rate against the control period for the continuous design and the sampled-data designs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from synth.analysis.analyze import Analysis
from synth.analysis.sampled_certificate import METHOD, SampledCertificate

__all__ = [
    "SECTION_ID",
    "PeriodSweep",
    "certificate_keys",
    "certificate_lines",
    "period_sweep",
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
        ``refuted_decay_rate``, ``worst_case_K``, ``spectral_radius_bound``, ``certificate``.
    """
    return {
        "refuted_decay_rate": cert.refuted_rate,
        "worst_case_K": cert.worst_case_K,
        "spectral_radius_bound": cert.spectral_radius_bound,
        "certificate": {"method": cert.method, "arithmetic": "ball (Arb, python-flint)",
                        "parameters": ["K"], "pieces": cert.pieces,
                        "screened_decay_rate": cert.screened_rate,
                        "wall_time_s": cert.wall_time},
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
    return [
        f"    (sampled-data loop at T = {sd.get('period', math.nan)!r} s, delay ="
        f" {sd.get('delay', math.nan)!r} s: spectral radius <= exp(-rate T) ="
        f" {rec['spectral_radius_bound']:.12g} for every K)",
        f"    ball test refutes {rec['refuted_decay_rate']!r} 1/s at K ="
        f" {rec['worst_case_K']!r} N m/rad",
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
    imp, b, d = s.implementation, s.max_stable_period, s.continuous_design
    return {"sampled_data": {
        "period": imp.period,
        "delay": imp.delay,
        "hold": imp.hold,
        "delay_ratio": imp.delay_ratio,
        "certified_decay_rate": s.certified_decay_rate,
        "stable": s.certificate.stable,
        "continuous_time_decay_rate": s.continuous_certificate.decay_rate,
        "continuous_design_decay_rate": s.continuous_design_decay_rate,
        "continuous_design_gains": None if d is None else {"f1": d.f1, "f2": d.f2, "k": d.k},
        "max_stable_period": b.lower,
        "max_stable_period_refuted": b.upper,
        "method": s.certificate.method,
    }}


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
    verdict = "" if sd["stable"] else "  (NOT certified stable)"
    return [
        f"  sampled-data: T = {sd['period']!r} s, delay = {sd['delay']!r} s, {sd['hold']}",
        f"    certified decay rate of these gains: {sd['certified_decay_rate']!r} 1/s{verdict}",
        f"    continuous-time certificate of these gains: {sd['continuous_time_decay_rate']!r}"
        " 1/s",
        f"    continuous design run at this period: {sd['continuous_design_decay_rate']!r} 1/s",
        f"    largest period certified stable (delay/period = {sd['delay_ratio']:.6g}):"
        f" {sd['max_stable_period']:.6g} s (unstable at {sd['max_stable_period_refuted']:.6g} s)",
        "    upper bound w(K_min) is the continuous loop's; the sampled loop is compared with it",
    ]


@dataclass(frozen=True, slots=True)
class PeriodSweep:
    """Certified sampled-data decay rates against the control period.

    Parameters
    ----------
    periods : tuple of float
        Control periods, s.
    delay_ratio : float
        ``delay / period`` along the sweep.
    continuous : tuple of float
        Certified rate of the continuous design at each period, 1/s.
    sampled : tuple of float
        Certified rate of the sampled-data design synthesized for each period, 1/s (NaN where
        the synthesis found no stable gains).
    continuous_rate : float
        Continuous-time certified rate of the continuous design, 1/s.
    """

    periods: tuple[float, ...]
    delay_ratio: float
    continuous: tuple[float, ...]
    sampled: tuple[float, ...]
    continuous_rate: float

    def plot(self, ax: Any = None) -> Any:
        """Draw both curves against the period in ms.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on (a new figure if omitted).

        Returns
        -------
        matplotlib.axes.Axes
            The axes.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6.4, 4.0))
        ms = [1e3 * T for T in self.periods]
        ax.plot(ms, self.continuous, "o-", color="#1f77b4",
                label="continuous design, run at period T")
        ax.plot(ms, self.sampled, "s-", color="#d62728",
                label="sampled-data design for period T")
        ax.axhline(self.continuous_rate, color="#7f7f7f", ls="--", lw=1.0,
                   label=f"continuous-time certificate {self.continuous_rate:.4g} 1/s")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("control period T (ms)")
        ax.set_ylabel("certified decay rate (1/s)")
        ax.set_title(f"Decay rate against period (delay = {self.delay_ratio:.3g} T)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        return ax


def period_sweep(problem: Any, periods: Any = None) -> PeriodSweep:
    """Certify the continuous design and synthesize a sampled-data design at each period.

    Parameters
    ----------
    problem : Problem
        A problem with an ``[implementation]`` table (its delay ratio is kept).
    periods : sequence of float, optional
        Periods, s (default: five from 1 ms to the continuous design's largest stable period).

    Returns
    -------
    PeriodSweep
        Both curves, certified with ball arithmetic.
    """
    import numpy as np

    from synth.analysis.certificate import certify_interval
    from synth.analysis.sampled_certificate import (
        certify_sampled,
        continuous_design,
        max_stable_period,
    )
    from synth.errors import SolverError
    from synth.synthesis import synthesize

    imp = problem.implementation
    design = continuous_design(problem)
    if periods is None:
        top = max_stable_period(problem.robot, design, problem.interval, imp.delay_ratio).lower
        top = max(min(top, 0.1), 2e-3)
        periods = tuple(float(T) for T in np.geomspace(1e-3, 0.95 * top, 5))
    cont, samp = [], []
    for T in periods:
        at = imp.at_period(T)
        cont.append(certify_sampled(problem.robot, design, problem.interval, at).decay_rate)
        try:
            samp.append(synthesize(replace(problem, implementation=at)).certified_decay_rate)
        except SolverError:
            samp.append(math.nan)
    return PeriodSweep(periods=tuple(periods), delay_ratio=imp.delay_ratio,
                       continuous=tuple(cont), sampled=tuple(samp),
                       continuous_rate=certify_interval(problem.robot, design,
                                                        problem.interval).decay_rate)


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
    synth.report.document.ReportSection
        Title, Markdown and the image (with ``id="sampled-data"`` when the section type has
        an ``id`` field).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from synth.report.document import ReportSection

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
