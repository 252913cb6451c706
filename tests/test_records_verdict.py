"""A verdict only from a finished run; checks before a run; exit codes and last lines
(issue 13)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rtemu.cli import main
from rtemu.engine.run import Emulation
from rtemu.errors import RunInterrupted
from rtemu.report.records import read_summary
from rtemu.report.tables import summary_verdict, verdict_line
from rtemu.scenario import load_scenario, with_overrides

BOARDS = "".join(f"[[board]]\njoints = [{j}]\n" for j in (1, 2, 3))


def _scenario(tmp_path: Path, body: str, name: str = "s") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\nperiod_us = 1000\nduration_s = 0.05\n' + body)
    return path


def _rtemu(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rtemu", *argv], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_the_summary_written_at_the_start_has_no_verdict(tmp_path: Path) -> None:
    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.02)
    emu = Emulation(s, out=tmp_path)
    try:
        first = emu.summary()
    finally:
        emu.close()
    assert first["verdict"] is None and first["state"] == "running"
    assert first["complete"] is False and summary_verdict(first) is None
    assert verdict_line(first).startswith("paper-1ms: NO VERDICT")


def test_an_interrupted_run_has_a_verdict_over_the_cycles_it_ran(tmp_path: Path) -> None:
    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.5)

    def stop(cycle: int, total: int) -> None:
        if cycle >= 200:
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted):
        Emulation(s, out=tmp_path, progress=stop, progress_every=100).run()
    got = read_summary(tmp_path)
    assert got["state"] == "interrupted" and got["complete"] is False
    assert got["verdict"] == "meets" and got["verdict_cycles"] == 200
    assert "first 200 of 500" in got["verdict_scope"]
    line = verdict_line(got)
    assert "MEETS" in line and "only the first 200 of 500 planned cycles" in line


def test_a_run_that_fails_has_no_verdict_and_says_so_last(tmp_path: Path, capsys,
                                                            monkeypatch) -> None:
    import rtemu.engine.run as run_mod

    real = run_mod.Emulation._sample

    def broken(self) -> None:
        if self.cycles_done == 7:
            raise KeyError("boom")
        real(self)

    monkeypatch.setattr(run_mod.Emulation, "_sample", broken)
    out = tmp_path / "run"
    assert main(["run", "paper-1ms", "--duration", "0.05", "--out", str(out), "--quiet"]) == 3
    got = capsys.readouterr()
    assert "MEETS" not in got.out and "MISSES" not in got.out
    last = got.err.strip().splitlines()[-1]
    assert last.startswith("rtemu run: FAILED after 7 of 50 cycles: KeyError") and \
        "no verdict" in last
    summary = read_summary(out)
    assert summary["state"] == "failed" and summary["verdict"] is None
    assert "KeyError" in summary["failure"]
    assert main(["log", "summary", str(out)]) == 0
    assert "no verdict" in capsys.readouterr().out


def test_a_summary_of_an_older_rtemu_without_state_is_no_verdict(tmp_path: Path, capsys
                                                                 ) -> None:
    # what a killed run left before: "meets" with complete false and cycles 0
    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.02)
    Emulation(s, out=tmp_path).run()
    summary = read_summary(tmp_path)
    for key in ("state", "verdict_cycles", "verdict_scope"):
        del summary[key]
    summary.update(complete=False, verdict="meets", cycles=0)
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert main(["log", "summary", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "no verdict" in out and "meets" not in out
    assert main(["report", str(tmp_path)]) == 0
    html = (tmp_path / "report.html").read_text()
    assert "No verdict" in html and "class='verdict meets'" not in html


@pytest.mark.parametrize("body, code", [
    # boards that only carry joints 4-6 (SP_J1's length was looked up: KeyError)
    ("[plant]\nactive_joints = [4, 5, 6]\n"
     + "".join(f"[[board]]\njoints = [{j}]\n" for j in (4, 5, 6)), 0),
    # a 1 us period on the backplane: the bus bounds no frame (KeyError 'ENC_A', found by
    # the scenario fuzzer)
    (BOARDS, 1),
])
def test_unusual_valid_scenarios_run_and_print_no_traceback(tmp_path: Path, body: str,
                                                             code: int) -> None:
    path = _scenario(tmp_path, body)
    if code == 1:
        path.write_text(path.read_text().replace("period_us = 1000", "period_us = 1")
                        .replace("duration_s = 0.05", "duration_s = 0.00002"))
    got = _rtemu("run", str(path), "--out", str(tmp_path / "o"), "--quiet")
    assert got.returncode == code, got.stderr
    assert "Traceback" not in got.stderr and "static budget" in got.stdout
    assert _rtemu("budget", str(path)).returncode == code


@pytest.mark.parametrize("body, key", [
    (BOARDS + "[plant.overrides]\nJm = 0\nmass = 0\n"
     "inertia = [[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]\n", "plant.overrides.Jm"),
    (BOARDS + '[plant]\ntrajectory = "file"\ntrajectory_file = "far.csv"\n',
     "plant.trajectory_file"),
    (BOARDS + '[bus.mirror]\ninterface = "no-such-interface"\nchannel = "x"\n', "bus.mirror"),
    (BOARDS + "[plant.overrides]\nmass = -1\n", "plant.overrides.mass"),
])
def test_what_can_be_checked_before_a_run_is_and_nothing_is_written(
        tmp_path: Path, body: str, key: str) -> None:
    (tmp_path / "far.csv").write_text("t_s,q1\n0,0\n0.02,5\n0.04,10\n")
    path = _scenario(tmp_path, body)
    out = tmp_path / "o"
    got = _rtemu("run", str(path), "--out", str(out), "--quiet")
    assert got.returncode == 1, got.stderr
    lines = got.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and f"{key}:" in lines[0], got.stderr
    assert "expected" in lines[0] and "found" in lines[0]
    assert not out.exists()


def test_an_interrupted_run_says_so_last_and_exits_130(tmp_path: Path) -> None:
    import signal
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rtemu", "run", "--duration", "60", "--out", str(out),
         "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # wait until a few progress steps are on disk
            jobs = out / "jobs.csv"
            if jobs.exists() and jobs.stat().st_size > 20_000:
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        text, _ = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, text
    lines = text.strip().splitlines()
    assert lines[0].startswith("paper-1ms: MEETS") and "only the first" in lines[0], text
    assert lines[-1].startswith("rtemu run: INTERRUPTED") and "over those" in lines[-1], text
    summary = read_summary(out)
    assert summary["state"] == "interrupted" and summary["verdict"] == "meets"
    assert 0 < summary["verdict_cycles"] == summary["cycles"] < summary["cycles_planned"]


@pytest.mark.parametrize("argv", [["run", "--live", "inf"], ["run", "--duration", "inf"],
                                  ["run", "--duration", "nan"], ["bus", "stats", "x.log",
                                                                 "--bitrate", "inf"]])
def test_non_finite_numbers_are_usage_errors(argv: list[str], capsys) -> None:
    # found by the CLI fuzzer: --live inf reached the pacing layer as NaN
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2 and "expected a finite number > 0" in capsys.readouterr().err
