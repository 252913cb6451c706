"""Test trajectories: speeds relative to the table's maximum, consistency, CSV loading."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rtemu.errors import DataFileError, InputError
from rtemu.plant import HOME, Puma560, trajectory, trajectory_from_csv


@pytest.mark.parametrize(("kind", "fraction"), [("slow", 0.5), ("fast", 1.0)])
def test_peak_speed_is_the_fraction_of_maximum(kind, fraction) -> None:
    qd_max = Puma560().param("qd_max")
    tr = trajectory(kind, joints=(1, 2, 3), dt_ns=100_000)
    peak = np.max(np.abs(tr.qd), axis=0)
    assert_allclose(peak[:3], fraction * qd_max[:3], rtol=1e-4)
    assert np.all(peak[3:] == 0) and np.all(tr.q[:, 3:] == HOME[3:])
    assert tr.t_ns.dtype == np.int64 and tr.joints == (1, 2, 3)


def test_references_are_consistent_and_within_limits() -> None:
    robot = Puma560()
    tr = trajectory("fast", joints=(1, 2, 3, 4, 5, 6), dt_ns=200_000)
    t = tr.t_ns * 1e-9
    assert_allclose(np.gradient(tr.q, t, axis=0), tr.qd, atol=2e-3)
    assert_allclose(np.gradient(tr.qd, t, axis=0), tr.qdd, atol=2e-2)
    assert np.all(tr.q >= robot.param("qlim_lower")) and np.all(tr.q <= robot.param("qlim_upper"))
    assert_allclose(tr.q[0], HOME) and np.all(tr.qd[0] == 0)
    # back and forth: it returns to HOME after each round trip
    assert_allclose(tr.q[-1], HOME, atol=1e-12)


def test_slow_takes_twice_as_long_as_fast() -> None:
    slow, fast = trajectory("slow"), trajectory("fast")
    assert slow.duration_ns > 1.8 * fast.duration_ns
    assert_allclose(np.ptp(slow.q, axis=0), np.ptp(fast.q, axis=0))


def test_csv_round_trip_and_derived_derivatives(tmp_path) -> None:
    tr = trajectory("slow", joints=(2, 3), dt_ns=1_000_000)
    path = tmp_path / "traj.csv"
    header = "t_s,q2,q3,qd2,qd3"
    rows = np.column_stack([tr.t_ns * 1e-9, tr.q[:, 1], tr.q[:, 2], tr.qd[:, 1], tr.qd[:, 2]])
    np.savetxt(path, rows, delimiter=",", header=header, comments="", fmt="%.17g")
    got = trajectory_from_csv(path)
    assert got.joints == (2, 3)
    np.testing.assert_array_equal(got.t_ns, tr.t_ns)
    assert_allclose(got.q, tr.q, atol=1e-15)
    assert_allclose(got.qd, tr.qd, atol=1e-15)
    assert_allclose(got.qdd[:, 1:3], tr.qdd[:, 1:3], atol=0.1)  # derived by differences


@pytest.mark.parametrize(("text", "match"), [
    ("q1,q2\n0,0\n1,1\n", "no 't_s' column"),
    ("t_s,x\n0,0\n1,1\n", "at least one of the columns q1..q6"),
    ("t_s,q1\n0,0\n", "at least 2 data rows"),
    ("t_s,q1\n0,0\n0,1\n", "strictly increasing"),
    ("t_s,q1\n0,a\n1,1\n", "non-numeric"),
    ("t_s,q1\n0,nan\n1,1\n", "finite"),
    ("", "empty"),
])
def test_bad_csv_is_a_clear_error(tmp_path, text, match) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DataFileError, match=match):
        trajectory_from_csv(path)


def test_missing_csv_and_bad_arguments(tmp_path) -> None:
    with pytest.raises(DataFileError, match="cannot be read"):
        trajectory_from_csv(tmp_path / "none.csv")
    with pytest.raises(InputError, match="kind"):
        trajectory("medium")
    with pytest.raises(InputError, match="joints"):
        trajectory("fast", joints=(0, 1))
    with pytest.raises(InputError, match="dt_ns"):
        trajectory("fast", dt_ns=-1)
    with pytest.raises(InputError, match="duration_s"):
        trajectory("fast", duration_s=float("nan"))
