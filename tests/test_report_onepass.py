"""``rtemu report`` reads jobs.csv and trace.json once: a cut last record is noted once, and
the worst cycle's window cut from the pass's bounded buffers equals the one cut from the whole
files (read again), also when the records are out of time order."""

from __future__ import annotations

import random
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from rtemu.cli import main
from rtemu.errors import TruncatedRecord
from rtemu.report import _window, html_data
from rtemu.report.html_data import load_run


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Short runs of shipped scenarios: no misses (paper-1ms), compute/blocked misses
    (host-only), a bus miss (can-1mbit)."""
    tmp = tmp_path_factory.mktemp("onepass")
    out = {}
    for name, seconds in (("paper-1ms", 0.3), ("host-only", 0.05), ("can-1mbit", 0.05)):
        out[name] = tmp / name
        assert main(["run", name, "--duration", str(seconds), "--quiet", "--out",
                     str(out[name])]) in (0, 1)
    return out


@pytest.fixture
def reads(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """How many times load_run opens jobs.csv and trace.json."""
    count = {"jobs.csv": 0, "trace.json": 0}
    job_rows, trace_events = html_data.job_rows, html_data.trace_events

    def counted_rows(path, *args):
        count["jobs.csv"] += 1
        return job_rows(path, *args)

    def counted_events(path):
        count["trace.json"] += 1
        return trace_events(path)

    monkeypatch.setattr(html_data, "job_rows", counted_rows)
    monkeypatch.setattr(html_data, "trace_events", counted_events)
    return count


def _cut_last_record(path: Path) -> None:
    data = path.read_bytes().rstrip(b"\n]").rstrip()
    last = data.rfind(b"\n") + 1
    path.write_bytes(data[: last + (len(data) - last) // 2])


def _copy(run: Path, tmp_path: Path) -> Path:
    out = tmp_path / run.name
    shutil.copytree(run, out)
    return out


def _same(a, b) -> None:
    assert a.worst == b.worst
    assert a.bus_frames == b.bus_frames
    for name in ("cycle", "node", "task", "joint", "release_ns", "start_ns", "finish_ns",
                 "cost_ns"):
        assert np.array_equal(getattr(a.jobs, name), getattr(b.jobs, name)), name
    assert a.responses == b.responses and np.array_equal(a.load, b.load)


def _reread(monkeypatch: pytest.MonkeyPatch, path: Path):
    # the window cut from the whole files read again: what the report did before one pass
    with monkeypatch.context() as m:
        m.setattr(_window.Candidate, "holds", lambda self, worst: False)
        return load_run(path)


@pytest.mark.parametrize("name", ["paper-1ms", "host-only", "can-1mbit"])
def test_each_file_is_read_once_and_the_window_is_the_whole_files(
        runs, name: str, reads, monkeypatch: pytest.MonkeyPatch) -> None:
    run = load_run(runs[name])
    assert reads == {"jobs.csv": 1, "trace.json": 1}
    assert run.worst is not None and len(run.jobs.cycle) and run.bus_frames
    whole = _reread(monkeypatch, runs[name])
    assert reads == {"jobs.csv": 4, "trace.json": 3}  # the check's own re-read
    _same(run, whole)


@pytest.mark.parametrize("name", ["paper-1ms", "host-only"])
@pytest.mark.parametrize("file", ["jobs.csv", "trace.json"])
def test_a_cut_record_is_noted_once(runs, name: str, file: str, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    run = _copy(runs[name], tmp_path)
    _cut_last_record(run / file)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        load_run(run)
    notes = [str(w.message) for w in seen if issubclass(w.category, TruncatedRecord)]
    assert len(notes) == 1 and notes[0].startswith(f"{run / file}: line "), notes
    assert main(["report", str(run)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert [ln for ln in err if "note:" in ln] == [f"rtemu: note: {notes[0]}"], err


def test_the_command_notes_a_cut_record_once(runs, tmp_path: Path) -> None:
    run = _copy(runs["paper-1ms"], tmp_path)
    for file in ("jobs.csv", "trace.json"):
        _cut_last_record(run / file)
    r = subprocess.run([sys.executable, "-m", "rtemu", "report", str(run)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    notes = [ln for ln in r.stderr.splitlines() if "note:" in ln]
    assert len(notes) == 2, r.stderr
    assert f"{run / 'jobs.csv'}: line " in notes[0] and "job row is cut off" in notes[0]
    assert f"{run / 'trace.json'}: line " in notes[1] and "trace event is cut off" in notes[1]


def test_rows_out_of_time_order_still_give_the_whole_files_window(
        runs, tmp_path: Path, reads, monkeypatch: pytest.MonkeyPatch) -> None:
    reread = {}
    for name in ("paper-1ms", "host-only"):
        run = _copy(runs[name], tmp_path)
        lines = (run / "jobs.csv").read_text().splitlines(keepends=True)
        body = lines[1:]
        random.Random(5).shuffle(body)
        (run / "jobs.csv").write_text(lines[0] + "".join(body))
        reads.update({"jobs.csv": 0, "trace.json": 0})
        got = load_run(run)
        reread[name] = reads["jobs.csv"] > 1
        _same(got, _reread(monkeypatch, run))
    # shuffled rows: the window's rows are all kept, or some were let go and the files are
    # read again; with these runs both happen
    assert sorted(reread.values()) == [False, True], reread
