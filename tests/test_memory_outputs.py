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
