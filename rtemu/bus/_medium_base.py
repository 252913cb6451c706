"""What the emulated medium shares with the rest of the bus package: the registry of open media
by channel name, the delivery record, the journal's frame fields, the idle mark of ``next_ns``,
and the medium's per-frame helpers (arbitration key, frame copy, receive-queue put)."""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from operator import attrgetter
from typing import Any, Protocol

import can

from rtemu.errors import BusError

#: Open media by channel name (each a :class:`rtemu.bus.medium.Medium`, which registers itself).
_MEDIA: dict[str, Any] = {}
_MEDIA_LOCK = threading.Lock()

#: :attr:`Medium.next_ns` when nothing is queued or in flight (the engine's ``core.NEVER``).
NEVER = 1 << 62


@dataclass(slots=True)
class Delivery:
    """One finished frame.

    Attributes
    ----------
    msg : can.Message
        The frame as received (``timestamp`` = ``end_ns / 1e9``); the very object one of the
        receivers got (the others got copies): read it, do not change it.
    sender : str
        Node name of the transmitter.
    queued_ns, start_ns, end_ns : int
        When ``send`` queued it, when its last attempt started (SOF) and when it completed
        (end of intermission).
    attempts : int
        Transmission attempts (1 + retransmissions after bit errors).
    dropped : bool
        The frame used the medium but no node received it (fault injection).
    """

    msg: can.Message
    sender: str
    queued_ns: int
    start_ns: int
    end_ns: int
    attempts: int
    dropped: bool


def open_media() -> list[Any]:
    """Every medium not yet closed (the tests' leak check uses this)."""
    with _MEDIA_LOCK:
        return list(_MEDIA.values())


def get_medium(channel: str) -> Any:
    """Return the open medium registered under ``channel``.

    Raises
    ------
    BusError
        If no medium exists under that channel name (this only looks up; the python-can
        interface ``rtemu`` creates a medium on first use).
    """
    with _MEDIA_LOCK:
        medium = _MEDIA.get(channel)
    if medium is None:
        known = sorted(_MEDIA) or "none"
        raise BusError(
            f"channel: no rtemu medium named {channel!r} (open media: {known}); create one first "
            f"with rtemu.bus.Medium(timing, channel={channel!r})"
        )
    return medium


def _arbitration_key(msg: can.Message) -> int:
    # The arbitration field as an integer, dominant (0) bits winning: base ID, then RTR/SRR,
    # then IDE, then the ID extension and RTR. A standard frame beats an extended one with the
    # same base identifier.
    rtr = 1 if msg.is_remote_frame else 0
    if msg.is_extended_id:
        ident = msg.arbitration_id
        return ((ident >> 18) << 21) | (3 << 19) | ((ident & 0x3FFFF) << 1) | rtr
    return (msg.arbitration_id << 21) | (rtr << 20)


_new_message = can.Message.__new__

#: The fields of a journal record's frame (:meth:`Medium.add_journal`), one C call per frame.
JOURNAL_FIELDS = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame",
                  "is_fd", "bitrate_switch", "error_state_indicator", "dlc")
_journal_fields = attrgetter(*JOURNAL_FIELDS)


def _copy_frame(msg: can.Message, channel: object, timestamp: float,
                is_rx: bool) -> can.Message:
    # A new Message with the frame fields of msg, built slot by slot (python-can's
    # Message.__copy__ goes through the validating constructor, several times slower).
    out = _new_message(can.Message)
    out.arbitration_id = msg.arbitration_id
    out.is_extended_id = msg.is_extended_id
    out.is_remote_frame = msg.is_remote_frame
    out.is_error_frame = msg.is_error_frame
    out.dlc = msg.dlc
    out.data = bytearray(msg.data)
    out.is_fd = msg.is_fd
    out.bitrate_switch = msg.bitrate_switch
    out.error_state_indicator = msg.error_state_indicator
    out.channel = channel
    out.timestamp = timestamp
    out.is_rx = is_rx
    return out


class _Receiver(Protocol):
    """What the medium's delivery needs of a node bus (:class:`rtemu.bus.node.RtemuBus`)."""

    _queue: deque[can.Message]
    _waiting: int

    def _wake(self) -> None: ...


def _put(bus: _Receiver, msg: can.Message, ready: list | None) -> None:
    # into a node's receive queue; listed as ready when its queue was empty; a reader
    # waiting in recv(timeout > 0) is woken
    if ready is not None and not bus._queue:
        ready.append(bus)
    bus._queue.append(msg)
    if bus._waiting:
        bus._wake()
