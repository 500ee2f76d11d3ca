"""Speed of the loop object's certificates: the any-order exact K-interval certificate against
the quartic fast path, in the same run.

Targets (issue "The loop as one object"): the generic certificate of an order-5 or order-6 loop
costs <= 5 ms (median); the paper case's synthesis stays <= 25 ms (median). The quartic fast
path is the baseline: the ratio says what the generality costs. Both paths must certify the same
rate on the paper's quartic (to 1e-11 relative).

    .venv/bin/python bench/bench_loop.py [--repeat N] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from synth import Problem, synthesize
from synth.analysis.certificate import certify_interval
from synth.model.loop import Loop
from synth.model.parameters import Gains, Robot, StiffnessInterval

GAINS = Gains(1458.4923667137575, 619.5665561646837, 0.02037171178816546)
IV = StiffnessInterval(1000.0, 10000.0)


def _median_ms(fn, repeat: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--json", metavar="OUT")
    args = ap.parse_args()
    robot = Robot.paper()
    cases = {
        "quartic fast path (baseline)": (Loop.paper(), "auto"),
        "quartic, generic path": (Loop.paper(), "generic"),
        "order 5, actuator lag 20 ms": (Loop.compliant_sole(robot, actuator=0.02), "auto"),
        "order 5, sensor low-pass 10 ms": (Loop.compliant_sole(robot, sensor=0.01), "auto"),
        "order 6, both lags": (Loop.compliant_sole(robot, actuator=0.01, sensor=0.005), "auto"),
    }
    out = {}
    base = None
    print(f"{'case':34s} {'rate (1/s)':>20s} {'median (ms)':>12s} {'x baseline':>10s}")
    for name, (loop, path) in cases.items():
        cert = certify_interval(loop, GAINS, IV, path=path)
        ms = _median_ms(lambda loop=loop, path=path: certify_interval(loop, GAINS, IV, path=path),
                        args.repeat)
        base = ms if base is None else base
        out[name] = {"order": loop.order, "rate": cert.decay_rate, "method": cert.method,
                     "median_ms": ms, "ratio": ms / base}
        print(f"{name:34s} {cert.decay_rate:20.15f} {ms:12.2f} {ms / base:10.2f}")
    quartic = out["quartic fast path (baseline)"]["rate"]
    generic = out["quartic, generic path"]["rate"]
    same = abs(quartic - generic) <= 1e-11 * abs(quartic)
    worst = max(v["median_ms"] for v in out.values() if v["order"] > 4)
    synth_ms = _median_ms(lambda: synthesize(Problem.paper()), max(5, args.repeat // 4))
    verdicts = {
        "generic path = quartic fast path (1e-11 rel.)": same,
        f"order 5/6 certificate <= 5 ms (worst {worst:.2f} ms)": worst <= 5.0,
        f"paper synthesis <= 25 ms (median {synth_ms:.1f} ms)": synth_ms <= 25.0,
    }
    for text, ok in verdicts.items():
        print(f"{'PASS' if ok else 'FAIL'}  {text}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"cases": out, "synthesis_ms": synth_ms,
                       "verdicts": {k: bool(v) for k, v in verdicts.items()}}, fh, indent=2)
    return 0 if all(verdicts.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
