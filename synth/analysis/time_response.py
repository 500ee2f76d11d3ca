"""Time responses of the loop that runs: pushes, tilts and torque steps, linear and nonlinear,
continuous or sampled, with the actuator and sensor lags, and the largest push and tilt that keep
the ZMP on the sole.

Computing is kept apart from plotting: :func:`time_response` and :func:`foot_limits` return
frozen results whose ``.plot()`` draws them (matplotlib is imported there only).

Problem first
-------------
:func:`time_response` ``(problem, gains, K, ...)`` and :func:`foot_limits` ``(problem, gains)``
simulate the loop the problem states: its robot (the nominal one, the box centre, with
``[uncertainty]``), its ``[actuator]`` and ``[sensor]`` lags and its ``[implementation]`` (the
sampled controller with its zero-order hold and computation delay). The part-level functions
for experts take the loop first: :func:`loop_response` ``(loop, gains, K, ...,
implementation=...)`` and :func:`loop_foot_limits` ``(loop, gains, interval, foot, ...)``.

Models
------
``"linear"``: Eq. 14 with the corrected ``a2 = (Mgl - K)/J`` under ``u = -k (tau_bar + f1 theta
+ f2 theta_dot)``, state ``[theta, theta_dot, tau_bar, tau_bar_dot]`` (then ``u`` with an
actuator lag and ``tau_m`` with a sensor low-pass), simulated by python-control's algorithm
(:func:`lti_response`: ``initial_response``, or ``forced_response`` with a torque step) for a
continuous controller,
and exactly between samples for a sampled one (:mod:`synth.model.held`).
``"nonlinear"``: Eq. 9-10 with ``sin(theta + phi)`` and the foot inertia J2
(:mod:`synth.model.nonlinear`), integrated by scipy's ``solve_ivp`` (DOP853, rtol 1e-10) for a
continuous controller, and by exponential collocation between samples for a sampled one.

Disturbances (:class:`Disturbance`): a push is an initial body rate ``theta_dot(0)`` (rad/s), a
tilt an initial angle ``theta(0)`` (rad) released with the sole unloaded (``phi = phi_dot = 0``),
a torque a step of external torque on the body from t = 0 (N m). The lags start at rest
(``u = 0``, ``tau_m = 0``) and so does the hold (``u_{-1} = 0``). Positive theta, positive ZMP
and "front" all point the same way, towards the toe.

Metrics (:class:`ResponseMetrics`, definitions in :func:`response_metrics` and
docs/time_response.md): 2 % settling time of theta about its final value, relative to its peak
deviation; overshoot past the final value after that peak; the peak ZMP towards the toe and
towards the heel; the peak |theta_ddot| and |ankle torque|.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from synth.errors import ParameterError, SolverError
from synth.model.held import HeldLoop, expm_stack, state_scales, torque_column
from synth.model.loop import Loop
from synth.model.nonlinear import (
    loop_output_map,
    nonlinear_equilibrium,
    nonlinear_outputs,
    output_map,
    simulate_nonlinear,
    torque_input_matrix,
)
from synth.model.parameters import Gains, Robot, StiffnessInterval, as_real
from synth.model.plant import closed_loop_matrix
from synth.problem.foot import Foot
from synth.problem.implementation import Implementation
from synth.problem.problem import Problem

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
    "lag_corners",
    "linear_states",
    "loop_foot_limits",
    "loop_response",
    "lti_response",
    "problem_loop",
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
    "command": ("command u_cmd", "rad/s^2"),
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

    def initial_state(self, order: int = 4) -> np.ndarray:
        """Initial state ``[theta, theta_dot, 0, 0, ...]`` of either model (rad, rad/s).

        Parameters
        ----------
        order : int, optional
            Number of states of the loop (4, or 5 and 6 with lags: they start at rest).

        Returns
        -------
        numpy.ndarray
            Shape (order,). Both ``[tau_bar, tau_bar_dot]`` (linear) and ``[phi, phi_dot]``
            (nonlinear) start at zero, and so do the lag states ``u`` and ``tau_m``.
        """
        x = np.zeros(order)
        x[0], x[1] = self.tilt, self.push
        return x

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
        ZMP ``p = -tau_bar/(M g)`` from the ground reaction torque, m, positive towards the toe
        (with a sensor low-pass the controller sees its filtered value, not this one).
    acceleration : numpy.ndarray
        ``theta_ddot``, rad/s^2 (the lagged acceleration with an actuator lag).
    ankle_torque : numpy.ndarray
        Ankle torque ``tau = -J2 phi_ddot - K phi``, N m.
    metrics : ResponseMetrics
        Settling time, overshoot and peaks.
    command : numpy.ndarray, optional
        Commanded acceleration ``u_cmd``, rad/s^2 (held between samples by a sampled
        controller); default: ``acceleration`` (a continuous loop without actuator lag).
    loop : Loop, optional
        The loop simulated (its lags); default: the paper's loop of ``robot``.
    implementation : Implementation, optional
        Period, delay and hold of a sampled controller; None for a continuous one.
    decay_rate : float, optional
        Decay rate of the simulated loop at K, 1/s (``-max Re s``, or ``-ln(rho)/T`` of the
        period map for a sampled loop; floating point, not a certificate; negative when
        unstable).
    hold_t : numpy.ndarray, optional
        Sampled loop: times at which the held command changes, s (0 first).
    hold_u : numpy.ndarray, optional
        Sampled loop: the command held from each of ``hold_t`` on, rad/s^2.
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
    command: np.ndarray | None = None
    loop: Loop | None = None
    implementation: Implementation | None = None
    decay_rate: float = math.nan
    hold_t: np.ndarray | None = None
    hold_u: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ParameterError(f"model must be one of {MODELS}, got {self.model!r}.")
        if self.command is None:
            object.__setattr__(self, "command", self.acceleration)
        if self.loop is None:
            object.__setattr__(self, "loop", Loop.compliant_sole(self.robot))
        for name in ("t", *QUANTITIES):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        if (self.hold_t is None) != (self.hold_u is None):
            raise ParameterError("hold_t and hold_u go together (a sampled loop's hold).")
        if self.hold_t is not None:
            object.__setattr__(self, "hold_t", _readonly(self.hold_t))
            object.__setattr__(self, "hold_u", _readonly(self.hold_u))

    @property
    def sampled(self) -> bool:
        """Whether a sampled controller (zero-order hold) was simulated."""
        return self.implementation is not None

    @property
    def lags(self) -> dict[str, float]:
        """Lag time constants of the simulated loop, s: ``{"ta": ..., "ts": ...}`` (those
        present)."""
        out = {}
        for name, value in (("ta", self.loop.actuator_time_constant),
                            ("ts", self.loop.sensor_time_constant)):
            if value is not None:
                out[name] = value
        return out

    @property
    def holds_over(self) -> str:
        """What the run simulates beyond the paper's loop, in words.

        Returns
        -------
        str
            For example ``"sampled T = 5 ms, delay = 5 ms, zoh; actuator lag 20 ms"`` or
            ``"continuous controller"``.
        """
        return _over_text(self.implementation, self.lags)

    def columns(self) -> dict[str, np.ndarray]:
        """Time and every quantity, for a table.

        Returns
        -------
        dict of numpy.ndarray
            Keys ``t`` and :data:`QUANTITIES`.
        """
        return {"t": self.t, **{name: getattr(self, name) for name in QUANTITIES}}

    def summary(self) -> dict[str, Any]:
        """Plain record of the run: K, model, the disturbance, what it holds over and every
        metric.

        Returns
        -------
        dict
            Keys ``K, model, push, tilt, torque``, the fields of :class:`ResponseMetrics`
            (floats; a settling time that was not reached is ``inf``), then ``period`` and
            ``delay`` (s, None for a continuous controller), ``ta`` and ``ts`` (s, None without
            that lag), ``decay_rate`` (1/s) and ``holds_over`` (text).
        """
        d = self.disturbance
        imp = self.implementation
        lags = self.lags
        return {"K": self.K, "model": self.model, "push": d.push, "tilt": d.tilt,
                "torque": d.torque, **self.metrics.as_dict(),
                "period": None if imp is None else imp.period,
                "delay": None if imp is None else imp.delay,
                "ta": lags.get("ta"), "ts": lags.get("ts"),
                "decay_rate": float(self.decay_rate), "holds_over": self.holds_over}

    @property
    def label(self) -> str:
        """Short legend label: model, stiffness and the lags."""
        extra = "".join(f", {n} = {1e3 * v:.4g} ms" for n, v in self.lags.items())
        return f"{self.model}, K = {self.K:g} N m/rad{extra}"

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
            Names from :data:`QUANTITIES` (default theta and the ZMP); ``"command"`` of a
            sampled run is drawn as the hold's staircase.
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
            if q == "command" and self.hold_t is not None:
                # the hold, exactly: a staircase from each switch to the next
                keep = self.hold_t <= self.t[-1]
                a.step(np.append(self.hold_t[keep], self.t[-1]),
                       np.append(self.hold_u[keep], self.hold_u[keep][-1]), where="post",
                       linestyle=style, color=color, label=label or self.label)
            else:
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


def _over_text(implementation: Implementation | None, lags: Mapping[str, float]) -> str:
    """What a run or a limit holds over beyond the paper's loop, in words."""
    parts = ["continuous controller" if implementation is None
             else f"sampled {implementation.describe()}"]
    names = {"ta": "actuator lag", "ts": "sensor low-pass"}
    parts += [f"{names[n]} {1e3 * v:.6g} ms" for n, v in lags.items()]
    return "; ".join(parts)


def _check_gains(gains: Gains, K: object) -> float:
    if not isinstance(gains, Gains):
        raise ParameterError(f"gains must be Gains, got {type(gains).__name__}.")
    K = as_real("K", K)
    if K <= 0.0:
        raise ParameterError(f"K must be a positive stiffness (N m/rad), got {K!r}.")
    return K


def _check(robot: Robot, gains: Gains, K: object) -> float:
    if not isinstance(robot, Robot):
        raise ParameterError(f"robot must be a Robot, got {type(robot).__name__}.")
    return _check_gains(gains, K)


def _check_loop(loop: object, function: str) -> Loop:
    if isinstance(loop, Loop):
        loop.robot  # noqa: B018 -- a compliant-sole loop, or a clear error
        return loop
    if isinstance(loop, Robot):
        raise ParameterError(
            f"{function} takes the loop first, got a Robot. Use "
            f"{function}(Loop.compliant_sole(robot), ...) (synth.model.loop.Loop), or the "
            "problem-level function with a Problem.")
    raise ParameterError(f"{function} takes a synth.model.loop.Loop first, got "
                         f"{type(loop).__name__}.")


def _check_implementation(implementation: object) -> Implementation | None:
    if implementation is None or isinstance(implementation, Implementation):
        return implementation
    raise ParameterError(
        "implementation must be a synth.problem.implementation.Implementation (period, delay, "
        f"hold) or None for a continuous controller, got {type(implementation).__name__}.")


def problem_loop(problem: Problem, lags: Mapping[str, float] | None = None, *,
                 function: str = "time_response") -> Loop:
    """The loop a problem states, with chosen values for lags stated as intervals.

    Parameters
    ----------
    problem : Problem
        The problem (its robot: the nominal one with ``[uncertainty]``).
    lags : mapping, optional
        Time constants, s, for ``"ta"`` (``[actuator]``) and ``"ts"`` (``[sensor]``), each
        inside the interval the problem states; a lag not given takes its value, or the
        middle of its interval.
    function : str, optional
        Name of the calling function, for messages.

    Returns
    -------
    Loop
        Order 4, 5 or 6.

    Raises
    ------
    ParameterError
        For a Robot in place of the problem, a lag the problem does not state, or a value
        outside its interval.
    """
    if isinstance(problem, Robot):
        raise ParameterError(
            f"{function} takes the problem first: {function}(problem, gains, ...), got a "
            f"Robot. Build one with synth.Problem(robot, StiffnessInterval(K_min, K_max)), or "
            f"call the loop-level loop_{'response' if function == 'time_response' else function}"
            "(Loop.compliant_sole(robot), ...) of synth.analysis.time_response.")
    if not isinstance(problem, Problem):
        raise ParameterError(f"{function} takes a Problem first, got {type(problem).__name__}.")
    given = dict(lags or {})
    stated = {lag.parameter: lag for lag in (problem.actuator, problem.sensor) if lag is not None}
    unknown = sorted(set(given) - set(stated))
    if unknown:
        tables = {"ta": "[actuator]", "ts": "[sensor]"}
        raise ParameterError(
            f"lags: {unknown[0]!r} is not a lag of {problem.name} (it states "
            f"{', '.join(tables[p] for p in stated) or 'no lag table'}); give only "
            f"{', '.join(repr(p) for p in stated) or 'no lags'}.")
    values: dict[str, float | None] = {"ta": None, "ts": None}
    for name, lag in stated.items():
        lo, hi = lag.range
        v = as_real(f"lags[{name!r}]", given[name]) if name in given else lag.nominal
        if not lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12):
            raise ParameterError(
                f"lags[{name!r}] = {v!r} s lies outside the [{lag.table}] time constant "
                f"[{lo!r}, {hi!r}] s of {problem.name}.")
        values[name] = v
    return Loop.compliant_sole(problem.robot, actuator=values["ta"], sensor=values["ts"])


def lag_corners(problem: Problem) -> tuple[dict[str, float], ...]:
    """The lag settings a problem's time responses are run at: both ends of every lag stated as
    an interval (all combinations), or one empty setting.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    tuple of dict
        ``{"ta": s, "ts": s}`` settings for :func:`time_response`'s ``lags`` (``({},)`` when no
        lag is an interval).
    """
    if not isinstance(problem, Problem):
        raise ParameterError(f"lag_corners takes a Problem, got {type(problem).__name__}.")
    ranges = problem.lag_ranges
    names = sorted(ranges)
    return tuple(dict(zip(names, combo, strict=True))
                 for combo in itertools.product(*(ranges[n] for n in names)))


def _linear_final_state(robot: Robot, gains: Gains, K: float, torque: float) -> np.ndarray:
    if torque == 0.0:
        return np.zeros(4)
    A = closed_loop_matrix(robot, gains, K)
    E = torque_input_matrix(robot, K)
    try:
        return -np.linalg.solve(A, E[:, 0] * torque)
    except np.linalg.LinAlgError:
        return np.full(4, math.nan)


def _loop_final_theta(loop: Loop, gains: Gains, K: float, torque: float) -> float:
    if torque == 0.0:
        return 0.0
    try:
        x = -np.linalg.solve(loop.state_matrix(gains, K), torque_column(loop, K) * torque)
    except np.linalg.LinAlgError:
        return math.nan
    return float(x[0])


def _scaled(robot_K: np.ndarray) -> np.ndarray:
    """Diagonal state scaling ``diag(1, 1, K, K)``: in ``z = [theta, theta_dot, tau_bar/K,
    tau_bar_dot/K]`` every entry of the closed-loop matrix is of the order of the squared
    closed-loop frequencies, which keeps :func:`expm_stack` short and accurate."""
    K = np.asarray(robot_K, dtype=float)
    return np.stack([np.ones_like(K), np.ones_like(K), K, K], axis=-1)


def linear_states(loop: Loop, gains: Gains, K: float, disturbance: Disturbance,
                  t: np.ndarray) -> np.ndarray:
    """Linear closed-loop states (continuous controller) by the matrix exponential at each time.

    ``[x(t); 1] = expm(t [[A, E d], [0, 0]]) [x0; 1]``, evaluated for each t separately
    (:func:`expm_stack`, in the scaled states of :func:`synth.model.held.state_scales`); an
    independent check of the python-control path of :func:`loop_response`, and the evaluator
    of a response between samples.

    Parameters
    ----------
    loop : Loop
        The loop (its robot and lags).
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
        Shape (order, len(t)): ``theta, theta_dot, tau_bar, tau_bar_dot`` (then ``u``,
        ``tau_m``).
    """
    loop = _check_loop(loop, "linear_states")
    t = np.atleast_1d(np.asarray(t, dtype=float))
    n = loop.order
    aug = np.zeros((n + 1, n + 1))
    if loop.quartic:
        robot = loop.robot
        d = np.append(_scaled(K), 1.0)
        aug[:4, :4] = closed_loop_matrix(robot, gains, K)
        aug[:4, 4] = torque_input_matrix(robot, K)[:, 0] * disturbance.torque
    else:
        d = np.append(state_scales(loop, K), 1.0)
        aug[:n, :n] = loop.state_matrix(gains, K)
        aug[:n, n] = torque_column(loop, K) * disturbance.torque
    aug = aug * d[None, :] / d[:, None]
    z0 = np.append(disturbance.initial_state(n), 1.0) / d
    return ((expm_stack(t[:, None, None] * aug) @ z0) * d)[:, :n].T


def lti_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, t: np.ndarray,
                 x0: np.ndarray, u: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Response of ``x' = A x + B u``, ``y = C x + D u`` to ``x(0) = x0`` and a constant input.

    The algorithm of python-control's ``initial_response`` / ``forced_response`` for a
    continuous-time state-space system, operation for operation (the same numbers to the last
    bit; python-control is not imported, which keeps its import time out of the report):
    with ``u = 0``, ``x[i] = expm(A dt) x[i-1]``; otherwise the input held linearly between the
    samples, ``x[i] = Ad x[i-1] + Bd0 u + Bd1 u`` from the exponential of
    ``[[A dt, B dt, 0], [0, 0, I], [0, 0, 0]]``.

    Parameters
    ----------
    A : numpy.ndarray
        State matrix (n, n).
    B : numpy.ndarray
        Input matrix (n, m).
    C : numpy.ndarray
        Output matrix (p, n).
    D : numpy.ndarray
        Feed-through matrix (p, m).
    t : numpy.ndarray
        Equally spaced times from 0, s.
    x0 : numpy.ndarray
        Initial state (n,).
    u : float, optional
        The constant value of every input (default 0).

    Returns
    -------
    tuple of numpy.ndarray
        Outputs (p, len(t)) and states (n, len(t)).
    """
    from scipy.linalg import expm

    A, B, C, D = (np.array(M, dtype=float, ndmin=2) for M in (A, B, C, D))
    t = np.asarray(t, dtype=float)
    n_states, n_inputs, n_steps = A.shape[0], B.shape[1], t.shape[0]
    dt = (t[-1] - t[0]) / (n_steps - 1)
    if not np.allclose(np.diff(t), dt):
        raise ParameterError("lti_response needs equally spaced times.")
    xout = np.zeros((n_states, n_steps))
    xout[:, 0] = x0
    if u == 0.0:
        expAdt = expm(A * dt)
        for i in range(1, n_steps):
            xout[:, i] = expAdt @ xout[:, i - 1]
        return C @ xout, xout
    U = np.full((n_inputs, n_steps), float(u))
    M = np.block([[A * dt, B * dt, np.zeros((n_states, n_inputs))],
                  [np.zeros((n_inputs, n_states + n_inputs)), np.identity(n_inputs)],
                  [np.zeros((n_inputs, n_states + 2 * n_inputs))]])
    expM = expm(M)
    Ad = expM[:n_states, :n_states]
    Bd1 = expM[:n_states, n_states + n_inputs:]
    Bd0 = expM[:n_states, n_states:n_states + n_inputs] - Bd1
    for i in range(1, n_steps):
        xout[:, i] = Ad @ xout[:, i - 1] + Bd0 @ U[:, i - 1] + Bd1 @ U[:, i]
    return C @ xout + D @ U, xout


def _linear(robot: Robot, gains: Gains, K: float, disturbance: Disturbance,
            t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outputs (5, n) and states (4, n) of the paper's linear loop (:func:`lti_response`)."""
    A = closed_loop_matrix(robot, gains, K)
    E = torque_input_matrix(robot, K)
    C, D = output_map(robot, gains, K)
    y, x = lti_response(A, E, C, D, t, disturbance.initial_state(), disturbance.torque)
    return y.reshape(5, t.size), x.reshape(4, t.size)


def _loop_outputs(loop: Loop, gains: Gains, K: float, x: np.ndarray, u_cmd: np.ndarray,
                  torque: np.ndarray) -> dict[str, np.ndarray]:
    """The quantities from states, command and body torque (external plus nonlinear)."""
    Cx, Du, Dd = loop_output_map(loop, gains, K)
    y = Cx @ x + Du[:, None] * u_cmd[None, :] + Dd[:, None] * torque[None, :]
    return dict(zip(("theta", "phi", "zmp", "acceleration", "ankle_torque", "command"), y,
                    strict=True))


def _linear_loop(loop: Loop, gains: Gains, K: float, disturbance: Disturbance,
                 t: np.ndarray) -> dict[str, np.ndarray]:
    """Quantities of a linear loop with lags (continuous controller, :func:`lti_response`)."""
    A = loop.state_matrix(gains, K)
    E = torque_column(loop, K)
    Cx, Du, Dd = loop_output_map(loop, gains, K)
    C = loop.output_matrix(gains)[0]
    y, _ = lti_response(A, E[:, None], Cx - gains.k * np.outer(Du, C), Dd[:, None], t,
                        disturbance.initial_state(loop.order), disturbance.torque)
    y = y.reshape(6, t.size)
    return dict(zip(("theta", "phi", "zmp", "acceleration", "ankle_torque", "command"), y,
                    strict=True))


COLLOCATION_STEP = 0.25
"""Stretch of the exponential collocation of a continuous controller with lags, in radians of
the fastest closed-loop mode (``h |s|_max``), at most: the stretches divide the output step."""


def _nonlinear_loop(loop: Loop, gains: Gains, K: float, disturbance: Disturbance,
                    t: np.ndarray, duration: float) -> dict[str, np.ndarray]:
    """Quantities of the nonlinear loop with lags (continuous controller): the closed loop is
    propagated exactly and the nonlinear torque collocated on stretches of
    ``COLLOCATION_STEP / |s|_max`` (:meth:`synth.model.held.HeldLoop.continuous`)."""
    fastest = float(np.abs(np.linalg.eigvals(loop.state_matrix(gains, K))).max())
    # whole stretches between output samples, so that every sample falls on a stretch's start
    dt = float(t[1] - t[0])
    step = dt / math.ceil(dt * fastest / COLLOCATION_STEP - 1e-9)
    held = HeldLoop.continuous(loop, gains, K, step)
    run = held.simulate(disturbance.initial_state(loop.order), duration,
                        torque=disturbance.torque, nonlinear=True)
    z, r = run.at(t)
    states = z[:loop.order]
    u_cmd = -gains.k * (loop.output_matrix(gains)[0] @ states)
    return _loop_outputs(loop, gains, K, states, u_cmd, disturbance.torque + r)


def _default_samples(duration: float, implementation: Implementation | None) -> int:
    """2001; for a sampled loop at least four samples per period, so that the hold shows."""
    if implementation is None:
        return 2001
    per = math.ceil(duration / implementation.period - 1e-9)
    return int(min(max(2001, 4 * per + 1), _MAX_SAMPLES))


def loop_response(loop: Loop, gains: Gains, K: float, *, disturbance: Disturbance,
                  model: str = "linear", implementation: Implementation | None = None,
                  duration: float = 10.0, samples: int | None = None) -> TimeResponse:
    """Simulate a loop after a disturbance at one stiffness (the part-level expert function).

    Parameters
    ----------
    loop : Loop
        The loop: a robot and its lags (:meth:`synth.model.loop.Loop.compliant_sole`).
    gains : Gains
        Controller gains ``u = -k (tau_bar + f1 theta + f2 theta_dot)`` (``tau_m`` in place of
        ``tau_bar`` with a sensor low-pass).
    K : float
        Sole stiffness, N m/rad (any positive value, inside the design interval or not).
    disturbance : Disturbance
        Push (rad/s), tilt (rad) and torque step (N m).
    model : str, optional
        ``"linear"`` (Eq. 14) or ``"nonlinear"`` (Eq. 9-10).
    implementation : Implementation, optional
        A sampled controller (period, delay, zero-order hold); None (default) for a continuous
        one.
    duration : float, optional
        Simulated time, s (default 10).
    samples : int, optional
        Number of equally spaced samples from 0 to ``duration``; default 2001, and for a
        sampled controller at least four per control period.

    Returns
    -------
    TimeResponse
        Trajectories and metrics.

    Raises
    ------
    ParameterError
        For a bad loop, gains, K, model, implementation, duration or sample count.
    SolverError
        If the nonlinear integration fails or a response is not finite (for example gains
        that leave the loop unstable, over a long run).
    """
    loop = _check_loop(loop, "loop_response")
    K = _check_gains(gains, K)
    implementation = _check_implementation(implementation)
    robot = loop.robot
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
    if samples is None:
        samples = _default_samples(duration, implementation)
    samples = _nonnegative_int("samples", samples, 2, _MAX_SAMPLES)
    t = np.linspace(0.0, duration, samples)
    hold_t = hold_u = None
    held = None
    if implementation is not None:
        held = HeldLoop.of(loop, gains, K, implementation.period, implementation.delay)
        decay = held.decay_rate()
    elif loop.quartic:
        decay = float(-np.linalg.eigvals(closed_loop_matrix(robot, gains, K)).real.max())
    else:
        decay = float(-np.linalg.eigvals(loop.state_matrix(gains, K)).real.max())
    if disturbance.is_zero:
        zeros = np.zeros(samples)
        out = dict.fromkeys(QUANTITIES, zeros)
        theta_final = 0.0
        if held is not None:
            hold_t, hold_u = np.zeros(1), np.zeros(1)
    else:
        if held is not None:
            run = held.simulate(disturbance.initial_state(loop.order), duration,
                                torque=disturbance.torque, nonlinear=model == "nonlinear")
            z, r = run.at(t)
            n = loop.order
            out = _loop_outputs(loop, gains, K, z[:n], z[n], disturbance.torque + r)
            hold_t, hold_u = run.hold_t, run.hold_u
            theta_final = (_loop_final_theta(loop, gains, K, disturbance.torque)
                           if model == "linear" else
                           nonlinear_equilibrium(robot, gains, K, torque=disturbance.torque)[0])
        elif not loop.quartic:
            if model == "linear":
                out = _linear_loop(loop, gains, K, disturbance, t)
                theta_final = _loop_final_theta(loop, gains, K, disturbance.torque)
            else:
                out = _nonlinear_loop(loop, gains, K, disturbance, t, duration)
                theta_final = nonlinear_equilibrium(robot, gains, K,
                                                    torque=disturbance.torque)[0]
        elif model == "linear":
            y, _ = _linear(robot, gains, K, disturbance, t)
            out = dict(zip(tuple(QUANTITIES)[:5], y, strict=True))
            theta_final = float(_linear_final_state(robot, gains, K, disturbance.torque)[0])
        else:
            # state scales for the tolerances: the linear response's peaks on a coarse grid
            with np.errstate(over="ignore", invalid="ignore"):
                x = linear_states(loop, gains, K, disturbance,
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
                        t=t, metrics=metrics, loop=loop, implementation=implementation,
                        decay_rate=decay, hold_t=hold_t, hold_u=hold_u, **out)


def time_response(problem: Problem, gains: Gains, K: float, *, disturbance: Disturbance,
                  model: str = "linear", duration: float = 10.0, samples: int | None = None,
                  lags: Mapping[str, float] | None = None) -> TimeResponse:
    """Simulate the loop a problem states after a disturbance at one stiffness.

    The loop that runs: the problem's robot (the nominal one, the box centre, with
    ``[uncertainty]``: the box is not simulated), its ``[actuator]`` and ``[sensor]`` lags, and
    with ``[implementation]`` the sampled controller with its zero-order hold and computation
    delay, exactly between samples (docs/time_response.md).

    Parameters
    ----------
    problem : Problem
        The problem (a Robot here is an error: see :func:`loop_response`).
    gains : Gains
        Controller gains ``u = -k (tau_bar + f1 theta + f2 theta_dot)``.
    K : float
        Sole stiffness, N m/rad (any positive value, inside the design interval or not).
    disturbance : Disturbance
        Push (rad/s), tilt (rad) and torque step (N m).
    model : str, optional
        ``"linear"`` (Eq. 14) or ``"nonlinear"`` (Eq. 9-10).
    duration : float, optional
        Simulated time, s (default 10).
    samples : int, optional
        Number of equally spaced samples from 0 to ``duration``; default 2001, and for a
        sampled controller at least four per control period.
    lags : mapping, optional
        Time constants for lags stated as intervals, s (``{"ta": 0.01}``); by default the
        middle of each interval (:func:`lag_corners` gives both ends).

    Returns
    -------
    TimeResponse
        Trajectories and metrics, with what they hold over (:attr:`TimeResponse.holds_over`).

    Raises
    ------
    ParameterError
        For a Robot in place of the problem, bad gains, K, model, lags, duration or sample
        count.
    SolverError
        If the nonlinear integration fails or a response is not finite.
    """
    loop = problem_loop(problem, lags, function="time_response")
    return loop_response(loop, gains, K, disturbance=disturbance, model=model,
                         implementation=problem.implementation, duration=duration,
                         samples=samples)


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
    lags : tuple of (str, float), optional
        The lag time constants (s) at which it is reached, for lags stated as intervals.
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
    lags: tuple[tuple[str, float], ...] = ()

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
    implementation : Implementation, optional
        The sampled controller the limits are computed for (None: continuous).
    over : str, optional
        What the limits hold over beyond K and the foot (controller, lags, robot), in words.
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
    implementation: Implementation | None = None
    over: str = ""

    def __post_init__(self) -> None:
        for name in ("scan_K", "scan_push", "scan_tilt"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    def as_dict(self) -> dict[str, Any]:
        """Plain record: the limits, their worst K, the method and each direction's check.

        Returns
        -------
        dict
            Keys ``max_push`` (rad/s), ``max_push_K``, ``max_tilt`` (rad), ``max_tilt_K``
            (N m/rad), ``foot``, ``method``, ``horizon``, ``scan_points``, ``scan_step``,
            ``period`` and ``delay`` (s, None for a continuous controller), ``holds_over`` and
            ``limits`` (one dict per :class:`EdgeLimit`, with ``lags`` and ``nonlinear_usage``).
        """
        limits = []
        for e in self.limits:
            rec = {name: getattr(e, name) for name in e.__slots__}
            rec["lags"] = dict(e.lags)
            rec["nonlinear_usage"] = e.nonlinear_usage(self.foot)
            limits.append(rec)
        imp = self.implementation
        return {
            "max_push": self.max_push, "max_push_K": self.max_push_K,
            "max_tilt": self.max_tilt, "max_tilt_K": self.max_tilt_K,
            "foot": {"heel": self.foot.heel, "toe": self.foot.toe},
            "method": self.method, "horizon": self.horizon,
            "scan_points": int(self.scan_K.size), "scan_step": self.scan_step,
            "period": None if imp is None else imp.period,
            "delay": None if imp is None else imp.delay,
            "holds_over": self.over,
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
            fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.4), layout="constrained")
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
        fig.suptitle(f"ZMP kept within heel {self.foot.heel:g} m / toe {self.foot.toe:g} m"
                     + (f"\n{self.over}" if self.over else ""), fontsize=9)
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
    """Unit push and unit tilt ZMP responses of the linear loop (continuous controller) at many
    K at once."""

    def __init__(self, loop: Loop, gains: Gains, horizon: float, dt: float) -> None:
        self.loop, self.gains = loop, gains
        self.robot = loop.robot
        self.n = math.ceil(horizon / dt) + 1
        self.dt = horizon / (self.n - 1)
        self.cache: dict[float, np.ndarray] = {}

    def zmp(self, Ks: np.ndarray) -> np.ndarray:
        """ZMP samples, shape (n, len(Ks), 2): unit push (column 0), unit tilt (column 1)."""
        loop = self.loop
        if loop.quartic:
            d = _scaled(Ks)
            A = np.stack([closed_loop_matrix(self.robot, self.gains, float(K)) for K in Ks])
        else:
            d = np.stack([state_scales(loop, float(K)) for K in Ks])
            A = np.stack([loop.state_matrix(self.gains, float(K)) for K in Ks])
        step = expm_stack(A * self.dt * d[:, None, :] / d[:, :, None])
        n = loop.order
        Z = np.zeros((len(Ks), n, 2))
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

    def zmp_at(self, K: float, dist: Disturbance) -> Any:
        """``f(t) -> ZMP`` of the exact solution at one K (for the refinement in time)."""
        mg = self.robot.M * self.robot.g

        def f(s: float) -> float:
            x = linear_states(self.loop, self.gains, K, dist, np.array([s]))
            return -float(x[2, 0]) / mg

        return f

    def exact_peaks(self, K: float) -> np.ndarray:
        """Like :meth:`peaks_of` at one K, each peak refined between samples with the exact
        solution (bounded Brent search in t)."""
        K = float(K)
        if K in self.cache:
            return self.cache[K]
        from scipy.optimize import minimize_scalar

        p = self.zmp(np.array([K]))[:, 0, :]
        out = np.empty(4)
        for c, dist in enumerate((Disturbance(push=1.0), Disturbance(tilt=1.0))):
            f = self.zmp_at(K, dist)
            for side, sign in enumerate((1.0, -1.0)):
                y = sign * p[:, c]
                best = max(float(y.max()), 0.0)
                # candidates: interior local maxima within 1e-3 of the best sample
                interior = np.flatnonzero((y[1:-1] >= y[:-2]) & (y[1:-1] >= y[2:])) + 1
                near = interior[y[interior] >= best - 1e-3 * abs(best)] if best > 0.0 else []
                # bounded work: a response flat at rounding level has thousands of such maxima
                for j in sorted(near, key=lambda i: -y[i])[:_MAX_REFINED]:
                    lo, hi = (j - 1) * self.dt, (j + 1) * self.dt

                    def neg(s: float, sign: float = sign, f: Any = f) -> float:
                        return -sign * f(s)

                    r = minimize_scalar(neg, bounds=(lo, hi), method="bounded",
                                        options={"xatol": 1e-9 * max(hi, 1.0)})
                    best = max(best, -float(r.fun))
                out[2 * c + side] = best
        self.cache[K] = out
        return out


class _HeldScanner(_Scanner):
    """The same for a sampled controller: the exact responses between samples, on a grid of
    ``m`` samples per control period (``dt = T / m``)."""

    _CHUNK = 48

    def __init__(self, loop: Loop, gains: Gains, implementation: Implementation,
                 horizon: float, per_period: int) -> None:
        self.loop, self.gains, self.implementation = loop, gains, implementation
        self.robot = loop.robot
        self.m = per_period
        T = implementation.period
        self.dt = T / per_period
        self.n = math.ceil(horizon / self.dt - 1e-9) + 1
        self.cache = {}
        self.runs: dict[tuple[float, int], Any] = {}

    def zmp(self, Ks: np.ndarray) -> np.ndarray:
        """ZMP samples, shape (n, len(Ks), 2): unit push (column 0), unit tilt (column 1)."""
        Ks = np.asarray(Ks, dtype=float)
        out = np.empty((self.n, len(Ks), 2))
        for i0 in range(0, len(Ks), self._CHUNK):
            out[:, i0:i0 + self._CHUNK] = self._zmp_chunk(Ks[i0:i0 + self._CHUNK])
        return out

    def _zmp_chunk(self, Ks: np.ndarray) -> np.ndarray:
        imp = self.implementation
        T, d, m = imp.period, imp.delay, self.m
        helds = [HeldLoop.of(self.loop, self.gains, float(K), T, d) for K in Ks]
        N = helds[0].size
        M = np.stack([h.M for h in helds])
        C = np.stack([h.C for h in helds])
        eye = np.broadcast_to(np.eye(N), M.shape)
        F1 = (expm_stack(M * d) if d > 0.0 else eye).copy()
        F1[:, N - 2, :] = -self.gains.k * C
        Phi2 = expm_stack(M * (T - d)) if d < T else eye
        F = Phi2 @ F1
        periods = math.ceil(self.n / m)
        Z = np.zeros((len(Ks), N, 2))
        Z[:, 1, 0] = 1.0
        Z[:, 0, 1] = 1.0
        states, power = Z[None], F
        while states.shape[0] < periods:
            states = np.concatenate([states, power[None] @ states], axis=0)
            power = power @ power
        pre = states[:periods]                        # z(t_k), shape (P, nK, N, 2)
        post = F1[None] @ pre                         # z(t_k + d) after the switch
        offsets = np.arange(m) * self.dt
        after = (offsets >= d - 1e-9 * T) if d > 0.0 else np.ones(m, dtype=bool)
        if d == T:
            after[:] = False
        taus = np.where(after, np.maximum(offsets - d, 0.0), offsets)
        rows = expm_stack(taus[:, None, None, None] * M[None])[:, :, 2, :]   # (m, nK, N)
        tau = np.empty((periods, m, len(Ks), 2))
        for i in range(m):
            base = post if after[i] else pre
            tau[:, i] = np.einsum("kn,pknc->pkc", rows[i], base)
        tau = tau.reshape(periods * m, len(Ks), 2)[: self.n]
        # scaled torque tau_bar / K: the ZMP is -K (tau_bar / K) / (M g)
        return -tau * Ks[None, :, None] / (self.robot.M * self.robot.g)

    def zmp_at(self, K: float, dist: Disturbance) -> Any:
        """``f(t) -> ZMP`` of the exact sampled solution at one K."""
        imp = self.implementation
        key = (float(K), 0 if dist.push else 1)
        if key not in self.runs:
            held = HeldLoop.of(self.loop, self.gains, float(K), imp.period, imp.delay)
            self.runs[key] = held.simulate(dist.initial_state(self.loop.order),
                                           (self.n - 1) * self.dt)
        run = self.runs[key]
        mg = self.robot.M * self.robot.g

        def f(s: float) -> float:
            z, _ = run.at(np.array([s]))
            return -float(z[2, 0]) / mg

        return f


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


def _nonlinear_peaks(loop: Loop, gains: Gains, K: float, dist: Disturbance, horizon: float,
                     samples: int, implementation: Implementation | None) -> tuple[float, float]:
    r = loop_response(loop, gains, K, disturbance=dist, model="nonlinear", duration=horizon,
                      samples=samples, implementation=implementation)
    front = float(_parabolic_peaks(np.asarray(r.zmp)[:, None])[0])
    back = float(_parabolic_peaks(-np.asarray(r.zmp)[:, None])[0])
    return max(front, 0.0), max(back, 0.0)


def _nonlinear_limit(loop: Loop, gains: Gains, K: float, kind: str, direction: int,
                     start: float, first_usage: float, foot: Foot, horizon: float,
                     samples: int, implementation: Implementation | None) -> float | None:
    """Secant iteration on the nonlinear usage ``max(front/toe, back/heel) = 1``."""
    def usage(v: float) -> float:
        f, b = _nonlinear_peaks(loop, gains, K, Disturbance(**{kind: direction * v}),
                                horizon, samples, implementation)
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


def _scan_rates(loop: Loop, gains: Gains, Ks: np.ndarray,
                implementation: Implementation | None) -> tuple[np.ndarray, float]:
    """Decay rate of the loop that runs at each K (1/s) and the fastest continuous mode
    (rad/s, the time scale of the sampling of the responses)."""
    if loop.quartic:
        eig = np.array([np.linalg.eigvals(closed_loop_matrix(loop.robot, gains, float(K)))
                        for K in Ks])
    else:
        eig = np.array([np.linalg.eigvals(loop.state_matrix(gains, float(K))) for K in Ks])
    fastest = float(np.abs(eig).max())
    if implementation is None:
        return -eig.real.max(axis=1), fastest
    rates = np.array([HeldLoop.of(loop, gains, float(K), implementation.period,
                                  implementation.delay).decay_rate() for K in Ks])
    return rates, fastest


def loop_foot_limits(loop: Loop, gains: Gains, interval: StiffnessInterval, foot: Foot, *,
                     implementation: Implementation | None = None,
                     confirm_nonlinear: bool = True, points: int = 201) -> FootLimits:
    """Largest push and tilt for which the ZMP stays on the sole for every K of the interval,
    for one loop (the part-level expert function of :func:`foot_limits`).

    Method (docs/time_response.md). The linear response is linear in the disturbance (also
    with a sampled controller and with lags), so at one K a disturbance ``v`` towards the toe
    keeps the ZMP in ``[-heel, toe]`` iff ``v F(K) <= toe`` and ``v B(K) <= heel``, with F and B
    the peaks per unit disturbance towards toe and heel; the limit at K is
    ``min(toe/F, heel/B)`` exactly, and the reverse direction swaps F and B. The limit over the
    interval is the minimum over K:

    1. a scan of ``points`` geometrically spaced K (ends included), each response sampled at
       20 samples per radian of the fastest closed-loop mode (at most 20001 samples; with a
       sampled controller, a whole number of samples per period, at least 4, on the exact
       solution between samples) and its peaks refined by a parabola through the three
       highest samples;
    2. at the scan's worst point, bounded Brent minimisation of the limit over the bracket of
       its two neighbours, each peak there refined in time on the exact solution; the smaller
       of that and the refined neighbours is reported.

    Peaks are taken over a horizon of 12 time constants of the slowest mode (at least 3 s),
    doubled until the ZMP over the last quarter is below 1e-3 of its peak. With
    ``confirm_nonlinear``, the nonlinear model (sampled too, when the controller is) is run at
    each limit and its own limit there found by a secant iteration.

    Parameters
    ----------
    loop : Loop
        The loop (robot and lags).
    gains : Gains
        Controller gains.
    interval : StiffnessInterval
        Stiffness interval, N m/rad.
    foot : Foot
        The sole.
    implementation : Implementation, optional
        A sampled controller; None (default) for a continuous one.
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
    loop = _check_loop(loop, "loop_foot_limits")
    if not isinstance(interval, StiffnessInterval):
        raise ParameterError(f"interval must be a StiffnessInterval, got {interval!r}.")
    _check_gains(gains, interval.K_min)
    implementation = _check_implementation(implementation)
    robot = loop.robot
    if not isinstance(foot, Foot):
        raise ParameterError(f"foot must be a Foot, got {type(foot).__name__}.")
    points = _nonnegative_int("points", points, 2, 100_000)
    lags = {n: v for n, v in (("ta", loop.actuator_time_constant),
                              ("ts", loop.sensor_time_constant)) if v is not None}
    over = _over_text(implementation, lags)
    lag_key = tuple(lags.items())
    lo, hi = interval.K_min, interval.K_max
    Ks = np.array([lo]) if interval.nominal else np.geomspace(lo, hi, points)
    Ks[-1] = hi
    decay, fastest = _scan_rates(loop, gains, Ks, implementation)
    if decay.min() <= 0.0:
        i = int(np.argmin(decay))
        K_bad = float(Ks[i])
        text = (f"The gains leave K = {K_bad:.6g} N m/rad unstable ({over}; decay rate "
                f"{decay[i]:.3g} 1/s): any push or tilt eventually drives the ZMP off the "
                "sole, so both limits are 0.")
        zeros = np.where(decay > 0.0, np.nan, 0.0)
        limits = tuple(EdgeLimit(kind, d, 0.0, K_bad, "toe", math.inf, math.inf, lags=lag_key)
                       for kind in _KINDS for d in (1, -1))
        return FootLimits(robot, gains, interval, foot, 0.0, K_bad, 0.0, K_bad, text, limits,
                          Ks, zeros, zeros, math.nan, math.nan, implementation, over)
    horizon = max(3.0, 12.0 / float(decay.min()))
    dt = 0.05 / fastest
    for _ in range(5):
        if implementation is None:
            step_dt = min(max(dt, horizon / (_SCAN_SAMPLES - 1)), horizon / 2000.0)
            scanner: _Scanner = _Scanner(loop, gains, horizon, step_dt)
        else:
            T = implementation.period
            per = max(4, math.ceil(T / dt - 1e-9))
            per = max(2, min(per, math.floor(2 * _SCAN_SAMPLES * T / horizon)))
            scanner = _HeldScanner(loop, gains, implementation, horizon, per)
        zmp = scanner.zmp(Ks)
        tail = np.abs(zmp[int(0.75 * scanner.n):]).max(axis=0)
        if np.all(tail <= 1e-3 * np.abs(zmp).max(axis=0)):
            break
        horizon *= 2.0
    if implementation is not None:
        horizon = (scanner.n - 1) * scanner.dt   # a whole number of grid steps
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

    samples = min(scanner.n, 2 * _SCAN_SAMPLES if implementation is not None else _SCAN_SAMPLES)
    limits = []
    for col, (v, K, pk) in enumerate(best):
        kind, direction = _KINDS[col // 2], 1 if col % 2 == 0 else -1
        F, B = pk[2 * (col // 2)], pk[2 * (col // 2) + 1]
        edge = _binding_edge(pk, foot, col)
        nl_front = nl_back = nl_limit = None
        if confirm_nonlinear and math.isfinite(v) and v > 0.0:
            nl_front, nl_back = _nonlinear_peaks(
                loop, gains, K, Disturbance(**{kind: direction * v}), horizon, samples,
                implementation)
            use = max(nl_front / foot.toe, nl_back / foot.heel)
            nl_limit = _nonlinear_limit(loop, gains, K, kind, direction, v, use, foot,
                                        horizon, samples, implementation)
        limits.append(EdgeLimit(kind, direction, v, K, edge, float(F), float(B),
                                nl_front, nl_back, nl_limit, lag_key))

    push = min(limits[:2], key=lambda e: e.limit)
    tilt = min(limits[2:], key=lambda e: e.limit)
    scan_push = np.minimum(scan[:, 0], scan[:, 1])
    scan_tilt = np.minimum(scan[:, 2], scan[:, 3])
    step = _scan_step(scan_push, scan_tilt)
    what = ("Linear model, exact scaling" if implementation is None else
            f"Linear sampled loop ({implementation.describe()}), exact between samples, "
            "exact scaling")
    method = (
        f"{what}: at each K the limit is min(toe/F, heel/B) for the peaks "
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
                      method, tuple(limits), Ks, scan_push, scan_tilt, horizon, step,
                      implementation, over)


def _scan_step(scan_push: np.ndarray, scan_tilt: np.ndarray) -> float:
    with np.errstate(invalid="ignore", divide="ignore"):
        steps = [np.max(np.abs(np.diff(np.log(s)))) if len(s) > 1 else 0.0
                 for s in (scan_push, scan_tilt)]
    return float(np.expm1(max(steps)))


def foot_limits(problem: Problem, gains: Gains, *, confirm_nonlinear: bool = True,
                points: int = 201) -> FootLimits:
    """Largest push and tilt for which the ZMP stays on the sole for every K of the problem's
    interval, on the loop the problem states.

    The loop that runs: the problem's robot (the nominal one with ``[uncertainty]``: the box is
    not covered), its lags and its sampled controller (:func:`loop_foot_limits` for the method).
    A lag stated as an interval is examined at both ends (every combination of the ends with
    two intervals; values inside are not examined), and each limit is the smallest over them,
    with the ends where it is reached (:attr:`EdgeLimit.lags`).

    Parameters
    ----------
    problem : Problem
        The problem; it must state a ``[foot]`` table (a Robot here is an error).
    gains : Gains
        Controller gains.
    confirm_nonlinear : bool, optional
        Run the nonlinear model at each limit (default True).
    points : int, optional
        Number of scanned stiffnesses (default 201; 1 for a nominal interval).

    Returns
    -------
    FootLimits
        The limits, their worst K and lags, the scan and the nonlinear check, with what they
        hold over (:attr:`FootLimits.over`).

    Raises
    ------
    ParameterError
        For a Robot in place of the problem, a problem without ``[foot]``, or bad arguments.
    """
    problem_loop(problem, function="foot_limits")
    if problem.foot is None:
        raise ParameterError(
            f"foot_limits needs the sole: {problem.name} states no [foot] table. Add [foot] "
            "with heel and toe (m), or call loop_foot_limits(loop, gains, interval, foot).")
    runs = [loop_foot_limits(problem_loop(problem, c, function="foot_limits"), gains,
                             problem.interval, problem.foot,
                             implementation=problem.implementation,
                             confirm_nonlinear=confirm_nonlinear, points=points)
            for c in lag_corners(problem)]
    notes = []
    if problem.uncertainty is not None:
        notes.append("robot: the nominal one of [uncertainty] (the box centre); the box is not "
                     "covered")
    ranges = problem.lag_ranges
    if ranges:
        names = {"ta": "actuator lag", "ts": "sensor low-pass"}
        ends = "; ".join(f"{names[n]} at {1e3 * lo:.6g} and {1e3 * hi:.6g} ms"
                         for n, (lo, hi) in sorted(ranges.items()))
        notes.append(f"{ends} (the ends of the interval; values inside are not examined)")
    if len(runs) == 1 and not notes:
        return runs[0]
    first = runs[0]
    limits = tuple(min((r.limits[c] for r in runs), key=lambda e: e.limit) for c in range(4))
    push = min(limits[:2], key=lambda e: e.limit)
    tilt = min(limits[2:], key=lambda e: e.limit)
    scan_push = np.min(np.stack([r.scan_push for r in runs]), axis=0)
    scan_tilt = np.min(np.stack([r.scan_tilt for r in runs]), axis=0)
    over = _over_text(problem.implementation, {})
    if ranges:
        fixed = {lag.parameter: lag.nominal for lag in (problem.actuator, problem.sensor)
                 if lag is not None and lag.fixed}
        if fixed:
            over = _over_text(problem.implementation, fixed)
    over = "; ".join([over, *notes])
    method = first.method
    if len(runs) > 1:
        method += (f" Repeated at the {len(runs)} combinations of the lag intervals' ends; each "
                   "limit is the smallest of them.")
    if problem.uncertainty is not None:
        method += " The robot is the nominal one of [uncertainty] (the box centre)."
    return FootLimits(first.robot, gains, problem.interval, problem.foot, push.limit, push.K,
                      tilt.limit, tilt.K, method, limits, first.scan_K, scan_push, scan_tilt,
                      max(r.horizon for r in runs), _scan_step(scan_push, scan_tilt),
                      problem.implementation, over)
