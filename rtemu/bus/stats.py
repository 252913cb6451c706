"""Bus statistics of a medium: load per window, per-identifier counts and worst delays."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class IdStats:
    """Per-identifier figures.

    Attributes
    ----------
    count : int
        Frames that finished (dropped ones included).
    dropped : int
        Frames lost by fault injection.
    worst_queuing_ns : int
        Largest delay from ``send`` to the start of the successful attempt.
    worst_response_ns : int
        Largest delay from ``send`` to completion.
    """

    count: int
    dropped: int
    worst_queuing_ns: int
    worst_response_ns: int


@dataclass(frozen=True, slots=True)
class BusStats:
    """A snapshot of the medium's statistics.

    Attributes
    ----------
    elapsed_ns : int
        Emulated time covered (the medium's ``now_ns``).
    frames, dropped, error_frames : int
        Finished frames, frames lost, attempts destroyed by bit errors.
    busy_ns : int
        Time the medium carried frames or error frames.
    load : float
        ``busy_ns / elapsed_ns`` (0 before any time passed).
    window_ns : int
        Width of the load windows.
    window_load : list of float
        Load of each window from time 0 up to the last busy window.
    worst_queuing_ns : int
        Largest queuing delay of any frame.
    per_id : dict of int to IdStats
        Figures per arbitration identifier.
    """

    elapsed_ns: int
    frames: int
    dropped: int
    error_frames: int
    busy_ns: int
    load: float
    window_ns: int
    window_load: list[float] = field(repr=False)
    worst_queuing_ns: int
    per_id: dict[int, IdStats] = field(repr=False)

    @property
    def peak_window_load(self) -> float:
        """The highest load of any window (0 when none)."""
        return max(self.window_load, default=0.0)


class StatsCollector:
    """Accumulates what :class:`BusStats` reports; one call per finished frame."""

    def __init__(self, window_ns: int) -> None:
        if not isinstance(window_ns, int) or window_ns <= 0:
            from rtemu.errors import InputError

            raise InputError(f"stats_window_ns: expected an int > 0, found {window_ns!r}")
        self.window_ns = window_ns
        self.busy: dict[int, int] = {}
        self.per_id: dict[int, list[int]] = {}  # id -> [count, dropped, worst_q, worst_r]
        self.frames = self.dropped = self.errors = self.busy_ns = self.worst_q = 0

    def _busy(self, start: int, end: int) -> None:
        self.busy_ns += end - start
        w = self.window_ns
        busy = self.busy
        i = start // w
        if end <= (i + 1) * w:  # the usual case: the frame lies in one window
            busy[i] = busy.get(i, 0) + end - start
            return
        while start < end:
            stop = min(end, (i + 1) * w)
            busy[i] = busy.get(i, 0) + stop - start
            start = stop
            i += 1

    def frame(self, ident: int, queued: int, start: int, end: int, dropped: bool) -> None:
        self.frames += 1
        w = self.window_ns
        i = start // w
        if end <= (i + 1) * w:  # _busy's usual case inlined: this runs for every frame
            self.busy_ns += end - start
            busy = self.busy
            busy[i] = busy.get(i, 0) + end - start
        else:
            self._busy(start, end)
        q = start - queued
        if q > self.worst_q:
            self.worst_q = q
        rec = self.per_id.get(ident)
        if rec is None:
            rec = self.per_id[ident] = [0, 0, 0, 0]
        rec[0] += 1
        if dropped:
            rec[1] += 1
            self.dropped += 1
        if q > rec[2]:
            rec[2] = q
        if end - queued > rec[3]:
            rec[3] = end - queued

    def error(self, start: int, end: int) -> None:
        self.errors += 1
        self._busy(start, end)

    def snapshot(self, now_ns: int) -> BusStats:
        n_windows = max(self.busy, default=-1) + 1
        windows = [self.busy.get(i, 0) / self.window_ns for i in range(n_windows)]
        return BusStats(
            elapsed_ns=now_ns,
            frames=self.frames,
            dropped=self.dropped,
            error_frames=self.errors,
            busy_ns=self.busy_ns,
            load=self.busy_ns / now_ns if now_ns > 0 else 0.0,
            window_ns=self.window_ns,
            window_load=windows,
            worst_queuing_ns=self.worst_q,
            per_id={k: IdStats(*v) for k, v in sorted(self.per_id.items())},
        )
