"""The emulated medium: arbitration, timing, no preemption, listeners, faults, statistics."""

from __future__ import annotations

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import bus as naive

from rtemu.bus import BackplaneTiming, CanFdTiming, CanTiming, Delivery, IdealTiming, Medium
from rtemu.bus.medium import NEVER
from rtemu.bus.timing import ERROR_FRAME_BITS
from rtemu.errors import BusError, InputError

US = 1000


def _msg(ident: int, n: int = 8, ext: bool = False, remote: bool = False) -> can.Message:
    return can.Message(arbitration_id=ident, is_extended_id=ext, is_remote_frame=remote,
                       data=b"" if remote else bytes(n), dlc=n)


def _drain(bus) -> list[can.Message]:
    out = []
    while (msg := bus.recv(timeout=0)) is not None:
        out.append(msg)
    return out


@pytest.fixture
def medium():
    with Medium(CanTiming(1_000_000), channel="test-medium") as m:
        yield m


# (frames queued at the same instant as (sender index, id, extended, remote),
#  expected delivery order as indices into that list)
ARBITRATION = [
    ([(0, 0x300, False, False), (1, 0x100, False, False), (2, 0x200, False, False)], [1, 2, 0]),
    ([(0, 0x100, True, False), (1, 0x100, False, False)], [0, 1]),  # 29-bit 0x100: base ID 0
    ([(0, 0x10 << 18, True, False), (1, 0x10, False, False)], [1, 0]),  # same base ID: std wins
    ([(0, 0x10, False, True), (1, 0x10, False, False)], [1, 0]),  # data frame beats remote
    ([(0, 0x10 << 18, True, False), (1, 0x10, False, True)], [1, 0]),  # std remote beats ext
    ([(0, 0x7FF, False, False), (0, 0x001, False, False), (1, 0x400, False, False)], [1, 2, 0]),
    ([(0, 0x1FFFFFFF, True, False), (1, 0x7FF, False, False), (2, 0x0, True, False)], [2, 1, 0]),
]


@pytest.mark.parametrize(("frames", "order"), ARBITRATION)
def test_arbitration_order(medium, frames, order):
    nodes = [medium.bus(f"n{i}") for i in range(3)]
    listener = medium.bus("listener")
    for sender, ident, ext, remote in frames:
        nodes[sender].send(_msg(ident, 2, ext, remote))
    medium.advance(10_000 * US)
    got = [(m.arbitration_id, m.is_extended_id, m.is_remote_frame) for m in _drain(listener)]
    assert got == [frames[i][1:] for i in order]


def test_burst_back_to_back_with_exact_timestamps(medium):
    a, b, c, rx = (medium.bus(n) for n in ("a", "b", "c", "rx"))
    medium.advance(5 * US)
    a.send(_msg(0x30, 8))
    b.send(_msg(0x10, 0))
    c.send(_msg(0x20, 3))
    assert medium.next_completion_ns() == 5 * US + 55 * US
    medium.advance(1_000 * US)
    got = [(m.arbitration_id, round(m.timestamp * 1e9)) for m in _drain(rx)]
    assert got == [(0x10, 60 * US), (0x20, 145 * US), (0x30, 280 * US)]


def test_frame_queued_while_busy_waits_and_is_not_preempted(medium):
    low, high, rx = medium.bus("low"), medium.bus("high"), medium.bus("rx")
    low.send(_msg(0x700, 8))  # 135 us
    medium.advance(10 * US)
    assert medium.next_completion_ns() == 135 * US
    high.send(_msg(0x001, 0))  # queued during the low-priority frame: waits for it
    medium.advance(134 * US)
    assert _drain(rx) == []
    medium.advance(135 * US)
    assert [m.arbitration_id for m in _drain(rx)] == [0x700]
    assert medium.next_completion_ns() == 190 * US
    medium.advance(190 * US)
    first = _drain(rx)
    assert [(m.arbitration_id, m.timestamp) for m in first] == [(0x001, 190e-6)]


def test_frame_sent_at_completion_instant_competes(medium):
    a, b, rx = medium.bus("a"), medium.bus("b"), medium.bus("rx")
    a.send(_msg(0x100, 0))
    medium.advance(55 * US)  # exactly the end of the first frame
    a.send(_msg(0x300, 0))
    b.send(_msg(0x200, 0))
    medium.advance(1000 * US)
    got = [(m.arbitration_id, round(m.timestamp * 1e9)) for m in _drain(rx)]
    assert got == [(0x100, 55 * US), (0x200, 110 * US), (0x300, 165 * US)]


def test_matches_brute_force_schedule(medium, rng):
    nodes = [medium.bus(f"n{i}") for i in range(5)]
    rx = medium.bus("rx")
    timing = CanTiming(1_000_000)
    ids = rng.permutation(0x7FF)[:40]
    releases = sorted(int(t) for t in rng.integers(0, 2_000 * US, size=40))
    frames = []
    for ident, release in zip(ids, releases, strict=True):
        n = int(rng.integers(0, 9))
        frames.append((int(ident), release, timing.frame_ns(_msg(int(ident), n)), n))
    for ident, release, _, n in frames:
        medium.advance(release)
        nodes[ident % 5].send(_msg(ident, n))
    medium.advance_until_idle()
    expected = naive.simulate_schedule([(i, r, c) for i, r, c, _ in frames])
    got = [(m.arbitration_id, round(m.timestamp * 1e9)) for m in _drain(rx)]
    assert got == [(i, end) for i, _, end in expected]


def test_listener_gets_every_delivery(medium):
    got: list[Delivery] = []
    medium.add_listener(got.append)
    a = medium.bus("a")
    medium.advance(7 * US)
    a.send(_msg(0x20, 1))
    a.send(_msg(0x10, 1))
    medium.advance(1000 * US)
    assert [(d.msg.arbitration_id, d.sender, d.queued_ns, d.start_ns, d.end_ns, d.attempts,
             d.dropped) for d in got] == [
        (0x10, "a", 7 * US, 7 * US, 72 * US, 1, False),
        (0x20, "a", 7 * US, 72 * US, 137 * US, 1, False),
    ]


def test_listener_may_send_at_delivery_time(medium):
    a, rx = medium.bus("a"), medium.bus("rx")

    def reply(d: Delivery) -> None:
        if d.msg.arbitration_id == 0x10:
            a.send(_msg(0x11, 0))

    medium.add_listener(reply)
    a.send(_msg(0x10, 0))
    medium.advance(1000 * US)
    got = [(m.arbitration_id, round(m.timestamp * 1e9)) for m in _drain(rx)]
    assert got == [(0x10, 55 * US), (0x11, 110 * US)]


def test_sender_message_is_snapshotted(medium):
    a, rx = medium.bus("a"), medium.bus("rx")
    msg = can.Message(arbitration_id=0x10, is_extended_id=False, data=[1, 2])
    a.send(msg)
    msg.data[0] = 99
    medium.advance(1000 * US)
    got = _drain(rx)
    assert list(got[0].data) == [1, 2]
    assert msg.timestamp == 0.0


def test_backplane_is_fifo():
    with Medium(BackplaneTiming(word16_ns=360, frame_overhead_ns=720), channel="bp") as m:
        a, b, rx = m.bus("a"), m.bus("b"), m.bus("rx")
        a.send(_msg(0x300, 2))
        b.send(_msg(0x100, 2))
        m.advance(10**6)
        got = [(x.arbitration_id, round(x.timestamp * 1e9)) for x in _drain(rx)]
        assert got == [(0x300, 1440), (0x100, 2880)]



_FIFO_OPS = st.lists(st.tuples(
    st.integers(0, 8).map(lambda w: 360 * w),   # time step (in words: frames end on steps)
    st.sampled_from(["send", "send", "flush"]),
    st.integers(0, 2),                          # node
    st.integers(0, 8)), max_size=25)           # payload length


@given(_FIFO_OPS)
@settings(max_examples=150, deadline=None)
def test_planned_fifo_matches_stepped_reference(steps):
    # backplane frames are planned when queued (no arbitration heap): the same starts and ends
    # as a first-come-first-served bus stepped ns by ns, flushes included
    timing = BackplaneTiming(word16_ns=360, frame_overhead_ns=720)
    with Medium(timing, channel="plan") as m:
        nodes = [m.bus(f"n{i}") for i in range(3)]
        got = []
        m.add_listener(lambda d: got.append((d.msg.arbitration_id, d.sender, d.start_ns,
                                             d.end_ns)))
        t, ops = 0, []
        for k, (dt, kind, node, n) in enumerate(steps):
            t += dt
            m.advance(t)
            if kind == "send":
                msg = _msg(k, n)
                ops.append((t, "send", f"n{node}", k, timing.frame_ns(msg)))
                nodes[node].send(msg)
            else:
                ops.append((t, "flush", f"n{node}"))
                nodes[node].flush_tx_buffer()
            assert m.next_ns == min((e for *_, e in naive.fifo_schedule(ops, t + 20_000)
                                     if e > t), default=NEVER)
        horizon = t + 20_000
        m.advance(horizon)
    assert got == naive.fifo_schedule(ops, horizon)

def test_ideal_delivers_at_queue_time():
    with Medium(IdealTiming(), channel="ideal") as m:
        a, rx = m.bus("a"), m.bus("rx")
        m.advance(123)
        a.send(_msg(0x20, 1))
        a.send(_msg(0x10, 1))
        assert m.next_completion_ns() == 123
        m.advance(123)
        got = [(x.arbitration_id, round(x.timestamp * 1e9)) for x in _drain(rx)]
        assert got == [(0x10, 123), (0x20, 123)]


def test_stats(medium):
    a, rx = medium.bus("a"), medium.bus("rx")
    for k in range(3):
        medium.advance(k * 1000 * US)
        a.send(_msg(0x20, 8))
        a.send(_msg(0x10, 8))
    medium.advance(3000 * US)
    s = medium.stats()
    assert (s.frames, s.dropped, s.error_frames, s.busy_ns) == (6, 0, 0, 6 * 135 * US)
    assert s.load == pytest.approx(6 * 135 / 3000)
    assert s.window_load == pytest.approx([0.27, 0.27, 0.27])
    assert s.worst_queuing_ns == 135 * US
    assert s.per_id[0x20].count == 3 and s.per_id[0x20].worst_response_ns == 270 * US
    assert len(_drain(rx)) == 6


def _faulty_run(seed: int, **faults: float) -> list[tuple]:
    with Medium(CanTiming(1_000_000), channel=f"faults-{seed}", seed=seed, **faults) as m:
        got: list[Delivery] = []
        m.add_listener(got.append)
        a = m.bus("a")
        for k in range(200):
            m.advance(k * 500 * US)
            a.send(_msg(0x10 + k % 3, 8))
        m.advance_until_idle()
        stats = m.stats()
        return [(d.msg.arbitration_id, d.start_ns, d.end_ns, d.attempts, d.dropped)
                for d in got], stats


def test_faults_reproducible_by_seed():
    first, s1 = _faulty_run(7, drop_prob=0.1, error_prob=0.2)
    again, s2 = _faulty_run(7, drop_prob=0.1, error_prob=0.2)
    other, _ = _faulty_run(8, drop_prob=0.1, error_prob=0.2)
    assert first == again and s1 == s2
    assert first != other
    assert 5 < s1.dropped < 40 and 15 < s1.error_frames < 70
    assert sum(d[4] for d in first) == s1.dropped
    assert sum(d[3] - 1 for d in first) == s1.error_frames


def test_bit_error_costs_error_frame_and_retransmission():
    with Medium(CanTiming(1_000_000), channel="err", error_prob=0.5, seed=3) as m:
        got: list[Delivery] = []
        m.add_listener(got.append)
        a = m.bus("a")
        a.send(_msg(0x10, 8))
        m.advance_until_idle()
        (d,) = got
        assert d.attempts > 1
        # each failed attempt lasts between 1 bit + error frame and a full frame + error frame
        failed_time = d.start_ns - d.queued_ns
        k = d.attempts - 1
        assert k * (1 + ERROR_FRAME_BITS) * US <= failed_time <= k * (125 + ERROR_FRAME_BITS) * US
        assert d.end_ns - d.start_ns == 135 * US
        s = m.stats()
        assert s.error_frames == k and s.busy_ns == d.end_ns - d.queued_ns


def test_dropped_frames_reach_nobody_but_use_the_bus():
    with Medium(CanTiming(1_000_000), channel="drop", drop_prob=1.0) as m:
        a, rx = m.bus("a"), m.bus("rx")
        a.send(_msg(0x10, 8))
        m.advance(1000 * US)
        assert _drain(rx) == []
        assert m.stats().dropped == 1 and m.stats().busy_ns == 135 * US


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"drop_prob": 1.5}, "drop_prob"), ({"error_prob": 1.0}, "error_prob"),
     ({"channel": ""}, "channel"), ({"stats_window_ns": 0}, "stats_window_ns")],
)
def test_bad_medium_arguments(kwargs, match):
    with pytest.raises(InputError, match=match):
        Medium(CanTiming(), **kwargs)


def test_time_cannot_go_back_and_channel_names_are_unique(medium):
    medium.advance(10)
    with pytest.raises(InputError, match="back"):
        medium.advance(5)
    with pytest.raises(BusError, match="already open"):
        Medium(CanTiming(), channel="test-medium")
    medium.bus("x")
    with pytest.raises(BusError, match="already attached"):
        medium.bus("x")


def test_payload_errors_raise_at_send(medium):
    a = medium.bus("a")
    with pytest.raises(InputError, match="8 bytes"):
        a.send(can.Message(arbitration_id=1, data=bytes(12)))
    with pytest.raises(InputError, match="CAN FD"):
        a.send(can.Message(arbitration_id=1, data=bytes(12), is_fd=True))
    with pytest.raises(InputError, match="11-bit"):
        a.send(can.Message(arbitration_id=0x800, is_extended_id=False))


MEDIUM_TIMINGS = {
    "can": lambda: CanTiming(500_000),
    "can-exact": lambda: CanTiming(1_000_000, "exact"),
    "canfd": lambda: CanFdTiming(1e6, 4e6),
    "backplane": lambda: BackplaneTiming(word16_ns=360, frame_overhead_ns=720),
    "ideal": IdealTiming,
}


@pytest.mark.parametrize("name", sorted(MEDIUM_TIMINGS))
def test_contract_burst_is_back_to_back_for_every_timing_model(name):
    timing = MEDIUM_TIMINGS[name]()
    with Medium(timing, channel=f"contract-{name}") as m:
        nodes = [m.bus(f"n{i}") for i in range(3)]
        rx = m.bus("rx")
        sent = [_msg(0x300, 8), _msg(0x100, 2), _msg(0x200, 5)]
        m.advance(1000)
        for node, msg in zip(nodes, sent, strict=True):
            node.send(msg)
        m.advance_until_idle()
        got = _drain(rx)
        fifo = timing.arbitration == "fifo"
        order = sent if fifo else sorted(sent, key=lambda x: x.arbitration_id)
        assert [x.arbitration_id for x in got] == [x.arbitration_id for x in order]
        t = 1000
        for msg, out in zip(order, got, strict=True):
            t += timing.frame_ns(msg)
            assert round(out.timestamp * 1e9) == t
        assert m.next_completion_ns() is None and m.now_ns == t


def test_docstring_examples():
    import doctest

    import rtemu.bus.codec
    import rtemu.bus.medium

    for module in (rtemu.bus.medium, rtemu.bus.codec):
        assert doctest.testmod(module).failed == 0


def test_next_ns_tracks_next_completion(medium, rng):
    # the attribute the engine reads per event equals the method at every step
    from rtemu.bus.medium import NEVER
    from rtemu.engine.core import NEVER as ENGINE_NEVER

    assert NEVER == ENGINE_NEVER
    nodes = [medium.bus(f"n{i}") for i in range(3)]
    t = 0
    for _ in range(200):
        t += int(rng.integers(0, 150 * US))
        medium.advance(t)
        assert medium.next_ns == (medium.next_completion_ns() or NEVER)
        if rng.random() < 0.7:
            nodes[int(rng.integers(0, 3))].send(_msg(int(rng.integers(1, 0x7FF)),
                                                     int(rng.integers(0, 9))))
        assert medium.next_ns == (medium.next_completion_ns() or NEVER)


def test_ready_list_names_each_bus_with_frames_once(medium):
    ready = medium.watch_ready()
    a, b, c = medium.bus("a"), medium.bus("b"), medium.bus("c")
    a.send(_msg(0x10))
    a.send(_msg(0x11))
    medium.advance(1000 * US)
    assert ready == [b, c]  # attach order, once each although each got two frames
    ready.clear()
    assert b.recv(0) is not None  # b not read dry: not listed again
    a.send(_msg(0x12))
    medium.advance(2000 * US)
    assert ready == []  # both still had frames waiting
    assert len(_drain(c)) == 3
    a.send(_msg(0x13))
    medium.advance(3000 * US)
    assert ready == [c]  # c was read dry, b was not


def test_stats_folded_in_bulk_equal_frame_by_frame(rng):
    # the medium appends records and folds them in bulk; a frame-by-frame sum is the reference
    from rtemu.bus.stats import StatsCollector

    bulk = StatsCollector(1000)
    records = []
    for _ in range(5000):
        queued = int(rng.integers(0, 10**6))
        start = queued + int(rng.integers(0, 3000))
        end = start + int(rng.integers(0, 2500))  # some cross one or two window edges
        rec = (int(rng.integers(0, 8)), queued, start, end, bool(rng.random() < 0.1))
        records.append(rec)
        bulk.pending.append(rec)
        if rng.random() < 0.001:
            bulk.fold()
    assert bulk.snapshot(2 * 10**6) == naive.bus_stats(records, 1000, 2 * 10**6)


@pytest.mark.parametrize("timing", [CanTiming(1_000_000),
                                    BackplaneTiming(word16_ns=360, frame_overhead_ns=720)])
def test_medium_stats_count_every_frame_across_folds(timing):
    # more frames than one fold batch, with snapshots in between: the medium keeps appending to
    # the collector's pending list through every fold (planned and arbitration paths)
    from rtemu.bus.stats import FOLD_EVERY

    n = FOLD_EVERY + 700
    with Medium(timing, channel="fold-stats") as m:
        a = m.bus("A")
        for i in range(n):
            a.send(_msg(0x10 + i % 3, 2))
            if i == 100:
                assert m.advance_until_idle() == 101
                assert m.stats().frames == 101
        m.advance_until_idle()
        got = m.stats()
    assert got.frames == n
    assert sum(s.count for s in got.per_id.values()) == n


def test_taps_get_what_listeners_get_first_and_without_the_record():
    # faults on, so dropped frames and retransmissions show up in both
    with Medium(CanTiming(1_000_000), channel="taps", seed=3, drop_prob=0.3,
                error_prob=0.2) as m:
        order: list[str] = []
        heard: list[tuple] = []
        tapped: list[tuple] = []
        m.add_listener(lambda d: (order.append("listener"), heard.append(
            (d.msg, d.sender, d.queued_ns, d.start_ns, d.end_ns, d.attempts, d.dropped))))
        m.add_tap(lambda *fields: (order.append("tap"), tapped.append(fields)))
        a = m.bus("a")
        for k in range(40):
            m.advance(k * 300 * US)
            a.send(_msg(0x10 + k % 5, k % 9))
        m.advance_until_idle()
    assert tapped == heard and len(heard) == 40
    assert any(f[6] for f in heard) and any(f[5] > 1 for f in heard)
    assert order == ["tap", "listener"] * 40


@pytest.mark.parametrize("timing", [CanTiming(1_000_000), BackplaneTiming(360, 720)])
def test_journal_holds_what_listeners_get_in_batches(timing):
    # faults on (bit errors where the timing arbitrates by identifier): the journal's records
    # are the listeners' deliveries, in order, handed over every `every` frames, at flush()
    # and at close(); a receiver changing its message changes no record
    fields = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "is_fd",
              "bitrate_switch", "error_state_indicator", "dlc")
    faults = {"error_prob": 0.2} if timing.arbitration == "id" else {}
    m = Medium(timing, channel="journal", seed=3, drop_prob=0.3, **faults)
    heard, batches = [], []
    m.add_listener(lambda d: heard.append((tuple(getattr(d.msg, f) for f in fields),
                                           bytes(d.msg.data), d.sender, d.queued_ns,
                                           d.start_ns, d.end_ns, d.attempts, d.dropped)))
    m.add_journal(batches.append, every=7)
    a, rx = m.bus("a"), m.bus("rx")
    for k in range(40):
        m.advance(k * 300 * US)
        a.send(_msg(0x10 + k % 5, k % 9))
        for msg in iter(lambda: rx.recv(0), None):
            msg.data[:] = b"\xff" * len(msg.data)
            msg.arbitration_id = 0x7FF
    m.advance(40 * 300 * US)
    assert [len(b) for b in batches] == [7] * (len(heard) // 7)
    m.flush()
    assert sum(map(len, batches)) == len(heard)
    m.advance_until_idle()
    m.close()
    records = [r for b in batches for r in b]
    assert records == heard and len(records) == 40
    assert any(r[7] for r in records) and (not faults or any(r[6] > 1 for r in records))


@pytest.mark.parametrize("timing", [CanTiming(1_000_000), BackplaneTiming(360, 720)])
def test_listener_may_flush_a_node_during_delivery(timing):
    # a listener that flushes the sender's queue when its first frame arrives: the frames
    # still queued are discarded at once, also from the advance that is delivering
    with Medium(timing, channel="flush-in-listener") as m:
        a, b, rx = m.bus("a"), m.bus("b"), m.bus("rx")
        m.add_listener(lambda d: a.flush_tx_buffer() if d.msg.arbitration_id == 0x10 else None)
        a.send(_msg(0x10, 2))
        a.send(_msg(0x11, 2))
        b.send(_msg(0x12, 2))
        a.send(_msg(0x13, 2))
        m.advance(10**6)
        assert [x.arbitration_id for x in _drain(rx)] == [0x10, 0x12]
        assert m.next_completion_ns() is None
