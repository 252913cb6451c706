"""Model structures: parameter counts, names, layouts, history lengths."""

from __future__ import annotations

import numpy as np
import pytest

from rtemu.ident import KINDS, make_structure
from rtemu.ident.kernel import _hist_len


@pytest.mark.parametrize(
    ("kind", "orders", "names"),
    [
        ("arma", {}, "a1 a2 b1 b2"),
        ("marma", {}, "a1 a2 b1 b2 h"),
        ("armax", {}, "a1 a2 b1 b2 c1 c2"),
        ("harmax", {}, "a1 a2 b1 b2 c1 c2 n1 n2"),
        ("varmax", {}, "a1 a2 b1 b2 c1 c2 v00 v01 v02 v11 v12 v22"),
        ("arma", {"na": 3, "nb": 1, "nc": 5, "m": 4}, "a1 a2 a3 b1"),
        ("armax", {"na": 1, "nb": 1, "nc": 3, "m": 4}, "a1 b1 c1 c2 c3"),
        ("harmax", {"nc": 1, "m": 3}, "a1 a2 b1 b2 c1 n1 n2 n3"),
        ("varmax", {"na": 1, "nb": 1, "nc": 1, "m": 1}, "a1 b1 c1 v00 v01 v11"),
    ],
)
def test_names_and_counts(kind: str, orders: dict, names: str) -> None:
    got = make_structure(kind, **orders)
    assert got.names == tuple(names.split())
    assert got.n_params == len(names.split())
    assert got.kind == kind


def test_paper_orders_give_4_5_6_8_12_parameters() -> None:
    assert [make_structure(k).n_params for k in KINDS] == [4, 5, 6, 8, 12]


@pytest.mark.parametrize("kind", KINDS)
def test_layout_matches_fields(kind: str) -> None:
    s = make_structure(kind, na=3, nb=2, nc=2, nk=2, m=3)
    assert s.layout.dtype == np.int64
    assert s.layout.tolist() == [KINDS.index(kind), s.na, s.nb, s.nc, s.nk, s.m, s.n_params]
    assert not s.layout.flags.writeable
    assert _hist_len(np.array(s.layout)) == s.hist_len


def test_unused_orders_are_zero_and_kind_is_case_insensitive() -> None:
    s = make_structure("ARMA", nc=4, m=3)
    assert (s.kind, s.nc, s.m) == ("arma", 0, 0)
    assert make_structure("armax", m=3).m == 0


def test_varmax_history_covers_the_longest_input_lag() -> None:
    # u(k-nk-m) is needed even when nb is short: nk - 1 + max(nb, m + 1) past inputs
    s = make_structure("varmax", na=1, nb=1, nc=1, nk=2, m=3)
    assert s.past_len == 1 + (2 - 1 + 4) + 1
    assert s.hist_len == s.past_len + 2 * s.n_params  # then the kernel's work slots


def test_structures_compare_by_value_and_print_orders() -> None:
    assert make_structure("harmax") == make_structure("harmax", na=2)
    assert str(make_structure("harmax")) == "HARMAX(na=2, nb=2, nc=2, nk=1, m=2; p=8)"
