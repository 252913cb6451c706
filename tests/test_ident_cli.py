"""`rtemu ident`: table, history CSV files, plots, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rtemu.cli import main
from rtemu.cli.ident import STRUCTURES
from rtemu.ident import KINDS, identify, make_structure, ops_per_update
from rtemu.ident.data import read_io_csv
from rtemu.resources import scenario_dir

EXAMPLE = scenario_dir() / "data" / "ident-example.csv"


def test_cli_choices_are_the_structures() -> None:
    assert STRUCTURES == KINDS


def test_example_all_structures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ident", "--data", str(EXAMPLE), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line[:1] in "123" and "  " in line]
    assert len(rows) == 3 * len(KINDS)
    u, y = read_io_csv(EXAMPLE)["2"]
    expected = identify(make_structure("harmax"), u, y)
    (row,) = [r for r in rows if r[:2] == ["2", "HARMAX"]]
    assert float(row[3]) == pytest.approx(expected.final_loss, rel=1e-3)
    ops = ops_per_update(make_structure("harmax"))
    assert [int(v) for v in row[5:9]] == [ops.mul, ops.add, ops.div, ops.cmp]
    assert (tmp_path / "loss.png").stat().st_size > 1000
    assert (tmp_path / "params.png").stat().st_size > 1000
    history = np.genfromtxt(tmp_path / "history_joint2_harmax.csv", delimiter=",", names=True)
    assert history.dtype.names[:5] == ("k", "y", "error", "loss", "safeguard")
    np.testing.assert_allclose(history["n1"], expected.theta[:, 6], rtol=1e-9, atol=1e-12)
    summary = (tmp_path / "summary.csv").read_text().splitlines()
    assert summary[0].startswith("joint,structure,p,final_loss")
    assert len(summary) == 1 + 3 * len(KINDS)


def test_single_structure_single_joint_orders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "one.csv"
    u = np.sin(np.arange(300) * 0.37)
    y = np.convolve(u, [0.0, 0.4, 0.2])[:300]
    data.write_text("u,y\n" + "".join(f"{a},{b}\n" for a, b in zip(u, y, strict=True)))
    args = ["ident", "--data", str(data), "--structure", "varmax", "--m", "1", "--forgetting",
            "1", "--out", str(tmp_path / "o"), "--no-plots"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "VARMAX" in out and "ARMA " not in out
    assert (tmp_path / "o" / "history_varmax.csv").exists()
    assert not (tmp_path / "o" / "loss.png").exists()


@pytest.mark.parametrize(
    ("text", "extra", "message"),
    [
        ("a,b\n1,2\n", [], "expected columns u,y or u1,y1,u2,y2"),
        ("u,y\n1,2\n", [], "needs at least 8 samples, got 1"),
        (None, [], "cannot read the data file"),
        ("u,y\n" + "1,2\n" * 20, ["--forgetting", "1.5"], "forgetting: expected a number"),
        ("u,y\n" + "1,2\n" * 20, ["--na", "0"], "na: expected an integer >= 1, got 0"),
    ],
)
def test_errors_exit_1_with_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str | None, extra: list,
    message: str,
) -> None:
    data = tmp_path / "d.csv"
    if text is not None:
        data.write_text(text)
    args = ["ident", "--data", str(data), "--out", str(tmp_path / "o"), "--no-plots", *extra]
    assert main(args) == 1  # bad input
    err = capsys.readouterr().err
    assert err.startswith("rtemu ident: error:") and message in err


def test_data_source_is_required(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["ident"])
    assert info.value.code == 2
    assert "--data" in capsys.readouterr().err


def test_simulated_trajectory_source(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rtemu.paper.experiment import gather_io

    args = ["ident", "--trajectory", "slow", "--joints", "2", "--duration", "1",
            "--structure", "marma", "--out", str(tmp_path), "--no-plots"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "simulated slow trajectory, 1 joint(s)" in out
    u, y = gather_io("slow", (2,), duration_s=1.0)["2"]
    expected = identify(make_structure("marma"), u, y)
    history = np.genfromtxt(tmp_path / "history_joint2_marma.csv", delimiter=",", names=True)
    np.testing.assert_allclose(history["y"], y, rtol=1e-9)
    np.testing.assert_allclose(history["loss"], expected.loss, rtol=1e-9, atol=1e-15)


def test_data_and_trajectory_are_exclusive(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["ident", "--data", str(EXAMPLE), "--trajectory", "fast"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_trajectory_with_bad_joint_is_named(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ident", "--trajectory", "fast", "--joints", "7", "--no-plots"]) == 1  # bad input
    assert "joints" in capsys.readouterr().err
