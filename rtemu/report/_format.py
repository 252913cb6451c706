"""Bulk text formatting for the run-directory writers: records captured as integers are
rendered through per-template programs of constant byte strings and numeric fields.

Writers register a template per constant context (a track and task, an identifier and its
flags) and capture only a template number and integers per record; one compiled call then
writes many records.
"""

from __future__ import annotations

import math

import numpy as np

from rtemu._numba import njit

#: operations of a template's program on field ``arg`` of a record (counted from 0 after its
#: template number), each after a run of constant bytes
OP_END = 0  #: the template ends (after its last constant bytes)
OP_INT = 1  #: the integer in decimal (``str(int)``)
OP_US3 = 2  #: nanoseconds as microseconds, ``f"{ns / 1000:.3f}"``
OP_DUR = 3  #: fields arg and arg + 1 are start and end: ``f"{(end - start) / 1000:.3f}"``
OP_SEC6 = 4  #: microseconds (>= 0) as seconds with 6 decimals
OP_HEX = 5  #: fields arg, arg + 1 are a range of ``data``: its bytes in upper-case hex
#: how many fields each operation reads from arg on
_READS = {OP_INT: 1, OP_US3: 1, OP_DUR: 2, OP_SEC6: 1, OP_HEX: 2}

#: |ns| below this format as microseconds exactly with integer arithmetic (a double holding
#: ns / 1000 is then within 1.3e-4 of the 3-decimal value, far from a rounding boundary);
#: a batch holding a larger one takes the Python path
SAFE_US3 = 1 << 50
_INT64_MIN = -(1 << 63)
#: most bytes one numeric field takes (sign, 19 digits, point)
_FIELD = 24
_POW10 = np.array([10**k for k in range(19)], dtype=np.int64)
_HEX = np.frombuffer(b"0123456789ABCDEF", dtype=np.uint8)
#: "00" to "99", the digit pairs
_PAIRS = np.frombuffer(b"".join(b"%02d" % i for i in range(100)), dtype=np.uint8).copy()


# Positions in the output and in the arrays are unsigned (np.uint64) in these kernels: Numba
# tests a signed index for wraparound at every access, which made the byte copies and digit
# writes cost two to three times as much.
_U1 = np.uint64(1)
_U2 = np.uint64(2)


@njit
def _uint(out, p, v):
    # the decimal digits of v >= 0 at out[p:], two at a time from the right
    n = 1
    while n < 19 and v >= _POW10[n]:
        n += 1
    q = p + np.uint64(n)
    i = q
    while v >= 100:
        k = np.uint64((v % 100) * 2)
        v //= 100
        i -= _U2
        out[i] = _PAIRS[k]
        out[i + _U1] = _PAIRS[k + _U1]
    if v >= 10:
        k = np.uint64(2 * v)
        out[i - _U2] = _PAIRS[k]
        out[i - _U1] = _PAIRS[k + _U1]
    else:
        out[i - _U1] = 48 + v
    return q


@njit
def _us3(out, p, v):
    # f"{v / 1000:.3f}" for |v| < SAFE_US3
    if v < 0:
        out[p] = 45  # '-'
        p += _U1
        v = -v
    p = _uint(out, p, v // 1000)
    f = v % 1000
    k = np.uint64((f % 100) * 2)
    out[p] = 46  # '.'
    out[p + _U1] = 48 + f // 100
    out[p + _U2] = _PAIRS[k]
    out[p + np.uint64(3)] = _PAIRS[k + _U1]
    return p + np.uint64(4)


@njit
def _sec6(out, p, v):
    # v >= 0 microseconds as seconds with 6 decimals
    p = _uint(out, p, v // 1000000)
    f = v % 1000000
    out[p] = 46
    q = p + np.uint64(7)
    i = q
    for _ in range(3):
        k = np.uint64((f % 100) * 2)
        f //= 100
        i -= _U2
        out[i] = _PAIRS[k]
        out[i + _U1] = _PAIRS[k + _U1]
    return q


@njit
def _copy(out, p, src, lo, hi):
    # src[lo:hi] to out[p:]
    while lo < hi:
        out[p] = src[lo]
        p += _U1
        lo += _U1
    return p


@njit
def _render(vals, lit_skip, prog, tstart, nfields, consts, lits, loff, data, out):
    """Render the records in ``vals`` into ``out``; return the bytes written, or -1 when a
    value is outside what the integer formatting reproduces exactly (nothing is then valid).

    A record is its template number (>= 0) and that template's fields, or ``-1 - k`` for
    literal text ``k`` followed by ``lit_skip`` ignored values. A template's program is steps
    of four: constant bytes ``consts[lo:hi]``, then operation ``op`` on field ``arg``.
    """
    p = np.uint64(0)
    r = np.uint64(0)
    n = np.uint64(vals.shape[0])
    skip = np.uint64(lit_skip)
    while r < n:
        t = vals[r]
        r += _U1
        if t < 0:
            k = np.uint64(-1 - t)
            p = _copy(out, p, lits, np.uint64(loff[k]), np.uint64(loff[k + _U1]))
            r += skip
            continue
        j = np.uint64(tstart[t])
        while True:
            p = _copy(out, p, consts, np.uint64(prog[j]), np.uint64(prog[j + _U1]))
            op = prog[j + _U2]
            if op == OP_END:
                break
            f = r + np.uint64(prog[j + np.uint64(3)])  # the field's place in vals
            v = vals[f]
            if op == OP_INT:
                if v < 0:
                    if v == _INT64_MIN:
                        return -1
                    out[p] = 45  # '-'
                    p += _U1
                    v = -v
                p = _uint(out, p, v)
            elif op == OP_US3 or op == OP_DUR:
                if op == OP_DUR:
                    if v <= -SAFE_US3 or v >= SAFE_US3:
                        return -1
                    v = vals[f + _U1] - v
                if v <= -SAFE_US3 or v >= SAFE_US3:
                    return -1
                p = _us3(out, p, v)
            elif op == OP_SEC6:
                p = _sec6(out, p, v)
            else:  # OP_HEX
                i = np.uint64(v)
                end = np.uint64(vals[f + _U1])
                while i < end:
                    c = data[i]
                    out[p] = _HEX[c >> 4]
                    out[p + _U1] = _HEX[c & 15]
                    p += _U2
                    i += _U1
            j += np.uint64(4)
        r += np.uint64(nfields[t])
    return np.int64(p)


_EMPTY_U8 = np.frombuffer(b"", dtype=np.uint8)  # read-only, as every input array
_ZERO_OFF = np.zeros(1, dtype=np.int64)


def _read_only(a: np.ndarray) -> np.ndarray:
    # one compiled specialisation: the kernels' input arrays are all typed read-only
    if a.flags.writeable:
        a = a.view()
        a.flags.writeable = False
    return a


class Templates:
    """The record templates of one output file and their compiled rendering."""

    def __init__(self) -> None:
        self._consts = bytearray()
        self._prog: list[int] = []
        self._tstart: list[int] = []
        #: fields per template (the values that follow its number in a record)
        self.nfields: list[int] = []
        self._bound: list[int] = []
        self._parts: list[list] = []  # as registered, for the Python formatting (text())
        self._arrays: tuple | None = None
        # the output buffer, kept between renders: fresh pages cost more than the formatting
        self._out = np.zeros(0, dtype=np.uint8)

    def add(self, parts: list, fields: int = 0) -> int:
        """Register a template; return its number.

        ``parts`` holds ``str`` constants and ``(op, field)`` pairs in output order; a record
        of the template has ``fields`` values after its number, or as many as the parts read.
        """
        self._tstart.append(len(self._prog))
        bound = 0
        lo = len(self._consts)
        for part in parts:
            if isinstance(part, str):
                raw = part.encode("utf-8")
                self._consts += raw
                bound += len(raw)
                continue
            op, field = part
            if op not in _READS or field < 0:
                raise ValueError(f"parts: bad field {part!r}")
            self._prog += (lo, len(self._consts), op, field)
            lo = len(self._consts)
            fields = max(fields, field + _READS[op])
            bound += 0 if op == OP_HEX else _FIELD
        self._prog += (lo, len(self._consts), OP_END, 0)
        self._parts.append(list(parts))
        self.nfields.append(fields)
        self._bound.append(-(-bound // (1 + fields)))  # bytes per value of a record
        self._arrays = None
        return len(self._tstart) - 1

    def text(self, t: int, fields: list) -> str:
        """Record ``fields`` of template ``t`` formatted in Python: exact for any value (and
        ``str()`` of what is not an integer), for what the compiled path does not take.
        Only :data:`OP_INT`, :data:`OP_US3` and :data:`OP_DUR` fields."""
        out = []
        for part in self._parts[t]:
            if isinstance(part, str):
                out.append(part)
                continue
            op, k = part
            if op == OP_INT:
                out.append(f"{fields[k]}")
            elif op == OP_US3:
                out.append(f"{fields[k] / 1000:.3f}")
            elif op == OP_DUR:
                out.append(f"{(fields[k + 1] - fields[k]) / 1000:.3f}")
            else:
                raise ValueError(f"template {t}: no Python formatting for operation {op}")
        return "".join(out)

    def render(self, vals: np.ndarray, literals: list[bytes] = (),
               data: np.ndarray | None = None, lit_skip: int = 0) -> bytes | None:
        """The text of the records in ``vals`` (int64), literal ``k`` for a record ``-1 - k``,
        bytes for :data:`OP_HEX` fields from ``data`` (uint8); None when a value is outside
        the exact integer formatting (format that batch in Python)."""
        if self._arrays is None:
            self._arrays = (np.array(self._prog, dtype=np.int64),
                            np.array(self._tstart, dtype=np.int64),
                            np.array(self.nfields, dtype=np.int64),
                            np.frombuffer(bytes(self._consts), dtype=np.uint8),
                            max(self._bound, default=0))
        prog, tstart, nfields, consts, bound = self._arrays
        if literals:
            lits = np.frombuffer(b"".join(literals), dtype=np.uint8)
            loff = np.zeros(len(literals) + 1, dtype=np.int64)
            np.cumsum([len(b) for b in literals], out=loff[1:])
        else:
            lits, loff = _EMPTY_U8, _ZERO_OFF
        if data is None:
            data = _EMPTY_U8
        need = len(vals) * bound + len(lits) + 2 * len(data)
        if len(self._out) < need:
            self._out = np.empty(max(need, 2 * len(self._out)), dtype=np.uint8)
        out = self._out
        n = _render(_read_only(vals), lit_skip, prog, tstart, nfields, consts, lits, loff,
                    _read_only(data), out)
        return None if n < 0 else out[:n].tobytes()


#: a held candump frame's ``info``: template << PAYLOAD_BITS | payload length
PAYLOAD_BITS = 20


@njit
def _candump_records(info, stamps, floor, rec):
    # python-can's stamp rule (the first frame's stamp is the floor of later ones); the
    # stamp in microseconds where integer rounding equals "%f" (which rounds the double's
    # exact value: not within 1e-3 us of a half microsecond, end_ns % 1000 == 500), else
    # the record's number is set to -1 (a line for the Python path); each payload's range
    # in the bytes held (payloads back to back)
    d = 0
    for i in range(rec.shape[0]):
        ts = stamps[i]
        if ts < floor:
            ts = floor
        us = ts * 1e6
        ok = ts >= 0.0 and ts < 1e6 and math.copysign(1.0, ts) > 0.0
        if ok:
            ok = abs(us - math.floor(us) - 0.5) > 1e-3
        rec[i, 0] = info[i] >> PAYLOAD_BITS if ok else -1
        rec[i, 1] = math.floor(us + 0.5) if ok else 0
        rec[i, 2] = d
        d += info[i] & ((1 << PAYLOAD_BITS) - 1)
        rec[i, 3] = d


def candump_records(info: np.ndarray, stamps: np.ndarray, floor: float) -> np.ndarray:
    """Records (template, microseconds, payload range) of held candump lines from their
    ``info`` (template and payload length) and stamps; a record whose line Python must
    format has template -1."""
    rec = np.empty((len(info), 4), dtype=np.int64)
    _candump_records(_read_only(info), _read_only(stamps), float(floor), rec)
    return rec


def format_records(templates: Templates, packed: bytes | bytearray, literals: list[str]) -> bytes:
    """The text of captured records (``packed``: int64 values, each record its template number
    and fields, or ``-1 - k`` for ``literals[k]``).

    The compiled renderer formats them; a batch holding a value it does not format exactly
    (nanoseconds beyond :data:`SAFE_US3`) is formatted record by record with
    :meth:`Templates.text` (Python formatting, exact for any value).
    """
    vals = np.frombuffer(bytes(packed), dtype=np.int64)
    text = templates.render(vals, [t.encode("utf-8") for t in literals])
    if text is not None:
        return text
    flat = vals.tolist()
    nfields = templates.nfields
    parts = []
    i, n = 0, len(flat)
    while i < n:
        t = flat[i]
        if t < 0:
            parts.append(literals[-1 - t])
            i += 1
        else:
            k = nfields[t]
            parts.append(templates.text(t, flat[i + 1:i + 1 + k]))
            i += 1 + k
    return "".join(parts).encode("utf-8")


def warm() -> None:
    """Load the compiled kernels now (from numba's cache, or compiling them) rather than at
    their first use: a live run calls this before its clock starts, since the first flush
    of its logs would otherwise stall the paced loop for 20 ms or more."""
    t = Templates()
    k = t.add(["(", (OP_SEC6, 0), ") ", (OP_HEX, 1), "\n"])
    info = np.array([1], dtype=np.int64)
    candump_records(info, np.zeros(1), 0.0)
    vals = np.array([k, 1, 0, 1], dtype=np.int64)
    t.render(vals, [b"x"], np.zeros(1, dtype=np.uint8), lit_skip=3)
