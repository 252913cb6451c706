"""Slow references for the run-directory writers: the per-record formatting rtemu used before
its writers formatted in bulk (one f-string and one write per record). The candump text is
python-can's ``CanutilsLogWriter``'s, which the tests use as a reference too."""

from __future__ import annotations

import json
from pathlib import Path

from rtemu.report.rundir import JOBS, JOBS_HEADER, MISSES, TRACE, write_json_atomic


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
        write_json_atomic(self.out / "summary.json", summary)

    def miss(self, record: dict) -> None:
        self._misses.write(json.dumps(record, separators=(", ", ": ")) + "\n")

    def job(self, node, task, cycle, joint, release_ns, start_ns, finish_ns, ops, cost_ns):
        self._jobs.write(
            f"{cycle},{node},{task},{'' if joint is None else joint},{release_ns},{start_ns},"
            f"{finish_ns},{ops[0]},{ops[1]},{ops[2]},{cost_ns}\n"
        )

    def flush(self) -> None:
        self._misses.flush()
        self._jobs.flush()
        self.trace.flush()

    def close(self) -> None:
        self._misses.close()
        self._jobs.close()
        self.trace.close()


class FrameLog:
    """A medium listener writing each delivered frame as a candump line, formatted and written
    per frame (the constant head per identifier cached: rtemu's writer before bulk
    formatting; python-can's ``CanutilsLogWriter`` text, which the tests also compare with)."""

    def __init__(self, path: Path, *, channel: str = "rtemu0") -> None:
        import can

        self._writer = can.CanutilsLogWriter(str(path), channel=channel)
        self._file = self._writer.file
        self._heads: dict[tuple, tuple[str, str]] = {}
        self._last_ts: float | None = None
        self.frames_written = 0

    def __call__(self, delivery) -> None:
        self.tap(delivery.msg, None, 0, 0, 0, 1, delivery.dropped)

    def tap(self, msg, sender, queued_ns, start_ns, end_ns, attempts, dropped) -> None:
        if dropped:
            return
        ts = msg.timestamp
        last = self._last_ts
        if last is None:  # python-can: the first frame's stamp is the floor of later ones
            last = self._last_ts = ts or 0.0
        if ts is None or ts < last:
            ts = last
        key = (msg.channel, msg.arbitration_id, msg.is_extended_id, msg.is_error_frame,
               msg.is_rx, msg.is_remote_frame, msg.is_fd, msg.bitrate_switch,
               msg.error_state_indicator)
        head = self._heads.get(key)
        if head is None:
            head = self._heads[key] = self._head(msg)
        mid, eol = head
        if msg.is_remote_frame:
            self._file.write(f"({ts:f}) {mid}")
        else:
            self._file.write(f"({ts:f}) {mid}{msg.data.hex().upper()}{eol}")
        self.frames_written += 1

    def _head(self, msg) -> tuple[str, str]:
        from can.io.canutils import CAN_ERR_BUSERROR, CAN_ERR_FLAG, CANFD_BRS, CANFD_ESI

        channel = msg.channel if msg.channel is not None else self._writer.channel
        if isinstance(channel, int) or (isinstance(channel, str) and channel.isdigit()):
            channel = f"can{channel}"
        if msg.is_error_frame:
            mid = f"{channel} {CAN_ERR_FLAG | CAN_ERR_BUSERROR:08X}#"
            eol = "\n"
        else:
            width = 8 if msg.is_extended_id else 3
            mid = f"{channel} {msg.arbitration_id:0{width}X}#"
            eol = " R\n" if msg.is_rx else " T\n"
        if msg.is_remote_frame:
            mid += f"R{eol}"
        elif msg.is_fd:
            flags = ((CANFD_BRS if msg.bitrate_switch else 0)
                     | (CANFD_ESI if msg.error_state_indicator else 0))
            mid += f"#{flags:X}"
        return mid, eol

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._writer.stop()
