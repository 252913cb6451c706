"""Compiled kernels of the self-tuning pole placement (:mod:`rtemu.control.stpp`): design,
control law and guarded step, with the layout, params and state slots they index.
"""

from __future__ import annotations

import math

import numpy as np

from firmware_model.ops import OP_ADD, OP_CMP, OP_DIV, OP_MUL
from rtemu._numba import njit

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
