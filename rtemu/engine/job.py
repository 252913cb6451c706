"""One release of a task on a processor: what a node submits, the processor runs and the
deadline monitor judges."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass(slots=True)
class Job:
    """One release of a task on a processor.

    Parameters
    ----------
    cycle : int
        The sampling cycle k.
    task : str
        Task name, unique on its node (``host``, ``j1``, ...).
    joint : int or None
        The joint (1..6) the job serves, or None.
    cycle_start_ns, release_ns, deadline_ns : int
        Sampling instant t_k, release (inputs available) and deadline.
    work : callable
        ``work(job) -> ops``: runs the job's compiled work when it starts and returns its
        ``int64`` op counter array (mul, add, div, sqrt, cmp).
    on_finish : callable
        ``on_finish(job)`` at the finish instant: the job's outputs become visible.
    extra_ns : int
        Time on top of the op cost that the job always spends (frame I/O through the
        node's bus interface).
    data : tuple
        The job's inputs as captured at its release (the node's business).

    Notes
    -----
    The processor sets ``start_ns``, ``ops``, ``cost_ns`` and ``finish_ns`` when the job
    starts and ``missed`` when it finishes; they are unset before (not assigned by the
    constructor, which runs for every job).
    """

    cycle: int
    task: str
    joint: int | None
    cycle_start_ns: int
    release_ns: int
    deadline_ns: int
    work: Callable[[Job], np.ndarray]
    on_finish: Callable[[Job], None]
    extra_ns: int = 0
    data: tuple = ()
    # set by the processor; out of repr and == so that a job not started yet prints and compares
    start_ns: int = field(init=False, repr=False, compare=False)
    finish_ns: int = field(init=False, repr=False, compare=False)
    cost_ns: int = field(init=False, repr=False, compare=False)
    ops: tuple[int, ...] = field(init=False, repr=False, compare=False)
    missed: bool = field(init=False, repr=False, compare=False)
