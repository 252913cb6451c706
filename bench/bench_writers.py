"""Run-directory writers: CPU per emulated cycle of the bulk writers against per-record formatting.

Run as ``python bench/bench_writers.py [--duration S] [--repeat N]``. The writer calls of a real
paper-1ms run (about 8 frames and 4 jobs per 1 ms cycle: frames.log lines, jobs.csv rows, trace
spans, the flush every 100 cycles) are recorded once, then replayed into rtemu's writers and
into the per-record reference (``tests/naive/writers.py``, the formatting rtemu used before),
alternately, in the same process; the outputs are checked byte for byte. A replay into writers
that do nothing measures the replay loop itself, which is subtracted. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import ClassVar

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

FILES = ("frames.log", "jobs.csv", "trace.json", "misses.jsonl")


class _Calls:
    """Stands in for RunDirectory (and its TraceWriter) during the recorded run."""

    calls: ClassVar[list] = []
    kwargs: ClassVar[dict] = {}
    prefix = ""

    def __init__(self, *args, **kwargs) -> None:
        self.trace = self
        _Calls.kwargs = {**_Calls.kwargs, **kwargs}

    def __getattr__(self, name):
        def record(*args):
            _Calls.calls.append((self.prefix + name, args))
        return record

    def __call__(self, delivery) -> None:
        _Calls.calls.append(("log", (delivery,)))


class _LogCalls(_Calls):
    """Stands in for FrameLog during the recorded run."""

    prefix = "log."
    frames_written = 0


def record(duration: float) -> tuple[list, dict, int]:
    """The writer calls of a paper-1ms run of ``duration`` seconds, the writers' keyword
    arguments (tracks, channel) and the cycles."""
    import rtemu.bus.log
    import rtemu.report.rundir
    from rtemu.engine.run import Emulation
    from rtemu.scenario import load_scenario, with_overrides

    saved = rtemu.report.rundir.RunDirectory, rtemu.bus.log.FrameLog
    rtemu.report.rundir.RunDirectory, rtemu.bus.log.FrameLog = _Calls, _LogCalls
    _Calls.calls, _Calls.kwargs = [], {}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            s = with_overrides(load_scenario("paper-1ms"), duration_s=duration)
            summary = Emulation(s, out=tmp).run()
    finally:
        rtemu.report.rundir.RunDirectory, rtemu.bus.log.FrameLog = saved
    calls = [c for c in _Calls.calls if c[0] not in ("write_summary", "close", "log.close")]
    return calls, _Calls.kwargs, summary["cycles"]


class _Null:
    """Writers that do nothing: the replay loop alone."""

    def __init__(self, *args, **kwargs) -> None:
        self.trace = self

    def _nothing(self, *args) -> None:
        pass

    __call__ = job = frame_span = job_span = instant = miss = flush = close = _nothing


def replay(calls: list, kwargs: dict, out: Path, kind: str) -> float:
    """Replay into ``kind`` writers ('new', 'naive' or 'null'); return the CPU seconds."""
    from naive import writers as naive

    from rtemu.bus.log import FrameLog
    from rtemu.report.rundir import RunDirectory

    out.mkdir(parents=True, exist_ok=True)
    tracks, channel = kwargs["tracks"], kwargs["channel"]
    if kind == "new":
        rundir = RunDirectory(out, tracks=tracks)
        log = FrameLog(out / "frames.log", channel=channel)
    elif kind == "naive":
        rundir = naive.RunDirectory(out, tracks=tracks)
        log = naive.FrameLog(out / "frames.log", channel=channel)
    else:
        rundir = log = _Null()
    trace = rundir.trace
    bound = {"log": log, "log.flush": log.flush, "job": rundir.job, "miss": rundir.miss,
             "flush": rundir.flush,
             "frame_span": trace.frame_span, "job_span": trace.job_span,
             "instant": trace.instant}
    steps = [(bound[name], args) for name, args in calls]
    c0 = time.process_time()
    for fn, args in steps:
        fn(*args)
    rundir.close()
    log.close()
    return time.process_time() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="emulated seconds recorded")
    parser.add_argument("--repeat", type=int, default=5, help="replays per writer (best kept)")
    args = parser.parse_args()
    calls, kwargs, cycles = record(args.duration)
    counts: dict[str, int] = {}
    for name, _ in calls:
        counts[name] = counts.get(name, 0) + 1
    best = {"new": [], "naive": [], "null": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        replay(calls, kwargs, tmp / "warm", "new")  # loads the compiled formatter
        for _ in range(args.repeat):
            for kind in best:  # alternated: a shared machine's speed drifts within minutes
                best[kind].append(replay(calls, kwargs, tmp / kind, kind))
        same = all((tmp / "new" / f).read_bytes() == (tmp / "naive" / f).read_bytes()
                   for f in FILES)
    null = min(best["null"])
    us = {k: 1e6 * (min(v) - null) / cycles for k, v in best.items() if k != "null"}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"Run-directory writers, the calls of {cycles} paper-1ms cycles "
          f"({counts.get('log', 0) / cycles:.1f} frames.log lines, "
          f"{counts.get('frame_span', 0) / cycles:.1f} frame spans, "
          f"{counts.get('job', 0) / cycles:.1f} jobs.csv rows, "
          f"{counts.get('job_span', 0) / cycles:.1f} job spans per cycle) replayed, best of "
          f"{args.repeat}, load average {load:.1f} on {os.cpu_count()} cores "
          f"(`python bench/bench_writers.py --duration {args.duration:g} "
          f"--repeat {args.repeat}`); output byte-identical: {'yes' if same else 'NO'}\n")
    print("| writers | CPU us per cycle | ratio to per-record |")
    print("|---|---|---|")
    print(f"| per-record formatting (before) | {us['naive']:.1f} | 1.00x |")
    print(f"| bulk formatting (rtemu) | {us['new']:.1f} | {us['naive'] / us['new']:.2f}x |")
    print(f"\nThe replay loop itself ({1e6 * null / cycles:.1f} us per cycle) is subtracted.")
    if not same:
        raise SystemExit("outputs differ")


if __name__ == "__main__":
    main()
