"""Benchmark: one self-tuning pole-placement step, compiled (rtemu) vs a plain numpy step.

Both do the same work per sample: Sylvester system from theta, solve, determinant, |B(1)|,
coefficient bound and R' stability checks, then the control law with T = t0 Ao. The numpy peer
uses ``numpy.linalg.solve``/``det``/``roots`` on the full Sylvester matrix. ns per step, ratios
in the same run. Run: ``python bench/bench_control.py [--quick]``. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from rtemu._numba import njit
from rtemu.control.stpp import SelfTuningPolePlacement, _stpp_step

T_S = 1e-3
POLE = float(np.exp(-5.0 * T_S))
THETA = np.array([1.0 + POLE, -POLE, 2.49583854e-05, 2.49168227e-05])
CASES = [(2, 2, 1, True), (2, 2, 1, False), (2, 3, 1, True), (2, 2, 3, True)]


# not cached: a cached caller in another file would keep a stale copy of the kernel
@njit(cache=False)
def _kernel_loop(thetas, layout, params, state, y, r, ops):
    acc = 0.0
    for k in range(y.shape[0]):
        acc += _stpp_step(thetas[k], layout, params, state, y[k], r[k], 0.0, ops)
    return acc


class NumpyStpp:
    """The same step in plain numpy (no guard hysteresis: every design is used)."""

    def __init__(self, ctl: SelfTuningPolePlacement) -> None:
        self.na, self.nb, self.nk, self.integral = ctl.na, ctl.nb, ctl.nk, ctl.integral
        self.ac, self.ao, self.am1 = np.convolve(ctl.am, ctl.ao), ctl.ao, ctl.am.sum()
        self.rho_min, self.bsum_min, self.cmax, self.u_max = ctl.params[:4]
        self.yh = np.zeros(8)
        self.uh = np.zeros(8)
        self.rh = np.zeros(8)

    def step(self, theta: np.ndarray, y: float, r: float) -> float:
        A = np.r_[1.0, -theta[:self.na]]
        Ap = np.convolve(A, [1.0, -1.0]) if self.integral else A
        B = np.r_[np.zeros(self.nk), theta[self.na:self.na + self.nb]]
        n_a, n_b = len(Ap) - 1, len(B) - 1
        n = n_a + n_b
        M = np.zeros((n, n))
        for j in range(n_b):
            M[j:j + n_a + 1, j] = Ap
        for i in range(n_a):
            M[i:i + n_b + 1, n_b + i] = B
        x = np.linalg.solve(M, self.ac)
        det = np.linalg.det(M)
        Rp, S = x[:n_b], x[n_b:]
        rho = det**2 / (np.sum(Ap**2) ** n_b * np.sum(B**2) ** n_a)
        bsum = B.sum()
        t0 = self.am1 / bsum
        ok = (rho > self.rho_min and abs(bsum) >= self.bsum_min and abs(t0) <= self.cmax
              and np.all(np.abs(x) <= self.cmax) and np.all(np.abs(np.roots(Rp)) < 1.0))
        R = np.convolve(Rp, [1.0, -1.0]) if self.integral else Rp
        u = (t0 * (r + self.ao[1:] @ self.rh[:len(self.ao) - 1]) - S[0] * y
             - S[1:] @ self.yh[:len(S) - 1] - R[1:] @ self.uh[:len(R) - 1])
        u = u if ok and abs(u) <= self.u_max else 0.0
        self.yh = np.roll(self.yh, 1)
        self.yh[0] = y
        self.uh = np.roll(self.uh, 1)
        self.uh[0] = u
        self.rh = np.roll(self.rh, 1)
        self.rh[0] = r
        return float(u)


def _best_ns(run, n: int, repeats: int) -> float:
    """Best of ``repeats`` wall times of ``run()``, in ns per step (the machine is shared)."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter_ns()
        run()
        best = min(best, time.perf_counter_ns() - start)
    return best / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    args = parser.parse_args()
    n_fast, n_slow, repeats = (20_000, 500, 2) if args.quick else (200_000, 3_000, 5)
    rng = np.random.default_rng(20261213)
    print(f"# STPP step: rtemu (compiled) vs plain numpy {np.__version__}")
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()},"
          f" {n_fast} compiled / {n_slow} Python steps, best of {repeats}\n")
    print("| na, nb, nk, integral | ops (adaptive) | kernel ns | wrapper .step ns | numpy ns "
          "| numpy / kernel | numpy / wrapper |")
    print("|---|---|---|---|---|---|---|")
    for na, nb, nk, integral in CASES:
        ctl = SelfTuningPolePlacement(na, nb, nk, period_s=T_S, integral=integral, warmup=0,
                                      u_max=1e6, rho_min=1e-30)
        # extra orders get small nonzero values (a zero a_na and b_nb would be a common root)
        base = np.r_[THETA[:2], np.full(na - 2, 1e-3), THETA[2:], np.full(nb - 2, 1e-6)]
        thetas = base * (1.0 + 1e-4 * rng.normal(size=(n_fast, base.size)))
        y = 0.1 * rng.normal(size=n_fast)
        r = 0.1 * np.sign(rng.normal(size=n_fast))
        # the numpy peer must compute the same output (every design accepted here)
        peer, check = NumpyStpp(ctl), SelfTuningPolePlacement(
            na, nb, nk, period_s=T_S, integral=integral, warmup=0, u_max=1e6, rho_min=1e-30,
            release_after=1)
        for k in range(50):
            got, expected = check.step(thetas[k], y[k], r[k], 0.0), peer.step(thetas[k], y[k], r[k])
            assert check.code == "adaptive", check.reasons
            np.testing.assert_allclose(got, expected, rtol=1e-7, atol=1e-9)

        def kernel_run(ctl=ctl, thetas=thetas, y=y, r=r):
            ops = np.zeros(5, dtype=np.int64)
            _kernel_loop(thetas, ctl.layout, ctl.params, ctl.new_state(), y, r, ops)

        kernel_run()  # compile (or load from cache) outside the timing
        t_kernel = _best_ns(kernel_run, n_fast, repeats)

        def wrapper_run(na=na, nb=nb, nk=nk, integral=integral, thetas=thetas, y=y, r=r):
            c = SelfTuningPolePlacement(na, nb, nk, period_s=T_S, integral=integral, warmup=0)
            for k in range(n_slow):
                c.step(thetas[k], y[k], r[k], 0.0)

        t_wrap = _best_ns(wrapper_run, n_slow, repeats)

        def numpy_run(ctl=ctl, thetas=thetas, y=y, r=r):
            p = NumpyStpp(ctl)
            for k in range(n_slow):
                p.step(thetas[k], y[k], r[k])

        t_numpy = _best_ns(numpy_run, n_slow, repeats)
        ops = ctl.ops_per_step("adaptive")
        print(f"| {na}, {nb}, {nk}, {integral} | {ops.mul} mul {ops.add} add {ops.div} div "
              f"{ops.cmp} cmp | {t_kernel:.0f} | {t_wrap:.0f} | {t_numpy:.0f} "
              f"| {t_numpy / t_kernel:.0f} | {t_numpy / t_wrap:.1f} |")


if __name__ == "__main__":
    main()
