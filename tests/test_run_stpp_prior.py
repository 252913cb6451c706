"""paper-stpp: the self-tuning law with the RLS started from the joints' physical models."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rtemu.control.stpp import P_BSUM_MAX, P_BSUM_MIN, joint_model
from rtemu.engine import system
from rtemu.engine.budget import joint_job_ops, static_budget
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, with_overrides

DURATION_S = 2.0


def _in_charge_share(guard_log: list, joint: int, start: int, end: int) -> float:
    """Share of cycles start..end-1 in which the adaptive law's output was applied, from the
    node's full log of guard switches (cycle, joint, adaptive after the switch)."""
    active, since, on = False, start, 0
    for cycle, j, adaptive in guard_log:
        if j != joint:
            continue
        c = min(max(cycle, start), end)
        if active:
            on += c - since
        active, since = adaptive, c
    if active:
        on += end - since
    return on / (end - start)


def test_physical_prior_is_the_joint_model_at_the_start_pose() -> None:
    s = load_scenario("paper-stpp")
    robot = system.make_robot(s)
    q0 = system.reference(s)[0]
    inertia = np.diag(robot.inertia(q0))
    vpn = robot.volts_per_newton_metre
    visc = robot.param("B") * robot.param("G") ** 2
    for j in s.plant.active_joints:
        work, structures = system.make_work(s, (j,), robot, q0)
        expected = joint_model(inertia[j - 1], visc[j - 1], vpn[j - 1], s.period_ns / 1e9)
        np.testing.assert_allclose(work.theta[0, :4], expected, rtol=1e-12)
        assert not work.theta[0, 4:].any()
        n = structures[0].n_params
        np.testing.assert_allclose(np.diag(work.P[0])[:n], 1e-6)
        # the guard's drive sign and |B(1)| window come from the robot, not the scenario
        b_nom = abs(expected[2] + expected[3])
        assert work.st_params[0, P_BSUM_MIN] == pytest.approx(b_nom / 4.0)
        assert work.st_params[0, P_BSUM_MAX] == pytest.approx(b_nom * 4.0)
    # the PD scenario keeps theta(0) = 0
    pd = load_scenario("paper-1ms")
    work, _ = system.make_work(pd, (1, 2, 3), robot, q0)
    assert not work.theta.any()


def test_budget_costs_the_laws_options() -> None:
    s = load_scenario("paper-stpp")
    full = joint_job_ops(s, 1)
    lean = dataclasses.replace(s, control=dataclasses.replace(
        s.control, stpp_ramp_tracking=False, stpp_check_r_stable=False))
    cheaper = joint_job_ops(lean, 1)
    assert cheaper.mul < full.mul and cheaper.cmp < full.cmp
    # the budget's law matches the one the run builds
    robot = system.make_robot(s)
    q0 = system.reference(s)[0]
    model = system.physical_models(s, robot, q0)[0]
    for scen in (s, lean):
        ctl = system.make_stpp(scen, 1, scen.ident_for(1), robot, model, 10.0)
        pd = joint_job_ops(dataclasses.replace(scen, control=dataclasses.replace(
            scen.control, law="pd")), 1)
        assert joint_job_ops(scen, 1) == pd + ctl.ops_per_step("adaptive")


@pytest.mark.slow
def test_paper_stpp_is_in_charge_and_tracks_far_better_than_pd(tmp_path: Path) -> None:
    s = with_overrides(load_scenario("paper-stpp"), duration_s=DURATION_S)
    emu = Emulation(s, out=tmp_path / "stpp")
    got = emu.run()
    pd = Emulation(with_overrides(load_scenario("paper-1ms"), duration_s=DURATION_S),
                   out=tmp_path / "pd").run()
    assert got["verdict"] == "meets" and got["complete"]
    n = got["cycles"]
    # after the warm-up (and the guard's release) the law is in charge throughout
    start = s.control.stpp_warmup + 20
    for node in emu.controllers:
        for j in node.joints:
            assert _in_charge_share(node.guard_log, j, start, n) > 0.95, j
    for j in s.plant.active_joints:
        mine, base = got["joints"][str(j)], pd["joints"][str(j)]
        assert mine["law"] == "stpp" and base["law"] == "pd"
        assert mine["adaptive_at_end"] is True
        # clearly better: a fifth of PD's RMS error at most (measured: about 1/20 - 1/150)
        assert mine["rms_tracking_error_rad"] < 0.2 * base["rms_tracking_error_rad"], j
        assert mine["max_tracking_error_rad"] < base["max_tracking_error_rad"], j
    # the static budget is never more optimistic than this run
    budget = static_budget(s)
    assert budget.verdict == "meets"
    bounds = {(t.node, t.task): t for t in budget.tasks}
    for node, data in got["nodes"].items():
        for task, stats in data["tasks"].items():
            assert stats["worst_cost_ns"] <= bounds[(node, task)].cost_ns, (node, task)
            assert stats["worst_response_ns"] <= bounds[(node, task)].bound_ns, (node, task)


def test_summary_reports_the_adaptive_share() -> None:
    from rtemu.engine.summary import _adaptive_share

    assert _adaptive_share([], 100) == 0.0
    assert _adaptive_share([(45, True)], 100) == 0.55
    assert _adaptive_share([(10, True), (30, False), (50, True)], 100) == 0.7
    assert _adaptive_share([(10, True)], 0) == 0.0
