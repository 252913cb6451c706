"""`rtemu bus rta SCENARIO`: the scenario's frame set on its bus, and its control chains from the
analysis behind `rtemu budget`."""

from __future__ import annotations

import re

import pytest

from rtemu.cli import main
from rtemu.engine.budget import static_budget
from rtemu.scenario import load_scenario


def test_can_scenario_uses_its_bitrate_and_its_chains(capsys: pytest.CaptureFixture[str]) -> None:
    scenario = load_scenario("can-1mbit")
    budget = static_budget(scenario)
    assert main(["bus", "rta", "can-1mbit"]) == 1  # joints 2 and 3 miss statically
    out = capsys.readouterr().out
    assert "scenario can-1mbit: 3 joints on 3 boards" in out
    assert f"classic CAN at {scenario.bus.bitrate:g} bit/s" in out
    assert "all deadlines met" in out  # every frame within its period
    chains = out.split("control chain per joint")[1]
    rows = re.findall(r"^\s+(\d)\s+\S+\s+\S+\s+\S+\s+(\S+)\s+1000\s+(?:yes|NO)$", chains, re.M)
    assert {int(j): float(v) for j, v in rows} == {c.joint: c.chain_bound_ns / 1000
                                                   for c in budget.chains}


def test_six_joint_scenario_on_the_backplane(capsys: pytest.CaptureFixture[str]) -> None:
    # the frame set tabled as classic CAN does not fit; the chains are the backplane run's
    assert main(["bus", "rta", "paper-6joint"]) == 1
    out = capsys.readouterr().out
    assert "runs on the backplane bus model" in out
    assert "6 joints on 3 boards" in out and "DOES NOT FIT" in out
    assert all(c.met for c in static_budget(load_scenario("paper-6joint")).chains)


def test_unknown_scenario_is_named(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bus", "rta", "no-such-scenario"]) == 1  # bad input
    assert "no-such-scenario" in capsys.readouterr().err
