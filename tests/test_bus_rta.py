"""Response-time analysis: hand example, Davis et al.'s counterexample, simulation never beats
the bound, unbounded at U >= 1, the built-in layouts, bad input."""

from __future__ import annotations

import can
import pytest

from rtemu.bus import CanTiming, IdealTiming, Medium, RtaFrame, response_times, utilisation
from rtemu.bus.layouts import layout_frames
from rtemu.bus.rta import analyse
from rtemu.errors import InputError

US = 1000
T1M = CanTiming(1_000_000)


def test_three_equal_frames_by_hand():
    frames = [RtaFrame(n, i, 8, 1000 * US) for i, n in ((1, "A"), (2, "B"), (3, "C"))]
    got = {r.frame.name: r for r in response_times(frames, T1M)}
    assert (got["A"].blocking_ns, got["A"].response_ns) == (135 * US, 270 * US)
    assert got["B"].response_ns == 405 * US
    assert (got["C"].blocking_ns, got["C"].response_ns) == (0, 405 * US)
    assert all(r.schedulable and r.instances == 1 for r in got.values())


def test_davis_counterexample_needs_the_second_instance():
    # Davis et al. 2007 section 3: C = 1 for A, B, C; T = 2.5, 3.5, 3.5 (here in us, bit time
    # 1 ns). The original analysis (q = 0 only) gives R_C = 3; the busy period holds two
    # instances of C and the second responds in 3.5.
    frames = [RtaFrame("A", 1, 0, 2500), RtaFrame("B", 2, 0, 3500), RtaFrame("C", 3, 0, 3500)]
    got = analyse(frames, [1000, 1000, 1000], tau_ns=1)
    c = got[2]
    assert c.instances == 2
    assert c.response_ns == 3500 and c.schedulable
    assert got[0].response_ns == 2000


def test_jitter_adds_to_the_response():
    base = [RtaFrame("A", 1, 8, 1000 * US), RtaFrame("B", 2, 8, 1000 * US)]
    jittered = [RtaFrame("A", 1, 8, 1000 * US, jitter_ns=50 * US),
                RtaFrame("B", 2, 8, 1000 * US, jitter_ns=30 * US)]
    r0 = response_times(base, T1M)
    r1 = response_times(jittered, T1M)
    assert r1[1].response_ns == r0[1].response_ns + 30 * US
    assert r1[0].response_ns == r0[0].response_ns + 50 * US


def _random_set(rng, n):
    while True:
        frames = []
        ids = rng.permutation(0x7FF)[:n]
        for k in range(n):
            period = int(rng.integers(4, 40)) * 100 * US
            frames.append(RtaFrame(f"m{k}", int(ids[k]), int(rng.integers(0, 9)), period,
                                   jitter_ns=int(rng.integers(0, 3)) * 20 * US))
        if utilisation(frames, T1M) < 0.95:
            return frames


def _simulate(frames, rng, horizon_ns, channel, phases):
    """Release every message periodically (phase + k T), queue it after a random jitter, and
    return the worst observed response (completion - nominal release) per message."""
    events = []
    for f, phase in zip(frames, phases, strict=True):
        t = phase
        while t < horizon_ns:
            events.append((t + int(rng.integers(0, f.jitter_ns + 1)), t, f))
            t += f.period_ns
    events.sort(key=lambda e: (e[0], e[2].arbitration_id))
    nominal: dict[int, list[int]] = {f.arbitration_id: [] for f in frames}
    worst: dict[str, int] = {f.name: 0 for f in frames}
    names = {f.arbitration_id: f.name for f in frames}

    def record(d):
        release = nominal[d.msg.arbitration_id].pop(0)
        name = names[d.msg.arbitration_id]
        worst[name] = max(worst[name], d.end_ns - release)

    with Medium(T1M, channel=channel) as m:
        m.add_listener(record)
        nodes = [m.bus(f"n{k}") for k in range(3)]
        for queue_t, release, f in events:
            m.advance(queue_t)
            nominal[f.arbitration_id].append(release)
            nodes[f.arbitration_id % 3].send(can.Message(
                arbitration_id=f.arbitration_id, is_extended_id=False, data=bytes(f.n_bytes)))
        m.advance_until_idle()
    return worst


@pytest.mark.parametrize("seed", range(8))
def test_simulated_worst_never_exceeds_the_bound(seed):
    import numpy as np

    rng = np.random.default_rng(1000 + seed)
    frames = _random_set(rng, int(rng.integers(4, 9)))
    bound = {r.frame.name: r.response_ns for r in response_times(frames, T1M)}
    # critical instant (all in phase) and random phases
    phase_sets = [[0] * len(frames),
                  [int(rng.integers(0, f.period_ns)) for f in frames]]
    for k, phases in enumerate(phase_sets):
        observed = _simulate(frames, rng, 30_000 * US, f"rta-{seed}-{k}", phases)
        for name, worst in observed.items():
            assert bound[name] is not None
            assert worst <= bound[name], (name, worst, bound[name])
            assert worst > 0


def test_utilisation_at_or_above_one_is_unbounded():
    # 8 frames of 135 us every 1080 us: U = 1 exactly, and every frame from the 8th on is lost
    frames = [RtaFrame(f"m{k}", k + 1, 8, 1080 * US) for k in range(9)]
    got = response_times(frames, T1M)
    assert [r.unbounded for r in got] == [False] * 7 + [True, True]
    assert not got[7].schedulable and got[7].utilisation == pytest.approx(1.0)
    assert utilisation(frames, T1M) == pytest.approx(9 / 8)


def test_builtin_layouts():
    three = layout_frames("3joint")
    six = layout_frames("6joint")
    assert utilisation(three, T1M) == pytest.approx(0.84375)
    assert utilisation(six, T1M) == pytest.approx(1.57875)
    assert all(r.schedulable for r in response_times(three, T1M))
    six_results = response_times(six, T1M)
    assert any(r.unbounded for r in six_results)


@pytest.mark.parametrize(
    ("frames", "timing", "match"),
    [
        ([RtaFrame("x", 1, 9, 1000)], T1M, "n_bytes"),
        ([RtaFrame("x", 1, 8, 0)], T1M, "period_ns"),
        ([RtaFrame("x", 1, 8, 100, jitter_ns=-1)], T1M, "jitter_ns"),
        ([RtaFrame("x", 1, 8, 100, deadline_ns=0)], T1M, "deadline_ns"),
        ([RtaFrame("x", 1, 8, 100), RtaFrame("y", 1, 2, 100)], T1M, "share identifier"),
        ([RtaFrame("x", 1, 8, 100)], IdealTiming(), "classic CAN or CAN FD"),
        ([RtaFrame("x", 1, 12, 100)], T1M, "n_bytes"),
        ([RtaFrame("x", 1, 13, 100, fd=True)], T1M, "CAN FD frame carries"),
        ([RtaFrame("x", 1, 12, 100, fd=True)], T1M, "needs a CAN FD timing"),
        ([("x", 1, 8, 100)], T1M, "RtaFrame"),
    ],
)
def test_bad_frame_sets(frames, timing, match):
    with pytest.raises(InputError, match=match):
        response_times(frames, timing)


def test_unknown_layout():
    with pytest.raises(InputError, match="layout"):
        layout_frames("9joint")
