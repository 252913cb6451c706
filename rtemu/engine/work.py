"""The compiled work of the controller nodes: one call runs a batch of joint jobs of one node.

A node's joints keep their state in plain arrays, one row per joint (RLS theta, P, history,
control-law state). :func:`_joint_jobs` runs, for each joint of the batch, the cycle's work of
the design: encoder counts to radians, the RLS update of the joint's structure, the control
law (PD, or self-tuning pole placement guarded by PD), the voltage as a DAC code, and the
applied input pushed into the RLS history; every operation is counted, per joint.
"""

from __future__ import annotations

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


@njit
def _joint_jobs(lo, hi, counts, r, r_prev, u_ff, primed, rad_per_count, inv_period,
                lsb, lsb_inv, code_min, code_max, u_max, use_ff,
                layouts, theta, P, hist, forgetting, max_trace, loss,
                law, kp, kd, y_prev, st_layout, st_params, st_state,
                u_out, code_out, active_out, switched_out, ops_out):
    """Run the jobs of rows ``lo .. hi-1`` for one cycle.

    Inputs per row: encoder ``counts``, setpoint ``r`` (rad) and feed-forward ``u_ff`` (V).
    Outputs: ``u_out`` (volts commanded, after DAC quantisation), ``code_out``, whether the
    adaptive law was used (``active_out``) or its guard switched (``switched_out``), and
    ``ops_out`` (this job's counts, zeroed first). ``loss`` accumulates e^2 / (p + 1), the
    paper's eq. 6 (monitoring, not target work: not counted).
    """
    for i in range(lo, hi):
        ops = ops_out[i]
        for k in range(N_OP_KINDS):
            ops[k] = 0
        y = counts[i] * rad_per_count[i]
        ops[OP_MUL] += 1
        if primed[i] == 0:
            # first sample: no previous position or setpoint; velocity estimates start at 0
            y_prev[i] = y
            r_prev[i] = r[i]
            primed[i] = 1
        rd = (r[i] - r_prev[i]) * inv_period
        ops[OP_ADD] += 1
        ops[OP_MUL] += 1
        r_prev[i] = r[i]
        e = _rls_update(layouts[i], theta[i], P[i], hist[i], y, forgetting[i], max_trace[i], ops)
        loss[i] += e * e / (layouts[i, 6] + 1)
        u = _pd_law(kp[i], kd[i], r[i], rd, y, y_prev[i], inv_period, u_ff[i], use_ff, u_max,
                    ops)
        y_prev[i] = y
        if law == LAW_STPP:
            u = _stpp_step(theta[i], st_layout[i], st_params[i], st_state[i], y, r[i], u, ops)
            active_out[i] = st_state[i, S_ACTIVE] != 0.0
            switched_out[i] = st_state[i, S_SWITCHED] != 0.0
        code = _to_code(u, lsb_inv, code_min, code_max, ops)
        u_applied = code * lsb
        _push_input(layouts[i], hist[i], u_applied)
        u_out[i] = u_applied
        code_out[i] = int(code)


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
    """

    def __init__(self, structures, forgetting, p0, rad_per_count, *, period_ns: int, drive,
                 law: str, kp, kd, stpp=None, gravity_ff: bool = False) -> None:
        n = len(structures)
        pmax = max(s.n_params for s in structures)
        hmax = max(s.hist_len for s in structures)
        self.n = n
        self.layouts = np.stack([np.array(s.layout) for s in structures])
        self.theta = np.zeros((n, pmax))
        self.P = np.zeros((n, pmax, pmax))
        for i, s in enumerate(structures):
            self.P[i, : s.n_params, : s.n_params] = np.eye(s.n_params) * p0[i]
        self.hist = np.zeros((n, hmax))
        self.forgetting = np.asarray(forgetting, dtype=np.float64)
        # the estimator's bounded-trace safeguard at its default: the initial trace p * p0
        self.max_trace = np.array([s.n_params * p for s, p in zip(structures, p0, strict=True)])
        self.loss = np.zeros(n)
        self.rad_per_count = np.asarray(rad_per_count, dtype=np.float64)
        self.inv_period = 1e9 / period_ns
        self.lsb, self.code_min, self.code_max, self.u_max = (float(x) for x in drive)
        self.lsb_inv = 1.0 / self.lsb
        self.use_ff = bool(gravity_ff)
        self.law = LAW_STPP if law == "stpp" else LAW_PD
        self.kp = np.asarray(kp, dtype=np.float64)
        self.kd = np.asarray(kd, dtype=np.float64)
        self.y_prev = np.zeros(n)
        if stpp:
            self.st_layout = np.stack([c.layout for c in stpp])
            self.st_params = _pad([c.params for c in stpp])
            self.st_state = _pad([c.new_state() for c in stpp])
        else:
            self.st_layout = np.zeros((n, 16), dtype=np.int64)
            self.st_params = np.zeros((n, 1))
            self.st_state = np.zeros((n, 1))
        # inputs and outputs of the current batch
        self.counts = np.zeros(n)
        self.r = np.zeros(n)
        self.r_prev = np.zeros(n)
        self.u_ff = np.zeros(n)
        self.primed = np.zeros(n, dtype=np.int64)
        self.u = np.zeros(n)
        self.code = np.zeros(n, dtype=np.int64)
        self.active = np.zeros(n, dtype=np.bool_)
        self.switched = np.zeros(n, dtype=np.bool_)
        self.ops = np.zeros((n, N_OP_KINDS), dtype=np.int64)
        self.updates = np.zeros(n, dtype=np.int64)

    def run(self, lo: int, hi: int) -> None:
        """Run the jobs of rows ``lo .. hi-1`` on the inputs in ``counts``, ``r``, ``u_ff``."""
        _joint_jobs(lo, hi, self.counts, self.r, self.r_prev, self.u_ff, self.primed,
                    self.rad_per_count, self.inv_period, self.lsb, self.lsb_inv,
                    self.code_min, self.code_max, self.u_max, self.use_ff,
                    self.layouts, self.theta, self.P, self.hist, self.forgetting,
                    self.max_trace, self.loss, self.law, self.kp, self.kd, self.y_prev,
                    self.st_layout, self.st_params, self.st_state,
                    self.u, self.code, self.active, self.switched, self.ops)
        self.updates[lo:hi] += 1


def _pad(rows: list[np.ndarray]) -> np.ndarray:
    # rows of different lengths (joints with different orders) in one zero-padded 2-D array
    out = np.zeros((len(rows), max(len(r) for r in rows)))
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


@njit
def _host_setpoints(k, ref_q, cols, out_q, ops):
    """The host's setpoints for cycle ``k``: the trajectory table's row k (held at its end)
    for each joint column, scaled to the frame's fixed-point unit (1 multiply per joint)."""
    row = k if k < ref_q.shape[0] else ref_q.shape[0] - 1
    for i in range(cols.shape[0]):
        out_q[i] = ref_q[row, cols[i]]
    ops[OP_MUL] += cols.shape[0]


#: Operations of the host job per joint (setpoint scaling), see :func:`_host_setpoints`.
HOST_OPS_PER_JOINT = OpCount(mul=1)
