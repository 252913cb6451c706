"""Live runs across processes, as a user starts them: `rtemu plant` in one, `rtemu run paper-1ms
--live 1 --external plant` in another, python-can's own `can.logger` in a third; signals and a
killed controller. Over unixcan always, socketcan:vcan0 where the kernel has it.

The machine is shared: timing is asserted by counts, and the tracking bound only when both
processes kept up with the wall clock; when one did not, its summary must say so.
"""

from __future__ import annotations

import itertools
import json
import signal
import sys
import time

import can
import cantools
import live_support
import pytest
from live_support import (
    DBC,
    KINDS,
    Proc,
    open_peer,
    rtemu,
    wait_for,
)

from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, with_overrides

db = cantools.database.load_file(str(DBC))
ENC, SAFETY = db.get_message_by_name("ENC_A"), db.get_message_by_name("PLANT_SAFETY")
VOLT1 = db.get_message_by_name("VOLT_J1")
#: a run counts as keeping up when at most this share of its cycles fell behind
KEPT_UP = 0.02

bus_spec = pytest.fixture(live_support.bus_spec)


def _ready(peer, proc: Proc) -> None:
    assert wait_for(peer, ENC.frame_id, 90.0) is not None, proc.text()


def _summary(path) -> dict:
    return json.loads((path / "summary.json").read_text())


def _kept_up(summary: dict) -> bool:
    live = summary["live"]
    return live["behind"]["cycles"] <= KEPT_UP * max(summary["cycles"], 1)


def _on_time(summary: dict, misses_path) -> tuple[bool, int]:
    """The loop closed in time: at most 10 % of the voltage frames missed their deadline while
    the controller was there (the plant's misses between its re-arm and its last trip)."""
    events = [e for e in summary["live"]["safety_events"] if e["joint"] == 1]
    arms = [e["cycle"] for e in events if e["event"] == "rearm"]
    if not arms:  # the controller never re-armed the plant: it never joined
        return False, 0
    first = arms[0]
    # to the final trip (the controller gone), or the end
    last = max([e["cycle"] for e in events if e["event"] == "trip" and e["cycle"] > first],
               default=summary["cycles"]) - summary["live"]["watchdog_cycles"] - 1
    misses = [json.loads(line) for line in misses_path.read_text().splitlines()]
    during = [m for m in misses if first < m["cycle"] < last]
    return len(during) <= 0.10 * 3 * max(last - first, 1), len(during)


SLOW = "paper-4ms"  # paper-1ms at a 4 ms period: a quarter of the CPU per second


def _slow_scenario(tmp_path) -> str:
    path = tmp_path / f"{SLOW}.toml"
    path.write_text(load_scenario("paper-1ms").path.read_text()
                    .replace("period_us = 1000", "period_us = 4000")
                    .replace('name = "paper-1ms"', f'name = "{SLOW}"'))
    return str(path)


def _arms_agree(c: dict, p: dict) -> int:
    """The two records agree on the arming: the plant re-armed only if the controller sent
    PLANT_ARM, at most once per PLANT_ARM; the number of the plant's re-arms."""
    arms = c["live"]["plant_arms"]["count"]
    rearms = sum(1 for e in p["live"]["safety_events"]
                 if e["joint"] == 1 and e["event"] == "rearm")
    assert (rearms > 0) == (arms > 0) and rearms <= arms, (arms, rearms)
    return rearms


def _armed_share(plant: dict, trace_path, cycles: int) -> float:
    """The share of the controller's cycles, from the plant's first re-arm on, in which the
    plant had joint 1 armed (0 when it never re-armed)."""
    arms = [e["cycle"] for e in plant["live"]["safety_events"]
            if e["joint"] == 1 and e["event"] == "rearm"]
    if not arms:
        return 0.0
    rows = trace_path.read_text().splitlines()[1:]
    braked = [int(r.rsplit(",", 1)[1]) & 1 for r in rows if r.count(",") > 3]
    span = braked[arms[0]:arms[0] + cycles]
    return 1 - sum(span) / max(len(span), 1)


@pytest.mark.parametrize("bus_spec", KINDS, indirect=True)
@pytest.mark.parametrize("scenario", ["paper-1ms", SLOW])
def test_emulated_controller_tracks_against_the_plant_process(bus_spec, scenario,
                                                              tmp_path) -> None:
    interface, _, channel = bus_spec.partition(":")
    slow = scenario == SLOW
    if slow:
        scenario = _slow_scenario(tmp_path)
    plant = rtemu("plant", scenario, "--bus", bus_spec, "--duration", "120", "--out",
                  str(tmp_path / "plant"), "--quiet", log=tmp_path / "plant.txt")
    logger = Proc([sys.executable, "-m", "can.logger", "-i", interface, "-c", channel,
                   "-f", str(tmp_path / "traffic.log")], tmp_path / "logger.txt")
    peer = open_peer(bus_spec)
    try:
        _ready(peer, plant)
        peer.shutdown()  # a member that stops reading only costs the senders a drop count
        ctl = rtemu("run", scenario, "--live", "1", "--external", "plant", "--bus", bus_spec,
                    "--duration", "3", "--out", str(tmp_path / "ctl"), "--quiet",
                    log=tmp_path / "ctl.txt")
        status = ctl.wait(180)
        time.sleep(0.2)
        for p in (logger, plant):
            p.signal(signal.SIGINT)
        plant.wait(30)
        logger.wait(30)
    finally:
        peer.shutdown()
        for p in (plant, logger):
            p.stop()
    assert status in (0, 1), ctl.text()
    c, p = _summary(tmp_path / "ctl"), _summary(tmp_path / "plant")
    assert c["complete"] and c["live"]["external"] == ["plant"]
    assert c["live"]["frames_in"] >= 0.8 * c["cycles"]  # the plant's encoder frames came in
    s = with_overrides(load_scenario(scenario), duration_s=3.0)
    emulated = Emulation(s).run()
    rms = {j: (c["joints"][j]["rms_tracking_error_rad"],
               emulated["joints"][j]["rms_tracking_error_rad"]) for j in ("1", "2", "3")}
    report = ", ".join(f"joint {j}: live {a * 1e3:.3f} mrad, emulated {b * 1e3:.3f} mrad"
                       for j, (a, b) in rms.items())
    on_time, missed = _on_time(p, tmp_path / "plant" / "misses.jsonl")
    print(f"\n{s.name}: RMS tracking error {report}; plant misses while the controller ran: "
          f"{missed}; behind: plant {p['live']['behind']['cycles']} of {p['cycles']} cycles, "
          f"controller {c['live']['behind']['cycles']} of {c['cycles']}")
    rearms = _arms_agree(c, p)
    armed = _armed_share(p, tmp_path / "plant" / "plant_trace.csv", c["cycles"])
    print(f"{s.name}: the plant armed in {100 * armed:.1f} % of the controller's cycles after "
          f"its first PLANT_ARM ({rearms} re-arms)")
    if armed >= 0.9:
        # the loop closed (at 4 ms on this 2-core machine, and at 1 ms on a faster one): it
        # must track as in emulated time; where the plant kept its own period, at most 10 % of
        # the voltages may have missed, and on a quiet machine none. (A plant process that
        # fell behind, as in a fresh clone's CI run once: 534 of 1479 cycles, 605 misses on
        # record, and the loop still tracked, 18.078 mrad against 18.081.)
        for live, emu in rms.values():
            assert live <= 1.5 * emu, report
        if _kept_up(p):
            assert on_time, missed
            if _kept_up(c):
                assert missed == 0, missed
    else:
        # the loop did not close: a controller that needs more CPU than a cycle has (1 ms
        # here), or a machine too busy for it. Both records must say why: the controller's
        # frames left late, and it either never armed the plant (never in time for long
        # enough) or the plant braked it again on late or lost voltages
        assert c["live"]["frames_out_late"] > 0, c["live"]
        assert not rearms or p["misses_by_cause"]["late"] + p["misses_by_cause"]["lost"] > 0
    assert not slow or rearms >= 1 or c["live"]["frames_out_late"] > 0.5 * c["cycles"], \
        "at 4 ms the controller never armed the plant, though most of its frames left in time"
    # both processes' logs read back through python-can, and the third process's log
    # decodes with the shipped DBC
    for run in ("ctl", "plant"):
        frames = list(can.LogReader(str(tmp_path / run / "frames.log")))
        assert {ENC.frame_id, VOLT1.frame_id} <= {m.arbitration_id for m in frames}, run
    logged = [m for m in can.LogReader(str(tmp_path / "traffic.log"))]
    names = {db.get_message_by_frame_id(m.arbitration_id).name for m in logged}
    assert {"ENC_A", "VOLT_J1", "SYNC"} <= names
    # the setpoints go from the host to the boards, both local: they stay on the medium
    assert "SP_J1" not in names and c["live"]["frames_kept_local"] > 0
    volts = [db.decode_message(m.arbitration_id, m.data) for m in logged
             if m.arbitration_id == VOLT1.frame_id]
    assert volts and all(-10 <= v["dac"] <= 10 for v in volts)


@pytest.mark.parametrize("bus_spec", KINDS, indirect=True)
def test_signals_leave_valid_logs_and_a_killed_controller_trips_the_watchdog(
        bus_spec, tmp_path) -> None:
    # at a 4 ms period the controller keeps time here and arms the plant (at 1 ms on this
    # 2-core machine it may never be in time long enough to)
    scenario = _slow_scenario(tmp_path)
    plant = rtemu("plant", scenario, "--bus", bus_spec, "--duration", "120", "--out",
                  str(tmp_path / "plant"), "--quiet", log=tmp_path / "plant.txt")
    peer = open_peer(bus_spec)
    ctl = {}
    try:
        _ready(peer, plant)
        for name, sig in (("ctl_int", signal.SIGINT), ("ctl_kill", signal.SIGKILL)):
            ctl[name] = rtemu("run", scenario, "--live", "1", "--external", "plant",
                              "--bus", bus_spec, "--duration", "60", "--out",
                              str(tmp_path / name), "--quiet", log=tmp_path / f"{name}.txt")
            # the controller joined: its run directory exists (it is past its start-up), and
            # then the plant says it re-armed (PLANT_SAFETY event 2); what the peer holds from
            # before (an earlier controller's frames) says nothing about this one
            end = time.monotonic() + 90.0
            while not (tmp_path / name / "frames.log").exists() and time.monotonic() < end:
                peer.recv(0.1)
            while peer.recv(0) is not None:
                pass
            joined = None
            while joined is None and time.monotonic() < end:
                msg = peer.recv(0.2)
                if msg is not None and msg.arbitration_id == SAFETY.frame_id and \
                        db.decode_message(msg.arbitration_id, msg.data,
                                          decode_choices=False)["event"] == 2:
                    joined = msg
            assert joined is not None, ctl[name].text()
            time.sleep(1.0)
            ctl[name].signal(sig)
            ctl[name].wait(30)
            # the plant has no voltages any more: within its watchdog's cycles it brakes
            end = time.monotonic() + 10.0
            braked = None
            while braked is None and time.monotonic() < end:
                msg = peer.recv(0.2)
                if msg is not None and msg.arbitration_id == SAFETY.frame_id and \
                        db.decode_message(msg.arbitration_id, msg.data)["braked"] == 0b111:
                    braked = msg
            assert braked is not None, f"{name}: the plant did not brake"
        plant.signal(signal.SIGTERM)
        plant_status = plant.wait(30)
    finally:
        peer.shutdown()
        for p in (plant, *ctl.values()):
            p.stop()
    assert ctl["ctl_int"].p.returncode == 130, ctl["ctl_int"].text()
    assert ctl["ctl_kill"].p.returncode == -signal.SIGKILL
    assert plant_status == 130
    s = _summary(tmp_path / "ctl_int")
    assert s["complete"] is False and s["live"]["stopped_by"] == "interrupt"
    p = _summary(tmp_path / "plant")
    assert p["complete"] is False and p["live"]["stopped_by"] == "interrupt"
    events = [e["event"] for e in p["live"]["safety_events"] if e["joint"] == 1]
    # braked with no controller, re-armed by each controller once its voltages were in time,
    # braked when it stopped or died (and, on a machine too busy for the controller to keep
    # its deadlines, in between: then it re-arms once in time again)
    assert events[0] == "trip" and events[-1] == "trip", events
    assert events.count("rearm") >= 2, events
    assert all(a != b for a, b in itertools.pairwise(events)), events
    assert p["live"]["braked_at_end"] == [1, 2, 3]
    # every log reads back up to its last flushed record, the killed controller's too
    for run in ("ctl_int", "ctl_kill", "plant"):
        frames = list(can.LogReader(str(tmp_path / run / "frames.log")))
        assert frames, run
    killed = json.loads((tmp_path / "ctl_kill" / "summary.json").read_text())
    assert killed["complete"] is False  # no verdict: the run never finished
