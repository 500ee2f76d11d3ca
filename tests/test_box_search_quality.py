"""The box method's proof search (:func:`synth.synthesis.box.prove_best`).

The SOS step of the box certificate succeeds or fails at the level of the conic solver's
accuracy, so gains equal to eight digits can be proven at quite different rates. Where the proof
of the best gains leaves more than ``PROOF_GAP`` of the sampled worst case on the table, the box
method certifies a few equivalent gains and keeps the best proven. These tests replace the
certificate by a table of proven rates (fast), and check the rules: no extra proof when the gap
is small, the best proven rate wins, never a lower one, at most ``tries`` extra proofs, and the
result is always proven for the gains it reports.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

import synth
from synth.formulations.robust_nlp import NLPSolution
from synth.model.parameters import Gains
from synth.status import SolverStatus
from synth.synthesis import box
from synth.synthesis.exchange import Candidate, Evaluation

ROOT = Path(__file__).resolve().parents[1]
GAINS = Gains(1828.2819184053226, 798.690903988772, 0.011233812257994594)


@dataclass(frozen=True)
class _Cert:
    sampled_decay_rate: float


@dataclass(frozen=True)
class _Analysis:
    gains: Gains
    certified_decay_rate: float
    certificate: _Cert

    @property
    def robustly_stable(self) -> bool:
        return self.certified_decay_rate > 0


@pytest.fixture(scope="module")
def problem():
    return synth.load_problem(ROOT / "problems" / "paper_uncertain.toml")


def _candidate(g: Gains, rate: float) -> Candidate:
    sol = NLPSolution(gains=g, decay_rate=rate, status=SolverStatus.SOLVED,
                      return_status="Solve_Succeeded", iterations=1)
    return Candidate(sol, Evaluation(rate, None), ())


def _run(problem, monkeypatch, proven: list[float], first: float, sampled: float = 2.0,
         **kw):
    """prove_best with the certificate replaced: the k-th extra proof gives proven[k]."""
    calls: list[Gains] = []

    def fake_analyze(_problem, gains, *, regions):
        calls.append(gains)
        return _Analysis(gains, proven[len(calls) - 1], _Cert(sampled))

    class _Bx:
        def evaluate(self, gains):
            return Evaluation(sampled, None)

    monkeypatch.setattr(box, "analyze", fake_analyze)
    best = _candidate(GAINS, sampled)
    first_analysis = _Analysis(GAINS, first, _Cert(sampled))
    out, analysis, tries = box.prove_best(problem, _Bx(), [best], best, first_analysis, **kw)
    return out, analysis, tries, calls


def test_no_extra_proof_when_the_gap_is_small(problem, monkeypatch):
    out, analysis, tries, calls = _run(problem, monkeypatch, [], first=2.0 * (1 - 1e-3))
    assert tries == 0 and calls == [] and out.gains == GAINS
    assert analysis.certified_decay_rate == pytest.approx(2.0 * (1 - 1e-3), rel=0, abs=0)


def test_best_proven_wins_and_search_stops_within_the_gap(problem, monkeypatch):
    # first proof 1.4 of 2.0 sampled; extra proofs 1.2 (worse), 1.99 (within the gap): stop
    out, analysis, tries, calls = _run(problem, monkeypatch, [1.2, 1.99, 1.5], first=1.4)
    assert tries == 2 and len(calls) == 2
    assert analysis.certified_decay_rate == pytest.approx(1.99, rel=1e-15)
    assert out.gains == calls[1] == analysis.gains  # proven for the gains it reports
    assert out.gains != GAINS
    assert out.gains.as_tuple() == pytest.approx(GAINS.as_tuple(), rel=1e-7)  # equivalent


def test_never_lower_and_at_most_tries(problem, monkeypatch):
    out, analysis, tries, calls = _run(problem, monkeypatch, [0.5, 0.9, 1.0, 0.1], first=1.4,
                                       tries=2)
    assert tries == 2 and len(calls) == 2
    assert out.gains == GAINS
    assert analysis.certified_decay_rate == pytest.approx(1.4, rel=0, abs=0)


def test_distinct_gains_only(problem, monkeypatch):
    _, _, tries, calls = _run(problem, monkeypatch, [0.0] * 8, first=1.0)
    assert tries == len(calls) == len({c.as_tuple() for c in calls})
    assert GAINS not in calls
