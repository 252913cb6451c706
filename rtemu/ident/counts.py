"""Closed-form operation counts of one RLS update, equal to what the compiled kernel counts."""

from __future__ import annotations

from firmware_model.ops import OpCount
from rtemu.ident.structures import Structure


def nonlinear_products(structure: Structure) -> int:
    """Multiplies spent building the regressor's nonlinear terms (HARMAX powers, VARMAX
    products); 0 for the linear structures."""
    m = structure.m
    if structure.kind == "harmax":
        return m
    if structure.kind == "varmax":
        return (m + 1) * (m + 2) // 2
    return 0


def ops_per_update(structure: Structure, *, safeguard_active: bool = False) -> OpCount:
    """Floating-point operations of one RLS update of ``structure``, in closed form.

    With p parameters and T = p(p+1)/2 entries in the upper triangle of P:

    ============================  ===============  ===================  =====
    step                          mul              add                  other
    ============================  ===============  ===================  =====
    nonlinear regressor terms     HARMAX m,
                                  VARMAX (m+1)(m+2)/2
    e = y - theta'phi             p                p
    g = P phi                     p^2              p(p-1)
    d = mu + phi'g                p                p
    r = 1/(mu d), 1/d, 1/mu       3                                     1 div
    k = g/d, theta += k e         2p               p
    P = (P - k g')/mu, upper      2T               T
    trace bound test              0                p-1                  1 cmp
    trace scaling (if it fires)   T                0                    1 div
    a-posteriori e (ARMAX family) 2                0
    ============================  ===============  ===================  =====

    so a nominal update costs 2p^2 + 5p + 3 (+2, + nonlinear) multiplies,
    p^2 + 3p + T - 1 adds, 1 divide and 1 compare.

    With the paper's orders (na = nb = nc = m = 2, nk = 1) this gives, next to Table 1:

    ========  ==  =============  =============
    method    p   rtemu mul/add  paper mul/add
    ========  ==  =============  =============
    ARMA      4   55 / 37        42 / 45
    MARMA     5   78 / 54        65 / 62
    ARMAX     6   107 / 74       83 / 81
    HARMAX    8   175 / 123      163 / 125
    VARMAX    12  359 / 257      429 / 269
    ========  ==  =============  =============

    rtemu's multiplies are higher for p <= 8 (by 7-31 %) and lower for VARMAX (by 16 %);
    its adds are lower throughout (by 2-18 %). The paper does not describe its algorithm,
    and its counts follow no single polynomial in p (42, 65, 83 for p = 4, 5, 6 grow by 23
    then 18), so the rows are not expected to agree exactly. The division is not in
    Table 1 at all; rtemu counts one per update (two when the safeguard fires).

    Parameters
    ----------
    structure : Structure
    safeguard_active : bool, optional
        Count the update in which the bounded-trace safeguard scales P (data-dependent:
        the kernel counts it only when it happens).

    Returns
    -------
    OpCount
        ``mul``, ``add``, ``div`` and ``cmp`` of one update (``sqrt`` is 0).
    """
    p = structure.n_params
    tri = p * (p + 1) // 2
    mul = 2 * p * p + 5 * p + 3 + nonlinear_products(structure)
    if structure.nc > 0:
        mul += 2
    add = p * p + 3 * p + tri - 1
    div = 1
    if safeguard_active:
        mul += tri
        div += 1
    return OpCount(mul=mul, add=add, div=div, cmp=1)
