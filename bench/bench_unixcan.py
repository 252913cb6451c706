"""The ``unixcan`` bus against python-can's ``virtual``: one-way latency and round trip at 1 ms
pacing, and throughput, in the same run.

Run as ``python bench/bench_unixcan.py [--frames N] [--burst N]``. ``virtual`` exists only
inside one process, so its peer is a thread; ``unixcan`` is measured with its peer as a thread
of the same process and as a separate process (its purpose). Latency: the sender stamps
``time.monotonic_ns()`` (one clock for every process of the machine) into the frame and the
receiver subtracts it on arrival. Round trip: the peer echoes each frame under another id.
Throughput: the sender sends ``--burst`` frames back to back and the peer counts them; lost
frames are counted. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

import can
import numpy as np

PING, PONG, STOP = 0x100, 0x101, 0x7FF


def _wait_peers(bus: can.BusABC, n: int = 1) -> None:
    if hasattr(bus, "peers"):
        while len(bus.peers) < n:
            time.sleep(0.005)


def peer(interface: str, channel: str, role: str, report: list | None = None) -> None:
    """The far member: ``sink`` records one-way latencies, ``echo`` answers, ``count`` counts."""
    bus = can.Bus(interface=interface, channel=channel)
    lat, n = [], 0
    if report is None:
        print("ready", flush=True)
    _wait_peers(bus)
    while True:
        msg = bus.recv(10.0)
        if msg is None or msg.arbitration_id == STOP:
            break
        if role == "sink":
            lat.append(time.monotonic_ns() - int.from_bytes(msg.data, "little"))
        elif role == "echo":
            bus.send(can.Message(arbitration_id=PONG, is_extended_id=False, data=msg.data))
        else:
            n += 1
    bus.shutdown()
    out = {"lat": lat, "n": n}
    if report is not None:
        report.append(out)
    else:
        print(json.dumps(out), flush=True)


def _pace(t_next: int) -> None:
    while (left := t_next - time.monotonic_ns()) > 200_000:
        time.sleep((left - 200_000) / 1e9)
    while time.monotonic_ns() < t_next:
        pass


def measure(interface: str, placement: str, role: str, frames: int) -> dict:
    """Run one role against a peer in a thread or a process; return its figures."""
    channel = tempfile.mkdtemp(prefix="ucb-") if interface == "unixcan" else f"bench-{role}"
    report: list = []
    if placement == "thread":
        worker = threading.Thread(target=peer, args=(interface, channel, role, report))
        worker.start()
        time.sleep(0.05)
    else:
        proc = subprocess.Popen([sys.executable, __file__, "--peer", interface, channel, role],
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
    bus = can.Bus(interface=interface, channel=channel)
    _wait_peers(bus)
    time.sleep(0.05)
    rtt = []
    t0 = time.monotonic_ns()
    for k in range(frames):
        if role != "count":
            _pace(t0 + k * 1_000_000)
        stamp = time.monotonic_ns()
        bus.send(can.Message(arbitration_id=PING, is_extended_id=False,
                             data=stamp.to_bytes(8, "little")))
        if role == "echo":
            reply = bus.recv(1.0)
            if reply is not None:
                rtt.append(time.monotonic_ns() - stamp)
    elapsed = (time.monotonic_ns() - t0) / 1e9
    bus.send(can.Message(arbitration_id=STOP, is_extended_id=False))
    dropped = getattr(bus, "tx_dropped", 0)
    bus.shutdown()
    if placement == "thread":
        worker.join(30)
        out = report[0]
    else:
        out = json.loads(proc.stdout.readline())
        proc.wait(30)
    out.update(rtt=rtt, elapsed=elapsed, dropped=dropped)
    return out


def _us(values: list, q: float) -> str:
    return f"{np.percentile(values, q) / 1e3:.0f}" if values else "-"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=2000, help="frames at 1 ms pacing per test")
    p.add_argument("--burst", type=int, default=50000, help="frames sent back to back")
    p.add_argument("--peer", nargs=3, metavar=("INTERFACE", "CHANNEL", "ROLE"),
                   help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.peer:
        peer(*a.peer)
        return 0
    print(f"frames at 1 ms: {a.frames}, burst: {a.burst}, python-can {can.__version__}, "
          f"{os.cpu_count()} cores\n")
    print("| bus | peer | one way p50 / p99 (us) | round trip p50 / p99 (us) | replies "
          "| burst frames/s | burst received / lost |")
    print("|---|---|---|---|---|---|---|")
    for interface, placement in [("virtual", "thread"), ("unixcan", "thread"),
                                 ("unixcan", "process")]:
        one = measure(interface, placement, "sink", a.frames)
        rt = measure(interface, placement, "echo", a.frames)
        burst = measure(interface, placement, "count", a.burst)
        rate = burst["n"] / burst["elapsed"]
        print(f"| {interface} | {placement} | {_us(one['lat'], 50)} / {_us(one['lat'], 99)} "
              f"| {_us(rt['rtt'], 50)} / {_us(rt['rtt'], 99)} | {len(rt['rtt'])}/{a.frames} "
              f"| {rate:,.0f} | {burst['n']} / {a.burst - burst['n']} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
