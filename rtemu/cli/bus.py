"""``rtemu bus``: the frame database, log decoding and statistics, response-time analysis,
log replay onto a python-can bus."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rtemu.cli._common import format_table, positive_float
from rtemu.scenario import STUFFING  # the scenario's modes (standard library only)

LAYOUTS = ("3joint", "6joint")  # literal so that --help imports nothing; see rtemu.bus.layouts


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``bus`` and its subcommands."""
    parser = subparsers.add_parser(
        "bus", help="CAN frame database, log decode/stats, response-time analysis, replay",
        description="Tools for the emulated CAN bus and its frame database (scenarios/rtemu.dbc).",
    )
    parser.set_defaults(func=_do_help, command="bus", _parser=parser)
    sub = parser.add_subparsers(title="bus commands", metavar="BUSCMD")

    p = sub.add_parser("dbc", help="print or write the frame database",
                       description="Print the frame database (DBC) or write it to a file.")
    p.add_argument("--out", type=Path, help="write the DBC here instead of printing it")
    p.add_argument("--summary", action="store_true",
                   help="print a table of the messages instead of the DBC text")
    p.set_defaults(func=_do_dbc, command="bus dbc")

    p = sub.add_parser("decode", help="decode a log into physical values",
                       description="Decode a log (any python-can readable format) with the "
                                   "frame database, one line per frame, like cantools decode.")
    p.add_argument("file", type=Path, metavar="FILE")
    p.add_argument("--dbc", type=Path, help="frame database (default: the shipped rtemu.dbc)")
    p.add_argument("--skip-unknown", action="store_true",
                   help="print frames with unknown identifiers raw instead of failing")
    p.set_defaults(func=_do_decode, command="bus decode")

    p = sub.add_parser("stats", help="per-identifier periods, jitter and bus load of a log",
                       description="Per identifier: count, mean period, period min/max/std, "
                                   "share of bus load; total load; longest busy period. "
                                   "Timestamps are taken as frame completion times.")
    p.add_argument("file", type=Path, metavar="FILE")
    p.add_argument("--bitrate", type=positive_float, default=1_000_000.0,
                   help="bit/s (default: 1000000)")
    p.add_argument("--data-bitrate", type=positive_float, default=None,
                   help="CAN FD data-phase bit/s (default: --bitrate)")
    p.add_argument("--stuffing", choices=STUFFING, default="worst",
                   help="stuff-bit counting for frame times (default: worst)")
    p.set_defaults(func=_do_stats, command="bus stats")

    p = sub.add_parser("rta", help="worst-case response-time table of a frame set",
                       description="Worst-case response times (Davis et al. 2007) of a periodic "
                                   "frame set on CAN or CAN FD: every message with a "
                                   "GenMsgCycleTime in a DBC file, the frame set of a "
                                   "scenario, or of a built-in layout (paper-1ms or "
                                   "paper-6joint on classic CAN at --bitrate). For a scenario "
                                   "or layout also the sampling-to-voltage chain of every "
                                   "joint, from the offset-aware analysis of `rtemu budget` "
                                   "(the same bound). Exit status 1 when a message or a "
                                   "control chain misses its deadline.")
    p.add_argument("file", type=Path, nargs="?", metavar="FILE.dbc|SCENARIO",
                   help="DBC file, or a scenario name or .toml file, to analyse instead of a "
                        "built-in layout")
    p.add_argument("--layout", choices=LAYOUTS, default="3joint",
                   help="built-in frame set (default: 3joint)")
    p.add_argument("--bitrate", type=positive_float, default=1_000_000.0,
                   help="bit/s (default: 1000000)")
    p.add_argument("--data-bitrate", type=positive_float, default=None,
                   help="CAN FD data-phase bit/s for a DBC with FD messages (default: "
                        "--bitrate)")
    p.add_argument("--dsp-us", type=float, default=200.0,
                   help="joint job time for the control chains of a built-in layout, us "
                        "(default: 200)")
    p.set_defaults(func=_do_rta, command="bus rta")

    p = sub.add_parser("replay", help="replay a log onto a python-can bus (like canplayer)",
                       description="Send every frame of a log on a python-can bus. The bus is "
                                   "--bus INTERFACE:CHANNEL, or --interface/--channel; what is "
                                   "not given comes from python-can's configuration "
                                   "(CAN_INTERFACE, CAN_CHANNEL, ~/.canrc).")
    p.add_argument("file", type=Path, metavar="FILE")
    p.add_argument("--bus", metavar="BUS",
                   help="INTERFACE:CHANNEL, e.g. socketcan:vcan0, unixcan:/tmp/can0, virtual:foo "
                        "(default: python-can's configuration)")
    p.add_argument("--interface", help="python-can interface (socketcan, unixcan, ...)")
    p.add_argument("--channel", help="channel of that interface (vcan0, a directory, ...)")
    p.add_argument("--realtime", action="store_true",
                   help="keep the log's time gaps (default: as fast as possible)")
    p.set_defaults(func=_do_replay, command="bus replay")


def _do_help(args: argparse.Namespace) -> int:
    args._parser.print_help()
    return 2


def _do_dbc(args: argparse.Namespace) -> int:
    from rtemu.resources import dbc_path

    if args.summary:
        from rtemu.bus.codec import load_dbc

        rows = []
        for m in load_dbc().messages:
            receivers = sorted({r for s in m.signals for r in s.receivers})
            rows.append([m.name, f"0x{m.frame_id:03X}", ",".join(m.senders), ",".join(receivers),
                         m.length, m.cycle_time, " ".join(s.name for s in m.signals)])
        print(format_table(["name", "id", "sender", "receivers", "bytes", "period_ms",
                            "signals"], rows))
        return 0
    text = dbc_path().read_text()
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
        print(f"wrote {args.out}")
    return 0


def _do_decode(args: argparse.Namespace) -> int:
    from rtemu.bus.codec import FrameCodec
    from rtemu.bus.logstats import read_log
    from rtemu.errors import DbcError

    if args.dbc is not None and not args.dbc.is_file():
        what = "a directory" if args.dbc.is_dir() else "does not exist"
        raise DbcError(f"--dbc: expected a DBC file, found {str(args.dbc)!r} ({what})")
    codec = FrameCodec(args.dbc)
    units = {m.name: {s.name: s.unit or "" for s in m.signals} for m in codec.db.messages}
    for k, msg in enumerate(read_log(args.file)):
        width = 8 if msg.is_extended_id else 3
        head = f"({msg.timestamp:.6f}) {msg.channel or '-'} {msg.arbitration_id:0{width}X}#" \
               f"{bytes(msg.data).hex().upper()}"
        try:
            name, values = codec.decode(msg)
        except DbcError as exc:
            if args.skip_unknown:
                print(f"{head} :: unknown")
                continue
            raise DbcError(f"{args.file}: frame {k}: {exc}") from None
        fields = ", ".join(f"{s}: {_fmt(v)}{' ' + units[name][s] if units[name][s] else ''}"
                           for s, v in values.items())
        print(f"{head} :: {name}({fields})")
    return 0


def _fmt(value: float) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def _do_stats(args: argparse.Namespace) -> int:
    from rtemu.bus.logstats import log_stats, read_log
    from rtemu.bus.timing import CanFdTiming, CanTiming

    messages = read_log(args.file)
    fd = any(m.is_fd for m in messages)
    data_bitrate = args.data_bitrate or args.bitrate
    timing = (CanFdTiming(args.bitrate, data_bitrate, args.stuffing) if fd
              else CanTiming(args.bitrate, args.stuffing))
    st = log_stats(messages, timing)

    def us(x: float | None) -> float | None:
        return None if x is None else round(x * 1e6, 1)

    rows = [[f"0x{r.arbitration_id:08X}" if r.extended else f"0x{r.arbitration_id:03X}",
             r.count, us(r.mean_period), us(r.min_period), us(r.max_period), us(r.std_period),
             round(100 * r.load_share, 2)] for r in st.per_id]
    print(format_table(["id", "count", "period_us", "min_us", "max_us", "std_us", "load_%"],
                       rows))
    print(f"frames {st.frames}, duration {st.duration_s * 1e3:.3f} ms, bus load "
          f"{100 * st.load:.2f} % ({args.stuffing} stuffing at {args.bitrate:g} bit/s), "
          f"longest busy period {st.longest_busy_s * 1e6:.1f} us")
    if st.frames and st.short:
        print(f"note: the load is over the {st.duration_s * 1e3:.3f} ms from the first frame's "
              "start to the last frame's end, shorter than two periods of any identifier: "
              "the load of a burst, not of the traffic")
    if st.overlapping:
        print(f"note: {st.overlapping} frame(s) start before the previous one ends at "
              f"{args.bitrate:g} bit/s (the timestamps are not completion times at this bit "
              "rate, or --bitrate is wrong); overlapping time is counted once")
    return 0


def _do_rta(args: argparse.Namespace) -> int:
    from rtemu.errors import InputError
    from rtemu.scenario import load_scenario

    f = args.file
    if f is None:
        return _rta_scenario(args, _layout_scenario(args.layout, args.bitrate),
                             source=f"layout {args.layout}",
                             job_cost_ns=round(args.dsp_us * 1000))
    if f.suffix.lower() == ".dbc" or (f.is_file() and f.suffix.lower() != ".toml"):
        if not f.is_file():
            raise InputError(f"{f}: no such frame database (expected an existing .dbc file)")
        return _rta_dbc(args)
    return _rta_scenario(args, load_scenario(str(f)), source=None, job_cost_ns=None)


def _us(ns: int | None) -> str:
    # exact: ns / 1000 has at most three decimals
    if ns is None:
        return "unbounded"
    return f"{ns // 1000}" if ns % 1000 == 0 else f"{ns / 1000:.3f}".rstrip("0")


def _frame_table(frames, timing, label: str) -> bool:
    """Print the Davis et al. table of ``frames``; True when every frame meets its deadline."""
    from rtemu.bus.rta import response_times, utilisation

    results = response_times(frames, timing)
    rows = [[r.frame.name, f"0x{r.frame.arbitration_id:03X}", r.frame.n_bytes,
             "FD" if r.frame.fd else "", _us(r.frame.period_ns), _us(r.c_ns),
             _us(r.blocking_ns), _us(r.queuing_ns), _us(r.response_ns), _us(r.deadline_ns),
             "yes" if r.schedulable else "NO"] for r in results]
    print(f"{label}: per-frame response times (Davis et al. 2007, every frame released at "
          "the same instant each period, deadline = period), worst-case stuffing")
    print(format_table(["message", "id", "bytes", "fd", "T_us", "C_us", "B_us", "w_us",
                        "R_us", "D_us", "ok"], rows))
    u = utilisation(frames, timing)
    ok = all(r.schedulable for r in results)
    print(f"utilisation {u:.4f}: {'all deadlines met' if ok else 'DOES NOT FIT'}"
          + (" (U >= 1: the lowest-priority frames are never guaranteed)" if u >= 1 else ""))
    return ok


def _rta_dbc(args: argparse.Namespace) -> int:
    from rtemu.bus.codec import load_dbc
    from rtemu.bus.rta import RtaFrame
    from rtemu.bus.timing import CanTiming
    from rtemu.errors import InputError

    db = load_dbc(args.file)
    frames = [RtaFrame(m.name, m.frame_id, m.length, int(m.cycle_time * 1_000_000),
                       extended=m.is_extended_frame, fd=bool(m.is_fd))
              for m in db.messages if m.cycle_time]
    if not frames:
        raise InputError(f"{args.file}: expected messages with a GenMsgCycleTime (their period) "
                         f"to analyse, found none among its {len(db.messages)} messages")
    if any(fr.fd for fr in frames):
        from rtemu.bus.timing import CanFdTiming

        timing = CanFdTiming(args.bitrate, args.data_bitrate or args.bitrate, "worst")
    else:
        timing = CanTiming(args.bitrate, "worst")
    ok = _frame_table(frames, timing, f"{args.file} at {args.bitrate:g} bit/s")
    return 0 if ok else 1


def _layout_scenario(layout: str, bitrate: float):
    """The shipped scenario behind a built-in layout, on classic CAN at ``bitrate``."""
    import dataclasses

    from rtemu.scenario import load_scenario

    s = load_scenario("paper-1ms" if layout == "3joint" else "paper-6joint")
    bus = dataclasses.replace(s.bus, timing="can", bitrate=int(bitrate), stuffing="worst")
    return dataclasses.replace(s, name=f"layout {layout}", bus=bus)


def _rta_scenario(args: argparse.Namespace, scenario, *, source: str | None,
                  job_cost_ns: int | None) -> int:
    """The frame table of a scenario's frame set and its control chains, the latter from the
    analysis behind ``rtemu budget``."""
    from rtemu.bus.rta import RtaFrame
    from rtemu.bus.timing import CanFdTiming, CanTiming
    from rtemu.engine.analysis import analyse
    from rtemu.engine.budget import static_budget

    a = analyse(scenario, job_cost_ns=job_cost_ns)
    b = scenario.bus
    if b.timing == "can":
        timing, label = CanTiming(b.bitrate, "worst"), f"classic CAN at {b.bitrate:g} bit/s"
    elif b.timing == "canfd":
        timing = CanFdTiming(b.bitrate, b.data_bitrate, "worst")
        label = f"CAN FD at {b.bitrate:g}/{b.data_bitrate:g} bit/s"
    else:
        timing, label = CanTiming(args.bitrate, "worst"), f"classic CAN at {args.bitrate:g} bit/s"
        print(f"note: {scenario.name} runs on the {b.timing} bus model; its frame set is "
              f"tabled as {label}, its control chains are its own")
    print(f"{source or 'scenario ' + scenario.name}: {len(scenario.plant.active_joints)} "
          f"joints on {len(scenario.boards)} boards"
          + ("" if job_cost_ns is None else f", DSP job {job_cost_ns / 1000:g} us per joint"))
    frames = []
    for steps in (a.model.templates["F"],):
        for st in steps:
            if st.kind != "frame" or any(f.name == st.name for f in frames):
                continue
            msg = a.model.messages[st.name]
            every = 100 if st.name.startswith("HB_") else 10 if st.name.startswith("STATUS") \
                else 1
            period = every * scenario.period_ns
            frames.append(RtaFrame(st.name, msg.arbitration_id, len(msg.data), period,
                                   extended=msg.is_extended_id, fd=bool(msg.is_fd)))
    ok = _frame_table(frames, timing, label)
    budget = static_budget(scenario, a)
    print("\ncontrol chain per joint (sampling -> voltage received), offset-aware analysis "
          "over the run's cycles, the same as `rtemu budget`")
    print(format_table(
        ["joint", "node", "release_us", "job_us", "chain_us", "deadline_us", "ok"],
        [[c.joint, c.node, _us(c.release_ns), _us(c.job_ns), _us(c.chain_bound_ns),
          _us(c.deadline_ns), "yes" if c.met else "NO"] for c in budget.chains]))
    for reason in a.reasons:
        print(f"  {reason}")
    ok = ok and all(c.met for c in budget.chains)
    return 0 if ok else 1


def _do_replay(args: argparse.Namespace) -> int:
    import time

    import can

    from rtemu.bus.logstats import read_log
    from rtemu.bus.realbus import open_bus, resolve_bus
    from rtemu.errors import BusError

    address = resolve_bus(args.bus, interface=args.interface, channel=args.channel)
    messages = read_log(args.file)
    bus = open_bus(address)
    sent = 0
    try:
        t0_wall = time.perf_counter()
        t0_log = messages[0].timestamp if messages else 0.0
        for msg in messages:
            if args.realtime:
                delay = (msg.timestamp - t0_log) - (time.perf_counter() - t0_wall)
                if delay > 0:
                    time.sleep(delay)
            msg.channel = None
            try:
                bus.send(msg)
            except can.CanError as exc:
                raise BusError(f"{address}: expected the bus to take frame {sent} of {args.file} "
                               f"({msg.arbitration_id:X}#{bytes(msg.data).hex()}), found "
                               f"{type(exc).__name__}: {exc}") from None
            sent += 1
    finally:
        bus.shutdown()
    print(f"replayed {sent} frames from {args.file} onto {address}")
    return 0
