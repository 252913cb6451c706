"""The Dask worker plugin that warms a worker's compiled kernels once, at its start.

A module of its own because it imports dask at the top (an optional extra): only the Dask
runner imports it, and workers unpickle it by reference.
"""

from __future__ import annotations

from typing import Any

from dask.distributed import WorkerPlugin

from rtemu.sweep.point import PointTask, warm


class WarmPlugin(WorkerPlugin):
    """Each worker (and any that joins later) runs :func:`rtemu.sweep.point.warm` once."""

    name = "rtemu-sweep-warm"

    def __init__(self, warm_tasks: list[PointTask]) -> None:
        self.warm_tasks = warm_tasks

    def setup(self, worker: Any) -> None:
        """Warm this worker before it takes a point."""
        warm(self.warm_tasks)
