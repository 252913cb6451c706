"""Run-directory writers: CPU per emulated cycle of the bulk writers against per-record formatting.

Run as ``python bench/bench_writers.py [--duration S] [--repeat N] [--engine N]``. The writer
calls of a real paper-1ms run (about 8 frames and 4 jobs per 1 ms cycle: frames.log lines,
jobs.csv rows, trace spans, the flush every 100 cycles) are recorded once, then replayed into
rtemu's writers and into the per-record reference (``tests/naive/writers.py``: for trace.json
and jobs.csv the formatting rtemu used before, for frames.log python-can's own candump writer),
alternately, in the same process, all calls and each kind alone (a job's jobs.csv row and trace
span are one ``job_done`` call, as the engine makes it; frames reach frames.log in the medium's
journal batches and the trace through its tap); the outputs are checked byte for byte.
A replay into writers that do nothing measures the replay loop itself, which is
subtracted. With ``--engine N``, N rounds of whole paper-1ms runs of
``--engine-duration`` seconds, interleaved: rtemu's writers, the per-record writers, writers
that do nothing (what the engine's call sites and the medium's deliveries cost) and no run
directory; each round's excess over the run without a run directory, median over rounds.
Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import os
import statistics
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

    @property
    def bus_names(self) -> dict:
        return _Calls.kwargs.get("bus_names", {})

    @bus_names.setter
    def bus_names(self, names: dict) -> None:  # the engine names the trace's frames by identifier
        _Calls.kwargs["bus_names"] = names

    def __getattr__(self, name):
        def record(*args):
            _Calls.calls.append((self.prefix + name, args))
        return record


class _LogCalls(_Calls):
    """Stands in for FrameLog during the recorded run."""

    prefix = "log."
    frames_written = 0
    flush_every = 256  # FrameLog's default: the medium hands its journal over this often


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
        self.bus_names: dict = {}

    def _nothing(self, *args) -> None:
        pass

    job_done = instant = miss = flush = close = records = frame_tap = write_summary = _nothing
    frames_written = 0
    flush_every = 256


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
    trace.bus_names = kwargs.get("bus_names", {})
    # the medium hands frames to the log in journal batches and to the trace's tap one by one
    bound = {"log.records": log.records, "log.flush": log.flush,
             "job_done": rundir.job_done, "miss": rundir.miss, "flush": rundir.flush,
             "frame_tap": trace.frame_tap, "instant": trace.instant}
    steps = [(bound[name], args) for name, args in calls]
    c0 = time.process_time()
    for fn, args in steps:
        fn(*args)
    rundir.close()
    log.close()
    return time.process_time() - c0


def _replays(calls: list, kwargs: dict, cycles: int, repeat: int, tmp: Path) -> dict:
    """Best CPU us per cycle of each writer kind over ``calls`` (the replay loop subtracted)."""
    best: dict[str, list[float]] = {"new": [], "naive": [], "null": []}
    for _ in range(repeat):
        for kind in best:  # alternated: a shared machine's speed drifts within minutes
            best[kind].append(replay(calls, kwargs, tmp / kind, kind))
    null = min(best["null"])
    return {k: 1e6 * (min(v) - null) / cycles for k, v in best.items() if k != "null"}


def _engine(duration: float, rounds: int) -> dict[str, tuple[float, float]]:
    """CPU us per cycle of whole paper-1ms runs with each kind of writers: the best, and the
    median over rounds of the excess over the run without a run directory."""
    from naive import writers as naive

    import rtemu.bus.log
    import rtemu.report.rundir
    from rtemu.engine.run import Emulation
    from rtemu.scenario import load_scenario, with_overrides

    s = with_overrides(load_scenario("paper-1ms"), duration_s=duration)
    kinds = {"rtemu": (rtemu.report.rundir.RunDirectory, rtemu.bus.log.FrameLog),
             "per-record": (naive.RunDirectory, naive.FrameLog), "null": (_Null, _Null),
             "none": None}
    best: dict[str, list[float]] = {k: [] for k in kinds}
    saved = kinds["rtemu"]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for k in range(rounds + 1):  # round 0 warms up
                for kind, classes in kinds.items():
                    if classes is not None:
                        rtemu.report.rundir.RunDirectory, rtemu.bus.log.FrameLog = classes
                    out = None if classes is None else os.path.join(tmp, f"{kind}{k}")
                    emu = Emulation(s if k else with_overrides(s, duration_s=0.02), out=out)
                    c0 = time.process_time()
                    summary = emu.run()
                    if k:
                        best[kind].append(1e6 * (time.process_time() - c0) / summary["cycles"])
    finally:
        rtemu.report.rundir.RunDirectory, rtemu.bus.log.FrameLog = saved
    # the machine's speed drifts between rounds: the run directory's cost is taken per round,
    # against the run without one next to it, and the median over rounds is kept
    extra = {k: statistics.median(a - b for a, b in zip(v, best["none"], strict=True))
             for k, v in best.items()}
    return {k: (min(v), extra[k]) for k, v in best.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="emulated seconds recorded")
    parser.add_argument("--repeat", type=int, default=5, help="replays per writer (best kept)")
    parser.add_argument("--engine", type=int, default=0,
                        help="rounds of whole runs with each kind of writers (0: none)")
    parser.add_argument("--engine-duration", type=float, default=0.3,
                        help="emulated seconds per whole run")
    args = parser.parse_args()
    calls, kwargs, cycles = record(args.duration)
    counts: dict[str, int] = {}
    for name, call_args in calls:  # a journal batch counts its frames
        counts[name] = counts.get(name, 0) + (len(call_args[0]) if name == "log.records" else 1)
    parts = {"frames.log lines": ("log.records", "log.flush"),
             "trace frame spans": ("frame_tap",),
             "jobs (jobs.csv rows and trace spans)": ("job_done",)}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        replay(calls, kwargs, tmp / "warm", "new")  # loads the compiled formatter
        us = _replays(calls, kwargs, cycles, args.repeat, tmp / "all")
        same = all((tmp / "all" / "new" / f).read_bytes()
                   == (tmp / "all" / "naive" / f).read_bytes() for f in FILES)
        each = {}
        for label, names in parts.items():
            sub = [c for c in calls if c[0] in (*names, "flush")]
            each[label] = _replays(sub, kwargs, cycles, args.repeat, tmp / names[0])
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"Run-directory writers, the calls of {cycles} paper-1ms cycles "
          f"({counts.get('log.records', 0) / cycles:.1f} frames.log lines, "
          f"{counts.get('frame_tap', 0) / cycles:.1f} frame spans, "
          f"{counts.get('job_done', 0) / cycles:.1f} jobs (a jobs.csv row and a span each) "
          f"per cycle) replayed, best of "
          f"{args.repeat}, load average {load:.1f} on {os.cpu_count()} cores "
          f"(`python bench/bench_writers.py --duration {args.duration:g} "
          f"--repeat {args.repeat}`); output byte-identical: {'yes' if same else 'NO'}\n")
    print("| writers | per-record formatting (before), us per cycle | bulk formatting (rtemu), "
          "us per cycle | ratio |")
    print("|---|---|---|---|")
    for label, u in [("all", us), *each.items()]:
        print(f"| {label} | {u['naive']:.1f} | {u['new']:.1f} | {u['naive'] / u['new']:.2f}x |")
    print("\nThe replay loop itself is subtracted; each kind alone includes its share of the "
          "flushes every 100 cycles.")
    if args.engine:
        e = _engine(args.engine_duration, args.engine)
        print(f"\nWhole paper-1ms runs of {args.engine_duration:g} s, {args.engine} interleaved "
              f"rounds (`--engine {args.engine} --engine-duration {args.engine_duration:g}`), "
              f"CPU us per cycle:\n")
        print("| run directory | best | median excess over no run directory in the same "
              "round |")
        print("|---|---|---|")
        for kind, label in [("rtemu", "rtemu's writers"), ("per-record", "per-record writers"),
                            ("null", "writers that do nothing"), ("none", "none")]:
            print(f"| {label} | {e[kind][0]:.0f} | {e[kind][1]:+.0f} |")
    if not same:
        raise SystemExit("outputs differ")


if __name__ == "__main__":
    main()
