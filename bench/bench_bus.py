"""Bus benchmark: delivered frames per wall second through rtemu's medium (five nodes, the
3-joint 1 ms cycle) against python-can's ``virtual`` interface carrying the same traffic; and
the frame codec (fast path vs cantools).

Run: ``python bench/bench_bus.py [--cycles N] [--repeat R]``. Prints ratios, not timings alone.
"""

from __future__ import annotations

import argparse
import time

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=3000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    codec = FrameCodec()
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


if __name__ == "__main__":
    main()
