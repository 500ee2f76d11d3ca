"""Summaries of a study: counts by status and the distribution of the certified decay rate.

:func:`summarize` computes (no I/O, no plotting); :func:`format_summary`,
:func:`summary_markdown` and :func:`summary_html` render; :func:`write_summary` writes
``summary.md`` and ``summary.json`` into the results directory; and
:func:`study_report_section` and :func:`report_parts` are the hooks for ``synth report``: a
Markdown and an HTML section and the figure files to go with them.

Every user string (the study name above all) is text, never markup: it is escaped for HTML and
for Markdown, and it becomes part of a file name only through
:func:`~synth.studies.results.safe_name`.
"""

from __future__ import annotations

import hashlib
import html as _html
import json
import math
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from synth.errors import ExecutionError
from synth.studies.results import (
    STATUSES,
    atomic_write,
    lagged_rows,
    read_metadata,
    read_results,
    safe_name,
    study_complete,
)

__all__ = [
    "Distribution",
    "StudySummary",
    "format_summary",
    "markdown_text",
    "report_parts",
    "study_report_section",
    "summarize",
    "summarize_dir",
    "summary_html",
    "summary_markdown",
    "write_summary",
]


@dataclass(frozen=True, slots=True)
class Distribution:
    """Order statistics of a sample.

    Parameters
    ----------
    n : int
        Sample size (finite values only).
    minimum, p05, p25, median, p75, p95, maximum : float
        Minimum, percentiles and maximum, in the unit of the sample.
    mean : float
        Arithmetic mean.
    """

    n: int
    minimum: float
    p05: float
    p25: float
    median: float
    p75: float
    p95: float
    maximum: float
    mean: float

    @classmethod
    def of(cls, values: np.ndarray) -> Distribution | None:
        """Statistics of the finite entries of ``values``.

        Parameters
        ----------
        values : numpy.ndarray
            The sample; NaN entries are ignored.

        Returns
        -------
        Distribution or None
            None if no entry is finite.
        """
        x = np.asarray(values, dtype=float)
        x = x[np.isfinite(x)]
        if x.size == 0:
            return None
        q = np.percentile(x, [5, 25, 50, 75, 95])
        return cls(n=int(x.size), minimum=float(x.min()), p05=float(q[0]), p25=float(q[1]),
                   median=float(q[2]), p75=float(q[3]), p95=float(q[4]),
                   maximum=float(x.max()), mean=float(x.mean()))


@dataclass(frozen=True, slots=True)
class StudySummary:
    """Summary of a study's rows.

    Parameters
    ----------
    name : str
        Study name.
    mode : str
        ``"synthesize"`` or ``"evaluate"``.
    varied : tuple of str
        Varied parameters.
    n_cases : int
        Cases in the study.
    n_rows : int
        Rows on disk (``< n_cases`` for an unfinished study).
    complete : bool
        Whether the study is complete.
    counts : tuple of (str, int)
        Rows per status, in the order of :data:`~synth.studies.results.STATUSES`; zero counts
        are left out.
    decay : Distribution or None
        Certified decay rate over every row that has one, 1/s (in ``evaluate`` mode this
        includes the negative rates of unstable cases).
    ratio : Distribution or None
        Certified decay rate divided by the bound ``w(K_min)``, dimensionless, same rows
        without an actuator or sensor lag (``w(K_min)`` bounds the paper's loop only).
    case_time : Distribution or None
        Wall time per case, s.
    """

    name: str
    mode: str
    varied: tuple[str, ...]
    n_cases: int
    n_rows: int
    complete: bool
    counts: tuple[tuple[str, int], ...]
    decay: Distribution | None
    ratio: Distribution | None
    case_time: Distribution | None

    def count(self, status: str) -> int:
        """Rows with ``status``.

        Parameters
        ----------
        status : str
            One of :data:`~synth.studies.results.STATUSES`.

        Returns
        -------
        int
            The count (0 if none).
        """
        return dict(self.counts).get(status, 0)

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (NaN-free).

        Returns
        -------
        dict
            The summary's fields.
        """
        d = asdict(self)
        d["counts"] = dict(self.counts)
        d["varied"] = list(self.varied)
        return d


def summarize(table: pa.Table, metadata: dict[str, Any], *, complete: bool = True) -> StudySummary:
    """Summarize rows.

    Parameters
    ----------
    table : pyarrow.Table
        Rows (columns of :data:`~synth.studies.results.SCHEMA`).
    metadata : dict
        The study's ``study.json`` (name, mode, varied, n_cases).
    complete : bool, optional
        Whether the study is complete (default True).

    Returns
    -------
    StudySummary
        Counts and distributions.
    """
    status = table.column("status").to_pylist()
    counts = tuple((s, status.count(s)) for s in STATUSES if s in status)
    decay = table.column("certified_decay_rate").to_numpy(zero_copy_only=False)
    upper = table.column("upper_bound").to_numpy(zero_copy_only=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(lagged_rows(table, metadata), np.nan, decay / upper)
    return StudySummary(
        name=str(metadata.get("name", "study")),
        mode=str(metadata.get("mode", "")),
        varied=tuple(metadata.get("varied", ())),
        n_cases=int(metadata.get("n_cases", table.num_rows)),
        n_rows=table.num_rows,
        complete=complete,
        counts=counts,
        decay=Distribution.of(decay),
        ratio=Distribution.of(ratio),
        case_time=Distribution.of(table.column("wall_time").to_numpy(zero_copy_only=False)),
    )


def summarize_dir(out_dir: str | Path) -> StudySummary:
    """Summarize the results directory of a study (complete or not).

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The results directory.

    Returns
    -------
    StudySummary
        The summary.
    """
    return summarize(read_results(out_dir), read_metadata(out_dir),
                     complete=study_complete(out_dir))


_MD_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|])")


def markdown_text(text: str) -> str:
    """``text`` as Markdown that renders as exactly that text (no markup, no HTML).

    Parameters
    ----------
    text : str
        Any text, for example a study name.

    Returns
    -------
    str
        One line: ``&``, ``<`` and ``>`` as entities, Markdown punctuation backslash-escaped,
        line breaks and other control characters as spaces.
    """
    flat = "".join(ch if ch.isprintable() else " " for ch in str(text))
    escaped = _html.escape(flat, quote=False)
    # Escape punctuation outside the entities just made (their & and ; stay as they are).
    return re.sub(r"(&[#a-z0-9]+;)|" + _MD_SPECIAL.pattern,
                  lambda m: m.group(1) or "\\" + m.group(2), escaped)


def _g(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.5g}"


_STATS = (("min", "minimum"), ("p5", "p05"), ("p25", "p25"), ("median", "median"),
          ("p75", "p75"), ("p95", "p95"), ("max", "maximum"), ("mean", "mean"))


def _rows(s: StudySummary) -> tuple[list[list[str]], list[list[str]]]:
    n = max(s.n_rows, 1)
    counts = [[k, str(v), f"{100.0 * v / n:.1f} %"] for k, v in s.counts]
    dist = []
    for label, d, unit in (("certified decay rate", s.decay, "1/s"),
                           ("rate / w(K_min)", s.ratio, "-"),
                           ("time per case", s.case_time, "s")):
        if d is not None:
            dist.append([label, unit, str(d.n), *(_g(getattr(d, a)) for _, a in _STATS)])
    return counts, dist


def _header(s: StudySummary, *, markdown: bool = False) -> str:
    state = "complete" if s.complete else f"INCOMPLETE ({s.n_rows} of {s.n_cases} rows)"
    name = f"'{markdown_text(s.name)}'" if markdown else repr(s.name)
    # mode and varied are words of synth's own (read_metadata checks them)
    return (f"Study {name}: {s.mode}, {s.n_cases} cases, varied "
            f"{', '.join(s.varied) or 'nothing'}; {state}.")


def format_summary(summary: StudySummary) -> str:
    """Plain-text summary table for a terminal.

    Parameters
    ----------
    summary : StudySummary
        The summary.

    Returns
    -------
    str
        Several lines: header, counts by status, distributions.
    """
    counts, dist = _rows(summary)
    lines = [_header(summary), "", f"{'status':<12}{'cases':>8}{'share':>10}"]
    lines += [f"{a:<12}{b:>8}{c:>10}" for a, b, c in counts]
    if dist:
        lines += ["", f"{'':<22}{'unit':>5}{'n':>7}" + "".join(f"{h:>11}" for h, _ in _STATS)]
        lines += [f"{r[0]:<22}{r[1]:>5}{r[2]:>7}" + "".join(f"{v:>11}" for v in r[3:])
                  for r in dist]
    else:
        lines += ["", "No case produced a certified decay rate."]
    return "\n".join(lines)


def summary_markdown(summary: StudySummary, *, figures: tuple[str, ...] = (),
                     level: int = 2, heading: bool = True) -> str:
    """Markdown section of a summary.

    Parameters
    ----------
    summary : StudySummary
        The summary.
    figures : tuple of str, optional
        Figure paths (as they should appear in links) to embed.
    level : int, optional
        Heading level of the section (default 2).
    heading : bool, optional
        Start with a ``Study: name`` heading (default True).

    Returns
    -------
    str
        Markdown.
    """
    counts, dist = _rows(summary)
    h = "#" * level
    out = [f"{h} Study: {markdown_text(summary.name)}", ""] if heading else []
    out += [_header(summary, markdown=True), "", "| status | cases | share |",
            "|---|---:|---:|"]
    out += [f"| {a} | {b} | {c} |" for a, b, c in counts]
    if dist:
        out += ["", "| quantity | unit | n | " + " | ".join(h for h, _ in _STATS) + " |",
                "|---|---|---:|" + "---:|" * len(_STATS)]
        out += ["| " + " | ".join(r) + " |" for r in dist]
    out += [""]
    out += [f"![{markdown_text(Path(f).stem)}](<{f}>)" for f in figures]
    return "\n".join(out).rstrip() + "\n"


def _html_table(head: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{_html.escape(x)}</th>" for x in head)
    body = "".join("<tr>" + "".join(f"<td>{_html.escape(x)}</td>" for x in r) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def summary_html(summary: StudySummary, *, figures: tuple[str, ...] = (),
                 level: int = 2, heading: bool = True) -> str:
    """HTML fragment of a summary (a ``<section>``; no page wrapper).

    Parameters
    ----------
    summary : StudySummary
        The summary.
    figures : tuple of str, optional
        Figure paths (as they should appear in ``src``) to embed.
    level : int, optional
        Heading level (default 2).
    heading : bool, optional
        Start with a ``Study: name`` heading (default True).

    Returns
    -------
    str
        HTML.
    """
    counts, dist = _rows(summary)
    title = f"<h{level}>Study: {_html.escape(summary.name)}</h{level}>" if heading else ""
    parts = [f"<section class=\"study\">{title}",
             f"<p>{_html.escape(_header(summary))}</p>",
             _html_table(["status", "cases", "share"], counts)]
    if dist:
        parts.append(_html_table(["quantity", "unit", "n", *(h for h, _ in _STATS)], dist))
    parts += [f"<figure><img src=\"{_html.escape(f)}\" alt=\"{_html.escape(Path(f).stem)}\">"
              "</figure>" for f in figures]
    parts.append("</section>")
    return "\n".join(parts) + "\n"


def write_summary(out_dir: str | Path, *, figures: tuple[str, ...] = ()) -> tuple[Path, Path]:
    """Write ``summary.md`` and ``summary.json`` into the results directory.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The results directory.
    figures : tuple of str, optional
        Figure paths relative to ``out_dir``, embedded in ``summary.md``.

    Returns
    -------
    tuple of pathlib.Path
        ``(summary.md, summary.json)``.

    Raises
    ------
    ExecutionError
        If the files cannot be written.
    """
    out = Path(out_dir)
    s = summarize_dir(out)
    md, js = out / "summary.md", out / "summary.json"
    try:
        atomic_write(md, lambda p: p.write_text(summary_markdown(s, figures=figures, level=1),
                                                encoding="utf-8"))
        atomic_write(js, lambda p: p.write_text(
            json.dumps({**s.as_dict(), "figures": list(figures)}, indent=2) + "\n",
            encoding="utf-8"))
    except ExecutionError as exc:
        raise ExecutionError(f"cannot write the summary into {str(out)!r}: {exc}") from None
    return md, js


def study_report_section(out_dir: str | Path, *, relative_to: str | Path | None = None,
                         figures: bool = True, embed: bool = True, heading: bool = True,
                         level: int = 2) -> tuple[str, str, tuple[Path, ...]]:
    """A study's section for ``synth report``: Markdown, HTML and figure files.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Results directory of a study (complete or interrupted).
    relative_to : str or pathlib.Path, optional
        Directory the report is written to; figure links are made relative to it. By default
        links are absolute paths.
    figures : bool, optional
        Draw the figures (into ``out_dir/figures``) and return their paths (default True).
    embed : bool, optional
        Link the figures from the Markdown and HTML (default True). ``False`` leaves them out,
        for a caller that places the returned files itself.
    heading : bool, optional
        Start the section with a ``Study: name`` heading (default True).
    level : int, optional
        Heading level of the section (default 2).

    Returns
    -------
    markdown : str
        The section in Markdown.
    html : str
        The same section as an HTML fragment.
    figure_paths : tuple of pathlib.Path
        The PNG files the section links to.
    """
    from synth.studies.figures import write_figures

    out = Path(out_dir)
    summary = summarize_dir(out)
    paths = write_figures(out) if figures else ()
    if relative_to is not None:
        base = Path(relative_to).resolve()
        links = tuple(os.path.relpath(p.resolve(), base) for p in paths)
    else:
        links = tuple(str(p.resolve()) for p in paths)
    links = links if embed else ()
    return (summary_markdown(summary, figures=links, level=level, heading=heading),
            summary_html(summary, figures=links, level=level, heading=heading), tuple(paths))



def report_parts(study_dir: str | Path, report_dir: str | Path
                 ) -> tuple[str, str, tuple[tuple[str, str], ...], str]:
    """What ``synth report --study`` shows of a study: title, body, figures and anchor.

    The figures are drawn straight into ``report_dir`` (atomically); the study's own folder is
    only read. Their file names start with ``study_``, the study name made safe
    (:func:`~synth.studies.results.safe_name`) and a short hash of the study folder, so two
    studies of one name in one report keep their own figures.

    Parameters
    ----------
    study_dir : str or pathlib.Path
        Results folder of a study (complete or interrupted).
    report_dir : str or pathlib.Path
        The report's folder; must exist.

    Returns
    -------
    title : str
        Section title, as Markdown (the name escaped).
    markdown : str
        Section body, without a heading.
    images : tuple of (str, str)
        ``(file name in report_dir, caption as Markdown)`` per figure.
    anchor : str
        An HTML id for the section, made of ``[a-z0-9-]`` only.

    Raises
    ------
    ProblemFileError
        If ``study_dir`` holds no results of a synth study (see
        :func:`~synth.studies.results.read_metadata`).
    """
    from synth.studies.figures import write_figures

    src = Path(study_dir)
    table, meta = read_results(src), read_metadata(src)
    summary = summarize(table, meta, complete=study_complete(src))
    where = hashlib.sha256(str(src.resolve()).encode("utf-8", "surrogatepass")).hexdigest()[:6]
    stem = f"study_{safe_name(summary.name, limit=40)}_{where}_"
    paths = write_figures(src, table=table, metadata=meta, into=report_dir, prefix=stem)
    name = markdown_text(summary.name)
    images = tuple((p.name, f"Study {name}: "
                    f"{markdown_text(p.name[len(stem):-4].replace('_', ' '))}") for p in paths)
    anchor = re.sub(r"[^a-z0-9]+", "-", f"study {summary.name} {where}".lower()).strip("-")
    return (f"Study: {name}", summary_markdown(summary, heading=False), images, anchor)
