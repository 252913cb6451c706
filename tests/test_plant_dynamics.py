"""Puma560 dynamics against the Robotics Toolbox, pinocchio and the Jacobian references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from naive import plant as naive
from numpy.testing import assert_allclose

from rtemu.errors import InputError
from rtemu.plant import QN, QR, QS, QZ, PlantSim, Puma560
from rtemu.plant.params import as_markdown


@pytest.fixture(scope="module")
def robot() -> Puma560:
    return Puma560()


@pytest.fixture(scope="module")
def rtb_puma():
    rtb = pytest.importorskip("roboticstoolbox")
    return rtb.models.DH.Puma560()


def _states(rng, n=100):
    q = rng.uniform(-math.pi, math.pi, (n, 6))
    qd = rng.uniform(-2, 2, (n, 6))
    qdd = rng.uniform(-5, 5, (n, 6))
    return q, qd, qdd


def _rel(got, expected):
    scale = np.maximum(np.abs(expected), 1.0)
    return np.max(np.abs(got - expected) / scale)


# ---- puma560.md section 5.3 as fixed regression cases -----------------------------------------
@pytest.mark.parametrize(("pose", "payload", "expected"), [
    (QZ, 0.0, (0, 37.483667, 0.248929, 0, 0, 0)),
    (QR, 0.0, (0, -0.775235, 0.248929, 0, 0, 0)),
    (QS, 0.0, (0, 46.006938, 8.772200, 0, 0.028253, 0)),
    (QN, 0.0, (0, 31.639880, 6.035138, 0, 0.028253, 0)),
    (QN, 2.5, (0, 48.716715, 15.623786, 0, 2.480753, 0)),
])
def test_gravload_reference_values(pose, payload, expected) -> None:
    got = Puma560(payload_kg=payload, payload_com=(0, 0, 0.1)).gravity(pose)
    assert_allclose(got, expected, atol=1e-6)


@pytest.mark.parametrize(("pose", "jm", "expected"), [
    (QZ, None, (3.961126, 4.456622, 0.938653, 0.192431, 0.171348, 0.194105)),
    (QN, None, (3.659375, 4.413742, 0.937842, 0.192532, 0.171348, 0.194105)),
    (QZ, 0.0, (3.177096, 2.131807, 0.361779, 0.00164, 0.000642, 0.00004)),
])
def test_inertia_diagonal_reference_values(pose, jm, expected) -> None:
    robot = Puma560() if jm is None else Puma560(Jm=jm)
    assert_allclose(np.diag(robot.inertia(pose)), expected, atol=1e-6)


def test_inertia_offdiagonal_reference_values(robot) -> None:
    M = robot.inertia(QZ)
    expected = {(0, 1): -0.162665, (0, 2): -0.138914, (0, 3): 0.00164, (0, 4): -0.000432,
                (0, 5): 0.00004, (1, 2): 0.372736, (1, 4): 0.001886, (2, 4): 0.001886,
                (3, 5): 0.00004}
    for i in range(6):
        for k in range(i + 1, 6):
            assert M[i, k] == pytest.approx(expected.get((i, k), 0.0), abs=1e-6), (i, k)
    assert_allclose(M, M.T, rtol=0, atol=0)


@pytest.mark.parametrize(("name", "expected"), [
    ("rne", (30.637638, 54.781365, 16.317402, 1.247779, 1.083684, 0.605758)),
    ("rne_nofriction", (3.005342, 36.448241, 7.237957, 0.190349, 0.204036, 0.194170)),
    ("friction+", (-27.632295, -18.333124, -9.079445, -1.057430, -0.879648, -0.411588)),
    ("friction-", (30.136739, 12.403299, 7.629374, 1.490838, 1.256525, 0.913115)),
    ("accel0", (-0.661997, -6.929291, -3.771484, -0.008654, -0.036888, 0.000001)),
    ("accel", (-8.416576, -11.335793, -10.763705, -5.603546, -5.052962, -2.119821)),
])
def test_qn_reference_values(robot, name, expected) -> None:
    half, one, zero = np.full(6, 0.5), np.ones(6), np.zeros(6)
    got = {
        "rne": lambda: robot.inverse_dynamics(QN, half, one),
        "rne_nofriction": lambda: robot.inverse_dynamics(QN, half, one, friction=False),
        "friction+": lambda: robot.friction(half),
        "friction-": lambda: robot.friction(-half),
        "accel0": lambda: robot.forward_dynamics(QN, zero, zero),
        "accel": lambda: robot.forward_dynamics(QN, half, zero),
    }[name]()
    assert_allclose(got, expected, atol=1e-6)


# ---- the toolbox at random states ---------------------------------------------------------------
def test_inverse_dynamics_matches_rtb(robot, rtb_puma, rng) -> None:
    q, qd, qdd = _states(rng)
    got = robot.inverse_dynamics(q, qd, qdd)
    expected = rtb_puma.rne(q, qd, qdd)
    assert _rel(got, expected) < 1e-9


def test_inertia_and_gravity_match_rtb(robot, rtb_puma, rng) -> None:
    q, _, _ = _states(rng, 50)
    got_m, got_g = robot.inertia(q), robot.gravity(q)
    for k in range(len(q)):
        assert _rel(got_m[k], rtb_puma.inertia(q[k])) < 1e-9
        assert _rel(got_g[k], rtb_puma.gravload(q[k])) < 1e-9


def test_forward_dynamics_matches_rtb(robot, rtb_puma, rng) -> None:
    q, qd, _ = _states(rng, 50)
    qd[np.abs(qd) < 1e-3] = 0.1  # friction compared away from zero velocity
    tau = rng.uniform(-30, 30, (50, 6))
    got = robot.forward_dynamics(q, qd, tau)
    expected = np.array([rtb_puma.accel(q[k], qd[k], tau[k]) for k in range(len(q))])
    assert _rel(got, expected) < 1e-9


def test_payload_matches_rtb(rtb_puma, rng) -> None:
    robot = Puma560(payload_kg=2.5, payload_com=(0.03, -0.02, 0.1))
    rtb_puma.payload(2.5, [0.03, -0.02, 0.1])
    try:
        q, qd, qdd = _states(rng, 30)
        assert _rel(robot.inverse_dynamics(q, qd, qdd), rtb_puma.rne(q, qd, qdd)) < 1e-9
    finally:
        rtb_puma.payload(0)


# ---- pinocchio, built from the same table ----------------------------------------------------
def _pinocchio_model(robot):
    pin = pytest.importorskip("pinocchio")
    d, a, alpha = robot.param("d"), robot.param("a"), robot.param("alpha")
    com, inertia = robot.param("com").reshape(6, 3), robot.param("inertia").reshape(6, 3)
    model = pin.Model()

    def link_tf(j):
        tz = pin.SE3(np.eye(3), np.array([0, 0, d[j]]))
        tx = pin.SE3(np.eye(3), np.array([a[j], 0, 0]))
        c, s = math.cos(alpha[j]), math.sin(alpha[j])
        rx = pin.SE3(np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), np.zeros(3))
        return tz * tx * rx

    parent = 0
    for j in range(6):
        placement = pin.SE3.Identity() if j == 0 else link_tf(j - 1)
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{j + 1}")
        model.appendBodyToJoint(parent, pin.Inertia(robot.param("mass")[j], com[j],
                                                    np.diag(inertia[j])), link_tf(j))
    model.armature = robot.param("Jm") * robot.param("G") ** 2
    model.gravity.linear = np.array([0, 0, -robot.param("gravity")[0]])
    return pin, model


def test_forward_dynamics_matches_pinocchio_without_friction(rng) -> None:
    robot = Puma560(B=0.0, Tc_pos=0.0, Tc_neg=0.0)
    pin, model = _pinocchio_model(robot)
    data = model.createData()
    q, qd, _ = _states(rng, 100)
    tau = rng.uniform(-30, 30, (100, 6))
    got = robot.forward_dynamics(q, qd, tau)
    expected = np.array([pin.aba(model, data, q[k], qd[k], tau[k]) for k in range(100)])
    assert _rel(got, expected) < 1e-9


# ---- the Jacobian references (tests/naive) ----------------------------------------------------
def test_inertia_and_gravity_match_jacobian_reference(robot, rng) -> None:
    for q in rng.uniform(-math.pi, math.pi, (20, 6)):
        assert_allclose(robot.inertia(q), naive.inertia(robot, q), rtol=1e-10, atol=1e-12)
        assert_allclose(robot.gravity(q), naive.gravity(robot, q), rtol=1e-10, atol=1e-12)


def test_locked_joints_solve_the_reduced_system(robot, rng) -> None:
    for _ in range(10):
        q = rng.uniform(-math.pi, math.pi, 6)
        qd = np.zeros(6)
        qd[1:3] = rng.uniform(-2, 2, 2)
        tau = rng.uniform(-30, 30, 6)
        got = robot.forward_dynamics(q, qd, tau, active_joints=(2, 3))
        bias = robot.inverse_dynamics(q, qd, np.zeros(6))  # includes friction, as accel
        expected = np.zeros(6)
        expected[1:3] = np.linalg.solve(robot.inertia(q)[1:3, 1:3], (tau - bias)[1:3])
        assert_allclose(got, expected, rtol=1e-10, atol=1e-12)


def test_forward_inverts_inverse_dynamics(robot, rng) -> None:
    q, qd, qdd = _states(rng, 50)
    tau = robot.inverse_dynamics(q, qd, qdd)
    assert_allclose(robot.forward_dynamics(q, qd, tau), qdd, rtol=1e-9, atol=1e-9)


def test_drive_torque_matches_step_by_step_reference(robot, rng) -> None:
    volts = rng.uniform(-10, 10, (20, 6))
    volts[0] = 10.0
    volts[1] = -10.0
    got = robot.drive_torque(volts)
    expected = [[naive.drive_torque(robot, v[j], j + 1) for j in range(6)] for v in volts]
    assert_allclose(got, expected, rtol=1e-14, atol=0)  # G Km Ka is precomputed as one product
    # the gear sign reaches the joint: +V on joint 1 (G < 0) gives a negative torque
    assert got[0, 0] < 0 < got[0, 1]


# ---- table and bad input --------------------------------------------------------------------
def test_table_marks_every_unsourced_quantity_as_assumption(robot) -> None:
    for name in ("Ka", "Vmax", "dac_range", "dac_bits", "encoder_cpr", "qd_max", "Km",
                 "breakaway_ratio"):
        p = robot.params[name]
        assert p.assumption and p.reasoning, name
    assert not robot.params["G"].assumption
    r2 = Puma560(Ka=0.5)
    assert r2.params["Ka"].source == "override" and r2.param("Ka").tolist() == [0.5] * 6
    text = as_markdown(robot.params)
    assert all(f"| {name} |" in text for name in robot.params)
    with pytest.raises(TypeError):
        robot.params["Ka"] = None  # read-only


@pytest.mark.parametrize(("call", "match"), [
    (lambda r: Puma560(nope=1), "unknown PUMA 560 parameter 'nope'"),
    (lambda r: Puma560(Km=(1, 2)), "'Km' must have shape"),
    (lambda r: Puma560(G=0), "'G' must be non-zero"),
    (lambda r: Puma560(payload_kg=-1), "payload_kg"),
    (lambda r: Puma560(payload_com=(0, 0)), "payload_com"),
    (lambda r: r.gravity(np.zeros(5)), r"q must have shape \(6,\)"),
    (lambda r: r.inertia([0, 0, np.nan, 0, 0, 0]), "q must be finite"),
    (lambda r: r.forward_dynamics(np.zeros((2, 6)), np.zeros((3, 6)), np.zeros((2, 6))),
     "same number of rows"),
    (lambda r: r.drive_torque(np.full(6, 10.5)), "DAC range"),
])
def test_bad_input_is_a_clear_error(robot, call, match) -> None:
    with pytest.raises(InputError, match=match):
        call(robot)


def test_encoder_conversion_round_trips(robot, rng) -> None:
    q = rng.uniform(-2, 2, (10, 6))
    counts = robot.rad_to_counts(q)
    assert counts.dtype == np.int64
    back = robot.counts_to_rad(counts)
    step = np.abs(1.0 / robot.counts_per_rad)
    assert np.all(np.abs(back - q) <= step + 1e-15)
    assert_allclose(robot.rad_to_counts(back + 0.5 / robot.counts_per_rad), counts)


@pytest.mark.nojit
def test_kernels_run_as_plain_python() -> None:
    """NUMBA_DISABLE_JIT=1 in a subprocess: tracebacks and coverage reach the kernel bodies."""
    from conftest import nojit_python

    code = (
        "import numpy as np\n"
        "from rtemu.plant import Puma560, PlantSim, QZ, QN\n"
        "r = Puma560()\n"
        "s = PlantSim(r, QN)\n"
        "s.set_voltage(2, 1.0, 100_000)\n"
        "s.advance(2_000_000)\n"
        "print(repr(float(r.gravity(QZ)[1])), repr(float(s.state().q[1])))\n"
    )
    out = nojit_python(code).split()
    sim = PlantSim(Puma560(), QN)
    sim.set_voltage(2, 1.0, 100_000)
    sim.advance(2_000_000)
    assert float(out[0]) == pytest.approx(37.483667, abs=1e-6)
    assert float(out[1]) == pytest.approx(sim.state().q[1], rel=1e-12, abs=1e-15)
