"""Python wrappers over the compiled RLS kernels: the streaming `Rls` and whole-array `identify`.

They validate, allocate and turn counter arrays into :class:`OpCount` records.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_model.ops import OpCount, new_counter
from rtemu.errors import InputError
from rtemu.ident.structures import Structure


def _check_structure(structure: object) -> Structure:
    if not isinstance(structure, Structure):
        raise InputError(
            f"structure: expected a Structure from make_structure(), got {structure!r}"
        )
    return structure


def _check_forgetting(forgetting: object) -> float:
    try:
        value = float(forgetting)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"forgetting: expected a number in (0, 1], got {forgetting!r}") from None
    if not 0.0 < value <= 1.0:
        raise InputError(f"forgetting: expected a number in (0, 1], got {forgetting!r}")
    return value


def _check_positive(name: str, value: object) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a finite number > 0, got {value!r}") from None
    if not (math.isfinite(number) and number > 0.0):
        raise InputError(f"{name}: expected a finite number > 0, got {value!r}")
    return number


def _check_series(name: str, values: object) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1:
        raise InputError(f"{name}: expected a 1-D array, got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise InputError(
            f"{name}: expected finite values, found {array[bad[0]]} at index {bad[0]}"
            f" ({bad.size} non-finite value(s))"
        )
    return np.ascontiguousarray(array)


def _initial_state(
    structure: Structure, p0: float, theta0: object, max_trace: float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    p = structure.n_params
    p0 = _check_positive("p0", p0)
    if theta0 is None:
        theta = np.zeros(p)
    else:
        theta = np.array(theta0, dtype=np.float64)
        if theta.shape != (p,):
            raise InputError(f"theta0: expected shape ({p},) for {structure}, got {theta.shape}")
        if not np.all(np.isfinite(theta)):
            raise InputError(f"theta0: expected finite values, got {theta0!r}")
    bound = p * p0 if max_trace is None else _check_positive("max_trace", max_trace)
    hist = np.zeros(structure.hist_len)
    return theta, p0 * np.eye(p), hist, bound


def min_samples(structure: Structure) -> int:
    """Fewest samples :func:`identify` accepts: the past values filled plus one per parameter."""
    return structure.past_len + structure.n_params


class Rls:
    """Streaming RLS estimator for one joint (eq. 7-8), one sample at a time.

    Parameters
    ----------
    structure : Structure
        Model structure from :func:`make_structure`.
    forgetting : float, optional
        Forgetting factor mu in (0, 1]; the paper uses 0.95.
    p0 : float, optional
        Initial covariance P(0) = p0·I.
    theta0 : array_like, optional
        Initial estimate (zeros by default).
    max_trace : float, optional
        Bounded-trace safeguard: whenever trace(P) exceeds it, P is scaled down to it.
        Default: the initial trace p·p0, so that P never grows beyond its initial size
        when the data carry no excitation (with mu < 1 it would otherwise grow as mu^-k).

    Notes
    -----
    ``update(u_k, y_k)`` first updates with the measured y(k) (using the stored past), then
    records u(k), the input applied at step k, which enters the regressor from y(k+nk) on.
    """

    def __init__(
        self,
        structure: Structure,
        *,
        forgetting: float = 0.95,
        p0: float = 1000.0,
        theta0: object = None,
        max_trace: float | None = None,
    ) -> None:
        from rtemu.ident import kernel  # numba compiles lazily, on first use

        self._kernel = kernel
        self.structure = _check_structure(structure)
        self.forgetting = _check_forgetting(forgetting)
        self._theta, self._P, self.hist, self.max_trace = _initial_state(
            self.structure, p0, theta0, max_trace
        )
        self._layout = np.array(self.structure.layout)
        self._ops = new_counter()
        self._ops_last = new_counter()
        self.n_updates = 0

    def update(self, u_k: float, y_k: float) -> float:
        """Update with output y(k), then record input u(k); return the a-priori error e(k)."""
        u_value, y_value = float(u_k), float(y_k)
        for name, value in (("u_k", u_value), ("y_k", y_value)):
            if not math.isfinite(value):
                raise InputError(f"{name}: expected a finite number, got {value!r}")
        e = self._kernel._rls_step(
            self._layout, self._theta, self._P, self.hist, u_value, y_value,
            self.forgetting, self.max_trace, self._ops_last, self._ops,
        )
        self.n_updates += 1
        return float(e)

    @property
    def theta(self) -> np.ndarray:
        """Current estimate, in ``structure.names`` order (a copy)."""
        return self._theta.copy()

    @property
    def P(self) -> np.ndarray:
        """Current covariance matrix (a copy)."""
        return self._P.copy()

    @property
    def ops(self) -> OpCount:
        """Operations counted over every update so far."""
        return OpCount.from_array(self._ops)

    @property
    def ops_last(self) -> OpCount:
        """Operations counted in the last update."""
        return OpCount.from_array(self._ops_last)


@dataclass(frozen=True)
class IdentResult:
    """Result of :func:`identify` over N samples.

    Attributes
    ----------
    structure : Structure
    theta : numpy.ndarray
        (N, p) estimate after each update, columns in ``structure.names`` order.
    error : numpy.ndarray
        (N,) a-priori prediction errors e(k) = y(k) - theta(k-1)'phi(k).
    loss : numpy.ndarray
        (N,) cumulative loss (eq. 6): loss(k) = sum_{t<=k} e(t)^2 / (p + 1). The paper's
        1/(m+1) normalisation by the number of parameters is kept and the sum runs over
        time, so curves of structures with different p are comparable in shape as in the
        paper's Figs. 3-7.
    safeguard : numpy.ndarray
        (N,) bool, True where the bounded-trace safeguard scaled P.
    P : numpy.ndarray
        (p, p) final covariance.
    ops : OpCount
        Operations counted over all N updates.
    ops_per_update : OpCount
        Counted operations of one update without the safeguard firing (equal to
        ``ops_per_update(structure)``; from the closed form if every update fired it).
    ops_safeguarded : OpCount
        Counted operations of one update in which the safeguard fired (closed form if none).
    """

    structure: Structure
    theta: np.ndarray
    error: np.ndarray
    loss: np.ndarray
    safeguard: np.ndarray
    P: np.ndarray
    ops: OpCount
    ops_per_update: OpCount
    ops_safeguarded: OpCount

    @property
    def final_loss(self) -> float:
        """Cumulative loss after the last sample."""
        return float(self.loss[-1])


def identify(
    structure: Structure,
    u: object,
    y: object,
    *,
    forgetting: float = 0.95,
    p0: float = 1000.0,
    theta0: object = None,
    max_trace: float | None = None,
) -> IdentResult:
    """Identify ``structure`` from whole input/output arrays, compiled end to end.

    Parameters
    ----------
    structure : Structure
    u, y : array_like
        Input (joint voltage) and output (joint position), 1-D, equal length, finite,
        at least :func:`min_samples` samples. Values before the first sample are taken as 0.
    forgetting, p0, theta0, max_trace
        As for :class:`Rls`.

    Returns
    -------
    IdentResult
    """
    from rtemu.ident import kernel
    from rtemu.ident.counts import ops_per_update

    structure = _check_structure(structure)
    forgetting = _check_forgetting(forgetting)
    u_arr = _check_series("u", u)
    y_arr = _check_series("y", y)
    if u_arr.shape != y_arr.shape:
        raise InputError(
            f"u, y: expected equal lengths, got len(u)={u_arr.size} and len(y)={y_arr.size}"
        )
    needed = min_samples(structure)
    if y_arr.size < needed:
        raise InputError(
            f"u, y: {structure} needs at least {needed} samples, got {y_arr.size}"
        )
    theta, P, hist, bound = _initial_state(structure, p0, theta0, max_trace)
    n, p = y_arr.size, structure.n_params
    theta_out = np.empty((n, p))
    err = np.empty(n)
    loss = np.empty(n)
    guard = np.zeros(n, dtype=np.bool_)
    ops = new_counter()
    nominal = np.full_like(ops, -1)
    guarded = np.full_like(ops, -1)
    kernel._identify(
        np.array(structure.layout), u_arr, y_arr, theta, P, hist, forgetting, bound,
        theta_out, err, loss, guard, ops, nominal, guarded,
    )
    return IdentResult(
        structure=structure,
        theta=theta_out,
        error=err,
        loss=loss,
        safeguard=guard,
        P=P,
        ops=OpCount.from_array(ops),
        ops_per_update=(
            OpCount.from_array(nominal) if nominal[0] >= 0 else ops_per_update(structure)
        ),
        ops_safeguarded=(
            OpCount.from_array(guarded)
            if guarded[0] >= 0
            else ops_per_update(structure, safeguard_active=True)
        ),
    )


def regressors(structure: Structure, u: object, y: object, e: object = None) -> np.ndarray:
    """Return the (N, p) regressor matrix: row k is the phi used to predict y(k).

    ``e`` supplies the residuals for the ARMAX family (zeros if omitted); values before the
    first sample are 0, as in :func:`identify`.
    """
    from rtemu.ident import kernel

    structure = _check_structure(structure)
    u_arr, y_arr = _check_series("u", u), _check_series("y", y)
    e_arr = np.zeros_like(y_arr) if e is None else _check_series("e", e)
    if not (u_arr.shape == y_arr.shape == e_arr.shape):
        raise InputError(
            f"u, y, e: expected equal lengths, got {u_arr.size}, {y_arr.size}, {e_arr.size}"
        )
    out = np.empty((y_arr.size, structure.n_params))
    kernel._regressors(np.array(structure.layout), u_arr, y_arr, e_arr, out)
    return out
