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
        From the start of the first frame to the end of the last (the window every load
        figure is over).
    load : float
        Time the bus carried frames (the union of the frames' intervals, so never above 1)
        over the duration; 0 with no frames.
    longest_busy_s : float
        Longest stretch of back-to-back frames (each frame ends at its timestamp).
    per_id : list of LogIdStats
    overlapping : int
        Frames that start before the previous one ends at the analysed bit rate: timestamps
        that are not completion times at this bit rate (or a wrong bit rate). Their overlap
        is counted once in ``load``.
    short : bool
        No identifier occurs three times: the window is shorter than two periods of any
        frame, so ``load`` is the load of a burst, not of the traffic.
    """

    frames: int
    duration_s: float
    load: float
    longest_busy_s: float
    per_id: list[LogIdStats]
    overlapping: int = 0
    short: bool = False


#: python-can readers of text formats: they read a file object line by line
_TEXT_SUFFIXES = (".log", ".asc", ".csv", ".trc")


class _Lines:
    """The complete lines of a text log for a python-can reader (an iterator over str), the
    number of the line it is on, and a note for a cut last line (left out: a run killed
    mid-write leaves one, and its frame would be wrong)."""

    def __init__(self, path: Path) -> None:
        from rtemu.report.records import complete_lines

        self._it = complete_lines(path, what="frame")
        self.lineno = 0

    def __iter__(self) -> _Lines:
        return self

    def __next__(self) -> str:
        self.lineno, line = next(self._it)
        return line + "\n"

    def close(self) -> None:
        self._it.close()


def read_log(path: str | Path) -> list[can.Message]:
    """Every frame of a log in any format python-can reads (by suffix), error frames left out.

    A text log's last line without a line end (a run killed mid-write) is left out with a
    note, never counted; a BLF file cut inside its last object keeps the frames before it.

    Raises
    ------
    DataFileError
        The file is missing, or python-can cannot read it: the message names the file and,
        for text formats, the line.
    """
    from can.io.player import MESSAGE_READERS

    path = Path(path)
    if not path.is_file():
        what = "a directory" if path.is_dir() else "does not exist"
        raise DataFileError(f"FILE: expected a CAN log file (python-can's formats: "
                            f"{', '.join(sorted(MESSAGE_READERS))}), found {str(path)!r} "
                            f"({what})")
    suffix = path.suffix.lower()
    if suffix in _TEXT_SUFFIXES:
        lines = _Lines(path)
        out: list[can.Message] = []
        try:
            for m in MESSAGE_READERS[suffix](lines):
                if not m.is_error_frame:
                    out.append(m)
        except DataFileError:
            raise
        except Exception as exc:  # python-can raises ValueError, IndexError, ... per format
            raise DataFileError(f"{path}: line {lines.lineno}: cannot read a {suffix} frame "
                                f"({type(exc).__name__}: {exc})") from None
        finally:
            lines.close()
        return out
    if suffix == ".blf":
        return _read_blf(path)
    try:
        return [m for m in can.LogReader(str(path)) if not m.is_error_frame]
    except Exception as exc:  # python-can raises ValueError, struct.error, ... per format
        raise DataFileError(f"FILE: expected a CAN log python-can reads, found {str(path)!r} "
                            f"({type(exc).__name__}: {exc})") from None


def _read_blf(path: Path) -> list[can.Message]:
    # BLF objects carry their sizes: python-can's reader stops at the end of the file, and an
    # object cut there leaves a short read, which is the one failure taken as a cut tail
    from can.io.blf import BLFReader

    from rtemu.report.records import note

    size = path.stat().st_size
    out: list[can.Message] = []
    with open(path, "rb") as f:
        try:
            for m in BLFReader(f):
                if not m.is_error_frame:
                    out.append(m)
        except Exception as exc:  # BLFParseError, struct.error, zlib.error
            at = f.tell()
            if at < size or not out:
                raise DataFileError(f"{path}: byte {at}: cannot read a BLF object "
                                    f"({type(exc).__name__}: {exc})") from None
            note(f"{path}: byte {at}: the last BLF object is cut off ({exc}): ignored")
    return out


def log_stats(messages: Iterable[can.Message], timing: object,
              tolerance_s: float | None = None) -> LogStats:
    """Analyse frames whose timestamps are completion times, at a timing model's bit rate.

    ``tolerance_s`` (default one bit time + 1 µs, for the µs resolution of candump logs) is the
    largest gap still counted as back-to-back when measuring busy periods.
    """
    msgs = sorted(messages, key=lambda m: m.timestamp)
    if not msgs:
        return LogStats(0, 0.0, 0.0, 0.0, [], 0, True)
    if tolerance_s is None:
        tolerance_s = getattr(timing, "bit_ns", 0.0) * 1e-9 + 1e-6
    cost = [timing.frame_ns(m) * 1e-9 for m in msgs]
    start = msgs[0].timestamp - cost[0]
    duration = max(msgs[-1].timestamp - start, 1e-12)
    longest, busy_start, busy_end = 0.0, None, None
    busy, overlapping = 0.0, 0
    for m, c in zip(msgs, cost, strict=True):
        s, e = m.timestamp - c, m.timestamp
        # the bus carries one frame at a time: time already covered by an earlier frame is
        # not counted again (a frame that overlaps says the timestamps or bit rate are off)
        if busy_end is not None and s < busy_end - 1e-9:
            overlapping += 1
        busy += max(0.0, e - max(s, busy_end if busy_end is not None else s))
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
        busy_id = sum(c for _, c in rows)
        if gaps:
            mean = sum(gaps) / len(gaps)
            std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
            figures = (mean, min(gaps), max(gaps), std)
        else:
            figures = (None, None, None, None)
        per_id.append(LogIdStats(ident, ext, len(rows), *figures, busy_id,
                                 min(busy_id / duration, 1.0)))
    short = max(len(rows) for rows in groups.values()) < 3
    return LogStats(len(msgs), duration, min(busy / duration, 1.0), longest, per_id,
                    overlapping, short)
