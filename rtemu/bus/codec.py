"""Frame codec: ``scenarios/rtemu.dbc`` through cantools, with a precompiled fast path.

cantools is the definition and the decoder of record; the fast path is derived from the loaded
cantools database (bit positions, scaling, ranges) for little-endian signals and agrees with it
(tests/test_bus_codec.py checks both ways with hypothesis).
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

import can

from rtemu.errors import DbcError, InputError

_new_message = can.Message.__new__


def load_dbc(path: str | Path | None = None) -> Any:
    """Load a DBC file with cantools (the shipped ``rtemu.dbc`` when ``path`` is None).

    Raises
    ------
    DbcError
        If the file is missing or cantools cannot parse it.
    """
    import cantools

    if path is None:
        from rtemu.resources import dbc_path

        path = dbc_path()
    path = Path(path)
    if not path.is_file():
        raise DbcError(f"dbc_path: frame database {str(path)!r} does not exist")
    try:
        return cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except Exception as exc:  # cantools raises ParseError, UnsupportedDatabaseFormatError, ...
        raise DbcError(f"dbc_path: {str(path)!r} is not a valid DBC file: {exc}") from exc


# Conversion modes of the fast path. Encode: identity round(v); linear round((v - offset) /
# scale), exactly cantools' LinearConversion; method: cantools' own numeric_scaled_to_raw
# (LinearIntegerConversion's divmod rule); float: IEEE bits. Decode: int raw, raw*scale+offset,
# or IEEE float.
_IDENTITY, _LINEAR, _METHOD, _FLOAT = 0, 1, 2, 3


class _Plan:
    """Everything the fast path needs for one message, taken from its cantools object."""

    __slots__ = ("dec", "dec_fn", "dlc", "enc", "enc_fn", "ext", "fd", "frame_id", "length",
                 "message")

    def __init__(self, message: Any) -> None:
        self.message = message
        self.frame_id = message.frame_id
        self.ext = message.is_extended_frame
        self.fd = message.is_fd
        self.length = message.length
        self.dlc = can.util.len2dlc(self.length) if self.fd else self.length
        self.enc_fn = self.dec_fn = None
        self.enc: tuple | None = None  # None: not supported here, cantools handles the message
        self.dec: tuple | None = None
        enc, dec = [], []
        for s in message.signals:
            if s.byte_order != "little_endian" or s.multiplexer_ids or s.is_multiplexer:
                return
            conv = s.conversion
            tol = abs(conv.scale) * 1e-6
            lo = -math.inf if s.minimum is None else s.minimum - tol
            hi = math.inf if s.maximum is None else s.maximum + tol
            mask = (1 << s.length) - 1
            sign = 1 << (s.length - 1) if s.is_signed else 0
            if s.is_float:
                fmt = "<f" if s.length == 32 else "<d"
                enc.append((s.name, s.start, mask, lo, hi, _FLOAT, fmt, None))
                dec.append((s.name, s.start, mask, 0, _FLOAT, conv.scale, conv.offset, fmt))
                continue
            identity = conv.scale == 1 and conv.offset == 0
            if identity:
                enc.append((s.name, s.start, mask, lo, hi, _IDENTITY, None, None))
            elif type(conv).__name__ == "LinearConversion":
                enc.append((s.name, s.start, mask, lo, hi, _LINEAR, conv.offset, conv.scale))
            else:
                enc.append((s.name, s.start, mask, lo, hi, _METHOD, conv.numeric_scaled_to_raw,
                            None))
            dec.append((s.name, s.start, mask, sign, _IDENTITY if identity else _LINEAR,
                        conv.scale, conv.offset, None))
        self.enc, self.dec = tuple(enc), tuple(dec)
        self.enc_fn, self.dec_fn = _compile(self)


def _enc_exprs(plan: _Plan, ns: dict[str, Any]) -> tuple[list[str], list[str]]:
    # per signal i of plan.enc (value v{i}): its range check and its shifted raw term; the
    # constants go into ns, never into the source as repr()
    checks, terms = [], []
    for i, (_, start, mask, lo, hi, mode, a, b) in enumerate(plan.enc):
        ns[f"lo{i}"], ns[f"hi{i}"], ns[f"a{i}"], ns[f"b{i}"] = lo, hi, a, b
        checks.append(f"lo{i} <= v{i} <= hi{i}")
        if mode == _LINEAR:
            raw = f"round((v{i} - a{i}) / b{i})"
        elif mode == _IDENTITY:
            raw = f"round(v{i})"
        elif mode == _METHOD:
            raw = f"a{i}(v{i})"
        else:
            raw = f"int.from_bytes(struct.pack(a{i}, v{i}), 'little')"
        terms.append(f"(({raw}) & {mask}) << {start}")
    return checks, terms


def _dec_expr(plan: _Plan, i: int, ns: dict[str, Any]) -> tuple[list[str], str]:
    # statements that leave the raw field of signal i of plan.dec in r{i} (sign applied), and
    # the expression of its physical value
    _, start, mask, sign, mode, scale, offset, fmt = plan.dec[i]
    ns[f"s{i}"], ns[f"o{i}"], ns[f"f{i}"] = scale, offset, fmt
    lines = [f"    r{i} = (word >> {start}) & {mask}"]
    if mode == _FLOAT:
        width = 4 if fmt == "<f" else 8
        return lines, f"struct.unpack(f{i}, r{i}.to_bytes({width}, 'little'))[0] * s{i} + o{i}"
    if sign:
        lines += [f"    if r{i} & {sign}:", f"        r{i} -= {sign << 1}"]
    return lines, f"r{i}" if mode == _IDENTITY else f"r{i} * s{i} + o{i}"


def _compile(plan: _Plan) -> tuple[Any, Any]:
    # The fast path unrolled into one function per message and direction (the loop over the
    # signal table, its mode tests and tuple unpacking cost more than the arithmetic). Same
    # operations in the same order as FrameCodec._fast_encode and the decode loop, so the bits
    # and the floats are identical; constants travel in the namespace, never as repr().
    ns: dict[str, Any] = {"struct": struct}
    enc = ["def enc(signals):", "    try:"]
    enc += [f"        v{i} = signals[{e[0]!r}]" for i, e in enumerate(plan.enc)]
    enc += ["    except KeyError:", "        return None"]
    checks, terms = _enc_exprs(plan, ns)
    if checks:
        enc += [f"    if not ({' and '.join(checks)}):", "        return None"]
    enc += [f"    return ({' | '.join(terms) or '0'}).to_bytes({plan.length}, 'little')"]
    dec = ["def dec(data):", f"    if len(data) < {plan.length}:", "        return None",
           f"    word = int.from_bytes(data[:{plan.length}], 'little')"]
    out = []
    for i, (sname, *_) in enumerate(plan.dec):
        lines, value = _dec_expr(plan, i, ns)
        dec += lines
        out.append(f"{sname!r}: {value}")
    dec.append(f"    return {{{', '.join(out)}}}")
    exec("\n".join(enc) + "\n\n" + "\n".join(dec), ns)  # source generated just above
    return ns["enc"], ns["dec"]


class FrameCodec:
    """Encode and decode the frames of a DBC file.

    Parameters
    ----------
    dbc_path : str or Path, optional
        The DBC file; the shipped ``scenarios/rtemu.dbc`` when omitted.
    fast : bool
        Use the precompiled path (cantools is used for any message it cannot handle).

    Examples
    --------
    >>> codec = FrameCodec()
    >>> msg = codec.encode("VOLT_J1", {"dac": 1.5, "cycle": 7})
    >>> codec.decode(msg)[0]
    'VOLT_J1'
    """

    def __init__(self, dbc_path: str | Path | None = None, *, fast: bool = True) -> None:
        self.db = load_dbc(dbc_path)
        self.fast = fast
        self._by_name = {m.name: _Plan(m) for m in self.db.messages}
        self._by_id = {(p.frame_id, p.ext): p for p in self._by_name.values()}

    @property
    def names(self) -> list[str]:
        """Message names in the database, in file order."""
        return [m.name for m in self.db.messages]

    def message(self, name: str) -> Any:
        """The cantools ``Message`` called ``name`` (DbcError if absent)."""
        return self._plan(name).message

    def _plan(self, name: str) -> _Plan:
        plan = self._by_name.get(name)
        if plan is None:
            raise DbcError(f"name: no message {name!r} in the frame database; "
                           f"known: {', '.join(sorted(self._by_name))}")
        return plan

    def encode(self, name: str, signals: dict[str, float]) -> can.Message:
        """Build the ``can.Message`` for message ``name`` from physical signal values."""
        plan = self._plan(name)
        data = None
        if self.fast and plan.enc is not None:
            try:
                # the unrolled path; None (a missing or out-of-range signal) leaves the error
                # messages to the table-driven one
                data = plan.enc_fn(signals)
                if data is None:
                    data = self._fast_encode(plan, signals)
            except TypeError:  # a choice name ("operational") or another non-number: cantools
                data = None
        if data is None:
            try:
                data = plan.message.encode(signals, scaling=True, strict=True)
            except Exception as exc:
                raise InputError(f"signals: cannot encode {name}: {exc}") from exc
        msg = _new_message(can.Message)
        msg.timestamp = 0.0
        msg.arbitration_id = plan.frame_id
        msg.is_extended_id = plan.ext
        msg.is_remote_frame = False
        msg.is_error_frame = False
        msg.channel = None
        msg.dlc = plan.dlc
        msg.data = bytearray(data)
        msg.is_fd = plan.fd
        msg.is_rx = False
        msg.bitrate_switch = plan.fd
        msg.error_state_indicator = False
        return msg

    @staticmethod
    def _fast_encode(plan: _Plan, signals: dict[str, float]) -> bytes:
        word = 0
        for sname, start, mask, lo, hi, mode, a, b in plan.enc:
            try:
                value = signals[sname]
            except KeyError:
                raise InputError(f"signals: {plan.message.name} needs signal {sname!r}; "
                                 f"given {sorted(signals)}") from None
            if not lo <= value <= hi:
                raise InputError(f"signals: {plan.message.name}.{sname} must be in "
                                 f"[{lo}, {hi}], found {value!r}")
            if mode == _LINEAR:
                raw = round((value - a) / b)
            elif mode == _IDENTITY:
                raw = round(value)
            elif mode == _METHOD:
                raw = a(value)
            else:
                raw = int.from_bytes(struct.pack(a, value), "little")
            word |= (raw & mask) << start
        return word.to_bytes(plan.length, "little")

    @staticmethod
    def _table_decode(plan: _Plan, data: bytes) -> dict[str, float]:
        # the fast path's definition, signal table by signal table (the unrolled plan.dec_fn
        # computes the same; the tests compare the two)
        word = int.from_bytes(data[: plan.length], "little")
        out = {}
        for sname, start, mask, sign, mode, scale, offset, fmt in plan.dec:
            raw = (word >> start) & mask
            if mode == _FLOAT:
                width = 4 if fmt == "<f" else 8
                out[sname] = struct.unpack(fmt, raw.to_bytes(width, "little"))[0] * scale + offset
                continue
            if raw & sign:
                raw -= sign << 1
            out[sname] = raw if mode == _IDENTITY else raw * scale + offset
        return out

    def fast_decoder(self, name: str) -> Any:
        """``fn(data) -> signals``, the fast path of :meth:`decode` for message ``name``, or None
        when the message has none. ``fn`` returns None for a payload shorter than the message
        (then :meth:`decode` says why)."""
        plan = self._plan(name)
        return plan.dec_fn if self.fast else None

    def decode(self, msg: can.Message) -> tuple[str, dict[str, float]]:
        """Return the message name and its physical signal values (choices not applied).

        Raises
        ------
        DbcError
            If the identifier is not in the database.
        """
        plan = self._by_id.get((msg.arbitration_id, bool(msg.is_extended_id)))
        if plan is None:
            width = 8 if msg.is_extended_id else 3
            raise DbcError(f"msg: identifier 0x{msg.arbitration_id:0{width}X} is not in the "
                           f"frame database")
        if self.fast and plan.dec_fn is not None:
            values = plan.dec_fn(msg.data)  # None: payload shorter than the message
            if values is not None:
                return plan.message.name, values
        try:
            values = plan.message.decode(bytes(msg.data), decode_choices=False, scaling=True)
        except Exception as exc:
            raise DbcError(f"msg: cannot decode 0x{msg.arbitration_id:X} as "
                           f"{plan.message.name}: {exc}") from exc
        return plan.message.name, dict(values)
