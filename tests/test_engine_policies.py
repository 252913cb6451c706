"""Overrun policies: what voltage the plant sees when a voltage frame misses its deadline.

With D = 220 us on the paper's system only cycle 0 is late: its setpoints are computed in
cycle 0 itself (every later cycle's setpoints travel one cycle ahead), so the boards start
about 95 us later than in the other cycles and the voltages arrive about 270 us after t_0.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rtemu.engine.run import Emulation
from rtemu.report.rundir import read_misses
from rtemu.scenario import load_scenario

PERIOD = 1_000_000
DEADLINE = 220_000


def _scenario(tmp_path: Path, policy: str):
    text = (load_scenario("paper-1ms").path.read_text()
            .replace("period_us = 1000", "period_us = 1000\ndeadline_us = 220")
            .replace("duration_s = 2.0", "duration_s = 0.006")
            .replace('overrun = "hold"', f'overrun = "{policy}"'))
    path = tmp_path / f"{policy}.toml"
    path.write_text(text)
    return load_scenario(path)


def _run(tmp_path: Path, policy: str):
    emu = Emulation(_scenario(tmp_path, policy), out=tmp_path / policy)
    seen = []
    emu.plant.observers.append(lambda t, joint, cycle, volts, applied: seen.append(
        (cycle, joint, t, volts, applied)))
    commanded = []
    original = emu.sim.set_voltage
    emu.sim.set_voltage = lambda joint, volts, t: (commanded.append((t, joint, volts)),
                                                   original(joint, volts, t))[1]
    summary = emu.run()
    return summary, seen, commanded, read_misses(tmp_path / policy)


@pytest.mark.parametrize("policy", ["hold", "apply-late", "skip-next"])
def test_only_cycle_zero_is_late(tmp_path: Path, policy: str) -> None:
    summary, seen, _, misses = _run(tmp_path, policy)
    assert {m["cycle"] for m in misses} == {0}
    assert sorted(m["joint"] for m in misses) == [1, 2, 3]
    late = [s for s in seen if s[2] > s[0] * PERIOD + DEADLINE]
    assert {(s[0], s[1]) for s in late} == {(0, 1), (0, 2), (0, 3)}
    assert summary["overrun"] == policy


def test_hold_drops_the_late_frame(tmp_path: Path) -> None:
    _, seen, commanded, _ = _run(tmp_path, "hold")
    for cycle, _joint, t, _, applied in seen:
        assert applied == (t <= cycle * PERIOD + DEADLINE)
    # the plant never commanded a cycle-0 voltage: the first one is cycle 1's, at its arrival
    firsts = {}
    for t, joint, _ in commanded:
        firsts.setdefault(joint, t)
    arrivals = {(c, j): t for c, j, t, _, _ in seen}
    assert firsts == {j: arrivals[(1, j)] for j in (1, 2, 3)}


def test_apply_late_applies_on_arrival(tmp_path: Path) -> None:
    _, seen, commanded, _ = _run(tmp_path, "apply-late")
    assert all(applied for *_, applied in seen)
    assert [(t, j, v) for c, j, t, v, _ in seen] == commanded
    assert {j: t for t, j, _ in commanded[:3]} == {j: t for c, j, t, _, _ in seen if c == 0}


def test_skip_next_skips_the_following_release(tmp_path: Path) -> None:
    summary, seen, commanded, _ = _run(tmp_path, "skip-next")
    cycles = {(c, j) for c, j, *_ in seen}
    for j in (1, 2, 3):
        assert (0, j) in cycles and (1, j) not in cycles and (2, j) in cycles
    assert all(applied for *_, applied in seen)  # the late frame itself is applied
    assert summary["skipped_releases"] == 3
    assert summary["nodes"]["dsp1"]["tasks"]["j1"]["jobs"] == 5  # 6 cycles, one skipped
    assert len(commanded) == len(seen)
