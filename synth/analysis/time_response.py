"""Time responses of the balance loop: pushes, tilts and torque steps, linear and nonlinear, and
the largest push and tilt that keep the ZMP on the sole.

Computing is kept apart from plotting: :func:`time_response` and :func:`foot_limits` return
frozen results whose ``.plot()`` draws them (matplotlib is imported there only).

Models
------
``"linear"``: Eq. 14 with the corrected ``a2 = (Mgl - K)/J`` under ``u = -k (tau_bar + f1 theta
+ f2 theta_dot)``, state ``[theta, theta_dot, tau_bar, tau_bar_dot]``, simulated with
python-control (``initial_response``, or ``forced_response`` with a torque step).
``"nonlinear"``: Eq. 9-10 with ``sin(theta + phi)`` and the foot inertia J2
(:mod:`synth.model.nonlinear`), integrated by scipy's ``solve_ivp`` (DOP853, rtol 1e-10).

Disturbances (:class:`Disturbance`): a push is an initial body rate ``theta_dot(0)`` (rad/s), a
tilt an initial angle ``theta(0)`` (rad) released with the sole unloaded (``phi = phi_dot = 0``),
a torque a step of external torque on the body from t = 0 (N m). Positive theta, positive ZMP
and "front" all point the same way, towards the toe.

Metrics (:class:`ResponseMetrics`, definitions in :func:`response_metrics` and
docs/time_response.md): 2 % settling time of theta about its final value, relative to its peak
deviation; overshoot past the final value after that peak; the peak ZMP towards the toe and
towards the heel; the peak |theta_ddot| and |ankle torque|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from synth.errors import ParameterError, SolverError
from synth.model.nonlinear import (
    nonlinear_equilibrium,
    nonlinear_outputs,
    output_map,
    simulate_nonlinear,
    torque_input_matrix,
)
from synth.model.parameters import Gains, Robot, StiffnessInterval, as_real
from synth.model.plant import closed_loop_matrix
from synth.problem.foot import Foot

if TYPE_CHECKING:
    import matplotlib.figure

__all__ = [
    "MODELS",
    "QUANTITIES",
    "SETTLING_BAND",
    "Disturbance",
    "EdgeLimit",
    "FootLimits",
    "ResponseMetrics",
    "TimeResponse",
    "expm_stack",
    "foot_limits",
    "linear_states",
    "response_metrics",
    "time_response",
]

MODELS: tuple[str, ...] = ("linear", "nonlinear")
"""Models :func:`time_response` simulates."""

SETTLING_BAND = 0.02
"""Settling band: 2 % of the peak deviation of theta from its final value."""

QUANTITIES: dict[str, tuple[str, str]] = {
    "theta": ("body angle theta", "rad"),
    "phi": ("foot angle phi", "rad"),
    "zmp": ("ZMP p", "m"),
    "acceleration": ("theta_ddot = u", "rad/s^2"),
    "ankle_torque": ("ankle torque", "N m"),
}
"""Quantities a :class:`TimeResponse` holds and plots: name -> (label, unit)."""

_MAX_SAMPLES = 1_000_000


def _nonnegative_int(name: str, value: object, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}.")
    return value


@dataclass(frozen=True, slots=True)
class Disturbance:
    """What disturbs the robot at rest upright at t = 0.

    Parameters
    ----------
    push : float, optional
        Initial body rate ``theta_dot(0)``, rad/s (a push; positive towards the toe).
    tilt : float, optional
        Initial body angle ``theta(0)``, rad, released with the sole unloaded.
    torque : float, optional
        Step of external torque on the body from t = 0, N m.
    """

    push: float = 0.0
    tilt: float = 0.0
    torque: float = 0.0

    def __post_init__(self) -> None:
        for name in ("push", "tilt", "torque"):
            object.__setattr__(self, name, as_real(name, getattr(self, name)))

    @property
    def is_zero(self) -> bool:
        """Whether nothing disturbs the robot (the response is identically zero)."""
        return self.push == 0.0 and self.tilt == 0.0 and self.torque == 0.0

    def initial_state(self) -> np.ndarray:
        """Initial state ``[theta, theta_dot, 0, 0]`` of either model (rad, rad/s).

        Returns
        -------
        numpy.ndarray
            Shape (4,). Both ``[tau_bar, tau_bar_dot]`` (linear) and ``[phi, phi_dot]``
            (nonlinear) start at zero.
        """
        return np.array([self.tilt, self.push, 0.0, 0.0])

    def scaled(self, factor: float) -> Disturbance:
        """The same disturbance times ``factor``.

        Parameters
        ----------
        factor : float
            Scale factor.

        Returns
        -------
        Disturbance
            Every component multiplied by ``factor``.
        """
        return Disturbance(push=self.push * factor, tilt=self.tilt * factor,
                           torque=self.torque * factor)


@dataclass(frozen=True, slots=True)
class ResponseMetrics:
    """Scalar summaries of one response (definitions in :func:`response_metrics`).

    Parameters
    ----------
    settling_time : float
        2 % settling time of theta, s; ``inf`` if it has not settled by the end of the run.
    overshoot : float
        Overshoot past the final value after the peak deviation, as a fraction of it.
    peak_zmp_front : float
        Largest ZMP excursion towards the toe, ``max(0, max p)``, m.
    peak_zmp_back : float
        Largest ZMP excursion towards the heel, ``max(0, max -p)``, m (a distance, >= 0).
    peak_acceleration : float
        Largest ``|theta_ddot|``, rad/s^2.
    peak_ankle_torque : float, optional
        Largest ``|tau|`` of the ankle, N m.
    theta_final : float, optional
        Final value of theta the metrics are taken about, rad.
    """

    settling_time: float
    overshoot: float
    peak_zmp_front: float
    peak_zmp_back: float
    peak_acceleration: float
    peak_ankle_torque: float = math.nan
    theta_final: float = 0.0

    def as_dict(self) -> dict[str, float]:
        """The metrics as a plain dict (field name -> float).

        Returns
        -------
        dict
            Every field.
        """
        return {name: float(getattr(self, name)) for name in self.__slots__}


def response_metrics(t: np.ndarray, theta: np.ndarray, zmp: np.ndarray,
                     acceleration: np.ndarray, *, theta_final: float = 0.0,
                     ankle_torque: np.ndarray | None = None,
                     band: float = SETTLING_BAND) -> ResponseMetrics:
    """Metrics of a sampled response.

    With ``e(t) = theta(t) - theta_final`` and ``E = max |e|`` (the peak deviation, first
    reached at ``t_p``):

    - settling time: the last time ``|e|`` is above ``band * E``, the crossing interpolated
      linearly between samples; ``inf`` when ``|e|`` is above the band at the last sample; 0 for
      a response that never deviates;
    - overshoot: ``max(0, max_{t >= t_p} -e(t) sign(e(t_p))) / E``, the swing past the final
      value on the far side from the peak. For a step from rest (``e(0) = -theta_final``) it is
      the classic overshoot; for a push it is the back-swing relative to the first hump;
    - peak ZMP front ``max(0, max p)`` and back ``max(0, max -p)``, both >= 0;
    - peak acceleration ``max |theta_ddot|``, peak ankle torque ``max |tau|``.

    Peaks are the largest sample, refined by the parabola through it and its two neighbours
    when it is an interior maximum (error of the order of ``(w dt)^3`` of the peak for a mode
    of frequency w, against ``(w dt)^2 / 8`` for the bare samples).

    Parameters
    ----------
    t : numpy.ndarray
        Sample times, s, increasing.
    theta : numpy.ndarray
        Body angle, rad.
    zmp : numpy.ndarray
        ZMP, m, positive towards the toe.
    acceleration : numpy.ndarray
        ``theta_ddot``, rad/s^2.
    theta_final : float, optional
        Final value of theta, rad.
    ankle_torque : numpy.ndarray, optional
        Ankle torque, N m.
    band : float, optional
        Settling band as a fraction of the peak deviation (0.02).

    Returns
    -------
    ResponseMetrics
        The metrics.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(theta, dtype=float) - theta_final
    dev = np.abs(e)
    peak = float(dev.max()) if dev.size else 0.0
    if peak == 0.0:
        settling, overshoot = 0.0, 0.0
    else:
        level = band * peak
        outside = np.flatnonzero(dev > level)
        last = int(outside[-1])
        if last == dev.size - 1:
            settling = math.inf
        else:
            d0, d1 = dev[last], dev[last + 1]
            frac = (d0 - level) / (d0 - d1) if d0 != d1 else 0.0
            settling = float(t[last] + frac * (t[last + 1] - t[last]))
        ip = int(np.argmax(dev))
        swing = -e[ip:] * math.copysign(1.0, e[ip])
        overshoot = max(0.0, float(swing.max())) / peak
    zmp = np.asarray(zmp, dtype=float)
    torque_peak = _peak(np.abs(ankle_torque)) if ankle_torque is not None else math.nan
    return ResponseMetrics(
        settling_time=settling,
        overshoot=overshoot,
        peak_zmp_front=max(0.0, _peak(zmp)),
        peak_zmp_back=max(0.0, _peak(-zmp)),
        peak_acceleration=_peak(np.abs(np.asarray(acceleration, dtype=float))),
        peak_ankle_torque=torque_peak,
        theta_final=float(theta_final),
    )


def _peak(y: np.ndarray) -> float:
    y = np.asarray(y, dtype=float)
    return float(_parabolic_peaks(y[:, None])[0]) if y.size >= 3 else float(np.max(y))


def _readonly(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float, copy=True)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class TimeResponse:
    """One simulated response (:func:`time_response`). Arrays are read-only.

    Parameters
    ----------
    robot : Robot
        Robot simulated.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    model : str
        ``"linear"`` or ``"nonlinear"``.
    disturbance : Disturbance
        What disturbed the robot.
    t : numpy.ndarray
        Sample times, s.
    theta : numpy.ndarray
        Body angle relative to the foot, rad.
    phi : numpy.ndarray
        Foot rotation on the sole, rad.
    zmp : numpy.ndarray
        Measured ZMP ``p = -tau_bar/(M g)``, m, positive towards the toe.
    acceleration : numpy.ndarray
        ``u = theta_ddot``, rad/s^2.
    ankle_torque : numpy.ndarray
        Ankle torque ``tau = -J2 phi_ddot - K phi``, N m.
    metrics : ResponseMetrics
        Settling time, overshoot and peaks.
    """

    robot: Robot
    gains: Gains
    K: float
    model: str
    disturbance: Disturbance
    t: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    zmp: np.ndarray
    acceleration: np.ndarray
    ankle_torque: np.ndarray
    metrics: ResponseMetrics

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ParameterError(f"model must be one of {MODELS}, got {self.model!r}.")
        for name in ("t", *QUANTITIES):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    def columns(self) -> dict[str, np.ndarray]:
        """Time and every quantity, for a table.

        Returns
        -------
        dict of numpy.ndarray
            Keys ``t`` and :data:`QUANTITIES`.
        """
        return {"t": self.t, **{name: getattr(self, name) for name in QUANTITIES}}

    def summary(self) -> dict[str, Any]:
        """Plain record of the run: K, model, the disturbance and every metric.

        Returns
        -------
        dict
            Keys ``K, model, push, tilt, torque`` and the fields of :class:`ResponseMetrics`
            (floats; a settling time that was not reached is ``inf``).
        """
        d = self.disturbance
        return {"K": self.K, "model": self.model, "push": d.push, "tilt": d.tilt,
                "torque": d.torque, **self.metrics.as_dict()}

    @property
    def label(self) -> str:
        """Short legend label: model and stiffness."""
        return f"{self.model}, K = {self.K:g} N m/rad"

    def plot(self, *, ax: Any = None, quantities: tuple[str, ...] = ("theta", "zmp"),
             label: str | None = None, foot: Foot | None = None,
             linestyle: str | None = None, color: str | None = None
             ) -> matplotlib.figure.Figure:
        """Draw the response, one panel per quantity, time on the horizontal axis.

        Parameters
        ----------
        ax : matplotlib Axes or sequence of Axes, optional
            Where to draw (one per quantity), for example to overlay several responses;
            a new figure by default.
        quantities : tuple of str, optional
            Names from :data:`QUANTITIES` (default theta and the ZMP).
        label : str, optional
            Legend label; :attr:`label` by default.
        foot : Foot, optional
            Draw the sole's edges ``toe`` and ``-heel`` on the ZMP panel.
        linestyle : str, optional
            Matplotlib line style; solid for linear and dashed for nonlinear by default.
        color : str, optional
            Matplotlib colour; the axes' colour cycle by default.

        Returns
        -------
        matplotlib.figure.Figure
            The figure holding the axes.
        """
        import matplotlib.pyplot as plt

        quantities = tuple(quantities)
        unknown = [q for q in quantities if q not in QUANTITIES]
        if unknown or not quantities:
            raise ParameterError(
                f"quantities must be names from {tuple(QUANTITIES)}, got {quantities!r}."
            )
        if ax is None:
            fig, axes = plt.subplots(len(quantities), 1, sharex=True, squeeze=False,
                                     figsize=(6.4, 1.2 + 1.9 * len(quantities)))
            axes = list(axes[:, 0])
        else:
            axes = list(np.atleast_1d(np.asarray(ax, dtype=object)).ravel())
            if len(axes) != len(quantities):
                raise ParameterError(
                    f"ax must hold one Axes per quantity ({len(quantities)}), got {len(axes)}."
                )
            fig = axes[0].figure
        style = linestyle or ("-" if self.model == "linear" else "--")
        for a, q in zip(axes, quantities, strict=True):
            a.plot(self.t, getattr(self, q), linestyle=style, color=color,
                   label=label or self.label)
            name, unit = QUANTITIES[q]
            a.set_ylabel(f"{name} [{unit}]")
            a.grid(True, alpha=0.3)
            if q == "zmp" and foot is not None:
                for y, text in ((foot.toe, "toe"), (-foot.heel, "heel")):
                    a.axhline(y, color="0.3", linewidth=0.8, linestyle=":")
                    a.annotate(text, (0.995, y), xycoords=("axes fraction", "data"),
                               fontsize=7, ha="right", va="top" if y > 0 else "bottom",
                               color="0.3")
        axes[-1].set_xlabel("time t [s]")
        axes[0].legend(fontsize=7, loc="best")
        return fig


def _check(robot: Robot, gains: Gains, K: object) -> float:
    if not isinstance(robot, Robot):
        raise ParameterError(f"robot must be a Robot, got {type(robot).__name__}.")
    if not isinstance(gains, Gains):
        raise ParameterError(f"gains must be Gains, got {type(gains).__name__}.")
    K = as_real("K", K)
    if K <= 0.0:
        raise ParameterError(f"K must be a positive stiffness (N m/rad), got {K!r}.")
    return K


def _linear_final_state(robot: Robot, gains: Gains, K: float, torque: float) -> np.ndarray:
    if torque == 0.0:
        return np.zeros(4)
    A = closed_loop_matrix(robot, gains, K)
    E = torque_input_matrix(robot, K)
    try:
        return -np.linalg.solve(A, E[:, 0] * torque)
    except np.linalg.LinAlgError:
        return np.full(4, math.nan)


def expm_stack(M: np.ndarray) -> np.ndarray:
    """Matrix exponentials of a stack of small matrices by scaling and squaring of a Taylor
    polynomial, in plain numpy (no LAPACK call, so no thread start-up per matrix).

    Each matrix is divided by ``2^s`` with ``s`` the least integer making its 1-norm at most
    1/4, the exponential of that is summed to degree 16 (truncation below 1e-24 of the norm),
    and the result squared ``s`` times.

    Parameters
    ----------
    M : numpy.ndarray
        Shape (..., n, n).

    Returns
    -------
    numpy.ndarray
        ``expm(M)``, same shape.
    """
    M = np.asarray(M, dtype=float)
    norms = np.abs(M).sum(axis=-2).max(axis=-1)
    with np.errstate(divide="ignore"):
        s = np.ceil(np.log2(np.maximum(norms, 1e-300) / 0.25))
    s = np.clip(s, 0, 1000).astype(int)
    X = M / np.ldexp(1.0, s)[..., None, None]
    eye = np.broadcast_to(np.eye(M.shape[-1]), M.shape)
    E = eye + X / 16.0
    for k in range(15, 0, -1):
        E = eye + (X @ E) / k
    for j in range(int(s.max(initial=0))):
        more = s > j
        E = np.where(more[..., None, None], E @ E, E)
    return E


def _scaled(robot_K: np.ndarray) -> np.ndarray:
    """Diagonal state scaling ``diag(1, 1, K, K)``: in ``z = [theta, theta_dot, tau_bar/K,
    tau_bar_dot/K]`` every entry of the closed-loop matrix is of the order of the squared
    closed-loop frequencies, which keeps :func:`expm_stack` short and accurate."""
    K = np.asarray(robot_K, dtype=float)
    return np.stack([np.ones_like(K), np.ones_like(K), K, K], axis=-1)


def linear_states(robot: Robot, gains: Gains, K: float, disturbance: Disturbance,
                  t: np.ndarray) -> np.ndarray:
    """Linear closed-loop states by the matrix exponential at each time (no time stepping).

    ``[x(t); 1] = expm(t [[A, E d], [0, 0]]) [x0; 1]``, evaluated for each t separately
    (:func:`expm_stack`, in the scaled states of ``diag(1, 1, K, K)``); an independent check of
    the python-control path of :func:`time_response`, and the evaluator of a response between
    samples.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    K : float
        Sole stiffness, N m/rad.
    disturbance : Disturbance
        Push, tilt and torque.
    t : numpy.ndarray
        Times, s (any order).

    Returns
    -------
    numpy.ndarray
        Shape (4, len(t)): ``theta, theta_dot, tau_bar, tau_bar_dot``.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    d = np.append(_scaled(K), 1.0)
    aug = np.zeros((5, 5))
    aug[:4, :4] = closed_loop_matrix(robot, gains, K)
    aug[:4, 4] = torque_input_matrix(robot, K)[:, 0] * disturbance.torque
    aug = aug * d[None, :] / d[:, None]
    z0 = np.append(disturbance.initial_state(), 1.0) / d
    return ((expm_stack(t[:, None, None] * aug) @ z0) * d)[:, :4].T


def _linear(robot: Robot, gains: Gains, K: float, disturbance: Disturbance,
            t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outputs (5, n) and states (4, n) of the linear loop by python-control."""
    import control

    A = closed_loop_matrix(robot, gains, K)
    E = torque_input_matrix(robot, K)
    C, D = output_map(robot, gains, K)
    sys = control.ss(A, E, C, D)
    x0 = disturbance.initial_state()
    if disturbance.torque == 0.0:
        resp = control.initial_response(sys, T=t, X0=x0)
    else:
        resp = control.forced_response(sys, T=t, U=np.full(t.size, disturbance.torque), X0=x0)
    y = np.asarray(resp.outputs, dtype=float).reshape(5, t.size)
    x = np.asarray(resp.states, dtype=float).reshape(4, t.size)
    return y, x


def time_response(robot: Robot, gains: Gains, K: float, *, disturbance: Disturbance,
                  model: str = "linear", duration: float = 10.0,
                  samples: int = 2001) -> TimeResponse:
    """Simulate the balance loop after a disturbance at one stiffness.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains ``u = -k (tau_bar + f1 theta + f2 theta_dot)``.
    K : float
        Sole stiffness, N m/rad (any positive value, inside the design interval or not).
    disturbance : Disturbance
        Push (rad/s), tilt (rad) and torque step (N m).
    model : str, optional
        ``"linear"`` (Eq. 14, python-control) or ``"nonlinear"`` (Eq. 9-10, ``solve_ivp``).
    duration : float, optional
        Simulated time, s (default 10).
    samples : int, optional
        Number of equally spaced samples from 0 to ``duration`` (default 2001).

    Returns
    -------
    TimeResponse
        Trajectories and metrics.

    Raises
    ------
    ParameterError
        For a bad robot, gains, K, model, duration or sample count.
    SolverError
        If the nonlinear integration fails or a response is not finite (for example gains
        that leave the loop unstable, over a long run).
    """
    K = _check(robot, gains, K)
    if not isinstance(disturbance, Disturbance):
        raise ParameterError(
            f"disturbance must be a Disturbance, got {type(disturbance).__name__}. "
            "Use Disturbance(push=0.1) for a push of 0.1 rad/s."
        )
    if model not in MODELS:
        raise ParameterError(f"model must be one of {MODELS}, got {model!r}.")
    duration = as_real("duration", duration)
    if not 0.0 < duration <= 1e4:
        raise ParameterError(f"duration must be in (0, 1e4] s, got {duration!r}.")
    samples = _nonnegative_int("samples", samples, 2, _MAX_SAMPLES)
    t = np.linspace(0.0, duration, samples)
    if disturbance.is_zero:
        zeros = np.zeros(samples)
        out = dict.fromkeys(QUANTITIES, zeros)
        theta_final = 0.0
    else:
        if model == "linear":
            y, _ = _linear(robot, gains, K, disturbance, t)
            out = dict(zip(QUANTITIES, y, strict=True))
            theta_final = float(_linear_final_state(robot, gains, K, disturbance.torque)[0])
        else:
            # state scales for the tolerances: the linear response's peaks on a coarse grid
            with np.errstate(over="ignore", invalid="ignore"):
                x = linear_states(robot, gains, K, disturbance,
                                  np.linspace(0.0, duration, min(samples, 401)))
            peaks = np.max(np.abs(x), axis=1)
            scale = np.array([peaks[0], peaks[1], peaks[2] / K, peaks[3] / K])
            floor = 1e-12 * float(np.max(scale)) if np.all(np.isfinite(scale)) else 1.0
            scale = np.where(np.isfinite(scale) & (scale > floor), scale, max(floor, 1e-300))
            states = simulate_nonlinear(robot, gains, K, disturbance.initial_state(), t,
                                        torque=disturbance.torque, scale=scale)
            out = nonlinear_outputs(robot, gains, K, states, torque=disturbance.torque)
            theta_final = nonlinear_equilibrium(robot, gains, K, torque=disturbance.torque)[0]
        for name, arr in out.items():
            if not np.all(np.isfinite(arr)):
                raise SolverError(
                    f"the {model} response's {name} is not finite at K = {K!r} N m/rad; the "
                    "gains may leave this stiffness unstable. Shorten the duration or check "
                    "the gains."
                )
    metrics = response_metrics(t, out["theta"], out["zmp"], out["acceleration"],
                               theta_final=theta_final, ankle_torque=out["ankle_torque"])
    return TimeResponse(robot=robot, gains=gains, K=K, model=model, disturbance=disturbance,
                        t=t, metrics=metrics, **out)


# ---------------------------------------------------------------------------------------------
# Largest push and tilt that keep the ZMP on the sole


_KINDS = ("push", "tilt")
_SCAN_SAMPLES = 20001
_MAX_REFINED = 16  # sample maxima refined between samples per peak (the highest ones)
"""Most samples per scanned response (a very slow loop gets a coarser step, not more memory)."""
_UNIT = {"push": "rad/s", "tilt": "rad"}


@dataclass(frozen=True, slots=True)
class EdgeLimit:
    """The largest disturbance of one kind and direction that keeps the ZMP on the sole.

    Parameters
    ----------
    kind : str
        ``"push"`` (rad/s) or ``"tilt"`` (rad).
    direction : int
        +1 towards the toe, -1 towards the heel.
    limit : float
        Largest magnitude, rad/s or rad, over every K of the interval (linear model).
    K : float
        Stiffness where it is reached (the worst K), N m/rad.
    edge : str
        ``"toe"`` or ``"heel"``: the edge the ZMP reaches at the limit.
    front_per_unit : float
        Peak ZMP towards the toe per unit disturbance at K, m per rad/s or m per rad.
    back_per_unit : float
        Peak ZMP towards the heel per unit disturbance at K (>= 0).
    nonlinear_front : float, optional
        The nonlinear model's peak ZMP towards the toe at (limit, K), m.
    nonlinear_back : float, optional
        The nonlinear model's peak ZMP towards the heel at (limit, K), m.
    nonlinear_limit : float, optional
        The nonlinear model's own limit at the same K (secant iteration), rad/s or rad.
    """

    kind: str
    direction: int
    limit: float
    K: float
    edge: str
    front_per_unit: float
    back_per_unit: float
    nonlinear_front: float | None = None
    nonlinear_back: float | None = None
    nonlinear_limit: float | None = None

    def nonlinear_usage(self, foot: Foot) -> float | None:
        """Largest fraction of the sole the nonlinear ZMP uses at the linear limit.

        Parameters
        ----------
        foot : Foot
            The sole.

        Returns
        -------
        float or None
            ``max(front / toe, back / heel)``; above 1 when the nonlinear ZMP leaves the sole;
            None without the nonlinear check.
        """
        if self.nonlinear_front is None or self.nonlinear_back is None:
            return None
        return max(self.nonlinear_front / foot.toe, self.nonlinear_back / foot.heel)


@dataclass(frozen=True)
class FootLimits:
    """Largest push and tilt keeping the ZMP on the sole for every K (:func:`foot_limits`).

    Parameters
    ----------
    robot : Robot
        Robot.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    foot : Foot
        The sole.
    max_push : float
        Largest push magnitude, rad/s, in either direction, for which the linear ZMP stays in
        ``[-heel, toe]`` for every K of the interval.
    max_push_K : float
        The worst K for pushes, N m/rad.
    max_tilt : float
        Largest tilt magnitude, rad, likewise.
    max_tilt_K : float
        The worst K for tilts, N m/rad.
    method : str
        How the worst case over K was found and what is proven (one paragraph).
    limits : tuple of EdgeLimit
        Push towards the toe, push towards the heel, tilt towards the toe, tilt towards the
        heel, each with its worst K and the nonlinear check.
    scan_K : numpy.ndarray
        Stiffnesses of the scan, N m/rad.
    scan_push : numpy.ndarray
        Push limit (either direction) at each scanned K, rad/s.
    scan_tilt : numpy.ndarray
        Tilt limit (either direction) at each scanned K, rad.
    horizon : float
        Simulated time over which peaks are taken, s.
    scan_step : float
        Largest relative change of a scanned limit between neighbouring K (the scan's
        resolution).
    """

    robot: Robot
    gains: Gains
    interval: StiffnessInterval
    foot: Foot
    max_push: float
    max_push_K: float
    max_tilt: float
    max_tilt_K: float
    method: str
    limits: tuple[EdgeLimit, ...] = ()
    scan_K: np.ndarray = field(default_factory=lambda: np.zeros(0))
    scan_push: np.ndarray = field(default_factory=lambda: np.zeros(0))
    scan_tilt: np.ndarray = field(default_factory=lambda: np.zeros(0))
    horizon: float = math.nan
    scan_step: float = math.nan

    def __post_init__(self) -> None:
        for name in ("scan_K", "scan_push", "scan_tilt"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    def as_dict(self) -> dict[str, Any]:
        """Plain record: the limits, their worst K, the method and each direction's check.

        Returns
        -------
        dict
            Keys ``max_push`` (rad/s), ``max_push_K``, ``max_tilt`` (rad), ``max_tilt_K``
            (N m/rad), ``foot``, ``method``, ``horizon``, ``scan_points``, ``scan_step`` and
            ``limits`` (one dict per :class:`EdgeLimit`, with ``nonlinear_usage``).
        """
        limits = []
        for e in self.limits:
            rec = {name: getattr(e, name) for name in e.__slots__}
            rec["nonlinear_usage"] = e.nonlinear_usage(self.foot)
            limits.append(rec)
        return {
            "max_push": self.max_push, "max_push_K": self.max_push_K,
            "max_tilt": self.max_tilt, "max_tilt_K": self.max_tilt_K,
            "foot": {"heel": self.foot.heel, "toe": self.foot.toe},
            "method": self.method, "horizon": self.horizon,
            "scan_points": int(self.scan_K.size), "scan_step": self.scan_step,
            "limits": limits,
        }

    def binding(self, kind: str) -> EdgeLimit:
        """The direction that sets the limit of one kind.

        Parameters
        ----------
        kind : str
            ``"push"`` or ``"tilt"``.

        Returns
        -------
        EdgeLimit
            The smaller of the two directions' limits.
        """
        if kind not in _KINDS:
            raise ParameterError(f"kind must be 'push' or 'tilt', got {kind!r}.")
        return min((e for e in self.limits if e.kind == kind), key=lambda e: e.limit)

    def plot(self, *, ax: Any = None) -> matplotlib.figure.Figure:
        """Draw the push and tilt limits against K, the worst K marked.

        Parameters
        ----------
        ax : sequence of two matplotlib Axes, optional
            Where to draw (push, tilt); a new figure by default.

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.4))
        else:
            axes = list(np.atleast_1d(np.asarray(ax, dtype=object)).ravel())
            if len(axes) != 2:
                raise ParameterError(f"ax must hold two Axes (push, tilt), got {len(axes)}.")
            fig = axes[0].figure
        for a, kind, values, best, best_K in (
                (axes[0], "push", self.scan_push, self.max_push, self.max_push_K),
                (axes[1], "tilt", self.scan_tilt, self.max_tilt, self.max_tilt_K)):
            a.plot(self.scan_K, values, color="C0", label=f"largest {kind} at each K")
            a.plot([best_K], [best], "o", color="C3",
                   label=f"worst K = {best_K:.6g}: {best:.4g} {_UNIT[kind]}")
            a.set_xscale("log")
            _log_ticks(a, self.scan_K)
            a.set_xlabel("sole stiffness K [N m/rad]")
            a.set_ylabel(f"largest {kind} [{_UNIT[kind]}]")
            a.grid(True, which="both", alpha=0.3)
            a.legend(fontsize=7)
        fig.suptitle(f"ZMP kept within heel {self.foot.heel:g} m / toe {self.foot.toe:g} m",
                     fontsize=9)
        return fig


def _log_ticks(ax: Any, values: np.ndarray) -> None:
    """Label a log axis at 1, 2 and 5 times the powers of ten inside the data's range."""
    from matplotlib.ticker import NullFormatter

    lo, hi = float(np.min(values)), float(np.max(values))
    ticks = [m * 10.0**e for e in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
             for m in (1.0, 2.0, 5.0) if lo * (1 - 1e-9) <= m * 10.0**e <= hi * (1 + 1e-9)]
    if 2 <= len(ticks) <= 12:
        ax.set_xticks(ticks)
        ax.set_xticklabels([f"{t:g}" for t in ticks])
        ax.xaxis.set_minor_formatter(NullFormatter())


def _parabolic_peaks(y: np.ndarray) -> np.ndarray:
    """Column-wise maximum of samples ``y`` (n, m), refined by a parabola through the sample
    maximum and its two neighbours (interior maxima only)."""
    n = y.shape[0]
    j = np.argmax(y, axis=0)
    cols = np.arange(y.shape[1])
    best = y[j, cols]
    inner = (j > 0) & (j < n - 1)
    jj = np.clip(j, 1, n - 2)
    a, b, c = y[jj - 1, cols], y[jj, cols], y[jj + 1, cols]
    curv = a - 2.0 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        refined = b - 0.125 * (c - a) ** 2 / curv
    ok = inner & (curv < 0.0) & np.isfinite(refined)
    return np.where(ok, np.maximum(refined, best), best)


class _Scanner:
    """Unit push and unit tilt ZMP responses of the linear loop at many K at once."""

    def __init__(self, robot: Robot, gains: Gains, horizon: float, dt: float) -> None:
        self.robot, self.gains = robot, gains
        self.n = math.ceil(horizon / dt) + 1
        self.dt = horizon / (self.n - 1)
        self.cache: dict[float, np.ndarray] = {}

    def zmp(self, Ks: np.ndarray) -> np.ndarray:
        """ZMP samples, shape (n, len(Ks), 2): unit push (column 0), unit tilt (column 1)."""
        d = _scaled(Ks)
        A = np.stack([closed_loop_matrix(self.robot, self.gains, float(K)) for K in Ks])
        step = expm_stack(A * self.dt * d[:, None, :] / d[:, :, None])
        Z = np.zeros((len(Ks), 4, 2))
        Z[:, 1, 0] = 1.0
        Z[:, 0, 1] = 1.0
        if len(Ks) * self.n <= 1_000_000:
            # all powers step^i Z at once by doubling: log2(n) batched products
            states, power = Z[None], step
            while states.shape[0] < self.n:
                states = np.concatenate([states, power[None] @ states], axis=0)
                power = power @ power
            tau = states[: self.n, :, 2, :]
        else:
            tau = np.empty((self.n, len(Ks), 2))
            tau[0] = Z[:, 2, :]
            for i in range(1, self.n):
                Z = step @ Z
                tau[i] = Z[:, 2, :]
        return -tau * np.asarray(Ks, dtype=float)[None, :, None] / (self.robot.M * self.robot.g)

    @staticmethod
    def peaks_of(p: np.ndarray) -> np.ndarray:
        """Peaks per unit disturbance of ZMP samples ``p`` from :meth:`zmp`, shape (m, 4): push
        front, push back, tilt front, tilt back (m per rad/s, m per rad), by parabolic
        refinement of the samples."""
        out = np.empty((p.shape[1], 4))
        for c in range(2):
            out[:, 2 * c] = np.maximum(_parabolic_peaks(p[:, :, c]), 0.0)
            out[:, 2 * c + 1] = np.maximum(_parabolic_peaks(-p[:, :, c]), 0.0)
        return out

    def exact_peaks(self, K: float) -> np.ndarray:
        """Like :meth:`peaks` at one K, each peak refined between samples with the exact
        matrix-exponential solution (bounded Brent search in t)."""
        K = float(K)
        if K in self.cache:
            return self.cache[K]
        from scipy.optimize import minimize_scalar

        p = self.zmp(np.array([K]))[:, 0, :]
        out = np.empty(4)
        for c, dist in enumerate((Disturbance(push=1.0), Disturbance(tilt=1.0))):
            for side, sign in enumerate((1.0, -1.0)):
                y = sign * p[:, c]
                best = max(float(y.max()), 0.0)
                # candidates: interior local maxima within 1e-3 of the best sample
                interior = np.flatnonzero((y[1:-1] >= y[:-2]) & (y[1:-1] >= y[2:])) + 1
                near = interior[y[interior] >= best - 1e-3 * abs(best)] if best > 0.0 else []
                # bounded work: a response flat at rounding level has thousands of such maxima
                for j in sorted(near, key=lambda i: -y[i])[:_MAX_REFINED]:
                    lo, hi = (j - 1) * self.dt, (j + 1) * self.dt

                    def neg(s: float, sign: float = sign, dist: Disturbance = dist) -> float:
                        x = linear_states(self.robot, self.gains, K, dist, np.array([s]))
                        return sign * float(x[2, 0]) / (self.robot.M * self.robot.g)

                    r = minimize_scalar(neg, bounds=(lo, hi), method="bounded",
                                        options={"xatol": 1e-9 * max(hi, 1.0)})
                    best = max(best, -float(r.fun))
                out[2 * c + side] = best
        self.cache[K] = out
        return out


def _limits_from_peaks(peaks: np.ndarray, foot: Foot) -> np.ndarray:
    """Limits (..., 4): push towards toe, push towards heel, tilt towards toe, tilt towards heel.

    A disturbance of size v in direction +1 moves the ZMP to at most v F towards the toe and
    v B towards the heel; in direction -1 the roles swap (linearity).
    """
    with np.errstate(divide="ignore"):
        toe = foot.toe / peaks
        heel = foot.heel / peaks
    out = np.empty(peaks.shape)
    for c in range(2):
        F, B = 2 * c, 2 * c + 1
        out[..., F] = np.minimum(toe[..., F], heel[..., B])
        out[..., B] = np.minimum(toe[..., B], heel[..., F])
    return out


def _binding_edge(peaks: np.ndarray, foot: Foot, col: int) -> str:
    F, B = (col, col + 1) if col % 2 == 0 else (col - 1, col)
    front, back = (peaks[F], peaks[B]) if col % 2 == 0 else (peaks[B], peaks[F])
    # the ZMP reaches the toe when front / toe >= back / heel
    return "toe" if front * foot.heel >= back * foot.toe else "heel"


def _nonlinear_peaks(robot: Robot, gains: Gains, K: float, dist: Disturbance,
                     horizon: float, samples: int) -> tuple[float, float]:
    r = time_response(robot, gains, K, disturbance=dist, model="nonlinear", duration=horizon,
                      samples=samples)
    front = float(_parabolic_peaks(np.asarray(r.zmp)[:, None])[0])
    back = float(_parabolic_peaks(-np.asarray(r.zmp)[:, None])[0])
    return max(front, 0.0), max(back, 0.0)


def _nonlinear_limit(robot: Robot, gains: Gains, K: float, kind: str, direction: int,
                     start: float, first_usage: float, foot: Foot, horizon: float,
                     samples: int) -> float | None:
    """Secant iteration on the nonlinear usage ``max(front/toe, back/heel) = 1``."""
    def usage(v: float) -> float:
        f, b = _nonlinear_peaks(robot, gains, K, Disturbance(**{kind: direction * v}),
                                horizon, samples)
        return max(f / foot.toe, b / foot.heel)

    v0, g0 = start, first_usage - 1.0
    v1 = start / first_usage
    for _ in range(8):
        g1 = usage(v1) - 1.0
        if abs(g1) <= 1e-9:
            return v1
        if g1 == g0:
            return None
        v0, v1, g0 = v1, v1 - g1 * (v1 - v0) / (g1 - g0), g1
        if not (math.isfinite(v1) and v1 > 0.0):
            return None
    return None


def foot_limits(robot: Robot, gains: Gains, interval: StiffnessInterval, foot: Foot, *,
                confirm_nonlinear: bool = True, points: int = 201) -> FootLimits:
    """Largest push and tilt for which the ZMP stays on the sole for every K of the interval.

    Method (docs/time_response.md). The linear response is linear in the disturbance, so at one
    K a disturbance ``v`` towards the toe keeps the ZMP in ``[-heel, toe]`` iff
    ``v F(K) <= toe`` and ``v B(K) <= heel``, with F and B the peaks per unit disturbance
    towards toe and heel; the limit at K is ``min(toe/F, heel/B)`` exactly, and the reverse
    direction swaps F and B. The limit over the interval is the minimum over K:

    1. a scan of ``points`` geometrically spaced K (ends included), each response sampled at
       20 samples per radian of the fastest closed-loop mode (at most 20001 samples) and its
       peaks refined by a parabola through the three highest samples;
    2. at the scan's worst point, bounded Brent minimisation of the limit over the bracket of
       its two neighbours, each peak there refined in time on the exact matrix-exponential
       solution; the smaller of that and the refined neighbours is reported.

    Peaks are taken over a horizon of 12 time constants of the slowest mode (at least 3 s),
    doubled until the ZMP over the last quarter is below 1e-3 of its peak. With
    ``confirm_nonlinear``, the nonlinear model is run at each limit and its worst K and its
    own limit there found by a secant iteration.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    foot : Foot
        The sole.
    confirm_nonlinear : bool, optional
        Run the nonlinear model at each limit (default True).
    points : int, optional
        Number of scanned stiffnesses (default 201; 1 for a nominal interval).

    Returns
    -------
    FootLimits
        The limits, their worst K, the scan and the nonlinear check. If the gains leave some
        scanned K unstable, every limit is 0 at that K.

    Raises
    ------
    ParameterError
        For bad arguments.
    """
    if not isinstance(interval, StiffnessInterval):
        raise ParameterError(f"interval must be a StiffnessInterval, got {interval!r}.")
    _check(robot, gains, interval.K_min)
    if not isinstance(foot, Foot):
        raise ParameterError(f"foot must be a Foot, got {type(foot).__name__}.")
    points = _nonnegative_int("points", points, 2, 100_000)
    lo, hi = interval.K_min, interval.K_max
    Ks = np.array([lo]) if interval.nominal else np.geomspace(lo, hi, points)
    Ks[-1] = hi
    eig = np.array([np.linalg.eigvals(closed_loop_matrix(robot, gains, float(K))) for K in Ks])
    decay = -eig.real.max(axis=1)
    if decay.min() <= 0.0:
        i = int(np.argmin(decay))
        K_bad = float(Ks[i])
        text = (f"The gains leave K = {K_bad:.6g} N m/rad unstable (closed-loop root with real "
                f"part {-decay[i]:.3g} 1/s): any push or tilt eventually drives the ZMP off the "
                "sole, so both limits are 0.")
        zeros = np.where(decay > 0.0, np.nan, 0.0)
        limits = tuple(EdgeLimit(kind, d, 0.0, K_bad, "toe", math.inf, math.inf)
                       for kind in _KINDS for d in (1, -1))
        return FootLimits(robot, gains, interval, foot, 0.0, K_bad, 0.0, K_bad, text, limits,
                          Ks, zeros, zeros, math.nan, math.nan)
    horizon = max(3.0, 12.0 / float(decay.min()))
    dt = 0.05 / float(np.abs(eig).max())
    for _ in range(5):
        step_dt = min(max(dt, horizon / (_SCAN_SAMPLES - 1)), horizon / 2000.0)
        scanner = _Scanner(robot, gains, horizon, step_dt)
        zmp = scanner.zmp(Ks)
        tail = np.abs(zmp[int(0.75 * scanner.n):]).max(axis=0)
        if np.all(tail <= 1e-3 * np.abs(zmp).max(axis=0)):
            break
        horizon *= 2.0
    peaks = scanner.peaks_of(zmp)
    scan = _limits_from_peaks(peaks, foot)

    from scipy.optimize import minimize_scalar

    best: list[tuple[float, float, np.ndarray]] = []
    for col in range(4):
        i = int(np.argmin(scan[:, col]))
        cands = [float(Ks[j]) for j in range(max(i - 1, 0), min(i + 2, len(Ks)))]

        def limit_at(K: float, col: int = col) -> float:
            return float(_limits_from_peaks(scanner.exact_peaks(K), foot)[col])

        values = [(limit_at(K), K) for K in cands]
        if len(cands) > 1:
            r = minimize_scalar(lambda lk: limit_at(math.exp(lk)),
                                bounds=(math.log(cands[0]), math.log(cands[-1])),
                                method="bounded", options={"xatol": 1e-7})
            values.append((float(r.fun), math.exp(float(r.x))))
        v, K = min(values)
        best.append((v, K, scanner.exact_peaks(K)))

    samples = min(scanner.n, 20001)
    limits = []
    for col, (v, K, pk) in enumerate(best):
        kind, direction = _KINDS[col // 2], 1 if col % 2 == 0 else -1
        F, B = pk[2 * (col // 2)], pk[2 * (col // 2) + 1]
        edge = _binding_edge(pk, foot, col)
        nl_front = nl_back = nl_limit = None
        if confirm_nonlinear and math.isfinite(v) and v > 0.0:
            nl_front, nl_back = _nonlinear_peaks(
                robot, gains, K, Disturbance(**{kind: direction * v}), horizon, samples)
            use = max(nl_front / foot.toe, nl_back / foot.heel)
            nl_limit = _nonlinear_limit(robot, gains, K, kind, direction, v, use, foot,
                                        horizon, samples)
        limits.append(EdgeLimit(kind, direction, v, K, edge, float(F), float(B),
                                nl_front, nl_back, nl_limit))

    push = min(limits[:2], key=lambda e: e.limit)
    tilt = min(limits[2:], key=lambda e: e.limit)
    scan_push = np.minimum(scan[:, 0], scan[:, 1])
    scan_tilt = np.minimum(scan[:, 2], scan[:, 3])
    with np.errstate(invalid="ignore", divide="ignore"):
        steps = [np.max(np.abs(np.diff(np.log(s)))) if len(s) > 1 else 0.0
                 for s in (scan_push, scan_tilt)]
    step = float(np.expm1(max(steps)))
    method = (
        f"Linear model, exact scaling: at each K the limit is min(toe/F, heel/B) for the peaks "
        f"F, B per unit disturbance. Worst K: scan of {len(Ks)} geometrically spaced K in "
        f"[{lo:.6g}, {hi:.6g}] N m/rad, then bounded Brent refinement in the bracket of the "
        f"scan's worst point with peaks refined on the exact solution. Peaks over "
        f"{horizon:.3g} s. Proven: the scaling and the limit at each K examined. Numerical: that "
        f"no K between scan points is worse (neighbouring scan limits differ by at most "
        f"{100 * step:.2g} %)."
        + (" The nonlinear model (Eq. 9-10) was run at each limit." if confirm_nonlinear
           else "")
    )
    return FootLimits(robot, gains, interval, foot, push.limit, push.K, tilt.limit, tilt.K,
                      method, tuple(limits), Ks, scan_push, scan_tilt, horizon, step)
