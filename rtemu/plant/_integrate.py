"""Compiled fixed-step integration of the plant with stick-slip friction and hard joint limits.

Per sub-step: (1) classify every joint as slipping (free) or held (stuck by static friction, at
a stop, or locked), releasing a held joint only when the torque it must absorb leaves its
breakaway band; (2) one classical RK4 step with that classification frozen, which makes the
right-hand side smooth inside the step (Coulomb side fixed by the direction of motion, held
joints exactly still), so RK4 keeps its order and never needs small steps; (3) a slipping joint
whose velocity reached or crossed zero is stopped and becomes stuck; a joint past a limit is put
on the stop with zero velocity and an event is recorded.
"""

from __future__ import annotations

import math

import numpy as np

from rtemu._numba import njit
from rtemu.plant._dynamics import (
    C_BNEG,
    C_BPOS,
    C_CNEG,
    C_CPOS,
    C_QHI,
    C_QLO,
    LOCKED_HELD,
    NJ,
    _drive_torque,
    _forward,
    new_work,
)

SLIP, STUCK, AT_LOWER, AT_UPPER, LOCKED = 0, 1, 2, 3, 4
MODE_NAMES = ("slip", "stuck", "at_lower", "at_upper", "locked")


# The per-step kernels allocate nothing: no reference counting (see ``_dynamics``).
@njit(_nrt=False)
def _has_coulomb(P, i):
    return P[i, C_CPOS] != 0.0 or P[i, C_CNEG] != 0.0 or P[i, C_BPOS] > 0.0 or P[i, C_BNEG] > 0.0


@njit(_nrt=False)
def _classify(q, qd, tau, mode, dirn, held, P, W, qdd, drive):
    """Set ``held`` and ``dirn`` for the coming step, releasing joints that break away.

    Returns True when ``qdd`` already holds the accelerations at (q, qd) for the final
    classification (then RK4 reuses them as its first stage).
    """
    R, pstar, F, N, M, L, h, b = W
    n_held_releasable = 0
    for i in range(NJ):
        if mode[i] == SLIP:
            if qd[i] > 0.0:
                dirn[i] = 1.0
            elif qd[i] < 0.0:
                dirn[i] = -1.0
            elif _has_coulomb(P, i):
                mode[i] = STUCK
            else:
                dirn[i] = 0.0
        held[i] = 0 if mode[i] == SLIP else (LOCKED_HELD if mode[i] == LOCKED else 1)
        if mode[i] != SLIP and mode[i] != LOCKED:
            n_held_releasable += 1
    # Release at most one joint per pass, the one furthest outside its band: releasing it
    # changes the coupling torques every other held joint sees.
    for _ in range(n_held_releasable):
        _forward(q, qd, tau, held, dirn, P, R, pstar, F, N, M, L, h, b, qdd, drive)
        best, best_excess, best_dir = -1, 0.0, 0.0
        for i in range(NJ):
            m = mode[i]
            d = drive[i]
            excess, nd = 0.0, 0.0
            if (m == STUCK or m == AT_LOWER) and d > P[i, C_BPOS]:
                excess, nd = d - P[i, C_BPOS], 1.0
            elif (m == STUCK or m == AT_UPPER) and d < -P[i, C_BNEG]:
                excess, nd = -P[i, C_BNEG] - d, -1.0
            if nd != 0.0 and excess > best_excess:
                best, best_excess, best_dir = i, excess, nd
        if best < 0:
            return True
        mode[best] = SLIP
        held[best] = 0
        dirn[best] = best_dir
    return False


@njit(_nrt=False)
def _rk4(q, qd, tau, held, dirn, h, P, W, S, qdd, drive, have_k1):
    """One classical RK4 step of (q, qd) with the classification frozen.

    ``have_k1``: ``qdd`` already holds the first-stage accelerations (from ``_classify``).
    Only the first ``n = P.shape[0]`` joints are touched: the rest are locked (merged table).
    """
    n = P.shape[0]
    R, pstar, F, N, M, L, hb, b = W
    qs, vs, kq, kv = S[0], S[1], S[2:6], S[6:10]
    for s in range(4):
        if s == 0 and have_k1:
            for i in range(NJ):
                if i < n:
                    kq[0, i] = qd[i]
                    kv[0, i] = qdd[i]
            continue
        if s == 0:
            for i in range(NJ):
                if i < n:
                    qs[i], vs[i] = q[i], qd[i]
        else:
            c = 0.5 * h if s < 3 else h
            for i in range(NJ):
                if i < n:
                    qs[i] = q[i] + c * kq[s - 1, i]
                    vs[i] = qd[i] + c * kv[s - 1, i]
        _forward(qs, vs, tau, held, dirn, P, R, pstar, F, N, M, L, hb, b, qdd, drive)
        for i in range(NJ):
            if i < n:
                kq[s, i] = vs[i]
                kv[s, i] = qdd[i]
    w = h / 6.0
    for i in range(NJ):
        if i < n:
            if held[i] == 0:
                q[i] += w * (kq[0, i] + 2.0 * kq[1, i] + 2.0 * kq[2, i] + kq[3, i])
                qd[i] += w * (kv[0, i] + 2.0 * kv[1, i] + 2.0 * kv[2, i] + kv[3, i])


@njit
def _advance(P, D, X, J, t_now, t_end, substep, in_i, in_v, in_pos, ev_i, ev_q):
    """Integrate from ``t_now`` to ``t_end`` (ns), applying queued inputs at their instants.

    ``X`` rows are q, qd, dirn (Coulomb side per joint) and the applied joint torque; ``J`` rows
    are the joint modes and the encoder counts, ``floor(q * D[:, 5])``, refreshed on return.
    Inputs from ``in_pos`` on: ``in_i[2 k]`` instant, ``in_i[2 k + 1]`` joint index and
    ``in_v[k]`` volts (``array.array`` buffers). Steps end on the grid of ``substep``
    multiples, at every input instant and at ``t_end``. Events go to ``ev_i`` rows (joint
    index, time, 0 = lower / 1 = upper) and ``ev_q`` (position). Returns ``(t_reached,
    in_pos, n_events)``; stops early only when the event buffer is nearly full, and the caller
    calls again. (Few arguments on purpose: the dispatch cost of a call grows with each one,
    ~0.1 us per array.)

    ``P`` has one row per simulated link: 6, or ``n < 6`` for a table from
    :func:`~rtemu.plant.sim.merge_distal`, valid only while joints n+1..6 are ``LOCKED`` (their
    rows are never read: locked joints skip friction, breakaway and limits).
    """
    q, qd, dirn, tau = X[0], X[1], X[2], X[3]
    mode = J[0]
    n_in, ev_cap = len(in_v), ev_q.shape[0]
    W = new_work()
    S = np.zeros((10, NJ))
    held = np.zeros(NJ, dtype=np.int64)
    qdd, drive = np.zeros(NJ), np.zeros(NJ)
    n_ev = 0
    t = t_now
    while True:
        while in_pos < n_in and in_i[2 * in_pos] <= t:
            j = in_i[2 * in_pos + 1]
            tau[j] = _drive_torque(D, j, in_v[in_pos])
            in_pos += 1
        if t >= t_end or n_ev > ev_cap - NJ:
            break
        t_next = (t // substep + 1) * substep
        if t_end < t_next:
            t_next = t_end
        if in_pos < n_in and in_i[2 * in_pos] < t_next:
            t_next = in_i[2 * in_pos]
        h = (t_next - t) * 1e-9
        have_k1 = _classify(q, qd, tau, mode, dirn, held, P, W, qdd, drive)
        _rk4(q, qd, tau, held, dirn, h, P, W, S, qdd, drive, have_k1)
        for i in range(NJ):
            if mode[i] == SLIP and dirn[i] != 0.0 and qd[i] * dirn[i] <= 0.0 and _has_coulomb(P, i):
                qd[i] = 0.0  # motion stopped inside the step: static friction takes over
                mode[i] = STUCK
            if mode[i] == LOCKED:
                continue
            kind, new_mode = -1, mode[i]
            if q[i] < P[i, C_QLO]:
                q[i], kind, new_mode = P[i, C_QLO], 0, AT_LOWER
            elif q[i] > P[i, C_QHI]:
                q[i], kind, new_mode = P[i, C_QHI], 1, AT_UPPER
            if kind >= 0:
                qd[i] = 0.0
                if mode[i] != new_mode:
                    ev_i[0, n_ev], ev_i[1, n_ev], ev_i[2, n_ev] = i, t_next, kind
                    ev_q[n_ev] = q[i]
                    n_ev += 1
                mode[i] = new_mode
        t = t_next
    for i in range(NJ):  # the same product and floor as ``Puma560.rad_to_counts``
        J[1, i] = math.floor(q[i] * D[i, 5])
    return t, in_pos, n_ev
