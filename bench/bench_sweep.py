"""Sweep throughput: points per minute on 1 and 2 local processes and on a local Dask cluster,
Dask's per-point overhead against the pool, and --static for the whole shipped grid.

Run as ``python bench/bench_sweep.py [--points N] [--duration S] [--jobs J]``. The points are
an even sample of the distinct scenarios of ``sweeps/design-space.toml`` (at the file's
duration unless ``--duration``). Each runner is timed on its own from the first submit:
``end-to-end`` includes starting and warming the workers; ``steady`` counts the points that
finish after every worker has delivered one, over the time since then, so start-up is left
out. The per-point overhead is what the runner adds to the work measured inside the worker
(``wall_s``): ``workers * steady seconds per point - mean wall_s``. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import tempfile
import time


def _sample(n: int, duration: float | None):
    from rtemu.sweep import PointTask, load_sweep

    sweep = load_sweep("design-space", duration_s=duration)
    unique = list({p.key: p for p in sweep.points}.values())
    step = max(1, len(unique) // n)
    chosen = unique[::step][:n]
    tasks = [PointTask(p.key, p.raw, str(sweep.base)) for p in chosen]
    return sweep, tasks


def noop_point(task) -> dict:
    """A point that does no work: what is left of its time is the runner's dispatch."""
    return {"verdict": "meets", "wall_s": 0.0}


def _dispatch(run, tasks, jobs: int) -> float:
    """Seconds of runner time per point, from no-op points after the workers are up."""
    t0 = None
    n = 0
    for _ in run(tasks):
        n += 1
        if n == jobs:
            t0 = time.perf_counter()
    return (time.perf_counter() - t0) * jobs / (n - jobs)


def _time(stream, jobs: int) -> dict:
    t0 = time.perf_counter()
    stamps, walls, cpus, verdicts = [], [], [], []
    for _, row in stream:
        stamps.append(time.perf_counter() - t0)
        walls.append(row.get("wall_s") or 0.0)
        cpus.append(row.get("cpu_s") or 0.0)
        verdicts.append(row.get("verdict"))
    total = stamps[-1]
    first_all = stamps[min(jobs, len(stamps)) - 1]
    steady_n = len(stamps) - min(jobs, len(stamps))
    steady_s = total - first_all
    per_point = steady_s / steady_n if steady_n else float("nan")
    return {"n": len(stamps), "total_s": total, "e2e_ppm": 60 * len(stamps) / total,
            # until the first row, less that row's own work: spawn, imports, warm-up
            "startup_s": stamps[0] - walls[0],
            "steady_ppm": 60 / per_point if steady_n else float("nan"),
            "mean_wall_s": statistics.fmean(walls), "mean_cpu_s": statistics.fmean(cpus),
            "overhead_s": jobs * per_point - statistics.fmean(walls),
            "errors": sum(v not in ("meets", "misses") for v in verdicts)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=24)
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--skip-static", action="store_true")
    args = parser.parse_args()

    from rtemu.sweep import run_sweep
    from rtemu.sweep.driver import _warm_set
    from rtemu.sweep.runners import DaskTarget, run_dask, run_pool

    load = os.getloadavg()
    t0 = time.perf_counter()
    sweep, tasks = _sample(args.points, args.duration)
    load_s = time.perf_counter() - t0
    warm = _warm_set(tasks)
    results = {}
    results["pool, --jobs 1"] = _time(run_pool(tasks, jobs=1, warm_tasks=warm), 1)
    results[f"pool, --jobs {args.jobs}"] = _time(run_pool(tasks, jobs=args.jobs,
                                                          warm_tasks=warm), args.jobs)
    t0 = time.perf_counter()
    target = DaskTarget("local", args.jobs)
    cluster_s = time.perf_counter() - t0
    try:
        results[f"--dask local ({args.jobs} workers)"] = _time(
            run_dask(tasks, target=target, warm_tasks=warm), args.jobs)
        # dispatch alone: 400 no-op points (distinct keys) on the same two runners
        noop = [dataclasses.replace(tasks[i % len(tasks)], key=f"noop{i}") for i in range(400)]
        dask_dispatch = _dispatch(lambda t: run_dask(t, target=target, warm_tasks=[],
                                                     point_fn=noop_point), noop, args.jobs)
    finally:
        target.close()
    pool_dispatch = _dispatch(lambda t: run_pool(t, jobs=args.jobs, warm_tasks=[],
                                                 point_fn=noop_point), noop, args.jobs)
    one = results["pool, --jobs 1"]
    print(f"load average at start {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on "
          f"{os.cpu_count()} cores; {len(tasks)} points of design-space, "
          f"{sweep.points[0].scenario.duration_s:g} s emulated each; validating the whole "
          f"sweep ({len(sweep.points)} points): {load_s:.1f} s\n")
    print("| runner | points | end-to-end s | start-up s | points/min end-to-end | "
          "points/min steady | x jobs 1 (steady) | mean wall_s per point | "
          "mean cpu_s per point | overhead per point s | errors |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, r in results.items():
        print(f"| {name} | {r['n']} | {r['total_s']:.1f} | {r['startup_s']:.1f} | "
              f"{r['e2e_ppm']:.1f} | "
              f"{r['steady_ppm']:.1f} | {r['steady_ppm'] / one['steady_ppm']:.2f} | "
              f"{r['mean_wall_s']:.3f} | {r['mean_cpu_s']:.3f} | {r['overhead_s']:.3f} | "
              f"{r['errors']} |")
    print(f"\nstarting the LocalCluster (before the dask row's clock): {cluster_s:.1f} s")
    print(f"dispatch per point (400 no-op points, {args.jobs} workers, worker-seconds per "
          f"point): pool {1000 * pool_dispatch:.2f} ms, dask {1000 * dask_dispatch:.2f} ms")
    cpu = one["mean_cpu_s"]
    for name, d in (("pool", pool_dispatch), ("dask", dask_dispatch)):
        print(f"on {args.jobs} idle cores ({name}): at most {args.jobs} x {cpu:.3f} / "
              f"({cpu:.3f} + {d:.4f}) = {args.jobs * cpu / (cpu + d):.2f}x --jobs 1 "
              f"(derived from the CPU per point and the dispatch cost, not measured)")
    if not args.skip_static:
        from rtemu.sweep import load_sweep

        t0 = time.perf_counter()
        full = load_sweep("design-space")
        t1 = time.perf_counter()
        with tempfile.TemporaryDirectory() as d:
            res = run_sweep(full, d, mode="static", jobs=args.jobs, draw=True, stderr=None)
        t2 = time.perf_counter()
        print(f"\n--static, whole grid: {len(full.points)} points "
              f"({res.ran} distinct scenarios) in {t2 - t0:.1f} s with --jobs {args.jobs} "
              f"(validation {t1 - t0:.1f} s, budgets, tables and map {t2 - t1:.1f} s)")


if __name__ == "__main__":
    main()
