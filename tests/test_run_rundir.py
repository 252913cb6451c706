"""The run directory's trace writer: the one-step span writers write what span() writes."""

from __future__ import annotations

from rtemu.report.rundir import TraceWriter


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
