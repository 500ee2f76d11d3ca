"""The rate search of the box certificate: non-monotone success, inaccurate solver solutions.

The SOS step ends with a solver status that depends on the rate in no monotone way, so the
search keeps the best exactly proven rate seen anywhere (``certify_box``'s escalation), lets every
solution the solver returns go to the exact re-check, and reports nothing the re-check refused.
The search tests replace ``_check`` (one shift test) by a known answer, so they run no solver.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from synth.analysis import box_certificate as cc
from synth.analysis import box_sampling as bs
from synth.formulations import sos_program
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.problem.uncertainty import UncertaintyBox

GAINS = Gains(f1=1458.49, f2=619.567, k=0.0203717)
IV = StiffnessInterval(1000.0, 10000.0)


def _box() -> UncertaintyBox:
    return UncertaintyBox.from_robot(Robot.paper(), M=(48.0, 52.0))


def _tops() -> tuple[float, float]:
    """(vertex/centre sampled rate, the escalation's starting rate)."""
    box = _box()
    sampled, _ = bs.sampled_box_decay(box, IV, GAINS)
    grid, _ = bs.sampled_box_decay(box, IV, GAINS, grid=cc.ESCALATION_GRID)
    return sampled, min(sampled, grid, box.foot_mode_bound(IV))


def _fake_check(passes_float, passes_exact, calls):
    """A ``_check`` whose answer is a known function of the rate (one solve per call)."""

    def check(box, interval, gains, a, order, *, exact):
        calls.append((a, exact))
        ok = passes_exact(a) if exact else passes_float(a)
        return (ok, "" if ok else "fake refusal", 1.0 if ok else -1.0, 0.0, 1)

    return check


@pytest.mark.parametrize("exact_window", [True, False])
def test_non_monotone_success_keeps_the_best_proven_rate(monkeypatch, exact_window):
    sampled, top = _tops()
    lo_window, hi_window = 0.96 * top, 0.99 * top

    def low(a):
        return a <= 0.5 * sampled

    def window(a):
        return low(a) or lo_window <= a <= hi_window

    calls: list = []
    monkeypatch.setattr(cc, "_check", _fake_check(window, window if exact_window else low,
                                                  calls))
    cert = cc.certify_box(_box(), GAINS, IV)
    # The bisection alone (escalation off) stops in the low region: 0.95 and 0.75 of the
    # sampled rate are refused, so it assumes nothing above them passes.
    calls_off: list = []
    monkeypatch.setattr(cc, "_check", _fake_check(window, window if exact_window else low,
                                                  calls_off))
    off = cc.certify_box(_box(), GAINS, IV, escalation_solves=0)
    assert off.certified
    assert off.decay_rate == pytest.approx(0.5 * sampled, rel=1e-5, abs=0)
    assert cert.certified
    if exact_window:  # the escalation finds the window, up to its tolerance
        assert lo_window <= cert.decay_rate <= hi_window
        assert cert.decay_rate >= hi_window - 2 * cc.ESCALATION_RTOL * top
    else:  # the window fails the exact test: the bisection's answer stands
        assert cert.decay_rate == off.decay_rate
    # every reported rate passed the exact test; the solves are bounded as documented
    assert (cert.decay_rate, True) in calls
    assert cert.solves == len(calls)
    assert cert.solves - off.solves <= cc.ESCALATION_SOLVES + 3


def test_escalation_is_not_run_when_the_bisection_is_close(monkeypatch):
    _, top = _tops()
    calls: list = []

    def below(a):
        return a <= 0.999 * top

    monkeypatch.setattr(cc, "_check", _fake_check(below, below, calls))
    cert = cc.certify_box(_box(), GAINS, IV)
    calls_off: list = []
    monkeypatch.setattr(cc, "_check", _fake_check(below, below, calls_off))
    off = cc.certify_box(_box(), GAINS, IV, escalation_solves=0)
    assert cert.decay_rate == off.decay_rate
    assert calls == calls_off


def test_escalation_finds_a_rate_when_the_bisection_proves_none(monkeypatch):
    sampled, top = _tops()

    def window(a):  # nothing passes below: the downward steps find no rate
        return 0.9 * top <= a <= 0.995 * top and not (0.945 * sampled < a < 0.955 * sampled)

    calls: list = []
    monkeypatch.setattr(cc, "_check", _fake_check(window, window, calls))
    cert = cc.certify_box(_box(), GAINS, IV)
    assert cert.certified
    assert window(cert.decay_rate) and (cert.decay_rate, True) in calls
    monkeypatch.setattr(cc, "_check", _fake_check(window, window, []))
    assert not cc.certify_box(_box(), GAINS, IV, escalation_solves=0).certified


def test_nothing_passes_nothing_is_certified(monkeypatch):
    calls: list = []
    monkeypatch.setattr(cc, "_check", _fake_check(lambda a: False, lambda a: False, calls))
    cert = cc.certify_box(_box(), GAINS, IV)
    assert not cert.certified and math.isnan(cert.decay_rate)
    assert "fake refusal" in cert.reason
    assert cert.solves == len(calls) <= 12 + cc.ESCALATION_SOLVES


def _inaccurate(monkeypatch):
    """Every real solve reports ``optimal_inaccurate`` (its values kept)."""
    original = sos_program._run_solver

    def run(problem):
        original(problem)
        return "optimal_inaccurate"

    monkeypatch.setattr(sos_program, "_run_solver", run)


def test_inaccurate_solution_goes_to_the_exact_recheck(monkeypatch):
    ref = cc.certify_box(_box(), GAINS, IV, rtol=1e-3)
    _inaccurate(monkeypatch)
    cert = cc.certify_box(_box(), GAINS, IV, rtol=1e-3)
    assert ref.certified and cert.certified
    assert cert.decay_rate == pytest.approx(ref.decay_rate, rel=1e-12, abs=0)


def test_inaccurate_solution_that_fails_the_recheck_is_refused(monkeypatch):
    _inaccurate(monkeypatch)
    original = cc.solve_sos
    statuses = []

    def corrupt(d3, order):
        status, proof, reason = original(d3, order)
        statuses.append(status)
        if proof is None:
            return status, proof, reason
        grams = list(proof.grams)
        grams[0] = grams[0] - 10.0 * np.eye(grams[0].shape[0])  # indefinite
        return status, replace(proof, grams=tuple(grams)), reason

    monkeypatch.setattr(cc, "solve_sos", corrupt)
    cert = cc.certify_box(_box(), GAINS, IV)
    assert set(statuses) == {"optimal_inaccurate"}
    assert not cert.certified and math.isnan(cert.decay_rate)
    assert "re-check failed" in cert.reason


def test_a_status_without_values_is_no_candidate(monkeypatch):
    # Values left by an earlier solve of the cached program are never taken for this one.
    cc.certify_box(_box(), GAINS, IV)
    monkeypatch.setattr(sos_program, "_run_solver", lambda problem: "optimal_inaccurate")
    cert = cc.certify_box(_box(), GAINS, IV)
    assert not cert.certified
    assert "no solution" in cert.reason
