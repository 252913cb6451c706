"""``rtemu bus dbc|decode|stats|rta|replay``."""

from __future__ import annotations

import can
import pytest

from rtemu.bus import CanTiming, FrameCodec, Medium
from rtemu.cli import main
from rtemu.resources import dbc_path


@pytest.fixture
def log_file(tmp_path):
    """A candump log of 10 cycles: SYNC, ENC_A and VOLT_J1 every 1 ms."""
    path = tmp_path / "frames.log"
    codec = FrameCodec()
    with Medium(CanTiming(1_000_000), channel="cli-log") as m:
        m.log_to(path)
        host, plant, dsp = m.bus("HOST"), m.bus("PLANT"), m.bus("DSP1")
        for k in range(10):
            m.advance(k * 1_000_000)
            host.send(codec.encode("SYNC", {"cycle": k}))
            plant.send(codec.encode("ENC_A", {"enc_1": k, "enc_2": -k, "enc_3": 0, "cycle": k}))
            m.advance(k * 1_000_000 + 400_000)
            dsp.send(codec.encode("VOLT_J1", {"dac": 2.5, "cycle": k}))
        m.advance_until_idle()
    return path


def test_dbc_out_and_summary(tmp_path, capsys):
    out = tmp_path / "copy.dbc"
    assert main(["bus", "dbc", "--out", str(out)]) == 0
    assert out.read_text() == dbc_path().read_text()
    assert main(["bus", "dbc", "--summary"]) == 0
    text = capsys.readouterr().out
    assert "VOLT_J1" in text and "0x030" in text and "DSP1" in text


def test_decode(log_file, capsys):
    assert main(["bus", "decode", str(log_file)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 30
    assert lines[0] == "(0.000065) cli-log 010#00 :: SYNC(cycle: 0)"
    assert lines[1].endswith(":: ENC_A(enc_1: 0 count, enc_2: 0 count, enc_3: 0 count, cycle: 0)")
    assert "VOLT_J1(dac: 2.5 V, cycle: 0)" in lines[2]


def test_decode_unknown_identifier(tmp_path, capsys):
    path = tmp_path / "odd.log"
    path.write_text("(0.000100) vcan0 010#05\n(0.000200) vcan0 7FF#01\n")
    assert main(["bus", "decode", str(path)]) == 1  # bad input
    err = capsys.readouterr().err
    assert "frame 1" in err and "0x7FF is not in the frame database" in err
    assert main(["bus", "decode", str(path), "--skip-unknown"]) == 0
    assert "7FF#01 :: unknown" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "match"),
    [(["bus", "decode", "missing.log"], "does not exist"),
     (["bus", "stats", "missing.log"], "does not exist"),
     (["bus", "decode", "{log}", "--dbc", "missing.dbc"], "does not exist")],
)
def test_bad_files(log_file, capsys, argv, match):
    argv = [a.replace("{log}", str(log_file)) for a in argv]
    assert main(argv) == 1  # bad input
    assert match in capsys.readouterr().err


def test_stats(log_file, capsys):
    assert main(["bus", "stats", str(log_file)]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith("0x")}
    assert rows["0x010"][1:3] == ["10", "1000"]  # count, mean period in us
    assert rows["0x030"][5] == "0"  # no period jitter
    # 10 x (65 + 135 + 85) us over 9.485 ms (first SOF to last end)
    assert "bus load 30.05 %" in out
    assert "longest busy period 200.0 us" in out  # SYNC + ENC_A back to back


def test_stats_of_an_fd_log(tmp_path, capsys):
    path = tmp_path / "fd.log"
    # candump FD syntax: ID##<flags><data>; flags 1 = bit-rate switch; 64 bytes each
    path.write_text("".join(f"({k * 0.001:.6f}) vcan0 123##1{'00' * 64}\n" for k in range(3)))
    assert main(["bus", "stats", str(path), "--data-bitrate", "4000000"]) == 0
    out = capsys.readouterr().out
    # worst case: 33 bits at 1 Mbit/s + 679 bits at 4 Mbit/s = 202.75 us per frame
    assert "frames 3" in out and "0x123" in out
    assert "longest busy period 202.8 us" in out


def test_stats_bad_bitrate(log_file):
    with pytest.raises(SystemExit) as info:
        main(["bus", "stats", str(log_file), "--bitrate", "0"])
    assert info.value.code == 2


def test_rta_layouts_and_exit_status(capsys):
    # every frame meets its period deadline, but the control chains (offset-aware: cycle 0
    # sends two sets of setpoints and every heartbeat) of joints 2 and 3 do not fit
    assert main(["bus", "rta", "--layout", "3joint"]) == 1
    out = capsys.readouterr().out
    assert "utilisation 0.8438: all deadlines met" in out
    assert main(["bus", "rta", "--layout", "6joint"]) == 1
    out = capsys.readouterr().out
    assert "DOES NOT FIT" in out and "unbounded" in out
    assert main(["bus", "rta", "--bitrate", "500000"]) == 1


def test_rta_of_a_dbc_file(capsys):
    # every message of the file: 6 joints, 6 boards' status and heartbeats, ENC_FD (as FD)
    assert main(["bus", "rta", str(dbc_path())]) == 1
    assert "utilisation 1.8482" in capsys.readouterr().out


def test_replay_onto_virtual(log_file, capsys):
    with can.Bus(interface="virtual", channel="replay-test") as watcher:
        assert main(["bus", "replay", str(log_file), "--interface", "virtual",
                     "--channel", "replay-test"]) == 0
        got = []
        while (m := watcher.recv(0.5)) is not None:
            got.append(m)
    assert len(got) == 30 and got[0].arbitration_id == 0x10
    assert "replayed 30 frames" in capsys.readouterr().out


def test_replay_to_missing_interface(log_file, capsys):
    assert main(["bus", "replay", str(log_file), "--interface", "nope", "--channel", "x"]) == 1
    assert "cannot open" in capsys.readouterr().err
