"""Operation counts: the cost model's input, as an immutable record that adds up with ``+``.

Compiled kernels count into an ``int64`` array indexed by the ``OP_*`` constants below (Numba
cannot build dataclasses cheaply); :meth:`OpCount.from_array` turns such an array into a record.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import NamedTuple

import numpy as np

#: Index of each operation kind in a kernel's ``ops`` counter array.
OP_MUL = 0  #: floating-point multiply
OP_ADD = 1  #: floating-point add or subtract
OP_DIV = 2  #: floating-point divide (a software reciprocal on the uPD77230)
OP_SQRT = 3  #: floating-point square root
OP_CMP = 4  #: floating-point compare / branch on a float (safeguards, saturation)
N_OP_KINDS = 5

#: Names of the kinds, in counter-array order.
OP_KINDS: tuple[str, ...] = ("mul", "add", "div", "sqrt", "cmp")


class _OpFields(NamedTuple):
    mul: int = 0
    add: int = 0
    div: int = 0
    sqrt: int = 0
    cmp: int = 0


class OpCount(_OpFields):
    """Counts of floating-point operations performed by one piece of target work.

    An immutable record (a named tuple underneath, because the engine builds one per emulated
    job and tuple construction is the cheapest immutable record Python has).

    Parameters
    ----------
    mul, add, div, sqrt, cmp : int
        Multiplies, adds (subtracts included), divides, square roots and compares.

    Examples
    --------
    >>> OpCount(mul=3, add=2) + OpCount(mul=1, div=1)
    OpCount(mul=4, add=2, div=1, sqrt=0, cmp=0)
    """

    __slots__ = ()

    def __new__(
        cls, mul: int = 0, add: int = 0, div: int = 0, sqrt: int = 0, cmp: int = 0
    ) -> OpCount:
        values = (mul, add, div, sqrt, cmp)
        # Fast path: plain non-negative ints; the explanatory checks run only on failure.
        if not all(type(v) is int and v >= 0 for v in values):
            values = tuple(_checked(name, v) for name, v in zip(OP_KINDS, values, strict=True))
        return tuple.__new__(cls, values)

    def __add__(self, other: OpCount) -> OpCount:
        if not isinstance(other, OpCount):
            return NotImplemented
        return OpCount(*(a + b for a, b in zip(self.as_tuple(), other.as_tuple(), strict=True)))

    def __mul__(self, times: int) -> OpCount:
        if isinstance(times, bool) or not isinstance(times, (int, np.integer)):
            return NotImplemented
        return OpCount(*(a * int(times) for a in self.as_tuple()))

    __rmul__ = __mul__

    def as_tuple(self) -> tuple[int, ...]:
        """Return the counts in ``OP_KINDS`` order."""
        return tuple(self)

    def as_dict(self) -> dict[str, int]:
        """Return the counts as ``{kind: count}`` in ``OP_KINDS`` order."""
        return dict(zip(OP_KINDS, self.as_tuple(), strict=True))

    @property
    def total(self) -> int:
        """Total number of operations of all kinds."""
        return sum(self.as_tuple())

    @classmethod
    def from_array(cls, counts: Iterable[int]) -> OpCount:
        """Build a record from a kernel counter array indexed by the ``OP_*`` constants."""
        values = counts.tolist() if isinstance(counts, np.ndarray) else [int(c) for c in counts]
        if len(values) != N_OP_KINDS:
            raise ValueError(f"an op counter array has {N_OP_KINDS} entries, got {len(values)}")
        return cls(*values)

    @classmethod
    def from_mapping(cls, counts: Mapping[str, int]) -> OpCount:
        """Build a record from ``{kind: count}``; an unknown kind is an error naming it."""
        unknown = set(counts) - set(OP_KINDS)
        if unknown:
            raise ValueError(f"unknown op kind(s) {sorted(unknown)}; known kinds: {OP_KINDS}")
        return cls(**{k: int(v) for k, v in counts.items()})

    def to_array(self) -> np.ndarray:
        """Return the counts as an ``int64`` counter array."""
        return np.array(self.as_tuple(), dtype=np.int64)


def _checked(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"OpCount.{name} must be an integer, got {value!r}")
    if value < 0:
        raise ValueError(f"OpCount.{name} must be >= 0, got {value}")
    return int(value)


def new_counter() -> np.ndarray:
    """Return a zeroed ``int64`` counter array for a compiled kernel to count into."""
    return np.zeros(N_OP_KINDS, dtype=np.int64)
