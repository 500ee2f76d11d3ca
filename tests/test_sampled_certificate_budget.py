"""The sampled-data decay certificate ends with the best bound it can prove, in bounded time.

On high-dimensional boxes (gain box, parameter box, lag intervals) the rigorous tests close to
the screened rate run out of resolution (undecided, not refuted). The certificate then
descends fast to rates it can prove and bisects upward with what is left of its piece budget
and CPU-time limit. The pathology is reproduced cheaply here on the paper's loop with a +-1 %
gain box by lowering the per-test piece caps below the 78 pieces its first test needs.
"""

from __future__ import annotations

import math

import pytest

import synth.analysis.sampled_certificate as sc
from synth.errors import ParameterError
from synth.model import Gains, Robot, StiffnessInterval
from synth.problem.implementation import Implementation

PAPER_GAINS = Gains(f1=1458.4923664146488, f2=619.5665559732105, k=0.020371711800873698)
IV = StiffnessInterval(1000.0, 10000.0)
FIVE = Implementation(0.005, 0.005)


def _cert(**kw: object) -> sc.SampledCertificate:
    return sc.certify_sampled(Robot.paper(), PAPER_GAINS, IV, FIVE, tolerance=0.01, **kw)


@pytest.fixture(scope="module")
def coarse() -> dict[str, sc.SampledCertificate]:
    """Per-test caps of 66 (first tests, bisection) and 70 pieces (descent): 64 initial pieces
    and a few splits, too few for the rates within about 2 % of the screened one."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sc, "_MAX_PIECES", 66)
        mp.setattr(sc, "_FIRST_PIECES", 66)
        mp.setattr(sc, "_DESCENT_PIECES", 70)
        return {"first": _cert(budget=66), "full": _cert(budget=400),
                "timed": _cert(budget=10**6, time_limit=0.05)}


def test_undecided_near_the_screened_rate_still_ends_with_a_proven_rate(
        coarse: dict[str, sc.SampledCertificate]) -> None:
    # the old schedule (steps 1e-6, 4e-6, ... below the screened rate) spent its whole budget
    # on undecided tests there: the first test alone shows it
    first = coarse["first"]
    assert first.decay_rate == -math.inf
    assert first.limited and first.pieces_total == 66
    assert "no claim" in first.claim
    cert = coarse["full"]
    dense = sc.sampled_regions_sample(Robot.paper(), PAPER_GAINS, IV, FIVE, tolerance=0.01,
                                      points=48)[0]
    assert math.isfinite(cert.decay_rate)
    assert 0.9 * cert.screened_rate < cert.decay_rate < dense
    assert cert.screened_rate <= dense + 1e-9 * dense
    assert cert.limited
    assert cert.decay_rate < cert.undecided_rate <= cert.screened_rate
    assert cert.claim.startswith(f"certified decay rate >= {cert.decay_rate:.6g} 1/s")
    assert "not a proof" in cert.claim


@pytest.mark.parametrize(("which", "budget"), [("first", 66), ("full", 400)])
def test_the_piece_budget_is_honoured(coarse: dict[str, sc.SampledCertificate], which: str,
                                      budget: int) -> None:
    cert = coarse[which]
    assert cert.budget == budget
    assert cert.pieces <= cert.pieces_total <= budget


def test_the_time_limit_is_honoured(coarse: dict[str, sc.SampledCertificate]) -> None:
    cert = coarse["timed"]
    # one piece may be begun before the limit and the screening is not interruptible: a
    # generous margin for a loaded machine, far below the unlimited cost
    assert cert.cpu_time <= 0.05 + 1.0
    assert cert.time_limit == 0.05
    assert cert.pieces_total < 400
    assert cert.limited


@pytest.fixture(scope="module")
def plain() -> sc.SampledCertificate:
    """The paper's loop at 5 ms + 5 ms: its first test passes."""
    return sc.certify_sampled(Robot.paper(), PAPER_GAINS, IV, FIVE, time_limit=None)


def test_a_first_test_that_passes_is_unchanged(plain: sc.SampledCertificate) -> None:
    # the shipped paths (paper_sampled_5ms, paper_deployed): one test, no descent
    cert = plain
    assert cert.time_limit == math.inf
    assert not cert.limited and cert.undecided_rate == math.inf
    assert cert.pieces_total == cert.pieces <= sc._FIRST_PIECES
    assert cert.screened_rate - cert.decay_rate == pytest.approx(
        1e-6 * max(1.0, cert.screened_rate), rel=1e-6, abs=0)
    assert cert.claim.startswith("certified decay rate >=") and "refuted" in cert.claim


@pytest.mark.parametrize(("key", "value"), [
    ("budget", 0), ("budget", -5), ("budget", 1.5), ("budget", True), ("budget", "100"),
    ("time_limit", 0.0), ("time_limit", -1.0), ("time_limit", math.nan), ("time_limit", True),
    ("time_limit", "30"),
])
def test_bad_caps_are_refused(key: str, value: object) -> None:
    with pytest.raises(ParameterError, match=key):
        _cert(**{key: value})


@pytest.mark.parametrize("which", ["damping", "frequency"])
def test_region_certificates_stop_at_their_time_limit(which: str) -> None:
    fn = sc.certify_sampled_damping if which == "damping" else sc.certify_sampled_frequency
    cert = fn(Robot.paper(), PAPER_GAINS, IV, FIVE, tolerance=0.01, time_limit=1e-3)
    # stopped after its first pieces: the worst bound over them, sound and short of the sample
    assert cert.boxes <= 16
    if cert.value is not None:
        assert (cert.value <= cert.sampled + 1e-12) if which == "damping" else (
            cert.value >= cert.sampled - 1e-9 * cert.sampled)
    with pytest.raises(ParameterError, match="time_limit"):
        fn(Robot.paper(), PAPER_GAINS, IV, FIVE, time_limit=-1.0)


def test_the_report_says_when_the_budget_stopped_the_tightening(
        coarse: dict[str, sc.SampledCertificate], plain: sc.SampledCertificate) -> None:
    from synth.report import sampled_data

    cert = coarse["full"]
    rec = sampled_data.certificate_keys(cert)
    assert rec["certificate"]["limited"] is True
    assert rec["certificate"]["pieces_total"] == cert.pieces_total
    text = "\n".join(sampled_data.certificate_lines(rec))
    assert f"certified >= {cert.decay_rate!r} 1/s" in text
    assert f"{cert.screened_rate!r} 1/s, not a proof" in text
    assert "not a proof" not in "\n".join(
        sampled_data.certificate_lines(sampled_data.certificate_keys(plain)))


def test_a_certificate_without_a_claim_is_lifted_by_the_root_discs() -> None:
    # one piece of budget: the ball test proves nothing on the paper's loop at 5 ms + 5 ms
    first = sc.certify_sampled(Robot.paper(), PAPER_GAINS, IV, FIVE, budget=1)
    assert first.decay_rate == -math.inf
    scope = sc.SampledScope.of(Robot.paper(), IV, FIVE)
    lifted = sc.lift_by_discs(scope, PAPER_GAINS, 0.0, first, budget=300)
    dense = sc.sampled_regions_sample(Robot.paper(), PAPER_GAINS, IV, FIVE, points=257)[0]
    full = sc.certify_sampled(Robot.paper(), PAPER_GAINS, IV, FIVE)
    assert lifted.method == sc.METHOD_DISC_DECAY
    # below the ball test's refuted rate and the dense worst case, within 0.1 % of them
    assert 0.999 * full.decay_rate <= lifted.decay_rate <= min(full.refuted_rate, dense)
    assert lifted.pieces_total > first.pieces_total
    assert lifted.claim.startswith("certified decay rate >=")
    # a certificate with a claim is returned as it is
    assert sc.lift_by_discs(scope, PAPER_GAINS, 0.0, full) is full
