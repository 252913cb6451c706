"""What the emulated medium shares with the rest of the bus package: the registry of open media
by channel name, the delivery record, the arbitration key and the idle mark of ``next_ns``."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

import can

from rtemu.errors import BusError

if TYPE_CHECKING:
    from rtemu.bus.medium import Medium

_MEDIA: dict[str, Medium] = {}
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


def open_media() -> list[Medium]:
    """Every medium not yet closed (the tests' leak check uses this)."""
    with _MEDIA_LOCK:
        return list(_MEDIA.values())


def get_medium(channel: str) -> Medium:
    """Return the open medium registered under ``channel``.

    Raises
    ------
    BusError
        If no medium exists under that channel name (media are never created implicitly).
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
