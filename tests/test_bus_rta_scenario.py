"""`rtemu bus rta SCENARIO`: the frame set, bitrate and DSP job cost a scenario implies."""

from __future__ import annotations

import pytest

from rtemu.cli import main
from rtemu.engine.budget import static_budget
from rtemu.scenario import load_scenario


def test_can_scenario_uses_its_bitrate_and_job_cost(capsys: pytest.CaptureFixture[str]) -> None:
    scenario = load_scenario("can-1mbit")
    job_us = max(t.cost_ns for t in static_budget(scenario).tasks if t.node != "host") / 1000
    assert main(["bus", "rta", "can-1mbit"]) == 0
    out = capsys.readouterr().out
    assert f"layout 3joint, DSP job {job_us:g} us per joint" in out
    assert f"classic CAN at {scenario.bus.bitrate:g} bit/s" in out
    assert "all deadlines met" in out


def test_six_joint_scenario_does_not_fit_classic_can(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bus", "rta", "paper-6joint"]) == 1
    out = capsys.readouterr().out
    assert "runs on the backplane bus model" in out
    assert "layout 6joint" in out and "DOES NOT FIT" in out


def test_unknown_scenario_is_named(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bus", "rta", "no-such-scenario"]) == 1  # bad input
    assert "no-such-scenario" in capsys.readouterr().err
