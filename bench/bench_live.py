"""Live timing across processes: `rtemu plant` and `rtemu run paper-1ms --live 1 --external plant`
(or examples/pd_controller.py) on one real bus; a markdown table of what the run directories say.

    python bench/bench_live.py                          # unixcan, in a fresh directory
    python bench/bench_live.py --bus socketcan:vcan0    # the same on a virtual SocketCAN bus
    python bench/bench_live.py --controller example     # the example controller instead

Figures: sampling release lateness (each process), voltage arrival at the plant after t_k per
joint and the round trip (encoder frame sent by the plant to voltage frame received by it), both
from the plant's frames.log, and CPU per cycle in each process. Timing is not asserted anywhere:
it depends on the machine and its load (the load average is printed with the table).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import can
import numpy as np

PERIOD_NS = 1_000_000
ENC_A, VOLT = 0x020, {0x030: 1, 0x031: 2, 0x032: 3}


def _rtemu(*args: str, log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "rtemu", *args], stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def _wait_for_plant(spec: str, timeout: float = 90.0) -> None:
    interface, _, channel = spec.partition(":")
    with can.Bus(interface=interface, channel=channel) as bus:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = bus.recv(0.5)
            if msg is not None and msg.arbitration_id == ENC_A:
                return
    raise SystemExit(f"no encoder frame from rtemu plant on {spec} within {timeout:g} s")


def _arrivals(log: Path) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """Per joint: voltage arrival after t_k (ns); and the round trips (ns), from the plant's
    frames.log (timestamps: the plant's instants, wall clock from its start)."""
    enc_at: dict[int, int] = {}
    after: dict[int, list[int]] = {j: [] for j in VOLT.values()}
    trips = []
    for msg in can.LogReader(str(log)):
        t = round(msg.timestamp * 1e9)
        if msg.arbitration_id == ENC_A:
            enc_at[t // PERIOD_NS] = t
        elif msg.arbitration_id in VOLT:
            joint = VOLT[msg.arbitration_id]
            counter = msg.data[2] % 16
            ref = t // PERIOD_NS
            k = ref - ((ref - counter) % 16)  # the latest cycle with this counter
            after[joint].append(t - k * PERIOD_NS)
            if k in enc_at:
                trips.append(t - enc_at[k])
    return {j: np.array(v) for j, v in after.items()}, np.array(trips)


def _us(a: np.ndarray) -> str:
    if a.size == 0:
        return "- / - / -"
    p50, p99, mx = np.percentile(a, 50), np.percentile(a, 99), a.max()
    return f"{p50 / 1e3:.0f} / {p99 / 1e3:.0f} / {mx / 1e3:.0f}"


def _lat(block: dict) -> str:
    r = block["release_lateness_ns"]
    fmt = lambda v: "-" if v is None else f"{v / 1e3:.0f}"  # noqa: E731
    return f"{fmt(r['p50_ns'])} / {fmt(r['p99_ns'])} / {fmt(r['max_ns'])}"


def _deadline_loop(n: int, spin_ns: int) -> int:
    # the deadline loop of rtemu.engine.rt without the engine: the floor of what pacing gives
    from rtemu.engine.rt import fine_timer_slack

    fine_timer_slack()  # as RealtimeEnvironment.run does
    lat = []
    t0, cpu = time.monotonic_ns(), time.process_time()
    for k in range(1, n + 1):
        target = t0 + k * PERIOD_NS
        while (rem := target - time.monotonic_ns()) > 0:
            if rem > spin_ns:
                time.sleep((rem - spin_ns) / 1e9)
        lat.append(time.monotonic_ns() - target)
    cpu = (time.process_time() - cpu) / n * 1e6
    p = np.percentile(lat, [50, 90, 99, 100]) / 1e3
    print(f"{n} deadlines of 1 ms, spin {spin_ns / 1e3:g} us, load average "
          f"{os.getloadavg()[0]:.1f}: lateness p50 {p[0]:.1f} us, p90 {p[1]:.1f} us, p99 "
          f"{p[2]:.1f} us, max {p[3]:.1f} us; CPU {cpu:.0f} us per deadline")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bus", help="INTERFACE:CHANNEL (default unixcan in a fresh directory)")
    ap.add_argument("--duration", type=float, default=10.0, help="controller seconds")
    ap.add_argument("--deadline-loop", type=int, metavar="N",
                    help="only time N bare 1 ms deadlines of the pacing loop (sleep, then spin "
                         "the last --spin-us), no rtemu, and print their lateness")
    ap.add_argument("--controller", choices=("rtemu", "example"), default="rtemu",
                    help="the emulated host and boards (default), or examples/pd_controller.py")
    ap.add_argument("--spin-us", type=float, default=80.0,
                    help="with --deadline-loop: spin this long before each deadline")
    args = ap.parse_args()
    if args.deadline_loop:
        return _deadline_loop(args.deadline_loop, int(args.spin_us * 1000))
    work = Path(tempfile.mkdtemp(prefix="rtemu-bench-live-"))
    chan = None
    spec = args.bus
    if spec is None:
        chan = tempfile.mkdtemp(prefix="rbl", dir="/tmp")
        spec = f"unixcan:{chan}"
    plant = _rtemu("plant", "--bus", spec, "--duration", str(args.duration + 120), "--out",
                   str(work / "plant"), "--quiet", log=work / "plant.txt")
    try:
        _wait_for_plant(spec)
        if args.controller == "example":
            example = Path(__file__).parents[1] / "examples" / "pd_controller.py"
            ctl = subprocess.Popen([sys.executable, str(example), "--bus", spec, "--duration",
                                    str(args.duration), "--move", "0.05"],
                                   stdout=open(work / "ctl.txt", "w"), stderr=subprocess.STDOUT)
            _, _, usage = os.wait4(ctl.pid, 0)
            example_cpu = (usage.ru_utime + usage.ru_stime) / (args.duration * 1000) * 1e6
        else:
            ctl = _rtemu("run", "paper-1ms", "--live", "1", "--external", "plant", "--bus",
                         spec, "--duration", str(args.duration), "--out", str(work / "ctl"),
                         "--quiet", log=work / "ctl.txt")
            ctl.wait(args.duration + 300)
        plant.send_signal(signal.SIGINT)
        plant.wait(60)
    finally:
        if plant.poll() is None:
            plant.kill()
        if chan is not None:
            shutil.rmtree(chan, ignore_errors=True)
    p = json.loads((work / "plant" / "summary.json").read_text())
    if args.controller == "example":  # no run directory: its CPU (start-up included)
        c = {"live": {"release_lateness_ns": {"p50_ns": None, "p99_ns": None, "max_ns": None},
                      "behind": {"cycles": "-"}, "cpu_per_cycle_us": example_cpu,
                      "plant_arms": {"count": "1 (after 100 answers)"}},
             "cycles": "-", "verdict": "-", "misses": "-"}
    else:
        c = json.loads((work / "ctl" / "summary.json").read_text())
    # the controller's cycles only: from its cycle 0 (its first voltage) on
    after, trips = _arrivals(work / "plant" / "frames.log")
    load = os.getloadavg()[0]
    name = "examples/pd_controller.py" if args.controller == "example" else "paper-1ms"
    print(f"bus {spec}, {name} controller for {args.duration:g} s, load average {load:.1f}, "
          f"run directories in {work}\n")
    print("| figure | plant process | controller process |")
    print("|---|---|---|")
    print(f"| sampling release lateness p50 / p99 / max (µs) | {_lat(p['live'])} | "
          f"{_lat(c['live'])} |")
    print(f"| cycles behind the wall clock (> {p['live']['behind']['slack_ns'] / 1e3:.0f} µs) | "
          f"{p['live']['behind']['cycles']} of {p['cycles']} | "
          f"{c['live']['behind']['cycles']} of {c['cycles']} |")
    print(f"| CPU per cycle (µs) | {p['live']['cpu_per_cycle_us']:.0f} | "
          f"{c['live']['cpu_per_cycle_us']:.0f} |")
    for j, a in after.items():
        print(f"| voltage J{j} arrival at the plant after t_k, p50 / p99 / max (µs) | "
              f"{_us(a)} ({a.size} frames) | |")
    print(f"| round trip, encoder frame out to voltage frame in, p50 / p99 / max (µs) | "
          f"{_us(trips)} | |")
    print(f"| plant's misses (late / lost) | {p['misses_by_cause'].get('late', 0)} / "
          f"{p['misses_by_cause']['lost']} | |")
    print(f"| controller verdict, misses | | {c['verdict']}, {c['misses']} |")
    events = [(e["cycle"], e["event"]) for e in p["live"]["safety_events"] if e["joint"] == 1]
    arms = [k for k, what in events if what == "rearm"]
    armed = "-"
    if arms:  # the share of cycles from the first arm to the end that the plant was armed
        rows = (work / "plant" / "plant_trace.csv").read_text().splitlines()[1:]
        braked = [int(r.rsplit(",", 1)[1]) & 1 for r in rows if r.count(",") > 3]
        span = braked[arms[0]:arms[0] + int(args.duration * 1e9 // PERIOD_NS)]
        armed = f"{100 * (1 - sum(span) / max(len(span), 1)):.1f} %"
    print(f"| plant's watchdog: trips / re-arms, armed share of the controller's cycles after "
          f"its first arm | {sum(1 for _, w in events if w == 'trip')} / {len(arms)}, "
          f"{armed} | PLANT_ARM sent: {c['live']['plant_arms']['count']} |")
    # the same controller in emulated time, in this process, for the CPU figure's scale
    from rtemu.engine.run import Emulation
    from rtemu.scenario import load_scenario, with_overrides

    emu = Emulation(with_overrides(load_scenario("paper-1ms"), duration_s=2.0))
    cpu = time.process_time()
    emu.run()
    cpu = (time.process_time() - cpu) / emu.cycles_done * 1e6
    print(f"| CPU per cycle of the whole computer emulated (plant, host, boards; no run "
          f"directory, no pacing), for scale (µs) | {cpu:.0f} | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
