"""Statistics of a recorded log: per-identifier periods and jitter, bus load, busy periods."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import can

from rtemu.errors import DataFileError


@dataclass(frozen=True, slots=True)
class LogIdStats:
    """Figures of one identifier in a log (times in seconds).

    Attributes
    ----------
    arbitration_id : int
    extended : bool
    count : int
    mean_period, min_period, max_period, std_period : float or None
        Of the gaps between consecutive frames (None with fewer than two frames).
    busy_s : float
        Bus time of its frames at the analysed bit rate.
    load_share : float
        ``busy_s`` over the log's duration.
    """

    arbitration_id: int
    extended: bool
    count: int
    mean_period: float | None
    min_period: float | None
    max_period: float | None
    std_period: float | None
    busy_s: float
    load_share: float


@dataclass(frozen=True, slots=True)
class LogStats:
    """Whole-log figures.

    Attributes
    ----------
    frames : int
    duration_s : float
        From the start of the first frame to the end of the last.
    load : float
        Bus time of all frames over the duration.
    longest_busy_s : float
        Longest stretch of back-to-back frames (each frame ends at its timestamp).
    per_id : list of LogIdStats
    """

    frames: int
    duration_s: float
    load: float
    longest_busy_s: float
    per_id: list[LogIdStats]


def read_log(path: str | Path) -> list[can.Message]:
    """Every frame of a log in any format python-can reads (by suffix).

    Raises
    ------
    DataFileError
        If the file is missing or python-can cannot read it.
    """
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"FILE: log {str(path)!r} does not exist")
    try:
        return [m for m in can.LogReader(str(path)) if not m.is_error_frame]
    except Exception as exc:  # python-can raises ValueError, struct.error, ... per format
        raise DataFileError(f"FILE: cannot read log {str(path)!r}: {exc}") from exc


def log_stats(messages: Iterable[can.Message], timing: object,
              tolerance_s: float | None = None) -> LogStats:
    """Analyse frames whose timestamps are completion times, at a timing model's bit rate.

    ``tolerance_s`` (default one bit time + 1 µs, for the µs resolution of candump logs) is the
    largest gap still counted as back-to-back when measuring busy periods.
    """
    msgs = sorted(messages, key=lambda m: m.timestamp)
    if not msgs:
        return LogStats(0, 0.0, 0.0, 0.0, [])
    if tolerance_s is None:
        tolerance_s = getattr(timing, "bit_ns", 0.0) * 1e-9 + 1e-6
    cost = [timing.frame_ns(m) * 1e-9 for m in msgs]
    start = msgs[0].timestamp - cost[0]
    duration = max(msgs[-1].timestamp - start, 1e-12)
    longest, busy_start, busy_end = 0.0, None, None
    for m, c in zip(msgs, cost, strict=True):
        s, e = m.timestamp - c, m.timestamp
        if busy_end is None or s > busy_end + tolerance_s:
            busy_start = s
        busy_end = e if busy_end is None else max(busy_end, e)
        longest = max(longest, busy_end - busy_start)
    groups: dict[tuple[int, bool], list[tuple[float, float]]] = {}
    for m, c in zip(msgs, cost, strict=True):
        groups.setdefault((m.arbitration_id, bool(m.is_extended_id)), []).append((m.timestamp, c))
    per_id = []
    for (ident, ext), rows in sorted(groups.items()):
        times = [t for t, _ in rows]
        gaps = [b - a for a, b in itertools.pairwise(times)]
        busy = sum(c for _, c in rows)
        if gaps:
            mean = sum(gaps) / len(gaps)
            std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
            figures = (mean, min(gaps), max(gaps), std)
        else:
            figures = (None, None, None, None)
        per_id.append(LogIdStats(ident, ext, len(rows), *figures, busy, busy / duration))
    return LogStats(len(msgs), duration, sum(cost) / duration, longest, per_id)
