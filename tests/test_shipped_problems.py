"""Every shipped problem keeps its certified numbers through the redesigns.

``tests/data/shipped_numbers.json`` holds what ``synth run --json`` printed for each file of
problems/ before the loop object (commit 4d4b102): the gains, the certified decay rate, worst
damping, largest |s|, fragility and, for sampled data, the sampled-data rate. Certifying those
same gains today must give the same numbers to 1e-9 relative; synthesizing again must reach at
least the same decay rate (minus 1e-9 relative).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import synth
from synth.model.parameters import Gains

ROOT = Path(__file__).resolve().parents[1]
NUMBERS = json.loads((ROOT / "tests" / "data" / "shipped_numbers.json").read_text())
RTOL = 1e-9


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= RTOL * max(abs(a), abs(b), 1e-300)


SLOW_ANALYSIS = {"paper_sampled_5ms"}  # analyze also brackets the largest stable period


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_ANALYSIS
                                  else n for n in sorted(NUMBERS)])
def test_certified_numbers_of_the_shipped_gains_are_unchanged(name):
    ref = NUMBERS[name]
    problem = synth.load_problem(ROOT / "problems" / f"{name}.toml")
    gains = Gains(**ref["gains"])
    a = synth.analyze(problem, gains)
    assert _close(a.certified_decay_rate, ref["certified_decay_rate"]), (
        a.certified_decay_rate, ref["certified_decay_rate"])
    if "certified_min_damping" in ref:
        assert a.regions is not None
        assert _close(a.regions.damping.value, ref["certified_min_damping"])
        assert _close(a.regions.frequency.value, ref["certified_max_frequency"])
        got = [c.value for c in a.regions.fragility]
        assert all(_close(x, y) for x, y in zip(got, ref["fragility"], strict=True)), got
    if "sampled_certified_decay_rate" in ref:
        assert _close(a.sampled.certified_decay_rate, ref["sampled_certified_decay_rate"])


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(NUMBERS))
def test_synthesis_of_the_shipped_problems_is_no_worse(name):
    ref = NUMBERS[name]
    problem = synth.load_problem(ROOT / "problems" / f"{name}.toml")
    result = synth.synthesize(problem)
    assert result.certified_decay_rate >= ref["certified_decay_rate"] * (1 - RTOL)


def test_sampled_rate_of_the_shipped_gains_is_unchanged():
    from synth.analysis.sampled_certificate import certify_sampled

    ref = NUMBERS["paper_sampled_5ms"]
    problem = synth.load_problem(ROOT / "problems" / "paper_sampled_5ms.toml")
    cert = certify_sampled(problem.robot, Gains(**ref["gains"]), problem.interval,
                           problem.implementation)
    assert _close(cert.decay_rate, ref["sampled_certified_decay_rate"])
