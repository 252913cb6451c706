"""Node placement, the bridge, the lateness record and the plant's watchdog, in one process
(python-can's ``virtual`` interface as the real bus); the cross-process tests are in
test_live_processes.py and test_plant_process.py."""

from __future__ import annotations

import json
import subprocess
import sys

import can
import numpy as np
import pytest

from rtemu.bus import IdealTiming, Medium
from rtemu.engine.bridge import resolve_placement
from rtemu.engine.frames import Codec
from rtemu.engine.nodes import PlantNode
from rtemu.engine.rt import Lateness
from rtemu.engine.run import Emulation
from rtemu.engine.system import make_robot
from rtemu.errors import InputError
from rtemu.plant import PlantSim
from rtemu.scenario import load_scenario, with_overrides


def test_placement_resolves_names_and_rejects_unknown_ones() -> None:
    s = load_scenario("paper-1ms")
    p = resolve_placement(s, ["plant"])
    assert p.local == ("host", "dsp1", "dsp2", "dsp3") and p.external == ("plant",)
    assert resolve_placement(s).external == ()
    with pytest.raises(InputError, match=r"--external: expected node names .*found 'dsp9'"):
        resolve_placement(s, ["dsp9"])
    with pytest.raises(InputError, match="at least one node"):
        resolve_placement(s, ["plant", "host", "dsp1", "dsp2", "dsp3"])


def test_external_nodes_need_a_real_bus() -> None:
    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.002)
    with pytest.raises(InputError, match="external: the run needs a real bus"):
        Emulation(s, placement=resolve_placement(s, ["plant"]))


def test_lateness_quantiles_and_maximum() -> None:
    lat = Lateness()
    for v in [*range(0, 100_000, 1000), 50_000_000]:  # 0..99 us, and one of 50 ms
        lat.add(v)
    got = lat.as_dict()
    assert got["count"] == 101 and got["max_ns"] == 50_000_000
    assert got["p50_ns"] == 51_000  # to the 1 us bin's upper edge
    assert lat.quantile_ns(1.0) == 50_000_000
    assert lat.over(98_000) == 2


def test_brake_holds_a_joint_still_until_released() -> None:
    robot = make_robot(load_scenario("paper-1ms"))
    q0 = np.array([0.0, 0.785, -1.57, 0.0, 0.0, 0.0])
    sim = PlantSim(robot, q0, active_joints=(1, 2, 3))
    sim.advance(20_000_000)  # 0 V: joint 2 sags under gravity
    assert abs(sim.state().q[1] - q0[1]) > 1e-4
    sim.brake(2)
    held = sim.state().q[1]
    sim.set_voltage(2, 5.0, 20_000_000)  # amplifier off: a voltage does nothing
    sim.advance(60_000_000)
    assert sim.state().q[1] == held and sim.state().qd[1] == 0.0
    sim.release(2)
    sim.advance(80_000_000)
    assert sim.state().q[1] != held


def _plant_on(medium: Medium, s, watchdog: int = 3) -> PlantNode:
    codec = Codec(s)
    sim = PlantSim(make_robot(s), np.array([0.0, 0.785, -1.57, 0, 0, 0]),
                   active_joints=s.plant.active_joints)
    return PlantNode(medium.bus("plant"), sim, codec, period_ns=s.period_ns,
                     deadline_ns=s.deadline_ns, policy="hold", watchdog_cycles=watchdog)


def test_watchdog_trips_reports_and_rearms_only_on_plant_arm() -> None:
    s = load_scenario("paper-1ms")
    with Medium(IdealTiming(), channel="wd-test") as medium:
        spy = medium.bus("spy")
        plant = _plant_on(medium, s)
        codec = plant.codec
        period = s.period_ns
        for k in range(6):  # no voltage at all: tripped after 3 cycles without one
            plant.sample(k, k * period)
            medium.advance(k * period)
            plant.poll()
        assert plant.sim.braked == {1, 2, 3}
        assert [e[3] for e in plant.safety_events] == ["trip"] * 3
        assert plant.safety_events[0][1] == 3
        frames = [codec.fc.decode(m) for m in iter(lambda: spy.recv(0), None)]
        safety = [v for name, v in frames if name == "PLANT_SAFETY"]
        assert safety and safety[0]["braked"] == 0b111 and safety[0]["event"] == 1
        # a voltage does not re-arm; PLANT_ARM for joint 2 does, joint 2 only
        spy.send(codec.voltage_msg(6, 2, 3.0))
        spy.send(codec.fc.encode("PLANT_ARM", {"joints": 0b010}))
        medium.advance(6 * period + 1000)
        plant.poll()
        assert plant.sim.braked == {1, 3}
        assert plant.safety_events[-1][2:] == (2, "rearm")


def test_watchdog_does_not_count_cycles_the_plant_itself_sampled_late() -> None:
    # a live plant that fell behind runs its cycles back to back: no controller could answer
    # those in time, so they are excused; but only up to EXCUSE_FACTOR x watchdog_cycles
    from rtemu.engine.plant_node import EXCUSE_FACTOR

    s = load_scenario("paper-1ms")
    with Medium(IdealTiming(), channel="wd-excuse") as medium:
        spy = medium.bus("spy")
        plant = _plant_on(medium, s)  # watchdog: 3 cycles
        period = s.period_ns

        def cycle(k: int, *, answer: bool, late: bool) -> None:
            if late:
                plant.excuse(k, 3 * period)
            plant.sample(k, k * period)
            medium.advance(k * period)
            if answer:
                for j in (1, 2, 3):
                    spy.send(plant.codec.voltage_msg(k, j, 0.5))
            medium.advance(k * period + 1000)
            plant.poll()

        for k in range(5):
            cycle(k, answer=True, late=False)
        for k in range(5, 25):  # a 20-cycle stall of the plant: nobody answers, excused
            cycle(k, answer=False, late=True)
        assert not plant.sim.braked and plant.excused == 20
        for k in range(25, 28):  # in time again, answered
            cycle(k, answer=True, late=False)
        limit = plant.watchdog_cycles
        # a plant that stays behind and a controller that is gone: braked all the same, once
        # the excuses run out
        k = 28
        while not plant.sim.braked and k < 28 + (EXCUSE_FACTOR + 2) * limit + 2:
            cycle(k, answer=False, late=True)
            k += 1
        assert plant.sim.braked == {1, 2, 3}
        assert k - 28 == EXCUSE_FACTOR * limit + limit + 1, k
        assert plant.dropped_late == 0


def test_a_cycle_the_plant_sampled_late_is_judged_from_its_late_encoder_frames() -> None:
    # sampled 3 periods late, its encoder frames left 3 periods late: an answer 2 periods
    # after t_k (beyond D, within D + the lag) is in time and applied; 4.5 periods is late
    s = load_scenario("paper-1ms")
    with Medium(IdealTiming(), channel="wd-late") as medium:
        spy = medium.bus("spy")
        plant = _plant_on(medium, s, watchdog=50)
        period = s.period_ns
        plant.excuse(0, 3 * period)
        assert plant.deadline_of(0) == s.deadline_ns + 3 * period
        assert plant.deadline_of(1) == period + s.deadline_ns
        plant.sample(0, 0)
        for t, volts in ((2 * period, 1.0), (4 * period + period // 2, 2.0)):
            medium.advance(t)
            spy.send(plant.codec.voltage_msg(0, 1, volts))
            medium.advance(t + 1000)
            plant.poll()
        assert plant.dropped_late == 1  # the second one only
        assert abs(plant.sim.voltages[0] - 1.0) < 0.01  # the first one stays applied


def test_a_voltage_more_than_half_the_counter_late_is_late_not_early() -> None:
    # the plant reads an external controller's cycle field modulo 16 as the latest cycle at or
    # before its own: ten cycles late is late (held, dropped); read as the nearest cycle it
    # passed for six cycles early, and was applied as on time
    from rtemu.engine.frames import latest_cycle

    assert latest_cycle(10, 20, 16) == 10 and latest_cycle(4, 20, 16) == 20
    assert latest_cycle(5, 20, 16) == 5 and latest_cycle(0, 3, 16) == 0
    s = load_scenario("paper-1ms")
    with Medium(IdealTiming(), channel="wd-stale") as medium:
        spy = medium.bus("spy")
        codec = Codec(s)
        sim = PlantSim(make_robot(s), np.array([0.0, 0.785, -1.57, 0, 0, 0]),
                       active_joints=s.plant.active_joints)
        plant = PlantNode(medium.bus("plant"), sim, codec, period_ns=s.period_ns,
                          deadline_ns=s.deadline_ns, policy="hold", watchdog_cycles=50,
                          volt_modulus=16)
        seen = []
        plant.observers.append(lambda t, j, k, v, applied: seen.append((k, applied)))
        period = s.period_ns
        for k in range(21):
            plant.sample(k, k * period)
            medium.advance(k * period)
        spy.send(codec.voltage_msg(10, 1, 2.0))  # the answer to cycle 10, at cycle 20
        medium.advance(20 * period + 1000)
        plant.poll()
        assert seen == [(10, False)] and plant.dropped_late == 1
        assert sim.voltages[0] == 0.0


def test_plant_without_voltages_in_an_emulated_run_brakes_and_stays_still(tmp_path) -> None:
    # every frame dropped: the controllers never answer; the watchdog holds the arm
    text = (load_scenario("paper-1ms").path.read_text()
            .replace("duration_s = 2.0", "duration_s = 0.06")
            .replace('log = "frames.log"', 'log = "frames.log"\ndrop_rate = 1.0')
            .replace('trajectory = "slow"', 'trajectory = "slow"\nwatchdog_cycles = 5'))
    path = tmp_path / "silent.toml"
    path.write_text(text)
    emu = Emulation(load_scenario(path))
    q_trip = []
    orig = emu.plant.sample

    def sample(k, t):
        orig(k, t)
        q_trip.append(emu.sim.state().q.copy())

    emu.plant.sample = sample
    emu.run()
    assert emu.sim.braked == {1, 2, 3}
    assert emu.plant.safety_events[0][1] == 5  # cycles 0-4 without a voltage
    after = np.array(q_trip[5:])
    assert np.all(after == after[0])  # braked: not one bit of motion


def test_watchdog_key_is_validated(tmp_path) -> None:
    text = load_scenario("paper-1ms").path.read_text().replace(
        'trajectory = "slow"', 'trajectory = "slow"\nwatchdog_cycles = -1')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=r"plant\.watchdog_cycles.*>= 0.*-1"):
        load_scenario(path)


def _rtemu(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rtemu", *args], capture_output=True,
                          text=True, timeout=120, **kw)


@pytest.mark.parametrize(("args", "message"), [
    (["run", "--live", "1", "--external", "dsp9", "--bus", "virtual:x"],
     "--external: expected node names of scenario paper-1ms (plant, host, dsp1, dsp2, dsp3), "
     "found 'dsp9'"),
    (["run", "--external", "plant", "--bus", "virtual:x"],
     "--external: expected together with --live FACTOR"),
    (["run", "--live", "1", "--external", "plant"], "no bus given: pass --bus INTERFACE:CHANNEL"),
    (["run", "--live", "1", "--external", "plant", "--bus", "nosuch:x"],
     "--bus 'nosuch:x': cannot open: unknown python-can interface 'nosuch'"),
    (["run", "--live", "1", "--external", "plant", "--bus", "vcan0"],
     "--bus 'vcan0': expected INTERFACE:CHANNEL"),
    (["plant", "--bus", "socketcan:rtemu-no-such-dev"],
     "--bus 'socketcan:rtemu-no-such-dev': cannot open interface 'socketcan'"),
])
def test_bad_live_input_is_one_clear_line(args, message, tmp_path) -> None:
    env = {k: v for k, v in __import__("os").environ.items()
           if not k.startswith("CAN_")} | {"HOME": str(tmp_path)}
    got = _rtemu(*args, "--out", str(tmp_path / "out"), cwd=tmp_path, env=env)
    # usage (a flag without the --live it needs) is 2, a value that cannot be used 1
    assert got.returncode == (2 if "together with --live" in message else 1), got.stderr
    assert message in got.stderr
    assert "Traceback" not in got.stderr
    assert not (tmp_path / "out").exists()  # nothing started


def test_live_run_puts_every_frame_on_the_real_bus_and_reports_pacing(tmp_path) -> None:
    # all nodes local, the real bus a python-can virtual channel in the same process
    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.2)
    from rtemu.cli._live import open_live, warm_up

    warm_up(s)
    live = open_live(s, factor=1.0, bus="virtual:rtemu-live-test", external=[], strict=False,
                     want_bus=True)
    with can.Bus(interface="virtual", channel="rtemu-live-test") as watcher:
        summary = Emulation(s, out=tmp_path / "r", **live).run()
        got = []
        while (msg := watcher.recv(timeout=0.1)) is not None:
            got.append(msg)
    block = summary["live"]
    assert summary["complete"] and block["factor"] == 1.0
    assert block["frames_out"] == len(got) == summary["bus"]["frames"]
    assert block["release_lateness_ns"]["count"] == s.n_cycles
    assert block["behind"]["count"] >= 0 and block["stopped_by"] is None
    written = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert written["live"]["frames_out"] == len(got)


def test_strict_ends_a_run_that_falls_behind(tmp_path) -> None:
    # 1000x faster than real time: behind at once
    got = _rtemu("run", "--live", "0.001", "--strict", "--duration", "0.5", "--quiet",
                 "--out", str(tmp_path / "r"), cwd=tmp_path)
    assert got.returncode == 3  # a failed run: stopped, no verdict
    assert "no verdict" in got.stderr
    assert "behind the wall clock" in got.stderr and "Traceback" not in got.stderr
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["complete"] is False and summary["live"]["stopped_by"] == "strict"
    assert summary["live"]["behind"]["count"] >= 1


def test_bridge_sends_local_frames_and_delivers_real_ones_at_their_instant() -> None:
    from rtemu.bus import CanTiming
    from rtemu.engine.bridge import Bridge

    with Medium(CanTiming(1_000_000), channel="bridge-test") as medium, \
            can.Bus(interface="virtual", channel="bridge-test-real") as outside:
        real = can.Bus(interface="virtual", channel="bridge-test-real")
        local, other = medium.bus("local"), medium.bus("other")
        bridge = Bridge(medium, real, wall_of=lambda t: 0)
        local.send(can.Message(arbitration_id=0x30, is_extended_id=False, data=b"\x01"))
        medium.advance(1_000_000)
        assert outside.recv(1.0).arbitration_id == 0x30  # out when its transmission ended
        assert other.recv(0).arbitration_id == 0x30
        # a frame from outside: at its instant, no bus time, to every local node, not back out
        medium.advance(2_000_000)
        bridge.deliver(can.Message(arbitration_id=0x20, is_extended_id=False, data=b"\x02"),
                       2_500_000)
        got = [local.recv(0), other.recv(0)]
        assert [m.arbitration_id for m in got] == [0x20, 0x20]
        assert [round(m.timestamp * 1e9) for m in got] == [2_500_000, 2_500_000]
        assert outside.recv(0.1) is None
        assert bridge.sent == 1 and bridge.stats()["frames_out"] == 1
        bridge.close()
