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
            "jobs.csv, frames.log, trace.json). Command-line values override the file's. "
            "Exit status: 0 the run finished and meets its deadline; 1 it misses (or bad "
            "input); 2 usage error; 3 the run failed (no verdict); 130 interrupted (the "
            "verdict covers only the cycles that ran)."
        ),
    )
    parser.add_argument("scenario", nargs="?", default="paper-1ms",
                        help="shipped scenario name or path to a .toml file (default paper-1ms)")
    parser.add_argument("--duration", type=positive_float, metavar="S",
                        help="emulated seconds, at most 3600 (overrides the scenario)")
    parser.add_argument("--seed", type=nonnegative_int, metavar="N",
                        help="seed (overrides the scenario)")
    parser.add_argument("--out", metavar="DIR", type=Path,
                        help="run directory (default runs/<scenario>-<seed>, the name made a "
                             "safe file name); a previous run there is replaced")
    parser.add_argument("--force", action="store_true",
                        help="write into --out even if it holds files rtemu did not write "
                             "(only rtemu's own files are removed)")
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


def _static_line(budget, summary: dict) -> str:
    """One line comparing the run with the static budget (``rtemu budget``), computed before
    the run (:func:`rtemu.engine.budget.static_budget`)."""
    bounds = [c.chain_bound_ns for c in budget.chains]
    bound = ("none" if not bounds else "unbounded" if None in bounds
             else f"{max(bounds) / 1000:.1f} us")
    seen = summary.get("worst_chain_ns")
    seen_text = "none" if seen is None else f"{seen / 1000:.1f} us"
    return (f"  static budget ({'meets' if budget.verdict == 'meets' else 'misses'}): worst "
            f"sampling-to-voltage bound {bound}, observed {seen_text} (see `rtemu budget`)")


def _report_text(budget, summary: dict, out: Path) -> str:
    """Everything printed after a run, built whole before the first line is printed (so
    nothing can fail after the verdict is out)."""
    from rtemu.report.tables import summary_text

    text = summary_text(summary)
    first, _, rest = text.partition("\n")
    speed = summary["emulated_s"] / summary["wall_s"] if summary["wall_s"] else 0.0
    lines = [first, _static_line(budget, summary), rest]
    if summary.get("live"):
        from rtemu.cli._live import live_text

        lines.append("\n" + live_text(summary))
    lines.append(f"\nrun directory: {out}  ({summary['emulated_s']:g} s emulated in "
                 f"{summary['wall_s']:.1f} s wall, {speed:.2f}x real time)")
    return "\n".join(lines)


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


def _default_out(scenario) -> Path:
    """``runs/<name>-<seed>``, the name made a safe file name (never a path)."""
    from rtemu.report.records import safe_file_name

    return Path("runs") / f"{safe_file_name(scenario.name)}-{scenario.seed}"


def _do_run(args: argparse.Namespace) -> int:
    import json

    from rtemu._scenario_reader import pre_run_checks
    from rtemu.cli._live import open_live, split_nodes, warm_up
    from rtemu.engine.budget import static_budget
    from rtemu.engine.rt import FellBehind
    from rtemu.engine.run import Emulation
    from rtemu.errors import RunInterrupted
    from rtemu.report.records import prepare_run_dir
    from rtemu.scenario import load_scenario, with_overrides

    # --- everything checkable is checked before anything is written ---------------------
    scenario = with_overrides(load_scenario(args.scenario), duration_s=args.duration,
                              seed=args.seed)
    out = args.out if args.out is not None else _default_out(scenario)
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
    pre_run_checks(scenario)
    budget = static_budget(scenario)  # also printed after the run
    from rtemu.report.outputs import Outputs, check_disk

    given = {"trace": args.trace, "frames": args.frames, "jobs": args.jobs}
    outputs = Outputs(**{k: given[k] or v for k, v in scenario.outputs})
    check_disk(out, outputs, scenario.n_cycles, len(scenario.plant.active_joints),
               scenario.duration_s)
    if args.live is not None:
        live = open_live(scenario, factor=args.live, bus=args.bus, external=external,
                         strict=args.strict, want_bus=args.bus is not None)
    try:
        replaced = prepare_run_dir(out, force=args.force, where="--out")
    except BaseException:
        bus = live.get("real_bus")
        if bus is not None and not getattr(bus, "_is_shutdown", False):
            bus.shutdown()
        raise
    if replaced:
        print(f"rtemu: note: replaced the previous run in {out} ({len(replaced)} files)",
              file=sys.stderr)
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
        # the verdict then covers the cycles that ran, and the lines say so
        summary = emu.summary()
        if summary.get("verdict") is not None and not args.json:
            print(_report_text(budget, summary, out))
        elif args.json:
            print(json.dumps(summary, indent=2))
        sys.stdout.flush()
        print(f"rtemu run: INTERRUPTED: {exc}; "
              + ("no verdict" if summary.get("verdict") is None else
                 f"verdict {summary['verdict']} over those {summary['verdict_cycles']} cycles "
                 "only") + "; summary marked incomplete", file=sys.stderr)
        return 130
    except FellBehind as exc:
        progress.done()
        print(f"rtemu run: STOPPED (--strict): {exc}; no verdict (summary.json says state "
              f"\"failed\")", file=sys.stderr)
        return 3
    except Exception as exc:
        progress.done()
        sys.stdout.flush()
        # a failure inside the run (a bug, or something no check could foresee): one line,
        # no verdict, the logs up to the failure kept
        print(f"rtemu run: FAILED after {emu.cycles_done} of {scenario.n_cycles} cycles: "
              f"{type(exc).__name__}: {exc}; no verdict (summary.json says state \"failed\"); "
              f"logs up to the failure in {out}", file=sys.stderr)
        return 3
    progress.done()
    text = json.dumps(summary, indent=2) if args.json else _report_text(budget, summary, out)
    print(text)
    return 0 if summary["verdict"] == "meets" else 1
