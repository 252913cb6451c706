"""The nodes of the emulated computer: the host and the DSP boards; the plant node lives in
:mod:`rtemu.engine.plant_node` and is re-exported here.

Each node holds its own python-can bus object and talks to the others only through it (the
plant node could as well run in another process on vcan0). The engine only wakes nodes up:
at their timer instants (sampling, the host's fixed-rate release) and after frames reached
their bus. Per cycle (design, "One sampling cycle"): the plant latches and sends the encoder
frames; the host sends SYNC and its job computes the setpoints of the next cycle (the frame
database's convention: setpoints for k + 1 travel during cycle k); a controller releases one job
per joint once the joint's encoder frame and setpoint of the cycle are in; on finish it sends
the joint's voltage frame; the plant applies it from its arrival, as the overrun policy says.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from rtemu.engine.frames import (
    HEARTBEAT_EVERY,
    STATUS_EVERY,
    Codec,
    nearest_cycle,
)
from rtemu.engine.job import Job
from rtemu.engine.plant_node import PlantNode
from rtemu.engine.processor import Processor

__all__ = ["ControllerNode", "HostNode", "PlantNode"]

# kinds of the frames a controller takes on its fast path
_ENC, _SP = 0, 1


class ControllerNode:
    """A node that identifies and controls joints: a DSP board, or the host's own joints.

    Parameters
    ----------
    name : str
        Node name.
    bus : can.BusABC
        The node's bus.
    processor : Processor
        Its processor (jobs run there, in submission order).
    codec : Codec
        Frame layout.
    joints : tuple of int
        Joints this node identifies and controls (rows of ``work``, in this order).
    work : rtemu.engine.work.JointWork
        The compiled state arrays and kernel of those joints.
    period_ns, deadline_ns : int
        Sampling period and voltage deadline.
    policy : str
        Overrun policy (``skip-next`` makes the node skip the next release of a late joint).
    job_extra_ns : int
        Frame handling of one joint job (its encoder and setpoint frames in, its voltage out).
    status_extra_ns : int
        Frame handling of a status or heartbeat frame, charged to the job that sends it.
    monitor : DeadlineMonitor
        Told about releases and skipped releases.
    board : int
        1-based board number for the status and heartbeat frames (0: the host).
    """

    def __init__(self, name: str, bus, processor: Processor, codec: Codec, *,
                 joints: tuple[int, ...], work, period_ns: int, deadline_ns: int, policy: str,
                 job_extra_ns: int, status_extra_ns: int, monitor, board: int) -> None:
        self.name = name
        self.bus = bus
        self._recv_now = partial(bus.recv, 0)  # as in PlantNode
        self.processor = processor
        self.codec = codec
        self.joints = joints
        self.row = {j: i for i, j in enumerate(joints)}
        self.work = work
        self.period_ns = period_ns
        self.deadline_ns = deadline_ns
        self.skip_next = policy == "skip-next"
        self.job_extra_ns = job_extra_ns
        self.monitor = monitor
        self.board = board
        n = len(joints)
        self.enc_cycle = [-1] * n
        self.enc_counts = [0] * n
        self.sp = [dict() for _ in range(n)]  # row -> {cycle: (q_ref, ff)}
        self.released = [-1] * n
        self.skip = [False] * n
        self.overrun = [False] * n
        self.misses = 0
        self.cycle = 0
        self._batch: set[int] = set()  # rows already computed by the running batch
        self._enc_sigs = [(i, f"enc_{j}") for i, j in enumerate(joints)]
        # the frames this node takes every cycle, per identifier: (kind, tuple decoder, counter
        # modulus, half of it, rows). Encoder frames decode (cycle, counts of this node's joints
        # in them). No SYNC: the nodes' filters leave it out (system.receive_ids), the cycle
        # comes with the encoder frame.
        self._rx: dict[int, tuple] = {}
        groups: dict[str, list[int]] = {}
        for i, j in enumerate(joints):
            groups.setdefault(codec.encoder_message(j), []).append(i)
        for name, rows in groups.items():
            sigs = ["cycle", *[f"enc_{joints[i]}" for i in rows]]
            # rows as (row, index of its count in the decoded tuple)
            self._rx[codec.frame_id(name)] = (_ENC, codec.decoder(name, sigs),
                                              codec.modulus[name], codec.modulus[name] // 2,
                                              tuple((i, n) for n, i in enumerate(rows, 1)))
        for i, j in enumerate(joints):
            name = f"SP_J{j}"
            self._rx[codec.frame_id(name)] = (_SP, codec.decoder(name, ["cycle", "q_ref", "ff"]),
                                              codec.modulus[name], codec.modulus[name] // 2, i)
        self._tasks = [f"j{j}" for j in joints]
        self._volt_enc = [codec.voltage_encoder(j) for j in joints]  # per row
        # a board's last joint job also carries its status and heartbeat frames (-1: none):
        # their handling time by cycle % HEARTBEAT_EVERY (a multiple of STATUS_EVERY, so every
        # heartbeat cycle is a status cycle)
        self._status_row = n - 1 if board else -1
        self._status_extra = [status_extra_ns * ((c % STATUS_EVERY == 0)
                                                 + (c % HEARTBEAT_EVERY == 0))
                              for c in range(HEARTBEAT_EVERY)]
        self.guard_log: list[tuple[int, int, bool]] = []  # (cycle, joint, adaptive now)

    # --- inputs -------------------------------------------------------------------------

    def poll(self) -> None:
        """Take in the frames that arrived; release the joint jobs whose inputs are complete."""
        rx = self._rx
        for msg in iter(self._recv_now, None):
            entry = None if msg.is_extended_id else rx.get(msg.arbitration_id)
            values = entry[1](msg.data) if entry is not None else None
            if values is None:  # another frame (status, a joint not ours) or a short payload
                self.take(msg)
                continue
            kind, _, modulus, half, rows = entry
            # nearest_cycle inlined (every frame)
            ref = self.cycle
            cycle = ref + ((values[0] - ref + half) % modulus) - half
            if kind == _ENC:
                if cycle > ref:
                    self.cycle = cycle
                for i, n in rows:
                    self.enc_cycle[i] = cycle
                    self.enc_counts[i] = values[n]
                    self._try_release(i, cycle)
            else:  # _SP
                # _set_sp inlined; (q_ref, ff) as decoded: they go into the kernel's float64
                # arrays as they are
                self.sp[rows][cycle] = values[1:]
                if cycle == self.enc_cycle[rows]:
                    self._try_release(rows, cycle)

    def take(self, msg) -> None:
        """Handle one received frame (the general path: decoded through the codec)."""
        codec = self.codec
        name, kind, values = codec.decode(msg)
        if kind == "encoder":
            cycle = nearest_cycle(int(values["cycle"]), self.cycle, codec.modulus[name])
            if cycle > self.cycle:
                self.cycle = cycle
            for i, sig in self._enc_sigs:
                count = values.get(sig)
                if count is not None:
                    self.enc_cycle[i] = cycle
                    self.enc_counts[i] = int(count)
                    self._try_release(i, cycle)
        elif kind == "setpoint":
            i = self.row.get(codec.sp_joint[name])
            if i is not None:
                cycle = nearest_cycle(int(values["cycle"]), self.cycle, codec.modulus[name])
                self._set_sp(i, cycle, (float(values["q_ref"]), float(values["ff"])))

    def local_setpoint(self, joint: int, cycle: int, q_ref: float, ff: float) -> None:
        """A setpoint computed on this node (the host's own joints): no frame needed."""
        self._set_sp(self.row[joint], cycle, (q_ref, ff))

    def _set_sp(self, i: int, cycle: int, sp: tuple[float, float]) -> None:
        self.sp[i][cycle] = sp
        if cycle == self.enc_cycle[i]:  # else its encoder frame is still to come
            self._try_release(i, cycle)

    def _try_release(self, i: int, cycle: int) -> None:
        # Release row i's job of ``cycle``, the cycle of its latest encoder frame (every
        # caller's), when its setpoint is in and it was not released yet.
        if cycle < 0 or self.released[i] >= cycle:
            return
        pending = self.sp[i]
        sp = pending.pop(cycle, None)
        if sp is None:
            return
        if pending:  # setpoints of cycles that will never run (their encoder frame was lost)
            for old in [c for c in pending if c < cycle]:
                del pending[old]
        self.released[i] = cycle
        joint = self.joints[i]
        now = self.processor.env._now
        if self.skip[i]:
            # skip-next: this joint's previous job finished late; drop this release to catch up
            self.skip[i] = False
            self.monitor.skip(cycle, joint)
            return
        self.monitor.released(cycle, joint, now)
        t_k = cycle * self.period_ns
        extra = self.job_extra_ns
        if i == self._status_row:
            extra += self._status_extra[cycle % HEARTBEAT_EVERY]
        self.processor.submit(Job(  # positional: this runs for every job
            cycle, self._tasks[i], joint, t_k, now, t_k + self.deadline_ns, self._work,
            self._finish, extra, (self.enc_counts[i], sp[0], sp[1]),
        ))

    # --- the jobs -----------------------------------------------------------------------

    def _work(self, job: Job) -> np.ndarray:
        """Start of a joint job: compute it together with the jobs of the same cycle queued
        right behind it on this processor (one compiled call); their results wait for their
        own start and finish instants."""
        i = self.row[job.joint]
        if i in self._batch:
            self._batch.discard(i)
            return self.work.ops[i]
        work = self.work
        queue = self.processor.queue
        if not queue or queue[0].work != self._work:
            # alone (the usual case on a board that keeps up): no batch to look for
            work.counts[i], work.r[i], work.u_ff[i] = job.data
            work.run(i, i + 1)
            return work.ops[i]
        jobs = [job]
        for queued in queue:
            if queued.joint is None or queued.cycle != job.cycle or queued.work != self._work \
                    or self.row[queued.joint] == i:
                break
            jobs.append(queued)
        rows = [self.row[j.joint] for j in jobs]
        for r, j in zip(rows, jobs, strict=True):
            work.counts[r], work.r[r], work.u_ff[r] = j.data
        lo, hi = min(rows), max(rows) + 1
        if hi - lo == len(rows):
            work.run(lo, hi)
        else:  # rows not contiguous: one call per job, in queue order
            for r in rows:
                work.run(r, r + 1)
        self._batch.update(rows[1:])
        return work.ops[i]

    def _finish(self, job: Job) -> None:
        i = self.row[job.joint]
        work = self.work
        if job.missed:  # the processor's deadline check (finish after deadline)
            self.misses += 1
            self.overrun[i] = True
            if self.skip_next:
                self.skip[i] = True
        if work.switched[i]:
            self.guard_log.append((job.cycle, job.joint, bool(work.active[i])))
        send = self.bus.send
        enc, modulus = self._volt_enc[i]
        send(enc(work.u.item(i), job.cycle % modulus))  # item(): a Python float, as float() gives
        if i == self._status_row and job.cycle % STATUS_EVERY == 0:
            n = work.updates
            loss = [float(np.sqrt(work.loss[r] / max(n[r], 1))) for r in range(work.n)]
            guard = [bool(a) for a in work.active]
            send(self.codec.status_msg(
                self.board, job.cycle, overrun=[*self.overrun, False][:2],
                guard=[*guard, False][:2], misses=self.misses, loss=[*loss, 0.0][:2]))
            self.overrun = [False] * len(self.joints)
            if job.cycle % HEARTBEAT_EVERY == 0:  # a status cycle too (see _status_extra)
                send(self.codec.heartbeat_msg(f"DSP{self.board}"))


class HostNode(ControllerNode):
    """The 80386 host: SYNC and the fixed-rate setpoint job; joints of its own when assigned.

    Parameters
    ----------
    ref_q : ndarray, shape (n_cycles + 1, 6)
        The trajectory table the host holds (position reference per cycle and joint).
    host_job : callable
        ``host_job(k, ops) -> q_ref``: the compiled setpoint computation for cycle k.
    host_extra_ns : int
        Frame handling of the host job (SYNC and the setpoint frames).
    setpoints_extra_ns : int
        Frame handling of one more set of setpoint frames (cycle 0 sends two sets).
    all_joints : tuple of int
        Every active joint, in the column order of ``host_job``'s result.
    """

    def __init__(self, name: str, bus, processor: Processor, codec: Codec, *, host_job,
                 host_extra_ns: int, setpoints_extra_ns: int, all_joints, **kw) -> None:
        super().__init__(name, bus, processor, codec, board=0, **kw)
        self.host_job = host_job
        self.host_extra_ns = host_extra_ns
        self.setpoints_extra_ns = setpoints_extra_ns
        self.all_joints = tuple(all_joints)
        # per column of host_job's result: (joint, None) for a joint of this node, else
        # (joint, (encode, modulus)) of its setpoint frame
        self._sp_out = [(j, None if j in self.row else codec.setpoint_encoder(j))
                        for j in self.all_joints]

    def release(self, cycle: int, t_ns: int) -> None:
        """The host's timer at t_k: SYNC out, then the setpoint job."""
        self.bus.send(self.codec.sync_msg(cycle))
        if cycle % HEARTBEAT_EVERY == 0:
            self.bus.send(self.codec.heartbeat_msg("HOST"))
        self.processor.submit(Job(
            cycle=cycle, task="host", joint=None, cycle_start_ns=t_ns, release_ns=t_ns,
            deadline_ns=t_ns + self.period_ns, work=self._host_work, on_finish=self._host_done,
            extra_ns=self.host_extra_ns + (self.setpoints_extra_ns if cycle == 0 else 0),
        ))

    def _host_work(self, job: Job) -> np.ndarray:
        # cycle 0 also needs its own setpoints (there is no cycle -1 to have sent them)
        ops = np.zeros(5, dtype=np.int64)
        if job.cycle == 0:
            job.data = ((0, self.host_job(0, ops)), (1, self.host_job(1, ops)))
        else:
            k = job.cycle + 1
            job.data = ((k, self.host_job(k, ops)),)
        return ops

    def _host_done(self, job: Job) -> None:
        send = self.bus.send
        for k, q_ref in job.data:
            # tolist(): Python floats, the values float(q) gives, without a numpy scalar each
            for (joint, out), q in zip(self._sp_out, q_ref.tolist(), strict=True):
                if out is None:
                    self.local_setpoint(joint, k, q, 0.0)
                else:
                    enc, modulus = out
                    send(enc(q, 0.0, k % modulus))

    def take(self, msg) -> None:
        """Host frames: the encoders of its own joints; the boards' status frames are taken off
        the bus and not decoded (nothing in the emulated host acts on them)."""
        if self.joints and not self.codec.names_by_id.get(msg.arbitration_id,
                                                          "").startswith("STATUS_DSP"):
            super().take(msg)
