"""The paper's Table 1 as data, its calibration, and the flags on its inconsistencies."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from numpy.testing import assert_allclose

from firmware_model import OpCount, load_processor
from firmware_model import table1 as t1


def test_rows_as_printed() -> None:
    got = [(r.method, r.mult, r.add, r.time_us) for r in t1.ROWS]
    expected = [("ARMA", 42, 45, 24.0), ("MARMA", 65, 62, 34.85), ("ARMAX", 83, 81, 45.05),
                ("HARMAX", 163, 125, 78.5), ("VARMAX", 429, 269, 108.05)]
    assert got == expected
    assert t1.row("varmax").method == "VARMAX"
    with pytest.raises(ValueError, match="method"):
        t1.row("NARMAX")


def test_calibration_matches_a_direct_solve() -> None:
    got = t1.calibrate()
    rows = [t1.row(m) for m in t1.CONSISTENT_METHODS]
    x = np.array([[r.mult, r.add, 1.0] for r in rows])
    y = np.array([r.time_ns for r in rows], dtype=float)
    expected = np.linalg.solve(x.T @ x, x.T @ y)  # normal equations
    assert_allclose([got.a_ns, got.b_ns, got.c_ns], expected, rtol=1e-9)
    # the design's numbers: a ≈ 0.258 us, b ≈ 0.291 us, c ≈ 0.05 us
    assert_allclose([got.a_ns, got.b_ns, got.c_ns], [258.0, 291.1, 48.7], atol=0.1)


def test_calibration_reproduces_the_four_consistent_rows() -> None:
    cal = t1.calibrate()
    assert cal.max_fit_error < 0.002
    # and predicts about 189 us for VARMAX where the paper says 108.05 us
    assert 185_000 < cal.predicted_ns["VARMAX"] < 193_000
    assert cal.rel_error["VARMAX"] > 0.7


@pytest.mark.parametrize("method", t1.CONSISTENT_METHODS)
def test_calibrated_profile_reproduces_the_row(method: str) -> None:
    r = t1.row(method)
    got = load_processor("upd77230-table1").cost_ns(OpCount(mul=r.mult, add=r.add))
    assert abs(got / r.time_ns - 1) < 0.005


def test_calibrated_profile_predicts_varmax_far_above_the_paper() -> None:
    r = t1.row("VARMAX")
    got = load_processor("upd77230-table1").cost_ns(OpCount(mul=r.mult, add=r.add))
    assert got / r.time_ns > 1.7


def test_calibrated_profile_holds_the_fitted_numbers() -> None:
    model = load_processor("upd77230-table1")
    doc = tomllib.loads(model.path.read_text())["cost"]
    cal = t1.calibrate()
    got = [doc["mul"]["value"], doc["add"]["value"], doc["job"]["value"]]
    assert_allclose(got, [cal.a_ns, cal.b_ns, cal.c_ns], atol=1e-3)
    assert model.kind == "calibrated"


def test_only_dropping_varmax_gives_a_physical_fit() -> None:
    fits = t1.leave_one_out()
    assert set(fits) == set(t1.METHODS)
    for left_out, cal in fits.items():
        physical = min(cal.a_ns, cal.b_ns) > 0 and cal.max_fit_error < 0.01
        assert physical == (left_out == "VARMAX"), (left_out, cal)


def test_calibrate_needs_three_rows() -> None:
    with pytest.raises(ValueError, match="at least 3"):
        t1.calibrate(("ARMA", "MARMA"))


def test_inconsistencies_are_flagged() -> None:
    flags = t1.inconsistencies()
    got = {(f.method, f.field, f.severity) for f in flags}
    expected = {
        ("ARMA", "params", "note"), ("MARMA", "params", "note"),
        ("ARMAX", "params", "inconsistent"), ("HARMAX", "params", "inconsistent"),
        ("VARMAX", "params", "inconsistent"), ("VARMAX", "time", "inconsistent"),
        ("section 3/4", "text", "note"),
    }
    assert got == expected
    varmax_time = next(f for f in flags if f.method == "VARMAX" and f.field == "time")
    assert "108.05 us" in varmax_time.message and "189.1 us" in varmax_time.message


def test_tight_tolerance_flags_nothing_new_in_the_fitted_rows() -> None:
    times = {f.method for f in t1.inconsistencies(time_tolerance=0.002) if f.field == "time"}
    assert times == {"VARMAX"}


def test_parameter_formulas_at_the_paper_order() -> None:
    n, m = t1.ORDER_N, t1.ORDER_M
    got = {r.method: r.params_table for r in t1.ROWS}
    assert got == {"ARMA": n**2, "MARMA": n**2 + 1, "ARMAX": n**3, "HARMAX": n**3 + m,
                   "VARMAX": None}
    eqs = {r.method: r.params_equations for r in t1.ROWS}
    assert eqs == {"ARMA": 2 * n, "MARMA": 2 * n + 1, "ARMAX": 3 * n, "HARMAX": 3 * n + 2,
                   "VARMAX": None}
