"""`Puma560`: the parameter table plus validated wrappers over the compiled dynamics kernels."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from rtemu.errors import InputError
from rtemu.plant import _dynamics as dyn
from rtemu.plant.params import N_JOINTS, Param, apply_overrides, default_table, frozen

#: Named configurations of the toolbox (rad).
QZ = np.zeros(N_JOINTS)
QR = np.array([0.0, math.pi / 2, -math.pi / 2, 0.0, 0.0, 0.0])
QS = np.array([0.0, 0.0, -math.pi / 2, 0.0, 0.0, 0.0])
QN = np.array([0.0, math.pi / 4, -math.pi, 0.0, math.pi / 4, 0.0])


def as_rows(x, name: str) -> tuple[np.ndarray, bool]:
    """Validate a joint vector ``(6,)`` or a batch ``(n, 6)``; return ``(rows, was_single)``.

    No copy when ``x`` already is a contiguous float64 array (the kernels only read inputs).
    """
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {x!r}") from exc
    single = arr.ndim == 1
    if arr.ndim not in (1, 2) or arr.shape[-1] != N_JOINTS:
        raise InputError(f"{name} must have shape (6,) or (n, 6), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name} must be finite, got {arr.tolist()}")
    if single:
        arr = arr.reshape(1, N_JOINTS)
    return (arr if arr.flags.c_contiguous else np.ascontiguousarray(arr)), single


_ALL_JOINTS = (1, 2, 3, 4, 5, 6)


class Puma560:
    """The PUMA 560 arm: parameter table, dynamics and drive chain.

    Parameters
    ----------
    payload_kg : float
        Point-mass payload at the flange (combined with link 6), kg.
    payload_com : sequence of 3 floats
        Payload position in the link-6 frame, m.
    **overrides
        Replacement values for entries of the parameter table (see :attr:`params`), e.g.
        ``Ka=0.5`` or ``Tc_pos=0``; a scalar applies to every joint.

    Examples
    --------
    >>> robot = Puma560()
    >>> round(float(robot.gravity([0, 0, 0, 0, 0, 0])[1]), 4)
    37.4837
    """

    def __init__(self, payload_kg: float = 0.0, payload_com=(0.0, 0.0, 0.0), **overrides) -> None:
        if not (isinstance(payload_kg, (int, float)) and math.isfinite(payload_kg)
                and payload_kg >= 0):
            raise InputError(f"payload_kg must be a finite number >= 0, got {payload_kg!r}")
        com = np.array(payload_com, dtype=np.float64)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise InputError(f"payload_com must be 3 finite numbers, got {payload_com!r}")
        table = apply_overrides(default_table(), overrides)
        table["payload_kg"] = Param("payload_kg", (float(payload_kg),), "kg", "caller")
        table["payload_com"] = Param("payload_com", tuple(com.tolist()), "m", "caller",
                                     reasoning="in the link-6 (flange) frame")
        self._table = frozen(table)
        self._P = dyn.pack(table, float(payload_kg), com)
        self._P.setflags(write=False)

    # ---- table access -------------------------------------------------------------------
    @property
    def params(self) -> Mapping[str, Param]:
        """The parameter table ``{name: Param}`` (read-only), overrides and payload applied."""
        return self._table

    def param(self, name: str) -> np.ndarray:
        """One table entry as an array (per-joint ``(6,)``; scalars as ``(1,)``)."""
        if name not in self._table:
            raise InputError(f"unknown PUMA 560 parameter {name!r}; known: {sorted(self._table)}")
        return self._table[name].array()

    @property
    def packed(self) -> np.ndarray:
        """The read-only ``(6, N_COLS)`` array the compiled kernels take."""
        return self._P

    # ---- dynamics -------------------------------------------------------------------------
    def inverse_dynamics(self, q, qd, qdd, *, friction: bool = True) -> np.ndarray:
        """Joint torques for a motion, N m, as the toolbox's ``rne`` (armature and friction in).

        Parameters
        ----------
        q, qd, qdd : array_like, shape (6,) or (n, 6)
            Positions (rad), velocities (rad/s), accelerations (rad/s^2).
        friction : bool
            Include viscous and Coulomb friction (Coulomb is 0 at qd = 0, as in the toolbox).
        """
        (q, single), (qd, _), (qdd, _) = (as_rows(q, "q"), as_rows(qd, "qd"),
                                          as_rows(qdd, "qdd"))
        _same_rows(q, qd, qdd)
        tau = np.empty_like(q)
        dyn._rne_batch(q, qd, qdd, self._P, 1.0, friction, tau)
        return tau[0] if single else tau

    def inertia(self, q) -> np.ndarray:
        """Joint-space mass matrix, kg m^2, motor inertia Jm G^2 on the diagonal."""
        q, single = as_rows(q, "q")
        M = np.empty((q.shape[0], N_JOINTS, N_JOINTS))
        dyn._inertia_batch(q, self._P, M)
        return M[0] if single else M

    def gravity(self, q) -> np.ndarray:
        """Gravity load, N m: the torque the motors must apply to hold the arm still at ``q``."""
        q, single = as_rows(q, "q")
        zero = np.zeros_like(q)
        tau = np.empty_like(q)
        dyn._rne_batch(q, zero, zero, self._P, 1.0, False, tau)
        return tau[0] if single else tau

    def forward_dynamics(self, q, qd, tau, *, active_joints=_ALL_JOINTS) -> np.ndarray:
        """Joint accelerations, rad/s^2, for joint torques ``tau``, as the toolbox's ``accel``.

        Friction (sign of qd, none at qd = 0) and motor inertia are included; this is the
        stateless model: stick-slip lives in :class:`~rtemu.plant.PlantSim`. Joints not in
        ``active_joints`` are locked (acceleration 0; their velocity should be 0 too).
        """
        (q, single), (qd, _), (tau, _) = as_rows(q, "q"), as_rows(qd, "qd"), as_rows(tau, "tau")
        _same_rows(q, qd, tau)
        if active_joints is _ALL_JOINTS:
            held = np.zeros(N_JOINTS, dtype=np.int64)
        else:
            held = np.ones(N_JOINTS, dtype=np.int64)
            for j in active_joints_tuple(active_joints):
                held[j - 1] = 0
        qdd = np.empty_like(q)
        dyn._fd_batch(q, qd, tau, self._P, held, qdd)
        return qdd[0] if single else qdd

    def friction(self, qd) -> np.ndarray:
        """Joint-referred friction torque, N m, as the toolbox's ``friction`` (opposes qd)."""
        qd, single = as_rows(qd, "qd")
        P = self._P
        f = -(P[:, dyn.C_VISC] * qd + np.where(qd > 0, P[:, dyn.C_CPOS], 0.0)
              + np.where(qd < 0, P[:, dyn.C_CNEG], 0.0))
        return f[0] if single else f

    # ---- drive chain and encoders ---------------------------------------------------------
    @property
    def volts_per_newton_metre(self) -> np.ndarray:
        """Command voltage per joint torque of an unsaturated drive, 1 / (G Km Ka), signed."""
        return 1.0 / (self.param("G") * self.param("Km") * self.param("Ka"))

    def drive_torque(self, volts) -> np.ndarray:
        """Joint torques from command voltages: DAC quantisation, amplifier saturation, gear.

        Raises
        ------
        InputError
            For a voltage outside the DAC range.
        """
        v, single = as_rows(volts, "volts")
        rng = self.param("dac_range")[0]
        if np.any(np.abs(v) > rng):
            raise InputError(f"volts must lie within the DAC range +-{rng} V, got {v.tolist()}")
        out = np.empty_like(v)
        D = drive_table(self)
        for j in range(N_JOINTS):
            out[:, j] = [dyn._drive_torque(D, j, float(x)) for x in v[:, j]]
        return out[0] if single else out

    @property
    def counts_per_rad(self) -> np.ndarray:
        """Encoder counts per joint radian, signed by the gear (the encoder is on the motor)."""
        return self.param("G") * self.param("encoder_cpr") / (2.0 * math.pi)

    def rad_to_counts(self, q) -> np.ndarray:
        """Quantise joint positions (rad) to int64 encoder counts (floor, as a counter does)."""
        q, single = as_rows(q, "q")
        c = np.floor(q * self.counts_per_rad).astype(np.int64)
        return c[0] if single else c

    def counts_to_rad(self, counts) -> np.ndarray:
        """Joint positions (rad) of encoder counts: the lower edge of each count's interval."""
        c, single = as_rows(counts, "counts")
        q = c / self.counts_per_rad
        return q[0] if single else q


def drive_table(robot: Puma560) -> np.ndarray:
    """Per-joint drive constants ``[lsb, code_min, code_max, Vmax, G Km Ka]``, shape (6, 5)."""
    bits = int(robot.param("dac_bits")[0])
    rng = robot.param("dac_range")[0]
    lsb = rng / 2 ** (bits - 1)
    D = np.empty((N_JOINTS, 5))
    D[:, 0] = lsb
    D[:, 1] = -(2 ** (bits - 1))
    D[:, 2] = 2 ** (bits - 1) - 1
    D[:, 3] = robot.param("Vmax")
    D[:, 4] = robot.param("G") * robot.param("Km") * robot.param("Ka")
    return D


def active_joints_tuple(active_joints, name: str = "active_joints") -> tuple[int, ...]:
    """Validate a set of joint numbers 1..6 (distinct, non-empty); return them sorted.

    ``name`` is the argument the error message names.
    """
    active = tuple(active_joints)
    if not active or len(set(active)) != len(active) or not all(
            isinstance(j, (int, np.integer)) and not isinstance(j, bool) and 1 <= j <= N_JOINTS
            for j in active):
        raise InputError(f"{name} must be distinct joint numbers 1..6, got {active!r}")
    return tuple(sorted(int(j) for j in active))


def _same_rows(*arrays: np.ndarray) -> None:
    rows = {a.shape[0] for a in arrays}
    if len(rows) != 1:
        raise InputError(f"inputs must have the same number of rows, got {sorted(rows)}")
