"""Decay rates at one stiffness, the foot-mode bound and its closed-form optimum.

The closed forms (:func:`nominal_optimum`, :func:`declustered_optimum`,
:func:`gains_for_coefficients`) are the paper's quartic theory: they take a :class:`Robot` (the
paper's loop of it) or a :class:`~synth.model.loop.Loop` whose model is that quartic, and refuse
any other loop (an actuator or sensor lag, a user's loop) with a message.

The decay rate of a stable loop is ``-max Re(closed-loop roots)``, 1/s. At one stiffness K no gains
exceed the foot-mode frequency ``w = sqrt((K - Mgl)/J)``; it is reached only by a quadruple root at
``-w``, with the gains of :func:`nominal_optimum` (proof: ``docs/theory.md``).
"""

from __future__ import annotations

import numpy as np

from synth.errors import ParameterError
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.model.plant import closed_loop_matrix
from synth.model.polynomials import closed_loop_coefficients, plant_coefficients

__all__ = [
    "decay_rate_at",
    "decay_rates",
    "declustered_optimum",
    "gains_for_coefficients",
    "nominal_optimum",
    "polynomial_decay_rates",
    "quartic_robot",
    "upper_bound",
]


def decay_rate_at(robot: Robot, gains: Gains, K: float) -> float:
    """Decay rate ``-max Re(eig(A - k B C))`` at one stiffness, 1/s (negative if unstable).

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.

    Returns
    -------
    float
        From the eigenvalues of the closed-loop state matrix.
    """
    return float(-np.max(np.linalg.eigvals(closed_loop_matrix(robot, gains, K)).real))


def polynomial_decay_rates(c3: np.ndarray, c2: np.ndarray, c1: np.ndarray,
                           c0: np.ndarray) -> np.ndarray:
    """Decay rates ``-max Re(root)`` of monic quartics, vectorised, 1/s.

    Parameters
    ----------
    c3, c2, c1, c0 : array_like
        Coefficients of ``s^4 + c3 s^3 + c2 s^2 + c1 s + c0`` (broadcast together).

    Returns
    -------
    numpy.ndarray
        From the eigenvalues of the companion matrices.
    """
    c = np.broadcast_arrays(*(np.atleast_1d(np.asarray(x, dtype=float)) for x in (c3, c2, c1, c0)))
    C = np.zeros((c[0].size, 4, 4))
    C[:, 0, :] = -np.stack([x.ravel() for x in c], axis=1)
    C[:, 1, 0] = C[:, 2, 1] = C[:, 3, 2] = 1.0
    return -np.max(np.linalg.eigvals(C).real, axis=1)


def decay_rates(robot: Robot, gains: Gains, K: np.ndarray) -> np.ndarray:
    """Vectorised :func:`decay_rate_at` over an array of stiffness values.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : array_like
        Sole stiffness values, N m/rad.

    Returns
    -------
    numpy.ndarray
        Decay rate at each K, 1/s, from the roots of Eq. 31.
    """
    K = np.atleast_1d(np.asarray(K, dtype=float))
    c = closed_loop_coefficients(robot.Mgl, robot.J, robot.J1, gains.k * gains.f1,
                                 gains.k * gains.f2, gains.k, K)
    return polynomial_decay_rates(*c)


def upper_bound(robot: Robot, interval: StiffnessInterval) -> float:
    """Largest robust decay rate any gains could reach on the interval: ``w(K_min)``, 1/s.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    interval : StiffnessInterval
        Stiffness interval; must have ``K_min > Mgl``.

    Returns
    -------
    float
        ``sqrt((K_min - Mgl) / J)``.
    """
    interval.check_feasible(robot)
    return robot.foot_mode(interval.K_min)


def quartic_robot(plant: Robot | Loop, by: str) -> Robot:
    """The robot of the paper's quartic loop, or a refusal for any other loop.

    Parameters
    ----------
    plant : Robot or Loop
        A robot (its paper loop) or a loop.
    by : str
        The function asking, for the message.

    Returns
    -------
    Robot
        The robot.

    Raises
    ------
    ParameterError
        For a loop that is not the paper's quartic, or another type.
    """
    if isinstance(plant, Robot):
        return plant
    if isinstance(plant, Loop):
        if not plant.quartic:
            raise ParameterError(
                f"{by} is the paper's quartic theory (a quadruple root at -w(K) of the "
                f"4th-order loop); loop {plant.model.name!r} has order {plant.order}. Use "
                "synth.synthesize(problem), which designs any loop, or pass the Robot for the "
                "paper's loop.")
        return plant.robot
    raise ParameterError(f"{by} expects a Robot or a Loop, got {type(plant).__name__}.")


def nominal_optimum(robot: Robot | Loop, K: float) -> Gains:
    """Gains that place a quadruple closed-loop root at ``-w(K)``: the best decay at one K.

    Parameters
    ----------
    robot : Robot or Loop
        Robot parameters (a Loop must be the paper's quartic; others are refused).
    K : float
        Sole stiffness, N m/rad; must exceed Mgl.

    Returns
    -------
    Gains
        ``k = 4 w^4 J / (K (J1 w^2 + Mgl))``, ``f2 = 4 w / k``, ``f1 = (5 w^2 - k J1 K / J) / k``.
    """
    robot = quartic_robot(robot, "nominal_optimum")
    w = robot.foot_mode(K)
    # (s + w)^4: c3 = 4 w, c2 = 6 w^2, c0 = w^4 (and c1 = 4 w^3 = c3 w^2 follows)
    return gains_for_coefficients(robot, K, c3=4.0 * w, c2=6.0 * w**2, c0=w**4)


def gains_for_coefficients(robot: Robot | Loop, K: float, *, c3: float, c2: float,
                           c0: float) -> Gains:
    """The gains whose closed loop at stiffness K has the coefficients ``c3``, ``c2``, ``c0``.

    Eq. 31 gives ``c3 = k f2``, ``c2 = k f1 - a2 + k b1`` and ``c0 = k a1 - a2 k f1`` with the
    plant coefficients ``(a1, a2, b1)`` of :func:`synth.model.polynomials.plant_coefficients`:
    linear in ``(k f1, k)`` once ``c3`` fixes ``k f2``. (``c1 = -a2 c3`` for every choice of
    gains, so it cannot be chosen.)

    Parameters
    ----------
    robot : Robot or Loop
        Robot parameters (a Loop must be the paper's quartic; others are refused).
    K : float
        Sole stiffness, N m/rad.
    c3, c2, c0 : float
        Wanted coefficients of s^3 (1/s), s^2 (1/s^2) and s^0 (1/s^4).

    Returns
    -------
    Gains
        The unique gains with these coefficients.
    """
    robot = quartic_robot(robot, "gains_for_coefficients")
    a1, a2, b1 = plant_coefficients(robot.Mgl, robot.J, robot.J1, K)
    k = (c0 + a2 * (c2 + a2)) / (a1 + a2 * b1)
    kf1 = c2 + a2 - b1 * k
    return Gains(f1=kf1 / k, f2=c3 / k, k=k)


def declustered_optimum(
    robot: Robot | Loop, K: float, *, shortfall: float, split: float = 3.0
) -> Gains:
    """Gains with distinct root pairs ``-a +- i b1``, ``-a +- i b2``, ``a = w (1 - shortfall)``.

    The quadruple root of :func:`nominal_optimum` is the exact optimum but the worst possible
    place for rounding: float gains move it by about ``eps^(1/4)`` (2e-4 relative). Spreading
    the roots by about ``sqrt(shortfall) w`` gives up ``shortfall`` of the rate and makes the
    roots' sensitivity to rounding ``eps / shortfall^1.5``, so a shortfall near 1e-7 certifies
    within about 1e-7 of ``w``. Since ``c1 = c3 w^2`` for all gains,
    ``b1^2 + b2^2 = 2 (w^2 - a^2)``; ``split`` is ``b1^2 / b2^2``.

    Parameters
    ----------
    robot : Robot or Loop
        Robot parameters (a Loop must be the paper's quartic; others are refused).
    K : float
        Sole stiffness, N m/rad; must exceed Mgl.
    shortfall : float
        Relative decay rate given up, in (0, 1).
    split : float, optional
        Ratio ``b1^2 / b2^2`` of the squared imaginary parts (default 3).

    Returns
    -------
    Gains
        Gains whose closed loop at K is ``(s^2 + 2 a s + a^2 + b1^2)(s^2 + 2 a s + a^2 + b2^2)``.
    """
    robot = quartic_robot(robot, "declustered_optimum")
    w = robot.foot_mode(K)
    a = w * (1.0 - shortfall)
    total = 2.0 * (w * w - a * a)
    b1sq, b2sq = total * split / (1.0 + split), total / (1.0 + split)
    return gains_for_coefficients(robot, K, c3=4.0 * a, c2=6.0 * a * a + b1sq + b2sq,
                                  c0=(a * a + b1sq) * (a * a + b2sq))
