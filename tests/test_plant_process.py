"""`rtemu plant` as its own process, driven by a scripted python-can controller in this test:
encoder frames every period, the drive's sign, the watchdog, a clean stop on SIGTERM.

Timing is asserted by medians and counts only (the machine is shared).
"""

from __future__ import annotations

import json
import signal
import statistics
import time

import can
import cantools
import pytest
from live_support import DBC, KINDS, open_peer, rtemu, wait_for

from rtemu.scenario import load_scenario

db = cantools.database.load_file(str(DBC))
ENC, SAFETY, ARM = (db.get_message_by_name(n) for n in ("ENC_A", "PLANT_SAFETY", "PLANT_ARM"))
VOLT = {j: db.get_message_by_name(f"VOLT_J{j}") for j in (1, 2, 3)}
KP = {2: 0.0110, 3: 0.0080}  # volts per count: hold joints 2 and 3 where they are


def _frame(message, **signals) -> can.Message:
    return can.Message(arbitration_id=message.frame_id, is_extended_id=False,
                       data=message.encode(signals))


def _drive(peer, cycles: int, volts: float, hold: dict) -> list[int]:
    """Answer ``cycles`` encoder frames: ``volts`` on joint 1, joints 2 and 3 held; the joint 1
    counts seen."""
    counts = []
    while len(counts) < cycles:
        msg = wait_for(peer, ENC.frame_id, 5.0)
        assert msg is not None, "the plant stopped sending encoder frames"
        sig = db.decode_message(msg.arbitration_id, msg.data)
        counts.append(sig["enc_1"])
        for j in (2, 3):
            hold.setdefault(j, sig[f"enc_{j}"])
            u = max(-9.9, min(9.9, KP[j] * (hold[j] - sig[f"enc_{j}"])))
            peer.send(_frame(VOLT[j], dac=u, cycle=sig["cycle"]))
        peer.send(_frame(VOLT[1], dac=volts, cycle=sig["cycle"]))
    return counts


@pytest.fixture(scope="module", params=KINDS)
def session(request, tmp_path_factory):
    """One plant process through the whole script; what the script saw."""
    kind = request.param
    import shutil
    import tempfile

    out = tmp_path_factory.mktemp("plant")
    chan = "vcan0" if kind == "socketcan" else tempfile.mkdtemp(prefix="rtp", dir="/tmp")
    spec = f"{kind}:{chan}"
    # a late voltage is still applied (and so still valid for the watchdog): a busy machine
    # makes this script answer late now and then, which is not what these tests are about
    scenario = out / "plant.toml"
    scenario.write_text(
        load_scenario("paper-1ms").path.read_text()
        .replace('overrun = "hold"', 'overrun = "apply-late"')
        .replace('trajectory = "slow"', 'trajectory = "slow"\nwatchdog_cycles = 30'))
    plant = rtemu("plant", str(scenario), "--bus", spec, "--duration", "60",
                  "--out", str(out / "run"), log=out / "plant.txt")
    peer = open_peer(spec)
    got = {"spec": spec, "out": out / "run"}
    try:
        first = wait_for(peer, ENC.frame_id, 90.0)
        assert first is not None, plant.text()
        settle = time.monotonic() + 1.0  # past the start-up (first calls, page faults)
        while time.monotonic() < settle:
            peer.recv(0.1)
        stamps = []
        while len(stamps) < 1000:
            msg = wait_for(peer, ENC.frame_id, 5.0)
            assert msg is not None
            stamps.append(msg.timestamp)
        # the interval over each run of 50 frames: a reader descheduled for a few ms (this
        # test, on a busy machine) takes frames in bursts, which a per-frame interval shows
        got["intervals"] = [(b - a) / 50 for a, b in zip(stamps, stamps[50:], strict=False)]
        peer.send(_frame(ARM, joints=0b111))  # the plant braked itself without a controller
        hold = {}
        got["plus"] = _drive(peer, 250, 5.0, hold)
        got["minus"] = _drive(peer, 350, -5.0, hold)
        # stop answering: the watchdog must brake, and joint 1 stay where it stopped
        frames, n_enc = [], None
        end = time.monotonic() + 10.0
        while time.monotonic() < end and (n_enc is None or n_enc < 100):
            msg = peer.recv(0.2)
            if msg is None:
                continue
            frames.append(msg)
            if msg.arbitration_id == SAFETY.frame_id and n_enc is None \
                    and db.decode_message(msg.arbitration_id, msg.data)["braked"] & 1:
                n_enc = 0
            elif msg.arbitration_id == ENC.frame_id and n_enc is not None:
                n_enc += 1
        got["after"] = frames
        plant.signal(signal.SIGTERM)
        got["status"] = plant.wait(30)
        got["summary"] = json.loads((out / "run" / "summary.json").read_text())
        got["text"] = plant.text()
        yield got
    finally:
        peer.shutdown()
        plant.stop()
        if kind == "unixcan":
            shutil.rmtree(chan, ignore_errors=True)


def test_encoder_frames_come_every_period(session) -> None:
    median = statistics.median(session["intervals"])
    assert abs(median - 1e-3) <= 0.02e-3, f"median interval {median * 1e3:.4f} ms"


def test_positive_voltage_moves_counts_up_and_negative_down(session) -> None:
    # docs/architecture.md: voltage -> counts has a positive gain on every joint
    plus, minus = session["plus"], session["minus"]
    assert plus[-1] - plus[0] > 20, plus[::25]
    assert minus[-1] - plus[-1] < -20, minus[::25]


def test_watchdog_brakes_a_joint_without_voltages_and_it_stays_still(session) -> None:
    after = session["after"]
    # the trip's own frame (event 1), or the state the plant repeats with each heartbeat while
    # braked (event 0), should a busy reader have lost the first
    trips = [i for i, m in enumerate(after) if m.arbitration_id == SAFETY.frame_id
             and db.decode_message(m.arbitration_id, m.data)["braked"] & 0b001]
    assert trips, "no PLANT_SAFETY frame with joint 1 braked after the voltages stopped"
    counts = [db.decode_message(m.arbitration_id, m.data)["enc_1"]
              for m in after[trips[0] + 1:] if m.arbitration_id == ENC.frame_id]
    assert len(counts) >= 100 and len(set(counts)) == 1, counts[:20]
    events = session["summary"]["live"]["safety_events"]
    assert [e["event"] for e in events if e["joint"] == 1][-1] == "trip"


def test_sigterm_leaves_valid_logs_and_an_incomplete_summary(session) -> None:
    s = session["summary"]
    assert session["status"] == 130, session["text"]
    assert s["complete"] is False and s["live"]["stopped_by"] == "interrupt"
    frames = list(can.LogReader(str(session["out"] / "frames.log")))
    ids = {m.arbitration_id for m in frames}
    assert {ENC.frame_id, VOLT[1].frame_id, ARM.frame_id, SAFETY.frame_id} <= ids
    trace = (session["out"] / "plant_trace.csv").read_text().splitlines()
    assert trace[0].startswith("t_s,cycle,q1") and len(trace) > 1000
    assert "Traceback" not in session["text"]


@pytest.mark.parametrize("kind", KINDS)
def test_example_pd_controller_closes_the_loop(kind, tmp_path) -> None:
    # examples/pd_controller.py as a user runs it: python-can, cantools and the DBC only
    import shutil
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    chan = "vcan0" if kind == "socketcan" else tempfile.mkdtemp(prefix="rte", dir="/tmp")
    spec = f"{kind}:{chan}"
    plant = rtemu("plant", "--bus", spec, "--duration", "60", "--out", str(tmp_path / "run"),
                  "--quiet", log=tmp_path / "plant.txt")
    peer = open_peer(spec)
    try:
        assert wait_for(peer, ENC.frame_id, 90.0) is not None, plant.text()
        example = Path(__file__).parents[1] / "examples" / "pd_controller.py"
        got = subprocess.run([sys.executable, str(example), "--bus", spec, "--duration", "3",
                              "--move", "0.05"], capture_output=True, text=True, timeout=60)
        # the example is gone: the plant's watchdog brakes the arm (PLANT_SAFETY, all three)
        while peer.recv(0) is not None:
            pass
        end = time.monotonic() + 20.0
        while time.monotonic() < end:
            msg = peer.recv(0.2)
            if msg is not None and msg.arbitration_id == SAFETY.frame_id and \
                    db.decode_message(msg.arbitration_id, msg.data)["braked"] == 0b111:
                break
        plant.signal(signal.SIGINT)
        plant.wait(30)
    finally:
        peer.shutdown()
        plant.stop()
        if kind == "unixcan":
            shutil.rmtree(chan, ignore_errors=True)
    assert got.returncode == 0, got.stderr
    assert "import rtemu" not in example.read_text() and "from rtemu" not in example.read_text()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    events = [(e["cycle"], e["event"]) for e in summary["live"]["safety_events"]
              if e["joint"] == 1]
    arms = [k for k, what in events if what == "rearm"]
    assert arms, (events, got.stderr)  # the example armed the plant
    rows = (tmp_path / "run" / "plant_trace.csv").read_text().splitlines()
    head = rows[0].split(",")
    trace = [dict(zip(head, map(float, r.split(",")), strict=True)) for r in rows[1:]
             if len(r.split(",")) == len(head)]
    # from its arm to its end (3 s less its first 100 answers) the example held the loop:
    # the plant applied its voltages (joint 1 not braked) in nearly every cycle
    window = [r for r in trace if arms[0] <= r["cycle"] < arms[0] + 2500]
    armed = sum(1 for r in window if not int(r["braked"]) & 1)
    assert len(window) == 2500 and armed >= 0.9 * len(window), (armed, events)
    moved = max(r["q1"] for r in window)
    assert 0.02 < moved < 0.1, moved  # towards the +0.05 rad the example commands
    # and when the example had gone, the plant's watchdog stopped the arm
    assert [k for k, what in events if what == "trip" and k > arms[0] + 2500], events
    assert int(trace[-1]["braked"]) & 0b111 == 0b111


def test_report_draws_the_plant_trace(session) -> None:
    import subprocess
    import sys

    got = subprocess.run([sys.executable, "-m", "rtemu", "report", str(session["out"])],
                         capture_output=True, text=True, timeout=120)
    assert got.returncode == 0, got.stderr
    html = (session["out"] / "report.html").read_text()
    assert "The plant's trace" in html
    assert (session["out"] / "report_plant.png").stat().st_size > 10_000


def test_example_pd_controller_says_so_when_no_plant_answers(tmp_path) -> None:
    import subprocess
    import sys
    from pathlib import Path

    example = Path(__file__).parents[1] / "examples" / "pd_controller.py"
    spec = f"unixcan:{tmp_path / 'bus'}"
    got = subprocess.run([sys.executable, str(example), "--bus", spec, "--duration", "0.5"],
                         capture_output=True, text=True, timeout=60)
    assert got.returncode == 1
    assert got.stderr.strip().splitlines() == [
        f"pd_controller: error: no encoder frame from a plant on {spec} in 0.5 s (is `rtemu "
        f"plant --bus {spec}` running?)"]
