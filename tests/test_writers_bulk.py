"""The bulk writers (trace.json, jobs.csv, frames.log) against per-record formatting, byte for
byte: any values, any interleaving of records, flushes and literal events, and interruptions."""

from __future__ import annotations

import json
from types import SimpleNamespace

import can
import numpy as np
import pytest
from conftest import NOJIT, run_nojit
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import writers as naive

from rtemu.bus import Medium
from rtemu.bus.log import FrameLog
from rtemu.report import _format
from rtemu.report.rundir import BUFFER_VALUES, RunDirectory, TraceWriter

TRACKS = ["host", "dsp1", "bus"]
I64 = (1 << 63) - 1
# The `nojit` tests also run, compiled, in the ordinary suite; the driver runs them again with
# the JIT off (the formatter's kernels as plain Python), with fewer examples.
EXAMPLES = 30 if NOJIT else 300


@pytest.mark.skipif(NOJIT, reason="this is the driver")
def test_formatter_kernels_without_jit() -> None:
    got = run_nojit(__file__)
    assert got.returncode == 0, got.stdout + got.stderr
    assert "4 passed" in got.stdout, got.stdout


@pytest.mark.nojit
def test_jit_state_is_as_the_environment_says() -> None:
    import numba

    assert bool(numba.config.DISABLE_JIT) == NOJIT
    assert hasattr(_format._render, "py_func") != NOJIT

# nanoseconds: edges of the compiled path (0, half microseconds, the exact-integer bound),
# realistic stamps, and anything int64 holds (huge ones go through Python)
ns = st.one_of(
    st.sampled_from([0, 1, 499, 500, 501, 999, 1000, 1500, 2500, 10**12 + 500,
                     _format.SAFE_US3 - 1, _format.SAFE_US3, 1 << 53, (1 << 53) + 1, I64]),
    st.integers(0, 10**10).map(lambda k: 500 + 1000 * k),
    st.integers(0, 10**12),
    st.integers(-10**6, 10**6),
    st.integers(-_format.SAFE_US3, _format.SAFE_US3),
    st.integers(-I64 - 1, I64),
)
small = st.one_of(st.integers(0, 10**6), st.integers(-I64 - 1, I64))
names = st.sampled_from(["SYNC", "ENC_A", "?", "VOLT_J1", "naïve \"quoted\""])
senders = st.sampled_from(["plant", "host", "dsp1"])
tracks = st.sampled_from(TRACKS)

trace_ops = st.one_of(
    st.tuples(st.just("frame_span"), names, senders, ns, ns, small, small, st.booleans()),
    st.tuples(st.just("job_span"), tracks, st.sampled_from(["host", "j1", "j2"]), ns, ns,
              small, small, st.tuples(small, small, small, small, small)),
    st.tuples(st.just("span"), tracks, names, ns, ns, st.just('{"k":1}')),
    st.tuples(st.just("instant"), tracks, st.just("miss j1 (bus)"), ns,
              st.fixed_dictionaries({"cycle": small})),
    st.tuples(st.just("flush")),
)


def _trace_pair(tmp_path):
    return (TraceWriter(tmp_path / "got.json", TRACKS),
            naive.TraceWriter(tmp_path / "expected.json", TRACKS))


@pytest.mark.nojit
@settings(max_examples=EXAMPLES, deadline=None)
@given(ops=st.lists(trace_ops, max_size=40))
def test_trace_same_bytes_as_per_record(tmp_path_factory, ops):
    tmp_path = tmp_path_factory.mktemp("trace")
    got, expected = _trace_pair(tmp_path)
    for name, *args in ops:
        getattr(got, name)(*args)
        getattr(expected, name)(*args)
        if name == "flush":  # a flush puts everything so far on disk
            assert ((tmp_path / "got.json").read_bytes()
                    == (tmp_path / "expected.json").read_bytes())
    got.close()
    expected.close()
    assert (tmp_path / "got.json").read_bytes() == (tmp_path / "expected.json").read_bytes()


@pytest.mark.parametrize(("field", "value"), [
    ("start_ns", 1.5), ("start_ns", 2.0), ("start_ns", 1 << 63), ("start_ns", -(1 << 63) - 1),
    ("start_ns", np.int64(7)), ("queued_ns", 1.5), ("queued_ns", 2.0), ("queued_ns", 1 << 63),
    ("queued_ns", "7"), ("queued_ns", None), ("attempts", -(1 << 63)),
])
def test_trace_values_that_are_not_int64_take_the_python_path(tmp_path, field, value):
    got, expected = _trace_pair(tmp_path)
    frame = {"name": "SYNC", "sender": "host", "start_ns": 0, "end_ns": 65_000,
             "queued_ns": 0, "attempts": 1, "dropped": False, field: value}
    for w in (got, expected):
        w.job_span("dsp1", "j1", 1000, 2500, 3, 0, (1, 2, 3))
        w.frame_span(**frame)
        w.instant("bus", "miss", 5, {})
        w.close()
    assert (tmp_path / "got.json").read_bytes() == (tmp_path / "expected.json").read_bytes()


@pytest.mark.parametrize(("field", "value"), [
    ("cycle", 1.5), ("release_ns", 2.0), ("start_ns", 1 << 63), ("finish_ns", -(1 << 63) - 1),
    ("cost_ns", np.int64(7)), ("cost_ns", 0.5), ("ops", (1, 2.5, 3, 4, 5)), ("ops", (1, 2, 3)),
])
def test_job_values_that_are_not_int64_take_the_python_path(tmp_path, field, value):
    # one value off the packed path sends that job through Python in both files, in order
    got = RunDirectory(tmp_path / "got", tracks=TRACKS)
    expected = naive.RunDirectory(tmp_path / "expected", tracks=TRACKS)
    job = {"node": "dsp1", "task": "j1", "cycle": 3, "joint": 1, "release_ns": 0,
           "start_ns": 1000, "finish_ns": 2500, "ops": (1, 2, 3, 4, 5), "cost_ns": 1500,
           field: value}
    for w in (got, expected):
        w.job_done(**{**job, "cycle": 2})
        w.job_done(**job)
        w.job(**job)
        w.trace.frame_span("SYNC", "host", 0, 65_000, 0, 1, False)
        w.job_done(**{**job, "cycle": 4})
        w.close()
    for name in ("jobs.csv", "trace.json"):
        assert (tmp_path / "got" / name).read_bytes() == (tmp_path / "expected" / name).read_bytes()


job_rows = st.tuples(st.sampled_from(["host", "dsp1"]), st.sampled_from(["host", "j1"]), small,
                     st.sampled_from([None, 0, 1, 6]), ns, ns, ns,
                     st.tuples(small, small, small, small, small), small)


@pytest.mark.nojit
@settings(max_examples=EXAMPLES, deadline=None)
@given(rows=st.lists(st.one_of(st.tuples(st.sampled_from(["job", "job_done"]), job_rows),
                               st.just("flush")), max_size=40))
def test_jobs_csv_same_bytes_as_per_record(tmp_path_factory, rows):
    # job_done (jobs.csv and the trace, one capture) writes what job and job_span write
    tmp_path = tmp_path_factory.mktemp("jobs")
    got = RunDirectory(tmp_path / "got", tracks=TRACKS)
    expected = naive.RunDirectory(tmp_path / "expected", tracks=TRACKS)
    for row in rows:
        for w in (got, expected):
            if row == "flush":
                w.flush()
            else:
                getattr(w, row[0])(*row[1])
    got.close()
    expected.close()
    for name in ("jobs.csv", "trace.json", "misses.jsonl"):
        assert (tmp_path / "got" / name).read_bytes() == (tmp_path / "expected" / name).read_bytes()


# candump stamps: half microseconds (where integer rounding and "%f" may differ), the floor
# rule (stamps below the first), None, signed zeros, non-finite, huge, negative
stamps = st.one_of(
    st.integers(0, 10**12).map(lambda n: n / 1e9),
    st.integers(0, 10**9).map(lambda k: (500 + 1000 * k) / 1e9),
    st.sampled_from([None, 0.0, -0.0, 0.0078125, 5e-7, 1.5e-6, 999_999.9999995, 1e6, 3e9,
                     float("inf"), float("-inf"), float("nan"), -1e-7, 7]),
    st.floats(-10.0, 2e6),
)


@st.composite
def messages(draw):
    fd = draw(st.booleans())
    ext = draw(st.booleans())
    remote = not fd and draw(st.integers(0, 9)) == 0
    n = draw(st.sampled_from([0, 1, 8, 12, 64] if fd else [0, 1, 8]))
    return can.Message(
        arbitration_id=draw(st.integers(0, (1 << 29 if ext else 1 << 11) - 1)),
        is_extended_id=ext, data=draw(st.binary(min_size=n, max_size=n)), is_fd=fd,
        bitrate_switch=fd and draw(st.booleans()),
        error_state_indicator=fd and draw(st.booleans()),
        is_rx=draw(st.booleans()), is_error_frame=draw(st.integers(0, 19)) == 0,
        is_remote_frame=remote, check=False,
        channel=draw(st.sampled_from([None, "rtemu0", 0, "1", "vcan2"])),
        timestamp=draw(stamps))


@pytest.mark.nojit
@settings(max_examples=EXAMPLES, deadline=None)
@given(frames=st.lists(st.one_of(messages(), st.just("flush")), max_size=40),
       flush_every=st.sampled_from([1, 3, 256]))
def test_candump_same_bytes_as_python_can(tmp_path_factory, frames, flush_every):
    tmp_path = tmp_path_factory.mktemp("candump")
    got = FrameLog(tmp_path / "got.log", channel="rtemu0", flush_every=flush_every)
    expected = can.CanutilsLogWriter(str(tmp_path / "expected.log"), channel="rtemu0")
    for msg in frames:
        if msg == "flush":
            got.flush()
            expected.file.flush()
            assert (tmp_path / "got.log").read_bytes() == (tmp_path / "expected.log").read_bytes()
        else:
            got(SimpleNamespace(msg=msg, dropped=False))
            expected.on_message_received(msg)
    got.close()
    expected.stop()
    assert (tmp_path / "got.log").read_bytes() == (tmp_path / "expected.log").read_bytes()
    assert got.frames_written == sum(1 for m in frames if m != "flush")


@pytest.mark.parametrize(("end_ns", "stamp"), [
    (500, "0.000000"),  # the double below the half microsecond: "%f" rounds down
    (1_500, "0.000002"), (2_500, "0.000003"), (65_000, "0.000065"), (999_999_999_500, None),
])
def test_candump_half_microseconds_as_python_formats_them(tmp_path, end_ns, stamp):
    expected = f"{end_ns / 1e9:f}"
    if stamp is not None:
        assert expected == stamp
    log = FrameLog(tmp_path / "f.log")
    msg = can.Message(arbitration_id=1, is_extended_id=False, timestamp=end_ns / 1e9)
    log(SimpleNamespace(msg=msg, dropped=False))
    log.close()
    assert (tmp_path / "f.log").read_text() == f"({expected}) rtemu0 001# R\n"


def test_candump_payload_is_read_when_delivered(tmp_path):
    # a sender may reuse its Message (python-can allows it): the line is the one delivered
    log = FrameLog(tmp_path / "f.log")
    msg = can.Message(arbitration_id=0x10, is_extended_id=False, data=[1, 2], timestamp=1.0)
    log(SimpleNamespace(msg=msg, dropped=False))
    msg.data[0] = 0xAB
    msg.timestamp = 2.0
    log(SimpleNamespace(msg=msg, dropped=True))  # dropped frames are not logged
    log(SimpleNamespace(msg=msg, dropped=False))
    log.close()
    assert (tmp_path / "f.log").read_text() == (
        "(1.000000) rtemu0 010#0102 R\n(2.000000) rtemu0 010#AB02 R\n")


def test_candump_written_out_every_flush_every_frames(tmp_path):
    log = FrameLog(tmp_path / "f.log", flush_every=3)
    for k in range(7):
        log(SimpleNamespace(msg=can.Message(arbitration_id=k, is_extended_id=False,
                                            timestamp=k * 1e-3), dropped=False))
        on_disk = (tmp_path / "f.log").read_text().count("\n")
        assert on_disk == 3 * ((k + 1) // 3)  # written at 3 and 6 frames, not in between
    assert log.frames_written == 7
    log.close()
    assert (tmp_path / "f.log").read_text().count("\n") == 7


def test_held_records_stay_bounded_without_flush(tmp_path):
    trace = TraceWriter(tmp_path / "t.json", TRACKS)
    rundir = RunDirectory(tmp_path / "run", tracks=TRACKS)
    for k in range(3 * BUFFER_VALUES // 5):
        trace.frame_span("SYNC", "host", k * 1000, k * 1000 + 65_000, 0, 1, False)
        rundir.job("dsp1", "j1", k, 1, k, k, k, (1, 2, 3), 5)
        assert len(trace._values) < 8 * BUFFER_VALUES  # int64 values, packed
        assert len(rundir._job_records.values) < 8 * BUFFER_VALUES
    trace.close()
    rundir.close()
    events = json.loads((tmp_path / "t.json").read_text())
    assert len(events) == 1 + 2 * len(TRACKS) + 3 * BUFFER_VALUES // 5


def test_interrupted_writers_leave_valid_files(tmp_path):
    # recorded so far: the progress flush put part on disk, close() (what the engine calls on
    # Ctrl-C, without a final flush) writes the rest and the closing bracket
    rundir = RunDirectory(tmp_path, tracks=TRACKS)
    log = FrameLog(tmp_path / "frames.log", flush_every=256)
    for k in range(250):
        t = k * 1_000_000
        rundir.trace.frame_span("SYNC", "host", t, t + 65_000, t, 1, False)
        log(SimpleNamespace(msg=can.Message(arbitration_id=0x10, is_extended_id=False,
                                            data=[k % 256], timestamp=(t + 65_000) / 1e9),
                            dropped=False))
        rundir.job_done("dsp1", "j1", k, 1, t, t + 70_000, t + 90_000, (10, 20, 1), 20_000)
        if k == 99:
            rundir.flush()
            # on disk now: a JSON array prefix of whole events, whole rows
            text = (tmp_path / "trace.json").read_text()
            assert len(json.loads(text + "\n]")) == 1 + 2 * len(TRACKS) + 200
            assert (tmp_path / "jobs.csv").read_text().count("\n") == 101
    rundir.close()
    log.close()
    events = json.loads((tmp_path / "trace.json").read_text())
    assert len(events) == 1 + 2 * len(TRACKS) + 500
    lines = (tmp_path / "frames.log").read_text().splitlines()
    assert len(lines) == 250 and all(line.endswith(" R") for line in lines)
    assert list(can.LogReader(str(tmp_path / "frames.log")))[-1].data == bytearray([249])
    rows = (tmp_path / "jobs.csv").read_text().splitlines()
    assert len(rows) == 251 and all(len(r.split(",")) == 11 for r in rows)


def test_interrupted_emulation_leaves_valid_files(tmp_path):
    # Ctrl-C in the middle of a run (raised from the progress callback): the engine closes
    # the writers without a final flush; every file is whole and a prefix of a full run's
    from rtemu.engine.run import Emulation
    from rtemu.errors import RunInterrupted
    from rtemu.scenario import load_scenario, with_overrides

    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.04)

    def stop(done, total):
        if done == 20:
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted):
        Emulation(s, out=tmp_path / "cut", progress=stop, progress_every=10).run()
    Emulation(s, out=tmp_path / "full").run()
    cut, full = tmp_path / "cut", tmp_path / "full"
    events = json.loads((cut / "trace.json").read_text())
    assert events == json.loads((full / "trace.json").read_text())[:len(events)]
    for name in ("frames.log", "jobs.csv"):
        text = (cut / name).read_text()
        assert text.endswith("\n") and text.count("\n") > 20
        assert (full / name).read_text().startswith(text)


@pytest.mark.parametrize("suffix", [".log", ".asc"])
def test_frames_after_close_are_ignored(tmp_path, suffix):
    log = FrameLog(tmp_path / f"f{suffix}")
    msg = can.Message(arbitration_id=1, is_extended_id=False, timestamp=1.0)
    log(SimpleNamespace(msg=msg, dropped=False))
    log.close()
    text = (tmp_path / f"f{suffix}").read_bytes()
    log(SimpleNamespace(msg=msg, dropped=False))
    log.flush()
    log.close()
    assert (tmp_path / f"f{suffix}").read_bytes() == text
    assert log.frames_written == 1


def test_candump_frames_held_stay_bounded_whatever_flush_every(tmp_path):
    from rtemu.bus.log import HOLD_FRAMES

    log = FrameLog(tmp_path / "f.log", flush_every=10**9)
    msg = can.Message(arbitration_id=1, is_extended_id=False, data=[1], timestamp=1.0)
    for _ in range(HOLD_FRAMES + 10):
        log(SimpleNamespace(msg=msg, dropped=False))
        assert log.frames_written - log._count < HOLD_FRAMES  # held, not yet written
    assert log.frames_written == HOLD_FRAMES + 10
    log.close()
    assert (tmp_path / "f.log").read_text().count("\n") == HOLD_FRAMES + 10


def _sent_frames(draw_msgs):
    # the messages() drawn for a medium: the medium stamps channel, time and direction itself;
    # an error frame or a remote frame keeps no payload
    out = []
    for msg in draw_msgs:
        msg.channel, msg.timestamp = None, 0.0
        if msg.is_remote_frame or msg.is_error_frame:
            msg.data = bytearray()
        out.append(msg)
    return out


@pytest.mark.parametrize("suffix", [".log", ".asc"])
@settings(max_examples=EXAMPLES, deadline=None)
@given(frames=st.lists(st.tuples(messages(), st.one_of(st.integers(0, 3000),
                                                       st.sampled_from([499, 500, 501]))),
                       max_size=30),
       flush_every=st.sampled_from([1, 3, 256]), drop=st.sampled_from([0.0, 0.3]))
def test_log_on_a_medium_same_bytes_as_python_can(tmp_path_factory, suffix, frames,
                                                   flush_every, drop):
    # log_to reads the medium's journal in batches; the file is what python-can's writer makes
    # of the frames the medium delivered (a listener's messages), dropped ones left out
    from rtemu.bus import IdealTiming

    tmp = tmp_path_factory.mktemp("journal")
    expected = can.Logger(str(tmp / f"expected{suffix}"),
                          **({"channel": "jl"} if suffix == ".log" else {}))
    with Medium(IdealTiming(), channel="jl", drop_prob=drop, seed=3) as m:
        m.log_to(tmp / f"got{suffix}", flush_every=flush_every)
        if suffix == ".asc":  # FrameLog anchors ASC times at emulated 0
            expected.log_event("rtemu emulated time origin", timestamp=0.0)
        m.add_listener(lambda d: None if d.dropped else expected.on_message_received(d.msg))
        node, t = m.bus("n"), 0
        for msg, gap in zip(_sent_frames([f[0] for f in frames]), [f[1] for f in frames],
                            strict=True):
            t += gap  # ns, half microseconds among them: where a printed stamp digit turns
            m.advance(t)
            node.send(msg)
        m.advance(t + 1_000)
    expected.stop()
    got, want = ((tmp / f"{n}{suffix}").read_text() for n in ("got", "expected"))
    if suffix == ".asc":  # the header's first line is the wall-clock date of creation
        got, want = got.partition("\n")[2], want.partition("\n")[2]
    assert got == want
