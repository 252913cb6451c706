"""The budget map's cells: worst over the reduced axes, verdict shapes, no-verdict and unbounded
cells; and the default map axes."""

from __future__ import annotations

import math
from pathlib import Path

from rtemu.sweep.budget_map import _cells, draw_budget_map

ROWS = [
    {"s": "arma", "bus": "a", "clock": 16, "verdict": "meets", "chain_ratio": 0.3},
    {"s": "arma", "bus": "a", "clock": 33, "verdict": "meets", "chain_ratio": 0.2},
    {"s": "arma", "bus": "b", "clock": 16, "verdict": "misses", "chain_ratio": None},
    {"s": "arma", "bus": "b", "clock": 33, "verdict": "meets", "chain_ratio": 0.9},
    {"s": "varmax", "bus": "a", "clock": 16, "verdict": "misses", "chain_ratio": 1.4},
    {"s": "varmax", "bus": "a", "clock": 33, "verdict": "error", "chain_ratio": None},
    {"s": "varmax", "bus": "b", "clock": 16, "verdict": None, "chain_ratio": None},
]
MANIFEST = {"name": "t", "axes": ["s", "bus", "clock"], "labels": {"clock": "clock (MHz)"},
            "mode": "emulate", "duration_s": 0.1, "deadline_us": 1000.0}


def test_cells_take_the_worst_over_the_reduced_axes() -> None:
    cells = _cells(ROWS, ["s", "bus", None, None])
    assert cells[("arma", "a", "", "")]["ratio"] == 0.3 and cells[("arma", "a", "", "")][
        "misses"] == 0
    # a miss without any chain (unbounded, or no voltage arrived) is the worst of its cell
    assert math.isinf(cells[("arma", "b", "", "")]["ratio"])
    assert cells[("arma", "b", "", "")]["misses"] == 1
    # an error or a run without a verdict is counted apart, never as a pass
    assert cells[("varmax", "a", "", "")]["none"] == 1
    assert cells[("varmax", "a", "", "")]["misses"] == 1
    assert cells[("varmax", "b", "", "")] == {"ratio": 0.0, "misses": 0, "meets": 0, "none": 1,
                                              "n": 1}


def test_the_map_draws_with_facets_and_odd_cells(tmp_path: Path) -> None:
    for axes in (["s", "bus"], ["s", "bus", "clock"], ["s"]):
        png = draw_budget_map(ROWS, MANIFEST, axes, tmp_path / f"{len(axes)}.png")
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
