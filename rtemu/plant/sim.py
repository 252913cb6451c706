"""`PlantSim`: the voltage-driven PUMA 560 in emulated time (the engine's plant node owns one).

Inputs are queued with their instants and integrated in one compiled call per ``advance``;
sub-steps split exactly at every input instant. See ``_integrate`` for the friction scheme.
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rtemu.errors import InputError
from rtemu.plant._dynamics import (
    C_A,
    C_CA,
    C_D,
    C_IXX,
    C_IXY,
    C_IXZ,
    C_IYY,
    C_IYZ,
    C_IZZ,
    C_M,
    C_RX,
    C_RZ,
    C_SA,
    N_COLS,
    NJ,
    composite_body,
)
from rtemu.plant._integrate import LOCKED, MODE_NAMES, SLIP, _advance
from rtemu.plant.params import N_JOINTS
from rtemu.plant.robot import Puma560, active_joints_tuple, as_rows, drive_table

#: Default integration sub-step: 200 us, 5 per 1 ms cycle. Classical RK4 at this step conserves
#: the energy of the frictionless, unforced falling arm to ~2e-14 of its kinetic energy over 2 s
#: (1 ms would still give ~2e-12); the finer step is for the friction and limit events, which
#: are resolved to one sub-step: a stop overshoots by about a h^2 / 2 ~ 1e-7 rad, far below one
#: encoder count (5.8e-5 rad on joint 2). Cost: 5 forward-dynamics evaluations (1-2 us each
#: for 6 links, less for a merged chain) per sub-step.
DEFAULT_SUBSTEP_NS = 200_000
_EV_CAP = 64


def merge_distal(P: np.ndarray, q0, n: int) -> np.ndarray:
    """Merge links n+1..6, rigidly fixed at ``q0``, into link n: a table for an n-link chain.

    When joints n+1..6 are locked for good (q = q0, qd = qdd = 0), links n..6 move as one rigid
    body, and the n-link Newton-Euler over the returned table gives the same torques, mass
    matrix, gravity load and accelerations of joints 1..n as the 6-link one over ``P`` (up to
    rounding), at about n/6 of the cost. Rows 0..n-2 are ``P``'s; row n-1 keeps link n's
    kinematics, drive, friction and limit columns and takes the combined body, in frame n
    (the link coordinates of ``_dynamics._rne_core``). With standard DH,
    ``A_j = Rz(q_j) Tz(d_j) Tx(a_j) Rx(alpha_j)``, for the links i = n..6:

    - ``T_i = A_{n+1}(q0) ... A_i(q0)`` is frame i in frame n (``T_n`` the identity), with
      rotation ``R_i`` and origin ``o_i``;
    - ``c_i = R_i r_i + o_i`` is link i's COM in frame n (``r_i`` = columns ``C_RX..C_RZ``);
    - ``m = sum m_i`` and ``c = sum m_i c_i / m`` (``c = 0`` when ``m = 0``);
    - ``I = sum R_i I_i R_i^T + m_i (|d_i|^2 E - d_i d_i^T)``, ``d_i = c_i - c``, about ``c``
      (parallel axes), where ``I_i`` is link i's full inertia tensor about its own COM in frame
      i (``C_IXX..C_IZZ`` and the products ``C_IXY, C_IYZ, C_IXZ``; a payload already sits in
      row 6, see :func:`~rtemu.plant._dynamics.pack`).

    Parameters
    ----------
    P : ndarray, shape (6, N_COLS)
        A table from :func:`~rtemu.plant._dynamics.pack`.
    q0 : array_like, shape (6,)
        Joint positions, rad; only those of joints n+1..6 are used.
    n : int
        Number of links kept, 1..6 (6 returns a copy of ``P``).

    Returns
    -------
    ndarray, shape (n, N_COLS)
        Read-only, like :attr:`Puma560.packed`, so that the kernels see one array type.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= NJ:
        raise InputError(f"n must be a link count 1..{NJ}, got {n!r}")
    q = np.asarray(q0, dtype=np.float64)
    if P.shape != (NJ, N_COLS) or q.shape != (NJ,):
        raise InputError(f"P must have shape {(NJ, N_COLS)} and q0 shape ({NJ},), got "
                         f"{P.shape} and {q.shape}")
    out = np.array(P[:n], dtype=np.float64)
    if n == NJ:  # nothing to merge: the very same numbers
        out.setflags(write=False)
        return out
    rot, org = np.eye(3), np.zeros(3)  # T_i, starting at T_n = identity
    masses, coms, tensors = [], [], []
    for i in range(n - 1, NJ):
        if i >= n:  # T_i = T_{i-1} A_i(q0_i)
            c, s = math.cos(q[i]), math.sin(q[i])
            sa, ca = P[i, C_SA], P[i, C_CA]
            a_rot = np.array([[c, -s * ca, s * sa], [s, c * ca, -c * sa], [0.0, sa, ca]])
            org = org + rot @ np.array([P[i, C_A] * c, P[i, C_A] * s, P[i, C_D]])
            rot = rot @ a_rot
        inertia = np.array([[P[i, C_IXX], P[i, C_IXY], P[i, C_IXZ]],
                            [P[i, C_IXY], P[i, C_IYY], P[i, C_IYZ]],
                            [P[i, C_IXZ], P[i, C_IYZ], P[i, C_IZZ]]])
        masses.append(P[i, C_M])
        coms.append(rot @ P[i, C_RX:C_RZ + 1] + org)
        tensors.append(rot @ inertia @ rot.T)
    m, com, total = composite_body(masses, coms, tensors)
    r = n - 1
    out[r, C_M] = m
    out[r, C_RX:C_RZ + 1] = com
    out[r, C_IXX], out[r, C_IYY], out[r, C_IZZ] = total[0, 0], total[1, 1], total[2, 2]
    # the tensor is symmetric up to rounding; take the mean of each pair
    out[r, C_IXY] = 0.5 * (total[0, 1] + total[1, 0])
    out[r, C_IYZ] = 0.5 * (total[1, 2] + total[2, 1])
    out[r, C_IXZ] = 0.5 * (total[0, 2] + total[2, 0])
    out.setflags(write=False)
    return out


class PlantState(NamedTuple):
    """Exact joint state: positions ``q`` (rad) and velocities ``qd`` (rad/s), shape (6,)."""

    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True, slots=True)
class LimitEvent:
    """A joint hit a hard limit and was stopped there.

    Parameters
    ----------
    joint : int
        Joint number, 1..6.
    time_ns : int
        End of the sub-step in which the limit was crossed.
    position : float
        The limit position the joint was put on, rad.
    limit : str
        ``"lower"`` or ``"upper"``.
    """

    joint: int
    time_ns: int
    position: float
    limit: str


class PlantSim:
    """Fixed-sub-step simulation of the voltage-driven arm with stick-slip friction and limits.

    Parameters
    ----------
    robot : Puma560
        Parameters and drive chain.
    q0 : array_like, shape (6,)
        Initial positions, rad (inside the joint limits).
    qd0 : array_like, shape (6,), optional
        Initial velocities of the active joints, rad/s (default 0).
    substep_ns : int
        Integration sub-step, ns (> 0). Choose a divisor of the sampling period.
    active_joints : sequence of int
        Joints (1..6) that move; the others are locked at ``q0`` (brakes on) and their
        voltages are ignored, e.g. ``(1, 2, 3)`` for the major-axes setup.
    t0_ns : int
        Emulated time of ``q0``.

    Notes
    -----
    Joints after the last active one are locked for the whole run, so their links are merged
    into the last active link once, here (:func:`merge_distal`), and the dynamics run over
    ``max(active_joints)`` links instead of 6: the same motion up to rounding (~1e-15 rad over
    2 s), for about 0.7 of the per-cycle cost with ``(1, 2, 3)`` (``bench/bench_plant.py
    --merged``). ``_full_model=True`` (for tests and benchmarks) keeps all 6 links.
    """

    def __init__(self, robot: Puma560, q0, *, qd0=None, substep_ns: int = DEFAULT_SUBSTEP_NS,
                 active_joints=(1, 2, 3, 4, 5, 6), t0_ns: int = 0,
                 _full_model: bool = False) -> None:
        if not isinstance(robot, Puma560):
            raise InputError(f"robot must be a Puma560, got {type(robot).__name__}")
        if isinstance(substep_ns, bool) or not isinstance(substep_ns, (int, np.integer)) \
                or substep_ns <= 0:
            raise InputError(f"substep_ns must be a positive integer (ns), got {substep_ns!r}")
        if isinstance(t0_ns, bool) or not isinstance(t0_ns, (int, np.integer)) or t0_ns < 0:
            raise InputError(f"t0_ns must be an integer >= 0, got {t0_ns!r}")
        active = active_joints_tuple(active_joints)
        q, single = as_rows(q0, "q0")
        if not single:
            raise InputError(f"q0 must have shape (6,), got {np.shape(q0)}")
        lo, hi = robot.param("qlim_lower"), robot.param("qlim_upper")
        if np.any(q[0] < lo) or np.any(q[0] > hi):
            raise InputError(f"q0 must lie within the joint limits [{lo.tolist()}, "
                             f"{hi.tolist()}], got {q[0].tolist()}")
        qd = np.zeros(N_JOINTS)
        if qd0 is not None:
            rows, single = as_rows(qd0, "qd0")
            if not single:  # a batch (n, 6) would pass as_rows; its first row is no qd0
                raise InputError(f"qd0 must have shape (6,), got {np.shape(qd0)}")
            qd = rows[0].copy()
        self.robot = robot
        self.substep_ns = int(substep_ns)
        self.active_joints = active
        #: links the dynamics run over: joints after the last active one are locked for good
        self._n_links = NJ if _full_model else max(active)
        self._P = robot.packed if self._n_links == NJ else merge_distal(robot.packed, q[0],
                                                                         self._n_links)
        self._dac_range = float(robot.param("dac_range")[0])
        # the drive table plus counts per rad (column 5), for the counts the kernel refreshes
        self._D = np.ascontiguousarray(np.column_stack([drive_table(robot),
                                                        robot.counts_per_rad]))
        # rows q, qd, dirn, tau and rows mode, encoder counts: few arrays, so the compiled
        # call takes few arguments
        self._X = np.zeros((4, N_JOINTS))
        self._X[0], self._X[1] = q[0], qd
        self._q, self._qd, self._tau = self._X[0], self._X[1], self._X[3]
        self._J = np.zeros((2, N_JOINTS), dtype=np.int64)
        self._mode, self._counts = self._J[0], self._J[1]
        self._mode[:] = LOCKED
        for j in self.active_joints:
            self._mode[j - 1] = SLIP
        self._qd[self._mode == LOCKED] = 0.0
        self._counts[:] = robot.rad_to_counts(self._q)
        self._volts = [0.0] * N_JOINTS
        self._t = int(t0_ns)
        # input queue: (instant, joint index) pairs interleaved, and volts, in array.array
        # buffers: appending costs what a list append does, and the compiled call reads them
        # as they are (building numpy arrays from lists cost ~2 us per advance)
        self._pend_i = array.array("q")
        self._pend_v = array.array("d")
        self._last_t = self._t
        self._ev_i = np.zeros((3, _EV_CAP), dtype=np.int64)
        self._ev_q = np.zeros(_EV_CAP)
        #: Joint-limit hits, in time order.
        self.events: list[LimitEvent] = []
        #: Active joints whose brake is on (:meth:`brake`).
        self.braked: set[int] = set()

    # ---- inputs ---------------------------------------------------------------------------
    @property
    def time_ns(self) -> int:
        """Emulated time of :meth:`state`, ns."""
        return self._t

    def set_voltage(self, joint: int, volts: float, t_ns: int) -> None:
        """Command ``volts`` on ``joint`` (1..6) from instant ``t_ns`` on (zero-order hold).

        ``t_ns`` must not precede the plant time nor an input queued before; the step is split
        there when the plant is next advanced. Voltages of locked joints are ignored.
        """
        # several times per emulated cycle: plain ints, in range and in order pass one test
        if not (type(joint) is int and 1 <= joint <= N_JOINTS and type(t_ns) is int
                and t_ns >= self._last_t
                and -self._dac_range <= (v := float(volts)) <= self._dac_range):
            joint, v, t_ns = self._checked_input(joint, volts, t_ns)
        self._last_t = t_ns
        pend_i = self._pend_i
        pend_i.append(t_ns)
        pend_i.append(joint - 1)
        self._pend_v.append(v)
        self._volts[joint - 1] = v

    def _checked_input(self, joint, volts, t_ns) -> tuple[int, float, int]:
        # set_voltage's arguments validated one by one (the error names the first bad one);
        # numpy integers become ints
        if type(joint) is not int and not (isinstance(joint, np.integer)
                                           and not isinstance(joint, bool)):
            raise InputError(f"joint must be a joint number 1..6, got {joint!r}")
        if not 1 <= joint <= N_JOINTS:
            raise InputError(f"joint must be a joint number 1..6, got {joint!r}")
        v = float(volts)
        if not -self._dac_range <= v <= self._dac_range:  # also rejects NaN
            raise InputError(f"volts for joint {joint} must be finite and within the DAC range "
                             f"+-{self._dac_range} V, got {volts!r}")
        if type(t_ns) is not int and not (isinstance(t_ns, np.integer)
                                          and not isinstance(t_ns, bool)):
            raise InputError(f"t_ns must be an integer (ns), got {t_ns!r}")
        if t_ns < self._last_t:
            raise InputError(f"t_ns must be >= {self._last_t} (plant time or the last queued "
                             f"input), got {t_ns!r}")
        return int(joint), v, int(t_ns)

    def advance(self, t_ns: int) -> None:
        """Integrate up to ``t_ns`` (one compiled call), applying the queued inputs on the way."""
        if isinstance(t_ns, bool) or not isinstance(t_ns, (int, np.integer)) or t_ns < self._t:
            raise InputError(f"t_ns must be an integer >= the plant time {self._t}, got {t_ns!r}")
        t_end = int(t_ns)
        # A locked joint's torque reaches only its brake (held joints never feed back), so
        # the kernel may apply every queued input blindly.
        pend_i, pend_v = self._pend_i, self._pend_v
        n_due = len(pend_v)
        while n_due and pend_i[2 * n_due - 2] > t_end:
            n_due -= 1
        if n_due == len(pend_v):  # the usual case: no copy
            in_i, in_v = pend_i, pend_v
        else:
            in_i, in_v = pend_i[:2 * n_due], pend_v[:n_due]
        pos = 0
        while True:
            t, pos, n_ev = _advance(self._P, self._D, self._X, self._J, self._t, t_end,
                                    self.substep_ns, in_i, in_v, pos, self._ev_i, self._ev_q)
            self._t = int(t)
            for k in range(n_ev):
                self.events.append(LimitEvent(int(self._ev_i[0, k]) + 1, int(self._ev_i[1, k]),
                                              float(self._ev_q[k]),
                                              "lower" if self._ev_i[2, k] == 0 else "upper"))
            if self._t >= t_end:
                break
        del pend_i[:2 * n_due], pend_v[:n_due]
        self._last_t = max(self._last_t, self._t)

    # ---- brakes (the plant's watchdog) -----------------------------------------------------
    def brake(self, joint: int) -> None:
        """Amplifier off and brake on for active ``joint`` (1..6) from :attr:`time_ns` on: the
        joint stops where it is and stays there (its voltages are ignored) until
        :meth:`release`. Advance the plant to the instant of the trip first."""
        i = self._active_index(joint)
        if self._pend_v and self._last_t > self._t:
            raise InputError(f"brake: inputs are queued after the plant time {self._t}; "
                             f"advance the plant to the instant of the trip first")
        self._mode[i] = LOCKED
        self._qd[i] = 0.0
        self._volts[i] = 0.0
        self.braked.add(joint)

    def release(self, joint: int) -> None:
        """Brake off for ``joint``: it moves again under the voltages that follow (0 V until
        the next one)."""
        i = self._active_index(joint)
        if joint in self.braked:
            self.braked.discard(joint)
            self._mode[i] = SLIP

    def _active_index(self, joint) -> int:
        if joint not in self.active_joints:
            raise InputError(f"joint must be an active joint {list(self.active_joints)}, "
                             f"got {joint!r}")
        return int(joint) - 1

    # ---- outputs --------------------------------------------------------------------------
    def encoders(self) -> np.ndarray:
        """Quantised motor-encoder positions at :attr:`time_ns`, int64 counts (floor of
        ``q * counts_per_rad``, refreshed by each :meth:`advance`)."""
        return self._counts.copy()

    def encoder_counts(self) -> list[int]:
        """:meth:`encoders` as a list of Python ints (cheaper for a caller that packs them into
        frames one by one)."""
        return self._counts.tolist()

    def state(self) -> PlantState:
        """Exact positions and velocities at :attr:`time_ns` (copies)."""
        return PlantState(self._q.copy(), self._qd.copy())

    @property
    def joint_torque(self) -> np.ndarray:
        """Drive torques currently applied at the joints, N m (after DAC, saturation, gear)."""
        return self._tau.copy()

    @property
    def voltages(self) -> np.ndarray:
        """Last commanded voltage per joint (queued commands included), V."""
        return np.array(self._volts)

    def joint_modes(self) -> tuple[str, ...]:
        """Friction/limit state per joint: slip, stuck, at_lower, at_upper or locked."""
        return tuple(MODE_NAMES[m] for m in self._mode)
