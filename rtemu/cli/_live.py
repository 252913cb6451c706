"""What ``rtemu run --live`` and ``rtemu plant`` share: the real bus, the placement, the paced
environment, checked before anything starts."""

from __future__ import annotations

import argparse
from typing import Any


def add_bus_args(parser: argparse.ArgumentParser, *, external: bool) -> None:
    """The live options of a subcommand (``--bus``, ``--strict``; ``--external`` for run)."""
    parser.add_argument("--bus", metavar="INTERFACE:CHANNEL",
                        help="real python-can bus of a live run, e.g. socketcan:vcan0 or "
                             "unixcan:/tmp/rtemu-bus (default: python-can's configuration, "
                             "~/.canrc or CAN_INTERFACE/CAN_CHANNEL)")
    if external:
        parser.add_argument("--external", metavar="NODE[,NODE...]",
                            help="nodes that run elsewhere, reached over --bus (e.g. plant, "
                                 "or host,dsp1,dsp2,dsp3); needs --live. An external plant is "
                                 "armed (PLANT_ARM) once this run's voltages of 20 cycles in a "
                                 "row left in time, and again after a watchdog trip")
    parser.add_argument("--strict", action="store_true",
                        help="end a live run when it falls behind the wall clock by more than "
                             "a quarter period (otherwise counted in summary.json's live block)")


def split_nodes(text: str | None) -> list[str]:
    """``--external`` as a list of node names."""
    return [n.strip() for n in (text or "").split(",") if n.strip()]


def open_live(scenario, *, factor: float, bus: str | None, external: list[str],
              strict: bool, want_bus: bool) -> dict[str, Any]:
    """Resolve the placement and open the real bus (both fail here, before the run); return
    the :class:`~rtemu.engine.run.Emulation` keyword arguments of the live run."""
    from rtemu.bus.realbus import open_bus, resolve_bus
    from rtemu.engine.bridge import resolve_placement
    from rtemu.engine.rt import RealtimeEnvironment

    placement = resolve_placement(scenario, external)
    real = name = None
    if want_bus or placement.external:
        address = resolve_bus(bus)  # the spec, else python-can's configuration
        real = open_bus(address)
        name = str(address)
    # behind: an event more than a quarter period late, in wall time
    env = RealtimeEnvironment(factor=factor, strict=strict, cycle_ns=scenario.period_ns,
                              slack_ns=int(scenario.period_ns * factor) // 4)
    return {"env": env, "placement": placement, "real_bus": real, "bus_name": name}


def warm_up(scenario) -> None:
    """Run three emulated cycles of ``scenario`` first, and load the log formatters' kernels,
    so that loading the compiled kernels does not fall into the paced run."""
    from rtemu.engine.run import Emulation
    from rtemu.report._format import warm
    from rtemu.scenario import with_overrides

    Emulation(with_overrides(scenario, duration_s=3 * scenario.period_ns / 1e9)).run()
    warm()


def live_text(summary: dict[str, Any]) -> str:
    """The live block of a summary as text: pacing, the real bus, the plant's safety."""
    live = summary.get("live")
    if not live:
        return ""

    def us(ns: int | None) -> str:
        return "-" if ns is None else f"{ns / 1000:.0f}"

    rel, behind = live["release_lateness_ns"], live["behind"]
    lines = [
        f"live on {live['bus'] or 'no real bus'} (factor {live['factor']:g}; here: "
        f"{', '.join(live['local'])}; external: {', '.join(live['external']) or 'none'})",
        f"  sampling release lateness us: p50 {us(rel['p50_ns'])}, p99 {us(rel['p99_ns'])}, "
        f"max {us(rel['max_ns'])}",
    ]
    if "send_lateness_ns" in live:
        snd = live["send_lateness_ns"]
        lines.append(
            f"  frames out {live['frames_out']} (late against plan: p50 {us(snd['p50_ns'])} us, "
            f"p99 {us(snd['p99_ns'])} us, {live['frames_out_late']} over "
            f"{behind['slack_ns'] / 1000:.0f} us), in {live['frames_in']}, send failures "
            f"{live['send_failures']}")
    late_in = live.get("frames_entered_late_ns")
    if late_in and late_in["count"]:
        lines.append(f"  frames in that entered after their arrival: {late_in['count']} (p50 "
                     f"{us(late_in['p50_ns'])} us, max {us(late_in['max_ns'])} us)")
    lines += [
        f"  behind the wall clock: {behind['count']} events in {behind['cycles']} cycles, worst "
        f"{us(behind['worst_ns'])} us",
    ]
    if "safety_event_count" in live:
        trips = [e for e in live["safety_events"] if e["event"] == "trip"]
        excused = live.get("watchdog_excused_cycles")
        lines.append(f"  plant watchdog ({live['watchdog_cycles']} cycles): "
                     f"{len(trips)} trips, braked at the end: {live['braked_at_end'] or 'none'}"
                     + (f"; {excused} cycles sampled behind the wall clock not counted"
                        if excused else ""))
    return "\n".join(lines)
