"""Fuzz the scenario loader over random TOML trees grown from the shipped scenarios: random
keys, types, values and encodings. Whatever it reads, it returns a scenario or raises a
ScenarioError naming the file, the key, the expectation and what it found; an accepted one
passes the pre-run checks or fails them the same way, and a few cycles of it run (issue 13).
"""

from __future__ import annotations

import copy
import datetime as dt
import math
import tomllib
import warnings

from fuzz_support import Tally, fuzz_settings, toml_text
from hypothesis import given
from hypothesis import strategies as st

from rtemu._scenario_reader import pre_run_checks
from rtemu.engine.budget import static_budget
from rtemu.engine.run import Emulation
from rtemu.errors import RtemuError, ScenarioError
from rtemu.resources import scenario_dir
from rtemu.scenario import load_scenario, with_overrides

SHIPPED = {p.name: tomllib.loads(p.read_text()) for p in sorted(scenario_dir().glob("*.toml"))}


def _keys(tree: object, out: set[str]) -> set[str]:
    if isinstance(tree, dict):
        for k, v in tree.items():
            out.add(k)
            _keys(v, out)
    elif isinstance(tree, list):
        for v in tree:
            _keys(v, out)
    return out


KEYS = sorted(_keys(SHIPPED, set()) | {
    "overrides", "mirror", "interface", "channel", "joint", "trajectory_file", "dbc",
    "data_bitrate", "clock_mhz", "substep_us", "payload_kg", "drop_rate", "bit_error_rate",
    "stuffing", "deadline_us", "theta0", "kp", "kd", "qd_max", "mass", "Jm", "inertia", "G",
    "stpp_observer_pole", "stpp_b_window", "log", "1", "4", "7"})
WORDS = ["", "frames.log", "frames.blf", "x.asc", "../x", "/dev/null", "/", "nope", "file",
         "fast", "slow", "can", "canfd", "ideal", "backplane", "pc-at", "hold", "skip-next",
         "apply-late", "varmax", "arma", "harmax", "pd", "stpp", "physical", "zero", "worst",
         "exact", "none", "upd77230", "i386-387", "i386-387@33MHz", "virtual", "socketcan",
         "rtemu.dbc", "trajectory.csv", "é", "\t", "a\nb", "😀"]

scalars = st.one_of(
    st.integers(-3, 8), st.integers(),
    st.sampled_from([0, 1, -1, 6, 7, 1000, 1_000_000, 2**31, 2**63, -(2**63), 10**30]),
    st.floats(), st.sampled_from([0.0, -0.0, 1e-9, 0.999, 1.0, 1e300, math.inf, math.nan]),
    st.booleans(), st.text(max_size=10), st.sampled_from(WORDS),
    st.datetimes(min_value=dt.datetime(1, 1, 1), max_value=dt.datetime(9999, 1, 1)),
    st.dates(), st.times(),
)
values = st.recursive(
    scalars, lambda inner: st.lists(inner, max_size=6)
    | st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=6), inner, max_size=4),
    max_leaves=5)


def _near(value: object) -> st.SearchStrategy:
    """Values of the same kind as ``value``, mostly valid-looking: the unusual but accepted
    scenarios are where a run can fail after it started."""
    if isinstance(value, bool):
        return st.booleans()
    if isinstance(value, int):
        return st.integers(min(value, 0) * 10 - 3, max(value, 0) * 10 + 3) | st.sampled_from(
            [1, 2, 3, 4, 5, 6, 10, 50, 999, 1000, 1001])
    if isinstance(value, float):
        a, b = (value / 100, value * 100) if value else (-1.0, 1.0)
        return st.floats(min(a, b), max(a, b), allow_nan=False)
    if isinstance(value, str):
        return st.sampled_from(WORDS)
    if isinstance(value, list):
        return st.lists(st.integers(0, 7), max_size=6, unique=True) if all(
            isinstance(v, int) for v in value) else st.just(value[: len(value) // 2])
    return values


def _mutate(tree: dict, data: st.DataObject, tame: bool) -> None:
    """One random change somewhere in ``tree``: set, delete or add a key, or set a list
    element; ``tame``: only a value of the same kind set (mostly accepted scenarios)."""
    node: object = tree
    for _ in range(data.draw(st.integers(0, 4))):
        children = (list(node.values()) if isinstance(node, dict)
                    else node if isinstance(node, list) else [])
        children = [c for c in children if isinstance(c, (dict, list))]
        if not children:
            break
        node = data.draw(st.sampled_from(children))
    if isinstance(node, list) and not tame:
        if node and data.draw(st.booleans()):
            node[data.draw(st.integers(0, len(node) - 1))] = data.draw(values)
        else:
            node.append(data.draw(values))
        return
    if isinstance(node, list):
        return
    op = "set" if tame else data.draw(st.sampled_from(["set", "delete", "add"]))
    if op != "add" and node:
        key = data.draw(st.sampled_from(sorted(node)))
        if op == "delete":
            del node[key]
        else:
            near = tame or data.draw(st.booleans())
            node[key] = data.draw(_near(node[key]) if near else values)
    else:
        node[data.draw(st.sampled_from(KEYS) | st.text(max_size=8))] = data.draw(values)


def _encode(text: str, data: st.DataObject) -> bytes:
    how = data.draw(st.sampled_from(["utf-8"] * 6 + ["bom", "utf-16", "latin-1", "flip",
                                                      "cut"]))
    raw = text.encode("utf-8")
    if how == "bom":
        return b"\xef\xbb\xbf" + raw
    if how == "utf-16":
        return text.encode("utf-16")
    if how == "latin-1":
        return text.encode("latin-1", "replace")
    if how == "cut":
        return raw[: data.draw(st.integers(0, len(raw)))]
    if how == "flip" and raw:
        b = bytearray(raw)
        for _ in range(data.draw(st.integers(1, 4))):
            b[data.draw(st.integers(0, len(b) - 1))] = data.draw(st.integers(0, 255))
        return bytes(b)
    return raw


def _check_error(exc: BaseException, path) -> None:
    assert isinstance(exc, ScenarioError), f"{type(exc).__name__}: {exc}"
    text = str(exc)
    assert "\n" not in text.strip() or "not valid TOML" in text, text
    assert text.startswith(str(path)), text
    assert ("expected" in text and "found" in text) or "not valid TOML" in text \
        or "cannot read" in text, text


def test_fuzz_scenario_loader(tmp_path_factory) -> None:
    tally = Tally("scenario loader")
    root = tmp_path_factory.mktemp("fuzz-scenario")
    (root / "trajectory.csv").write_text("t_s,q1\n0,0\n0.01,0.1\n0.02,0.2\n")

    @fuzz_settings(150)
    @given(st.data())
    def one(data: st.DataObject) -> None:
        base = data.draw(st.sampled_from(sorted(SHIPPED)))
        tree = copy.deepcopy(SHIPPED[base])
        tame = data.draw(st.booleans())
        for _ in range(data.draw(st.integers(1, 3))):
            _mutate(tree, data, tame)
        try:
            text = toml_text(tree)
        except (TypeError, ValueError):
            return
        raw = text.encode("utf-8") if tame else _encode(text, data)
        tally.input(raw)
        path = root / "s.toml"
        path.write_bytes(raw)
        try:
            s = load_scenario(path)
        except RtemuError as exc:
            _check_error(exc, path)
            tally.outcome("rejected at load")
            return
        try:
            pre_run_checks(s)
            static_budget(s)
        except RtemuError as exc:
            _check_error(exc, path)
            tally.outcome("rejected before the run")
            return
        tally.outcome("accepted")
        # a few cycles of it, when they are cheap to emulate (plant sub-steps per cycle)
        if s.period_ns // s.plant.substep_ns <= 2000:
            short = with_overrides(s, duration_s=min(s.duration_s, 5 * s.period_ns / 1e9))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                Emulation(short).run()
            tally.outcome("ran 5 cycles")

    one()
    tally.report()
    assert len(tally.seen) >= fuzz_settings(150).max_examples // 2  # mostly distinct
