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

import math
from dataclasses import dataclass

import numpy as np

from firmware_model.ops import OP_ADD, OP_CMP, OP_DIV, OP_MUL, OpCount, new_counter
from rtemu._numba import njit
from rtemu.errors import InputError

# layout (int64): orders, options and offsets into ``state``; L_NRH = nao + ramp (r history)
(L_NA, L_NB, L_NK, L_INTEGRAL, L_CHECK_R, L_NAO, L_WARMUP, L_MAX_HOLD, L_RELEASE,
 L_NR, L_NS, L_OFF_DES, L_OFF_Y, L_OFF_U, L_OFF_R, L_STATE_LEN, L_B_SIGN, L_RAMP,
 L_NRH, L_CLAMP) = range(20)
LAYOUT_LEN = 20
# params (float64): thresholds, Am(1), |B(1)| upper bound, Am'(1) = sum i Am_i, 1 / Am(1),
# then Ac[0..N-1] and Ao[0..nao]
P_RHO_MIN, P_BSUM_MIN, P_COEF_MAX, P_U_MAX, P_AM1, P_BSUM_MAX, P_AMD, P_IAM1 = range(8)
P_AC = 8
# state (float64): counters and flags, the design [t0, R_1..R_nR, S_0..S_nS, t1], histories
S_K, S_ACTIVE, S_CODE, S_REASON, S_GOOD, S_BAD, S_HAVE, S_SWITCHED = range(8)
S_HEAD = 8

#: Return codes in ``state[S_CODE]``: what the sample did.
(CODE_WARMUP, CODE_ADAPTIVE, CODE_HELD, CODE_REJECTED, CODE_PENDING, CODE_SATURATED,
 CODE_CLAMPED) = range(7)
CODES = ("warmup", "adaptive", "held", "rejected", "pending", "saturated", "clamped")
#: Reason bits in ``state[S_REASON]``: why a design was rejected or the output not used.
R_WARMUP, R_ILLCOND, R_BSUM, R_BOUND, R_UNSTABLE, R_SATURATED = 1, 2, 4, 8, 16, 32
REASONS = ("warmup", "ill-conditioned", "b-sum", "coefficient-bound", "unstable-R",
           "saturated")


@njit
def _work_len(layout):
    """Length of the scratch array :func:`_stpp_design` carves its vectors and matrix from."""
    n_a = layout[L_NA] + layout[L_INTEGRAL]
    n_b = layout[L_NK] + layout[L_NB] - 1
    m = n_a + n_b - layout[L_NK]
    return n_a + 1 + 4 * n_b + 1 + 3 * m + m * m


@njit
def _stpp_design(theta, layout, params, des, work, ops):
    """Design [t0, R_1..R_nR, S_0..S_nS] into ``des`` from theta; return the reason bits.

    ``work`` (length ``_work_len(layout)``) is scratch: one allocation per step, not ten.
    """
    na, nb, nk, integ = layout[L_NA], layout[L_NB], layout[L_NK], layout[L_INTEGRAL]
    n_a = na + integ          # deg A'
    n_b = nk + nb - 1         # deg B, and deg R' + 1
    n = n_a + n_b             # size of the full Sylvester system
    m = n - nk                # size of the reduced system
    mul = 0
    add = 0
    div = 0
    cmp = 0
    o = 0
    ap = work[o:o + n_a + 1]
    o += n_a + 1
    bc = work[o:o + n_b + 1]
    o += n_b + 1
    rp = work[o:o + n_b]
    o += n_b
    c = work[o:o + n_b]
    o += n_b
    tmp = work[o:o + n_b]
    o += n_b
    rhs = work[o:o + m]
    o += m
    inv = work[o:o + m]
    o += m
    x = work[o:o + m]
    o += m
    mat = work[o:o + m * m].reshape((m, m))
    mat[:, :] = 0.0
    ap[0] = 1.0
    if integ:
        ap[1] = -theta[0] - 1.0
        for i in range(2, na + 1):
            ap[i] = theta[i - 2] - theta[i - 1]
        ap[na + 1] = theta[na - 1]
        add += na
    else:
        for i in range(1, na + 1):
            ap[i] = -theta[i - 1]
    bc[:] = 0.0
    for j in range(nb):
        bc[nk + j] = theta[na + j]
    # R'_0 = 1 (A'_0 = Ac_0 = 1, B_0 = 0); R'_1..R'_nk-1 by forward substitution, and the
    # known part moved to the right-hand side of the rows p = nk..n-1.
    rp[0] = 1.0
    for p in range(1, n):
        acc = params[P_AC + p]
        for j in range(max(0, p - n_a), min(p - 1, nk - 1) + 1):
            if j == 0:
                acc -= ap[p]  # R'_0 = 1: no multiply
            else:
                acc -= ap[p - j] * rp[j]
                mul += 1
            add += 1
        if p < nk:
            rp[p] = acc
        else:
            rhs[p - nk] = acc
    for r in range(m):
        p = r + nk
        for col in range(nb - 1):  # unknown R'_(nk+col)
            d = p - nk - col
            if 0 <= d <= n_a:
                mat[r, col] = ap[d]
        for i in range(n_a):  # unknown S_i
            d = p - i
            if 0 <= d <= n_b:
                mat[r, nb - 1 + i] = bc[d]
    # Gaussian elimination with partial pivoting; det (up to sign) = product of pivots.
    det = 1.0
    for k in range(m):
        piv = k
        best = abs(mat[k, k])
        for i in range(k + 1, m):
            v = abs(mat[i, k])
            if v > best:
                best = v
                piv = i
        cmp += m - 1 - k
        if piv != k:
            for j in range(k, m):
                t = mat[k, j]
                mat[k, j] = mat[piv, j]
                mat[piv, j] = t
            t = rhs[k]
            rhs[k] = rhs[piv]
            rhs[piv] = t
        if k == 0:
            det = mat[0, 0]
        else:
            det *= mat[k, k]
            mul += 1
        inv[k] = 1.0 / mat[k, k]
        div += 1
        for i in range(k + 1, m):
            f = mat[i, k] * inv[k]
            for j in range(k + 1, m):
                mat[i, j] -= f * mat[k, j]
            rhs[i] -= f * rhs[k]
            mul += m - k + 1
            add += m - k
    for i in range(m - 1, -1, -1):
        acc = rhs[i]
        for j in range(i + 1, m):
            acc -= mat[i, j] * x[j]
        x[i] = acc * inv[i]
        mul += m - i
        add += m - 1 - i
    for col in range(nb - 1):
        rp[nk + col] = x[col]
    reason = 0
    # conditioning: det^2 >= rho_min * ||A'||^(2 n_b) * ||B||^(2 n_a) (Hadamard bound)
    na2 = 1.0
    for i in range(1, n_a + 1):
        na2 += ap[i] * ap[i]
    nb2 = bc[nk] * bc[nk]
    bsum = bc[nk]
    for j in range(1, nb):
        nb2 += bc[nk + j] * bc[nk + j]
        bsum += bc[nk + j]
    pa = na2
    for _ in range(n_b - 1):
        pa *= na2
    pb = nb2
    for _ in range(n_a - 1):
        pb *= nb2
    mul += n_a + nb + (n_b - 1) + (n_a - 1) + 3
    add += n_a + 2 * (nb - 1)
    cmp += 3
    if not det * det > params[P_RHO_MIN] * (pa * pb):  # strict: 0 > 0 rejects B = 0
        reason |= R_ILLCOND
    # B(1) inside [b_sum_min, b_sum_max] in magnitude, with the drive's known sign when one is
    # configured (two compares; the sign is a build option: a sign change, not a compare)
    sign = layout[L_B_SIGN]
    if sign > 0:
        bmag = bsum
    elif sign < 0:
        bmag = -bsum
    else:
        bmag = abs(bsum)
    b_ok = bmag >= params[P_BSUM_MIN] and bmag <= params[P_BSUM_MAX]
    if not b_ok:
        reason |= R_BSUM
    t0 = params[P_AM1] / bsum
    div += 1
    t1 = 0.0
    if layout[L_RAMP]:
        # T = Ao (t0 + t1 q^-1): y = B (t0 + t1 q^-1) / Am r has unit gain and zero ramp error,
        # i.e. N(1) = Am(1) and N'(1) = Am'(1) for N = B (t0 + t1 q^-1); with g = Am(1) / B(1),
        # t1 = (Am'(1) - B'(1) g) g / Am(1) and t0 = g - t1
        bd = 0.0
        for j in range(nb):
            w = nk + j  # d/dx of x^(nk+j) at x = 1
            if w == 1:
                bd += bc[nk + j]
            else:
                bd += w * bc[nk + j]
                mul += 1
        add += nb - 1
        t1 = (params[P_AMD] - bd * t0) * t0 * params[P_IAM1]
        t0 = t0 - t1
        mul += 3
        add += 2
    # bound on every solved coefficient, t0 and t1 (also catches inf and NaN)
    cmax = params[P_COEF_MAX]
    for i in range(m):
        if not abs(x[i]) <= cmax:
            reason |= R_BOUND
    if not abs(t0) <= cmax:
        reason |= R_BOUND
    cmp += m + 1
    if layout[L_RAMP]:
        if not abs(t1) <= cmax:
            reason |= R_BOUND
        cmp += 1
    if layout[L_CHECK_R]:  # Schur-Cohn: roots of R' inside the unit circle
        c[:] = rp
        for j in range(n_b - 1, 0, -1):
            if not abs(c[j]) < abs(c[0]):
                reason |= R_UNSTABLE
            cmp += 1
            if j > 1:
                for i in range(j):
                    tmp[i] = c[0] * c[i] - c[j] * c[j - i]
                for i in range(j):
                    c[i] = tmp[i]
                mul += 2 * j
                add += j
    des[0] = t0
    n_r = layout[L_NR]
    if integ:  # R = (1 - q^-1) R'
        for i in range(1, n_b):
            des[i] = rp[i] - rp[i - 1]
        des[n_b] = -rp[n_b - 1]
        add += n_b - 1
    else:
        for i in range(1, n_b):
            des[i] = rp[i]
    for i in range(n_a):
        des[1 + n_r + i] = x[nb - 1 + i]
    des[1 + n_r + n_a] = t1
    ops[OP_MUL] += mul
    ops[OP_ADD] += add
    ops[OP_DIV] += div
    ops[OP_CMP] += cmp
    return reason


@njit
def _stpp_law(layout, params, state, y_k, r_k, ops):
    """u(k) = (t0 + t1 q^-1) Ao r - S y - (R - 1) u from the stored design and histories."""
    n = layout[L_NA] + layout[L_INTEGRAL] + layout[L_NK] + layout[L_NB] - 1
    nao, n_r, n_s = layout[L_NAO], layout[L_NR], layout[L_NS]
    od, oy, ou, orr = layout[L_OFF_DES], layout[L_OFF_Y], layout[L_OFF_U], layout[L_OFF_R]
    v = r_k
    for i in range(1, nao + 1):
        v += params[P_AC + n + i] * state[orr + i - 1]
    u = state[od] * v
    if layout[L_RAMP]:  # (Ao r)(k-1) from the r history, which is one longer
        w = state[orr]
        for i in range(1, nao + 1):
            w += params[P_AC + n + i] * state[orr + i]
        u += state[od + 1 + n_r + n_s + 1] * w
        ops[OP_MUL] += nao + 1
        ops[OP_ADD] += nao + 1
    u -= state[od + 1 + n_r] * y_k
    for i in range(1, n_s + 1):
        u -= state[od + 1 + n_r + i] * state[oy + i - 1]
    for i in range(1, n_r + 1):
        u -= state[od + i] * state[ou + i - 1]
    ops[OP_MUL] += nao + n_s + n_r + 2
    ops[OP_ADD] += nao + n_s + n_r + 1
    return u


@njit
def _push(state, off, length, value):
    for i in range(length - 1, 0, -1):
        state[off + i] = state[off + i - 1]
    if length > 0:
        state[off] = value


@njit
def _stpp_step(theta, layout, params, state, y_k, r_k, u_fallback, ops):
    """One sample: design from theta, guard, output u(k); updates ``state`` in place.

    ``state[S_CODE]`` gets one of the CODE_* values, ``state[S_REASON]`` the reason bits,
    ``state[S_ACTIVE]`` 1.0 when the adaptive output was applied and ``state[S_SWITCHED]`` 1.0
    when that changed in this sample (the engine logs "guard engaged/disengaged").
    """
    k = int(state[S_K])
    state[S_K] = k + 1
    was_active = state[S_ACTIVE] != 0.0
    active = was_active
    u = u_fallback
    reason = 0
    if k < layout[L_WARMUP]:
        code = CODE_WARMUP
        reason = R_WARMUP
        active = False
    else:
        od = layout[L_OFF_DES]
        n_des = layout[L_OFF_Y] - od
        buf = np.empty(n_des + _work_len(layout))
        des = buf[:n_des]
        reason = _stpp_design(theta, layout, params, des, buf[n_des:], ops)
        good, bad = int(state[S_GOOD]), int(state[S_BAD])
        if reason == 0:
            state[od:od + des.size] = des
            state[S_HAVE] = 1.0
            good, bad = good + 1, 0
        else:
            good, bad = 0, bad + 1
        use_law = False
        if active:
            if reason == 0:
                use_law, code = True, CODE_ADAPTIVE
            elif bad <= layout[L_MAX_HOLD]:
                use_law, code = True, CODE_HELD
            else:
                active, code = False, CODE_REJECTED
        elif reason == 0:
            use_law = good >= layout[L_RELEASE]
            code = CODE_ADAPTIVE if use_law else CODE_PENDING
        else:
            code = CODE_REJECTED
        if use_law:
            v = _stpp_law(layout, params, state, y_k, r_k, ops)
            ops[OP_CMP] += 1
            if abs(v) <= params[P_U_MAX]:
                u = v
                active = True
            elif layout[L_CLAMP]:
                # the drive saturates anyway; the clamped u enters the R history, which is the
                # RST form's anti-windup (the observer Ao sees the input actually applied)
                u = math.copysign(params[P_U_MAX], v)  # a sign transfer, not a compare
                active, code = True, CODE_CLAMPED
            else:
                active, code, good = False, CODE_SATURATED, 0
                reason |= R_SATURATED
        state[S_GOOD] = good
        state[S_BAD] = bad
    _push(state, layout[L_OFF_Y], layout[L_NS], y_k)
    _push(state, layout[L_OFF_U], layout[L_NR], u)
    _push(state, layout[L_OFF_R], layout[L_NRH], r_k)
    state[S_ACTIVE] = 1.0 if active else 0.0
    state[S_SWITCHED] = 1.0 if active != was_active else 0.0
    state[S_CODE] = code
    state[S_REASON] = reason
    return u


# ---------------------------------------------------------------- Python side: counts, design


def _dims(na: int, nb: int, nk: int, integral: bool) -> tuple[int, int, int, int]:
    n_a = na + int(integral)
    n_b = nk + nb - 1
    return n_a, n_b, n_a + n_b, n_a + n_b - nk


def ops_per_step(
    na: int = 2, nb: int = 2, nk: int = 1, *, integral: bool = True, am_degree: int = 2,
    check_r_stable: bool = True, ramp_tracking: bool = True, branch: str = "adaptive",
) -> OpCount:
    """Closed-form operations of one :func:`_stpp_step`, per branch.

    Parameters
    ----------
    na, nb, nk : int
        Orders of the identified A, B and the input delay.
    integral : bool
        Integral action (R contains 1 - q^-1).
    am_degree : int
        Degree of Am (2 for a (wn, zeta) spec, else the number of explicit poles); Ao has
        degree ``deg(Am Ao) - am_degree``.
    check_r_stable : bool
        Whether the Schur-Cohn test on R' runs.
    ramp_tracking : bool
        T = Ao (t0 + t1 q^-1) with zero ramp error (else T = t0 Ao).
    branch : str
        ``"warmup"`` (no design), ``"design"`` (design and checks, fallback output: codes
        rejected and pending) or ``"adaptive"`` (design, checks, control law and saturation
        compare: codes adaptive, held and saturated).

    Returns
    -------
    OpCount
    """
    if branch not in BRANCHES:
        raise InputError(f"branch: expected one of {', '.join(BRANCHES)}, got {branch!r}")
    if branch == "warmup":
        return OpCount()
    n_a, n_b, n, m = _dims(na, nb, nk, integral)
    # known part: for each row p = 1..n-1 the terms j in [max(0, p-n_a), min(p-1, nk-1)];
    # each is an add, and a multiply unless j = 0 (R'_0 = 1)
    k_add = sum(max(0, min(p - 1, nk - 1) - max(0, p - n_a) + 1) for p in range(1, n))
    k_mul = sum(max(0, min(p - 1, nk - 1) - max(1, p - n_a) + 1) for p in range(1, n))
    s1 = m * (m - 1) // 2                      # sum of t, t = 0..m-1
    s2 = (m - 1) * m * (2 * m - 1) // 6        # sum of t^2
    mul = k_mul + (s2 + 2 * s1) + (m - 1) + (s1 + m)  # elimination, det, back substitution
    add = k_add + (s2 + s1) + s1
    mul += n_a + nb + (n_b - 1) + (n_a - 1) + 3       # norms, powers, conditioning test
    add += n_a + 2 * (nb - 1) + int(integral) * (na + n_b - 1)
    cmp = s1 + 3 + m + 1
    if check_r_stable:
        d = n_b - 1
        cmp += d
        mul += sum(2 * j for j in range(2, d + 1))
        add += sum(range(2, d + 1))
    div = m + 1
    nao = n - 1 - am_degree
    if ramp_tracking:
        mul += sum(1 for j in range(nb) if nk + j != 1) + 3
        add += nb + 1
        cmp += 1
    if branch == "adaptive":
        n_r, n_s = n_b - 1 + int(integral), n_a - 1
        mul += nao + n_s + n_r + 2
        add += nao + n_s + n_r + 1
        cmp += 1
        if ramp_tracking:
            mul += nao + 1
            add += nao + 1
    return OpCount(mul=mul, add=add, div=div, cmp=cmp)


#: Op-count branches of :func:`ops_per_step` and the codes that take each.
BRANCHES = ("warmup", "design", "adaptive")
CODE_BRANCH = {"warmup": "warmup", "rejected": "design", "pending": "design",
               "adaptive": "adaptive", "held": "adaptive", "saturated": "adaptive",
               "clamped": "adaptive"}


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
