"""Sampled-data synthesis, synth.analyze, the records, the CLI, studies and the report section
for problems with an [implementation] table."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import synth
from synth.errors import ParameterError, ProblemFileError
from synth.model import Gains
from synth.problem import Problem, load_problem
from synth.problem.implementation import Implementation
from synth.problem.uncertainty import UncertaintyBox
from synth.report.summary import analysis_record, format_record, synthesis_record
from synth.studies.spec import study_from_dict
from tests.test_cli import ROOT, synth_cli
from tests.test_sampled import PAPER_GAINS, _mp_rate

SAMPLED_FILE = ROOT / "problems" / "paper_sampled_5ms.toml"
KEYS = ("period", "delay", "certified_decay_rate", "continuous_design_decay_rate",
        "max_stable_period")


@pytest.fixture(scope="module")
def sampled_result():
    return synth.synthesize(load_problem(SAMPLED_FILE))


def test_synthesis_beats_the_continuous_design_at_5ms(sampled_result):
    res = sampled_result
    assert res.method == "sampled-nlp-exchange"
    assert res.converged
    s = res.analysis.sampled
    assert s is not None and s.implementation == Implementation(0.005, 0.005)
    assert res.certified_decay_rate == s.certified_decay_rate
    assert res.continuous_design.decay_rate == pytest.approx(2.200, abs=1e-3)
    assert res.certified_decay_rate >= 1.2 * 2.20
    # the certificate is of exactly the returned gains, and never above 50-digit eigenvalues
    assert res.certificate.gains == res.gains
    Ks = [1000.0, res.certificate.worst_case_K, *np.linspace(1000.0, 10000.0, 6)]
    assert res.certified_decay_rate <= min(_mp_rate(res.problem.robot, res.gains, K, 0.005,
                                                    0.005) for K in Ks)


def test_synthesis_record_carries_sampled_data(sampled_result):
    rec = synthesis_record(sampled_result)
    sd = rec["sampled_data"]
    for key in KEYS:
        assert key in sd
    assert sd["certified_decay_rate"] == sampled_result.certified_decay_rate
    assert 0.005 < sd["max_stable_period"] < sd["max_stable_period_refuted"]
    text = format_record(rec)
    assert "sampled-data: T = 0.005 s" in text
    assert "continuous design run at this period" in text
    json.dumps(rec, allow_nan=True)


def test_analyze_certifies_given_gains_at_the_period():
    p = load_problem(SAMPLED_FILE)
    a = synth.analyze(p, PAPER_GAINS)
    assert a.sampled is not None
    assert a.certified_decay_rate == pytest.approx(2.2002, abs=1e-3)
    assert a.sampled.continuous_certificate.decay_rate == pytest.approx(3.1264, abs=1e-3)
    rec = analysis_record(a)
    assert set(KEYS) - {"continuous_design_decay_rate"} <= set(rec["sampled_data"])
    assert "continuous_design_decay_rate" not in rec["sampled_data"]  # analyze is pure
    assert rec["certificate"]["method"] == a.certificate.method


def test_analyze_certifies_implementation_with_uncertainty():
    p = Problem.paper().with_interval(1000.0, 2000.0)
    box = UncertaintyBox(M=(48.0, 52.0), g=(9.8, 9.8), l=(1.0, 1.0), J1=(50.0, 50.0),
                         J2=(0.3, 0.3))
    p = replace(p, robot=box.nominal(), uncertainty=box,
                implementation=Implementation(0.005))
    a = synth.analyze(p, PAPER_GAINS, regions=False)
    assert a.certificate.ranges == (("M", 48.0, 52.0),)
    assert 0.0 < a.certified_decay_rate <= min(
        _mp_rate(r, PAPER_GAINS, K, 0.005, 0.0) for r in box.vertex_robots()
        for K in (1000.0, a.certificate.worst_case_K, 2000.0))
    assert "M in [48, 52]" in a.sampled.scope_text


def test_cli_analyze_prints_and_writes_sampled_data(tmp_path):
    out = synth_cli("analyze", str(SAMPLED_FILE), "--f1", repr(PAPER_GAINS.f1), "--f2",
                    repr(PAPER_GAINS.f2), "--k", repr(PAPER_GAINS.k), "--json",
                    str(tmp_path / "a.json"))
    assert out.returncode == 0, out.stderr
    assert "sampled-data" in out.stdout
    rec = json.loads((tmp_path / "a.json").read_text())
    assert set(KEYS) <= set(rec["sampled_data"])


def test_studies_vary_period_and_delay():
    data = {"mode": "evaluate", "robot": {"M": 50.0, "g": 9.8, "l": 1.0, "J1": 50.0, "J2": 0.3},
            "stiffness": {"K_min": 1000.0, "K_max": 10000.0},
            "gains": dict(zip(("f1", "f2", "k"), PAPER_GAINS.as_tuple(), strict=True)),
            "grid": {"period": [0.001, 0.005], "delay": [0.0, 0.001]}}
    spec = study_from_dict(data)
    assert [(c.period, c.delay) for c in spec.cases] == [
        (0.001, 0.0), (0.001, 0.001), (0.005, 0.0), (0.005, 0.001)]
    with pytest.raises(ProblemFileError, match="needs a period"):
        study_from_dict({**data, "grid": {"delay": [0.0, 0.001]}})
    cont = study_from_dict({**data, "grid": {"K_max": [5000.0]}})
    assert np.isnan(cont.cases[0].period)
    sampled = study_from_dict({**data, "implementation": {"period": 0.002},
                               "grid": {"K_max": [5000.0]}})
    assert sampled.cases[0].period == 0.002 and sampled.cases[0].delay == 0.0


def test_study_runner_runs_a_sampled_case():
    from synth.studies.runner import ChunkTask, run_chunk

    task = ChunkTask("evaluate", False, synth.Problem.paper(), PAPER_GAINS.as_tuple(),
                     ((0, 50.0, 9.8, 1.0, 50.0, 0.3, 1000.0, 10000.0, 0.005, 0.01),))
    row = run_chunk(task)[0]
    assert row["status"] == "invalid" and "delay" in row["error"]


@pytest.mark.slow  # long (a whole report or synthesis); runs with -m slow
def test_report_section_plots_rate_against_period(tmp_path, sampled_result):
    from synth.report.sampled_data import SECTION_ID, sampled_data_section

    sec = sampled_data_section(sampled_result.problem, tmp_path, periods=(0.005,))
    assert sec.title == "Sampled-data implementation"
    assert (tmp_path / sec.images[0][0]).is_file()
    assert "| 5 |" in sec.markdown
    assert getattr(sec, "id", SECTION_ID) == SECTION_ID


def test_gains_type_checked():
    with pytest.raises(ParameterError):
        synth.analyze(load_problem(SAMPLED_FILE), (1.0, 2.0, 3.0))
    assert Gains(*PAPER_GAINS.as_tuple()) == PAPER_GAINS
