"""The offset-aware analysis on the shipped scenarios: tight (within 1.25x of the emulation's
worst chain), the same bound from `rtemu budget` and `rtemu bus rta`, and `--explain`."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from rtemu.engine.analysis import analyse
from rtemu.engine.budget import static_budget
from rtemu.engine.run import Emulation
from rtemu.scenario import load_scenario, scenario_names

#: Scenarios whose bound cannot be finite, and why (checked below).
UNBOUNDED = {"host-only": "node host: worst-case demand"}


def _cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rtemu", *argv], capture_output=True,
                          text=True, timeout=300)


@pytest.mark.parametrize("name", scenario_names())
def test_shipped_bound_is_within_1_25x_of_the_run(name: str) -> None:
    s = load_scenario(name)
    a = analyse(s)
    summary = Emulation(s).run()
    seen = max(v["worst_chain_ns"] for v in summary["joints"].values())
    if name in UNBOUNDED:
        assert a.chain_bound_ns is None
        assert any(r.startswith(UNBOUNDED[name]) for r in a.reasons), a.reasons
        assert summary["misses"] > 0  # the run does not keep up either
        return
    assert a.chain_bound_ns is not None, a.reasons
    assert seen <= a.chain_bound_ns <= 1.25 * seen, (a.chain_bound_ns, seen)
    for j, chain in a.chains.items():
        assert summary["joints"][str(j)]["worst_chain_ns"] <= chain.bound_ns


def test_the_first_cycle_and_the_status_cycles_are_analysed() -> None:
    # can-1mbit: cycle 0 carries the setpoints of cycles 0 and 1 and every heartbeat, more
    # than a period of bus time: its frames spill into the next cycles, and the analysis
    # follows them until the bus is surely idle at a sampling instant
    a = analyse(load_scenario("can-1mbit"))
    spans = {span.types[0]: len(span.types) for _, span in a.spans}
    assert spans["F"] > 1 and spans["S"] > 1 and spans["N"] == 1
    assert a.chains[3].cycle == 0


def test_budget_and_bus_rta_give_the_same_chain_bound() -> None:
    for name in ("can-1mbit", "paper-1ms", "paper-6joint"):
        budget = static_budget(load_scenario(name))
        out = _cli("bus", "rta", name)
        assert "the same as `rtemu budget`" in out.stdout, out.stdout + out.stderr
        table = out.stdout.split("control chain per joint")[1]
        rows = re.findall(r"^\s+(\d)\s+(\S+)\s+\S+\s+\S+\s+(\S+)\s+1000\s+(yes|NO)$", table,
                          re.M)
        got = {int(j): float(chain) for j, _, chain, _ in rows}
        want = {c.joint: c.chain_bound_ns / 1000 for c in budget.chains}
        assert got == pytest.approx(want), (got, want)
        assert (out.returncode == 0) == all(c.met for c in budget.chains) or \
            "DOES NOT FIT" in out.stdout


def test_explain_walks_the_critical_chain() -> None:
    out = _cli("budget", "can-1mbit", "--explain", "3")
    assert out.returncode == 1, out.stderr  # joint 3 misses its deadline statically
    text = out.stdout
    budget = static_budget(load_scenario("can-1mbit"))
    bound = next(c.chain_bound_ns for c in budget.chains if c.joint == 3)
    assert text.startswith(f"joint 3 (dsp3): chain bound {bound / 1000:.1f} us")
    steps = re.findall(r"^\d\. (\S+)", text, re.M)
    assert steps[-1].startswith("VOLT_J3") and "dsp3/j3[k=0]" in steps
    assert "blocked by at most" in text and "higher-priority frames" in text
    assert "too long" in text.splitlines()[-1]
    ok = _cli("budget", "paper-1ms", "--explain", "1")
    assert ok.returncode == 0 and "to spare" in ok.stdout
    assert "first come first served" in ok.stdout


def test_explain_of_a_joint_not_in_the_scenario() -> None:
    out = _cli("budget", "paper-1ms", "--explain", "5")
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert "--explain: expected an active joint (1, 2, 3), found 5" in out.stderr


def test_bus_rta_names_a_missing_dbc(tmp_path) -> None:
    out = _cli("bus", "rta", str(tmp_path / "gone.dbc"))
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert "gone.dbc: no such frame database" in out.stderr
    assert "scenario" not in out.stderr


def test_bus_rta_refuses_a_dbc_without_cycle_times(tmp_path) -> None:
    dbc = tmp_path / "plain.dbc"
    dbc.write_text('VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: A\n\n'
                   'BO_ 16 M1: 1 A\n SG_ s : 0|8@1+ (1,0) [0|255] "" A\n')
    out = _cli("bus", "rta", str(dbc))
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert f"{dbc}: expected messages with a GenMsgCycleTime" in out.stderr
    assert "found none among its 1 messages" in out.stderr


def test_busy_window_by_hand() -> None:
    # A, B, L queued together at t_k (ids 1, 2, 3; 100, 100, 300 us), H (id 0, 50 us) by a job
    # that ends 10 us after t_k: A goes first and blocks H until 100; H, then B, then L.
    from rtemu.engine.analysis.model import Step, SystemModel, _ahead
    from rtemu.engine.analysis.solver import Span

    us = 1000
    job = ("job", "n", "j")
    steps = [Step(("frame", n, 0), "frame", n, "bus", key, c * us, c * us, 0, (), 0, r)
             for r, (n, key, c) in enumerate((("A", 1, 100), ("B", 2, 100), ("L", 3, 300)))]
    steps.append(Step(job, "job", "j", "n", 0, 10 * us, 10 * us, 0, ()))
    steps.append(Step(("frame", "H", 0), "frame", "H", "bus", 0, 50 * us, 50 * us, None,
                      ((0, job),), 1, 0))
    model = SystemModel(1_000_000, 1_000_000, 1, {"bus": False, "n": True},
                        {"N": _ahead(steps, fifo=False)}, (), {})
    span = Span(model)
    span.add_cycle("N")
    span.solve()
    got = {st.name: (span.fmin[i] // us, span.fmax[i] // us) for i, st in enumerate(span.steps)}
    assert got == {"A": (100, 100), "B": (200, 250), "L": (500, 550), "j": (10, 10),
                   "H": (60, 150)}
    assert span.is_closed
    start, t0, blocker, counted = span.detail(4)
    assert (start, t0, span.steps[blocker].name, counted) == (100 * us, 10 * us, "A", [])
