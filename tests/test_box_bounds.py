"""Gain ranges in the box synthesis: met exactly, with the box certificate on the gains given."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

import synth
from synth.problem import GainBounds, load_problem

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("bounds", [GainBounds(f2_max=700.0), GainBounds(k_max=0.01)])
def test_box_synthesis_meets_active_bounds(bounds):
    problem = load_problem(ROOT / "problems" / "paper_uncertain.toml")
    free = synth.synthesize_box(problem)
    assert not bounds.contains(free.gains)  # the range cuts the free answer
    res = synth.synthesize_box(replace(problem, bounds=bounds))
    assert bounds.contains(res.gains)
    assert res.certified_decay_rate > 0
    assert res.certified_decay_rate <= free.sampled_decay_rate * (1 + 1e-9)
