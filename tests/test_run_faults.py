"""Bus fault injection and mirrors in a run; scenarios resolved from any directory."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import can

from rtemu.engine.run import Emulation
from rtemu.report.rundir import read_misses
from rtemu.scenario import load_scenario


def _variant(tmp_path: Path, name: str, bus_lines: str, duration: float = 0.05):
    text = (load_scenario("paper-1ms").path.read_text()
            .replace("duration_s = 2.0", f"duration_s = {duration}")
            .replace('log = "frames.log"', f'log = "frames.log"\n{bus_lines}'))
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_scenario(path)


def test_dropped_frames_are_lost_and_reproducible(tmp_path: Path) -> None:
    s = _variant(tmp_path, "drops", "drop_rate = 0.05")
    a = Emulation(s, out=tmp_path / "a").run()
    Emulation(s, out=tmp_path / "b").run()
    assert a["bus"]["dropped"] > 0
    misses = read_misses(tmp_path / "a")
    assert any(m["cause"] == "lost" and m["finish_ns"] is None for m in misses)
    assert (tmp_path / "a" / "misses.jsonl").read_bytes() == \
        (tmp_path / "b" / "misses.jsonl").read_bytes()


def test_mirror_copies_every_delivered_frame(tmp_path: Path) -> None:
    s = _variant(tmp_path, "mirror",
                 'mirror = { interface = "virtual", channel = "rtemu-test-mirror" }', 0.01)
    with can.Bus(interface="virtual", channel="rtemu-test-mirror") as watcher:
        summary = Emulation(s, out=tmp_path / "m").run()
        got = []
        while (msg := watcher.recv(timeout=0.2)) is not None:
            got.append(msg)
    assert len(got) == summary["bus"]["frames"]
    assert {m.arbitration_id for m in got} >= {0x10, 0x20, 0x30, 0x40}


def test_scenarios_resolve_from_any_directory(tmp_path: Path) -> None:
    got = subprocess.run([sys.executable, "-m", "rtemu", "scenarios"], cwd=tmp_path,
                         capture_output=True, text=True, check=True)
    lines = got.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["can-1mbit", "canfd-6joint", "host-only",
                                                   "ident-5ms", "paper-1ms", "paper-6joint",
                                                   "paper-stpp"]
    assert "(default)" in next(line for line in lines if line.startswith("paper-1ms"))
