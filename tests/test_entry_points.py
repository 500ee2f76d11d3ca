"""One way in: synth.synthesize / synth.analyze pick the method from the problem, the expert
functions refuse what they cannot honour, and the defects found in review stay fixed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import synth
from synth.analysis.box_certificate import BoxCertificate
from synth.analysis.certificate import IntervalCertificate
from synth.cli import main
from synth.errors import ParameterError
from synth.problem import load_problem
from synth.synthesis.box import synthesize_box
from synth.synthesis.inner import inner_synthesis
from synth.synthesis.interval import synthesize_interval
from synth.synthesis.methods import METHODS, select_method

ROOT = Path(__file__).parents[1]
UNCERTAIN = ROOT / "problems" / "paper_uncertain.toml"
MOON = """\
[robot]
M = 2.326216932308089
g = 1.62
l = 1.6829240877578557
J1 = 4.974658113044669
J2 = 0.003774089343501477
[stiffness]
K_min = 6.360541574145876
K_max = 2009.8073743060238
"""


@pytest.fixture(scope="module")
def uncertain_result():
    return synth.synthesize(load_problem(UNCERTAIN))


def test_synthesize_honours_the_uncertainty_box(uncertain_result):
    """Defect 1: the library call certified the centre robot only (3.126 1/s) while the same
    gains are worth 0.293 1/s over the box. Now it certifies over the box."""
    res = uncertain_result
    assert res.method == "box-scenario-nlp-exchange"
    assert isinstance(res.certificate, BoxCertificate) and res.certificate.certified
    assert 1.6 < res.certified_decay_rate <= res.sampled_decay_rate
    again = synth.analyze(res.problem, res.gains)
    assert again.certified_decay_rate == pytest.approx(res.certified_decay_rate, rel=1e-6)
    # the gains of the centre robot alone are not certified at their own rate over the box
    centre = synth.synthesize_interval(synth.Problem(res.problem.robot, res.problem.interval))
    over_box = synth.analyze(res.problem, centre.gains)
    assert over_box.certified_decay_rate < 0.5 < centre.certified_decay_rate


def test_analyze_picks_the_certificate_from_the_problem():
    p = synth.Problem.paper()
    g = synth.Gains(1458.49, 619.567, 0.0203717)
    assert isinstance(synth.analyze(p, g).certificate, IntervalCertificate)
    assert isinstance(synth.analyze(load_problem(UNCERTAIN), g).certificate, BoxCertificate)


def test_expert_functions_refuse_what_they_cannot_honour():
    box = load_problem(UNCERTAIN)
    with pytest.raises(ParameterError, match=r"synthesize_interval cannot honour.*uncertainty.*"
                                             r"synth\.synthesize"):
        synthesize_interval(box)
    with pytest.raises(ParameterError, match="inner_synthesis cannot honour"):
        inner_synthesis(box)
    with pytest.raises(ParameterError, match="needs a problem with an \\[uncertainty\\]"):
        synthesize_box(synth.Problem.paper())


def test_select_method_names_every_reason():
    assert select_method(synth.Problem.paper()).name == "interval-nlp-exchange"
    assert select_method(load_problem(UNCERTAIN)).name == "box-scenario-nlp-exchange"
    assert len({m.name for m in METHODS}) == len(METHODS)
    with pytest.raises(ParameterError, match=r"synth\.Problem"):
        select_method("problems/paper_table1.toml")  # type: ignore[arg-type]


@pytest.mark.slow  # 6 s: K_min 0.3 % above Mgl escalates; the NaN guard itself is tested below
def test_moon_problem_is_not_reported_as_bad_input(tmp_path, capsys):
    """Defect 2: an internal NaN reached Gains and was reported as the user's input (exit 2)."""
    f = tmp_path / "moon.toml"
    f.write_text(MOON)
    code = main(["run", str(f), "--json", str(tmp_path / "out.json")])
    err = capsys.readouterr().err
    assert code in (0, 1), err
    assert "must be finite" not in err
    if code == 0:
        rec = json.loads((tmp_path / "out.json").read_text())
        cert = synth.certify_interval(synth.Robot(**{k: rec["robot"][k] for k in
                                                     ("M", "g", "l", "J1", "J2")}),
                                      synth.Gains(**rec["gains"]),
                                      synth.StiffnessInterval(**rec["stiffness"]))
        assert cert.decay_rate == rec["certified_decay_rate"] > 0


def test_nlp_never_builds_gains_from_a_nan_iterate():
    import numpy as np

    from synth.formulations.robust_nlp import NLPScaling, decay_nlp

    p = synth.Problem.paper()
    nlp = decay_nlp(1, max_iter=5)
    bad = synth.Gains(1.0, 1.0, 1.0)
    sol = nlp.solve(np.array([[1000.0, 490.0, 50.0, 0.3]]), bad, float("nan"),
                    scaling=NLPScaling.for_robot(p.robot, p.interval))
    assert sol.gains is None and sol.status.value == "failed"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "{p}", "--json", "{blocker}/sub/o.json"], "cannot create its folder"),
        (["analyze", "{p}", "--f1", "1", "--f2", "1", "--k", "1", "--json", "{tmp}"],
         "is a folder"),
        (["run", "{latin1}"], "not a UTF-8 text file"),
        (["run", "{huge}"], "at most 1e\\+15"),
        (["run", "{wide}"], "spans a factor"),
        (["analyze", "{p}", "--f1", "1", "--f2", "2"], "also give --k"),
        (["analyze", "{p}", "--gains", "{tmp}/missing.json"], "cannot read it"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    """Defect 3: tracebacks instead of messages, each checked before any solve."""
    (tmp_path / "blocker").write_text("a file, not a folder")
    (tmp_path / "latin1.toml").write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    base = (ROOT / "problems" / "paper_table1.toml").read_text()
    (tmp_path / "huge.toml").write_text(base.replace("K_max = 10000.0", "K_max = 1e308"))
    (tmp_path / "wide.toml").write_text(base.replace("K_max = 10000.0", "K_max = 1e14"))
    subs = {"p": str(ROOT / "problems" / "paper_table1.toml"), "tmp": str(tmp_path),
            "blocker": str(tmp_path / "blocker"), "latin1": str(tmp_path / "latin1.toml"),
            "huge": str(tmp_path / "huge.toml"), "wide": str(tmp_path / "wide.toml")}
    code = main([a.format(**subs) for a in argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("synth: error:") and err.count("\n") == 1
    assert pytest.importorskip("re").search(message, err), err


def test_json_folder_is_created(tmp_path):
    out = tmp_path / "new" / "dir" / "o.json"
    assert main(["analyze", str(ROOT / "problems" / "paper_table1.toml"), "--f1", "1458.49",
                 "--f2", "619.567", "--k", "0.0203717", "--json", str(out)]) == 0
    from synth.analysis.certificate import METHOD

    assert json.loads(out.read_text())["certificate"]["method"] == METHOD
