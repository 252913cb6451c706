"""Processor accounting and the deadline monitor, with small fake jobs (no compiled work)."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_model.ops import N_OP_KINDS, OpCount
from rtemu.engine.core import Environment
from rtemu.engine.monitor import DeadlineMonitor, Miss, classify
from rtemu.engine.processor import Job, Processor

PERIOD = 1_000_000


class FakeModel:
    """A processor profile stand-in: 100 ns per multiply, 10 ns per add, 500 ns overhead."""

    def cost_ns(self, ops: OpCount) -> int:
        return 500 + 100 * ops.mul + 10 * ops.add


def _ops(mul: int, add: int = 0) -> np.ndarray:
    ops = np.zeros(N_OP_KINDS, dtype=np.int64)
    ops[0], ops[1] = mul, add
    return ops


def _setup():
    env = Environment()
    misses: list[Miss] = []
    monitor = DeadlineMonitor(misses.append, grace_ns=PERIOD)
    jobs = []
    proc = Processor(env, "dsp", FakeModel(), monitor=monitor, period_ns=PERIOD, n_cycles=10,
                     on_job=lambda node, job: jobs.append(job))
    return env, monitor, proc, misses, jobs


def _job(cycle, task, joint, release, mul, *, finished=None, deadline=None):
    return Job(
        cycle=cycle, task=task, joint=joint, cycle_start_ns=cycle * PERIOD, release_ns=release,
        deadline_ns=deadline if deadline is not None else (cycle + 1) * PERIOD,
        work=lambda job: _ops(mul),
        on_finish=(lambda job: finished.append((job.task, job.finish_ns))) if finished is not None
        else (lambda job: None),
    )


def test_jobs_run_back_to_back_and_are_costed() -> None:
    env, _, proc, misses, jobs = _setup()
    finished: list = []
    env.schedule(0, 3, lambda: proc.submit(_job(0, "a", 1, 0, 10, finished=finished)))
    env.schedule(100, 3, lambda: proc.submit(_job(0, "b", 2, 100, 20, finished=finished)))
    env.run()
    # a: 500 + 1000 = 1500 ns from 0; b waits for a, then 500 + 2000
    assert finished == [("a", 1500), ("b", 4000)]
    assert [j.start_ns for j in jobs] == [0, 1500]
    assert proc.stats["b"].worst_response_ns == 3900
    assert misses == []
    mean, peak = proc.utilization(1)
    assert mean == pytest.approx(4000 / PERIOD) and peak == mean


@pytest.mark.parametrize(
    ("cycle_start", "release", "start", "cost", "deadline", "expected"),
    [
        (0, 0, 0, 1200, 1000, "compute"),  # does not fit even alone
        (0, 0, 500, 800, 1000, "blocked"),  # waited for the processor
        (0, 400, 400, 800, 1000, "bus"),  # fits from t_k, inputs came too late
        (0, 400, 500, 800, 1000, "bus"),  # late inputs and a little blocking
    ],
)
def test_classify(cycle_start, release, start, cost, deadline, expected) -> None:
    got = classify(cycle_start_ns=cycle_start, release_ns=release, start_ns=start,
                   cost_ns=cost, deadline_ns=deadline)
    assert got == expected


def test_overrunning_job_is_a_compute_miss_and_its_frame_not_counted_twice() -> None:
    env, monitor, proc, misses, _ = _setup()
    monitor.expect(0, 1, "dsp", "j1", 0, PERIOD)
    env.schedule(0, 3, lambda: proc.submit(_job(0, "j1", 1, 0, 10_005)))
    env.run()
    assert [m.cause for m in misses] == ["compute"]
    assert misses[0].lateness_ns == 500 + 1_000_500 - PERIOD
    assert monitor.frame_arrived(0, 1, 1_100_000) is True
    assert len(misses) == 1


def test_blocked_job() -> None:
    env, _, proc, misses, _ = _setup()
    env.schedule(0, 3, lambda: proc.submit(_job(0, "j1", 1, 0, 6000)))  # 600.5 us
    env.schedule(0, 3, lambda: proc.submit(_job(0, "j2", 2, 0, 6000)))
    env.run()
    assert [(m.task, m.cause) for m in misses] == [("j2", "blocked")]


def test_late_frame_is_bus_and_missing_frame_is_lost() -> None:
    _, monitor, _, misses, _ = _setup()
    monitor.expect(0, 1, "dsp1", "j1", 0, PERIOD)
    monitor.expect(0, 2, "dsp2", "j2", 0, PERIOD)
    monitor.expect(1, 1, "dsp1", "j1", PERIOD, 2 * PERIOD)
    assert monitor.frame_arrived(0, 1, PERIOD + 5) is True
    assert monitor.frame_arrived(1, 1, 2 * PERIOD) is False  # on the deadline is on time
    monitor.sweep(2 * PERIOD + 1)  # deadline + grace passed for cycle 0
    assert [(m.cause, m.joint, m.finish_ns, m.lateness_ns) for m in misses] == [
        ("bus", 1, PERIOD + 5, 5), ("lost", 2, None, None)]
    assert monitor.by_cause == {"compute": 0, "bus": 1, "blocked": 0, "lost": 1}


def test_skipped_release_is_not_a_miss() -> None:
    _, monitor, _, misses, _ = _setup()
    monitor.expect(3, 1, "dsp1", "j1", 3 * PERIOD, 4 * PERIOD)
    monitor.skip(3, 1)
    monitor.finalize(10 * PERIOD, lambda node, task: None)
    assert misses == [] and monitor.skipped == 1


def test_outstanding_job_is_not_lost_and_settles_at_the_end() -> None:
    _, monitor, _, misses, _ = _setup()
    monitor.expect(0, 1, "dsp1", "j1", 0, PERIOD)
    monitor.expect(0, 2, "dsp1", "j2", 0, PERIOD)
    monitor.released(0, 1, 100)
    monitor.released(0, 2, 100)
    monitor.sweep(5 * PERIOD)  # both jobs still queued or running: not lost
    assert misses == []
    costs = {"j1": 2 * PERIOD, "j2": 1000}
    monitor.finalize(6 * PERIOD, lambda node, task: costs[task])
    assert [(m.joint, m.cause, m.finish_ns) for m in misses] == [(1, "compute", None),
                                                                (2, "blocked", None)]


def test_busy_time_splits_across_windows() -> None:
    env, _, proc, _, _ = _setup()
    env.schedule(PERIOD - 1000, 3, lambda: proc.submit(_job(0, "a", 1, PERIOD - 1000, 25)))
    env.run()
    assert proc.busy_ns[0] == 1000 and proc.busy_ns[1] == 2000


def test_never_released_on_a_backlogged_node_is_blocked() -> None:
    _, monitor, _, misses, _ = _setup()
    monitor.expect(0, 1, "host", "j1", 0, PERIOD)
    monitor.expect(0, 2, "dsp2", "j2", 0, PERIOD)
    monitor.sweep(3 * PERIOD, lambda node: node == "host")
    assert [(m.joint, m.cause) for m in misses] == [(1, "blocked"), (2, "lost")]


def _settle(register) -> tuple[list, dict]:
    # one cycle of three joints: j1's frame late, j2 never released, j3 released and on time
    misses: list[Miss] = []
    monitor = DeadlineMonitor(misses.append, grace_ns=PERIOD)
    register(monitor)
    monitor.released(0, 3, 100)
    assert monitor.frame_arrived(0, 1, PERIOD + 7) is True
    assert monitor.frame_arrived(0, 3, PERIOD - 1) is False
    monitor.sweep(2 * PERIOD + 1, lambda node: node == "dsp2")
    return [(m.joint, m.cause, m.finish_ns) for m in misses], monitor.by_cause


def test_expect_all_is_expect_per_joint() -> None:
    expected = [(1, "dsp1", "j1"), (2, "dsp2", "j2"), (3, "dsp3", "j3")]

    def one_by_one(monitor):
        for joint, node, task in expected:
            monitor.expect(0, joint, node, task, 0, PERIOD)

    got = _settle(lambda monitor: monitor.expect_all(0, expected, 0, PERIOD))
    assert got == _settle(one_by_one)
    assert got[0] == [(1, "bus", PERIOD + 7), (2, "blocked", None)]


def test_processor_without_on_job_hook() -> None:
    env = Environment()
    misses: list[Miss] = []
    proc = Processor(env, "dsp", FakeModel(), monitor=DeadlineMonitor(misses.append,
                                                                       grace_ns=PERIOD),
                     period_ns=PERIOD, n_cycles=2)
    finished: list = []
    env.schedule(0, 3, lambda: proc.submit(_job(0, "a", 1, 0, 10, finished=finished)))
    env.run()
    assert finished == [("a", 1500)] and proc.stats["a"].jobs == 1 and misses == []


def test_a_job_not_started_yet_prints_and_compares() -> None:
    # the fields the processor sets at start and finish are unset before: repr and == skip them
    job = Job(3, "j1", 1, 0, 10, 1000, work=None, on_finish=None)
    assert repr(job).startswith("Job(cycle=3, task='j1', joint=1,")
    assert job == Job(3, "j1", 1, 0, 10, 1000, work=None, on_finish=None)
