"""PlantSim: energy, stick-slip friction, joint limits, input instants, encoders, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import plant as naive
from numpy.testing import assert_array_equal

from rtemu.errors import InputError
from rtemu.plant import DEFAULT_SUBSTEP_NS, HOME, QR, QZ, PlantSim, Puma560

MS = 1_000_000


@pytest.fixture(scope="module")
def robot() -> Puma560:
    return Puma560()


def _volts_for(robot, joint, torque):
    return float(torque * robot.volts_per_newton_metre[joint - 1])


def test_energy_is_conserved_without_friction_and_input() -> None:
    robot = Puma560(B=0, Tc_pos=0, Tc_neg=0, qlim_lower=-100, qlim_upper=100)
    sim = PlantSim(robot, QR + np.array([0, 0.05, 0.1, 0.2, 0.1, 0.1]), qd0=[0.5, 0, 0, 1, -1, 2])
    e0, _ = naive.energy(robot, *sim.state())
    drift, ke_max = 0.0, 0.0
    for k in range(1, 41):
        sim.advance(k * 50 * MS)
        e, ke = naive.energy(robot, *sim.state())
        drift, ke_max = max(drift, abs(e - e0)), max(ke_max, ke)
    assert sim.time_ns == 2_000 * MS and DEFAULT_SUBSTEP_NS == 200_000
    assert ke_max > 10.0  # the arm really fell: tens of joules moved between the forms
    assert drift / ke_max < 1e-6


def _joint1_sim(robot, qd0=0.0):
    return PlantSim(robot, HOME, qd0=[qd0, 0, 0, 0, 0, 0], active_joints=(1,))


@pytest.mark.parametrize(("fraction", "sign", "moves"), [
    (0.95, +1, False),
    (1.05, +1, True),
    (0.95, -1, False),  # 0.95 x 27.24 N m exceeds the + level 24.73: asymmetry matters
    (1.05, -1, True),
])
def test_stiction_holds_below_breakaway_and_slips_above(robot, fraction, sign, moves) -> None:
    level = robot.packed[0, 13] if sign > 0 else -robot.packed[0, 14]  # |G| Tc+, |G| |Tc-|
    assert level == pytest.approx(24.73 if sign > 0 else 27.24, abs=0.01)
    sim = _joint1_sim(robot)
    sim.set_voltage(1, _volts_for(robot, 1, sign * fraction * level), 0)
    modes = []
    for k in range(1, 501):
        sim.advance(k * MS)
        modes.append(sim.joint_modes()[0])
    q, qd = sim.state()
    if moves:
        assert np.sign(q[0] - HOME[0]) == sign and np.sign(qd[0]) == sign
        assert modes.count("stuck") == 0  # released once, never chatters back
    else:
        assert q[0] == HOME[0] and qd[0] == 0.0  # no creep at all
        assert set(modes) == {"stuck"}


def test_arm_with_subbreakaway_gravity_stays_exactly_still(robot) -> None:
    sim = PlantSim(robot, QR)  # gravity loads at qr are below every breakaway level
    sim.advance(1_000 * MS)
    q, qd = sim.state()
    assert_array_equal(q, QR)
    assert_array_equal(qd, np.zeros(6))


def test_sliding_joint_stops_where_coulomb_plus_viscous_predicts(robot) -> None:
    sim = _joint1_sim(robot, qd0=1.0)
    m = robot.inertia(HOME)[0, 0]
    b, c = robot.packed[0, 12], robot.packed[0, 13]
    t_stop = m / b * math.log(1 + b * 1.0 / c)
    q_stop = HOME[0] + m / b * (1.0 + c / b) * (1 - math.exp(-b * t_stop / m)) - c / b * t_stop
    sim.advance(int(t_stop * 1e9) + DEFAULT_SUBSTEP_NS + 1)
    assert sim.joint_modes()[0] == "stuck" and sim.state().qd[0] == 0.0
    assert sim.state().q[0] == pytest.approx(q_stop, abs=1e-6)
    before = sim.state().q[0]
    sim.advance(sim.time_ns + 500 * MS)
    assert sim.state().q[0] == before


def test_joint_limit_stops_the_joint_and_records_one_event(robot) -> None:
    sim = PlantSim(robot, QZ, active_joints=(2, 3))  # j2 gravity 37 N m > breakaway: falls
    lower = robot.param("qlim_lower")[1]
    for k in range(1, 2001):
        sim.advance(k * MS)
        assert sim.state().q[1] >= lower  # never passes through
    assert len(sim.events) == 1
    ev = sim.events[0]
    assert (ev.joint, ev.limit, ev.position) == (2, "lower", lower) and 0 < ev.time_ns < 2000 * MS
    assert sim.joint_modes()[1] == "at_lower" and sim.state().qd[1] == 0.0
    # a drive pulling away from the stop releases it
    sim.set_voltage(2, 10.0, sim.time_ns)
    sim.advance(sim.time_ns + 200 * MS)
    assert sim.state().q[1] > lower and len(sim.events) == 1


def _queued(robot, times: list[int], volts: list[float]) -> PlantSim:
    """A plant at HOME with joint 2's voltages queued, all at once, at their instants."""
    sim = PlantSim(robot, HOME)
    for t, v in zip(times, volts, strict=True):
        sim.set_voltage(2, v, t)
    return sim


def test_inputs_split_steps_exactly_at_their_instants(robot) -> None:
    times = [0, 130_001, 250_000, 777_777, 1_000_000, 1_400_000]
    volts = [1.0, -2.0, 3.5, 0.2, -1.0, 2.0]
    queued = _queued(robot, times, volts)
    queued.advance(2 * MS)
    stepped = PlantSim(robot, HOME)
    for t, v in zip(times, volts, strict=True):
        stepped.advance(t)
        stepped.set_voltage(2, v, t)
    stepped.advance(2 * MS)
    assert_array_equal(queued.state().q, stepped.state().q)
    assert_array_equal(queued.state().qd, stepped.state().qd)
    # ... and a changed instant changes the result (the split is real)
    moved = _queued(robot, [t + (1000 if t == 250_000 else 0) for t in times], volts)
    moved.advance(2 * MS)
    assert moved.state().q[1] != queued.state().q[1]


def test_runs_are_bit_identical(robot) -> None:
    def run():
        sim = PlantSim(robot, QZ, substep_ns=250_000)
        for k in range(200):
            for j in range(1, 7):
                sim.set_voltage(j, 3.0 * math.sin(0.05 * k + j), k * MS + 50_000 * j)
            sim.advance((k + 1) * MS)
        return sim.state(), sim.encoders(), [(e.joint, e.time_ns) for e in sim.events]

    (s1, e1, ev1), (s2, e2, ev2) = run(), run()
    assert_array_equal(s1.q, s2.q)
    assert_array_equal(s1.qd, s2.qd)
    assert_array_equal(e1, e2)
    assert ev1 == ev2


def test_locked_joints_do_not_move(robot) -> None:
    sim = PlantSim(robot, HOME, active_joints=(1, 2, 3))
    for j in range(1, 7):
        sim.set_voltage(j, 8.0, 0)
    sim.advance(300 * MS)
    q, qd = sim.state()
    assert_array_equal(q[3:], HOME[3:])
    assert_array_equal(qd[3:], 0.0)
    assert sim.joint_modes()[3:] == ("locked",) * 3
    assert np.all(q[:3] != HOME[:3])


def test_encoders_are_quantised_positions(robot) -> None:
    sim = PlantSim(robot, HOME + np.array([0.1, 0, -0.1, 0.2, 0.3, -0.4]))
    counts = sim.encoders()
    assert counts.dtype == np.int64
    assert_array_equal(counts, robot.rad_to_counts(sim.state().q))
    back = robot.counts_to_rad(counts)
    assert np.all(np.abs(back - sim.state().q) <= np.abs(1 / robot.counts_per_rad))


@pytest.mark.parametrize(("call", "match"), [
    (lambda r: PlantSim(r, HOME, substep_ns=-5), "substep_ns"),
    (lambda r: PlantSim(r, HOME, substep_ns=0), "substep_ns"),
    (lambda r: PlantSim(r, HOME, substep_ns=1e5), "substep_ns"),
    (lambda r: PlantSim(r, np.zeros(5)), "q0"),
    (lambda r: PlantSim(r, [0, 0, np.nan, 0, 0, 0]), "q0 must be finite"),
    (lambda r: PlantSim(r, [0, 5, 0, 0, 0, 0]), "joint limits"),
    (lambda r: PlantSim(r, HOME, qd0=np.zeros((2, 6))), r"qd0 must have shape \(6,\)"),
    (lambda r: PlantSim(r, HOME, active_joints=(0, 2)), "active_joints"),
    (lambda r: PlantSim(r, HOME, active_joints=()), "active_joints"),
    (lambda r: PlantSim("puma", HOME), "Puma560"),
    (lambda r: PlantSim(r, HOME).set_voltage(7, 1.0, 0), "joint must be"),
    (lambda r: PlantSim(r, HOME).set_voltage(0, 1.0, 0), "joint must be"),
    (lambda r: PlantSim(r, HOME).set_voltage(1, 10.01, 0), "DAC range"),
    (lambda r: PlantSim(r, HOME).set_voltage(1, float("nan"), 0), "finite"),
    (lambda r: PlantSim(r, HOME, t0_ns=5).set_voltage(1, 1.0, 4), "t_ns"),
    (lambda r: PlantSim(r, HOME, t0_ns=5).advance(4), "t_ns"),
])
def test_bad_input_is_a_clear_error(robot, call, match) -> None:
    with pytest.raises(InputError, match=match):
        call(robot)


def test_input_before_a_queued_one_is_rejected(robot) -> None:
    sim = PlantSim(robot, HOME)
    sim.set_voltage(1, 1.0, 500)
    with pytest.raises(InputError, match="last queued input"):
        sim.set_voltage(2, 1.0, 499)


@given(st.integers(1, 6), st.floats(-10.0, 10.0, allow_nan=False))
@settings(max_examples=200, deadline=None)
def test_drive_torque_sign_and_bound(joint, volts) -> None:
    robot = _ROBOT
    got = robot.drive_torque(np.where(np.arange(6) == joint - 1, volts, 0.0))[joint - 1]
    gain = robot.param("G")[joint - 1] * robot.param("Km")[joint - 1] * robot.param("Ka")[joint - 1]
    lsb = robot.param("dac_range")[0] / 2 ** (int(robot.param("dac_bits")[0]) - 1)
    top = (2 ** (int(robot.param("dac_bits")[0]) - 1) - 1) * lsb  # highest code, 1 lsb below 10 V
    err = lsb / 2 if volts <= top else lsb
    assert abs(got - gain * volts) <= abs(gain) * err * (1 + 1e-12)  # DAC rounding only
    assert abs(got) <= abs(gain) * robot.param("Vmax")[joint - 1] + 1e-12
    assert got == 0.0 or np.sign(got) == np.sign(gain * volts)


_ROBOT = Puma560()


def test_encoder_counts_equal_encoders_as_ints(rng) -> None:
    robot = Puma560()
    lo, hi = robot.param("qlim_lower"), robot.param("qlim_upper")
    for _ in range(20):
        sim = PlantSim(robot, rng.uniform(lo, hi))
        got, expected = sim.encoder_counts(), sim.encoders()
        assert got == expected.tolist() and all(type(c) is int for c in got)


@pytest.mark.parametrize("active", [(1, 2, 3), (1, 2, 3, 4, 5, 6)])
def test_encoder_counts_follow_the_motion(robot, active) -> None:
    sim = PlantSim(robot, HOME, active_joints=active)
    moved = set()
    for k in range(200):
        for j in active:
            sim.set_voltage(j, 6.0 * math.sin(0.02 * k + j), k * MS + 300_000)
        sim.advance((k + 1) * MS)
        expected = np.floor(sim.state().q * robot.counts_per_rad).astype(np.int64)
        got = sim.encoders()
        assert_array_equal(got, expected)
        assert sim.encoder_counts() == expected.tolist()
        assert all(type(c) is int for c in sim.encoder_counts())
        moved |= set(np.flatnonzero(got != robot.rad_to_counts(HOME)).tolist())
    assert moved == {j - 1 for j in active}  # every active joint changed its count


def test_inputs_queued_beyond_the_advance_wait_for_their_instant(robot) -> None:
    times = [100_000, 900_000, 1_300_000, 2_500_000, 2_500_000, 4_000_000]
    volts = [2.0, -1.0, 3.0, 0.5, -2.5, 1.0]
    ahead = _queued(robot, times, volts)
    stepped = PlantSim(robot, HOME)
    pending = list(zip(times, volts, strict=True))
    for end in (1 * MS, 2 * MS, 3 * MS, 3 * MS, 5 * MS):  # 3 ms twice: an empty advance
        ahead.advance(end)
        while pending and pending[0][0] <= end:
            t, v = pending.pop(0)
            stepped.set_voltage(2, v, t)
        stepped.advance(end)
        assert_array_equal(ahead.state().q, stepped.state().q)
        assert_array_equal(ahead.state().qd, stepped.state().qd)
        assert_array_equal(ahead.joint_torque, stepped.joint_torque)
    assert ahead.joint_torque[1] == pytest.approx(
        robot.drive_torque([0, 1.0, 0, 0, 0, 0])[1])  # the last input was applied
