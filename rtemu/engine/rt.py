"""Wall-clock pacing: the same engine, with each step held back until its wall-clock instant.

A thin layer in the manner of SimPy's ``rt.py``: only :meth:`step` changes. ``factor`` is wall
seconds per emulated second; ``strict`` raises when the emulator falls behind the wall clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rtemu.engine.core import NEVER, EmptySchedule, Environment
from rtemu.errors import InputError, RtemuError


class FellBehind(RtemuError, RuntimeError):
    """The emulation could not keep up with the wall clock in strict live mode."""


class RealtimeEnvironment(Environment):
    """An :class:`Environment` paced against the wall clock.

    Parameters
    ----------
    initial_ns : int
        Start time in emulated nanoseconds.
    factor : float
        Wall seconds per emulated second (1.0 = real time, 2.0 = half speed).
    strict : bool
        Raise :class:`FellBehind` when an event is due more than ``slack_ns`` in the past.
    slack_ns : int
        Lateness (wall) tolerated in strict mode before raising.
    """

    __slots__ = ("_factor", "_slack_ns", "_strict", "_wall0", "behind_ns")

    def __init__(
        self,
        initial_ns: int = 0,
        *,
        factor: float = 1.0,
        strict: bool = False,
        slack_ns: int = 1_000_000,
    ) -> None:
        super().__init__(initial_ns)
        if not factor > 0:
            raise InputError(f"factor must be > 0, got {factor!r}")
        self._factor = float(factor)
        self._strict = strict
        self._slack_ns = int(slack_ns)
        self._wall0 = time.monotonic_ns() - int(initial_ns * self._factor)
        #: Worst observed lag of the wall clock behind the emulated schedule (wall ns).
        self.behind_ns = 0

    def sync(self) -> None:
        """Restart the wall-clock reference at the current emulated time."""
        self._wall0 = time.monotonic_ns() - int(self.now * self._factor)

    def _pace(self, due: int) -> None:
        # hold back until ``due`` is reached in wall time (or note how far behind we are)
        target = self._wall0 + int(due * self._factor)
        lag = time.monotonic_ns() - target
        if lag < 0:
            time.sleep(-lag / 1e9)
        else:
            self.behind_ns = max(self.behind_ns, lag)
            if self._strict and lag > self._slack_ns:
                raise FellBehind(
                    f"emulation fell {lag / 1e6:.3f} ms behind the wall clock at "
                    f"t={due} ns (strict live mode, slack {self._slack_ns / 1e6:.3f} ms)"
                )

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
        held back until its wall-clock instant."""
        if until is not None and until < self.now:
            raise InputError(f"until={until} lies before now={self.now}")
        limit = NEVER if until is None else until
        while True:
            due = self.peek()
            due = NEVER if due is None else due
            src = source.next_ns if source is not None else NEVER
            if src <= due:
                if src >= limit:
                    break
                self._pace(src)
                if src > self._now:
                    self._now = src
                fire()
                continue
            if due >= limit:
                break
            self.step()
        if until is not None:
            self._now = until
