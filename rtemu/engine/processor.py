"""A processor of the emulated computer: runs jobs one at a time and accounts for their time.

:meth:`Processor.run_job` does the invariant work (start time, the job's compiled work, its cost
on the processor profile, finish event, accounting, deadline check, tracing); the job's
``work`` hook does the variation. Non-preemptive, first come first served: a node submits its
jobs in the fixed order it wants them to run.
"""

from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from firmware_model import OpCount
from rtemu.engine.core import PRIO_FINISH, Environment
from rtemu.engine.job import Job
from rtemu.engine.monitor import DeadlineMonitor


@dataclass(slots=True)
class TaskStats:
    """Per-task accounting: responses (finish - release) and misses."""

    jobs: int = 0
    total_response_ns: int = 0
    worst_response_ns: int = 0
    worst_cost_ns: int = 0
    misses: int = 0

    @property
    def mean_response_ns(self) -> float:
        """Mean response time in ns (0 without jobs)."""
        return self.total_response_ns / self.jobs if self.jobs else 0.0


def _no_hook(node: str, job: Job) -> None:
    """The ``on_job`` of a processor given none."""


class Processor:
    """One processor: a FIFO of released jobs, executed back to back.

    Parameters
    ----------
    env : Environment
        The event queue.
    node : str
        Name of the node the processor belongs to.
    model : firmware_model ProcessorModel
        Its cost profile; ``model.cost_ns(OpCount)`` gives the duration of a job.
    monitor : DeadlineMonitor
        Where deadline misses go.
    period_ns, n_cycles : int
        Sampling period and run length, for utilisation per cycle.
    on_job : callable, optional
        ``on_job(node, job)`` for every finished job, before its outputs become visible
        (jobs.csv, trace, bringing the medium up to the finish instant).
    """

    def __init__(
        self,
        env: Environment,
        node: str,
        model,
        *,
        monitor: DeadlineMonitor,
        period_ns: int,
        n_cycles: int,
        on_job: Callable[[str, Job], None] | None = None,
    ) -> None:
        self.env = env
        self.node = node
        self.model = model
        self.monitor = monitor
        self.period_ns = int(period_ns)
        self.queue: deque[Job] = deque()
        self.busy = False
        # a task's entry appears with its first finished job (no test for it per job)
        self.stats: dict[str, TaskStats] = defaultdict(TaskStats)
        # busy ns per sampling window, as a list: a numpy scalar += costs ~5x a list's
        self._busy = [0] * (max(int(n_cycles), 1) + 1)
        self._windows = len(self._busy)
        self._on_job = on_job if on_job is not None else _no_hook  # no test per job
        # Costs depend only on the op counts, which repeat cycle after cycle: cache them so
        # the cost model runs once per distinct count, not once per job.
        self._costs: dict[tuple[int, ...], int] = {}
        # the job running (one at a time): its finish event is this bound method, made once
        self._running: Job | None = None
        self._finish_event = self._finish

    def submit(self, job: Job) -> None:
        """Release ``job`` now; it starts when every job submitted before it has finished."""
        if not self.busy:
            # idle: the job starts at its release instant, no need for an event of its own
            self.busy = True
            self.run_job(job)
        else:
            self.queue.append(job)

    def cost_ns(self, ops: tuple[int, ...]) -> int:
        """Cost in ns of a job with these op counts on this processor (cached)."""
        cost = self._costs.get(ops)
        if cost is None:
            cost = int(self.model.cost_ns(OpCount.from_array(ops)))
            self._costs[ops] = cost
        return cost

    def run_job(self, job: Job) -> None:
        """Start ``job`` now: run its work, cost it, and schedule its finish."""
        env = self.env
        now = env._now
        job.start_ns = now
        ops = tuple(job.work(job).tolist())
        job.ops = ops
        cost = self._costs.get(ops)  # cost_ns() inlined for the usual cache hit
        if cost is None:
            cost = self.cost_ns(ops)
        cost += job.extra_ns
        job.cost_ns = cost
        job.finish_ns = finish = now + cost
        self._running = job
        env.schedule(finish, PRIO_FINISH, self._finish_event)

    def _finish(self) -> None:
        job = self._running
        start, finish, release, cost = job.start_ns, job.finish_ns, job.release_ns, job.cost_ns
        response = finish - release
        stats = self.stats[job.task]
        stats.jobs += 1
        stats.total_response_ns += response
        if response > stats.worst_response_ns:
            stats.worst_response_ns = response
        if cost > stats.worst_cost_ns:
            stats.worst_cost_ns = cost
        k = start // self.period_ns
        if finish // self.period_ns == k and k < self._windows:
            self._busy[k] += cost  # _account_busy's usual case: within one window
        else:
            self._account_busy(start, finish)
        job.missed = missed = self.monitor.check_job(self.node, job)
        if missed:
            stats.misses += 1
        self._on_job(self.node, job)
        job.on_finish(job)
        if self.queue:  # _start_next inlined
            self.run_job(self.queue.popleft())
        else:
            self.busy = False

    @property
    def busy_ns(self) -> np.ndarray:
        """Busy nanoseconds per sampling window [k T, (k + 1) T) (int64, a copy)."""
        return np.array(self._busy, dtype=np.int64)

    def _account_busy(self, start: int, finish: int) -> None:
        period = self.period_ns
        busy = self._busy
        last = len(busy) - 1
        k = start // period
        while start < finish and k <= last:
            edge = (k + 1) * period
            end = finish if finish < edge else edge
            busy[k] += end - start
            start = end
            k += 1

    def utilization(self, n_cycles: int) -> tuple[float, float]:
        """Mean and maximum busy share of the sampling windows of the first ``n_cycles``."""
        if n_cycles <= 0:
            return 0.0, 0.0
        share = self.busy_ns[:n_cycles] / self.period_ns
        return float(share.mean()), float(share.max())
