"""Every continuous-time certificate composed with every other, for any loop (issue 15).

The Hermite-Bernstein tests for a loop of any order over the gains box, K, the parameter box
(Mgl, J1, J2) and the lag intervals (ta, ts); the paper's numbers unchanged; the soundness of
random composed problems against independently written state matrices (a quick subset here,
the 200 problems of ``bench/bench_composed_continuous.py`` under ``-m slow``).
"""

from __future__ import annotations

import importlib.util
import math
import random
import sys
from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synth.analysis.analyze import analyze
from synth.analysis.box_certificate import LOOP_BOX_METHOD, LoopBoxCertificate
from synth.analysis.gain_box import (
    BoxSpace,
    _bernstein_exact,
    _box_exact,
    _pd_exact,
    _pd_short,
    _q,
    _to_integers,
    hermite_matrix,
    parameter_axes,
)
from synth.analysis.goals import goal_analysis, mgl_range, parameter_ranges
from synth.analysis.pole_regions import (
    _DAMPING,
    _DECAY,
    _FREQUENCY,
    certify_decay,
    certify_max_frequency,
    certify_min_damping,
    region_space,
)
from synth.errors import ParameterError
from synth.model.loop import Loop, MatrixModel
from synth.model.parameters import Gains, ParameterSpec, Robot, StiffnessInterval
from synth.problem import Problem, load_problem
from synth.problem.goals import Goals
from synth.problem.lags import Lag
from synth.problem.uncertainty import UncertaintyBox
from synth.report.goals import goals_record
from synth.testing import check_goals

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench" / "bench_composed_continuous.py"
PAPER_IV = StiffnessInterval(1000.0, 10000.0)
DEPLOYABLE = Gains(1436.5999436170105, 567.0099605482609, 0.037826120302736445)
TABLE1 = Gains(1458.4923667158355, 619.5665561659631, 0.020371711788080515)


@pytest.fixture(scope="module")
def bench():
    """The benchmark script, imported as a module."""
    spec = importlib.util.spec_from_file_location("bench_composed_continuous", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------------------------
# The paper's quartic: the generalised code gives the numbers it gave before
# --------------------------------------------------------------------------------------------


def test_paper_deployable_numbers_unchanged():
    p = load_problem(ROOT / "problems" / "paper_deployable.toml")
    a = goal_analysis(p, DEPLOYABLE)
    expected = (1.667489274404943, 0.30000008268537365, 22.478762537240982)
    for got, want in zip((a.decay.value, a.damping.value, a.frequency.value), expected,
                         strict=True):
        assert got == pytest.approx(want, rel=1e-12)
    frag = (1.7983604231849313, 1.667489274404943, 1.0421930328011513)
    for c, want in zip(a.fragility, frag, strict=True):
        assert c.value == pytest.approx(want, rel=1e-12)


def test_paper_gains_damping_and_frequency_unchanged():
    robot = Robot.paper()
    z = certify_min_damping(robot, TABLE1, PAPER_IV)
    w = certify_max_frequency(robot, TABLE1, PAPER_IV)
    assert z.value == pytest.approx(0.16517411349785724, rel=1e-12)
    assert w.value == pytest.approx(19.279061257839203, rel=1e-12)
    # the same numbers through the Loop object
    loop = Loop.paper()
    assert certify_min_damping(loop, TABLE1, PAPER_IV).value == z.value


# --------------------------------------------------------------------------------------------
# Degree n: transforms, Hermite matrix, non-monic polynomials
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [3, 5, 6, 7])
def test_region_transforms_decide_regions_at_degree_n(n):
    """Shift, rotation and Moebius map of a real, non-monic polynomial of degree n, then the
    Hermite matrix: definite exactly when every root lies in the region."""
    rng = np.random.default_rng(n)
    checked = 0
    for _ in range(200):
        pairs = rng.normal(-1.0, 1.5, size=n // 2) + 1j * rng.normal(0.0, 2.0, size=n // 2)
        roots = np.concatenate([pairs, pairs.conj(), rng.normal(-1.0, 1.5, size=n % 2)])
        p = (np.real(np.poly(roots)) * rng.uniform(0.1, 5.0))[::-1][None, :]  # ascending
        a, u, omega = rng.uniform(0.0, 1.0), rng.uniform(0.05, 0.8), rng.uniform(1.0, 4.0)
        zeta = 2 * u / (1 + u * u)
        damping = -roots.real / np.abs(roots)
        for region, level, truth, gap in (
            (_DECAY, a, np.all(roots.real < -a), np.min(np.abs(roots.real + a))),
            (_DAMPING, u, np.all(damping > zeta), np.min(np.abs(damping - zeta))),
            (_FREQUENCY, omega, np.all(np.abs(roots) < omega),
             np.min(np.abs(np.abs(roots) - omega))),
        ):
            if gap < 1e-3:
                continue
            q = region.transform(p, level, False)[0]
            lam = np.linalg.eigvalsh(hermite_matrix(q))
            assert bool(lam[0] > 0) is bool(truth)
            checked += 1
    assert checked > 500


def test_exact_and_float_transforms_agree_at_degree_6():
    loop = Loop.compliant_sole(Robot.paper(), actuator=0.02, sensor=0.01)
    space, box = region_space(loop, DEPLOYABLE, PAPER_IV, tolerance=0.01,
                              parameters={"ta": (0.01, 0.03), "J1": (49.0, 51.0)})
    Cf = space.coefficients(box, exact=False)
    Cx = space.coefficients(box, exact=True)
    scale = float(max(abs(r[-1]) for r in Cx))
    for region, level in ((_DECAY, 0.7), (_DAMPING, 0.2), (_FREQUENCY, 50.0)):
        qf = region.transform(Cf, level, False)
        qx = region.transform(Cx, _q(level), True)
        for rf, rx in zip(qf, qx, strict=True):
            if region.complex_valued:
                exact = np.array([complex(float(a), float(b)) for a, b in rx])
            else:
                exact = np.array([float(x) for x in rx])
            # the float path is divided by the largest leading coefficient; Moebius by omega^n
            factor = scale * (level ** (len(rx) - 1) if region is _FREQUENCY else 1.0)
            np.testing.assert_allclose(rf * factor, exact, rtol=1e-9,
                                       atol=1e-9 * np.max(np.abs(exact)))


def test_varying_leading_coefficient_is_handled():
    """J1 and ta vary: the leading coefficient J ta of the quintic varies over the box."""
    loop = Loop.compliant_sole(Robot.paper(), actuator=0.02)
    space, box = region_space(loop, DEPLOYABLE, PAPER_IV,
                              parameters={"J1": (45.0, 55.0), "ta": (0.015, 0.025)})
    leads = {float(r[-1]) for r in space.coefficients(box, exact=True)}
    assert len(leads) == 4  # (J1 + J2) ta at the four (J1, ta) corners
    d = certify_decay(loop, DEPLOYABLE, PAPER_IV, parameters={"J1": (45.0, 55.0),
                                                              "ta": (0.015, 0.025)})
    assert 0 < d.value <= d.sampled
    assert d.parameters == (("J1", 45.0, 55.0), ("ta", 0.015, 0.025))


def test_any_loop_model_matrix_quartic_matches_the_compliant_sole():
    """A user's MatrixModel of the paper's loop (J fixed inside, Mgl a coordinate) certifies
    what the compliant-sole model certifies."""
    r = Robot.paper()

    def matrix(x, f1, f2, k):  # iJ = 1/J and bJ = J1/J are coordinates: + - * only
        K, Mgl, iJ, bJ = x["K"], x["Mgl"], x["iJ"], x["bJ"]
        a1, a2, b1 = -K * Mgl * iJ, (Mgl - K) * iJ, K * bJ
        z = K * 0
        return [[z, z + 1, z, z], [-k * f1, -k * f2, -k + z, z], [z, z, z, z + 1],
                [a1 - b1 * k * f1, -b1 * k * f2, a2 - b1 * k, z]]

    specs = (ParameterSpec("Mgl", "N m/rad", "gravity stiffness", 1e-9, 1e12),
             ParameterSpec("iJ", "1/(kg m^2)", "inverse inertia", 1e-9, 1e9),
             ParameterSpec("bJ", "1", "J1 / J", 1e-9, 1.0))
    model = MatrixModel(name="paper-matrix", state_names=("th", "thd", "tau", "taud"),
                        parameter_specs=specs, matrix=matrix, K_degree_bound=1)
    user = Loop.of(model, {"Mgl": r.Mgl, "iJ": 1.0 / r.J, "bJ": r.J1 / r.J})
    mgl = (Fraction(480), Fraction(500))
    for f in (certify_decay, certify_min_damping, certify_max_frequency):
        a = f(user, TABLE1, PAPER_IV, tolerance=0.01, parameters={"Mgl": mgl})
        b = f(r, TABLE1, PAPER_IV, tolerance=0.01, mgl=mgl)
        assert a.value == pytest.approx(b.value, rel=1e-5)


def test_a_coordinate_that_is_not_multi_affine_is_refused():
    def matrix(x, f1, f2, k):
        K, c = x["K"], x["c"]
        z = K * 0
        return [[z, z + 1], [-(K + c * c) - k * f1, -k * f2]]

    model = MatrixModel(name="square", state_names=("x", "v"),
                        parameter_specs=(ParameterSpec("c", "1", "a coefficient", 1e-9, 1e9),),
                        matrix=matrix, K_degree_bound=1)
    loop = Loop.of(model, {"c": 1.0})
    with pytest.raises(ParameterError, match="degree 2 in c"):
        BoxSpace(loop, ("f1", "f2", "k", "K", "c"))


def test_parameter_axes_validate():
    assert parameter_axes(None, {"ta": (0.01, 0.01)}) == ()
    with pytest.raises(ParameterError, match="not a loop coordinate"):
        parameter_axes(None, {"M": (1.0, 2.0)})
    with pytest.raises(ParameterError, match="twice"):
        parameter_axes((1, 2), {"Mgl": (1, 2)})
    with pytest.raises(ParameterError, match="0 < lo <= hi"):
        parameter_axes(None, {"ta": (0.03, 0.01)})
    with pytest.raises(ParameterError, match="no coordinate 'ta'"):
        certify_decay(Robot.paper(), TABLE1, PAPER_IV, parameters={"ta": (0.01, 0.02)})


# --------------------------------------------------------------------------------------------
# The short exact test never proves what the full test refutes
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("region", [_DECAY, _DAMPING, _FREQUENCY], ids=["shift", "rot", "moeb"])
def test_short_exact_test_implies_the_full_one(region):
    loop = Loop.compliant_sole(Robot.paper(), actuator=0.02)
    iv = StiffnessInterval(1000.0, 1300.0)
    params = {"ta": (0.019, 0.021)}
    sampled = {_DECAY: certify_decay, _DAMPING: certify_min_damping,
               _FREQUENCY: certify_max_frequency}[region](loop, DEPLOYABLE, iv, tolerance=0.002,
                                                         parameters=params)
    space, box = region_space(loop, DEPLOYABLE, iv, tolerance=0.002, parameters=params)
    if region is _DAMPING:
        z = sampled.value
        u0 = z / (1 + math.sqrt(1 - z * z))
        levels = [u0 * f for f in (0.5, 0.999, 1.0, 1.001, 1.5)]
    else:
        levels = [sampled.value * f for f in (0.5, 0.999999, 1.0, 1.000001, 1.5)]
    agree = 0
    for lev in levels:
        rows = region.transform(space.coefficients(box, exact=True), _q(lev), True)
        m = len(rows[0])
        if region.complex_valued:
            re = _to_integers([[x[0] for x in r] + [x[1] for x in r] for r in rows])
            Qr, Qi = [r[:m] for r in re], [r[m:] for r in re]
        else:
            Qr, Qi = _to_integers(rows), None
        A, B = _bernstein_exact(Qr, Qi)
        full = all(_pd_exact(A[b].tolist(), None if B is None else B[b].tolist())
                   for b in range(len(A)))
        short = _pd_short(Qr, Qi)
        assert not (short and not full)
        assert _box_exact(space, region, box, _q(lev)) is full
        agree += short == full
    assert agree >= 4


# --------------------------------------------------------------------------------------------
# Problems: every continuous combination is certified, and says over what
# --------------------------------------------------------------------------------------------


def _composed_problem() -> Problem:
    robot = Robot.paper()
    box = UncertaintyBox.from_robot(robot, J1=(49.0, 51.0))
    return Problem(box.nominal(), StiffnessInterval(1000.0, 3000.0), uncertainty=box,
                   goals=Goals(min_damping=0.05, max_frequency=200.0),
                   actuator=Lag(0.01, 0.02, "actuator"), name="composed")


def test_parameter_ranges_of_a_composed_problem():
    p = _composed_problem()
    assert mgl_range(p) is None  # M, g, l fixed
    assert parameter_ranges(p) == (("J1", Fraction(49), Fraction(51)),
                                   ("ta", Fraction(0.01), Fraction(0.02)))


def test_analyze_certifies_goals_uncertain_inertia_and_a_lag_interval():
    p = _composed_problem()
    a = analyze(p, DEPLOYABLE, regions=goal_analysis(p, DEPLOYABLE, fragility=False))
    assert isinstance(a.certificate, LoopBoxCertificate)
    assert a.method == LOOP_BOX_METHOD
    assert a.certificate.coordinates == ("K", "J1", "ta")
    reg = a.regions
    assert reg.decay.parameters == (("J1", 49.0, 51.0), ("ta", 0.01, 0.02))
    assert "actuator lag 10-20 ms" in reg.scope and "J1 in [49, 51]" in reg.scope
    assert a.certified_decay_rate == a.certificate.decay_rate  # no gain box
    assert reg.decay.value == pytest.approx(a.certificate.decay_rate, rel=1e-8)
    assert [g.name for g in a.goal_checks] == ["robust_stability", "min_damping",
                                               "max_frequency"]
    rec = goals_record(reg)
    assert rec["region_parameter_box"] == {"J1": [49.0, 51.0], "ta": [0.01, 0.02]}
    assert rec["holds_over"] == reg.scope
    report = check_goals(p, DEPLOYABLE)
    assert report.holds
    assert all("actuator lag 10-20 ms" in line for line in report.lines)
    # the certificate passed back is accepted; one of another box is not
    assert analyze(p, DEPLOYABLE, certificate=a.certificate, regions=reg).certificate is (
        a.certificate)
    other = replace(p, actuator=Lag(0.01, 0.03, "actuator"))
    with pytest.raises(ParameterError, match="not a LoopBoxCertificate"):
        analyze(other, DEPLOYABLE, certificate=a.certificate)


def test_analyze_gain_box_with_a_fixed_lag():
    p = replace(Problem.paper(), goals=Goals(gain_tolerance=0.01, min_damping=0.1),
                actuator=Lag(0.02, 0.02, "actuator"), interval=StiffnessInterval(1000.0, 4000.0))
    a = analyze(p, DEPLOYABLE, regions=goal_analysis(p, DEPLOYABLE, fragility=False))
    assert a.method == "exact-interval-sturm"
    assert a.regions.decay.method == LOOP_BOX_METHOD
    assert a.certified_decay_rate == a.regions.decay.value < a.certificate.decay_rate
    assert a.regions.damping.value >= 0.1 and a.regions.holds


def test_paper_uncertain_keeps_the_sos_certificate():
    p = load_problem(ROOT / "problems" / "paper_uncertain.toml")
    a = analyze(p, DEPLOYABLE, regions=False)
    assert a.method == "sos-box-lienard-chipart"
    assert a.certificate.decay_rate == pytest.approx(0.2719524334860914, rel=1e-12)


def test_goal_analysis_over_an_inertia_box_never_beats_sampling():
    robot = Robot.paper()
    box = UncertaintyBox.from_robot(robot, J1=(45.0, 55.0))
    p = Problem(robot, PAPER_IV, uncertainty=box, goals=Goals(min_damping=0.1))
    a = goal_analysis(p, TABLE1, fragility=False)
    worst = math.inf
    for J1 in (45.0, 50.0, 55.0):
        r = Robot(M=50.0, g=9.8, l=1.0, J1=J1, J2=0.3)
        worst = min(worst, float(np.min(Loop.compliant_sole(r).decay_rates(
            TABLE1, np.geomspace(1000, 10000, 400)))))
    assert a.decay.value <= worst
    assert a.decay.value == pytest.approx(worst, rel=2e-3)


# --------------------------------------------------------------------------------------------
# Soundness on random composed problems (independent state matrices, float + mpmath)
# --------------------------------------------------------------------------------------------


def _quick_check(bench, seed: int) -> list:
    rng = random.Random(seed)
    problem, gains = bench.random_composed(rng)
    # keep the default run quick: at most one lag interval and two uncertain coordinates
    if len(parameter_ranges(problem)) > 2 or (problem.goals is not None
                                              and problem.goals.objective == "tolerance"):
        problem = replace(problem, uncertainty=None, goals=Goals(gain_tolerance=0.01),
                          robot=problem.robot)
    ga = goal_analysis(problem, gains, fragility=False)
    pts_rng = random.Random(seed + 1)
    checks = []
    pts = bench.sample_points(problem, gains, ga.tolerance, pts_rng, n_K=15, interior=1)
    m = bench.metrics(problem, pts)
    if math.isfinite(ga.decay.value):
        checks.append(bench.check_number(problem, pts, m[0], 0, "decay", ga.decay.value,
                                         lower=True, recheck=2))
    if ga.damping.value is not None:
        checks.append(bench.check_number(problem, pts, m[1], 1, "damping", ga.damping.value,
                                         lower=True, recheck=2))
    if ga.frequency.value is not None:
        checks.append(bench.check_number(problem, pts, m[2], 2, "|s|", ga.frequency.value,
                                         lower=False, recheck=2))
    return checks


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10**6))
def test_random_composed_certificates_hold(bench, seed):
    for c in _quick_check(bench, seed):
        assert not c.violated, (seed, c)


@pytest.mark.slow
def test_two_hundred_composed_problems_zero_violations(bench):
    n, bad, stable, _ = bench.soundness(200, 15)
    assert bad == 0
    assert n >= 1000 and stable >= 100


@pytest.mark.parametrize("complex_valued", [False, True])
def test_congruence_test_never_proves_an_indefinite_matrix(complex_valued):
    """The machine-integer congruence test against exact Bareiss on random Hermitian integer
    matrices of 60 bits, from well conditioned to barely (in)definite."""
    from synth.analysis.gain_box import _pd_congruence

    rng = np.random.default_rng(5 if complex_valued else 6)
    n, nb = 6, 400
    mats_re, mats_im = [], []
    for b in range(nb):
        X = rng.normal(size=(n, n)) + (1j * rng.normal(size=(n, n)) if complex_valued else 0)
        lam = np.sort(np.abs(rng.normal(size=n)))
        lam[0] = (10.0 ** rng.uniform(-9, 0)) * (1 if b % 3 else -1)  # a third indefinite
        Qm, _ = np.linalg.qr(X)
        H = (Qm * lam) @ Qm.conj().T
        H = H / np.max(np.abs(H)) * 2.0**60
        re = np.rint(H.real)
        im = np.triu(np.rint(H.imag), 1)
        im = im - im.T
        mats_re.append([[int(x) for x in row] for row in ((re + re.T) / 2).round()])
        mats_im.append([[int(x) for x in row] for row in im])
    A = np.array(mats_re, dtype=object)
    B = np.array(mats_im, dtype=object) if complex_valued else None
    proven = _pd_congruence(A, B)
    exact = np.array([_pd_exact(mats_re[b], mats_im[b] if complex_valued else None)
                      for b in range(nb)])
    assert not np.any(proven & ~exact)
    assert np.count_nonzero(proven) >= 0.3 * np.count_nonzero(exact)
