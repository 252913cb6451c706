"""Frame codec: ``scenarios/rtemu.dbc`` through cantools, with a precompiled fast path.

cantools is the definition and the decoder of record; the fast path is derived from the loaded
cantools database (bit positions, scaling, ranges) for little-endian signals and agrees with it
(tests/test_bus_codec.py checks both ways with hypothesis). ``encoder``/``tuple_decoder`` give
positional per-message functions for hot loops, identical to encode/decode
(tests/test_bus_codec_positional.py).
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import can

from rtemu.bus._codegen import (
    _IDENTITY,
    _LINEAR,
    _METHOD,
    _compile_encoder,
    _compile_tuple_decoder,
    _Plan,
)
from rtemu.errors import DbcError, InputError

_new_message = can.Message.__new__


def load_dbc(path: str | Path | None = None) -> Any:
    """Load a DBC file with cantools (the shipped ``rtemu.dbc`` when ``path`` is None).

    The database is parsed once per file version (path, device, inode, modification time,
    size) and shared by every caller: treat it as read-only.

    Raises
    ------
    DbcError
        If the file is missing or cantools cannot parse it.
    """
    if path is None:
        from rtemu.resources import dbc_path

        path = dbc_path()
    path = Path(path)
    if not path.is_file():
        raise DbcError(f"dbc_path: frame database {str(path)!r} does not exist")
    stat = path.stat()
    # device and inode too: a relative path names another file after a change of directory
    return _load_dbc(path, (stat.st_dev, stat.st_ino, stat.st_mtime_ns, stat.st_size))


@functools.lru_cache(maxsize=16)
def _load_dbc(path: Path, version: tuple[int, int, int, int]) -> Any:
    # one parse per file version: a run needs the database for the scenario check, the engine's
    # codec and the static budget
    import cantools

    try:
        return cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except Exception as exc:  # cantools raises ParseError, UnsupportedDatabaseFormatError, ...
        raise DbcError(f"dbc_path: {str(path)!r} is not a valid DBC file: {exc}") from exc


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
