"""Root loci of Eq. 21 (over K) and Eq. 31 (over k): end points, arrival angles, marks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synth.analysis import areas
from synth.analysis.conditions import eq30_K_boundary
from synth.analysis.root_locus import RootLocus, closed_loop_locus, zero_dynamics_locus
from synth.errors import ParameterError
from synth.model.parameters import Gains, Robot
from synth.model.plant import (
    compliance_mode_poles,
    open_loop_poles,
    rigid_mode_zeros,
    zero_dynamics_polynomial,
)

PAPER = Robot.paper()
REPS = areas.representative_points(PAPER)
BEST = Gains(1458.4923666407617, 619.5665561197425, 0.020371711791149338)


def _match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance after pairing each root of ``a`` with the nearest unused one of ``b``."""
    left = list(b)
    worst = 0.0
    for x in a:
        i = int(np.argmin([abs(x - y) for y in left]))
        worst = max(worst, abs(x - left.pop(i)))
    return worst


@pytest.fixture(scope="module")
def zd_loci() -> dict[str, RootLocus]:
    return {name: zero_dynamics_locus(PAPER, p.f1, p.f2) for name, p in REPS.items()}


@pytest.mark.parametrize("name", areas.AREAS)
def test_zero_dynamics_locus_starts_at_eq22_and_ends_at_eq23(zd_loci, name):
    p, locus = REPS[name], zd_loci[name]
    g = Gains(p.f1, p.f2, 1.0)
    assert locus.n_branches == 3 and locus.n_asymptotes == 1
    np.testing.assert_allclose(np.sort_complex(locus.poles),
                               np.sort_complex(compliance_mode_poles(PAPER, g).astype(complex)),
                               rtol=1e-14)
    np.testing.assert_allclose(np.sort_complex(locus.zeros),
                               np.sort_complex(rigid_mode_zeros(PAPER, g)), rtol=1e-12)
    scale = float(np.max(np.abs(locus.poles)))
    assert _match(locus.loci[0], locus.poles) < 1e-4 * scale
    last = locus.loci[-1]
    far = last[np.argmin(last.real)]
    assert far.real < -1e6 and abs(far.imag) < 1e-6 * abs(far.real)
    finite = last[last != far]
    assert _match(finite, locus.zeros) < 1e-4 * scale


@pytest.mark.parametrize("name", areas.AREAS)
def test_arrival_angles_eq29_match_the_traced_locus(zd_loci, name):
    """Near each zero, the traced locus (python-control) leaves in the Eq. 29 direction."""
    p, locus = REPS[name], zd_loci[name]
    alphas = areas.arrival_angles(PAPER, p.f1, p.f2)
    for z, alpha in zip(locus.zeros, alphas, strict=True):
        # Take the largest gain whose root on the branch ending at z is still distinguishable.
        j = int(np.argmin(np.abs(locus.loci[-1] - z)))
        d = locus.loci[:, j] - z
        rel = np.abs(d) / max(abs(z), 1.0)
        k = np.nonzero((rel < 1e-3) & (rel > 1e-7))[0]
        assert k.size, f"no traced point close to z = {z}"
        step = d[k[0]]
        direction = math.degrees(math.atan2(step.imag, step.real))
        diff = (direction - alpha + 180.0) % 360.0 - 180.0
        assert abs(diff) < 0.5, (name, z, direction, alpha)


@pytest.mark.parametrize("name", ["A2", "D", "F"])
def test_locus_rows_are_roots_of_D_plus_K_N(zd_loci, name):
    locus = zd_loci[name]
    for i in (0, locus.gains.size // 3, 2 * locus.gains.size // 3):
        roots = locus.roots_at(float(locus.gains[i]))
        assert _match(locus.loci[i], roots) <= 1e-6 * max(1.0, float(np.max(np.abs(roots))))


def test_locus_rows_agree_with_the_zero_dynamics_polynomial(zd_loci):
    p, locus = REPS["A4"], zd_loci["A4"]
    g = Gains(p.f1, p.f2, 1.0)
    for K in (800.0, 3000.0, 1e4):
        expect = np.roots(zero_dynamics_polynomial(PAPER, g, K))
        np.testing.assert_allclose(np.sort_complex(locus.roots_at(K)), np.sort_complex(expect),
                                   rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", areas.AREAS)
def test_eq30_mark_puts_a_root_at_the_origin(zd_loci, name):
    p, locus = REPS[name], zd_loci[name]
    mark = locus.mark("eq30")
    assert mark is not None
    assert mark.gain == pytest.approx(eq30_K_boundary(PAPER, p.f1), rel=1e-15)
    assert np.min(np.abs(mark.roots)) < 1e-9 * float(np.max(np.abs(mark.roots)))
    assert mark.gain in locus.gains


@pytest.mark.parametrize("K", [1000.0, 3000.0, 10000.0])
def test_closed_loop_locus_ends_at_eq32_and_the_zero_dynamics(K):
    locus = closed_loop_locus(PAPER, BEST.f1, BEST.f2, K, k=BEST.k)
    assert locus.n_branches == 4 and locus.n_asymptotes == 1
    w = math.sqrt((K - PAPER.Mgl) / PAPER.J)
    np.testing.assert_allclose(np.sort_complex(locus.poles),
                               np.sort_complex(open_loop_poles(PAPER, K)), atol=1e-12)
    assert _match(locus.loci[0], locus.poles) < 1e-3 * w
    zd = np.roots(zero_dynamics_polynomial(PAPER, BEST, K))
    np.testing.assert_allclose(np.sort_complex(locus.zeros), np.sort_complex(zd), rtol=1e-10)
    last = locus.loci[-1]
    far = last[np.argmin(last.real)]
    assert far.real < -1e6
    assert _match(last[last != far], zd) < 1e-4 * float(np.max(np.abs(zd)))
    mark = locus.mark("design")
    assert mark.gain == BEST.k
    from synth.model.plant import closed_loop_matrix

    eig = np.linalg.eigvals(closed_loop_matrix(PAPER, BEST, K))
    assert _match(mark.roots, eig) < 1e-6 * float(np.max(np.abs(eig)))


def test_root_locus_arrays_are_read_only(zd_loci):
    locus = zd_loci["B"]
    with pytest.raises(ValueError, match="read-only"):
        locus.loci[0, 0] = 0.0
    with pytest.raises(ParameterError):
        RootLocus("x", locus.numerator, locus.denominator, locus.gains, locus.loci,
                  locus.poles, locus.zeros, (), "bad")


def test_bad_inputs_are_refused():
    with pytest.raises(ParameterError, match="f2 > 0"):
        zero_dynamics_locus(PAPER, 1000.0, 0.0)
    with pytest.raises(ParameterError, match="K must be positive"):
        closed_loop_locus(PAPER, 1000.0, 300.0, -1.0)


def test_root_locus_form_of_eq21_is_the_model_zero_dynamics():
    """D + K N from synth.model equals Eq. 19 exactly (Fractions) and on arrays."""
    from fractions import Fraction

    from synth.model.polynomials import (
        zero_dynamics_coefficients,
        zero_dynamics_coefficients_affine,
    )

    Mgl, J, J1 = Fraction(PAPER.Mgl), Fraction(PAPER.J), Fraction(PAPER.J1)
    f1, f2 = Fraction(1458.49), Fraction(619.567)
    D, N = zero_dynamics_coefficients_affine(Mgl, J, J1, f1, f2)
    for K in (Fraction(0), Fraction(1000), Fraction(12345, 7)):
        assert tuple(d + K * n for d, n in zip(D, N, strict=True)) == \
            zero_dynamics_coefficients(Mgl, J, J1, f1, f2, K)
    f1a, f2a = np.array([600.0, 1500.0]), np.array([100.0, 700.0])
    D, N = zero_dynamics_coefficients_affine(PAPER.Mgl, PAPER.J, PAPER.J1, f1a, f2a)
    want = zero_dynamics_coefficients(PAPER.Mgl, PAPER.J, PAPER.J1, f1a, f2a, 2500.0)
    for d, n, w in zip(D, N, want, strict=True):
        np.testing.assert_allclose(d + 2500.0 * n, w, rtol=1e-13)


def _sort_reference(loci: np.ndarray) -> np.ndarray:
    """The plain per-row search: each row takes the first permutation (in
    ``itertools.permutations`` order) with the smallest summed distance to the previous row."""
    import itertools

    perms = list(itertools.permutations(range(loci.shape[1])))
    rows = loci.tolist()
    out = [rows[0]]
    for row in rows[1:]:
        prev = out[-1]
        best = min(perms, key=lambda p: sum(abs(row[p[j]] - prev[j]) for j in range(len(p))))
        out.append([row[j] for j in best])
    return np.array(out, dtype=complex)


@pytest.mark.parametrize("seed", range(6))
def test_branch_sorting_is_the_per_row_nearest_assignment_bit_for_bit(seed):
    from synth.analysis.root_locus import _sort_branches

    rng = np.random.default_rng(seed)
    deg, n = 2 + seed % 3, 120
    # coarse values: many ties and near-ties; some rows repeat, one holds a NaN
    loci = np.round(rng.normal(size=(n, deg)) + 1j * rng.normal(size=(n, deg)), seed % 3)
    loci[n // 2] = loci[n // 2 - 1]
    if seed % 2:
        loci[n // 3, 0] = np.nan
    for window in (1, 7, 64):
        got = _sort_branches(loci, window=window)
        np.testing.assert_array_equal(got.view(float), _sort_reference(loci).view(float))
