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
                                   "frame set on classic CAN: a built-in layout, every "
                                   "message with a GenMsgCycleTime in a DBC file, or the "
                                   "frame set, bitrate and DSP job cost of a scenario. Exit "
                                   "status 1 when a message or a control chain misses its "
                                   "deadline.")
    p.add_argument("file", type=Path, nargs="?", metavar="FILE.dbc|SCENARIO",
                   help="DBC file, or a scenario name or .toml file, to analyse instead of a "
                        "built-in layout")
    p.add_argument("--layout", choices=LAYOUTS, default="3joint",
                   help="built-in frame set (default: 3joint)")
    p.add_argument("--bitrate", type=positive_float, default=1_000_000.0,
                   help="bit/s (default: 1000000)")
    p.add_argument("--dsp-us", type=float, default=200.0,
                   help="DSP time per joint for the chain bound, us (default: 200)")
    p.set_defaults(func=_do_rta, command="bus rta")

    p = sub.add_parser("replay", help="replay a log onto a python-can bus (like canplayer)",
                       description="Send every frame of a log on a python-can bus.")
    p.add_argument("file", type=Path, metavar="FILE")
    p.add_argument("--interface", required=True, help="python-can interface (socketcan, ...)")
    p.add_argument("--channel", required=True, help="channel of that interface (vcan0, ...)")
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
    from rtemu.bus.layouts import chain_bounds, layout_frames
    from rtemu.bus.rta import RtaFrame, response_times, utilisation
    from rtemu.bus.timing import CanTiming

    if args.file is not None and (args.file.suffix == ".toml" or not args.file.exists()):
        _scenario_rta_args(args)
    timing = CanTiming(args.bitrate, "worst")
    if args.file is not None:
        from rtemu.bus.codec import load_dbc

        frames = [RtaFrame(m.name, m.frame_id, m.length, int(m.cycle_time * 1_000_000),
                           extended=m.is_extended_frame)
                  for m in load_dbc(args.file).messages if m.cycle_time]
        source = str(args.file)
    else:
        frames = layout_frames(args.layout)
        source = f"layout {args.layout}"
    results = response_times(frames, timing)

    def us(ns: int | None) -> int | float | str:
        if ns is None:
            return "unbounded"
        return ns // 1000 if ns % 1000 == 0 else ns / 1000

    rows = [[r.frame.name, f"0x{r.frame.arbitration_id:03X}", r.frame.n_bytes,
             us(r.frame.period_ns), us(r.c_ns), us(r.blocking_ns), us(r.queuing_ns),
             us(r.response_ns), us(r.deadline_ns), "yes" if r.schedulable else "NO"]
            for r in results]
    print(f"{source}: classic CAN at {args.bitrate:g} bit/s, worst-case stuffing")
    print(format_table(["message", "id", "bytes", "T_us", "C_us", "B_us", "w_us", "R_us",
                        "D_us", "ok"], rows))
    u = utilisation(frames, timing)
    ok = all(r.schedulable for r in results)
    print(f"utilisation {u:.4f}: {'all deadlines met' if ok else 'DOES NOT FIT'}"
          + (" (U >= 1: the lowest-priority frames are never guaranteed)" if u >= 1 else ""))
    chains = chain_bounds(frames, timing, round(args.dsp_us * 1000))
    if chains:
        print(f"\ncontrol chain per joint: encoder frame + DSP ({args.dsp_us:g} us per joint, "
              "in joint order on its board) + voltage frame, against the 1 ms cycle")
        print(format_table(
            ["joint", "encoder", "enc_R_us", "dsp_us", "volt_R_us", "total_us", "ok"],
            [[c.joint, c.encoder, us(c.encoder_ns), us(c.compute_ns), us(c.voltage_ns),
              us(c.total_ns), "yes" if c.met else "NO"] for c in chains]))
        ok = ok and all(c.met for c in chains)
    return 0 if ok else 1


def _scenario_rta_args(args: argparse.Namespace) -> None:
    """Turn ``rtemu bus rta SCENARIO`` into the layout, bitrate and DSP time it implies."""
    from rtemu.engine.budget import static_budget
    from rtemu.scenario import load_scenario

    scenario = load_scenario(str(args.file))
    args.layout = "3joint" if len(scenario.plant.active_joints) <= 3 else "6joint"
    if scenario.bus.timing == "can":
        args.bitrate = float(scenario.bus.bitrate)
    else:
        print(f"note: {scenario.name} runs on the {scenario.bus.timing} bus model; analysed as "
              f"classic CAN at {args.bitrate:g} bit/s")
    # The board's worst job cost per joint, frame handling included, as `rtemu budget` has it.
    costs = [t.cost_ns for t in static_budget(scenario).tasks
             if t.joint is not None and t.node != "host"]
    if costs:
        args.dsp_us = max(costs) / 1000
    args.file = None
    print(f"scenario {scenario.name}: layout {args.layout}, DSP job {args.dsp_us:g} us per joint")


def _do_replay(args: argparse.Namespace) -> int:
    import time

    import can

    from rtemu.bus.logstats import read_log
    from rtemu.errors import BusError

    messages = read_log(args.file)
    try:
        bus = can.Bus(interface=args.interface, channel=args.channel)
    except Exception as exc:
        raise BusError(f"--interface {args.interface!r} --channel {args.channel!r}: "
                       f"cannot open: {exc}") from exc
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
                raise BusError(f"--interface {args.interface!r} --channel {args.channel!r}: "
                               f"expected the bus to take frame {sent} of {args.file} "
                               f"({msg.arbitration_id:X}#{bytes(msg.data).hex()}), found "
                               f"{type(exc).__name__}: {exc}") from None
            sent += 1
    finally:
        bus.shutdown()
    print(f"replayed {sent} frames from {args.file} onto {args.interface}:{args.channel}")
    return 0
