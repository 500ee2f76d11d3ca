"""Screenshot check of the committed reports: each ``reports/*/index.html`` rendered in headless
chromium at desktop (1366 px) and phone (390 px) width, failing on horizontal overflow outside
tables and code blocks (which scroll on their own).

Needs the Debian package ``chromium`` (``/usr/bin/chromium``; ``apt-get install chromium``);
skipped with that reason when it is absent. Marked slow.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REPORTS = sorted(p.parent for p in (ROOT / "reports").glob("*/index.html"))
WIDTHS = (1366, 390)

_PROBE = """
<script>
window.addEventListener('load', () => {
  const W = document.documentElement.clientWidth;
  const bad = [];
  for (const el of document.body.querySelectorAll('*')) {
    if (el.closest('div.table') || el.closest('pre')) continue;
    const r = el.getBoundingClientRect();
    if (r.width > 0 && r.right > W + 1) {
      bad.push(el.tagName + '#' + (el.id || '') + ' right=' + Math.round(r.right) + ' '
               + (el.textContent || '').slice(0, 60));
    }
  }
  window.parent.postMessage(JSON.stringify({width: W,
    scroll: document.documentElement.scrollWidth, bad: bad.slice(0, 20)}), '*');
});
</script>
"""

_FRAME = """<!DOCTYPE html><html><head><meta charset="utf-8"></head>
<body style="margin:0">
<iframe src="{src}" style="width:{width}px;height:{height}px;border:0"></iframe>
<pre id="overflow-probe"></pre>
<script>
window.addEventListener('message', (e) => {{
  document.getElementById('overflow-probe').textContent = e.data; }});
</script>
</body></html>
"""
"""A wrapper page: the report in an iframe exactly ``width`` CSS px wide (a desktop browser
window cannot be narrower than about 500 px; an iframe can, like a phone's viewport)."""


def chromium() -> str | None:
    """The headless browser, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-dev-shm-usage", "--hide-scrollbars", "--no-first-run",
         "--disable-extensions", "--mute-audio")


def overflow(page: Path, width: int, tmp: Path) -> dict:
    """Render ``page`` at ``width`` and measure what sticks out to the right.

    Parameters
    ----------
    page : pathlib.Path
        The report's index.html.
    width : int
        Window width, CSS px.
    tmp : pathlib.Path
        A scratch folder.

    Returns
    -------
    dict
        ``width`` (layout viewport), ``scroll`` (document scroll width) and ``bad`` (elements
        outside tables and code blocks whose right edge passes the viewport).
    """
    probe = tmp / f"probe_{page.parent.name}_{width}.html"
    text = page.read_text(encoding="utf-8").replace("</body>", _PROBE + "</body>")
    probe.write_text(text, encoding="utf-8")
    frame = tmp / f"frame_{page.parent.name}_{width}.html"
    frame.write_text(_FRAME.format(src=probe.name, width=width, height=900), encoding="utf-8")
    out = subprocess.run([chromium(), *FLAGS, f"--window-size={max(width, 500) + 40},1000",
                          "--virtual-time-budget=10000", "--dump-dom", frame.resolve().as_uri()],
                         capture_output=True, text=True, timeout=180, check=False)
    m = re.search(r'<pre id="overflow-probe">(.*?)</pre>', out.stdout, re.S)
    assert m, f"chromium gave no probe result for {page} at {width} px: {out.stderr[-500:]}"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def screenshot(page: Path, width: int, out: Path, height: int = 2400) -> Path:
    """Save a screenshot of the top of ``page`` at ``width`` (for a person to look at).

    Parameters
    ----------
    page : pathlib.Path
        The page.
    width : int
        Window width, px.
    out : pathlib.Path
        PNG file to write.
    height : int, optional
        Window height, px.

    Returns
    -------
    pathlib.Path
        ``out``.
    """
    frame = out.with_suffix(".html")
    frame.write_text(_FRAME.format(src=page.resolve().as_uri(), width=width, height=height),
                     encoding="utf-8")
    subprocess.run([chromium(), *FLAGS, f"--window-size={max(width, 500)},{height}",
                    f"--screenshot={out}", frame.resolve().as_uri()], capture_output=True,
                   timeout=180, check=False)
    return out


@pytest.mark.slow
@pytest.mark.skipif(chromium() is None,
                    reason="needs headless chromium (Debian package 'chromium', "
                           "apt-get install chromium) to render the reports")
@pytest.mark.parametrize("width", WIDTHS)
@pytest.mark.parametrize("report", REPORTS, ids=[p.name for p in REPORTS])
def test_report_has_no_horizontal_overflow_outside_tables(report, width, tmp_path):
    result = overflow(report / "index.html", width, tmp_path)
    assert result["width"] <= width
    assert result["bad"] == [], f"{report.name} at {width} px: {result['bad']}"
    assert result["scroll"] <= result["width"] + 1, (
        f"{report.name} at {width} px scrolls sideways: {result}")
    shot = screenshot(report / "index.html", width, tmp_path / f"{report.name}_{width}.png")
    assert shot.is_file() and shot.stat().st_size > 10_000
