"""The pymunk planar model of joints 2-3 as an independent check of the rigid-body model."""

from __future__ import annotations

import numpy as np
import pytest

from rtemu.errors import InputError
from rtemu.plant import QS, QZ, PlantSim, Puma560

pytest.importorskip("pymunk")
from rtemu.plant.planar import PlanarPuma, planar_bodies


@pytest.mark.parametrize("q23", [(0.0, 0.0), (0.0, -np.pi / 2), (0.3, -1.2), (2.0, 0.5),
                                 (-0.6, -3.5)])
def test_static_gravity_equals_rigid_body_model(q23) -> None:
    robot = Puma560()
    q = np.array([0.0, q23[0], q23[1], 0.0, 0.0, 0.0])
    got = PlanarPuma(robot, q).gravity_torques()
    expected = robot.gravity(q)[1:3]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


def test_planar_parameters_match_the_reference_note() -> None:
    b = planar_bodies(Puma560(), QZ)
    m2, c2, i2, p2 = b["link2"]
    m3, c3, i3, p3 = b["link3_6"]
    assert (m2, i2) == (17.4, 0.539)
    np.testing.assert_allclose(c2, (0.0680, 0.6778), atol=1e-4)
    np.testing.assert_allclose((m3, i3), (6.05, 0.2295), atol=1e-4)
    np.testing.assert_allclose(c3, (0.4360, 0.8196), atol=1e-4)
    np.testing.assert_allclose(p2, (0.0, 0.67183), atol=1e-12)
    np.testing.assert_allclose(p3, (0.4318, 0.67183), atol=1e-12)


def _max_error(dt_s: float) -> np.ndarray:
    """Free fall from qz for 1 s: pymunk at ``dt_s`` vs PlantSim (joints 2-3, Jm = 0)."""
    robot = Puma560(Jm=0, B=0, Tc_pos=0, Tc_neg=0, qlim_lower=-100, qlim_upper=100)
    pm = PlanarPuma(robot, QZ)
    sim = PlantSim(robot, QZ, active_joints=(2, 3))
    per_ms = round(1e-3 / dt_s)
    err = np.zeros(2)
    for k in range(1, round(1.0 / dt_s) + 1):
        pm.step(dt_s)
        if k % per_ms == 0:
            sim.advance(k // per_ms * 1_000_000)
            err = np.maximum(err, np.abs(np.array(pm.angles()) - sim.state().q[1:3]))
    return err


def test_dynamics_agree_to_first_order_and_improve_with_smaller_step() -> None:
    coarse, fine = _max_error(1e-3), _max_error(2e-4)
    assert np.all(coarse < 0.05)  # ~1.7e-2 / 2.9e-2 rad after a 3 rad fall (puma560.md 6)
    assert np.all(fine < 0.3 * coarse)  # first order: 5x smaller step, ~5x smaller error


def test_driven_motion_through_the_drive_chain_agrees() -> None:
    """tau = g(qz) + [2, 1] sin(2 pi t), sent as voltages (32-bit DAC) every 1 ms to PlantSim
    and as the same zero-order-hold torques to pymunk (puma560.md 6: ~3e-3 / 1.1e-2 rad)."""
    robot = Puma560(Jm=0, B=0, Tc_pos=0, Tc_neg=0, dac_bits=32, qlim_lower=-100, qlim_upper=100)
    vpn = robot.volts_per_newton_metre
    g = robot.gravity(QZ)
    pm = PlanarPuma(robot, QZ)
    sim = PlantSim(robot, QZ, active_joints=(2, 3))
    err = np.zeros(2)
    for k in range(1000):
        t = k * 1e-3
        tau = g[1:3] + np.array([2.0, 1.0]) * np.sin(2 * np.pi * t)
        sim.set_voltage(2, float(tau[0] * vpn[1]), k * 1_000_000)
        sim.set_voltage(3, float(tau[1] * vpn[2]), k * 1_000_000)
        sim.advance((k + 1) * 1_000_000)
        applied = sim.joint_torque[1:3]
        np.testing.assert_allclose(applied, tau, atol=3e-8)  # 32-bit DAC: ~2e-8 N m steps
        pm.step(1e-3, *applied)
        err = np.maximum(err, np.abs(np.array(pm.angles()) - sim.state().q[1:3]))
    assert np.all(err < [0.01, 0.03])
    assert np.ptp(sim.state().q) > 0  # it moved


def test_plane_requires_joint1_at_zero() -> None:
    with pytest.raises(InputError, match="q1 = 0"):
        planar_bodies(Puma560(), QS + np.array([0.1, 0, 0, 0, 0, 0]))
