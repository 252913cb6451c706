"""``rtemu plant [SCENARIO] --bus BUS``: the PUMA 560 plant node alone, at real time, on a real
bus: the plant process a controller in another process (rtemu's own, a python-can script, a C
program on vcan0, cansend) drives, and candump or cantools monitor watch."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rtemu.cli._common import positive_float
from rtemu.scenario import MAX_DURATION_S

#: ``rtemu plant`` without --duration runs until it is stopped, at most the longest run a
#: scenario may ask for (an hour: the run directory's size is checked against the disk).
FOREVER_S = MAX_DURATION_S


def add_subparser(subparsers) -> None:
    """Register ``rtemu plant``."""
    parser = subparsers.add_parser(
        "plant",
        help="run the PUMA 560 plant alone at real time on a real bus",
        description=(
            "Run the scenario's plant node alone, paced at real time, on a real python-can "
            "bus: at every sampling instant it latches the encoders and sends ENC_A/ENC_B, "
            "applies each VOLT_Jn frame from its arrival (zero-order hold) and judges it "
            "against the deadline (late or lost, in misses.jsonl). A joint without a valid "
            "voltage for plant.watchdog_cycles cycles gets its amplifier off and its brake on "
            "(PLANT_SAFETY frame, HB_PLANT state 'stopped') until a PLANT_ARM frame re-arms "
            "it; cycles the plant itself samples behind the wall clock are not counted "
            "against the controllers. A voltage frame's cycle field is read modulo 16: a "
            "controller echoes the "
            "encoder frame's counter. Stops at --duration or on Ctrl-C / SIGTERM, with valid "
            "logs (frames.log, summary.json, misses.jsonl, plant_trace.csv)."
        ),
    )
    parser.add_argument("scenario", nargs="?", default="paper-1ms",
                        help="shipped scenario name or .toml path: period, deadline, active "
                             "joints, frame database (default paper-1ms)")
    parser.add_argument("--duration", type=positive_float, metavar="S",
                        help="seconds to run (default: until Ctrl-C or SIGTERM, at most an hour)")
    parser.add_argument("--out", metavar="DIR",
                        help="run directory (default runs/plant-<scenario>)")
    parser.add_argument("--quiet", action="store_true", help="no start line or safety notices")
    parser.add_argument("--json", action="store_true", help="print summary.json at the end")
    from rtemu.cli._live import add_bus_args

    add_bus_args(parser, external=False)
    parser.set_defaults(func=_do_plant, command="plant")


class _Notices:
    """The progress hook: tells the user about watchdog trips and re-arms as they happen."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.seen = 0
        self.plant = None

    def __call__(self, cycle: int, total: int) -> None:
        events = self.plant.safety_events if self.plant is not None else []
        if self.enabled:
            for t_ns, k, joint, what in events[self.seen:]:
                text = ("braked (no valid voltage; re-arm with PLANT_ARM)" if what == "trip"
                        else "re-armed")
                print(f"rtemu plant: t={t_ns / 1e9:.3f} s cycle {k}: joint {joint} {text}",
                      file=sys.stderr, flush=True)
        self.seen = len(events)


def _do_plant(args: argparse.Namespace) -> int:
    import json

    from rtemu.cli._live import live_text, open_live, warm_up
    from rtemu.cli.run import _stop_cleanly_on_signals
    from rtemu.engine.bridge import node_names
    from rtemu.engine.rt import FellBehind
    from rtemu.engine.run import Emulation
    from rtemu.errors import RunInterrupted
    from rtemu.scenario import load_scenario, with_overrides

    scenario = with_overrides(load_scenario(args.scenario),
                              duration_s=args.duration or FOREVER_S)
    out = Path(args.out) if args.out else Path("runs") / f"plant-{scenario.name}"
    external = [n for n in node_names(scenario) if n != "plant"]
    live = open_live(scenario, factor=1.0, bus=args.bus, external=external, strict=args.strict,
                     want_bus=True)
    notices = _Notices(not args.quiet)
    _stop_cleanly_on_signals()
    try:
        warm_up(scenario)
        emu = Emulation(scenario, out=out, progress=notices,
                        progress_every=max(1, 100_000_000 // scenario.period_ns), **live)
    except BaseException:
        bus = live["real_bus"]
        if not getattr(bus, "_is_shutdown", False):
            bus.shutdown()
        raise
    notices.plant = emu.plant
    if not args.quiet:
        c = emu.codec
        enc = sorted({c.frame_id(m) for m in c.kind if c.kind[m] == "encoder"})
        volts = sorted(c.volt_id.values())
        print(f"rtemu plant: PUMA 560 joints {list(scenario.plant.active_joints)} on "
              f"{live['bus_name']}, period {scenario.period_ns / 1e6:g} ms, deadline "
              f"{scenario.deadline_ns / 1e6:g} ms; sends encoders "
              f"{', '.join(f'0x{i:03X}' for i in enc)} every period, takes voltages "
              f"{', '.join(f'0x{i:03X}' for i in volts)}; watchdog "
              f"{scenario.plant.watchdog_cycles} cycles, re-arm with PLANT_ARM "
              f"(0x{c.frame_id('PLANT_ARM'):03X}); logs in {out}; Ctrl-C stops",
              file=sys.stderr, flush=True)
    try:
        summary = emu.run()
        status = 0
    except RunInterrupted as exc:
        print(f"rtemu plant: {exc}; summary marked incomplete", file=sys.stderr)
        summary, status = emu.summary(), 130
    except FellBehind as exc:
        print(f"rtemu plant: error: {exc}", file=sys.stderr)
        return 2
    notices(0, 0)
    if args.json:
        print(json.dumps(summary, indent=2))
    elif not args.quiet:
        from rtemu.report.tables import verdict_line

        print(verdict_line(summary))
        print(live_text(summary))
    return status
