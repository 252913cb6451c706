"""The compiled work of the controller nodes: one call runs a batch of joint jobs of one node.

A node's joints keep their state in plain arrays, one row per joint (RLS theta, P, history,
control-law state). :func:`_joint_jobs_pd` (or ``_joint_jobs_stpp``) runs, for each joint of
the batch, the cycle's work of the design: encoder counts to radians, the RLS update of the
joint's structure, the control law (PD, or self-tuning pole placement guarded by PD), the
voltage as a DAC code, and the applied input pushed into the RLS history; every operation is
counted, per joint.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from firmware_model.ops import N_OP_KINDS, OP_ADD, OP_CMP, OP_MUL, OpCount
from rtemu._numba import njit
from rtemu.control.pd import _pd_law
from rtemu.control.stpp import S_ACTIVE, S_SWITCHED, _stpp_step
from rtemu.ident.kernel import _push_input, _rls_update

LAW_PD = 0
LAW_STPP = 1

#: Operations of the glue around RLS and the law, per joint job: counts -> rad (1 mul), the
#: reference velocity from the last two setpoints (1 add, 1 mul), the DAC code (1 mul, 1 add
#: for the rounding offset, 2 compares for the saturation).
GLUE_OPS = OpCount(mul=3, add=2, cmp=2)


@njit
def _to_code(u, lsb_inv, code_min, code_max, ops):
    """Volts to the DAC code (round half up, saturated)."""
    x = np.floor(u * lsb_inv + 0.5)
    ops[OP_MUL] += 1
    ops[OP_ADD] += 1
    ops[OP_CMP] += 2
    if x < code_min:
        x = code_min
    elif x > code_max:
        x = code_max
    return x


# Columns of the per-row float array ``rows`` and entries of ``consts``: a dozen arguments
# instead of thirty-five, because Numba's dispatcher checks every argument on every call.
(C_COUNTS, C_R, C_RPREV, C_UFF, C_YPREV, C_RADPC, C_FORG, C_MAXTR, C_LOSS, C_KP, C_KD, C_U,
 C_CODE, C_ACTIVE, C_SWITCHED, C_PRIMED, C_UPDATES) = range(17)
N_COLS = 17
K_INVP, K_LSB, K_LSBINV, K_CMIN, K_CMAX, K_UMAX, K_USEFF, K_LAW = range(8)
N_CONSTS = 8


@njit
def _begin_job(i, row, consts, layouts, theta, P, hist, ops):
    """Counts to radians, reference velocity, the RLS update and the PD law; returns (u, y, r).

    ``ops`` is zeroed first. The loss column accumulates e^2 / (p + 1), the paper's eq. 6
    (monitoring, not target work: not counted).
    """
    for k in range(N_OP_KINDS):
        ops[k] = 0
    inv_period = consts[K_INVP]
    y = row[C_COUNTS] * row[C_RADPC]
    ops[OP_MUL] += 1
    r = row[C_R]
    if row[C_PRIMED] == 0.0:
        # first sample: no previous position or setpoint; velocity estimates start at 0
        row[C_YPREV] = y
        row[C_RPREV] = r
        row[C_PRIMED] = 1.0
    rd = (r - row[C_RPREV]) * inv_period
    ops[OP_ADD] += 1
    ops[OP_MUL] += 1
    row[C_RPREV] = r
    e = _rls_update(layouts[i], theta[i], P[i], hist[i], y, row[C_FORG], row[C_MAXTR], ops)
    row[C_LOSS] += e * e / (layouts[i, 6] + 1)
    u = _pd_law(row[C_KP], row[C_KD], r, rd, y, row[C_YPREV], inv_period, row[C_UFF],
                consts[K_USEFF] != 0.0, consts[K_UMAX], ops)
    row[C_YPREV] = y
    return u, y, r


@njit
def _end_job(i, row, consts, layouts, hist, u, ops):
    """The DAC code of ``u``, the applied volts into the row and the RLS input history."""
    code = _to_code(u, consts[K_LSBINV], consts[K_CMIN], consts[K_CMAX], ops)
    u_applied = code * consts[K_LSB]
    _push_input(layouts[i], hist[i], u_applied)
    row[C_U] = u_applied
    row[C_CODE] = code
    row[C_UPDATES] += 1.0  # bookkeeping, not target work: no ops


@njit
def _joint_jobs_pd(rows, consts, layouts, theta, P, hist, ops_out, lo, hi):
    """Jobs of rows ``lo .. hi-1`` under the PD law (inputs and outputs in ``rows``).

    The node's arrays come first and the rows last, so that :class:`JointWork` binds the
    arrays once (``functools.partial``) and a job calls the kernel with ``(lo, hi)`` only.
    """
    for i in range(lo, hi):
        u, _, _ = _begin_job(i, rows[i], consts, layouts, theta, P, hist, ops_out[i])
        _end_job(i, rows[i], consts, layouts, hist, u, ops_out[i])


@njit
def _joint_jobs_stpp(rows, consts, layouts, theta, P, hist, st_layout, st_params, st_state,
                     ops_out, lo, hi):
    """Jobs of rows ``lo .. hi-1`` under self-tuning pole placement guarded by PD.

    A separate kernel from the PD one so that PD scenarios never compile the STPP design.
    """
    for i in range(lo, hi):
        row = rows[i]
        ops = ops_out[i]
        u, y, r = _begin_job(i, row, consts, layouts, theta, P, hist, ops)
        u = _stpp_step(theta[i], st_layout[i], st_params[i], st_state[i], y, r, u, ops)
        row[C_ACTIVE] = 1.0 if st_state[i, S_ACTIVE] != 0.0 else 0.0
        row[C_SWITCHED] = 1.0 if st_state[i, S_SWITCHED] != 0.0 else 0.0
        _end_job(i, row, consts, layouts, hist, u, ops)


class JointWork:
    """The state arrays of one node's joints and the compiled call over them.

    Parameters
    ----------
    structures : list of rtemu.ident.Structure
        Model structure per row (joint).
    forgetting, p0 : list of float
        RLS forgetting factor and initial covariance per row.
    rad_per_count : ndarray
        Encoder scale per row.
    period_ns : int
        Sampling period.
    drive : tuple
        ``(lsb, code_min, code_max, u_max)`` of the DAC.
    law : str
        ``pd`` or ``stpp``.
    kp, kd : ndarray
        PD gains per row (the baseline, and the guard's fallback under ``stpp``).
    stpp : list or None
        One ``rtemu.control.stpp.SelfTuningPolePlacement`` per row under ``stpp``.
    gravity_ff : bool
        Add the host's feed-forward voltage.
    theta0 : list of ndarray, optional
        Initial RLS parameters per row (default zeros).

    Attributes
    ----------
    run : callable
        ``run(lo, hi)`` runs the jobs of rows ``lo .. hi-1`` on the inputs in ``counts``,
        ``r``, ``u_ff``: the law's compiled kernel with this object's arrays bound (a
        ``functools.partial``, so a job's call goes straight to the kernel).
    """

    def __init__(self, structures, forgetting, p0, rad_per_count, *, period_ns: int, drive,
                 law: str, kp, kd, stpp=None, gravity_ff: bool = False,
                 theta0=None) -> None:
        n = len(structures)
        pmax = max(s.n_params for s in structures)
        hmax = max(s.hist_len for s in structures)
        self.n = n
        self.layouts = np.stack([np.array(s.layout) for s in structures])
        self.theta = np.zeros((n, pmax))
        if theta0 is not None:
            for i, t0 in enumerate(theta0):
                self.theta[i, : len(t0)] = t0
        self.P = np.zeros((n, pmax, pmax))
        for i, s in enumerate(structures):
            self.P[i, : s.n_params, : s.n_params] = np.eye(s.n_params) * p0[i]
        self.hist = np.zeros((n, hmax))
        self.rows = np.zeros((n, N_COLS))
        self.consts = np.zeros(N_CONSTS)
        rows, c = self.rows, self.consts
        rows[:, C_FORG] = forgetting
        # the estimator's bounded-trace safeguard at its default: the initial trace p * p0
        rows[:, C_MAXTR] = [s.n_params * p for s, p in zip(structures, p0, strict=True)]
        rows[:, C_RADPC] = rad_per_count
        rows[:, C_KP] = kp
        rows[:, C_KD] = kd
        lsb, code_min, code_max, u_max = (float(x) for x in drive)
        c[K_INVP] = 1e9 / period_ns
        c[K_LSB], c[K_LSBINV], c[K_CMIN], c[K_CMAX], c[K_UMAX] = (
            lsb, 1.0 / lsb, code_min, code_max, u_max)
        c[K_USEFF] = 1.0 if gravity_ff else 0.0
        c[K_LAW] = LAW_STPP if law == "stpp" else LAW_PD
        self.law = int(c[K_LAW])
        # column views for the node (inputs written before a batch, outputs read after)
        self.counts, self.r, self.u_ff = rows[:, C_COUNTS], rows[:, C_R], rows[:, C_UFF]
        self.u, self.loss = rows[:, C_U], rows[:, C_LOSS]
        self.active, self.switched = rows[:, C_ACTIVE], rows[:, C_SWITCHED]
        if stpp:
            self.st_layout = np.stack([ctl.layout for ctl in stpp])
            self.st_params = _pad([ctl.params for ctl in stpp])
            self.st_state = _pad([ctl.new_state() for ctl in stpp])
        else:
            self.st_layout = np.zeros((n, 16), dtype=np.int64)
            self.st_params = np.zeros((n, 1))
            self.st_state = np.zeros((n, 1))
        self.ops = np.zeros((n, N_OP_KINDS), dtype=np.int64)
        if self.law == LAW_STPP:
            self.run = partial(_joint_jobs_stpp, self.rows, self.consts, self.layouts,
                               self.theta, self.P, self.hist, self.st_layout, self.st_params,
                               self.st_state, self.ops)
        else:
            self.run = partial(_joint_jobs_pd, self.rows, self.consts, self.layouts, self.theta,
                               self.P, self.hist, self.ops)

    @property
    def updates(self) -> np.ndarray:
        """RLS updates (jobs) done per row, int64 (a copy)."""
        return self.rows[:, C_UPDATES].astype(np.int64)


def _pad(rows: list[np.ndarray]) -> np.ndarray:
    # rows of different lengths (joints with different orders) in one zero-padded 2-D array
    out = np.zeros((len(rows), max(len(r) for r in rows)))
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


@njit
def _host_setpoints(k, ref_q, cols, out_q, ops):
    """The host's setpoints from row ``k`` of ``ref_q`` (held at its end): the trajectory
    table's row of the cycle (the engine passes the streamed chunk holding it and the row's
    index in it) for each joint column, scaled to the frame's fixed-point unit (1 multiply
    per joint)."""
    row = k if k < ref_q.shape[0] else ref_q.shape[0] - 1
    for i in range(cols.shape[0]):
        out_q[i] = ref_q[row, cols[i]]
    ops[OP_MUL] += cols.shape[0]


@njit
def _track_error(ref_q, k, q, err_sq, err_max):
    """The engine's tracking-error instrumentation at a sampling instant whose reference is
    row ``k`` of ``ref_q`` (a streamed chunk): per joint ``|ref_q[k] - q|`` into the running
    sum of squares and the running maximum (numpy's ``maximum``: a NaN sticks). One compiled
    call instead of five small numpy ones."""
    for i in range(q.shape[0]):
        e = abs(ref_q[k, i] - q[i])
        err_sq[i] += e * e
        m = err_max[i]
        if m == m and (e > m or e != e):
            err_max[i] = e


#: Operations of the host job per joint (setpoint scaling), see :func:`_host_setpoints`.
HOST_OPS_PER_JOINT = OpCount(mul=1)
