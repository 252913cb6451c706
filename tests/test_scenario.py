"""Scenario loading: the shipped files, overrides, and one table of bad files and their messages."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rtemu.errors import ScenarioError
from rtemu.scenario import load_scenario, scenario_names, with_overrides

SHIPPED = ["can-1mbit", "canfd-6joint", "host-only", "ident-5ms", "paper-1ms", "paper-6joint",
           "paper-stpp"]

BASE = """\
name = "t"
period_us = 1000
duration_s = 0.01
seed = 3
overrun = "hold"

[plant]
active_joints = [1, 2, 3]
trajectory = "slow"

[host]
processor = "i386-387"

[[board]]
name = "dsp1"
processor = "upd77230"
joints = [1, 2]

[[board]]
name = "dsp2"
processor = "upd77230"
joints = [3]

[identification]
structure = "varmax"
forgetting = 0.95

[control]
law = "pd"

[bus]
timing = "backplane"
"""


def _write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "bad.csv").write_text("t_s,x9\n0,1\n")
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_shipped_scenarios_are_listed_and_load() -> None:
    assert scenario_names() == SHIPPED
    for name in SHIPPED:
        s = load_scenario(name)
        assert s.name == name
        assert s.period_ns in (1_000_000, 5_000_000)
        assert sorted(j for n in s.nodes for j in n.joints) == list(s.plant.active_joints)


def test_paper_1ms_is_the_papers_system() -> None:
    s = load_scenario()
    assert s.name == "paper-1ms"
    assert s.period_ns == s.deadline_ns == 1_000_000
    assert [b.processor for b in s.boards] == ["upd77230"] * 3
    assert [b.joints for b in s.boards] == [(1,), (2,), (3,)]
    assert s.host.processor == "i386-387" and s.bus.timing == "backplane"
    spec = s.ident_for(2)
    assert (spec.structure, spec.na, spec.nb, spec.nc, spec.m) == ("varmax", 2, 2, 2, 2)


def test_base_file_is_valid(tmp_path: Path) -> None:
    s = load_scenario(_write(tmp_path, BASE))
    assert s.n_cycles == 10 and s.seed == 3
    assert s.controller_of(2).name == "dsp1"


def test_trajectory_file_and_overrides(tmp_path: Path) -> None:
    (tmp_path / "traj.csv").write_text("t_s,q1,q2,q3\n0,0,0.7,-1.5\n1,0.1,0.6,-1.4\n")
    text = BASE.replace('trajectory = "slow"', 'trajectory = "file"\ntrajectory_file = "traj.csv"'
                        '\npayload_kg = 1.5\n[plant.overrides]\nKm = 0.3')
    s = load_scenario(_write(tmp_path, text))
    assert s.plant.trajectory_file == (tmp_path / "traj.csv").resolve()
    assert s.plant.overrides == (("Km", 0.3),) and s.plant.payload_kg == 1.5


def test_per_joint_identification_override(tmp_path: Path) -> None:
    s = load_scenario(_write(tmp_path, BASE + '\n[identification.joint.3]\nstructure = "arma"\n'))
    assert s.ident_for(3).structure == "arma" and s.ident_for(1).structure == "varmax"


def test_stpp_keys_default_to_the_recommended_settings(tmp_path: Path) -> None:
    c = load_scenario(_write(tmp_path, BASE)).control
    assert (c.stpp_bandwidth_rad_s, c.stpp_damping, c.stpp_observer_pole, c.stpp_warmup,
            c.stpp_b_window) == (60.0, 1.0, None, 40, 4.0)
    assert c.stpp_ramp_tracking and c.stpp_clamp_output and c.stpp_check_r_stable
    text = BASE.replace('law = "pd"', 'law = "stpp"\nstpp_observer_pole = 0.9\n'
                        'stpp_ramp_tracking = false\nstpp_damping = 0.7')
    text = text.replace("forgetting = 0.95", 'forgetting = 0.95\ntheta0 = "physical"')
    s = load_scenario(_write(tmp_path, text))
    assert (s.control.stpp_observer_pole, s.control.stpp_ramp_tracking,
            s.control.stpp_damping) == (0.9, False, 0.7)
    assert all(s.ident_for(j).theta0 == "physical" for j in (1, 2, 3))
    assert load_scenario(_write(tmp_path, BASE)).ident_for(1).theta0 == "zero"


def test_overrides_win_over_the_file(tmp_path: Path) -> None:
    s = with_overrides(load_scenario(_write(tmp_path, BASE)), duration_s=0.5, seed=9)
    assert (s.duration_s, s.seed, s.n_cycles) == (0.5, 9, 500)
    with pytest.raises(ScenarioError, match="duration: expected at least one period"):
        with_overrides(s, duration_s=1e-6)


def _sub(old: str, new: str):
    def edit(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)
    return edit


def _add(extra: str):
    return lambda text: text + extra


# (edit of BASE, key path named in the message, what the message says was expected / found)
BAD = [
    (lambda text: "colour = 1\n" + text, "colour", "unknown key 'colour'"),
    (_sub("[plant]\n", "[plant]\nwheels = 4\n"), "plant.wheels", "unknown key"),
    (_sub("[bus]\n", "[bus]\nspeed = 2\n"), "bus.speed", "unknown key"),
    (_sub("period_us = 1000", "period_us = 1.5"), "period_us", "expected a int"),
    (_sub("period_us = 1000", "period_us = 0"), "period_us", "expected a int >= 1"),
    (_sub("period_us = 1000", 'period_us = "1ms"'), "period_us", "found '1ms'"),
    (_sub("seed = 3", "seed = -1"), "seed", ">= 0"),
    (_sub("duration_s = 0.01", "duration_s = 0.0000001"), "duration_s", "expected a number >="),
    (_sub("period_us = 1000", "period_us = 1000\ndeadline_us = 2000"), "deadline_us",
     "<= 1000"),
    (_sub('overrun = "hold"', 'overrun = "panic"'), "overrun", "one of hold, apply-late"),
    (_sub("active_joints = [1, 2, 3]", "active_joints = [1, 2, 7]"), "plant.active_joints",
     "joint numbers 1..6"),
    (_sub("active_joints = [1, 2, 3]", "active_joints = []"), "plant.active_joints",
     "at least one joint"),
    (_sub("active_joints = [1, 2, 3]", "active_joints = [1, 2, 3, 4]"), "plant.active_joints",
     "joint 4 assigned to no node"),
    (_sub('trajectory = "slow"', 'trajectory = "wobbly"'), "plant.trajectory", "one of slow"),
    (_sub('trajectory = "slow"', 'trajectory = "file"\ntrajectory_file = "nope.csv"'),
     "plant.trajectory_file", "an existing CSV file"),
    (_sub("joints = [3]", "joints = [3, 1]"), "board[1].joints",
     "joint 1 already assigned to dsp1"),
    (_sub("joints = [1, 2]", "joints = [1, 1, 2]"), "board[0].joints", "joint 1 twice"),
    (_sub('[host]\nprocessor = "i386-387"', '[host]\nprocessor = "i386-387"\njoints = [3]'),
     "board[1].joints", "joint 3 already assigned to host"),
    (_sub('name = "dsp2"', 'name = "dsp1"'), "board[1].name", "a node name used once"),
    (_sub('board]]\nname = "dsp1"', 'board]]\nname = "dsp1"\ncolour = "red"'),
     "board[0].colour", "unknown key"),
    (_sub("joints = [3]", "joints = 3"), "board[1].joints", "a list of joint numbers"),
    (_sub("forgetting = 0.95", "forgetting = 1.5"), "identification.forgetting", "<= 1"),
    (_sub("forgetting = 0.95", "forgetting = 0"), "identification.forgetting", "> 0"),
    (_sub("forgetting = 0.95", "forgetting = 0.95\nna = 0"), "identification.na", ">= 1"),
    (_add("\n[identification.joint.5]\nstructure = \"arma\"\n"), "identification.joint.5",
     "an active joint"),
    (_sub('law = "pd"', 'law = "lqg"'), "control.law", "one of pd, stpp"),
    (_sub('law = "pd"', 'law = "pd"\nkp = [1, 2]'), "control.kp", "a list of 6 numbers"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_gain = 2'), "control.stpp_gain", "unknown key"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_bandwidth_rad_s = 0'),
     "control.stpp_bandwidth_rad_s", "a number > 0"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_bandwidth_rad_s = "fast"'),
     "control.stpp_bandwidth_rad_s", "found 'fast'"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_damping = -1'), "control.stpp_damping",
     "a number > 0"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_observer_pole = 1.0'),
     "control.stpp_observer_pole", "a number in (-1, 1)"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_observer_pole = -2'),
     "control.stpp_observer_pole", "a number >= -1"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_observer_pole = "auto"'),
     "control.stpp_observer_pole", "expected a number"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_ramp_tracking = 1'), "control.stpp_ramp_tracking",
     "expected a bool"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_clamp_output = "yes"'),
     "control.stpp_clamp_output", "expected a bool"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_check_r_stable = 0'),
     "control.stpp_check_r_stable", "expected a bool"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_b_window = 1'), "control.stpp_b_window",
     "a number > 1"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_warmup = -1'), "control.stpp_warmup", ">= 0"),
    (_sub('law = "pd"', 'law = "stpp"\nstpp_warmup = 4.5'), "control.stpp_warmup",
     "expected a int"),
    (_sub("forgetting = 0.95", 'forgetting = 0.95\ntheta0 = "random"'),
     "identification.theta0", "one of zero, physical"),
    (_sub("forgetting = 0.95", 'forgetting = 0.95\ntheta0 = 0'), "identification.theta0",
     "expected a str"),
    (_sub("forgetting = 0.95", 'forgetting = 0.95\ntheta0 = "physical"\nna = 3'),
     "identification.theta0", "na = nb = 2 and nk = 1"),
    (_sub("forgetting = 0.95", 'forgetting = 0.95\ntheta0 = "physical"\nnk = 2'),
     "identification.theta0", "found 'na=2, nb=2, nk=2'"),
    (_add('\n[identification.joint.2]\ntheta0 = "physical"\nnb = 3\n'),
     "identification.joint.2.theta0", "na = nb = 2 and nk = 1"),
    # theta0 inherited from the base table: the per-joint key that breaks it is named
    (lambda text: text.replace("forgetting = 0.95", 'forgetting = 0.95\ntheta0 = "physical"')
     + '\n[identification.joint.2]\nnb = 3\n',
     "identification.joint.2.nb", "found 'na=2, nb=3, nk=1'"),
    (_sub('timing = "backplane"', 'timing = "ethernet"'), "bus.timing", "one of backplane"),
    (_sub('timing = "backplane"', 'timing = "can"\nbitrate = 10'), "bus.bitrate", ">= 1000"),
    (_sub('timing = "backplane"', 'timing = "can"\nstuffing = "some"'), "bus.stuffing",
     "one of worst, exact, none"),
    (_sub('timing = "backplane"', 'timing = "backplane"\nlog = "../x.log"'), "bus.log",
     "a file name"),
    (_sub('timing = "backplane"', 'timing = "backplane"\ndbc = "missing.dbc"'), "bus.dbc",
     "an existing .dbc file"),
    (_sub('timing = "backplane"', 'timing = "backplane"\nmirror = { interface = "virtual" }'),
     "bus.mirror.channel", "required key"),
    (lambda text: "board = 3\n" + text.split("[[board]]")[0] + "[identification]"
     + text.split("[identification]")[1], "board", "an array of tables"),
    (_sub("period_us = 1000", "period_us = 1000\nperiod_us = 2"), "", "not valid TOML"),
]

# Errors found by looking the names up (processor profiles, structures, DBC messages).
BAD_DEPS = [
    (_sub('processor = "i386-387"', 'processor = "z80"'), "host.processor",
     "an existing processor profile"),
    (_sub('name = "dsp2"\nprocessor = "upd77230"', 'name = "dsp2"\nprocessor = "dsp56k"'),
     "board[1].processor", "'dsp56k'"),
    (_sub('structure = "varmax"', 'structure = "narmax"'), "identification.structure",
     "a known model structure"),
    (_add("\n[identification.joint.2]\nstructure = \"nope\"\n"),
     "identification.joint.2.structure", "a known model structure"),
    (_sub('timing = "backplane"', 'timing = "backplane"\nbackplane = "vme"'), "bus.backplane",
     "an existing backplane profile"),
    (_sub('trajectory = "slow"', 'trajectory = "slow"\n[plant.overrides]\nwarp = 9'),
     "plant.overrides.warp", "unknown PUMA 560 parameter 'warp'"),
    (_sub('trajectory = "slow"', 'trajectory = "slow"\n[plant.overrides]\nKm = [1, 2]'),
     "plant.overrides.Km", "must have shape"),
    (_sub('trajectory = "slow"', 'trajectory = "file"\ntrajectory_file = "bad.csv"'),
     "plant.trajectory_file", "a readable trajectory CSV"),
]


@pytest.mark.parametrize(("edit", "key", "message"), BAD + BAD_DEPS)
def test_bad_scenario_names_file_key_and_problem(tmp_path: Path, edit, key: str,
                                                 message: str) -> None:
    path = _write(tmp_path, edit(BASE))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    text = str(info.value)
    assert text.startswith(str(path))
    if key:
        assert f": {key}: expected" in text or f": {key}:" in text, text
    assert re.search(re.escape(message), text), text


def test_dbc_lacking_a_needed_message(tmp_path: Path) -> None:
    from rtemu.resources import dbc_path

    lines = dbc_path().read_text(encoding="utf-8").splitlines(keepends=True)
    # drop the first message (BO_ line and its signals): the engine needs every one it uses
    out, skipping, dropped = [], False, None
    for line in lines:
        if line.startswith("BO_ ") and dropped is None:
            dropped = line.split()[2].rstrip(":")
            skipping = True
            continue
        if skipping and line.startswith(" SG_"):
            continue
        skipping = False
        out.append(line)
    (tmp_path / "cut.dbc").write_text("".join(out), encoding="utf-8")
    path = _write(tmp_path, BASE.replace('timing = "backplane"',
                                         'timing = "backplane"\ndbc = "cut.dbc"'))
    with pytest.raises(ScenarioError, match=rf"bus\.dbc: expected .*{dropped}"):
        load_scenario(path)


def test_unknown_name_lists_the_shipped_ones() -> None:
    with pytest.raises(ScenarioError, match="paper-1ms"):
        load_scenario("no-such-scenario")
