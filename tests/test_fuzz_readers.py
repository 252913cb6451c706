"""Fuzz every reader over real logs and run directories, randomly truncated and corrupted:
`rtemu log`, `rtemu report`, `rtemu bus stats|decode|replay` and the functions behind them
either read what is there or fail with one line naming the file; never a traceback, never
an internal error (issue 13)."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import warnings
from pathlib import Path

import pytest
from fuzz_support import Tally, fuzz_settings, one_line_error
from hypothesis import given
from hypothesis import strategies as st

from rtemu.cli import main
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, with_overrides

RUN_FILES = ("summary.json", "misses.jsonl", "jobs.csv", "trace.json", "frames.log")
LOG_SUFFIXES = (".log", ".asc", ".blf", ".csv")


@pytest.fixture(scope="module")
def originals(tmp_path_factory) -> Path:
    """Real outputs: a run that meets, one that misses (misses.jsonl has records), and the
    frame log in every format rtemu writes."""
    root = tmp_path_factory.mktemp("fuzz-originals")
    Emulation(with_overrides(load_scenario("paper-1ms"), duration_s=0.05),
              out=root / "meets").run()
    Emulation(with_overrides(load_scenario("host-only"), duration_s=0.05),
              out=root / "misses").run()
    text = load_scenario("paper-1ms").path.read_text()
    for suffix in LOG_SUFFIXES[1:]:
        path = root / f"s{suffix}.toml"
        path.write_text(text.replace('log = "frames.log"', f'log = "frames{suffix}"'))
        Emulation(with_overrides(load_scenario(path), duration_s=0.02),
                  out=root / f"log{suffix}").run()
    return root


def _corrupt(data: bytes, draw, text: bool) -> bytes:
    how = draw(st.sampled_from(["cut", "flip", "line", "drop", "field", "empty"]
                               if text else ["cut", "flip", "empty"]))
    if how == "empty" or not data:
        return b""
    if how == "cut":
        return data[: draw(st.integers(0, len(data) - 1))]
    if how == "flip":
        b = bytearray(data)
        for _ in range(draw(st.integers(1, 6))):
            b[draw(st.integers(0, len(b) - 1))] = draw(st.integers(0, 255))
        return bytes(b)
    lines = data.split(b"\n")
    k = draw(st.integers(0, len(lines) - 1))
    if how == "drop":
        del lines[k]
    elif how == "line":
        lines.insert(k, draw(st.binary(max_size=30) | st.sampled_from(
            [b"", b"{}", b"[]", b"null", b"1,2,3", b"(1.0) x 123#", b'{"cycle": "x"}',
             b",,,,,,,,,,", b"(nan) vcan0 7FF#00 R", b"(1e300) vcan0 123#0011 R"])))
    else:  # one field of a line replaced by a random token
        sep = b"," if b"," in lines[k] else b" "
        parts = lines[k].split(sep)
        parts[draw(st.integers(0, len(parts) - 1))] = draw(st.sampled_from(
            [b"", b"x", b"-1", b"1e999", b"null", b'"', b"NaN", b"99999999999999999999999",
             b"true", b"{", b"0x10"]))
        lines[k] = sep.join(parts)
    return b"\n".join(lines)


_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=6),
                     lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c,
                                                                         max_size=3),
                     max_leaves=4)


def _mutate_summary(data: bytes, draw) -> bytes:
    doc = json.loads(data)
    node = doc
    for _ in range(draw(st.integers(0, 2))):
        subs = [k for k, v in node.items() if isinstance(v, dict) and v]
        if not subs:
            break
        node = node[draw(st.sampled_from(sorted(subs)))]
    key = draw(st.sampled_from(sorted(node)))
    if draw(st.booleans()):
        del node[key]
    else:
        node[key] = draw(_JSON)
    return json.dumps(doc).encode()


def _mutate_record(data: bytes, draw) -> bytes:
    """One JSON line of misses.jsonl with one key set to a random JSON value or deleted."""
    lines = data.split(b"\n")
    full = [i for i, ln in enumerate(lines) if ln.strip()]
    if not full:
        return data
    k = draw(st.sampled_from(full))
    rec = json.loads(lines[k])
    key = draw(st.sampled_from(sorted(rec)))
    if draw(st.integers(0, 3)) == 0:
        del rec[key]
    else:
        rec[key] = draw(_JSON)
    lines[k] = json.dumps(rec).encode()
    return b"\n".join(lines)


def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _check(tally: Tally, argv: list[str], path: Path, accept: tuple[int, ...] = (0,)) -> None:
    code, _, err = _cli(argv)
    assert code in (*accept, 1), f"{argv}: exit {code}: {err}"
    if code == 1:
        line = one_line_error(err, prefix=f"rtemu {argv[0]}")
        assert str(path) in line or path.name in line, line
        tally.outcome(f"{' '.join(argv[:2]) if argv[0] == 'bus' else argv[0]} rejected")
    else:
        tally.outcome(f"{' '.join(argv[:2]) if argv[0] == 'bus' else argv[0]} read")


def test_fuzz_run_directory_readers(originals: Path, tmp_path_factory) -> None:
    tally = Tally("run-directory readers")
    work = tmp_path_factory.mktemp("fuzz-rundir")

    @fuzz_settings(60)
    @given(st.data())
    def one(data: st.DataObject) -> None:
        source = originals / data.draw(st.sampled_from(["meets", "misses"]))
        run = work / "run"
        shutil.rmtree(run, ignore_errors=True)
        shutil.copytree(source, run)
        for _ in range(data.draw(st.integers(1, 2))):
            name = data.draw(st.sampled_from(RUN_FILES))
            path = run / name
            if data.draw(st.integers(0, 9)) == 0:
                path.unlink(missing_ok=True)
                continue
            raw = path.read_bytes() if path.exists() else b""
            structured = {"summary.json": _mutate_summary, "misses.jsonl": _mutate_record}
            if name in structured and raw.strip() and data.draw(st.booleans()):
                try:
                    raw = structured[name](raw, data.draw)
                except (ValueError, AttributeError, TypeError):
                    pass
            else:
                raw = _corrupt(raw, data.draw, text=True)
            path.write_bytes(raw)
        tally.input(*(p.read_bytes() if p.exists() else b"-" for p in
                      (run / n for n in RUN_FILES)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _check(tally, ["log", "summary", str(run)], run)
            _check(tally, ["log", "misses", str(run), "--limit", "0"], run)
            if data.draw(st.integers(0, 9)) == 0:  # drawing the figures is the slow part
                _check(tally, ["report", str(run), "--out", str(work / "r.html")], run)

    one()
    tally.report()
    assert len(tally.seen) >= fuzz_settings(60).max_examples // 2


def test_fuzz_frame_log_readers(originals: Path, tmp_path_factory) -> None:
    tally = Tally("frame-log readers")
    work = tmp_path_factory.mktemp("fuzz-logs")
    logs = [originals / "meets" / "frames.log"] + [
        originals / f"log{s}" / f"frames{s}" for s in LOG_SUFFIXES[1:]]

    @fuzz_settings(60)
    @given(st.data())
    def one(data: st.DataObject) -> None:
        source = data.draw(st.sampled_from(logs))
        raw = source.read_bytes()
        for _ in range(data.draw(st.integers(1, 2))):
            raw = _corrupt(raw, data.draw, text=source.suffix != ".blf")
        path = work / source.name
        path.write_bytes(raw)
        tally.input(source.suffix, raw)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _check(tally, ["bus", "stats", str(path)], path)
            _check(tally, ["bus", "decode", str(path), "--skip-unknown"], path)
            if data.draw(st.integers(0, 3)) == 0:
                _check(tally, ["bus", "replay", str(path), "--interface", "virtual",
                               "--channel", "fuzz-replay"], path)

    one()
    tally.report()
    assert len(tally.seen) >= fuzz_settings(60).max_examples // 2
