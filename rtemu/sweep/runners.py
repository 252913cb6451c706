"""Where the points run: a local process pool or a ``dask.distributed`` cluster, same function.

Both runners map one picklable function over :class:`~rtemu.sweep.point.PointTask` objects and
yield ``(task, result)`` as points complete (``as_completed``), warming each worker's compiled
kernels once before its first point. An exception outside the point function (a worker that
died) becomes an error row; it never ends the sweep.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from rtemu.errors import InputError
from rtemu.sweep.point import PointTask, run_point, warm

PointFn = Callable[[PointTask], dict[str, Any]]


def default_jobs() -> int:
    """The number of cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def error_row(task: PointTask, message: str) -> dict[str, Any]:
    """The row of a point whose worker failed outside the point function."""
    return {"verdict": "error", "error": " ".join(message.split()), "mode": task.mode,
            "wall_s": None}


def _init_worker(warm_tasks: list[PointTask]) -> None:
    # Ctrl-C is the parent's to handle (it stops the pool); a worker must not die mid-row
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warm(warm_tasks)


def run_pool(tasks: list[PointTask], *, jobs: int, warm_tasks: list[PointTask],
             point_fn: PointFn = run_point) -> Iterator[tuple[PointTask, dict[str, Any]]]:
    """Run the tasks on a local process pool of ``jobs`` workers; yield as they complete.

    A worker process that dies (a crash in compiled code, the OOM killer) breaks the whole
    pool: the points that may have been running then (the first ``jobs + 1`` unfinished ones,
    as the pool hands them out in order) run again one by one in a fresh pool of their own, the
    others in a fresh shared pool. A point that kills its worker when alone too is an error row.
    """
    queue = list(tasks)
    suspects: list[PointTask] = []
    while queue or suspects:
        if suspects:
            batch, workers, alone = [suspects.pop(0)], 1, True
        else:
            batch, workers, alone, queue = queue, max(1, min(jobs, len(queue))), False, []
        broken: list[PointTask] = []
        yield from _run_batch(batch, workers, warm_tasks, point_fn, broken)
        if not broken:
            continue
        if alone:
            yield broken[0], error_row(broken[0], "worker process died while running this "
                                       "point (among others, then alone)")
        else:
            suspects += broken[: workers + 1]
            queue = broken[workers + 1:] + queue


def _run_batch(batch: list[PointTask], workers: int, warm_tasks: list[PointTask],
               point_fn: PointFn, broken: list[PointTask]
               ) -> Iterator[tuple[PointTask, dict[str, Any]]]:
    """One pool over ``batch``; the tasks a broken pool did not finish go to ``broken``, in
    submission order."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")  # a fresh interpreter: no state inherited
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                               initargs=(warm_tasks,))
    order = {}
    try:
        futures = {}
        for i, t in enumerate(batch):
            fut = pool.submit(point_fn, t)
            futures[fut] = t
            order[t.key] = i
        remaining = set(futures)
        while remaining:
            done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
            for fut in done:
                task = futures[fut]
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    broken.append(task)
                    continue
                except Exception as exc:
                    result = error_row(task, f"{type(exc).__name__}: {exc}")
                yield task, result
    finally:
        _stop(pool)
        broken.sort(key=lambda t: order[t.key])


def _stop(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: queued points are cancelled and running workers ended."""
    pool.shutdown(wait=False, cancel_futures=True)
    terminate = getattr(pool, "terminate_workers", None)  # Python 3.14
    if terminate is not None:
        terminate()
        return
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.join(timeout=5)


def require_dask() -> None:
    """Raise a clear InputError when dask.distributed is not installed."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError as exc:
        raise InputError(f"--dask: expected dask.distributed to be installed (pip install "
                         f"'rtemu[sweep]'), found it missing ({exc})") from None


class DaskTarget:
    """A connection to a Dask cluster, opened before the sweep directory is touched (so a bad
    address leaves nothing behind); ``local`` starts a LocalCluster of ``jobs`` single-threaded
    worker processes."""

    def __init__(self, address: str, jobs: int | None) -> None:
        require_dask()
        from dask.distributed import Client, LocalCluster

        self.cluster = None
        if address == "local":
            self.cluster = LocalCluster(n_workers=jobs or default_jobs(), threads_per_worker=1,
                                        processes=True, dashboard_address=":0")
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(address, timeout=20)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"--dask: expected a reachable dask scheduler address "
                                 f"(tcp://HOST:8786) or 'local', found {address!r} "
                                 f"({exc})") from None

    def describe(self) -> str:
        """Workers and dashboard, for the log."""
        workers = len(self.client.scheduler_info().get("workers", {}))
        return f"dask: {workers} workers, dashboard {self.client.dashboard_link}"

    def close(self) -> None:
        """Close the client, and the LocalCluster if this target started one."""
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def run_dask(tasks: list[PointTask], *, target: DaskTarget, warm_tasks: list[PointTask],
             point_fn: PointFn = run_point) -> Iterator[tuple[PointTask, dict[str, Any]]]:
    """Run the tasks on ``target``'s cluster; yield as they complete (the caller closes it)."""
    from dask.distributed import as_completed

    from rtemu.sweep._dask_plugin import WarmPlugin

    client = target.client
    futures = []
    try:
        client.register_plugin(WarmPlugin(warm_tasks), name=WarmPlugin.name)
        futures = client.map(point_fn, tasks, key=[f"rtemu-point-{t.key}-{t.mode}"
                                                   for t in tasks], pure=False)
        by_key = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        for fut in as_completed(futures):
            task = by_key[fut.key]
            try:
                yield task, fut.result()
            except Exception as exc:  # KilledWorker, a lost connection: a row, not the end
                yield task, error_row(task, f"{type(exc).__name__}: {exc}")
    finally:
        if futures:
            client.cancel(futures)
