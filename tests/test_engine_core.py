"""The event core: ordering, ties, run(until=), and the wall-clock pacing layer."""

from __future__ import annotations

import time

import pytest

from rtemu.engine.core import NEVER, EmptySchedule, Environment
from rtemu.engine.rt import FellBehind, RealtimeEnvironment
from rtemu.errors import InputError


def test_events_run_in_time_then_priority_then_fifo_order() -> None:
    env = Environment()
    got = []
    for time_ns, prio, tag in [(30, 0, "c"), (10, 5, "b2"), (10, 1, "b1"), (10, 5, "b3"),
                               (0, 9, "a")]:
        env.schedule(time_ns, prio, lambda tag=tag: got.append((env.now, tag)))
    env.run()
    assert got == [(0, "a"), (10, "b1"), (10, "b2"), (10, "b3"), (30, "c")]


def test_run_until_stops_before_and_sets_clock() -> None:
    env = Environment()
    seen = []
    env.schedule(5, 0, lambda: seen.append(5))
    env.schedule(10, 0, lambda: seen.append(10))
    env.run(until=10)
    assert seen == [5]
    assert env.now == 10
    assert env.peek() == 10
    env.step()
    assert seen == [5, 10]
    with pytest.raises(EmptySchedule):
        env.step()


def test_callbacks_may_schedule_at_now() -> None:
    env = Environment()
    got = []

    def first() -> None:
        got.append("first")
        env.schedule(env.now, 0, lambda: got.append("second"))

    env.schedule(7, 0, first)
    env.run()
    assert got == ["first", "second"] and env.now == 7


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda env: env.schedule(-1, 0, lambda: None), "in the past"),
        (lambda env: env.run(until=-5), "before now"),
        (lambda env: Environment(1.5), "initial_ns"),
    ],
)
def test_bad_input(call, message: str) -> None:
    with pytest.raises(InputError, match=message):
        call(Environment())


def test_realtime_paces_against_the_wall_clock() -> None:
    env = RealtimeEnvironment(factor=1.0)
    env.schedule(20_000_000, 0, lambda: None)  # 20 ms
    t0 = time.monotonic()
    env.run()
    assert time.monotonic() - t0 >= 0.019
    assert env.now == 20_000_000


def test_realtime_strict_raises_when_behind() -> None:
    env = RealtimeEnvironment(factor=1e-3, strict=True, slack_ns=0)
    env.schedule(1_000_000, 0, lambda: time.sleep(0.01))
    env.schedule(2_000_000, 0, lambda: None)
    with pytest.raises(FellBehind, match="behind the wall clock"):
        env.run()


class _Source:
    """An event source outside the heap: due at the instants in ``times``, one per firing."""

    def __init__(self, env: Environment, times: list[int], got: list) -> None:
        self.env, self.times, self.got = env, list(times), got
        self.next_ns = self.times[0] if self.times else NEVER

    def fire(self) -> None:
        self.got.append((self.env.now, "src"))
        self.times.pop(0)
        self.next_ns = self.times[0] if self.times else NEVER


@pytest.mark.parametrize("env_cls", [Environment, RealtimeEnvironment])
def test_source_fires_in_time_order_and_first_at_a_tie(env_cls) -> None:
    env = env_cls() if env_cls is Environment else env_cls(factor=1e-6)
    got = []
    for time_ns, prio, tag in [(10, 1, "a"), (20, 0, "b"), (40, 9, "c")]:
        env.schedule(time_ns, prio, lambda tag=tag: got.append((env.now, tag)))
    src = _Source(env, [5, 10, 20, 30, 40, 50], got)
    env.run(until=50, source=src, fire=src.fire)
    assert got == [(5, "src"), (10, "src"), (10, "a"), (20, "src"), (20, "b"), (30, "src"),
                   (40, "src"), (40, "c")]
    assert env.now == 50 and src.next_ns == 50  # due at `until`: not fired


def test_source_may_become_due_now_from_an_event() -> None:
    # an event that makes the source due at the current instant: it fires before the events
    # still waiting at that instant, as a heap entry of priority PRIO_BUS would
    env = Environment()
    got = []
    src = _Source(env, [], got)

    def wake() -> None:
        got.append((env.now, "wake"))
        src.times.append(env.now)
        src.next_ns = env.now

    env.schedule(10, 1, wake)
    env.schedule(10, 2, lambda: got.append((env.now, "later")))
    env.run(source=src, fire=src.fire)
    assert got == [(10, "wake"), (10, "src"), (10, "later")]


def test_realtime_frame_behind_the_wall_clock_enters_at_its_arrival() -> None:
    # A frame that arrives while the run is behind (a long event) enters at its own arrival
    # instant, after the events before it, not at the next event: delivered there, it would
    # enter early by the lag
    import can

    with can.Bus(interface="virtual", channel="rt-behind") as inbox, \
            can.Bus(interface="virtual", channel="rt-behind") as peer:
        env = RealtimeEnvironment(factor=1.0)
        got: list[tuple[str, int]] = []
        ended = []

        def busy() -> None:  # 30 ms of work; a frame is sent 5 ms into it
            time.sleep(0.005)
            peer.send(can.Message(arbitration_id=0x20, is_extended_id=False))
            time.sleep(0.025)
            ended.append(env.emulated_of(time.monotonic_ns()))

        env.take_frames(inbox, lambda msg, t: got.append(("frame", t)))
        env.schedule(0, 1, busy)
        for k in range(1, 40):
            env.schedule(k * 1_000_000, 1, lambda k=k: got.append(("event", k * 1_000_000)))
        env.run(until=40_000_000)
    frame = [t for kind, t in got if kind == "frame"]
    assert len(frame) == 1
    t = frame[0]
    assert 5_000_000 <= t < ended[0]  # sent 5 ms in, stamped before the busy event ended
    # in time order with the events: those before its instant ran before it, the rest after
    assert [v for _, v in got] == sorted(v for _, v in got)


def _record_walls(env: RealtimeEnvironment, got: list, tag: str):
    # an event that records its emulated instant and how far the wall clock was from it
    return lambda: got.append((tag, env.now, time.monotonic_ns() - env.wall_of(env.now)))


def test_realtime_precise_events_wait_exactly_the_others_may_run_ahead() -> None:
    # with set_precise, only sampling instants (PRIO_SAMPLE) and the source events it names
    # wait for their wall instant; any other event may run up to ahead_ns early, never more
    from rtemu.engine.core import PRIO_FINISH, PRIO_SAMPLE

    env = RealtimeEnvironment(factor=1.0, ahead_ns=3_000_000)
    got: list = []
    fired: list = []
    src = _Source(env, [12_000_000, 14_000_000], fired)
    env.set_precise(lambda: src.next_ns == 12_000_000)  # that one "goes onto the real bus"
    src_fire = src.fire

    def fire() -> None:
        _record_walls(env, got, "src")()
        src_fire()

    for k in range(4):
        env.schedule(k * 5_000_000, PRIO_SAMPLE, _record_walls(env, got, "sample"))
        env.schedule(k * 5_000_000 + 2_000_000, PRIO_FINISH, _record_walls(env, got, "job"))
    env.run(until=20_000_000, source=src, fire=fire)
    lag = {(tag, t): lag for tag, t, lag in got}
    assert [t for tag, t in lag if tag == "src"] == [12_000_000, 14_000_000]
    for (tag, t), ns in lag.items():
        if tag == "sample" or (tag, t) == ("src", 12_000_000):
            assert ns >= 0, (tag, t, ns)  # never before its instant
        else:
            assert ns >= -3_000_000, (tag, t, ns)  # at most ahead_ns early
    # the jobs, 2 ms after their samples (within ahead_ns): run before their instants
    assert sum(1 for (tag, _), ns in lag.items() if tag == "job" and ns < 0) >= 3, lag
    assert env.now == 20_000_000


def test_realtime_without_set_precise_waits_for_every_event() -> None:
    from rtemu.engine.core import PRIO_FINISH

    env = RealtimeEnvironment(factor=1.0)
    got: list = []
    for k in range(1, 6):
        env.schedule(k * 2_000_000, PRIO_FINISH, _record_walls(env, got, "job"))
    env.run()
    assert len(got) == 5 and all(lag >= 0 for _, _, lag in got), got


def test_realtime_idle_hook_runs_in_spare_time_only() -> None:
    from rtemu.engine.rt import IDLE_NS

    env = RealtimeEnvironment(factor=1.0)
    calls: list[int] = []
    env.set_idle(lambda: calls.append(env.now))
    env.schedule(5_000_000, 0, lambda: None)  # 5 ms to spare before it: the hook runs
    env.schedule(5_000_000 + IDLE_NS // 4, 0, lambda: None)  # too little to spare: it does not
    env.run()
    assert calls == [0]


def test_realtime_frame_read_after_the_run_passed_it_is_counted_as_entered_late() -> None:
    # events that may run ahead: a frame that arrives meanwhile enters at the run's current
    # instant, after its arrival; entered_late counts it and by how much
    import threading

    import can

    from rtemu.engine.core import PRIO_FINISH

    with can.Bus(interface="virtual", channel="rt-ahead") as inbox, \
            can.Bus(interface="virtual", channel="rt-ahead") as peer:
        env = RealtimeEnvironment(factor=1.0, ahead_ns=20_000_000)
        env.set_precise(lambda: True)
        got: list = []
        env.take_frames(inbox, lambda msg, t: got.append(("frame", t)))
        # the job at 20 ms may run from 0 on, and does; the frame sent 5 ms later then
        # arrives at about 5 ms of emulated time, with the run at 20 ms already
        env.schedule(20_000_000, PRIO_FINISH, lambda: got.append(("job", env.now)))
        env.schedule(40_000_000, PRIO_FINISH, lambda: got.append(("end", env.now)))
        threading.Timer(0.005, lambda: peer.send(
            can.Message(arbitration_id=1, is_extended_id=False))).start()
        env.run(until=41_000_000)
    assert [g[0] for g in got] == ["job", "frame", "end"], got
    assert got[1][1] == 20_000_000  # entered at the run's instant, not before it
    assert env.entered_late.count == 1
    assert 5_000_000 < env.entered_late.max_ns <= 15_500_000, env.entered_late.max_ns
