"""An op-counting float, shared by the slow references that prove the kernels' op counts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Counter:
    """Counts of operations performed on :class:`Counted` values."""

    mul: int = 0
    add: int = 0
    div: int = 0
    sqrt: int = 0
    cmp: int = 0

    def as_tuple(self):
        return (self.mul, self.add, self.div, self.sqrt, self.cmp)

    def as_dict(self):
        return {"mul": self.mul, "add": self.add, "div": self.div, "sqrt": self.sqrt,
                "cmp": self.cmp}


class Counted:
    """A float that counts the arithmetic and compares it takes part in."""

    __slots__ = ("c", "v")

    def __init__(self, value, counter):
        self.v = np.float64(value)  # IEEE semantics: x / 0 is inf or nan, as in the kernel
        self.c = counter

    def _op(self, value, kind):
        setattr(self.c, kind, getattr(self.c, kind) + 1)
        return Counted(value, self.c)

    def _cmp(self, result):
        self.c.cmp += 1
        return result

    def __add__(self, o):
        return self._op(self.v + val(o), "add")

    __radd__ = __add__

    def __sub__(self, o):
        return self._op(self.v - val(o), "add")

    def __rsub__(self, o):
        return self._op(val(o) - self.v, "add")

    def __mul__(self, o):
        return self._op(self.v * val(o), "mul")

    __rmul__ = __mul__

    def __truediv__(self, o):
        return self._op(self.v / val(o), "div")

    def __rtruediv__(self, o):
        return self._op(val(o) / self.v, "div")

    def __neg__(self):
        return Counted(-self.v, self.c)

    def __abs__(self):
        return Counted(abs(self.v), self.c)

    def __lt__(self, o):
        return self._cmp(self.v < val(o))

    def __le__(self, o):
        return self._cmp(self.v <= val(o))

    def __gt__(self, o):
        return self._cmp(self.v > val(o))

    def __ge__(self, o):
        return self._cmp(self.v >= val(o))


def val(x):
    return x.v if isinstance(x, Counted) else np.float64(x)


def counted(x, c):
    """``x`` as a counted value (plain constants become counted operands)."""
    return x if isinstance(x, Counted) else Counted(x, c)
