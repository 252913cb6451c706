"""The engine's view of the frame database: which message carries what, per cycle.

Messages are looked up by name in the scenario's DBC (``scenarios/rtemu.dbc`` by default) and
encoded and decoded through :class:`rtemu.bus.FrameCodec`. The cycle counters in the frames are
short (4 or 8 bits): a receiver recovers the full cycle number as the one nearest its own.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import can

from rtemu.bus.layouts import (  # the frame database's conventions, handed on here
    HB_OPERATIONAL,
    HB_STOPPED,
    HEARTBEAT_EVERY,
    STATUS_EVERY,
    encoder_message,
    needed_messages,
)

if TYPE_CHECKING:
    from rtemu.scenario import Scenario

__all__ = ["FD_ENCODER", "HB_OPERATIONAL", "HB_STOPPED", "HEARTBEAT_EVERY", "STATUS_EVERY", "Codec",
           "as_fd", "encoder_message", "frame_bytes_of", "latest_cycle", "nearest_cycle",
           "needed_messages"]

#: The CAN FD frame that carries all six encoders (scenarios/rtemu.dbc).
FD_ENCODER = "ENC_FD"


def as_fd(msg: can.Message) -> can.Message:
    """``msg`` made a CAN FD frame with bit-rate switching, in place (its payload must be a CAN
    FD length; the database's lengths are)."""
    msg.is_fd = True
    msg.bitrate_switch = True
    msg.dlc = len(msg.data)
    return msg


def frame_bytes_of(codec: Codec, name: str) -> int:
    """Payload length in bytes of message ``name``."""
    return int(codec.fc.message(name).length)


def nearest_cycle(counter: int, ref: int, modulus: int) -> int:
    """The cycle number congruent to ``counter`` modulo ``modulus`` nearest to ``ref``."""
    half = modulus // 2
    return ref + ((counter - ref + half) % modulus) - half


def latest_cycle(counter: int, ref: int, modulus: int) -> int:
    """The latest cycle number at or before ``ref`` congruent to ``counter`` modulo
    ``modulus``: how the plant reads a voltage frame's cycle field, since no controller can
    answer an encoder frame the plant has not sent yet. (Read as the nearest cycle instead, a
    voltage more than half the modulus late passed for one ahead of time, and counted as on
    time.)"""
    return ref - ((ref - counter) % modulus)


class Codec:
    """Encode and decode the frames of one run.

    Parameters
    ----------
    scenario : Scenario
        For the DBC path and the active joints.
    """

    def __init__(self, scenario: Scenario) -> None:
        from rtemu.bus.codec import FrameCodec

        self.fc = FrameCodec(scenario.bus.dbc)
        self.joints = scenario.plant.active_joints
        #: CAN FD: every frame goes out as an FD frame with bit-rate switching, and the six
        #: encoders travel in one frame (ENC_FD) when the database has it
        self.fd = scenario.bus.timing == "canfd"
        self.packed = self.fd and any(m.name == FD_ENCODER for m in self.fc.db.messages)
        groups: dict[str, list[int]] = {}
        for j in self.joints:
            groups.setdefault(self.encoder_message(j), []).append(j)
        self.modulus = {}
        self.names_by_id = {}
        for m in self.fc.db.messages:
            cyc = next((sig for sig in m.signals if sig.name == "cycle"), None)
            self.modulus[m.name] = 1 << cyc.length if cyc is not None else 0
            self.names_by_id[m.frame_id] = m.name
        fc = self.fc
        self.kind = {}
        # positional encoders of the encoder frames (no dict per frame): per frame (encoder,
        # counter modulus, [index into the six counts per count signal, -1 for one of a joint
        # this run does not have])
        self._enc_fns = []
        for name in sorted(groups):
            self.kind[name] = "encoder"
            order = ["cycle", *[sig.name for sig in fc.message(name).signals
                                if sig.name != "cycle"]]
            index = {f"enc_{j}": j - 1 for j in groups[name]}
            self._enc_fns.append((self._fd_out(fc.encoder(name, order)), self.modulus[name],
                                  [index.get(n, -1) for n in order[1:]]))
        for j in self.joints:
            self.kind[f"SP_J{j}"] = "setpoint"
            self.kind[f"VOLT_J{j}"] = "voltage"
        self.kind["SYNC"] = "sync"
        self.volt_id = {j: self.fc.message(f"VOLT_J{j}").frame_id for j in self.joints}
        self.joint_of_volt_id = {v: j for j, v in self.volt_id.items()}
        self.sp_joint = {f"SP_J{j}": j for j in self.joints}
        # per standard identifier: (name, kind, fast decoder or None); built once, used for
        # every frame that goes through decode()
        self._dec = {m.frame_id: (m.name, self.kind.get(m.name), self.fc.fast_decoder(m.name))
                     for m in self.fc.db.messages if not m.is_extended_frame}
        # positional encoders of the other frames sent every cycle
        out = self._fd_out
        self._sync = (out(fc.encoder("SYNC", ["cycle"])), self.modulus["SYNC"])
        self._sp = {j: (out(fc.encoder(f"SP_J{j}", ["q_ref", "ff", "cycle"])),
                        self.modulus[f"SP_J{j}"]) for j in self.joints}
        self._volt = {j: (out(fc.encoder(f"VOLT_J{j}", ["dac", "cycle"])),
                          self.modulus[f"VOLT_J{j}"]) for j in self.joints}

    def encoder_message(self, joint: int) -> str:
        """Name of the frame that carries the encoder of ``joint`` in this run."""
        return FD_ENCODER if self.packed else encoder_message(joint)

    def _fd_out(self, encode: Callable[..., can.Message]) -> Callable[..., can.Message]:
        """``encode`` as is on classic buses; under CAN FD, its messages as FD frames with
        bit-rate switching (the data phase at the data bit rate)."""
        if not self.fd:
            return encode

        def fd(*args):
            return as_fd(encode(*args))

        return fd

    def frame_id(self, name: str) -> int:
        """Identifier of message ``name``."""
        return self.fc.message(name).frame_id

    def decoder(self, name: str, signals: list[str]):
        """``fn(data) -> tuple`` of ``signals`` of message ``name`` (the receivers' fast path)."""
        return self.fc.tuple_decoder(name, signals)

    def encoder_msgs(self, cycle: int, counts) -> list[can.Message]:
        """The encoder frames of cycle k from the six encoder counts (list of ints, or an int64
        array)."""
        # index -1 (the signal of a joint this run does not have) reads the appended 0
        counts = [*(counts.tolist() if hasattr(counts, "tolist") else counts), 0]
        get = counts.__getitem__
        out = []
        for enc, modulus, index in self._enc_fns:
            out.append(enc(cycle % modulus, *map(get, index)))
        return out

    def sync_msg(self, cycle: int) -> can.Message:
        """SYNC of cycle k."""
        enc, modulus = self._sync
        return enc(cycle % modulus)

    def setpoint_msg(self, cycle: int, joint: int, q_ref: float, ff: float) -> can.Message:
        """Setpoint of ``joint`` for cycle ``cycle``: reference position and feed-forward."""
        entry = self._sp.get(joint)
        if entry is None:  # a joint this run does not have: the database still knows it
            name = f"SP_J{joint}"
            return self._fd(self.fc.encode(name, {"q_ref": q_ref, "ff": ff,
                                                  "cycle": cycle % self.modulus[name]}))
        enc, modulus = entry
        return enc(q_ref, ff, cycle % modulus)

    def setpoint_encoder(self, joint: int) -> tuple[Callable[..., can.Message], int]:
        """``(encode, modulus)`` for the setpoints of active joint ``joint``: ``encode(q_ref, ff,
        cycle % modulus)`` is :meth:`setpoint_msg` without its look-ups (a node's per-cycle
        path)."""
        return self._sp[joint]

    def voltage_encoder(self, joint: int) -> tuple[Callable[..., can.Message], int]:
        """``(encode, modulus)`` for the voltage commands of active joint ``joint``:
        ``encode(volts, cycle % modulus)`` is :meth:`voltage_msg` without its look-ups."""
        return self._volt[joint]

    def voltage_msg(self, cycle: int, joint: int, volts: float) -> can.Message:
        """Voltage command of ``joint`` for cycle k."""
        entry = self._volt.get(joint)
        if entry is None:
            name = f"VOLT_J{joint}"
            return self._fd(self.fc.encode(name, {"dac": volts,
                                                  "cycle": cycle % self.modulus[name]}))
        enc, modulus = entry
        return enc(volts, cycle % modulus)

    def status_msg(self, board: int, cycle: int, *, overrun=(0, 0), guard=(0, 0),
                   misses: int = 0, loss=(0.0, 0.0)) -> can.Message:
        """Status of board ``board`` (1-based)."""
        name = f"STATUS_DSP{board}"
        return self._fd(self.fc.encode(name, {
            "cycle": cycle % 256, "overrun_a": int(overrun[0]), "overrun_b": int(overrun[1]),
            "guard_a": int(guard[0]), "guard_b": int(guard[1]), "misses": min(misses, 65535),
            "loss_a": min(max(loss[0], 0.0), 0.065535),
            "loss_b": min(max(loss[1], 0.0), 0.065535),
        }))

    def heartbeat_msg(self, node: str) -> can.Message:
        """Heartbeat of ``node`` (``HOST``, ``PLANT``, ``DSP1``...)."""
        return self._fd(self.fc.encode(f"HB_{node}", {"state": HB_OPERATIONAL}))

    def _fd(self, msg: can.Message) -> can.Message:
        return as_fd(msg) if self.fd else msg

    def decode(self, msg: can.Message) -> tuple[str, str | None, dict]:
        """``(name, kind, signals)``; kind is encoder, setpoint, voltage, sync or None."""
        entry = None if msg.is_extended_id else self._dec.get(msg.arbitration_id)
        if entry is not None and entry[2] is not None:
            values = entry[2](msg.data)
            if values is not None:
                return entry[0], entry[1], values
        name, values = self.fc.decode(msg)
        return name, self.kind.get(name), values
