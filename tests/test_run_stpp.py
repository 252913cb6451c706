"""The self-tuning pole-placement law in the loop: guard switches logged, budget still safe."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from rtemu.engine.budget import static_budget
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, with_overrides


@pytest.mark.slow
def test_stpp_runs_with_its_guard_and_stays_within_budget(tmp_path: Path) -> None:
    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.5)
    s = dataclasses.replace(s, control=dataclasses.replace(s.control, law="stpp",
                                                           stpp_warmup=40))
    summary = Emulation(s, out=tmp_path).run()
    budget = static_budget(s)
    assert summary["verdict"] == "meets" and budget.verdict == "meets"
    bounds = {(t.node, t.task): t for t in budget.tasks}
    for node, data in summary["nodes"].items():
        for task, stats in data["tasks"].items():
            assert stats["worst_cost_ns"] <= bounds[(node, task)].cost_ns
            assert stats["worst_response_ns"] <= bounds[(node, task)].bound_ns
    # the law's own ops make the job dearer than under PD (same RLS)
    pd = static_budget(load_scenario("paper-1ms"))
    assert bounds[("dsp1", "j1")].cost_ns > next(t.cost_ns for t in pd.tasks if t.task == "j1")
    joints = summary["joints"]
    assert all(j["law"] == "stpp" for j in joints.values())
    # after the warm-up the guard lets the adaptive law act at some point, and says so
    assert sum(j["guard_switch_count"] for j in joints.values()) > 0
    assert all(isinstance(j["adaptive_at_end"], bool) for j in joints.values())
