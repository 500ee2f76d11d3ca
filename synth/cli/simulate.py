"""``synth simulate PROBLEM.toml --out DIR``: push, tilt and torque responses of given or
synthesized gains, linear and nonlinear, with the largest push kept on the sole (``[foot]``).

The loop simulated is the one the problem states: with ``[implementation]`` the sampled
controller with its zero-order hold and computation delay (exact between samples), with
``[actuator]``/``[sensor]`` the lags (a lag given as an interval is run at both ends), and with
``[uncertainty]`` the nominal robot (the box centre).

Writes into DIR: ``trajectories.csv`` (one row per run and sample), ``responses.png`` (theta, the
ZMP and the commanded acceleration of every run; a sampled controller's hold shows as a
staircase) and ``summary.json`` (also to ``--json OUT``)::

    {"holds_over", "implementation", "lags",
     "runs": [{"K", "model", "push", "tilt", "torque", "ta", "ts", "settling_time",
               "overshoot", "peak_zmp_front", "peak_zmp_back", "peak_acceleration",
               "decay_rate", "stable", "in_interval", ...}, ...],
     "max_push", "max_push_K", "max_tilt", "max_tilt_K", ...}        # the last four with [foot]

Non-finite numbers (a settling time not reached within the run) are written as null.
"""

from __future__ import annotations

import argparse
import contextlib
import math
from pathlib import Path
from typing import Any

HELP = "simulate push, tilt and torque responses (linear and nonlinear) of gains for a problem"

DEFAULT_PUSH = 0.1
"""Push used when neither --push, --tilt nor --torque is given, rad/s."""


MAX_RADIANS = 1e5
"""Largest ``duration x max |s|`` (radians of the fastest closed-loop mode) simulated with the
nonlinear model or used for the [foot] limits: beyond, the adaptive integrator needs millions
of steps. The paper's robot at K_max over 10 s: about 190."""

MAX_K_VALUES = 100
"""Most stiffnesses one ``synth simulate`` runs (each is a separate simulation)."""



def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``synth simulate``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    from synth.cli.common import add_gain_arguments, finite_number

    parser.add_argument("problem", help="problem file (TOML); a [foot] table adds the limits")
    add_gain_arguments(parser, required=False)
    parser.add_argument("--push", type=finite_number, metavar="RAD_PER_S",
                        help=f"initial body rate, rad/s (default {DEFAULT_PUSH} if no "
                        "disturbance is given)")
    parser.add_argument("--tilt", type=finite_number, metavar="RAD",
                        help="initial body angle, rad")
    parser.add_argument("--torque", type=finite_number, metavar="N_M",
                        help="step of external torque on the body, N m")
    parser.add_argument("--K", type=finite_number, nargs="+", action="extend", metavar="K",
                        help="stiffnesses to simulate, N m/rad, each above Mgl (default K_min "
                        "and K_max; repeatable: --K 1000 --K 5000)")
    parser.add_argument("--nonlinear", action="store_true",
                        help="add runs of the nonlinear model (Eq. 9-10) beside the linear ones")
    parser.add_argument("--duration", type=finite_number, default=10.0, metavar="S",
                        help="simulated time, s (default 10)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output folder (created if missing); files in it are overwritten")
    parser.add_argument("--json", metavar="OUT", help="also write the summary as JSON to OUT")


def _input_error(message: str) -> Exception:
    from synth.errors import SynthInputError

    return SynthInputError(message)


FILES = {"trajectories": "trajectories.csv", "figure": "responses.png",
         "summary": "summary.json"}
"""The files written into ``--out``."""


def read_gains_file(path: str) -> Any:
    """Read the gains from a ``synth run --json`` file (keys ``gains.f1``, ``gains.f2``,
    ``gains.k``).

    Parameters
    ----------
    path : str
        The JSON file.

    Returns
    -------
    synth.model.parameters.Gains
        The gains, at full precision.

    Raises
    ------
    SynthInputError
        If the file is missing, unreadable, not JSON, or lacks numeric gains.
    """
    from synth.cli.common import read_gains_file as read

    return read(path).gains


def _finite(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def _csv_text(responses: list[Any]) -> str:
    import csv
    import io

    names = ("t", "theta", "phi", "zmp", "acceleration", "ankle_torque", "command")
    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow(("run", "K", "model", "push", "tilt", "torque", "ta", "ts", *names))
    for i, r in enumerate(responses):
        cols = r.columns()
        d = r.disturbance
        lags = r.lags
        head = (i, repr(r.K), r.model, repr(d.push), repr(d.tilt), repr(d.torque),
                repr(lags["ta"]) if "ta" in lags else "",
                repr(lags["ts"]) if "ts" in lags else "")
        for j in range(r.t.size):
            w.writerow((*head, *(repr(float(cols[n][j])) for n in names)))
    return fh.getvalue()


def _write_png(path: Path, responses: list[Any], foot: Any, title: str) -> None:
    import os
    import tempfile

    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.image import imsave

    from synth.report.layout import GridLayout

    # the report's layout engine (constrained layout's placement, measured cheaply)
    fig = Figure(figsize=(7.0, 7.0), dpi=130, layout=GridLayout())
    FigureCanvasAgg(fig)
    quantities = ("theta", "zmp", "command")
    axes = fig.subplots(3, 1, sharex=True)
    keys = list(dict.fromkeys((r.K, tuple(r.lags.items())) for r in responses))
    stable = [r for r in responses if r.decay_rate > 0.0]
    for r in responses:
        label = r.label + ("" if r.decay_rate > 0.0 or not stable else
                           " (UNSTABLE, beyond the axes)")
        r.plot(ax=axes, quantities=quantities, foot=foot, label=label,
               color=f"C{keys.index((r.K, tuple(r.lags.items()))) % 10}")
    if stable and len(stable) < len(responses):
        # keep the stable runs readable: a diverging run would flatten them
        for a, q in zip(axes, quantities, strict=True):
            lo = min(float(np.min(getattr(r, q))) for r in stable)
            hi = max(float(np.max(getattr(r, q))) for r in stable)
            if q == "zmp" and foot is not None:
                lo, hi = min(lo, -foot.heel), max(hi, foot.toe)
            pad = 0.1 * (hi - lo) or 1.0
            a.set_ylim(lo - pad, hi + pad)
    held = [r for r in stable or responses if r.hold_t is not None]
    if held:
        # the hold of the first control periods, where its staircase is visible
        T = held[0].implementation.period
        end = min(25 * T, float(held[0].t[-1]))
        inset = axes[2].inset_axes((0.55, 0.12, 0.42, 0.5))
        for r in held:
            keep = r.hold_t <= end
            inset.step(np.append(r.hold_t[keep], end), np.append(r.hold_u[keep],
                       r.hold_u[keep][-1]), where="post", linewidth=0.9,
                       linestyle="-" if r.model == "linear" else "--",
                       color=f"C{keys.index((r.K, tuple(r.lags.items()))) % 10}")
        inset.set_xlim(0.0, end)
        inset.set_title(f"hold, first {end / T:.0f} periods", fontsize=7)
        inset.tick_params(labelsize=6)
        inset.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=9, parse_math=False)  # a name is text, never mathtext
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            # one draw (savefig would draw twice with a layout engine), the buffer as drawn
            fig.canvas.draw()
            imsave(fh, fig.canvas.buffer_rgba(), format="png", origin="upper", dpi=fig.dpi)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise _input_error(f"--out: cannot write {str(path)!r} ({exc.strerror}).") from None


def _holds_over(problem: Any, responses: list[Any]) -> str:
    """What the runs simulate beyond the paper's loop: controller, lags (both ends of an
    interval) and the robot."""
    imp = problem.implementation
    parts = ["continuous controller" if imp is None else f"sampled {imp.describe()}"]
    names = {"ta": "actuator lag", "ts": "sensor low-pass"}
    for lag in (problem.actuator, problem.sensor):
        if lag is None:
            continue
        what = names[lag.parameter]
        if lag.fixed:
            parts.append(f"{what} {1e3 * lag.nominal:.6g} ms")
        else:
            lo, hi = lag.range
            parts.append(f"{what} at both ends of [{1e3 * lo:.6g}, {1e3 * hi:.6g}] ms")
    if problem.uncertainty is not None:
        parts.append("nominal robot of [uncertainty] (the box centre)")
    return "; ".join(parts)


DISTURBANCE_LIMITS = {"push": (100.0, "rad/s"), "tilt": (1.5, "rad"), "torque": (1e12, "N m")}
"""Largest ``|--push|``, ``|--tilt|`` and ``|--torque|`` accepted (a tilt of 1.5 rad is a robot
lying down)."""


def _check_arguments(args: argparse.Namespace) -> None:
    if not 0.0 < args.duration <= 1e4:
        raise _input_error(f"--duration must be in (0, 10000] s, got {args.duration!r}.")
    for name, (limit, unit) in DISTURBANCE_LIMITS.items():
        v = getattr(args, name)
        if v is not None and abs(v) > limit:
            raise _input_error(f"--{name} must be in [-{limit:g}, {limit:g}] {unit}, got {v!r}.")
    if args.K is not None:
        from synth.model.parameters import STIFFNESS

        if len(args.K) > MAX_K_VALUES:
            raise _input_error(f"--K takes at most {MAX_K_VALUES} stiffnesses, got "
                               f"{len(args.K)}. Simulate fewer, or run a study.")
        for K in args.K:
            if K <= 0.0:
                raise _input_error(f"--K values must be positive stiffnesses (N m/rad), got "
                                   f"{args.K}.")
            STIFFNESS.check(K, label="--K")


def _check_problem(problem: Any, args: argparse.Namespace, given: bool) -> None:
    """Refuse what ``synth simulate`` cannot simulate: K <= Mgl (the response only diverges)."""
    if args.K:
        box = problem.uncertainty
        Mgl = box.Mgl[1] if box is not None else problem.robot.Mgl
        low = [K for K in args.K if K <= Mgl]
        if low:
            raise _input_error(
                f"--K {low[0]!r} is not above Mgl = {Mgl:.6g} N m/rad: no gains stabilise a "
                "sole that soft, and the response only diverges. Give stiffnesses above Mgl."
            )


def _eigenvalues(problem: Any, gains: Any, Ks: list[float]) -> Any:
    import numpy as np

    loop = problem.loop  # continuous-time roots (lags included): the budget's time scales
    return np.array([loop.roots(gains, float(K)) for K in Ks])


def _foot_budget(problem: Any, gains: Any) -> str | None:
    """Why the [foot] limits cannot be computed in bounded time, or None."""
    import numpy as np

    iv = problem.interval
    Ks = [iv.K_min] if iv.nominal else list(np.geomspace(iv.K_min, iv.K_max, 201))
    eig = _eigenvalues(problem, gains, Ks)
    decay = float(-eig.real.max())
    if not decay > 0.0:
        return None  # foot_limits reports 0 at once
    horizon = max(3.0, 12.0 / decay)
    fastest = float(np.abs(eig).max())
    if horizon > 1e4 or horizon * fastest > MAX_RADIANS:
        return (f"the slowest mode decays at {decay:.3g} 1/s and the fastest turns at "
                f"{fastest:.3g} rad/s: the responses would need {horizon:.3g} s and "
                f"{horizon * fastest:.3g} radians, beyond the {MAX_RADIANS:g} simulated in "
                "bounded time")
    return None


def run(args: argparse.Namespace) -> int:
    """Execute ``synth simulate``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        0 once every run is simulated and written.
    """
    import json

    from synth.cli.common import (
        emit,
        gains_outside_bounds,
        gains_source,
        load,
        output_dir,
        output_file,
        warn,
        write_text,
    )

    _check_arguments(args)
    problem = load(args.problem)
    source_info = gains_source(args)  # bad gains and gains files: before any work
    _check_problem(problem, args, given=source_info is not None)
    json_out = output_file(args.json, create=False) if args.json is not None else None
    out = output_dir(args.out, files=tuple(FILES.values()))

    from synth.analysis.time_response import (
        Disturbance,
        foot_limits,
        lag_corners,
        problem_loop,
        time_response,
    )

    decay = None
    if source_info is not None:
        gains, source, gfile = source_info
        if gfile is not None:
            plant, name = gfile.differences(problem)
            if plant or name:
                warn(f"--gains {args.gains!r} was written for another problem: "
                     f"{'; '.join(plant + name)}.")
        outside = gains_outside_bounds(problem, gains)
        if outside:
            warn(f"the gains lie outside [bounds] of {problem.name}: {', '.join(outside)}; "
                 "simulating them as given.")
    else:
        from synth.synthesis import synthesize

        result = synthesize(problem)
        gains, source = result.gains, "synthesized"
        decay = result.certified_decay_rate
    if args.push is None and args.tilt is None and args.torque is None:
        dist = Disturbance(push=DEFAULT_PUSH)
    else:
        dist = Disturbance(push=args.push or 0.0, tilt=args.tilt or 0.0,
                           torque=args.torque or 0.0)
    iv = problem.interval
    Ks = list(dict.fromkeys(args.K if args.K else (iv.K_min, iv.K_max)))
    eig = _eigenvalues(problem, gains, Ks)
    fastest = float(abs(eig).max())
    if args.nonlinear and args.duration * fastest > MAX_RADIANS:
        raise _input_error(
            f"--nonlinear over --duration {args.duration:g} s is {args.duration * fastest:.3g} "
            f"radians of the fastest closed-loop mode ({fastest:.4g} rad/s), more than the "
            f"{MAX_RADIANS:g} the integrator runs in bounded time. Give --duration "
            f"{MAX_RADIANS / fastest:.3g} or less."
        )
    models = ("linear", "nonlinear") if args.nonlinear else ("linear",)
    corners = lag_corners(problem)
    responses = [time_response(problem, gains, K, disturbance=dist, model=m,
                               duration=args.duration, lags=corner)
                 for K in Ks for corner in corners for m in models]
    foot = problem.foot
    runs = []
    for r in responses:
        rec = r.summary()
        rec["stable"] = bool(r.decay_rate > 0.0)  # of the loop simulated (sampled, lags)
        rec["in_interval"] = bool(iv.K_min <= r.K <= iv.K_max)
        if foot is not None:
            rec["inside_foot"] = bool(r.metrics.peak_zmp_front <= foot.toe
                                      and r.metrics.peak_zmp_back <= foot.heel)
        runs.append(rec)
    over = _holds_over(problem, responses)
    imp = problem.implementation
    summary: dict[str, Any] = {
        "problem": problem.name,
        "gains": {"f1": gains.f1, "f2": gains.f2, "k": gains.k},
        "gains_source": source,
        "certified_decay_rate": decay,
        "duration": args.duration,
        "robot": {name: getattr(problem.robot, name) for name in ("M", "g", "l", "J1", "J2")},
        "robot_is_nominal": problem.uncertainty is not None,
        "holds_over": over,
        "implementation": None if imp is None else {"period": imp.period, "delay": imp.delay,
                                                    "hold": imp.hold},
        "lags": {lag.parameter: (list(lag.range) if not lag.fixed else lag.nominal)
                 for lag in (problem.actuator, problem.sensor) if lag is not None},
        "loop": problem_loop(problem).model.name,
        "runs": runs,
    }
    limits = None
    skipped = None
    if foot is not None:
        skipped = _foot_budget(problem, gains)
        if skipped is None:
            limits = foot_limits(problem, gains)
            rec = limits.as_dict()
            for key in ("max_push", "max_push_K", "max_tilt", "max_tilt_K"):
                summary[key] = rec.pop(key)
            summary["foot_limits"] = rec
        else:
            summary["foot_limits_skipped"] = skipped
    summary["files"] = dict(FILES)
    text = json.dumps(_finite(summary), indent=2, allow_nan=False) + "\n"
    write_text(out / FILES["trajectories"], _csv_text(responses), option="--out")
    title = (f"{problem.name}: f1 = {gains.f1:.6g}, f2 = {gains.f2:.6g}, k = {gains.k:.6g}; "
             f"push {dist.push:g} rad/s, tilt {dist.tilt:g} rad, torque {dist.torque:g} N m\n"
             f"{over}")
    _write_png(out / FILES["figure"], responses, foot, title)
    write_text(out / FILES["summary"], text, option="--out")
    if json_out is not None:
        write_text(json_out, text, option="--json")

    lag_names = [n for n in ("ta", "ts") if n in problem.lag_ranges]
    lines = [f"synth simulate: {problem.name}, gains {source}: f1 = {gains.f1!r}, "
             f"f2 = {gains.f2!r}, k = {gains.k!r}",
             f"  disturbance: push {dist.push:g} rad/s, tilt {dist.tilt:g} rad, "
             f"torque {dist.torque:g} N m; {args.duration:g} s",
             f"  loop simulated: {over}",
             "  K [N m/rad]  model    " + "".join(f"  {n} [ms]" for n in lag_names)
             + "  settle [s]  overshoot  ZMP front [m]  ZMP back [m]  |u| [rad/s^2]  flags"]
    for rec in runs:
        flags = []
        if not rec["stable"]:
            flags.append("UNSTABLE")
        if foot is not None and not rec["inside_foot"]:
            flags.append("ZMP OFF THE SOLE")
        if not rec["in_interval"]:
            flags.append("outside [K_min, K_max]")
        lags = "".join(f"  {1e3 * rec[n]:>7.4g}" for n in lag_names)
        lines.append(f"  {rec['K']:<11.6g}  {rec['model']:<9}{lags}  "
                     f"{rec['settling_time']:>10.4g}  "
                     f"{rec['overshoot']:>9.3%}  {rec['peak_zmp_front']:>13.5g}  "
                     f"{rec['peak_zmp_back']:>12.5g}  {rec['peak_acceleration']:>13.5g}  "
                     f"{', '.join(flags) or '-'}")
    if any(not r["stable"] for r in runs):
        lines.append("  UNSTABLE: the loop simulated has a mode that does not decay at that K; "
                     "its response diverges and its numbers only describe this run's length")
    if foot is not None and any(not r["inside_foot"] for r in runs):
        lines.append(f"  ZMP OFF THE SOLE: the ZMP leaves [-{foot.heel:g}, {foot.toe:g}] m; the "
                     "foot would tip, which the models here do not follow")
    if limits is not None:
        lines.append(f"  [foot] heel {foot.heel:g} m, toe {foot.toe:g} m: largest push "
                     f"{limits.max_push:.6g} rad/s (worst K {limits.max_push_K:.6g}), largest "
                     f"tilt {limits.max_tilt:.6g} rad (worst K {limits.max_tilt_K:.6g}); "
                     f"{limits.over}")
        for kind in ("push", "tilt"):
            e = limits.binding(kind)
            use = e.nonlinear_usage(foot)
            if use is not None:
                lines.append(f"    nonlinear model at the {kind} limit: ZMP reaches "
                             f"{100 * use:.4f} % of the way to the sole's edge")
    if skipped is not None:
        lines.append(f"  [foot] limits not computed: {skipped}")
    lines.append(f"  wrote {', '.join(FILES.values())} to {out}")
    emit("\n".join(lines))
    return 0
