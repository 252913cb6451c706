"""``rtemu report`` streams its inputs: its memory does not grow with the run's length, and the
figures it draws from the streams are those of the whole files."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import numpy as np
import pytest

from rtemu.report._stream import percentiles, trace_events
from rtemu.report.html_data import load_run


def _peak_rss(cmd: list[str]) -> int:
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    err = proc.stderr.read().decode() if proc.stderr else ""
    assert os.waitstatus_to_exitcode(status) == 0, err
    return usage.ru_maxrss * 1024


def _run(out, duration: float) -> None:
    r = subprocess.run([sys.executable, "-m", "rtemu", "run", "--duration", str(duration),
                        "--quiet", "--out", str(out)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    _run(tmp / "short", 0.5)
    _run(tmp / "long", 5.0)
    return tmp / "short", tmp / "long"


def test_report_memory_is_flat_in_the_run_length(runs) -> None:
    short, long = runs
    assert (long / "trace.json").stat().st_size > 5 * (short / "trace.json").stat().st_size
    rss = [_peak_rss([sys.executable, "-m", "rtemu", "report", str(d)]) for d in runs]
    # the whole-file reader of before: 85 MB at 0.5 s, 99 MB at 3 s, 131 MB at 6 s
    assert rss[1] < 1.10 * rss[0], [r / 1e6 for r in rss]
    assert (long / "report.html").stat().st_size > 10_000


def test_streamed_figures_equal_the_whole_files(runs) -> None:
    _, long = runs
    run = load_run(long)
    with open(long / "jobs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    by_task: dict = {}
    for r in rows:
        by_task.setdefault((r["node"], r["task"]), []).append(
            int(r["finish_ns"]) - int(r["release_ns"]))
    assert set(by_task) == set(run.responses)
    for key, resp in by_task.items():
        assert sum(run.responses[key].values()) == len(resp)
        got = percentiles(run.responses[key], [0, 25, 50, 99, 100])
        assert got == pytest.approx(np.percentile(resp, [0, 25, 50, 99, 100]), abs=1e-6)
    # the bus load series: per period, from every frame of the trace
    T = run.period_ns
    frames = [e for e in trace_events(long / "trace.json")
              if e.get("ph") == "X" and e.get("tid") == 5]  # the bus track (after 4 nodes)
    from rtemu.report.html_data import LOAD_BINS

    W = run.load_bin_ns
    assert W == T * -(-(run.summary["cycles"] + 1) // LOAD_BINS) and len(run.load) <= LOAD_BINS
    busy = np.zeros(len(run.load), dtype=np.int64)
    for e in frames:
        a = round(e["ts"] * 1000)
        b = a + round(e["dur"] * 1000)
        while a < b:
            edge = min(b, (a // W + 1) * W)
            busy[a // W] += edge - a
            a = edge
    assert np.array_equal(run.load, busy / W)
    # the worst cycle's window only
    wc = run.worst
    assert wc is not None and len(run.jobs.cycle) < 100 and len(run.bus_frames) < 200
    assert wc.cycle in set(run.jobs.cycle.tolist())


@pytest.mark.parametrize("seed", range(5))
def test_percentiles_of_counts_equal_numpy(seed) -> None:
    rng = np.random.default_rng(seed)
    values = rng.integers(0, 50, int(rng.integers(1, 400)))
    counts: dict[int, int] = {}
    for v in values.tolist():
        counts[v] = counts.get(v, 0) + 1
    qs = [0, 1, 25, 50, 75, 99, 100]
    assert percentiles(counts, qs) == pytest.approx(np.percentile(values, qs), abs=1e-9)


def test_a_cut_last_line_of_the_trace_is_left_out_and_an_inner_one_named(tmp_path) -> None:
    from rtemu.errors import DataFileError

    good = '[\n{"ph":"M","name":"x"},\n{"ph":"X","name":"a","ts":1,"dur":2}'
    (tmp_path / "cut.json").write_text(good + ',\n{"ph":"X","na')
    assert [e["name"] for e in trace_events(tmp_path / "cut.json")] == ["x", "a"]
    (tmp_path / "bad.json").write_text('[\n{"ph":"M",oops},\n{"ph":"X","name":"a"}\n]\n')
    with pytest.raises(DataFileError, match="line 2"):
        list(trace_events(tmp_path / "bad.json"))
