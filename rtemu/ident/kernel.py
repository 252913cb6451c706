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
#
# The small helpers are inlined at the Numba IR level; as separate calls they made the small
# structures' updates measurably slower (bench/bench_ident.py, about 20 % for p <= 8).


@njit(inline="always")
def _u_len(layout):
    lags = layout[L_NB]
    if layout[L_KIND] == KIND_VARMAX and layout[L_M] + 1 > lags:
        lags = layout[L_M] + 1
    return layout[L_NK] - 1 + lags


@njit(inline="always")
def _past_len(layout):
    return layout[L_NA] + _u_len(layout) + layout[L_NC]


@njit
def _hist_len(layout):
    return _past_len(layout) + 2 * layout[L_P]


@njit(inline="always")
def _fill_regressor(layout, hist, phi, ops):
    """Write the regressor for predicting y(k) into ``phi``; count the nonlinear products."""
    kind = layout[L_KIND]
    na, nb, nc, nk, m = layout[L_NA], layout[L_NB], layout[L_NC], layout[L_NK], layout[L_M]
    u0 = na + nk - 1  # index of u(k-nk) in hist
    e0 = na + _u_len(layout)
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
    if kind == KIND_HARMAX:
        x = hist[u0]
        power = x
        for _ in range(m):
            power = power * x
            phi[j] = power
            j += 1
        ops[OP_MUL] += m
    elif kind == KIND_VARMAX:
        for i in range(m + 1):
            ui = hist[u0 + i]
            for jj in range(i, m + 1):
                phi[j] = ui * hist[u0 + jj]
                j += 1
        ops[OP_MUL] += (m + 1) * (m + 2) // 2


@njit(inline="always")
def _push_output(layout, hist, y_k, e_k):
    """Shift y(k) and the residual e(k) into ``hist`` (data moves only)."""
    na, nc = layout[L_NA], layout[L_NC]
    for i in range(na - 1, 0, -1):
        hist[i] = hist[i - 1]
    hist[0] = y_k
    if nc > 0:
        e0 = na + _u_len(layout)
        for i in range(nc - 1, 0, -1):
            hist[e0 + i] = hist[e0 + i - 1]
        hist[e0] = e_k


@njit
def _push_input(layout, hist, u_k):
    """Record the input u(k) applied after this cycle's update (data moves only)."""
    u0 = layout[L_NA]
    for i in range(_u_len(layout) - 1, 0, -1):
        hist[u0 + i] = hist[u0 + i - 1]
    hist[u0] = u_k


@njit(inline="always")
def _bound_trace(P, p, max_trace, ops):
    """Bounded-trace safeguard: scale P down so that trace(P) <= max_trace; True if it did."""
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
        return True
    return False


@njit
def _rls_update(layout, theta, P, hist, y_k, forgetting, max_trace, ops):
    """One RLS update (eq. 7-8) for y(k); returns the a-priori error e(k) = y(k) - theta'phi.

    Updates ``theta`` and the symmetric ``P`` in place (upper triangle computed, mirrored),
    applies the bounded-trace safeguard and pushes y(k) and, for the ARMAX family, the
    a-posteriori residual into ``hist``. Counts every operation into ``ops``.
    """
    p = layout[L_P]
    w0 = _past_len(layout)
    phi = hist[w0 : w0 + p]
    g = hist[w0 + p : w0 + 2 * p]
    _fill_regressor(layout, hist, phi, ops)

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

    # Gain k = g / d (kept in phi, which is no longer needed) and theta += k e.
    for i in range(p):
        k = g[i] * inv_d
        phi[i] = k
        theta[i] += k * e
    ops[OP_MUL] += 2 * p
    ops[OP_ADD] += p

    # P = (P - k g') / mu on the upper triangle, mirrored: P stays exactly symmetric.
    for i in range(p):
        k = phi[i]
        for j in range(i, p):
            v = (P[i, j] - k * g[j]) * inv_mu
            P[i, j] = v
            P[j, i] = v
    ops[OP_MUL] += p * (p + 1)
    ops[OP_ADD] += p * (p + 1) // 2

    _bound_trace(P, p, max_trace, ops)

    e_post = 0.0
    if layout[L_NC] > 0:
        # a-posteriori residual y - theta_new' phi = e mu / d: two multiplies instead of p + p
        e_post = e * (forgetting * inv_d)
        ops[OP_MUL] += 2
    _push_output(layout, hist, y_k, e_post)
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
    """Fill the (N, p) regressor matrix for given u, y and residuals e (zero pre-history)."""
    hist = np.zeros(_hist_len(layout))
    ops = np.zeros(N_OP_KINDS, dtype=np.int64)
    for k in range(y.shape[0]):
        _fill_regressor(layout, hist, phi_out[k], ops)
        _push_output(layout, hist, y[k], e[k])
        _push_input(layout, hist, u[k])
