"""Test trajectories: 'slow' and 'fast' back-and-forth moves of the major axes, and CSV files.

The moves follow the paper's Figs. 1-2 in spirit (its trajectory definitions are not available):
every selected joint travels between ``HOME`` and ``HOME + AMPLITUDE`` on quintic segments
(zero velocity and acceleration at both ends, as the toolbox's ``jtraj``), with a dwell at
each end. The segment time makes the fastest joint peak at 50 % ('slow') or 100 % ('fast') of
its maximum speed ``qd_max`` from the parameter table.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtemu.errors import DataFileError, InputError
from rtemu.plant.params import N_JOINTS
from rtemu.plant.robot import active_joints_tuple

#: Start (and return) pose: upper arm raised 45 deg, forearm in line with it, wrist at 0.
HOME = np.array([0.0, math.pi / 4, -math.pi / 2, 0.0, 0.0, 0.0])
#: Travel of each joint from HOME, rad (joint 2 down, joints 1 and 3 up; all within limits).
AMPLITUDE = np.array([0.8, -0.8, 0.8, 0.8, 0.8, 0.8])
#: Dwell at each end of a move, s.
DWELL_S = 0.25
SPEED_FRACTION = {"slow": 0.5, "fast": 1.0}
_PEAK_VEL = 15.0 / 8.0  # quintic: peak velocity = 15/8 * travel / T


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Joint references sampled on an integer-nanosecond grid.

    Parameters
    ----------
    kind : str
        ``"slow"``, ``"fast"`` or ``"csv:<path>"``.
    t_ns : ndarray of int64, shape (n,)
        Sample instants, ns, strictly increasing.
    q, qd, qdd : ndarray, shape (n, 6)
        Position (rad), velocity (rad/s) and acceleration (rad/s^2) references.
    joints : tuple of int
        Joints (1..6) that move; the others stay at their first value.
    """

    kind: str
    t_ns: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    joints: tuple[int, ...]

    def __len__(self) -> int:
        return len(self.t_ns)

    @property
    def duration_ns(self) -> int:
        """Time of the last sample minus time of the first, ns."""
        return int(self.t_ns[-1] - self.t_ns[0])


def _quintic(tau: np.ndarray):
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


def segment_time(kind: str, joints=(1, 2, 3), qd_max=None) -> float:
    """Duration of one move, s, for ``kind`` ('slow' or 'fast') and the moving ``joints``."""
    if kind not in SPEED_FRACTION:
        raise InputError(f"kind must be one of {sorted(SPEED_FRACTION)}, got {kind!r}")
    if qd_max is None:
        from rtemu.plant.params import default_table
        qd_max = default_table()["qd_max"].array()
    idx = _joint_index(joints)
    vmax = np.asarray(qd_max, dtype=np.float64)[idx] * SPEED_FRACTION[kind]
    return float(np.max(_PEAK_VEL * np.abs(AMPLITUDE[idx]) / vmax))


def trajectory(kind: str, *, joints=(1, 2, 3), duration_s: float | None = None,
               dt_ns: int = 1_000_000, qd_max=None) -> Trajectory:
    """A 'slow' (50 % of max speed) or 'fast' (100 %) back-and-forth trajectory.

    Parameters
    ----------
    kind : {'slow', 'fast'}
    joints : sequence of int
        Joints (1..6) that move; the rest stay at ``HOME``.
    duration_s : float, optional
        Length, s; default two round trips.
    dt_ns : int
        Sampling interval, ns.
    qd_max : array_like, shape (6,), optional
        Maximum joint speeds, rad/s; default the parameter table's assumption.
    """
    T = segment_time(kind, joints, qd_max)
    _check_dt(dt_ns)
    period = 2.0 * (T + DWELL_S)
    if duration_s is None:
        duration_s = 2.0 * period
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
            and duration_s > 0):
        raise InputError(f"duration_s must be a positive number, got {duration_s!r}")
    n = round(duration_s * 1e9) // dt_ns + 1
    t_ns = np.arange(n, dtype=np.int64) * dt_ns
    q, qd, qdd = _moves(t_ns, T, _joint_index(joints), derivatives=True)
    return Trajectory(kind, t_ns, q, qd, qdd, tuple(int(j) + 1 for j in _joint_index(joints)))


def trajectory_rows(kind: str, start: int, stop: int, *, joints=(1, 2, 3),
                    dt_ns: int = 1_000_000, qd_max=None) -> np.ndarray:
    """Positions of samples ``start .. stop-1`` of :func:`trajectory` (shape (stop - start, 6)),
    without the rest: equal bit for bit to ``trajectory(...).q[start:stop]`` (every value is
    computed element-wise from its own sample instant), so a run can stream its reference in
    chunks, its memory flat in the run's length.
    """
    _check_dt(dt_ns)
    if not (0 <= start <= stop):
        raise InputError(f"rows: expected 0 <= start <= stop, got {start}, {stop}")
    T = segment_time(kind, joints, qd_max)
    t_ns = np.arange(start, stop, dtype=np.int64) * dt_ns
    return _moves(t_ns, T, _joint_index(joints), derivatives=False)[0]


def _check_dt(dt_ns) -> None:
    if isinstance(dt_ns, bool) or not isinstance(dt_ns, (int, np.integer)) or dt_ns <= 0:
        raise InputError(f"dt_ns must be a positive integer (ns), got {dt_ns!r}")


def _moves(t_ns: np.ndarray, T: float, idx: np.ndarray, *, derivatives: bool):
    # q (and qd, qdd) at the instants t_ns: element-wise, so any slice of the instants gives
    # the same values as the whole
    period = 2.0 * (T + DWELL_S)
    t = t_ns * 1e-9
    phase = np.mod(t, period)
    # within a period: dwell, out (HOME -> HOME + A), dwell, back
    tau_out = np.clip((phase - DWELL_S) / T, 0.0, 1.0)
    tau_back = np.clip((phase - 2.0 * DWELL_S - T) / T, 0.0, 1.0)
    s1, ds1, dds1 = _quintic(tau_out)
    s2, ds2, dds2 = _quintic(tau_back)
    amp = np.zeros(N_JOINTS)
    amp[idx] = AMPLITUDE[idx]
    q = HOME + (s1 - s2)[:, None] * amp
    if not derivatives:
        return q, None, None
    ds, dds = (ds1 - ds2) / T, (dds1 - dds2) / T**2
    return q, ds[:, None] * amp, dds[:, None] * amp


def trajectory_from_csv(path) -> Trajectory:
    """Load references from a CSV file with a header row.

    Columns: ``t_s`` (seconds, strictly increasing) and ``q1``..``q6`` for the joints that move
    (at least one); optional ``qd<j>`` and ``qdd<j>``, else derived by finite differences
    (``numpy.gradient``). Absent joints stay at ``HOME``.

    Raises
    ------
    DataFileError
        Missing file, missing ``t_s`` or ``q<j>`` column, a non-numeric or non-finite cell,
        fewer than 2 rows, or non-increasing time.
    """
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise DataFileError(f"trajectory file {str(path)!r} cannot be read: {exc}") from exc
    if not rows:
        raise DataFileError(f"trajectory file {str(path)!r} is empty; expected a header row")
    header = [h.strip() for h in rows[0]]
    if "t_s" not in header:
        raise DataFileError(f"trajectory file {str(path)!r} has no 't_s' column; "
                            f"found columns {header}")
    joints = [j for j in range(1, N_JOINTS + 1) if f"q{j}" in header]
    if not joints:
        raise DataFileError(f"trajectory file {str(path)!r} needs at least one of the columns "
                            f"q1..q6; found columns {header}")
    body = rows[1:]
    if len(body) < 2:
        raise DataFileError(f"trajectory file {str(path)!r} needs at least 2 data rows, "
                            f"found {len(body)}")
    try:
        data = np.array([[float(c) for c in r] for r in body], dtype=np.float64)
    except ValueError as exc:
        raise DataFileError(f"trajectory file {str(path)!r}: non-numeric cell ({exc})") from exc
    if data.shape[1] != len(header) or not np.all(np.isfinite(data)):
        raise DataFileError(f"trajectory file {str(path)!r}: every row needs {len(header)} "
                            "finite numbers")
    col = {h: data[:, i] for i, h in enumerate(header)}
    t_ns = np.round(col["t_s"] * 1e9).astype(np.int64)
    if np.any(np.diff(t_ns) <= 0):
        raise DataFileError(f"trajectory file {str(path)!r}: 't_s' must be strictly increasing")
    t = t_ns * 1e-9
    n = len(t_ns)
    q, qd, qdd = np.tile(HOME, (n, 1)), np.zeros((n, N_JOINTS)), np.zeros((n, N_JOINTS))
    for j in joints:
        q[:, j - 1] = col[f"q{j}"]
        qd[:, j - 1] = col[f"qd{j}"] if f"qd{j}" in col else np.gradient(q[:, j - 1], t)
        qdd[:, j - 1] = col[f"qdd{j}"] if f"qdd{j}" in col else np.gradient(qd[:, j - 1], t)
    return Trajectory(f"csv:{path}", t_ns, q, qd, qdd, tuple(joints))


def _joint_index(joints) -> np.ndarray:
    return np.array(active_joints_tuple(joints, "joints")) - 1
