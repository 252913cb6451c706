"""Reading a run directory for the HTML report: files, jobs, bus frames, the worst cycle.

Every large file is streamed (:mod:`rtemu.report._stream`): the figures over the whole run are
accumulated on the way, and only the records of the worst cycle's window are kept, in a second
pass once that cycle is known; memory stays bounded in the run's length.
"""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rtemu.errors import DataFileError
from rtemu.report._stream import job_rows, scan_misses, trace_events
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
class WorstCycle:
    """The cycle the report draws as a timeline, and why it is the worst."""

    cycle: int
    start_ns: int
    deadline_ns: int
    end_ns: int
    reason: str
    miss: dict | None
    culprit: Span | None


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


def _period_ns(summary: dict, path: Path) -> int:
    if isinstance(summary.get("period_ns"), int) and summary["period_ns"] > 0:
        return int(summary["period_ns"])
    # Otherwise the release spacing of consecutive cycles of one task (the first rows).
    last: dict[tuple[str, str], tuple[int, int]] = {}
    spacings = []
    for row in job_rows(path, JOB_COLUMNS):
        _, c, node, task, _, r = row[:6]
        prev = last.get((node, task))
        if prev is not None and c > prev[0]:
            spacings.append((r - prev[1]) // (c - prev[0]))
        last[(node, task)] = (c, r)
        if len(spacings) >= 10_000:
            break
    if spacings:
        return int(np.median(spacings))
    cycles = int(summary.get("cycles", 0) or 0)
    if cycles > 0 and summary.get("emulated_s"):
        return round(float(summary["emulated_s"]) * 1e9 / cycles)
    return 1_000_000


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


class _JobScan:
    """The first pass over jobs.csv, fed as the trace pass goes: response counts per task,
    the slowest job, and the joint jobs by (node, finish) for matching their output frames."""

    def __init__(self, path: Path, period_ns: int) -> None:
        self.rows = job_rows(path, JOB_COLUMNS)
        self.responses: dict = defaultdict(Counter)
        self.nodes: dict[str, None] = {}
        self.slowest: tuple | None = None
        self.pending: dict[tuple[str, int], tuple[int, int]] = {}  # -> (cycle, row index)
        self.horizon = JOIN_HORIZON * period_ns
        self.last_finish = -1
        self.done = False

    def _take(self, row: tuple) -> None:
        i, c, node, task, joint, r, s, f, _ = row
        self.nodes.setdefault(node)
        if f >= 0:
            resp = f - r
            self.responses[(node, task)][resp] += 1
            if self.slowest is None or resp > self.slowest[0]:
                self.slowest = (resp, c, node, task, s, f)
            if joint >= 0:
                self.pending.setdefault((node, f), (c, i))
            self.last_finish = max(self.last_finish, f)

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
    T = _period_ns(summary, path / JOBS)
    cycles = int(summary.get("cycles", 0) or 0)
    width = max(1, -(-(cycles + 1) // LOAD_BINS)) * T  # a bin: whole periods
    # pass 1: the trace's frames (bus load; output frames matched to their joint jobs) with
    # jobs.csv read alongside (responses, the slowest job)
    scan = _JobScan(path / JOBS, T)
    busy: dict[int, int] = defaultdict(int)
    latest = None  # (chain, -row, cycle, span) of the latest voltage arrival
    t_end = -1
    for span in _bus_frames(path / TRACE):
        a, b = span.start_ns, span.end_ns
        t_end = max(t_end, b)
        k = a // width
        while a < b:
            edge = min(b, (k + 1) * width)
            busy[k] += edge - a
            a, k = edge, k + 1
        if span.sender and span.queued_ns >= 0:
            scan.advance_to(span.queued_ns)
            job = scan.pending.pop((span.sender, span.queued_ns), None)
            if job is not None:
                key = (span.end_ns - job[0] * T, -job[1])
                if latest is None or key > latest[:2]:
                    latest = (*key, job[0], span)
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
    wc_cycle, culprit, reason = _pick_cycle(worst_miss, latest, scan.slowest, T)
    jobs, frames, worst = _empty_jobs(), [], None
    if wc_cycle is not None:
        jobs, frames, worst = _window(path, wc_cycle, worst_miss, culprit, reason, T)
    extra = {"joints.csv": path / "joints.csv"} if (path / "joints.csv").is_file() else {}
    return RunData(
        path=path, summary=summary, misses=misses, jobs=jobs, bus_frames=frames, period_ns=T,
        extra=extra, miss_count=miss_count, miss_causes=causes,
        responses={k: dict(v) for k, v in scan.responses.items()}, nodes=tuple(scan.nodes),
        load_t=load_t, load=load, load_bin_ns=width, worst=worst)


def _pick_cycle(miss, latest, slowest, T: int):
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


def _empty_jobs() -> Jobs:
    z = np.zeros(0, dtype=np.int64)
    o = np.zeros(0, dtype=object)
    return Jobs(z, o, o, z, z, z, z, z)


def _jobs_of(rows: list[tuple]) -> Jobs:
    if not rows:
        return _empty_jobs()
    cols = list(zip(*rows, strict=True))

    def col(i: int, dtype=np.int64) -> np.ndarray:
        return np.array(cols[i], dtype=dtype)

    return Jobs(cycle=col(1), node=col(2, object), task=col(3, object), joint=col(4),
                release_ns=col(5), start_ns=col(6), finish_ns=col(7), cost_ns=col(8))


def _window(path: Path, cycle: int, miss, culprit, reason: str, T: int):
    """Pass 2: the worst cycle's jobs and window, its bus culprit, and the records in it."""
    in_cycle = [row for row in job_rows(path / JOBS, JOB_COLUMNS) if row[1] == cycle]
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
    bus_culprit = miss is not None and str(miss.get("cause")) == "bus" and finish is not None
    # the window's end is known up to the bus culprit, which ends by finish + 1
    hi = max(ends + ([int(finish) + 1] if bus_culprit else [])
             + ([culprit.end_ns] if culprit is not None else [])) + max(T // 20, 1)
    frames, near = [], None
    for span in _bus_frames(path / TRACE):
        if bus_culprit and span.end_ns <= int(finish) + 1 and (
                near is None or span.end_ns > near.end_ns):
            near = span
        if span.end_ns >= start and span.start_ns <= hi:
            frames.append(span)
    if bus_culprit:
        culprit = near
    if culprit is not None:
        ends.append(culprit.end_ns)
    end = max(ends) + max(T // 20, 1)
    frames = sorted((s for s in frames if s.start_ns <= end),
                    key=lambda s: (s.start_ns, s.end_ns))
    rows = [row for row in job_rows(path / JOBS, JOB_COLUMNS)
            if row[1] == cycle or (row[6] <= end and (row[7] >= start or row[7] < 0))]
    return _jobs_of(rows), frames, WorstCycle(cycle, start, deadline, end, reason, miss,
                                              culprit)


def worst_cycle(run: RunData) -> WorstCycle | None:
    """The cycle with the latest deadline miss or, with no misses, the latest voltage arrival.

    Without frame senders in the trace, a run without misses shows the cycle of its slowest job.
    """
    return run.worst


def bus_load_series(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """Bus busy fraction per bin of :attr:`RunData.load_bin_ns` (one sampling period unless
    the run has more than :data:`LOAD_BINS` of them): (bin start in s, load 0..1)."""
    return run.load_t, run.load
