"""The python-can interface ``rtemu``: ``can.Bus(interface="rtemu", channel=NAME)`` joins the
emulated medium NAME, creating it on first use as python-can's ``virtual`` creates a channel.

A medium created this way has nobody to drive it, so it follows the wall clock: every ``send``
and ``recv`` of its nodes moves its emulated time to the wall time since its creation, and a
``recv`` with a timeout sleeps until the next frame completes. It closes when its last node
leaves. A medium opened with ``rtemu.bus.Medium`` (the engine's) moves only by ``advance``.
"""

from __future__ import annotations

import threading
import time
import weakref
from typing import Any

import can

from rtemu.bus._medium_base import _MEDIA, _MEDIA_LOCK, NEVER, _copy_frame, open_media
from rtemu.bus.medium import Medium
from rtemu.bus.node import RtemuBus as _NodeBus
from rtemu.bus.node import timing_for

_CREATE_LOCK = threading.Lock()
_CLOCKS: weakref.WeakKeyDictionary[Medium, WallClock] = weakref.WeakKeyDictionary()


class WallClock:
    """Moves a medium's emulated time along the wall clock (``time.monotonic_ns``).

    Parameters
    ----------
    medium : Medium
        The medium; its emulated 0 is now.

    Attributes
    ----------
    epoch : float
        ``time.time()`` at emulated 0: a received frame's timestamp is ``epoch`` plus its
        emulated completion instant, a wall time like python-can's other interfaces give.
    """

    def __init__(self, medium: Medium) -> None:
        self.medium = medium
        self.t0 = time.monotonic_ns()
        self.epoch = time.time()
        self.changed = threading.Condition()
        self.generation = 0  # counts sends and deliveries: a sleeping reader re-plans on change

    def sync(self) -> None:
        """Advance the medium to the wall time since its creation, delivering what finished."""
        medium = self.medium
        with medium._lock:
            if medium.closed:
                return
            t = time.monotonic_ns() - self.t0
            finished = medium.advance(t if t > medium.now_ns else medium.now_ns)
        if finished:
            self.bump()

    def bump(self) -> None:
        """Wake the readers waiting for a change (a frame queued or delivered, a node left)."""
        with self.changed:
            self.generation += 1
            self.changed.notify_all()


class RtemuBus(_NodeBus):
    """python-can's ``rtemu`` interface: a node on the medium named ``channel``.

    Parameters
    ----------
    channel : str
        Name of the medium; created if no medium of that name is open.
    bitrate, data_bitrate : float, optional
        Timing of a medium created here: ``bitrate`` gives classic CAN (``CanTiming``), both
        give CAN FD (``CanFdTiming``), neither an ideal medium (``IdealTiming``). When the
        medium exists they must match its timing. ``fd`` (python-can's switch), when given,
        must agree: ``fd=True`` needs ``data_bitrate``.
    **kwargs
        As :class:`rtemu.bus.node.RtemuBus` (``node_name``, ``receive_own_messages``,
        ``can_filters``, ``medium``).

    Examples
    --------
    >>> import can
    >>> with can.Bus(interface="rtemu", channel="doc-auto", bitrate=500_000) as a, \\
    ...         can.Bus(interface="rtemu", channel="doc-auto") as b:
    ...     a.send(can.Message(arbitration_id=0x123, is_extended_id=False, data=b"hi"))
    ...     b.recv(timeout=1.0).data
    bytearray(b'hi')
    """

    def __init__(self, channel: Any = None, can_filters: can.typechecking.CanFilters | None = None,
                 *, medium: Any = None, bitrate: float | None = None,
                 data_bitrate: float | None = None, fd: bool | None = None,
                 **kwargs: Any) -> None:
        created = False
        with _CREATE_LOCK:
            if medium is None and channel is not None:
                with _MEDIA_LOCK:
                    medium = _MEDIA.get(str(channel))
                if medium is None:
                    # one-second load windows: a script may run for hours
                    medium = Medium(timing_for(bitrate, data_bitrate, fd),
                                    channel=str(channel), stats_window_ns=1_000_000_000)
                    _CLOCKS[medium] = WallClock(medium)
                    created = True
            try:
                super().__init__(channel, can_filters, medium=medium, bitrate=bitrate,
                                 data_bitrate=data_bitrate, fd=fd, **kwargs)
            except BaseException:
                if created:
                    medium.close()
                raise
        self._clock = _CLOCKS.get(self._medium)

    @property
    def follows_wall_clock(self) -> bool:
        """True on a medium this interface created (its time follows the wall clock)."""
        return self._clock is not None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue ``msg``; on a wall-clock medium at the current wall instant."""
        clock = self._clock
        if clock is None:
            return super().send(msg, timeout)
        clock.sync()
        super().send(msg, timeout)
        clock.sync()  # on an ideal medium the frame is complete already
        clock.bump()  # a reader sleeping until the next completion re-plans
        return None

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next received frame, or None after ``timeout`` seconds (wall clock).

        On a wall-clock medium this moves the medium along while it waits.
        """
        clock = self._clock
        if clock is None:
            return super().recv(timeout)
        deadline = None if timeout is None else time.monotonic_ns() + int(timeout * 1e9)
        queue = self._queue
        while True:
            seen = clock.generation
            clock.sync()
            if queue:
                msg = queue.popleft()
                return _copy_frame(msg, msg.channel, msg.timestamp + clock.epoch, msg.is_rx)
            if self._is_shutdown:
                raise can.CanOperationError(f"{self.channel_info}: bus is shut down")
            now = time.monotonic_ns()
            if deadline is not None and now >= deadline:
                return None
            wake = deadline
            due = self._medium.next_ns
            if due != NEVER:
                at = clock.t0 + due
                wake = at if wake is None or at < wake else wake
            with clock.changed:
                if clock.generation == seen:  # nothing happened since this loop looked
                    clock.changed.wait(None if wake is None else max(0, wake - now) / 1e9)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._clock is None:
            return super()._recv_internal(timeout)
        return self.recv(timeout), True

    def shutdown(self) -> None:
        """Leave the medium; a medium this interface created closes with its last node."""
        if self._is_shutdown:
            return
        super().shutdown()
        clock = self._clock
        if clock is not None:
            with _CREATE_LOCK:
                medium = self._medium
                if not medium.nodes and not medium.closed:
                    medium.close()
            clock.bump()

    @staticmethod
    def _detect_available_configs() -> list[dict[str, Any]]:
        return [{"interface": "rtemu", "channel": m.channel} for m in open_media()]
