"""The claims table is computed from data: each claim's test, and the writers of claims.json/md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rtemu.errors import InputError
from rtemu.paper import claims as C
from rtemu.paper.data import STRUCTURES, IdentTrace, PaperData, TrackRecord
from rtemu.paper.tables import write_claims

N = 400
T_S = np.arange(N) * 0.005
NAMES = {"arma": ("a1", "a2", "b1", "b2"), "marma": ("a1", "a2", "b1", "b2", "h"),
         "armax": ("a1", "a2", "b1", "b2", "c1", "c2"),
         "harmax": ("a1", "a2", "b1", "b2", "c1", "c2", "n1", "n2"),
         "varmax": ("a1", "a2", "b1", "b2", "c1", "c2", "v00", "v01")}


def trace(structure: str, final: float, *, early: float = 0.5, joint: int = 1,
          traj: str = "slow", theta: np.ndarray | None = None) -> IdentTrace:
    """A trace whose loss rises to ``early * final`` in the first 0.25 s, then linearly."""
    k = int(0.25 / 0.005)
    loss = np.empty(N)
    loss[:k + 1] = np.linspace(0, early * final, k + 1)
    loss[k:] = np.linspace(early * final, final, N - k)
    names = NAMES[structure]
    if theta is None:
        theta = np.tile(np.arange(1.0, len(names) + 1), (N, 1))
    return IdentTrace(traj, joint, structure, T_S, theta, names, np.zeros(N), loss)


def data_from(finals: dict[str, float], **kw) -> PaperData:
    traces = {}
    for traj in ("slow", "fast"):
        for j in (1, 2):
            for s in STRUCTURES:
                traces[(traj, j, s)] = trace(s, finals[s], joint=j, traj=traj, **kw)
    rec = TrackRecord("slow", (1, 2), T_S, np.zeros((N, 2)), np.zeros((N, 2)), np.zeros((N, 2)))
    return PaperData(tracks={"slow": rec}, traces=traces)


PAPER_LIKE = {"arma": 30.0, "marma": 10.0, "armax": 3.0, "harmax": 2.0, "varmax": 1.0}


@pytest.mark.parametrize(("claim", "finals", "holds", "measured"), [
    (C.claim_loss_ordering, PAPER_LIKE, True, 4.0),
    (C.claim_loss_ordering, {**PAPER_LIKE, "harmax": 0.5}, False, 0.0),
    (C.claim_marma_3x, PAPER_LIKE, True, 3.0),
    (C.claim_marma_3x, {**PAPER_LIKE, "marma": 29.0}, False, 30 / 29),
    (C.claim_marma_3x, {**PAPER_LIKE, "marma": 5.0}, True, 6.0),  # factor 2 is the edge
    (C.claim_armax_10x, PAPER_LIKE, True, 10.0),
    (C.claim_armax_10x, {**PAPER_LIKE, "armax": 0.03}, False, 1000.0),
    (C.claim_varmax_rate, PAPER_LIKE, True, 0.5 / (T_S[-1] - T_S[50])),  # loss slope after 0.25 s
    (C.claim_varmax_rate, {**PAPER_LIKE, "harmax": 0.9}, False, None),
])
def test_data_claims(claim, finals, holds, measured) -> None:
    got = claim(data_from(finals))
    assert got.holds is holds
    if measured is not None:
        np.testing.assert_allclose(got.measured, measured, rtol=1e-9)


def test_marma_identical_compares_ab_histories() -> None:
    d = data_from(PAPER_LIKE)
    assert C.claim_marma_identical(d).holds is True
    assert C.claim_marma_identical(d).measured == 0.0
    traces = dict(d.traces)
    old = traces[("fast", 2, "marma")]
    th = old.theta.copy()
    th[:, 2] *= 1.1  # b1 differs by 10 %
    traces[("fast", 2, "marma")] = IdentTrace(old.trajectory, 2, "marma", old.t_s, th,
                                              old.names, old.error, old.loss)
    got = C.claim_marma_identical(PaperData(d.tracks, traces))
    assert got.holds is False and got.measured > C.IDENTICAL_RTOL


@pytest.mark.parametrize(("early_slow", "early_fast", "holds"), [
    (0.9, 0.1, True), (0.1, 0.9, False),
])
def test_fast_convergence_uses_initial_rise(early_slow, early_fast, holds) -> None:
    finals = dict.fromkeys(STRUCTURES, 1.0)
    traces = {}
    for j in (1, 2):
        for s in STRUCTURES:
            early = early_slow if s in ("arma", "marma") else early_fast
            traces[("slow", j, s)] = trace(s, finals[s], early=early, joint=j)
    got = C.claim_fast_convergence(PaperData({}, traces))
    assert got.holds is holds


def cost_rows(varmax_us: float) -> list[C.CostRow]:
    paper = {"arma": (42, 45, 24.0), "marma": (65, 62, 34.85), "armax": (83, 81, 45.05),
             "harmax": (163, 125, 78.5), "varmax": (429, 269, 108.05)}
    return [C.CostRow(s, m, a, us, m, a + 1, {"p": varmax_us if s == "varmax" else us})
            for s, (m, a, us) in paper.items()]


@pytest.mark.parametrize(("varmax_us", "free_holds", "fits"), [
    (108.05, True, True), (189.0, False, True), (450.0, False, False),
])
def test_cost_claims(varmax_us: float, free_holds: bool, fits: bool) -> None:
    rows = {r.key: r for r in C.cost_claims(cost_rows(varmax_us), ["p"])}
    assert rows["varmax_free_p"].holds is free_holds
    np.testing.assert_allclose(rows["varmax_free_p"].measured, 1 - varmax_us / 1000)
    assert rows["varmax_plus_law_p"].holds is fits
    assert rows["table1_ops_arma"].holds is False  # one add more than the paper
    assert rows["table1_time_arma_p"].holds is True


def test_cost_claims_need_every_structure() -> None:
    with pytest.raises(InputError, match="varmax"):
        C.cost_claims(cost_rows(100.0)[:4], ["p"])


def test_claims_writers(tmp_path: Path) -> None:
    rows = C.evaluate(data_from(PAPER_LIKE), cost_rows(189.0), ["p"])
    variants = {"payload": C.evaluate(data_from({**PAPER_LIKE, "marma": 29.0}))}
    js, md = write_claims(tmp_path, rows, variants=variants, settings={"forgetting": 0.95})
    doc = json.loads(js.read_text())
    assert [r["claim"] for r in doc["claims"]] == [r.claim for r in rows]
    assert set(doc["claims"][0]) >= {"claim", "paper_value", "rtemu_value", "holds"}
    assert doc["variants"]["payload"]["claims"][1]["holds"] is False
    text = md.read_text()
    assert "| claim | paper | rtemu | holds |" in text
    assert "Which conclusions survive" in text
    assert f"{sum(r.holds is True for r in rows)} of {len(rows)} claims hold" in text


def test_startup_share_is_computed_from_the_loss() -> None:
    got = C.startup_share(data_from(PAPER_LIKE), samples=10)
    # the hand-made loss rises linearly to half its final value over the first 50 samples
    np.testing.assert_allclose(list(got.values()), 0.5 * 9 / 50)
