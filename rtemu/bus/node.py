"""One node's python-can bus on an emulated medium: what ``Medium.bus`` returns, and the base of
the ``rtemu`` interface (:mod:`rtemu.bus.interface`, which also creates media on first use)."""

from __future__ import annotations

import itertools
import threading
from collections import deque
from typing import Any

import can
from can import CanProtocol

from rtemu.bus._medium_base import get_medium
from rtemu.bus.timing import CanFdTiming, CanTiming, IdealTiming
from rtemu.errors import BusError

_auto_names = itertools.count(1)


class RtemuBus(can.BusABC):
    """A node on an emulated medium.

    Parameters
    ----------
    channel : str
        Name of the medium to join.
    can_filters : list of dict, optional
        python-can filters (``can_id``, ``can_mask``, optional ``extended``), applied at
        delivery like a controller's acceptance filter.
    medium : Medium, optional
        The medium itself (``Medium.bus`` passes it); looked up by ``channel`` otherwise.
    node_name : str, optional
        Name of the node in deliveries and statistics; ``node<N>`` when omitted.
    receive_own_messages : bool
        Also deliver this node's own frames to it (``is_rx=False``).
    bitrate, data_bitrate : float, optional
        python-can's timing arguments: when given, they must match the medium's timing
        (``bitrate`` a classic CAN medium's, both a CAN FD medium's); a mismatch is an error.
    fd : bool, optional
        python-can's CAN FD switch: when given, it must say whether the medium is CAN FD.

    Notes
    -----
    ``recv`` timeouts are wall-clock seconds, as everywhere in python-can; emulated time moves
    only through ``Medium.advance``. A single-threaded script advances the medium and then
    calls ``recv(timeout=0)``. (A medium that ``can.Bus(interface="rtemu")`` created follows
    the wall clock instead: :mod:`rtemu.bus.interface`.)
    """

    def __init__(
        self,
        channel: Any = None,
        can_filters: can.typechecking.CanFilters | None = None,
        *,
        medium: Any = None,
        node_name: str | None = None,
        receive_own_messages: bool = False,
        bitrate: float | None = None,
        data_bitrate: float | None = None,
        fd: bool | None = None,
        **kwargs: object,
    ) -> None:
        if medium is None:
            if channel is None:
                raise BusError("channel: expected the name of an rtemu medium, found None")
            medium = get_medium(str(channel))
        check_timing(medium, bitrate, data_bitrate, fd)
        self._medium = medium
        self.channel = medium.channel
        self.node_name = node_name if node_name is not None else f"node{next(_auto_names)}"
        self._receive_own = bool(receive_own_messages)
        self.channel_info = f"rtemu medium {self.channel!r}, node {self.node_name!r}"
        self._queue: deque[can.Message] = deque()
        self._cond = threading.Condition()
        self._waiting = 0
        self._filter_list: list[tuple[int, int, bool | None]] | None = None
        fd = isinstance(medium.timing, CanFdTiming)
        self._can_protocol = CanProtocol.CAN_FD if fd else CanProtocol.CAN_20
        medium._check_attach(self.node_name)  # fail before python-can marks the bus open
        super().__init__(channel=self.channel, can_filters=can_filters, **kwargs)
        medium._attach(self)

    # --- filters (applied by the medium at delivery) ---------------------------------------

    def _apply_filters(self, filters: can.typechecking.CanFilters | None) -> None:
        if not filters:
            self._filter_list = None
        else:
            self._filter_list = [
                (int(f["can_id"]), int(f["can_mask"]), f.get("extended")) for f in filters
            ]
        self._medium._routes_changed()

    @property
    def receive_own_messages(self) -> bool:
        """Whether this node also receives its own frames (``is_rx=False``)."""
        return self._receive_own

    @receive_own_messages.setter
    def receive_own_messages(self, value: bool) -> None:
        self._receive_own = bool(value)
        self._medium._routes_changed()

    def _accepts(self, msg: can.Message) -> bool:
        ident = msg.arbitration_id
        for can_id, mask, ext in self._filter_list or ():
            if ext is not None and ext != msg.is_extended_id:
                continue
            if (can_id ^ ident) & mask == 0:
                return True
        return False

    # --- python-can verbs ----------------------------------------------------------------

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue ``msg`` for transmission at the medium's current emulated time."""
        if self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info}: bus is shut down")
        self._medium._send(self, msg)

    def _wake(self) -> None:
        # The medium appended to the queue while a reader waits in recv(timeout > 0).
        with self._cond:
            self._cond.notify_all()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Return the next received frame, or None after ``timeout`` wall-clock seconds.

        Filters were applied at delivery, so a queued frame is returned at once (this fast path
        skips python-can's generic loop); otherwise python-can's ``recv`` waits.
        """
        if self._queue:
            return self._queue.popleft()
        if timeout == 0 and not self._is_shutdown:
            return None
        return super().recv(timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        queue = self._queue
        if queue:
            return queue.popleft(), True
        if self._is_shutdown:
            raise can.CanOperationError(f"{self.channel_info}: bus is shut down")
        if timeout is not None and timeout <= 0:
            return None, True
        # Wait (wall clock) for another thread to advance the medium.
        with self._cond:
            self._waiting += 1
            try:
                while not queue and not self._is_shutdown:
                    if not self._cond.wait(timeout):
                        break
            finally:
                self._waiting -= 1
        if queue:
            return queue.popleft(), True
        return None, True

    def flush_tx_buffer(self) -> None:
        """Discard this node's frames that have not started transmission."""
        self._medium._flush_node(self)

    def shutdown(self) -> None:
        """Leave the medium; queued received frames are discarded. Safe to call twice."""
        if self._is_shutdown:
            return
        super().shutdown()
        self._medium._detach(self)
        with self._cond:
            self._cond.notify_all()

    @property
    def medium(self) -> Any:
        """The :class:`~rtemu.bus.Medium` this node is attached to."""
        return self._medium


def timing_for(bitrate: float | None, data_bitrate: float | None,
               fd: bool | None = None) -> Any:
    """The timing model python-can's arguments name: ``bitrate`` classic CAN, ``bitrate`` and
    ``data_bitrate`` CAN FD, neither an ideal medium (frames take no time)."""
    if data_bitrate is not None and bitrate is None:
        raise BusError(f"data_bitrate={data_bitrate!r}: expected it with a bitrate (the "
                       f"arbitration phase's), found no bitrate")
    if fd and data_bitrate is None:
        raise BusError(f"fd=True: expected a data_bitrate too (the data phase's), found "
                       f"bitrate={bitrate!r} alone")
    if fd is False and data_bitrate is not None:
        raise BusError(f"fd=False with data_bitrate={data_bitrate!r}: a data bitrate is CAN FD's")
    if bitrate is None:
        return IdealTiming()
    try:
        if data_bitrate is None:
            return CanTiming(float(bitrate))
        return CanFdTiming(float(bitrate), float(data_bitrate))
    except (TypeError, ValueError) as exc:
        raise BusError(f"bitrate={bitrate!r} data_bitrate={data_bitrate!r}: {exc}") from None


def check_timing(medium: Any, bitrate: float | None, data_bitrate: float | None,
                 fd: bool | None = None) -> None:
    """Raise unless python-can's timing arguments (when given) describe ``medium``'s timing."""
    have = medium.timing
    if fd is not None and bool(fd) != isinstance(have, CanFdTiming):
        raise BusError(f"channel {medium.channel!r}: fd={fd!r}, but the medium's timing is "
                       f"{have!r}")
    if bitrate is None and data_bitrate is None:
        return
    want = timing_for(bitrate, data_bitrate, fd)
    same = type(want) is type(have) and all(
        float(getattr(want, k)) == float(getattr(have, k))
        for k in ("bitrate", "data_bitrate") if hasattr(want, k))
    if not same:
        raise BusError(f"channel {medium.channel!r}: the medium's timing is {have!r}, but "
                       f"bitrate={bitrate!r} data_bitrate={data_bitrate!r} ask for {want!r}")
