"""The run directory's writers: the one-step span writers write what span() writes; flush()
puts every record so far on disk."""

from __future__ import annotations

import json

from naive import writers as naive

from rtemu.report.rundir import RunDirectory, TraceWriter


def test_frame_and_job_spans_same_text_as_span(tmp_path, rng):
    got = TraceWriter(tmp_path / "got.json", ["host", "dsp1", "bus"])
    expected = TraceWriter(tmp_path / "expected.json", ["host", "dsp1", "bus"])
    for _ in range(500):
        start = int(rng.integers(0, 10**12))
        end = start + int(rng.choice([0, 1, 999, 1000, 1500, int(rng.integers(10**7))]))
        a, b, c, d = (int(x) for x in rng.integers(0, 10**6, 4))
        if rng.random() < 0.5:
            name, sender = ["SYNC", "ENC_A", "?"][int(rng.integers(3))], ["plant", "host"][a % 2]
            dropped = bool(b % 2)
            got.frame_span(name, sender, start, end, c, d, dropped)
            expected.span("bus", name, start, end,
                          f'{{"sender":"{sender}","queued_ns":{c},"attempts":{d},'
                          f'"dropped":{"true" if dropped else "false"}}}')
        else:
            track, task, ops = ["host", "dsp1"][a % 2], ["host", "j1"][b % 2], (a, b, c, d, 0)
            got.job_span(track, task, start, end, c, d, ops)
            expected.span(track, task, start, end,
                          f'{{"cycle":{c},"release_ns":{d},'
                          f'"mul":{ops[0]},"add":{ops[1]},"div":{ops[2]}}}')
    got.close()
    expected.close()
    assert (tmp_path / "got.json").read_text() == (tmp_path / "expected.json").read_text()


def test_flush_puts_every_record_on_disk(tmp_path):
    # what the engine relies on at each progress step: after flush() the files hold every
    # record so far, as the per-record writers wrote them
    got = RunDirectory(tmp_path / "got", tracks=["host", "dsp1", "bus"])
    expected = naive.RunDirectory(tmp_path / "expected", tracks=["host", "dsp1", "bus"])
    miss = {"cycle": 3, "node": "dsp1", "task": "j1", "cause": "bus", "lateness_ns": 500}
    for w in (got, expected):
        for k in range(30):
            t = k * 1_000_000
            w.job("dsp1", "j1", k, 1, t, t + 70_000, t + 90_500, (10, 20, 1), 20_500)
            w.trace.job_span("dsp1", "j1", t + 70_000, t + 90_500, k, t, (10, 20, 1))
            w.trace.frame_span("SYNC", "host", t, t + 65_000, t, 1, k == 7)
            if k == 3:
                w.miss(miss)
                w.trace.instant("dsp1", "miss j1 (bus)", t + 90_500, miss)
        w.flush()
    for name in ("jobs.csv", "misses.jsonl", "trace.json"):
        assert (tmp_path / "got" / name).read_bytes() == (tmp_path / "expected" / name).read_bytes()
    events = json.loads((tmp_path / "got" / "trace.json").read_text() + "\n]")
    assert [e["ph"] for e in events].count("X") == 60
    got.close()
    got.close()  # safe twice
    got.flush()  # and a flush after close does nothing
    expected.close()
    assert json.loads((tmp_path / "got" / "trace.json").read_text()) == events


def test_trace_frame_tap_writes_what_frame_span_writes(tmp_path) -> None:
    import can

    frames = [(0x20, "plant", 3_000, 3_000, 5_520, 1, False), (0x10, "host", 0, 5_520, 6_040, 2,
              False), (0x7FF, "dsp1", 9, 10_000, 10_999, 1, True)]
    names = {0x20: "ENC_A", 0x10: "SYNC"}
    by_span = TraceWriter(tmp_path / "span.json", ["plant", "host", "dsp1", "bus"])
    by_tap = TraceWriter(tmp_path / "tap.json", ["plant", "host", "dsp1", "bus"])
    by_tap.bus_names = names
    for ident, sender, queued, start, end, attempts, dropped in frames:
        by_span.frame_span(names.get(ident, "?"), sender, start, end, queued, attempts, dropped)
        msg = can.Message(arbitration_id=ident, is_extended_id=False, data=b"\x01")
        by_tap.frame_tap(msg, sender, queued, start, end, attempts, dropped)
    by_span.close()
    by_tap.close()
    got, expected = (tmp_path / "tap.json").read_bytes(), (tmp_path / "span.json").read_bytes()
    assert got == expected and b'"name":"?"' in got
    json.loads(got)


def test_trace_frame_tap_names_follow_a_new_bus_names(tmp_path) -> None:
    # frame_tap keeps each identifier's template once named; assigning bus_names renames
    import can

    trace = TraceWriter(tmp_path / "t.json", ["host", "bus"])
    msg = can.Message(arbitration_id=0x10, is_extended_id=False)
    trace.frame_tap(msg, "host", 0, 0, 1000, 1, False)
    trace.bus_names = {0x10: "SYNC"}
    trace.frame_tap(msg, "host", 0, 1000, 2000, 1, False)
    trace.frame_span("SYNC", "host", 2000, 3000, 0, 1, False)
    trace.bus_names = {0x10: "RENAMED"}
    trace.frame_tap(msg, "host", 0, 3000, 4000, 1, False)
    trace.close()
    names = [e["name"] for e in json.loads((tmp_path / "t.json").read_text()) if e["ph"] == "X"]
    assert names == ["?", "SYNC", "SYNC", "RENAMED"]
