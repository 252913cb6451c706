"""Building the emulated computer of a scenario: timing model, plant, processors and nodes.

Everything here is set-up (done once, before the first event); the run loop is in
:mod:`rtemu.engine.run`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from rtemu.engine.frames import Codec, encoder_message
from rtemu.errors import ScenarioError
from rtemu.scenario import Scenario, load_model


def make_timing(s: Scenario):
    """The bus timing model the scenario names."""
    from rtemu.bus.timing import BackplaneTiming, CanFdTiming, CanTiming, IdealTiming

    b = s.bus
    if b.timing == "backplane":
        return BackplaneTiming.from_firmware_model(b.backplane)
    if b.timing == "can":
        return CanTiming(b.bitrate, stuffing=b.stuffing)
    if b.timing == "canfd":
        return CanFdTiming(b.bitrate, b.data_bitrate, stuffing=b.stuffing)
    return IdealTiming()


def worst_timing(s: Scenario):
    """The timing model with worst-case stuffing (what the static budget assumes)."""
    from rtemu.bus.timing import CanFdTiming, CanTiming

    b = s.bus
    if b.timing == "can":
        return CanTiming(b.bitrate, stuffing="worst")
    if b.timing == "canfd":
        return CanFdTiming(b.bitrate, b.data_bitrate, stuffing="worst")
    return make_timing(s)


def make_robot(s: Scenario):
    """The PUMA 560 with the scenario's payload and parameter overrides."""
    from rtemu.plant import Puma560

    try:
        return Puma560(payload_kg=s.plant.payload_kg, **dict(s.plant.overrides))
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{s.path}: plant.overrides: expected valid PUMA 560 parameter "
                            f"overrides, found {dict(s.plant.overrides)!r} ({exc})") from None


def qd_max(s: Scenario) -> np.ndarray:
    """The joint speed limits (rad/s) the trajectory's segment times derive from: the
    parameter table's ``qd_max`` with the scenario's ``plant.overrides`` applied."""
    from rtemu.plant.params import apply_overrides, default_table

    try:
        table = apply_overrides(default_table(), dict(s.plant.overrides))
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{s.path}: plant.overrides: expected valid PUMA 560 parameter "
                            f"overrides, found {dict(s.plant.overrides)!r} ({exc})") from None
    return table["qd_max"].array()


#: Reference rows a :class:`ReferenceStream` computes at a time (6 floats each).
REFERENCE_CHUNK = 4096


class ReferenceStream:
    """The position reference of a run, row k the setpoint of cycle k (rows 0 .. n_cycles + 1;
    later rows hold the last), computed in chunks of :data:`REFERENCE_CHUNK` rows as the run
    asks for them: memory flat in the run's length, values bit for bit those of
    :func:`reference` (each row is computed element-wise from its own instant).

    Parameters
    ----------
    s : Scenario
        The scenario (trajectory kind or file, active joints, period, overrides).
    chunk : int
        Rows per chunk.

    Attributes
    ----------
    n : int
        Rows of the whole reference (``n_cycles + 2``).
    """

    def __init__(self, s: Scenario, chunk: int = REFERENCE_CHUNK) -> None:
        self.n = s.n_cycles + 2
        self.chunk = max(1, int(chunk))
        self._period = s.period_ns
        self._kind = s.plant.trajectory
        self._joints = s.plant.active_joints
        self._file = None
        self._qd_max = None
        if self._kind == "file":
            from rtemu.plant.trajectory import trajectory_from_csv

            traj = trajectory_from_csv(s.plant.trajectory_file)
            self._file = (traj.t_ns.astype(np.float64), traj.q)
        else:
            self._qd_max = qd_max(s)

    def rows(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start .. stop-1`` (clipped to the reference's ``n`` rows), shape (m, 6)."""
        stop = min(stop, self.n)
        start = min(start, stop)
        if self._file is not None:
            t_file, q_file = self._file
            t = np.arange(start, stop, dtype=np.float64) * self._period
            q = np.empty((stop - start, 6))
            for j in range(6):
                q[:, j] = np.interp(t, t_file, q_file[:, j])
            return q
        from rtemu.plant.trajectory import trajectory_rows

        return trajectory_rows(self._kind, start, stop, joints=self._joints,
                               dt_ns=self._period, qd_max=self._qd_max)

    def cursor(self) -> ReferenceCursor:
        """A reader of this reference with its own chunk (several readers may be at different
        cycles: the host's job may run behind the sampling instant)."""
        return ReferenceCursor(self)


class ReferenceCursor:
    """One reader of a :class:`ReferenceStream`: :meth:`at` gives the chunk holding row k and
    k's index in it, computing the chunk that starts at k when k is outside the one held."""

    __slots__ = ("_last", "_stream", "base", "chunk", "size")

    def __init__(self, stream: ReferenceStream) -> None:
        self._stream = stream
        self._last = stream.n - 1
        self.base = 0  #: the row chunk[0] is
        self.size = 0  #: rows in chunk
        self.chunk = np.empty((0, 6))

    def at(self, k: int) -> tuple[np.ndarray, int]:
        """``(chunk, i)`` with ``chunk[i]`` the reference row of cycle ``k`` (held at the end)."""
        if k > self._last:
            k = self._last
        if not 0 <= k - self.base < self.size:
            self.chunk = self._stream.rows(k, k + self._stream.chunk)
            self.base, self.size = k, len(self.chunk)
        return self.chunk, k - self.base


def reference(s: Scenario) -> np.ndarray:
    """Position reference per cycle, shape (n_cycles + 2, 6): row k is the setpoint of cycle k.

    The whole table at once (for tests and tools); a run streams it (:class:`ReferenceStream`).
    """
    stream = ReferenceStream(s)
    return np.ascontiguousarray(stream.rows(0, stream.n))


def start_pose(s: Scenario) -> np.ndarray:
    """The reference's first row: the pose the plant starts in."""
    return ReferenceStream(s).rows(0, 1)[0].copy()


def make_work(s: Scenario, joints: tuple[int, ...], robot, q0: np.ndarray):
    """The compiled state of one controller node's joints."""
    from rtemu.engine.work import JointWork
    from rtemu.ident import make_structure
    from rtemu.plant.robot import drive_table

    specs = [s.ident_for(j) for j in joints]
    structures = [make_structure(p.structure, na=p.na, nb=p.nb, nc=p.nc, nk=p.nk, m=p.m)
                  for p in specs]
    idx = [j - 1 for j in joints]
    cpr = robot.counts_per_rad
    D = drive_table(robot)
    dac_range = float(robot.param("dac_range")[0])
    drive = (D[0, 0], D[0, 1], D[0, 2], dac_range)
    kp_all, kd_all = gains(s, robot, q0)
    models = physical_models(s, robot, q0)
    theta0 = []
    for j, p, st in zip(joints, specs, structures, strict=True):
        t0 = np.zeros(st.n_params)
        if p.theta0 == "physical":
            t0[:4] = models[j - 1]
        theta0.append(t0)
    stpp = None
    if s.control.law == "stpp":
        stpp = [make_stpp(s, j, p, robot, models[j - 1], dac_range)
                for j, p in zip(joints, specs, strict=True)]
    return JointWork(
        structures, [p.forgetting for p in specs], [p.p0 for p in specs],
        1.0 / cpr[idx], period_ns=s.period_ns, drive=drive, law=s.control.law,
        kp=kp_all[idx], kd=kd_all[idx], stpp=stpp, theta0=theta0,
    ), structures


def physical_models(s: Scenario, robot, q0: np.ndarray) -> np.ndarray:
    """[a1, a2, b1, b2] of joints 1..6 (rows 0..5) from the robot at the start pose: the
    diagonal inertia, the joint-referred viscous friction B G^2 and the drive's volts per N m
    (:func:`rtemu.control.stpp.joint_model`; what a control engineer knows before identifying).
    """
    from rtemu.control.stpp import joint_model

    inertia = np.diag(robot.inertia(q0))
    vpn = robot.volts_per_newton_metre
    visc = robot.param("B") * robot.param("G") ** 2
    return np.array([joint_model(inertia[j], visc[j], vpn[j], s.period_ns / 1e9)
                     for j in range(6)])


def make_stpp(s: Scenario, joint: int, p, robot, model: np.ndarray, u_max: float):
    """The self-tuning pole-placement law of ``joint`` with the scenario's options; the drive
    sign and the guard's window on |B(1)| come from the robot (``model``, its physical model)."""
    from rtemu.control.stpp import SelfTuningPolePlacement

    c = s.control
    b_nom = abs(float(model[2] + model[3]))
    vpn = float(robot.volts_per_newton_metre[joint - 1])
    return SelfTuningPolePlacement(
        p.na, p.nb, p.nk, period_s=s.period_ns / 1e9, wn=c.stpp_bandwidth_rad_s,
        zeta=c.stpp_damping, observer_pole=c.stpp_observer_pole,
        ramp_tracking=c.stpp_ramp_tracking, clamp_output=c.stpp_clamp_output,
        check_r_stable=c.stpp_check_r_stable, warmup=c.stpp_warmup, u_max=u_max,
        b_sign=int(np.sign(vpn)), b_sum_min=b_nom / c.stpp_b_window,
        b_sum_max=b_nom * c.stpp_b_window)


def gains(s: Scenario, robot, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PD gains of joints 1..6: the scenario's, or placed at 3 Hz, damping 0.8 at the start pose
    (:func:`rtemu.control.pd.pd_gains`; the gains carry the drive's sign)."""
    from rtemu.control.pd import pd_gains

    inertia = np.diag(robot.inertia(q0)).copy()
    kp, kd = pd_gains(inertia, robot.volts_per_newton_metre)
    if s.control.kp:
        kp = np.array(s.control.kp) * np.sign(robot.volts_per_newton_metre)
    if s.control.kd:
        kd = np.array(s.control.kd) * np.sign(robot.volts_per_newton_metre)
    return kp, kd


def filters(ids: list[int]) -> list[dict]:
    """python-can acceptance filters for exactly these 11-bit identifiers."""
    return [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in sorted(set(ids))]


def receive_ids(codec: Codec, s: Scenario, joints: tuple[int, ...], *, host: bool) -> list[int]:
    """Identifiers a controller node listens to."""
    ids = [codec.frame_id(codec.encoder_message(j)) for j in joints]
    if host:
        ids += [codec.frame_id(f"STATUS_DSP{i + 1}") for i in range(len(s.boards))]
    else:
        # SYNC is not needed: a board knows the cycle from the encoder frame's counter
        ids += [codec.frame_id(f"SP_J{j}") for j in joints]
    return ids


class FrameCharges(NamedTuple):
    """Frame handling a node's processor is charged on top of a job's ops (ns), from the frame
    lengths: the emulation charges these and the static budget bounds with them."""

    job: int  #: one joint job: its encoder and setpoint frames in, its voltage frame out
    status: int  #: one status or heartbeat frame (the 8-byte status frame's time for both)
    sync: int  #: the host's SYNC frame
    setpoints: int  #: one set of setpoint frames, for the joints of the other nodes


def frame_charges(model, size: Callable[[str], int], joints: tuple[int, ...],
                  remote: tuple[int, ...],
                  encoder: Callable[[int], str] = encoder_message) -> FrameCharges:
    """:class:`FrameCharges` of a node with ``joints`` on ``model``; ``size(name)`` is a
    message's payload length, ``remote`` the joints whose setpoints the node sends and
    ``encoder(joint)`` the name of the frame carrying a joint's encoder
    (:meth:`Codec.encoder_message`)."""
    fr = model.frame_ns
    enc = max((size(encoder(j)) for j in joints), default=0)  # 0: no joint jobs
    # the setpoint and voltage frames of a joint the scenario has (every joint's are the same
    # length in the shipped database; SP_J1 is absent from a scenario without joint 1)
    ref = min((*joints, *remote), default=1)
    sp = fr(size(f"SP_J{ref}"))
    return FrameCharges(fr(enc) + sp + fr(size(f"VOLT_J{ref}")), fr(8), fr(size("SYNC")),
                        len(remote) * sp)


def processor_model(node):
    """The cost model of a node's processor at its clock."""
    return load_model(node.processor, node.clock_mhz, where=f"node {node.name}")
