"""Bus benchmark: delivered frames per wall second through rtemu's medium (five nodes, the
3-joint 1 ms cycle) against python-can's ``virtual`` interface carrying the same traffic; and
the frame codec (fast path vs cantools; positional encoder/tuple decoder vs encode/decode).

Run: ``python bench/bench_bus.py [--cycles N] [--repeat R] [--codec-only]``. Prints ratios, not
timings alone.
"""

from __future__ import annotations

import argparse
import time
import timeit

import can

from rtemu.bus import CanTiming, FrameCodec, Medium

NODES = ("HOST", "PLANT", "DSP1", "DSP2", "DSP3")


def _cycle_frames(codec: FrameCodec) -> tuple[list[tuple[int, can.Message]], list]:
    """Frames of one 1 ms cycle as (sender index, message): sent at t_k, and after the DSPs."""
    start = [
        (0, codec.encode("SYNC", {"cycle": 1})),
        (1, codec.encode("ENC_A", {"enc_1": 10, "enc_2": -20, "enc_3": 30, "cycle": 1})),
    ]
    late = [(2 + j, codec.encode(f"VOLT_J{j + 1}", {"dac": 1.25, "cycle": 1})) for j in range(3)]
    late += [(0, codec.encode(f"SP_J{j + 1}", {"q_ref": 0.5, "ff": 0.25, "cycle": 2}))
             for j in range(3)]
    return start, late


def _drain(buses: list) -> int:
    got = 0
    for bus in buses:
        while bus.recv(timeout=0) is not None:
            got += 1
    return got


def run_medium(cycles: int, start: list, late: list) -> tuple[float, int]:
    with Medium(CanTiming(1_000_000), channel="bench") as medium:
        buses = [medium.bus(n) for n in NODES]
        delivered = 0
        c0, t0 = time.process_time(), time.perf_counter()
        for k in range(cycles):
            t = k * 1_000_000
            medium.advance(t)
            for i, msg in start:
                buses[i].send(msg)
            medium.advance(t + 300_000)  # encoders in at 200 us, DSPs done 100 us later
            for i, msg in late:
                buses[i].send(msg)
            medium.advance(t + 999_000)
            delivered += _drain(buses)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return wall, cpu, delivered


def run_virtual(cycles: int, start: list, late: list) -> tuple[float, int]:
    buses = [can.Bus(interface="virtual", channel="bench-virtual") for _ in NODES]
    try:
        delivered = 0
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(cycles):
            for i, msg in start:
                buses[i].send(msg)
            for i, msg in late:
                buses[i].send(msg)
            delivered += _drain(buses)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        for bus in buses:
            bus.shutdown()
    return wall, cpu, delivered


def bench_codec(codec: FrameCodec, n: int) -> list[tuple[str, float]]:
    slow = FrameCodec(fast=False)
    values = {"q_ref": 0.5, "ff": 0.25, "cycle": 2}
    msg = codec.encode("SP_J1", values)
    rows = []
    for label, fn in (
        ("encode fast", lambda: codec.encode("SP_J1", values)),
        ("encode cantools", lambda: slow.encode("SP_J1", values)),
        ("decode fast", lambda: codec.decode(msg)),
        ("decode cantools", lambda: slow.decode(msg)),
    ):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        rows.append((label, (time.perf_counter() - t0) / n * 1e6))
    return rows


# The frames of one 3-joint cycle as the engine encodes and decodes them: (message, signals in
# the caller's order, values). Encoded once each; decoded by every node that reads them (SYNC
# by the plant and the three boards, ENC_A by the three boards and the host, each SP_J and
# VOLT_J by one board or the plant and the host): 8 encodes and 15 decodes.
CYCLE = [
    ("SYNC", ("cycle",), (17,), 4),
    ("ENC_A", ("enc_1", "enc_2", "enc_3", "cycle"), (10234, -20411, 3071, 1), 4),
    *[(f"VOLT_J{j}", ("dac", "cycle"), (1.25 - j, 17), 1 if j > 1 else 2) for j in (1, 2, 3)],
    *[(f"SP_J{j}", ("q_ref", "ff", "cycle"), (0.5 / j, 0.25 * j, 18), 1) for j in (1, 2, 3)],
]


def bench_positional(codec: FrameCodec, n: int, repeat: int) -> list[tuple[str, list[float]]]:
    """Per-call CPU microseconds (best of ``repeat`` interleaved runs of ``n`` calls) per frame of
    CYCLE: encoder, encode with the dict built per call, cantools through a fast=False codec;
    tuple_decoder, fast_decoder (the dict path of decode), decode, cantools."""
    slow = FrameCodec(fast=False)
    rows = []
    for name, signals, values, _ in CYCLE:
        msg = codec.encode(name, dict(zip(signals, values, strict=True)))
        ns = {"enc": codec.encoder(name, signals), "codec": codec, "slow": slow, "msg": msg,
              "data": msg.data, "dec": codec.tuple_decoder(name, signals),
              "fdec": codec.fast_decoder(name)}
        ns.update({f"x{i}": v for i, v in enumerate(values)})
        args = ", ".join(f"x{i}" for i in range(len(values)))
        literal = "{" + ", ".join(f"{s!r}: x{i}" for i, s in enumerate(signals)) + "}"
        stmts = [f"enc({args})", f"codec.encode({name!r}, {literal})",
                 f"slow.encode({name!r}, {literal})",
                 "dec(data)", "fdec(data)", "codec.decode(msg)", "slow.decode(msg)"]
        # CPU time of this process: the 2 shared cores make wall time jumpy
        timers = [timeit.Timer(stmt, timer=time.process_time, globals=ns) for stmt in stmts]
        best = [float("inf")] * len(timers)
        for _ in range(repeat):  # interleaved, so a burst of load hits every variant alike
            for i, timer in enumerate(timers):
                best[i] = min(best[i], timer.timeit(n) / n * 1e6)
        rows.append((name, best))
    return rows


def print_positional(rows: list[tuple[str, list[float]]], n: int, repeat: int) -> None:
    print(f"positional codec, CPU us per call (best of {repeat} x {n} calls; ratio = old/new):")
    print(f"{'frame':8s} {'encoder':>8s} {'encode':>8s} {'cantools':>8s} {'enc x':>6s} "
          f"{'cant x':>7s} | {'tuple':>7s} {'dict':>7s} {'decode':>7s} {'cantools':>8s} "
          f"{'dec x':>6s} {'cant x':>7s}")
    for name, (e, enc, cant, t, d, dec, cdec) in rows:
        print(f"{name:8s} {e:8.2f} {enc:8.2f} {cant:8.2f} {enc / e:5.2f}x {cant / e:6.2f}x | "
              f"{t:7.2f} {d:7.2f} {dec:7.2f} {cdec:8.2f} {dec / t:5.2f}x {cdec / t:6.2f}x")
    # one cycle: every frame encoded once, decoded by its readers (CYCLE's last column)
    readers = [r for *_, r in CYCLE]
    per = [sum(row[1][i] * (1 if i < 3 else k) for row, k in zip(rows, readers, strict=True))
           for i in range(7)]
    print(f"one 3-joint cycle ({len(CYCLE)} encodes, {sum(readers)} decodes): "
          f"encoder {per[0]:.1f} us vs encode {per[1]:.1f} us ({per[1] / per[0]:.2f}x, "
          f"cantools {per[2] / per[0]:.1f}x); tuple_decoder {per[3]:.1f} us vs decode "
          f"{per[5]:.1f} us ({per[5] / per[3]:.2f}x; fast_decoder dicts {per[4]:.1f} us, "
          f"cantools {per[6] / per[3]:.1f}x)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=3000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--codec-only", action="store_true",
                        help="only the positional codec section")
    args = parser.parse_args()
    codec = FrameCodec()
    if args.codec_only:
        print_positional(bench_positional(codec, 20_000, max(args.repeat, 5)), 20_000,
                         max(args.repeat, 5))
        return
    start, late = _cycle_frames(codec)
    best_m = best_v = cpu_m = cpu_v = float("inf")
    for _ in range(args.repeat):
        wall_m, c_m, got_m = run_medium(args.cycles, start, late)
        wall_v, c_v, got_v = run_virtual(args.cycles, start, late)
        best_m, best_v = min(best_m, wall_m), min(best_v, wall_v)
        cpu_m, cpu_v = min(cpu_m, c_m), min(cpu_v, c_v)
    if got_m != got_v:
        raise SystemExit(f"traffic differs: medium delivered {got_m}, virtual {got_v}")
    frames = args.cycles * (len(start) + len(late))
    print(f"traffic: {args.cycles} cycles x {len(start) + len(late)} frames, five nodes, "
          f"{got_m} deliveries (each frame to 4 receivers); best of {args.repeat}")
    print(f"rtemu medium : {got_m / best_m:12,.0f} delivered frames/s "
          f"({best_m / frames * 1e6:.2f} us per sent frame, incl. arbitration and timing)")
    print(f"can virtual  : {got_v / best_v:12,.0f} delivered frames/s "
          f"({best_v / frames * 1e6:.2f} us per sent frame, no arbitration, no timing)")
    print(f"ratio medium/virtual: {best_v / best_m:.2f}x")
    print(f"CPU time per sent frame: medium {cpu_m / frames * 1e6:.2f} us, virtual "
          f"{cpu_v / frames * 1e6:.2f} us (process_time, less sensitive to other load)")
    print(f"emulated/real time : {args.cycles * 1e-3 / best_m:.1f}x faster than real time "
          f"(bus alone; {args.cycles * 1e-3 / cpu_m:.1f}x by CPU time)")
    for label, us in bench_codec(codec, 20_000):
        print(f"codec {label:16s}: {us:6.2f} us per call")
    print_positional(bench_positional(codec, 20_000, 5), 20_000, 5)


if __name__ == "__main__":
    main()
