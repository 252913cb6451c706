"""Reading a run directory for the HTML report: files, jobs, bus frames, the worst cycle.

Every large file is read once, streamed (:mod:`rtemu.report._stream`): the figures over the
whole run are accumulated on the way, and only the records a candidate worst cycle's window may
need are kept (:mod:`rtemu.report._window`); memory stays bounded in the run's length.
"""

from __future__ import annotations

import itertools
import json
import warnings
from collections import Counter, defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rtemu.errors import DataFileError, TruncatedRecord
from rtemu.report._stream import job_rows, scan_misses, trace_events
from rtemu.report._window import (
    Candidate,
    Jobs,
    Recent,
    Span,
    WorstCycle,
    cut_window,
    empty_jobs,
    pick_cycle,
)
from rtemu.report.records import (
    FRAME_LOG_SUFFIXES,
    JOBS,
    JOBS_HEADER,
    MISSES,
    SUMMARY,
    TRACE,
    read_summary,
)

#: Files a run directory must hold for a report (the design's "Outputs of a run"), and a
#: frame log: the one summary.json names (``frame_log``), else frames.log/.asc/.blf/.csv/.trc
REQUIRED_FILES: tuple[str, ...] = (SUMMARY, MISSES, JOBS, TRACE)
#: jobs.csv's columns, as the run directory writes them
JOB_COLUMNS: tuple[str, ...] = tuple(JOBS_HEADER.split(","))
SUMMARY_KEYS: tuple[str, ...] = ("verdict", "nodes", "bus", "joints")
#: Misses the report keeps (the latest ones); the rest are counted.
MISS_LIMIT = 12
#: Most bins of the bus-load series (a bin is a whole number of periods).
LOAD_BINS = 4000
#: How far (periods) a frame's queuing instant may lie from its job's finish in the trace's
#: order, for matching voltage frames to their jobs.
JOIN_HORIZON = 50


def frame_log_of(path: Path) -> Path | None:
    """The frame log of run directory ``path``: the file summary.json names (``frame_log``,
    any suffix rtemu writes: .log, .asc, .blf, .csv, .trc), else the first ``frames.*``."""
    path = Path(path)
    try:
        named = read_summary(path).get("frame_log")
    except DataFileError:
        named = None
    if isinstance(named, str) and Path(named).name == named:
        return path / named if (path / named).is_file() else None
    for suffix in FRAME_LOG_SUFFIXES:
        if (path / f"frames{suffix}").is_file():
            return path / f"frames{suffix}"
    return None


def check_run_dir(path: Path) -> None:
    """Raise :class:`DataFileError` naming every required file missing from ``path``."""
    path = Path(path)
    holds = f"{', '.join(REQUIRED_FILES)} and a frame log"
    if not path.is_dir():
        raise DataFileError(f"RUN_DIR: expected a run directory ({holds}), found "
                            f"{str(path)!r}, not a directory")
    missing = [f for f in REQUIRED_FILES if not (path / f).is_file()]
    no_log = frame_log_of(path) is None
    if no_log:
        missing.append("a frame log (frames.log, .asc, .blf, .csv or .trc)")
    if missing:
        off = _outputs_off(path)
        gone = {"trace": TRACE in missing, "frames": no_log, "jobs": JOBS in missing}
        why = [f"--{o} {off[o]}" for o in ("trace", "frames", "jobs") if gone[o] and o in off]
        raise DataFileError(
            f"RUN_DIR: expected a run directory ({holds}), found {str(path)!r}, incomplete: "
            f"missing {', '.join(missing)}"
            + (f"; the run was made with {', '.join(why)}: a report needs all three files"
               if why else ""))


def _outputs_off(path: Path) -> dict[str, str]:
    # the output choices summary.json records as not "all" (empty when it cannot tell)
    try:
        outputs = json.loads((path / SUMMARY).read_text()).get("outputs") or {}
        return {k: v for k, v in outputs.items() if v == "none"}
    except (OSError, ValueError, AttributeError):
        return {}


#: summary.json keys the report reads, with what they must be when present
_SUMMARY_TYPES: dict[str, tuple[type, ...]] = {
    "nodes": (dict,), "bus": (dict,), "joints": (dict,), "misses_by_cause": (dict,),
    "period_ns": (int,), "deadline_ns": (int, float), "cycles": (int,),
    "cycles_planned": (int,), "emulated_s": (int, float), "wall_s": (int, float),
    "worst_chain_ns": (int, float, type(None)), "misses": (int,),
}


def check_summary(path: Path, summary: dict) -> None:
    """Raise :class:`DataFileError` naming the first key of summary.json the report would
    misread: a required key missing, or a value of the wrong type."""
    where = path / SUMMARY
    absent = [k for k in SUMMARY_KEYS if k not in summary]
    if absent:
        raise DataFileError(f"{where}: missing key(s) {absent}")
    for key, kinds in _SUMMARY_TYPES.items():
        if key in summary and (not isinstance(summary[key], kinds)
                               or isinstance(summary[key], bool)):
            kind = " or ".join(k.__name__ for k in kinds)
            raise DataFileError(f"{where}: {key}: expected {kind}, found {summary[key]!r:.60}")
    for group in ("nodes", "joints"):
        for name, value in summary[group].items():
            if not isinstance(value, dict):
                raise DataFileError(f"{where}: {group}.{name}: expected an object, found "
                                    f"{value!r:.60}")
            tasks = value.get("tasks", {}) if group == "nodes" else {}
            if not isinstance(tasks, dict) or not all(isinstance(t, dict)
                                                      for t in tasks.values()):
                raise DataFileError(f"{where}: {group}.{name}.tasks: expected an object of "
                                    f"objects, found {tasks!r:.60}")


@dataclass(frozen=True)
class RunData:
    """A run directory's contents as the report needs them: the figures over the whole run
    (response-time counts, miss counts, the bus load in at most :data:`LOAD_BINS` bins) and
    the records of the worst cycle's window only (``jobs``, ``bus_frames``)."""

    path: Path
    summary: dict
    misses: list[dict]  #: the :data:`MISS_LIMIT` latest misses, latest first
    jobs: Jobs  #: the jobs of the worst cycle's window
    bus_frames: list[Span]  #: the bus frames of the worst cycle's window
    period_ns: int
    extra: dict
    miss_count: int = 0
    miss_causes: dict = field(default_factory=dict)
    #: ``{(node, task): {response_ns: count}}`` over every finished job
    responses: dict = field(default_factory=dict)
    #: the nodes that ran jobs (the timeline's rows)
    nodes: tuple[str, ...] = ()
    load_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    load: np.ndarray = field(default_factory=lambda: np.zeros(0))
    load_bin_ns: int = 0
    worst: WorstCycle | None = None


def _period_ns(summary: dict, rows: Iterator[tuple]) -> tuple[int, list[tuple]]:
    """The sampling period, and the job rows read to find it (the pass goes on after them)."""
    if isinstance(summary.get("period_ns"), int) and summary["period_ns"] > 0:
        return int(summary["period_ns"]), []
    # Otherwise the release spacing of consecutive cycles of one task (the first rows).
    last: dict[tuple[str, str], tuple[int, int]] = {}
    spacings, read = [], []
    for row in rows:
        read.append(row)
        _, c, node, task, _, r = row[:6]
        prev = last.get((node, task))
        if prev is not None and c > prev[0]:
            spacings.append((r - prev[1]) // (c - prev[0]))
        last[(node, task)] = (c, r)
        if len(spacings) >= 10_000:
            break
    if spacings:
        return int(np.median(spacings)), read
    cycles = int(summary.get("cycles", 0) or 0)
    if cycles > 0 and summary.get("emulated_s"):
        return round(float(summary["emulated_s"]) * 1e9 / cycles), read
    return 1_000_000, read


class _Tracks:
    """Track names of a trace's metadata events, and which tracks are the bus."""

    def __init__(self) -> None:
        self.names: dict[tuple, str] = {}

    def see(self, ev: dict) -> None:
        if ev.get("ph") == "M" and ev.get("name") in ("process_name", "thread_name"):
            key = ("pid", ev.get("pid")) if ev["name"] == "process_name" else (
                "tid", (ev.get("pid"), ev.get("tid")))
            self.names[key] = str((ev.get("args") or {}).get("name", ""))

    def bus_span(self, ev: dict) -> Span | None:
        """The bus frame of a complete event on a bus track, else None."""
        track = self.names.get(("tid", (ev.get("pid"), ev.get("tid"))), "")
        proc = self.names.get(("pid", ev.get("pid")), "")
        if "bus" not in f"{proc} {track} {ev.get('cat', '')}".lower():
            return None
        # Chrome trace times are microseconds (floats); emulated time is integer ns.
        start = round(float(ev.get("ts", 0.0)) * 1000)
        end = start + round(float(ev.get("dur", 0.0)) * 1000)
        args = ev.get("args") or {}
        return Span(track=track or proc or "bus", label=str(ev.get("name", "")),
                    start_ns=start, end_ns=end, sender=str(args.get("sender", "")),
                    queued_ns=int(args.get("queued_ns", -1)))


def _bus_frames(path: Path):
    """The bus frames of a trace, one at a time, in the file's order."""
    tracks = _Tracks()
    for ev in trace_events(path):
        if ev.get("ph") == "M":
            tracks.see(ev)
        elif ev.get("ph") == "X":
            span = tracks.bus_span(ev)
            if span is not None:
                yield span


class _Pass:
    """The one pass over jobs.csv, fed as the trace pass goes: response counts per task, the
    slowest job, the joint jobs by (node, finish) for matching their output frames, and the
    records of the candidate worst cycles' windows (the worst miss's, the latest arrival's,
    the slowest job's)."""

    def __init__(self, rows: Iterator[tuple], period_ns: int, miss: dict | None) -> None:
        self.rows, self.T = rows, period_ns
        self.responses: dict = defaultdict(Counter)
        self.nodes: dict[str, None] = {}
        self.slowest: tuple | None = None
        self.latest: tuple | None = None  # (chain, -row, cycle, span) of the latest arrival
        self.pending: dict[tuple[str, int], tuple[int, int]] = {}  # -> (cycle, row index)
        self.horizon = JOIN_HORIZON * period_ns
        self.last_finish = -1
        self.last_cycle = -1  # the latest cycle of a job row read
        self.done = False
        self.recent_rows = Recent(period_ns, start=lambda r: r[5], end=lambda r: r[7])
        self.recent_frames = Recent(period_ns, start=lambda s: s.start_ns, end=lambda s: s.end_ns)
        self.unfinished: list[tuple] = []  # every job that never finished (windows need them)
        self.windows: dict[str, Candidate] = {}
        self.miss = miss
        finish = miss.get("finish_ns") if miss else None
        self.bus_end = int(finish) + 1 if (
            miss is not None and str(miss.get("cause")) == "bus" and finish is not None) else None
        self.near: Span | None = None  # a bus miss's culprit: the last frame ending by bus_end
        if miss is not None:  # known from the start
            self.windows["miss"] = self._candidate(int(miss["cycle"]), int(miss["deadline_ns"]),
                                                   -1 if self.bus_end is None else self.bus_end)

    def _candidate(self, cycle: int, deadline_ns: int, extra_end: int) -> Candidate:
        return Candidate(cycle, deadline_ns, extra_end, self.T, self.recent_rows,
                         self.recent_frames, passed=self.last_cycle > cycle)

    def _take(self, row: tuple) -> None:
        i, c, node, task, joint, r, s, f, _ = row
        self.nodes.setdefault(node)
        self.last_cycle = max(self.last_cycle, c)
        if f < 0:
            self.unfinished.append(row)
            for w in self.windows.values():
                w.passed = w.passed or c > w.cycle
        else:
            self.recent_rows.add(row)
            for w in self.windows.values():
                w.see_row(row)
            resp = f - r
            self.responses[(node, task)][resp] += 1
            if self.slowest is None or resp > self.slowest[0]:
                self.slowest = (resp, c, node, task, s, f)
                if self.miss is None and self.latest is None:
                    self.windows["slowest"] = self._candidate(c, (c + 1) * self.T, f)
            if joint >= 0:
                self.pending.setdefault((node, f), (c, i))
            self.last_finish = max(self.last_finish, f)

    def frame(self, span: Span) -> None:
        """A bus frame of the trace, in the file's order."""
        self.recent_frames.add(span)
        for w in self.windows.values():
            w.see_frame(span)
        if self.bus_end is not None and span.end_ns <= self.bus_end and (
                self.near is None or span.end_ns > self.near.end_ns):
            self.near = span
        if span.sender and span.queued_ns >= 0:
            self.advance_to(span.queued_ns)
            job = self.pending.pop((span.sender, span.queued_ns), None)
            if job is not None:
                key = (span.end_ns - job[0] * self.T, -job[1])
                if self.latest is None or key > self.latest[:2]:
                    self.latest = (*key, job[0], span)
                    if self.miss is None:
                        self.windows.pop("slowest", None)
                        self.windows["latest"] = self._candidate(
                            job[0], (job[0] + 1) * self.T, span.end_ns)

    def advance_to(self, t: int) -> None:
        """Read rows until one finishes after ``t``; forget joint jobs long before ``t``."""
        while not self.done and self.last_finish <= t:
            row = next(self.rows, None)
            if row is None:
                self.done = True
                break
            self._take(row)
        if len(self.pending) > 4096:
            old = t - self.horizon
            self.pending = {k: v for k, v in self.pending.items() if k[1] >= old}

    def finish(self) -> None:
        """Read the rest."""
        for row in self.rows:
            self._take(row)
        self.done = True


def load_run(path: Path) -> RunData:
    """Read and check a run directory; raise :class:`DataFileError` naming what is wrong."""
    path = Path(path)
    check_run_dir(path)
    summary = read_summary(path)
    check_summary(path, summary)
    misses, miss_count, causes, worst_miss = scan_misses(path / MISSES, MISS_LIMIT)
    rows = job_rows(path / JOBS, JOB_COLUMNS)  # read once, alongside the trace
    T, first = _period_ns(summary, rows)
    cycles = int(summary.get("cycles", 0) or 0)
    width = max(1, -(-(cycles + 1) // LOAD_BINS)) * T  # a bin: whole periods
    # the one pass: the trace's frames (bus load; output frames matched to their joint jobs)
    # with jobs.csv read alongside (responses, the slowest job, the candidate windows)
    scan = _Pass(itertools.chain(first, rows), T, worst_miss)
    busy: dict[int, int] = defaultdict(int)
    t_end = -1
    for span in _bus_frames(path / TRACE):
        a, b = span.start_ns, span.end_ns
        t_end = max(t_end, b)
        k = a // width
        while a < b:
            edge = min(b, (k + 1) * width)
            busy[k] += edge - a
            a, k = edge, k + 1
        scan.frame(span)
    scan.finish()
    if t_end >= 0:
        n = t_end // width + 1
        load = np.zeros(n)
        for k, v in busy.items():
            if k < n:
                load[k] = v / width
        load_t = np.arange(n) * width / 1e9
    else:
        load, load_t = np.zeros(0), np.zeros(0)
    wc_cycle, culprit, reason = pick_cycle(worst_miss, scan.latest, scan.slowest, T)
    jobs, frames, worst = empty_jobs(), [], None
    if wc_cycle is not None:
        jobs, frames, worst = _window(path, scan, wc_cycle, culprit, reason)
    extra = {"joints.csv": path / "joints.csv"} if (path / "joints.csv").is_file() else {}
    return RunData(
        path=path, summary=summary, misses=misses, jobs=jobs, bus_frames=frames, period_ns=T,
        extra=extra, miss_count=miss_count, miss_causes=causes,
        responses={k: dict(v) for k, v in scan.responses.items()}, nodes=tuple(scan.nodes),
        load_t=load_t, load=load, load_bin_ns=width, worst=worst)


def _window(path: Path, scan: _Pass, cycle: int, culprit, reason: str):
    """The worst cycle's window from the records the pass kept; read again only if it let go
    of some the window needs (records far out of the files' time order)."""
    miss = scan.miss
    w = scan.windows["miss"] if miss is not None else (
        scan.windows["latest"] if scan.latest is not None else scan.windows["slowest"])
    rows = sorted(w.rows + scan.unfinished, key=lambda row: row[0])
    got = cut_window(cycle, miss, culprit, reason, scan.T, lambda: rows, lambda: w.frames,
                     scan.near)
    if w.holds(got[2]):
        return got
    with warnings.catch_warnings():  # the pass has noted any cut record already
        warnings.simplefilter("ignore", TruncatedRecord)
        return cut_window(cycle, miss, culprit, reason, scan.T,
                          lambda: job_rows(path / JOBS, JOB_COLUMNS),
                          lambda: _bus_frames(path / TRACE), scan.near)


def worst_cycle(run: RunData) -> WorstCycle | None:
    """The cycle with the latest deadline miss or, with no misses, the latest voltage arrival.

    Without frame senders in the trace, a run without misses shows the cycle of its slowest job.
    """
    return run.worst


def bus_load_series(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """Bus busy fraction per bin of :attr:`RunData.load_bin_ns` (one sampling period unless
    the run has more than :data:`LOAD_BINS` of them): (bin start in s, load 0..1)."""
    return run.load_t, run.load
