"""Root-locus areas (seed section 6, Fig. 6): classification, boundaries and guideline gains."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from synth.analysis import areas, guidelines
from synth.analysis.certificate import certify_interval
from synth.analysis.conditions import eq20_f1_bound
from synth.errors import ParameterError
from synth.model.parameters import Gains, Robot
from synth.problem import GainBounds, Problem, load_problem

PAPER = Robot.paper()


def plain_robot(rng: random.Random) -> Robot:
    """A humanoid with a light foot (J2/J1 < 0.05), where the paper's ten areas are expected."""
    M = rng.uniform(20.0, 120.0)
    length = rng.uniform(0.5, 1.3)
    J1 = M * length * length * rng.uniform(0.8, 1.2)
    return Robot(M=M, g=9.81, l=length, J1=J1, J2=J1 * rng.uniform(0.001, 0.05))


@pytest.fixture(scope="module")
def reps() -> dict[str, areas.AreaPoint]:
    return areas.representative_points(PAPER)


def test_paper_robot_has_exactly_ten_areas():
    assert areas.scan_areas(PAPER) == frozenset(areas.AREAS)


@pytest.mark.parametrize("name", areas.AREAS)
def test_representative_point_lies_in_its_own_area(reps, name):
    p = reps[name]
    assert p.area == name
    assert not p.on_boundary
    again = areas.classify_area(PAPER, p.f1, p.f2)
    assert again.area == name
    code = areas.classify_grid(PAPER, np.array([p.f1]), np.array([p.f2]))[0]
    assert areas.AREAS[code] == name


@pytest.mark.parametrize("name", areas.AREAS)
def test_area_data_matches_paper_definitions(reps, name):
    p = reps[name]
    Mgl, J = PAPER.Mgl, PAPER.J
    np.testing.assert_allclose([p.p1, p.p2, p.p3],
                               [math.sqrt(Mgl / J), -math.sqrt(Mgl / J), -p.f1 / p.f2],
                               rtol=1e-14)
    for z in (p.z1, p.z2):
        assert abs(PAPER.J1 * z * z + p.f2 * z + p.f1 - Mgl) <= 1e-9 * p.f1
    if name.startswith("A"):
        assert p.complex_zeros and p.z1.imag > 0
        lo = {"A1": -90, "A2": 0, "A3": 90, "A4": 180}[name]
        assert lo < p.arrival_angles[0] < lo + 90
        assert math.isclose((p.arrival_angles[0] + p.arrival_angles[1]) % 360.0, 0.0,
                            abs_tol=1e-9) or math.isclose(
            (p.arrival_angles[0] + p.arrival_angles[1]) % 360.0, 360.0, abs_tol=1e-9)
    else:
        assert p.ordering == areas.REAL_ORDERINGS[name]
        values = {"z1": p.z1.real, "z2": p.z2.real, "p2": p.p2, "p3": p.p3}
        assert [values[n] for n in p.ordering] == sorted(values.values())


@pytest.mark.parametrize(("names", "pair"), [
    (("B", "C", "D", "G"), (0.0, 180.0)),
    (("E",), (180.0, 180.0)),
    (("F",), (0.0, 0.0)),
])
def test_letters_carry_the_papers_angle_pairs(reps, names, pair):
    for name in names:
        assert reps[name].arrival_angles == pytest.approx(pair, abs=1e-12)


def test_recommended_areas():
    assert frozenset({"A4", "B", "D", "F"}) == areas.RECOMMENDED


def test_vectorised_classification_agrees_with_scalar():
    rng = np.random.default_rng(7)
    f2 = 10 ** rng.uniform(0.0, 4.0, 1500)
    f1 = PAPER.Mgl + 10 ** rng.uniform(-3.0, 6.0, 1500)
    codes = areas.classify_grid(PAPER, f1, f2)
    names = (*areas.AREAS, "H")
    for a, b, c in zip(f1, f2, codes, strict=True):
        assert areas.classify_area(PAPER, float(a), float(b)).area == names[c]


def test_outside_the_map_is_refused():
    with pytest.raises(ParameterError, match="f2 > 0"):
        areas.classify_area(PAPER, 1000.0, 0.0)
    with pytest.raises(ParameterError, match="Mgl"):
        areas.classify_area(PAPER, PAPER.Mgl, 100.0)
    assert areas.classify_grid(PAPER, np.array([400.0, 1000.0]), np.array([100.0, -1.0])).tolist() \
        == [areas.OUTSIDE, areas.OUTSIDE]


F2 = np.geomspace(160.0, 5000.0, 60)


def test_line_boundaries_are_the_coincidences_they_name():
    curves = {c.name: c for c in areas.line_boundaries(PAPER, F2, K=(math.inf, 1000.0))}
    assert set(curves) == {"a", "a(K=1000)", "b", "c", "d", "e"}
    Mgl, J, J1 = PAPER.Mgl, PAPER.J, PAPER.J1
    r = math.sqrt(Mgl / J)
    np.testing.assert_allclose(curves["a"].f1, Mgl, rtol=1e-15)
    # a(K): the zero-dynamics constant term f1 (K - Mgl) - Mgl K vanishes (a root at s = 0).
    np.testing.assert_allclose(curves["a(K=1000)"].f1 * (1000.0 - Mgl), Mgl * 1000.0, rtol=1e-13)
    ok = np.isfinite(curves["b"].f1)
    np.testing.assert_allclose(F2[ok] ** 2 - 4 * J1 * (curves["b"].f1[ok] - Mgl), 0.0,
                               atol=1e-9 * F2[ok].max() ** 2)
    np.testing.assert_allclose(curves["c"].f1 / F2, r, rtol=1e-14)  # p3 = p2
    p3 = -curves["d"].f1 / F2
    np.testing.assert_allclose(J1 * p3**2 + F2 * p3 + curves["d"].f1 - Mgl, 0.0,
                               atol=1e-9 * float(curves["d"].f1.max()))  # p3 is a zero
    p2 = -r
    np.testing.assert_allclose(J1 * p2**2 + F2 * p2 + curves["e"].f1 - Mgl, 0.0,
                               atol=1e-9 * float(curves["e"].f1.max()))  # p2 is a zero


def test_lines_d_and_e_touch_b_at_the_meeting_point():
    f2_star, f1_star = areas.meeting_point(PAPER)
    assert areas.boundary_d(PAPER, [f2_star])[0] == pytest.approx(f1_star, rel=1e-13)
    assert areas.boundary_b(PAPER, [f2_star])[0] == pytest.approx(f1_star, rel=1e-13)
    f2_e = 2.0 * PAPER.J1 * math.sqrt(PAPER.Mgl / PAPER.J)
    assert areas.boundary_e(PAPER, [f2_e])[0] == pytest.approx(areas.boundary_b(PAPER, [f2_e])[0],
                                                           rel=1e-13)
    assert np.all(areas.boundary_c(PAPER, F2) < areas.boundary_b(PAPER, F2))


def test_angle_boundaries_hold_their_angle_and_separate_their_areas():
    curves = areas.angle_boundaries(PAPER, np.geomspace(200.0, 9000.0, 80))
    names = {c.name.split("#")[0] for c in curves}
    assert names == {"A1|A2", "A2|A3", "A3|A4"}
    target = {"A1|A2": 0.0, "A2|A3": 90.0, "A3|A4": 180.0}
    for c in curves:
        base = c.name.split("#")[0]
        ok = np.nonzero(np.isfinite(c.f1))[0]
        assert ok.size >= 5
        for i in ok[:: max(1, ok.size // 6)]:
            f1, f2 = float(c.f1[i]), float(c.f2[i])
            alpha = areas.arrival_angles(PAPER, f1, f2)[0]
            assert alpha == pytest.approx(target[base], abs=1e-5)
            sides = {areas.classify_area(PAPER, f1 * (1 - 1e-7), f2).area,
                     areas.classify_area(PAPER, f1 * (1 + 1e-7), f2).area}
            assert sides == set(base.split("|"))


def test_angle_boundaries_match_a_brute_force_scan():
    """Each sign change of the grid classification along f1 sits on a computed curve."""
    f2 = np.geomspace(400.0, 8000.0, 12)
    f1 = np.geomspace(1000.0, 5e5, 4000)
    codes = areas.classify_grid(PAPER, f1[:, None], f2[None, :])
    curves = areas.angle_boundaries(PAPER, f2)
    for j in range(f2.size):
        col = codes[:, j]
        change = np.nonzero((col[1:] != col[:-1]) & (col[1:] < 4) & (col[:-1] < 4)
                            & (col[1:] >= 0) & (col[:-1] >= 0))[0]
        on_curves = np.array([c.f1[j] for c in curves if np.isfinite(c.f1[j])])
        for i in change:
            assert np.min(np.abs(np.log(on_curves / f1[i]))) < 2 * np.log(f1[1] / f1[0])


@pytest.mark.parametrize("seed", range(4))
def test_random_light_footed_robots_show_the_ten_areas(seed):
    robot = plain_robot(random.Random(seed))
    assert areas.scan_areas(robot, n=300) >= frozenset(areas.AREAS)
    for name, p in areas.representative_points(robot, n=200).items():
        assert areas.classify_area(robot, p.f1, p.f2).area == name


def test_boundary_a_needs_K_above_Mgl():
    with pytest.raises(ParameterError, match="K > Mgl"):
        areas.boundary_a(PAPER, F2, K=400.0)


@pytest.fixture(scope="module")
def paper_guidelines():
    return guidelines.guideline_gains(Problem.paper())


def test_guideline_gains_follow_the_rules(paper_guidelines):
    problem = Problem.paper()
    rows = paper_guidelines
    assert [g.area for g in rows] == ["A4", "B", "D", "F"]
    bound = eq20_f1_bound(PAPER, problem.interval.K_min)
    for g in rows:
        assert g.gains is not None, g.note
        assert areas.classify_area(PAPER, g.gains.f1, g.gains.f2).area == g.area
        assert g.gains.f1 > bound
        assert g.zero_dynamics.f1_margin > 0.0
        cert = certify_interval(PAPER, g.gains, problem.interval)
        assert cert.decay_rate == g.certificate.decay_rate
        assert g.certificate.robustly_stable
        # The tuned k is at least as good as every k of the sweep drawn in the report, or
        # (on a plateau, A4) within PLATEAU_RTOL of it.
        assert g.gains.k in g.k_sweep
        top = float(np.max(g.k_rates))
        if g.area == "A4":
            assert g.certificate.decay_rate >= (1 - guidelines.PLATEAU_RTOL) * top - 1e-12
            assert g.gains.k < float(np.max(g.k_sweep))
        else:
            assert g.certificate.decay_rate >= top - 1e-12


def test_guideline_D_is_tuned_as_finely_as_the_synthesis(paper_guidelines):
    # The old 31-point k sweep gave 2.0113 1/s; the bounded search in log k reaches 2.0388
    # (issue 10 quotes it as 2.039), and no nearby k does better.
    d = {g.area: g for g in paper_guidelines}["D"]
    rate = d.certificate.decay_rate
    assert rate >= 2.0385
    iv = Problem.paper().interval
    for step in (1e-3, -1e-3, 1e-5, -1e-5):
        g = Gains(d.gains.f1, d.gains.f2, d.gains.k * (1.0 + step))
        assert certify_interval(PAPER, g, iv).decay_rate <= rate + 1e-12


def test_tune_k_finds_the_peak_and_refuses_a_bad_bracket():
    problem = Problem.paper()
    f1, f2 = 1543.482219301656, 650.4637532480343
    k, rate = guidelines.tune_k(problem, f1, f2, k_lo=0.01, k_hi=0.04)
    assert 0.01 <= k <= 0.04
    assert rate == certify_interval(PAPER, Gains(f1, f2, k), problem.interval).decay_rate
    assert rate >= 2.0385
    with pytest.raises(ParameterError, match="k_lo <= k_hi"):
        guidelines.tune_k(problem, f1, f2, k_lo=0.04, k_hi=0.01)


def test_guideline_gains_keep_k_within_its_bound():
    problem = load_problem("problems/paper_bounded.toml")
    for g in guidelines.guideline_gains(problem):
        if g.gains is not None:
            assert problem.bounds.k_min <= g.gains.k <= problem.bounds.k_max
            assert g.gains.f1 <= problem.bounds.f1_max
            assert g.certificate.decay_rate >= float(np.max(g.k_rates)) - 1e-12


def test_guideline_row_is_empty_when_bounds_exclude_the_area():
    problem = Problem(PAPER, Problem.paper().interval, bounds=GainBounds(f1_max=970.0))
    rows = {g.area: g for g in guidelines.guideline_gains(problem, areas=("A4",))}
    assert rows["A4"].gains is None
    assert "Eq. 20" in rows["A4"].note


def test_heavy_foot_robot_has_the_extra_ordering_H():
    robot = Robot(M=50.0, g=9.8, l=1.0, J1=50.0, J2=15.0)
    found = areas.scan_areas(robot, n=300)
    assert "H" in found and found >= frozenset(areas.AREAS)
    p = areas.representative_points(robot, n=200)["H"]
    assert p.ordering == areas.REAL_ORDERINGS["H"]
    assert not p.recommended
    assert p.arrival_angles == pytest.approx((180.0, 0.0), abs=1e-12)
