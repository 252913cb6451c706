"""Model structures for single-joint identification: orders, parameter names, regressor layouts.

A :class:`Structure` is a frozen description; compiled code takes its ``layout`` array instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rtemu.errors import InputError

#: Structure kinds in ``layout[0]`` order (the codes used by the compiled kernels).
KINDS: tuple[str, ...] = ("arma", "marma", "armax", "harmax", "varmax")
KIND_ARMA, KIND_MARMA, KIND_ARMAX, KIND_HARMAX, KIND_VARMAX = range(5)

# Indices into ``Structure.layout``.
L_KIND, L_NA, L_NB, L_NC, L_NK, L_M, L_P = range(7)
LAYOUT_LEN = 7


@dataclass(frozen=True)
class Structure:
    """One model structure with its orders (build it with :func:`make_structure`).

    Attributes
    ----------
    kind : str
        One of ``arma``, ``marma``, ``armax``, ``harmax``, ``varmax``.
    na, nb, nc, nk, m : int
        Orders of A, B, C, the input delay and the nonlinear order. Orders a structure does
        not use are 0 (``nc`` for ARMA/MARMA, ``m`` for ARMA/MARMA/ARMAX).
    n_params : int
        Number of estimated parameters p.
    names : tuple of str
        Parameter names in theta order: ``a1..a_na, b1..b_nb, [h], [c1..c_nc],
        [n1..n_m | v00, v01, ..., v_mm]``.
    layout : numpy.ndarray
        ``int64`` array ``[kind_code, na, nb, nc, nk, m, n_params]`` for compiled code
        (read-only).
    """

    kind: str
    na: int
    nb: int
    nc: int
    nk: int
    m: int
    names: tuple[str, ...]
    layout: np.ndarray = field(repr=False, compare=False)

    @property
    def n_params(self) -> int:
        """Number of estimated parameters p."""
        return len(self.names)

    @property
    def past_len(self) -> int:
        """Number of past y, u and e values the regressor needs."""
        return self.na + u_hist_len(self.kind, self.nb, self.nk, self.m) + self.nc

    @property
    def hist_len(self) -> int:
        """Length of the per-joint state array ``hist`` of the compiled kernels: the past
        values (``past_len``), then 2p work slots (allocate it zeroed)."""
        return self.past_len + 2 * self.n_params

    def __str__(self) -> str:
        orders = f"na={self.na}, nb={self.nb}"
        if self.nc:
            orders += f", nc={self.nc}"
        orders += f", nk={self.nk}"
        if self.m:
            orders += f", m={self.m}"
        return f"{self.kind.upper()}({orders}; p={self.n_params})"


def u_hist_len(kind: str, nb: int, nk: int, m: int) -> int:
    """Number of past inputs u(k-1), u(k-2), ... the regressor of ``kind`` needs."""
    lags = max(nb, m + 1) if kind == "varmax" else nb
    return nk - 1 + lags


def make_structure(
    kind: str, *, na: int = 2, nb: int = 2, nc: int = 2, nk: int = 1, m: int = 2
) -> Structure:
    """Build a model structure.

    Parameters
    ----------
    kind : str
        ``arma``, ``marma``, ``armax``, ``harmax`` or ``varmax`` (case-insensitive).
    na, nb : int
        Orders of A (past outputs) and B (past inputs), both >= 1.
    nc : int
        Order of the noise model C (past residuals), >= 1; ignored (set to 0) by ARMA and
        MARMA.
    nk : int
        Input delay >= 1: the regressor holds u(k-nk) .. u(k-nk-nb+1). The paper's eq. 4
        uses u(k) (no delay); an emulated controller computes u(k) only after the update,
        so rtemu requires nk >= 1.
    m : int
        Nonlinear order >= 1: HARMAX adds u(k-nk)^2 .. u(k-nk)^(m+1); VARMAX adds every
        product u(k-nk-i)·u(k-nk-j), 0 <= i <= j <= m. Ignored (set to 0) by the linear
        structures.

    Returns
    -------
    Structure

    Raises
    ------
    InputError
        Unknown kind or an order out of range (the message names it).

    Examples
    --------
    >>> [make_structure(k).n_params for k in ("arma", "marma", "armax", "harmax", "varmax")]
    [4, 5, 6, 8, 12]
    """
    if not isinstance(kind, str) or kind.lower() not in KINDS:
        raise InputError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    kind = kind.lower()
    _check_order("na", na, 1)
    _check_order("nb", nb, 1)
    _check_order("nk", nk, 1)
    _check_order("nc", nc, 1 if kind in ("armax", "harmax", "varmax") else 0)
    _check_order("m", m, 1 if kind in ("harmax", "varmax") else 0)
    if kind in ("arma", "marma"):
        nc = 0
    if kind in ("arma", "marma", "armax"):
        m = 0
    names = _names(kind, na, nb, nc, m)
    code = KINDS.index(kind)
    layout = np.array([code, na, nb, nc, nk, m, len(names)], dtype=np.int64)
    layout.setflags(write=False)
    return Structure(kind=kind, na=na, nb=nb, nc=nc, nk=nk, m=m, names=names, layout=layout)


def _check_order(name: str, value: object, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name}: expected an integer >= {low}, got {value!r}")
    if value < low:
        raise InputError(f"{name}: expected an integer >= {low}, got {value}")


def _names(kind: str, na: int, nb: int, nc: int, m: int) -> tuple[str, ...]:
    names = [f"a{i}" for i in range(1, na + 1)] + [f"b{i}" for i in range(1, nb + 1)]
    if kind == "marma":
        names.append("h")
    names += [f"c{i}" for i in range(1, nc + 1)]
    if kind == "harmax":
        names += [f"n{i}" for i in range(1, m + 1)]
    elif kind == "varmax":
        sep = "_" if m >= 10 else ""  # v1_10, not the ambiguous v110
        names += [f"v{i}{sep}{j}" for i in range(m + 1) for j in range(i, m + 1)]
    return tuple(names)
