"""RLS against batch least squares and known systems; tracking, long-run safety, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from naive.rls import batch_ls, phi_row, regressor_matrix, simulate

from rtemu._numba import njit
from rtemu.ident import KINDS, Rls, identify, make_structure, regressors
from rtemu.ident.kernel import _hist_len, _push_input, _rls_update

# True systems, theta in structure.names order (paper orders na = nb = nc = m = 2, nk = 1).
TRUE = {
    "arma": [1.5, -0.7, 1.0, 0.5],
    "marma": [1.5, -0.7, 1.0, 0.5, 0.2],
    "armax": [1.5, -0.7, 1.0, 0.5, 0.5, 0.2],
    "harmax": [1.5, -0.7, 1.0, 0.5, 0.5, 0.2, 0.3, -0.1],
    "varmax": [1.5, -0.7, 1.0, 0.5, 0.5, 0.2, 0.3, -0.2, 0.1, 0.15, -0.1, 0.05],
}


def _system_data(kind, rng, n, noise, **orders):
    structure = make_structure(kind, **orders)
    theta = np.array(TRUE[kind]) if not orders else rng.uniform(-0.2, 0.2, structure.n_params)
    u = rng.uniform(-1.0, 1.0, n)
    y = simulate(structure, theta, u, rng.normal(0.0, noise, n))
    return structure, theta, u, y


@pytest.mark.parametrize("kind", KINDS)
def test_regressors_match_definitions(kind: str, rng: np.random.Generator) -> None:
    structure = make_structure(kind, na=3, nb=2, nc=2, nk=2, m=2)
    u, y, e = rng.normal(size=(3, 50))
    got = regressors(structure, u, y, e)
    expected = regressor_matrix(structure, u, y, e)
    np.testing.assert_allclose(got, expected, rtol=1e-14)  # x*x*x vs x**3 may round apart


@pytest.mark.parametrize("kind", ["arma", "marma"])
@pytest.mark.parametrize("orders", [{}, {"na": 3, "nb": 1, "nk": 2}])
def test_mu_one_reaches_batch_least_squares(
    kind: str, orders: dict, rng: np.random.Generator
) -> None:
    structure = make_structure(kind, **orders)
    n = 2000
    u = rng.uniform(-1.0, 1.0, n)
    y = simulate(structure, rng.uniform(-0.3, 0.3, structure.n_params), u, rng.normal(0, 0.2, n))
    got = identify(structure, u, y, forgetting=1.0, p0=1e8).theta[-1]
    expected = batch_ls(regressor_matrix(structure, u, y), y)
    np.testing.assert_allclose(got, expected, rtol=1e-6)


@pytest.mark.parametrize("kind", ["armax", "harmax", "varmax"])
def test_extended_ls_equals_batch_ls_over_its_own_regressors(
    kind: str, rng: np.random.Generator
) -> None:
    # RLS is exact LS over the rows it used; for ELS those rows hold its own a-posteriori
    # residuals, rebuilt here from the theta history with the definitions.
    structure, _, u, y = _system_data(kind, rng, 1500, 0.1)
    result = identify(structure, u, y, forgetting=1.0, p0=1e8)
    s, e_post, rows = structure, [], []
    for k in range(y.size):
        row = phi_row(s.kind, s.na, s.nb, s.nc, s.nk, s.m, u, y, e_post, k)
        rows.append(row)
        e_post.append(y[k] - float(np.dot(result.theta[k], row)))
    expected = batch_ls(np.array(rows), y)
    np.testing.assert_allclose(result.theta[-1], expected, rtol=1e-6)


@pytest.mark.parametrize("kind", ["armax", "harmax", "varmax"])
def test_armax_family_recovers_noise_free_system(kind: str, rng: np.random.Generator) -> None:
    structure, theta, u, y = _system_data(kind, rng, 2000, 0.0)
    result = identify(structure, u, y, forgetting=1.0, p0=1e6)
    not_c = [i for i, name in enumerate(structure.names) if not name.startswith("c")]
    np.testing.assert_allclose(result.theta[-1][not_c], theta[not_c], rtol=1e-6, atol=1e-6)
    assert np.abs(result.error[-200:]).max() < 1e-6


@pytest.mark.parametrize("kind", KINDS)
def test_each_structure_recovers_its_true_system(kind: str, rng: np.random.Generator) -> None:
    structure, theta, u, y = _system_data(kind, rng, 6000, 0.1)
    got = identify(structure, u, y, forgetting=1.0).theta[-1]
    np.testing.assert_allclose(got, theta, atol=0.05)


def test_parameter_jump_tracked_with_forgetting_only(rng: np.random.Generator) -> None:
    structure = make_structure("arma")
    n = 4000
    u = rng.uniform(-1.0, 1.0, n)
    noise = rng.normal(0.0, 0.02, n)
    before, after = np.array(TRUE["arma"]), np.array([1.5, -0.7, 2.0, 0.5])
    y = np.concatenate([
        simulate(structure, before, u, noise)[: n // 2],
        np.zeros(n - n // 2),
    ])
    for k in range(n // 2, n):  # same system, b1 doubled from the middle on
        y[k] = np.dot(after, phi_row("arma", 2, 2, 0, 1, 0, u, y, noise, k)) + noise[k]
    tracked = identify(structure, u, y, forgetting=0.95).theta[-1]
    frozen = identify(structure, u, y, forgetting=1.0).theta[-1]
    np.testing.assert_allclose(tracked, after, atol=0.02)
    assert abs(frozen[2] - after[2]) > 0.3


# not cached: a cached caller would keep a stale copy of the kernel after kernel.py changes
@njit(cache=False)
def _run_joints(layouts, thetas, Ps, hists, u, y, forgetting, max_trace, ops):
    """Several joints in one compiled call, as a DSP worker does (update, law, push input)."""
    for k in range(y.shape[1]):
        for j in range(y.shape[0]):
            _rls_update(layouts[j], thetas[j], Ps[j], hists[j], y[j, k], forgetting,
                        max_trace, ops)
            _push_input(layouts[j], hists[j], u[j, k])


@pytest.mark.parametrize("kind", KINDS)
def test_no_excitation_for_a_million_updates_stays_bounded(kind: str) -> None:
    structure = make_structure(kind)
    p, n = structure.n_params, 1_000_000
    p0 = 1000.0
    bound = p * p0
    layout = np.array(structure.layout).reshape(1, -1)
    theta, P = np.zeros((1, p)), p0 * np.eye(p)[None]
    hist = np.zeros((1, _hist_len(layout[0])))
    u, y = np.ones((1, n)), np.full((1, n), 0.5)  # constant input and output: no excitation
    ops = np.zeros(5, dtype=np.int64)
    _run_joints(layout, theta, P, hist, u, y, 0.95, bound, ops)
    assert np.all(np.isfinite(P)) and np.all(np.isfinite(theta))
    assert np.trace(P[0]) <= bound * (1 + 1e-12)
    np.testing.assert_array_equal(P[0], P[0].T)
    assert np.linalg.eigvalsh(P[0]).min() > -1e-9 * bound
    # converged: the prediction from the last (constant) regressor is the constant output
    np.testing.assert_allclose(theta[0] @ regressors(structure, u[0, -8:], y[0, -8:])[-1],
                               0.5, atol=1e-6)


def test_without_the_safeguard_P_blows_up() -> None:
    # the same run with the bound removed: P grows as 0.95^-k and overflows
    structure = make_structure("arma")
    layout = np.array(structure.layout).reshape(1, -1)
    theta, P = np.zeros((1, 4)), 1000.0 * np.eye(4)[None]
    hist = np.zeros((1, _hist_len(layout[0])))
    n = 20_000
    ops = np.zeros(5, dtype=np.int64)
    _run_joints(layout, theta, P, hist, np.ones((1, n)), np.full((1, n), 0.5), 0.95, np.inf, ops)
    assert not np.all(np.isfinite(P))


def test_compiled_multi_joint_call_matches_streaming(rng: np.random.Generator) -> None:
    # two joints with different structures in one compiled call: per-joint state in padded
    # arrays, each kernel touching only its structure's leading part
    structures = [make_structure("varmax"), make_structure("armax", na=3, nc=1, nk=2)]
    n = 200
    u, y = rng.uniform(-1, 1, (2, n)), rng.normal(size=(2, n))
    width = max(s.n_params for s in structures)
    layouts = np.stack([np.array(s.layout) for s in structures])
    thetas = np.zeros((2, width))
    Ps = np.zeros((2, width, width))
    for j, s in enumerate(structures):
        Ps[j, : s.n_params, : s.n_params] = 1000.0 * np.eye(s.n_params)
    hists = np.zeros((2, max(s.hist_len for s in structures)))
    ops = np.zeros(5, dtype=np.int64)
    _run_joints(layouts, thetas, Ps, hists, u, y, 0.95, 12000.0, ops)
    expected_ops = 0
    for j, s in enumerate(structures):
        rls = Rls(s, forgetting=0.95, max_trace=12000.0)
        for k in range(n):
            rls.update(u[j, k], y[j, k])
        np.testing.assert_array_equal(thetas[j, : s.n_params], rls.theta)
        expected_ops += rls.ops.total
    assert ops.sum() == expected_ops


def test_streaming_equals_identify_bit_for_bit(rng: np.random.Generator) -> None:
    structure, _, u, y = _system_data("harmax", rng, 500, 0.1)
    result = identify(structure, u, y, forgetting=0.97)
    again = identify(structure, u, y, forgetting=0.97)
    rls = Rls(structure, forgetting=0.97)
    errors = np.array([rls.update(a, b) for a, b in zip(u, y, strict=True)])
    np.testing.assert_array_equal(errors, result.error)
    np.testing.assert_array_equal(rls.theta, result.theta[-1])
    np.testing.assert_array_equal(rls.P, result.P)
    np.testing.assert_array_equal(again.theta, result.theta)
    assert rls.ops == result.ops


def test_loss_is_cumulative_squared_error_over_p_plus_one(rng: np.random.Generator) -> None:
    structure, _, u, y = _system_data("marma", rng, 300, 0.1)
    result = identify(structure, u, y)
    expected = np.cumsum(result.error**2) / (structure.n_params + 1)
    np.testing.assert_allclose(result.loss, expected, rtol=1e-12)


def test_theta0_starts_from_the_given_estimate(rng: np.random.Generator) -> None:
    structure, theta, u, y = _system_data("arma", rng, 300, 0.0)
    warm = identify(structure, u, y, theta0=theta)
    cold = identify(structure, u, y)
    assert np.abs(warm.error).max() < 1e-12
    assert warm.loss[-1] < cold.loss[-1]
