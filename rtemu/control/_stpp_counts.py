"""Closed-form operation counts of one self-tuning pole-placement step, per branch."""

from __future__ import annotations

from firmware_model.ops import OpCount
from rtemu.errors import InputError


def _dims(na: int, nb: int, nk: int, integral: bool) -> tuple[int, int, int, int]:
    n_a = na + int(integral)
    n_b = nk + nb - 1
    return n_a, n_b, n_a + n_b, n_a + n_b - nk


def ops_per_step(
    na: int = 2, nb: int = 2, nk: int = 1, *, integral: bool = True, am_degree: int = 2,
    check_r_stable: bool = True, ramp_tracking: bool = True, branch: str = "adaptive",
) -> OpCount:
    """Closed-form operations of one :func:`_stpp_step`, per branch.

    Parameters
    ----------
    na, nb, nk : int
        Orders of the identified A, B and the input delay.
    integral : bool
        Integral action (R contains 1 - q^-1).
    am_degree : int
        Degree of Am (2 for a (wn, zeta) spec, else the number of explicit poles); Ao has
        degree ``deg(Am Ao) - am_degree``.
    check_r_stable : bool
        Whether the Schur-Cohn test on R' runs.
    ramp_tracking : bool
        T = Ao (t0 + t1 q^-1) with zero ramp error (else T = t0 Ao).
    branch : str
        ``"warmup"`` (no design), ``"design"`` (design and checks, fallback output: codes
        rejected and pending) or ``"adaptive"`` (design, checks, control law and saturation
        compare: codes adaptive, held and saturated).

    Returns
    -------
    OpCount
    """
    if branch not in BRANCHES:
        raise InputError(f"branch: expected one of {', '.join(BRANCHES)}, got {branch!r}")
    if branch == "warmup":
        return OpCount()
    n_a, n_b, n, m = _dims(na, nb, nk, integral)
    # known part: for each row p = 1..n-1 the terms j in [max(0, p-n_a), min(p-1, nk-1)];
    # each is an add, and a multiply unless j = 0 (R'_0 = 1)
    k_add = sum(max(0, min(p - 1, nk - 1) - max(0, p - n_a) + 1) for p in range(1, n))
    k_mul = sum(max(0, min(p - 1, nk - 1) - max(1, p - n_a) + 1) for p in range(1, n))
    s1 = m * (m - 1) // 2                      # sum of t, t = 0..m-1
    s2 = (m - 1) * m * (2 * m - 1) // 6        # sum of t^2
    mul = k_mul + (s2 + 2 * s1) + (m - 1) + (s1 + m)  # elimination, det, back substitution
    add = k_add + (s2 + s1) + s1
    mul += n_a + nb + (n_b - 1) + (n_a - 1) + 3       # norms, powers, conditioning test
    add += n_a + 2 * (nb - 1) + int(integral) * (na + n_b - 1)
    cmp = s1 + 3 + m + 1
    if check_r_stable:
        d = n_b - 1
        cmp += d
        mul += sum(2 * j for j in range(2, d + 1))
        add += sum(range(2, d + 1))
    div = m + 1
    nao = n - 1 - am_degree
    if ramp_tracking:
        mul += sum(1 for j in range(nb) if nk + j != 1) + 3
        add += nb + 1
        cmp += 1
    if branch == "adaptive":
        n_r, n_s = n_b - 1 + int(integral), n_a - 1
        mul += nao + n_s + n_r + 2
        add += nao + n_s + n_r + 1
        cmp += 1
        if ramp_tracking:
            mul += nao + 1
            add += nao + 1
    return OpCount(mul=mul, add=add, div=div, cmp=cmp)


#: Op-count branches of :func:`ops_per_step` and the codes that take each.
BRANCHES = ("warmup", "design", "adaptive")
CODE_BRANCH = {"warmup": "warmup", "rejected": "design", "pending": "design",
               "adaptive": "adaptive", "held": "adaptive", "saturated": "adaptive",
               "clamped": "adaptive"}
