"""Benchmark of batch studies: cases per second in-process, on the local pool and through Dask.

Runs the 1,000-robot Monte Carlo synthesis study (problems/studies/fleet_monte_carlo.toml)

1. in this process (``workers=0``) on its first ``--inline-cases`` cases: the cost of the
   work itself on one core;
2. on the local process pool (all cores, the default of ``synth study``) on exactly those
   cases: the runner's overhead is ``pool wall time x cores / in-process wall time`` (1.00 =
   none: everything above 1 is process start-up, solver builds in each worker, scheduling,
   pickling, Parquet writes and cores left idle at the end);
3. on the local pool, the whole study: the target is <= 25 s on a 2-core machine;
4. through a Dask ``LocalCluster`` started here (one single-threaded worker process per core,
   with the worker settings of docs/studies.md), the same study unchanged;

and the fixed-gains fleet check (``evaluate`` mode) inline and on the local pool. Every row of
every run is re-certified with the exact test (synth.studies.verify.recertify), and the rows of
the three executors are compared (ignoring wall time and worker name).

Usage::

    .venv/bin/python bench/bench_studies.py [--cases N] [--inline-cases N] [--no-dask]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 25.0


def _rows(out: Path) -> dict[int, tuple]:
    from synth.studies.results import read_results

    volatile = ("wall_time", "cpu_time", "worker")
    keep = [n for n in read_results(out).column_names if n not in volatile]
    out_rows = {}
    for r in read_results(out).select(keep).to_pylist():
        out_rows[r["case"]] = tuple("nan" if isinstance(v, float) and math.isnan(v) else v
                                    for v in r.values())
    return out_rows


def _cpu() -> float:
    """CPU seconds of this process and of its finished (reaped) child processes."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _run(label: str, spec, out: Path, **kw) -> dict:
    import numpy as np

    from synth.studies.results import read_results
    from synth.studies.runner import run_study
    from synth.studies.verify import recertify

    c0 = _cpu()
    t0 = time.perf_counter()
    run = run_study(spec, out, **kw)
    wall = time.perf_counter() - t0
    cpu_s = _cpu() - c0
    table = read_results(out)
    check = recertify(table)
    status = table.column("status").to_pylist()
    cpu = table.column("cpu_time").to_numpy(zero_copy_only=False)
    cpu_ms = 1000.0 * float(cpu[~np.isnan(cpu)].mean())
    case_s = table.column("wall_time").to_numpy(zero_copy_only=False)
    res = {"cpu_ms": cpu_ms, "cpu_s": cpu_s, "label": label,
           "case_s": float(case_s[~np.isnan(case_s)].sum()),
           "case_cpu_s": float(cpu[~np.isnan(cpu)].sum()),
           "executor": run.executor, "cases": run.n_run,
           "wall": wall, "rate": run.n_run / wall, "tasks": run.n_tasks, "chunk": run.chunk_size,
           "certified": status.count("certified"), "checked": check.checked,
           "recertify_failures": len(check.failures), "complete": run.complete}
    print(f"{label:<36}{run.executor:<26}{run.n_run:>6}{wall:>9.2f}{res['rate']:>10.1f}"
          f"{cpu_ms:>9.2f}{run.n_tasks:>7}{run.chunk_size:>7}{res['certified']:>7}"
          f"{check.checked:>6}/{len(check.failures)}", flush=True)
    for case, why in check.failures[:5]:
        print(f"    NOT BACKED: case {case}: {why}")
    return res


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    int
        0 if every row is backed by the exact test, executors agree and the target is met.
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=None, help="limit the fleet to N cases")
    ap.add_argument("--inline-cases", type=int, default=200,
                    help="cases for the in-process run (default 200)")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask run")
    args = ap.parse_args(argv)

    from synth.studies.runner import default_workers
    from synth.studies.spec import load_study

    fleet = load_study(ROOT / "problems" / "studies" / "fleet_monte_carlo.toml")
    fixed = load_study(ROOT / "problems" / "studies" / "fleet_fixed_gains.toml")
    if args.cases is not None:
        fleet = dataclasses.replace(fleet, cases=fleet.cases[:args.cases])
        fixed = dataclasses.replace(fixed, cases=fixed.cases[:args.cases])
    n_inline = min(args.inline_cases, fleet.n_cases)
    head = dataclasses.replace(fleet, cases=fleet.cases[:n_inline])
    cores = default_workers()
    print(f"synth study benchmark: {fleet.n_cases}-robot fleet, {cores} cores, "
          f"python {sys.version.split()[0]}")
    print(f"{'run':<36}{'executor':<26}{'cases':>6}{'wall s':>9}{'cases/s':>10}"
          f"{'cpu ms':>9}{'tasks':>7}{'chunk':>7}{'cert':>7}{'exact/bad':>10}")
    ok = True
    with tempfile.TemporaryDirectory(prefix="bench_studies_") as tmp:
        d = Path(tmp)
        results = [
            _run("synthesize, in-process", head, d / "inline", workers=0),
            _run("synthesize, local pool, same cases", head, d / "local_head"),
            _run("synthesize, local pool (default)", fleet, d / "local"),
        ]
        local = results[-1]
        if not args.no_dask:
            import dask
            from distributed import LocalCluster

            t0 = time.perf_counter()
            # Worker settings recommended in docs/studies.md. Dask's nanny sets
            # MALLOC_TRIM_THRESHOLD_=65536 in its workers; setting it at all (to any value)
            # also turns off glibc's dynamic mmap threshold, and synthesis then costs ~45 %
            # more CPU. None leaves it unset. The profiler samples threads every 10 ms.
            cfg = {"distributed.worker.profile.enabled": False,
                   "distributed.nanny.pre-spawn-environ": {
                       "MALLOC_TRIM_THRESHOLD_": None, "OMP_NUM_THREADS": 1,
                       "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}}
            with dask.config.set(cfg), \
                    LocalCluster(n_workers=cores, threads_per_worker=1, processes=True,
                                 dashboard_address=None) as cluster:
                start = time.perf_counter() - t0
                results.append(_run("synthesize, Dask LocalCluster", fleet, d / "dask",
                                    scheduler=cluster.scheduler_address))
            print(f"    (cluster start-up {start:.1f} s, not counted above)")
        results.append(_run("evaluate, in-process", fixed, d / "eval_inline", workers=0))
        results.append(_run("evaluate, local pool (default)", fixed, d / "eval_local"))

        a, b = _rows(d / "local"), _rows(d / "inline")
        same_inline = all(a[c] == b[c] for c in b) and _rows(d / "local_head") == b
        same_dask = args.no_dask or _rows(d / "dask") == a
        same_eval = _rows(d / "eval_inline") == _rows(d / "eval_local")
    print()
    inline_rate = results[0]["rate"]
    print(f"in-process synthesis: {inline_rate:.1f} cases/s on one core "
          f"({1000.0 / inline_rate:.0f} ms per case; 'cpu ms' is the mean CPU time per case "
          "in the worker thread, which load from other processes inflates less than wall time)")
    print(f"local pool: {local['rate']:.1f} cases/s = {local['rate'] / inline_rate:.2f}x "
          f"in-process on {cores} cores")
    same = results[1]
    workers = int(same["executor"].split(":")[1])
    print(f"runner overhead on the same {same['cases']} cases: pool {same['wall']:.2f} s x "
          f"{workers} workers / in-process {results[0]['wall']:.2f} s = "
          f"{same['wall'] * workers / results[0]['wall']:.3f} in wall time (1 = none; other "
          f"load on the machine inflates it); CPU of the pool (parent and workers) "
          f"{same['cpu_s']:.2f} s / in-process {results[0]['cpu_s']:.2f} s = "
          f"{same['cpu_s'] / results[0]['cpu_s']:.3f}")
    for r in (same, local):
        outside = r["cpu_s"] - r["case_cpu_s"]
        print(f"CPU outside the cases ({r['label']}): {outside:.2f} s = "
              f"{100.0 * outside / r['case_cpu_s']:.1f} % of the {r['case_cpu_s']:.1f} s "
              "inside them (process start-up, imports, pickling, Parquet writes)")
    busy = local["case_s"] / (local["wall"] * workers)
    print(f"whole study on the pool: the workers spent {100.0 * busy:.1f} % of "
          f"{workers} x {local['wall']:.1f} s inside cases (the rest is start-up, solver "
          "builds, scheduling and the idle tail)")
    if not args.no_dask:
        dask = results[3]
        print(f"Dask:       {dask['rate']:.1f} cases/s = {dask['rate'] / local['rate']:.2f}x the "
              "local pool")
    print(f"rows identical: local vs in-process {same_inline}, local vs Dask {same_dask}, "
          f"evaluate inline vs pool {same_eval}")
    backed = all(r["recertify_failures"] == 0 for r in results)
    print(f"every row's certified rate backed by the exact test: {backed} "
          f"({sum(r['checked'] for r in results)} rows re-certified)")
    met = local["wall"] <= TARGET_S
    print(f"{fleet.n_cases}-robot synthesis study on the local pool: {local['wall']:.1f} s "
          f"(target <= {TARGET_S:.0f} s): {'met' if met else 'MISSED'}")
    ok = backed and same_inline and same_dask and same_eval and met
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
