"""`rtemu paper`: the experiment is deterministic, writes every figure and both tables, and its
claims are computed from the data (change the forgetting factor and the table changes)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rtemu.cli import main
from rtemu.paper.data import STRUCTURES
from rtemu.paper.experiment import (
    NOISE,
    PAYLOAD,
    ExperimentSettings,
    gather,
    gather_io,
    identify_tracks,
    run_experiment,
)
from rtemu.paper.reproduce import reproduce

#: Short runs keep the suite fast; the claims machinery does not depend on the length.
SHORT = ExperimentSettings(duration_s=1.5)
FIGURES = ("fig1_slow_trajectory.png", "fig2_fast_trajectory.png", "fig3_arma_loss.png",
           "fig4_marma_loss.png", "fig5_armax_loss.png", "fig6_harmax_loss.png",
           "fig7_varmax_loss.png", "fig8_marma_h.png", "fig9_arma_convergence.png",
           "fig10_varmax_convergence.png")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory):
    return reproduce(tmp_path_factory.mktemp("paper"), SHORT)


def test_gather_samples_every_5ms_and_tracks() -> None:
    rec = gather("slow", (1, 2, 3), duration_s=0.5)
    assert rec.joints == (1, 2, 3)
    np.testing.assert_allclose(np.diff(rec.t_s), 0.005, rtol=1e-9)
    assert len(rec.t_s) == 101
    assert rec.q.shape == rec.u.shape == rec.q_ref.shape == (len(rec.t_s), 3)
    assert np.all(np.isfinite(rec.u))
    # the baseline controller follows the reference closely (a sanity bound, rad)
    assert np.max(np.abs(rec.q - rec.q_ref)) < 0.2


def test_experiment_is_deterministic() -> None:
    s = ExperimentSettings(duration_s=0.6, trajectories=("fast",))
    a, b = run_experiment(s, NOISE), run_experiment(s, NOISE)
    for key, tr in a.traces.items():
        np.testing.assert_array_equal(tr.theta, b.traces[key].theta)
        np.testing.assert_array_equal(tr.loss, b.traces[key].loss)


def test_variants_change_the_measurements() -> None:
    s = ExperimentSettings(duration_s=0.6, trajectories=("slow",), joints=(2,))
    base = run_experiment(s)
    for v in (PAYLOAD, NOISE):
        got = run_experiment(s, v)
        assert not np.array_equal(got.tracks["slow"].u, base.tracks["slow"].u), v.name


def test_reproduce_writes_every_figure_and_both_tables(short_run) -> None:
    out = short_run.json_path.parent
    for name in FIGURES:
        assert (out / name).stat().st_size > 5000, name
    assert sorted(p.name for p in short_run.figures.values()) == sorted(FIGURES)
    doc = json.loads(short_run.json_path.read_text())
    keys = [r["key"] for r in doc["claims"]]
    for key in ("loss_ordering", "marma_3x", "armax_10x", "varmax_rate", "marma_identical",
                "fast_convergence", "table1_ops_varmax", "varmax_free_upd77230",
                "varmax_plus_law_upd77230-table1"):
        assert key in keys
    for r in doc["claims"]:
        assert set(r) >= {"claim", "paper_value", "rtemu_value", "holds"}
        assert isinstance(r["holds"], bool)
    assert list(doc["variants"]) == ["unloaded", "payload", "encoder noise"]
    md = short_run.md_path.read_text()
    assert "| claim | paper | rtemu | holds |" in md and "Which conclusions survive" in md


def test_reproduce_is_deterministic(short_run, tmp_path: Path) -> None:
    again = reproduce(tmp_path, SHORT, figures=False)
    assert json.loads(again.json_path.read_text()) == json.loads(short_run.json_path.read_text())


def test_claims_follow_the_forgetting_factor(short_run) -> None:
    tracks = short_run.data.tracks
    base = {k: float(t.loss[-1]) for k, t in short_run.data.traces.items()}
    from rtemu.paper.claims import evaluate
    from rtemu.paper.data import PaperData

    other = PaperData(tracks, identify_tracks(tracks, forgetting=0.99))
    changed = {k: float(t.loss[-1]) for k, t in other.traces.items()}
    assert changed != base
    rows_a = {r.key: r for r in short_run.claims}
    rows_b = {r.key: r for r in evaluate(other)}
    for key in ("loss_ordering", "marma_3x", "armax_10x", "varmax_rate"):
        assert rows_b[key].rtemu_value != rows_a[key].rtemu_value, key
    # the rows are recomputed from the data: the headline numbers follow the losses
    ratio = np.exp(np.mean(np.log([changed[(t, j, "arma")] / changed[(t, j, "marma")]
                                   for t, j in other.cases])))
    np.testing.assert_allclose(rows_b["marma_3x"].measured, ratio)


def test_every_structure_identified_on_every_case(short_run) -> None:
    d = short_run.data
    assert d.cases == [(t, j) for t in ("fast", "slow") for j in (1, 2, 3)]
    for t, j in d.cases:
        for s in STRUCTURES:
            tr = d.trace(t, j, s)
            assert np.all(np.isfinite(tr.loss)) and tr.loss[-1] > 0


def test_cli_paper(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p"
    assert main(["paper", "--out", str(out), "--duration", "0.5", "--no-variants",
                 "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "claims hold" in text and (out / "claims.md").is_file()
    with pytest.raises(SystemExit) as info:
        main(["paper", "--forgetting", "1.5"])
    assert info.value.code == 2
    assert "forgetting factor" in capsys.readouterr().err


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"trajectory": "medium"}, "kind"),
    ({"joints": (0, 2)}, "joints"),
    ({"joints": (2, 2)}, "joints"),
    ({"sample_ns": 4_500_000}, "sample_ns"),
    ({"encoder_noise_counts": -1.0}, "encoder_noise_counts"),
])
def test_gather_rejects_bad_input(kwargs: dict, match: str) -> None:
    from rtemu.errors import InputError

    args = {"trajectory": "slow", "duration_s": 0.1, **kwargs}
    with pytest.raises(InputError, match=match):
        gather(**args)


def test_gather_io_matches_read_io_csv_shape() -> None:
    got = gather_io("fast", (2, 3), duration_s=0.2)
    rec = gather("fast", (2, 3), duration_s=0.2)
    assert list(got) == ["2", "3"]
    np.testing.assert_array_equal(got["3"][0], rec.u[:, 1])
    np.testing.assert_array_equal(got["3"][1], rec.q[:, 1])
