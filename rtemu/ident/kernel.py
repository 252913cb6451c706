"""The compiled RLS step with operation counting: regressor, update, bounded-trace safeguard.

Kernels take a structure's ``layout`` array and plain per-joint arrays, count every
floating-point operation into ``ops`` and stay callable from other ``@njit`` code.
"""

from __future__ import annotations

import numpy as np

from firmware_model.ops import N_OP_KINDS, OP_ADD, OP_CMP, OP_DIV, OP_MUL
from rtemu._numba import njit
from rtemu.ident.structures import (
    KIND_HARMAX,
    KIND_MARMA,
    KIND_VARMAX,
    L_KIND,
    L_M,
    L_NA,
    L_NB,
    L_NC,
    L_NK,
    L_P,
)

# hist layout, newest first: [y(k-1) .. y(k-na) | u(k-1) .. u(k-L) | e(k-1) .. e(k-nc) | work]
# with L = nk - 1 + nb (VARMAX: nk - 1 + max(nb, m + 1)) and 2p work slots (the regressor and
# P phi) so that an update allocates nothing, like a DSP's fixed per-joint memory block.
# Shifting the past values moves data only; a DSP would use circular buffers, so no
# floating-point operation is counted for it.


@njit
def _u_len(layout):
    lags = layout[L_NB]
    if layout[L_KIND] == KIND_VARMAX and layout[L_M] + 1 > lags:
        lags = layout[L_M] + 1
    return layout[L_NK] - 1 + lags


@njit
def _past_len(layout):
    return layout[L_NA] + _u_len(layout) + layout[L_NC]


@njit
def _hist_len(layout):
    return _past_len(layout) + 2 * layout[L_P]


@njit
def _push_input(layout, hist, u_k):
    """Record the input u(k) applied after this cycle's update (data moves only)."""
    u0 = layout[L_NA]
    for i in range(_u_len(layout) - 1, 0, -1):
        hist[u0 + i] = hist[u0 + i - 1]
    hist[u0] = u_k


@njit
def _rls_update(layout, theta, P, hist, y_k, forgetting, max_trace, ops):
    """One RLS update (eq. 7-8) for y(k); returns the a-priori error e(k) = y(k) - theta'phi.

    Builds the regressor from the past values in ``hist`` (left in its work slots), updates
    ``theta`` and the symmetric ``P`` in place (upper triangle computed, mirrored), applies
    the bounded-trace safeguard and pushes y(k) and, for the ARMAX family, the a-posteriori
    residual into ``hist``. Counts every operation into ``ops``.

    One function on purpose: split into helpers (even inlined ones) it ran 10-40 % slower,
    the helpers' array arguments costing more than a small update's arithmetic.
    """
    kind = layout[L_KIND]
    na, nb, nc, nk, m = layout[L_NA], layout[L_NB], layout[L_NC], layout[L_NK], layout[L_M]
    p = layout[L_P]
    u0 = na + nk - 1  # index of u(k-nk) in hist
    e0 = na + _u_len(layout)  # index of e(k-1)
    w0 = e0 + nc  # work slots: phi, then g = P phi
    phi = hist[w0 : w0 + p]
    g = hist[w0 + p : w0 + 2 * p]

    # regressor: y(k-1..k-na), u(k-nk..k-nk-nb+1), [1], [e(k-1..k-nc)], [nonlinear terms]
    j = 0
    for i in range(na):
        phi[j] = hist[i]
        j += 1
    for i in range(nb):
        phi[j] = hist[u0 + i]
        j += 1
    if kind == KIND_MARMA:
        phi[j] = 1.0
        j += 1
    for i in range(nc):
        phi[j] = hist[e0 + i]
        j += 1
    if kind == KIND_HARMAX:  # u(k-nk)^2 .. u(k-nk)^(m+1), one multiply each
        x = hist[u0]
        power = x
        for _ in range(m):
            power = power * x
            phi[j] = power
            j += 1
        ops[OP_MUL] += m
    elif kind == KIND_VARMAX:  # u(k-nk-i) u(k-nk-jj), 0 <= i <= jj <= m
        for i in range(m + 1):
            ui = hist[u0 + i]
            for jj in range(i, m + 1):
                phi[j] = ui * hist[u0 + jj]
                j += 1
        ops[OP_MUL] += (m + 1) * (m + 2) // 2

    yhat = theta[0] * phi[0]
    for i in range(1, p):
        yhat += theta[i] * phi[i]
    e = y_k - yhat
    ops[OP_MUL] += p
    ops[OP_ADD] += p

    # g = P phi, d = mu + phi' P phi. P is exactly symmetric, so g is summed row of P by row
    # (an axpy over contiguous memory the compiler vectorises); each g[i] still adds its
    # terms in the order j = 0, 1, ..., bit-identical to the textbook row-times-vector form.
    x = phi[0]
    for i in range(p):
        g[i] = P[0, i] * x
    for j in range(1, p):
        x = phi[j]
        for i in range(p):
            g[i] += P[j, i] * x
    d = forgetting
    for i in range(p):
        d += phi[i] * g[i]
    ops[OP_MUL] += p * p + p
    ops[OP_ADD] += p * (p - 1) + p

    # One reciprocal gives both 1/d and 1/mu: r = 1/(mu d), 1/d = mu r, 1/mu = d r. On the
    # uPD77230 a divide is a software reciprocal, far dearer than the two extra multiplies.
    r = 1.0 / (forgetting * d)
    inv_d = forgetting * r
    inv_mu = d * r
    ops[OP_MUL] += 3
    ops[OP_DIV] += 1

    # Row i: gain k_i = g_i / d, theta_i += k_i e, and P = (P - k g') / mu on the upper
    # triangle, mirrored, so P stays exactly symmetric. Mirrored writes land below the
    # diagonal, which no later row reads.
    for i in range(p):
        k = g[i] * inv_d
        theta[i] += k * e
        for j in range(i, p):
            v = (P[i, j] - k * g[j]) * inv_mu
            P[i, j] = v
            P[j, i] = v
    ops[OP_MUL] += 2 * p + p * (p + 1)
    ops[OP_ADD] += p + p * (p + 1) // 2

    # Bounded-trace safeguard: with mu < 1 and no excitation P grows as mu^-k; scale it back.
    trace = P[0, 0]
    for i in range(1, p):
        trace += P[i, i]
    ops[OP_ADD] += p - 1
    ops[OP_CMP] += 1
    if trace > max_trace:
        scale = max_trace / trace
        for i in range(p):
            for j in range(i, p):
                v = P[i, j] * scale
                P[i, j] = v
                P[j, i] = v
        ops[OP_DIV] += 1
        ops[OP_MUL] += p * (p + 1) // 2

    # push y(k) and the residual (data moves only)
    for i in range(na - 1, 0, -1):
        hist[i] = hist[i - 1]
    hist[0] = y_k
    if nc > 0:
        # a-posteriori residual y - theta_new' phi = e mu / d: two multiplies instead of p + p
        e_post = e * (forgetting * inv_d)
        ops[OP_MUL] += 2
        for i in range(nc - 1, 0, -1):
            hist[e0 + i] = hist[e0 + i - 1]
        hist[e0] = e_post
    return e


@njit
def _rls_step(layout, theta, P, hist, u_k, y_k, forgetting, max_trace, ops_last, ops_total):
    """Update and push the input in one compiled call (one dispatch per sample for `Rls`)."""
    ops_last[:] = 0
    e = _rls_update(layout, theta, P, hist, y_k, forgetting, max_trace, ops_last)
    _push_input(layout, hist, u_k)
    ops_total += ops_last
    return e


@njit
def _identify(layout, u, y, theta, P, hist, forgetting, max_trace,
              theta_out, err_out, loss_out, guard_out, ops, ops_nominal, ops_guarded):
    """Run the update over whole arrays; record theta, error, cumulative loss, safeguard use.

    ``ops_nominal`` / ``ops_guarded`` receive the counted operations of the first update
    without / with the safeguard firing (left at -1 if none). The loss is monitoring and is
    not counted as target work.
    """
    p = layout[L_P]
    weight = 1.0 / (p + 1)
    loss = 0.0
    before = np.empty(N_OP_KINDS, dtype=np.int64)
    for k in range(y.shape[0]):
        before[:] = ops
        e = _rls_update(layout, theta, P, hist, y[k], forgetting, max_trace, ops)
        _push_input(layout, hist, u[k])
        # the safeguard is the only path with a second divide
        guarded = ops[OP_DIV] - before[OP_DIV] > 1
        guard_out[k] = guarded
        target = ops_guarded if guarded else ops_nominal
        if target[0] < 0:
            target[:] = ops - before
        theta_out[k, :] = theta
        err_out[k] = e
        loss += e * e * weight
        loss_out[k] = loss


@njit
def _regressors(layout, u, y, e, phi_out):
    """Fill the (N, p) regressor matrix for given u, y and residuals e (zero pre-history).

    The regressor is assembled in one place only, inside ``_rls_update``: run with theta = 0
    and P = 0 the update leaves theta and P at zero and the regressor in the work slots; the
    residual it pushed is then replaced by the given e(k).
    """
    p = layout[L_P]
    hist = np.zeros(_hist_len(layout))
    theta = np.zeros(p)
    P = np.zeros((p, p))
    ops = np.zeros(N_OP_KINDS, dtype=np.int64)
    w0 = _past_len(layout)
    e0 = w0 - layout[L_NC]
    for k in range(y.shape[0]):
        _rls_update(layout, theta, P, hist, y[k], 1.0, 1.0, ops)
        phi_out[k, :] = hist[w0 : w0 + p]
        if layout[L_NC] > 0:
            hist[e0] = e[k]
        _push_input(layout, hist, u[k])
