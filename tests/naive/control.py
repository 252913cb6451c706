"""Slow references for the control laws: Sylvester solve in numpy, op-counted pole placement.

``sylvester_design`` solves the full Diophantine system with ``numpy.linalg.solve``;
``CountedStpp`` runs the self-tuning pole-placement step on :class:`Counted` floats so that
every multiply, add, divide and compare it performs is counted (sign changes are free).
"""

from __future__ import annotations

import numpy as np

from naive.counting import Counted, Counter, counted, val

# ------------------------------------------------------------------ numpy design reference


def plant_polys(a, b, nk):
    """A(q^-1) = 1 - a1 q^-1 - ..., B(q^-1) = q^-nk (b1 + b2 q^-1 + ...)."""
    return np.r_[1.0, -np.asarray(a, float)], np.r_[np.zeros(nk), np.asarray(b, float)]


def ramp_feedforward(am, b, nk):
    """[t0, t1] with B (t0 + t1 q^-1) / Am of unit gain and zero slope at q = 1 (no ramp lag).

    Two linear conditions on N = B (t0 + t1 q^-1), by numpy polynomial derivatives in x = q^-1:
    N(1) = Am(1) and N'(1) = Am'(1).
    """
    B = np.polynomial.Polynomial(np.r_[np.zeros(nk), np.asarray(b, float)])
    Am = np.polynomial.Polynomial(np.asarray(am, float))
    b1, bd = B(1.0), B.deriv()(1.0)
    return np.linalg.solve([[b1, b1], [bd, bd + b1]], [Am(1.0), Am.deriv()(1.0)])


def sylvester_design(a, b, nk, ac, ao, am1, integral, am=None):
    """R, S, T with A R + B S = Ac, R = (1 - q^-1) R' if integral, T = Am(1)/B(1) Ao, or with
    ``am`` given (ramp tracking) T = Ao (t0 + t1 q^-1) from :func:`ramp_feedforward`."""
    A, B = plant_polys(a, b, nk)
    Ap = np.convolve(A, [1.0, -1.0]) if integral else A
    n_a, n_b = len(Ap) - 1, len(B) - 1
    n = n_a + n_b
    M = np.zeros((n, n))
    for j in range(n_b):  # columns of R'_j: shifted copies of A'
        M[j:j + n_a + 1, j] = Ap
    for i in range(n_a):  # columns of S_i: shifted copies of B
        M[i:i + n_b + 1, n_b + i] = B
    rhs = np.zeros(n)
    rhs[:len(ac)] = ac
    x = np.linalg.solve(M, rhs)
    Rp, S = x[:n_b], x[n_b:]
    R = np.convolve(Rp, [1.0, -1.0]) if integral else Rp
    T = am1 / np.sum(b) * np.asarray(ao, float)
    if am is not None:
        T = np.convolve(np.asarray(ao, float), ramp_feedforward(am, b, nk))
    return R, S, T, M


def closed_loop(a, b, nk, R, S):
    """Closed-loop characteristic polynomial A R + B S."""
    A, B = plant_polys(a, b, nk)
    ar, bs = np.convolve(A, R), np.convolve(B, S)
    out = np.zeros(max(len(ar), len(bs)))
    out[:len(ar)] += ar
    out[:len(bs)] += bs
    return out


def simulate_plant(a, b, nk, y_hist, u_hist, d=0.0):
    """One step of y(k) = sum a_i y(k-i) + sum b_j u(k-nk-j+1) + d (histories newest first)."""
    y = d + sum(ai * y_hist[i] for i, ai in enumerate(a))
    return y + sum(bj * u_hist[nk - 1 + j] for j, bj in enumerate(b))


def model_response(am, t0, b, nk, r):
    """y = q^-nk B' T1 / Am r from rest, T1 = t0 (a number) or t0[0] + t0[1] q^-1: the
    response the design promises."""
    t = np.atleast_1d(np.asarray(t0, float))
    n = np.convolve(np.asarray(b, float), t)  # numerator after the delay
    y = np.zeros(len(r))
    for k in range(len(r)):
        acc = -sum(am[i] * y[k - i] for i in range(1, len(am)) if k - i >= 0)
        acc += sum(nj * r[k - nk - j] for j, nj in enumerate(n) if k - nk - j >= 0)
        y[k] = acc
    return y


# ------------------------------------------------------------------ counted step


class CountedStpp:
    """The self-tuning pole-placement step of ``rtemu.control.stpp``, on counted floats.

    Same algorithm (forward substitution for the first nk coefficients of R', pivoted
    elimination on the rest, Hadamard-scaled determinant, Schur-Cohn test on R', guard with
    hold and release), written plainly over lists. ``step`` returns ``(u, code, counter)``.
    """

    def __init__(self, ctl):
        self.na, self.nb, self.nk = ctl.na, ctl.nb, ctl.nk
        self.integral, self.check_r = ctl.integral, ctl.check_r_stable
        self.ramp = ctl.ramp_tracking
        self.clamp = ctl.clamp_output
        # Am'(1) = sum i Am_i (derivative in q^-1 at 1) for the ramp condition
        self.amd = float(sum(i * a for i, a in enumerate(ctl.am)))
        lay = ctl.layout
        self.warmup, self.max_hold, self.release = int(lay[6]), int(lay[7]), int(lay[8])
        self.b_sign = int(lay[16])
        p = ctl.params
        self.rho_min, self.bsum_min, self.cmax, self.u_max, self.am1, self.bsum_max = (
            float(x) for x in p[:6])
        self.ac = np.convolve(ctl.am, ctl.ao)
        self.ao = ctl.ao
        self.k = 0
        self.active = False
        self.good = self.bad = 0
        self.design = None  # (t0, t1, R, S) of the last accepted design
        # newest first, unbounded, zero before the first sample (as the kernel's state)
        self.yh, self.uh, self.rh = [0.0] * 32, [0.0] * 32, [0.0] * 32

    def solve(self, theta, c):
        """Return (t0, t1, R, S, reasons) for theta with every operation counted into ``c``."""
        na, nb, nk = self.na, self.nb, self.nk
        th = [Counted(t, c) for t in theta]
        A = [1.0] + [-t for t in th[:na]]
        if self.integral:  # A (1 - q^-1)
            Ap = [1.0] + [A[i] - A[i - 1] for i in range(1, na + 1)] + [-A[na]]
        else:
            Ap = A
        n_a = len(Ap) - 1
        B = [0.0] * nk + th[na:na + nb]
        n_b = len(B) - 1
        n = n_a + n_b
        ac = [float(x) for x in self.ac]

        def ap(i):
            return Ap[i] if 0 <= i <= n_a else None

        # R'_0 = 1, then the rows with no S term: R'_p = Ac_p - sum_j A'_(p-j) R'_j
        Rp = [1.0]
        rows = []
        for p in range(1, n):
            acc = ac[p]
            for j in range(min(p, nk)):
                if ap(p - j) is None:
                    continue
                acc = acc - (ap(p - j) if j == 0 else ap(p - j) * Rp[j])
            if p < nk:
                Rp.append(acc)
            else:
                rows.append((p, acc))
        m = len(rows)
        # every entry counted, structural zeros too: the dense elimination works on them
        M = [[Counted(0.0, c) for _ in range(m)] for _ in range(m)]
        rhs = [counted(acc, c) for _, acc in rows]
        for r, (p, _) in enumerate(rows):
            for cc in range(nb - 1):
                if ap(p - nk - cc) is not None:
                    M[r][cc] = counted(ap(p - nk - cc), c)
            for i in range(n_a):
                if 0 <= p - i <= n_b:
                    M[r][nb - 1 + i] = counted(B[p - i], c)
        inv, det = [], None
        for k in range(m):
            piv = k
            for i in range(k + 1, m):
                if abs(M[i][k]) > abs(M[piv][k]):
                    piv = i
            M[k], M[piv] = M[piv], M[k]
            rhs[k], rhs[piv] = rhs[piv], rhs[k]
            det = M[k][k] if det is None else det * M[k][k]
            inv.append(1.0 / M[k][k])
            for i in range(k + 1, m):
                f = M[i][k] * inv[k]
                for j in range(k + 1, m):
                    M[i][j] = M[i][j] - f * M[k][j]
                rhs[i] = rhs[i] - f * rhs[k]
        x = [None] * m
        for i in reversed(range(m)):
            acc = rhs[i]
            for j in range(i + 1, m):
                acc = acc - M[i][j] * x[j]
            x[i] = acc * inv[i]
        Rp += x[:nb - 1]
        S = x[nb - 1:]
        reasons = set()
        na2 = 1.0
        for coef in Ap[1:]:
            na2 = coef * coef + na2
        bs = B[nk:]
        nb2, bsum = bs[0] * bs[0], bs[0]
        for bj in bs[1:]:
            nb2 = nb2 + bj * bj
            bsum = bsum + bj
        pa = na2
        for _ in range(n_b - 1):
            pa = pa * na2
        pb = nb2
        for _ in range(n_a - 1):
            pb = pb * nb2
        if not det * det > (pa * pb) * self.rho_min:
            reasons.add("ill-conditioned")
        signed = {1: bsum, -1: -bsum, 0: abs(bsum)}[self.b_sign]
        above = signed >= self.bsum_min  # both compares always run (constant-time check)
        below = signed <= self.bsum_max
        b_ok = above and below
        if not b_ok:
            reasons.add("b-sum")
        t0 = self.am1 / bsum
        t1 = 0.0
        coefs = [*x, t0]
        if self.ramp:
            # N = B (t0 + t1 q^-1) with N(1) = Am(1), N'(1) = Am'(1): g = t0 + t1 = Am(1)/B(1),
            # B'(1) (t0 + t1) + B(1) t1 = Am'(1)
            bd = None
            for j, bj in enumerate(bs):
                term = bj if nk + j == 1 else bj * float(nk + j)
                bd = term if bd is None else bd + term
            g = t0
            t1 = (self.amd - bd * g) * g * (1.0 / self.am1)
            t0 = g - t1
            coefs = [*x, t0, t1]
        bounded = True
        for coef in coefs:
            bounded = (abs(coef) <= self.cmax) and bounded
        if not bounded:
            reasons.add("coefficient-bound")
        if self.check_r:  # Schur-Cohn recursion on z^d R'(1/z)
            cf = [counted(x, c) for x in Rp]
            for j in range(len(cf) - 1, 0, -1):
                if not abs(cf[j]) < abs(cf[0]):
                    reasons.add("unstable-R")
                if j > 1:
                    cf = [cf[0] * cf[i] - cf[j] * cf[j - i] for i in range(j)]
        if self.integral:
            R = [1.0] + [Rp[i] - Rp[i - 1] for i in range(1, n_b)] + [-Rp[n_b - 1]]
        else:
            R = Rp
        return t0, t1, R, S, reasons

    def law(self, y, r, c):
        t0, t1, R, S = self.design
        yv, uv, rv = [y, *self.yh], [0.0, *self.uh], [r, *self.rh]
        v = Counted(r, c)
        for i in range(1, len(self.ao)):
            v = v + float(self.ao[i]) * Counted(rv[i], c)
        u = Counted(t0, c) * v
        if self.ramp:  # + t1 (Ao r)(k-1)
            w = Counted(rv[1], c)
            for i in range(1, len(self.ao)):
                w = w + float(self.ao[i]) * Counted(rv[i + 1], c)
            u = u + Counted(t1, c) * w
        for i in range(len(S)):
            u = u - Counted(S[i], c) * yv[i]
        for i in range(1, len(R)):
            u = u - Counted(R[i], c) * uv[i]
        return u

    def step(self, theta, y, r, u_fallback):
        with np.errstate(all="ignore"):
            return self._step(theta, y, r, u_fallback)

    def _step(self, theta, y, r, u_fallback):
        c = Counter()
        u, code = u_fallback, None
        if self.k < self.warmup:
            code, self.active = "warmup", False
        else:
            t0, t1, R, S, reasons = self.solve(theta, c)
            if reasons:
                self.good, self.bad = 0, self.bad + 1
            else:
                # stored as plain numbers: a later step counts into its own counter
                self.design = (val(t0), val(t1), [val(x) for x in R], [val(x) for x in S])
                self.good, self.bad = self.good + 1, 0
            use = False
            if self.active and not reasons:
                use, code = True, "adaptive"
            elif self.active and self.bad <= self.max_hold:
                use, code = True, "held"
            elif self.active:
                self.active, code = False, "rejected"
            elif not reasons:
                use = self.good >= self.release
                code = "adaptive" if use else "pending"
            else:
                code = "rejected"
            if use:
                v = self.law(y, r, c)
                if abs(v) <= self.u_max:
                    u, self.active = val(v), True
                elif self.clamp:  # at the limit, with v's sign; the law stays in charge
                    u = self.u_max if val(v) > 0 else -self.u_max
                    self.active, code = True, "clamped"
                else:
                    self.active, code, self.good = False, "saturated", 0
        self.k += 1
        self.yh.insert(0, float(y))
        self.uh.insert(0, float(u))
        self.rh.insert(0, float(r))
        return float(u), code, c
