"""The static analysis is never more optimistic than the emulation: over generated scenarios
(boards and joint assignment, model structures and orders, clocks, periods and deadlines, bus
timing and bit rates, stuffing, overrun policies, frame drops), each emulated for at least one
hyperperiod (100 cycles), no chain and no task response observed exceeds its bound."""

from __future__ import annotations

import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rtemu.engine.analysis import analyse
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario
from rtemu.sweep._toml import dumps

STRUCTURES = ["arma", "marma", "armax", "harmax", "varmax"]
N_EXAMPLES = 200


@st.composite
def scenarios(draw) -> dict:
    joints = sorted(draw(st.sets(st.integers(1, 6), min_size=1, max_size=6)))
    n_boards = draw(st.integers(0, 6))
    # 0: the host (an 80386 is slow at RLS: a few joints there, most on boards)
    owner = {j: 0 if not n_boards or draw(st.integers(0, 5)) == 3 else
             draw(st.integers(1, n_boards)) for j in joints}
    boards = []
    for b in range(1, n_boards + 1):
        mine = [j for j in joints if owner[j] == b]
        mine = draw(st.permutations(mine)) if mine else []
        board = {"name": f"dsp{b}", "processor": draw(st.sampled_from(
            ["upd77230", "upd77230", "upd77230-table1"])), "joints": list(mine)}
        boards.append(board)
    host = {"processor": "i386-387", "clock_mhz": draw(st.sampled_from([16, 20, 25, 33])),
            "joints": [j for j in joints if owner[j] == 0]}
    law = draw(st.sampled_from(["pd", "pd", "stpp"]))
    if law == "stpp":
        ident = {"structure": draw(st.sampled_from(["armax", "varmax"])), "na": 2, "nb": 2,
                 "nc": draw(st.integers(1, 2)), "nk": 1, "m": 2, "p0": 1e-6,
                 "theta0": "physical"}
    else:
        structure = draw(st.sampled_from(STRUCTURES))
        ident = {"structure": structure, "na": draw(st.integers(1, 3)),
                 "nb": draw(st.integers(1, 3)), "nc": draw(st.integers(1, 2)),
                 "nk": draw(st.integers(1, 2)), "m": draw(st.integers(1, 3))}
    timing = draw(st.sampled_from(["backplane", "can", "can", "canfd", "ideal"]))
    bus: dict = {"timing": timing, "log": "frames.log"}
    slow = 1
    if timing in ("can", "canfd"):
        bus["bitrate"] = draw(st.sampled_from([125_000, 250_000, 500_000, 1_000_000,
                                               1_000_000]))
        slow = 1_000_000 // bus["bitrate"]
        bus["stuffing"] = draw(st.sampled_from(["worst", "exact", "none"]))
    if timing == "canfd":
        bus["data_bitrate"] = max(bus["bitrate"], draw(st.sampled_from(
            [1_000_000, 2_000_000, 5_000_000, 8_000_000])))
    if draw(st.integers(0, 9)) == 7:
        bus["drop_rate"] = 0.02
    if draw(st.integers(0, 29)) == 17:
        bus["bit_error_rate"] = 0.001  # no finite bound: the analysis must say so
    period_us = draw(st.sampled_from([500, 700, 1000, 1000, 1500, 2000, 3000, 5000])) * \
        min(slow, 4)
    deadline_us = draw(st.sampled_from([period_us, period_us, max(1, period_us * 3 // 4)]))
    cycles = draw(st.integers(100, 130))
    return {"name": "generated", "period_us": period_us, "deadline_us": deadline_us,
            "duration_s": cycles * period_us / 1e6, "seed": draw(st.integers(0, 1000)),
            "overrun": draw(st.sampled_from(["hold", "apply-late", "skip-next"])),
            "plant": {"active_joints": joints, "trajectory": draw(st.sampled_from(
                ["slow", "fast"]))},
            "host": host, "board": boards, "identification": ident,
            "control": {"law": law}, "bus": bus}


_DIR = Path(tempfile.mkdtemp(prefix="rtemu-analysis-"))
#: (bounded, all) chains checked, so that the test cannot pass by finding everything unbounded
TALLY = [0, 0]


def check_never_optimistic(raw: dict) -> None:
    """Emulate ``raw`` (no run directory) and compare every observation with its bound."""
    path = _DIR / "generated.toml"
    path.write_text(dumps(raw))
    s = load_scenario(path)
    a = analyse(s)
    summary = Emulation(s).run()
    assert summary["cycles"] >= 100
    for j, chain in a.chains.items():
        seen = summary["joints"][str(j)]["worst_chain_ns"]
        TALLY[1] += 1
        TALLY[0] += chain.bound_ns is not None
        if chain.bound_ns is not None and seen is not None:
            assert seen <= chain.bound_ns, (j, chain.bound_ns, seen, dumps(raw))
    for node, data in summary["nodes"].items():
        for task, stats in data["tasks"].items():
            cost, bound = a.tasks[(node, task)]
            assert stats["worst_cost_ns"] <= cost, (node, task, dumps(raw))
            if bound is not None and not a.reasons:
                assert stats["worst_response_ns"] <= bound, (node, task, bound,
                                                              stats["worst_response_ns"],
                                                              dumps(raw))


@settings(max_examples=N_EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenarios())
def _never_optimistic(raw: dict) -> None:
    check_never_optimistic(raw)


def test_bound_never_below_observation() -> None:
    TALLY[:] = [0, 0]
    _never_optimistic()
    bounded, total = TALLY
    print(f"{bounded} of {total} chains bounded")
    # most generated systems keep up: a test that found everything unbounded would prove nothing
    assert bounded >= total // 4, TALLY
