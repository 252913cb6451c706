"""Output choices of ``rtemu run`` (--trace, --frames, --jobs: all, misses, none) and the
check that the outputs fit the disk before a run starts."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import namedtuple

import pytest

from rtemu.report import outputs as outputs_mod
from rtemu.report.outputs import Outputs, estimate_bytes


def _run(tmp_path, *args: str, name: str = "run") -> tuple[subprocess.CompletedProcess, object]:
    out = tmp_path / name
    r = subprocess.run([sys.executable, "-m", "rtemu", "run", "--quiet", "--out", str(out),
                        *args], capture_output=True, text=True, timeout=300)
    return r, out


def test_none_writes_none_of_the_three(tmp_path) -> None:
    r, out = _run(tmp_path, "--duration", "0.05", "--trace", "none", "--frames", "none",
                  "--jobs", "none")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["misses.jsonl", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outputs"] == {"trace": "none", "frames": "none", "jobs": "none"}
    assert summary["verdict"] == "meets" and summary["cycles"] == 50
    rep = subprocess.run([sys.executable, "-m", "rtemu", "report", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert rep.returncode != 0 and "Traceback" not in rep.stderr
    assert "made with --trace none, --frames none, --jobs none" in rep.stderr


def test_each_choice_alone(tmp_path) -> None:
    r, out = _run(tmp_path, "--duration", "0.02", "--trace", "none")
    assert r.returncode == 0, r.stderr
    assert not (out / "trace.json").exists()
    assert (out / "jobs.csv").read_text().count("\n") > 20
    r, out = _run(tmp_path, "--duration", "0.02", "--jobs", "none", name="nojobs")
    assert r.returncode == 0, r.stderr
    assert not (out / "jobs.csv").exists()
    trace = json.loads((out / "trace.json").read_text())
    assert any(e.get("args", {}).get("cycle") == 3 for e in trace)  # job spans still there


def test_a_bad_choice_is_a_usage_error(tmp_path) -> None:
    r, out = _run(tmp_path, "--duration", "0.02", "--trace", "some")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--trace" in r.stderr and "'some'" in r.stderr
    assert not out.exists()


def test_outputs_that_do_not_fit_the_disk_are_refused_first(tmp_path, monkeypatch,
                                                             capsys) -> None:
    from rtemu.cli import main

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(outputs_mod.shutil, "disk_usage", lambda p: usage(10**9, 0, 10**6))
    out = tmp_path / "full"
    rc = main(["run", "--duration", "60", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc in (1, 2) and "\n" not in err and "Traceback" not in err  # 1: bad input
    assert f"--out {out}" in err and "1.0 MB free" in err and "trace" in err
    assert not out.exists()
    # with the trace and the frame log off, the rest would still not fit: still refused
    rc = main(["run", "--duration", "60", "--quiet", "--out", str(out), "--trace", "none",
               "--frames", "none"])
    assert rc in (1, 2) and "jobs" in capsys.readouterr().err
    # nothing per record: fits
    rc = main(["run", "--duration", "0.01", "--quiet", "--out", str(out), "--trace", "none",
               "--frames", "none", "--jobs", "none"])
    assert rc == 0


def test_estimate_is_at_least_what_a_run_writes(tmp_path) -> None:
    r, out = _run(tmp_path, "--duration", "0.3")
    assert r.returncode == 0, r.stderr
    est = estimate_bytes(Outputs(), 300, 3)
    assert est["trace"] >= (out / "trace.json").stat().st_size
    assert est["jobs"] >= (out / "jobs.csv").stat().st_size
    assert est["frames"] >= (out / "frames.log").stat().st_size


def test_choices_are_checked() -> None:
    with pytest.raises(ValueError, match="--frames: expected one of all, misses, none"):
        Outputs(frames="some")


def _sparse_misses(tmp_path):
    # CAN with lost frames now and then: a miss every few dozen cycles
    from rtemu.resources import scenario_dir

    text = (scenario_dir() / "can-1mbit.toml").read_text()
    text = text.replace("[bus]", "[bus]\ndrop_rate = 0.004", 1)
    text = text.replace('dbc = "', 'dbc = "' + str(scenario_dir()) + "/", 1)
    path = tmp_path / "lossy.toml"
    path.write_text(text)
    return path


def test_misses_keeps_the_cycles_around_each_miss(tmp_path) -> None:
    from rtemu.engine.run import Emulation
    from rtemu.report.outputs import MISS_WINDOW_CYCLES as W
    from rtemu.report.rundir import read_misses
    from rtemu.scenario import load_scenario, with_overrides

    s = with_overrides(load_scenario(_sparse_misses(tmp_path)), duration_s=0.4)
    period = s.period_ns
    Emulation(s, out=tmp_path / "all").run()
    Emulation(s, out=tmp_path / "m", outputs=Outputs("misses", "misses", "misses")).run()
    misses = sorted({m["cycle"] for m in read_misses(tmp_path / "m")})
    assert misses == sorted({m["cycle"] for m in read_misses(tmp_path / "all")})
    assert 2 <= len(misses) and misses[-1] - misses[0] > 4 * W  # sparse: something to drop

    def dist(c: int) -> int:
        return min(abs(c - m) for m in misses)

    def check(name: str, cycle_of) -> None:
        full = (tmp_path / "all" / name).read_text().splitlines(keepends=True)[1:]
        kept = (tmp_path / "m" / name).read_text().splitlines(keepends=True)[1:]
        it = iter(full)
        assert all(line in it for line in kept), name  # in order, each one of all's
        kept_set = set(kept)
        for line in full:
            c = cycle_of(line)
            if dist(c) < W:
                assert line in kept_set, (name, c)
            elif dist(c) > W + 1:
                assert line not in kept_set, (name, c)
        assert len(kept) < len(full)

    check("jobs.csv", lambda line: int(line.split(",")[6]) // period)  # finish_ns
    check("frames.log", lambda line: round(float(line[1:line.index(")")]) * 1e9) // period)
    trace = json.loads((tmp_path / "m" / "trace.json").read_text())
    instants = [e for e in trace if e.get("ph") == "i"]
    assert len(instants) == len(read_misses(tmp_path / "m"))
    full = json.loads((tmp_path / "all" / "trace.json").read_text())
    assert 0 < len(trace) < len(full)
    assert (tmp_path / "m" / "misses.jsonl").read_bytes() == \
        (tmp_path / "all" / "misses.jsonl").read_bytes()


def test_misses_everywhere_keeps_everything(tmp_path) -> None:
    r, out = _run(tmp_path, "host-only", "--duration", "0.1", "--trace", "misses",
                  "--frames", "misses", "--jobs", "misses", name="m")
    assert r.returncode == 1, r.stderr  # host-only misses every cycle
    r, full = _run(tmp_path, "host-only", "--duration", "0.1", name="all")
    for name in ("trace.json", "frames.log", "jobs.csv"):
        assert (out / name).read_bytes() == (full / name).read_bytes(), name


def test_scenario_outputs_table_and_the_command_line_over_it(tmp_path) -> None:
    from rtemu.resources import scenario_dir

    text = (scenario_dir() / "paper-1ms.toml").read_text()
    path = tmp_path / "quiet.toml"
    path.write_text(text + '\n[outputs]\ntrace = "none"\nframes = "misses"\n')
    r, out = _run(tmp_path, str(path), "--duration", "0.02")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert "trace.json" not in names and "jobs.csv" in names
    assert (out / "frames.log").read_text() == ""  # no miss: no frame kept
    assert json.loads((out / "summary.json").read_text())["outputs"] == {
        "trace": "none", "frames": "misses", "jobs": "all"}
    r, out = _run(tmp_path, str(path), "--duration", "0.02", "--trace", "all", name="cli")
    assert r.returncode == 0, r.stderr
    assert (out / "trace.json").is_file()
    path.write_text(text + '\n[outputs]\ntrace = "some"\n')
    r, _ = _run(tmp_path, str(path), "--duration", "0.02", name="bad")
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "outputs.trace: expected one of all, misses, none, found 'some'" in r.stderr
