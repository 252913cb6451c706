"""The run directory: summary.json, misses.jsonl, jobs.csv and trace.json, written as the run goes.

jobs.csv and trace.json capture each record as integers and format them in bulk at
:meth:`RunDirectory.flush`, at close and every few thousand records; ``summary.json`` is written
at the start with ``state: "running"`` and no verdict, and rewritten at the end, so a killed
run leaves parseable files and never a verdict (readers: :mod:`rtemu.report.records`).
frames.log is written by the bus's log writer (:mod:`rtemu.bus`).
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path
from typing import Any

# the file names and the readers live with the readers (rtemu.report.records)
from rtemu.report.records import (  # noqa: F401 - re-exported
    JOBS,
    JOBS_HEADER,
    MISSES,
    SUMMARY,
    TRACE,
    read_misses,
    read_summary,
)

#: captured values a writer holds before it formats them (bounds its memory between flushes)
BUFFER_VALUES = 32_768
# Records are packed as int64 when captured: the Python ints themselves, held until the
# write-out, would be cold in the cache by then and cost more than packing them now.
_PACK1 = struct.Struct("=q").pack
_UNPACK1 = struct.Struct("=q").unpack
_PACK5 = struct.Struct("=5q").pack
_PACK8 = struct.Struct("=8q").pack
_BUFFER_BYTES = 8 * BUFFER_VALUES


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON through a temporary file and a rename, so a reader never sees half a file."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class _Records:
    """The records of one output file as captured: its templates, the records packed as int64
    (a template number and its fields, or ``-1 - k`` for literal text ``k``) and the literal
    texts, formatted in bulk and handed to the file by :meth:`drain`."""

    def __init__(self, f) -> None:
        from rtemu.report._format import Templates

        self._f = f
        self.templates = Templates()
        # the writers append to this one bytearray on their hot paths (never rebound)
        self.values = bytearray()
        self._literals: list[str] = []

    def literal(self, text: str) -> None:
        """Capture ``text`` as it is, in call order."""
        values = self.values
        values += _PACK1(-1 - len(self._literals))
        self._literals.append(text)
        if len(values) >= _BUFFER_BYTES:
            self.drain()

    def python(self, t: int, fields: list) -> None:
        """Capture a record of template ``t`` whose fields are not all int64, formatted in
        Python now (as the per-record writers did)."""
        self.literal(self.templates.text(t, fields))

    def drain(self) -> None:
        """Format what is held and hand it to the file; cleared only once written."""
        values = self.values
        if values:
            from rtemu.report._format import format_records

            self._f.write(format_records(self.templates, values, self._literals))
            values.clear()
            self._literals.clear()


def _job_rows(sinks: tuple, cycle: int, release_ns: int, start_ns: int, finish_ns: int,
              ops: tuple[int, ...], cost_ns: int) -> None:
    """Capture one job in each of ``sinks`` (pairs of a file's records and the job's template
    number there, packed): the row ``cycle, release_ns, start_ns, finish_ns, mul, add, div,
    cost_ns`` is packed once and follows the template number in every file."""
    try:
        row = _PACK8(cycle, release_ns, start_ns, finish_ns, ops[0], ops[1], ops[2], cost_ns)
    except struct.error:  # not integers within int64: this job through Python now
        fields = [cycle, release_ns, start_ns, finish_ns, ops[0], ops[1], ops[2], cost_ns]
        for records, head in sinks:
            records.python(_UNPACK1(head)[0], fields)
        return
    for records, head in sinks:
        values = records.values
        values += head
        values += row
        if len(values) >= _BUFFER_BYTES:
            records.drain()


class _Named:
    """A frame named outright: :meth:`TraceWriter.frame_span` through ``frame_tap``, the name
    (in a 1-tuple, which no identifier is) where a message has its identifier."""

    __slots__ = ("arbitration_id",)

    def __init__(self, name: str) -> None:
        self.arbitration_id = (name,)


class TraceWriter:
    """Chrome trace event format (JSON array form), one track per processor and one for the bus.

    Complete events (``ph: X``) for jobs and frames, instant events (``ph: i``) for deadline
    misses; timestamps in microseconds with nanosecond decimals. Events are kept in call
    order as a template number (one per track and name) and integers, and formatted in bulk
    by :meth:`flush`, :meth:`close` and whenever :data:`BUFFER_VALUES` values are held. The
    array is closed by :meth:`close`; if the process dies first, Perfetto and chrome://tracing
    still load the file (the format allows the closing bracket to be missing).
    """

    def __init__(self, path: Path, tracks: list[str]) -> None:
        self._f = open(path, "wb")
        self.tid = {name: i + 1 for i, name in enumerate(tracks)}
        meta = [self._meta("process_name", 0, {"name": "rtemu"})]
        for name, tid in self.tid.items():
            meta.append(self._meta("thread_name", tid, {"name": name}))
            meta.append(self._meta("thread_sort_index", tid, {"sort_index": tid}))
        self._f.write(("[\n" + ",\n".join(meta)).encode("utf-8"))
        self._records = _Records(self._f)
        self._values = self._records.values  # the hot paths append to it directly
        self._heads: dict[tuple[str, str], str] = {}
        # frame template numbers by name, sender and dropped (each registered once; looked up
        # only when frame_tap meets a new key), and as frame_tap finds them, by identifier (or
        # frame_span's name); job sinks by track then task: nested dicts, cheaper per call
        # than a tuple key
        self._frames: dict[tuple[str, str, bool], int] = {}
        self._tap_ids: dict[int | tuple, dict[str, dict[bool, int]]] = {}
        self._jobs: dict[str, dict[str, tuple]] = {}
        self._bus_names: dict[int, str] = {}

    @property
    def bus_names(self) -> dict[int, str]:
        """Message names by identifier, for :meth:`frame_tap` (assign a new dict to rename:
        frame_tap keeps each identifier's template once it has named it)."""
        return self._bus_names

    @bus_names.setter
    def bus_names(self, names: dict[int, str]) -> None:
        self._bus_names = names
        self._tap_ids = {}

    @staticmethod
    def _meta(name: str, tid: int, args: dict) -> str:
        return json.dumps({"name": name, "ph": "M", "pid": 1, "tid": tid, "args": args})

    def _head(self, track: str, name: str) -> str:
        head = self._heads.get((track, name))
        if head is None:
            head = self._heads[(track, name)] = (
                f',\n{{"name":{json.dumps(name)},"ph":"X","pid":1,"tid":{self.tid[track]},"ts":')
        return head

    def span(self, track: str, name: str, start_ns: int, end_ns: int, args_json: str) -> None:
        """A complete event on ``track``; ``args_json`` is a ready JSON object text."""
        self._records.literal(f'{self._head(track, name)}{start_ns / 1000:.3f},'
                              f'"dur":{(end_ns - start_ns) / 1000:.3f},"args":{args_json}}}')

    def frame_span(self, name: str, sender: str, start_ns: int, end_ns: int, queued_ns: int,
                   attempts: int, dropped: bool) -> None:
        """A frame on the ``bus`` track: what :meth:`span` writes with the args ``sender``,
        ``queued_ns``, ``attempts`` and ``dropped`` (integers but ``sender``)."""
        self.frame_tap(_Named(name), sender, queued_ns, start_ns, end_ns, attempts, dropped)

    def frame_tap(self, msg: Any, sender: str, queued_ns: int, start_ns: int, end_ns: int,
                  attempts: int, dropped: bool) -> None:
        """:meth:`frame_span` as a medium tap (:meth:`rtemu.bus.Medium.add_tap`): the span's
        name is the message name of ``msg.arbitration_id`` in :attr:`bus_names` (``?``)."""
        # the hot path: the template by identifier (named once), one packed record
        try:
            t = self._tap_ids[msg.arbitration_id][sender][dropped]
        except KeyError:
            t = self._tap_template(msg.arbitration_id, sender, dropped)
        values = self._values
        try:
            values += _PACK5(t, start_ns, end_ns, queued_ns, attempts)
        except struct.error:  # not integers within int64: this event through Python now
            return self._records.python(t, [start_ns, end_ns, queued_ns, attempts])
        if len(values) >= _BUFFER_BYTES:
            self._records.drain()

    def _tap_template(self, key: int | tuple, sender: str, dropped: bool) -> int:
        # key: an identifier, or frame_span's name in a 1-tuple
        from rtemu.report._format import OP_DUR, OP_INT, OP_US3

        name = key[0] if type(key) is tuple else self._bus_names.get(key, "?")
        t = self._frames.get((name, sender, dropped))
        if t is None:
            pre = f',"args":{{"sender":"{sender}","queued_ns":'
            post = f',"dropped":{"true" if dropped else "false"}}}}}'
            t = self._frames[(name, sender, dropped)] = self._records.templates.add([
                self._head("bus", name), (OP_US3, 0), ',"dur":', (OP_DUR, 0), pre, (OP_INT, 2),
                ',"attempts":', (OP_INT, 3), post])
        self._tap_ids.setdefault(key, {}).setdefault(sender, {})[dropped] = t
        return t

    def _job_sink(self, track: str, task: str) -> tuple:
        # a job's template here, over the row _job_rows packs (cost_ns, its last field, unused)
        from rtemu.report._format import OP_DUR, OP_INT, OP_US3

        head = self._head(track, task)
        t = self._records.templates.add([
            head, (OP_US3, 2), ',"dur":', (OP_DUR, 2), ',"args":{"cycle":', (OP_INT, 0),
            ',"release_ns":', (OP_INT, 1), ',"mul":', (OP_INT, 4), ',"add":', (OP_INT, 5),
            ',"div":', (OP_INT, 6), "}}"], fields=8)
        sink = (self._records, _PACK1(t))
        self._jobs.setdefault(track, {})[task] = (sink,)
        return sink

    def job_span(self, track: str, task: str, start_ns: int, end_ns: int, cycle: int,
                 release_ns: int, ops: tuple[int, ...]) -> None:
        """A job on its processor's track: what :meth:`span` writes with the args ``cycle``,
        ``release_ns`` and the ``mul``, ``add``, ``div`` counts (integers); see also
        :meth:`RunDirectory.job_done`."""
        try:
            sinks = self._jobs[track][task]
        except KeyError:
            sinks = (self._job_sink(track, task),)
        _job_rows(sinks, cycle, release_ns, start_ns, end_ns, ops, 0)

    def instant(self, track: str, name: str, t_ns: int, args: dict) -> None:
        """An instant event (a deadline miss) on ``track``."""
        self._records.literal(",\n" + json.dumps({
            "name": name, "ph": "i", "s": "t", "pid": 1, "tid": self.tid[track],
            "ts": round(t_ns / 1000, 3), "args": args,
        }, separators=(",", ":")))

    def flush(self) -> None:
        """Format the events held and push them to the file."""
        if not self._f.closed:
            self._records.drain()
            self._f.flush()

    def close(self) -> None:
        """Write the events held, close the JSON array and the file."""
        if not self._f.closed:
            try:
                self._records.drain()
                self._f.write(b"\n]\n")
            finally:
                self._f.close()


class RunDirectory:
    """Writers of one run directory.

    Parameters
    ----------
    out : Path
        The directory (created if missing; a previous run's files in it, and only those, are
        removed first: :func:`rtemu.report.records.prepare_run_dir`).
    tracks : list of str
        Trace tracks, one per processor, then the bus.
    outputs : rtemu.report.outputs.Outputs, optional
        Which of trace.json and jobs.csv to write (``none``: the file is not written; the
        engine leaves frames.log out itself). Default: all of them.
    """

    def __init__(self, out: Path, *, tracks: list[str], outputs=None) -> None:
        from rtemu.report.outputs import NullTrace, Outputs, ignore
        from rtemu.report.records import prepare_run_dir

        self.outputs = outputs = outputs if outputs is not None else Outputs()
        self.out = Path(out)
        prepare_run_dir(self.out, force=True)  # never two runs' files in one directory
        self._misses = open(self.out / MISSES, "w", encoding="utf-8")
        self._jobs = self._job_records = None
        if outputs.jobs != "none":
            self._jobs = open(self.out / JOBS, "wb")
            self._jobs.write((JOBS_HEADER + "\n").encode("utf-8"))
            self._job_records = _Records(self._jobs)
        # job sinks by node, task and joint: jobs.csv's alone (job), with the trace's (job_done)
        self._job_ids: dict[str, dict[str, dict[int | None, tuple]]] = {}
        self._done_ids: dict[str, dict[str, dict[int | None, tuple]]] = {}
        self.trace = (TraceWriter(self.out / TRACE, tracks) if outputs.trace != "none"
                      else NullTrace())
        # the misses choice: records held a few cycles, kept near misses (set up by
        # rtemu.report._gated.gate_outputs, which the engine calls)
        self.gate = None
        self._gated: list = []
        if outputs.trace == "none":  # job_done writes what is on, captured once
            self.job_done = self.job if self._jobs is not None else ignore  # type: ignore
        elif self._jobs is None:
            self.job_done = self._span_only  # type: ignore[method-assign]
        self._closed = False

    def cycle(self, k: int) -> None:
        """Sampling cycle ``k`` begins (called by the engine under a ``misses`` choice)."""
        gate = self.gate
        if gate is not None:
            gate.advance(k)
            for records in self._gated:
                records.mark(k)

    def _span_only(self, node: str, task: str, cycle: int, joint: int | None,
                   release_ns: int, start_ns: int, finish_ns: int, ops: tuple[int, ...],
                   cost_ns: int) -> None:
        self.trace.job_span(node, task, start_ns, finish_ns, cycle, release_ns, ops)

    def write_summary(self, summary: dict[str, Any]) -> None:
        """(Re)write summary.json atomically."""
        write_json_atomic(self.out / SUMMARY, summary)

    def miss(self, record: dict[str, Any]) -> None:
        """Append one deadline-miss record to misses.jsonl."""
        if self.gate is not None:
            self.gate.miss(record["cycle"])
        self._misses.write(json.dumps(record, separators=(", ", ": ")) + "\n")

    def _job_sink(self, node: str, task: str, joint: int | None) -> tuple:
        from rtemu.report._format import OP_INT

        mid = f",{node},{task},{'' if joint is None else joint},"
        parts: list = [(OP_INT, 0), mid]
        for field in range(1, 8):
            parts += [(OP_INT, field), "," if field < 7 else "\n"]
        sink = (self._job_records, _PACK1(self._job_records.templates.add(parts)))
        self._job_ids.setdefault(node, {}).setdefault(task, {})[joint] = (sink,)
        return sink

    def _done_sinks(self, node: str, task: str, joint: int | None) -> tuple:
        try:
            (csv,) = self._job_ids[node][task][joint]
        except KeyError:
            csv = self._job_sink(node, task, joint)
        try:
            (span,) = self.trace._jobs[node][task]
        except KeyError:
            span = self.trace._job_sink(node, task)
        sinks = self._done_ids.setdefault(node, {}).setdefault(task, {})[joint] = (csv, span)
        return sinks

    def job(self, node: str, task: str, cycle: int, joint: int | None, release_ns: int,
            start_ns: int, finish_ns: int, ops: tuple[int, ...], cost_ns: int) -> None:
        """Append one job to jobs.csv (integers but ``node``, ``task``)."""
        try:
            sinks = self._job_ids[node][task][joint]
        except KeyError:
            sinks = (self._job_sink(node, task, joint),)
        _job_rows(sinks, cycle, release_ns, start_ns, finish_ns, ops, cost_ns)

    def job_done(self, node: str, task: str, cycle: int, joint: int | None, release_ns: int,
                 start_ns: int, finish_ns: int, ops: tuple[int, ...], cost_ns: int) -> None:
        """A finished job in jobs.csv and on its processor's trace track: what :meth:`job`
        and then ``trace.job_span(node, task, start_ns, finish_ns, cycle, release_ns, ops)``
        write, captured once (the engine's call per job).

        Parameters
        ----------
        node : str
            The processor (its trace track).
        task : str
            The task name.
        cycle : int
            The control cycle the job belongs to.
        joint : int or None
            The joint the job serves (None: not one joint's).
        release_ns, start_ns, finish_ns : int
            Release, start and finish, emulated nanoseconds.
        ops : tuple of int
            Operation counts; ``ops[0:3]`` are the ``mul``, ``add`` and ``div`` columns.
        cost_ns : int
            The job's computed cost.
        """
        try:
            sinks = self._done_ids[node][task][joint]
        except KeyError:
            sinks = self._done_sinks(node, task, joint)
        _job_rows(sinks, cycle, release_ns, start_ns, finish_ns, ops, cost_ns)

    def flush(self) -> None:
        """Format what the writers hold and flush every stream (called at progress ticks and
        on interruption): everything recorded so far is then on disk."""
        if self._closed:
            return
        self._misses.flush()
        if self._jobs is not None:
            self._job_records.drain()
            self._jobs.flush()
        self.trace.flush()

    def close(self) -> None:
        """Write what the writers hold and close everything but the summary (written
        separately)."""
        if self._closed:
            return
        self._closed = True
        if self.gate is not None:
            self.gate.closing = True  # every record still held is decided now
        try:
            self._misses.close()
            if self._jobs is not None:
                try:
                    self._job_records.drain()
                finally:
                    self._jobs.close()
        finally:
            self.trace.close()
