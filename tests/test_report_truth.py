"""One truth in every report: the headline certified rate is the one number everywhere.

Checked on the generated HTML (and the files beside it) of every shipped problem: the committed
reports in ``reports/`` (fast, default run) and, under ``slow``, freshly generated ones. For
each report:

- the headline certified rate of ``gains.json`` (the ``synth run --json`` record of the
  recommended gains) appears in the summary, in the annotations of the figures that show it
  (``figures.json``: every text each figure draws) and in the guideline comparison, for the
  same loop (the same certificate method);
- in a sampled-data report no continuous-time rate is labelled certified, the period table has
  a row at the design period, and the continuous design at this period is shown; the roots of
  the damping table are those of the sampled loop;
- with a gain box, the nominal gains' rate is not the headline;
- every table of the problem is shown; no ``file://`` link, no script, relative links that
  resolve.
"""

from __future__ import annotations

import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = sorted((ROOT / "problems").glob("*.toml"))


class _Sections(HTMLParser):
    """Text and tables of each ``<h2 id=...>`` section of a report page."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.section = "top"
        self.text: dict[str, list[str]] = {"top": []}
        self.tables: dict[str, list[list[list[str]]]] = {"top": []}
        self.hrefs: list[str] = []
        self._cell: list[str] | None = None
        self._row: list[str] | None = None
        self._h2: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "h2" and a.get("id"):
            self.section = str(a["id"])
            self.text.setdefault(self.section, [])
            self.tables.setdefault(self.section, [])
        elif tag == "table":
            self.tables[self.section].append([])
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "a" and a.get("href"):
            self.hrefs.append(str(a["href"]))

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append(" ".join("".join(self._cell).split()))
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[self.section][-1].append(self._row)
            self._row = None

    def handle_data(self, data: str) -> None:
        self.text[self.section].append(data)
        if self._cell is not None:
            self._cell.append(data)

    def joined(self, section: str) -> str:
        return " ".join(" ".join(self.text.get(section, [])).split())


def read_report(out: Path) -> tuple[dict, dict, _Sections, str]:
    """The record, the figure texts, the parsed page and the raw page of a report folder."""
    page = (out / "index.html").read_text(encoding="utf-8")
    rec = json.loads((out / "gains.json").read_text(encoding="utf-8"))
    figs = json.loads((out / "figures.json").read_text(encoding="utf-8"))
    parsed = _Sections()
    parsed.feed(page)
    return rec, figs, parsed, page


def _table_with(parsed: _Sections, section: str, header: str) -> list[list[str]]:
    for t in parsed.tables.get(section, []):
        if t and any(header in cell for cell in t[0]):
            return t
    raise AssertionError(f"no table with a {header!r} column in section {section!r}")


def check_one_truth(out: Path) -> None:
    """Every check of the module docstring on one report folder."""
    rec, figs, parsed, page = read_report(out)
    rate = rec["certified_decay_rate"]
    r4 = f"{rate:.4f}"
    summary = parsed.joined("summary")
    # the headline, in the summary
    assert f"Certified decay rate: {r4} 1/s" in summary
    for name in ("f1", "f2", "k"):
        assert repr(rec["gains"][name]) in summary
    # ... in the figures that show it
    for fig in ("decay_vs_K.png", "closed_loop_loci.png", "decay_vs_k.png"):
        assert any(r4 in t for t in figs[fig]), (fig, figs[fig])
    assert any(f"certified {r4} 1/s" in t for t in figs["decay_vs_K.png"])
    # ... and in the guideline comparison, with the same certificate
    comp = _table_with(parsed, "guidelines", "certified decay rate")
    head = comp[0]
    row = next(r for r in comp[1:] if r[0] == "synthesized")
    assert row[head.index("certified decay rate [1/s]")] == r4
    method = rec["certificate"]["method"]
    if rec.get("gain_tolerance"):
        method = rec["goal_certificates"]["decay_rate"]["method"]
    assert row[head.index("method")] == method
    # over what it holds
    scope_bits = [f"K in [{rec['stiffness']['K_min']:.6g}, {rec['stiffness']['K_max']:.6g}]"
                  if rec["stiffness"]["K_min"] != rec["stiffness"]["K_max"]
                  else f"K = {rec['stiffness']['K_min']:.6g}"]
    if rec.get("gain_tolerance"):
        scope_bits.append(f"gains +-{100 * rec['gain_tolerance']:g} %")
        nominal = rec.get("nominal_certified_decay_rate")  # absent: the box is all certified
        if nominal is not None and f"{nominal:.4f}" != r4:
            assert f"Certified decay rate: {nominal:.4f}" not in summary
    if "implementation" in rec["tables"]:
        sd = rec["sampled_data"]
        scope_bits.append(f"T = {1e3 * sd['period']:.6g} ms")
        cont = f"{sd['continuous_time_decay_rate']:.4f}"
        assert cont != r4
        assert cont not in summary
        for fig, texts in figs.items():
            for t in texts:
                assert not (cont in t and "certified" in t and "continuous" not in t), (fig, t)
        assert "no gains can beat" not in page.lower()
        sampled = parsed.joined("sampled-data")
        assert f"{sd['continuous_design_decay_rate']:.4f}" in sampled
        period = _table_with(parsed, "sampled-data", "T [ms]")
        design = [r for r in period[1:] if "design period" in r[-1]]
        assert len(design) == 1 and float(design[0][0]) == pytest.approx(1e3 * sd["period"])
        assert design[0][1] == r4
        poles = _table_with(parsed, "damping", "root s")
        wK = rec["worst_case_K"]
        at = [r for r in poles[1:] if float(r[0]) == pytest.approx(wK, rel=1e-5)]
        slowest = float(at[0][1].split(" ")[0])
        if rec.get("gain_tolerance"):
            # the rate holds over the gain box: the nominal gains' root is at least as fast
            assert slowest <= -rate + 5e-3
        else:
            assert slowest == pytest.approx(-rate, abs=5e-3)  # the sampled loop's root
    for bit in scope_bits:
        assert bit in summary, (bit, summary[:400])
    # every table shown
    problem_text = parsed.joined("problem")
    for t in rec["tables"]:
        assert f"[{t}]" in problem_text
    # safe, shareable page
    assert "file://" not in page and "<script" not in page.lower()
    assert "word-break: break-all" not in page
    for href in parsed.hrefs:
        if href.startswith(("#", "data:")):
            continue
        assert "://" not in href, href
        assert (out / href.split("#")[0]).exists(), href


def _committed(problem: Path) -> Path:
    return ROOT / "reports" / problem.stem


@pytest.mark.parametrize("problem", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_committed_report_tells_one_truth(problem):
    out = _committed(problem)
    assert (out / "index.html").is_file(), f"no committed report for {problem.name}"
    check_one_truth(out)


@pytest.mark.parametrize("problem", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_committed_gains_files_agree(problem):
    import synth

    out = _committed(problem)
    g_json = synth.load_gains(out / "gains.json", problem=problem.stem)
    g_toml = synth.load_gains(out / "gains.toml", problem=problem.stem)
    assert g_json == g_toml
    md = (out / "report.md").read_text(encoding="utf-8")
    assert re.search(rf"f1 = `{re.escape(repr(g_json.f1))}`", md)


@pytest.mark.slow
@pytest.mark.parametrize("problem", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_fresh_report_tells_one_truth(problem, tmp_path):
    from synth.cli import main

    out = tmp_path / problem.stem
    assert main(["report", str(problem), "--out", str(out)]) == 0
    check_one_truth(out)
