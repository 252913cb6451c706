"""Slow references for rtemu.ident: regressors from their definitions, batch least squares,
true-system simulation, and an op-counting float type running the same RLS algorithm."""

from __future__ import annotations

import numpy as np

from naive.counting import Counted, Counter, val


def _at(x, i):
    """x[i], or 0 before the first sample."""
    return x[i] if i >= 0 else 0.0


def phi_row(kind, na, nb, nc, nk, m, u, y, e, k):
    """The regressor for predicting y(k), straight from the issue's definitions."""
    row = [_at(y, k - i) for i in range(1, na + 1)]
    row += [_at(u, k - nk - i) for i in range(nb)]
    if kind == "marma":
        row.append(1.0)
    if kind in ("armax", "harmax", "varmax"):
        row += [_at(e, k - i) for i in range(1, nc + 1)]
    if kind == "harmax":
        row += [_at(u, k - nk) ** (power + 1) for power in range(1, m + 1)]
    if kind == "varmax":
        row += [
            _at(u, k - nk - i) * _at(u, k - nk - j) for i in range(m + 1) for j in range(i, m + 1)
        ]
    return row


def regressor_matrix(structure, u, y, e=None):
    """(N, p) matrix of phi rows; e gives the residuals (zeros if None)."""
    s = structure
    e = np.zeros(len(y)) if e is None else e
    return np.array(
        [phi_row(s.kind, s.na, s.nb, s.nc, s.nk, s.m, u, y, e, k) for k in range(len(y))]
    )


def batch_ls(phi, y):
    """Least-squares solution of phi @ theta = y (numpy lstsq)."""
    theta, *_ = np.linalg.lstsq(phi, y, rcond=None)
    return theta


def simulate(structure, theta, u, noise):
    """Output of the true system y(k) = theta' phi(k) + noise(k) of ``structure``.

    The ARMAX-family c-terms act on the true noise sequence.
    """
    s = structure
    y = np.zeros(len(u))
    for k in range(len(u)):
        row = phi_row(s.kind, s.na, s.nb, s.nc, s.nk, s.m, u, y, noise, k)
        y[k] = float(np.dot(theta, row)) + noise[k]
    return y


def _dot(a, b):
    """Dot product as a DSP does it: first product, then multiply-accumulate (p mul, p-1 add)."""
    s = a[0] * b[0]
    for x, z in zip(a[1:], b[1:], strict=True):
        s = s + x * z
    return s


class CountedRls:
    """RLS with the same algorithm as the compiled kernel, on :class:`Counted` floats.

    Regressors come from :func:`phi_row` over the full stored history (not the kernel's
    ring of past values); the nonlinear terms are computed as products of counted values.
    ``step(u_k, y_k)`` returns (a-priori error, per-update counts as a dict).
    """

    def __init__(self, structure, *, forgetting, p0, max_trace, theta0=None):
        self.s = structure
        p = structure.n_params
        self.mu = float(forgetting)
        self.max_trace = float(max_trace)
        self.c = Counter()
        zero = [0.0] * p if theta0 is None else list(theta0)
        self.theta = [Counted(t, self.c) for t in zero]
        self.P = [[Counted(p0 if i == j else 0.0, self.c) for j in range(p)] for i in range(p)]
        self.u, self.y, self.e = [], [], []
        self.e_post_direct = []  # y - theta_new' phi, in plain floats, to check the shortcut
        self.guard = []

    def _phi(self, k):
        s = self.s
        lin = phi_row(s.kind, s.na, s.nb, s.nc, s.nk, s.m, self.u, self.y, self.e, k)
        n_lin = s.na + s.nb + (1 if s.kind == "marma" else 0) + s.nc
        row = [Counted(v, self.c) for v in lin[:n_lin]]
        x = [Counted(_at(self.u, k - s.nk - i), self.c) for i in range(s.m + 1)]
        if s.kind == "harmax":
            power = x[0]
            for _ in range(s.m):
                power = power * x[0]
                row.append(power)
        elif s.kind == "varmax":
            row += [x[i] * x[j] for i in range(s.m + 1) for j in range(i, s.m + 1)]
        return row

    def step(self, u_k, y_k):
        before = self.c.as_dict()
        p, mu = self.s.n_params, self.mu
        k_now = len(self.y)
        phi = self._phi(k_now)
        theta, P = self.theta, self.P
        e = y_k - _dot(theta, phi)
        g = [_dot(P[i], phi) for i in range(p)]
        d = mu + _dot(phi, g)
        r = 1.0 / (mu * d)
        inv_d = mu * r
        inv_mu = d * r
        gain = [g[i] * inv_d for i in range(p)]
        self.theta = theta = [theta[i] + gain[i] * e for i in range(p)]
        for i in range(p):
            for j in range(i, p):
                P[i][j] = (P[i][j] - gain[i] * g[j]) * inv_mu
                P[j][i] = P[i][j]
        trace = P[0][0]
        for i in range(1, p):
            trace = trace + P[i][i]
        fired = trace > self.max_trace
        if fired:
            scale = self.max_trace / trace
            for i in range(p):
                for j in range(i, p):
                    P[i][j] = P[i][j] * scale
                    P[j][i] = P[i][j]
        self.guard.append(fired)
        direct = y_k - sum(val(t) * val(f) for t, f in zip(theta, phi, strict=True))
        self.e_post_direct.append(direct)
        if self.s.nc > 0:
            e_post = e * (mu * inv_d)
            self.e.append(e_post.v)
        else:
            self.e.append(0.0)
        self.y.append(float(y_k))
        self.u.append(float(u_k))
        after = self.c.as_dict()
        return e.v, {kind: after[kind] - before[kind] for kind in after}

    @property
    def theta_values(self):
        return np.array([t.v for t in self.theta])

    @property
    def P_values(self):
        return np.array([[x.v for x in row] for row in self.P])
