"""Code generation for the frame codec's fast paths: per-message plans and the unrolled
encoders and decoders built from them (used by :mod:`rtemu.bus.codec` only)."""

from __future__ import annotations

import math
import struct
from typing import Any

import can

_new_message = can.Message.__new__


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
        self.dlc = self.length  # python-can keeps the length in bytes in dlc, FD included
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
    # operations in the same order as FrameCodec._fast_encode and the table decode of
    # tests/naive/bus.py, so the bits and the floats are identical; constants travel in the
    # namespace, never as repr().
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
