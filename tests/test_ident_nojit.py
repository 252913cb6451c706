"""The ident kernels run as plain Python (NUMBA_DISABLE_JIT=1), so tracebacks and coverage
reach their bodies. A driver test re-runs the `nojit` tests of this file in a subprocess."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import NOJIT, run_nojit
from naive.rls import CountedRls, batch_ls, regressor_matrix, simulate

from rtemu.ident import Rls, identify, make_structure, ops_per_update

# The `nojit` tests also run, compiled, in the ordinary suite; the driver runs them again
# with the JIT off.


@pytest.mark.skipif(NOJIT, reason="this is the driver")
def test_kernels_without_jit() -> None:
    got = run_nojit(__file__)
    assert got.returncode == 0, got.stdout + got.stderr
    assert "5 passed" in got.stdout, got.stdout


@pytest.mark.nojit
def test_jit_state_is_as_the_environment_says() -> None:
    import numba

    from rtemu.ident.kernel import _rls_update

    assert bool(numba.config.DISABLE_JIT) == NOJIT
    assert hasattr(_rls_update, "signatures") != NOJIT  # a plain function without the JIT


@pytest.mark.nojit
@pytest.mark.parametrize("kind", ["arma", "harmax", "varmax"])
def test_counts_and_values_without_jit(kind: str, rng: np.random.Generator) -> None:
    structure = make_structure(kind, nk=2, m=2)
    rls = Rls(structure, forgetting=0.95)
    reference = CountedRls(structure, forgetting=0.95, p0=1000.0,
                           max_trace=structure.n_params * 1000.0)
    for _ in range(12):
        u, y = rng.uniform(-1, 1), rng.normal()
        got_e = rls.update(u, y)
        expected_e, expected_ops = reference.step(u, y)
        assert rls.ops_last == ops_per_update(structure, safeguard_active=reference.guard[-1])
        assert rls.ops_last.mul == expected_ops["mul"]
        np.testing.assert_allclose(got_e, expected_e, rtol=1e-9, atol=1e-12)


@pytest.mark.nojit
def test_identify_reaches_batch_ls_without_jit(rng: np.random.Generator) -> None:
    structure = make_structure("marma")
    u = rng.uniform(-1, 1, 200)
    y = simulate(structure, np.array([0.5, -0.2, 1.0, 0.3, 0.1]), u, rng.normal(0, 0.1, 200))
    got = identify(structure, u, y, forgetting=1.0, p0=1e8).theta[-1]
    np.testing.assert_allclose(got, batch_ls(regressor_matrix(structure, u, y), y), rtol=1e-6)
