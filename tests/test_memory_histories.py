"""The engine's in-memory histories stay bounded in a run's length, and the figures drawn from
them are what the whole histories gave: bus load per window, processor busy per window."""

from __future__ import annotations

import csv
from collections import defaultdict

import numpy as np
import pytest

from rtemu.bus.stats import StatsCollector
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, with_overrides


def _run(tmp_path, name: str, duration: float):
    s = with_overrides(load_scenario("paper-1ms"), duration_s=duration)
    emu = Emulation(s, out=tmp_path / name)
    return emu, emu.run()


@pytest.fixture(scope="module")
def long_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("hist"), "run", 1.2)


def test_bus_windows_are_settled_and_the_loads_unchanged(long_run, tmp_path, monkeypatch):
    emu, summary = long_run
    n = summary["cycles"]
    st = emu.bus_stats
    assert st.window_first > 0  # windows were settled during the run ...
    assert len(emu.medium._stats.busy) < n // 2  # ... and the open ones are a few
    # the same run with nothing settled (the whole per-window list, as before)
    monkeypatch.setattr(StatsCollector, "settle", lambda self, before_ns: self.fold())
    emu2, whole = _run(tmp_path, "whole", 1.2)
    assert emu2.bus_stats.window_first == 0
    loads = emu2.bus_stats.window_load[:n]
    assert summary["bus"]["load_mean"] == sum(loads) / n  # bit for bit
    assert summary["bus"]["load_max"] == max(loads)
    assert summary["bus"] == whole["bus"]


def test_processor_busy_is_bounded_and_the_utilization_exact(long_run):
    emu, summary = long_run
    n, period = summary["cycles"], summary["period_ns"]
    busy: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(n + 2, dtype=np.int64))
    with open(emu.out / "jobs.csv", newline="") as f:
        for row in csv.DictReader(f):
            start, finish = int(row["start_ns"]), int(row["finish_ns"])
            b = busy[row["node"]]
            while start < finish:  # split at the window edges, as the processor does
                edge = (start // period + 1) * period
                end = min(finish, edge)
                b[start // period] += end - start
                start = end
    for name, proc in emu.processors.items():
        b = busy[name][:n]
        mean, peak = summary["nodes"][name]["utilization_mean"], \
            summary["nodes"][name]["utilization_max"]
        assert mean == int(b.sum()) / (n * period)
        assert peak == int(b.max()) / period
        assert len(proc.busy_ns) <= 3  # the open window and what the last job reached
        assert proc.busy_first >= n - 2


def test_collector_settle_equals_the_whole_list():
    # serial frames (as on a medium), settled now and then: the figures over the first n
    # windows equal those of the whole per-window list
    rng = np.random.default_rng(5)
    whole, part = StatsCollector(1000), StatsCollector(1000)
    t = 0
    for _ in range(3000):
        t += int(rng.integers(0, 1500))
        end = t + int(rng.integers(1, 2500))
        rec = (int(rng.integers(0, 4)), t - 10, t, end, False)
        whole.pending.append(rec)
        part.pending.append(rec)
        if rng.random() < 0.02:
            part.settle(t)
        t = end
    a, b = whole.snapshot(t), part.snapshot(t)
    assert b.window_first > 0 and a.window_first == 0
    for n in (b.window_first, b.window_first + 3, len(a.window_load) + 5):
        loads = a.window_load[:n]
        assert b.load_over(n) == (sum(loads), max(loads, default=0.0))
    assert b.peak_window_load == a.peak_window_load
    with pytest.raises(ValueError):
        b.load_over(b.window_first - 1)
    with pytest.raises(RuntimeError):
        part.pending.append((1, 0, 0, 10, False))  # before the settled windows
        part.fold()
