"""A run killed with SIGKILL at a random instant leaves every log readable up to its last
flushed record, and no reader shows its summary as a verdict (issue 13)."""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import can
import pytest

from rtemu.bus.logstats import read_log
from rtemu.cli import main
from rtemu.errors import TruncatedRecord
from rtemu.report._stream import job_rows, trace_events
from rtemu.report.html_data import JOB_COLUMNS, load_run
from rtemu.report.records import read_misses, read_summary
from rtemu.report.tables import summary_verdict, verdict_line

#: kills per test run (each a fresh `rtemu run` subprocess); the instants are seeded
KILLS = 3
SEED = 20261218


def _start(out: Path, scenario: str = "paper-1ms") -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "rtemu", "run", scenario, "--duration", "60", "--out",
         str(out), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_start(out: Path, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "summary.json").exists() and (out / "trace.json").exists():
            return
        time.sleep(0.05)
    raise AssertionError(f"the run did not start: {proc.communicate()}")


def _python_can_frames(path: Path) -> list[can.Message]:
    """python-can's own reader over the complete lines (a cut last line is the one record a
    kill can leave half-written; rtemu's reader drops it with a note)."""
    text = path.read_bytes()
    whole = text[: text.rfind(b"\n") + 1]
    trimmed = path.with_name("whole-lines" + path.suffix)
    trimmed.write_bytes(whole)
    return [m for m in can.LogReader(str(trimmed)) if not m.is_error_frame]


def _read_back(out: Path, notes: list | None = None) -> dict:
    summary = read_summary(out)
    assert summary["complete"] is False
    assert summary["verdict"] is None and summary["state"] == "running"
    assert summary_verdict(summary) is None
    assert "NO VERDICT" in verdict_line(summary)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always", TruncatedRecord)
        misses = read_misses(out)
        run = load_run(out)  # jobs.csv and trace.json, as the report reads them
        # the report streams and keeps only the worst cycle's window: count with its readers
        jobs = sum(1 for _ in job_rows(out / "jobs.csv", JOB_COLUMNS))
        events = sum(1 for _ in trace_events(out / "trace.json"))
        frames = read_log(out / "frames.log")
    if notes is not None:
        notes += [str(n.message) for n in seen if issubclass(n.category, TruncatedRecord)]
    assert len(frames) == len(_python_can_frames(out / "frames.log"))
    assert all(len(m.data) in (1, 3, 6, 8) for m in frames)  # the database's lengths
    assert run.summary == summary
    return {"misses": len(misses), "jobs": jobs, "frames": len(frames), "bus_spans": events}


@pytest.mark.parametrize("k", range(KILLS))
def test_sigkill_at_a_random_instant_leaves_readable_logs(tmp_path: Path, k: int, capsys
                                                          ) -> None:
    delay = random.Random(SEED + k).uniform(0.0, 2.5)
    out = tmp_path / "run"
    proc = _start(out)
    try:
        _wait_for_start(out, proc)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGKILL
    got = _read_back(out)
    # the readers on the command line: no verdict, no traceback
    assert main(["log", "summary", str(out)]) == 0
    text = capsys.readouterr()
    assert "no verdict" in text.out and "Traceback" not in text.err
    assert main(["report", str(out)]) == 0
    html = (out / "report.html").read_text()
    assert "No verdict" in html and "Verdict: meets" not in html
    assert main(["bus", "stats", str(out / "frames.log")]) == 0
    assert f"frames {got['frames']}," in capsys.readouterr().out
    print(f"kill {k} after {delay:.2f} s: {got}")


def test_cut_records_are_ignored_with_a_note(tmp_path: Path) -> None:
    # what a kill mid-write leaves, made on purpose: every log cut inside its last record
    # (host-only misses its deadlines, so misses.jsonl has records too)
    out = tmp_path / "run"
    proc = _start(out, "host-only")
    try:
        _wait_for_start(out, proc)
        deadline = time.monotonic() + 120
        while (out / "jobs.csv").stat().st_size < 50_000 and time.monotonic() < deadline:
            time.sleep(0.1)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        proc.kill()
    before = _read_back(out)
    for name in ("jobs.csv", "trace.json", "frames.log", "misses.jsonl"):
        path = out / name
        data = path.read_bytes()
        assert data.strip(), name
        whole = data[: data.rfind(b"\n") + 1]  # a kill may already have cut the last one
        last = whole.rstrip(b"\n").rfind(b"\n") + 1
        path.write_bytes(whole[: last + (len(whole) - last) // 2])
    notes: list[str] = []
    after = _read_back(out, notes)
    cut = {n.split(":")[0] for n in notes}
    assert cut == {str(out / n) for n in ("jobs.csv", "trace.json", "frames.log",
                                          "misses.jsonl")}
    # exactly the cut record is left out, nothing else
    assert after["jobs"] == before["jobs"] - 1
    assert after["misses"] == before["misses"] - 1
    assert after["frames"] == before["frames"] - 1
    assert after["bus_spans"] <= before["bus_spans"]  # trace events (a line may hold several)
    assert main(["bus", "replay", str(out / "frames.log"), "--interface", "virtual",
                 "--channel", "records-kill"]) == 0
