"""The HTML run report: tables, images, the worst cycle, incomplete run directories, rendering."""

from __future__ import annotations

import base64
import csv
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from rtemu.cli import main
from rtemu.errors import DataFileError
from rtemu.report.html import write_report
from rtemu.report.html_data import REQUIRED_FILES, load_run, worst_cycle

PERIOD_NS = 1_000_000
NODES = {"host": ("i80386", ["host"]), "dsp1": ("upd77230", ["joint"]),
         "dsp2": ("upd77230", ["joint"])}


def build_run_dir(path: Path, *, cycles: int = 20, late_cycle: int | None = 7) -> Path:
    """Write summary.json, misses.jsonl, jobs.csv, frames.log and trace.json into ``path``.

    Cycle ``late_cycle`` has dsp2's voltage frame delayed on the bus past its deadline.
    """
    path.mkdir(parents=True, exist_ok=True)
    jobs, frames, misses = [], [], []
    for k in range(cycles):
        t0 = k * PERIOD_NS
        jobs.append((k, "host", "host", -1, t0, t0, t0 + 90_000, 40, 30, 0, 90_000))
        frames.append(("setpoints", t0 + 90_000, t0 + 200_000))
        for n, (node, joint) in enumerate((("dsp1", 1), ("dsp2", 2))):
            start = t0 + 200_000
            cost = 110_000 + 3_000 * n + (k % 5) * 1_000
            jobs.append((k, node, "joint", joint, t0, start, start + cost, 429, 269, 1, cost))
            end_q = start + cost
            busy = 150_000 if k == late_cycle and node == "dsp2" else 0
            f0 = end_q + 10_000 * n + busy
            f1 = f0 + 60_000 + (700_000 if k == late_cycle and node == "dsp2" else 0)
            frames.append((f"voltage_j{joint}", f0, f1))
            if f1 > t0 + PERIOD_NS:
                misses.append({"cycle": k, "node": node, "task": "joint", "joint": joint,
                               "release_ns": t0, "deadline_ns": t0 + PERIOD_NS,
                               "finish_ns": f1, "lateness_ns": f1 - t0 - PERIOD_NS,
                               "cause": "bus"})
    with (path / "jobs.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["cycle", "node", "task", "joint", "release_ns", "start_ns", "finish_ns",
                    "mul", "add", "div", "cost_ns"])
        w.writerows(jobs)
    (path / "misses.jsonl").write_text("".join(json.dumps(m) + "\n" for m in misses))
    (path / "frames.log").write_text("".join(
        f"({f1 / 1e9:.6f}) rtemu0 {0x100 + i % 16:03X}#0011223344556677\n"
        for i, (_, _, f1) in enumerate(frames)))
    events = [{"ph": "M", "name": "process_name", "pid": p, "args": {"name": n}}
              for p, n in enumerate(["host", "dsp1", "dsp2", "bus"])]
    events += [{"ph": "M", "name": "thread_name", "pid": p, "tid": 0, "args": {"name": n}}
               for p, n in enumerate(["host", "dsp1", "dsp2", "bus"])]
    pid = {"host": 0, "dsp1": 1, "dsp2": 2}
    for k, node, task, _j, _r, s, f, *_ in jobs:
        events.append({"ph": "X", "name": task, "pid": pid[node], "tid": 0, "ts": s / 1e3,
                       "dur": (f - s) / 1e3, "args": {"cycle": k}})
    for name, f0, f1 in frames:
        events.append({"ph": "X", "name": name, "pid": 3, "tid": 0, "ts": f0 / 1e3,
                       "dur": (f1 - f0) / 1e3})
    for m in misses:
        events.append({"ph": "i", "name": "deadline miss", "pid": 3, "tid": 0,
                       "ts": m["deadline_ns"] / 1e3, "s": "g"})
    (path / "trace.json").write_text(json.dumps({"traceEvents": events}))
    summary = {
        "scenario": "hand-built", "complete": True, "seed": 1, "emulated_s": cycles / 1e3,
        "wall_s": 0.01, "cycles": cycles, "verdict": "misses" if misses else "meets",
        "misses": len(misses),
        "nodes": {n: {"processor": p, "utilization_mean": 0.12, "utilization_max": 0.2,
                      "tasks": {t: {"worst_response_ns": 320_000, "mean_response_ns": 310_000,
                                    "misses": sum(m["node"] == n for m in misses)}
                                for t in tasks}}
                  for n, (p, tasks) in NODES.items()},
        "bus": {"load_mean": 0.2, "load_max": 0.9, "worst_frame_latency_ns": 850_000,
                "frames": len(frames)},
        "joints": {"1": {"rms_tracking_error_rad": 0.004, "final_loss": 1.2e-5,
                         "structure": "varmax"},
                   "2": {"rms_tracking_error_rad": 0.006, "final_loss": 3.4e-5,
                         "structure": "varmax"}},
    }
    (path / "summary.json").write_text(json.dumps(summary, indent=2))
    return path


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    return build_run_dir(tmp_path / "run")


def test_report_has_tables_and_images(run_dir: Path) -> None:
    out = write_report(run_dir)
    assert out == run_dir / "report.html"
    text = out.read_text()
    for heading in ("Nodes", "Bus", "Worst cycle", "Response times per task",
                    "Bus load over time", "Tracking error and identification loss per joint"):
        assert f"<h2>{heading}</h2>" in text
    assert "Verdict: misses" in text
    for node in ("host", "dsp1", "dsp2"):
        assert f"<td>{node}</td>" in text
    images = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", text)
    assert len(images) == 4
    for img in images:
        assert base64.b64decode(img)[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("gantt", "response", "bus_load", "joints"):
        assert (run_dir / f"report_{name}.png").stat().st_size > 1000
    assert "src='report" not in text  # nothing referenced from outside the file


def test_worst_cycle_names_the_late_frame(run_dir: Path) -> None:
    run = load_run(run_dir)
    wc = worst_cycle(run)
    assert wc is not None and wc.cycle == 7
    assert wc.miss is not None and wc.miss["cause"] == "bus"
    # the frame that made cycle 7 late is dsp2's voltage frame, delayed on the bus
    assert wc.culprit is not None and wc.culprit.label == "voltage_j2"
    assert "cause bus" in wc.reason and "late by 235.0 us" in wc.reason


def test_worst_cycle_without_misses_is_the_slowest_job(tmp_path: Path) -> None:
    run = load_run(build_run_dir(tmp_path / "ok", late_cycle=None))
    assert run.misses == []
    wc = worst_cycle(run)
    resp = run.jobs.response_ns
    assert wc is not None and wc.cycle == int(run.jobs.cycle[resp.argmax()])
    assert "no deadline misses" in wc.reason


def test_period_inferred_from_releases(run_dir: Path) -> None:
    assert load_run(run_dir).period_ns == PERIOD_NS


@pytest.mark.parametrize("missing", [
    ("summary.json",), ("jobs.csv",), ("trace.json", "frames.log"), REQUIRED_FILES,
])
def test_incomplete_run_dir_lists_missing_files(run_dir: Path, missing: tuple[str, ...]) -> None:
    for name in missing:
        (run_dir / name).unlink()
    with pytest.raises(DataFileError, match="incomplete") as info:
        write_report(run_dir)
    for name in missing:
        assert name in str(info.value)
    present = [f for f in REQUIRED_FILES if f not in missing]
    assert all(f"missing {f}" not in str(info.value) for f in present)


def test_malformed_jobs_csv_names_the_column(run_dir: Path) -> None:
    (run_dir / "jobs.csv").write_text("cycle,node\n1,host\n")
    with pytest.raises(DataFileError, match="release_ns"):
        write_report(run_dir)


def test_cli_report(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "elsewhere" / "r.html"
    assert main(["report", str(run_dir), "--out", str(out)]) == 0
    assert out.is_file() and (out.parent / "r_gantt.png").is_file()
    (run_dir / "trace.json").unlink()
    assert main(["report", str(run_dir)]) == 1  # bad input
    assert "trace.json" in capsys.readouterr().err


CHROMIUM = shutil.which("chromium") or (
    "/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)


def render(html_path: Path, png: Path, profile: Path) -> None:
    """Screenshot ``html_path`` with headless Chromium."""
    subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
         "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", f"--user-data-dir={profile}", f"--screenshot={png}",
         "--window-size=1280,2000", html_path.resolve().as_uri()],
        check=True, capture_output=True, timeout=120,
    )


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_report_renders_in_chromium(paper_1ms: Path, tmp_path: Path) -> None:
    from PIL import Image

    out = write_report(paper_1ms, tmp_path / "report.html")
    png = tmp_path / "shot.png"
    render(out, png, tmp_path / "profile")
    img = Image.open(png).convert("L")
    assert img.size == (1280, 2000)
    # a rendered page, not a blank one: many distinct grey levels (text, plots, tables)
    assert len(img.getcolors(256) or []) > 50


def shipped_run(name: str, out: Path, duration_s: float = 0.1) -> Path:
    """Run a shipped scenario briefly with ``rtemu run`` and return its run directory."""
    code = main(["run", name, "--duration", str(duration_s), "--out", str(out)])
    assert code in (0, 1)  # 1: the run finished with a negative verdict
    return out


@pytest.fixture(scope="module")
def paper_1ms(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return shipped_run("paper-1ms", tmp_path_factory.mktemp("paper-1ms"))


def test_report_of_a_shipped_scenario(paper_1ms: Path) -> None:
    out = write_report(paper_1ms)
    text = out.read_text()
    summary = json.loads((paper_1ms / "summary.json").read_text())
    assert f"Verdict: {summary['verdict']}" in text
    for node, info in summary["nodes"].items():
        assert f"<td>{node}</td>" in text and f"<td>{info['processor']}</td>" in text
        for task in info["tasks"]:
            assert f"<td>{task}</td>" in text
    assert len(re.findall(r"src='data:image/png;base64,", text)) == 4
    wc = worst_cycle(load_run(paper_1ms))
    # paper-1ms meets its deadlines: the worst cycle is the one of the latest voltage arrival
    assert wc is not None and wc.miss is None
    assert wc.culprit is not None and wc.culprit.track == "bus" and wc.culprit.sender
    assert "latest arrival" in wc.reason


def test_report_of_a_missing_scenario_names_the_cause(tmp_path: Path) -> None:
    run = shipped_run("host-only", tmp_path / "host-only", duration_s=0.05)
    misses = [json.loads(line) for line in (run / "misses.jsonl").read_text().splitlines()]
    assert misses
    wc = worst_cycle(load_run(run))
    worst = max(m["lateness_ns"] or 0 for m in misses)
    assert wc is not None and wc.miss is not None and wc.miss["lateness_ns"] == worst
    assert f"cause {wc.miss['cause']}" in wc.reason
    text = write_report(run).read_text()
    assert "Verdict: misses" in text and "<h2>Deadline misses</h2>" in text


def test_truncated_trace_of_an_interrupted_run_still_reads(paper_1ms: Path, tmp_path: Path) -> None:
    run = tmp_path / "cut"
    shutil.copytree(paper_1ms, run)
    text = (run / "trace.json").read_text().rstrip()
    assert text.endswith("]")
    (run / "trace.json").write_text(text[:-1])  # the closing bracket is missing
    assert len(load_run(run).bus_frames) == len(load_run(paper_1ms).bus_frames)
