"""Counted operations of the compiled RLS update = closed form = instrumented reference."""

from __future__ import annotations

import numpy as np
import pytest
from naive.rls import CountedRls

from rtemu.ident import OpCount, Rls, identify, make_structure, ops_per_update

# (kind, orders): every structure, with the paper's orders and with others that move each term
CASES = [
    ("arma", {}),
    ("arma", {"na": 1, "nb": 1}),
    ("arma", {"na": 3, "nb": 2, "nk": 3}),
    ("marma", {}),
    ("marma", {"na": 1, "nb": 3, "nk": 2}),
    ("armax", {}),
    ("armax", {"nc": 1}),
    ("armax", {"na": 3, "nb": 1, "nc": 3, "nk": 2}),
    ("harmax", {}),
    ("harmax", {"m": 1}),
    ("harmax", {"na": 1, "nb": 3, "nc": 1, "m": 4, "nk": 2}),
    ("varmax", {}),
    ("varmax", {"m": 1}),
    ("varmax", {"nb": 1, "m": 3}),
    ("varmax", {"na": 3, "nb": 4, "nc": 1, "m": 1, "nk": 2}),
]
IDS = [
    f"{kind}-{'-'.join(f'{k}{v}' for k, v in orders.items()) or 'paper'}" for kind, orders in CASES
]


def _as_dict(ops: OpCount) -> dict[str, int]:
    return ops.as_dict()


@pytest.mark.parametrize(("kind", "orders"), CASES, ids=IDS)
@pytest.mark.parametrize(
    ("forgetting", "max_trace"), [(1.0, 1e300), (0.95, None), (0.9, 1.0)],
    ids=["guard-never", "default", "guard-fires"],
)
def test_counted_ops_equal_closed_form_and_reference(
    kind: str, orders: dict, forgetting: float, max_trace: float | None,
    rng: np.random.Generator,
) -> None:
    structure = make_structure(kind, **orders)
    p0 = 1000.0
    bound = structure.n_params * p0 if max_trace is None else max_trace
    rls = Rls(structure, forgetting=forgetting, p0=p0, max_trace=max_trace)
    reference = CountedRls(structure, forgetting=forgetting, p0=p0, max_trace=bound)
    u = rng.uniform(-1.0, 1.0, 25)
    y = rng.normal(0.0, 1.0, 25)
    for k in range(u.size):
        got_e = rls.update(u[k], y[k])
        expected_e, expected_ops = reference.step(u[k], y[k])
        got_ops = rls.ops_last
        fired = reference.guard[-1]
        assert _as_dict(got_ops) == expected_ops, f"step {k}"
        assert got_ops == ops_per_update(structure, safeguard_active=fired), f"step {k}"
        np.testing.assert_allclose(got_e, expected_e, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rls.theta, reference.theta_values, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(rls.P, reference.P_values, rtol=1e-7, atol=1e-9 * p0)
    if max_trace == 1e300:
        assert not any(reference.guard)
    if max_trace == 1.0:
        assert any(reference.guard)  # both paths are exercised


@pytest.mark.parametrize(("kind", "orders"), CASES, ids=IDS)
def test_identify_reports_counted_ops(
    kind: str, orders: dict, rng: np.random.Generator
) -> None:
    structure = make_structure(kind, **orders)
    n = 300
    u = rng.uniform(-1.0, 1.0, n)
    y = np.convolve(u, [0.0, 0.5, 0.3])[:n] + rng.normal(0.0, 0.1, n)
    got = identify(structure, u, y, forgetting=0.95)
    nominal = ops_per_update(structure)
    guarded = ops_per_update(structure, safeguard_active=True)
    assert got.ops_per_update == nominal
    assert got.ops_safeguarded == guarded
    n_guard = int(got.safeguard.sum())
    assert got.ops == nominal * (n - n_guard) + guarded * n_guard


def test_a_posteriori_residual_shortcut_matches_direct(rng: np.random.Generator) -> None:
    # e_post = e * mu / d saves p mul + p add; check it equals y - theta_new' phi
    structure = make_structure("varmax")
    reference = CountedRls(structure, forgetting=0.95, p0=100.0, max_trace=1200.0)
    for _ in range(40):
        reference.step(rng.uniform(-1, 1), rng.normal())
    np.testing.assert_allclose(reference.e, reference.e_post_direct, rtol=1e-8, atol=1e-12)


# The paper's orders n = 2, m = 2: the figures quoted in ops_per_update's docstring.
@pytest.mark.parametrize(
    ("kind", "mul", "add"),
    [("arma", 55, 37), ("marma", 78, 54), ("armax", 107, 74), ("harmax", 175, 123),
     ("varmax", 359, 257)],
)
def test_paper_orders_counts_as_documented(kind: str, mul: int, add: int) -> None:
    got = ops_per_update(make_structure(kind))
    assert (got.mul, got.add, got.div, got.cmp) == (mul, add, 1, 1)
    assert f"{kind.upper():8}  {make_structure(kind).n_params:<2}  {mul} / {add}" in (
        ops_per_update.__doc__ or ""
    )
