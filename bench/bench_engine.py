"""Emulation speed: emulated seconds per wall second for paper-1ms and paper-6joint.

Run as ``python bench/bench_engine.py [--duration S]``. A short warm-up run first loads every
compiled kernel from the Numba cache, so the figures are warm-cache speeds. In the same run,
as peers: the same scenario without a run directory (no logs, no trace), and the plant
simulation alone driven with the same number of voltage changes per cycle, which bounds what
the rest of the engine could ever reach on this machine. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time


def _emulate(name: str, duration: float, out: str | None) -> tuple[float, dict]:
    from rtemu.engine.run import Emulation
    from rtemu.scenario import load_scenario, with_overrides

    s = with_overrides(load_scenario(name), duration_s=duration)
    emu = Emulation(s, out=out)
    t0, c0 = time.perf_counter(), time.process_time()
    summary = emu.run()
    return time.perf_counter() - t0, time.process_time() - c0, summary


def _plant_alone(name: str, duration: float) -> float:
    from rtemu.engine import system
    from rtemu.plant import PlantSim
    from rtemu.scenario import load_scenario, with_overrides

    s = with_overrides(load_scenario(name), duration_s=duration)
    ref = system.reference(s)
    sim = PlantSim(system.make_robot(s), ref[0], substep_ns=s.plant.substep_ns,
                   active_joints=s.plant.active_joints)
    period = s.period_ns
    c0 = time.process_time()
    for k in range(1, s.n_cycles + 1):
        sim.advance(k * period)
        sim.encoders()
        for i, j in enumerate(s.plant.active_joints):
            sim.set_voltage(j, 0.1, k * period + 170_000 + 2_000 * i)
    return time.process_time() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="emulated seconds per run")
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure (best is kept)")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("paper-1ms", "paper-6joint"):
            _emulate(name, 0.05, None)  # warm-up: load the cached kernels
            # best of ``--repeat`` runs: other processes on a shared machine only slow a run
            runs = [_emulate(name, args.duration, os.path.join(tmp, name))
                    for _ in range(args.repeat)]
            wall = min(r[0] for r in runs)
            cpu = min(r[1] for r in runs)
            summary = runs[0][2]
            cpu_bare = min(_emulate(name, args.duration, None)[1] for _ in range(args.repeat))
            plant = min(_plant_alone(name, args.duration) for _ in range(args.repeat))
            d = args.duration
            rows.append((name, summary["verdict"], d / wall, d / cpu, d / cpu_bare, d / plant,
                         1e6 * cpu / summary["cycles"]))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"Emulation speed, {args.duration:g} s emulated per run, best of {args.repeat}, warm "
          f"Numba cache, load average {load:.1f} on {os.cpu_count()} cores "
          f"(`python bench/bench_engine.py --duration {args.duration:g} --repeat "
          f"{args.repeat}`)\n")
    print("Speeds are emulated seconds per second; 'CPU' uses the process's CPU time, which a "
          "shared machine disturbs less than the wall clock.\n")
    print("| scenario | verdict | wall (full run directory) | CPU (full run directory) | "
          "CPU, no run directory | CPU, plant simulation alone | CPU us per cycle |")
    print("|---|---|---|---|---|---|---|")
    for name, verdict, wall, full, bare, plant, per_cycle in rows:
        print(f"| {name} | {verdict} | {wall:.2f}x | {full:.2f}x | {bare:.2f}x | "
              f"{plant:.2f}x | {per_cycle:.0f} |")


if __name__ == "__main__":
    main()
