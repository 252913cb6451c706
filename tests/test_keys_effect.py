"""Every key the scenario reader accepts changes some output of a short run, or is listed in
:data:`NO_EFFECT` with the reason it leaves the outputs alone.

The list of keys is not written here: :func:`accepted_keys` records the tables the reader walks
(``_Reader.table``'s allowed sets) while it loads a scenario that has every section, and adds
every PUMA 560 parameter the reader accepts under ``plant.overrides``. A key the reader learns
later and this file does not know fails :func:`test_every_accepted_key_is_covered`.
"""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

import pytest

from rtemu import _scenario_reader
from rtemu.errors import ScenarioError
from rtemu.plant.params import default_table
from rtemu.resources import scenario_dir
from rtemu.sweep._toml import dumps

SHIPPED = scenario_dir()
BASE_TOML = SHIPPED / "paper-1ms.toml"
CONTAINERS = {"plant", "host", "board", "identification", "control", "bus", "plant.overrides",
              "identification.joint", "bus.mirror", "outputs"}

#: Keys that do not change the run's behaviour, each with the reason; the test checks what
#: they do change where there is something to check (see test_no_effect_keys_do_what_they_say).
NO_EFFECT = {
    "name": "names the run: summary.json's 'scenario' and the default run directory",
    "description": "free text, copied to summary.json's 'description'",
    "bus.log": "the frame log's file name (its suffix picks the format); the frames are the same",
    "bus.mirror.interface": "copies every frame onto another python-can bus (test_bus_log's "
                            "mirror tests); nothing in the run directory changes",
    "bus.mirror.channel": "the mirror's channel, as bus.mirror.interface",
}


def _full_raw(tmp: Path) -> dict:
    # paper-1ms with every section the reader knows, so that every table is walked
    raw = tomllib.loads(BASE_TOML.read_text())
    raw["identification"]["joint"] = {"1": {"forgetting": 0.97}}
    raw["plant"]["overrides"] = {"Vmax": 10.0}
    raw["bus"]["mirror"] = {"interface": "virtual", "channel": "keys-effect"}
    raw["outputs"] = {"trace": "all"}
    return raw


def accepted_keys(tmp_path: Path) -> set[str]:
    """Every key path the reader accepts (``board`` for ``board[i]``, ``identification.joint.N``
    for a joint's table), from the tables it walks, and every override name."""
    seen: list[tuple[str, set[str]]] = []
    original = _scenario_reader._Reader.table

    def recording(self, raw, key, allowed):
        seen.append((key, set(allowed)))
        return original(self, raw, key, allowed)

    path = tmp_path / "full.toml"
    path.write_text(dumps(_full_raw(tmp_path)))
    _scenario_reader._Reader.table = recording
    try:
        from rtemu.scenario import load_scenario

        load_scenario(path)
    finally:
        _scenario_reader._Reader.table = original
    keys = set()
    for prefix, allowed in seen:
        prefix = _normal(prefix)
        for k in allowed:
            keys.add(f"{prefix}.{k}" if prefix else k)
    keys |= {f"plant.overrides.{name}" for name in default_table()}
    return keys - CONTAINERS


def _normal(prefix: str) -> str:
    import re

    prefix = re.sub(r"^board\[\d+\]", "board", prefix)
    return re.sub(r"^identification\.joint\.\d+", "identification.joint.N", prefix)


def _set(raw: dict, path: str, value) -> None:
    parts = path.split(".")
    node = raw
    for p in parts[:-1]:
        if p.startswith("board[") or p == "board":
            node = node["board"][int(p[6:-1]) if p.startswith("board[") else 0]
        else:
            node = node.setdefault(p, {})
    if value is _DELETE:
        node.pop(parts[-1], None)
    else:
        node[parts[-1]] = value


_DELETE = object()
CAN = {"bus.timing": "can", "bus.backplane": _DELETE}
STPP = {"control.law": "stpp", "control.stpp_warmup": 3, "identification.p0": 1e-6,
        "identification.theta0": "physical", "plant.trajectory": "file"}
#: plant parameters matter once the arm moves: a file trajectory that moves from t = 0
MOVING = {"plant.trajectory": "file"}


def _rich_dbc(tmp: Path) -> str:
    text = (SHIPPED / "rtemu.dbc").read_text().replace("BO_ 16 SYNC:", "BO_ 17 SYNC:")
    (tmp / "moved.dbc").write_text(text)
    return str(tmp / "moved.dbc")


def _slow_backplane(tmp: Path) -> str:
    import firmware_model

    src = Path(firmware_model.__file__).parent / "buses" / "pc-at.toml"
    text = src.read_text().replace("bclk_ns = { value = 120,", "bclk_ns = { value = 240,")
    (tmp / "slow-at.toml").write_text(text)
    return str(tmp / "slow-at.toml")


def _trajectory_csv(tmp: Path, scale: float) -> str:
    # joints 1-3 from the home pose at once (1 up, 2 down, 3 up), at 0.5 * scale rad/s
    path = tmp / f"traj-{scale:g}.csv"
    rows = [f"{t / 100:.2f},{scale * t / 200:.6f},{0.785398 - scale * t / 200:.6f},"
            f"{-1.570796 + scale * t / 200:.6f}" for t in range(0, 101)]
    path.write_text("t_s,q1,q2,q3\n" + "\n".join(rows) + "\n")
    return path.name


#: key -> (base patch, changed value, duration s). Paths into the raw TOML; a base patch sets
#: the context in which the key matters (CAN for the bit rate, a fault rate for the seed).
CASES: dict[str, tuple[dict, object, float]] = {
    "period_us": ({}, 500, 0.02),
    "deadline_us": ({}, 50, 0.02),
    "duration_s": ({}, 0.03, 0.02),
    "seed": ({**CAN, "bus.drop_rate": 0.2}, 7, 0.02),
    "overrun": ({"period_us": 250}, "skip-next", 0.02),
    "plant.active_joints": ({}, [1, 2], 0.02),
    "plant.payload_kg": ({}, 5.0, 0.02),
    "plant.trajectory": ({}, "fast", 0.3),
    "plant.trajectory_file": ({"plant.trajectory": "file"}, "FILE2", 0.05),
    "plant.substep_us": ({}, 50.0, 0.02),
    "host.name": ({}, "boss", 0.02),
    "host.processor": ({"host.clock_mhz": _DELETE}, "upd77230", 0.02),
    "host.clock_mhz": ({}, 33, 0.02),
    "host.joints": ({}, [3], 0.02),
    "board.name": ({}, "first", 0.02),
    "board.processor": ({}, "upd77230-table1", 0.02),
    "board.clock_mhz": ({"board[0].processor": "i386-387", "board[0].clock_mhz": 20}, 33,
                        0.02),
    "board.joints": ({}, [1, 3], 0.02),
    "identification.structure": ({}, "armax", 0.02),
    "identification.na": ({}, 3, 0.02),
    "identification.nb": ({}, 3, 0.02),
    "identification.nc": ({}, 1, 0.02),
    "identification.nk": ({}, 2, 0.02),
    "identification.m": ({}, 1, 0.02),
    "identification.forgetting": ({}, 0.99, 0.02),
    "identification.p0": ({}, 10.0, 0.02),
    "identification.theta0": ({}, "physical", 0.02),
    "control.law": ({}, "stpp", 0.05),
    "control.kp": ({}, 50.0, 0.02),
    "control.kd": ({}, 2.0, 0.02),
    "control.stpp_bandwidth_rad_s": (STPP, 30.0, 0.2),
    "control.stpp_warmup": (STPP, 10, 0.2),
    "control.stpp_damping": (STPP, 0.7, 0.2),
    "control.stpp_observer_pole": (STPP, 0.5, 0.2),
    "control.stpp_ramp_tracking": (STPP, False, 0.2),
    "control.stpp_clamp_output": (STPP, False, 0.2),
    "control.stpp_check_r_stable": (STPP, False, 0.2),
    "control.stpp_b_window": ({**STPP, "identification.p0": 1.0}, 1.05, 0.2),
    "bus.timing": ({}, "can", 0.02),
    "bus.bitrate": (CAN, 500_000, 0.02),
    "bus.data_bitrate": ({"bus.timing": "canfd", "bus.backplane": _DELETE}, 8_000_000, 0.02),
    "bus.stuffing": (CAN, "exact", 0.02),
    "bus.backplane": ({}, "SLOW_BACKPLANE", 0.02),
    "bus.dbc": ({}, "MOVED_DBC", 0.02),
    "bus.drop_rate": (CAN, 0.2, 0.02),
    # the plant brakes a joint after 1 cycle without a voltage (half the frames dropped)
    "plant.watchdog_cycles": ({**CAN, "bus.drop_rate": 0.5}, 1, 0.05),
    "bus.bit_error_rate": (CAN, 0.05, 0.02),
    "outputs.trace": ({}, "none", 0.02),
    "outputs.frames": ({}, "misses", 0.02),
    "outputs.jobs": ({}, "none", 0.02),
}
for _k in ("structure", "na", "nb", "nc", "nk", "m", "forgetting", "p0", "theta0"):
    # on joint 3, which moves at once on the file trajectory (joint 1 holds still at first)
    CASES[f"identification.joint.N.{_k}"] = (
        MOVING, CASES[f"identification.{_k}"][1], 0.05)

#: Plant parameter overrides, the changed value (a scalar broadcasts to every joint).
OVERRIDES: dict[str, tuple[object, float]] = {
    "d": ([0.67183, 0.1, 0.15005, 0.4318, 0.0, 0.0], 0.02),
    "a": ([0.0, 0.4, 0.0203, 0.0, 0.0, 0.0], 0.02),
    "alpha": ([1.5, 0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 0.0],
              0.02),
    "qlim_lower": ([-2.7925268031909, 0.78, -3.9269908169872, -1.9198621771938,
                    -1.7453292519943, -4.6425758103049], 0.02),
    "qlim_upper": ([2.7925268031909, 3.9269908169872, -1.569, 2.9670597283904,
                    1.7453292519943, 4.6425758103049], 0.02),
    "mass": ([0.0, 20.0, 4.8, 0.82, 0.34, 0.09], 0.02),
    "com": ([[0.0, 0.0, 0.0], [-0.3, 0.006, 0.2275], [-0.0203, -0.0141, 0.070],
             [0.0, 0.019, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.032]], 0.02),
    "inertia": ([[0.0, 0.35, 0.0], [0.13, 0.524, 0.539], [0.066, 0.086, 0.02],
                 [1.8e-3, 1.3e-3, 1.8e-3], [0.3e-3, 0.4e-3, 0.3e-3],
                 [0.15e-3, 0.15e-3, 0.04e-3]], 0.02),
    "gravity": (9.0, 0.02),
    "Jm": (300e-6, 0.02),
    "G": ([-62.6111, 100.0, -53.7063, 76.0364, 71.923, 76.686], 0.02),
    "B": (3e-3, 0.02),
    "Tc_pos": (0.3, 0.02),
    "Tc_neg": ([-0.435, -0.3, -0.105, -16.9e-3, -14.5e-3, -10.5e-3], 0.02),
    "breakaway_ratio": (3.0, 0.02),
    "Km": (0.2, 0.02),
    "Ka": (0.3, 0.02),
    "Vmax": (0.05, 0.02),
    "dac_range": (5.0, 0.02),
    "dac_bits": (8, 0.02),
    "encoder_cpr": (2000.0, 0.02),
    "qd_max": (0.5, 0.3),
}
for _name, (_value_, _dur) in OVERRIDES.items():
    CASES[f"plant.overrides.{_name}"] = (MOVING if _dur < 0.1 else {}, _value_,
                                         max(_dur, 0.05))

#: Keys whose effect is not there yet -> xfail reason (the lead flips them when it lands).
PENDING: dict[str, str] = {}


def _resolve(value, tmp: Path):
    if value == "MOVED_DBC":
        return _rich_dbc(tmp)
    if value == "SLOW_BACKPLANE":
        return _slow_backplane(tmp)
    if value == "FILE2":
        return _trajectory_csv(tmp, 2.0)
    return value


#: summary.json's copies of the scenario's own values (and the wall clock): a key whose only
#: mark were its echo there would not count as changing the run
ECHOES = ("wall_s", "scenario", "description", "seed", "period_ns", "deadline_ns", "overrun",
          "cycles_planned")


def _outputs(raw: dict, tmp: Path, tag: str) -> dict:
    """The outputs of a run of ``raw``: the files of its run directory that record behaviour
    (trace.json is jobs.csv and frames.log again), and summary.json without the scenario's
    values copied into it; a run refused at load gives its error."""
    from rtemu.engine.run import Emulation
    from rtemu.scenario import load_scenario

    path = tmp / f"{tag}.toml"
    path.write_text(dumps(raw))
    out = tmp / f"{tag}-run"
    try:
        summary = Emulation(load_scenario(path), out=out).run()
    except ScenarioError as exc:  # refused before it ran: the key was read
        return {"refused": str(exc).replace(str(tmp), "")}
    for k in ECHOES:
        summary.pop(k)
    summary["bus"].pop("timing")
    for node in summary["nodes"].values():
        node.pop("processor")
    for joint in summary["joints"].values():
        for k in ("controller", "structure", "law"):
            joint.pop(k)
    files = {p.name: p.read_bytes() for p in sorted(out.iterdir())
             if p.name not in ("summary.json", "trace.json")}
    files["(files)"] = " ".join(sorted(p.name for p in out.iterdir())).encode()
    return {"summary": json.dumps(summary, sort_keys=True), **files}


def _base(patch: dict, duration: float, tmp: Path) -> dict:
    raw = tomllib.loads(BASE_TOML.read_text())
    raw["duration_s"] = duration
    if patch.get("plant.trajectory") == "file":
        raw["plant"]["trajectory_file"] = _trajectory_csv(tmp, 1.0)
    for k, v in patch.items():
        _set(raw, k, v)
    return raw


def test_every_accepted_key_is_covered(tmp_path) -> None:
    keys = accepted_keys(tmp_path)
    assert "plant.overrides.qd_max" in keys and "bus.timing" in keys  # the walk works
    missing = sorted(keys - set(CASES) - set(NO_EFFECT))
    assert not missing, f"accepted keys with neither a case nor a reason: {missing}"
    stale = sorted((set(CASES) | set(NO_EFFECT)) - keys)
    assert not stale, f"cases for keys the reader no longer accepts: {stale}"


_PARAMS: list = [pytest.param(k, marks=pytest.mark.xfail(strict=True, reason=PENDING[k]))
                  if k in PENDING else k for k in [*sorted(CASES), "bus.timing=canfd"]]


@pytest.fixture(scope="module")
def base_runs(tmp_path_factory):
    cache: dict = {}
    tmp = tmp_path_factory.mktemp("keys")

    def get(patch: dict, duration: float) -> dict:
        tag = f"base{len(cache)}"
        key = (json.dumps(patch, sort_keys=True, default=str), duration)
        if key not in cache:
            cache[key] = _outputs(_base(patch, duration, tmp), tmp, tag)
        return cache[key]

    return get, tmp


@pytest.mark.parametrize("key", _PARAMS)
def test_changing_the_key_changes_an_output(key, base_runs) -> None:
    get, tmp = base_runs
    if key == "bus.timing=canfd":  # the FD frames must differ from classic CAN's
        before = get(CAN, 0.02)
        raw = _base({**CAN, "bus.timing": "canfd"}, 0.02, tmp)
    else:
        patch, value, duration = CASES[key]
        before = get(patch, duration)
        raw = _base(patch, duration, tmp)
        path = key.replace("identification.joint.N.", "identification.joint.3.")
        if key == "board.joints":
            raw["plant"]["active_joints"] = [1, 2, 3]
            raw["board"][1]["joints"] = [2]
            raw["board"] = [raw["board"][0], raw["board"][1]]
        if key == "host.joints":
            raw["board"] = raw["board"][:2]
        if key == "plant.active_joints":
            raw["board"] = raw["board"][:2]
        if key.startswith("identification.joint.N."):
            raw.setdefault("identification", {}).setdefault("joint", {}).setdefault("3", {})
        _set(raw, path, copy.deepcopy(_resolve(value, tmp)))
    after = _outputs(raw, tmp, key.replace("/", "_"))
    changed = [name for name in sorted(set(before) | set(after))
               if before.get(name) != after.get(name)]
    assert changed, f"{key}: no output changed"


def test_no_effect_keys_do_what_they_say(tmp_path) -> None:
    raw = _base({}, 0.005, tmp_path)
    raw["name"], raw["description"], raw["bus"]["log"] = "renamed", "other words", "frames.asc"
    out = _outputs(raw, tmp_path, "renamed")
    from rtemu.report.rundir import read_summary

    summary = read_summary(tmp_path / "renamed-run")
    assert summary["scenario"] == "renamed" and summary["description"] == "other words"
    assert "frames.asc" in out and "frames.log" not in out
