"""``synth simulate PROBLEM.toml --out DIR``: push, tilt and torque responses of given or
synthesized gains, linear and nonlinear, with the largest push kept on the sole (``[foot]``).

Writes into DIR: ``trajectories.csv`` (one row per run and sample), ``responses.png`` (theta and
the ZMP of every run) and ``summary.json`` (also to ``--json OUT``)::

    {"runs": [{"K", "model", "push", "tilt", "torque", "settling_time", "overshoot",
               "peak_zmp_front", "peak_zmp_back", "peak_acceleration", ...}, ...],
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

REFUSED_WITH_GAINS = ("implementation", "goals", "uncertainty")
"""Tables of a problem whose loop ``synth simulate`` cannot simulate yet for given gains."""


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

    names = ("t", "theta", "phi", "zmp", "acceleration", "ankle_torque")
    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow(("run", "K", "model", "push", "tilt", "torque", *names))
    for i, r in enumerate(responses):
        cols = r.columns()
        d = r.disturbance
        head = (i, repr(r.K), r.model, repr(d.push), repr(d.tilt), repr(d.torque))
        for j in range(r.t.size):
            w.writerow((*head, *(repr(float(cols[n][j])) for n in names)))
    return fh.getvalue()


def _write_png(path: Path, responses: list[Any], foot: Any, title: str) -> None:
    import os
    import tempfile

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 5.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1, sharex=True)
    Ks = sorted({r.K for r in responses})
    for r in responses:
        r.plot(ax=axes, quantities=("theta", "zmp"), foot=foot,
               color=f"C{Ks.index(r.K) % 10}")
    fig.suptitle(title, fontsize=9, parse_math=False)  # a name is text, never mathtext
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, dpi=130, format="png")
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise _input_error(f"--out: cannot write {str(path)!r} ({exc.strerror}).") from None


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
    """Refuse what ``synth simulate`` cannot simulate: the loop of these tables, K <= Mgl."""
    tables = [t for t in REFUSED_WITH_GAINS if t in problem.tables]
    if "implementation" in tables:
        raise _input_error(
            f"{problem.name}: synth simulate runs the continuous-time loop, and this problem "
            "states [implementation] (a sampled-data controller): its responses would not be "
            "those of the loop that runs. Remove [implementation] to simulate the continuous "
            "loop of the same gains."
        )
    if given and tables:
        raise _input_error(
            f"{problem.name}: synth simulate cannot yet simulate given gains on a problem with "
            f"[{tables[0]}] (it would simulate the nominal continuous loop and ignore "
            f"[{tables[0]}]). Remove [{tables[0]}] from a copy of the file to simulate the "
            "nominal loop, or omit the gains to simulate the synthesized ones."
        )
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

    from synth.model.plant import closed_loop_matrix

    return np.array([np.linalg.eigvals(closed_loop_matrix(problem.robot, gains, float(K)))
                     for K in Ks])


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

    from synth.analysis.time_response import Disturbance, foot_limits, time_response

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
        from synth import synthesize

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
    responses = [time_response(problem.robot, gains, K, disturbance=dist, model=m,
                               duration=args.duration)
                 for K in Ks for m in models]
    stable = {K: bool(e.real.max() < 0.0) for K, e in zip(Ks, eig, strict=True)}
    foot = problem.foot
    runs = []
    for r in responses:
        rec = r.summary()
        rec["stable"] = stable[r.K]
        rec["in_interval"] = bool(iv.K_min <= r.K <= iv.K_max)
        if foot is not None:
            rec["inside_foot"] = bool(r.metrics.peak_zmp_front <= foot.toe
                                      and r.metrics.peak_zmp_back <= foot.heel)
        runs.append(rec)
    summary: dict[str, Any] = {
        "problem": problem.name,
        "gains": {"f1": gains.f1, "f2": gains.f2, "k": gains.k},
        "gains_source": source,
        "certified_decay_rate": decay,
        "duration": args.duration,
        "robot": {name: getattr(problem.robot, name) for name in ("M", "g", "l", "J1", "J2")},
        "runs": runs,
    }
    limits = None
    skipped = None
    if foot is not None:
        skipped = _foot_budget(problem, gains)
        if skipped is None:
            limits = foot_limits(problem.robot, gains, iv, foot)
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
             f"push {dist.push:g} rad/s, tilt {dist.tilt:g} rad, torque {dist.torque:g} N m")
    _write_png(out / FILES["figure"], responses, foot, title)
    write_text(out / FILES["summary"], text, option="--out")
    if json_out is not None:
        write_text(json_out, text, option="--json")

    lines = [f"synth simulate: {problem.name}, gains {source}: f1 = {gains.f1!r}, "
             f"f2 = {gains.f2!r}, k = {gains.k!r}",
             f"  disturbance: push {dist.push:g} rad/s, tilt {dist.tilt:g} rad, "
             f"torque {dist.torque:g} N m; {args.duration:g} s",
             "  K [N m/rad]  model      settle [s]  overshoot  ZMP front [m]  ZMP back [m]"
             "  |u| [rad/s^2]  flags"]
    for rec in runs:
        flags = []
        if not rec["stable"]:
            flags.append("UNSTABLE")
        if foot is not None and not rec["inside_foot"]:
            flags.append("ZMP OFF THE SOLE")
        if not rec["in_interval"]:
            flags.append("outside [K_min, K_max]")
        lines.append(f"  {rec['K']:<11.6g}  {rec['model']:<9}  {rec['settling_time']:>10.4g}  "
                     f"{rec['overshoot']:>9.3%}  {rec['peak_zmp_front']:>13.5g}  "
                     f"{rec['peak_zmp_back']:>12.5g}  {rec['peak_acceleration']:>13.5g}  "
                     f"{', '.join(flags) or '-'}")
    if any(not r["stable"] for r in runs):
        lines.append("  UNSTABLE: the closed loop has a root with Re s >= 0 at that K; its "
                     "response diverges and its numbers only describe this run's length")
    if foot is not None and any(not r["inside_foot"] for r in runs):
        lines.append(f"  ZMP OFF THE SOLE: the ZMP leaves [-{foot.heel:g}, {foot.toe:g}] m; the "
                     "foot would tip, which the models here do not follow")
    if limits is not None:
        lines.append(f"  [foot] heel {foot.heel:g} m, toe {foot.toe:g} m: largest push "
                     f"{limits.max_push:.6g} rad/s (worst K {limits.max_push_K:.6g}), largest "
                     f"tilt {limits.max_tilt:.6g} rad (worst K {limits.max_tilt_K:.6g})")
        for kind in ("push", "tilt"):
            e = limits.binding(kind)
            use = e.nonlinear_usage(foot)
            if use is not None:
                lines.append(f"    nonlinear model at the {kind} limit: ZMP reaches "
                             f"{100 * use:.4f} % of the way to the sole's edge")
    if skipped is not None:
        lines.append(f"  [foot] limits not computed: {skipped}")
    if problem.uncertainty is not None:
        lines.append("  the robot simulated is the nominal one of [uncertainty] (the box centre)")
    lines.append(f"  wrote {', '.join(FILES.values())} to {out}")
    emit("\n".join(lines))
    return 0
