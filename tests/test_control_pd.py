"""Fixed-gain PD baseline: law and op counts, njit-callability, tracking and holding the arm."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_model.ops import N_OP_KINDS, OP_ADD, OP_CMP, OP_MUL, OpCount
from rtemu._numba import njit
from rtemu.control.pd import PdController, _pd_step, ops_per_step, pd_gains
from rtemu.errors import InputError
from rtemu.plant import HOME, PlantSim, Puma560, trajectory
from rtemu.plant.trajectory import DWELL_S, segment_time

MS = 1_000_000


@pytest.mark.parametrize(("r", "y", "ff", "use_ff", "expected_ops"), [
    (0.01, 0.0, 0.0, False, OpCount(mul=3, add=4, cmp=2)),   # inside the clamp
    (0.01, 0.0, 0.5, True, OpCount(mul=3, add=5, cmp=2)),    # feed-forward adds one add
    (1.00, 0.0, 0.0, False, OpCount(mul=3, add=4, cmp=1)),   # upper clamp: one compare
    (-1.0, 0.0, 0.0, False, OpCount(mul=3, add=4, cmp=2)),   # lower clamp: two compares
])
def test_law_and_ops_per_path(r, y, ff, use_ff, expected_ops) -> None:
    pd = PdController([400.0], [20.0], u_max=10.0, gravity_ff=use_ff)
    pd.step([0.0], [0.0], [y - 0.001])  # primes the previous measurement
    out = pd.step([r], [0.1], [y], [ff])
    expected = 400.0 * (r - y) + 20.0 * (0.1 - 0.001 / 1e-3) + (ff if use_ff else 0.0)
    assert out.u[0] == pytest.approx(np.clip(expected, -10, 10), rel=1e-12)
    assert out.ops == expected_ops


@pytest.mark.parametrize("gravity_ff", [False, True])
def test_counted_ops_equal_the_closed_form(rng, gravity_ff) -> None:
    pd = PdController(rng.uniform(50, 500, 3), rng.uniform(1, 20, 3), gravity_ff=gravity_ff)
    for _ in range(50):
        out = pd.step(rng.uniform(-0.05, 0.05, 3), rng.uniform(-1, 1, 3),
                      rng.uniform(-0.05, 0.05, 3), rng.uniform(-2, 2, 3))
        n_high = int(np.sum(out.u == pd.u_max))
        assert out.ops == ops_per_step(3, gravity_ff=gravity_ff, n_clamped_high=n_high)


def test_kernel_is_callable_from_compiled_code() -> None:
    @njit(cache=False)
    def two_samples(kp, kd, ops):
        y_prev, u = np.zeros(2), np.zeros(2)
        z = np.zeros(2)
        for y in (0.0, 0.002):
            _pd_step(kp, kd, z + 0.01, z, z + y, y_prev, z, False, 1000.0, 10.0, u, ops)
        return u

    ops = np.zeros(N_OP_KINDS, dtype=np.int64)
    u = two_samples(np.array([100.0, 200.0]), np.array([1.0, 2.0]), ops)
    np.testing.assert_allclose(u, [100 * 0.008 - 2.0, 200 * 0.008 - 4.0])
    assert (ops[OP_MUL], ops[OP_ADD], ops[OP_CMP]) == (12, 16, 8)


def _closed_loop(kind, *, gravity_ff, duration_s=None, hold=False):
    """Major axes (wrist locked) under PD at 1 ms; the command lands 300 us after sampling."""
    robot = Puma560()
    joints = (1, 2, 3)
    idx = np.array(joints) - 1
    vpn = robot.volts_per_newton_metre
    kp, kd = pd_gains(np.diag(robot.inertia(HOME))[idx], vpn[idx], bandwidth_hz=5.0)
    pd = PdController(kp, kd, gravity_ff=gravity_ff)
    if hold:
        n = round(duration_s * 1000) + 1
        q_ref, qd_ref = np.tile(HOME, (n, 1)), np.zeros((n, 6))
    else:
        tr = trajectory(kind, joints=joints, duration_s=duration_s)
        q_ref, qd_ref = tr.q, tr.qd
    sim = PlantSim(robot, HOME, active_joints=joints)
    err, sat = [], 0
    for k in range(len(q_ref)):
        t = k * MS
        sim.advance(t)
        err.append(sim.state().q[idx] - q_ref[k, idx])
        y = robot.counts_to_rad(sim.encoders())[idx]
        ff = (robot.gravity(q_ref[k]) * vpn)[idx] if gravity_ff else None
        out = pd.step(q_ref[k, idx], qd_ref[k, idx], y, ff)
        sat += int(np.sum(np.abs(out.u) >= 10.0))
        for n, j in enumerate(joints):
            sim.set_voltage(j, float(out.u[n]), t + 300_000)
    err = np.array(err)
    return np.sqrt(np.mean(err**2, axis=0)), np.max(np.abs(err), axis=0), sat / err.size, sim


@pytest.mark.parametrize(("kind", "gravity_ff", "rms_bound"), [
    ("slow", True, 0.010),
    ("fast", True, 0.012),
    ("fast", False, 0.015),
])
def test_tracks_slow_and_fast_trajectories(kind, gravity_ff, rms_bound) -> None:
    one_round_trip = 2 * (segment_time(kind) + DWELL_S)
    rms, worst, saturated, sim = _closed_loop(kind, gravity_ff=gravity_ff,
                                              duration_s=one_round_trip)
    print(f"PD {kind} ff={gravity_ff}: RMS {rms} rad, max {worst} rad, saturated {saturated:.2%}")
    assert np.all(rms < rms_bound)
    assert saturated < 0.02  # the drives are sized so the fast trajectory rarely saturates
    assert sim.events == []


def test_holds_position_against_gravity() -> None:
    _, worst, _, sim = _closed_loop(None, gravity_ff=True, duration_s=1.0, hold=True)
    assert np.all(worst < 1e-3)
    _, worst, _, sim = _closed_loop(None, gravity_ff=False, duration_s=1.0, hold=True)
    # without feed-forward joint 2 sags until P action plus static friction carry 32 N m
    assert np.all(worst < 0.01)
    q_end = sim.state().q.copy()
    assert np.all(sim.state().qd == 0.0)  # at rest (stuck), not drifting
    sim.advance(sim.time_ns + 100 * MS)  # the last command is held: nothing moves
    np.testing.assert_array_equal(sim.state().q, q_end)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: PdController([1.0, 2.0], [1.0]), "kd"),
    (lambda: PdController([np.nan], [1.0]), "kp"),
    (lambda: PdController([1.0], [1.0], period_ns=0), "period_ns"),
    (lambda: PdController([1.0], [1.0], u_max=-1), "u_max"),
    (lambda: PdController([1.0], [1.0]).step([0.0, 1.0], [0.0], [0.0]), "r must be"),
    (lambda: PdController([1.0], [1.0]).step([0.0], [0.0], [np.inf]), "y must be"),
    (lambda: pd_gains([1.0, -1.0], [1.0, 1.0]), "inertia"),
    (lambda: pd_gains([1.0], [1.0], bandwidth_hz=0), "bandwidth_hz"),
])
def test_bad_input_is_a_clear_error(call, match) -> None:
    with pytest.raises(InputError, match=match):
        call()
