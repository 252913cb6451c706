"""The records the paper's claims are computed from: trajectories tracked and models identified."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from rtemu.errors import InputError

#: The five model structures of the paper, in the order of its claimed loss ranking.
STRUCTURES: tuple[str, ...] = ("arma", "marma", "armax", "harmax", "varmax")

#: Display names as the paper writes them.
LABELS: dict[str, str] = {
    "arma": "ARMA",
    "marma": "MARMA",
    "armax": "ARMAX",
    "harmax": "HARMAX",
    "varmax": "VARMAX",
}


@dataclass(frozen=True)
class IdentTrace:
    """The history of one structure identified on one joint along one trajectory.

    Parameters
    ----------
    trajectory : str
        ``"slow"`` or ``"fast"``.
    joint : int
        Joint number, 1..6.
    structure : str
        One of :data:`STRUCTURES`.
    t_s : ndarray, shape (N,)
        Sample times in seconds.
    theta : ndarray, shape (N, p)
        Parameter estimate after each sample.
    names : tuple of str
        Parameter names, length p (``a1 a2 b1 b2 [h] [c1 c2] ...``).
    error : ndarray, shape (N,)
        A-priori prediction error of each sample, in rad.
    loss : ndarray, shape (N,)
        Cumulative loss (the paper's equation 6) after each sample, in rad^2.
    ops_per_update : dict
        Operation counts of one update (``{"mul": .., "add": .., "div": ..}``).
    """

    trajectory: str
    joint: int
    structure: str
    t_s: np.ndarray
    theta: np.ndarray
    names: tuple[str, ...]
    error: np.ndarray
    loss: np.ndarray
    ops_per_update: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t_s)
        for name in ("error", "loss"):
            if len(getattr(self, name)) != n:
                raise InputError(
                    f"IdentTrace.{name}: expected {n} samples like t_s, "
                    f"found {len(getattr(self, name))}"
                )
        if self.theta.ndim != 2 or self.theta.shape != (n, len(self.names)):
            raise InputError(
                f"IdentTrace.theta: expected shape ({n}, {len(self.names)}), "
                f"found {self.theta.shape}"
            )
        if self.structure not in STRUCTURES:
            raise InputError(
                f"IdentTrace.structure: expected one of {STRUCTURES}, found {self.structure!r}"
            )

    def param(self, name: str) -> np.ndarray:
        """Return the history of parameter ``name``; an unknown name is an error naming it."""
        try:
            return self.theta[:, self.names.index(name)]
        except ValueError:
            raise InputError(
                f"parameter name: expected one of {self.names}, found {name!r}"
            ) from None


@dataclass(frozen=True)
class TrackRecord:
    """One trajectory tracked by the plant under the baseline controller, sampled every 5 ms.

    Parameters
    ----------
    trajectory : str
        ``"slow"`` or ``"fast"``.
    joints : tuple of int
        The joints recorded (numbered 1..6), one column each.
    t_s : ndarray, shape (N,)
        Sample times in seconds.
    q_ref, q : ndarray, shape (N, J)
        Desired and measured (encoder) joint positions in rad.
    u : ndarray, shape (N, J)
        Joint voltage applied after each sample, in V.
    """

    trajectory: str
    joints: tuple[int, ...]
    t_s: np.ndarray
    q_ref: np.ndarray
    q: np.ndarray
    u: np.ndarray

    def column(self, joint: int) -> int:
        """Index of ``joint`` in the arrays; an unrecorded joint is an error naming it."""
        if joint not in self.joints:
            raise InputError(f"joint: expected one of {self.joints}, found {joint!r}")
        return self.joints.index(joint)


@dataclass(frozen=True)
class PaperData:
    """Everything one experiment measured: tracked trajectories and identified models.

    Parameters
    ----------
    tracks : dict
        ``{trajectory: TrackRecord}``.
    traces : dict
        ``{(trajectory, joint, structure): IdentTrace}``.
    settings : dict
        The experiment's inputs (forgetting factor, orders, sampling, variant), for the record.
    """

    tracks: Mapping[str, TrackRecord]
    traces: Mapping[tuple[str, int, str], IdentTrace]
    settings: Mapping[str, object] = field(default_factory=dict)

    @property
    def cases(self) -> list[tuple[str, int]]:
        """The (trajectory, joint) pairs that have every structure identified, sorted."""
        pairs = {(tr, j) for tr, j, _ in self.traces}
        return sorted(p for p in pairs if all((*p, s) in self.traces for s in STRUCTURES))

    def trace(self, trajectory: str, joint: int, structure: str) -> IdentTrace:
        """Return one trace; a missing one is an error naming what exists."""
        key = (trajectory, joint, structure)
        if key not in self.traces:
            raise InputError(
                f"trace {key}: not in the data; available cases {self.cases}"
            )
        return self.traces[key]

    def per_case(self, fn, structures: Iterable[str] = STRUCTURES) -> dict[str, np.ndarray]:
        """Apply ``fn(trace) -> float`` to each case, giving ``{structure: values over cases}``."""
        cases = self.cases
        if not cases:
            raise InputError("PaperData: no (trajectory, joint) case has all five structures")
        return {
            s: np.array([fn(self.traces[(tr, j, s)]) for tr, j in cases], dtype=float)
            for s in structures
        }
