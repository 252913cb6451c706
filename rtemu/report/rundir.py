"""The run directory: summary.json, misses.jsonl, jobs.csv and trace.json, written as the run goes.

Every writer flushes as it goes; ``summary.json`` is written with ``complete: false`` at the
start and rewritten at the end, so an interrupted run still leaves parseable files. frames.log
is written by the bus's log writer (:mod:`rtemu.bus`), not here.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

JOBS_HEADER = "cycle,node,task,joint,release_ns,start_ns,finish_ns,mul,add,div,cost_ns"
SUMMARY = "summary.json"
MISSES = "misses.jsonl"
JOBS = "jobs.csv"
TRACE = "trace.json"


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON through a temporary file and a rename, so a reader never sees half a file."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class TraceWriter:
    """Chrome trace event format (JSON array form), one track per processor and one for the bus.

    Complete events (``ph: X``) for jobs and frames, instant events (``ph: i``) for deadline
    misses; timestamps in microseconds with nanosecond decimals. The array is closed by
    :meth:`close`; if the process dies first, Perfetto and chrome://tracing still load the
    file (the format allows the closing bracket to be missing).
    """

    def __init__(self, path: Path, tracks: list[str]) -> None:
        self._f = open(path, "w", encoding="utf-8")
        self._f.write("[\n")
        self._first = True
        self._heads: dict[tuple[str, str], str] = {}
        # durations repeat (a frame type's time, a job's cost): each is formatted once
        self._durs: dict[int, str] = {}
        self._senders: dict[str, str] = {}
        self.tid = {name: i + 1 for i, name in enumerate(tracks)}
        self._meta("process_name", 0, {"name": "rtemu"})
        for name, tid in self.tid.items():
            self._meta("thread_name", tid, {"name": name})
            self._meta("thread_sort_index", tid, {"sort_index": tid})

    def _emit(self, text: str) -> None:
        if self._first:
            self._first = False
            self._f.write(text)
        else:
            self._f.write(",\n" + text)

    def _meta(self, name: str, tid: int, args: dict) -> None:
        self._emit(json.dumps({"name": name, "ph": "M", "pid": 1, "tid": tid, "args": args}))

    def span(self, track: str, name: str, start_ns: int, end_ns: int, args_json: str) -> None:
        """A complete event on ``track``; ``args_json`` is a ready JSON object text."""
        # called for every job and frame: the constant head of the event is built once
        head = self._heads.get((track, name))
        if head is None:
            head = self._heads[(track, name)] = (
                f',\n{{"name":{json.dumps(name)},"ph":"X","pid":1,"tid":{self.tid[track]},"ts":')
        self._f.write(f'{head}{start_ns / 1000:.3f},"dur":{(end_ns - start_ns) / 1000:.3f},'
                      f'"args":{args_json}}}')

    def _head(self, track: str, name: str) -> str:
        head = self._heads[(track, name)] = (
            f',\n{{"name":{json.dumps(name)},"ph":"X","pid":1,"tid":{self.tid[track]},"ts":')
        return head

    def _dur(self, dur_ns: int) -> str:
        text = self._durs[dur_ns] = f"{dur_ns / 1000:.3f}"
        return text

    def frame_span(self, name: str, sender: str, start_ns: int, end_ns: int, queued_ns: int,
                   attempts: int, dropped: bool) -> None:
        """A frame on the ``bus`` track: what :meth:`span` writes with the args ``sender``,
        ``queued_ns``, ``attempts`` and ``dropped``, in one formatting step."""
        head = self._heads.get(("bus", name)) or self._head("bus", name)
        dur = end_ns - start_ns
        dur_text = self._durs.get(dur) or self._dur(dur)
        pre = self._senders.get(sender)
        if pre is None:
            pre = self._senders[sender] = f'"args":{{"sender":"{sender}","queued_ns":'
        self._f.write(f'{head}{start_ns / 1000:.3f},"dur":{dur_text},{pre}{queued_ns},'
                      f'"attempts":{attempts},"dropped":{"true" if dropped else "false"}}}}}')

    def job_span(self, track: str, task: str, start_ns: int, end_ns: int, cycle: int,
                 release_ns: int, ops: tuple[int, ...]) -> None:
        """A job on its processor's track: what :meth:`span` writes with the args ``cycle``,
        ``release_ns`` and the ``mul``, ``add``, ``div`` counts, in one formatting step."""
        head = self._heads.get((track, task)) or self._head(track, task)
        dur = end_ns - start_ns
        dur_text = self._durs.get(dur) or self._dur(dur)
        self._f.write(f'{head}{start_ns / 1000:.3f},"dur":{dur_text},"args":{{"cycle":{cycle},'
                      f'"release_ns":{release_ns},"mul":{ops[0]},"add":{ops[1]},'
                      f'"div":{ops[2]}}}}}')

    def instant(self, track: str, name: str, t_ns: int, args: dict) -> None:
        """An instant event (a deadline miss) on ``track``."""
        self._emit(json.dumps({
            "name": name, "ph": "i", "s": "t", "pid": 1, "tid": self.tid[track],
            "ts": round(t_ns / 1000, 3), "args": args,
        }, separators=(",", ":")))

    def flush(self) -> None:
        """Push buffered events to the file."""
        self._f.flush()

    def close(self) -> None:
        """Close the JSON array and the file."""
        if not self._f.closed:
            self._f.write("\n]\n")
            self._f.close()


class RunDirectory:
    """Writers of one run directory.

    Parameters
    ----------
    out : Path
        The directory (created if missing; existing run files in it are replaced).
    tracks : list of str
        Trace tracks, one per processor, then the bus.
    """

    def __init__(self, out: Path, *, tracks: list[str]) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self._misses = open(self.out / MISSES, "w", encoding="utf-8")
        self._jobs = open(self.out / JOBS, "w", encoding="utf-8", newline="")
        self._jobs.write(JOBS_HEADER + "\n")
        self.trace = TraceWriter(self.out / TRACE, tracks)
        self._closed = False

    def write_summary(self, summary: dict[str, Any]) -> None:
        """(Re)write summary.json atomically."""
        write_json_atomic(self.out / SUMMARY, summary)

    def miss(self, record: dict[str, Any]) -> None:
        """Append one deadline-miss record to misses.jsonl."""
        self._misses.write(json.dumps(record, separators=(", ", ": ")) + "\n")

    def job(self, node: str, task: str, cycle: int, joint: int | None, release_ns: int,
            start_ns: int, finish_ns: int, ops: tuple[int, ...], cost_ns: int) -> None:
        """Append one job to jobs.csv."""
        self._jobs.write(
            f"{cycle},{node},{task},{'' if joint is None else joint},{release_ns},{start_ns},"
            f"{finish_ns},{ops[0]},{ops[1]},{ops[2]},{cost_ns}\n"
        )

    def flush(self) -> None:
        """Flush every stream (called at progress ticks and on interruption)."""
        self._misses.flush()
        self._jobs.flush()
        self.trace.flush()

    def close(self) -> None:
        """Flush and close everything but the summary (written separately)."""
        if self._closed:
            return
        self._closed = True
        self._misses.close()
        self._jobs.close()
        self.trace.close()


def read_summary(run_dir: Path) -> dict[str, Any]:
    """Read summary.json of a run directory (a clear error when missing or damaged)."""
    from rtemu.errors import DataFileError

    path = Path(run_dir) / SUMMARY
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataFileError(f"{path}: no summary.json: is {run_dir} a run directory?") from None
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: not valid JSON ({exc})") from None


def read_misses(run_dir: Path) -> list[dict[str, Any]]:
    """Read misses.jsonl of a run directory; a damaged line is an error naming it."""
    from rtemu.errors import DataFileError

    path = Path(run_dir) / MISSES
    if not path.is_file():
        raise DataFileError(f"{path}: no misses.jsonl: is {run_dir} a run directory?")
    out = []
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise DataFileError(f"{path}: line {n}: not valid JSON ({exc})") from None
    return out
