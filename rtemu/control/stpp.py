"""Indirect self-tuning pole placement per joint (Astrom & Wittenmark, *Adaptive Control*, ch. 3).

Each sample the linear part of the identified model, A = 1 - a1 q^-1 - ... and
B = q^-nk (b1 + b2 q^-1 + ...), is turned into a controller R u = T r - S y by solving the
Diophantine equation A' R' + B S = Am Ao (A' = A (1 - q^-1) and R = (1 - q^-1) R' with integral
action, else A' = A, R = R'), with T = t0 Ao and t0 = Am(1) / B(1) (unit static gain), or
with ramp tracking T = Ao (t0 + t1 q^-1), t0 + t1 = Am(1) / B(1), chosen so that the closed loop
B (t0 + t1 q^-1) / Am follows a ramp without lag (zero velocity error).

Degrees (minimal solution): deg S = deg A' - 1, deg R' = nk + nb - 2, deg Am Ao = deg A' + nk +
nb - 2. Am comes from a continuous spec (s^2 + 2 zeta wn s + wn^2 mapped by z = exp(s T)) or
from explicit discrete poles; Ao = (1 - p_o q^-1)^deg Ao holds the remaining (observer) poles.

Target work per sample, counted op by op on the path taken: the Diophantine solve (R'_0..R'_nk-1
by forward substitution, the rest by Gaussian elimination with partial pivoting on the reduced
Sylvester system), the checks and the control law. The design always runs in full (constant
time, which is what the budget wants); the checks only decide which output is used. Sign
changes, absolute values and data moves are not counted; configuration switches (integral
action, stability check, drive sign) are firmware build options, not run-time compares.

Guard: the baseline output ``u_fallback`` (computed by the caller, e.g. the PD law) is used while
the estimate is not usable: fewer than ``warmup`` samples; an ill-conditioned Sylvester matrix
(det^2 <= rho_min * ||A'||^(2 deg R'+2) ||B||^(2 deg A'), the Hadamard bound, so rho is scale
free and 0 at an exact pole-zero cancellation); |B(1)| outside [b_sum_min, b_sum_max] or of the
wrong sign (``b_sign``); a non-finite or huge coefficient; unstable R' (Schur-Cohn); or, with
``clamp_output=False``, an adaptive output beyond u_max (by default it is clamped). A rejected
design may be bridged by the last good one for ``max_hold`` samples; once engaged, the guard
releases after ``release_after`` accepted designs in a row. Past u are the *applied* inputs
(bumpless).

Cost for the record (na = nb = 2, nk = 1, integral action, deg Am = 2; per joint and sample;
``ops_per_step()`` costed with ``firmware_model.load_processor(p).cost_ns``, profiles as of
2026-12-14; ramp tracking on). Adaptive branch 65 mul, 50 add, 5 div, 17 cmp (design-only
branch 54/40/5/16; without ramp tracking 58/44/5/16 and 50/37/5/15):

=================  ==========  ================  =====================  =================
profile            own job     inside RLS job    VARMAX RLS + law, one  vs 0.6 ms NLQG
=================  ==========  ================  =====================  =================
upd77230           44.0 us     42.6 us           174 us                 0.071 x
upd77230-table1    50.7 us     50.7 us           221 us                 0.084 x
i386-387           701 us      699 us            3981 us                1.17 x
=================  ==========  ================  =====================  =================

On a DSP board the law is about 12-14 times cheaper than the paper's NLQG estimate (section 4);
on the 80386/80387 host it alone takes longer than that estimate and 70 % of 1 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_model.ops import OpCount, new_counter

# The kernels with their slots, and the op counts, live in _stpp_kernel and _stpp_counts (module
# size); every name stays importable from here, where the engine, the bench and the tests take
# them, hence the re-exports.
from rtemu.control._stpp_counts import BRANCHES, CODE_BRANCH, _dims, ops_per_step  # noqa: F401
from rtemu.control._stpp_kernel import (  # noqa: F401
    CODE_ADAPTIVE,
    CODE_CLAMPED,
    CODE_HELD,
    CODE_PENDING,
    CODE_REJECTED,
    CODE_SATURATED,
    CODE_WARMUP,
    CODES,
    L_B_SIGN,
    L_CHECK_R,
    L_CLAMP,
    L_INTEGRAL,
    L_MAX_HOLD,
    L_NA,
    L_NAO,
    L_NB,
    L_NK,
    L_NR,
    L_NRH,
    L_NS,
    L_OFF_DES,
    L_OFF_R,
    L_OFF_U,
    L_OFF_Y,
    L_RAMP,
    L_RELEASE,
    L_STATE_LEN,
    L_WARMUP,
    LAYOUT_LEN,
    P_AC,
    P_AM1,
    P_AMD,
    P_BSUM_MAX,
    P_BSUM_MIN,
    P_COEF_MAX,
    P_IAM1,
    P_RHO_MIN,
    P_U_MAX,
    R_BOUND,
    R_BSUM,
    R_ILLCOND,
    R_SATURATED,
    R_UNSTABLE,
    R_WARMUP,
    REASONS,
    S_ACTIVE,
    S_BAD,
    S_CODE,
    S_GOOD,
    S_HAVE,
    S_HEAD,
    S_K,
    S_REASON,
    S_SWITCHED,
    _push,
    _stpp_design,
    _stpp_law,
    _stpp_step,
    _work_len,
)
from rtemu.errors import InputError


def discrete_poles(period_s: float, wn: float, zeta: float) -> np.ndarray:
    """Map s^2 + 2 zeta wn s + wn^2 to the two discrete poles z = exp(s T)."""
    if zeta < 1.0:
        s = complex(-zeta * wn, wn * np.sqrt(1.0 - zeta * zeta))
        roots = np.array([s, s.conjugate()])
    else:
        w = wn * np.sqrt(zeta * zeta - 1.0)
        roots = np.array([-zeta * wn + w, -zeta * wn - w], dtype=complex)
    return np.exp(roots * period_s)


def _poly_from_poles(poles: np.ndarray) -> np.ndarray:
    """Coefficients of prod(1 - p q^-1) in powers of q^-1 (real for conjugate pairs)."""
    c = np.array([1.0 + 0j])
    for p in poles:
        c = np.convolve(c, [1.0, -p])
    return c.real.copy()


def joint_model(inertia: float, viscous: float, volts_per_newton_metre: float,
                period_s: float) -> np.ndarray:
    """[a1, a2, b1, b2] of one joint seen as J qdd + c qd = u / v, sampled with a hold.

    The zero-order-hold model of g / (J s (s + c/J)) (g = 1 / v, N m per volt): poles 1 and
    exp(-c T / J), a zero near -1. For the engine's RLS prior (``theta0``) and the guard's
    window on |B(1)| = T^2 / (J |v|) (to first order): the inertia J (kg m^2, the diagonal of M
    at the start pose, as :func:`rtemu.control.pd.pd_gains` uses it) and the joint-referred
    viscous friction c = B G^2 (N m s/rad) are known to a control engineer before any
    identification.
    """
    for name, value in (("inertia", inertia), ("viscous", viscous), ("period_s", period_s)):
        _check_pos(name, value)
    v = _check_finite("volts_per_newton_metre", volts_per_newton_metre)
    if v == 0.0:
        raise InputError("volts_per_newton_metre: expected a non-zero number, got 0.0")
    t, a = float(period_s), float(viscous) / float(inertia)
    p = float(np.exp(-a * t))
    k = 1.0 / (v * float(inertia) * a)
    b1 = k * (t - (1.0 - p) / a)
    b2 = k * ((1.0 - p) / a - t * p)
    return np.array([1.0 + p, -p, b1, b2])


@dataclass(frozen=True)
class Design:
    """One controller design R u = T r - S y (coefficients in powers of q^-1).

    Attributes
    ----------
    R, S, T : numpy.ndarray
        Controller polynomials; ``R[0] == 1``, ``T = t0 Ao`` or ``Ao (t0 + t1 q^-1)``.
    reasons : tuple of str
        Why the guard would reject it (names from ``REASONS``); empty when accepted.
    ops : OpCount
        Operations the design counted.
    """

    R: np.ndarray
    S: np.ndarray
    T: np.ndarray
    reasons: tuple[str, ...]
    ops: OpCount

    @property
    def accepted(self) -> bool:
        """True when every check passed."""
        return not self.reasons


def _reason_names(bits: int) -> tuple[str, ...]:
    return tuple(name for i, name in enumerate(REASONS) if bits & (1 << i))


class SelfTuningPolePlacement:
    """Indirect self-tuning pole placement for one joint, with the fallback guard.

    Parameters
    ----------
    na, nb, nk : int
        Orders of the identified linear part (``theta[:na]``, ``theta[na:na+nb]``) and the
        input delay (>= 1), as in :func:`rtemu.ident.make_structure`.
    period_s : float
        Sampling period in seconds (the scenario's ``period_ns / 1e9``).
    wn, zeta : float
        Continuous closed-loop spec s^2 + 2 zeta wn s + wn^2 (rad/s), mapped to Am by
        z = exp(s T). Ignored when ``poles`` is given. Default 60 rad/s, critically damped:
        about 3 times the PD baseline's 3 Hz, wn T = 0.06 at 1 ms; 100 rad/s and more saturate
        the drives of joints 1 and 2 on encoder quantisation (S grows as wn^3). Without ramp
        tracking the loop lags a ramp by 2 zeta / wn (33 ms at 60 rad/s).
    poles : sequence of complex, optional
        Explicit discrete poles of Am (inside the unit circle, complex ones in conjugate pairs).
    observer_pole : float, optional
        Real pole of Ao, repeated; default: the fastest Am pole squared (twice its decay rate,
        0.887 at 60 rad/s and 1 ms). Faster observers raise S, which acts on the quantised
        encoder position: with the true PUMA model 0.7 already saturates joint 1's drive a
        third of the time and 0.2 most of it. A design that needs a fast observer to get a
        stable R' comes from a wrong model (one pole near 1, the other near 0), not a plant.
    integral : bool
        Integral action (removes steady-state error from gravity and Coulomb friction). With the
        joint's own integrator the loop then rejects a constant load without offset.
    ramp_tracking : bool
        T = Ao (t0 + t1 q^-1) with zero ramp error instead of T = t0 Ao (the closed loop's
        B / Am lag, 2 zeta / wn, is what the PD baseline's velocity feed-forward avoids). For
        smooth setpoints (the trajectories' quintic segments): t0 is then about 2 / (wn T) times
        Am(1) / B(1) (33 at 60 rad/s and 1 ms), so a setpoint step kicks that much harder. Costs
        nb + 3 mul (fewer where the delay weight is 1), nb + 1 add and 1 cmp in the design and
        nao + 1 mul and add in the law.
    check_r_stable : bool
        Reject designs whose R' has a root outside the unit circle. The closed loop with the
        *identified* model has the poles Am Ao whatever R' is, so an unstable R' is not a closed-
        loop instability by itself; but it puts an unstable controller on a plant known only
        through that model, and on the PUMA 560 at 1 ms it marks the implausible models: with
        the true model R' is stable, and turning the check off let wrong models in (joint 3's
        max error 64-104 mrad against PD's 48). Kept on.
    warmup : int, optional
        Samples before the first design (default 10 (na + nb)).
    u_max : float
        Output limit (V), the drive's range.
    clamp_output : bool
        An adaptive output beyond ``u_max`` is clamped to it and the law stays in charge (code
        ``clamped``; the applied, clamped u enters the R history: the RST form's anti-windup).
        If False, such an output engages the guard for that sample (code ``saturated``) and the
        baseline output is used; the law then needs ``release_after`` accepted designs to come
        back. On the PUMA the second mode hands a joint to PD exactly when the drive is at its
        limit (joint 2 with a 2.5 kg payload on the fast trajectory).
    rho_min, b_sum_min, coef_max : float
        Guard thresholds: scaled Sylvester determinant, |B(1)|, |coefficient|.
    b_sum_max : float
        Upper bound on |B(1)| (default: none). The static gain of a joint is known to within a
        factor from the drive and the inertia range (B(1) ~ T^2 / (J v) for a joint seen as an
        inertia J driven at v volts per N m); an estimate far above it is a model the RLS has
        not yet got (at 1 ms with theta(0) = 0 it overestimates |B(1)| 30-100x), and a design
        from it has the loop gain that many times too low.
    max_hold : int
        Rejected designs in a row bridged by the last good one before the guard engages.
    release_after : int
        Accepted designs in a row needed before the guard releases.
    b_sign : int
        Known sign of the static gain B(1) of this joint's drive chain (+1 or -1), or 0 for no
        sign check. An early RLS estimate with the wrong sign can give a well-posed design that
        drives the joint away. In rtemu's PUMA 560 joints 1 and 3 have negative gear ratios
        (+8 V turns them backwards), so the sign is per joint: sign(G Km Ka).

    Notes
    -----
    Measured on the emulated PUMA 560 (joints 1-3, 1 ms, 4-6 s of the slow and fast
    trajectories): the law is only as good as the model. Started from theta(0) = 0 the 1 ms RLS
    (VARMAX or MARMA, mu = 0.95) has |B(1)| 30-100 times too large for the whole run, and the
    guard (window on |B(1)|, b_sign, stable R') keeps PD in charge; started from
    :func:`joint_model` with p0 ~ 1e-6 the law is in charge throughout and tracks to 0.1-0.5
    mrad rms (PD: 20-37). Known limit: with 3 counts rms of encoder noise joints 1 and 2 track
    far worse than PD (up to 100-200 mrad rms on the fast trajectory with a 2.5 kg payload,
    even with the true model); the guard does not see it, because the designs are good and
    only the noise through S (about 9 V rms at 60 rad/s on joint 1) saturates the drive. A
    slower observer (0.98) lowers that gain five-fold and fixes the slow trajectory, not the
    fast one with a payload.
    """

    def __init__(
        self, na: int = 2, nb: int = 2, nk: int = 1, *, period_s: float, wn: float = 60.0,
        zeta: float = 1.0, poles: object = None, observer_pole: float | None = None,
        integral: bool = True, check_r_stable: bool = True, ramp_tracking: bool = True,
        warmup: int | None = None,
        u_max: float = 10.0, clamp_output: bool = True, rho_min: float = 1e-12,
        b_sum_min: float = 1e-9,
        b_sum_max: float = np.inf, coef_max: float = 1e9, max_hold: int = 10,
        release_after: int = 5, b_sign: int = 0,
    ) -> None:
        for name, value, low in (("na", na, 1), ("nb", nb, 1), ("nk", nk, 1),
                                 ("max_hold", max_hold, 0), ("release_after", release_after, 1)):
            _check_int(name, value, low)
        warmup = 10 * (na + nb) if warmup is None else warmup
        _check_int("warmup", warmup, 0)
        period_s = _check_pos("period_s", period_s)
        for name, value in (("u_max", u_max), ("rho_min", rho_min),
                            ("b_sum_min", b_sum_min), ("coef_max", coef_max)):
            _check_pos(name, value)
        if not (isinstance(b_sum_max, (int, float)) and b_sum_max > b_sum_min):
            raise InputError(f"b_sum_max: expected a number > b_sum_min={b_sum_min!r}, "
                             f"got {b_sum_max!r}")
        if b_sign not in (-1, 0, 1) or isinstance(b_sign, bool):
            raise InputError(f"b_sign: expected -1, 0 or 1, got {b_sign!r}")
        self.na, self.nb, self.nk, self.integral = na, nb, nk, bool(integral)
        n_a, n_b, n, _ = _dims(na, nb, nk, self.integral)
        if poles is None:
            _check_pos("wn", wn)
            _check_pos("zeta", zeta)
            pm = discrete_poles(period_s, float(wn), float(zeta))
        else:
            pm = _check_poles(poles)
        if len(pm) > n - 1:
            raise InputError(f"poles: deg(Am Ao) is {n - 1} for na={na}, nb={nb}, nk={nk}, "
                             f"integral={self.integral}; Am got {len(pm)} poles")
        nao = n - 1 - len(pm)
        if observer_pole is None:
            observer_pole = float(np.min(np.abs(pm))) ** 2 if len(pm) else 0.0
        if not (isinstance(observer_pole, (int, float)) and abs(observer_pole) < 1.0):
            raise InputError(f"observer_pole: expected a real number in (-1, 1), "
                             f"got {observer_pole!r}")
        self.am = _poly_from_poles(pm)
        self.ao = _poly_from_poles(np.full(nao, complex(observer_pole)))
        ac = np.convolve(self.am, self.ao)
        self.am_degree = len(pm)
        self.check_r_stable = bool(check_r_stable)
        self.ramp_tracking = bool(ramp_tracking)
        self.clamp_output = bool(clamp_output)
        n_r, n_s = n_b - 1 + int(self.integral), n_a - 1
        n_rh = nao + int(self.ramp_tracking)
        off_des = S_HEAD
        off_y = off_des + 1 + n_r + n_a + 1
        off_u, off_r = off_y + n_s, off_y + n_s + n_r
        self.layout = np.array(
            [na, nb, nk, int(self.integral), int(self.check_r_stable), nao, warmup, max_hold,
             release_after, n_r, n_s, off_des, off_y, off_u, off_r, off_r + n_rh, b_sign,
             int(self.ramp_tracking), n_rh, int(self.clamp_output)], dtype=np.int64)
        am1 = self.am.sum()
        amd = float(np.dot(np.arange(len(self.am)), self.am))
        self.params = np.concatenate(
            [[rho_min, b_sum_min, coef_max, u_max, am1, b_sum_max, amd, 1.0 / am1], ac, self.ao])
        self.state = self.new_state()
        self.switches: list[tuple[int, bool]] = []
        self._ops_last = new_counter()

    def new_state(self) -> np.ndarray:
        """A fresh per-joint state array (guard engaged, zero histories)."""
        return np.zeros(self.layout[L_STATE_LEN])

    def _theta(self, theta: object) -> np.ndarray:
        t = np.asarray(theta, dtype=np.float64)
        if t.ndim != 1 or t.size < self.na + self.nb:
            raise InputError(f"theta: expected a 1-D array of at least na + nb = "
                             f"{self.na + self.nb} values, got shape {t.shape}")
        if not np.all(np.isfinite(t)):
            raise InputError(f"theta: expected finite values, got {t.tolist()}")
        return t

    def step(self, theta: object, y: float, r: float, u_fallback: float) -> float:
        """Design from ``theta``, apply the guard and return u(k) for output y(k), setpoint r(k).

        ``u_fallback`` is the baseline law's output for this sample (used while the guard is
        engaged). A change of :attr:`active` is appended to :attr:`switches`.
        """
        t = self._theta(theta)
        values = [_check_finite(n, v) for n, v in (("y", y), ("r", r), ("u_fallback", u_fallback))]
        self._ops_last[:] = 0
        u = _stpp_step(t, self.layout, self.params, self.state, *values, self._ops_last)
        if self.state[S_SWITCHED]:
            self.switches.append((int(self.state[S_K]) - 1, self.active))
        return float(u)

    def design(self, theta: object) -> Design:
        """Design the controller for ``theta`` without touching the state."""
        ops = new_counter()
        des = np.empty(self.layout[L_OFF_Y] - S_HEAD)
        work = np.empty(_work_len(self.layout))
        bits = _stpp_design(self._theta(theta), self.layout, self.params, des, work, ops)
        n_r = self.layout[L_NR]
        return Design(R=np.r_[1.0, des[1:1 + n_r]], S=des[1 + n_r:-1].copy(),
                      T=np.convolve(self.ao, [des[0], des[-1]]) if self.ramp_tracking
                      else des[0] * self.ao,
                      reasons=_reason_names(bits), ops=OpCount.from_array(ops))

    def ops_per_step(self, branch: str = "adaptive") -> OpCount:
        """Closed-form operations of one step on ``branch`` (see :func:`ops_per_step`)."""
        return ops_per_step(self.na, self.nb, self.nk, integral=self.integral,
                            am_degree=self.am_degree, check_r_stable=self.check_r_stable,
                            ramp_tracking=self.ramp_tracking, branch=branch)

    @property
    def active(self) -> bool:
        """True when the last output was the adaptive one (guard released)."""
        return bool(self.state[S_ACTIVE])

    @property
    def code(self) -> str:
        """What the last step did (one of ``CODES``)."""
        return CODES[int(self.state[S_CODE])]

    @property
    def reasons(self) -> tuple[str, ...]:
        """Why the last design or output was not used (names from ``REASONS``)."""
        return _reason_names(int(self.state[S_REASON]))

    @property
    def ops_last(self) -> OpCount:
        """Operations counted in the last step."""
        return OpCount.from_array(self._ops_last)


def _check_int(name: str, value: object, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InputError(f"{name}: expected an integer >= {low}, got {value!r}")
    return int(value)


def _check_finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise InputError(f"{name}: expected a finite number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise InputError(f"{name}: expected a finite number, got {value!r}")
    return v


def _check_pos(name: str, value: object) -> float:
    v = _check_finite(name, value)
    if v <= 0.0:
        raise InputError(f"{name}: expected a number > 0, got {value!r}")
    return v


def _check_poles(poles: object) -> np.ndarray:
    try:
        p = np.asarray(poles, dtype=complex).ravel()
    except (TypeError, ValueError) as exc:
        raise InputError(f"poles: expected a sequence of numbers, got {poles!r}") from exc
    if p.size == 0 or not np.all(np.isfinite(p)) or np.any(np.abs(p) >= 1.0):
        raise InputError(f"poles: expected finite poles inside the unit circle, got {poles!r}")
    if not np.allclose(np.sort_complex(p), np.sort_complex(p.conj()), rtol=0, atol=1e-12):
        raise InputError(f"poles: complex poles must come in conjugate pairs, got {poles!r}")
    return p
