"""The record a ``unixcan`` member sends for one frame: a 24-byte header, then the data bytes."""

from __future__ import annotations

import struct
import time

import can

# version, flags, dlc, data length, arbitration id, sender token, send instant
# (CLOCK_MONOTONIC: one clock for every process of the machine)
_HEADER = struct.Struct("<BBBBIQQ")
_VERSION = 1
_EXT, _RTR, _ERR, _FD, _BRS, _ESI = 1, 2, 4, 8, 16, 32
HEADER_SIZE = _HEADER.size
MAX_RECORD = HEADER_SIZE + 64


def encode(msg: can.Message, token: int) -> bytes:
    """The record of ``msg`` sent by the member ``token``, stamped now."""
    data = bytes(msg.data) if msg.data else b""
    if len(data) > 64:
        raise ValueError(f"unixcan: a frame carries at most 64 data bytes, found {len(data)}")
    flags = (
        (_EXT if msg.is_extended_id else 0)
        | (_RTR if msg.is_remote_frame else 0)
        | (_ERR if msg.is_error_frame else 0)
        | (_FD if msg.is_fd else 0)
        | (_BRS if msg.bitrate_switch else 0)
        | (_ESI if msg.error_state_indicator else 0)
    )
    dlc = msg.dlc if msg.dlc is not None else len(data)
    return _HEADER.pack(_VERSION, flags, dlc & 0xFF, len(data), msg.arbitration_id & 0xFFFFFFFF,
                        token, time.monotonic_ns()) + data


def decode(data: bytes, token: int, channel: object) -> can.Message | None:
    """The frame of a record received by the member ``token`` (None if it is not one):
    ``is_rx`` unless ``token`` sent it, stamped (``time.time()`` seconds) with the instant it
    was put on the bus, as SocketCAN stamps a frame with the instant the kernel received it:
    a reader that was busy when it came still sees when it came."""
    if len(data) < HEADER_SIZE:
        return None
    version, flags, dlc, length, ident, sender, sent = _HEADER.unpack_from(data)
    if version != _VERSION or len(data) != HEADER_SIZE + length:
        return None
    return can.Message(
        timestamp=time.time() - (time.monotonic_ns() - sent) / 1e9,
        arbitration_id=ident,
        is_extended_id=bool(flags & _EXT),
        is_remote_frame=bool(flags & _RTR),
        is_error_frame=bool(flags & _ERR),
        channel=channel,
        dlc=dlc,
        data=data[HEADER_SIZE:],
        is_fd=bool(flags & _FD),
        is_rx=sender != token,
        bitrate_switch=bool(flags & _BRS),
        error_state_indicator=bool(flags & _ESI),
        check=False,
    )


def sent_at(head: bytes) -> int:
    """The send instant in a record's header; -1 if ``head`` is not a whole header."""
    return _HEADER.unpack(head)[6] if len(head) == HEADER_SIZE else -1
