"""Benchmark of the time responses (issues 10 and 15): accuracy, convergence and speed targets,
for the paper's continuous loop and for the loop that runs (sampled controller, lags).

Sections, each ending in PASS/FAIL verdicts:

1. linear     -- python-control's response (the library's linear path) against two independent
                 solutions: the matrix exponential at each sample (``linear_states``) and a
                 DOP853 integration of ``x' = A x + E d`` at rtol 1e-13. Target: 1e-8 relative.
2. nonlinear  -- the nonlinear model (Eq. 9-10) against the linear one as the push shrinks
                 (four sizes): the relative gap must shrink, like push^2 (ratio 4 per halving).
3. tolerance  -- the default solve_ivp tolerances against a hundredfold tighter run.
4. speed      -- a nonlinear 10 s push simulation (``time_response(..., model="nonlinear")``,
                 metrics included), median of repeats. Target: <= 0.2 s. Baseline in the same
                 run: a plain solve_ivp (RK45, numpy right-hand side) to the same accuracy.
5. foot       -- ``foot_limits`` on problems/paper_foot.toml against a brute-force scan of
                 2001 K (bare samples every 0.5 ms): agreement and time ratio.
6. sampled    -- the loop that runs: the exact sampled simulation against python-control's
                 ``c2d`` + ``forced_response`` at the samples (T = 5 ms; delay 0, 2.5 ms and
                 5 ms; with and without an actuator lag of 20 ms and a sensor low-pass of
                 10 ms), the nonlinear sampled loop against a piecewise DOP853 at rtol 1e-12
                 with the held input between samples. Target: 1e-9 relative.
7. speed of the loop that runs -- 10 s nonlinear push simulations of the sampled loop, of the
                 loop with an actuator lag and of both, median of repeats. Target: <= 0.2 s
                 each. Baselines in the same run: stretch-by-stretch ``solve_ivp`` (RK45, numpy
                 right-hand side, rtol 1e-10) with the held input for the sampled loop, plain
                 DOP853 for the continuous lag loop. Also the foot limits of the sampled loop.

Run: ``.venv/bin/python bench/bench_time_response.py`` (``--quick`` for fewer repeats,
``--json OUT`` to keep the numbers).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synth.analysis.time_response import (  # noqa: E402
    Disturbance,
    expm_stack,
    foot_limits,
    linear_states,
    loop_response,
    time_response,
)
from synth.model.loop import Loop  # noqa: E402
from synth.model.nonlinear import simulate_nonlinear, torque_input_matrix  # noqa: E402
from synth.model.parameters import Gains  # noqa: E402
from synth.model.plant import closed_loop_matrix  # noqa: E402
from synth.problem import load_problem  # noqa: E402

BEST = Gains(f1=1458.4923664146488, f2=619.5665559732105, k=0.020371711800873698)
"""``synth run problems/paper_table1.toml`` gains (certified 3.126414 1/s)."""
S5 = Gains(f1=1433.6722827585988, f2=605.6447693059298, k=0.020723527156118714)
"""``synth run problems/paper_sampled_5ms.toml`` gains (certified 2.7497027 1/s sampled)."""

LINEAR_TARGET = 1e-8
SPEED_TARGET = 0.2


@dataclass(frozen=True)
class Check:
    """One verdict line."""

    name: str
    ok: bool
    detail: str

    def line(self) -> str:
        return f"{'PASS' if self.ok else 'FAIL'} {self.name}: {self.detail}"


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def linear_section(problem) -> tuple[list[str], Check, dict]:
    from scipy.integrate import solve_ivp

    robot = problem.robot
    loop = problem.loop
    lines = ["| K | disturbance | vs expm per sample | vs DOP853 rtol 1e-13 |",
             "|---|---|---|---|"]
    worst = 0.0
    rows = []
    for K in (problem.interval.K_min, 3000.0, problem.interval.K_max):
        for name, dist in (("push 0.1", Disturbance(push=0.1)),
                           ("tilt 0.02", Disturbance(tilt=0.02)),
                           ("torque 10", Disturbance(torque=10.0))):
            r = time_response(problem, BEST, K, disturbance=dist)
            x = linear_states(loop, BEST, K, dist, r.t)
            A = closed_loop_matrix(robot, BEST, K)
            e = torque_input_matrix(robot, K)[:, 0] * dist.torque
            sol = solve_ivp(lambda t, x, A=A, e=e: A @ x + e, (0.0, 10.0), dist.initial_state(),
                            method="DOP853", t_eval=r.t, rtol=1e-13, atol=1e-16)
            zmp = -x[2] / (robot.M * robot.g)
            a = max(_rel(r.theta, x[0]), _rel(r.zmp, zmp))
            b = max(_rel(r.theta, sol.y[0]), _rel(r.zmp, -sol.y[2] / (robot.M * robot.g)))
            worst = max(worst, a, b)
            rows.append({"K": K, "disturbance": name, "expm": a, "dop853": b})
            lines.append(f"| {K:g} | {name} | {a:.2e} | {b:.2e} |")
    check = Check("linear vs independent solutions", worst <= LINEAR_TARGET,
                  f"worst relative difference {worst:.2e} (target <= {LINEAR_TARGET:g})")
    return lines, check, {"rows": rows, "worst": worst}


def nonlinear_section(problem) -> tuple[list[str], Check, dict]:
    lines = ["| K | push [rad/s] | relative gap nonlinear vs linear (theta, ZMP) | "
             "ratio to next |", "|---|---|---|---|"]
    ok = True
    out = []
    for K in (problem.interval.K_min, problem.interval.K_max):
        pushes = (0.4, 0.2, 0.1, 0.05)
        errs = []
        for v in pushes:
            d = Disturbance(push=v)
            lin = time_response(problem, BEST, K, disturbance=d)
            nl = time_response(problem, BEST, K, disturbance=d, model="nonlinear")
            errs.append(max(_rel(nl.theta, lin.theta), _rel(nl.zmp, lin.zmp)))
        ratios = [a / b for a, b in itertools.pairwise(errs)]
        ok &= all(a > b for a, b in itertools.pairwise(errs))
        ok &= all(3.5 < q < 4.5 for q in ratios)
        for i, (v, e) in enumerate(zip(pushes, errs, strict=True)):
            q = f"{ratios[i]:.3f}" if i < len(ratios) else ""
            lines.append(f"| {K:g} | {v:g} | {e:.3e} | {q} |")
        out.append({"K": K, "pushes": pushes, "errors": errs, "ratios": ratios})
    check = Check("nonlinear -> linear as the push shrinks", ok,
                  "gap shrinks monotonically, ratio per halving in (3.5, 4.5) (push^2)"
                  if ok else "gap does not shrink like push^2")
    return lines, check, {"cases": out}


def tolerance_section(problem) -> tuple[list[str], Check, dict]:
    robot = problem.robot
    t = np.linspace(0.0, 10.0, 2001)
    lines = []
    worst = 0.0
    for K in (problem.interval.K_min, problem.interval.K_max):
        d = Disturbance(push=0.1)
        lin = time_response(problem, BEST, K, disturbance=d)
        scale = np.array([np.abs(lin.theta).max(), 0.1, np.abs(lin.phi).max(),
                          np.abs(np.gradient(lin.phi, lin.t)).max()])
        a = simulate_nonlinear(robot, BEST, K, d.initial_state(), t, scale=scale)
        b = simulate_nonlinear(robot, BEST, K, d.initial_state(), t, scale=scale, rtol=1e-12,
                               atol_scale=1e-12)
        diff = max(_rel(a[i], b[i]) for i in range(4))
        worst = max(worst, diff)
        lines.append(f"  K = {K:g}: rtol 1e-10 vs 1e-12, largest state difference {diff:.2e} "
                     "of its peak")
    return lines, Check("nonlinear tolerances converged", worst <= 1e-8,
                        f"{worst:.2e} <= 1e-8"), {"worst": worst}


def _baseline_nonlinear(robot, gains, K, push, t):
    """A plain implementation: numpy right-hand side, RK45, tolerances tightened until the
    result matches the library's to 1e-8 (rtol 1e-11, atol 1e-13)."""
    from scipy.integrate import solve_ivp

    Mgl, J, J1 = robot.Mgl, robot.J, robot.J1

    def rhs(_t, x):
        u = -gains.k * (-K * x[2] + gains.f1 * x[0] + gains.f2 * x[1])
        return np.array([x[1], u, x[3], (Mgl * np.sin(x[0] + x[2]) - K * x[2] - J1 * u) / J])

    return solve_ivp(rhs, (0.0, t[-1]), [0.0, push, 0.0, 0.0], t_eval=t, rtol=1e-11,
                     atol=1e-13).y


def speed_section(problem, repeats: int) -> tuple[list[str], Check, dict]:
    robot = problem.robot
    t = np.linspace(0.0, 10.0, 2001)
    lines = ["| K | nonlinear 10 s push, median [s] | plain RK45 baseline [s] | speed-up | "
             "linear (python-control) [s] | agreement with baseline |",
             "|---|---|---|---|---|---|"]
    worst = 0.0
    rows = []
    for K in (problem.interval.K_min, problem.interval.K_max):
        d = Disturbance(push=0.1)
        time_response(problem, BEST, K, disturbance=d, model="nonlinear")   # warm imports
        tn, tb, tl = [], [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = time_response(problem, BEST, K, disturbance=d, model="nonlinear")
            tn.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            base = _baseline_nonlinear(robot, BEST, K, 0.1, t)
            tb.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            time_response(problem, BEST, K, disturbance=d)
            tl.append(time.perf_counter() - t0)
        mn, mb, ml = (statistics.median(x) for x in (tn, tb, tl))
        agree = _rel(r.theta, base[0])
        worst = max(worst, mn)
        rows.append({"K": K, "nonlinear": mn, "baseline": mb, "linear": ml, "agreement": agree})
        lines.append(f"| {K:g} | {mn:.4f} | {mb:.4f} | {mb / mn:.1f}x | {ml:.4f} | "
                     f"{agree:.1e} |")
    check = Check("nonlinear 10 s push simulation", worst <= SPEED_TARGET,
                  f"slowest median {worst * 1e3:.1f} ms (target <= {SPEED_TARGET * 1e3:.0f} ms)")
    return lines, check, {"rows": rows}


def _brute(robot, gains, Ks, foot, horizon, dt):
    T = np.stack([np.diag([1.0, 1.0, K, K]) for K in Ks])
    A = np.stack([closed_loop_matrix(robot, gains, K) for K in Ks])
    step = expm_stack(np.linalg.inv(T) @ A @ T * dt)
    Z = np.zeros((len(Ks), 4, 2))
    Z[:, 1, 0] = 1.0
    Z[:, 0, 1] = 1.0
    front = np.zeros((len(Ks), 2))
    back = np.zeros((len(Ks), 2))
    for _ in range(math.ceil(horizon / dt)):
        Z = step @ Z
        zmp = -Z[:, 2, :] * Ks[:, None] / (robot.M * robot.g)
        front = np.maximum(front, zmp)
        back = np.maximum(back, -zmp)
    with np.errstate(divide="ignore"):
        push = np.minimum(np.minimum(foot.toe / front[:, 0], foot.heel / back[:, 0]),
                          np.minimum(foot.toe / back[:, 0], foot.heel / front[:, 0]))
        tilt = np.minimum(np.minimum(foot.toe / front[:, 1], foot.heel / back[:, 1]),
                          np.minimum(foot.toe / back[:, 1], foot.heel / front[:, 1]))
    return push, tilt


def foot_section(problem) -> tuple[list[str], Check, dict]:
    robot, iv, foot = problem.robot, problem.interval, problem.foot
    foot_limits(problem, BEST, confirm_nonlinear=False)   # warm
    t0 = time.perf_counter()
    fl = foot_limits(problem, BEST)
    t_fl = time.perf_counter() - t0
    t0 = time.perf_counter()
    foot_limits(problem, BEST, confirm_nonlinear=False)
    t_lin = time.perf_counter() - t0
    Ks = np.geomspace(iv.K_min, iv.K_max, 2001)
    t0 = time.perf_counter()
    push, tilt = _brute(robot, BEST, Ks, foot, fl.horizon, 5e-4)
    t_brute = time.perf_counter() - t0
    bp, bt = float(push.min()), float(tilt.min())
    rp, rt = fl.max_push / bp - 1.0, fl.max_tilt / bt - 1.0
    lines = [
        f"  foot_limits: max push {fl.max_push:.7g} rad/s at K = {fl.max_push_K:.6g}, max tilt "
        f"{fl.max_tilt:.7g} rad at K = {fl.max_tilt_K:.6g}; {t_fl:.3f} s with the nonlinear "
        f"check, {t_lin:.3f} s without",
        f"  brute force (2001 K, samples every 0.5 ms): max push {bp:.7g} at K = "
        f"{Ks[np.argmin(push)]:.6g}, max tilt {bt:.7g} at K = {Ks[np.argmin(tilt)]:.6g}; "
        f"{t_brute:.3f} s",
        f"  relative difference (foot_limits / brute - 1): push {rp:.2e}, tilt {rt:.2e}",
    ]
    for e in fl.limits:
        use = e.nonlinear_usage(foot)
        lines.append(f"  {e.kind:4} {'+' if e.direction > 0 else '-'}: linear limit {e.limit:.7g} "
                     f"at K = {e.K:.6g} ({e.edge}); nonlinear ZMP there uses {use:.6f} of the "
                     f"sole; nonlinear limit {e.nonlinear_limit:.7g} "
                     f"({e.nonlinear_limit / e.limit - 1:+.2e})")
    ok = -1e-6 <= -rp <= 1e-4 and -1e-6 <= -rt <= 1e-4
    check = Check("foot limits vs brute force", ok,
                  f"within [-1e-4, +1e-6] of the 2001-K scan, linear part "
                  f"{t_brute / t_lin:.1f}x faster than it")
    return lines, check, {"max_push": fl.max_push, "max_push_K": fl.max_push_K,
                          "max_tilt": fl.max_tilt, "max_tilt_K": fl.max_tilt_K,
                          "brute_push": bp, "brute_tilt": bt, "time": t_fl,
                          "time_linear_only": t_lin, "time_brute": t_brute}


LAGS = {"actuator": 0.02, "sensor": 0.01}


def _c2d_states(loop, gains, K, T, d, x0, torque, periods):
    """``[x(t_k), u_{k-1}]`` by python-control's c2d (zoh over T - d and d) and
    forced_response of the closed loop with the held previous input as a state."""
    import control

    from synth.model.held import torque_column

    A, B = loop.open_loop_matrices(K)
    E = torque_column(loop, K)[:, None]
    C = loop.output_matrix(gains)
    n = loop.order

    def zoh(h):
        if h == 0.0:
            return np.eye(n), np.zeros((n, 2))
        sysd = control.c2d(control.ss(A, np.hstack([B, E]), C, 0.0), h, "zoh")
        return sysd.A, sysd.B

    Pa, Ga = zoh(T - d)
    Pb, Gb = zoh(d)
    G1 = Pa @ Gb
    Acl = np.zeros((n + 1, n + 1))
    Acl[:n, :n] = Pa @ Pb - gains.k * Ga[:, :1] @ C
    Acl[:n, n] = G1[:, 0]
    Acl[n, :n] = -gains.k * C[0]
    Bd = np.zeros((n + 1, 1))
    Bd[:n, 0] = Ga[:, 1] + G1[:, 1]
    sysd = control.ss(Acl, Bd, np.eye(n + 1), 0.0, T)
    return np.asarray(control.forced_response(sysd, T=np.arange(periods) * T,
                                              U=np.full(periods, torque),
                                              X0=np.append(x0, 0.0)).states)


def _piecewise(robot, gains, K, T, d, dist, ta, ts, t_out, *, rtol, method="DOP853",
               nonlinear=True):
    """Eq. 9-10 in theta, theta_dot, phi, phi_dot, u, tau_m, integrated stretch by stretch with
    the held command (numpy right-hand side)."""
    from scipy.integrate import solve_ivp

    Mgl, J, J1 = robot.Mgl, robot.J, robot.J1
    sin = np.sin if nonlinear else (lambda x: x)

    def rhs(t, x, ucmd):
        ua = x[4] if ta else ucmd
        return np.array([x[1], ua, x[3],
                         (Mgl * sin(x[0] + x[2]) - K * x[2] - J1 * ua + dist.torque) / J,
                         (ucmd - x[4]) / ta if ta else 0.0,
                         (-K * x[2] - x[5]) / ts if ts else 0.0])

    x = np.array([dist.tilt, dist.push, 0.0, 0.0, 0.0, 0.0])
    held = 0.0
    X = np.full((6, len(t_out)), np.nan)
    for k in range(int(t_out[-1] / T + 1e-9) + 1):
        tk = k * T
        pending = -gains.k * (gains.f1 * x[0] + gains.f2 * x[1] + (x[5] if ts else -K * x[2]))
        for a, b, u in ((tk, tk + d, held), (tk + d, tk + T, pending)):
            if b > a:
                sol = solve_ivp(rhs, (a, b), x, args=(u,), method=method, rtol=rtol,
                                atol=rtol * 1e-3, dense_output=True)
                sel = np.flatnonzero((t_out >= a - 1e-12) & (t_out < b - 1e-12))
                if sel.size:
                    X[:, sel] = sol.sol(t_out[sel])
                x = sol.y[:, -1]
        held = pending
    return X


def sampled_section(problem) -> tuple[list[str], Check, dict]:
    from synth.model.held import HeldLoop
    from synth.problem.implementation import Implementation

    robot = problem.robot
    T = 0.005
    lines = ["| lags | delay [ms] | vs c2d + forced_response at t_k | nonlinear vs piecewise "
             "DOP853 rtol 1e-12 (1 s) |", "|---|---|---|---|"]
    worst = 0.0
    rows = []
    for lags in ({}, {"actuator": 0.02}, LAGS):
        loop = Loop.compliant_sole(robot, **lags)
        for d in (0.0, 0.0025, 0.005):
            dist = Disturbance(push=0.1, tilt=0.01, torque=5.0)
            x0 = dist.initial_state(loop.order)
            run = HeldLoop.of(loop, S5, 3000.0, T, d).simulate(x0, 5.0, torque=dist.torque)
            periods = run.pre.shape[0]
            ref = _c2d_states(loop, S5, 3000.0, T, d, x0, dist.torque, periods)
            z, _ = run.at(np.arange(periods) * T)
            n = loop.order
            mine = np.vstack([z[:n], z[n]])
            keep = n if d == 0.0 else n + 1
            a = float(np.max(np.max(np.abs(mine - ref)[:keep], axis=1)
                             / np.max(np.abs(ref)[:keep], axis=1)))
            nl = loop_response(loop, S5, 1000.0, disturbance=Disturbance(push=0.2),
                               model="nonlinear", implementation=Implementation(T, d),
                               duration=1.0, samples=137)
            X = _piecewise(robot, S5, 1000.0, T, d, Disturbance(push=0.2),
                           lags.get("actuator"), lags.get("sensor"), nl.t, rtol=1e-12)
            b = max(_rel(nl.theta, X[0]), _rel(nl.phi, X[2]))
            worst = max(worst, a, b)
            name = "+".join(lags) or "none"
            rows.append({"lags": name, "delay": d, "c2d": a, "piecewise_dop853": b})
            lines.append(f"| {name} | {1e3 * d:g} | {a:.2e} | {b:.2e} |")
    check = Check("sampled loop vs python-control c2d and piecewise DOP853", worst <= 1e-9,
                  f"worst relative difference {worst:.2e} (target <= 1e-9)")
    return lines, check, {"rows": rows, "worst": worst}


def running_speed_section(problem, repeats: int) -> tuple[list[str], Check, dict]:
    from synth.problem.implementation import Implementation

    robot = problem.robot
    imp = Implementation(0.005, 0.005)
    t = np.linspace(0.0, 10.0, 2001)
    lines = ["| loop | K | nonlinear 10 s push, median [s] | baseline [s] | speed-up | "
             "agreement |", "|---|---|---|---|---|---|"]
    worst = 0.0
    rows = []
    cases = (("sampled 5 ms + 5 ms", {}, imp), ("actuator lag 20 ms", {"actuator": 0.02}, None),
             ("sampled + actuator + sensor", LAGS, imp))
    for name, lags, im in cases:
        loop = Loop.compliant_sole(robot, **lags)
        for K in (problem.interval.K_min, problem.interval.K_max):
            d = Disturbance(push=0.1)
            args = {"disturbance": d, "model": "nonlinear", "implementation": im,
                    "samples": 2001}
            loop_response(loop, S5, K, **args)   # warm
            tn = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                r = loop_response(loop, S5, K, **args)
                tn.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            if im is None:
                base = _baseline_lag(robot, S5, K, lags.get("actuator"), t)
            else:
                base = _piecewise(robot, S5, K, im.period, im.delay, d, lags.get("actuator"),
                                  lags.get("sensor"), t, rtol=1e-10, method="RK45")
            tb = time.perf_counter() - t0
            mn = statistics.median(tn)
            agree = _rel(r.theta, base[0])
            worst = max(worst, mn)
            rows.append({"loop": name, "K": K, "nonlinear": mn, "baseline": tb,
                         "agreement": agree})
            lines.append(f"| {name} | {K:g} | {mn:.4f} | {tb:.3f} | {tb / mn:.0f}x | "
                         f"{agree:.1e} |")
    sampled_foot = dataclasses.replace(problem, implementation=imp)
    foot_limits(sampled_foot, S5, confirm_nonlinear=False)   # warm
    t0 = time.perf_counter()
    fl = foot_limits(sampled_foot, S5)
    t_fl = time.perf_counter() - t0
    lines.append(f"  foot limits of the sampled loop (5 ms + 5 ms, gains of paper_sampled_5ms): "
                 f"max push {fl.max_push:.7g} rad/s at K = {fl.max_push_K:.6g}, max tilt "
                 f"{fl.max_tilt:.7g} rad; {t_fl:.2f} s with the nonlinear check")
    check = Check("nonlinear 10 s push simulation of the loop that runs", worst <= SPEED_TARGET,
                  f"slowest median {worst * 1e3:.1f} ms (target <= {SPEED_TARGET * 1e3:.0f} ms)")
    return lines, check, {"rows": rows, "sampled_foot": {"max_push": fl.max_push,
                                                         "max_tilt": fl.max_tilt,
                                                         "time": t_fl}}


def _baseline_lag(robot, gains, K, ta, t):
    """Plain DOP853 (numpy right-hand side, rtol 1e-11) of Eq. 9-10 with an actuator lag."""
    from scipy.integrate import solve_ivp

    Mgl, J, J1 = robot.Mgl, robot.J, robot.J1

    def rhs(_t, x):
        ucmd = -gains.k * (-K * x[2] + gains.f1 * x[0] + gains.f2 * x[1])
        return np.array([x[1], x[4], x[3], (Mgl * np.sin(x[0] + x[2]) - K * x[2] - J1 * x[4])
                         / J, (ucmd - x[4]) / ta])

    return solve_ivp(rhs, (0.0, t[-1]), [0.0, 0.1, 0.0, 0.0, 0.0], t_eval=t, method="DOP853",
                     rtol=1e-11, atol=1e-14).y


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--repeats", type=int, default=None, help="timing repeats (default 15)")
    parser.add_argument("--json", metavar="OUT", help="write the numbers as JSON")
    args = parser.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 15)
    problem = load_problem(ROOT / "problems" / "paper_foot.toml")
    checks = []
    record = {}
    for title, fn in (("1. linear simulation vs independent solutions", linear_section),
                      ("2. nonlinear -> linear as the push shrinks", nonlinear_section),
                      ("3. nonlinear tolerances", tolerance_section),
                      ("4. speed", lambda p: speed_section(p, repeats)),
                      ("5. foot limits", foot_section),
                      ("6. the loop that runs: sampled and lagged simulations", sampled_section),
                      ("7. speed of the loop that runs",
                       lambda p: running_speed_section(p, repeats))):
        lines, check, rec = fn(problem)
        print(f"\n## {title}\n")
        print("\n".join(lines))
        print(check.line())
        checks.append(check)
        record[title] = rec
    print("\n## verdicts\n")
    for c in checks:
        print(c.line())
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return 0 if all(c.ok for c in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
