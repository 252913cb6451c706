"""Emulation speed: emulated seconds per wall second for paper-1ms and paper-6joint.

Run as ``python bench/bench_engine.py [--duration S]``. A short warm-up run first loads every
compiled kernel from the Numba cache, so the figures are warm-cache speeds. In the same run,
as peers: the same scenario without a run directory (no logs, no trace), and the plant
simulation alone driven with the same number of voltage changes per cycle, which bounds what
the rest of the engine could ever reach on this machine. Prints a Markdown table.

``--baseline DIR`` compares with another checkout of rtemu (a git worktree of an older commit):
both run paper-1ms in fresh subprocesses, alternating, and the table gives the ratio of their
CPU times per cycle, which a shared machine's swings disturb far less than either figure.
``--opcodes`` counts the Python bytecode instructions executed per cycle (``sys.settrace``
opcode events): a deterministic measure of the interpreted work, free of the machine's noise.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time


def _emulate(name: str, duration: float, out: str | None) -> tuple[float, float, dict]:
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
        sim.encoder_counts()  # what the plant node reads each cycle
        for i, j in enumerate(s.plant.active_joints):
            sim.set_voltage(j, 0.1, k * period + 170_000 + 2_000 * i)
    return time.process_time() - c0


_CHILD = """
import sys, tempfile, time
sys.path.insert(0, {root!r})
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, with_overrides
Emulation(with_overrides(load_scenario("paper-1ms"), duration_s=0.1), out=tempfile.mkdtemp()).run()
s = with_overrides(load_scenario("paper-1ms"), duration_s={duration})
best = {{}}
for _ in range({repeat}):
    for out in (None, tempfile.mkdtemp()):
        emu = Emulation(s, out=out)
        c0 = time.process_time(); emu.run(); c = time.process_time() - c0
        key = "full" if out else "bare"
        best[key] = min(best.get(key, 1e9), c * 1e6 / s.n_cycles)
print(best["bare"], best["full"])
"""


def _child_us(root: str, duration: float, repeat: int) -> tuple[float, float]:
    # CPU us per cycle (no run directory, full run directory) of the checkout at ``root``
    import subprocess
    import sys

    code = _CHILD.format(root=root, duration=duration, repeat=repeat)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": root})
    bare, full = out.stdout.split()[-2:]
    return float(bare), float(full)


def compare(baseline: str, duration: float, repeat: int, rounds: int) -> None:
    """Alternate subprocess runs of this checkout and ``baseline``; print the ratios."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    rows = []
    for _ in range(rounds):
        new = _child_us(here, duration, repeat)
        old = _child_us(os.path.abspath(baseline), duration, repeat)
        rows.append((old, new))
    print(f"paper-1ms, this checkout against `{baseline}`, CPU us per cycle, best of {repeat} "
          f"runs of {duration:g} s per round, rounds alternated "
          f"(`python bench/bench_engine.py --baseline {baseline}`)\n")
    print("| round | baseline, no run dir | this, no run dir | ratio | baseline, full | "
          "this, full | ratio |")
    print("|---|---|---|---|---|---|---|")
    for i, ((ob, of), (nb, nf)) in enumerate(rows, 1):
        print(f"| {i} | {ob:.0f} | {nb:.0f} | {ob / nb:.2f}x | {of:.0f} | {nf:.0f} | "
              f"{of / nf:.2f}x |")


def opcodes(duration: float) -> None:
    """Print Python bytecode instructions and calls per cycle of paper-1ms (deterministic)."""
    import sys

    from rtemu.engine.run import Emulation
    from rtemu.scenario import load_scenario, with_overrides

    with tempfile.TemporaryDirectory() as tmp:
        warm = with_overrides(load_scenario("paper-1ms"), duration_s=0.15)
        Emulation(warm, out=os.path.join(tmp, "warm")).run()  # load every kernel first
        s = with_overrides(load_scenario("paper-1ms"), duration_s=duration)
        print("| paper-1ms | opcodes per cycle | Python calls per cycle |\n|---|---|---|")
        for label, out in (("no run directory", None), ("full run directory",
                                                        os.path.join(tmp, "run"))):
            emu = Emulation(s, out=out)
            count = [0, 0]

            def tracer(frame, event, arg, count=count):
                if event == "call":
                    count[1] += 1
                    frame.f_trace_opcodes = True
                    frame.f_trace_lines = False
                elif event == "opcode":
                    count[0] += 1
                return tracer

            sys.settrace(tracer)
            try:
                emu.run()
            finally:
                sys.settrace(None)
            n = s.n_cycles
            print(f"| {label} | {count[0] / n:.0f} | {count[1] / n:.0f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="emulated seconds per run")
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure (best is kept)")
    parser.add_argument("--baseline", help="another rtemu checkout to compare paper-1ms with")
    parser.add_argument("--rounds", type=int, default=3, help="alternations with --baseline")
    parser.add_argument("--opcodes", action="store_true",
                        help="count bytecode instructions per cycle instead of timing")
    args = parser.parse_args()
    if args.baseline:
        compare(args.baseline, args.duration, args.repeat, args.rounds)
        return
    if args.opcodes:
        opcodes(min(args.duration, 0.3))
        return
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
