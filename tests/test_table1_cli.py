"""``rtemu table1``: the paper's rows next to rtemu's counts, as text and as JSON."""

from __future__ import annotations

import importlib.util
import json

import pytest

from firmware_model import OpCount, load_processor
from firmware_model import table1 as t1
from rtemu.cli import main
from rtemu.ident import make_structure, ops_per_update
from rtemu.report.table1 import build_table1, format_text, to_dict


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    assert main(["table1", *argv]) == 0
    return capsys.readouterr().out


def test_text_has_every_method_with_both_counts(capsys: pytest.CaptureFixture[str]) -> None:
    out = _run(capsys)
    lines = out.splitlines()
    for r in t1.ROWS:
        ops = ops_per_update(make_structure(r.method.lower()))
        row = next(line for line in lines if line.startswith(r.method + " "))
        fields = row.split()
        for value in (r.mult, r.add, ops.mul, ops.add, make_structure(r.method.lower()).n_params):
            assert str(value) in fields, (r.method, value, row)
    assert "189.1 us for VARMAX" in out
    assert "VARMAX [time, inconsistent]" in out
    assert "Section 4 budget" in out


def test_json_round_trips_and_matches_the_cost_models(capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(_run(capsys, "--json"))
    assert json.loads(json.dumps(data)) == data
    assert data == json.loads(json.dumps(to_dict(build_table1())))
    assert [r["method"] for r in data["rows"]] == list(t1.METHODS)
    assert data["profiles"] == ["upd77230", "upd77230-table1", "i386-387@20MHz"]
    for row in data["rows"]:
        structure = make_structure(row["method"].lower())
        ops = ops_per_update(structure)
        assert row["rtemu_ops"] == ops.as_dict()
        assert row["rtemu_params"] == structure.n_params
        paper = t1.row(row["method"])
        assert (row["paper_mult"], row["paper_add"], row["paper_time_ns"]) == (
            paper.mult, paper.add, paper.time_ns)
        for cost in row["costs"]:
            model = load_processor(cost["profile"])
            assert cost["ns"] == model.cost_ns(ops)
            worst = ops_per_update(structure, safeguard_active=True)
            assert cost["worst_ns"] == model.cost_ns(worst) >= cost["ns"]
            assert cost["paper_ops_ns"] == model.cost_ns(OpCount(mul=paper.mult, add=paper.add))
            assert cost["ratio_to_paper"] == pytest.approx(cost["ns"] / paper.time_ns)
            assert cost["free_share"] == pytest.approx(1 - cost["ns"] / 1e6)
    flagged = {(f["method"], f["field"]) for f in data["flags"] if f["severity"] == "inconsistent"}
    assert ("VARMAX", "time") in flagged


def test_calibrated_fit_reproduces_the_paper_in_the_json(capsys) -> None:
    data = json.loads(_run(capsys, "--json"))
    for row in data["rows"]:
        fit = next(c for c in row["costs"] if c["profile"] == "upd77230-table1")
        err = fit["paper_ops_ns"] / row["paper_time_ns"] - 1
        if row["method"] in t1.CONSISTENT_METHODS:
            assert abs(err) < 0.005
        else:
            assert err > 0.7


def test_processor_and_budget_options(capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(_run(capsys, "--json", "--processor", "i386-387@33MHz",
                           "--budget-us", "2000"))
    assert data["profiles"] == ["i386-387@33MHz"]
    cost = data["rows"][0]["costs"][0]
    assert cost["free_share"] == pytest.approx(1 - cost["ns"] / 2e6)


@pytest.mark.parametrize("argv", [["--budget-us", "0"], ["--processor", "z80"]])
def test_bad_arguments_fail_cleanly(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    assert main(["table1", *argv]) == 1  # bad input
    assert "rtemu table1: error:" in capsys.readouterr().err


def test_control_law_budget_is_costed_or_says_not_yet() -> None:
    report = build_table1()
    law = report.control_law
    if importlib.util.find_spec("rtemu.control.stpp") is None:
        assert law.status == "not yet"
        assert "needs rtemu.control.stpp" in format_text(report)
        return
    from rtemu.control.stpp import ops_per_step

    assert law.status == "ok"
    law_ops = ops_per_step(na=2, nb=2, nk=1, branch="adaptive")
    ident = ops_per_update(make_structure("varmax"))
    assert law.law_ops == law_ops.as_dict()
    for entry in law.per_profile:
        model = load_processor(entry["profile"])
        assert entry["job_ns"] == model.cost_ns(ident + law_ops)
        assert entry["ident_ns"] == model.cost_ns(ident)
    assert "not the paper's NLQG law" in format_text(report)
