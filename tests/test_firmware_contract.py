"""The processor-profile contract, re-run for every shipped profile (and every i386 clock)."""

from __future__ import annotations

import math
from fractions import Fraction

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import firmware as naive

from firmware_model import OP_KINDS, OpCount, available_processors, load_processor
from firmware_model._profile import MARKS

CLOCKS = (16, 20, 25, 33)
PROFILES = ["upd77230", "upd77230-table1", *(f"i386-387@{c}MHz" for c in CLOCKS)]

counts = st.builds(OpCount, **{k: st.integers(0, 5000) for k in OP_KINDS})


def _clock(name: str) -> float | None:
    return float(name.split("@")[1].removesuffix("MHz")) if "@" in name else None


def test_every_shipped_profile_is_in_the_suite() -> None:
    assert {p.split("@")[0] for p in PROFILES} == set(available_processors())


@pytest.fixture(params=PROFILES)
def model(request: pytest.FixtureRequest):
    return load_processor(request.param)


def test_zero_ops_cost_only_the_fixed_overhead(model) -> None:
    # the job's parts as written in the file, summed here and scaled by the clock
    job = sum((n.value for n in model.numbers if n.path.startswith("cost.job")), Fraction(0))
    scale = model.cycle_ns_exact if model.unit == "cycles" else Fraction(1)
    expected = math.ceil(job * scale)
    got = model.cost_ns(OpCount())
    assert got == expected
    assert got > 0


@settings(max_examples=60, deadline=None)
@given(ops=counts, kind=st.sampled_from(OP_KINDS), extra=st.integers(1, 500))
@pytest.mark.parametrize("name", PROFILES)
def test_cost_is_monotone_in_each_kind(name: str, ops: OpCount, kind: str, extra: int) -> None:
    model = load_processor(name)
    more = ops + OpCount(**{kind: extra})
    assert model.cost_ns(more) >= model.cost_ns(ops)


@pytest.mark.parametrize("kind", OP_KINDS)
def test_one_op_of_any_kind_costs_something(model, kind: str) -> None:
    assert model.cost_ns(OpCount(**{kind: 1})) > model.cost_ns(OpCount())
    assert model.cost_ns(OpCount(**{kind: 1000})) > model.cost_ns(OpCount(**{kind: 999}))


@settings(max_examples=80, deadline=None)
@given(ops=counts)
@pytest.mark.parametrize("name", PROFILES)
def test_cost_is_integer_ns_and_matches_the_reference(name: str, ops: OpCount) -> None:
    model = load_processor(name)
    got = model.cost_ns(ops)
    expected = naive.cost_ns(model.path, ops.as_dict(), _clock(name))
    assert type(got) is int
    assert got == expected


@pytest.mark.parametrize("n_bytes", [0, 1, 2, 3, 4, 5, 8, 9, 64])
def test_frame_ns_matches_the_reference(model, n_bytes: int) -> None:
    got = model.frame_ns(n_bytes)
    expected = naive.frame_ns(model.path, n_bytes, _clock(model.name))
    assert type(got) is int
    assert got == expected
    assert got > 0
    assert model.frame_ns(n_bytes + 1) >= got


def test_describe_names_a_source_for_every_number(model) -> None:
    text = model.describe()
    file_paths = naive.sourced_paths(model.path)
    assert sorted(n.path for n in model.numbers) == sorted(file_paths)
    for number in model.numbers:
        assert number.source.strip()
        assert number.mark in MARKS
        assert f"{number.path} = " in text
        assert number.source in text
    assert model.name in text


def test_cost_model_is_deterministic_across_loads(model) -> None:
    again = load_processor(model.name)
    ops = OpCount(mul=359, add=257, div=1, cmp=1)
    assert again.cost_ns(ops) == model.cost_ns(ops)
