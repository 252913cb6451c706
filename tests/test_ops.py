"""firmware_model.OpCount: the cost model's input record."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_model import N_OP_KINDS, OP_KINDS, OpCount, new_counter

counts = st.builds(OpCount, *[st.integers(0, 10**9) for _ in range(N_OP_KINDS)])


def test_defaults_are_zero() -> None:
    assert OpCount().as_tuple() == (0,) * N_OP_KINDS
    assert OpCount(mul=2).as_dict() == {"mul": 2, "add": 0, "div": 0, "sqrt": 0, "cmp": 0}


@given(counts, counts)
def test_addition_is_elementwise(a: OpCount, b: OpCount) -> None:
    got = a + b
    assert got.as_tuple() == tuple(x + y for x, y in zip(a.as_tuple(), b.as_tuple(), strict=True))
    assert (3 * a).as_tuple() == tuple(3 * x for x in a.as_tuple())


@given(counts)
def test_array_round_trip(a: OpCount) -> None:
    assert OpCount.from_array(a.to_array()) == a
    assert OpCount.from_mapping(a.as_dict()) == a


def test_counter_array_layout() -> None:
    ops = new_counter()
    assert ops.dtype == np.int64 and ops.shape == (len(OP_KINDS),)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"mul": -1}, ValueError, "mul must be >= 0"),
        ({"add": 1.5}, TypeError, "add must be an integer"),
        ({"div": True}, TypeError, "div must be an integer"),
    ],
)
def test_bad_counts_are_rejected(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        OpCount(**kwargs)


def test_unknown_kind_is_named() -> None:
    with pytest.raises(ValueError, match="unknown op kind.*'fma'"):
        OpCount.from_mapping({"fma": 1})
