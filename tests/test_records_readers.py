"""Readers of damaged files say which file and line is bad; a cut last record is never
counted (issue 13)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from rtemu.cli import main
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, with_overrides

FRAME = "vcan0 030#0102030405060708 R"


def _err_line(capsys) -> str:
    err = [ln for ln in capsys.readouterr().err.splitlines() if "note:" not in ln]
    assert len(err) == 1, err
    return err[0]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("readers") / "run"
    Emulation(with_overrides(load_scenario("host-only"), duration_s=0.05), out=out).run()
    return out


@pytest.fixture
def copy(run_dir: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(run_dir, out)
    return out


def test_a_cut_last_frame_is_not_counted_by_stats_or_replay(tmp_path: Path, capsys) -> None:
    path = tmp_path / "cut.log"
    path.write_text(f"(0.001000) {FRAME}\n(0.002000) {FRAME}\n(0.003000) vcan0 030#0102")
    assert main(["bus", "stats", str(path)]) == 0
    got = capsys.readouterr()
    assert "frames 2," in got.out and "line 3: the last frame is cut off" in got.err
    assert main(["bus", "replay", str(path), "--interface", "virtual", "--channel", "cut"]) == 0
    assert "replayed 2 frames" in capsys.readouterr().out
    assert main(["bus", "decode", str(path)]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2


@pytest.mark.parametrize("cmd", [["stats"], ["decode"],
                                 ["replay", "--interface", "virtual", "--channel", "bad"]])
def test_a_mistyped_frame_is_one_line_naming_file_and_line(tmp_path: Path, capsys,
                                                           cmd: list[str]) -> None:
    path = tmp_path / "bad.log"
    path.write_text(f"(0.001000) {FRAME}\n(0.0x2) {FRAME}\n(0.003000) {FRAME}\n")
    assert main(["bus", cmd[0], str(path), *cmd[1:]]) == 1
    line = _err_line(capsys)
    assert f"{path}: line 2:" in line and "0.0x2" in line


def test_bus_load_of_two_frames_is_never_above_100_percent(tmp_path: Path, capsys) -> None:
    # two 8-byte frames 10 us apart at 1 Mbit/s (each takes ~135 us): the old figure was
    # 270 us of frames over a 145 us window, 186 %
    path = tmp_path / "two.log"
    path.write_text(f"(0.001000) {FRAME}\n(0.001010) vcan0 031#0102030405060708 R\n")
    assert main(["bus", "stats", str(path)]) == 0
    out = capsys.readouterr().out
    load = float(out.split("bus load ")[1].split(" %")[0])
    assert load <= 100.0
    assert "load of a burst" in out and "1 frame(s) start before the previous one ends" in out


def test_stats_over_a_long_log_has_no_burst_note(run_dir: Path, capsys) -> None:
    assert main(["bus", "stats", str(run_dir / "frames.log"), "--bitrate", "1e9"]) == 0
    out = capsys.readouterr().out
    assert "note:" not in out and "bus load" in out


@pytest.mark.parametrize("name, text, where", [
    ("misses.jsonl", '{"cycle": "x"}\n', "line 1: cycle: expected int, found 'x'"),
    ("misses.jsonl", "[1, 2]\n", "line 1: expected a JSON object"),
    ("misses.jsonl", "{not json\n", "line 1: not valid JSON"),
    ("summary.json", "[1]", "expected a JSON object, found list"),
    ("summary.json", '{"a": ', "line 1: not valid JSON"),
    ("summary.json", b"\xff\xfe", "expected UTF-8 JSON"),
])
def test_rtemu_log_names_the_damaged_file_and_line(copy: Path, capsys, name: str,
                                                   text: str | bytes, where: str) -> None:
    path = copy / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert main(["log", "summary", str(copy)]) == 1
    line = _err_line(capsys)
    assert line.startswith("rtemu log: error: ") and f"{path}: " in line and where in line


def test_a_cut_miss_record_is_ignored_with_a_note(copy: Path, capsys) -> None:
    path = copy / "misses.jsonl"
    records = path.read_text().splitlines()
    path.write_text("\n".join(records[:3]) + "\n" + records[3][:20])
    assert main(["log", "misses", str(copy), "--limit", "0"]) == 0
    got = capsys.readouterr()
    assert "3 of 3 misses match" in got.out and "line 4: the last miss record" in got.err


@pytest.mark.parametrize("name, edit, where", [
    ("jobs.csv", lambda t: t.replace("\n1,", "\nx,", 1), "cycle: expected an integer, found 'x'"),
    ("jobs.csv", lambda t: "cycle,node\n" + t.split("\n", 1)[1], "line 1: missing column(s)"),
    ("jobs.csv", lambda t: t.replace("\n1,", "\n1,2,", 1), "expected 11 fields, found 12"),
    ("trace.json", lambda t: t.replace("},\n{", "},,\n{", 1), "line 2: not valid JSON"),
    ("summary.json", lambda t: json.dumps({**json.loads(t), "nodes": [1]}),
     "nodes: expected dict, found [1]"),
    ("summary.json", lambda t: json.dumps({**json.loads(t), "joints": {"1": 2}}),
     "joints.1: expected an object"),
])
def test_rtemu_report_names_the_damaged_file_and_line(copy: Path, capsys, name: str, edit,
                                                      where: str) -> None:
    path = copy / name
    path.write_text(edit(path.read_text()))
    assert main(["report", str(copy)]) == 1
    line = _err_line(capsys)
    assert line.startswith("rtemu report: error: ") and str(path) in line and where in line
    assert name == "summary.json" or f"{path}: line " in line


def test_rtemu_report_reads_a_trace_cut_mid_event(copy: Path, capsys) -> None:
    path = copy / "trace.json"
    text = path.read_text().rstrip().removesuffix("]").rstrip()
    path.write_text(text[: text.rfind("\n") + 30])
    assert main(["report", str(copy)]) == 0
    assert "the last trace event is cut off" in capsys.readouterr().err
