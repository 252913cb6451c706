"""python-can's own tools, unchanged, on a ``unixcan`` bus: can.logger records what a test sends
(read back with can.LogReader, decoded by cantools with the shipped DBC), can.player replays
a log onto it, can.viewer and cantools monitor (in a private tmux server) show it."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import can
import cantools
import pytest

from rtemu.bus.unixcan import SUFFIX, UnixCanBus

DBC = Path(__file__).parent.parent / "scenarios" / "rtemu.dbc"


@pytest.fixture
def chan() -> Iterator[str]:
    path = tempfile.mkdtemp(prefix="uc-")
    yield path
    shutil.rmtree(path, ignore_errors=True)


def _wait_members(bus: UnixCanBus, n: int, proc: subprocess.Popen, limit: float = 60.0) -> None:
    end = time.monotonic() + limit
    while len(bus.peers) < n:
        assert proc.poll() is None, f"tool exited early: {proc.communicate()}"
        assert time.monotonic() < end, "the tool never joined the bus"
        time.sleep(0.02)


def _voltage_frames() -> list[can.Message]:
    db = cantools.database.load_file(DBC)
    frames = []
    for k, name in enumerate(["VOLT_J1", "VOLT_J2", "VOLT_J3"]):
        msg = db.get_message_by_name(name)
        data = msg.encode({"dac": 1.25 * (k + 1), "cycle": k + 10})
        frames.append(can.Message(arbitration_id=msg.frame_id, is_extended_id=False, data=data))
    return frames


def test_can_logger_records_and_cantools_decodes(chan: str, tmp_path: Path) -> None:
    log = tmp_path / "x.log"
    logger = subprocess.Popen(
        [sys.executable, "-m", "can.logger", "-i", "unixcan", "-c", chan, "-f", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with UnixCanBus(chan) as bus:
            _wait_members(bus, 1, logger)
            sent = _voltage_frames()
            for msg in sent:
                bus.send(msg)
            assert bus.tx_dropped == 0
            end = time.monotonic() + 60
            while bus.unread():  # until the logger has taken every frame
                assert time.monotonic() < end, "the logger never read the frames"
                time.sleep(0.01)
    finally:
        logger.send_signal(signal.SIGINT)
        out, err = logger.communicate(timeout=60)
    assert "Connected to UnixCanBus" in out, err
    got = list(can.LogReader(log))
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [
        (m.arbitration_id, bytes(m.data)) for m in sent]
    assert all(m.channel == chan for m in got)
    decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line",
                              str(DBC)], input=log.read_text(), capture_output=True, text=True,
                             timeout=60, check=True).stdout
    assert "VOLT_J1(dac: 1.25 V, cycle: 10)" in decoded
    assert "VOLT_J3(dac: 3.75 V, cycle: 12)" in decoded
    assert [n for n in os.listdir(chan) if n.endswith(SUFFIX)] == []  # the logger left cleanly


def test_can_player_replays_a_log_onto_it(chan: str, tmp_path: Path) -> None:
    log = tmp_path / "in.log"
    sent = _voltage_frames()
    with can.Logger(str(log)) as writer:
        for k, msg in enumerate(sent):
            msg.timestamp = 1.0 + k * 1e-3
            writer(msg)
    with UnixCanBus(chan) as watcher:
        got = subprocess.run([sys.executable, "-m", "can.player", "-i", "unixcan", "-c", chan,
                              str(log)], capture_output=True, text=True, timeout=120)
        assert got.returncode == 0, got.stderr
        frames = [watcher.recv(5.0) for _ in sent]
    assert [(m.arbitration_id, bytes(m.data)) for m in frames] == [
        (m.arbitration_id, bytes(m.data)) for m in sent]


@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")
@pytest.mark.parametrize("tool, shows", [
    (["-m", "can.viewer", "-i", "unixcan", "-c"], ["0x030", "CD 00 01"]),
    (["-m", "cantools", "monitor", "-i", "unixcan", str(DBC), "-c"], ["VOLT_J1", "dac: 1.0"]),
], ids=["can.viewer", "cantools-monitor"])
def test_terminal_tools_show_a_frame(chan: str, tool: list, shows: list) -> None:
    server = f"rtemu-uc-{os.getpid()}"  # a private tmux server, never the user's
    tmux = ["tmux", "-L", server]
    cmd = " ".join([sys.executable, *tool, chan])
    env = {**os.environ, "TERM": "xterm"}
    subprocess.run([*tmux, "new-session", "-d", "-s", "v", "-x", "150", "-y", "30", cmd],
                   check=True, env=env, timeout=60)
    try:
        with UnixCanBus(chan) as bus:
            end = time.monotonic() + 60
            while not bus.peers:
                assert time.monotonic() < end, f"{tool[1]} never joined the bus"
                time.sleep(0.05)
            bus.send(can.Message(arbitration_id=0x30, is_extended_id=False,
                                 data=b"\xcd\x00\x01"))
            screen = ""
            end = time.monotonic() + 30
            while not all(s in screen for s in shows) and time.monotonic() < end:
                time.sleep(0.1)
                screen = subprocess.run([*tmux, "capture-pane", "-p", "-t", "v"],
                                        capture_output=True, text=True, timeout=30).stdout
        assert all(s in screen for s in shows), screen
    finally:
        subprocess.run([*tmux, "kill-server"], capture_output=True, timeout=30)
