"""Streaming readers of a run directory's large files for the report: trace events one line at
a time, jobs.csv rows one at a time, and exact percentiles from value counts.

Private to :mod:`rtemu.report.html_data`; memory stays bounded in the files' length.
"""

from __future__ import annotations

import csv
import heapq
import json
import math
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

from rtemu.errors import DataFileError
from rtemu.report.records import complete_lines, miss_record, note


def trace_events(path: Path) -> Iterator[dict]:
    """The events of a Chrome trace, one at a time.

    rtemu's own trace (a JSON array, one event per line) is read line by line; an interrupted
    run's file may lack its closing bracket and end in a cut line, which is left out. Any other
    layout (``{"traceEvents": [...]}``, an array on one line) is parsed whole.
    """
    with open(path, "rb") as f:
        head = f.read(2)
    if head[:1] != b"[" or head[1:2] not in (b"\n", b"\r"):
        yield from _whole(path)
        return
    with open(path, "rb") as f:
        f.readline()
        bad = None
        for n, raw in enumerate(f, 2):
            line = raw.strip()
            if line.startswith(b","):
                line = line[1:]
            if line.endswith(b","):
                line = line[:-1]
            if not line or line == b"]":
                continue
            if bad is not None:  # a damaged line before the last one
                raise DataFileError(f"{path}: line {bad[0]}: not valid JSON ({bad[1]})")
            try:
                event = json.loads(line)
            except json.JSONDecodeError as exc:
                bad = (n, exc)  # acceptable only as the last, cut line
                continue
            if isinstance(event, dict):
                yield event
        if bad is not None:
            note(f"{path}: line {bad[0]}: the last trace event is cut off (the writer was "
                 "stopped mid-record): ignored")


def _whole(path: Path) -> Iterator[dict]:
    text = path.read_text()
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        body = text.rstrip().rstrip(",")
        try:
            doc = json.loads(body + "]") if body.startswith("[") else None
        except json.JSONDecodeError:
            doc = None
        if doc is None:
            raise DataFileError(f"{path}: not valid JSON ({exc})") from None
    events = doc.get("traceEvents", []) if isinstance(doc, dict) else doc
    if not isinstance(events, list):
        raise DataFileError(f"{path}: expected a list of trace events or {{'traceEvents': [...]}}")
    for ev in events:
        if isinstance(ev, dict):
            yield ev


def int_or_missing(text: str) -> int:
    """A jobs.csv integer cell (-1 where empty: no joint, never finished)."""
    return int(text) if text not in ("", "None", "null") else -1


def job_rows(path: Path, columns: tuple[str, ...]) -> Iterator[tuple]:
    """Rows of jobs.csv as ``(index, cycle, node, task, joint, release, start, finish, cost)``.

    Raises
    ------
    DataFileError
        A missing column, or a cell that is not an integer (naming the line).
    """
    # complete lines only: a row cut by a kill is left out with a note, never counted
    lines = complete_lines(path, what="job row")
    first = next(lines, None)
    header = tuple(next(csv.reader([first[1]]))) if first is not None else ()
    missing = [c for c in columns if c not in header]
    if missing:
        raise DataFileError(f"{path}: line 1: missing column(s) {missing}; expected header "
                            f"{','.join(columns)}, found {','.join(header)!r}")
    ix = [header.index(c) for c in ("cycle", "node", "task", "joint", "release_ns",
                                     "start_ns", "finish_ns", "cost_ns")]
    conv = int_or_missing
    names = ("cycle", "node", "task", "joint", "release_ns", "start_ns", "finish_ns", "cost_ns")
    for i, (n, line) in enumerate(lines):
        row = next(csv.reader([line]), [])
        if len(row) != len(header):
            raise DataFileError(f"{path}: line {n}: expected {len(header)} fields, found "
                                f"{len(row)}")
        c, node, task, j, r, s, f, cost = (row[k] for k in ix)
        try:
            yield (i, conv(c), node, task, conv(j), conv(r), conv(s), conv(f), conv(cost))
        except ValueError:
            bad = next(name for name, k in zip(names, ix, strict=True)
                       if name not in ("node", "task") and not _is_int_cell(row[k]))
            raise DataFileError(f"{path}: line {n}: {bad}: expected an integer, found "
                                f"{row[ix[names.index(bad)]]!r}") from None


def _is_int_cell(text: str) -> bool:
    try:
        int_or_missing(text)
    except ValueError:
        return False
    return True


def percentiles(counts: dict[int, int], qs: list[float]) -> list[float]:
    """``numpy.percentile`` (linear) of the multiset ``{value: count}`` at each of ``qs``."""
    values = sorted(counts)
    n = sum(counts.values())
    out = []
    for q in qs:
        h = (n - 1) * q / 100.0
        lo = math.floor(h)
        a, b = _nth(values, counts, lo), _nth(values, counts, min(lo + 1, n - 1))
        t = h - lo
        out.append(float(a + (b - a) * t) if t < 0.5 else float(b - (b - a) * (1 - t)))
    return out


def _nth(values: list[int], counts: dict[int, int], k: int) -> int:
    seen = 0
    for v in values:
        seen += counts[v]
        if k < seen:
            return v
    return values[-1]


def scan_misses(path: Path, limit: int) -> tuple[list[dict], int, dict, dict | None]:
    """The ``limit`` latest misses of misses.jsonl (latest first), their count, their count
    by cause, and the worst (latest, then earliest cycle), streamed."""
    if not path.is_file():
        raise DataFileError(f"{path}: no misses.jsonl: is {path.parent} a run directory?")
    top: list = []
    count, causes, worst, worst_key = 0, Counter(), None, None
    # a cut last line (a killed run) is left out with a note, as every reader does
    for n, line in complete_lines(path, what="miss record"):
        if not line.strip():
            continue
        m = miss_record(path, n, line)
        count += 1
        causes[str(m.get("cause"))] += 1
        late = m.get("lateness_ns") or 0
        key = (late, -(m.get("cycle") or 0))
        if worst_key is None or key > worst_key:
            worst, worst_key = m, key
        entry = (late, -count, m)  # the earlier of equal lateness first, as sorted() did
        if len(top) < limit:
            heapq.heappush(top, entry)
        elif entry > top[0]:
            heapq.heapreplace(top, entry)
    latest = [m for _, _, m in sorted(top, key=lambda e: (-e[0], -e[1]))]
    return latest, count, dict(causes), worst
