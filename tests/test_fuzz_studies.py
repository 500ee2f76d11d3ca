"""Hostile study files, options and results folders (issue 18).

Every command runs under a time limit and must end with an exit code of the documented set,
no traceback, one message line on failure, and no file written or changed outside the folder
it was asked to write. The quick corpus runs in the default test run (in-process, a few
seconds); the hypothesis fuzz and the checks that need a fresh interpreter (the Dask client's
clean-up at exit, Ctrl-C while workers import, FIFOs) are ``slow``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from synth.cli import main
from synth.studies.results import read_results
from synth.studies.runner import run_study
from synth.studies.spec import load_study

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "problems" / "paper_table1.toml")
UNCERTAIN = str(ROOT / "problems" / "paper_uncertain.toml")
GAINS = {"f1": 1458.4923666407617, "f2": 619.5665561197425, "k": 0.020371711791149338}
CODES = {0, 1, 2, 3}
"""Exit codes of the CLI contract: done, solver failure, bad input, execution failure."""


# ---------------------------------------------------------------- helpers


def _key(k: str) -> str:
    return k if k and all(c.isalnum() or c in "_-" for c in k) else json.dumps(k)


def _value(v: Any) -> str:
    """A TOML value (inline form) for the test corpus."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def toml(data: dict[str, Any]) -> str:
    """A TOML document: scalars first, then one ``[table]`` per top-level dict (None: left
    out)."""
    data = {k: v for k, v in data.items() if v is not None}
    lines = [f"{_key(k)} = {_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{_key(k)}]")
            lines += [f"{_key(kk)} = {_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def _eval(**parts: Any) -> dict[str, Any]:
    return {"name": "fz", "mode": "evaluate", "base": PAPER, "gains": GAINS,
            "grid": {"M": [48.0, 50.0, 52.0]}, **parts}


@contextlib.contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """Fail (instead of hanging) if the block runs longer than ``seconds``."""
    def expired(signum: int, frame: object) -> None:
        raise TimeoutError(f"the command ran past {seconds} s: a hang")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every file and link under ``root`` (links not followed): size and mtime."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p)] = (st.st_size, st.st_mtime_ns)
    return out


def cli(args: list[str], *, timeout: float = 60.0) -> tuple[int, str, str]:
    """``synth ARGS`` in this process under a time limit; ``(code, stdout, stderr)``."""
    out, err = io.StringIO(), io.StringIO()
    with deadline(timeout), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def check(code: int, err: str, expected: set[int] | int) -> None:
    """The contract: a documented code, no traceback, every line a synth message, and one
    line when the command failed."""
    expected = {expected} if isinstance(expected, int) else expected
    assert code in expected, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    # synth report prints its progress as "synth report: [ t s] step"
    assert all(line.startswith(("synth: ", "synth report: ", "resuming ")) for line in lines), err
    if code != 0:  # one message; before it at most the notes of a resume
        failures = [line for line in lines if not line.startswith(("resuming ",
                                                                   "synth: warning: "))]
        assert len(failures) == 1 and failures == lines[-1:], err


def written_outside(before: dict[str, tuple[int, int]], after: dict[str, tuple[int, int]],
                    allowed: Path) -> list[str]:
    """Paths new or changed in ``after`` that are not inside ``allowed`` (the folders that
    lead to ``allowed`` may be created)."""
    inside = str(allowed) + os.sep
    return sorted(p for p, v in after.items() if before.get(p) != v
                  and p != str(allowed) and not p.startswith(inside)
                  and not (inside.startswith(p + os.sep) and Path(p).is_dir()))


def run_study_cli(tmp: Path, study: str | bytes | dict, *extra: str,
                  expected: set[int] | int, out: str | None = None) -> tuple[int, str, str]:
    """Write the study file into ``tmp/in``, run ``synth study`` on it into ``tmp/out/run``
    (or ``out``), check the contract and that nothing outside the results folder changed."""
    (tmp / "in").mkdir(exist_ok=True)
    f = tmp / "in" / "s.toml"
    if isinstance(study, dict):
        study = toml(study)
    if isinstance(study, bytes):
        f.write_bytes(study)
    else:
        f.write_text(study, encoding="utf-8")
    target = tmp / "out" / "run" if out is None else Path(out)
    before = snapshot(tmp)
    code, stdout, err = cli(["study", str(f), "--out", str(target), "--workers", "0",
                             "--no-progress", "--no-figures", *extra])
    check(code, err, expected)
    allowed = target if str(target).strip() else tmp / "nowhere"
    assert written_outside(before, snapshot(tmp), allowed) == []
    if code != 0 and out is None:  # refused before any work: no results folder
        assert not (tmp / "out" / "run" / "study.json").exists() or code == 3
    return code, stdout, err


# ---------------------------------------------------------------- study files

BAD_STUDIES: list[tuple[str, Any]] = [
    ("not toml", "name = \n[[grid"),
    ("binary", b"\xff\xfe\x00\x01garbage"),
    ("deep nesting", "x = " + "[" * 5000 + "]" * 5000 + "\n"),
    ("5001-digit integer", f'base = "{PAPER}"\n[grid]\nM = 1{"0" * 5000}\n'),
    ("integer beyond a float", _eval(grid={"M": 10**400})),
    ("integer beyond a float in a range", _eval(grid={"M": {"start": 1.0, "stop": 10**400,
                                                             "num": 3}})),
    ("integer beyond a float in gains", _eval(gains={**GAINS, "f1": 10**400})),
    ("integer beyond a float in a distribution",
     _eval(grid=None, monte_carlo={"samples": 3, "seed": 1,
                                   "M": {"distribution": "uniform", "low": 1, "high": 10**400}})),
    ("num 1e9", _eval(grid={"K_width": {"start": 0.0, "stop": 9000.0, "num": 1_000_000_000}})),
    ("step 1e-3 to 1e15", _eval(grid={"K_width": {"start": 0.0, "stop": 1e15, "step": 1e-3}})),
    ("denormal step", _eval(grid={"K_width": {"start": 0.0, "stop": 1e300, "step": 5e-324}})),
    ("product over the limit", _eval(grid={"M": [40.0 + i / 100 for i in range(1001)],
                                           "l": [0.9 + i / 1e4 for i in range(1001)]})),
    ("samples 1e9", _eval(grid=None, monte_carlo={
        "samples": 10**9, "seed": 1, "M": {"distribution": "uniform", "low": 40.0,
                                           "high": 60.0}})),
    ("seed 1e300", _eval(grid=None, monte_carlo={
        "samples": 3, "seed": 10**300, "M": {"distribution": "uniform", "low": 40.0,
                                             "high": 60.0}})),
    ("case_timeout negative", _eval(run={"case_timeout": -1.0})),
    ("case_timeout zero", _eval(run={"case_timeout": 0})),
    ("case_timeout nan", _eval(run={"case_timeout": math.nan})),
    ("case_timeout inf", _eval(run={"case_timeout": math.inf})),
    ("case_timeout text", _eval(run={"case_timeout": "30"})),
    ("case_timeout bool", _eval(run={"case_timeout": True})),
    ("case_timeout huge", _eval(run={"case_timeout": 1e7})),
    ("case_timeout 1e400 integer", _eval(run={"case_timeout": 10**400})),
    ("run unknown key", _eval(run={"timeout": 30.0})),
    ("run not a table", _eval() | {"run": 3}),
    ("name with a line break", _eval(name="a\nb")),
    ("name with an escape sequence", _eval(name="\x1b[31mred")),
    ("name of 300 characters", _eval(name="x" * 300)),
    ("name not text", _eval(name=5)),
    ("mode not text", _eval(mode=3)),
    ("base missing", _eval(base="/nonexistent/p.toml")),
    ("base a folder", _eval(base=str(ROOT))),
    ("base /dev/zero", _eval(base="/dev/zero")),
    ("base empty", _eval(base="")),
    ("base with NUL", _eval(base="a\x00b")),
    ("base not text", _eval(base=3)),
    ("varies an uncertain l", _eval(base=UNCERTAIN, grid={"l": [0.9, 1.0]})),
    ("varies g while M is uncertain", _eval(base=UNCERTAIN, grid={"g": [9.7, 9.8]})),
    ("varies M through Mgl", _eval(base=UNCERTAIN, grid={"M": [40.0, 50.0]})),
]


@pytest.mark.parametrize(("study"), [b[1] for b in BAD_STUDIES], ids=[b[0] for b in BAD_STUDIES])
def test_bad_study_file_is_one_line_exit_2(tmp_path: Path, study: Any) -> None:
    if isinstance(study, dict):
        study = {k: v for k, v in study.items() if v is not None}
    run_study_cli(tmp_path, study, expected=2)
    assert not (tmp_path / "out").exists()


HOSTILE_NAMES = ["<script>alert(1)</script><img src=x onerror=alert(2)>", "/../../escaped",
                 "a/b", "$\\bogus{$", "..", "", "con", "名前 🙂", "a" * 200]


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_hostile_names_are_text_and_never_paths(tmp_path: Path, name: str) -> None:
    if not name:  # an empty name is refused with the problem file's rule, in one line
        run_study_cli(tmp_path, _eval(name=name), expected=2)
        return
    run_study_cli(tmp_path, _eval(name=name), expected=0)
    md = (tmp_path / "out" / "run" / "summary.md").read_text(encoding="utf-8")
    assert "<script>" not in md and "<img" not in md
    assert json.loads((tmp_path / "out" / "run" / "study.json").read_text())["name"] == name


def test_hostile_name_figures_stay_inside(tmp_path: Path) -> None:
    """With figures: the name goes into titles as plain text (no mathtext error)."""
    (tmp_path / "in").mkdir()
    f = tmp_path / "in" / "s.toml"
    f.write_text(toml(_eval(name="/../$\\bogus{$/../x")), encoding="utf-8")
    before = snapshot(tmp_path)
    code, _, err = cli(["study", str(f), "--out", str(tmp_path / "out"), "--workers", "0",
                        "--no-progress"])
    check(code, err, 0)
    assert written_outside(before, snapshot(tmp_path), tmp_path / "out") == []
    assert sorted(p.name for p in (tmp_path / "out" / "figures").iterdir()) == [
        "decay_histogram.png", "decay_vs_M.png"]


BAD_OPTIONS = [
    ("--out", ""), ("--out", "   "), ("--workers", "-1"), ("--workers", "two"),
    ("--workers", str(10**30)), ("--chunk-size", "0"), ("--chunk-size", "1.5"),
    ("--case-timeout", "0"), ("--case-timeout", "-5"), ("--case-timeout", "nan"),
    ("--case-timeout", "inf"), ("--case-timeout", "abc"), ("--case-timeout", "1e7"),
    ("--scheduler", ""), ("--scheduler", "not a url at all"),
    ("--scheduler", "foo://127.0.0.1:8786"), ("--scheduler", "tcp://127.0.0.1:99999"),
]


@pytest.mark.parametrize(("option", "value"), BAD_OPTIONS,
                         ids=[f"{o}={v!r}" for o, v in BAD_OPTIONS])
def test_bad_option_is_one_line_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                       option: str, value: str) -> None:
    monkeypatch.chdir(tmp_path)  # --out "" would mean the current folder
    f = tmp_path / "s.toml"
    f.write_text(toml(_eval()), encoding="utf-8")
    args = ["study", str(f), "--out", "out", "--no-progress", "--no-figures"]
    if option == "--out":
        args[3] = value
    else:
        args += [option, value]
    if option != "--scheduler" and option != "--workers":
        args += ["--workers", "0"]
    before = snapshot(tmp_path)
    code, _, err = cli(args)
    check(code, err, 2)
    assert snapshot(tmp_path) == before  # refused before any work


def test_out_that_is_a_file_is_an_execution_failure(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x", encoding="utf-8")
    for out in (tmp_path / "file", tmp_path / "file" / "sub"):
        _, _, err = run_study_cli(tmp_path, _eval(), expected=3, out=str(out))
        assert "cannot create the results folder" in err


def test_a_case_timeout_from_the_file_or_the_cli(tmp_path: Path) -> None:
    run_study_cli(tmp_path, _eval(run={"case_timeout": 30.0}), expected=0)
    rows = read_results(tmp_path / "out" / "run").to_pylist()
    assert [r["status"] for r in rows] == ["certified"] * 3
    run_study_cli(tmp_path, _eval(), "--case-timeout", "45", expected=0,
                  out=str(tmp_path / "out" / "cli"))


# ---------------------------------------------------------------- results folders


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A complete and an interrupted results folder of one small study, and a complete one
    of the same study with another seed."""
    base = tmp_path_factory.mktemp("folders")
    study = base / "s.toml"
    other = base / "other.toml"

    def mc(seed: int) -> str:
        return toml(_eval(grid=None, monte_carlo={
            "samples": 8, "seed": seed,
            "M": {"distribution": "uniform", "low": 40.0, "high": 60.0}}))

    study.write_text(mc(1), encoding="utf-8")
    other.write_text(mc(2), encoding="utf-8")
    spec, spec2 = load_study(study), load_study(other)
    run_study(spec, base / "complete", workers=0, chunk_size=2)
    run_study(spec2, base / "other", workers=0, chunk_size=2)
    seen = []

    def stop(n: int) -> None:
        seen.append(n)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(spec, base / "partial", workers=0, chunk_size=2, progress=stop)
    # parts of the other study for copying in: interrupted the same way
    seen.clear()
    with pytest.raises(KeyboardInterrupt):
        run_study(spec2, base / "other_partial", workers=0, chunk_size=2, progress=stop)
    return {"study": study, "complete": base / "complete", "partial": base / "partial",
            "other": base / "other", "other_partial": base / "other_partial"}


def _parts(folder: Path) -> list[Path]:
    return sorted((folder / "parts").glob("part-*.parquet"))


def _spoil(kind: str, d: Path, f: dict[str, Path]) -> None:
    """Damage the copy ``d`` of a results folder in the way ``kind`` names."""
    meta = d / "study.json"
    good = json.loads(meta.read_text(encoding="utf-8"))
    final = d / "results.parquet"
    if kind.startswith("json:"):
        meta.write_text(kind[5:], encoding="utf-8")
    elif kind.startswith("meta:"):
        key, value = kind[5:].split("=", 1)
        meta.write_text(json.dumps({**good, key: json.loads(value)}), encoding="utf-8")
    elif kind == "meta deep":
        meta.write_text("[" * 100_000 + "]" * 100_000, encoding="utf-8")
    elif kind == "meta not utf-8":
        meta.write_bytes(b"\xff\xfe{}")
    elif kind == "meta huge":
        meta.write_text(json.dumps({**good, "description": "x" * 2_000_000}), encoding="utf-8")
    elif kind == "meta folder":
        meta.unlink()
        meta.mkdir()
    elif kind == "meta fifo":
        meta.unlink()
        os.mkfifo(meta)
    elif kind == "meta -> /dev/zero":
        meta.unlink()
        meta.symlink_to("/dev/zero")
    elif kind == "results truncated":
        final.write_bytes(final.read_bytes()[:300])
    elif kind == "results empty":
        final.write_bytes(b"")
    elif kind == "results folder":
        final.unlink()
        final.mkdir()
    elif kind == "results of another seed":
        shutil.copyfile(f["other"] / "results.parquet", final)
    elif kind == "part corrupt":
        p = _parts(d)[0]
        p.write_bytes(p.read_bytes()[:100])
    elif kind == "part of another seed":
        for p in _parts(f["other_partial"]):
            shutil.copyfile(p, d / "parts" / p.name.replace("part-", "part-9"))
    elif kind == "part copied twice":
        p = _parts(d)[0]
        shutil.copyfile(p, d / "parts" / ("part-z" + p.name[5:]))
    elif kind == "part is a folder":
        (d / "parts" / "part-000000099-dir.parquet").mkdir()
    elif kind == "part with foreign statuses":
        p = _parts(d)[0]
        t = pq.read_table(p)
        col = t.schema.get_field_index("status")
        import pyarrow as pa

        t = t.set_column(col, "status", pa.array(["<script>"] * t.num_rows))
        pq.write_table(t, p)
    elif kind == "parts -> outside":
        shutil.rmtree(d / "parts")
        (d.parent / f"{d.name}_elsewhere").mkdir()
        (d / "parts").symlink_to(d.parent / f"{d.name}_elsewhere")
    elif kind == "lock -> outside":
        target = d.parent / f"{d.name}_victim"
        target.write_text("precious", encoding="utf-8")
        (d / ".lock").unlink(missing_ok=True)
        (d / ".lock").symlink_to(target)
    elif kind == "summary -> outside":
        target = d.parent / f"{d.name}_victim"
        target.write_text("precious", encoding="utf-8")
        (d / "summary.md").unlink(missing_ok=True)
        (d / "summary.md").symlink_to(target)
    elif kind == "summary folder":
        (d / "summary.md").unlink(missing_ok=True)
        (d / "summary.md").mkdir()
    elif kind == "temporary folder":
        (d / "parts" / ".x.tmp").mkdir()
    else:
        raise AssertionError(kind)


# (kind, source folder, exit code of `synth study` re-run, of the report's study section)
FOLDERS = [
    ("json:[1, 2]", "complete", 2, 2),
    ("json:{}", "complete", 2, 2),
    ("json:null", "complete", 2, 2),
    ('json:"text"', "complete", 2, 2),
    ("json:{", "complete", 2, 2),
    ("meta:fingerprint=5", "complete", 2, 2),
    ("meta:n_cases=-1", "complete", 2, 2),
    ("meta:n_cases=1.5", "complete", 2, 2),
    ("meta:n_cases=1" + "0" * 400, "complete", 2, 2),
    ('meta:varied=["../x"]', "complete", 2, 2),
    ('meta:varied="M"', "complete", 2, 2),
    ("meta:name=5", "complete", 2, 2),
    ('meta:mode="drop tables"', "complete", 2, 2),
    ('meta:format="synth-study-results/9"', "complete", 2, 2),
    ("meta deep", "complete", 2, 2),
    ("meta not utf-8", "complete", 2, 2),
    ("meta huge", "complete", 2, 2),
    ("meta folder", "complete", 2, 2),
    ("meta fifo", "complete", 2, 2),
    ("meta -> /dev/zero", "complete", 2, 2),
    ("results truncated", "complete", 0, 2),
    ("results empty", "complete", 0, 2),
    ("results folder", "complete", 2, 2),
    ("results of another seed", "complete", 0, 2),
    ("part corrupt", "partial", 0, 0),
    ("part of another seed", "partial", 0, 0),
    ("part copied twice", "partial", 0, 0),
    ("part is a folder", "partial", 0, 0),
    ("part with foreign statuses", "partial", 0, 0),
    ("parts -> outside", "partial", 2, 0),
    ("lock -> outside", "partial", 2, 0),
    ("summary -> outside", "complete", 0, 0),
    ("summary folder", "complete", 3, 0),
    ("temporary folder", "partial", 0, 0),
]


def _report_section(d: Path, rep: Path, *, draw: bool) -> int:
    """The report's study section of ``d`` (``draw=False``: what it reads, no figures);
    0 or 2. It only reads the study folder and writes into its own."""
    from synth.cli.report import study_section
    from synth.errors import SynthInputError
    from synth.studies.summary import summarize_dir

    before = snapshot(d.parent)
    try:
        with deadline(60):
            if draw:
                section = study_section(d, rep)
                assert all((rep / name).is_file() for name, _ in section.images)
            else:
                summarize_dir(d)
        code = 0
    except SynthInputError:
        code = 2
    assert written_outside(before, snapshot(d.parent), rep) == []
    return code


@pytest.mark.parametrize(("kind", "source", "study_code", "report_code"), FOLDERS,
                         ids=[k[0][:40] for k in FOLDERS])
def test_damaged_results_folder(tmp_path: Path, folders: dict[str, Path], kind: str,
                                source: str, study_code: int, report_code: int) -> None:
    d = tmp_path / "runs"
    shutil.copytree(folders[source], d, symlinks=True)
    _spoil(kind, d, folders)
    rep = tmp_path / "report"
    rep.mkdir()
    # figures only where the section is refused before drawing (the rest: slow test below)
    assert _report_section(d, rep, draw=report_code != 0) == report_code
    # re-running the study: resumes (setting aside what does not belong) or refuses
    before = snapshot(tmp_path)
    code, _, err = cli(["study", str(folders["study"]), "--out", str(d), "--workers", "0",
                        "--no-progress", "--no-figures"], timeout=60)
    check(code, err, study_code)
    assert written_outside(before, snapshot(tmp_path), d) == []
    if code == 0:  # every case has exactly one row, of this study
        rows = read_results(d).to_pylist()
        spec = load_study(folders["study"])
        assert [r["case"] for r in rows] == list(range(spec.n_cases))
        assert [r["M"] for r in rows] == [c.M for c in spec.cases]
        assert {r["status"] for r in rows} <= {"certified", "unstable"}
    for victim in tmp_path.glob("*_victim"):
        assert victim.read_text(encoding="utf-8") == "precious"


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "source", "report_code"),
                         [(k, src, rc) for k, src, _, rc in FOLDERS if rc == 0])
def test_damaged_results_folder_report_section_with_figures(
        tmp_path: Path, folders: dict[str, Path], kind: str, source: str,
        report_code: int) -> None:
    d = tmp_path / "runs"
    shutil.copytree(folders[source], d, symlinks=True)
    _spoil(kind, d, folders)
    rep = tmp_path / "report"
    rep.mkdir()
    assert _report_section(d, rep, draw=True) == report_code


def test_report_section_of_a_hostile_study_name(tmp_path: Path) -> None:
    """The study section as the report renders it: the name is text, its figures land in the
    report folder under safe names."""
    from synth.cli.report import study_section
    from synth.report.document import markdown_to_html

    f = tmp_path / "s.toml"
    name = "/../../<script>alert(1)</script> {#x} [a](javascript:b) *$\\bogus{$*"
    f.write_text(toml(_eval(name=name)), encoding="utf-8")
    runs = tmp_path / "runs"
    code, _, err = cli(["study", str(f), "--out", str(runs), "--workers", "0", "--no-progress",
                        "--no-figures"])
    check(code, err, 0)
    rep = tmp_path / "deep" / "report"
    before = snapshot(tmp_path)
    with deadline(60):
        sec = study_section(runs, rep)
    assert written_outside(before, snapshot(tmp_path), rep) == []
    md = f"## {sec.title} {{#{sec.id}}}\n\n{sec.markdown}\n\n" + "\n\n".join(
        f"[![{cap}]({n})]({n})\n\n{cap}" for n, cap in sec.images)
    html = markdown_to_html(md)
    assert "<script>" not in html and "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert 'href="javascript' not in html and 'id="x"' not in html
    assert "<em>" not in html and "{#x} [a](javascript:b) *$\\bogus{$*" in html
    assert all(n.startswith("study_") and "/" not in n for n, _ in sec.images)


@pytest.mark.slow
def test_report_with_a_hostile_study_name(tmp_path: Path) -> None:
    """The whole report: the name is escaped in the HTML and no file lands outside --out."""
    f = tmp_path / "s.toml"
    name = "/../../<script>alert(1)</script>"
    f.write_text(toml(_eval(name=name)), encoding="utf-8")
    runs = tmp_path / "runs"
    code, _, err = cli(["study", str(f), "--out", str(runs), "--workers", "0", "--no-progress"])
    check(code, err, 0)
    out = tmp_path / "deep" / "report"
    before = snapshot(tmp_path)
    code, _, err = cli(["report", PAPER, "--out", str(out), "--study", str(runs)], timeout=120)
    check(code, err, 0)
    assert written_outside(before, snapshot(tmp_path), out) == []
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "<script>alert" not in html and "&lt;script&gt;alert(1)" in html
    assert not list(tmp_path.rglob("escaped*"))


# ---------------------------------------------------------------- slow: fuzz and processes

hypothesis = pytest.importorskip("hypothesis")
st = hypothesis.strategies

_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.sampled_from([0, -0.0, 5e-324, 1e308, 1e-308, 2**63, -1, 1]),
)
_SCALARS = st.one_of(_NUMBERS, st.booleans(), st.text(max_size=30))
_VALUES = st.recursive(_SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=12)
_PARAMS = st.sampled_from(["M", "g", "l", "J1", "J2", "K_min", "K_max", "K_centre", "K_width",
                           "period", "delay", "x", ""])
_RANGE = st.fixed_dictionaries({}, optional={
    "start": _NUMBERS, "stop": _NUMBERS, "num": st.one_of(st.integers(-2, 4), _NUMBERS),
    "step": _NUMBERS, "spacing": st.sampled_from(["linear", "log", "x", 3])})
_DIST = st.fixed_dictionaries({"distribution": st.sampled_from(
    ["uniform", "loguniform", "normal", "lognormal", "x"])}, optional={
    "low": _NUMBERS, "high": _NUMBERS, "mean": _NUMBERS, "std": _NUMBERS, "median": _NUMBERS,
    "sigma": _NUMBERS})
_STUDY = st.fixed_dictionaries(
    {"base": st.sampled_from([PAPER, UNCERTAIN, "/dev/null", "missing.toml"])},
    optional={
        "name": st.one_of(st.text(max_size=40), _SCALARS),
        "mode": st.sampled_from(["evaluate", "synthesize", "x", 1]),
        "gains": st.one_of(st.just(GAINS), st.dictionaries(st.sampled_from(["f1", "f2", "k",
                                                                             "z"]), _NUMBERS)),
        "grid": st.dictionaries(_PARAMS, st.one_of(_NUMBERS, st.lists(_NUMBERS, max_size=3),
                                                   _RANGE), max_size=3),
        "monte_carlo": st.fixed_dictionaries(
            {}, optional={"samples": st.one_of(st.integers(-1, 3), _NUMBERS),
                          "seed": st.one_of(st.integers(-1, 5), _NUMBERS)}).flatmap(
            lambda t: st.dictionaries(_PARAMS, _DIST, max_size=2).map(lambda d: {**t, **d})),
        "run": st.dictionaries(st.sampled_from(["case_timeout", "x"]), _VALUES, max_size=2),
        "allow_limited": _SCALARS,
        "stiffness": st.dictionaries(st.sampled_from(["K_min", "K_max"]),
                                     st.floats(1.0, 1e5), max_size=2),
    })


def _small(study: dict[str, Any]) -> bool:
    """Only studies that, if valid, are cheap: few cases, evaluate mode or tiny grids."""
    grid = study.get("grid", {})
    n = 1
    for v in grid.values() if isinstance(grid, dict) else ():
        if isinstance(v, list):
            n *= max(1, len(v))
        elif isinstance(v, dict):
            num = v.get("num")
            n *= num if isinstance(num, int) and 0 < num < 10 else 1
            if "step" in v:
                return False  # a valid step range can have many values
    samples = study.get("monte_carlo", {}).get("samples")
    if isinstance(samples, int) and not isinstance(samples, bool) and samples > 4:
        return False
    return n <= 6


@pytest.mark.slow
@hypothesis.settings(max_examples=300, deadline=None,
                     suppress_health_check=list(hypothesis.HealthCheck))
@hypothesis.given(study=_STUDY)
def test_fuzz_study_files(tmp_path_factory: pytest.TempPathFactory, study: dict) -> None:
    hypothesis.assume(_small(study))
    tmp = tmp_path_factory.mktemp("fuzz")
    try:
        text = toml(study)
    except TypeError:
        hypothesis.assume(False)
    run_study_cli(tmp, text, expected={0, 2}, out=str(tmp / "out" / "run"))


def _subprocess(args: list[str], *, timeout: float, cwd: Path) -> tuple[int, str, float]:
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "synth.cli", *args], cwd=cwd, timeout=timeout,
                          capture_output=True, text=True)
    return proc.returncode, proc.stderr, time.monotonic() - t0


@pytest.mark.slow
@pytest.mark.parametrize("address", ["not a url at all", "", "foo://127.0.0.1:8786",
                                     "tcp://127.0.0.1:1"])
def test_bad_scheduler_ends_clean_and_quick(tmp_path: Path, address: str) -> None:
    f = tmp_path / "s.toml"
    f.write_text(toml(_eval()), encoding="utf-8")
    code, err, took = _subprocess(["study", str(f), "--out", str(tmp_path / "o"),
                                   "--scheduler", address, "--no-progress"],
                                  timeout=60, cwd=tmp_path)
    check(code, err, {2, 3})
    assert took < 15.0, f"took {took:.1f} s"
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.parametrize("where", ["study", "base"])
def test_fifo_never_blocks(tmp_path: Path, where: str) -> None:
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    study = fifo if where == "study" else tmp_path / "s.toml"
    if where == "base":
        study.write_text(toml(_eval(base=str(fifo))), encoding="utf-8")
    code, err, _ = _subprocess(["study", str(study), "--out", str(tmp_path / "o"),
                                "--workers", "0", "--no-progress"], timeout=30, cwd=tmp_path)
    check(code, err, 2)
    assert "not a regular file" in err


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups")
def test_ctrl_c_while_workers_import_prints_no_traceback(tmp_path: Path) -> None:
    """Issue 18 item 19: SIGINT at many moments of the start-up of a 2-worker pool (from
    0.8 s on: before that the CLI itself is still importing, outside this test's subject)."""
    f = tmp_path / "s.toml"
    f.write_text(toml(_eval(grid={"M": [40.0 + i for i in range(40)]})), encoding="utf-8")
    for i in range(20):
        out = tmp_path / f"o{i}"
        proc = subprocess.Popen(
            [sys.executable, "-m", "synth.cli", "study", str(f), "--out", str(out),
             "--workers", "2", "--chunk-size", "1", "--no-progress", "--no-figures"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            start_new_session=True)
        time.sleep(0.8 + 0.15 * i)
        os.killpg(proc.pid, signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
        if proc.returncode == 0:  # finished before the signal
            continue
        # 130, or (rarely, a signal while the CLI itself is still setting up) killed by
        # SIGINT, which a shell also reports as 130
        assert proc.returncode in (130, -signal.SIGINT), err
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
        assert len(err.strip().splitlines()) == 1, err
