"""Golden outputs of a short paper-1ms run: any change to the emulated behaviour shows up here.

Regenerate after an intended change with ``RTEMU_REGEN_GOLDEN=1 pytest tests/test_run_golden.py``
and review the diff of ``tests/golden/`` like code.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, with_overrides

GOLDEN = Path(__file__).parent / "golden" / "paper-1ms-25cycles"
FILES = ("jobs.csv", "misses.jsonl", "frames.log")
#: summary keys that do not depend on the wall clock
STABLE = ("scenario", "seed", "cycles", "verdict", "misses", "misses_by_cause",
          "worst_chain_ns", "nodes", "bus", "joints")


def _stable(summary: dict) -> dict:
    return json.loads(json.dumps({k: summary[k] for k in STABLE}))


@pytest.fixture(scope="module")
def fresh(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("golden")
    s = with_overrides(load_scenario("paper-1ms"), duration_s=0.025)
    summary = Emulation(s, out=out).run()
    if os.environ.get("RTEMU_REGEN_GOLDEN"):
        GOLDEN.mkdir(parents=True, exist_ok=True)
        for name in FILES:
            (GOLDEN / name).write_bytes((out / name).read_bytes())
        (GOLDEN / "summary.json").write_text(json.dumps(_stable(summary), indent=2) + "\n")
    return out, summary


@pytest.mark.parametrize("name", FILES)
def test_golden_file(fresh, name: str) -> None:
    out, _ = fresh
    assert (out / name).read_text() == (GOLDEN / name).read_text()


def test_golden_summary(fresh) -> None:
    _, summary = fresh
    assert _stable(summary) == json.loads((GOLDEN / "summary.json").read_text())
