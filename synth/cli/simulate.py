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
import math
from pathlib import Path
from typing import Any

HELP = "simulate push, tilt and torque responses (linear and nonlinear) of gains for a problem"

DEFAULT_PUSH = 0.1
"""Push used when neither --push, --tilt nor --torque is given, rad/s."""


def _number(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return x


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the arguments of ``synth simulate``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("problem", help="problem file (TOML); a [foot] table adds the limits")
    parser.add_argument("--f1", type=_number, help="angle gain f1, N m/rad (with --f2, --k)")
    parser.add_argument("--f2", type=_number, help="rate gain f2, N m s/rad")
    parser.add_argument("--k", type=_number, help="ZMP gain k, rad/(N m s^2)")
    parser.add_argument("--gains", metavar="RESULT.json",
                        help="read the gains from a `synth run --json` file instead")
    parser.add_argument("--push", type=_number, metavar="RAD_PER_S",
                        help=f"initial body rate, rad/s (default {DEFAULT_PUSH} if no "
                        "disturbance is given)")
    parser.add_argument("--tilt", type=_number, metavar="RAD", help="initial body angle, rad")
    parser.add_argument("--torque", type=_number, metavar="N_M",
                        help="step of external torque on the body, N m")
    parser.add_argument("--K", type=_number, nargs="+", action="extend", metavar="K",
                        help="stiffnesses to simulate, N m/rad, each above Mgl (default K_min "
                        "and K_max; repeatable: --K 1000 --K 5000)")
    parser.add_argument("--nonlinear", action="store_true",
                        help="add runs of the nonlinear model (Eq. 9-10) beside the linear ones")
    parser.add_argument("--duration", type=_number, default=10.0, metavar="S",
                        help="simulated time, s (default 10)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output folder (created if missing); files in it are overwritten")
    parser.add_argument("--json", metavar="OUT", help="also write the summary as JSON to OUT")


def _input_error(message: str) -> Exception:
    from synth.errors import SynthInputError

    return SynthInputError(message)


def _prepare_out(out: str) -> Path:
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise _input_error(f"--out {out!r} exists and is not a folder. Give a folder path.")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _input_error(f"cannot create the --out folder {out!r}: {exc.strerror}.") from None
    return path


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
    import json

    from synth.errors import SynthInputError
    from synth.model.parameters import Gains

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise SynthInputError(f"cannot read --gains file {path!r}: {exc.strerror}.") from None
    except ValueError as exc:
        raise SynthInputError(f"--gains file {path!r} is not valid JSON ({exc}).") from None
    gains = data.get("gains") if isinstance(data, dict) else None
    if not isinstance(gains, dict) or not all(key in gains for key in ("f1", "f2", "k")):
        raise SynthInputError(
            f"--gains file {path!r} has no gains.f1, gains.f2 and gains.k. Give the file "
            "`synth run --json OUT` writes, or --f1 F1 --f2 F2 --k K."
        )
    try:
        return Gains(f1=gains["f1"], f2=gains["f2"], k=gains["k"])
    except SynthInputError as exc:
        raise SynthInputError(f"--gains file {path!r}: {exc}") from None


def _finite(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def _write_csv(path: Path, responses: list[Any]) -> None:
    import csv

    names = ("t", "theta", "phi", "zmp", "acceleration", "ankle_torque", "command")
    with path.open("w", newline="", encoding="utf-8") as fh:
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


def _write_png(path: Path, responses: list[Any], foot: Any, title: str) -> None:
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 7.0), layout="constrained")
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
    fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=130)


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
    import sys

    given = [name for name in ("f1", "f2", "k") if getattr(args, name) is not None]
    if given and len(given) < 3:
        missing = sorted({"f1", "f2", "k"} - set(given))
        raise _input_error(
            f"give all three gains or none: --{' --'.join(missing)} missing (or use --gains)."
        )
    if given and args.gains:
        raise _input_error("give either --f1/--f2/--k or --gains RESULT.json, not both.")
    if not 0.0 < args.duration <= 1e4:
        raise _input_error(f"--duration must be in (0, 10000] s, got {args.duration!r}.")
    if args.K is not None and any(K <= 0.0 for K in args.K):
        raise _input_error(f"--K values must be positive stiffnesses (N m/rad), got {args.K}.")
    if args.json:
        parent = Path(args.json).resolve().parent
        if not parent.is_dir():
            raise _input_error(f"--json {args.json!r}: folder {str(parent)!r} does not exist.")
    out = _prepare_out(args.out)

    from synth.analysis.time_response import (
        Disturbance,
        foot_limits,
        lag_corners,
        problem_loop,
        time_response,
    )
    from synth.model.parameters import Gains
    from synth.problem import load_problem

    problem = load_problem(args.problem)
    if args.K:
        box = problem.uncertainty
        Mgl = box.Mgl[1] if box is not None else problem.robot.Mgl
        low = [K for K in args.K if K <= Mgl]
        if low:
            raise _input_error(
                f"--K {low[0]!r} is not above Mgl = {Mgl:.6g} N m/rad: no gains stabilise a "
                "sole that soft, and the response only diverges. Give stiffnesses above Mgl."
            )
    decay = None
    if given:
        gains, source = Gains(f1=args.f1, f2=args.f2, k=args.k), "command line"
    elif args.gains:
        gains, source = read_gains_file(args.gains), f"file {args.gains}"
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
    models = ("linear", "nonlinear") if args.nonlinear else ("linear",)
    corners = lag_corners(problem)
    responses = [time_response(problem, gains, K, disturbance=dist, model=m,
                               duration=args.duration, lags=corner)
                 for K in Ks for corner in corners for m in models]
    foot = problem.foot
    runs = []
    for r in responses:
        rec = r.summary()
        rec["stable"] = bool(r.decay_rate > 0.0)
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
    if foot is not None:
        limits = foot_limits(problem, gains)
        rec = limits.as_dict()
        for key in ("max_push", "max_push_K", "max_tilt", "max_tilt_K"):
            summary[key] = rec.pop(key)
        summary["foot_limits"] = rec
    files = {"trajectories": "trajectories.csv", "figure": "responses.png",
             "summary": "summary.json"}
    summary["files"] = files
    _write_csv(out / files["trajectories"], responses)
    title = (f"{problem.name}: f1 = {gains.f1:.6g}, f2 = {gains.f2:.6g}, k = {gains.k:.6g}; "
             f"push {dist.push:g} rad/s, tilt {dist.tilt:g} rad, torque {dist.torque:g} N m\n"
             f"{over}")
    _write_png(out / files["figure"], responses, foot, title)
    text = json.dumps(_finite(summary), indent=2, allow_nan=False) + "\n"
    (out / files["summary"]).write_text(text, encoding="utf-8")
    if args.json:
        Path(args.json).write_text(text, encoding="utf-8")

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
    if problem.uncertainty is not None:
        lines.append("  the robot simulated is the nominal one of [uncertainty] (the box centre)")
    lines.append(f"  wrote {', '.join(files.values())} to {out}")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0
