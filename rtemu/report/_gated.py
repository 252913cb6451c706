"""The ``misses`` output choice: records held for a few cycles, then written only when their
cycle lies within :data:`~rtemu.report.outputs.MISS_WINDOW_CYCLES` of a deadline miss.

Private: the engine sets it up on a run directory (:func:`gate_outputs`: trace.json and
jobs.csv) and on the medium's frame log (:class:`GatedJournal`).
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Callable

from rtemu.report.rundir import _Records

_BIG = 1 << 62


class MissWindow:
    """Which cycles lie near a miss: the misses seen lately and the current cycle.

    A record of cycle r is decided once the run is :attr:`hold` cycles past it: by then the
    misses of the cycles up to r + window are known (the monitor finds a miss within about
    two periods of its deadline; one found later keeps fewer cycles before it).

    Parameters
    ----------
    window : int
        Cycles kept on each side of a miss's cycle.
    """

    def __init__(self, window: int) -> None:
        self.window = int(window)
        self.hold = self.window + 3
        self.cycle = 0
        self.closing = False
        # cycles near a miss, as sorted, merged [first, last] spans (misses come out of order)
        self._spans: list[list[int]] = []
        # readers that hold records longer than ``hold`` cycles: the oldest cycle each holds
        self._low_waters: list[Callable[[], int]] = []

    def holds_from(self, fn: Callable[[], int]) -> None:
        """Keep the spans a reader still needs: ``fn()`` is the oldest cycle it may decide."""
        self._low_waters.append(fn)

    def miss(self, cycle: int) -> None:
        """A deadline miss of ``cycle``: keep the cycles within :attr:`window` of it."""
        a, b = int(cycle) - self.window, int(cycle) + self.window
        spans = self._spans
        i = bisect.bisect_left(spans, [a, b])
        if i > 0 and spans[i - 1][1] >= a - 1:
            i -= 1
            spans[i][1] = max(spans[i][1], b)
        else:
            spans.insert(i, [a, b])
        while i + 1 < len(spans) and spans[i + 1][0] <= spans[i][1] + 1:
            spans[i][1] = max(spans[i][1], spans.pop(i + 1)[1])

    def advance(self, k: int) -> None:
        """Cycle ``k`` begins (forget the spans no reader can still ask about)."""
        self.cycle = k
        low = min([k - self.hold, *(fn() for fn in self._low_waters)])
        spans = self._spans
        n = 0
        while n < len(spans) and spans[n][1] < low:
            n += 1
        if n:
            del spans[:n]

    def near(self, r: int) -> bool:
        """True when cycle ``r`` lies within :attr:`window` cycles of a known miss."""
        spans = self._spans
        i = bisect.bisect_right(spans, [r, _BIG]) - 1
        return i >= 0 and spans[i][1] >= r

    @property
    def decided(self) -> int | None:
        """The last cycle whose records can be decided now (None: all, at the end)."""
        return None if self.closing else self.cycle - self.hold


class GatedRecords(_Records):
    """A file's captured records in segments of one cycle, written when near a miss.

    The engine calls :meth:`mark` as each cycle begins; a segment holding literal texts is
    formatted at once (so the literal list never outlives its segment), the others stay
    packed until decided.
    """

    def __init__(self, f, gate: MissWindow) -> None:
        super().__init__(f)
        self.gate = gate
        # (cycle, start, end) of packed values, or (cycle, text) already formatted
        self._segs: deque[tuple] = deque()
        self._seg_cycle = 0
        self._seg_start = 0

    def _close_segment(self) -> None:
        values, start = self.values, self._seg_start
        end = len(values)
        if self._literals:
            from rtemu.report._format import format_records

            text = format_records(self.templates, values[start:end], self._literals)
            del values[start:]
            self._literals.clear()
            self._segs.append((self._seg_cycle, text))
            end = start
        elif end > start:
            self._segs.append((self._seg_cycle, start, end))
        self._seg_start = end

    def mark(self, k: int) -> None:
        """Cycle ``k`` begins: close the segment of the cycle before, write or drop the
        segments that can be decided."""
        self._close_segment()
        self._seg_cycle = k
        self._decide(self.gate.decided)

    def _decide(self, upto: int | None) -> None:
        from rtemu.report._format import format_records

        segs, gate, values = self._segs, self.gate, self.values
        parts: list[bytes] = []
        run: list[int] | None = None  # [start, end] of kept packed values in a row
        while segs and (upto is None or segs[0][0] <= upto):
            seg = segs.popleft()
            keep = gate.near(seg[0])
            if len(seg) == 3 and keep:
                if run is not None and run[1] == seg[1]:
                    run[1] = seg[2]
                else:
                    if run is not None:
                        parts.append(format_records(self.templates, values[run[0]:run[1]], []))
                    run = [seg[1], seg[2]]
                continue
            if run is not None:
                parts.append(format_records(self.templates, values[run[0]:run[1]], []))
                run = None
            if keep:
                parts.append(seg[1])
        if run is not None:
            parts.append(format_records(self.templates, values[run[0]:run[1]], []))
        if parts:
            self._f.write(b"".join(parts))
        cut = next((s[1] for s in segs if len(s) == 3), self._seg_start)
        if cut:
            del values[:cut]
            self._segs = deque((s[0], s[1] - cut, s[2] - cut) if len(s) == 3 else s
                               for s in segs)
            self._seg_start -= cut

    def drain(self) -> None:
        """Held until decided (:meth:`mark`); at the end (``gate.closing``) decide them all."""
        if self.gate.closing:
            self._close_segment()
            self._decide(None)


class GatedJournal:
    """A medium journal reader (frames.log under ``misses``): holds each frame by its cycle
    (``end_ns // period_ns``) and hands the frames near a miss on to ``reader``."""

    def __init__(self, reader: Callable[[list], None], gate: MissWindow,
                 period_ns: int) -> None:
        self._reader = reader
        self._gate = gate
        self._period = int(period_ns)
        self._held: deque[tuple[int, tuple]] = deque()
        self._seen = 0  # the cycle of the last record seen (later ones come in order)
        gate.holds_from(self._oldest)

    def _oldest(self) -> int:
        return self._held[0][0] if self._held else self._seen

    def __call__(self, records: list) -> None:
        period = self._period
        self._held.extend((r[5] // period, r) for r in records)
        if self._held:
            self._seen = self._held[-1][0]
        self._release(self._gate.decided)

    def _release(self, upto: int | None) -> None:
        held, near, out = self._held, self._gate.near, []
        while held and (upto is None or held[0][0] <= upto):
            r, rec = held.popleft()
            if near(r):
                out.append(rec)
        if out:
            self._reader(out)

    def finish(self) -> None:
        """At the end of the run: decide every frame still held."""
        self._release(None)


def gate_outputs(rundir) -> MissWindow:
    """Give ``rundir`` (a :class:`~rtemu.report.rundir.RunDirectory`) its miss window and
    hold its trace.json and jobs.csv records under their ``misses`` choice; returns the
    window (the frame log's :class:`GatedJournal` shares it)."""
    from rtemu.report.outputs import MISS_WINDOW_CYCLES

    outputs = rundir.outputs
    rundir.gate = gate = MissWindow(MISS_WINDOW_CYCLES)
    if outputs.jobs == "misses":
        rundir._job_records = GatedRecords(rundir._jobs, gate)
        rundir._gated.append(rundir._job_records)
    if outputs.trace == "misses":
        trace = rundir.trace
        trace._records = GatedRecords(trace._f, gate)
        trace._values = trace._records.values
        rundir._gated.append(trace._records)
    return gate
