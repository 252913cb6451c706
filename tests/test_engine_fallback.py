"""The nodes' general receive path (the codec's decode) gives the run their fast path gives.

Every frame a node takes each cycle goes through a tuple decoder chosen by identifier; any
other frame, or one the fast path cannot decode, goes through ``ControllerNode.take`` or
``PlantNode._take_other``. Emptying the fast-path tables sends every frame the general way:
the run directory must come out byte for byte the same.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, with_overrides

FILES = ("jobs.csv", "frames.log", "misses.jsonl", "trace.json")


def _run(name: str, out: Path, *, general: bool, **changes) -> dict:
    s = dataclasses.replace(with_overrides(load_scenario(name), duration_s=0.15), **changes)
    emu = Emulation(s, out=out)
    if general:
        for node in (emu.plant, *emu.controllers):
            node._rx = {}  # no frame is known to the fast path
    summary = emu.run()
    summary.pop("wall_s")
    return summary


# paper-1ms: boards take encoder, setpoint and sync frames; host-only: the host takes its own
# joints' encoder frames and skips status frames; paper-6joint: two joints per encoder frame;
# a tight deadline: late voltage frames the plant holds back
@pytest.mark.parametrize(("name", "changes"), [
    ("paper-1ms", {}),
    ("host-only", {}),
    ("paper-6joint", {}),
    ("paper-1ms", {"deadline_ns": 275_000}),
])
def test_general_receive_path_gives_the_fast_paths_run(tmp_path, name, changes) -> None:
    fast = _run(name, tmp_path / "fast", general=False, **changes)
    general = _run(name, tmp_path / "general", general=True, **changes)
    assert general == fast
    for file in FILES:
        assert (tmp_path / "general" / file).read_bytes() == \
            (tmp_path / "fast" / file).read_bytes(), file
