"""Wall-clock pacing: the same engine, with each event held back until its wall-clock instant.

A thin layer in the manner of SimPy's ``rt.py`` over :class:`~rtemu.engine.core.Environment`.
``factor`` is wall seconds per emulated second. Each event waits in a deadline loop (sleep, then
spin the last tens of microseconds), or, where the run says which events must be on time
(:meth:`RealtimeEnvironment.set_precise`), only those do and the others may run a little
early; while it waits, frames from a real bus (an *inbox*, any python-can bus) are taken in at
their wall arrival instant. Lateness and falling behind are recorded; ``strict`` ends the run
with :class:`FellBehind`.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from rtemu.engine.core import NEVER, PRIO_BUS, PRIO_SAMPLE, EmptySchedule, Environment
from rtemu.errors import InputError, RtemuError

_now_ns = time.monotonic_ns

#: The deadline loop spins (instead of sleeping) for this long before an event is due. On this
#: 2-core machine (`bench/bench_live.py --deadline-loop 2000 --spin-us N`, load 2.9) 300 us and
#: 150 us gave the same lateness (p50 1.5-1.6 us) for 191 and 81 us of CPU per 1 ms; 80 us let
#: the sleep's overshoot through (p50 29 us) until the pacing thread's timer slack went from
#: Linux's default 50 us to 1 ns (:func:`fine_timer_slack`): then 80 us gave p50 1.1 us, p99
#: 3.7 us for 68 us of CPU per 1 ms, against 91 us at 150 us (load 0.6). A live controller
#: waits for about ten events a cycle: the CPU a spin costs is the other live process's.
SPIN_NS = 80_000
#: Behind the wall clock, the real bus is still read this often (wall ns): its frames wait
#: in the heap for their instants rather than in a sender's socket queue, which may fill.
POLL_NS = 1_000_000
#: An event that needs no exact wall instant may run this long (wall ns) before it: waits,
#: each a system call or two, then cover a run of events close together (a live controller's
#: chain of jobs and frames between its local nodes) rather than one each.
AHEAD_NS = 200_000
#: A wait with more than this to spare (wall ns) first runs the idle hook
#: (:meth:`RealtimeEnvironment.set_idle`).
IDLE_NS = 200_000
#: A frame whose timestamp is older than this when read (or lies ahead) is taken to be on
#: another clock than ``time.time()``: it counts as arrived when read.
MAX_AGE_NS = 1_000_000_000


def fine_timer_slack() -> bool:
    """Let the calling thread's sleeps end on time: Linux lets a timed wait (``select``,
    ``nanosleep``) end up to the thread's timer slack late, 50 us by default; this sets it to
    1 ns (``prctl(PR_SET_TIMERSLACK)``). Returns False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        return ctypes.CDLL(None).prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


_PR_SET_TIMERSLACK = 29


class FellBehind(RtemuError, RuntimeError):
    """The emulation could not keep up with the wall clock in strict live mode."""


class Lateness:
    """A distribution of lateness values (ns) in flat memory: 1 us bins up to 10 ms, the
    exact maximum, and a count beyond the bins.

    Attributes
    ----------
    count : int
        Values recorded.
    max_ns : int or None
        Largest value (None when none).
    """

    __slots__ = ("_bins", "count", "max_ns")

    BIN_NS = 1000
    N_BINS = 10_000

    def __init__(self) -> None:
        # a list, not an array: one value is recorded per event, and a list item's
        # increment costs a tenth of a numpy element's
        self._bins = [0] * (self.N_BINS + 1)
        self.count = 0
        self.max_ns: int | None = None

    def add(self, ns: int) -> None:
        """Record one value (negative values count as 0)."""
        b = ns // 1000  # BIN_NS
        if not 0 <= b < 10_000:  # N_BINS
            b = 0 if b < 0 else self.N_BINS
        self._bins[b] += 1
        self.count += 1
        if self.max_ns is None or ns > self.max_ns:
            self.max_ns = ns

    def quantile_ns(self, q: float) -> int | None:
        """The ``q`` quantile (0..1), to the bin's upper edge (None when empty; the maximum
        when it falls beyond the bins)."""
        if not self.count:
            return None
        rank = max(1, int(np.ceil(q * self.count)))
        b = int(np.searchsorted(np.cumsum(np.array(self._bins)), rank))
        if b >= self.N_BINS:
            return self.max_ns
        return min((b + 1) * self.BIN_NS, self.max_ns)

    def over(self, ns: int) -> int:
        """How many values exceeded ``ns`` (to the bin: those in later bins)."""
        return sum(self._bins[min(self.N_BINS, max(0, ns // self.BIN_NS + 1)):])

    def as_dict(self) -> dict[str, int | None]:
        """``{"count", "p50_ns", "p99_ns", "max_ns"}``."""
        return {"count": self.count, "p50_ns": self.quantile_ns(0.5),
                "p99_ns": self.quantile_ns(0.99), "max_ns": self.max_ns}


class _NoSource:
    next_ns = NEVER


class RealtimeEnvironment(Environment):
    """An :class:`Environment` paced against the wall clock.

    Parameters
    ----------
    initial_ns : int
        Start time in emulated nanoseconds.
    factor : float
        Wall seconds per emulated second (1.0 = real time, 2.0 = half speed).
    strict : bool
        Raise :class:`FellBehind` when an event runs more than ``slack_ns`` late.
    slack_ns : int
        Wall lateness of an event beyond which the run counts as behind the wall clock.
    cycle_ns : int
        Sampling period (emulated): the behind events are also counted by the cycles they fall in.
    spin_ns : int
        How long before an event that must be on time (a sampling instant, a frame going onto
        the real bus: :meth:`set_precise`) the loop stops sleeping and spins.
    ahead_ns : int
        How far ahead of its wall instant any other event may run: local work done a
        little early (the emulated instants stay exact). A frame from the inbox that
        arrives meanwhile enters at the run's current instant, up to about this much after
        its arrival; such entries are counted in :attr:`entered_late`.

    Attributes
    ----------
    lateness : Lateness
        Wall lateness of every event against its instant.
    behind_count, behind_cycles : int
        Events that ran more than ``slack_ns`` late, and the cycles they fell in.
    behind_ns : int
        Worst lag of the wall clock behind the schedule (wall ns).
    entered_late : Lateness
        Frames from the inbox that entered the emulation after their arrival instant, and
        how much after it (emulated ns).
    """

    __slots__ = ("_ahead_ns", "_behind_cycle", "_cycle_ns", "_exact_prio", "_factor", "_idle",
                 "_inbox", "_on_frame", "_polled", "_precise", "_slack_ns", "_spin_ns", "_strict",
                 "_wall0", "behind_count", "behind_cycles", "behind_ns", "entered_late",
                 "last_lag_ns", "lateness")

    def __init__(
        self,
        initial_ns: int = 0,
        *,
        factor: float = 1.0,
        strict: bool = False,
        slack_ns: int = 250_000,
        cycle_ns: int = 1_000_000,
        spin_ns: int = SPIN_NS,
        ahead_ns: int = AHEAD_NS,
    ) -> None:
        super().__init__(initial_ns)
        if not factor > 0:
            raise InputError(f"factor must be > 0, got {factor!r}")
        self._factor = float(factor)
        self._strict = strict
        self._slack_ns = int(slack_ns)
        self._cycle_ns = max(1, int(cycle_ns))
        self._spin_ns = int(spin_ns)
        self._ahead_ns = max(0, int(ahead_ns))
        self._wall0 = _now_ns() - int(initial_ns * self._factor)
        self._inbox = None
        self._polled = 0  # when the inbox was last read (wall ns)
        self._on_frame: Callable[[object, int], None] | None = None
        self.lateness = Lateness()
        #: frames from the inbox that entered after their arrival instant, by how much
        #: (emulated ns): local work had run ahead of the wall clock, or was behind it
        self.entered_late = Lateness()
        self.last_lag_ns = 0
        self.behind_ns = 0
        self.behind_count = 0
        self.behind_cycles = 0
        self._behind_cycle = -1
        self._idle: Callable[[], None] | None = None
        self._precise: Callable[[], bool] | None = None
        self._exact_prio = PRIO_SAMPLE

    @property
    def factor(self) -> float:
        """Wall seconds per emulated second."""
        return self._factor

    def sync(self, wall_ns: int | None = None) -> None:
        """Restart the wall-clock reference: the current emulated time is ``wall_ns`` (a
        ``time.monotonic_ns()`` instant, default now)."""
        self._wall0 = (_now_ns() if wall_ns is None else wall_ns) - int(self.now * self._factor)

    def wall_of(self, t_ns: int) -> int:
        """The wall instant (``time.monotonic_ns``) of emulated instant ``t_ns``."""
        return self._wall0 + int(t_ns * self._factor)

    def emulated_of(self, wall_ns: int) -> int:
        """The emulated instant of wall instant ``wall_ns``."""
        return int((wall_ns - self._wall0) / self._factor)

    def set_idle(self, fn: Callable[[], None] | None) -> None:
        """Call ``fn()`` when a wait has more than :data:`IDLE_NS` to spare before its event:
        deferred work (writing the logs out) that must not delay an event. ``fn`` should
        return quickly, or the event it runs before is late."""
        self._idle = fn

    def set_precise(self, fn: Callable[[], bool] | None, *, sampling: bool = True) -> None:
        """``fn()``: whether the source's next event (the medium's next frame) must happen on
        time in wall terms, because it goes onto the real bus. Such an event, and with
        ``sampling`` a sampling instant (priority ``PRIO_SAMPLE``: where the plant is), is
        waited for exactly (sleep, then spin). Without this (``fn`` None, the default) every
        event is.

        Any other event (a job finishing, a frame between local nodes) may run up to
        ``ahead_ns`` early, with no spin: its emulated instant is exact all the same, a run of
        such events costs one wait rather than one each, and a spin's CPU is what another
        live process on the machine may need (a controller has about ten such events a
        cycle)."""
        self._precise = fn
        self._exact_prio = PRIO_SAMPLE if sampling else -1

    def take_frames(self, inbox, on_frame: Callable[[object, int], None]) -> None:
        """While waiting, read ``inbox`` (a python-can bus) and call ``on_frame(msg, t_ns)``
        for each frame at its emulated arrival instant (``now`` is set to it).

        The arrival instant is the frame's own ``timestamp`` (python-can's receive time, in
        ``time.time()`` seconds: the kernel's on SocketCAN, the send instant on ``unixcan``),
        so a frame read late (the process was busy, or descheduled) still enters at the
        instant it arrived; a timestamp on another clock (older than :data:`MAX_AGE_NS`, or
        in the future) counts as arrived when read."""
        self._inbox = inbox
        self._on_frame = on_frame

    def arrival_ns(self, msg) -> int:
        """The wall instant (``time.monotonic_ns``) at which ``msg`` arrived, from its
        timestamp (now when the timestamp is not a recent ``time.time()`` instant)."""
        now = _now_ns()
        age = int((time.time() - msg.timestamp) * 1e9)
        return now - age if 0 <= age < MAX_AGE_NS else now

    def _wait(self, target: int, spin: int, ahead: int = 0):
        # Deadline loop until ``target - ahead`` (``start``): sleep, or wait on the inbox,
        # until ``spin`` before it, then spin on the clock. Returns a frame that arrived
        # first, or None at ``start``. ``_polled``: an instant at which the inbox was seen
        # empty, so every frame that arrived before it was taken.
        inbox, idle = self._inbox, self._idle
        start = target - ahead
        while True:
            now = _now_ns()
            rem = start - now
            if idle is not None and rem > IDLE_NS:
                idle()  # once a wait
                idle = None
                continue
            if rem <= 0:
                # due (or behind): a frame that arrived before ``start`` still goes first.
                # Behind, events run back to back and the inbox is looked at only when an
                # event lies beyond the last look (frames come stamped with their arrival,
                # so one look covers every event due before it; a look is a system call),
                # and every POLL_NS, so that a sender's queue to this process never fills
                if inbox is None or (self._polled >= start and now - self._polled < POLL_NS):
                    return None
                msg = inbox.recv(0)
                if msg is None:
                    self._polled = now
                return msg
            if rem > spin:
                wait = rem - spin
                if inbox is None:
                    time.sleep(wait / 1e9)
                    continue
                msg = inbox.recv(wait / 1e9)
                if msg is not None:
                    return msg
                self._polled = now + wait
                continue
            # the last stretch on the clock alone (each look at the inbox is a system call,
            # 10-20 us here): the look at ``start`` takes in what came meanwhile, stamped
            while _now_ns() < start:
                pass

    def _late(self, target: int) -> None:
        # after an event's wait: record its lateness; behind the wall clock when over slack
        lag = _now_ns() - target
        self.last_lag_ns = lag
        self.lateness.add(lag)
        if lag > self._slack_ns:
            self.behind_count += 1
            if lag > self.behind_ns:
                self.behind_ns = lag
            cycle = self._now // self._cycle_ns
            if cycle != self._behind_cycle:
                self._behind_cycle = cycle
                self.behind_cycles += 1
            if self._strict:
                raise FellBehind(
                    f"fell {lag / 1e6:.3f} ms behind the wall clock at t={self._now / 1e9:.6f} s "
                    f"(strict live mode allows {self._slack_ns / 1e6:.3f} ms)")

    def _pace(self, due: int) -> None:
        # hold back until ``due`` in wall time, taking in frames on the way
        target = self.wall_of(due)
        while True:
            msg = self._wait(target, self._spin_ns)
            if msg is None:
                break
            self._arrived(msg, due)
        self._late(target)

    def _arrived(self, msg, due: int) -> None:
        # a frame from the inbox enters at its wall arrival instant, in emulated time. Behind
        # the wall clock, that instant lies beyond the next event (``due``): it becomes an
        # event of its own there, after the events before it. Delivered at ``due`` instead,
        # it would enter the emulation early by the lag (an external plant's encoder frame
        # ahead of the setpoint its cycle needs, a voltage frame on time at a plant that is
        # late), and the lag would turn into misses that the run cannot catch up from.
        t = self.emulated_of(self.arrival_ns(msg))
        if t > due:
            self.schedule(t, PRIO_BUS, partial(self._on_frame, msg, t))
            return
        if t < self._now:  # the run is past its arrival: it enters now, late, and counted
            self.entered_late.add(self._now - t)
            t = self._now
        self._now = t
        self._on_frame(msg, t)

    def step(self) -> None:
        """Wait until the next event is due in wall time, then run it like the base class."""
        due = self.peek()
        if due is None:
            raise EmptySchedule()
        self._pace(due)
        super().step()

    def run(self, until: int | None = None, source: object | None = None,
            fire: Callable[[], None] | None = None) -> None:
        """Like :meth:`Environment.run`, but every event (and every firing of ``source``) is
        held back until its wall-clock instant (one that needs no exact instant, until up to
        ``ahead_ns`` before it: :meth:`set_precise`); with ``until``, the run lasts until its
        wall instant, taking in frames to the end.

        Lateness, and falling behind, are judged on the events held to their exact instant
        (every sampling instant among them)."""
        if until is not None and until < self.now:
            raise InputError(f"until={until} lies before now={self.now}")
        fine_timer_slack()  # this thread paces: its sleeps must end when asked (SPIN_NS)
        limit = NEVER if until is None else until
        queue, precise, spin, ahead = self._queue, self._precise, self._spin_ns, self._ahead_ns
        exact_prio = self._exact_prio
        inbox = self._inbox
        step = super().step
        if source is None:
            source = _NoSource
        while True:
            src = source.next_ns
            if queue and queue[0][0] < src:
                nxt = queue[0][0]
                exact = precise is None or queue[0][1] == exact_prio
            else:
                nxt = src
                exact = precise is None or precise()
            if nxt >= limit:
                if until is not None and inbox is not None:
                    msg = self._wait(self.wall_of(until), 0)
                    if msg is not None:
                        self._arrived(msg, until)
                        continue
                break
            target = self._wall0 + int(nxt * self._factor)
            if exact:
                msg = self._wait(target, spin, 0)
                if msg is not None:  # a frame from the real bus came first: it may add events
                    self._arrived(msg, nxt)
                    continue
                self._late(target)
            else:
                # no wait at all when the event may run now and the inbox was looked at
                # since it could (the usual case within a chain of local events)
                start = target - ahead
                now = _now_ns()
                if now < start or (inbox is not None and (
                        self._polled < start or now - self._polled >= POLL_NS)):
                    msg = self._wait(target, 0, ahead)
                    if msg is not None:
                        self._arrived(msg, nxt)
                        continue
            if nxt == src:
                if src > self._now:
                    self._now = src
                fire()
            else:
                step()
        if until is not None:
            self._now = until
