"""Bus statistics of a medium: load per window, per-identifier counts and worst delays."""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import chain

import numpy as np

#: Records :class:`StatsCollector` keeps before folding them into its figures.
FOLD_EVERY = 4096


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
        Load of each window from window :attr:`window_first` up to the last busy window (the
        windows before it are settled: folded into :attr:`settled_load_sum` and
        :attr:`settled_load_max`, so the history stays bounded in a long run).
    worst_queuing_ns : int
        Largest queuing delay of any frame.
    per_id : dict of int to IdStats
        Figures per arbitration identifier.
    window_first : int
        The window ``window_load[0]`` is (0 unless windows were settled).
    settled_load_sum, settled_load_max : float
        Sum (in window order, float additions one by one) and maximum of the loads of the
        windows before :attr:`window_first`.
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
    window_first: int = 0
    settled_load_sum: float = 0.0
    settled_load_max: float = 0.0

    @property
    def peak_window_load(self) -> float:
        """The highest load of any window (0 when none)."""
        return max(self.settled_load_max, max(self.window_load, default=0.0))

    def load_over(self, n_windows: int) -> tuple[float, float]:
        """Sum and maximum of the loads of windows ``0 .. n_windows-1`` (a window without
        frames counts 0): what ``sum`` and ``max`` of the whole per-window list would give.

        Raises
        ------
        ValueError
            When ``n_windows`` ends before the settled windows.
        """
        if n_windows < self.window_first:
            raise ValueError(f"bus load over {n_windows} windows: {self.window_first} are "
                             "already settled")
        total, peak = self.settled_load_sum, self.settled_load_max
        for x in self.window_load[: n_windows - self.window_first]:
            total += x
            if x > peak:
                peak = x
        return total, peak


class StatsCollector:
    """Accumulates what :class:`BusStats` reports.

    The medium appends one tuple ``(ident, queued, start, end, dropped)`` to :attr:`pending`
    per finished frame; :meth:`fold` turns them into the figures in bulk (sums and maxima, so
    the order does not matter), and :meth:`snapshot` folds first.
    """

    def __init__(self, window_ns: int) -> None:
        if not isinstance(window_ns, int) or window_ns <= 0:
            from rtemu.errors import InputError

            raise InputError(f"stats_window_ns: expected an int > 0, found {window_ns!r}")
        self.window_ns = window_ns
        self.busy: dict[int, int] = {}
        self.per_id: dict[int, list[int]] = {}  # id -> [count, dropped, worst_q, worst_r]
        self.frames = self.dropped = self.errors = self.busy_ns = self.worst_q = 0
        #: Finished frames not yet folded in: (ident, queued, start, end, dropped); one list
        #: for the collector's life (:meth:`fold` empties it in place).
        self.pending: list[tuple[int, int, int, int, bool]] = []
        # windows before _first are settled: their loads summed in order, and their maximum
        self._first = 0
        self._load_sum = 0.0
        self._load_max = 0.0

    def settle(self, before_ns: int) -> None:
        """Fold and settle the windows that end by ``before_ns``: the caller promises that no
        frame or error it reports later starts before ``before_ns`` (a medium carries one
        frame at a time: the start of the frame on the wire, or now when idle). Their loads
        go into a running sum and maximum, and the per-window history stays bounded."""
        self.fold()
        last = before_ns // self.window_ns  # windows < last end by before_ns
        busy = self.busy
        w = self.window_ns
        total, peak = self._load_sum, self._load_max
        # in window order; windows without frames add 0.0, which changes neither figure
        for i in sorted(i for i in busy if i < last):
            x = busy.pop(i) / w
            total += x
            if x > peak:
                peak = x
        self._load_sum, self._load_max = total, peak
        if last > self._first:
            self._first = last

    def fold(self) -> None:
        """Fold :attr:`pending` into the figures (numpy over the batch; frames that cross a
        window edge are split one by one)."""
        recs = self.pending
        if not recs:
            return
        # fromiter over the flattened records: half the time np.array takes to walk the
        # nested tuples
        a = np.fromiter(chain.from_iterable(recs), np.int64, 5 * len(recs)).reshape(-1, 5)
        recs.clear()  # in place: the medium keeps appending to this very list
        ident, queued, start, end, dropped = a.T
        w = self.window_ns
        if self._first and int(start.min()) // w < self._first:
            raise RuntimeError(f"bus statistics: a frame starting at {int(start.min())} ns "
                               f"reported after window {self._first} was settled")
        win = start // w
        inside = end <= (win + 1) * w
        busy = self.busy
        if inside.any():
            wins, inv = np.unique(win[inside], return_inverse=True)
            sums = np.zeros(len(wins), dtype=np.int64)
            np.add.at(sums, inv, (end - start)[inside])
            for i, add in zip(wins.tolist(), sums.tolist(), strict=True):
                busy[i] = busy.get(i, 0) + add
            self.busy_ns += int((end - start)[inside].sum())
        for s0, e0 in zip(start[~inside].tolist(), end[~inside].tolist(), strict=True):
            self._busy(s0, e0)
        self.frames += len(a)
        q = start - queued
        r = end - queued
        self.worst_q = max(self.worst_q, int(q.max()))
        self.dropped += int(dropped.sum())
        ids, inv = np.unique(ident, return_inverse=True)
        count = np.bincount(inv, minlength=len(ids))
        drops = np.bincount(inv, weights=dropped, minlength=len(ids)).astype(np.int64)
        wq = np.zeros(len(ids), dtype=np.int64)
        wr = np.zeros(len(ids), dtype=np.int64)
        np.maximum.at(wq, inv, q)
        np.maximum.at(wr, inv, r)
        per_id = self.per_id
        for k, c, d, x, y in zip(ids.tolist(), count.tolist(), drops.tolist(), wq.tolist(),
                                 wr.tolist(), strict=True):
            rec = per_id.get(k)
            if rec is None:
                rec = per_id[k] = [0, 0, 0, 0]
            rec[0] += c
            rec[1] += d
            if x > rec[2]:
                rec[2] = x
            if y > rec[3]:
                rec[3] = y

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

    def error(self, start: int, end: int) -> None:
        if start // self.window_ns < self._first:
            raise RuntimeError(f"bus statistics: an error frame at {start} ns reported "
                               f"after window {self._first} was settled")
        self.errors += 1
        self._busy(start, end)

    def snapshot(self, now_ns: int) -> BusStats:
        self.fold()
        n_windows = max(self.busy, default=self._first - 1) + 1
        windows = [self.busy.get(i, 0) / self.window_ns for i in range(self._first, n_windows)]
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
            window_first=self._first,
            settled_load_sum=self._load_sum,
            settled_load_max=self._load_max,
        )
