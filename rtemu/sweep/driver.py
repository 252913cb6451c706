"""Running a sweep: which points are missing, where they run, rows as they finish, progress.

:func:`run_sweep` owns the sweep directory: it writes each point's scenario, keeps the rows
of an earlier run on ``resume`` (by key: a changed sweep file reruns only what changed),
appends a flushed row per finished point, and on any stop (Ctrl-C included) leaves
results.jsonl, results.csv and the map valid for the points done so far.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from rtemu.errors import InputError
from rtemu.sweep import outputs
from rtemu.sweep._toml import dumps
from rtemu.sweep.point import MODES, PointTask, run_point
from rtemu.sweep.runners import DaskTarget, default_jobs, run_dask, run_pool
from rtemu.sweep.spec import Sweep


@dataclass(frozen=True, slots=True)
class SweepResult:
    """What a sweep left: its rows in point order, how many ran now, whether it finished."""

    out: Path
    rows: list[dict[str, Any]]
    ran: int
    reused: int
    complete: bool
    wall_s: float

    @property
    def errors(self) -> int:
        """Rows without a verdict (an error, or a run that did not finish)."""
        return sum(1 for r in self.rows if not outputs.has_result(r))


def run_sweep(sweep: Sweep, out: str | Path, *, mode: str = "emulate", jobs: int | None = None,
              dask: str | None = None, resume: bool = False, keep_runs: bool = False,
              map_axes: list[str] | None = None, draw: bool = True,
              point_fn: Callable[[PointTask], dict[str, Any]] = run_point,
              stderr: TextIO | None = sys.stderr) -> SweepResult:
    """Run the missing points of ``sweep`` into ``out``.

    Parameters
    ----------
    sweep : Sweep
        From :func:`rtemu.sweep.load_sweep` (every point already validated).
    out : path
        The sweep directory.
    mode : {"emulate", "static"}
        Emulate each point, or only its static budget.
    jobs : int, optional
        Local worker processes (default: the cores); with ``dask="local"``, its workers.
    dask : str, optional
        A scheduler address, or ``"local"`` for a LocalCluster; None: a local process pool.
    resume : bool
        Keep the rows ``out`` already has for points of this sweep; run only the others.
    keep_runs : bool
        Keep each emulation's run directory in ``out/runs/<key>``.
    map_axes : list of str, optional
        The map's axes (default: the sweep file's).
    draw : bool
        Draw budget_map.png at the end.
    point_fn : callable
        The function mapped over the points (tests substitute one that fails).
    stderr : file, optional
        Progress and notes (None: silent).

    Returns
    -------
    SweepResult

    Raises
    ------
    InputError
        ``out`` holds another sweep and ``resume`` is off, or a different mode.
    KeyboardInterrupt
        After the files were left valid for the points done.
    """
    if mode not in MODES:
        raise InputError(f"mode: expected one of {', '.join(MODES)}, found {mode!r}")
    out = Path(out)
    map_axes = map_axes or sweep.map_axes
    log = (lambda s: print(f"rtemu sweep: {s}", file=stderr, flush=True)) if stderr else (
        lambda s: None)
    target = DaskTarget(dask, jobs) if dask is not None else None  # before touching out
    try:
        return _run(sweep, out, mode, jobs, target, resume, keep_runs, map_axes, draw,
                    point_fn, log, stderr)
    finally:
        if target is not None:
            target.close()


def _run(sweep: Sweep, out: Path, mode: str, jobs: int | None, target: DaskTarget | None,
         resume: bool, keep_runs: bool, map_axes: list[str], draw: bool, point_fn, log,
         stderr: TextIO | None) -> SweepResult:
    kept = _prepare(out, sweep, mode, resume, map_axes)
    for note in sweep.notes:
        log(note)
    by_key: dict[str, list] = {}
    for p in sweep.points:
        by_key.setdefault(p.key, []).append(p)
    results = {k: r for k, r in kept.items() if k in by_key}
    todo = [k for k in by_key if k not in results]
    tasks = [PointTask(k, by_key[k][0].raw, str(sweep.base), mode,
                       str(out / "runs" / k) if keep_runs and mode == "emulate" else None)
             for k in todo]
    if resume:
        log(f"resume: {len(results)} of {len(by_key)} scenarios done, {len(tasks)} to run")
    rowlog = outputs.RowLog(out, [_row(p, results[p.key], sweep.axes) for p in sweep.points
                                  if p.key in results])
    progress = _Progress(len(by_key), len(results), stderr)
    warm_tasks = _warm_set(tasks)
    t0 = time.perf_counter()
    complete = False
    stream = None
    try:
        if tasks:
            if target is not None:
                log(target.describe())
                stream = run_dask(tasks, target=target, warm_tasks=warm_tasks,
                                  point_fn=point_fn)
            else:
                stream = run_pool(tasks, jobs=jobs or default_jobs(), warm_tasks=warm_tasks,
                                  point_fn=point_fn)
            for task, result in stream:
                results[task.key] = result
                for p in by_key[task.key]:
                    rowlog.add(_row(p, result, sweep.axes))
                progress.step(outputs.has_result(result))
        complete = True
    finally:
        if stream is not None:
            stream.close()  # stops the workers now (a Ctrl-C must not wait for them)
        rowlog.close()
        progress.finish()
        rows = [_row(p, results[p.key], sweep.axes) for p in sweep.points if p.key in results]
        outputs.write_tables(out, rows, sweep.axes)
        manifest = outputs.read_manifest(out)
        manifest.update(finished=complete and len(rows) == len(sweep.points),
                        points_done=len(rows))
        outputs.write_manifest(out, manifest)
        if draw and rows:
            _draw(out, rows, manifest, map_axes, log)
        if not complete:
            log(f"stopped: {len(rows)} of {len(sweep.points)} points in {out} are valid; "
                f"`rtemu sweep {sweep.path} --out {out} --resume` runs the rest")
    return SweepResult(out, rows, len(tasks), len(by_key) - len(tasks), complete,
                       time.perf_counter() - t0)


def _prepare(out: Path, sweep: Sweep, mode: str, resume: bool, map_axes: list[str]
             ) -> dict[str, dict]:
    """Check and set up ``out``; return the results kept from an earlier run, by key."""
    kept: dict[str, dict] = {}
    if outputs.is_sweep_dir(out) or (out / outputs.RESULTS_JSONL).exists():
        if not resume:
            raise InputError(f"--out {out}: expected a new directory, found an earlier "
                             f"sweep's results (pass --resume to complete it)")
        old = outputs.read_manifest(out)
        if old.get("mode") != mode:
            raise InputError(f"--out {out}: expected a {mode} sweep to resume, found a "
                             f"{old.get('mode')} one (--static or not must match)")
        old_axes = set(old.get("axes", []))
        for row in outputs.read_rows(out):
            if outputs.has_result(row) and isinstance(row.get("point"), str):
                kept[row["point"]] = {k: v for k, v in row.items()
                                      if k != "point" and k not in old_axes}
    out.mkdir(parents=True, exist_ok=True)
    (out / "points").mkdir(exist_ok=True)
    for p in sweep.points:
        f = out / "points" / f"{p.key}.toml"
        if not f.exists():
            f.write_text(f"# {sweep.path}: point {p.key}\n" + dumps(p.raw), encoding="utf-8")
    outputs.write_manifest(out, outputs.new_manifest(sweep, mode=mode, map_axes=map_axes))
    return kept


def _row(point, result: dict[str, Any], axes: list[str]) -> dict[str, Any]:
    return {"point": point.key, **{a: point.values.get(a) for a in axes}, **result}


def _warm_set(tasks: list[PointTask]) -> list[PointTask]:
    """One task per kind of compiled work (the control law), for the workers to warm with."""
    seen: dict[tuple, PointTask] = {}
    for t in tasks:
        seen.setdefault((t.mode, t.raw.get("control", {}).get("law", "pd")), t)
    return list(seen.values())


def _draw(out: Path, rows: list[dict], manifest: dict, map_axes: list[str], log) -> None:
    from rtemu.sweep.budget_map import draw_budget_map

    try:
        draw_budget_map(rows, manifest, map_axes, out / outputs.MAP_PNG)
    except (ValueError, OSError) as exc:
        log(f"budget map not drawn: {exc}")


class _Progress:
    """Points done, failures and an ETA on stderr (one rewritten line on a terminal, else a
    line every ten seconds)."""

    def __init__(self, total: int, done: int, stream: TextIO | None) -> None:
        self.total, self.done, self.failed = total, done, 0
        self.start_done = done
        self.stream = stream
        self.tty = bool(stream) and stream.isatty()
        self.t0 = self.last = time.perf_counter()

    def step(self, ok: bool) -> None:
        self.done += 1
        self.failed += not ok
        now = time.perf_counter()
        if self.stream is None or (not self.tty and now - self.last < 10
                                   and self.done < self.total):
            return
        self.last = now
        ran = self.done - self.start_done
        rate = ran / (now - self.t0) if now > self.t0 else 0.0
        eta = (self.total - self.done) / rate if rate else 0.0
        text = (f"sweep: {self.done}/{self.total} scenarios, {self.failed} failed, "
                f"{60 * rate:.1f}/min, ETA {_duration(eta)}")
        if self.tty:
            self.stream.write("\r" + text.ljust(78))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def finish(self) -> None:
        if self.tty and self.done > self.start_done:
            self.stream.write("\n")
            self.stream.flush()


def _duration(s: float) -> str:
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"
