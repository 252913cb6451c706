"""Loading processor profiles: names, clocks, and malformed files rejected with clear messages."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from firmware_model import OpCount, ProfileError, load_processor

MINIMAL = """\
[profile]
name = "tiny"
kind = "datasheet"
summary = "a minimal valid profile"

[clock]
cycle_ns = { value = 150, source = "test", mark = "A" }

[cost]
unit = "cycles"
issue = "paired"
job = { value = 3, source = "test", mark = "A" }
mul = { value = 1, source = "test", mark = "S" }
add = { value = 1, source = "test", mark = "S" }
cmp = { value = 2, source = "test", mark = "A" }
sqrt = { value = 20, source = "test", mark = "A" }

[cost.div]
seed = { value = 4, source = "test", mark = "A" }
iterations = { value = 3, source = "test", mark = "A" }
per_iteration = { value = 4, source = "test", mark = "A" }

[cost.unpaired]
note = "test"
mul = { value = 1, source = "test", mark = "A" }
add = { value = 0.5, source = "test", mark = "A" }

[frame]
unit = "cycles"
word_bytes = { value = 4, source = "test", mark = "A" }
header_words = { value = 1, source = "test", mark = "A" }
per_word = { value = 3, source = "test", mark = "A" }
per_frame = { value = 4, source = "test", mark = "A" }
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def test_minimal_profile_loads_and_costs(tmp_path: Path) -> None:
    model = load_processor(_write(tmp_path, MINIMAL))
    assert model.name == "tiny"
    # 3 + max(10, 4) + 10*1 + 4*0.5 + 1*(4 + 3*4) = 41 cycles of 150 ns
    assert model.cost_ns(OpCount(mul=10, add=4, div=1)) == 41 * 150
    # 4 + (ceil(5/4) + 1) * 3 = 13 cycles
    assert model.frame_ns(5) == 13 * 150


# (name, old text, new text, fragments the message must contain)
MALFORMED = [
    ("missing op kind", 'add = { value = 1, source = "test", mark = "S" }\n', "",
     ["'cost.add'", "missing"]),
    ("missing table", '[clock]\ncycle_ns = { value = 150, source = "test", mark = "A" }\n', "",
     ["'clock'", "missing"]),
    ("unknown table", "[frame]\n", "[framez]\n", ["'framez'", "unknown key"]),
    ("negative cycle time", "cycle_ns = { value = 150", "cycle_ns = { value = -150",
     ["'clock.cycle_ns.value'", "> 0", "-150"]),
    ("zero cycle time", "cycle_ns = { value = 150", "cycle_ns = { value = 0",
     ["'clock.cycle_ns.value'", "> 0"]),
    ("negative op cost", 'mul = { value = 1, source = "test", mark = "S" }',
     'mul = { value = -1, source = "test", mark = "S" }', ["'cost.mul.value'", ">= 0"]),
    ("unknown op kind", "[cost.div]", 'fma = { value = 1, source = "t", mark = "A" }\n[cost.div]',
     ["'cost.fma'", "unknown op kind 'fma'", "mul"]),
    ("wrong type string", "cycle_ns = { value = 150", 'cycle_ns = { value = "150"',
     ["'clock.cycle_ns.value'", "expected a number", "str"]),
    ("wrong type bool", "job = { value = 3", "job = { value = true",
     ["'cost.job.value'", "expected a number", "bool"]),
    ("bare number without source", 'job = { value = 3, source = "test", mark = "A" }',
     "job = 3", ["'cost.job'", "expected a sourced number"]),
    ("missing source", 'job = { value = 3, source = "test", mark = "A" }',
     'job = { value = 3, mark = "A" }', ["'cost.job.source'", "missing"]),
    ("empty source", 'job = { value = 3, source = "test", mark = "A" }',
     'job = { value = 3, source = " ", mark = "A" }', ["'cost.job.source'", "non-empty"]),
    ("unknown mark", 'job = { value = 3, source = "test", mark = "A" }',
     'job = { value = 3, source = "test", mark = "X" }', ["'cost.job.mark'", "'X'"]),
    ("typo in a number entry", 'job = { value = 3, source = "test", mark = "A" }',
     'job = { value = 3, source = "test", mark = "A", vlaue = 4 }',
     ["'cost.job.vlaue'", "unknown key"]),
    ("fractional iterations", "iterations = { value = 3,", "iterations = { value = 2.5,",
     ["'cost.div.iterations.value'", "integer"]),
    ("iterations without per_iteration", 'per_iteration = { value = 4, source = "test", '
     'mark = "A" }\n', "", ["'cost.div'", "together"]),
    ("unknown issue", 'issue = "paired"', 'issue = "superscalar"',
     ["'cost.issue'", "'superscalar'", "paired"]),
    ("unknown unit", 'unit = "cycles"\nissue', 'unit = "clocks"\nissue',
     ["'cost.unit'", "'clocks'"]),
    ("unpaired with sequential issue", 'issue = "paired"', 'issue = "sequential"',
     ["'cost.unpaired'", "paired"]),
    ("frame unit differs", '[frame]\nunit = "cycles"', '[frame]\nunit = "ns"',
     ["'frame.unit'", "'ns'"]),
    ("zero word size", "word_bytes = { value = 4", "word_bytes = { value = 0",
     ["'frame.word_bytes.value'", "> 0"]),
    ("both cycle and clock", "[clock]\n",
     '[clock]\nmhz = { value = 20, source = "t", mark = "A" }\n', ["'clock'", "exactly one"]),
    ("bad kind", 'kind = "datasheet"', 'kind = "guess"', ["'profile.kind'", "calibrated"]),
    ("invalid toml", "[cost]\n", "[cost\n", ["invalid TOML"]),
]


@pytest.mark.parametrize(("case", "old", "new", "fragments"), MALFORMED,
                         ids=[m[0] for m in MALFORMED])
def test_malformed_profile_is_rejected(tmp_path: Path, case: str, old: str, new: str,
                                       fragments: list[str]) -> None:
    assert old in MINIMAL, case
    path = _write(tmp_path, MINIMAL.replace(old, new, 1))
    with pytest.raises(ProfileError) as info:
        load_processor(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, message


CLOCK_MHZ = """\
[clock]
mhz = { value = 20, source = "t", mark = "A" }
choices_mhz = { values = [16, 20], source = "t", mark = "V" }
"""


def test_default_clock_must_be_among_the_choices(tmp_path: Path) -> None:
    text = MINIMAL.replace('[clock]\ncycle_ns = { value = 150, source = "test", mark = "A" }\n',
                           CLOCK_MHZ.replace("[16, 20]", "[16, 25]"))
    with pytest.raises(ProfileError, match=r"clock\.mhz.*not among"):
        load_processor(_write(tmp_path, text))


def test_profile_error_is_a_value_error() -> None:
    assert issubclass(ProfileError, ValueError)


def test_unknown_name_lists_the_shipped_profiles() -> None:
    with pytest.raises(ProfileError, match=r"unknown processor profile 'z80'.*upd77230"):
        load_processor("z80")


def test_missing_path_is_named(tmp_path: Path) -> None:
    path = tmp_path / "absent.toml"
    with pytest.raises(ProfileError, match="no such profile file"):
        load_processor(path)


@pytest.mark.parametrize("mhz", [16, 20, 25, 33])
def test_clock_by_suffix_or_argument_agree(mhz: int) -> None:
    by_name = load_processor(f"i386-387@{mhz}MHz")
    by_arg = load_processor("i386-387", clock_mhz=mhz)
    ops = OpCount(mul=100, add=90, div=1, cmp=1)
    assert by_name.name == by_arg.name == f"i386-387@{mhz}MHz"
    assert by_name.cost_ns(ops) == by_arg.cost_ns(ops)
    assert by_name.clock_mhz == mhz


def test_default_clock_is_20_mhz() -> None:
    model = load_processor("i386-387")
    assert model.name == "i386-387@20MHz"
    assert model.cycle_ns == 50.0
    assert load_processor("i386-387@20mhz").name == model.name
    assert load_processor("i386-387@20").name == model.name


def test_firmware_model_never_imports_rtemu() -> None:
    code = ("import sys, firmware_model; firmware_model.load_processor('upd77230');"
            " print(any(m == 'rtemu' or m.startswith('rtemu.') for m in sys.modules))")
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert got.stdout.strip() == "False"


def test_faster_clock_is_cheaper() -> None:
    ops = OpCount(mul=359, add=257, div=1, cmp=1)
    costs = [load_processor("i386-387", clock_mhz=c).cost_ns(ops) for c in (16, 20, 25, 33)]
    assert costs == sorted(costs, reverse=True)
    assert len(set(costs)) == 4


@pytest.mark.parametrize(("name", "kwargs", "pattern"), [
    ("i386-387", {"clock_mhz": 40}, r"offers clocks \[16, 20, 25, 33\] MHz, not 40 MHz"),
    ("i386-387@12MHz", {}, r"not 12 MHz"),
    ("i386-387@25MHz", {"clock_mhz": 33}, r"disagrees with clock_mhz=33"),
    ("upd77230", {"clock_mhz": 20}, r"fixed cycle time \(150 ns\)"),
    ("upd77230@20MHz", {}, r"fixed cycle time"),
    ("i386-387", {"clock_mhz": -5}, r"clock_mhz must be a number > 0"),
])
def test_bad_clock_requests_are_rejected(name: str, kwargs: dict, pattern: str) -> None:
    with pytest.raises(ProfileError, match=pattern):
        load_processor(name, **kwargs)


def test_frame_ns_rejects_bad_sizes() -> None:
    model = load_processor("upd77230")
    for bad in (-1, 1.5, True):
        with pytest.raises(ProfileError, match="n_bytes"):
            model.frame_ns(bad)
    assert model.frame_ns(np.int64(8)) == model.frame_ns(8)
    with pytest.raises(ProfileError, match="kind_cost_ns"):
        model.kind_cost_ns("fma")


def test_upd77230_parallel_issue_and_software_divide() -> None:
    model = load_processor("upd77230")
    base = model.cost_ns(OpCount())
    # paired: adds hide under multiplies up to the multiply count, apart from their store share
    only_mul = model.cost_ns(OpCount(mul=100)) - base
    both = model.cost_ns(OpCount(mul=100, add=100)) - base
    assert only_mul == 100 * 2 * 150           # slot + K/L load
    assert both == (100 + 100 + 50) * 150      # max(100, 100) + 100 + 0.5*100
    # a divide is a software reciprocal: 4 + 3*4 + 3 = 19 cycles
    assert model.cost_ns(OpCount(div=1)) - base == 19 * 150


def test_a_relative_profile_path_in_another_directory_is_another_file(tmp_path, monkeypatch):
    # profiles are parsed once per file version; two files of the same size and mtime that one
    # relative path names from two directories are two versions
    import os

    paths = []
    for d, name in (("a", "tiny"), ("b", "tinz")):
        (tmp_path / d).mkdir()
        paths.append(_write(tmp_path / d, MINIMAL.replace('name = "tiny"', f'name = "{name}"')))
    for p in paths:
        os.utime(p, ns=(10**18, 10**18))
    got = []
    for p in paths:
        monkeypatch.chdir(p.parent)
        got.append(load_processor(p.name).name)
    assert got == ["tiny", "tinz"]
