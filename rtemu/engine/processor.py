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
        # busy ns per sampling window, bounded: the open window ``_k`` (where the last job
        # started) in ``_kb``, later windows a job already reached in ``_ahead``; windows
        # before ``_k`` are final (jobs run one at a time, in order) and folded into the
        # totals: their busy sum and maximum
        self._k = 0
        self._kb = 0
        self._ahead: dict[int, int] = {}
        self._settled_sum = 0
        self._settled_max = 0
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
        period = self.period_ns
        k = start // period
        if finish // period != k or self._ahead:
            self._account_busy(start, finish)
        elif k == self._k:
            self._kb += cost  # _account_busy's usual case: within the open window
        else:  # the first job of a later window: fold the open one (_settle inlined)
            b = self._kb
            self._settled_sum += b
            if b > self._settled_max:
                self._settled_max = b
            self._k = k
            self._kb = cost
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
        """Busy nanoseconds of the sampling windows not yet folded into the totals, from
        window :attr:`busy_first` on (int64, a copy): the open window and any later one a
        job reached."""
        last = max(self._ahead, default=self._k)
        out = np.zeros(last - self._k + 1, dtype=np.int64)
        out[0] = self._kb
        for i, b in self._ahead.items():
            out[i - self._k] = b
        return out

    @property
    def busy_first(self) -> int:
        """The window :attr:`busy_ns` starts at (the windows before it are in the totals)."""
        return self._k

    def _settle(self, k: int) -> None:
        # fold the windows before k into the totals (the open one, then those jobs reached;
        # idle windows in between are zeros and skipped)
        ahead = self._ahead
        while self._k < k:
            b = self._kb
            self._settled_sum += b
            if b > self._settled_max:
                self._settled_max = b
            if ahead:
                self._k += 1
                self._kb = ahead.pop(self._k, 0)
            else:
                self._k, self._kb = k, 0

    def _account_busy(self, start: int, finish: int) -> None:
        period = self.period_ns
        k = start // period
        if k > self._k:
            self._settle(k)
        ahead = self._ahead
        while start < finish:
            edge = (k + 1) * period
            end = finish if finish < edge else edge
            if k == self._k:
                self._kb += end - start
            else:
                ahead[k] = ahead.get(k, 0) + end - start
            start = end
            k += 1

    def utilization(self, n_cycles: int) -> tuple[float, float]:
        """Mean and maximum busy share of the sampling windows of the first ``n_cycles``.

        The mean is the exact busy total over ``n_cycles`` windows, divided once.

        Raises
        ------
        ValueError
            When ``n_cycles`` ends before the windows already folded into the totals (the
            run's own cycle count never does).
        """
        if n_cycles <= 0:
            return 0.0, 0.0
        if n_cycles < self._k:
            raise ValueError(f"utilization over {n_cycles} windows: {self._k} are "
                             "already folded into the totals")
        total, peak = self._settled_sum, self._settled_max
        if n_cycles > self._k:
            total += self._kb
            peak = max(peak, self._kb)
            for i, b in self._ahead.items():
                if i < n_cycles:
                    total += b
                    peak = max(peak, b)
        return total / (n_cycles * self.period_ns), peak / self.period_ns
