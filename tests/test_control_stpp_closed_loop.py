"""The self-tuning law on the emulated PUMA 560 (joints 1-3, 1 ms, slow trajectory), vs PD alone.

The engine's order per sample: encoder reading, RLS update, PD output (the fallback), the law,
the applied input into the RLS history. Two honest properties, measured over 2 s after a
0.5 s warm-up:

* with the RLS started from the joint's physical model (``joint_model``: inertia at the start
  pose, joint-referred viscous friction, drive gain) and a covariance on the scale of the
  parameters, the adaptive law is in charge all the time and tracks better than PD: ten times
  better with ramp tracking (the default), and by the reference model's lag without it;
* started from theta(0) = 0, the paper's set-up, the 1 ms estimate of |B(1)| is 30-100 times
  too large for seconds, and the guard's window on |B(1)| keeps PD in charge: tracking is PD's.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rtemu.control.stpp import SelfTuningPolePlacement, joint_model

JOINTS = (1, 2, 3)
DURATION_S = 2.0
SKIP = 500  # samples of warm-up excluded from the figures
WINDOW = 4.0  # |B(1)| accepted within a factor 4 of the physical value (pose, payload)


def closed_loop(law: str, *, prior: bool = False, kind: str = "marma", ramp: bool = True):
    """Tracking errors (rad) and the adaptive-law flags, per sample and joint."""
    from rtemu.control.pd import PdController, pd_gains
    from rtemu.ident import Rls, make_structure
    from rtemu.ident.kernel import _push_input, _rls_update
    from rtemu.plant import Puma560
    from rtemu.plant.sim import PlantSim
    from rtemu.plant.trajectory import trajectory

    robot = Puma560()
    ref = trajectory("slow", joints=JOINTS, duration_s=DURATION_S, dt_ns=1_000_000)
    idx = np.array(JOINTS) - 1
    q0 = ref.q[0]
    sim = PlantSim(robot, q0, active_joints=JOINTS)
    inertia = np.diag(robot.inertia(q0))[idx]
    vpn = robot.volts_per_newton_metre[idx]
    viscous = (robot.param("B") * robot.param("G") ** 2)[idx]
    u_max = float(robot.param("dac_range")[0])
    kp, kd = pd_gains(inertia, vpn)
    pd = PdController(kp, kd, period_ns=1_000_000, u_max=u_max)
    cpr = robot.counts_per_rad[idx]
    st = make_structure(kind, na=2, nb=2, nc=2, m=2)
    rls, ctl = [], []
    for c in range(len(JOINTS)):
        model = joint_model(inertia[c], viscous[c], vpn[c], 1e-3)
        theta0 = np.zeros(st.n_params)
        theta0[:4] = model
        rls.append(Rls(st, forgetting=0.95, p0=1e-6 if prior else 1000.0,
                       theta0=theta0 if prior else None))
        b1 = abs(model[2] + model[3])
        ctl.append(SelfTuningPolePlacement(
            2, 2, 1, period_s=1e-3, u_max=u_max, b_sign=int(np.sign(vpn[c])),
            b_sum_min=b1 / WINDOW, b_sum_max=b1 * WINDOW, ramp_tracking=ramp))
    ops = np.zeros(8, dtype=np.int64)
    err = np.empty((len(ref), len(JOINTS)))
    active = np.zeros_like(err, dtype=bool)
    for k in range(len(ref)):
        t = int(ref.t_ns[k])
        sim.advance(t)
        y = sim.encoders()[idx].astype(np.float64) / cpr
        u_pd = pd.step(ref.q[k, idx], ref.qd[k, idx], y).u
        for c, j in enumerate(JOINTS):
            r = rls[c]
            _rls_update(r._layout, r._theta, r._P, r.hist, y[c], r.forgetting, r.max_trace, ops)
            u = float(u_pd[c])
            if law == "stpp":
                u = ctl[c].step(r._theta, y[c], ref.q[k, idx[c]], u)
                active[k, c] = ctl[c].active
            _push_input(r._layout, r.hist, u)
            sim.set_voltage(j, u, t)
        err[k] = ref.q[k, idx] - y
    return err[SKIP:], active[SKIP:]


def rms(e: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(e * e, axis=0))


@pytest.fixture(scope="module")
def pd_errors() -> np.ndarray:
    err, _ = closed_loop("pd")
    return err


def test_joint_model_matches_a_fine_simulation_of_the_joint():
    j, c, v, t = 3.7, 5.8, -0.175, 1e-3
    got = joint_model(j, c, v, t)
    # y(k) from two held inputs, by explicit Euler over 20000 sub-steps per period
    n = 20000
    h = t / n
    q = qd = 0.0
    ys = []
    for u in (1.0, 0.0, 0.0):
        for _ in range(n):
            q, qd = q + h * qd, qd + h * (u / v - c * qd) / j
        ys.append(q)
    # from rest: y1 = b1, y2 = a1 y1 + b2
    expected_b1, expected_b2 = ys[0], ys[1] - got[0] * ys[0]
    assert_allclose(got[2:], [expected_b1, expected_b2], rtol=1e-3)
    assert_allclose(got[:2], [1 + np.exp(-c / j * t), -np.exp(-c / j * t)], rtol=1e-12)
    # and y3 = a1 y2 + a2 y1 (no input any more)
    assert_allclose(ys[2], got[0] * ys[1] + got[1] * ys[0], rtol=1e-3)


@pytest.mark.parametrize("kind", ["marma", "varmax"])
def test_with_a_physical_prior_the_law_is_in_charge_and_beats_pd(pd_errors, kind):
    err, active = closed_loop("stpp", prior=True, kind=kind)
    assert active.mean(axis=0).min() > 0.95
    got, baseline = rms(err), rms(pd_errors)
    assert np.all(got < 0.1 * baseline), (got, baseline)
    assert np.all(np.abs(err).max(axis=0) < 0.1 * np.abs(pd_errors).max(axis=0))


def test_without_ramp_tracking_the_reference_models_lag_sets_the_error(pd_errors):
    err, active = closed_loop("stpp", prior=True, ramp=False)
    assert active.mean(axis=0).min() > 0.95
    got, baseline = rms(err), rms(pd_errors)
    assert np.all(got < baseline), (got, baseline)
    # T = t0 Ao, no velocity feed-forward: the error is the same on every joint, the lag
    # 2 zeta / wn times the trajectory's speed (the joints move alike, scaled to their ranges)
    assert np.ptp(got) < 0.1 * got.mean()


def test_from_zero_the_guard_keeps_pd_in_charge_and_tracking_is_pds(pd_errors):
    err, active = closed_loop("stpp", prior=False)
    assert active.mean() < 0.05
    assert np.all(rms(err) <= 1.02 * rms(pd_errors)), (rms(err), rms(pd_errors))
    assert np.all(np.abs(err).max(axis=0) <= 1.05 * np.abs(pd_errors).max(axis=0))
