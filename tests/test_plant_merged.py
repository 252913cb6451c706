"""The merged plant: locked distal links folded into the last active one give the 6-link dynamics.

``merge_distal`` against a body-by-body composite in world coordinates; the n-link kernels over
the merged table against the 6-link kernels (and the Jacobian references) at random states;
PlantSim runs merged against the same runs forced through 6 links; and the 6-link path against
state hashes recorded from the code before the merge existed.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from naive import plant as naive
from numpy.testing import assert_allclose, assert_array_equal

from rtemu.errors import InputError
from rtemu.plant import HOME, PlantSim, Puma560
from rtemu.plant import _dynamics as dyn
from rtemu.plant.sim import merge_distal

MS = 1_000_000
ROBOTS = {
    "bare": Puma560(),
    "payload": Puma560(payload_kg=2.0, payload_com=(0.02, -0.03, 0.08)),
}


def _random_state(robot, rng, n_rows, n):
    """Rows of (q, qd, qdd, tau): joints 1..n random within limits, n+1..6 at one fixed q0."""
    lo, hi = robot.param("qlim_lower"), robot.param("qlim_upper")
    q0 = rng.uniform(lo, hi)
    q = np.tile(q0, (n_rows, 1))
    q[:, :n] = rng.uniform(lo[:n], hi[:n], (n_rows, n))
    qd, qdd, tau = np.zeros((n_rows, 6)), np.zeros((n_rows, 6)), np.zeros((n_rows, 6))
    qd[:, :n] = rng.uniform(-1.0, 1.0, (n_rows, n))
    qdd[:, :n] = rng.uniform(-5.0, 5.0, (n_rows, n))
    tau[:, :n] = rng.uniform(-40.0, 40.0, (n_rows, n))
    return q0, q, qd, qdd, tau


def _close(got, expected, rtol=1e-12):
    """Agreement to ``rtol`` of the largest magnitude, at least 1 (SI units: N m, kg m^2,
    rad/s^2, all of order 1 or more here), since entries near 0 have no relative scale (the
    gravity load on joint 1 is 0 up to rounding)."""
    assert_allclose(got, expected, rtol=rtol, atol=rtol * max(np.abs(expected).max(), 1.0))


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_merged_body_is_the_composite_of_links_n_to_6(name, n, rng) -> None:
    robot = ROBOTS[name]
    q0, q, *_ = _random_state(robot, rng, 1, n)
    Pm = merge_distal(robot.packed, q0, n)
    assert Pm.shape == (n, dyn.N_COLS) and not Pm.flags.writeable
    assert_array_equal(Pm[:n - 1], robot.packed[:n - 1])
    keep = [c for c in range(dyn.N_COLS) if c not in (
        dyn.C_M, dyn.C_RX, dyn.C_RY, dyn.C_RZ, dyn.C_IXX, dyn.C_IYY, dyn.C_IZZ, dyn.C_IXY,
        dyn.C_IYZ, dyn.C_IXZ)]
    assert_array_equal(Pm[n - 1, keep], robot.packed[n - 1, keep])
    # the merged row, moved to world coordinates with frame n at q, is the composite body
    T = naive.frames(robot, q[0])[n]
    r = Pm[n - 1]
    tensor = np.array([[r[dyn.C_IXX], r[dyn.C_IXY], r[dyn.C_IXZ]],
                       [r[dyn.C_IXY], r[dyn.C_IYY], r[dyn.C_IYZ]],
                       [r[dyn.C_IXZ], r[dyn.C_IYZ], r[dyn.C_IZZ]]])
    expected_m, expected_c, expected_i = naive.composite(robot, q[0], n)
    assert r[dyn.C_M] == pytest.approx(expected_m, rel=1e-14)
    assert_allclose(T[:3, :3] @ r[dyn.C_RX:dyn.C_RZ + 1] + T[:3, 3], expected_c, atol=1e-14)
    _close(T[:3, :3] @ tensor @ T[:3, :3].T, expected_i)


def test_merging_nothing_gives_the_same_table() -> None:
    robot = ROBOTS["payload"]
    got = merge_distal(robot.packed, HOME, 6)
    assert_array_equal(got, robot.packed)
    assert not got.flags.writeable


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_n_link_kernels_on_the_merged_table_equal_the_6_link_ones(name, n, rng) -> None:
    robot = ROBOTS[name]
    rows = 40
    q0, q, qd, qdd, tau = _random_state(robot, rng, rows, n)
    Pm = merge_distal(robot.packed, q0, n)
    # inverse dynamics, friction included
    got = np.zeros((rows, 6))
    dyn._rne_batch(q, qd, qdd, Pm, 1.0, True, got)
    _close(got[:, :n], robot.inverse_dynamics(q, qd, qdd)[:, :n])
    assert_array_equal(got[:, n:], 0.0)  # never written
    # gravity load, also against the Jacobian reference
    zero = np.zeros((rows, 6))
    got = np.zeros((rows, 6))
    dyn._rne_batch(q, zero, zero, Pm, 1.0, False, got)
    _close(got[:, :n], robot.gravity(q)[:, :n])
    for r in range(3):
        _close(got[r, :n], naive.gravity(robot, q[r])[:n], rtol=1e-10)
    # mass matrix, also against the Jacobian reference
    got = np.zeros((rows, 6, 6))
    dyn._inertia_batch(q, Pm, got)
    _close(got[:, :n, :n], robot.inertia(q)[:, :n, :n])
    for r in range(3):
        _close(got[r, :n, :n], naive.inertia(robot, q[r])[:n, :n], rtol=1e-10)
    # forward dynamics with joints n+1..6 locked
    held = np.array([0] * n + [dyn.LOCKED_HELD] * (6 - n), dtype=np.int64)
    got = np.zeros((rows, 6))
    dyn._fd_batch(q, qd, tau, Pm, held, got)
    expected = robot.forward_dynamics(q, qd, tau, active_joints=tuple(range(1, n + 1)))
    _close(got[:, :n], expected[:, :n])
    assert_array_equal(got[:, n:], 0.0)


def _run(robot, q0, active, seconds, *, full=False):
    """A PlantSim run with a voltage change per active joint per 1 ms cycle; per-cycle states."""
    sim = PlantSim(robot, q0, active_joints=active, _full_model=full)
    rows = []
    for k in range(int(seconds * 1000)):
        for i, j in enumerate(active):
            sim.set_voltage(j, 4.0 * math.sin(0.003 * k * (i + 1) + j),
                            k * MS + 170_000 + 2_000 * i)
        sim.advance((k + 1) * MS)
        rows.append(np.concatenate([sim.state().q, sim.state().qd]))
    events = [(e.joint, e.time_ns, e.position, e.limit) for e in sim.events]
    return sim, np.array(rows), events


@pytest.mark.parametrize(("name", "active", "n_links"), [
    ("bare", (1, 2, 3), 3),
    ("payload", (1, 2, 3), 3),
    ("payload", (2, 3), 3),
    ("bare", (1, 2, 4), 4),  # joint 3 locked inside the chain: only 5 and 6 merge
    ("payload", (1, 5), 5),
    ("bare", (6,), 6),
])
def test_merged_plant_follows_the_6_link_plant(name, active, n_links) -> None:
    robot = ROBOTS[name]
    q0 = HOME + np.array([0.0, 0.0, 0.0, 0.7, -0.9, 1.3])
    sim, got, got_events = _run(robot, q0, active, 2.0)
    full, expected, expected_events = _run(robot, q0, active, 2.0, full=True)
    assert sim._n_links == n_links and full._n_links == 6
    assert np.abs(expected[:, :6] - expected[0, :6]).max() > 0.1  # the arm really moved
    assert_allclose(got[:, :6], expected[:, :6], rtol=0, atol=1e-9)  # rad
    assert_allclose(got[:, 6:], expected[:, 6:], rtol=0, atol=1e-7)  # rad/s
    locked = [j - 1 for j in range(1, 7) if j not in active]
    assert_array_equal(got[:, locked], np.tile(q0[locked], (len(got), 1)))
    assert_array_equal(got[:, [6 + i for i in locked]], 0.0)
    assert sim.joint_modes() == full.joint_modes()
    assert [e[:2] + e[3:] for e in got_events] == [e[:2] + e[3:] for e in expected_events]


#: SHA-256 of the per-cycle states, limit events and final modes of :func:`_run` (2 s), recorded
#: from the code before the merge existed (commit bee925a, this platform's libm): all six joints
#: active must stay bit-identical, and so must a run forced through 6 links.
BEFORE = {
    ("bare", (1, 2, 3, 4, 5, 6)):
        "955b42f88cc917af9ed09c419f850138a51019cd624493528f3af701e6f149b7",
    ("payload6", (1, 2, 3, 4, 5, 6)):
        "c05948b13d7916684b3ca4d97f8ebc8773fd0c787fdb415e50e6cabf78218ac4",
    ("bare", (1, 2, 3)):
        "05f1860318251bd7f1341609873774f95cacb82a54c401c3abe15926bf830572",
}
_BEFORE_ROBOTS = {"bare": Puma560(),
                  "payload6": Puma560(payload_kg=1.5, payload_com=(0.01, -0.02, 0.05))}


@pytest.mark.parametrize(("name", "active"), list(BEFORE))
def test_6_link_path_is_bit_identical_to_before(name, active) -> None:
    # all six active: the default path; fewer: forced through the 6 links
    sim, states, events = _run(_BEFORE_ROBOTS[name], HOME, active, 2.0, full=len(active) < 6)
    h = hashlib.sha256(states.tobytes())
    h.update(repr(events).encode())
    h.update(repr(sim.joint_modes()).encode())
    assert h.hexdigest() == BEFORE[(name, active)]


@pytest.mark.parametrize(("args", "match"), [
    ((HOME, 0), "n must be a link count"),
    ((HOME, 7), "n must be a link count"),
    ((HOME, True), "n must be a link count"),
    ((HOME, 3.0), "n must be a link count"),
    ((np.zeros(5), 3), "q0 shape"),
])
def test_merge_distal_rejects_bad_input(args, match) -> None:
    with pytest.raises(InputError, match=match):
        merge_distal(Puma560().packed, *args)
