"""Sweep files: the issue's example, variants, keys, and one table of bad files and messages."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from rtemu.errors import ScenarioError
from rtemu.scenario import load_scenario
from rtemu.sweep import load_sweep
from rtemu.sweep._toml import dumps
from rtemu.sweep.key import scenario_key

ISSUE_EXAMPLE = """\
base = "paper-1ms"            # a shipped scenario name or a path
duration_s = 1.0              # optional: overrides every point
[grid]                        # the Cartesian product of these axes
"identification.structure" = ["arma", "marma", "armax", "harmax", "varmax"]
"host.clock_mhz" = [16, 20, 25, 33]
"board[*].processor" = ["upd77230", "upd77230-table1"]   # every board
"bus.timing" = ["backplane", "can"]
"""

LAYOUTS = """\
base = "paper-1ms"
[grid]
boards = ["one", "two"]
"identification.structure" = ["arma", "varmax"]

[variants.boards.one]
board = [{ name = "dsp1", joints = [1, 2, 3] }]

[variants.boards.two]
board = [{ name = "dsp1", joints = [1, 2] }, { name = "dsp2", joints = [3] }]
"""


def _write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_the_issue_example_works_as_written(tmp_path: Path) -> None:
    sweep = load_sweep(_write(tmp_path, ISSUE_EXAMPLE))
    assert len(sweep.points) == 5 * 4 * 2 * 2
    assert len({p.key for p in sweep.points}) == len(sweep.points)
    # the default map: x, y and the two small axes as facets (nothing reduced to its worst)
    assert sweep.map_axes == ["identification.structure", "host.clock_mhz",
                              "board[*].processor", "bus.timing"]
    p = next(p for p in sweep.points if p.values == {
        "identification.structure": "harmax", "host.clock_mhz": 25,
        "board[*].processor": "upd77230-table1", "bus.timing": "can"})
    s = p.scenario
    assert s.duration_s == 1.0
    assert s.host.clock_mhz == 25
    assert [b.processor for b in s.boards] == ["upd77230-table1"] * 3  # every board
    assert s.bus.timing == "can"
    assert {spec.structure for _, spec in s.ident} == {"harmax"}


def test_variants_change_the_layout_and_explicit_points_add_to_the_grid(tmp_path: Path) -> None:
    text = LAYOUTS + '\n[[point]]\nboards = "one"\n"host.clock_mhz" = 33\n'
    sweep = load_sweep(_write(tmp_path, text))
    assert sweep.axes == ["boards", "identification.structure", "host.clock_mhz"]
    counts = [len(p.scenario.boards) for p in sweep.points]
    assert counts == [1, 1, 2, 2, 1]
    last = sweep.points[-1].scenario
    assert last.host.clock_mhz == 33 and last.boards[0].joints == (1, 2, 3)


def test_key_is_the_resolved_scenario_not_its_spelling(tmp_path: Path) -> None:
    # an explicit default value resolves to the same scenario, hence the same key
    same = load_sweep(_write(tmp_path, 'base = "paper-1ms"\n[grid]\noverrun = ["hold"]\n'
                             '"bus.timing" = ["backplane", "can"]\n'))
    plain = load_scenario("paper-1ms")
    assert same.points[0].key == scenario_key(plain)
    assert same.points[1].key != same.points[0].key


def test_a_point_scenario_round_trips_through_toml(tmp_path: Path) -> None:
    sweep = load_sweep(_write(tmp_path, LAYOUTS))
    for p in sweep.points:
        assert tomllib.loads(dumps(p.raw)) == p.raw


def test_shipped_design_space_sweep_loads() -> None:
    sweep = load_sweep("design-space")
    assert {p.values["bus"] for p in sweep.points} == {"PC/AT backplane", "CAN 500k", "CAN 1M",
                                                       "CAN FD 1M/5M"}
    assert {p.scenario.bus.timing for p in sweep.points} == {"backplane", "can", "canfd"}
    assert {len(p.scenario.boards) for p in sweep.points} == {0, 1, 2, 3}
    assert {p.scenario.host.clock_mhz for p in sweep.points} == {16, 20, 25, 33}
    assert {p.scenario.ident[0][1].na for p in sweep.points} == {1, 2, 3}


GRID = 'base = "paper-1ms"\n[grid]\n"identification.structure" = ["arma", "varmax"]\n'

#: (what, sweep file text, parts the one-line message must contain)
BAD = [
    ("unknown axis key", GRID + '"host.clok_mhz" = [16, 20]\n',
     ["axis 'host.clok_mhz' = 16", "point 1 of 4", "host.clok_mhz", "unknown key"]),
    ("wrong value type", GRID + '"host.clock_mhz" = [20, "fast"]\n',
     ["axis 'host.clock_mhz' = \"fast\"", "point 2 of 4", "expected a number"]),
    ("empty axis", GRID + '"bus.timing" = []\n', ['grid."bus.timing"', "non-empty list"]),
    ("a layout that assigns a joint twice", GRID + 'boards = ["bad"]\n'
     '[variants.boards.bad]\nboard = [{ name = "dsp1", joints = [1, 2] }, '
     '{ name = "dsp2", joints = [2, 3] }]\n',
     ["axis 'boards' = \"bad\"", "point 1 of 2", "joint 2 already assigned to dsp1"]),
    ("a base that does not exist", 'base = "no-such-scenario"\n[grid]\nseed = [1, 2]\n',
     ["base:", "no-such-scenario"]),
    ("a base path that does not exist", 'base = "missing/base.toml"\n[grid]\nseed = [1, 2]\n',
     ["base:", "missing/base.toml"]),
    ("an unknown variant name", GRID + 'boards = ["three"]\n[variants.boards.two]\nboard = []\n',
     ["grid.boards", "(two)", "three"]),
    ("a board index the point does not have", GRID + '"board[3].processor" = ["upd77230"]\n',
     ["axis 'board[3].processor'", "board[3]", "this point has 3"]),
    ("an axis that changes nothing", 'base = "host-only"\n[grid]\nseed = [1, 2]\n'
     '"board[*].processor" = ["upd77230", "upd77230-table1"]\n',
     ['grid."board[*].processor"', "values that change the scenario"]),
    ("a value twice", GRID + 'seed = [1, 1]\n', ["grid.seed", "each value once"]),
    ("an unknown sweep key", 'duration = 1.0\n' + GRID, ["duration", "unknown key"]),
    ("a bad duration", 'duration_s = -1\n' + GRID, ["duration_s", "> 0"]),
    ("an impossible combination", GRID + '"plant.active_joints" = [[1, 2]]\n',
     ["point 1 of 2", "joint 3"]),
]


@pytest.mark.parametrize(("what", "text", "parts"), BAD, ids=[b[0] for b in BAD])
def test_bad_sweep_files_give_one_clear_error(tmp_path: Path, what: str, text: str,
                                              parts: list[str]) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_sweep(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert "\n" not in msg
    for part in parts:
        assert part in msg, f"{part!r} not in {msg!r}"


def test_cli_bad_sweep_is_one_line_and_nothing_runs(tmp_path: Path) -> None:
    path = _write(tmp_path, BAD[3][1])
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "rtemu", "sweep", str(path), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1  # a bad sweep file is bad input
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert str(path) in lines[0] and "joint 2 already assigned" in lines[0]
    assert not out.exists()


def test_cli_bad_map_axis_is_one_line(tmp_path: Path) -> None:
    path = _write(tmp_path, LAYOUTS)
    proc = subprocess.run([sys.executable, "-m", "rtemu", "sweep", str(path), "--out",
                           str(tmp_path / "out"), "--map", "boards,colour"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "--map" in proc.stderr and "'colour'" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_missing_dask_names_the_extra(tmp_path: Path) -> None:
    path = _write(tmp_path, LAYOUTS)
    code = ("import sys; sys.modules['dask'] = None; sys.modules['dask.distributed'] = None; "
            "from rtemu.cli import main; sys.exit(main(sys.argv[1:]))")
    proc = subprocess.run([sys.executable, "-c", code, "sweep", str(path), "--out",
                           str(tmp_path / "out"), "--dask", "local", "--quiet"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert "rtemu[sweep]" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_the_wheel_ships_the_sweeps_folder() -> None:
    # sweeps/ is installed as rtemu/sweeps, where sweep_dir() looks first (as scenarios/)
    pyproject = tomllib.loads((Path(__file__).parent.parent / "pyproject.toml").read_text())
    include = pyproject["tool"]["hatch"]["build"]["targets"]["wheel"]["force-include"]
    assert include["sweeps"] == "rtemu/sweeps"
    extras = pyproject["project"]["optional-dependencies"]
    assert any(d.startswith("dask[distributed]") for d in extras["sweep"])
    assert any(d.startswith("dask[distributed]") for d in extras["test"])
