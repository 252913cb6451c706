"""Slow references for the run-directory writers: trace.json and jobs.csv as rtemu formatted
them before its writers formatted in bulk (one f-string and one write per record); frames.log
through python-can's own ``CanutilsLogWriter``, one frame at a time."""

from __future__ import annotations

import json
from pathlib import Path

from rtemu.report.rundir import JOBS, JOBS_HEADER, MISSES, SUMMARY, TRACE, write_json_atomic


class TraceWriter:
    """Chrome trace JSON array, one event formatted and written per call."""

    def __init__(self, path: Path, tracks: list[str]) -> None:
        self._f = open(path, "w", encoding="utf-8")
        self._f.write("[\n")
        self._first = True
        self.tid = {name: i + 1 for i, name in enumerate(tracks)}
        self.bus_names: dict[int, str] = {}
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

    def span(self, track, name, start_ns, end_ns, args_json) -> None:
        self._f.write(f',\n{{"name":{json.dumps(name)},"ph":"X","pid":1,"tid":{self.tid[track]},'
                      f'"ts":{start_ns / 1000:.3f},"dur":{(end_ns - start_ns) / 1000:.3f},'
                      f'"args":{args_json}}}')

    def frame_span(self, name, sender, start_ns, end_ns, queued_ns, attempts, dropped) -> None:
        self.span("bus", name, start_ns, end_ns,
                  f'{{"sender":"{sender}","queued_ns":{queued_ns},"attempts":{attempts},'
                  f'"dropped":{"true" if dropped else "false"}}}')

    def frame_tap(self, msg, sender, queued_ns, start_ns, end_ns, attempts, dropped) -> None:
        self.frame_span(self.bus_names.get(msg.arbitration_id, "?"), sender, start_ns, end_ns,
                        queued_ns, attempts, dropped)

    def job_span(self, track, task, start_ns, end_ns, cycle, release_ns, ops) -> None:
        self.span(track, task, start_ns, end_ns,
                  f'{{"cycle":{cycle},"release_ns":{release_ns},'
                  f'"mul":{ops[0]},"add":{ops[1]},"div":{ops[2]}}}')

    def instant(self, track, name, t_ns, args) -> None:
        self._emit(json.dumps({
            "name": name, "ph": "i", "s": "t", "pid": 1, "tid": self.tid[track],
            "ts": round(t_ns / 1000, 3), "args": args,
        }, separators=(",", ":")))

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.write("\n]\n")
            self._f.close()


class RunDirectory:
    """misses.jsonl, jobs.csv and trace.json, one record formatted and written per call."""

    def __init__(self, out: Path, *, tracks: list[str]) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self._misses = open(self.out / MISSES, "w", encoding="utf-8")
        self._jobs = open(self.out / JOBS, "w", encoding="utf-8", newline="")
        self._jobs.write(JOBS_HEADER + "\n")
        self.trace = TraceWriter(self.out / TRACE, tracks)

    def write_summary(self, summary: dict) -> None:
        write_json_atomic(self.out / SUMMARY, summary)

    def miss(self, record: dict) -> None:
        self._misses.write(json.dumps(record, separators=(", ", ": ")) + "\n")

    def job(self, node, task, cycle, joint, release_ns, start_ns, finish_ns, ops, cost_ns):
        self._jobs.write(
            f"{cycle},{node},{task},{'' if joint is None else joint},{release_ns},{start_ns},"
            f"{finish_ns},{ops[0]},{ops[1]},{ops[2]},{cost_ns}\n"
        )

    def job_done(self, node, task, cycle, joint, release_ns, start_ns, finish_ns, ops, cost_ns):
        self.job(node, task, cycle, joint, release_ns, start_ns, finish_ns, ops, cost_ns)
        self.trace.job_span(node, task, start_ns, finish_ns, cycle, release_ns, ops)

    def flush(self) -> None:
        self._misses.flush()
        self._jobs.flush()
        self.trace.flush()

    def close(self) -> None:
        self._misses.close()
        self._jobs.close()
        self.trace.close()


class FrameLog:
    """A medium listener (and tap) handing each delivered frame to python-can's
    ``CanutilsLogWriter``, which formats and writes it at once: the text rtemu's bulk candump
    writer must reproduce, built independently of it."""

    flush_every = 256

    def __init__(self, path: Path, *, channel: str = "rtemu0", **_: object) -> None:
        import can

        self._writer = can.CanutilsLogWriter(str(path), channel=channel)
        self._channel = channel
        self.frames_written = 0

    def records(self, records: list) -> None:
        """A medium journal batch: each record's frame as a Message, one by one."""
        import can

        from rtemu.bus.medium import JOURNAL_FIELDS

        for fields, data, _, _, _, end, _, dropped in records:
            msg = can.Message(timestamp=end / 1e9, channel=self._channel, is_rx=True, data=data,
                              **dict(zip(JOURNAL_FIELDS, fields, strict=True)))
            self.tap(msg, None, 0, 0, 0, 1, dropped)

    def __call__(self, delivery) -> None:
        self.tap(delivery.msg, None, 0, 0, 0, 1, delivery.dropped)

    def tap(self, msg, sender, queued_ns, start_ns, end_ns, attempts, dropped) -> None:
        if not dropped:
            self._writer.on_message_received(msg)
            self.frames_written += 1

    def flush(self) -> None:
        self._writer.file.flush()

    def close(self) -> None:
        self._writer.stop()
