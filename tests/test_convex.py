"""Convex certificates over parameter boxes, the SPR inner approximation and box synthesis."""

from __future__ import annotations

import json
import math
import random
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synth.analysis import box_certificate as cc
from synth.analysis import box_sampling as bs
from synth.analysis.certificate import certify_interval
from synth.analysis.decay import nominal_optimum
from synth.errors import InfeasibleIntervalError, ParameterError, ProblemFileError
from synth.formulations import sos_program
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.polynomials import closed_loop_coefficients, hurwitz_minor, shift_coefficients
from synth.problem import Problem, problem_from_dict
from synth.problem.uncertainty import UncertaintyBox
from tests.conftest import random_problem

PAPER_GAINS = Gains(f1=1458.49, f2=619.567, k=0.0203717)
PAPER_IV = StiffnessInterval(1000.0, 10000.0)


def _dense_min(box: UncertaintyBox, iv: StiffnessInterval, gains: Gains, n: int = 4000) -> float:
    rate, _ = bs.sampled_box_decay(box, iv, gains, samples=n, grid=9, seed=1)
    return rate


# ----------------------------------------------------------------------------- tables
ROBOT = {"M": 50.0, "g": 9.8, "l": 1.0, "J1": 50.0, "J2": 0.3}


def _data(robot: dict, unc: dict | None) -> dict:
    data = {"robot": robot, "stiffness": {"K_min": 1000.0, "K_max": 10000.0}}
    if unc is not None:
        data["uncertainty"] = unc
    return data


def test_uncertainty_table_parses_to_box_and_centre():
    robot = {k: v for k, v in ROBOT.items() if k not in ("M", "l")}
    p = problem_from_dict(_data(robot, {"M": [45.0, 55.0], "l": [0.95, 1.05]}))
    assert p.uncertainty is not None
    assert p.uncertainty.M == (45.0, 55.0) and p.uncertainty.g == (9.8, 9.8)
    assert p.robot.M == pytest.approx(50.0, rel=0, abs=1e-12)
    assert p.uncertainty.uncertain == ("M", "l")
    assert p.uncertainty.coordinates(p.interval) == ("K", "Mgl")
    assert p.uncertainty.Mgl == pytest.approx((45 * 9.8 * 0.95, 55 * 9.8 * 1.05), rel=1e-15)


@pytest.mark.parametrize(
    ("robot", "unc", "error", "words"),
    [
        (ROBOT, {"M": [45.0, 55.0]}, ProblemFileError, "both in [robot]"),
        ({k: v for k, v in ROBOT.items() if k != "M"}, {"M": [55.0, 45.0]}, ParameterError,
         "inverted"),
        ({k: v for k, v in ROBOT.items() if k != "M"}, {"M": [50.0, 50.0]}, ParameterError,
         "empty"),
        ({k: v for k, v in ROBOT.items() if k != "M"}, {"M": 50.0}, ParameterError,
         "interval [lo, hi]"),
        ({k: v for k, v in ROBOT.items() if k != "M"}, {"M": [1.0, 2.0, 3.0]}, ParameterError,
         "interval [lo, hi]"),
        ({k: v for k, v in ROBOT.items() if k != "M"}, {"M": ["a", 2.0]}, ParameterError,
         "must be a number"),
        ({k: v for k, v in ROBOT.items() if k != "M"}, {"M": [-1.0, 2.0]}, ParameterError,
         "above zero"),
        ({k: v for k, v in ROBOT.items() if k != "M"}, {"K": [1.0, 2.0]}, ProblemFileError,
         "unknown key"),
        ({k: v for k, v in ROBOT.items() if k != "M"}, {}, ProblemFileError, "empty"),
        ({k: v for k, v in ROBOT.items() if k not in ("M", "l")}, {"M": [45.0, 55.0]},
         ProblemFileError, "missing parameter 'l'"),
        ({k: v for k, v in ROBOT.items() if k != "M"}, {"M": [45.0, 120.0]},
         InfeasibleIntervalError, "largest Mgl"),
    ],
)
def test_bad_uncertainty_tables(robot, unc, error, words):
    with pytest.raises(error) as info:
        problem_from_dict(_data(robot, unc))
    assert words in str(info.value)


def test_robot_table_still_requires_everything_without_uncertainty():
    with pytest.raises(ProblemFileError, match="missing key 'M'"):
        problem_from_dict(_data({k: v for k, v in ROBOT.items() if k != "M"}, None))


def test_problem_rejects_robot_outside_box():
    box = UncertaintyBox.from_robot(Robot.paper(), M=(40.0, 45.0))
    with pytest.raises(ParameterError, match="outside its uncertainty box"):
        Problem(Robot.paper(), PAPER_IV, uncertainty=box)


# ----------------------------------------------------------------------------- polynomials
@pytest.mark.parametrize("a", [0.0, 1.3, 2.9])
def test_box_polynomials_match_the_model_at_vertices(a):
    box = UncertaintyBox.from_robot(Robot.paper(), M=(45.0, 55.0), J1=(45.0, 55.0))
    coords, qs, d3 = cc.box_polynomials(box, PAPER_GAINS, PAPER_IV, a)
    coords_x, _, d3_x = cc.box_polynomials(box, PAPER_GAINS, PAPER_IV, a, exact=True)
    assert coords == coords_x == ("K", "Mgl", "J1")
    w0, J0 = box.foot_mode_bound(PAPER_IV), box.J[1]
    g = PAPER_GAINS
    for v in bs.unit_vertices(3):
        K, Mgl, J1, J2 = bs.box_points(box, PAPER_IV, np.array([v], float), coords)[0]
        J = J1 + J2
        c = closed_loop_coefficients(Mgl, J, J1, g.k * g.f1, g.k * g.f2, g.k, K)
        q = shift_coefficients(*c, a)
        scaled = [J / J0] + [J * q[i] / (J0 * w0 ** (i + 1)) for i in range(4)]
        got = [p.at_vertex(v) for p in qs]
        np.testing.assert_allclose(got, scaled, rtol=1e-10, atol=1e-9)
        # Hurwitz minor of the non-monic quartic; monic when J = J0 (then hurwitz_minor).
        d3_model = (scaled[1] * scaled[2] * scaled[3] - scaled[0] * scaled[3] ** 2
                    - scaled[1] ** 2 * scaled[4])
        if scaled[0] == 1.0:
            assert d3_model == pytest.approx(hurwitz_minor(*scaled[1:]), rel=1e-12)
        assert d3.at_vertex(v) == pytest.approx(d3_model, rel=1e-9, abs=1e-9)
        assert float(d3_x.at_vertex(v)) == pytest.approx(d3_model, rel=1e-9, abs=1e-9)


# ----------------------------------------------------------------------------- K only
@pytest.mark.parametrize("seed", range(6))
def test_k_only_convex_never_above_exact(seed):
    rng = random.Random(seed)
    prob = random_problem(rng, max_ratio=10.0)
    K = prob.interval.K_min * rng.uniform(1.0, 2.0)
    gains = nominal_optimum(prob.robot, K)
    gains = Gains(gains.f1 * rng.uniform(0.9, 1.1), gains.f2 * rng.uniform(0.9, 1.1), gains.k)
    exact = certify_interval(prob.robot, gains, prob.interval)
    box = UncertaintyBox.from_robot(prob.robot)
    cert = cc.certify_box(box, gains, prob.interval)
    if not exact.robustly_stable and not cert.certified:
        return
    assert cert.certified
    assert cert.decay_rate < exact.refuted_rate
    assert cert.decay_rate <= exact.decay_rate + 1e-12 * exact.upper_bound
    # K alone: Lukacs makes the SOS step exact; only the bisection tolerance is lost.
    assert cert.decay_rate >= exact.decay_rate - 1e-4 * exact.upper_bound


def test_k_only_paper_case_conservatism_is_tiny():
    exact = certify_interval(Robot.paper(), PAPER_GAINS, PAPER_IV)
    cert = cc.certify_box(UncertaintyBox.from_robot(Robot.paper()), PAPER_GAINS, PAPER_IV)
    assert cert.certified and cert.method == cc.METHOD
    rel = (exact.decay_rate - cert.decay_rate) / exact.decay_rate
    assert 0.0 <= rel < 1e-4


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    f1s=st.floats(0.7, 1.4), f2s=st.floats(0.7, 1.4), ks=st.floats(0.5, 1.5),
    m_lo=st.floats(40.0, 50.0), m_w=st.floats(0.5, 10.0), k_hi=st.floats(1500.0, 12000.0),
)
def test_two_parameter_certificate_is_sound(f1s, f2s, ks, m_lo, m_w, k_hi):
    robot = Robot.paper()
    gains = Gains(PAPER_GAINS.f1 * f1s, PAPER_GAINS.f2 * f2s, PAPER_GAINS.k * ks)
    box = UncertaintyBox.from_robot(robot, M=(m_lo, m_lo + m_w))
    iv = StiffnessInterval(1000.0, k_hi)
    cert = cc.certify_box(box, gains, iv)
    dense = _dense_min(box, iv, gains, n=1500)
    if cert.certified:
        assert cert.decay_rate <= dense + 1e-9 * cert.upper_bound


# ----------------------------------------------------------------------------- refusals
def test_refuses_gains_a_dense_sample_shows_failing():
    # f1 = 1200 meets Eq. 20 for the nominal robot but not for the heaviest, tallest one.
    robot = Robot.paper()
    gains = Gains(1200.0, PAPER_GAINS.f2, PAPER_GAINS.k)
    box = UncertaintyBox.from_robot(robot, M=(45.0, 55.0), l=(0.95, 1.05))
    dense = _dense_min(box, PAPER_IV, gains)
    assert dense < 0.0
    cert = cc.certify_box(box, gains, PAPER_IV)
    assert not cert.robustly_stable
    assert not cert.certified or cert.decay_rate <= dense


def test_infeasible_box_is_refused():
    box = UncertaintyBox.from_robot(Robot.paper(), M=(45.0, 120.0))
    with pytest.raises(InfeasibleIntervalError, match="largest Mgl"):
        cc.certify_box(box, PAPER_GAINS, PAPER_IV)


# ----------------------------------------------------------------------------- known answers
@pytest.mark.parametrize("K", [1200.0, 3000.0])
def test_tiny_box_matches_point_decay(K):
    robot = Robot.paper()
    gains = nominal_optimum(robot, K)
    gains = Gains(gains.f1 * 1.05, gains.f2 * 0.97, gains.k)
    box = UncertaintyBox.from_robot(robot, M=(50.0, 50.0 + 1e-6))
    iv = StiffnessInterval(K, K * (1 + 1e-9))
    point = float(bs.point_decay_rates(gains, np.array([[K, robot.Mgl, robot.J1, robot.J2]]))[0])
    cert = cc.certify_box(box, gains, iv)
    assert cert.certified
    assert cert.decay_rate <= point + 1e-6
    assert cert.decay_rate == pytest.approx(point, rel=1e-3, abs=0)


def test_mass_box_against_exact_slices():
    robot = Robot.paper()
    box = UncertaintyBox.from_robot(robot, M=(48.0, 52.0))
    cert = cc.certify_box(box, PAPER_GAINS, PAPER_IV)
    slices = [certify_interval(replace(robot, M=m), PAPER_GAINS, PAPER_IV).refuted_rate
              for m in np.linspace(48.0, 52.0, 21)]
    assert cert.certified
    assert cert.decay_rate < min(slices)
    assert cert.decay_rate >= min(slices) * (1 - 1e-3)


def test_fixed_box_has_no_sos_step():
    box = UncertaintyBox.from_robot(Robot.paper())
    iv = StiffnessInterval(3000.0, 3000.0)
    gains = nominal_optimum(Robot.paper(), 2900.0)
    cert = cc.certify_box(box, gains, iv)
    exact = certify_interval(Robot.paper(), gains, iv)
    assert cert.coordinates == ()
    assert cert.certified and exact.decay_rate - 1e-5 <= cert.decay_rate <= exact.refuted_rate


# ----------------------------------------------------------------------------- status handling
def _box2() -> UncertaintyBox:
    return UncertaintyBox.from_robot(Robot.paper(), M=(48.0, 52.0))


@pytest.mark.parametrize("status", ["optimal_inaccurate", "infeasible", "unbounded",
                                    "infeasible_inaccurate", "user_limit"])
def test_non_optimal_status_is_not_certified(monkeypatch, status):
    # The fake runs no solve, so there are no values: whatever the status, no candidate (a
    # status with values goes to the exact re-check: tests/test_box_certificate_search.py).
    def fake(problem):
        return status

    monkeypatch.setattr(sos_program, "_run_solver", fake)
    cert = cc.certify_box(_box2(), PAPER_GAINS, PAPER_IV)
    assert not cert.certified and math.isnan(cert.decay_rate)
    assert status in cert.reason


def test_solver_error_is_not_certified(monkeypatch):
    import cvxpy as cp

    def fail(problem):
        raise cp.error.SolverError("simulated failure")

    monkeypatch.setattr(sos_program, "_run_solver", fail)
    cert = cc.certify_box(_box2(), PAPER_GAINS, PAPER_IV)
    assert not cert.certified and "simulated failure" in cert.reason


@pytest.mark.parametrize("corruption", ["identity", "gram"])
def test_failed_recheck_is_not_certified(monkeypatch, corruption):
    original = cc.solve_sos

    def corrupt(d3, order):
        status, proof, reason = original(d3, order)
        if proof is None:
            return status, proof, reason
        grams = list(proof.grams)
        m = grams[0].shape[0]
        if corruption == "identity":  # still PSD, but the polynomial identity breaks
            grams[0] = grams[0] + np.ones((m, m))
        else:  # an indefinite Gram matrix
            grams[0] = grams[0] - 10.0 * np.eye(m)
        proof = replace(proof, grams=tuple(grams))
        return status, proof, reason

    monkeypatch.setattr(cc, "solve_sos", corrupt)
    cert = cc.certify_box(_box2(), PAPER_GAINS, PAPER_IV)
    assert not cert.certified
    assert "re-check failed" in cert.reason


def test_shifting_gamma_alone_leaves_the_proof_valid():
    # The re-check bounds D3 by gamma minus the residual, so moving gamma moves both.
    coords, _, d3 = cc.box_polynomials(_box2(), PAPER_GAINS, PAPER_IV, 2.0)
    _, proof, _ = cc.solve_sos(d3, 1)
    ok1, b1, _ = cc._verify(d3, proof, len(coords), 1, exact=True)
    ok2, b2, _ = cc._verify(d3, replace(proof, gamma=proof.gamma + 1.0), len(coords), 1,
                            exact=True)
    assert ok1 and ok2 and b2 == pytest.approx(b1, rel=1e-9, abs=1e-12)


def test_recheck_bound_is_a_true_lower_bound():
    box = _box2()
    a = 2.0
    coords, _, d3 = cc.box_polynomials(box, PAPER_GAINS, PAPER_IV, a)
    status, proof, _ = cc.solve_sos(d3, 1)
    assert status == "optimal"
    ok, bound, resid = cc._verify(
        cc.box_polynomials(box, PAPER_GAINS, PAPER_IV, a, exact=True)[2], proof, len(coords), 1,
        exact=True)
    assert ok and resid < 1e-6
    t = np.random.default_rng(0).random((2000, 2))
    vals = [sum(c * tt[0] ** e[0] * tt[1] ** e[1] for e, c in d3.terms.items()) * proof.scale
            for tt in t]
    assert min(vals) >= bound - 1e-12


# ----------------------------------------------------------------------------- inner + synthesis
@pytest.mark.slow  # long (a whole report or synthesis); runs with -m slow
def test_inner_approximation_certified_and_below_nlp():
    from synth.synthesis import synthesize
    from synth.synthesis.inner import inner_synthesis

    prob = Problem.paper()
    inner = inner_synthesis(prob)
    again = certify_interval(prob.robot, inner.gains, prob.interval)
    assert inner.certificate.decay_rate == again.decay_rate
    assert inner.certified_decay_rate > 0.0
    assert inner.source == "lmi"
    assert inner.solver_decay_rate <= inner.certificate.refuted_rate
    # With segment splitting the LMI gains alone come within 0.1 % of the NLP here.
    assert inner.certified_decay_rate > 3.12
    nlp = synthesize(prob)
    assert nlp.certified_decay_rate >= inner.certified_decay_rate - 1e-12


def test_inner_single_segment_is_too_tight_but_still_returns_certified_gains():
    from synth.synthesis.inner import inner_synthesis

    prob = Problem.paper()
    inner = inner_synthesis(prob, segments=1, max_segments=1)
    assert inner.source == "start"  # one central polynomial cannot serve [1000, 10000]
    assert inner.certificate.robustly_stable  # the closed-form start, certified exactly


def test_spr_polynomial_is_real_part():
    from synth.formulations.spr_program import spr_polynomial

    q = (2.0, 3.0, 1.5, 0.4)
    d = (1.3, 1.0, 2.0, 1.0, 0.3)
    p = spr_polynomial(q, d)
    for w in (0.0, 0.3, 1.7, 5.0):
        s = 1j * w
        Q = s ** 4 + q[0] * s ** 3 + q[1] * s ** 2 + q[2] * s + q[3]
        D = d[0] * s ** 4 + d[1] * s ** 3 + d[2] * s ** 2 + d[3] * s + d[4]
        u = w * w
        assert (Q * D.conjugate()).real == pytest.approx(
            sum(c * u ** i for i, c in enumerate(p)), rel=1e-12, abs=1e-12)


def test_box_synthesis_paper_uncertain(tmp_path):
    from synth.problem import load_problem
    from synth.report.summary import format_record, synthesis_record, write_json
    from synth.synthesis.box import synthesize_box

    prob = load_problem("problems/paper_uncertain.toml")
    res = synthesize_box(prob)
    assert res.certificate.certified and res.certificate.robustly_stable
    assert res.certified_decay_rate <= res.sampled_decay_rate
    assert res.sampled_decay_rate - res.certified_decay_rate <= 1e-3 * res.upper_bound
    assert res.gap == pytest.approx(res.upper_bound - res.certified_decay_rate, rel=1e-12)
    assert res.certified_decay_rate <= res.upper_bound
    rec = synthesis_record(res)
    write_json(rec, tmp_path / "r.json")
    back = json.loads((tmp_path / "r.json").read_text())
    assert back["certificate"]["method"] == cc.METHOD
    assert back["certified_decay_rate"] == res.certified_decay_rate
    assert "sampled - certified" in format_record(rec)


def test_cli_analyze_json_with_uncertainty(tmp_path):
    from synth.cli import main

    out = tmp_path / "a.json"
    code = main(["analyze", "problems/paper_uncertain.toml", "--f1", "1828.2819184053249",
                 "--f2", "798.6909039887738", "--k", "0.011233812257994543", "--json",
                 str(out)])
    assert code == 0
    rec = json.loads(out.read_text())
    assert rec["certificate"]["method"] == cc.METHOD
    assert rec["certified_decay_rate"] > 1.6
    assert rec["certificate"]["parameters"] == ["K", "Mgl"]


def test_inertia_box_certificate():
    box = UncertaintyBox.from_robot(Robot.paper(), M=(45.0, 55.0), J1=(45.0, 55.0))
    cert = cc.certify_box(box, PAPER_GAINS, PAPER_IV)
    dense = _dense_min(box, PAPER_IV, PAPER_GAINS)
    assert cert.certified and cert.order == 3
    assert cert.decay_rate <= dense
    assert cert.decay_rate >= dense * (1 - 1e-3)


def test_box_synthesis_needs_a_box():
    from synth.synthesis.box import synthesize_box

    with pytest.raises(ParameterError, match="uncertainty"):
        synthesize_box(Problem.paper())


def test_cli_run_with_uncertainty_prints_both_rates(tmp_path, capsys):
    from synth.cli import main

    out = tmp_path / "r.json"
    assert main(["run", "problems/paper_uncertain.toml", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "certified robust decay rate" in text
    assert "sampled worst-case decay rate" in text
    rec = json.loads(out.read_text())
    assert rec["certified_decay_rate"] <= rec["sampled_decay_rate"]
    assert rec["sampling_gap"] == pytest.approx(
        rec["sampled_decay_rate"] - rec["certified_decay_rate"], rel=1e-12, abs=1e-15)
    assert rec["gap"] == pytest.approx(rec["upper_bound"] - rec["certified_decay_rate"],
                                       rel=1e-12, abs=1e-15)


@pytest.mark.slow
def test_four_coordinate_box_certificate():
    box = UncertaintyBox.from_robot(Robot.paper(), M=(45.0, 55.0), J1=(45.0, 55.0),
                                    J2=(0.2, 0.4))
    cert = cc.certify_box(box, PAPER_GAINS, PAPER_IV)
    dense = _dense_min(box, PAPER_IV, PAPER_GAINS)
    assert cert.certified and cert.coordinates == ("K", "Mgl", "J1", "J2")
    assert dense * (1 - 1e-3) <= cert.decay_rate <= dense
