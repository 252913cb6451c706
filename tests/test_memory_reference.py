"""The streamed reference: chunk by chunk, bit for bit the table computed whole, and a run's
outputs do not depend on the chunk size; ``--duration`` is bounded."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from rtemu.engine import system
from rtemu.plant.trajectory import trajectory
from rtemu.scenario import MAX_DURATION_S, load_scenario, with_overrides


def _whole_table(s) -> np.ndarray:
    # what the engine computed before it streamed: the whole trajectory, then its first rows
    n = s.n_cycles + 2
    traj = trajectory(s.plant.trajectory, joints=s.plant.active_joints,
                      duration_s=(n - 1) * s.period_ns / 1e9, dt_ns=s.period_ns,
                      qd_max=system.qd_max(s))
    return traj.q[:n]


@pytest.mark.parametrize(("name", "kind"), [("paper-1ms", "slow"), ("paper-1ms", "fast"),
                                            ("paper-6joint", None)])
def test_chunks_equal_the_whole_table(name, kind) -> None:
    s = with_overrides(load_scenario(name), duration_s=7.3)
    if kind is not None:
        s = dataclasses.replace(s, plant=dataclasses.replace(s.plant, trajectory=kind))
    whole = _whole_table(s)
    stream = system.ReferenceStream(s, chunk=97)
    cur = stream.cursor()
    rng = np.random.default_rng(1)
    # forwards, backwards (a host job behind the sampling instant) and past the end (held)
    ks = [*range(0, 400), *rng.integers(0, stream.n + 50, 300).tolist(), stream.n + 10]
    for k in ks:
        chunk, i = cur.at(int(k))
        row = whole[min(int(k), stream.n - 1)]
        assert np.array_equal(chunk[i], row), k
    assert np.array_equal(system.reference(s), whole)


def test_file_trajectory_chunks_equal_the_whole_table(tmp_path) -> None:
    csv = tmp_path / "t.csv"
    t = np.linspace(0.0, 2.0, 31)
    csv.write_text("t_s,q1,q2\n" + "\n".join(f"{a:.17g},{np.sin(a):.17g},{np.cos(3 * a):.17g}"
                                             for a in t) + "\n")
    s = with_overrides(load_scenario("paper-1ms"), duration_s=2.5)
    s = dataclasses.replace(s, plant=dataclasses.replace(s.plant, trajectory="file",
                                                         trajectory_file=csv))
    n = s.n_cycles + 2
    from rtemu.plant.trajectory import trajectory_from_csv

    traj = trajectory_from_csv(csv)
    tt = np.arange(n, dtype=np.float64) * s.period_ns
    whole = np.stack([np.interp(tt, traj.t_ns.astype(np.float64), traj.q[:, j])
                      for j in range(6)], axis=1)
    cur = system.ReferenceStream(s, chunk=33).cursor()
    for k in range(n):
        chunk, i = cur.at(k)
        assert np.array_equal(chunk[i], whole[k])


def test_run_outputs_do_not_depend_on_the_chunk(tmp_path, monkeypatch) -> None:
    from rtemu.engine.run import Emulation

    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.03)
    Emulation(s, out=tmp_path / "big").run()
    monkeypatch.setattr(system, "REFERENCE_CHUNK", 4)
    monkeypatch.setattr(system.ReferenceStream.__init__, "__defaults__", (4,))
    Emulation(s, out=tmp_path / "small").run()
    for name in ("jobs.csv", "frames.log", "misses.jsonl"):
        assert (tmp_path / "big" / name).read_bytes() == (tmp_path / "small" / name).read_bytes()


def test_duration_beyond_the_bound_is_one_clear_line(tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "rtemu", "run", "--duration", "1e9", "--quiet",
                        "--out", str(tmp_path / "x")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 1  # a value the scenario cannot take: bad input
    assert "Traceback" not in r.stderr
    assert f"expected at most {MAX_DURATION_S:g} s" in r.stderr and "1000000000.0" in r.stderr
    assert not (tmp_path / "x").exists()
