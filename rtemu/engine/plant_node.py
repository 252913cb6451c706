"""The plant node: the PUMA 560 behind its encoders and DACs, with its watchdog.

At each sampling instant it latches the encoders and sends their frames; it applies each
voltage frame from its arrival (zero-order hold, the overrun policy deciding about late ones);
a joint without a valid voltage for ``watchdog_cycles`` cycles gets its brake on until a
PLANT_ARM frame. The same class runs in an emulated run and alone in ``rtemu plant``.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from rtemu.engine.frames import HB_STOPPED, HEARTBEAT_EVERY, Codec, latest_cycle

#: :meth:`PlantNode.excuse` forgives at most this many times ``watchdog_cycles`` late cycles.
EXCUSE_FACTOR = 9


class PlantNode:
    """The PUMA 560 behind its encoders and DACs, on its own bus.

    Parameters
    ----------
    bus : can.BusABC
        The node's bus (filtered to the voltage frames).
    sim : rtemu.plant.PlantSim
        The plant simulation (nothing else touches it).
    codec : Codec
        Frame layout.
    period_ns, deadline_ns : int
        Sampling period and the voltage deadline D after each sampling instant.
    policy : str
        Overrun policy: ``hold`` drops a late voltage frame (the last on-time voltage stays),
        ``apply-late`` and ``skip-next`` apply it when it arrives.
    watchdog_cycles : int
        A joint that has had no valid (applied) voltage for more than this many cycles gets
        its amplifier off and its brake on (``PLANT_SAFETY`` frame, a safety event; the
        heartbeat then says ``stopped``) until a ``PLANT_ARM`` frame re-arms it; 0: no
        watchdog.
    volt_modulus : int, optional
        Modulus at which the voltage frames' cycle field is read (default: the field's own,
        256). The run passes the encoder counter's (16) when the controllers are in another
        process: the encoder frame's counter is all the cycle number they see, and they echo it.
    """

    name = "plant"

    def __init__(self, bus, sim, codec: Codec, *, period_ns: int, deadline_ns: int,
                 policy: str, watchdog_cycles: int = 0, volt_modulus: int | None = None
                 ) -> None:
        self.bus = bus
        # bus.recv(0) as a callable of no arguments: a poll reads frames with
        # iter(self._recv_now, None), the interpreter's loop stays out of each recv call
        self._recv_now = partial(bus.recv, 0)
        self.sim = sim
        self.codec = codec
        self.period_ns = period_ns
        self.deadline_ns = deadline_ns
        self.hold = policy == "hold"
        self.cycle = 0
        self.dropped_late = 0
        #: Observers of every voltage frame received: fn(t_ns, joint, cycle, volts, applied).
        self.observers: list[Callable[[int, int, int, float, bool], None]] = []
        # per voltage identifier: (joint, tuple decoder of (cycle, dac), counter modulus)
        mod = {j: volt_modulus or codec.modulus[f"VOLT_J{j}"] for j in codec.volt_id}
        self._rx = {ident: (j, codec.decoder(f"VOLT_J{j}", ["cycle", "dac"]), mod[j])
                    for j, ident in codec.volt_id.items()}
        # the watchdog: per joint the plant cycle of its last applied voltage; checked only
        # from cycle ``_due`` on (the earliest a joint can trip), so a cycle costs one test
        self.watchdog_cycles = int(watchdog_cycles)
        self._last_ok = dict.fromkeys(codec.volt_id, -1)
        # cycles excused so far (:meth:`excuse`), and their number at each joint's last
        # applied voltage
        self.excused = 0
        self._late_by: dict[int, int] = {}  # cycle -> lag it was sampled at (excused ones)
        self._excused_at = dict.fromkeys(codec.volt_id, 0)
        self._due = self.watchdog_cycles if self.watchdog_cycles > 0 else 1 << 62
        names = {m.name for m in codec.fc.db.messages}
        self._has_safety = "PLANT_SAFETY" in names
        self.arm_id = codec.frame_id("PLANT_ARM") if "PLANT_ARM" in names else None
        #: Safety events: (t_ns, cycle, joint, "trip" or "rearm").
        self.safety_events: list[tuple[int, int, int, str]] = []

    def sample(self, cycle: int, t_ns: int) -> None:
        """Sampling instant t_k: integrate up to it, latch the encoders, send their frames."""
        self.sim.advance(t_ns)
        self.cycle = cycle
        if cycle >= self._due:
            self._watchdog(cycle, t_ns)
        send = self.bus.send
        for msg in self.codec.encoder_msgs(cycle, self.sim.encoder_counts()):
            send(msg)
        if cycle % HEARTBEAT_EVERY == 0:
            if self.sim.braked:
                send(self.codec.fc.encode("HB_PLANT", {"state": HB_STOPPED}))
                self._send_safety(0, cycle)
            else:
                send(self.codec.heartbeat_msg("PLANT"))

    def excuse(self, cycle: int, lag_ns: int) -> None:
        """Cycle ``cycle`` is sampled ``lag_ns`` late against the wall clock (a live plant
        process that fell behind, and runs its cycles back to back to catch up): its encoder
        frames leave that much late, so its voltages are judged against the deadline moved
        by as much (an answer in time to the frames it got is not late; held as late, it left
        the last voltage applied), and the watchdog does not count the cycle against the
        controllers. At most ``EXCUSE_FACTOR`` times ``watchdog_cycles`` such cycles are
        forgiven since a joint's last applied voltage: a plant that stays behind still brakes
        a joint its controller left."""
        self.excused += 1
        late = self._late_by
        late[cycle] = lag_ns
        if len(late) > 64:
            for k in [k for k in late if k < cycle - 32]:
                del late[k]

    def deadline_of(self, cycle: int) -> int:
        """The instant by which a voltage of ``cycle`` must arrive: t_k + D, plus the lag at
        which the plant sampled that cycle (:meth:`excuse`)."""
        return cycle * self.period_ns + self.deadline_ns + self._late_by.get(cycle, 0)

    def _watchdog(self, cycle: int, t_ns: int) -> None:
        # trip every armed joint without an applied voltage for more than watchdog_cycles
        # (cycles excused since its last one not counted, up to EXCUSE_FACTOR times that)
        limit = self.watchdog_cycles
        cap = EXCUSE_FACTOR * limit
        due = 1 << 62
        tripped = False
        for joint, last in self._last_ok.items():
            if joint in self.sim.braked or joint not in self.sim.active_joints:
                continue
            last += min(self.excused - self._excused_at[joint], cap)
            if cycle - last > limit:
                self.sim.brake(joint)
                self.safety_events.append((t_ns, cycle, joint, "trip"))
                tripped = True
            else:
                due = min(due, last + limit + 1)
        self._due = due
        if tripped:
            self._send_safety(1, cycle)

    def _send_safety(self, event: int, cycle: int) -> None:
        if self._has_safety:
            mask = sum(1 << (j - 1) for j in self.sim.braked)
            self.bus.send(self.codec.fc.encode(
                "PLANT_SAFETY", {"braked": mask, "event": event, "cycle": cycle % 256}))

    def _rearm(self, mask: int, t_ns: int) -> None:
        # PLANT_ARM: brake off, 0 V until the joint's next voltage; the watchdog counts anew
        joints = [j for j in sorted(self.sim.braked) if mask >> (j - 1) & 1]
        if not joints:
            return
        self.sim.advance(max(t_ns, self.sim.time_ns))
        for joint in joints:
            self.sim.release(joint)
            self.sim.set_voltage(joint, 0.0, self.sim.time_ns)
            self._last_ok[joint] = self.cycle
            self._excused_at[joint] = self.excused
            self.safety_events.append((t_ns, self.cycle, joint, "rearm"))
        self._due = min(self._due, self.cycle + self.watchdog_cycles + 1)
        self._send_safety(2, self.cycle)

    def poll(self) -> None:
        """Apply (or, under ``hold``, drop when late) every voltage frame that arrived."""
        rx = self._rx
        for msg in iter(self._recv_now, None):
            entry = None if msg.is_extended_id else rx.get(msg.arbitration_id)
            values = entry[1](msg.data) if entry is not None else None
            if values is None:  # not a voltage frame of this run, or a short payload
                self._take_other(msg)
                continue
            joint, _, modulus = entry
            counter, volts = values
            # latest_cycle inlined (every voltage frame)
            ref = self.cycle
            self._apply(joint, ref - ((ref - counter) % modulus), float(volts),
                        round(msg.timestamp * 1e9))

    def _take_other(self, msg) -> None:
        # the general path: decode through the codec (its errors name the frame)
        if msg.arbitration_id == self.arm_id and not msg.is_extended_id:
            if len(msg.data) >= 1:
                self._rearm(msg.data[0] & 0x3F, round(msg.timestamp * 1e9))
            return
        name, kind, values = self.codec.decode(msg)
        if kind != "voltage":
            return
        joint = self.codec.joint_of_volt_id[msg.arbitration_id]
        cycle = latest_cycle(int(values["cycle"]), self.cycle, self.codec.modulus[name])
        self._apply(joint, cycle, float(values["dac"]), round(msg.timestamp * 1e9))

    def _apply(self, joint: int, cycle: int, volts: float, t_ns: int) -> None:
        if self.hold and t_ns > cycle * self.period_ns + self.deadline_ns and (
                t_ns > self.deadline_of(cycle)):
            apply = False  # late, and held: the last on-time voltage stays
            self.dropped_late += 1
        elif joint in self.sim.braked:
            apply = False  # amplifier off: only PLANT_ARM brings it back
        else:
            apply = True
            self.sim.set_voltage(joint, volts, t_ns)
            self._last_ok[joint] = self.cycle
            self._excused_at[joint] = self.excused
        for fn in self.observers:
            fn(t_ns, joint, cycle, volts, apply)
