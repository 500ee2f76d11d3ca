"""Closed-loop and zero-dynamics polynomials, written once for every number type.

The functions here use only ``+ - * /`` so the same formulas serve floats, exact
:class:`fractions.Fraction` arithmetic (the certificate) and CasADi symbols (the NLPs).

Closed loop (seed Eq. 31 made monic, with the corrected sign of Eq. 13; ``docs/derivation.md``)::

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
    "closed_loop_numerators",
    "hurwitz_minor",
    "plant_coefficients",
    "plant_numerators",
    "shift_coefficients",
    "taylor_shift",
    "zero_dynamics_coefficients",
]

T = TypeVar("T")


def plant_numerators(Mgl: Any, J1: Any, K: Any) -> tuple[Any, Any, Any]:
    """``J`` times the coefficients of the linearised foot dynamics (Eq. 13-14).

    ``tau_ddot = a1 theta + a2 tau + b1 theta_ddot`` with ``a1 = -K Mgl / J``,
    ``a2 = (Mgl - K) / J`` and ``b1 = K J1 / J``. This is the one place where the plant is
    written: the state matrix (:func:`synth.model.plant.open_loop_matrices`), the closed-loop
    polynomial (Eq. 31) and the zero dynamics (Eq. 19) all derive from it, so a change of sign
    is a one-line edit. The sign of ``a2`` is the corrected one (the printed Eq. 13 has it
    reversed; ``docs/derivation.md``).

    Parameters
    ----------
    Mgl : number
        Gravity stiffness M*g*l, N m/rad.
    J1 : number
        Link inertia, kg m^2.
    K : number
        Sole stiffness, N m/rad.

    Returns
    -------
    tuple
        ``(J a1, J a2, J b1)``.
    """
    return (-K * Mgl, Mgl - K, K * J1)


def plant_coefficients(Mgl: Any, J: Any, J1: Any, K: Any) -> tuple[Any, Any, Any]:
    """Coefficients ``(a1, a2, b1)`` of the linearised foot dynamics (Eq. 14).

    :func:`plant_numerators` divided by ``J``.

    Parameters
    ----------
    Mgl : number
        Gravity stiffness M*g*l, N m/rad.
    J : number
        Total inertia J1 + J2, kg m^2.
    J1 : number
        Link inertia, kg m^2.
    K : number
        Sole stiffness, N m/rad.

    Returns
    -------
    tuple
        ``(a1, a2, b1)`` in 1/s^2, 1/s^2 and N m/rad.
    """
    n1, n2, nb = plant_numerators(Mgl, J1, K)
    return n1 / J, n2 / J, nb / J


def closed_loop_numerators(
    Mgl: Any, J: Any, J1: Any, kf1: Any, kf2: Any, k: Any, K: Any
) -> tuple[Any, Any, Any, Any, Any]:
    """Coefficients of ``J P(s)``, the closed-loop polynomial of Eq. 31 times ``J``.

    With ``u = theta_ddot = -k (f1 theta + f2 theta_dot + tau)`` and the plant of
    :func:`plant_numerators`, ``P(s) = (s^2 - a2)(s^2 + k f2 s + k f1) + k (a1 + b1 s^2)``. The
    form uses no division, so it also serves polynomial arithmetic over parameter boxes
    (:mod:`synth.model.multipoly`), where ``J`` itself varies.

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
        ``(J, J c3, J c2, J c1, J c0)``, highest power first.
    """
    Ja1, Ja2, Jb1 = plant_numerators(Mgl, J1, K)
    return (J, J * kf2, J * kf1 - Ja2 + k * Jb1, -Ja2 * kf2, k * Ja1 - Ja2 * kf1)


def closed_loop_coefficients(
    Mgl: Any, J: Any, J1: Any, kf1: Any, kf2: Any, k: Any, K: Any
) -> tuple[Any, Any, Any, Any]:
    """Coefficients ``(c3, c2, c1, c0)`` of the monic closed-loop polynomial (Eq. 31).

    :func:`closed_loop_numerators` divided by ``J``.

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
    _, n3, n2, n1, n0 = closed_loop_numerators(Mgl, J, J1, kf1, kf2, k, K)
    return n3 / J, n2 / J, n1 / J, n0 / J


def taylor_shift(coefficients: tuple[T, ...], a: T) -> tuple[T, ...]:
    """Coefficients of ``p(s - a)`` for any polynomial ``p``, highest power first.

    Repeated synthetic division (Horner's scheme), with only ``+ - *``; it serves numbers,
    fractions and :class:`synth.model.multipoly.Poly` alike.

    Parameters
    ----------
    coefficients : tuple
        Coefficients of ``p``, highest power first.
    a : number
        Shift, 1/s.

    Returns
    -------
    tuple
        Coefficients of ``p(s - a)``, highest power first.
    """
    c = list(coefficients)
    n = len(c) - 1
    for i in range(n):
        for j in range(1, n - i + 1):
            c[j] = c[j] - a * c[j - 1]
    return tuple(c)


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


def hurwitz_minor(q3: T, q2: T, q1: T, q0: T, *, q4: Any = 1) -> T:
    """Third Hurwitz minor ``D3 = q3 q2 q1 - q4 q1^2 - q3^2 q0`` of a quartic.

    With q4, q3, q2, q1, q0 > 0, the quartic is Hurwitz exactly when ``D3 > 0``
    (Lienard-Chipart).

    Parameters
    ----------
    q3, q2, q1, q0 : number
        Coefficients of the quartic.
    q4 : number, optional
        Leading coefficient (default 1: monic).

    Returns
    -------
    number
        ``D3``.
    """
    return q3 * q2 * q1 - q4 * q1 * q1 - q3 * q3 * q0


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
    # The k -> infinity limit of P(s) / k: (s^2 - a2)(f2 s + f1) + a1 + b1 s^2, times J.
    Ja1, Ja2, Jb1 = plant_numerators(Mgl, J1, K)
    return (f2 * J, f1 * J + Jb1, -Ja2 * f2, Ja1 - Ja2 * f1)
