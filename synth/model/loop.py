"""The closed loop as one object: its order, coordinates, state space and polynomials.

Everything outside :mod:`synth.model` reaches the plant through a :class:`Loop`: a
:class:`LoopModel` (the structure: order, named states, parameter coordinates, and the formulas
of the closed-loop state matrix and characteristic polynomial) together with the values of its
fixed parameters. The formulas use only ``+ - *`` (and, in the state matrix, ``/``), so the same
code serves floats, numpy arrays, exact rationals (gmpy2 and python-flint), CasADi symbols, ball
arithmetic and the polynomials over parameter boxes of :mod:`synth.model.multipoly`.

Models here:

- :class:`CompliantSole`: the seed paper's loop (order 4, Eq. 14 with the corrected sign of
  Eq. 13, feedback Eq. 17-18), optionally with a first-order **actuator lag** between the
  commanded and the actual body acceleration (time constant ``ta``, one more state) and a
  first-order **sensor low-pass** on the measured ankle torque (time constant ``ts``, one more
  state): orders 4, 5 and 6.
- :class:`MatrixModel`: a loop a user builds from a closed-loop state matrix whose entries are
  polynomials in the coordinates and the gains; its characteristic polynomial comes from the
  generic route (:func:`faddeev_leverrier`).

For the compliant-sole family, with ``Den(s) = J s^4 + (K - Mgl) s^2`` (the plant's poles times
``J``), ``N_theta(s) = (J s^2 + K - Mgl)(f2 s + f1)`` (angle and rate feedback) and
``N_tau(s) = K J1 s^2 - K Mgl`` (torque feedback), the division-free characteristic polynomial is
(``docs/loops.md``)::

    (ta s + 1)(ts s + 1) Den(s) + k ((ts s + 1) N_theta(s) + N_tau(s))

without the factor of a lag that is absent. Every coefficient is multi-affine in
``(f1, f2, k, K, Mgl, J1, J2, ta, ts)``; for fixed gains it is affine in K. The paper's quartic
(``ta = ts = 0``) is :func:`synth.model.polynomials.closed_loop_numerators`, the fast path a test
proves identical to the generic route.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from synth.errors import ParameterError
from synth.model.parameters import (
    ROBOT_PARAMETERS,
    Gains,
    ParameterSpec,
    Robot,
    StiffnessInterval,
)
from synth.model.polynomials import closed_loop_numerators, plant_numerators

if TYPE_CHECKING:
    import control

__all__ = [
    "ACTUATOR_LAG",
    "SENSOR_LAG",
    "CompliantSole",
    "Loop",
    "LoopModel",
    "MatrixModel",
    "damping_ratios",
    "decay_rates_of",
    "faddeev_leverrier",
    "polynomial_roots",
]

ACTUATOR_LAG = ParameterSpec("ta", "s", "time constant of the actuator's first-order lag",
                             1e-6, 1.0)
"""Actuator lag: ``ta u_dot = u_cmd - u`` between the commanded and the actual body
acceleration."""

SENSOR_LAG = ParameterSpec("ts", "s", "time constant of the torque sensor's first-order low-pass",
                           1e-6, 1.0)
"""Sensor low-pass: ``ts tau_m_dot = tau - tau_m`` on the measured ankle torque (the ZMP)."""


# --------------------------------------------------------------------------------------------
# Generic algebra: characteristic polynomial of a matrix, roots, decay and damping
# --------------------------------------------------------------------------------------------


def faddeev_leverrier(A: Sequence[Sequence[Any]]) -> tuple[Any, ...]:
    """Coefficients of ``det(s I - A)``, highest power first (leading 1), for any number type.

    The Faddeev-LeVerrier recursion ``M_1 = I``, ``c_j = -tr(A M_j) / j``,
    ``M_{j+1} = A M_j + c_j I`` needs only ring operations and division by the integers
    ``1..n``, so it serves floats, rationals, CasADi symbols, balls and
    :class:`~synth.model.multipoly.Poly` alike.

    Parameters
    ----------
    A : sequence of sequences
        Square matrix (rows), entries of one number type.

    Returns
    -------
    tuple
        ``(1, c_1, ..., c_n)``.
    """
    n = len(A)
    if n == 0 or any(len(row) != n for row in A):
        raise ParameterError(f"faddeev_leverrier needs a square matrix, got {n} rows.")
    zero = A[0][0] * 0
    one = zero + 1
    M = [[one if i == j else zero for j in range(n)] for i in range(n)]
    out: list[Any] = [one]
    for j in range(1, n + 1):
        AM = [[sum((A[i][m] * M[m][c] for m in range(n)), zero) for c in range(n)]
              for i in range(n)]
        cj = -sum((AM[i][i] for i in range(n)), zero) / j
        out.append(cj)
        M = [[AM[i][c] + (cj if i == c else zero) for c in range(n)] for i in range(n)]
    return tuple(out)


def polynomial_roots(coefficients: Any) -> np.ndarray:
    """Roots of many polynomials at once (companion-matrix eigenvalues), floating point.

    Parameters
    ----------
    coefficients : array_like
        Shape ``(..., n + 1)``, highest power first; the leading coefficient must be nonzero.

    Returns
    -------
    numpy.ndarray
        Complex, shape ``(..., n)``.
    """
    c = np.asarray(coefficients, dtype=float)
    n = c.shape[-1] - 1
    flat = c.reshape(-1, n + 1)
    C = np.zeros((flat.shape[0], n, n))
    C[:, 0, :] = -flat[:, 1:] / flat[:, :1]
    idx = np.arange(n - 1)
    C[:, idx + 1, idx] = 1.0
    return np.linalg.eigvals(C).reshape(*c.shape[:-1], n)


def decay_rates_of(roots: Any) -> np.ndarray:
    """Decay rate ``-max Re s`` over the last axis of an array of roots, 1/s.

    Parameters
    ----------
    roots : array_like
        Complex roots, shape ``(..., n)``.

    Returns
    -------
    numpy.ndarray
        Shape ``(...)``; negative when a root lies in the right half-plane.
    """
    return -np.max(np.asarray(roots).real, axis=-1)


def damping_ratios(roots: Any) -> np.ndarray:
    """Damping ratio ``-Re s / |s|`` of each root; a root at ``s = 0`` has damping 0.

    The one convention of synth: the ratio is 1 on the negative real axis, -1 on the positive
    real axis, and 0 at the origin (a root there neither decays nor oscillates).

    Parameters
    ----------
    roots : array_like
        Complex roots, any shape.

    Returns
    -------
    numpy.ndarray
        Same shape, in [-1, 1].
    """
    r = np.asarray(roots, dtype=complex)
    mod = np.abs(r)
    return np.where(mod > 0, -r.real / np.where(mod > 0, mod, 1.0), 0.0)


# --------------------------------------------------------------------------------------------
# Loop models: the structure and the formulas
# --------------------------------------------------------------------------------------------


def _poly_add(p: Sequence[Any], q: Sequence[Any]) -> list[Any]:
    """Sum of two polynomials, highest power first."""
    n = max(len(p), len(q))
    p = [0] * (n - len(p)) + list(p)
    q = [0] * (n - len(q)) + list(q)
    return [a + b for a, b in zip(p, q, strict=True)]


def _poly_mul(p: Sequence[Any], q: Sequence[Any]) -> list[Any]:
    """Product of two polynomials, highest power first."""
    out: list[Any] = [0] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        for j, b in enumerate(q):
            out[i + j] = out[i + j] + a * b
    return out


@dataclass(frozen=True)
class LoopModel:
    """Structure of a closed loop: what every certificate, program and view needs to know.

    Subclasses give the formulas. Attributes are fixed per model; values live in :class:`Loop`.

    Parameters
    ----------
    name : str
        Short name (``"compliant-sole"``, ``"compliant-sole+actuator-lag"``, ...).
    """

    name: str

    @property
    def order(self) -> int:
        """Closed-loop order n: the number of states."""
        return len(self.states)

    @property
    def states(self) -> tuple[str, ...]:
        """Names of the states, in the order of the state matrix."""
        raise NotImplementedError

    @property
    def parameters(self) -> tuple[ParameterSpec, ...]:
        """The fixed parameters a :class:`Loop` of this model gives values for (not K)."""
        raise NotImplementedError

    @property
    def coordinates(self) -> tuple[str, ...]:
        """Coordinates the formulas take, K first; every coefficient is a polynomial in them."""
        raise NotImplementedError

    @property
    def quartic(self) -> bool:
        """Whether the seed paper's quartic theory applies (areas, guidelines, closed forms,
        the foot-mode bound): true only for the paper's own loop."""
        return False

    @property
    def K_degree(self) -> int:
        """Largest degree in K of a characteristic coefficient, for fixed gains."""
        return 1

    def coordinate_values(self, params: Mapping[str, Any], K: Any) -> dict[str, Any]:
        """The coordinates from parameter values, in their own number type.

        Parameters
        ----------
        params : mapping
            A value for each of :attr:`parameters` (by name).
        K : number
            Sole stiffness, N m/rad.

        Returns
        -------
        dict
            A value for each of :attr:`coordinates`.
        """
        raise NotImplementedError

    def numerators(self, x: Mapping[str, Any], kf1: Any, kf2: Any, k: Any) -> tuple[Any, ...]:
        """Characteristic polynomial without division, highest power first.

        Parameters
        ----------
        x : mapping
            A value for each of :attr:`coordinates`.
        kf1, kf2, k : number
            Gain products ``k f1`` (1/s^2), ``k f2`` (1/s) and the gain ``k``.

        Returns
        -------
        tuple
            ``order + 1`` coefficients; the leading one is positive for valid parameters.
        """
        raise NotImplementedError

    def closed_loop_matrix(self, x: Mapping[str, Any], f1: Any, f2: Any, k: Any
                           ) -> list[list[Any]]:
        """Closed-loop state matrix (rows), in the order of :attr:`states`.

        Parameters
        ----------
        x : mapping
            A value for each of :attr:`coordinates`.
        f1, f2, k : number
            The gains.

        Returns
        -------
        list of list
            ``order x order`` entries.
        """
        raise NotImplementedError


@dataclass(frozen=True)
class CompliantSole(LoopModel):
    """The seed paper's loop, optionally with an actuator lag and a sensor low-pass.

    States ``theta, theta_dot, tau, tau_dot`` (Eq. 14), then ``u`` (the actual body
    acceleration, with an actuator lag) and ``tau_m`` (the measured torque, with a sensor
    low-pass). Input ``u_cmd = -k y``, output ``y = f1 theta + f2 theta_dot + tau_m`` (``tau``
    without a sensor low-pass).

    Parameters
    ----------
    name : str, optional
        Set from the lags.
    actuator_lag : bool, optional
        Add the actuator's first-order lag (coordinate ``ta``).
    sensor_lag : bool, optional
        Add the sensor's first-order low-pass (coordinate ``ts``).
    """

    name: str = ""
    actuator_lag: bool = False
    sensor_lag: bool = False

    def __post_init__(self) -> None:
        parts = ["compliant-sole"]
        if self.actuator_lag:
            parts.append("actuator-lag")
        if self.sensor_lag:
            parts.append("sensor-lag")
        object.__setattr__(self, "name", "+".join(parts))

    @property
    def states(self) -> tuple[str, ...]:
        """Names of the states."""
        extra = (("u",) if self.actuator_lag else ()) + (("tau_m",) if self.sensor_lag else ())
        return ("theta", "theta_dot", "tau", "tau_dot", *extra)

    @property
    def parameters(self) -> tuple[ParameterSpec, ...]:
        """Robot parameters, then ``ta`` and ``ts`` when present."""
        extra = ((ACTUATOR_LAG,) if self.actuator_lag else ()) + (
            (SENSOR_LAG,) if self.sensor_lag else ())
        return (*ROBOT_PARAMETERS, *extra)

    @property
    def coordinates(self) -> tuple[str, ...]:
        """``(K, Mgl, J1, J2)``, then ``ta`` and ``ts`` when present."""
        extra = (("ta",) if self.actuator_lag else ()) + (("ts",) if self.sensor_lag else ())
        return ("K", "Mgl", "J1", "J2", *extra)

    @property
    def quartic(self) -> bool:
        """True without lags: the paper's loop."""
        return not (self.actuator_lag or self.sensor_lag)

    def coordinate_values(self, params: Mapping[str, Any], K: Any) -> dict[str, Any]:
        """``Mgl = M g l`` (in the values' own arithmetic), ``J1``, ``J2`` and the lags.

        Parameters
        ----------
        params : mapping
            ``M, g, l, J1, J2`` and ``ta``/``ts`` when present.
        K : number
            Sole stiffness, N m/rad.

        Returns
        -------
        dict
            A value for each coordinate.
        """
        x = {"K": K, "Mgl": params["M"] * params["g"] * params["l"], "J1": params["J1"],
             "J2": params["J2"]}
        if self.actuator_lag:
            x["ta"] = params["ta"]
        if self.sensor_lag:
            x["ts"] = params["ts"]
        return x

    def numerators(self, x: Mapping[str, Any], kf1: Any, kf2: Any, k: Any) -> tuple[Any, ...]:
        """``(ta s + 1)(ts s + 1) Den + k ((ts s + 1) N_theta + N_tau)``, highest power first.

        Parameters
        ----------
        x : mapping
            Coordinates ``K, Mgl, J1, J2`` (and ``ta``, ``ts``).
        kf1, kf2, k : number
            ``k f1``, ``k f2`` and ``k``.

        Returns
        -------
        tuple
            ``order + 1`` coefficients; the leading one is ``J ta ts`` (factors present).
        """
        K, Mgl, J1 = x["K"], x["Mgl"], x["J1"]
        J = J1 + x["J2"]
        if self.quartic:
            return closed_loop_numerators(Mgl, J, J1, kf1, kf2, k, K)
        Ja1, Ja2, Jb1 = plant_numerators(Mgl, J1, K)
        den = [J, 0 * J, -Ja2, 0 * J, 0 * J]  # J s^4 + (K - Mgl) s^2
        n_theta = [J * kf2, J * kf1, -Ja2 * kf2, -Ja2 * kf1]  # k (J s^2 + K - Mgl)(f2 s + f1)
        n_tau = [k * Jb1, 0 * J, k * Ja1]  # k (K J1 s^2 - K Mgl)
        if self.sensor_lag:
            lag = [x["ts"], 1]
            den = _poly_mul(lag, den)
            n_theta = _poly_mul(lag, n_theta)
        if self.actuator_lag:
            den = _poly_mul([x["ta"], 1], den)
        return tuple(_poly_add(den, _poly_add(n_theta, n_tau)))

    def open_loop(self, x: Mapping[str, Any]) -> tuple[list[list[Any]], list[Any]]:
        """Open-loop state matrix A and input column B (input ``u_cmd``).

        Parameters
        ----------
        x : mapping
            Coordinates.

        Returns
        -------
        A : list of list
            ``order x order`` entries (uses division by J, ta and ts).
        B : list
            ``order`` entries.
        """
        K, Mgl, J1 = x["K"], x["Mgl"], x["J1"]
        J = J1 + x["J2"]
        Ja1, Ja2, Jb1 = plant_numerators(Mgl, J1, K)
        a1, a2, b1 = Ja1 / J, Ja2 / J, Jb1 / J
        n = self.order
        z = 0 * J
        A = [[z] * n for _ in range(n)]
        B = [z] * n
        A[0][1] = z + 1
        A[2][3] = z + 1
        A[3][0], A[3][2] = a1, a2
        if self.actuator_lag:
            iu = self.states.index("u")
            A[1][iu] = z + 1  # theta_ddot = u
            A[3][iu] = b1
            A[iu][iu] = -1 / x["ta"]
            B[iu] = 1 / x["ta"]
        else:
            B[1], B[3] = z + 1, b1
        if self.sensor_lag:
            im = self.states.index("tau_m")
            A[im][2] = 1 / x["ts"]
            A[im][im] = -1 / x["ts"]
        return A, B

    def output_row(self, f1: Any, f2: Any) -> list[Any]:
        """Measurement row C of ``y = f1 theta + f2 theta_dot + tau`` (or ``+ tau_m``).

        Parameters
        ----------
        f1, f2 : number
            Angle and rate gains.

        Returns
        -------
        list
            ``order`` entries.
        """
        z = 0 * f1
        C = [z] * self.order
        C[0], C[1] = f1, f2
        C[self.states.index("tau_m") if self.sensor_lag else 2] = z + 1
        return C

    def closed_loop_matrix(self, x: Mapping[str, Any], f1: Any, f2: Any, k: Any
                           ) -> list[list[Any]]:
        """``A - k B C``.

        Parameters
        ----------
        x : mapping
            Coordinates.
        f1, f2, k : number
            The gains.

        Returns
        -------
        list of list
            ``order x order`` entries.
        """
        A, B = self.open_loop(x)
        C = self.output_row(f1, f2)
        return [[A[i][j] - k * B[i] * C[j] for j in range(self.order)] for i in range(self.order)]


@dataclass(frozen=True)
class MatrixModel(LoopModel):
    """A loop given by its closed-loop state matrix, entries polynomial in coordinates and gains.

    Parameters
    ----------
    name : str
        The model's name.
    state_names : tuple of str
        Names of the states (their number is the order).
    parameter_specs : tuple of ParameterSpec
        The fixed parameters (each is also a coordinate, in this order after K).
    matrix : callable
        ``matrix(x, f1, f2, k) -> rows``: the closed-loop state matrix from the coordinates
        (a mapping with ``"K"`` and each parameter) and the gains, using only ``+ - *`` and
        integer constants (give any other constant as a parameter, so that the exact
        certificates can carry its exact value).
    K_degree_bound : int, optional
        Largest degree in K of the characteristic coefficients (default: the order, which
        always bounds it when every entry is affine in K).
    """

    state_names: tuple[str, ...] = ()
    parameter_specs: tuple[ParameterSpec, ...] = ()
    matrix: Callable[..., Sequence[Sequence[Any]]] | None = field(default=None, compare=False)
    K_degree_bound: int | None = None

    def __post_init__(self) -> None:
        if not self.state_names:
            raise ParameterError("MatrixModel needs at least one state name.")
        if self.matrix is None or not callable(self.matrix):
            raise ParameterError("MatrixModel needs matrix(x, f1, f2, k) -> rows.")
        names = [p.name for p in self.parameter_specs]
        if "K" in names or len(set(names)) != len(names):
            raise ParameterError(
                f"MatrixModel parameters must be distinct and not 'K', got {names}.")

    @property
    def states(self) -> tuple[str, ...]:
        """Names of the states."""
        return tuple(self.state_names)

    @property
    def parameters(self) -> tuple[ParameterSpec, ...]:
        """The fixed parameters."""
        return tuple(self.parameter_specs)

    @property
    def coordinates(self) -> tuple[str, ...]:
        """``K`` and the parameters."""
        return ("K", *(p.name for p in self.parameter_specs))

    @property
    def K_degree(self) -> int:
        """Declared bound, else the order."""
        return self.K_degree_bound if self.K_degree_bound is not None else self.order

    def coordinate_values(self, params: Mapping[str, Any], K: Any) -> dict[str, Any]:
        """The parameters themselves, and K.

        Parameters
        ----------
        params : mapping
            A value per parameter.
        K : number
            Sole stiffness, N m/rad.

        Returns
        -------
        dict
            Coordinates.
        """
        return {"K": K, **{p.name: params[p.name] for p in self.parameter_specs}}

    def closed_loop_matrix(self, x: Mapping[str, Any], f1: Any, f2: Any, k: Any
                           ) -> list[list[Any]]:
        """The user's matrix.

        Parameters
        ----------
        x : mapping
            Coordinates.
        f1, f2, k : number
            The gains.

        Returns
        -------
        list of list
            ``order x order`` entries.
        """
        rows = [list(r) for r in self.matrix(x, f1, f2, k)]  # type: ignore[misc]
        if len(rows) != self.order or any(len(r) != self.order for r in rows):
            raise ParameterError(
                f"MatrixModel {self.name!r}: matrix() must return {self.order}x{self.order} "
                f"rows, got {len(rows)} rows.")
        return rows

    def numerators(self, x: Mapping[str, Any], kf1: Any, kf2: Any, k: Any) -> tuple[Any, ...]:
        """Characteristic polynomial by :func:`faddeev_leverrier` (leading 1).

        The gains are recovered as ``f1 = kf1 / k`` and ``f2 = kf2 / k``, so ``k`` must be
        nonzero and its number type must divide.

        Parameters
        ----------
        x : mapping
            Coordinates.
        kf1, kf2, k : number
            ``k f1``, ``k f2`` and ``k``.

        Returns
        -------
        tuple
            ``order + 1`` coefficients.
        """
        return faddeev_leverrier(self.closed_loop_matrix(x, kf1 / k, kf2 / k, k))


# --------------------------------------------------------------------------------------------
# A loop: a model and the values of its parameters
# --------------------------------------------------------------------------------------------


def _build_compliant_sole(cls: type, robot: Robot, actuator: Any, sensor: Any) -> Loop:
    model = CompliantSole(actuator_lag=actuator is not None, sensor_lag=sensor is not None)
    values = {"M": robot.M, "g": robot.g, "l": robot.l, "J1": robot.J1, "J2": robot.J2}
    if actuator is not None:
        values["ta"] = actuator
    if sensor is not None:
        values["ts"] = sensor
    return cls.of(model, values)


@functools.lru_cache(maxsize=4096, typed=True)
def _compliant_sole(robot: Robot, actuator: Any, sensor: Any) -> Loop:
    """:meth:`Loop.compliant_sole`, built once per robot and lags (loops are immutable, and
    problems, certificates and searches ask for the same loop many times)."""
    return _build_compliant_sole(Loop, robot, actuator, sensor)


@functools.lru_cache(maxsize=4096)
def _robot_of(values: tuple[tuple[str, float], ...]) -> Robot:
    """The (immutable) robot of a compliant-sole loop's values, built once: the certificates
    and the synthesis ask for it many times per call."""
    given = dict(values)
    return Robot(**{p.name: given[p.name] for p in ROBOT_PARAMETERS})


@dataclass(frozen=True, slots=True)
class Loop:
    """One closed loop with the values of its fixed parameters: the plant the code works on.

    Parameters
    ----------
    model : LoopModel
        The structure (:class:`CompliantSole` for the paper's loop and its lags).
    values : tuple of (str, float)
        A value for each of ``model.parameters``, as ``(name, value)`` pairs (use
        :meth:`compliant_sole` or :meth:`of` to build it from a mapping).
    """

    model: LoopModel
    values: tuple[tuple[str, float], ...]

    def __post_init__(self) -> None:
        if not isinstance(self.model, LoopModel):
            raise ParameterError(
                f"Loop.model must be a LoopModel, got {type(self.model).__name__}.")
        given = dict(self.values)
        names = [p.name for p in self.model.parameters]
        missing = [n for n in names if n not in given]
        extra = sorted(set(given) - set(names))
        if missing or extra:
            raise ParameterError(
                f"loop {self.model.name!r} needs values for {', '.join(names)}; missing "
                f"{missing or 'none'}, unexpected {extra or 'none'}.")
        checked = tuple((p.name, p.check(given[p.name])) for p in self.model.parameters)
        object.__setattr__(self, "values", checked)

    # construction ------------------------------------------------------------------------

    @classmethod
    def of(cls, model: LoopModel, values: Mapping[str, float]) -> Loop:
        """A loop of ``model`` with parameter values from a mapping.

        Parameters
        ----------
        model : LoopModel
            The structure.
        values : mapping
            A value per parameter of the model.

        Returns
        -------
        Loop
            The loop.
        """
        return cls(model, tuple(values.items()))

    @classmethod
    def compliant_sole(cls, robot: Robot, *, actuator: float | None = None,
                       sensor: float | None = None) -> Loop:
        """The paper's loop for ``robot``, with optional lags.

        Parameters
        ----------
        robot : Robot
            Robot parameters.
        actuator : float, optional
            Actuator lag time constant ``ta``, s (None: no lag).
        sensor : float, optional
            Sensor low-pass time constant ``ts``, s (None: no filter).

        Returns
        -------
        Loop
            Order 4, 5 or 6.
        """
        if not isinstance(robot, Robot):
            raise ParameterError(f"compliant_sole expects a Robot, got {type(robot).__name__}.")
        if cls is Loop:
            try:
                return _compliant_sole(robot, actuator, sensor)
            except TypeError:  # an unhashable time constant: validated (and refused) below
                pass
        return _build_compliant_sole(cls, robot, actuator, sensor)

    @classmethod
    def paper(cls) -> Loop:
        """The seed paper's robot (Table 1) without lags.

        Returns
        -------
        Loop
            Order 4.
        """
        return cls.compliant_sole(Robot.paper())

    # structure ----------------------------------------------------------------------------

    @property
    def order(self) -> int:
        """Closed-loop order."""
        return self.model.order

    @property
    def states(self) -> tuple[str, ...]:
        """Names of the states."""
        return self.model.states

    @property
    def quartic(self) -> bool:
        """Whether the paper's quartic theory applies (see :attr:`LoopModel.quartic`)."""
        return self.model.quartic

    def value(self, name: str) -> float:
        """The value of one parameter.

        Parameters
        ----------
        name : str
            Parameter name.

        Returns
        -------
        float
            Its value.
        """
        for n, v in self.values:
            if n == name:
                return v
        raise ParameterError(f"loop {self.model.name!r} has no parameter {name!r}.")

    @property
    def robot(self) -> Robot:
        """The robot (compliant-sole loops only)."""
        if not isinstance(self.model, CompliantSole):
            raise ParameterError(f"loop {self.model.name!r} has no robot.")
        return _robot_of(self.values)

    @property
    def actuator_time_constant(self) -> float | None:
        """``ta`` in s, or None without an actuator lag."""
        return self.value("ta") if "ta" in dict(self.values) else None

    @property
    def sensor_time_constant(self) -> float | None:
        """``ts`` in s, or None without a sensor low-pass."""
        return self.value("ts") if "ts" in dict(self.values) else None

    @property
    def Mgl(self) -> float:
        """Gravity stiffness M g l, N m/rad (compliant-sole loops)."""
        return self.robot.Mgl

    # evaluation ---------------------------------------------------------------------------

    def coordinates(self, K: Any, *, convert: Callable[[float], Any] = float) -> dict[str, Any]:
        """The coordinates at stiffness ``K``, with every parameter passed through ``convert``.

        Parameters
        ----------
        K : number
            Stiffness (any number type; not converted).
        convert : callable, optional
            Applied to each parameter value (``float``, ``gmpy2.mpq``, ``flint.fmpq``, ...).

        Returns
        -------
        dict
            A value per coordinate of the model.
        """
        params = {n: convert(v) for n, v in self.values}
        return self.model.coordinate_values(params, K)

    def numerators(self, gains: Gains, K: Any, *, convert: Callable[[float], Any] = float
                   ) -> tuple[Any, ...]:
        """Division-free characteristic coefficients at ``K``, highest power first.

        Parameters
        ----------
        gains : Gains
            Controller gains.
        K : number or array
            Stiffness (any number type, or a numpy array with ``convert=float``).
        convert : callable, optional
            Number type of the parameters and gains (default float).

        Returns
        -------
        tuple
            ``order + 1`` coefficients.
        """
        f1, f2, k = (convert(v) for v in gains.as_tuple())
        return self.model.numerators(self.coordinates(K, convert=convert), k * f1, k * f2, k)

    def coefficients(self, gains: Gains, K: Any) -> np.ndarray:
        """Monic characteristic coefficients (floating point), highest power first.

        Parameters
        ----------
        gains : Gains
            Controller gains.
        K : float or array_like
            Stiffness values, N m/rad.

        Returns
        -------
        numpy.ndarray
            Shape ``(..., order + 1)`` for K of shape ``(...)``; the first column is 1.
        """
        Ks = np.asarray(K, dtype=float)
        c = self.numerators(gains, Ks)
        c = np.stack([np.broadcast_to(np.asarray(ci, dtype=float), Ks.shape) for ci in c], -1)
        return c / c[..., :1]

    def state_matrix(self, gains: Gains, K: float) -> np.ndarray:
        """Closed-loop state matrix at one stiffness (floating point).

        Parameters
        ----------
        gains : Gains
            Controller gains.
        K : float
            Stiffness, N m/rad.

        Returns
        -------
        numpy.ndarray
            Shape ``(order, order)``.
        """
        x = self.coordinates(float(K))
        return np.array(self.model.closed_loop_matrix(x, *gains.as_tuple()), dtype=float)

    def open_loop_matrices(self, K: float) -> tuple[np.ndarray, np.ndarray]:
        """Open-loop ``A`` and ``B`` (input ``u_cmd``) at one stiffness (compliant-sole loops).

        Parameters
        ----------
        K : float
            Stiffness, N m/rad.

        Returns
        -------
        A, B : numpy.ndarray
            Shapes ``(order, order)`` and ``(order, 1)``.
        """
        if not isinstance(self.model, CompliantSole):
            raise ParameterError(f"loop {self.model.name!r} gives only its closed-loop matrix.")
        A, B = self.model.open_loop(self.coordinates(float(K)))
        return np.array(A, dtype=float), np.array(B, dtype=float).reshape(-1, 1)

    def output_matrix(self, gains: Gains) -> np.ndarray:
        """Measurement row ``C`` with ``y = C x`` (compliant-sole loops).

        Parameters
        ----------
        gains : Gains
            Controller gains (f1, f2 enter).

        Returns
        -------
        numpy.ndarray
            Shape ``(1, order)``.
        """
        if not isinstance(self.model, CompliantSole):
            raise ParameterError(f"loop {self.model.name!r} gives only its closed-loop matrix.")
        return np.array([self.model.output_row(gains.f1, gains.f2)], dtype=float)

    def roots(self, gains: Gains, K: Any) -> np.ndarray:
        """Closed-loop roots at each stiffness (companion eigenvalues, floating point).

        Parameters
        ----------
        gains : Gains
            Controller gains.
        K : float or array_like
            Stiffness values, N m/rad.

        Returns
        -------
        numpy.ndarray
            Complex, shape ``(..., order)``.
        """
        return polynomial_roots(self.coefficients(gains, K))

    def decay_rates(self, gains: Gains, K: Any) -> np.ndarray:
        """``-max Re s`` at each stiffness, 1/s (floating point, not a certificate).

        Parameters
        ----------
        gains : Gains
            Controller gains.
        K : float or array_like
            Stiffness values, N m/rad.

        Returns
        -------
        numpy.ndarray
            Shape of K.
        """
        return decay_rates_of(self.roots(gains, K))

    def ss(self, gains: Gains, K: float) -> control.StateSpace:
        """Closed loop ``u_cmd = -k (y - r)`` as a python-control system from r to y.

        Parameters
        ----------
        gains : Gains
            Controller gains.
        K : float
            Stiffness, N m/rad.

        Returns
        -------
        control.StateSpace
            Named states; input ``r``, output ``y``.
        """
        import control

        A, B = self.open_loop_matrices(K)
        C = self.output_matrix(gains)
        return control.ss(A - gains.k * B @ C, gains.k * B, C, [[0.0]], states=list(self.states),
                          inputs=["r"], outputs=["y"])

    # bounds and feasibility ---------------------------------------------------------------

    def check_feasible(self, interval: StiffnessInterval) -> None:
        """Raise :class:`InfeasibleIntervalError` unless ``K_min > Mgl``.

        For the compliant-sole family (lags included) no gains stabilise ``K <= Mgl``: the
        coefficients of ``s`` and ``s^3`` cannot both be positive (``docs/loops.md``).

        Parameters
        ----------
        interval : StiffnessInterval
            Stiffness interval, N m/rad.
        """
        if isinstance(self.model, CompliantSole):
            interval.check_feasible(self.robot)

    def rate_scale(self, interval: StiffnessInterval) -> float:
        """A natural scale of the decay rate, 1/s: the foot-mode frequency ``w(K_min)``.

        A scale for programs and searches, not a claim (see :meth:`decay_bound`).

        Parameters
        ----------
        interval : StiffnessInterval
            Stiffness interval, N m/rad.

        Returns
        -------
        float
            ``sqrt((K_min - Mgl)/J)`` for compliant-sole loops.
        """
        if isinstance(self.model, CompliantSole):
            return self.robot.foot_mode(interval.K_min)
        return 1.0

    def decay_bound(self, interval: StiffnessInterval) -> float | None:
        """The proven upper bound on any gains' worst-case decay rate, 1/s, or None.

        - Paper's loop: ``w(K_min)`` (``docs/theory.md`` section 3).
        - Actuator lag alone: the roots sum to ``-1/ta``, so no gains exceed ``1/(5 ta)``;
          with the foot-mode bound unproven for this loop, that is the bound given.
        - Other loops: None (no bound is proven).

        Parameters
        ----------
        interval : StiffnessInterval
            Stiffness interval, N m/rad.

        Returns
        -------
        float or None
            The bound.
        """
        if self.quartic:
            return self.robot.foot_mode(interval.K_min)
        if isinstance(self.model, CompliantSole) and not self.model.sensor_lag:
            return 1.0 / (self.order * self.value("ta"))
        return None

