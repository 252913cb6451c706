"""The discrete-event core: an integer-nanosecond clock over a heap of scheduled callbacks.

A handful of verbs (``now``, ``schedule``, ``peek``, ``step``, ``run(until=)``) in the manner of
SimPy's ``Environment``. The heap holds ``(time_ns, priority, seq, callback)``; ``seq`` breaks
every tie, so the order of events, and hence a whole run, is deterministic.
"""

from __future__ import annotations

from collections.abc import Callable
from heapq import heappop, heappush
from itertools import count

from rtemu.errors import InputError

#: Event priorities at one instant: lower runs first. Frame deliveries come before the
#: sampling instant so that a frame finishing exactly at t_k is seen by the cycle at t_k;
#: job finishes come before new job starts so a processor frees up before it is reused.
PRIO_BUS = 0
PRIO_FINISH = 1
PRIO_SAMPLE = 2
PRIO_RELEASE = 3
PRIO_START = 4
PRIO_LATE = 9

Callback = Callable[[], None]

#: ``next_ns`` of an event source with nothing due (later than any emulated instant).
NEVER = 1 << 62


class EmptySchedule(Exception):
    """Raised by :meth:`Environment.step` when no event is left."""


class Environment:
    """Emulated time and the queue of pending events.

    Parameters
    ----------
    initial_ns : int, optional
        Start time in nanoseconds (0).

    Notes
    -----
    Time never goes backwards and never reads a wall clock; a callback may schedule further
    events at ``now`` or later.
    """

    __slots__ = ("_next_seq", "_now", "_queue")

    def __init__(self, initial_ns: int = 0) -> None:
        if isinstance(initial_ns, bool) or not isinstance(initial_ns, int):
            raise InputError(f"initial_ns must be an int number of ns, got {initial_ns!r}")
        self._now = initial_ns
        self._queue: list[tuple[int, int, int, Callback]] = []
        self._next_seq = count().__next__  # the tie-breaking sequence number of each event

    @property
    def now(self) -> int:
        """The current emulated time in nanoseconds."""
        return self._now

    def schedule(self, time_ns: int, priority: int, callback: Callback) -> None:
        """Schedule ``callback()`` at ``time_ns`` (>= now); ties run by priority, then FIFO."""
        if time_ns < self._now:
            raise InputError(
                f"cannot schedule an event in the past: time_ns={time_ns} < now={self._now}"
            )
        heappush(self._queue, (time_ns, priority, self._next_seq(), callback))

    def peek(self) -> int | None:
        """Time of the next event, or None when the queue is empty."""
        return self._queue[0][0] if self._queue else None

    def step(self) -> None:
        """Advance to the next event and run it; raise :class:`EmptySchedule` when none is left."""
        try:
            time_ns, _, _, callback = heappop(self._queue)
        except IndexError:
            raise EmptySchedule() from None
        self._now = time_ns
        callback()

    def run(self, until: int | None = None, source: object | None = None,
            fire: Callback | None = None) -> None:
        """Run events until the queue is empty or, with ``until``, up to (excluding) that time.

        With ``until`` the clock ends at exactly ``until`` even if no event falls there.

        ``source`` is an event source outside the heap: an object whose ``next_ns`` attribute
        is the instant it is next due (:data:`NEVER` when nothing is), kept current by the
        source itself; ``fire()`` is called at that instant, ahead of every heap event of the
        same instant (as if it had priority :data:`PRIO_BUS`). The bus medium is one: it
        finishes a frame every few microseconds, and reading one attribute per event costs
        far less than a heap entry per frame.
        """
        if until is not None and until < self._now:
            raise InputError(f"until={until} lies before now={self._now}")
        queue = self._queue
        pop = heappop
        limit = NEVER if until is None else until
        if source is None:
            # Inlined step(): this loop runs once per event, tens of thousands of times a run.
            while queue and queue[0][0] < limit:
                time_ns, _, _, callback = pop(queue)
                self._now = time_ns
                callback()
        else:
            while True:
                due = source.next_ns
                # a heap event when one is due strictly first (the source wins a tie: PRIO_BUS
                # is the lowest), else the source
                if queue and (head := queue[0])[0] < due:
                    if head[0] >= limit:
                        break
                    pop(queue)
                    self._now = head[0]
                    head[3]()
                else:
                    if due >= limit:
                        break
                    if due > self._now:
                        self._now = due
                    fire()
        if until is not None:
            self._now = until
