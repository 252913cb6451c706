"""CAN FD for real: frame lengths against the ISO 11898-1:2015 bit layout (reference/hardware.md
4.4), the codec sends FD frames with bit-rate switching under `bus.timing = "canfd"`, a run
logs them as FD (python-can reads them back so) and they are shorter on the bus by what the bit
layout predicts."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtemu.bus.frame import (
    FD_LENGTHS,
    fd_bitstream,
    fd_stuff_count_field,
    frame_bits,
    frame_phase_bits,
    stuff_positions,
)
from rtemu.bus.timing import CanFdTiming, CanTiming
from rtemu.engine.frames import Codec
from rtemu.scenario import load_scenario

# reference/hardware.md 4.4: CAN FD worst-case bits, intermission included
STD_WORST = {0: 67, 8: 147, 12: 187, 16: 227, 20: 272, 24: 312, 32: 392, 48: 552, 64: 712}
STD_NONE = {0: 62, 8: 126, 12: 158, 16: 190, 20: 227, 24: 259, 32: 323, 48: 451, 64: 579}
EXT_WORST = {0: 91, 8: 171, 12: 211, 16: 251, 20: 296, 24: 336, 32: 416, 48: 576, 64: 736}


def _fd(n: int, ext: bool = False, data: bytes | None = None) -> can.Message:
    return can.Message(arbitration_id=0x1ABCDE if ext else 0x123, is_extended_id=ext,
                       is_fd=True, bitrate_switch=True,
                       data=bytes(n) if data is None else data)


@pytest.mark.parametrize("n", sorted(STD_WORST))
def test_fd_lengths_follow_the_bit_layout(n: int) -> None:
    worst = frame_phase_bits(_fd(n), stuffing="worst")
    assert worst.total == STD_WORST[n]
    assert worst.arbitration == 33  # SOF..BRS 17 + 4 stuff bits, ACK/EOF/IFS 12
    assert frame_bits(_fd(n), stuffing="none") == STD_NONE[n]
    assert frame_bits(_fd(n, ext=True), stuffing="worst") == EXT_WORST[n]
    assert frame_phase_bits(_fd(n, ext=True), stuffing="worst").arbitration == 56


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(FD_LENGTHS).flatmap(lambda n: st.binary(min_size=n, max_size=n)),
       st.booleans())
def test_exact_fd_length_is_the_real_bit_stream(data: bytes, ext: bool) -> None:
    msg = _fd(len(data), ext, data)
    stream = fd_bitstream(msg.arbitration_id, ext, True, False, data)
    crc_field = 28 if len(data) <= 16 else 33  # stuff count, CRC, delimiter, fixed stuff bits
    region = (41 if ext else 22) + 8 * len(data)
    header = stream[:len(stream) - (crc_field - 1)]
    # the dynamic stuff bits of SOF..data, then the CRC field (its delimiter is recessive)
    assert len(_unstuffed(header)) == region
    assert len(header) - region == len(stuff_positions(_unstuffed(header)))
    exact = frame_bits(msg, stuffing="exact")
    assert exact == len(stream) + 1 + 12  # + CRC delimiter, ACK 2, EOF 7, intermission 3
    assert frame_bits(msg, stuffing="none") <= exact <= frame_bits(msg, stuffing="worst")
    # the fixed stuff bits: one before the stuff count and every 4 bits after, each the
    # complement of the bit before it
    tail = stream[len(header) - 1:]
    for i in range(1, len(tail), 5):
        assert tail[i] != tail[i - 1]
    count = tail[2:6]
    assert count == fd_stuff_count_field(len(header) - region)


def _unstuffed(stuffed: str) -> str:
    """Remove the dynamic stuff bits (the one after every five equal bits)."""
    out, run, last = [], 0, None
    skip = False
    for ch in stuffed:
        if skip:
            skip, run, last = False, 1, ch
            continue
        out.append(ch)
        run = run + 1 if ch == last else 1
        last = ch
        if run == 5:
            skip = True
    return "".join(out)


def test_fd_stuff_count_is_gray_coded_with_parity() -> None:
    fields = [fd_stuff_count_field(n) for n in range(8)]
    assert fields[:4] == ["0000", "0011", "0110", "0101"]
    assert len(set(fields)) == 8 and all(f.count("1") % 2 == 0 for f in fields)


def test_fd_time_splits_the_phases() -> None:
    timing = CanFdTiming(1_000_000, 5_000_000, "worst")
    for n in (3, 8, 16, 64):
        bits = frame_phase_bits(_fd(n), stuffing="worst")
        assert timing.frame_ns(_fd(n)) == bits.arbitration * 1000 + bits.data * 200
    classic = can.Message(arbitration_id=0x30, is_extended_id=False, data=bytes(3))
    # a 3-byte voltage frame: 85 bits classic, 33 nominal + 64 data bits as FD
    assert CanTiming(1_000_000).frame_ns(classic) == 85_000
    assert timing.frame_ns(_fd(3)) == 33_000 + 64 * 200


def test_codec_sends_fd_frames_only_under_canfd() -> None:
    fd = load_scenario("canfd-6joint")
    classic = dataclasses.replace(fd, bus=dataclasses.replace(fd.bus, timing="can"))
    c_fd, c_classic = Codec(fd), Codec(classic)
    enc = c_fd.encoder_msgs(3, [1, -2, 3, -4, 5, -6])
    assert [(m.arbitration_id, len(m.data), m.is_fd, m.bitrate_switch) for m in enc] == \
        [(0x22, 16, True, True)]
    assert c_fd.decode(enc[0])[2] == {f"enc_{j}": v for j, v in
                                      zip(range(1, 7), [1, -2, 3, -4, 5, -6], strict=True)} | \
        {"cycle": 3}
    for msg in (c_fd.sync_msg(1), c_fd.voltage_msg(1, 4, 1.0), c_fd.setpoint_msg(1, 2, 0.1, 0),
                c_fd.status_msg(5, 10), c_fd.heartbeat_msg("DSP6")):
        assert msg.is_fd and msg.bitrate_switch and msg.dlc == len(msg.data)
    old = c_classic.encoder_msgs(3, [1, -2, 3, -4, 5, -6])
    assert [m.arbitration_id for m in old] == [0x20, 0x21]
    assert not any(m.is_fd for m in (*old, c_classic.sync_msg(1), c_classic.status_msg(5, 0)))


def _run(scenario: Path | str, out: Path) -> dict:
    done = subprocess.run([sys.executable, "-m", "rtemu", "run", str(scenario), "--duration",
                           "0.05", "--out", str(out)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode in (0, 1), done.stderr
    return json.loads((out / "summary.json").read_text())


def test_a_canfd_run_logs_fd_frames_shorter_by_the_bit_layout(tmp_path: Path) -> None:
    src = load_scenario("canfd-6joint").path.read_text()
    classic_file = tmp_path / "classic.toml"
    classic_file.write_text(src.replace('timing = "canfd"', 'timing = "can"'))
    runs = {}
    for kind, scenario, timing in (
            ("fd", "canfd-6joint", CanFdTiming(1_000_000, 5_000_000, "worst")),
            ("classic", classic_file, CanTiming(1_000_000, "worst"))):
        summary = _run(scenario, tmp_path / kind)
        frames = list(can.LogReader(str(tmp_path / kind / "frames.log")))
        busy = summary["bus"]["load_mean"] * 50 * 1_000_000
        # the medium's busy time is exactly the bit layout's length of every logged frame
        assert busy == pytest.approx(sum(timing.frame_ns(m) for m in frames), rel=1e-9)
        runs[kind] = (frames, busy)
    fd_frames, fd_busy = runs["fd"]
    classic_frames, classic_busy = runs["classic"]
    assert fd_frames and all(m.is_fd and m.bitrate_switch for m in fd_frames)
    assert not any(m.is_fd for m in classic_frames)
    assert {m.arbitration_id for m in fd_frames if len(m.data) == 16} == {0x22}
    assert 0x20 not in {m.arbitration_id for m in fd_frames}
    # each voltage frame: 85 us on classic CAN, 33 + 64 / 5 = 45.8 us as FD
    fd_volt = [m for m in fd_frames if 0x30 <= m.arbitration_id <= 0x35]
    assert CanFdTiming(1_000_000, 5_000_000).frame_ns(fd_volt[0]) == 45_800
    # classic CAN at 1 Mbit/s is saturated by this work (the backlog grows); FD is not
    assert classic_busy > 0.99 * 50_000_000 and fd_busy < 0.8 * classic_busy
    for m in fd_volt:  # each FD frame shorter than its classic twin by the layout's amount
        twin = can.Message(arbitration_id=m.arbitration_id, is_extended_id=False,
                           data=m.data)
        bits = frame_phase_bits(m, stuffing="worst")
        assert CanTiming(1_000_000).frame_ns(twin) - \
            CanFdTiming(1_000_000, 5_000_000).frame_ns(m) == \
            (frame_bits(twin) - bits.arbitration) * 1000 - bits.data * 200
