"""The live side of a run with external nodes: the bridge, the external plant's cycle numbering,
the sampling instants' lateness, the plant's own trace, and the summary's ``live`` block.

An :class:`~rtemu.engine.run.Emulation` with a placement that leaves nodes out makes one
:class:`LiveLink`; the run loop, the nodes and the medium stay as they are.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from rtemu.engine.bridge import Bridge, crossing_ids
from rtemu.engine.core import PRIO_BUS
from rtemu.engine.frames import nearest_cycle
from rtemu.engine.rt import Lateness
from rtemu.errors import BusError

#: How long a run waits for the first encoder frame of an external plant.
JOIN_TIMEOUT_S = 10.0
#: The run arms an external plant (PLANT_ARM) once the voltage frames of this many
#: consecutive cycles all left in time (:data:`ARM_IN_TIME`), and after a watchdog trip once
#: they have again: armed at cycle 0, a run still warming up (its first cycles on this 2-core
#: machine take several periods each) had its first voltages late and was braked ten cycles
#: later, every time.
ARM_AFTER_CYCLES = 20
#: In time, for arming: sent within this fraction of the deadline after the run's t_k (the
#: plant's t_k lies a little earlier: the run's clock starts at its encoder frame's arrival).
ARM_IN_TIME = 0.8
#: A PLANT_ARM the plant still says braked after (emulated ns) is sent again.
ARM_RETRY_NS = 50_000_000
PLANT_TRACE = "plant_trace.csv"


def _every_frame() -> bool:
    return True


def _no_frame() -> bool:
    return False


class LiveLink:
    """Connects a run to its external nodes over a real bus.

    Parameters
    ----------
    emu : Emulation
        The run (its medium, codec, monitor, environment).
    bus : can.BusABC or None
        The real bus (None: a paced run of local nodes only, on no real bus).
    bus_name : str
        Its name for the summary.
    """

    def __init__(self, emu, bus, bus_name: str | None) -> None:
        self.emu = emu
        self.bus_name = bus_name
        env = emu.env
        self.plant_external = emu.plant is None
        self.bridge = None
        if bus is not None:
            place = emu.placement
            forward = (crossing_ids(emu.scenario, emu.codec.fc.db, place.external)
                       if place.external else None)
            self.bridge = Bridge(emu.medium, bus, wall_of=env.wall_of,
                                 on_sent=self._sent if self.plant_external else None,
                                 forward=forward)
            env.take_frames(self.bridge, self._inbound)
        # which events wait for their exact wall instant: the frames that leave the process
        # (for a mirror every frame), and the sampling instants where the plant is (a
        # controller's follow its encoder frames, and a spin there is CPU its chain of jobs
        # needs); the rest may run a little ahead (RealtimeEnvironment.set_precise)
        if emu.scenario.bus.mirror_interface is not None:
            env.set_precise(_every_frame, sampling=emu.plant is not None)
        elif self.bridge is not None:
            env.set_precise(self.bridge.next_goes_out, sampling=emu.plant is not None)
        else:
            env.set_precise(_no_frame)
        self.release = Lateness()
        self._arm_msg = None
        self._arm_sent_ns = -1 << 62
        #: cycles at which this run sent PLANT_ARM
        self.arms: list[int] = []
        self._plant_braked = True  # as far as this run knows (a lone plant brakes itself)
        self._in_time_run = 0  # consecutive cycles whose voltages all left in time
        self._in_time_last = -1  # the last of them
        self._in_time_count: dict[int, int] = {}  # cycle -> its voltages sent in time so far
        self._safety_id = (emu.codec.frame_id("PLANT_SAFETY")
                           if "PLANT_SAFETY" in emu.codec.names_by_id.values() else None)
        self._cpu0: float | None = None  # process CPU time at the start of the paced run
        self.stale = 0  # frames on the real bus before the run started, discarded
        self._early: list[tuple[int, int, int, float]] = []  # voltages ahead of their cycle
        codec = emu.codec
        joints = emu.scenario.plant.active_joints
        # encoder frames (an external plant's): id -> (decoder, modulus, joint indices)
        self._enc: dict[int, tuple] = {}
        groups: dict[str, list[int]] = {}
        for j in joints:
            groups.setdefault(codec.encoder_message(j), []).append(j)
        for name, js in groups.items():
            self._enc[codec.frame_id(name)] = (
                codec.decoder(name, ["cycle", *[f"enc_{j}" for j in js]]), codec.modulus[name],
                [j - 1 for j in js])
        # voltage frames as they leave (judged here when the plant is external): id ->
        # (joint, decoder of (cycle, dac), modulus)
        self._volt = {ident: (j, codec.decoder(f"VOLT_J{j}", ["cycle", "dac"]),
                              codec.modulus[f"VOLT_J{j}"])
                      for j, ident in codec.volt_id.items()}
        from rtemu.engine.system import make_robot

        self._cpr = make_robot(emu.scenario).counts_per_rad
        self._ref = emu.reference.cursor()  # the tracking's own reader of the reference
        self.err_n = np.zeros(6, dtype=np.int64)
        self._trace = None
        if emu.plant is not None and emu.out is not None:
            self._trace = _PlantTrace(emu.out / PLANT_TRACE, joints)

    # --- start ------------------------------------------------------------------------------

    def start(self) -> None:
        """With the plant external: wait for its encoder frame with counter 0 and start the
        run's cycle 0 at its arrival (so the run's cycle numbers agree with the plant's modulo
        the counter). The plant is armed (``PLANT_ARM``) later, as an operator would once the
        controller runs in time (:data:`ARM_AFTER_CYCLES`)."""
        self._cpu0 = time.process_time()
        bridge = self.bridge
        if bridge is not None:
            # frames queued while this process started up (seconds, on a busy machine) are
            # history: delivered now they would all arrive at once, at cycle 0
            while bridge.bus.recv(0) is not None:
                self.stale += 1
        if not self.plant_external:
            return
        env = self.emu.env
        end = time.monotonic() + JOIN_TIMEOUT_S
        period_wall = self.emu.period * env.factor
        first = None  # (frame with counter 0, its arrival)
        while True:
            left = end - time.monotonic()
            msg = bridge.recv(max(left, 0.0)) if left > 0 else None
            if msg is None:
                raise BusError(f"--external plant: no encoder frame from the plant on "
                               f"{self.bus_name} within {JOIN_TIMEOUT_S:g} s (is `rtemu plant "
                               f"--bus {self.bus_name}` running?)")
            now = env.arrival_ns(msg)  # its arrival, not when this process read it
            entry = None if msg.is_extended_id else self._enc.get(msg.arbitration_id)
            values = entry[0](msg.data) if entry is not None else None
            if values is None:
                continue
            if first is not None and values[0] == 1 and now - first[1] > period_wall // 2:
                break  # counter 0, then 1 a period later: the plant is on its clock
            # counter 0 (again), or 1 right behind it: a plant catching up sends bursts, and
            # cycle 0 must start at its sampling instant, not in a burst
            first = (msg, now) if values[0] == 0 else None
        env.sync(first[1])
        self._inbound(first[0], 0)
        t1 = max(0, env.emulated_of(now))  # the counter-1 frame, at its own arrival
        env.schedule(t1, PRIO_BUS, lambda: self._inbound(msg, t1))
        codec = self.emu.codec
        if "PLANT_ARM" in codec.names_by_id.values():
            self._mask = sum(1 << (j - 1) for j in self.emu.scenario.plant.active_joints)
            self._arm_msg = codec.fc.encode("PLANT_ARM", {"joints": self._mask})
            emu = self.emu
            self._n_volts = len(emu._expects)
            self._in_time_ns = int(ARM_IN_TIME * emu.deadline * env.factor)

    def _arm(self, t_ns: int) -> None:
        try:
            self.bridge.bus.send(self._arm_msg, timeout=0)
        except Exception:  # counted like any frame the bus would not take
            self.bridge.failed += 1
            return
        self._arm_sent_ns = t_ns
        self._plant_braked = False
        self.arms.append(t_ns // self.emu.period)

    def _in_time(self, cycle: int, t_ns: int) -> None:
        # a voltage of ``cycle`` left: count it towards arming if in time, else start over
        emu = self.emu
        if time.monotonic_ns() > emu.env.wall_of(cycle * emu.period) + self._in_time_ns:
            self._in_time_run = 0
            return
        count = self._in_time_count
        n = count[cycle] = count.get(cycle, 0) + 1
        if n < self._n_volts:
            return
        del count[cycle]
        if len(count) > 16:  # cycles whose other voltages never came
            for k in [k for k in count if k < cycle]:
                del count[k]
        self._in_time_run = self._in_time_run + 1 if cycle == self._in_time_last + 1 else 1
        self._in_time_last = cycle
        if (self._in_time_run >= ARM_AFTER_CYCLES and self._plant_braked
                and t_ns - self._arm_sent_ns > ARM_RETRY_NS):
            self._arm(t_ns)

    # --- the loop -----------------------------------------------------------------------------

    def sample(self) -> None:
        """The run's sampling instant, paced: record its lateness, run it, trace the plant."""
        emu = self.emu
        env = emu.env
        lag = time.monotonic_ns() - env.wall_of(env._now)  # (a controller's may be early)
        self.release.add(lag)
        if lag > env._slack_ns and emu.plant is not None:
            # this process is behind: its encoder frames leave late, and its voltages are
            # judged from then (the plant's and the monitor's deadline move by the lag)
            emu.plant.excuse(env._now // emu.period, lag)
        emu._sample()
        if self._early:
            early, self._early = self._early, []
            for end_ns, joint, cycle, volts in early:
                if cycle < emu.cycles_done:
                    emu._on_voltage(end_ns, joint, cycle, volts, True)
                else:
                    self._early.append((end_ns, joint, cycle, volts))
        if self._trace is not None:
            self._trace.row(emu.env.now, emu.cycles_done - 1, emu.sim, emu.plant)

    def _inbound(self, msg, t_ns: int) -> None:
        # a frame from the real bus at emulated instant t_ns: onto the medium, wake the nodes
        if self.plant_external:
            entry = None if msg.is_extended_id else self._enc.get(msg.arbitration_id)
            if entry is not None:
                self._track(entry, msg, t_ns)
            elif msg.arbitration_id == self._safety_id and len(msg.data) >= 1 \
                    and msg.data[0] & self._mask:
                self._plant_braked = True  # tripped, or a PLANT_ARM lost: arm when in time
        self.bridge.deliver(msg, t_ns)
        self.emu._advance_bus(t_ns)

    def _track(self, entry, msg, t_ns: int) -> None:
        # tracking error from the external plant's encoder counts (the midpoint of the count)
        values = entry[0](msg.data)
        if values is None:
            return
        emu = self.emu
        k = nearest_cycle(values[0], t_ns // emu.period, entry[1])
        if not 0 <= k < emu.reference.n:
            return
        ref, r = self._ref.at(k)
        for i, c in zip(entry[2], values[1:], strict=True):
            q = (c + 0.5) / self._cpr[i]
            e = abs(ref[r, i] - q)
            emu.err_sq[i] += e * e
            self.err_n[i] += 1
            if e > emu.err_max[i]:
                emu.err_max[i] = e

    def _sent(self, msg, end_ns: int) -> None:
        # a local voltage frame left for the external plant: judged here, as it leaves
        entry = None if msg.is_extended_id else self._volt.get(msg.arbitration_id)
        values = None if entry is None else entry[1](msg.data)
        if values is None:
            return
        emu = self.emu
        joint, _, modulus = entry
        cycle = nearest_cycle(int(values[0]), end_ns // emu.period, modulus)
        if self._arm_msg is not None:
            self._in_time(cycle, end_ns)
        if cycle >= emu.cycles_done:
            # before this run's own t_k of that cycle (the plant's encoder frame came a little
            # ahead of it): judged once the cycle's expectation exists; far ahead (this run far
            # behind the plant), it never will be: its miss stays on record as lost
            if cycle < emu.cycles_done + 16:
                self._early.append((end_ns, joint, cycle, float(values[1])))
            return
        emu._on_voltage(end_ns, joint, cycle, float(values[1]), True)

    def flush(self) -> None:
        """Write the plant trace's rows held."""
        if self._trace is not None:
            self._trace.flush()

    # --- the end ------------------------------------------------------------------------------

    def close(self) -> None:
        """Shut the real bus and the plant trace."""
        try:
            if self.bridge is not None:
                self.bridge.close()
        finally:
            if self._trace is not None:
                self._trace.close()

    def summary(self) -> dict[str, Any]:
        """The summary's ``live`` block."""
        emu, env = self.emu, self.emu.env
        out: dict[str, Any] = {
            "factor": env.factor,
            "bus": self.bus_name,
            "local": list(emu.placement.local),
            "external": list(emu.placement.external),
            "release_lateness_ns": self.release.as_dict(),
            "event_lateness_ns": env.lateness.as_dict(),
            "frames_entered_late_ns": env.entered_late.as_dict(),
            "behind": {"count": env.behind_count, "worst_ns": env.behind_ns,
                       "cycles": env.behind_cycles, "slack_ns": env._slack_ns},
            "stopped_by": emu.stopped_by,
            "cpu_s": None if self._cpu0 is None else time.process_time() - self._cpu0,
        }
        n = emu.cycles_done
        out["cpu_per_cycle_us"] = (1e6 * out["cpu_s"] / n) if n and out["cpu_s"] else None
        if self.bridge is not None:
            out.update(self.bridge.stats(), frames_before_start=self.stale,
                       frames_out_late=self.bridge.send_lateness.over(env._slack_ns))
        if self.plant_external:
            out["armed_plant"] = bool(self.arms)
            out["plant_arms"] = {"count": len(self.arms), "cycles": self.arms[:100],
                                 "after_cycles_in_time": ARM_AFTER_CYCLES}
            out["tracking_from"] = "encoder frames of the external plant (count midpoints)"
        if emu.plant is not None:
            out["watchdog_cycles"] = emu.plant.watchdog_cycles
            # cycles this process sampled behind the wall clock, not held against controllers
            out["watchdog_excused_cycles"] = emu.plant.excused
            out["braked_at_end"] = sorted(emu.sim.braked)
            out["safety_events"] = [{"t_ns": t, "cycle": c, "joint": j, "event": e}
                                    for t, c, j, e in emu.plant.safety_events[:100]]
            out["safety_event_count"] = len(emu.plant.safety_events)
        return out


class _PlantTrace:
    """plant_trace.csv: per cycle the instant, q, qd and the applied voltage of each active
    joint, and the braked joints (a bit mask). A row is held as the arrays it was taken from
    and the rows are formatted together at each flush (a live plant's cycle has little time
    to spare: building each row's numbers took 44 us a cycle, ``numpy.savetxt`` 0.4 ms a
    flush)."""

    def __init__(self, path: Path, joints: tuple[int, ...]) -> None:
        self._f = open(path, "w", encoding="utf-8", newline="")
        self._idx = np.array([j - 1 for j in joints])
        cols = ["t_s", "cycle", *[f"q{j}" for j in joints], *[f"qd{j}" for j in joints],
                *[f"v{j}" for j in joints], "braked"]
        self._f.write(",".join(cols) + "\n")
        self._f.flush()
        n = len(joints)
        self._fmt = ",".join(["%.6f", "%d", *["%.7g"] * (2 * n), *["%.6g"] * n, "%d"]) + "\n"
        self._rows: list[tuple] = []

    def row(self, t_ns: int, cycle: int, sim, plant) -> None:
        mask = 0
        for j in sim.braked:
            mask |= 1 << (j - 1)
        q, qd = sim.state()
        self._rows.append((t_ns / 1e9, cycle, q, qd, sim.voltages, mask))

    def flush(self) -> None:
        rows = self._rows
        if rows:
            idx = self._idx
            table = np.column_stack((
                [r[0] for r in rows], [r[1] for r in rows],
                np.array([r[2] for r in rows])[:, idx], np.array([r[3] for r in rows])[:, idx],
                np.array([r[4] for r in rows])[:, idx], [r[5] for r in rows]))
            fmt = self._fmt
            self._f.write("".join([fmt % tuple(r) for r in table.tolist()]))
            rows.clear()
            self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self.flush()
            self._f.close()
