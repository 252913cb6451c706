"""Running sweeps as a user does: the same rows on 1 or 2 processes and on Dask, rows equal to a
standalone `rtemu run`, resume after an interrupted sweep, and failing points as error rows."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rtemu.sweep import PointTask, load_sweep, run_point, run_sweep

SMALL = """\
base = "paper-1ms"
duration_s = 0.05
[grid]
"identification.structure" = ["arma", "varmax"]
bus = ["backplane", "can"]

[variants.bus.backplane]
bus = { timing = "backplane" }

[variants.bus.can]
bus = { timing = "can", bitrate = 1000000 }
"""
#: columns that depend on the wall clock or the directory, not on the scenario
VOLATILE = {"wall_s", "cpu_s", "run_dir"}


def _sweep(out: Path, sweep: Path, *args: str, check: bool = True
           ) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "rtemu", "sweep", str(sweep), "--out", str(out),
                           *args], capture_output=True, text=True, timeout=300)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def _rows(out: Path) -> list[dict]:
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The small sweep file and its uninterrupted --jobs 1 run."""
    d = tmp_path_factory.mktemp("sweep")
    path = d / "small.toml"
    path.write_text(SMALL, encoding="utf-8")
    _sweep(d / "jobs1", path, "--jobs", "1")
    return path, d / "jobs1"


def test_outputs_of_a_sweep(small: tuple[Path, Path]) -> None:
    import pandas as pd

    _, out = small
    csv = pd.read_csv(out / "results.csv")
    lines = pd.read_json(out / "results.jsonl", lines=True)
    assert len(csv) == len(lines) == 4
    for col in ["point", "identification.structure", "bus", "verdict", "misses",
                "misses_compute", "misses_bus", "chain_us_j1", "bound_us_j3", "util_max_dsp2",
                "util_max_host", "rms_mrad_j2", "loss_j1", "wall_s", "error"]:
        assert col in csv.columns, col
    assert list(csv["point"]) == list(lines["point"])
    assert set(csv["verdict"]) <= {"meets", "misses"}
    assert (out / "budget_map.png").stat().st_size > 10_000
    assert json.loads((out / "sweep.json").read_text())["finished"] is True


def test_rows_are_the_same_on_two_processes_and_on_dask(small: tuple[Path, Path],
                                                        tmp_path: Path) -> None:
    path, jobs1 = small
    _sweep(tmp_path / "jobs2", path, "--jobs", "2", "--keep-runs")
    _sweep(tmp_path / "dask", path, "--dask", "local", "--jobs", "2")
    expected = _rows(jobs1)
    assert _rows(tmp_path / "jobs2") == expected
    assert _rows(tmp_path / "dask") == expected
    # --keep-runs: each point's run directory, whose summary is the row's
    for row in expected:
        summary = json.loads((tmp_path / "jobs2" / "runs" / row["point"] / "summary.json")
                             .read_text())
        assert summary["misses"] == row["misses"] and summary["complete"] is True
    assert not (jobs1 / "runs").exists()


def test_a_row_equals_a_standalone_run_of_its_point(small: tuple[Path, Path],
                                                    tmp_path: Path) -> None:
    _, out = small
    row = next(r for r in _rows(out) if r["bus"] == "can" and
               r["identification.structure"] == "varmax")
    point = out / "points" / f"{row['point']}.toml"
    proc = subprocess.run([sys.executable, "-m", "rtemu", "run", str(point), "--json", "--out",
                           str(tmp_path / "run"), "--quiet"], capture_output=True, text=True,
                          timeout=300)
    summary = json.loads(proc.stdout)
    assert row["verdict"] == summary["verdict"]
    assert row["misses"] == summary["misses"]
    for cause, n in summary["misses_by_cause"].items():
        assert row[f"misses_{cause}"] == n
    assert row["worst_chain_us"] * 1000 == summary["worst_chain_ns"]
    for j, d in summary["joints"].items():
        assert row[f"chain_us_j{j}"] * 1000 == d["worst_chain_ns"]


def test_resume_after_a_kill_runs_only_the_missing_points(small: tuple[Path, Path],
                                                          tmp_path: Path) -> None:
    path, full = small
    # a directory of this sweep in the other mode is refused, and nothing in it changes
    out = tmp_path / "static"
    out.mkdir()
    manifest = json.loads((full / "sweep.json").read_text())
    (out / "sweep.json").write_text(json.dumps({**manifest, "mode": "static"}))
    (out / "results.jsonl").write_text("")
    proc = _sweep(out, path, "--resume", check=False)
    assert proc.returncode == 1 and "static" in proc.stderr  # bad input, not usage
    assert sorted(p.name for p in out.iterdir()) == ["results.jsonl", "sweep.json"]
    # what SIGKILL leaves: two rows flushed, a torn third line, no csv
    out = tmp_path / "resumed"
    out.mkdir()
    for name in ("sweep.json", "results.jsonl"):
        (out / name).write_text((full / name).read_text())
    lines = (full / "results.jsonl").read_text().splitlines(keepends=True)
    (out / "results.jsonl").write_text("".join(lines[:2]) + lines[2][:20])
    proc = _sweep(out, path, "--resume", "--jobs", "1")
    assert "(2 run now, 2 reused)" in proc.stdout
    assert _rows(out) == _rows(full)


def test_ctrl_c_leaves_valid_results_and_resume_completes_them(small: tuple[Path, Path],
                                                               tmp_path: Path) -> None:
    path, full = small
    longer = tmp_path / "longer.toml"
    longer.write_text(path.read_text().replace("duration_s = 0.05", "duration_s = 0.25")
                      .replace('"varmax"]', '"varmax", "marma", "harmax"]'))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "rtemu", "sweep", str(longer), "--out",
                             str(out), "--jobs", "1"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    jsonl = out / "results.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if jsonl.exists() and jsonl.read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    done = _rows(out)
    assert 1 <= len(done) < 8
    assert len((out / "results.csv").read_text().splitlines()) == len(done) + 1
    resumed = _sweep(out, longer, "--resume", "--jobs", "1")
    assert f"({8 - len(done)} run now, {len(done)} reused)" in resumed.stdout
    rows = _rows(out)
    assert len(rows) == 8 and all(r["verdict"] in ("meets", "misses") for r in rows)
    # the points of the small sweep have the same key here only if equal: none is (duration)
    assert not {r["point"] for r in rows} & {r["point"] for r in _rows(full)}


def failing_point(task: PointTask) -> dict:
    """A point function whose worker raises for the VARMAX points (outside run_point)."""
    if task.raw["identification"]["structure"] == "varmax":
        raise RuntimeError("injected failure")
    return run_point(task)


def test_a_worker_that_raises_gives_an_error_row_and_the_others_finish(
        small: tuple[Path, Path], tmp_path: Path) -> None:
    path, _ = small
    result = run_sweep(load_sweep(path), tmp_path / "out", jobs=2, point_fn=failing_point,
                       draw=False, stderr=None)
    assert result.complete and len(result.rows) == 4 and result.errors == 2
    by_structure = {(r["identification.structure"], r["bus"]): r for r in result.rows}
    for (structure, _), r in by_structure.items():
        if structure == "varmax":
            assert r["verdict"] == "error" and "injected failure" in r["error"]
        else:
            assert r["verdict"] in ("meets", "misses")
    assert len(_rows(tmp_path / "out")) == 4


def test_run_point_turns_an_exception_into_an_error_row() -> None:
    row = run_point(PointTask("k", {"period_us": "fast"}, "nowhere.toml"))
    assert row["verdict"] == "error" and "period_us" in row["error"]
    assert row["wall_s"] >= 0


def test_rtemu_report_understands_a_sweep_directory(small: tuple[Path, Path]) -> None:
    _, out = small
    (out / "budget_map.png").unlink()
    proc = subprocess.run([sys.executable, "-m", "rtemu", "report", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "4 of 4 points" in proc.stdout
    assert (out / "budget_map.png").is_file()
    page = (out / "report.html").read_text()
    assert "data:image/png;base64," in page and page.count("<tr>") == 5


def dying_point(task: PointTask) -> dict:
    """A point function whose worker process dies (as a crash would) on one point."""
    if (task.raw["identification"]["structure"], task.raw["bus"]["timing"]) == ("varmax",
                                                                                "can"):
        os._exit(3)
    return run_point(task)


def test_a_worker_that_dies_costs_only_its_own_point(small: tuple[Path, Path],
                                                     tmp_path: Path) -> None:
    path, full = small
    result = run_sweep(load_sweep(path), tmp_path / "out", jobs=2, point_fn=dying_point,
                       draw=False, stderr=None)
    expected = {(r["identification.structure"], r["bus"]): r for r in _rows(full)}
    assert result.complete and len(result.rows) == 4
    for r in result.rows:
        which = (r["identification.structure"], r["bus"])
        if which == ("varmax", "can"):
            assert r["verdict"] == "error" and "worker process died" in r["error"]
        else:
            got = {k: v for k, v in r.items() if k not in VOLATILE}
            assert got == expected[which]
