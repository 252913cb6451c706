"""Static analysis benchmark: time of `analyse(scenario)` (the bounds behind `rtemu budget` and
`rtemu bus rta`) on every shipped scenario, and its tightness: the worst chain bound over the
worst chain a full run observes.

Run: ``python bench/bench_analysis.py [--repeat R] [--no-run]``. The time is the median of R
calls after one warm-up call (imports, codec compilation and the processor profiles are paid
once per process: the CLI's own start-up is in BENCHMARKS.md's start-up section).
"""

from __future__ import annotations

import argparse
import statistics
import time

from rtemu.engine.analysis import analyse
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, scenario_names


def main() -> None:
    """Print one row per shipped scenario."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-run", action="store_true", help="time only, no emulation")
    args = parser.parse_args()
    print(f"{'scenario':14} {'joints/boards':>13} {'analysis ms':>11} {'spans':>5} "
          f"{'bound us':>9} {'observed us':>11} {'bound/obs':>9}")
    for name in scenario_names():
        s = load_scenario(name)
        analyse(s)
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            a = analyse(s)
            times.append(time.perf_counter() - t0)
        bound = a.chain_bound_ns
        seen = None
        if not args.no_run:
            summary = Emulation(s).run()
            seen = max((v["worst_chain_ns"] or 0) for v in summary["joints"].values())
        ratio = "-" if bound is None or not seen else f"{bound / seen:.3f}"
        print(f"{name:14} {len(s.plant.active_joints):>6}/{len(s.boards):<6} "
              f"{1000 * statistics.median(times):>11.1f} {len(a.spans):>5} "
              f"{'unbounded' if bound is None else f'{bound / 1000:.1f}':>9} "
              f"{'-' if seen is None else f'{seen / 1000:.1f}':>11} {ratio:>9}")


if __name__ == "__main__":
    main()
