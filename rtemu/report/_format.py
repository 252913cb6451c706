"""Bulk text formatting for the run-directory writers: records captured as rows of int64 are
rendered through per-template programs of constant byte strings and numeric fields.

Writers register a template per constant context (a track and task, an identifier and its
flags) and capture only integers per record; one compiled call then writes many records.
"""

from __future__ import annotations

import numpy as np

from rtemu._numba import njit

#: program operations (pairs ``op, arg`` in a template's program)
OP_END = 0
OP_CONST = 1  #: arg: constant index
OP_INT = 2  #: arg: column; the integer in decimal (``str(int)``)
OP_US3 = 3  #: arg: column; nanoseconds as microseconds, ``f"{ns / 1000:.3f}"``
OP_SEC6 = 4  #: arg: column; microseconds as seconds, ``f"{us / 1e6:f}"`` (us >= 0)
OP_HEX = 5  #: arg: column c; data bytes [row[c], row[c + 1]) upper-cased (hex digits)

#: integers every operation formats exactly; writers send larger ones down a Python path
SAFE_INT = 1 << 62
#: |ns| below this format as microseconds exactly with integer arithmetic (a double holding
#: ns / 1000 is then within 1.3e-4 of the 3-decimal value, far from a rounding boundary)
SAFE_US3 = 1 << 50
#: most bytes one numeric field takes (sign, 19 digits, point)
_FIELD = 24



@njit
def _int(out, p, v):
    if v < 0:
        out[p] = 45  # '-'
        p += 1
        v = -v
    n = 1
    t = v
    while t >= 10:
        t //= 10
        n += 1
    q = p + n
    for i in range(n):
        out[q - 1 - i] = 48 + v % 10
        v //= 10
    return q


@njit
def _fixed(out, p, v, scale, places):
    # v / scale with exactly ``places`` decimals (v integer, scale = 10 ** places)
    if v < 0:
        out[p] = 45
        p += 1
        v = -v
    p = _int(out, p, v // scale)
    out[p] = 46  # '.'
    p += 1
    frac = v % scale
    for i in range(places):
        out[p + places - 1 - i] = 48 + frac % 10
        frac //= 10
    return p + places


@njit
def _render(rows, prog, tstart, consts, coff, lits, loff, data, out):
    """Render every row of ``rows`` into ``out``; return the number of bytes written.

    Column 0 of a row is its template (>= 0) or ``-1 - k`` for literal text ``k``.
    """
    p = 0
    for r in range(rows.shape[0]):
        t = rows[r, 0]
        if t < 0:
            k = -1 - t
            for i in range(loff[k], loff[k + 1]):
                out[p] = lits[i]
                p += 1
            continue
        j = tstart[t]
        while True:
            op = prog[j]
            arg = prog[j + 1]
            j += 2
            if op == OP_END:
                break
            if op == OP_CONST:
                for i in range(coff[arg], coff[arg + 1]):
                    out[p] = consts[i]
                    p += 1
            elif op == OP_INT:
                p = _int(out, p, rows[r, arg])
            elif op == OP_US3:
                p = _fixed(out, p, rows[r, arg], 1000, 3)
            elif op == OP_SEC6:
                p = _fixed(out, p, rows[r, arg], 1000000, 6)
            else:  # OP_HEX
                for i in range(rows[r, arg], rows[r, arg + 1]):
                    c = data[i]
                    out[p] = c - 32 if c >= 97 else c  # hex digits: a-f -> A-F
                    p += 1
    return p


_EMPTY_U8 = np.zeros(0, dtype=np.uint8)
_ZERO_OFF = np.zeros(1, dtype=np.int64)


class Templates:
    """The templates of one output file and their compiled rendering.

    Parameters
    ----------
    width : int
        Columns per row (column 0 is the template or literal; the rest are the fields).
    """

    def __init__(self, width: int) -> None:
        self.width = width
        self._consts = bytearray()
        self._coff = [0]
        self._prog: list[int] = []
        self._tstart: list[int] = []
        self._bound: list[int] = []
        self._arrays: tuple | None = None

    def __len__(self) -> int:
        return len(self._tstart)

    def add(self, parts: list) -> int:
        """Register a template; return its number.

        ``parts`` holds ``str`` constants and ``(op, column)`` fields in output order.
        """
        self._tstart.append(len(self._prog))
        bound = 0
        for part in parts:
            if isinstance(part, str):
                raw = part.encode("utf-8")
                if not raw:
                    continue
                self._consts += raw
                self._coff.append(len(self._consts))
                self._prog += (OP_CONST, len(self._coff) - 2)
                bound += len(raw)
            else:
                op, col = part
                if not (OP_INT <= op <= OP_HEX and 1 <= col < self.width - (op == OP_HEX)):
                    raise ValueError(f"parts: bad field {part!r} for width {self.width}")
                self._prog += (op, col)
                bound += 0 if op == OP_HEX else _FIELD
        self._prog += (OP_END, 0)
        self._bound.append(bound)
        self._arrays = None
        return len(self._tstart) - 1

    def render(self, rows: np.ndarray, literals: list[bytes] = (),
               data: np.ndarray | None = None) -> bytes:
        """The text of ``rows`` (int64, shape ``(n, width)``), literals by ``-1 - k`` in
        column 0, hex digits for :data:`OP_HEX` fields from ``data`` (uint8)."""
        if self._arrays is None:
            self._arrays = (np.array(self._prog, dtype=np.int64),
                            np.array(self._tstart, dtype=np.int64),
                            np.frombuffer(bytes(self._consts), dtype=np.uint8).copy(),
                            np.array(self._coff, dtype=np.int64),
                            max(self._bound, default=0))
        prog, tstart, consts, coff, bound = self._arrays
        if literals:
            lits = np.frombuffer(b"".join(literals), dtype=np.uint8)
            loff = np.zeros(len(literals) + 1, dtype=np.int64)
            np.cumsum([len(b) for b in literals], out=loff[1:])
        else:
            lits, loff = _EMPTY_U8, _ZERO_OFF
        if data is None:
            data = _EMPTY_U8
        out = np.empty(len(rows) * bound + len(lits) + len(data), dtype=np.uint8)
        n = _render(np.ascontiguousarray(rows, dtype=np.int64), prog, tstart, consts, coff,
                    lits, loff, data, out)
        return out[:n].tobytes()


def int_rows(flat: list, width: int) -> np.ndarray | None:
    """Captured values as int64 rows of ``width``, or None when one is not an integer (a float
    formats differently) or does not fit in int64."""
    with np.errstate(all="ignore"):  # numpy integers in the sum may wrap: only its type counts
        try:
            total = sum(flat)
        except TypeError:
            return None
    if not isinstance(total, (int, np.integer)):
        return None
    try:
        rows = np.fromiter(flat, dtype=np.int64, count=len(flat))
    except (OverflowError, TypeError, ValueError):
        return None
    return rows.reshape(-1, width)


def format_rows(templates: Templates, flat: list, literals: list[str], py_row,
                prepare=None) -> bytes:
    """The text of captured rows (``flat``: ``templates.width`` values per row, column 0 the
    template or ``-1 - k`` for ``literals[k]``).

    Rows of integers within :data:`SAFE_INT` go through the compiled renderer; any other row
    is ``py_row(template, values)`` (Python formatting, exact for any value), and so is every
    row of a batch holding a value that is not an integer. ``prepare(rows, fast)`` may change
    the fast rows in place and returns a mask of rows it sends to the Python path.
    """
    w = templates.width
    rows = int_rows(flat, w)
    if rows is None:
        return "".join(literals[-1 - flat[i]] if flat[i] < 0 else py_row(flat[i], flat[i:i + w])
                       for i in range(0, len(flat), w)).encode("utf-8")
    record = rows[:, 0] >= 0
    slow = record & ((rows >= SAFE_INT) | (rows <= -SAFE_INT)).any(axis=1)
    if prepare is not None:
        slow |= prepare(rows, record & ~slow)
    encoded = [text.encode("utf-8") for text in literals]
    for r in np.flatnonzero(slow).tolist():
        i = r * w
        encoded.append(py_row(flat[i], flat[i:i + w]).encode("utf-8"))
        rows[r, 0] = -len(encoded)
    return templates.render(rows, encoded)
