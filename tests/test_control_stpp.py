"""Self-tuning pole placement: design vs a Sylvester solve, closed loop, guard, op counts, input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import nojit_python
from naive.control import (
    CountedStpp,
    closed_loop,
    model_response,
    plant_polys,
    ramp_feedforward,
    simulate_plant,
    sylvester_design,
)
from numpy.testing import assert_allclose

from rtemu.control import stpp
from rtemu.control.stpp import CODE_BRANCH, SelfTuningPolePlacement, ops_per_step
from rtemu.errors import InputError

# A PUMA-like joint at 1 ms: K / (s (s + c)) with zero-order hold, c = 5 1/s, K = 50 rad/(V s^2)
T_S = 1e-3
POLE = float(np.exp(-5.0 * T_S))
B1, B2 = 2.49583854e-05, 2.49168227e-05
THETA = np.array([1.0 + POLE, -POLE, B1, B2])

STRUCTURES = [  # na, nb, nk, integral, check_r_stable
    (2, 2, 1, True, True),
    (2, 2, 1, False, True),
    (1, 1, 1, True, True),
    (1, 2, 1, True, False),
    (3, 2, 2, True, True),
    (2, 3, 3, False, True),
    (2, 1, 2, True, False),
]


def random_theta(rng, na, nb):
    """A stable plant with real zeros inside |z| < 0.5 (well-conditioned Sylvester matrix)."""
    a = -np.poly(rng.uniform(0.2, 0.9, na))[1:]
    b = np.poly(rng.uniform(-0.5, 0.5, nb - 1)) * rng.uniform(0.5, 2.0)
    return np.r_[a, b]


def make(na=2, nb=2, nk=1, integral=True, check_r=True, **kw):
    kw.setdefault("wn", 30.0)
    kw.setdefault("zeta", 0.7)
    return SelfTuningPolePlacement(na, nb, nk, period_s=T_S, integral=integral,
                                   check_r_stable=check_r, **kw)


def reference(ctl, theta):
    ac = np.convolve(ctl.am, ctl.ao)
    return sylvester_design(theta[:ctl.na], theta[ctl.na:ctl.na + ctl.nb], ctl.nk, ac, ctl.ao,
                            ctl.am.sum(), ctl.integral,
                            am=ctl.am if ctl.ramp_tracking else None)


def t1_poly(ctl, b):
    """The reference filter after Ao cancels: t0, or [t0, t1] with ramp tracking."""
    if ctl.ramp_tracking:
        return ramp_feedforward(ctl.am, b, ctl.nk)
    return ctl.am.sum() / np.sum(b)


@pytest.mark.parametrize(("na", "nb", "nk", "integral", "check_r"), STRUCTURES)
def test_design_matches_sylvester_solve(rng, na, nb, nk, integral, check_r):
    ctl = make(na, nb, nk, integral, check_r, wn=20.0, zeta=0.8)
    for _ in range(20):
        theta = random_theta(rng, na, nb)
        got = ctl.design(theta)
        R, S, T, _ = reference(ctl, theta)
        for g, e in ((got.R, R), (got.S, S), (got.T, T)):
            assert_allclose(g, e, rtol=1e-9, atol=1e-9 * np.abs(e).max())
        # and the Diophantine identity itself: A R + B S = Am Ao
        expected = np.convolve(ctl.am, ctl.ao)
        assert_allclose(closed_loop(theta[:na], theta[na:], nk, got.R, got.S), expected,
                        rtol=0, atol=1e-9)


@pytest.mark.parametrize("spec", [{"wn": 30.0, "zeta": 0.7}, {"wn": 50.0, "zeta": 1.5},
                                  {"poles": [0.97 + 0.02j, 0.97 - 0.02j, 0.9]}])
@pytest.mark.parametrize("integral", [True, False])
def test_true_model_gives_the_designed_closed_loop_poles(spec, integral):
    ctl = make(integral=integral, **spec)
    got = ctl.design(THETA)
    assert got.accepted, got.reasons
    char = closed_loop(THETA[:2], THETA[2:], 1, got.R, got.S)
    # poles in z of the closed loop: roots of z^n char(1/z)
    got_poles = np.sort_complex(np.roots(char))
    wanted = list(spec["poles"]) if "poles" in spec else list(
        stpp.discrete_poles(T_S, spec["wn"], spec["zeta"]))
    observer = np.min(np.abs(wanted)) ** 2
    wanted += [observer] * (len(char) - 1 - len(wanted))
    assert_allclose(char, np.poly(wanted).real, rtol=0, atol=1e-9)
    # a repeated root moves by ~sqrt(rounding): 1e-5 is far below any pole spacing here
    assert_allclose(got_poles, np.sort_complex(np.array(wanted, complex)), atol=1e-5)


def run_loop(ctl, theta_true, r, *, d=0.0, theta_used=None, fallback=None):
    """Closed loop with the plant of ``theta_true`` (+ constant load d); returns y, u."""
    na, nb, nk = ctl.na, ctl.nb, ctl.nk
    a, b = theta_true[:na], theta_true[na:na + nb]
    yh, uh = [0.0] * 8, [0.0] * 8
    y_out, u_out = [], []
    for k, rk in enumerate(r):
        y = simulate_plant(a, b, nk, yh, uh, d)
        uf = 0.0 if fallback is None else fallback(k, y, rk)
        th = theta_true if theta_used is None else theta_used(k, y)
        u = ctl.step(th, y, rk, uf)
        yh.insert(0, y)
        uh.insert(0, u)
        y_out.append(y)
        u_out.append(u)
    return np.array(y_out), np.array(u_out)


@pytest.mark.parametrize("integral", [True, False])
def test_step_response_follows_the_reference_model(integral):
    # with the true model and zero initial state the observer cancels: y = t0 B / Am r
    ctl = make(integral=integral, warmup=0, release_after=1, u_max=1e6)
    r = np.r_[0.0, np.ones(799)] * 0.1
    got, _ = run_loop(ctl, THETA, r)
    expected = model_response(ctl.am, t1_poly(ctl, [B1, B2]), [B1, B2], 1, r)
    assert_allclose(got, expected, rtol=0, atol=1e-9)
    assert abs(got[-1] - 0.1) < 1e-6  # unit static gain
    assert ctl.switches == [(0, True)]


@pytest.mark.parametrize("wn", [30.0, 60.0])
def test_ramp_tracking_removes_the_reference_models_lag(wn):
    # a ramp from rest; the reference model's lag, 2 zeta / wn seconds, is what T = t0 Ao leaves
    r = 0.5 * T_S * np.arange(3000)  # 0.5 rad/s
    kw = {"warmup": 0, "release_after": 1, "u_max": 1e6, "wn": wn, "zeta": 1.0}
    got_ramp, _ = run_loop(make(**kw), THETA, r)
    lagging = make(**kw, ramp_tracking=False)
    got_lag, _ = run_loop(lagging, THETA, r)
    assert abs(r[-1] - got_ramp[-1]) < 1e-9
    # y = H r with H = t0 B / Am lags a ramp by H'(1) samples (derivative in q^-1)
    am = np.polynomial.Polynomial(lagging.am)
    lag = (B1 + 2 * B2) / (B1 + B2) - am.deriv()(1.0) / am(1.0)
    assert (r[-1] - got_lag[-1]) == pytest.approx(0.5 * lag * T_S, rel=1e-6)
    assert lag * T_S == pytest.approx(2.0 / wn, rel=0.05)  # 2 zeta / wn, continuous


def test_integral_action_removes_load_offset():
    r = np.full(3000, 0.1)
    got_i, _ = run_loop(make(integral=True, warmup=0, u_max=1e6), THETA, r, d=2e-5)
    got_p, _ = run_loop(make(integral=False, warmup=0, u_max=1e6), THETA, r, d=2e-5)
    assert abs(got_i[-1] - 0.1) < 1e-6
    assert abs(got_p[-1] - 0.1) > 1e-4  # no integrator: the gravity-like load leaves an offset


def test_adaptive_loop_with_rls_converges_and_tracks():
    # PUMA-like joint with a gravity-like load; PD baseline while the RLS (MARMA) converges.
    # The scenario's 200-sample warmup is far too short for this RLS: the guard (wrong-sign
    # B(1), unstable R') must keep the baseline in charge until the estimate is usable.
    ident = pytest.importorskip("rtemu.ident")
    rls = ident.Rls(ident.make_structure("marma", na=2, nb=2, nk=1), forgetting=0.995, p0=1e3)
    # ramp tracking off: on a square-wave setpoint its t0 (~ 2 / (wn T) x Am(1)/B(1)) saturates
    ctl = make(warmup=200, wn=20.0, zeta=1.0, b_sign=1,  # this plant's drive gain is > 0
               ramp_tracking=False)
    rng = np.random.default_rng(7)
    n, half = 9000, 750
    r = 0.2 * np.sign(np.sin(np.pi * np.arange(n) / half))
    yh, uh = [0.0] * 4, [0.0] * 4
    ys, thetas = np.empty(n), np.empty((n, 5))
    for k in range(n):
        y = simulate_plant(THETA[:2], THETA[2:], 1, yh, uh, d=-3e-6) + 1e-6 * rng.normal()
        if k:
            rls.update(uh[0], yh[0])  # the wrapper's order: y(k-1), then u(k-1) (one-sample lag)
        thetas[k] = rls.theta
        pd = float(np.clip(60.0 * (r[k] - y) - 2.0 * (y - yh[0]) / T_S, -10.0, 10.0))
        u = ctl.step(thetas[k], y, r[k], pd)
        yh.insert(0, y)
        uh.insert(0, u)
        ys[k] = y
    assert len(ctl.switches) == 1 and ctl.switches[0][1] is True
    switch = ctl.switches[0][0]
    assert 200 < switch < 3000
    assert np.abs(thetas[switch, :2] - THETA[:2]).max() < 0.1  # released on a usable estimate
    assert_allclose(rls.theta[:4], THETA, rtol=0.02)
    ends = np.arange(half - 1, n, half)
    offset = np.abs(ys[ends] - r[ends])
    assert np.all(offset[ends < switch] > 5e-4)  # the PD leaves the load offset
    assert np.all(offset[ends > switch + half] < 5e-4)  # integral action removes it
    # the steps follow the designed model t0 B / Am: within 5 % of the 0.4 rad step on the
    # first full step after the switch (the estimate still converging), then within 0.5 %
    expected = model_response(ctl.am, t1_poly(ctl, [B1, B2]), [B1, B2], 1, r)
    first = (switch // half + 2) * half
    assert np.abs(ys[first:] - expected[first:]).max() < 0.02
    assert np.abs(ys[first + half:] - expected[first + half:]).max() < 2e-3


GUARD_CASES = [  # id, theta, controller overrides, expected reasons, degenerate
    # degenerate rows: the solve itself is meaningless (inf, NaN), so only "includes" is checked
    ("exact-cancellation", [1 + POLE, -POLE, B1, -POLE * B1], {}, {"ill-conditioned"}, True),
    ("zero-b", [0.0, 0.0, 0.0, 0.0], {},
     {"ill-conditioned", "b-sum", "coefficient-bound"}, True),
    ("near-cancellation", [1 + POLE, -POLE, B1, -1.2 * B1], {"rho_min": 1e-6},
     {"ill-conditioned"}, False),
    ("b-sum", list(THETA), {"b_sum_min": 1e-4}, {"b-sum"}, False),
    ("coefficient-bound", list(THETA), {"coef_max": 100.0}, {"coefficient-bound"}, False),
    ("unstable-R", [1 + POLE, -POLE, B1, -0.99 * B1], {"rho_min": 1e-30}, {"unstable-R"}, False),
    ("wrong-sign-b", [1 + POLE, -POLE, -B1, -B2], {"b_sign": 1}, {"b-sum"}, False),
    ("no-sign-check", [1 + POLE, -POLE, -B1, -B2], {}, set(), False),
    ("negative-drive", [1 + POLE, -POLE, -B1, -B2], {"b_sign": -1}, set(), False),
    ("b-sum-too-big", list(THETA), {"b_sum_max": 0.5 * (B1 + B2)}, {"b-sum"}, False),
    ("b-sum-max-negative-drive", [1 + POLE, -POLE, -B1, -B2],
     {"b_sign": -1, "b_sum_max": 0.5 * (B1 + B2)}, {"b-sum"}, False),
    ("b-sum-inside-window", list(THETA), {"b_sum_min": 0.5 * (B1 + B2), "b_sum_max": 2 * (B1 + B2)},
     set(), False),
    ("accepted", list(THETA), {}, set(), False),
]


@pytest.mark.parametrize(("theta", "overrides", "expected", "degenerate"),
                         [c[1:] for c in GUARD_CASES], ids=[c[0] for c in GUARD_CASES])
def test_guard_reasons_agree_with_the_reference(theta, overrides, expected, degenerate):
    theta = np.array(theta)
    ctl = make(wn=30.0, zeta=1.0, **overrides)
    got = ctl.design(theta)
    if degenerate:
        assert set(got.reasons) >= expected
        return
    assert set(got.reasons) == expected
    # cross-check the quantities behind the checks with the numpy reference
    R, S, T, M = reference(ctl, theta)
    Ap = np.convolve(plant_polys(theta[:2], [], 0)[0], [1, -1])
    rho = np.linalg.det(M) ** 2 / (np.sum(Ap**2) ** 2 * np.sum(theta[2:] ** 2) ** 3)
    assert (rho <= ctl.params[stpp.P_RHO_MIN]) == ("ill-conditioned" in got.reasons)
    r_prime = np.polydiv(R, [1.0, -1.0])[0]
    assert (np.abs(np.roots(r_prime)).max() >= 1) == ("unstable-R" in got.reasons)
    biggest = max(np.abs(S).max(), np.abs(T[0]), np.abs(r_prime).max())
    assert (biggest > ctl.params[stpp.P_COEF_MAX]) == ("coefficient-bound" in got.reasons)
    b1, b_min, sign = theta[2:].sum(), ctl.params[stpp.P_BSUM_MIN], overrides.get("b_sign", 0)
    b_mag = {1: b1, -1: -b1, 0: abs(b1)}[sign]
    b_bad = not b_min <= b_mag <= ctl.params[stpp.P_BSUM_MAX]
    assert b_bad == ("b-sum" in got.reasons)


def test_guard_engages_holds_releases_and_logs():
    bad = np.array([0.0, 0.0, 0.0, 0.0])
    ctl = make(warmup=3, max_hold=2, release_after=4, u_max=1e6)
    seq = [THETA] * 10 + [bad] * 2 + [THETA] + [bad] * 3 + [THETA] * 6
    codes, us = [], []
    for k, th in enumerate(seq):
        us.append(ctl.step(th, 0.01 * k, 0.1, -7.0))
        codes.append(ctl.code)
    assert codes == (["warmup"] * 3 + ["pending"] * 3 + ["adaptive"] * 4 + ["held"] * 2
                     + ["adaptive"] + ["held"] * 2 + ["rejected"] + ["pending"] * 3
                     + ["adaptive"] * 3)
    fallback = [c in ("warmup", "pending", "rejected") for c in codes]
    assert all((u == -7.0) == fb for u, fb in zip(us, fallback, strict=True))
    assert ctl.switches == [(6, True), (15, False), (19, True)]
    assert ctl.reasons == ()


def test_saturation_falls_back_and_is_logged():
    ctl = make(warmup=0, release_after=1, u_max=5.0, clamp_output=False)
    got = ctl.step(THETA, 0.0, 0.0, 1.5)  # zero error: adaptive output 0
    assert (got, ctl.code, ctl.active) == (0.0, "adaptive", True)
    got = ctl.step(THETA, 0.0, 1.0, 1.5)  # a 1 rad setpoint jump asks for far more than 5 V
    assert (got, ctl.code, ctl.active, ctl.reasons) == (1.5, "saturated", False, ("saturated",))
    assert ctl.switches == [(0, True), (1, False)]


def test_clamped_output_keeps_the_law_in_charge_and_the_history_holds_the_limit():
    ctl = make(warmup=0, release_after=1, u_max=5.0)  # clamp_output is the default
    ctl.step(THETA, 0.0, 0.0, 1.5)
    got = ctl.step(THETA, 0.0, -1.0, 1.5)  # asks for far below -5 V
    assert (got, ctl.code, ctl.active, ctl.reasons) == (-5.0, "clamped", True, ())
    assert ctl.switches == [(0, True)]
    # the R history holds the applied -5 V, not the demand (anti-windup)
    assert ctl.state[ctl.layout[stpp.L_OFF_U]] == -5.0


@pytest.mark.parametrize(("ramp", "clamp"), [(True, True), (True, False), (False, False)])
@pytest.mark.parametrize(("na", "nb", "nk", "integral", "check_r"), STRUCTURES)
def test_op_counts_exact_on_every_branch(rng, na, nb, nk, integral, check_r, ramp, clamp):
    # fast poles, like the random plants' own: most designs are accepted; ramp tracking's
    # larger t0 gets a larger output limit, so that unsaturated (held) samples still occur
    ctl = make(na, nb, nk, integral, check_r, poles=[0.5 + 0.2j, 0.5 - 0.2j], warmup=3,
               max_hold=2, release_after=2, u_max=5.0 if ramp else 1.0, ramp_tracking=ramp,
               clamp_output=clamp)
    ref = CountedStpp(ctl)
    seen = set()
    for k in range(80):
        theta = random_theta(rng, na, nb)
        if k % 9 in (5, 6, 7):
            theta[na:] = 0.0  # rejected designs: runs of 3 exceed max_hold
        y, r, uf = rng.normal(scale=0.5, size=3)
        if k % 10 == 9:
            r *= 100.0  # a setpoint jump: the adaptive output saturates
        got = ctl.step(theta, y, r, uf)
        expected, code, counter = ref.step(theta, y, r, uf)
        assert ctl.code == code
        assert got == pytest.approx(expected, rel=1e-9, abs=1e-12)
        assert ctl.ops_last.as_tuple() == counter.as_tuple()
        assert ctl.ops_last == ctl.ops_per_step(CODE_BRANCH[code])
        seen.add(code)
    assert seen >= {"warmup", "pending", "adaptive", "held", "rejected",
                    "clamped" if clamp else "saturated"}


def test_ops_default_structure_figures():
    # na = nb = 2, nk = 1, integral, Am of degree 2: the numbers quoted in the module docstring
    assert ops_per_step(branch="adaptive").as_tuple() == (65, 50, 5, 0, 17)
    assert ops_per_step(branch="design").as_tuple() == (54, 40, 5, 0, 16)
    assert ops_per_step(branch="adaptive", ramp_tracking=False).as_tuple() == (58, 44, 5, 0, 16)
    assert ops_per_step(branch="design", ramp_tracking=False).as_tuple() == (50, 37, 5, 0, 15)
    assert ops_per_step(branch="warmup").total == 0


def test_kernel_callable_from_njit():
    from rtemu._numba import njit

    @njit(cache=False)  # a cached caller would keep a stale copy of the kernel
    def board(thetas, layout, params, states, y, r, uf, ops):
        out = np.empty(len(y))
        for j in range(len(y)):  # one compiled call over the board's joints
            out[j] = stpp._stpp_step(thetas[j], layout, params, states[j], y[j], r[j], uf[j], ops)
        return out

    ctl = make(warmup=0, release_after=1, u_max=1e6)
    states = np.stack([ctl.new_state(), ctl.new_state()])
    ops = np.zeros(5, np.int64)
    got = board(np.stack([THETA, THETA]), ctl.layout, ctl.params, states,
                np.array([0.0, 0.0]), np.array([0.1, 0.2]), np.zeros(2), ops)
    expected = [make(warmup=0, release_after=1, u_max=1e6).step(THETA, 0.0, rr, 0.0)
                for rr in (0.1, 0.2)]
    assert_allclose(got, expected, rtol=1e-15)
    assert ops.tolist() == (ctl.ops_per_step("adaptive") * 2).to_array().tolist()


@pytest.mark.nojit
def test_kernel_bodies_run_without_jit():
    code = (
        "import numpy as np\n"
        "from rtemu.control.stpp import SelfTuningPolePlacement\n"
        "c = SelfTuningPolePlacement(period_s=1e-3, warmup=0, release_after=1, u_max=1e6)\n"
        f"th = np.array({THETA.tolist()})\n"
        "u = [c.step(th, 0.0, 0.1, 0.0) for _ in range(3)]\n"
        "assert c.ops_last == c.ops_per_step('adaptive'), c.ops_last\n"
        "print(repr(u))\n"
    )
    out = nojit_python(code)
    ctl = make(wn=60.0, zeta=1.0, warmup=0, release_after=1, u_max=1e6)  # the defaults
    expected = [ctl.step(THETA, 0.0, 0.1, 0.0) for _ in range(3)]
    assert_allclose(eval(out), expected, rtol=1e-12)


BAD_CONSTRUCT = [
    ({"na": 0}, "na: expected an integer >= 1, got 0"),
    ({"nk": 0}, "nk: expected an integer >= 1, got 0"),
    ({"nb": 2.0}, "nb: expected an integer >= 1, got 2.0"),
    ({"period_s": 0.0}, "period_s: expected a number > 0, got 0.0"),
    ({"period_s": float("nan")}, "period_s: expected a finite number, got nan"),
    ({"wn": -1.0}, "wn: expected a number > 0, got -1.0"),
    ({"zeta": "0.7"}, "zeta: expected a finite number, got '0.7'"),
    ({"poles": [1.2, 0.5]}, "poles: expected finite poles inside the unit circle"),
    ({"poles": [0.5 + 0.1j, 0.4]}, "poles: complex poles must come in conjugate pairs"),
    ({"poles": [0.5, 0.5, 0.5, 0.5, 0.5]}, "poles: deg(Am Ao) is 4"),
    ({"na": 1, "nb": 1, "integral": False}, "poles: deg(Am Ao) is 1"),
    ({"observer_pole": 1.0}, "observer_pole: expected a real number in (-1, 1), got 1.0"),
    ({"warmup": -1}, "warmup: expected an integer >= 0, got -1"),
    ({"release_after": 0}, "release_after: expected an integer >= 1, got 0"),
    ({"u_max": 0.0}, "u_max: expected a number > 0, got 0.0"),
    ({"b_sign": 2}, "b_sign: expected -1, 0 or 1, got 2"),
    ({"b_sum_max": 1e-10}, "b_sum_max: expected a number > b_sum_min=1e-09, got 1e-10"),
]


@pytest.mark.parametrize(("kwargs", "message"), BAD_CONSTRUCT)
def test_bad_construction(kwargs, message):
    args = {"period_s": T_S, **kwargs}
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        SelfTuningPolePlacement(**args)


BAD_STEP = [
    ((THETA[:3], 0.0, 0.0, 0.0), "theta: expected a 1-D array of at least na \\+ nb = 4"),
    ((np.r_[THETA[:3], np.nan], 0.0, 0.0, 0.0), "theta: expected finite values"),
    ((THETA, float("inf"), 0.0, 0.0), "y: expected a finite number, got inf"),
    ((THETA, 0.0, None, 0.0), "r: expected a finite number, got None"),
    ((THETA, 0.0, 0.0, float("nan")), "u_fallback: expected a finite number, got nan"),
]


@pytest.mark.parametrize(("args", "message"), BAD_STEP)
def test_bad_step_input(args, message):
    ctl = make()
    with pytest.raises(InputError, match=message):
        ctl.step(*args)
    with pytest.raises(InputError, match="branch: expected one of warmup, design, adaptive"):
        ops_per_step(branch="law")
