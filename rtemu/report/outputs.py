"""Which per-record outputs a run writes (trace.json, frames.log, jobs.csv: all, a window of
cycles around each miss, or none) and how many bytes they will take, checked before a run.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from rtemu._scenario_types import OUTPUT_CHOICES
from rtemu.errors import InputError

#: The choices of each output: every record, the records of the cycles around each deadline
#: miss (:data:`MISS_WINDOW_CYCLES` on each side), or nothing (the file is not written).
CHOICES = OUTPUT_CHOICES
#: Cycles kept on each side of a miss's cycle under ``misses``.
MISS_WINDOW_CYCLES = 10
#: Bytes each output takes per sampling cycle under ``all``: ``(fixed, per active joint)``,
#: fitted to paper-1ms (3 joints) and paper-6joint (6 joints) over 1 s (1.80 and 3.26 MB of
#: trace, 0.29 and 0.53 MB of frames.log, 0.24 and 0.42 MB of jobs.csv), jobs.csv's raised
#: for the longer numbers of long runs (paper-1ms over 600 s: 1881, 301 and 285 bytes per
#: cycle); misses add theirs.
BYTES_PER_CYCLE = {"trace": (338, 487), "frames": (40, 82), "jobs": (60, 66)}
#: Headroom on the estimate (record lengths grow with the numbers in them).
MARGIN = 1.25


@dataclass(frozen=True, slots=True)
class Outputs:
    """The output choice of a run: ``all``, ``misses`` or ``none`` for each per-record file."""

    trace: str = "all"
    frames: str = "all"
    jobs: str = "all"

    def __post_init__(self) -> None:
        for name in ("trace", "frames", "jobs"):
            value = getattr(self, name)
            if value not in CHOICES:
                raise InputError(f"--{name}: expected one of {', '.join(CHOICES)}, "
                                 f"found {value!r}")

    def as_dict(self) -> dict[str, str]:
        """``{"trace": ..., "frames": ..., "jobs": ...}`` (summary.json's ``outputs``)."""
        return {"trace": self.trace, "frames": self.frames, "jobs": self.jobs}


def estimate_bytes(outputs: Outputs, n_cycles: int, n_joints: int) -> dict[str, int]:
    """Bytes each output will take (with :data:`MARGIN`): the full size under ``all``, 0 under
    ``none`` and ``misses`` (whose size depends on the misses, as misses.jsonl's does)."""
    out = {}
    for name, (fixed, per_joint) in BYTES_PER_CYCLE.items():
        choice = getattr(outputs, name)
        full = (fixed + per_joint * n_joints) * n_cycles * MARGIN
        out[name] = int(full) if choice == "all" else 0
    return out


def check_disk(out: Path, outputs: Outputs, n_cycles: int, n_joints: int,
               emulated_s: float) -> None:
    """Refuse a run whose outputs would not fit the free space where ``out`` goes.

    Raises
    ------
    InputError
        Naming the directory, the estimate per output and the free space.
    """
    need = estimate_bytes(outputs, n_cycles, n_joints)
    total = sum(need.values())
    if total == 0:
        return
    where = Path(out).resolve()
    probe = where
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if total > free:
        parts = ", ".join(f"{k} {_mb(v)}" for k, v in need.items() if v)
        raise InputError(
            f"--out {out}: expected the outputs of {emulated_s:g} emulated s to fit the free "
            f"space, found {_mb(free)} free for about {_mb(total)} ({parts}); choose "
            f"--trace, --frames, --jobs misses or none, a shorter --duration, or another --out")


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n < 1e9 else f"{n / 1e9:.1f} GB"


def ignore(*args: object) -> None:
    """A writer's call when its output is off."""


class NullTrace:
    """The trace writer of a run with ``--trace none``: takes every event, writes nothing."""

    def __init__(self) -> None:
        self.bus_names: dict[int, str] = {}

    span = frame_span = frame_tap = job_span = instant = staticmethod(ignore)

    def flush(self) -> None:
        """Nothing to write."""

    def close(self) -> None:
        """Nothing to close."""
