"""The worst cycle's window for the HTML report: the records a candidate worst cycle may need,
kept in bounded buffers as the one pass over jobs.csv and trace.json goes, and the cut.

Private to :mod:`rtemu.report.html_data`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

#: How far back (periods) the recent rows and frames reach when a candidate appears.
RECENT_PERIODS = 8
#: How far (periods) past a candidate's window end so far the records may go while the job
#: rows have not passed its cycle (the trace runs ahead of jobs.csv by about a job's lateness)
LAG_PERIODS = 256


@dataclass(frozen=True)
class Jobs:
    """Jobs of a run as columns (``finish_ns`` is -1 for a job that never finished)."""

    cycle: np.ndarray
    node: np.ndarray
    task: np.ndarray
    joint: np.ndarray
    release_ns: np.ndarray
    start_ns: np.ndarray
    finish_ns: np.ndarray
    cost_ns: np.ndarray

    @property
    def response_ns(self) -> np.ndarray:
        """Release to finish of every finished job (-1 where it never finished)."""
        return np.where(self.finish_ns >= 0, self.finish_ns - self.release_ns, -1)


@dataclass(frozen=True)
class Span:
    """One bar on a timeline: a job on a processor or a frame on the bus (emulated ns)."""

    track: str
    label: str
    start_ns: int
    end_ns: int
    sender: str = ""
    queued_ns: int = -1


@dataclass(frozen=True)
class WorstCycle:
    """The cycle the report draws as a timeline, and why it is the worst."""

    cycle: int
    start_ns: int
    deadline_ns: int
    end_ns: int
    reason: str
    miss: dict | None
    culprit: Span | None


class Recent:
    """The latest records of one stream, reaching :data:`RECENT_PERIODS` periods back, and
    the latest end among those let go (a window starting after it lost none of them)."""

    def __init__(self, T: int, start: Callable, end: Callable) -> None:
        self.items: deque = deque()
        self.reach = RECENT_PERIODS * T
        self.start, self.end = start, end
        self.lost_end = -1

    def add(self, item) -> None:
        self.items.append(item)
        old = self.start(item) - self.reach
        items, end = self.items, self.end
        while end(items[0]) < old:
            self.lost_end = max(self.lost_end, end(items.popleft()))


class Candidate:
    """A candidate worst cycle and the records its window may need: the recent ones when it
    appeared, then, after those ending well before its cycle, every one until the job rows
    pass its cycle (or the records go :data:`LAG_PERIODS` past its window), and after that
    those starting before its window's end can be (job rows of its cycle always). Rows that
    never finished are kept by the pass, not here.

    What it lets go of is summed up (the latest end of those ending before, the earliest start
    of those starting after), so that :meth:`holds` tells whether the window lost any.
    """

    def __init__(self, cycle: int, deadline_ns: int, extra_end: int, T: int, rows: Recent,
                 frames: Recent, passed: bool) -> None:
        self.cycle, self.T = cycle, T
        self.floor = cycle * T - RECENT_PERIODS * T  # what ends before it, lost
        self.margin = max(T // 20, 1) + 2 * T  # the cut's margin, with two periods to spare
        self.bound = max(deadline_ns, extra_end) + self.margin
        self.passed = passed  # the rows went past this cycle: its window's end is known
        self.lag = LAG_PERIODS * T
        self.lost_row_end, self.lost_frame_end = rows.lost_end, frames.lost_end
        self.skipped_row_start: int | None = None
        self.skipped_frame_start: int | None = None
        self.rows: list[tuple] = []
        self.frames: list[Span] = []
        for row in rows.items:
            self.see_row(row)
        for span in frames.items:
            self.see_frame(span)

    def see_row(self, row: tuple) -> None:
        """A job row that finished, in the file's order."""
        if row[1] == self.cycle:
            self.rows.append(row)
            self.bound = max(self.bound, row[7] + self.margin)
            return
        if row[1] > self.cycle or row[6] > self.bound + self.lag:
            self.passed = True
        if row[7] < self.floor:
            self.lost_row_end = max(self.lost_row_end, row[7])
        elif not self.passed or row[6] <= self.bound:
            self.rows.append(row)
        elif self.skipped_row_start is None or row[6] < self.skipped_row_start:
            self.skipped_row_start = row[6]

    def see_frame(self, span: Span) -> None:
        """A bus frame, in the trace's order."""
        if span.start_ns > self.bound + self.lag:
            self.passed = True
        if span.end_ns < self.floor:
            self.lost_frame_end = max(self.lost_frame_end, span.end_ns)
        elif not self.passed or span.start_ns <= self.bound:
            self.frames.append(span)
        elif self.skipped_frame_start is None or span.start_ns < self.skipped_frame_start:
            self.skipped_frame_start = span.start_ns

    def holds(self, worst: WorstCycle) -> bool:
        """Whether the records kept are all the window ``worst`` needs (else re-read)."""
        start, end = worst.start_ns, worst.end_ns
        return (self.lost_row_end < start and self.lost_frame_end < start
                and (self.skipped_row_start is None or self.skipped_row_start > end)
                and (self.skipped_frame_start is None or self.skipped_frame_start > end))


def pick_cycle(miss, latest, slowest, T: int):
    """The worst cycle: the latest miss's; else the latest voltage arrival's; else the
    slowest job's. Returns (cycle, culprit, reason) (reason filled in later for a miss)."""
    if miss is not None:
        return int(miss["cycle"]), None, ""
    if latest is not None:
        _, _, cycle, span = latest
        chain = (span.end_ns - cycle * T) / 1e3
        return cycle, span, (
            f"no deadline misses; the latest arrival is in cycle {cycle}: {span.label} from "
            f"{span.sender} arrived {chain:.1f} us after the cycle start, "
            f"{T / 1e3 - chain:.1f} us before the end of the period")
    if slowest is not None:
        resp, cycle, node, task, s, f = slowest
        return cycle, Span(node, task, s, f), (
            f"no deadline misses; cycle {cycle} has the slowest job ({task} on {node}, "
            f"{resp / 1e3:.1f} us from release)")
    return None, None, ""


def empty_jobs() -> Jobs:
    """No jobs."""
    z = np.zeros(0, dtype=np.int64)
    o = np.zeros(0, dtype=object)
    return Jobs(z, o, o, z, z, z, z, z)


def _jobs_of(rows: list[tuple]) -> Jobs:
    if not rows:
        return empty_jobs()
    cols = list(zip(*rows, strict=True))

    def col(i: int, dtype=np.int64) -> np.ndarray:
        return np.array(cols[i], dtype=dtype)

    return Jobs(cycle=col(1), node=col(2, object), task=col(3, object), joint=col(4),
                release_ns=col(5), start_ns=col(6), finish_ns=col(7), cost_ns=col(8))


def cut_window(cycle: int, miss, culprit, reason: str, T: int, rows: Callable[[], Iterable],
               frames: Callable[[], Iterable[Span]], near: Span | None):
    """The worst cycle's jobs and window, its culprit, and the records in it, from ``rows()``
    (job rows in the file's order, any superset of the window's) and ``frames()`` (bus frames
    likewise); ``near`` is the run's latest frame ending by a bus miss's finish + 1 ns."""
    in_cycle = [row for row in rows() if row[1] == cycle]
    start = min([cycle * T, *(row[5] for row in in_cycle)])
    deadline = int(miss["deadline_ns"]) if miss else (cycle + 1) * T
    finish = miss.get("finish_ns") if miss else None
    ends = [deadline, *(row[7] for row in in_cycle)]
    if miss is not None:
        cause = str(miss.get("cause"))
        if cause in ("compute", "blocked"):
            for row in in_cycle:
                if row[2] == miss.get("node") and row[3] == miss.get("task") and (
                        miss.get("joint") is None or row[4] == int(miss["joint"])):
                    culprit = Span(row[2], row[3], row[6], row[7])
                    break
        late = (miss.get("lateness_ns") or 0) / 1e3
        what = f"joint {miss.get('joint')} {miss.get('task')} on {miss.get('node')}"
        reason = (f"cycle {cycle}: {what} never arrived (cause {cause})" if finish is None
                  else f"cycle {cycle}: {what} late by {late:.1f} us (cause {cause})")
    if miss is not None and str(miss.get("cause")) == "bus" and finish is not None:
        culprit = near
    if culprit is not None:
        ends.append(culprit.end_ns)
    end = max(ends) + max(T // 20, 1)
    kept = sorted((s for s in frames() if s.end_ns >= start and s.start_ns <= end),
                  key=lambda s: (s.start_ns, s.end_ns))
    picked = [row for row in rows()
              if row[1] == cycle or (row[6] <= end and (row[7] >= start or row[7] < 0))]
    return _jobs_of(picked), kept, WorstCycle(cycle, start, deadline, end, reason, miss,
                                              culprit)
