"""Benchmark: one RLS update, compiled (rtemu) vs padasip FilterRLS vs a plain numpy RLS.

Same data for all (p = 4 ... 16 through the model structures), ns per update, ratios in the
same run. Run: ``python bench/bench_ident.py [--quick]``. Prints a Markdown table.

rtemu's figures include building the regressor (the nonlinear products, the residual terms)
and counting the operations; padasip and numpy get the regressor rows precomputed, which
favours them.
"""

from __future__ import annotations

import os

# One BLAS thread: the peers' tiny matrix products gain nothing from more, and idle OpenBLAS
# threads spin on a shared 2-core machine, stealing time from whatever is measured next.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from rtemu._numba import njit  # noqa: E402
from rtemu.ident import Rls, identify, make_structure, regressors  # noqa: E402
from rtemu.ident.kernel import _push_input, _rls_update  # noqa: E402

CASES = [
    ("arma", {}),
    ("marma", {}),
    ("armax", {}),
    ("harmax", {}),
    ("varmax", {}),
    ("varmax", {"na": 2, "nb": 3, "nc": 1, "m": 3}),
]
FORGETTING, P0 = 0.95, 1000.0


# Not cached: Numba's cache does not notice changes in the kernels a cached caller calls, and a
# stale copy of an older kernel would be timed.
@njit(cache=False)
def _kernel_loop(layout, theta, P, hist, u, y, max_trace, ops):
    for k in range(y.shape[0]):
        _rls_update(layout, theta, P, hist, y[k], FORGETTING, max_trace, ops)
        _push_input(layout, hist, u[k])


def _best_ns(runs: dict, repeats: int) -> dict:
    """Best CPU time per update of each ``name: (run, n_updates)``, in ns.

    The runs are interleaved in every repeat so that a load change on a shared machine hits
    them alike; the thread's CPU time leaves out the time other processes hold the core.
    """
    best = dict.fromkeys(runs, np.inf)
    for _ in range(repeats):
        for name, (run, n_updates) in runs.items():
            start = time.thread_time_ns()
            run()
            best[name] = min(best[name], (time.thread_time_ns() - start) / n_updates)
    return best


def _numpy_rls(rows: np.ndarray, y: np.ndarray) -> np.ndarray:
    p = rows.shape[1]
    theta, P = np.zeros(p), P0 * np.eye(p)
    for phi, y_k in zip(rows, y, strict=True):
        g = P @ phi
        gain = g / (FORGETTING + phi @ g)
        theta += gain * (y_k - theta @ phi)
        P = (P - np.outer(gain, g)) / FORGETTING
    return theta


def _padasip_rls(rows: np.ndarray, y: np.ndarray) -> np.ndarray:
    import padasip

    f = padasip.filters.FilterRLS(rows.shape[1], mu=FORGETTING, eps=1.0 / P0, w="zeros")
    for phi, y_k in zip(rows, y, strict=True):
        f.adapt(y_k, phi)
    return f.w


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer updates and repeats")
    args = parser.parse_args()
    n_fast, n_slow, repeats = (20_000, 300, 2) if args.quick else (200_000, 2_000, 5)
    rng = np.random.default_rng(20261213)
    u = rng.uniform(-1.0, 1.0, n_fast)
    y = np.zeros(n_fast)
    noise = rng.normal(0.0, 0.05, n_fast)
    for k in range(2, n_fast):  # a stable second-order joint-like system, mildly nonlinear
        y[k] = (1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 1] + 0.25 * u[k - 2]
                + 0.1 * u[k - 1] ** 2 + noise[k])
    from importlib.metadata import version

    print(f"# RLS update: rtemu (compiled) vs padasip {version('padasip')} FilterRLS vs numpy"
          f" {np.__version__}, mu={FORGETTING}, p0={P0:g}")
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()},"
          f" {n_fast} compiled / {n_slow} Python updates, best thread CPU time of {repeats}\n")
    print("| structure | p | rtemu kernel ns | rtemu identify ns | rtemu Rls.update ns "
          "| numpy ns | padasip ns | padasip / kernel | numpy / kernel |")
    print("|---|---|---|---|---|---|---|---|---|")
    for kind, orders in CASES:
        s = make_structure(kind, **orders)
        p, layout = s.n_params, np.array(s.layout)

        def kernel_run(s=s, p=p, layout=layout):
            theta, P, hist = np.zeros(p), P0 * np.eye(p), np.zeros(s.hist_len)
            ops = np.zeros(5, dtype=np.int64)
            _kernel_loop(layout, theta, P, hist, u, y, p * P0, ops)

        kernel_run()  # compile (or load from cache) outside the timing
        identify(s, u[:100], y[:100])

        def stream(s=s):
            rls = Rls(s, forgetting=FORGETTING)
            for a, b in zip(u[:n_slow], y[:n_slow], strict=True):
                rls.update(a, b)

        # padasip and numpy get precomputed rows; the residual terms of the ARMAX family are
        # the compiled run's a-priori errors (cost does not depend on the values)
        result = identify(s, u[:n_slow], y[:n_slow], forgetting=FORGETTING)
        rows = regressors(s, u[:n_slow], y[:n_slow], result.error)
        t = _best_ns({
            "kernel": (kernel_run, n_fast),
            "identify": (lambda s=s: identify(s, u, y, forgetting=FORGETTING), n_fast),
            "stream": (stream, n_slow),
            "numpy": (lambda rows=rows: _numpy_rls(rows, y[:n_slow]), n_slow),
            "padasip": (lambda rows=rows: _padasip_rls(rows, y[:n_slow]), n_slow),
        }, repeats)
        if kind in ("arma", "marma"):  # identical rows: the three must agree
            np.testing.assert_allclose(_padasip_rls(rows, y[:n_slow]), result.theta[-1],
                                       rtol=1e-6, atol=1e-9)
        print(f"| {kind.upper()}{'*' if orders else ''} | {p} | {t['kernel']:.0f}"
              f" | {t['identify']:.0f} | {t['stream']:.0f} | {t['numpy']:.0f}"
              f" | {t['padasip']:.0f} | {t['padasip'] / t['kernel']:.0f}x"
              f" | {t['numpy'] / t['kernel']:.0f}x |")
    print("\n`*` VARMAX with na = 2, nb = 3, nc = 1, m = 3 (p = 16). kernel: `_rls_update` +"
          " `_push_input` in a compiled loop; identify: the same plus the recorded histories;"
          " Rls.update: one Python call per sample.")


if __name__ == "__main__":
    main()
