"""``rtemu log summary|misses``: counts, filters and tables over a run's miss log."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rtemu.cli import main
from rtemu.cli.log import filter_misses

RECORDS = [
    {"cycle": c, "node": n, "task": t, "joint": j, "release_ns": c * 1_000_000,
     "deadline_ns": c * 1_000_000 + 1_000_000, "finish_ns": f, "lateness_ns": late,
     "cause": cause}
    for c, n, t, j, f, late, cause in [
        (3, "dsp1", "j1", 1, 4_000_500, 500, "bus"),
        (7, "dsp2", "j2", 2, 8_020_000, 20_000, "compute"),
        (9, "dsp2", "j2", 2, None, None, "lost"),
        (12, "host", "host", None, 13_000_100, 100, "blocked"),
    ]
]


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    (tmp_path / "misses.jsonl").write_text("".join(json.dumps(r) + "\n" for r in RECORDS))
    (tmp_path / "summary.json").write_text(json.dumps(
        {"scenario": "x", "cycles": 20, "complete": False}))
    return tmp_path


def test_summary_counts_worst_first_last(run_dir: Path, capsys) -> None:
    assert main(["log", "summary", str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert "INCOMPLETE" in out
    assert "4 deadline misses" in out
    assert "by node: dsp1 1, dsp2 2, host 1" in out
    assert "by cause: blocked 1, bus 1, compute 1, lost 1" in out
    assert "worst lateness: 20.000 us (cycle 7, dsp2/j2, cause compute)" in out
    assert "first miss: cycle 3" in out and "last miss: cycle 12" in out


@pytest.mark.parametrize(("kw", "cycles"), [
    ({"node": "dsp2"}, [7, 9]),
    ({"task": "host"}, [12]),
    ({"cause": "bus"}, [3]),
    ({"cycles": (7, 12)}, [7, 9]),
    ({"cycles": (None, 8)}, [3, 7]),
    ({"node": "dsp2", "cause": "lost"}, [9]),
])
def test_filters(kw, cycles) -> None:
    assert [r["cycle"] for r in filter_misses(RECORDS, **kw)] == cycles


def test_misses_table_and_limit(run_dir: Path, capsys) -> None:
    assert main(["log", "misses", str(run_dir), "--node", "dsp2", "--limit", "1"]) == 0
    out = capsys.readouterr().out
    assert "2 of 4 misses match; showing the first 1" in out
    assert "compute" in out and "lost" not in out


def test_not_a_run_directory(tmp_path: Path, capsys) -> None:
    assert main(["log", "summary", str(tmp_path)]) == 1  # bad input
    assert "no misses.jsonl" in capsys.readouterr().err


def test_bad_cycles_argument(run_dir: Path) -> None:
    with pytest.raises(SystemExit):
        main(["log", "misses", str(run_dir), "--cycles", "abc"])


def test_on_a_real_run(tmp_path: Path, capsys) -> None:
    assert main(["run", "can-1mbit", "--duration", "0.03", "--out", str(tmp_path),
                 "--quiet"]) == 1
    capsys.readouterr()
    assert main(["log", "misses", str(tmp_path), "--cause", "bus"]) == 0
    out = capsys.readouterr().out
    assert "misses match" in out and " bus" in out
