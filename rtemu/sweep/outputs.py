"""A sweep directory: sweep.json, results.jsonl (appended as points finish), results.csv,
points/<key>.toml (each point's resolved scenario, runnable with ``rtemu run``).

results.jsonl is flushed after every row, so it is valid up to its last full line after any
stop; results.csv and the final results.jsonl (in the sweep's point order) are replaced
atomically.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rtemu import __version__
from rtemu.engine.monitor import CAUSES
from rtemu.errors import DataFileError

MANIFEST = "sweep.json"
RESULTS_JSONL = "results.jsonl"
RESULTS_CSV = "results.csv"
MAP_PNG = "budget_map.png"

_FIRST = ["point"]
_AFTER_AXES = ["mode", "verdict", "misses", *(f"misses_{c}" for c in CAUSES), "chain_ratio",
               "worst_chain_us", "worst_bound_us", "deadline_us"]
_LAST = ["bound_below_observed", "cycles", "wall_s", "cpu_s", "run_dir", "error"]


def is_sweep_dir(path: Path) -> bool:
    """True when ``path`` holds a sweep's manifest."""
    return (Path(path) / MANIFEST).is_file()


def write_manifest(out: Path, manifest: dict[str, Any]) -> None:
    """Write sweep.json atomically."""
    _atomic_write(out / MANIFEST, json.dumps(manifest, indent=2) + "\n")


def read_manifest(out: Path) -> dict[str, Any]:
    """The manifest of a sweep directory."""
    path = Path(out) / MANIFEST
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DataFileError(f"{path}: expected a sweep manifest (JSON), found an unreadable "
                            f"file ({exc})") from None


def new_manifest(sweep, *, mode: str, map_axes: list[str]) -> dict[str, Any]:
    """What sweep.json says about a sweep before it runs."""
    return {
        "sweep": str(sweep.path), "name": sweep.name, "description": sweep.description,
        "base": str(sweep.base), "mode": mode, "duration_s": sweep.duration_s,
        "axes": sweep.axes, "labels": sweep.labels, "map": map_axes,
        "deadline_us": sweep.deadline_ns / 1000, "points": len(sweep.points),
        "unique_points": len({p.key for p in sweep.points}), "rtemu_version": __version__,
        "started_utc": datetime.now(UTC).isoformat(timespec="seconds"), "finished": False,
    }


def read_rows(out: Path) -> list[dict[str, Any]]:
    """The rows of results.jsonl (a torn last line, from a killed sweep, is skipped)."""
    path = Path(out) / RESULTS_JSONL
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            rows.append(json.loads(line))
        except ValueError:
            continue  # only a stop mid-write leaves a partial line, and only the last one
    return rows


def has_result(row: dict[str, Any]) -> bool:
    """A row that resume keeps: a point with a verdict (an error or no verdict runs again)."""
    return row.get("verdict") in ("meets", "misses")


class RowLog:
    """results.jsonl opened for appending, one flushed line per row."""

    def __init__(self, out: Path, keep: Iterable[dict[str, Any]] = ()) -> None:
        self.path = Path(out) / RESULTS_JSONL
        _atomic_write(self.path, "".join(_line(r) for r in keep))
        self._f = self.path.open("a", encoding="utf-8")

    def add(self, row: dict[str, Any]) -> None:
        """Append one row and flush it."""
        self._f.write(_line(row))
        self._f.flush()

    def close(self) -> None:
        """Close the file."""
        self._f.close()


def write_tables(out: Path, rows: list[dict[str, Any]], axes: list[str]) -> None:
    """Write results.jsonl and results.csv with ``rows`` in this order (both atomically)."""
    _atomic_write(Path(out) / RESULTS_JSONL, "".join(_line(r) for r in rows))
    cols = columns(rows, axes)
    tmp = Path(out) / f".{RESULTS_CSV}.tmp"
    with tmp.open("w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: _cell(r.get(c)) for c in cols})
    os.replace(tmp, Path(out) / RESULTS_CSV)


def columns(rows: list[dict[str, Any]], axes: list[str]) -> list[str]:
    """Column order: point, the axes, verdict and misses, then per joint and node, then the
    bookkeeping; only columns some row has (besides the fixed first ones)."""
    have: set[str] = set().union(*(r.keys() for r in rows)) if rows else set()
    fixed = set(_FIRST) | set(axes) | set(_AFTER_AXES) | set(_LAST)
    groups = [sorted(c for c in have - fixed if c.startswith(p))
              for p in ("chain_us_j", "bound_us_j", "util_max_", "rms_mrad_j", "loss_j")]
    grouped = {c for g in groups for c in g}
    other = sorted(have - fixed - grouped)
    cols = [*_FIRST, *axes, *_AFTER_AXES]
    for g in groups:
        cols += g
    return cols + other + [c for c in _LAST if c in have or c in ("wall_s", "error")]


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return v


def _line(row: dict[str, Any]) -> str:
    return json.dumps(_finite(row), allow_nan=False) + "\n"


def _finite(row: dict[str, Any]) -> dict[str, Any]:
    # JSON has no inf/nan (pandas and other readers choke on them): they are written as null
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in row.items()}


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
