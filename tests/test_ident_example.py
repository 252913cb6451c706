"""The shipped example data set is what its documented generator script writes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from rtemu.resources import scenario_dir

SCRIPT = Path(__file__).resolve().parent.parent / "tools" / "make_ident_example.py"


@pytest.mark.skipif(not SCRIPT.exists(), reason="tools/ is not part of an installed copy")
def test_example_csv_is_reproducible_from_its_script() -> None:
    spec = importlib.util.spec_from_file_location("make_ident_example", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    got = module.make(rows=2000, seed=560)
    expected = (scenario_dir() / "data" / "ident-example.csv").read_text()
    assert got == expected
