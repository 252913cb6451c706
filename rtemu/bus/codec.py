"""Frame codec: ``scenarios/rtemu.dbc`` through cantools, with a precompiled fast path.

cantools is the definition and the decoder of record; the fast path is derived from the loaded
cantools database (bit positions, scaling, ranges) for little-endian signals and agrees with it
(tests/test_bus_codec.py checks both ways with hypothesis). ``encoder``/``tuple_decoder`` give
positional per-message functions for hot loops, identical to encode/decode
(tests/test_bus_codec_positional.py).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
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


def _enc_exprs(plan: _Plan, ns: dict[str, Any],
               lean: bool = False) -> tuple[list[str], list[str]]:
    # per signal i of plan.enc (value v{i}): its range check and its shifted raw term; the
    # constants go into ns, never into the source as repr(). lean (the positional encoder, which
    # falls back to encode() on any exception) drops what cannot change an accepted result: an
    # int offset of 0 (v - 0 is v for an int or a float) and round() of an identity signal (v &
    # mask is round(v) & mask for an int; a float raises TypeError, so encode() handles it).
    checks, terms = [], []
    for i, (_, start, mask, lo, hi, mode, a, b) in enumerate(plan.enc):
        if lean and mode == _IDENTITY:
            # only an int gets through v & mask, and for an int lo <= v is ceil(lo) <= v (an
            # int-int comparison, cheaper); an unbounded side needs no test at all
            lo = None if lo == -math.inf else math.ceil(lo)
            hi = None if hi == math.inf else math.floor(hi)
        ns[f"lo{i}"], ns[f"hi{i}"], ns[f"a{i}"], ns[f"b{i}"] = lo, hi, a, b
        if lo is not None and hi is not None:
            checks.append(f"lo{i} <= v{i} <= hi{i}")
        elif lo is not None or hi is not None:
            checks.append(f"lo{i} <= v{i}" if hi is None else f"v{i} <= hi{i}")
        if mode == _LINEAR:
            zero = lean and type(a) is int and a == 0
            raw = f"round(v{i} / b{i})" if zero else f"round((v{i} - a{i}) / b{i})"
        elif mode == _IDENTITY:
            raw = f"v{i}" if lean else f"round(v{i})"
        elif mode == _METHOD:
            raw = f"a{i}(v{i})"
        else:
            raw = f"int.from_bytes(struct.pack(a{i}, v{i}), 'little')"
        terms.append(f"(({raw}) & {mask}) << {start}")
    return checks, terms


def _dec_expr(plan: _Plan, i: int, ns: dict[str, Any],
              lean: bool = False) -> tuple[list[str], str]:
    # statements that leave the raw field of signal i of plan.dec in r{i} (sign applied), and
    # the expression of its physical value. lean (the tuple decoder) gives one expression with
    # the same value, type and bits: the sign by (r ^ sign) - sign, and no "+ offset" for an
    # offset 0 that cannot change r * scale (scale > 0, so never -0.0; an int 0, or a float
    # scale, so the type stays)
    _, start, mask, sign, mode, scale, offset, fmt = plan.dec[i]
    ns[f"s{i}"], ns[f"o{i}"], ns[f"f{i}"] = scale, offset, fmt
    if lean and mode != _FLOAT:
        raw = f"((word >> {start}) & {mask})"
        if sign:
            raw = f"(({raw} ^ {sign}) - {sign})"
        if mode == _IDENTITY:
            return [], raw
        keep = not (offset == 0 and scale > 0
                    and (type(offset) is int or type(scale) is float))
        return [], f"{raw} * s{i}" + (f" + o{i}" if keep else "")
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
    enc += [f"        v{i} = signals[{e[0]!r}]" for i, e in enumerate(plan.enc)] or ["        pass"]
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


def _compile_encoder(plan: _Plan, order: list[int], slow: Any, fast: bool) -> Any:
    # fn(*values) -> can.Message for FrameCodec.encoder: the parameters are the v{i} of
    # _enc_exprs in the caller's order, so the arithmetic is encode()'s own, and the Message is
    # built in the same call. Any failure (out of range, NaN, a choice name, a type the
    # arithmetic rejects) returns slow(name, dict), i.e. encode() itself, so the result or the
    # exception is encode()'s; slow is called after the try statement, so its exception carries
    # no unrelated __context__. Without a fast path (fast False) fn only calls encode().
    names = tuple(plan.message.signals[i].name for i in order)
    ns: dict[str, Any] = {"struct": struct, "new": _new_message, "Message": can.Message,
                          "slow": slow, "name": plan.message.name, "names": names,
                          "fid": plan.frame_id, "ext": plan.ext, "dlc": plan.dlc, "fd": plan.fd}
    params = ", ".join(f"v{i}" for i in order)
    values = f"({params},)" if order else "()"
    src = [f"def enc({params}):"]
    if fast:
        checks, terms = _enc_exprs(plan, ns, lean=True)
        src += ["    try:", f"        if {' and '.join(checks) or 'True'}:",
                f"            data = bytearray(({' | '.join(terms) or '0'})"
                f".to_bytes({plan.length}, 'little'))",
                "            msg = new(Message)"]
        src += [f"            msg.{attr} = {value}" for attr, value in (
            ("timestamp", "0.0"), ("arbitration_id", "fid"), ("is_extended_id", "ext"),
            ("is_remote_frame", "False"), ("is_error_frame", "False"), ("channel", "None"),
            ("dlc", "dlc"), ("data", "data"), ("is_fd", "fd"), ("is_rx", "False"),
            ("bitrate_switch", "fd"), ("error_state_indicator", "False"))]
        src += ["            return msg", "    except Exception:", "        pass"]
    src += [f"    return slow(name, dict(zip(names, {values})))"]
    exec("\n".join(src), ns)  # source generated just above
    return ns["enc"]


def _compile_tuple_decoder(plan: _Plan, picks: list[int]) -> Any:
    # fn(data) -> tuple of the plan.dec signals picked, with dec_fn's arithmetic for each (only
    # the picked ones are computed). Every field lies inside the message (cantools' strict load
    # checks it), so a longer payload needs no slice: the bits above the message are never read.
    ns: dict[str, Any] = {"struct": struct}
    fits = all(d[1] + d[2].bit_length() <= 8 * plan.length for d in plan.dec)
    payload = "data" if fits else f"data[:{plan.length}]"
    src = ["def dec(data):", f"    if len(data) < {plan.length}:", "        return None",
           f"    word = int.from_bytes({payload}, 'little')"]
    exprs = {}
    for i in picks:
        if i not in exprs:
            lines, exprs[i] = _dec_expr(plan, i, ns, lean=True)
            src += lines
    out = ", ".join(exprs[i] for i in picks)
    src.append(f"    return ({out},)" if picks else "    return ()")
    exec("\n".join(src), ns)  # source generated just above
    return ns["dec"]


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

    def encoder(self, name: str, signals: Sequence[str]) -> Callable[..., can.Message]:
        """``fn(*values) -> can.Message``: :meth:`encode` of message ``name`` with the physical
        values of ``signals`` given positionally, in that order.

        ``fn(*values)`` returns a Message equal in every attribute to
        ``encode(name, dict(zip(signals, values)))`` and raises exactly what that raises; it
        saves the dict and the dispatch (the fast path is generated for the given order). Any
        value the generated path does not take (out of range, NaN, a choice name, a float for
        an unscaled integer signal) goes to :meth:`encode` itself, correct but slower: pass
        ints for the unscaled signals in a hot loop.

        Parameters
        ----------
        name : str
            A message of the database.
        signals : sequence of str
            Every signal of the message, each once, in the order ``fn`` takes them (of a
            multiplexed message: the signals of one multiplexer value, which cantools checks).

        Raises
        ------
        DbcError
            If ``name`` is not in the database, or ``signals`` misses, repeats or adds a name.

        Examples
        --------
        >>> codec = FrameCodec()
        >>> volt = codec.encoder("VOLT_J1", ("dac", "cycle"))
        >>> bytes(volt(1.5, 7)) == bytes(codec.encode("VOLT_J1", {"dac": 1.5, "cycle": 7}))
        True
        """
        plan = self._plan(name)
        expected = [s.name for s in plan.message.signals]
        given = [signals] if isinstance(signals, str) else list(signals)
        # a multiplexed message is encoded from the signals of one multiplexer value only
        # (cantools refuses the others), so its encoder takes those and cantools checks them
        muxed = any(s.is_multiplexer or s.multiplexer_ids for s in plan.message.signals)
        problems = [
            (label, names) for label, names in (
                ("missing", [] if muxed else [n for n in expected if n not in given]),
                ("unknown", [n for n in given if n not in expected]),
                ("repeated", sorted({n for n in given if given.count(n) > 1}, key=str)))
            if names]
        if problems or isinstance(signals, str):
            detail = "; ".join(f"{label} {names}" for label, names in problems)
            raise DbcError(f"signals: an encoder of {name} takes each of its signals {expected} "
                           f"once, as a sequence of names; given {signals!r}"
                           + (f" ({detail})" if detail else ""))
        order = [expected.index(n) for n in given]
        return _compile_encoder(plan, order, self.encode, self.fast and plan.enc is not None)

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

    def tuple_decoder(self, name: str,
                      signals: Sequence[str]) -> Callable[[bytes | bytearray], tuple | None]:
        """``fn(data) -> tuple | None``: the physical values of ``signals`` of message ``name``
        decoded from a payload, in the given order.

        Each value is the very one (same type, same bits) :meth:`decode` gives for that signal;
        only the signals asked for are computed. ``fn`` returns None when ``data`` is shorter
        than the message (then :meth:`decode` says why). Messages without a fast path go
        through cantools, as in :meth:`decode`.

        Parameters
        ----------
        name : str
            A message of the database.
        signals : sequence of str
            Any of its signals, in the order of the tuple (a name may repeat).

        Raises
        ------
        DbcError
            If ``name`` is not in the database or a name in ``signals`` is not one of its
            signals.

        Examples
        --------
        >>> codec = FrameCodec()
        >>> volt = codec.tuple_decoder("VOLT_J1", ("cycle", "dac"))
        >>> volt(codec.encode("VOLT_J1", {"dac": 1.25, "cycle": 7}).data)
        (7, 1.25)
        """
        plan = self._plan(name)
        expected = [s.name for s in plan.message.signals]
        given = [signals] if isinstance(signals, str) else list(signals)
        unknown = [n for n in given if n not in expected]
        if unknown or isinstance(signals, str):
            raise DbcError(f"signals: {name} has the signals {expected}; given {signals!r}"
                           + (f" (unknown {unknown})" if unknown else "")
                           + (", a sequence of names was expected" if isinstance(signals, str)
                              else ""))
        if self.fast and plan.dec is not None:
            return _compile_tuple_decoder(plan, [expected.index(n) for n in given])
        length, slow, keys = plan.length, self._cantools_decode, tuple(given)

        def dec(data: bytes | bytearray) -> tuple | None:
            if len(data) < length:
                return None
            values = slow(plan, data)
            try:
                return tuple(values[k] for k in keys)
            except KeyError:  # a multiplexed signal the multiplexer value leaves out
                raise DbcError(f"data: this {name} frame carries the signals {list(values)}, "
                               f"not all of {list(keys)}") from None

        return dec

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
        return plan.message.name, self._cantools_decode(plan, msg.data)

    @staticmethod
    def _cantools_decode(plan: _Plan, data: bytes | bytearray) -> dict[str, float]:
        try:
            values = plan.message.decode(bytes(data), decode_choices=False, scaling=True)
        except Exception as exc:
            raise DbcError(f"msg: cannot decode 0x{plan.frame_id:X} as "
                           f"{plan.message.name}: {exc}") from exc
        return dict(values)
