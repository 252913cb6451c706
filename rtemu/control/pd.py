"""Fixed-gain joint PD law with optional gravity feed-forward: the paper's baseline controller.

Per joint and sample: u = kp (r - y) + kd (rd - (y - y_prev) / T) [+ u_ff], clamped to +-u_max.
The velocity is the backward difference of the measured position, as a board that only sees
encoder positions computes it. Gains are in volts per joint radian and carry the drive's sign
(see :func:`pd_gains`); ``u_ff`` is a voltage computed by the host (e.g. gravity load times
volts per N m) and sent as a setpoint field.

Ops per joint and sample (counted on the path taken): 3 mul, 4 add (+1 with feed-forward),
1 cmp when the upper clamp fires, else 2 cmp. Data moves and sign changes are not counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_model.ops import OP_ADD, OP_CMP, OP_MUL, OpCount, new_counter
from rtemu._numba import njit
from rtemu.errors import InputError


@njit
def _pd_law(kp, kd, r, rd, y, y_prev, inv_period, u_ff, use_ff, u_max, ops):
    """One joint, one sample; returns the clamped command."""
    e = r - y
    yd = (y - y_prev) * inv_period
    u = kp * e + kd * (rd - yd)
    ops[OP_MUL] += 3
    ops[OP_ADD] += 4
    if use_ff:
        u += u_ff
        ops[OP_ADD] += 1
    ops[OP_CMP] += 1
    if u > u_max:
        return u_max
    ops[OP_CMP] += 1
    if u < -u_max:
        return -u_max
    return u


@njit
def _pd_step(kp, kd, r, rd, y, y_prev, u_ff, use_ff, inv_period, u_max, u_out, ops):
    """All joints of a board: fills ``u_out`` and moves ``y`` into ``y_prev``."""
    for j in range(y.shape[0]):
        u_out[j] = _pd_law(kp[j], kd[j], r[j], rd[j], y[j], y_prev[j], inv_period, u_ff[j],
                           use_ff, u_max, ops)
        y_prev[j] = y[j]


def ops_per_step(n_joints: int, *, gravity_ff: bool, n_clamped_high: int = 0) -> OpCount:
    """Closed-form op count of one sample over ``n_joints`` joints, of which
    ``n_clamped_high`` hit the upper clamp (each saves one compare)."""
    if not 0 <= n_clamped_high <= n_joints:
        raise InputError(f"n_clamped_high must be in 0..{n_joints}, got {n_clamped_high}")
    return OpCount(mul=3 * n_joints, add=(5 if gravity_ff else 4) * n_joints,
                   cmp=2 * n_joints - n_clamped_high)


def pd_gains(inertia, volts_per_newton_metre, *, bandwidth_hz: float = 3.0,
             damping: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """Gains that place each joint, seen as the inertia ``inertia[j]``, at the given poles.

    Parameters
    ----------
    inertia : array_like, shape (n,)
        Joint inertias, kg m^2 (e.g. the diagonal of M at the working pose).
    volts_per_newton_metre : array_like, shape (n,)
        Drive conversion, signed (``Puma560.volts_per_newton_metre``).
    bandwidth_hz, damping : float
        Natural frequency and damping ratio of the closed loop.

    Returns
    -------
    kp, kd : ndarray
        V/rad and V/(rad/s).
    """
    m = np.asarray(inertia, dtype=np.float64)
    v = np.asarray(volts_per_newton_metre, dtype=np.float64)
    if m.shape != v.shape or m.ndim != 1 or np.any(m <= 0) or not np.all(np.isfinite(v)):
        raise InputError(f"inertia must be positive and match volts_per_newton_metre in shape, "
                         f"got {m.tolist()} and {v.tolist()}")
    if not (bandwidth_hz > 0 and damping > 0):
        raise InputError(f"bandwidth_hz and damping must be > 0, got {bandwidth_hz}, {damping}")
    wn = 2.0 * math.pi * bandwidth_hz
    return m * wn**2 * v, 2.0 * damping * wn * m * v


@dataclass(frozen=True, slots=True)
class PdOutput:
    """One sample's result: commands ``u`` (V, per joint) and the operations it took."""

    u: np.ndarray
    ops: OpCount


class PdController:
    """Fixed-gain PD over n joints, sampled every ``period_ns``.

    Parameters
    ----------
    kp, kd : array_like, shape (n,)
        Gains, V/rad and V/(rad/s) (sign included).
    period_ns : int
        Sampling period, ns.
    u_max : float
        Output clamp, V (the DAC range).
    gravity_ff : bool
        Add the feed-forward voltage passed to :meth:`step`.
    """

    def __init__(self, kp, kd, *, period_ns: int = 1_000_000, u_max: float = 10.0,
                 gravity_ff: bool = False) -> None:
        self.kp = _vec(kp, "kp")
        self.kd = _vec(kd, "kd", len(self.kp))
        if isinstance(period_ns, bool) or not isinstance(period_ns, (int, np.integer)) \
                or period_ns <= 0:
            raise InputError(f"period_ns must be a positive integer, got {period_ns!r}")
        if not (math.isfinite(u_max) and u_max > 0):
            raise InputError(f"u_max must be a positive finite voltage, got {u_max!r}")
        self.period_ns, self.u_max, self.gravity_ff = int(period_ns), float(u_max), gravity_ff
        self._y_prev = np.zeros(len(self.kp))
        self._primed = False

    def reset(self) -> None:
        """Forget the previous measurement (the next sample has zero measured velocity)."""
        self._primed = False

    def step(self, r, rd, y, u_ff=None) -> PdOutput:
        """One sample: references ``r`` (rad), ``rd`` (rad/s), measurement ``y`` (rad)."""
        n = len(self.kp)
        r, rd, y = _vec(r, "r", n), _vec(rd, "rd", n), _vec(y, "y", n)
        ff = np.zeros(n) if u_ff is None else _vec(u_ff, "u_ff", n)
        if not self._primed:
            self._y_prev[:] = y
            self._primed = True
        u = np.empty(n)
        ops = new_counter()
        _pd_step(self.kp, self.kd, r, rd, y, self._y_prev, ff, self.gravity_ff,
                 1e9 / self.period_ns, self.u_max, u, ops)
        return PdOutput(u, OpCount.from_array(ops))


def _vec(x, name: str, n: int | None = None) -> np.ndarray:
    try:
        a = np.array(x, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {x!r}") from exc
    if (n is not None and a.shape != (n,)) or a.size == 0 or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be {n if n else 'a non-empty vector of'} finite values, "
                         f"got {a.tolist()}")
    return a
