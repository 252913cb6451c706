"""``rtemu run [SCENARIO]``: emulate a scenario cycle by cycle; verdict first, then the tables."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rtemu.cli._common import nonnegative_int, positive_float


def add_subparser(subparsers) -> None:
    """Register ``rtemu run``."""
    parser = subparsers.add_parser(
        "run",
        help="run a scenario in emulated time (default: paper-1ms)",
        description=(
            "Run a scenario cycle by cycle in emulated time: the plant, the host and the DSP "
            "boards on the emulated bus. Prints the verdict first, then per-node, bus and "
            "per-joint tables, and writes the run directory (summary.json, misses.jsonl, "
            "jobs.csv, frames.log, trace.json). Command-line values override the file's."
        ),
    )
    parser.add_argument("scenario", nargs="?", default="paper-1ms",
                        help="shipped scenario name or path to a .toml file (default paper-1ms)")
    parser.add_argument("--duration", type=positive_float, metavar="S",
                        help="emulated seconds, at most 3600 (overrides the scenario)")
    parser.add_argument("--seed", type=nonnegative_int, metavar="N",
                        help="seed (overrides the scenario)")
    parser.add_argument("--out", metavar="DIR",
                        help="run directory (default runs/<scenario>-<seed>)")
    parser.add_argument("--live", type=positive_float, metavar="FACTOR", default=None,
                        help="pace against the wall clock (1 = real time, 2 = half speed)")
    from rtemu.cli._live import add_bus_args

    add_bus_args(parser, external=True)  # --bus, --external, --strict (live runs)
    for name, what in (("trace", "trace.json (Perfetto)"), ("frames", "the frame log"),
                       ("jobs", "jobs.csv")):
        parser.add_argument(
            f"--{name}", choices=("all", "misses", "none"), default=None,
            help=f"what {what} keeps: every record (all, the default), the cycles around "
                 "each deadline miss (misses: 10 on each side), or nothing (none: not "
                 f"written); overrides the scenario's [outputs] {name}; the run checks "
                 "first that the outputs fit the free disk")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    parser.add_argument("--json", action="store_true", help="print summary.json instead of tables")
    parser.set_defaults(func=_do_run, command="run")


class _Progress:
    """A one-line progress display on stderr for runs longer than a second of wall time."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.shown = False

    def __call__(self, cycle: int, total: int) -> None:
        if not self.enabled:
            return
        wall = time.perf_counter() - self.t0
        if wall < 1.0 and not self.shown:
            return
        self.shown = True
        rate = cycle / wall if wall > 0 else 0.0
        eta = (total - cycle) / rate if rate > 0 else 0.0
        sys.stderr.write(f"\r  cycle {cycle}/{total} ({100 * cycle / total:.0f} %), "
                         f"{wall:.0f} s, about {eta:.0f} s left ")
        sys.stderr.flush()

    def done(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


def _static_line(scenario, summary: dict) -> str:
    """One line comparing the run with the static budget (``rtemu budget``)."""
    from rtemu.engine.budget import static_budget

    b = static_budget(scenario)
    bounds = [c.chain_bound_ns for c in b.chains]
    bound = "unbounded" if None in bounds else f"{max(bounds) / 1000:.1f} us"
    seen = summary.get("worst_chain_ns")
    seen_text = "none" if seen is None else f"{seen / 1000:.1f} us"
    return (f"  static budget ({'meets' if b.verdict == 'meets' else 'misses'}): worst "
            f"sampling-to-voltage bound {bound}, observed {seen_text} (see `rtemu budget`)")


def _stop_cleanly_on_signals() -> None:
    """Make SIGINT and SIGTERM stop a run the way Ctrl-C does: logs flushed, summary incomplete.

    A shell starts background jobs with SIGINT ignored, and Python then keeps ignoring it;
    SIGTERM (``kill``, a CI time-out) would end the process without flushing anything.
    """
    import signal

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, interrupt)


def _do_run(args: argparse.Namespace) -> int:
    import json

    from rtemu.cli._live import open_live, split_nodes, warm_up
    from rtemu.engine.run import Emulation
    from rtemu.errors import RunInterrupted
    from rtemu.report.tables import summary_text
    from rtemu.scenario import load_scenario, with_overrides

    scenario = with_overrides(load_scenario(args.scenario), duration_s=args.duration,
                              seed=args.seed)
    out = Path(args.out) if args.out else Path("runs") / f"{scenario.name}-{scenario.seed}"
    external = split_nodes(args.external)
    live = {}
    if args.live is None:
        for flag, value in (("--external", external), ("--bus", args.bus),
                            ("--strict", args.strict)):
            if value:
                print(f"rtemu run: error: {flag}: expected together with --live FACTOR (a run "
                      f"over a real bus is paced by the wall clock), found no --live",
                      file=sys.stderr)
                return 2
    from rtemu.report.outputs import Outputs, check_disk

    given = {"trace": args.trace, "frames": args.frames, "jobs": args.jobs}
    outputs = Outputs(**{k: given[k] or v for k, v in scenario.outputs})
    check_disk(out, outputs, scenario.n_cycles, len(scenario.plant.active_joints),
               scenario.duration_s)
    if args.live is not None:
        live = open_live(scenario, factor=args.live, bus=args.bus, external=external,
                         strict=args.strict, want_bus=args.bus is not None)
    progress = _Progress(not args.quiet)
    _stop_cleanly_on_signals()
    try:
        if live:
            warm_up(scenario)
        emu = Emulation(scenario, out=out, progress=progress,
                        progress_every=max(1, 100_000_000 // scenario.period_ns),
                        outputs=outputs, **live)
    except BaseException:
        bus = live.get("real_bus")
        if bus is not None and not getattr(bus, "_is_shutdown", False):
            bus.shutdown()
        raise
    try:
        summary = emu.run()
    except RunInterrupted as exc:
        progress.done()
        print(f"rtemu run: {exc}; summary marked incomplete", file=sys.stderr)
        return 130
    progress.done()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        text = summary_text(summary)
        first, _, rest = text.partition("\n")
        print(first)
        print(_static_line(scenario, summary))
        print(rest)
        if summary.get("live"):
            from rtemu.cli._live import live_text

            print("\n" + live_text(summary))
        speed = summary["emulated_s"] / summary["wall_s"] if summary["wall_s"] else 0.0
        print(f"\nrun directory: {out}  ({summary['emulated_s']:g} s emulated in "
              f"{summary['wall_s']:.1f} s wall, {speed:.2f}x real time)")
    return 0 if summary["verdict"] == "meets" else 1
