"""The emulated medium: arbitration, non-preemptive transmission and delivery in emulated time.

One :class:`Medium` per channel name; nodes join it as python-can buses
(:mod:`rtemu.bus.node`, :mod:`rtemu.bus.interface`).
Nothing moves unless :meth:`Medium.advance` is called (by the engine or a script).
"""

from __future__ import annotations

import heapq
import threading
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

import can
import numpy as np

# re-exported: Delivery, get_medium, open_media, NEVER, JOURNAL_FIELDS
from rtemu.bus._medium_base import (
    _MEDIA,
    _MEDIA_LOCK,
    JOURNAL_FIELDS,
    NEVER,
    Delivery,
    _arbitration_key,
    _copy_frame,
    _journal_fields,
    _put,
    get_medium,
    open_media,
)

__all__ = ["JOURNAL_FIELDS", "NEVER", "Delivery", "Medium", "get_medium", "open_media"]
from rtemu.bus.frame import check_identifier
from rtemu.bus.node import RtemuBus
from rtemu.bus.stats import FOLD_EVERY, StatsCollector
from rtemu.errors import BusError, InputError

if TYPE_CHECKING:
    from rtemu.bus.stats import BusStats
    from rtemu.bus.timing import TimingModel


class Medium:
    """A shared CAN (or backplane) medium driven by emulated time.

    Parameters
    ----------
    timing : TimingModel
        ``CanTiming``, ``CanFdTiming``, ``BackplaneTiming`` or ``IdealTiming``.
    channel : str
        Name under which ``can.Bus(interface="rtemu", channel=...)`` finds this medium.
    seed : int
        Seed of the fault-injection generator (``numpy.random.default_rng``).
    drop_prob : float
        Probability that a transmitted frame reaches no receiver (it still uses the medium).
    error_prob : float
        Probability that a transmission attempt is destroyed by a bit error: the medium is busy
        up to the bit in error plus an error frame, then the frame re-enters arbitration.
    stats_window_ns : int
        Width of the windows over which bus load is reported.

    Examples
    --------
    >>> import can
    >>> from rtemu.bus import CanTiming
    >>> with Medium(CanTiming(1_000_000), channel="doc") as medium:
    ...     a, b, rx = medium.bus("A"), medium.bus("B"), medium.bus("RX")
    ...     a.send(can.Message(arbitration_id=0x30, is_extended_id=False, data=bytes(8)))
    ...     b.send(can.Message(arbitration_id=0x10, is_extended_id=False, data=bytes(1)))
    ...     medium.advance(1_000_000)
    ...     [(m.arbitration_id, round(m.timestamp * 1e6)) for m in (rx.recv(0), rx.recv(0))]
    2
    [(16, 65), (48, 200)]
    """

    def __init__(
        self,
        timing: TimingModel,
        *,
        channel: str = "rtemu0",
        seed: int = 0,
        drop_prob: float = 0.0,
        error_prob: float = 0.0,
        stats_window_ns: int = 1_000_000,
    ) -> None:
        for name, p, top in (("drop_prob", drop_prob, 1.0), ("error_prob", error_prob, 0.999)):
            if not (isinstance(p, (int, float)) and 0.0 <= p <= top):
                raise InputError(f"{name}: expected a probability in [0, {top}], found {p!r}")
        if not hasattr(timing, "frame_ns") or not hasattr(timing, "arbitration"):
            raise InputError(f"timing: expected a timing model with frame_ns(), found {timing!r}")
        if not isinstance(channel, str) or not channel:
            raise InputError(f"channel: expected a non-empty string, found {channel!r}")
        self.timing = timing
        self.channel = channel
        self.seed = seed
        self.drop_prob = float(drop_prob)
        self._error_prob = float(error_prob)
        self.now_ns = 0
        self._rng = np.random.default_rng(seed)
        self._fifo = timing.arbitration == "fifo"
        self._frame_ns = timing.frame_ns
        # heap of (key, seq, msg, sender_bus, queued_ns, dur, attempts)
        self._pending: list[tuple] = []
        self._seq = 0
        self._flight: tuple | None = None  # (entry, start_ns, end_ns, failed)
        self._idle_at = 0  # end of the last attempt (arbitration path)
        # First come, first served and no bit errors: every frame's transmission is known when
        # it is queued (it starts when the frame queued before it ends, or at once), so the
        # frames are planned at send time, (end, start, msg, sender_bus, queued_ns, dur) in
        # order, instead of going through the arbitration heap (None: arbitration by
        # identifier, or errors that retransmit). A new frame starts at the end of the last
        # one planned, or now: every frame that finished ended by now.
        self._plan: deque[tuple] | None = deque() if self._fifo and not error_prob else None
        #: When the frame in flight, or else the next winner, completes (``next_completion_ns``
        #: as an attribute, :data:`NEVER` when idle), kept current by every send and advance:
        #: the engine reads it once per event instead of scheduling an event per frame.
        self.next_ns = NEVER
        self._nodes: list[RtemuBus] = []
        # (identifier, extended, sender) -> ((bus, is_rx), ...): who receives such a frame.
        # Filters and attachments change rarely, frames every few microseconds: the receivers
        # are worked out once per identifier and sender and dropped on any change.
        self._routes: dict[tuple, tuple] = {}
        self._listeners: list[Callable[[Delivery], None]] = []
        self._taps: list[Callable[..., None]] = []
        self._journal: list[tuple] = []
        self._readers: list[Callable[[list], None]] = []
        self._journal_every = FOLD_EVERY
        self._ready: list[RtemuBus] | None = None
        self._closers: list[Callable[[], None]] = []
        self._logs: list = []
        self._lock = threading.RLock()
        self._stats = StatsCollector(stats_window_ns)
        self._stats_pending = self._stats.pending  # one append per frame, folded in bulk
        self._closed = False
        with _MEDIA_LOCK:
            if channel in _MEDIA:
                raise BusError(
                    f"channel: a medium named {channel!r} is already open; close it first"
                )
            _MEDIA[channel] = self

    @property
    def error_prob(self) -> float:
        """Probability that a transmission attempt is destroyed by a bit error (fixed at
        construction: without errors, first-come-first-served frames are planned when sent)."""
        return self._error_prob

    # --- nodes ---------------------------------------------------------------------------

    def bus(self, node_name: str, **kwargs: object) -> RtemuBus:
        """Attach a node: return a python-can bus (``RtemuBus``) on this medium.

        ``kwargs`` are python-can bus arguments (``receive_own_messages``, ``can_filters``).
        """
        return RtemuBus(self.channel, medium=self, node_name=node_name, **kwargs)

    @property
    def nodes(self) -> list[str]:
        """Names of the attached nodes, in attach order."""
        return [b.node_name for b in self._nodes]

    def _check_attach(self, node_name: str) -> None:
        if self._closed:
            raise BusError(f"channel: medium {self.channel!r} is closed")
        if any(b.node_name == node_name for b in self._nodes):
            raise BusError(
                f"node_name: {node_name!r} is already attached to medium {self.channel!r}"
            )

    def _attach(self, bus: RtemuBus) -> None:
        with self._lock:
            self._check_attach(bus.node_name)
            self._nodes.append(bus)
            self._routes.clear()

    def _detach(self, bus: RtemuBus) -> None:
        with self._lock:
            if bus in self._nodes:
                self._nodes.remove(bus)
            self._routes.clear()

    def _routes_changed(self) -> None:
        # a node's filters or receive_own_messages changed
        self._routes.clear()

    def _receivers(self, msg: can.Message, sender: RtemuBus) -> tuple:
        out = []
        for bus in self._nodes:
            if bus is sender and not bus.receive_own_messages:
                continue
            if bus._filter_list is not None and not bus._accepts(msg):
                continue
            out.append((bus, bus is not sender))
        # the last receiver that is not the sender takes the medium's own snapshot (it is
        # exactly the copy it would get); the others get copies
        taker = None
        for i in range(len(out) - 1, -1, -1):
            if out[i][1]:
                taker = out.pop(i)[0]
                break
        route = (tuple(out), taker)
        self._routes[(msg.arbitration_id, msg.is_extended_id, sender)] = route
        return route

    def add_listener(self, fn: Callable[[Delivery], None]) -> None:
        """Call ``fn(delivery)`` for every frame that finishes (dropped ones included)."""
        self._listeners.append(fn)

    def add_tap(self, fn: Callable[..., None]) -> None:
        """Call ``fn(msg, sender, queued_ns, start_ns, end_ns, attempts, dropped)`` for every
        frame that finishes (dropped ones included), before the listeners.

        A listener without the :class:`Delivery` record (``sender`` is the node name): the
        same fields as positional arguments, for a writer that sees every frame as it comes
        (the engine's trace), where one object per frame costs more than its work (a writer
        that can take frames in batches reads :meth:`add_journal`, cheaper still).
        """
        self._taps.append(fn)

    def add_journal(self, fn: Callable[[list], None], every: int = FOLD_EVERY) -> None:
        """Call ``fn(records)`` with the finished frames (dropped ones included) in bulk.

        A record is ``(fields, data, sender, queued_ns, start_ns, end_ns, attempts, dropped)``:
        ``fields`` the frame's :data:`JOURNAL_FIELDS` values, ``data`` its payload as bytes,
        ``sender`` the node name; the frame was received on this medium's channel
        (``is_rx``) at ``end_ns / 1e9`` seconds. Nothing in a record refers to a message a
        node holds. The readers get the same list, in completion order, once at least
        ``every`` records wait (the smallest ``every`` of the readers), and at
        :meth:`flush` and :meth:`close`: a writer that sees every frame costs one tuple per
        frame here instead of a call, and does its work over the batch.
        """
        with self._lock:
            self._readers.append(fn)
            self._journal_every = min(self._journal_every, max(1, int(every)))

    def _drain_journal(self) -> None:
        with self._lock:
            records = self._journal
            if records:
                self._journal = []
                for fn in self._readers:
                    fn(records)

    def watch_ready(self) -> list[RtemuBus]:
        """Start keeping the list of node buses that have frames waiting; return it.

        A bus is appended when a delivery finds its receive queue empty, so each appears once
        until its owner has read its queue dry; the owner (the engine) reads and clears the
        list after each :meth:`advance`. The engine learns whom to wake this way, at the cost of
        one test per delivery, instead of working it out from a listener per frame.
        """
        if self._ready is None:
            self._ready = []
        return self._ready

    def _add_closer(self, fn: Callable[[], None]) -> None:
        self._closers.append(fn)

    # --- transmit path -------------------------------------------------------------------

    def _send(self, bus: RtemuBus, msg: can.Message) -> None:
        # Called by RtemuBus.send: queue a snapshot of msg at the current emulated time.
        dur = self._frame_ns(msg)  # validates the payload for this timing model
        if not 0 <= msg.arbitration_id <= (0x1FFFFFFF if msg.is_extended_id else 0x7FF):
            check_identifier(msg)
        copy = _copy_frame(msg, self.channel, 0.0, True)
        with self._lock:
            plan = self._plan
            if plan is not None:
                now = self.now_ns
                start = plan[-1][0] if plan else now
                if start < now:
                    start = now
                end = start + dur
                plan.append((end, start, copy, bus, now, dur))
                if len(plan) == 1:
                    self.next_ns = end
                return
            seq = self._seq = self._seq + 1
            key = seq if self._fifo else _arbitration_key(copy)
            heapq.heappush(self._pending, (key, seq, copy, bus, self.now_ns, dur, 1))
            if self._flight is None:  # idle: the new frame may be the next winner
                self._update_next()

    def _update_next(self) -> None:
        # next_ns from the state (call with the lock held, after every change of the frame in
        # flight, the queue or the clock that can move it)
        flight = self._flight
        if flight is not None:
            self.next_ns = flight[2]
        elif self._pending:
            idle = self._idle_at
            now = self.now_ns
            self.next_ns = (idle if idle > now else now) + self._pending[0][5]
        else:
            self.next_ns = NEVER

    def _flush_node(self, bus: RtemuBus) -> None:
        with self._lock:
            # in place: an advance that is delivering (a listener flushing) holds the queue
            if self._plan is None:
                pending = self._pending
                pending[:] = [e for e in pending if e[3] is not bus]
                heapq.heapify(pending)
                self._update_next()
                return
            # the frame in transmission (started before now) stays; the later ones move up
            now = self.now_ns
            tail = now
            plan = self._plan
            kept = []
            for entry in plan:
                end, start, msg, sender, queued, dur = entry
                if start < now:
                    kept.append(entry)
                    tail = end
                elif sender is not bus:
                    end = (tail if tail > now else now) + dur
                    kept.append((end, end - dur, msg, sender, queued, dur))
                    tail = end
            plan.clear()
            plan.extend(kept)
            self.next_ns = plan[0][0] if plan else NEVER

    def next_completion_ns(self) -> int | None:
        """When the frame in flight, or else the frame that wins the next arbitration, completes
        if nothing else is queued (a later bit error may postpone it); None when idle."""
        due = self.next_ns  # kept current by every send and advance
        return None if due == NEVER else due

    def next_frame(self) -> can.Message | None:
        """The frame that completes at :attr:`next_ns`: the one in flight, else the next
        winner (or first planned frame); None when idle."""
        plan = self._plan
        if plan is not None:
            return plan[0][2] if plan else None
        if self._flight is not None:
            return self._flight[0][2]
        return self._pending[0][2] if self._pending else None

    def advance(self, t_ns: int) -> int:
        """Move emulated time to ``t_ns`` and deliver every frame that completes up to it.

        Returns the number of frames that finished (dropped ones included).
        """
        if t_ns < self.now_ns:
            raise InputError(f"t_ns: cannot move time back from {self.now_ns} to {t_ns}")
        if self._closed:
            raise BusError(f"medium {self.channel!r} is closed")
        with self._lock:
            plan = self._plan
            if plan is not None:  # planned frames: deliver those that end by t_ns, in order
                if self.next_ns > t_ns:  # the first planned end (NEVER when none)
                    self.now_ns = t_ns  # only the clock moves (most calls)
                    return 0
                finished = 0
                while plan and plan[0][0] <= t_ns:
                    end, start, msg, sender, queued, _ = plan.popleft()
                    self.now_ns = end
                    self._deliver(msg, sender, queued, start, end, 1)
                    finished += 1
                self.now_ns = t_ns
                self.next_ns = plan[0][0] if plan else NEVER
                return finished
            # nothing can finish or start before t_ns: only the clock moves (most calls)
            flight = self._flight
            if flight is not None:
                if flight[2] > t_ns:
                    self.now_ns = t_ns
                    return 0
            elif not self._pending:
                self.now_ns = t_ns
                return 0
            finished = 0
            pending = self._pending
            while True:
                flight = self._flight
                if flight is None:
                    if not pending:
                        break
                    start = self._idle_at if self._idle_at > self.now_ns else self.now_ns
                    head = pending[0]
                    # Commit arbitration only once no other frame can still join it: strictly
                    # before t_ns, or at t_ns for a zero-length frame.
                    if start > t_ns or (start == t_ns and head[5] > 0):
                        break
                    heapq.heappop(pending)
                    flight = self._start(head, start)
                if flight[2] > t_ns:
                    break
                self._flight = None
                end = flight[2]
                self._idle_at = end
                self.now_ns = end
                self._finish(flight)
                finished += 1 if not flight[3] else 0
            self.now_ns = t_ns
            self._update_next()
        return finished

    def _start(self, entry: tuple, start: int) -> tuple:
        dur = entry[5]
        failed = False
        if self._error_prob and self._rng.random() < self._error_prob:
            failed = True
            dur = self.timing.error_ns(entry[2], float(self._rng.random()))
        flight = (entry, start, start + dur, failed)
        self._flight = flight
        return flight

    def _finish(self, flight: tuple) -> None:
        entry, start, end, failed = flight
        key, seq, msg, sender, queued, dur, attempts = entry  # one unpack beats three indexes
        if failed:
            self._stats.error(start, end)
            heapq.heappush(self._pending, (key, seq, msg, sender, queued, dur, attempts + 1))
            return
        self._deliver(msg, sender, queued, start, end, attempts)

    def _deliver(self, msg: can.Message, sender: RtemuBus, queued: int, start: int, end: int,
                 attempts: int) -> None:
        # a frame completed: to its receivers (unless dropped), the statistics, taps, listeners
        drop = self.drop_prob
        dropped = drop > 0.0 and self._rng.random() < drop
        stamp = end / 1e9
        msg.timestamp = stamp
        if not dropped:
            route = self._routes.get((msg.arbitration_id, msg.is_extended_id, sender))
            if route is None:
                route = self._receivers(msg, sender)
            copies, taker = route
            ready = self._ready
            channel = msg.channel
            # every receiver gets its own Message (as from a real driver); the taker the
            # medium's snapshot itself
            for bus, is_rx in copies:
                _put(bus, _copy_frame(msg, channel, stamp, is_rx), ready)
            if taker is not None:
                _put(taker, msg, ready)
        stats = self._stats_pending
        stats.append((msg.arbitration_id, queued, start, end, dropped))
        if len(stats) >= FOLD_EVERY:
            # one frame at a time on the medium: nothing reported later starts before this
            # frame did, so the load windows before it are final (bounded history)
            self._stats.settle(start)
        if self._readers:
            journal = self._journal
            journal.append((_journal_fields(msg), bytes(msg.data), sender.node_name, queued,
                            start, end, attempts, dropped))
            if len(journal) >= self._journal_every:
                self._drain_journal()
        taps = self._taps
        if taps:
            node = sender.node_name
            for fn in taps:
                fn(msg, node, queued, start, end, attempts, dropped)
        if self._listeners:
            record = Delivery(msg, sender.node_name, queued, start, end, attempts, dropped)
            for fn in self._listeners:
                fn(record)

    def deliver_external(self, msg: can.Message, sender: object, t_ns: int) -> None:
        """Deliver a frame that came from outside the medium (a live run's real bus) at
        ``t_ns``, as if its transmission had just ended: no arbitration, no bus time.

        The frames that complete by ``t_ns`` are delivered first. ``sender`` stands for the
        outside nodes: any object with a ``node_name`` (it receives nothing).
        """
        self.advance(t_ns)
        with self._lock:
            self._deliver(_copy_frame(msg, self.channel, 0.0, True), sender, t_ns, t_ns, t_ns,
                          1)

    def advance_until_idle(self, limit_ns: int | None = None) -> int:
        """Advance until nothing is queued or in flight (or ``limit_ns``); return frames done."""
        done = 0
        while True:
            nxt = self.next_completion_ns()
            if nxt is None or (limit_ns is not None and nxt > limit_ns):
                break
            done += self.advance(nxt)
        return done

    # --- outputs -------------------------------------------------------------------------

    def stats(self) -> BusStats:
        """Bus load per window, per-identifier counts, worst queuing delay so far."""
        return self._stats.snapshot(self.now_ns)

    def log_to(self, path: str, *, gate: Callable | None = None, **kwargs: object) -> None:
        """Write every delivered frame to ``path`` through python-can's writer for its suffix
        (``.log`` candump format by default, ``.asc``, ``.blf``), emulated timestamps.

        ``gate(reader)``, when given, makes the journal reader that stands before the log's
        own (``reader``): it passes on the records it keeps, and its ``finish()`` runs before
        the log closes (the run's ``--frames misses``)."""
        from rtemu.bus.log import FrameLog

        log = FrameLog(path, channel=self.channel, **kwargs)
        if gate is None:
            self.add_journal(log.records, every=log.flush_every)
            self._add_closer(log.close)
        else:  # a reader between the journal and the log (it hands frames on as it likes)
            gated = gate(log.records)
            self.add_journal(gated, every=log.flush_every)
            self._add_closer(lambda: (gated.finish(), log.close()))
        self._logs.append(log)

    def flush(self) -> None:
        """Hand the journal to its readers, then push every log's buffered frames to its file
        (text formats; BLF on close)."""
        self._drain_journal()
        for log in self._logs:
            log.flush()

    def mirror_to(self, interface: str, channel: object, **kwargs: object) -> None:
        """Copy every delivered frame onto another python-can bus; fails now if it cannot open."""
        from rtemu.bus.mirror import Mirror

        mirror = Mirror(interface, channel, **kwargs)
        self.add_listener(mirror)
        self._add_closer(mirror.close)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

    def close(self) -> None:
        """Shut down every node bus, flush and close logs and mirrors, free the channel name."""
        if self._closed:
            return
        self._closed = True
        for bus in list(self._nodes):
            bus.shutdown()
        errors = []
        try:
            self._drain_journal()  # before the closers close the readers' files
        except Exception as exc:
            errors.append(exc)
        for fn in self._closers:
            try:
                fn()
            except Exception as exc:  # close everything even if one closer fails
                errors.append(exc)
        with _MEDIA_LOCK:
            if _MEDIA.get(self.channel) is self:
                del _MEDIA[self.channel]
        if errors:
            raise BusError(f"medium {self.channel!r}: closing failed: {errors[0]}") from errors[0]

    def __enter__(self) -> Medium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Medium({self.timing!r}, channel={self.channel!r}, now_ns={self.now_ns})"
