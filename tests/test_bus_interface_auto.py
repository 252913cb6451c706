"""``can.Bus(interface="rtemu", channel=NEW)`` as python-can's ``virtual``: the medium is created
on first use with the timing python-can's arguments name, follows the wall clock, and is freed
when its last node leaves; used as a python-can user would (scripts, config file, env vars)."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import can
import pytest

from rtemu.bus import CanFdTiming, CanTiming, IdealTiming, Medium, get_medium
from rtemu.bus.medium import open_media
from rtemu.errors import BusError


def _msg(ident: int, n: int = 8, **kw: object) -> can.Message:
    return can.Message(arbitration_id=ident, is_extended_id=False, data=bytes(n), **kw)


@pytest.mark.parametrize("kwargs, timing", [
    ({}, IdealTiming),
    ({"bitrate": 500_000}, CanTiming),
    ({"bitrate": 500_000, "data_bitrate": 2_000_000}, CanFdTiming),
])
def test_first_bus_creates_the_medium_with_that_timing(kwargs: dict, timing: type) -> None:
    with can.Bus(interface="rtemu", channel="auto-t", **kwargs) as a:
        medium = get_medium("auto-t")
        assert isinstance(medium.timing, timing)
        assert a.follows_wall_clock and a.medium is medium
        with can.Bus(interface="rtemu", channel="auto-t") as b:  # joins, no timing given
            assert b.medium is medium
            a.send(_msg(0x123))
            got = b.recv(timeout=5.0)
        assert got.arbitration_id == 0x123 and got.is_rx and got.channel == "auto-t"
    assert "auto-t" not in [m.channel for m in open_media()]  # freed with its last node


def test_two_buses_in_a_script_as_with_virtual() -> None:
    a = can.Bus(interface="rtemu", channel="script", bitrate=1_000_000)
    b = can.Bus(interface="rtemu", channel="script", receive_own_messages=True)
    try:
        before = time.time()
        a.send(_msg(0x10, 8))
        got = b.recv(timeout=5.0)
        # a wall timestamp, at least one frame time (worst-case 8-byte frame, 1 Mbit/s) later
        assert got.timestamp - before >= CanTiming(1_000_000).frame_ns(_msg(0x10, 8)) / 1e9
        assert got.timestamp <= time.time()
        b.send(_msg(0x20, 1))
        assert a.recv(timeout=5.0).arbitration_id == 0x20
        own = b.recv(timeout=5.0)
        assert own.arbitration_id == 0x20 and not own.is_rx
        assert a.recv(timeout=0.05) is None and b.recv(timeout=0) is None
    finally:
        a.shutdown()
        b.shutdown()
    assert "script" not in [m.channel for m in open_media()]


def test_frames_are_arbitrated_by_identifier() -> None:
    with can.Bus(interface="rtemu", channel="arb", bitrate=10_000) as a, \
            can.Bus(interface="rtemu", channel="arb") as b, \
            can.Bus(interface="rtemu", channel="arb") as rx:
        done = []
        a.medium.add_listener(done.append)
        a.send(_msg(0x300))  # takes the idle bus (13.5 ms on the wire at 10 kbit/s)
        a.send(_msg(0x200))
        b.send(_msg(0x100))  # queued while 0x300 is on the wire: beats 0x200
        got = [rx.recv(timeout=5.0).arbitration_id for _ in range(3)]
    assert got == [d.msg.arbitration_id for d in done]
    # the rule, whatever the machine's pauses: when a frame started, no frame already queued
    # and started later had a lower identifier
    for d in done:
        assert not [e for e in done if e.queued_ns <= d.start_ns < e.start_ns
                    and e.msg.arbitration_id < d.msg.arbitration_id]
    if done[2].queued_ns <= done[1].start_ns:  # both waited for 0x300 (the usual case)
        assert got == [0x300, 0x100, 0x200]


def test_recv_waits_for_the_next_completion_and_notifier_works() -> None:
    with can.Bus(interface="rtemu", channel="notify", bitrate=250_000) as a, \
            can.Bus(interface="rtemu", channel="notify") as b:
        reader = can.BufferedReader()
        notifier = can.Notifier(b, [reader], timeout=0.5)
        try:
            for i in range(5):
                a.send(_msg(i, 8))
            got = [reader.get_message(5.0) for _ in range(5)]
        finally:
            notifier.stop()
    assert [m.arbitration_id for m in got] == list(range(5))
    gaps = [q.timestamp - p.timestamp for p, q in itertools.pairwise(got)]
    frame_s = CanTiming(250_000).frame_ns(_msg(0, 8)) / 1e9
    assert min(gaps) >= frame_s - 1e-6  # one frame at a time on the emulated wire


def test_send_periodic_on_an_auto_medium() -> None:
    with can.Bus(interface="rtemu", channel="periodic") as a, \
            can.Bus(interface="rtemu", channel="periodic") as b:
        task = a.send_periodic(_msg(0x55, 2), period=0.01)
        try:
            got = []
            end = time.monotonic() + 30
            while len(got) < 3 and time.monotonic() < end:
                if (m := b.recv(timeout=1.0)) is not None:
                    got.append(m)
        finally:
            task.stop()
    assert len(got) == 3 and all(m.arbitration_id == 0x55 for m in got)


def test_an_explicit_medium_does_not_follow_the_wall_clock() -> None:
    with Medium(CanTiming(1_000_000), channel="explicit") as medium, \
            can.Bus(interface="rtemu", channel="explicit", bitrate=1_000_000) as a, \
            can.Bus(interface="rtemu", channel="explicit") as b:
        assert not a.follows_wall_clock
        a.send(_msg(1))
        assert b.recv(timeout=0.05) is None  # nobody advanced it
        medium.advance(1_000_000)
        assert b.recv(timeout=0).arbitration_id == 1
    assert "explicit" not in [m.channel for m in open_media()]


@pytest.mark.parametrize("kwargs, message", [
    ({"data_bitrate": 2_000_000}, "data_bitrate=2000000: expected it with a bitrate"),
    ({"bitrate": -5}, "bitrate=-5"),
    ({"bitrate": 500_000, "fd": True}, "fd=True: expected a data_bitrate too"),
    ({"fd": False, "bitrate": 500_000, "data_bitrate": 2e6}, "fd=False with data_bitrate"),
])
def test_bad_timing_arguments(kwargs: dict, message: str) -> None:
    with pytest.raises(BusError, match=message):
        can.Bus(interface="rtemu", channel="bad-timing", **kwargs)
    assert "bad-timing" not in [m.channel for m in open_media()]


def test_joining_with_another_bitrate_is_an_error() -> None:
    with can.Bus(interface="rtemu", channel="rates", bitrate=500_000):
        with pytest.raises(BusError, match="channel 'rates': fd=True, but the medium's timing"):
            can.Bus(interface="rtemu", channel="rates", fd=True)
        with pytest.raises(BusError, match=r"channel 'rates': the medium's timing is "
                                           r"CanTiming\(bitrate=500000.*bitrate=250000"):
            can.Bus(interface="rtemu", channel="rates", bitrate=250_000)


_SCRIPT = """
    import can
    a, b = can.Bus(), can.Bus()   # python-can's configuration names interface rtemu
    a.send(can.Message(arbitration_id=0x42, is_extended_id=False, data=b"cfg"))
    m = b.recv(timeout=10.0)
    print(type(a).__module__, a.medium.timing, m.arbitration_id, bytes(m.data))
    a.shutdown(); b.shutdown()
"""


def _run(env: dict, cwd: Path) -> str:
    got = subprocess.run([sys.executable, "-c", textwrap.dedent(_SCRIPT)], env=env, cwd=cwd,
                         capture_output=True, text=True, timeout=120)
    assert got.returncode == 0, got.stderr
    return got.stdout.strip()


def _env(tmp_path: Path, **extra: str) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAN_")}
    return {**env, "HOME": str(tmp_path), **extra}


def test_a_python_can_config_file_names_rtemu(tmp_path: Path) -> None:
    (tmp_path / ".canrc").write_text("[default]\ninterface = rtemu\nchannel = cfg-bus\n"
                                     "bitrate = 500000\n")
    out = _run(_env(tmp_path), tmp_path)
    assert out == "rtemu.bus.interface CanTiming(bitrate=500000.0, stuffing='worst') 66 b'cfg'"


def test_environment_variables_name_rtemu(tmp_path: Path) -> None:
    out = _run(_env(tmp_path, CAN_INTERFACE="rtemu", CAN_CHANNEL="env-bus"), tmp_path)
    assert out == "rtemu.bus.interface IdealTiming() 66 b'cfg'"


def test_docstring_example() -> None:
    import doctest

    import rtemu.bus.interface

    assert doctest.testmod(rtemu.bus.interface).failed == 0
