"""Logs through python-can writers (read back, decoded with cantools) and mirrors."""

from __future__ import annotations

import can
import cantools
import pytest

from rtemu.bus import CanTiming, FrameCodec, Medium
from rtemu.bus.log import FrameLog
from rtemu.errors import BusError, DataFileError, InputError
from rtemu.resources import dbc_path


def _run_with_log(path, channel="logged"):
    codec = FrameCodec()
    with Medium(CanTiming(1_000_000), channel=channel, drop_prob=0.0) as m:
        m.log_to(path)
        host, dsp = m.bus("HOST"), m.bus("DSP1")
        sent = []
        for k in range(5):
            m.advance(k * 1_000_000)
            host.send(codec.encode("SYNC", {"cycle": k}))
            dsp.send(codec.encode("VOLT_J1", {"dac": 0.5 * k - 1.0, "cycle": k}))
            sent += [("SYNC", {"cycle": k}), ("VOLT_J1", {"dac": 0.5 * k - 1.0, "cycle": k})]
        m.advance_until_idle()
    return sent


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_log_round_trip_python_can_reader_and_cantools(tmp_path, suffix):
    path = tmp_path / f"frames{suffix}"
    sent = _run_with_log(path)
    frames = list(can.LogReader(str(path)))
    assert len(frames) == len(sent)
    db = cantools.database.load_file(str(dbc_path()))
    for k, (msg, (name, signals)) in enumerate(zip(frames, sent, strict=True)):
        decoded = db.decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)
        assert db.get_message_by_frame_id(msg.arbitration_id).name == name
        assert decoded == pytest.approx(signals, abs=0.0025)  # DAC step 10 V / 2048
        # emulated timestamps: SYNC completes 65 us into cycle k, VOLT_J1 85 us later
        expected = (k // 2) * 1e-3 + (65e-6 if k % 2 == 0 else 150e-6)
        assert msg.timestamp == pytest.approx(expected, abs=2e-6)


def test_log_without_suffix_is_candump_and_flushes(tmp_path):
    codec = FrameCodec()
    log = FrameLog(tmp_path / "plain", flush_every=1)
    assert log.path.suffix == ".log"
    with Medium(CanTiming(), channel="flushing") as m:
        m.add_listener(log)
        m.bus("a").send(codec.encode("SYNC", {"cycle": 3}))
        m.advance(1_000_000)
        text = log.path.read_text()  # flushed while the run is still going
        assert text.startswith("(0.000065) flushing 010#03")
    log.close()
    assert log.frames_written == 1


@pytest.mark.parametrize(
    ("name", "error", "match"),
    [("frames.xyz", InputError, "suffix"), ("missing/frames.log", DataFileError, "directory")],
)
def test_bad_log_paths(tmp_path, name, error, match):
    with pytest.raises(error, match=match):
        FrameLog(tmp_path / name)


def test_medium_flush_pushes_log_lines(tmp_path):
    path = tmp_path / "live.log"
    with Medium(CanTiming(), channel="live") as m:
        m.log_to(path)
        m.bus("a").send(can.Message(arbitration_id=0x10, is_extended_id=False, data=[7]))
        m.advance(1_000_000)
        m.flush()
        assert path.read_text() == "(0.000065) live 010#07 R\n"  # R: received on the bus


def test_mirror_to_python_can_virtual():
    codec = FrameCodec()
    with can.Bus(interface="virtual", channel="mirror-test") as watcher:
        with Medium(CanTiming(), channel="mirrored") as m:
            m.mirror_to("virtual", "mirror-test")
            m.bus("a").send(codec.encode("SYNC", {"cycle": 9}))
            m.bus("b").send(codec.encode("HB_HOST", {"state": 5}))
            m.advance(1_000_000)
        got = [watcher.recv(1.0), watcher.recv(1.0)]
    assert [(g.arbitration_id, bytes(g.data)) for g in got] == [(0x10, b"\x09"), (0x701, b"\x05")]


def test_mirror_that_cannot_start_fails_at_start():
    with Medium(CanTiming(), channel="no-mirror") as m:
        with pytest.raises(BusError, match="mirror: cannot open.*no-such-interface"):
            m.mirror_to("no-such-interface", "x")
        m.bus("a").send(can.Message(arbitration_id=1, is_extended_id=False))
        assert m.advance(1_000_000) == 1  # the run goes on without the mirror


def test_mirror_to_vcan0_when_the_kernel_has_it():
    try:
        probe = can.Bus(interface="socketcan", channel="vcan0")
    except Exception as exc:
        pytest.skip(f"SocketCAN vcan0 unavailable here: {exc}")
    probe.shutdown()
    with Medium(CanTiming(), channel="to-vcan") as m:
        m.mirror_to("socketcan", "vcan0")
        with can.Bus(interface="socketcan", channel="vcan0") as watcher:
            m.bus("a").send(can.Message(arbitration_id=0x10, is_extended_id=False, data=[1]))
            m.advance(1_000_000)
            assert watcher.recv(1.0).arbitration_id == 0x10


def test_candump_lines_same_as_python_can_writer(tmp_path, rng):
    # FrameLog writes candump lines itself (the constant parts built once per identifier):
    # the text must be python-can's CanutilsLogWriter's, flags, channels and stamps included.
    from types import SimpleNamespace

    msgs = []
    for _ in range(2000):
        fd = bool(rng.random() < 0.3)
        ext = bool(rng.random() < 0.4)
        n = int(rng.choice([0, 1, 8, 12, 64] if fd else [0, 1, 8]))
        msgs.append(can.Message(
            arbitration_id=int(rng.integers(1 << 29 if ext else 1 << 11)), is_extended_id=ext,
            data=rng.integers(0, 256, n).astype("uint8").tobytes(), is_fd=fd,
            bitrate_switch=fd and bool(rng.random() < 0.5),
            error_state_indicator=fd and bool(rng.random() < 0.5),
            is_rx=bool(rng.random() < 0.5), is_error_frame=bool(rng.random() < 0.05),
            is_remote_frame=not fd and bool(rng.random() < 0.05), check=False,
            channel=[None, "rtemu0", 0, "1"][int(rng.integers(4))],
            timestamp=[None, 0.0, float(rng.random() * 10), 1e-6 * int(rng.integers(100))][
                int(rng.integers(4))]))
    got_log = FrameLog(tmp_path / "got.log", channel="rtemu0")
    expected_log = can.CanutilsLogWriter(str(tmp_path / "expected.log"), channel="rtemu0")
    for msg in msgs:
        got_log(SimpleNamespace(msg=msg, dropped=False))
        expected_log.on_message_received(msg)
    got_log.close()
    expected_log.stop()
    got = (tmp_path / "got.log").read_text()
    expected = (tmp_path / "expected.log").read_text()
    assert got == expected


def test_candump_lines_held_until_written_out_then_all_on_disk(tmp_path):
    # a log on a medium reads the medium's journal, handed over every flush_every frames and
    # at flush() or close(); it formats candump lines in bulk when written out
    path = tmp_path / "held.log"
    codec = FrameCodec()
    with Medium(CanTiming(), channel="held") as m:
        m.log_to(path, flush_every=4)
        bus = m.bus("a")
        for k in range(6):
            bus.send(codec.encode("SYNC", {"cycle": k}))
            m.advance((k + 1) * 1_000_000)
        (log,) = m._logs
        assert log.frames_written == 4  # the last two wait in the medium's journal
        assert path.read_text().count("\n") == 4  # written out at 4 frames
        m.flush()
        lines = path.read_text().splitlines()
        assert len(lines) == 6
        assert lines[5] == "(0.005065) held 010#05 R"


def test_frame_log_tap_writes_what_the_listener_writes(tmp_path):
    from rtemu.bus import Delivery

    msgs = [can.Message(arbitration_id=0x100 + i, is_extended_id=i % 3 == 0,
                        data=bytes([i] * (i % 9)), timestamp=i * 1e-3, channel="rtemu0",
                        is_rx=True) for i in range(30)]
    by_call, by_tap = FrameLog(tmp_path / "call.log"), FrameLog(tmp_path / "tap.log")
    for i, msg in enumerate(msgs):
        dropped = i % 7 == 3
        by_call(Delivery(msg, "a", 0, 0, 0, 1, dropped))
        by_tap.tap(msg, "a", 0, 0, 0, 1, dropped)
    by_call.close()
    by_tap.close()
    got = (tmp_path / "tap.log").read_text()
    assert got == (tmp_path / "call.log").read_text() and len(got.splitlines()) == 30 - 4


def test_held_frame_layout_agrees_with_the_renderer():
    # log.py keeps its own copy of the bit split so that importing it does not load numba
    from rtemu.bus import log
    from rtemu.report import _format

    assert log._PAYLOAD_BITS == _format.PAYLOAD_BITS
