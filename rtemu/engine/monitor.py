"""The deadline monitor: every job and every voltage frame against its deadline, misses with causes.

Causes: ``compute`` (the job alone does not fit between the sampling instant and its deadline),
``blocked`` (it would have fitted had earlier jobs on its processor not delayed it), ``bus`` (the
job was on time, or its inputs came late, but a frame waited or took too long on the bus) and
``lost`` (the voltage frame never arrived). A voltage frame of a controller in another process
(a live run) can only be judged by its arrival: ``late`` or ``lost``. One record per job miss and
per voltage frame of a cycle and joint: a late job is not counted a second time when its frame
then arrives late.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rtemu.engine.job import Job

CAUSES = ("compute", "bus", "blocked", "lost")
#: The cause of a late voltage frame from an external node (its job is not seen here).
LATE = "late"


@dataclass(frozen=True, slots=True)
class Miss:
    """One deadline miss.

    Parameters
    ----------
    cycle : int
        Sampling cycle k (release t_k = k * period).
    node, task : str
        Where it happened: the node and its task (``host``, ``j2``, ...).
    joint : int or None
        The joint (1..6) whose voltage was late, None for a job without a joint.
    release_ns, deadline_ns : int
        The job's release and the deadline it had to meet.
    finish_ns : int or None
        When the job finished (compute, blocked) or the frame arrived (bus); None if never.
    lateness_ns : int or None
        ``finish_ns - deadline_ns``; None when it never finished.
    cause : str
        One of :data:`CAUSES`.
    """

    cycle: int
    node: str
    task: str
    joint: int | None
    release_ns: int
    deadline_ns: int
    finish_ns: int | None
    lateness_ns: int | None
    cause: str

    def as_dict(self) -> dict[str, object]:
        """The record as the ``misses.jsonl`` object (keys in schema order)."""
        # field by field: dataclasses.asdict deep-copies every value (a live plant without
        # its controller records several misses a cycle)
        return {"cycle": self.cycle, "node": self.node, "task": self.task, "joint": self.joint,
                "release_ns": self.release_ns, "deadline_ns": self.deadline_ns,
                "finish_ns": self.finish_ns, "lateness_ns": self.lateness_ns,
                "cause": self.cause}


def classify(
    *, cycle_start_ns: int, release_ns: int, start_ns: int, cost_ns: int, deadline_ns: int
) -> str:
    """Cause of a job that finished after its deadline.

    ``compute`` when even released at the sampling instant and started at once it would not
    fit; ``blocked`` when started at its own release it would have fitted; otherwise its
    inputs arrived too late, which is the bus's doing: ``bus``.
    """
    if cycle_start_ns + cost_ns > deadline_ns:
        return "compute"
    if start_ns > release_ns and release_ns + cost_ns <= deadline_ns:
        return "blocked"
    return "bus"


#: Fields of a pending entry (one per expected voltage frame, a list: set in place).
_NODE, _TASK, _RELEASE, _DEADLINE, _RELEASED, _FINISHED, _COUNTED, _TK = range(8)


class DeadlineMonitor:
    """Collects misses and tracks, per cycle and joint, whether the voltage frame arrived.

    Parameters
    ----------
    sink : callable
        Called with every :class:`Miss` as it is found (the run directory writer).
    grace_ns : int
        How long after its deadline a voltage frame may still arrive (late) before it counts
        as lost when its job never ran or finished in time; one period is the natural choice.
    external : iterable of str
        Nodes in another process: their voltage frames are judged by arrival alone (``late``
        or ``lost``; ``misses_by_cause`` then has a ``late`` entry).
    """

    __slots__ = ("_external", "_grace_ns", "_order", "_pending", "_sink", "by_cause", "count",
                 "skipped")

    def __init__(self, sink: Callable[[Miss], None], *, grace_ns: int,
                 external=()) -> None:
        self._sink = sink
        self._grace_ns = int(grace_ns)
        # (cycle, joint) -> [node, task, release_ns, deadline_ns, released, finished,
        # counted (its miss recorded), t_k]
        self._pending: dict[tuple[int, int], list] = {}
        # (deadline, keys expected by it), in order of deadline
        self._order: deque[tuple[int, list[tuple[int, int]]]] = deque()
        self.count = 0
        self.skipped = 0
        self._external = frozenset(external)
        self.by_cause = dict.fromkeys(CAUSES + ((LATE,) if self._external else ()), 0)

    def _record(self, miss: Miss) -> None:
        self.count += 1
        self.by_cause[miss.cause] += 1
        self._sink(miss)

    def _miss(self, key: tuple[int, int], entry: list, cause: str) -> None:
        # a miss without finish (blocked, lost, or still running at the end)
        self._record(Miss(key[0], entry[_NODE], entry[_TASK], key[1], entry[_RELEASE],
                          entry[_DEADLINE], None, None, cause))

    def _never_came(self, key: tuple[int, int], entry: list, backlogged) -> None:
        # a frame that never came of a job not outstanding: ``blocked`` when never released on
        # a node still ``backlogged``, else ``lost``
        blocked = (not entry[_RELEASED] and backlogged is not None
                   and backlogged(entry[_NODE]))
        self._miss(key, entry, "blocked" if blocked else "lost")

    def expect(
        self, cycle: int, joint: int, node: str, task: str, release_ns: int, deadline_ns: int
    ) -> None:
        """A voltage frame for (cycle, joint) must arrive by ``deadline_ns``."""
        self.expect_all(cycle, ((joint, node, task),), release_ns, deadline_ns)

    def expect_all(self, cycle: int, expected, release_ns: int, deadline_ns: int) -> None:
        """:meth:`expect` for each ``(joint, node, task)`` of ``expected`` (one call a cycle).

        Parameters
        ----------
        cycle : int
            Sampling cycle k.
        expected : iterable of (int, str, str)
            The joints whose voltage frames cycle k must deliver, with the node and task of
            their jobs.
        release_ns, deadline_ns : int
            The sampling instant (the jobs' earliest release) and the frames' deadline.
        """
        pending = self._pending
        keys = []
        for joint, node, task in expected:
            key = (cycle, joint)
            pending[key] = [node, task, release_ns, deadline_ns, False, False, False,
                            release_ns]
            keys.append(key)
        self._order.append((deadline_ns, keys))

    def released(self, cycle: int, joint: int, release_ns: int) -> None:
        """The job of (cycle, joint) was released at ``release_ns`` (its inputs arrived)."""
        entry = self._pending.get((cycle, joint))
        if entry is not None:
            entry[_RELEASE] = release_ns
            entry[_RELEASED] = True

    def skip(self, cycle: int, joint: int) -> None:
        """The overrun policy skipped this release on purpose: nothing is expected."""
        if self._pending.pop((cycle, joint), None) is not None:
            self.skipped += 1

    def check_job(self, node: str, job: Job) -> bool:
        """Check a finished job of ``node``; record and return True when it missed its deadline.

        ``job`` is a :class:`~rtemu.engine.processor.Job` with its start and finish set.
        """
        finish_ns, deadline_ns, joint = job.finish_ns, job.deadline_ns, job.joint
        late = finish_ns > deadline_ns
        if joint is not None:
            entry = self._pending.get((job.cycle, joint))
            if entry is not None:
                entry[_FINISHED] = True
                if late:
                    entry[_COUNTED] = True
        if not late:
            return False
        cause = classify(
            cycle_start_ns=job.cycle_start_ns,
            release_ns=job.release_ns,
            start_ns=job.start_ns,
            cost_ns=job.cost_ns,
            deadline_ns=deadline_ns,
        )
        self._record(
            Miss(job.cycle, node, job.task, joint, job.release_ns, deadline_ns, finish_ns,
                 finish_ns - deadline_ns, cause)
        )
        return True

    def frame_arrived(self, cycle: int, joint: int, end_ns: int) -> bool:
        """A voltage frame arrived; record a ``bus`` miss when it is late and nothing explains it.

        Returns True when the frame was late (whatever the cause).
        """
        entry = self._pending.pop((cycle, joint), None)
        if entry is None:
            return False  # already swept as lost, or never expected (skipped)
        deadline_ns = entry[_DEADLINE]
        if end_ns <= deadline_ns:
            return False
        if not entry[_COUNTED]:
            cause = LATE if entry[_NODE] in self._external else "bus"
            self._record(
                Miss(cycle, entry[_NODE], entry[_TASK], joint, entry[_RELEASE], deadline_ns,
                     end_ns, end_ns - deadline_ns, cause)
            )
        return True

    def sweep(self, now_ns: int, backlogged: Callable[[str], bool] | None = None) -> None:
        """Settle every expected frame whose deadline plus grace lies before ``now_ns``.

        A job never released while its node is still ``backlogged(node)`` (its processor busy
        with earlier jobs, so the inputs of this cycle were superseded before it got to them):
        ``blocked``. Otherwise never released (inputs lost) or finished on time without its
        frame arriving: ``lost``. A job still queued or running stays open until it finishes
        (or the run ends).
        """
        order = self._order
        limit = now_ns - self._grace_ns
        pending = self._pending
        while order and order[0][0] < limit:
            for key in order.popleft()[1]:
                entry = pending.get(key)
                if entry is None:
                    continue
                if entry[_RELEASED] and not entry[_FINISHED]:
                    continue  # job outstanding: its finish records it
                del pending[key]
                if not entry[_COUNTED]:
                    self._never_came(key, entry, backlogged)

    def finalize(self, end_ns: int, worst_cost_ns: Callable[[str, str], int | None],
                 backlogged: Callable[[str], bool] | None = None) -> None:
        """At the end of a run, settle what is still open and past its deadline.

        A job still waiting or running at the end is a miss without finish, ``compute`` when
        its task's worst cost alone overruns the deadline (``worst_cost_ns(node, task)``),
        else ``blocked``; one never released on a node still ``backlogged`` is ``blocked``;
        any other frame that never came is ``lost``.
        """
        for key in sorted(self._pending):
            entry = self._pending[key]
            if entry[_DEADLINE] >= end_ns:
                continue
            del self._pending[key]
            if entry[_COUNTED]:
                continue
            if entry[_RELEASED] and not entry[_FINISHED]:
                cost = worst_cost_ns(entry[_NODE], entry[_TASK])
                late = cost is not None and entry[_TK] + cost > entry[_DEADLINE]
                self._miss(key, entry, "compute" if late else "blocked")
            else:
                self._never_came(key, entry, backlogged)
        self._order.clear()
