"""Run-directory paths: safe names, a reused directory, frame logs in every format the README
documents (issue 13)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rtemu.cli import main
from rtemu.report.records import read_summary, safe_file_name

BOARDS = "".join(f"[[board]]\njoints = [{j}]\n" for j in (1, 2, 3))


def _scenario(tmp_path: Path, name: str, extra: str = "") -> Path:
    path = tmp_path / "s.toml"
    path.write_text(f"name = {name!r}\nperiod_us = 1000\nduration_s = 0.02\nseed = 3\n"
                    + BOARDS + extra)
    return path


@pytest.mark.parametrize("name, expected", [
    ("../../x", "x"), ("/etc/passwd", "etc_passwd"), ("..", "scenario"), ("", "scenario"),
    ("a b/c\\d", "a_b_c_d"), ("-rf", "rf"), ("paper-1ms", "paper-1ms"), ("é", "scenario"),
    (".hidden", "hidden"), ("x" * 300, "x" * 100),
])
def test_safe_file_name(name: str, expected: str) -> None:
    got = safe_file_name(name)
    assert got == expected
    assert "/" not in got and got not in (".", "..")


@pytest.mark.parametrize("name", ["../../x", "/tmp/rtemu-abs"])
def test_a_scenario_name_never_writes_outside_runs(tmp_path: Path, name: str) -> None:
    work = tmp_path / "work"
    work.mkdir()
    path = _scenario(tmp_path, name)
    got = subprocess.run([sys.executable, "-m", "rtemu", "run", str(path), "--quiet"],
                         cwd=work, capture_output=True, text=True, timeout=300)
    assert got.returncode == 0, got.stderr
    made = [p for p in work.rglob("summary.json")]
    assert made == [work / "runs" / f"{safe_file_name(name)}-3" / "summary.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml", "work"]
    assert read_summary(made[0].parent)["scenario"] == name  # the name itself is kept


def test_a_reused_run_directory_holds_only_the_new_run(tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    first = _scenario(tmp_path, "a", '[bus]\nlog = "frames.asc"\n')
    assert main(["run", str(first), "--out", str(out), "--quiet"]) == 0
    assert main(["report", str(out)]) == 0
    assert (out / "frames.asc").is_file() and (out / "report.html").is_file()
    second = _scenario(tmp_path, "b")
    capsys.readouterr()
    assert main(["run", str(second), "--out", str(out), "--quiet"]) == 0
    assert "replaced the previous run" in capsys.readouterr().err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["frames.log", "jobs.csv", "misses.jsonl", "summary.json", "trace.json"]
    assert read_summary(out)["scenario"] == "b"


def test_a_directory_with_other_files_is_refused_unless_forced(tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    path = _scenario(tmp_path, "a")
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err and "notes.txt" in err
    assert "--force" in err and sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert main(["run", str(path), "--out", str(out), "--quiet", "--force"]) == 0
    assert (out / "notes.txt").read_text() == "mine" and (out / "summary.json").is_file()
    (tmp_path / "file").write_text("")
    assert main(["run", str(path), "--out", str(tmp_path / "file"), "--quiet"]) == 1


@pytest.mark.parametrize("log", ["frames.asc", "frames.blf", "frames.csv", "my.log"])
def test_report_accepts_every_frame_log_format(tmp_path: Path, log: str) -> None:
    out = tmp_path / "o"
    path = _scenario(tmp_path, "a", f'[bus]\nlog = "{log}"\n')
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert main(["report", str(out)]) == 0
    assert "Verdict: meets" in (out / "report.html").read_text()
    assert main(["bus", "stats", str(out / log)]) == 0
