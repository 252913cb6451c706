"""The static budget: never more optimistic than the emulation, on every shipped scenario."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rtemu.engine.budget import static_budget
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, scenario_names, with_overrides

# long enough to include cycle 0 (setpoints computed in the cycle), status cycles (every 10)
# and the heartbeat cycles 0 and 100 where a bus sees its heaviest traffic
DURATION = {"host-only": 0.03, "ident-5ms": 0.55}


@pytest.mark.parametrize("name", scenario_names())
def test_budget_is_never_more_optimistic_than_the_run(tmp_path: Path, name: str) -> None:
    s = with_overrides(load_scenario(name), duration_s=DURATION.get(name, 0.105))
    budget = static_budget(s)
    summary = Emulation(s, out=tmp_path).run()
    bounds = {(t.node, t.task): t for t in budget.tasks}
    for node, data in summary["nodes"].items():
        for task, stats in data["tasks"].items():
            bound = bounds[(node, task)]
            assert stats["worst_cost_ns"] <= bound.cost_ns, (node, task)
            if bound.bound_ns is not None:
                assert stats["worst_response_ns"] <= bound.bound_ns, (node, task)
    for chain in budget.chains:
        seen = summary["joints"][str(chain.joint)]["worst_chain_ns"]
        if chain.chain_bound_ns is not None and seen is not None:
            assert seen <= chain.chain_bound_ns, chain
    if budget.verdict == "meets":
        assert summary["misses"] == 0


def test_paper_1ms_fits_statically() -> None:
    b = static_budget(load_scenario("paper-1ms"))
    assert b.verdict == "meets" and not b.reasons
    assert all(c.met for c in b.chains)
    varmax = next(t for t in b.tasks if t.task == "j1")
    # VARMAX n = m = 2 (437 mul with the safeguard) + PD + glue
    assert varmax.ops["mul"] == 437 + 3 + 3


@pytest.mark.parametrize(("name", "reason"), [
    ("host-only", "host: worst work per period"),
    ("can-1mbit", "joint 3: sampling-to-voltage bound"),
])
def test_what_does_not_fit_is_named(name: str, reason: str) -> None:
    b = static_budget(load_scenario(name))
    assert b.verdict == "misses"
    assert any(r.startswith(reason) for r in b.reasons), b.reasons


def test_budget_json_keys(capsys) -> None:
    from rtemu.cli import main

    assert main(["budget", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["period_ns"] == 1_000_000 and data["verdict"] == "meets"
    assert {"node", "task", "bound_ns"} <= set(data["tasks"][0])
    assert all("chain_bound_ns" in c and "joint" in c for c in data["chains"])


def test_budget_text_verdict_first(capsys) -> None:
    from rtemu.cli import main

    assert main(["budget", "host-only"]) == 1
    out = capsys.readouterr().out
    assert out.startswith("host-only: MISSES its 1000 us deadline statically")
    assert "critical chain per joint" in out
