"""Closed-loop and zero-dynamics polynomials, written once for every number type.

The functions here use only ``+ - * /`` so the same formulas serve floats, exact
:class:`fractions.Fraction` arithmetic (the certificate) and CasADi symbols (the NLPs).

Closed loop (seed Eq. 31 made monic, with the corrected sign of model-facts §1)::

    P(s) = s^4 + c3 s^3 + c2 s^2 + c1 s + c0
    c3 = k f2
    c2 = w2 + k f1 + k J1 K / J
    c1 = k f2 w2
    c0 = k (f1 (K - Mgl) - Mgl K) / J,        w2 = (K - Mgl) / J

Every coefficient is affine in K for fixed gains, and affine in (k f1, k f2, k) for fixed K.
"""

from __future__ import annotations

from typing import Any, TypeVar

__all__ = [
    "closed_loop_coefficients",
    "closed_loop_coefficients_affine",
    "hurwitz_minor",
    "shift_coefficients",
    "zero_dynamics_coefficients",
    "zero_dynamics_coefficients_affine",
]

T = TypeVar("T")


def closed_loop_coefficients(
    Mgl: Any, J: Any, J1: Any, kf1: Any, kf2: Any, k: Any, K: Any
) -> tuple[Any, Any, Any, Any]:
    """Coefficients ``(c3, c2, c1, c0)`` of the monic closed-loop polynomial (Eq. 31).

    Parameters
    ----------
    Mgl : number
        Gravity stiffness M*g*l, N m/rad.
    J : number
        Total inertia J1 + J2, kg m^2.
    J1 : number
        Link inertia, kg m^2.
    kf1 : number
        Product k*f1, 1/s^2.
    kf2 : number
        Product k*f2, 1/s.
    k : number
        ZMP compensation gain, rad/(N m s^2).
    K : number
        Sole stiffness, N m/rad.

    Returns
    -------
    tuple
        ``(c3, c2, c1, c0)`` in 1/s, 1/s^2, 1/s^3, 1/s^4.
    """
    w2 = (K - Mgl) / J
    c3 = kf2
    c2 = w2 + kf1 + k * J1 * K / J
    c1 = kf2 * w2
    c0 = (kf1 * (K - Mgl) - k * Mgl * K) / J
    return c3, c2, c1, c0


def closed_loop_coefficients_affine(
    Mgl: Any, J: Any, J1: Any, kf1: Any, kf2: Any, k: Any
) -> tuple[tuple[Any, Any, Any, Any], tuple[Any, Any, Any, Any]]:
    """Closed-loop coefficients as affine functions of K: ``c(K) = base + slope * K``.

    Parameters
    ----------
    Mgl, J, J1, kf1, kf2, k : number
        As in :func:`closed_loop_coefficients`.

    Returns
    -------
    base, slope : tuple
        Each ``(c3, c2, c1, c0)``; ``slope`` of c3 is zero.
    """
    base = (kf2, kf1 - Mgl / J, -kf2 * Mgl / J, -kf1 * Mgl / J)
    slope = (kf2 * 0, (1 + k * J1) / J, kf2 / J, (kf1 - k * Mgl) / J)
    return base, slope


def shift_coefficients(c3: T, c2: T, c1: T, c0: T, a: T) -> tuple[T, T, T, T]:
    """Coefficients of ``Q(s) = P(s - a)`` for the monic quartic ``P``.

    ``Q`` is Hurwitz exactly when every root of ``P`` has real part below ``-a``.

    Parameters
    ----------
    c3, c2, c1, c0 : number
        Coefficients of ``P`` (leading coefficient 1).
    a : number
        Shift, 1/s.

    Returns
    -------
    tuple
        ``(q3, q2, q1, q0)``.
    """
    q3 = c3 - 4 * a
    q2 = c2 - 3 * a * c3 + 6 * a * a
    q1 = c1 - 2 * a * c2 + 3 * a * a * c3 - 4 * a * a * a
    q0 = c0 - a * c1 + a * a * c2 - a * a * a * c3 + a * a * a * a
    return q3, q2, q1, q0


def hurwitz_minor(q3: T, q2: T, q1: T, q0: T) -> T:
    """Third Hurwitz minor ``D3 = q3 q2 q1 - q1^2 - q3^2 q0`` of a monic quartic.

    With q3, q2, q1, q0 > 0, the quartic is Hurwitz exactly when ``D3 > 0``
    (Lienard-Chipart).

    Parameters
    ----------
    q3, q2, q1, q0 : number
        Coefficients of the monic quartic.

    Returns
    -------
    number
        ``D3``.
    """
    return q3 * q2 * q1 - q1 * q1 - q3 * q3 * q0


def zero_dynamics_coefficients(
    Mgl: Any, J: Any, J1: Any, f1: Any, f2: Any, K: Any
) -> tuple[Any, Any, Any, Any]:
    """Coefficients of the zero-dynamics cubic (seed Eq. 19), highest power first.

    ``f2 J s^3 + (f1 J + J1 K) s^2 + f2 (K - Mgl) s + f1 (K - Mgl) - Mgl K``.

    Parameters
    ----------
    Mgl, J, J1 : number
        As in :func:`closed_loop_coefficients`.
    f1 : number
        Angle gain, N m/rad.
    f2 : number
        Rate gain, N m s/rad.
    K : number
        Sole stiffness, N m/rad.

    Returns
    -------
    tuple
        Four coefficients, highest power first.
    """
    return (f2 * J, f1 * J + J1 * K, f2 * (K - Mgl), f1 * (K - Mgl) - Mgl * K)


def zero_dynamics_coefficients_affine(
    Mgl: Any, J: Any, J1: Any, f1: Any, f2: Any
) -> tuple[tuple[Any, Any, Any, Any], tuple[Any, Any, Any, Any]]:
    """The zero-dynamics cubic (Eq. 19) as ``D(s) + K N(s)``, the root-locus form of Eq. 21.

    ``D(s) = (f2 s + f1)(J s^2 - Mgl)`` (roots Eq. 22) and ``N(s) = J1 s^2 + f2 s + f1 - Mgl``
    (roots Eq. 23); :func:`zero_dynamics_coefficients` equals ``D + K N`` term by term.

    Parameters
    ----------
    Mgl, J, J1, f1, f2 : number
        As in :func:`zero_dynamics_coefficients`.

    Returns
    -------
    D, N : tuple
        Each four coefficients, highest power first; the leading one of N is zero.
    """
    D = (f2 * J, f1 * J, -f2 * Mgl, -f1 * Mgl)
    N = (f2 * 0, J1, f2, f1 - Mgl)
    return D, N
