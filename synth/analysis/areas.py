"""The ten root-locus areas of the seed paper (section 6, Fig. 6) for any robot.

The zero dynamics (Eq. 21) are the root locus of ``1 + K N(s)/D(s) = 0`` in the sole stiffness K,
with

* ``D(s) = (f2 s + f1)(J s^2 - Mgl)``: poles ``p1 = +sqrt(Mgl/J)``, ``p2 = -sqrt(Mgl/J)``,
  ``p3 = -f1/f2`` (Eq. 22, the K -> 0 end);
* ``N(s) = J1 s^2 + f2 s + f1 - Mgl``: zeros ``z1, z2`` (Eq. 23, the K -> infinity end).

The shape of that locus depends on (f1, f2) only, not on K. The map covers ``f2 > 0`` and
``f1 > Mgl``; every stabilising gain lies there, because the closed-loop coefficients ``k f2`` and
``k (f1 (K - Mgl) - Mgl K) / J`` must be positive.

* Complex zeros (above boundary b, Eq. 25): areas A1-A4 by the quadrant of the Eq. 29 arrival
  angle ``alpha`` at the upper zero ``z1``: A1 ``(-90, 0)``, A2 ``(0, 90)``, A3 ``(90, 180)``,
  A4 ``(180, 270)`` degrees.
* Real zeros: areas by the left-to-right order of ``{z2, z1, p2, p3}`` (``p1 > 0`` is always to
  the right of all of them). The letters are assigned in :data:`REAL_ORDERINGS`; the reasons are
  in ``docs/areas.md`` and :data:`LETTER_NOTE`.

Units: f1 in N m/rad, f2 in N m s/rad, K in N m/rad, poles and zeros in 1/s, angles in degrees.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from synth.errors import ParameterError
from synth.model.parameters import Robot, as_real
from synth.model.plant import compliance_mode_poles_grid, rigid_mode_zeros_grid
from synth.model.polynomials import zero_dynamics_coefficients_affine

__all__ = [
    "AREAS",
    "LETTER_NOTE",
    "REAL_ORDERINGS",
    "RECOMMENDED",
    "AreaMap",
    "AreaPoint",
    "BoundaryCurve",
    "angle_boundaries",
    "area_map",
    "arrival_angles",
    "boundary_a",
    "boundary_b",
    "boundary_c",
    "boundary_d",
    "boundary_e",
    "classify_area",
    "classify_grid",
    "line_boundaries",
    "meeting_point",
    "representative_points",
    "scan_areas",
]

AREAS: tuple[str, ...] = ("A1", "A2", "A3", "A4", "B", "C", "D", "E", "F", "G")
"""The paper's ten areas, in its order."""

RECOMMENDED: frozenset[str] = frozenset({"A4", "B", "D", "F"})
"""Areas the paper recommends (section 6)."""

REAL_ORDERINGS: dict[str, tuple[str, str, str, str]] = {
    "B": ("p3", "p2", "z2", "z1"),
    "C": ("z2", "p3", "p2", "z1"),
    "D": ("z2", "p2", "p3", "z1"),
    "E": ("z2", "p3", "z1", "p2"),
    "F": ("p3", "z2", "p2", "z1"),
    "G": ("z2", "z1", "p3", "p2"),
    "H": ("p3", "z2", "z1", "p2"),
}
"""Letter of each real-zero ordering, left to right on the real axis (``p1 > 0`` follows).

B-G are the paper's six. ``H`` is not in the paper: on scans it appears only for robots whose
foot inertia J2 is a sizeable fraction of J1 (J2/J1 above about 0.1-0.15); Table 1 has
J2/J1 = 0.006 and no H.
"""

LETTER_NOTE = (
    "The text gives the arrival-angle pairs (at z1, z2) of the six real-zero areas: "
    "(180, 180) for E, (0, 0) for F and (0, 180) for B, C, D and G, but not which of the four "
    "(0, 180) orderings is B, C, D or G. We letter B, C and D in the order in which a "
    "horizontal line just above f1 = Mgl crosses them from small to large f2 "
    "(B: p3 < p2 < z2 < z1, C: z2 < p3 < p2 < z1, D: z2 < p2 < p3 < z1), and G is the fourth "
    "(z2 < z1 < p3 < p2), met only right of the point where lines b, d and e touch. The "
    "behaviour fits the paper's recommendation of B and D but not C and G: in B every root of "
    "the zero dynamics stays real for every K, and in D the slowest root runs along the real "
    "axis straight from p1 to z1 (only the two fast roots from p2 and p3 form a complex pair); "
    "in G the unstable root from p1 pairs with p2 into a complex pair, and C is a sliver "
    "between lines c and e, Mgl J2/J wide in f1, that has D's shape with p2 and p3 swapped."
)
"""Why the (0, 180) orderings carry the letters B, C, D and G (also in ``docs/areas.md``)."""

_ORDER_LETTER = {v: k for k, v in REAL_ORDERINGS.items()}
_CODES: tuple[str, ...] = (*AREAS, "H")
_CODE = {name: i for i, name in enumerate(_CODES)}
OUTSIDE = -1
UNLISTED = -2


def _check_gains(robot: Robot, f1: float, f2: float) -> tuple[float, float]:
    f1 = as_real("f1", f1)
    f2 = as_real("f2", f2)
    if f2 <= 0.0:
        raise ParameterError(
            f"the area map needs f2 > 0 N m s/rad, got f2 = {f2!r}. With f2 <= 0 no k > 0 "
            "stabilises the loop (the s^3 coefficient k f2 is not positive)."
        )
    if f1 <= robot.Mgl:
        raise ParameterError(
            f"the area map needs f1 > Mgl = {robot.Mgl!r} N m/rad, got f1 = {f1!r}. Below it "
            "Eq. 20 fails for every stiffness K, so no gains with this f1 stabilise the loop."
        )
    return f1, f2


def _poles_zeros(robot: Robot, f1: float, f2: float) -> tuple[float, float, float, complex,
                                                                complex]:
    """Eq. 22 poles and Eq. 23 zeros from the model (``synth.model.plant``)."""
    p1, p2, p3 = (float(v) for v in compliance_mode_poles_grid(robot, f1, f2))
    z1, z2 = (complex(v) for v in rigid_mode_zeros_grid(robot, f1, f2))
    return p1, p2, p3, z1, z2


def _angle(w: complex) -> float:
    """Angle of ``w`` in degrees, with a signed zero imaginary part read as +0."""
    return math.degrees(math.atan2(w.imag + 0.0, w.real))


def _normalise(alpha: float) -> float:
    """Map an angle in degrees to ``(-90, 270]``, the range of the paper's quadrants."""
    a = math.fmod(alpha + 90.0, 360.0)
    if a <= 0.0:
        a += 360.0
    return a - 90.0


def arrival_angles(robot: Robot, f1: float, f2: float) -> tuple[float, float]:
    """Arrival angles of the zero-dynamics locus at the rigid-mode zeros (Eq. 29), degrees.

    ``alpha_j = 180 + sum_i angle(z_j - p_i) - sum_{i != j} angle(z_j - z_i)``, with the poles
    of Eq. 22 and the zeros of Eq. 23. It is the direction from ``z_j`` towards the locus
    points near it (large K).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f1 : float
        Angle gain, N m/rad; must exceed Mgl.
    f2 : float
        Rate gain, N m s/rad; must be positive.

    Returns
    -------
    alpha1, alpha2 : float
        Angles at ``z1`` and ``z2``, in ``(-90, 270]`` degrees. For complex zeros ``z1`` is the
        upper one and ``alpha2 = -alpha1`` (mod 360); for real zeros each is 0 or 180.
    """
    f1, f2 = _check_gains(robot, f1, f2)
    p1, p2, p3, z1, z2 = _poles_zeros(robot, f1, f2)
    out = []
    for zj, zi in ((z1, z2), (z2, z1)):
        total = 180.0 + sum(_angle(zj - p) for p in (p1, p2, p3)) - _angle(zj - zi)
        out.append(_normalise(total))
    return out[0], out[1]


@dataclass(frozen=True, slots=True)
class AreaPoint:
    """The area of one (f1, f2) and the data behind it.

    Parameters
    ----------
    f1 : float
        Angle gain, N m/rad.
    f2 : float
        Rate gain, N m s/rad.
    area : str
        ``"A1"``-``"A4"``, ``"B"``-``"G"``, ``"H"`` (beyond the paper) or ``"unlisted"``.
    z1, z2 : complex
        Rigid-mode zeros (Eq. 23), 1/s; ``z1`` has the larger real part, or the positive
        imaginary part.
    p1, p2, p3 : float
        Compliance-mode poles (Eq. 22), 1/s: ``+sqrt(Mgl/J)``, ``-sqrt(Mgl/J)``, ``-f1/f2``.
    arrival_angles : tuple of float
        Eq. 29 angles at ``(z1, z2)``, degrees, in ``(-90, 270]``.
    ordering : tuple of str
        Left-to-right order of ``z1, z2, p2, p3`` on the real axis for real zeros
        (``p1`` is always right of them); empty for complex zeros.
    on_boundary : bool
        Whether the point lies on an area boundary to rounding (two of the real points
        coincide, or ``alpha1`` is within 1e-9 degrees of a quadrant edge).
    """

    f1: float
    f2: float
    area: str
    z1: complex
    z2: complex
    p1: float
    p2: float
    p3: float
    arrival_angles: tuple[float, float]
    ordering: tuple[str, ...]
    on_boundary: bool

    def __post_init__(self) -> None:
        if self.area not in (*_CODES, "unlisted"):
            raise ParameterError(f"unknown area {self.area!r}; expected one of {_CODES}.")

    @property
    def complex_zeros(self) -> bool:
        """Whether the rigid-mode zeros are complex (areas A1-A4)."""
        return not self.ordering

    @property
    def recommended(self) -> bool:
        """Whether the paper recommends this area (A4, B, D or F)."""
        return self.area in RECOMMENDED

    @property
    def ordering_text(self) -> str:
        """The ordering as ``"z2 < p2 < p3 < z1 < 0 < p1"``, or the angle quadrant for A1-A4."""
        if self.ordering:
            return " < ".join(self.ordering) + " < 0 < p1"
        return f"complex z1, z2; alpha1 = {self.arrival_angles[0]:.4g} deg"


def classify_area(robot: Robot, f1: float, f2: float) -> AreaPoint:
    """Area of the gains (f1, f2) on the paper's map, with the poles, zeros and angles.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f1 : float
        Angle gain, N m/rad; must exceed Mgl.
    f2 : float
        Rate gain, N m s/rad; must be positive.

    Returns
    -------
    AreaPoint
        The area and the data it was decided from.

    Raises
    ------
    ParameterError
        If ``f2 <= 0`` or ``f1 <= Mgl`` (outside the map; no such gains stabilise the loop).
    """
    f1, f2 = _check_gains(robot, f1, f2)
    p1, p2, p3, z1, z2 = _poles_zeros(robot, f1, f2)
    angles = arrival_angles(robot, f1, f2)
    if z1.imag != 0.0:
        a = angles[0]
        quadrant = min(int((a + 90.0) // 90.0), 3)
        area = f"A{quadrant + 1}"
        edge = min(abs(a - e) for e in (-90.0, 0.0, 90.0, 180.0, 270.0))
        return AreaPoint(f1, f2, area, z1, z2, p1, p2, p3, angles, (), edge < 1e-9)
    values = {"z1": z1.real, "z2": z2.real, "p2": p2, "p3": p3}
    order = tuple(sorted(values, key=lambda n: (values[n], n)))
    sorted_v = sorted(values.values())
    scale = max(abs(v) for v in sorted_v)
    tie = any(b - a <= 1e-12 * scale for a, b in itertools.pairwise(sorted_v))
    area = _ORDER_LETTER.get(order, "unlisted")
    return AreaPoint(f1, f2, area, z1, z2, p1, p2, p3, angles, order, tie)


def classify_grid(robot: Robot, f1: np.ndarray, f2: np.ndarray) -> np.ndarray:
    """Vectorised area codes for arrays of gains (same result as :func:`classify_area`).

    For complex zeros it uses ``alpha1 = 90 + arg D(z1)``, which equals Eq. 29 because
    ``N'(z1) = 2 i J1 Im z1``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f1 : array_like
        Angle gains, N m/rad.
    f2 : array_like
        Rate gains, N m s/rad; broadcast against ``f1``.

    Returns
    -------
    numpy.ndarray of int
        Index into ``AREAS + ("H",)``; ``-1`` outside the map (``f1 <= Mgl`` or ``f2 <= 0``),
        ``-2`` for an ordering without a letter.
    """
    f1, f2 = np.broadcast_arrays(np.asarray(f1, float), np.asarray(f2, float))
    Mgl = robot.Mgl
    codes = np.full(f1.shape, OUTSIDE, dtype=int)
    inside = (f1 > Mgl) & (f2 > 0.0)
    safe_f2 = np.where(f2 > 0.0, f2, 1.0)
    zeros = rigid_mode_zeros_grid(robot, f1, safe_f2)
    poles = compliance_mode_poles_grid(robot, f1, safe_f2)
    z1 = zeros[..., 0]
    cplx = inside & (z1.imag != 0.0)
    real = inside & ~cplx
    D, _ = zero_dynamics_coefficients_affine(Mgl, robot.J, robot.J1, f1, safe_f2)
    dz = ((D[0] * z1 + D[1]) * z1 + D[2]) * z1 + D[3]
    alpha = 90.0 + np.degrees(np.angle(dz))
    alpha = np.where(alpha <= -90.0, alpha + 360.0, alpha)
    alpha = np.where(alpha > 270.0, alpha - 360.0, alpha)
    quadrant = np.clip(((alpha + 90.0) // 90.0).astype(int), 0, 3)
    codes[cplx] = quadrant[cplx]
    vals = np.stack([zeros[..., 0].real, zeros[..., 1].real, poles[..., 1], poles[..., 2]],
                    axis=-1)
    names = ("z1", "z2", "p2", "p3")
    perm = np.argsort(vals, axis=-1, kind="stable")
    key = perm[..., 0] * 64 + perm[..., 1] * 16 + perm[..., 2] * 4 + perm[..., 3]
    table = {}
    for order, letter in _ORDER_LETTER.items():
        idx = [names.index(n) for n in order]
        table[idx[0] * 64 + idx[1] * 16 + idx[2] * 4 + idx[3]] = _CODE[letter]
    real_codes = np.full(f1.shape, UNLISTED, dtype=int)
    for k, code in table.items():
        real_codes[key == k] = code
    codes[real] = real_codes[real]
    return codes


def meeting_point(robot: Robot) -> tuple[float, float]:
    """Where line d touches boundary b: ``f2 = 2 sqrt(Mgl J1)``, ``f1 = 2 Mgl``.

    Lines d and e are both tangent to the parabola b (at nearly the same point when
    J2 << J1), and line c runs just below them; the thin areas C, E and F are near here.

    Parameters
    ----------
    robot : Robot
        Robot parameters.

    Returns
    -------
    f2, f1 : float
        N m s/rad and N m/rad.
    """
    return 2.0 * math.sqrt(robot.Mgl * robot.J1), 2.0 * robot.Mgl


@dataclass(frozen=True, slots=True)
class BoundaryCurve:
    """One boundary curve of the area map, sampled as ``f1`` against ``f2``.

    Parameters
    ----------
    name : str
        ``"a"``-``"e"`` for Eq. 24-28, or ``"A1|A2"``-style names for the angle boundaries.
    label : str
        Short text for legends.
    f2 : numpy.ndarray
        Rate gains, N m s/rad.
    f1 : numpy.ndarray
        Angle gains on the curve, N m/rad; NaN where the curve does not exist.
    """

    name: str
    label: str
    f2: np.ndarray
    f1: np.ndarray

    def __post_init__(self) -> None:
        f2 = np.array(self.f2, dtype=float)
        f1 = np.array(self.f1, dtype=float)
        if f2.shape != f1.shape or f2.ndim != 1:
            raise ParameterError(
                f"boundary {self.name!r}: f2 and f1 must be 1-D arrays of one length, got "
                f"shapes {f2.shape} and {f1.shape}."
            )
        f2.setflags(write=False)
        f1.setflags(write=False)
        object.__setattr__(self, "f2", f2)
        object.__setattr__(self, "f1", f1)

    @property
    def present(self) -> bool:
        """Whether the curve has at least two finite points."""
        return int(np.isfinite(self.f1).sum()) >= 2


def _f2_array(f2: Sequence[float] | np.ndarray) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(f2, dtype=float))
    if arr.ndim != 1 or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ParameterError("f2 must be a 1-D array of positive finite numbers, N m s/rad.")
    return arr


def boundary_a(robot: Robot, f2: np.ndarray, *, K: float = math.inf) -> np.ndarray:
    """Boundary a (Eq. 24): ``f1 = Mgl K / (K - Mgl)``, a horizontal line; Mgl as K -> inf.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f2 : array_like
        Rate gains, N m s/rad.
    K : float, optional
        Sole stiffness, N m/rad (default infinity); must exceed Mgl.

    Returns
    -------
    numpy.ndarray
        f1 on the line, N m/rad. Zero dynamics are stable above it (with f2 > 0).
    """
    arr = _f2_array(f2)
    K = as_real("K", K) if not (isinstance(K, float) and math.isinf(K) and K > 0) else K
    if K <= robot.Mgl:
        raise ParameterError(
            f"boundary a needs K > Mgl = {robot.Mgl!r} N m/rad, got K = {K!r}."
        )
    level = robot.Mgl if math.isinf(K) else robot.Mgl * K / (K - robot.Mgl)
    return np.full(arr.shape, level)


def boundary_b(robot: Robot, f2: np.ndarray) -> np.ndarray:
    """Boundary b (Eq. 25): ``f1 = f2^2 / (4 J1) + Mgl``; complex zeros above it.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f2 : array_like
        Rate gains, N m s/rad.

    Returns
    -------
    numpy.ndarray
        f1, N m/rad.
    """
    arr = _f2_array(f2)
    return arr**2 / (4.0 * robot.J1) + robot.Mgl


def boundary_c(robot: Robot, f2: np.ndarray) -> np.ndarray:
    """Boundary c (Eq. 26): ``f1 = sqrt(Mgl/J) f2``, where ``p3 = p2``.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f2 : array_like
        Rate gains, N m s/rad.

    Returns
    -------
    numpy.ndarray
        f1, N m/rad.
    """
    return math.sqrt(robot.Mgl / robot.J) * _f2_array(f2)


def boundary_d(robot: Robot, f2: np.ndarray) -> np.ndarray:
    """Boundary d (Eq. 27): ``f1 = sqrt(Mgl/J1) f2``, where ``p3`` equals a zero.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f2 : array_like
        Rate gains, N m s/rad.

    Returns
    -------
    numpy.ndarray
        f1, N m/rad. The line touches b at :func:`meeting_point`.
    """
    return math.sqrt(robot.Mgl / robot.J1) * _f2_array(f2)


def boundary_e(robot: Robot, f2: np.ndarray) -> np.ndarray:
    """Boundary e (Eq. 28): ``f1 = sqrt(Mgl/J) f2 + Mgl - Mgl J1 / J``, where ``p2`` equals a zero.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f2 : array_like
        Rate gains, N m s/rad.

    Returns
    -------
    numpy.ndarray
        f1, N m/rad: line c raised by ``Mgl J2 / J``; it touches b at ``f2 = 2 J1 sqrt(Mgl/J)``.
    """
    return boundary_c(robot, f2) + robot.Mgl - robot.Mgl * robot.J1 / robot.J


def line_boundaries(
    robot: Robot, f2: np.ndarray, *, K: Sequence[float] = (math.inf,)
) -> tuple[BoundaryCurve, ...]:
    """Boundaries a-e (Eq. 24-28) sampled on ``f2``, clipped to the map (``f1 > Mgl``).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f2 : array_like
        Rate gains, N m s/rad.
    K : sequence of float, optional
        Stiffness values for boundary a, N m/rad (default: only the K -> infinity limit).

    Returns
    -------
    tuple of BoundaryCurve
        One curve ``a`` per K (named ``"a"`` for K = inf, else ``"a(K=...)"``), then b, c, d, e.
        Lines c, d and e only separate areas below b, which they never cross.
    """
    arr = _f2_array(f2)
    curves = []
    for Ki in K:
        name = "a" if math.isinf(Ki) else f"a(K={Ki:g})"
        lab = "a: f1 = Mgl (K -> inf)" if math.isinf(Ki) else f"a: Eq. 24 at K = {Ki:g}"
        curves.append(BoundaryCurve(name, lab, arr, boundary_a(robot, arr, K=Ki)))
    for name, fn, lab in (("b", boundary_b, "b: Eq. 25"), ("c", boundary_c, "c: Eq. 26"),
                          ("d", boundary_d, "d: Eq. 27"), ("e", boundary_e, "e: Eq. 28")):
        f1 = fn(robot, arr)
        f1 = np.where(f1 > robot.Mgl, f1, np.nan)
        curves.append(BoundaryCurve(name, lab, arr, f1))
    return tuple(curves)


_ANGLE_EDGES = (("A1|A2", 0.0), ("A2|A3", 90.0), ("A3|A4", 180.0), ("A4|A1", 270.0))


def angle_boundaries(robot: Robot, f2: np.ndarray) -> tuple[BoundaryCurve, ...]:
    """Boundaries between A1-A4: where the Eq. 29 angle ``alpha1`` is 0, 90, 180 or 270 degrees.

    There is no closed form in (f1, f2) in the paper; it finds them numerically. Here, at each
    f2, write ``z1 = x + i y`` with ``x = -f2/(2 J1)``, so ``f1 = Mgl + J1 (x^2 + y^2)``. Then
    ``alpha1 = 90 + arg D(z1)``, and ``Re D(z1)`` and ``Im D(z1)/y`` are quadratics in ``y^2``
    (``D`` from the model, :func:`synth.model.polynomials.zero_dynamics_coefficients_affine`;
    the quadratics' coefficients follow from three evaluations).
    Their positive roots are the boundary points (``Im D = 0``: 90 or 270 degrees;
    ``Re D = 0``: 0 or 180 degrees, told apart by the sign of the other part).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f2 : array_like
        Rate gains, N m s/rad.

    Returns
    -------
    tuple of BoundaryCurve
        Named ``"A1|A2"`` (0 deg), ``"A2|A3"`` (90), ``"A3|A4"`` (180), ``"A4|A1"`` (270),
        with a suffix ``"#2"`` for a second branch at the same angle; only curves that exist
        on the given f2 range are returned.
    """
    arr = _f2_array(f2)
    J, J1, Mgl = robot.J, robot.J1, robot.Mgl
    x = -arr / (2.0 * J1)

    def parts(Y: float) -> tuple[np.ndarray, np.ndarray]:
        """Re D(z1) and Im D(z1) / y at y^2 = Y, with D of Eq. 21 from the model."""
        f1 = Mgl + J1 * (x * x + Y)
        D, _ = zero_dynamics_coefficients_affine(Mgl, J, J1, f1, arr)
        y = np.sqrt(Y)
        z = x + 1j * y
        val = ((D[0] * z + D[1]) * z + D[2]) * z + D[3]
        return val.real, val.imag / y

    # Re D and Im D / y are quadratics in Y = y^2 (f1 is affine in Y and D is a cubic); their
    # coefficients follow exactly from three values (Lagrange), at a scale of Y that suits f2.
    h = np.maximum(x * x, 1e-300)
    Ys = (h, 2.0 * h, 3.0 * h)
    (r1, i1), (r2, i2), (r3, i3) = (parts(Y) for Y in Ys)

    def quadratic(v1: np.ndarray, v2: np.ndarray, v3: np.ndarray) -> tuple[np.ndarray, ...]:
        # values at h, 2h, 3h -> coefficients of a Y^2 + b Y + c
        a = (v1 - 2.0 * v2 + v3) / (2.0 * h * h)
        b = (v2 - v1) / h - 3.0 * a * h
        c = v1 - a * h * h - b * h
        return a, b, c

    qa, qb, qc = quadratic(r1, r2, r3)
    ia, c1, c0 = quadratic(i1, i2, i3)
    c1 = c1 + 0.0 * ia  # Im D / y is linear in Y (ia vanishes up to rounding)

    def re_d(Y: np.ndarray) -> np.ndarray:
        return (qa * Y + qb) * Y + qc

    def im_d(Y: np.ndarray) -> np.ndarray:
        return c1 * Y + c0

    candidates: list[tuple[np.ndarray, np.ndarray, str]] = []
    Y_im = -c0 / c1
    candidates.append((Y_im, re_d(Y_im), "im"))
    disc = qb * qb - 4.0 * qa * qc
    sq = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
    for sign in (1.0, -1.0):
        Y_re = (-qb + sign * sq) / (2.0 * qa)
        candidates.append((Y_re, im_d(Y_re), "re"))
    curves = []
    for name, angle in _ANGLE_EDGES:
        branch = 0
        for Y, other, kind in candidates:
            if kind == "im" and angle in (90.0, 270.0):
                keep = other > 0.0 if angle == 90.0 else other < 0.0
            elif kind == "re" and angle in (0.0, 180.0):
                keep = other < 0.0 if angle == 0.0 else other > 0.0
            else:
                continue
            ok = keep & (Y > 0.0) & np.isfinite(Y)
            f1 = np.where(ok, Mgl + J1 * (x * x + np.where(ok, Y, 0.0)), np.nan)
            curve = BoundaryCurve(name if branch == 0 else f"{name}#{branch + 1}",
                                  f"{name}: alpha1 = {angle:g} deg", arr, f1)
            if curve.present:
                curves.append(curve)
                branch += 1
    return tuple(curves)


@dataclass(frozen=True, slots=True)
class AreaMap:
    """Area codes of a grid of gains.

    Parameters
    ----------
    f2 : numpy.ndarray
        Rate gains of the grid columns, shape (n2,), N m s/rad.
    y : numpy.ndarray
        Vertical coordinate of the grid rows, shape (n1,): f1 (N m/rad) for ``kind="f1"``, or
        ``f1 - sqrt(Mgl/J) f2`` (N m/rad, the height above line c) for ``kind="sheared"``.
    f1 : numpy.ndarray
        Angle gain at each grid point, shape (n1, n2), N m/rad.
    codes : numpy.ndarray
        :func:`classify_grid` codes, shape (n1, n2).
    kind : str
        ``"f1"`` or ``"sheared"``.
    """

    f2: np.ndarray
    y: np.ndarray
    f1: np.ndarray
    codes: np.ndarray
    kind: str

    def __post_init__(self) -> None:
        if self.kind not in ("f1", "sheared"):
            raise ParameterError(f"AreaMap.kind must be 'f1' or 'sheared', got {self.kind!r}.")
        if self.codes.shape != (self.y.size, self.f2.size) or self.f1.shape != self.codes.shape:
            raise ParameterError("AreaMap arrays do not match the grid shape (n1, n2).")
        for name in ("f2", "y", "f1", "codes"):
            getattr(self, name).setflags(write=False)

    def areas(self) -> frozenset[str]:
        """Names of the areas present on the grid.

        Returns
        -------
        frozenset of str
            Subset of ``AREAS`` plus ``"H"``.
        """
        return frozenset(_CODES[c] for c in np.unique(self.codes) if c >= 0)


def area_map(
    robot: Robot,
    *,
    f2: np.ndarray | None = None,
    y: np.ndarray | None = None,
    kind: str = "f1",
    n: int = 400,
) -> AreaMap:
    """Classify a grid of gains.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    f2 : array_like, optional
        Grid columns, N m s/rad. Default: ``n`` log-spaced values over
        ``f2* [10^-2.5, 10^1.5]``, with ``f2*`` from :func:`meeting_point`.
    y : array_like, optional
        Grid rows (see :class:`AreaMap`). Default for ``kind="f1"``: f1 log-spaced over
        ``Mgl [1 + 1e-4, 2000]``; for ``kind="sheared"``: a window around the meeting point
        wide enough to show the areas C, E and F.
    kind : str, optional
        ``"f1"`` (default) or ``"sheared"``.
    n : int, optional
        Default grid size per axis (default 400).

    Returns
    -------
    AreaMap
        The classified grid.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ParameterError(f"n must be an integer >= 2, got {n!r}.")
    f2_star, _ = meeting_point(robot)
    Mgl = robot.Mgl
    r = math.sqrt(Mgl / robot.J)
    s = math.sqrt(Mgl / robot.J1)
    if kind == "f1":
        f2 = np.logspace(-2.5, 1.5, n) * f2_star if f2 is None else _f2_array(f2)
        y = np.geomspace(Mgl * (1.0 + 1e-4), Mgl * 2e3, n) if y is None else np.asarray(y, float)
        f1 = np.broadcast_to(y[:, None], (y.size, f2.size)).copy()
    elif kind == "sheared":
        f2 = np.linspace(0.45, 1.6, n) * f2_star if f2 is None else _f2_array(f2)
        h_e = Mgl * robot.J2 / robot.J
        top = max(3.0 * h_e, 3.0 * (s - r) * float(f2.max()))
        y = np.linspace(-top, 1.5 * top, n) if y is None else np.asarray(y, float)
        f1 = y[:, None] + r * f2[None, :]
    else:
        raise ParameterError(f"kind must be 'f1' or 'sheared', got {kind!r}.")
    codes = classify_grid(robot, f1, f2[None, :])
    return AreaMap(f2=np.array(f2, float), y=np.array(y, float), f1=f1, codes=codes, kind=kind)


def scan_areas(robot: Robot, *, n: int = 400) -> frozenset[str]:
    """Areas found on the default log grid and the sheared grid of :func:`area_map`.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    n : int, optional
        Grid size per axis (default 400).

    Returns
    -------
    frozenset of str
        The area names met; the paper's robot gives exactly the ten of :data:`AREAS`.
    """
    return area_map(robot, n=n).areas() | area_map(robot, kind="sheared", n=n).areas()


def representative_points(robot: Robot, *, n: int = 300) -> dict[str, AreaPoint]:
    """One point well inside each area present: the grid cell farthest from other areas.

    Depth is measured in grid cells (a Euclidean distance transform) on a central log grid
    (``f2* [10^-1.5, 10]``, ``f1`` in ``Mgl [1 + 1e-3, 100]``) and on the sheared grid of
    :func:`area_map`; the deeper of the two wins, so the thin areas near the meeting point are
    picked on the sheared grid.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    n : int, optional
        Grid size per axis (default 300).

    Returns
    -------
    dict
        Area name -> :class:`AreaPoint`, in the order of :data:`AREAS` (then ``"H"``).
    """
    from scipy.ndimage import distance_transform_edt

    f2_star, _ = meeting_point(robot)
    central = area_map(robot, f2=f2_star * np.logspace(-1.5, 1.0, n),
                       y=np.geomspace(robot.Mgl * (1.0 + 1e-3), robot.Mgl * 100.0, n))
    best: dict[str, tuple[float, float, float]] = {}
    for grid in (central, area_map(robot, kind="sheared", n=n)):
        for code in np.unique(grid.codes):
            if code < 0:
                continue
            mask = np.pad(grid.codes == code, 1, constant_values=False)
            depth = distance_transform_edt(mask)[1:-1, 1:-1]
            i, j = np.unravel_index(int(np.argmax(depth)), depth.shape)
            name = _CODES[code]
            if name not in best or depth[i, j] > best[name][0]:
                best[name] = (float(depth[i, j]), float(grid.f1[i, j]), float(grid.f2[j]))
    return {name: classify_area(robot, best[name][1], best[name][2])
            for name in _CODES if name in best}

