"""One sweep point as a pure function: resolved scenario -> result row (no shared state).

:func:`run_point` is what a process pool and a Dask cluster both map over the points; it never
raises (an exception becomes ``verdict = "error"`` with its message). :func:`warm` loads the
compiled kernels in a worker once, before any point is timed.
"""

from __future__ import annotations

import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rtemu.engine.monitor import CAUSES

MODES = ("emulate", "static")
#: one emulation at a time per process: a Dask worker with several threads stays correct
#: (the emulated media are registered process-wide) without being slower than one thread
_ONE_AT_A_TIME = threading.Lock()


@dataclass(frozen=True, slots=True)
class PointTask:
    """What a worker needs for one point: its key, resolved scenario TOML and mode.

    ``anchor`` is the base scenario's file (relative names and error messages); ``run_dir``
    keeps the emulation's run directory there (None: nothing written).
    """

    key: str
    raw: dict[str, Any]
    anchor: str
    mode: str = "emulate"
    run_dir: str | None = None


def run_point(task: PointTask) -> dict[str, Any]:
    """The result columns of one point (no axis columns: the caller adds those).

    Parameters
    ----------
    task : PointTask

    Returns
    -------
    dict
        ``verdict`` (``meets``, ``misses``, ``error``, or None for a run that did not finish:
        no verdict), ``misses`` and ``misses_<cause>``, per joint ``chain_us_j<N>`` (worst
        observed sampling-to-voltage chain) and ``bound_us_j<N>`` (the static bound),
        ``worst_chain_us``, ``worst_bound_us``, ``deadline_us``, ``chain_ratio`` (worst chain,
        or bound in static mode, over the deadline), ``util_max_<node>``, ``rms_mrad_j<N>``,
        ``loss_j<N>``, ``wall_s``, ``cpu_s`` and ``error``.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        from rtemu.scenario import scenario_from_dict

        s = scenario_from_dict(task.raw, path=task.anchor, label=f"point {task.key}")
        if task.mode == "static":
            row = _static_row(s)
        else:
            with _ONE_AT_A_TIME:
                row = _emulated_row(s, task.run_dir)
    except Exception as exc:  # a point that raises is a row, never the end of the sweep
        last = traceback.extract_tb(exc.__traceback__)[-1:] or None
        where = f" (at {Path(last[0].filename).name}:{last[0].lineno})" if last else ""
        text = " ".join(f"{type(exc).__name__}: {exc}".split())  # one line in the CSV too
        row = {"verdict": "error", "error": f"{text}{where}"}
    row["mode"] = task.mode
    row["wall_s"] = round(time.perf_counter() - t0, 4)
    # CPU seconds of this process: below wall_s when the machine is shared
    row["cpu_s"] = round(time.process_time() - c0, 4)
    return row


def warm(tasks: list[PointTask]) -> float:
    """Load every compiled kernel the tasks use (one short run per control law); seconds taken.

    Numba loads a cached kernel on its first call in a process; doing that here, once per
    worker, keeps it out of the points' ``wall_s``.
    """
    t0 = time.perf_counter()
    seen = set()
    for task in tasks:
        law = (task.mode, task.raw.get("control", {}).get("law", "pd"))
        if law in seen:
            continue
        seen.add(law)
        period_s = task.raw.get("period_us", 1000) / 1e6
        short = {**task.raw, "duration_s": 3 * period_s}
        run_point(PointTask(task.key, short, task.anchor, task.mode, None))
    return time.perf_counter() - t0


def _us(ns: int | None) -> float | None:
    return None if ns is None else ns / 1000


def _bounds(s) -> tuple[Any, dict[str, Any]]:
    """The static budget of ``s`` and its per-joint bound columns."""
    from rtemu.engine.budget import static_budget

    b = static_budget(s)
    row: dict[str, Any] = {}
    bounds = []
    for c in b.chains:
        row[f"bound_us_j{c.joint}"] = _us(c.chain_bound_ns)
        bounds.append(c.chain_bound_ns)
    row["worst_bound_us"] = None if None in bounds or not bounds else max(bounds) / 1000
    return b, row


def _static_row(s) -> dict[str, Any]:
    b, info = _bounds(s)
    row: dict[str, Any] = {"verdict": b.verdict, "misses": None,
                           "deadline_us": s.deadline_ns / 1000}
    row.update(info)
    row["chain_ratio"] = (None if row["worst_bound_us"] is None
                          else row["worst_bound_us"] * 1000 / s.deadline_ns)
    for name, d in b.nodes.items():
        row[f"util_max_{name}"] = d["utilization"]
    row["error"] = ""
    return row


def _emulated_row(s, run_dir: str | None) -> dict[str, Any]:
    from rtemu.engine.run import Emulation

    summary = Emulation(s, out=Path(run_dir) if run_dir else None).run()
    finished = bool(summary.get("complete"))
    verdict = summary.get("verdict") if finished else None
    row: dict[str, Any] = {
        # a run that did not finish has no verdict, never a pass
        "verdict": verdict if verdict in ("meets", "misses") else None,
        "misses": summary.get("misses"),
    }
    causes = summary.get("misses_by_cause") or {}
    for cause in CAUSES:
        row[f"misses_{cause}"] = causes.get(cause, 0)
    row["worst_chain_us"] = _us(summary.get("worst_chain_ns"))
    row["deadline_us"] = s.deadline_ns / 1000
    row["chain_ratio"] = (None if summary.get("worst_chain_ns") is None
                          else summary["worst_chain_ns"] / s.deadline_ns)
    joints = summary.get("joints", {})
    for j, d in joints.items():
        row[f"chain_us_j{j}"] = _us(d.get("worst_chain_ns"))
    error = ""
    try:
        row.update(_bounds(s)[1])
        over = [j for j, d in joints.items() if d.get("worst_chain_ns") is not None
                and row.get(f"bound_us_j{j}") is not None
                and d["worst_chain_ns"] > row[f"bound_us_j{j}"] * 1000]
        # a static bound below what the run observed is a bug of the analysis: say so
        row["bound_below_observed"] = ",".join(f"j{j}" for j in over)
    except Exception as exc:  # the run's own columns stand; the bound is missing and why
        error = f"static budget: {type(exc).__name__}: {exc}"
    for name, d in summary.get("nodes", {}).items():
        row[f"util_max_{name}"] = d.get("utilization_max")
    for j, d in joints.items():
        rms = d.get("rms_tracking_error_rad")
        row[f"rms_mrad_j{j}"] = None if rms is None else rms * 1000
        row[f"loss_j{j}"] = d.get("final_loss")
    row["cycles"] = summary.get("cycles")
    row["run_dir"] = run_dir or ""
    row["error"] = error
    return row
