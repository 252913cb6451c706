"""Timing models: how long a frame occupies the medium and how the medium picks the next frame.

Every model has ``frame_ns(msg) -> int``, ``error_ns(msg, fraction) -> int`` (bus time lost by an
attempt hit by a bit error at ``fraction`` of the frame) and ``arbitration`` (``"id"``: lowest
identifier wins when the medium goes idle; ``"fifo"``: oldest frame first).
"""

from __future__ import annotations

import math
from typing import Protocol

import can

from rtemu.bus.frame import _CLASSIC_G, _CLASSIC_TAIL, payload_length, phase_bits
from rtemu.errors import InputError

#: Error flag 6 + superposed flags up to 6 + error delimiter 8 + intermission 3 (CAN 2.0).
ERROR_FRAME_BITS = 23


class TimingModel(Protocol):
    """What the medium needs from a timing model."""

    arbitration: str

    def frame_ns(self, msg: can.Message) -> int: ...

    def error_ns(self, msg: can.Message, fraction: float) -> int: ...


def _bit_ns(name: str, bitrate: float) -> float:
    try:
        value = float(bitrate)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number of bit/s > 0, found {bitrate!r}") from None
    if not value > 0 or math.isinf(value):
        raise InputError(f"{name}: expected a number of bit/s > 0, found {bitrate!r}")
    return 1e9 / value


def _ceil_ns(bits_ns: float) -> int:
    # Round up to whole nanoseconds, but ignore float noise (1 Mbit/s must give exact 1000 ns).
    return math.ceil(round(bits_ns, 6))


class CanTiming:
    """Classic CAN at ``bitrate`` bit/s; frame length from the exact bit layout.

    Parameters
    ----------
    bitrate : float
        Bits per second (> 0).
    stuffing : {"worst", "exact", "none"}
        How stuff bits are counted (see :func:`rtemu.bus.frame_bits`).
    """

    arbitration = "id"

    def __init__(self, bitrate: float = 1_000_000, stuffing: str = "worst") -> None:
        self.bit_ns = _bit_ns("bitrate", bitrate)
        self.bitrate = bitrate
        self.stuffing = stuffing
        phase_bits(can.Message(is_extended_id=False), stuffing)  # validates stuffing
        # For worst/none the length depends only on (extended, bytes): a table keeps send() lean.
        self._table: dict[tuple[bool, int], int] = {}
        if stuffing != "exact":
            for ext in (False, True):
                for n in range(9):
                    msg = can.Message(is_extended_id=ext, data=bytes(n))
                    bits = sum(phase_bits(msg, stuffing))
                    self._table[ext, n] = self.bits_ns(bits)

    def bits_ns(self, bits: int) -> int:
        """Nanoseconds for ``bits`` bits at this bit rate (rounded up)."""
        return _ceil_ns(bits * self.bit_ns)

    def frame_ns(self, msg: can.Message) -> int:
        """Time on the bus of ``msg``, intermission included."""
        if msg.is_fd:
            raise InputError("msg: a CAN FD frame (is_fd=True) cannot be sent on classic CAN")
        if self._table and not msg.is_remote_frame:
            n = len(msg.data)
            if n <= 8:
                return self._table[msg.is_extended_id, n]
        return self.bits_ns(sum(phase_bits(msg, self.stuffing)))

    def error_ns(self, msg: can.Message, fraction: float) -> int:
        """Bus time of an attempt destroyed by a bit error at ``fraction`` of the frame: the
        bits sent up to and including the erroneous one, then an error frame and intermission."""
        n = payload_length(msg)
        sent = _CLASSIC_G[bool(msg.is_extended_id)] + 8 * n + _CLASSIC_TAIL - 3
        return self.bits_ns(int(fraction * sent) + 1 + ERROR_FRAME_BITS)

    def __repr__(self) -> str:
        return f"CanTiming(bitrate={self.bitrate!r}, stuffing={self.stuffing!r})"


class CanFdTiming:
    """CAN FD: arbitration phase at ``bitrate``, data phase at ``data_bitrate`` when the frame
    sets ``bitrate_switch``; classic frames are sent at ``bitrate``.
    """

    arbitration = "id"

    def __init__(
        self, bitrate: float = 1_000_000, data_bitrate: float = 5_000_000, stuffing: str = "worst"
    ) -> None:
        self.bit_ns = _bit_ns("bitrate", bitrate)
        self.data_bit_ns = _bit_ns("data_bitrate", data_bitrate)
        self.bitrate, self.data_bitrate, self.stuffing = bitrate, data_bitrate, stuffing
        phase_bits(can.Message(is_extended_id=False), stuffing)
        self._cache: dict[tuple[bool, bool, bool, int], int] = {}

    def frame_ns(self, msg: can.Message) -> int:
        """Time on the bus of ``msg``: nominal bits at ``bitrate``, data at ``data_bitrate``."""
        key = (msg.is_fd, msg.bitrate_switch, msg.is_extended_id, len(msg.data))
        if self.stuffing != "exact" and not msg.is_remote_frame:
            hit = self._cache.get(key)
            if hit is not None:
                return hit
        arb, data = phase_bits(msg, self.stuffing)
        ns = _ceil_ns(arb * self.bit_ns + data * self.data_bit_ns)
        if self.stuffing != "exact" and not msg.is_remote_frame:
            self._cache[key] = ns
        return ns

    def error_ns(self, msg: can.Message, fraction: float) -> int:
        """Part of the frame up to the error, then an error frame at the nominal rate."""
        lost = self.frame_ns(msg) - _ceil_ns(3 * self.bit_ns)
        return int(fraction * lost) + _ceil_ns(ERROR_FRAME_BITS * self.bit_ns)

    def __repr__(self) -> str:
        return (
            f"CanFdTiming(bitrate={self.bitrate!r}, data_bitrate={self.data_bitrate!r}, "
            f"stuffing={self.stuffing!r})"
        )


class BackplaneTiming:
    """The PC/AT (ISA) backplane: FIFO, a per-frame overhead plus the words moved.

    A frame moves ``header_words`` 16-bit words (identifier and length; one more for a 29-bit
    identifier) and its payload as 16-bit words; an odd last byte goes as one 8-bit transfer or
    a padded 16-bit word, whichever is faster.

    Parameters
    ----------
    word16_ns : int
        Time of one 16-bit I/O transfer (360 ns at 8.33 MHz with one wait state, hardware.md 3).
    frame_overhead_ns : int
        Fixed cost per frame (handshake, interrupt, driver).
    byte_ns : int, optional
        Time of one 8-bit transfer; ``word16_ns`` when omitted.
    header_words : int
        16-bit words of header per frame with an 11-bit identifier.
    """

    arbitration = "fifo"

    def __init__(
        self,
        word16_ns: int,
        frame_overhead_ns: int,
        byte_ns: int | None = None,
        header_words: int = 1,
    ) -> None:
        for name, value in (("word16_ns", word16_ns), ("frame_overhead_ns", frame_overhead_ns),
                            ("byte_ns", byte_ns), ("header_words", header_words)):
            if value is None and name == "byte_ns":
                continue
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise InputError(f"{name}: expected an int >= 0, found {value!r}")
        self.word16_ns = word16_ns
        self.frame_overhead_ns = frame_overhead_ns
        self.byte_ns = word16_ns if byte_ns is None else byte_ns
        self.header_words = header_words
        self._cache: dict[tuple, int] = {}

    @classmethod
    def from_firmware_model(cls, name: str = "pc-at") -> BackplaneTiming:
        """Build from ``firmware_model.load_backplane(name)`` (imported only when called)."""
        from firmware_model import load_backplane

        costs = load_backplane(name)
        return cls(
            word16_ns=int(costs.word16_ns),
            frame_overhead_ns=int(costs.frame_overhead_ns),
            byte_ns=int(costs.byte_ns),
        )

    def frame_ns(self, msg: can.Message) -> int:
        """Overhead + header words + payload words (+ one byte transfer for an odd length)."""
        # the time depends only on the identifier format and the length: remembered once the
        # payload passed payload_length's checks for that format (identifier checked each time)
        ext = msg.is_extended_id
        key = (ext, msg.is_remote_frame, msg.is_fd, len(msg.data))
        hit = self._cache.get(key)
        if hit is not None and 0 <= msg.arbitration_id <= (0x1FFFFFFF if ext else 0x7FF):
            return hit
        ns = self._frame_ns(msg)
        self._cache[key] = ns
        return ns

    def _frame_ns(self, msg: can.Message) -> int:
        n = payload_length(msg)
        words = self.header_words + (1 if msg.is_extended_id else 0) + n // 2
        odd = min(self.byte_ns, self.word16_ns) if n % 2 else 0
        return self.frame_overhead_ns + words * self.word16_ns + odd

    def error_ns(self, msg: can.Message, fraction: float) -> int:
        """A failed transfer costs the part moved before the error plus the overhead again."""
        return int(fraction * self.frame_ns(msg)) + self.frame_overhead_ns

    def __repr__(self) -> str:
        return (
            f"BackplaneTiming(word16_ns={self.word16_ns}, frame_overhead_ns="
            f"{self.frame_overhead_ns}, byte_ns={self.byte_ns}, header_words={self.header_words})"
        )


class IdealTiming:
    """Zero transmission time: frames complete the instant they are queued (lowest id first
    among frames queued at the same instant)."""

    arbitration = "id"

    def frame_ns(self, msg: can.Message) -> int:
        """Always 0 (the payload is still validated)."""
        payload_length(msg)
        return 0

    def error_ns(self, msg: can.Message, fraction: float) -> int:
        """Always 0."""
        return 0

    def __repr__(self) -> str:
        return "IdealTiming()"


def make_timing(kind: str, **params: object) -> TimingModel:
    """Build a timing model by name: ``can``, ``canfd``, ``backplane``, ``ideal``."""
    registry = {"can": CanTiming, "canfd": CanFdTiming, "backplane": BackplaneTiming,
                "ideal": IdealTiming}
    if kind not in registry:
        raise InputError(f"timing: expected one of {sorted(registry)}, found {kind!r}")
    if kind == "backplane" and not params:
        return BackplaneTiming.from_firmware_model()
    return registry[kind](**params)
