"""Reading a run directory for the HTML report: files, jobs, bus frames, the worst cycle."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rtemu.errors import DataFileError
from rtemu.report.records import (
    FRAME_LOG_SUFFIXES,
    JOBS,
    JOBS_HEADER,
    MISSES,
    SUMMARY,
    TRACE,
    read_jobs_rows,
    read_misses,
    read_summary,
    read_trace,
)

#: Files a run directory must hold for a report (the design's "Outputs of a run"), and a
#: frame log: the one summary.json names (``frame_log``), else frames.log/.asc/.blf/.csv/.trc
REQUIRED_FILES: tuple[str, ...] = (SUMMARY, MISSES, JOBS, TRACE)
#: jobs.csv's columns, as the run directory writes them
JOB_COLUMNS: tuple[str, ...] = tuple(JOBS_HEADER.split(","))
SUMMARY_KEYS: tuple[str, ...] = ("verdict", "nodes", "bus", "joints")


@dataclass(frozen=True)
class Jobs:
    """Every job of a run as columns (``finish_ns`` is -1 for a job that never finished)."""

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
class RunData:
    """A run directory's contents, parsed."""

    path: Path
    summary: dict
    misses: list[dict]
    jobs: Jobs
    bus_frames: list[Span]
    period_ns: int
    extra: dict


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
    if frame_log_of(path) is None:
        missing.append("a frame log (frames.log, .asc, .blf, .csv or .trc)")
    if missing:
        raise DataFileError(
            f"RUN_DIR: expected a run directory ({holds}), found {str(path)!r}, incomplete: "
            f"missing {', '.join(missing)}")


_JOB_INTS = ("cycle", "joint", "release_ns", "start_ns", "finish_ns", "cost_ns")


def _read_jobs(path: Path) -> Jobs:
    rows = read_jobs_rows(path, JOB_COLUMNS, _JOB_INTS)

    def col(name: str, dtype=np.int64) -> np.ndarray:
        return np.array([r[name] for r in rows], dtype=dtype)
    return Jobs(
        cycle=col("cycle"),
        node=col("node", object),
        task=col("task", object),
        joint=col("joint"),
        release_ns=col("release_ns"),
        start_ns=col("start_ns"),
        finish_ns=col("finish_ns"),
        cost_ns=col("cost_ns"),
    )


def _read_bus_frames(path: Path) -> list[Span]:
    """Frames on the bus track(s) of a Chrome trace: complete ('X') events on a bus track."""
    doc = read_trace(path)
    events = doc.get("traceEvents", []) if isinstance(doc, dict) else doc
    if not isinstance(events, list):
        raise DataFileError(f"{path}: expected a list of trace events or {{'traceEvents': [...]}}")
    names: dict[tuple[str, object], str] = {}
    for i, ev in enumerate(events):
        if not isinstance(ev, dict):
            raise DataFileError(f"{path}: event {i}: expected a JSON object, found {ev!r:.40}")
        if ev.get("ph") == "M" and ev.get("name") in ("process_name", "thread_name"):
            key = ("pid", ev.get("pid")) if ev["name"] == "process_name" else (
                "tid", (ev.get("pid"), ev.get("tid")))
            args = ev.get("args")
            names[_hashable(key)] = str(args.get("name", "") if isinstance(args, dict) else "")
    spans = []
    for i, ev in enumerate(events):
        if ev.get("ph") != "X":
            continue
        track = names.get(_hashable(("tid", (ev.get("pid"), ev.get("tid")))), "")
        proc = names.get(_hashable(("pid", ev.get("pid"))), "")
        if "bus" not in f"{proc} {track} {ev.get('cat', '')}".lower():
            continue
        # Chrome trace times are microseconds (floats); emulated time is integer ns.
        args = ev.get("args") or {}
        if not isinstance(args, dict):
            raise DataFileError(f"{path}: event {i}: args: expected an object, found {args!r:.40}")
        ts = _number(path, i, "ts", ev.get("ts", 0.0))
        dur = _number(path, i, "dur", ev.get("dur", 0.0))
        queued = _number(path, i, "args.queued_ns", args.get("queued_ns", -1))
        start = round(ts * 1000)
        spans.append(Span(track=track or proc or "bus", label=str(ev.get("name", "")),
                          start_ns=start, end_ns=start + round(dur * 1000),
                          sender=str(args.get("sender", "")), queued_ns=int(queued)))
    spans.sort(key=lambda s: (s.start_ns, s.end_ns))
    return spans


def _hashable(key: object) -> object:
    # a pid or tid of any JSON type (a list, an object) as a dictionary key
    try:
        hash(key)
    except TypeError:
        return repr(key)
    return key


def _number(path: Path, i: int, key: str, value: object) -> float:
    import math

    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value) or abs(value) > 1e15:
        raise DataFileError(f"{path}: event {i}: {key}: expected a finite number, found "
                            f"{value!r:.40}")
    return float(value)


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


def _period_ns(summary: dict, jobs: Jobs) -> int:
    if isinstance(summary.get("period_ns"), int) and summary["period_ns"] > 0:
        return int(summary["period_ns"])
    # Otherwise the release spacing of consecutive cycles of one task.
    if len(jobs.cycle) > 1:
        order = np.lexsort((jobs.cycle, jobs.task, jobs.node))
        c, r = jobs.cycle[order], jobs.release_ns[order]
        dc, dr = np.diff(c), np.diff(r)
        ok = dc > 0
        if np.any(ok):
            return int(np.median(dr[ok] // dc[ok]))
    cycles = int(summary.get("cycles", 0) or 0)
    if cycles > 0 and summary.get("emulated_s"):
        return round(float(summary["emulated_s"]) * 1e9 / cycles)
    return 1_000_000


def load_run(path: Path) -> RunData:
    """Read and check a run directory; raise :class:`DataFileError` naming what is wrong."""
    path = Path(path)
    check_run_dir(path)
    summary = read_summary(path)
    check_summary(path, summary)
    jobs = _read_jobs(path / "jobs.csv")
    extra = {"joints.csv": path / "joints.csv"} if (path / "joints.csv").is_file() else {}
    return RunData(
        path=path,
        summary=summary,
        misses=read_misses(path),
        jobs=jobs,
        bus_frames=_read_bus_frames(path / "trace.json"),
        period_ns=_period_ns(summary, jobs),
        extra=extra,
    )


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


def output_frames(run: RunData) -> dict[int, Span]:
    """Map each job (row index in jobs.csv) to the first bus frame its node queued at its finish.

    Needs the ``sender`` and ``queued_ns`` arguments of the trace's frame events; jobs without
    a matching frame are left out.
    """
    jobs = run.jobs
    by_sender: dict[tuple[str, int], Span] = {}
    for s in run.bus_frames:
        if s.sender and s.queued_ns >= 0:
            by_sender.setdefault((s.sender, s.queued_ns), s)
    out = {}
    for k in np.flatnonzero((jobs.joint >= 0) & (jobs.finish_ns >= 0)):
        span = by_sender.get((str(jobs.node[k]), int(jobs.finish_ns[k])))
        if span is not None:
            out[int(k)] = span
    return out


def _job_span(jobs: Jobs, k: int) -> Span:
    return Span(str(jobs.node[k]), str(jobs.task[k]), int(jobs.start_ns[k]),
                int(jobs.finish_ns[k]))


def worst_cycle(run: RunData) -> WorstCycle | None:
    """The cycle with the latest deadline miss or, with no misses, the latest voltage arrival.

    Without frame senders in the trace, a run without misses shows the cycle of its slowest job.
    """
    jobs = run.jobs
    if len(jobs.cycle) == 0:
        return None
    T = run.period_ns
    miss = max(run.misses, key=lambda m: (m.get("lateness_ns") or 0, -m.get("cycle", 0)),
               default=None)
    culprit, reason = None, ""
    if miss is not None:
        cycle = int(miss["cycle"])
    else:
        outs = output_frames(run)
        if outs:
            # the chain from the cycle's start to the arrival of a joint's output frame
            k = max(outs, key=lambda i: (outs[i].end_ns - int(jobs.cycle[i]) * T, -i))
            cycle, culprit = int(jobs.cycle[k]), outs[k]
            chain = (culprit.end_ns - cycle * T) / 1e3
            reason = (f"no deadline misses; the latest arrival is in cycle {cycle}: "
                      f"{culprit.label} from {culprit.sender} (after {jobs.task[k]}) arrived "
                      f"{chain:.1f} us after the cycle start, {T / 1e3 - chain:.1f} us before "
                      "the end of the period")
        else:
            k = int(np.argmax(jobs.response_ns))
            cycle, culprit = int(jobs.cycle[k]), _job_span(jobs, k)
            reason = (f"no deadline misses; cycle {cycle} has the slowest job "
                      f"({jobs.task[k]} on {jobs.node[k]}, "
                      f"{(jobs.finish_ns[k] - jobs.release_ns[k]) / 1e3:.1f} us from release)")
    in_cycle = jobs.cycle == cycle
    start = min(int(jobs.release_ns[in_cycle].min()), cycle * T)
    deadline = int(miss["deadline_ns"]) if miss else (cycle + 1) * T
    if miss is not None:
        cause = str(miss.get("cause"))
        finish = miss.get("finish_ns")
        if cause == "bus" and finish is not None:
            near = [s for s in run.bus_frames if s.end_ns <= int(finish) + 1]
            culprit = max(near, key=lambda s: s.end_ns) if near else None
        elif cause in ("compute", "blocked"):
            sel = in_cycle & (jobs.node == miss.get("node")) & (jobs.task == miss.get("task"))
            if miss.get("joint") is not None:
                sel &= jobs.joint == int(miss["joint"])
            idx = np.flatnonzero(sel)
            if idx.size:
                culprit = _job_span(jobs, int(idx[0]))
        late = (miss.get("lateness_ns") or 0) / 1e3
        what = f"joint {miss.get('joint')} {miss.get('task')} on {miss.get('node')}"
        if finish is None:
            reason = f"cycle {cycle}: {what} never arrived (cause {cause})"
        else:
            reason = f"cycle {cycle}: {what} late by {late:.1f} us (cause {cause})"
    ends = [deadline, int(jobs.finish_ns[in_cycle].max())]
    if culprit is not None:
        ends.append(culprit.end_ns)
    end = max(ends) + max(T // 20, 1)
    return WorstCycle(cycle, start, deadline, end, reason, miss, culprit)


def bus_load_series(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """Bus busy fraction per sampling period: (period start in s, load 0..1)."""
    frames = run.bus_frames
    if not frames:
        return np.zeros(0), np.zeros(0)
    T = run.period_ns
    t_end = max(s.end_ns for s in frames)
    n = t_end // T + 1
    busy = np.zeros(n, dtype=np.int64)
    for s in frames:
        a, b = s.start_ns, s.end_ns
        k = a // T
        while a < b:
            edge = min(b, (k + 1) * T)
            busy[k] += edge - a
            a, k = edge, k + 1
    return np.arange(n) * T / 1e9, busy / T
