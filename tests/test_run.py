"""End-to-end runs: the run directory, determinism, verdicts, tracking, interruption, the CLI."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import can
import pytest

from rtemu.engine.run import Emulation
from rtemu.errors import RunInterrupted
from rtemu.report.rundir import JOBS_HEADER, read_misses, read_summary
from rtemu.scenario import load_scenario, with_overrides

SUMMARY_KEYS = {"scenario", "complete", "seed", "emulated_s", "wall_s", "cycles", "verdict",
                "misses", "nodes", "bus", "joints"}
MISS_KEYS = ["cycle", "node", "task", "joint", "release_ns", "deadline_ns", "finish_ns",
             "lateness_ns", "cause"]


def run(name: str, duration: float, out: Path, **kw) -> dict:
    return Emulation(with_overrides(load_scenario(name), duration_s=duration), out=out,
                     **kw).run()


@pytest.fixture(scope="module")
def paper(tmp_path_factory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("paper")
    return run("paper-1ms", 0.6, out), out


def test_paper_1ms_meets_with_no_misses(paper) -> None:
    summary, out = paper
    assert summary["verdict"] == "meets" and summary["misses"] == 0
    assert summary["complete"] is True and summary["cycles"] == 600
    assert read_misses(out) == []
    for node in ("dsp1", "dsp2", "dsp3"):
        tasks = summary["nodes"][node]["tasks"]
        assert sum(t["jobs"] for t in tasks.values()) == 600
        assert all(t["worst_response_ns"] < 1_000_000 for t in tasks.values())
    assert summary["worst_chain_ns"] < summary["deadline_ns"]


def test_summary_schema(paper) -> None:
    summary, out = paper
    assert read_summary(out) == json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    for node in summary["nodes"].values():
        assert {"processor", "utilization_mean", "utilization_max", "tasks"} <= set(node)
        for task in node["tasks"].values():
            assert {"worst_response_ns", "mean_response_ns", "misses"} <= set(task)
    assert {"load_mean", "load_max", "worst_frame_latency_ns", "frames"} <= set(summary["bus"])
    assert set(summary["joints"]) == {"1", "2", "3"}
    for joint in summary["joints"].values():
        assert {"rms_tracking_error_rad", "final_loss", "structure"} <= set(joint)
        assert joint["structure"].startswith("VARMAX")


def test_jobs_csv_and_trace(paper) -> None:
    summary, out = paper
    with open(out / "jobs.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert ",".join(rows[0]) == JOBS_HEADER
    assert len(rows) - 1 == 4 * 600  # host job + one job per joint, per cycle
    for r in rows[1:50]:
        release, start, finish, cost = int(r[4]), int(r[5]), int(r[6]), int(r[10])
        assert release <= start and finish - start == cost
    trace = json.loads((out / "trace.json").read_text())
    names = {e["args"]["name"] for e in trace if e.get("name") == "thread_name"}
    assert names == {"host", "dsp1", "dsp2", "dsp3", "bus"}
    spans = [e for e in trace if e["ph"] == "X"]
    assert len(spans) == 4 * 600 + summary["bus"]["frames"]


def test_frames_log_reads_back_and_decodes(paper) -> None:
    import cantools

    from rtemu.resources import dbc_path

    _, out = paper
    db = cantools.database.load_file(str(dbc_path()))
    msgs = list(can.LogReader(str(out / "frames.log")))
    assert msgs and msgs[0].timestamp >= 0
    names = {db.get_message_by_frame_id(m.arbitration_id).name for m in msgs[:40]}
    assert {"SYNC", "ENC_A", "VOLT_J1", "SP_J1"} <= names
    decoded = db.decode_message(0x30, bytes(next(m for m in msgs if m.arbitration_id == 0x30
                                                 ).data))
    assert -10 <= decoded["dac"] <= 10


def test_closed_loop_tracks_the_slow_trajectory(paper) -> None:
    summary, _ = paper
    for joint in ("1", "2", "3"):
        j = summary["joints"][joint]
        # PD at 3 Hz without gravity feed-forward: errors of a few milliradians
        assert j["rms_tracking_error_rad"] < 0.03, (joint, j)
        assert j["max_tracking_error_rad"] < 0.05, (joint, j)
    assert summary["plant_limit_events"] == 0


def test_determinism_byte_identical_outputs(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    sa = run("can-1mbit", 0.12, a)
    run("can-1mbit", 0.12, b)
    assert sa["misses"] > 0  # the comparison covers a non-empty miss log
    for name in ("misses.jsonl", "jobs.csv", "frames.log"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_host_only_misses_with_cause_compute(tmp_path: Path) -> None:
    summary = run("host-only", 0.05, tmp_path)
    assert summary["verdict"] == "misses"
    records = read_misses(tmp_path)
    assert [list(r) for r in records[:1]] == [MISS_KEYS]
    compute = [r for r in records if r["cause"] == "compute"]
    assert compute and all(r["node"] == "host" and r["task"].startswith("j") for r in compute)
    # a VARMAX update with its law costs more than the whole period on the 80386/80387
    worst = summary["nodes"]["host"]["tasks"]["j1"]["worst_cost_ns"]
    assert worst > summary["period_ns"]


def test_can_1mbit_shows_what_does_not_fit(tmp_path: Path) -> None:
    summary = run("can-1mbit", 0.12, tmp_path)
    records = read_misses(tmp_path)
    assert summary["verdict"] == "misses"
    assert {r["cause"] for r in records} == {"bus"}
    # the misses fall on the cycles that also carry status frames and heartbeats
    assert all(r["cycle"] % 10 == 0 for r in records)
    assert summary["bus"]["load_max"] > 0.95


def test_interrupted_run_leaves_valid_logs(tmp_path: Path) -> None:
    def stop(cycle: int, total: int) -> None:
        if cycle >= 60:
            raise KeyboardInterrupt

    s = with_overrides(load_scenario("can-1mbit"), duration_s=1.0)
    with pytest.raises(RunInterrupted, match="interrupted after 60 of 1000 cycles"):
        Emulation(s, out=tmp_path, progress=stop, progress_every=20).run()
    summary = read_summary(tmp_path)
    assert summary["complete"] is False and summary["cycles"] == 60
    read_misses(tmp_path)
    with open(tmp_path / "jobs.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert ",".join(rows[0]) == JOBS_HEADER and len(rows) > 100
    assert all(len(r) == 11 for r in rows)
    json.loads((tmp_path / "trace.json").read_text())
    assert len(list(can.LogReader(str(tmp_path / "frames.log")))) > 100


def test_cli_run_prints_the_verdict_first(tmp_path: Path, capsys) -> None:
    from rtemu.cli import main

    assert main(["run", "--duration", "0.05", "--seed", "4", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("paper-1ms: MEETS its 1000 us deadline")
    for part in ("node dsp1 (upd77230)", "bus", "joints", "rms err mrad"):
        assert part in out
    assert read_summary(tmp_path)["seed"] == 4


def test_cli_run_bad_scenario_is_an_error(capsys) -> None:
    from rtemu.cli import main

    assert main(["run", "no-such-scenario"]) == 1  # bad input
    assert "unknown scenario 'no-such-scenario'" in capsys.readouterr().err


def test_ctrl_c_on_the_command_line(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen(
        [sys.executable, "-m", "rtemu", "run", "--duration", "60", "--out", str(tmp_path),
         "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # wait until the run is under way
            jobs = tmp_path / "jobs.csv"
            if jobs.exists() and jobs.stat().st_size > 20_000:
                break
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130
    assert "interrupted after" in err
    summary = read_summary(tmp_path)
    assert summary["complete"] is False and 0 < summary["cycles"] < 60_000
    json.loads((tmp_path / "trace.json").read_text())
    with open(tmp_path / "jobs.csv", newline="") as f:
        assert all(len(r) == 11 for r in csv.reader(f))


def test_live_pacing_is_the_same_engine(tmp_path: Path) -> None:
    import time

    from rtemu.engine.rt import RealtimeEnvironment

    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.05)
    Emulation(s, out=tmp_path / "emulated").run()
    t0 = time.monotonic()
    Emulation(s, out=tmp_path / "live", env=RealtimeEnvironment(factor=2.0)).run()
    assert time.monotonic() - t0 >= 0.1  # 50 ms emulated at half speed
    for name in ("jobs.csv", "misses.jsonl", "frames.log"):
        assert (tmp_path / "live" / name).read_bytes() == \
            (tmp_path / "emulated" / name).read_bytes()


def test_sigterm_and_an_ignored_sigint_still_stop_cleanly(tmp_path: Path) -> None:
    # Started as a background job would be (SIGINT ignored), then stopped with SIGTERM and
    # SIGINT: both must end the run with valid logs and an incomplete summary.
    import signal
    import subprocess
    import sys
    import time

    for sig in (signal.SIGTERM, signal.SIGINT):
        out = tmp_path / sig.name
        proc = subprocess.Popen(
            [sys.executable, "-m", "rtemu", "run", "--duration", "60", "--out", str(out),
             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
        try:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                jobs = out / "jobs.csv"
                if jobs.exists() and jobs.stat().st_size > 20_000:
                    break
                time.sleep(0.2)
            proc.send_signal(sig)
            _, err = proc.communicate(timeout=60)
        finally:
            proc.kill()
        assert proc.returncode == 130, err
        summary = read_summary(out)
        assert summary["complete"] is False and 0 < summary["cycles"] < 60_000
        json.loads((out / "trace.json").read_text())
