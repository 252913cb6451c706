"""Frame logs: every delivered frame through python-can's writer for the file suffix; candump
``.log`` lines (python-can's text) are captured per frame and formatted in bulk."""

from __future__ import annotations

import struct
from operator import itemgetter
from pathlib import Path

import can
import numpy as np

from rtemu.bus._medium_base import JOURNAL_FIELDS
from rtemu.errors import DataFileError, InputError

#: Suffixes rtemu writes (python-can writers); ``.log`` is candump format.
LOG_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc")
#: a held frame's info: template << _PAYLOAD_BITS | payload length: rtemu.report._format's
#: PAYLOAD_BITS (a test checks they agree), not imported: _format loads numba
_PAYLOAD_BITS = 20
#: most candump frames held before they are written out, whatever ``flush_every`` says
HOLD_FRAMES = 4096
#: a held frame: its info and its stamp, packed
_HELD = struct.Struct("=qd")
_PACK_HELD = _HELD.pack
_HELD_DTYPE = np.dtype([("info", "=i8"), ("stamp", "=f8")])
# the parts of a medium journal record (rtemu.bus.medium.Medium.add_journal)
_FIELDS, _DATA, _END, _DROPPED = itemgetter(0), itemgetter(1), itemgetter(5), itemgetter(7)


def _candump_text(templates, lines: list, info: np.ndarray, stamps: np.ndarray,
                  payloads: bytes, odd: dict, floor) -> str:
    """candump lines of held frames: ``info`` (template and payload length), ``stamps``,
    the payloads back to back, ``odd`` the stamps that were not floats by frame, ``floor``
    the first frame's stamp (python-can's timestamp rule)."""
    from rtemu.report._format import candump_records

    rec = candump_records(info, stamps, floor)
    for i in odd:
        rec[i, 0] = -1
    literals = []
    for i in (rec[:, 0] < 0).nonzero()[0].tolist():
        lo, hi = int(rec[i, 2]), int(rec[i, 3])
        ts = odd[i] if i in odd else float(stamps[i])
        literals.append(_candump_py(lines, int(info[i]) >> _PAYLOAD_BITS, ts,
                                    payloads[lo:hi].hex(), floor).encode("utf-8"))
        rec[i, 0] = -len(literals)
    # literal lines keep their record: the renderer skips its other 3 values
    text = templates.render(rec.ravel(), literals, np.frombuffer(payloads, dtype=np.uint8),
                            lit_skip=3)
    return text.decode("utf-8")


def _candump_py(lines: list, t: int, ts, hexes: str, floor) -> str:
    # python-can's line, for the stamps integer rounding does not format exactly
    if ts is None or ts < floor:
        ts = floor
    mid, eol, remote = lines[t]
    return f"({ts:f}) {mid}" if remote else f"({ts:f}) {mid}{hexes.upper()}{eol}"


class FrameLog:
    """A medium listener that writes each delivered frame (emulated timestamps).

    Parameters
    ----------
    path : str or Path
        Output file; its suffix picks the format (``.log`` when the name has none).
    channel : str
        Channel written for frames that carry none.
    flush_every : int
        Write out and flush text formats after this many frames (candump lines are held and
        formatted together until then, or until :meth:`flush` or :meth:`close`), so an
        interrupted run leaves a valid log.
    """

    def __init__(
        self, path: str | Path, *, channel: str = "rtemu0", flush_every: int = 256
    ) -> None:
        path = Path(path)
        if path.suffix == "":
            path = path.with_suffix(".log")
        if path.suffix.lower() not in LOG_SUFFIXES:
            raise InputError(f"path: log suffix must be one of {LOG_SUFFIXES}, found {path.name!r}")
        if not path.parent.is_dir():
            raise DataFileError(f"path: directory {str(path.parent)!r} does not exist")
        self.path = path
        kwargs = {"channel": channel} if path.suffix.lower() == ".log" else {}
        self._writer = can.Logger(str(path), **kwargs)
        if path.suffix.lower() == ".asc":
            # ASC stores times relative to its first event: anchor it at emulated time 0 so the
            # frames keep their emulated timestamps (the header date is then the Unix epoch).
            self._writer.log_event("rtemu emulated time origin", timestamp=0.0)
        self._flush_every = max(1, int(flush_every))
        self._channel = channel
        self._count = 0
        self._closed = False
        file = getattr(self._writer, "file", None)
        # BLF buffers whole compressed containers; only text files flush line by line.
        self._flush = getattr(file, "flush", None) if path.suffix.lower() != ".blf" else None
        # candump lines are captured (a template per identifier and flags, the stamp, the
        # payload's hex digits) and formatted in bulk when written out: every ``flush_every``
        # frames, on flush() and on close(). Same text and same timestamp rule as python-can's
        # CanutilsLogWriter.on_message_received, which builds and writes each line itself.
        self._candump = type(self._writer) is can.CanutilsLogWriter
        self._holding = self._candump  # candump and not closed: the one test per frame
        self._file = file
        # template numbers (shifted into a held frame's info) by the fields the line shows
        self._ids: dict[tuple, int] = {}
        # journal records (the medium's path): template number by the record's frame fields,
        # looked up for a whole batch in one map()
        self._journal_ids: dict[tuple, int] = {}
        self._lines: list[tuple[str, str, bool]] = []  # per template: mid, eol, remote
        self._templates = None
        # frames held, packed (Python objects held until the write-out would be cold by
        # then): info (template and payload length) and stamp per frame, the payloads back to
        # back, and the stamps that are not floats (None, int) by their frame's offset
        self._held = bytearray()
        self._payloads = bytearray()
        self._odd: dict[int, object] = {}
        self._floor: float | None = None
        self._hold_bytes = _HELD.size * min(self._flush_every, HOLD_FRAMES)
        self._next_flush = self._flush_every

    def _template_of(self, msg: can.Message) -> int:
        key = (msg.channel, msg.arbitration_id, msg.is_extended_id, msg.is_error_frame,
               msg.is_rx, msg.is_remote_frame, msg.is_fd, msg.bitrate_switch,
               msg.error_state_indicator)
        t = self._ids.get(key)
        return self._template(key, msg) if t is None else t

    def _template(self, key: tuple, msg: can.Message) -> int:
        from rtemu.report._format import OP_HEX, OP_SEC6, Templates

        if self._templates is None:
            self._templates = Templates()  # fields: microseconds, payload start and end
        mid, eol = self._head(msg)
        remote = bool(msg.is_remote_frame)
        parts = ["(", (OP_SEC6, 0), ") " + mid] + ([] if remote else [(OP_HEX, 1), eol])
        t = self._ids[key] = self._templates.add(parts, fields=3) << _PAYLOAD_BITS
        self._lines.append((mid, eol, remote))  # remote frames take 3 fields too
        return t

    def _head(self, msg: can.Message) -> tuple[str, str]:
        from can.io.canutils import CAN_ERR_BUSERROR, CAN_ERR_FLAG, CANFD_BRS, CANFD_ESI

        channel = msg.channel if msg.channel is not None else self._writer.channel
        if isinstance(channel, int) or (isinstance(channel, str) and channel.isdigit()):
            channel = f"can{channel}"
        if msg.is_error_frame:
            mid = f"{channel} {CAN_ERR_FLAG | CAN_ERR_BUSERROR:08X}#"
            eol = "\n"
        else:
            width = 8 if msg.is_extended_id else 3
            mid = f"{channel} {msg.arbitration_id:0{width}X}#"
            eol = " R\n" if msg.is_rx else " T\n"
        if msg.is_remote_frame:
            mid += f"R{eol}"
        elif msg.is_fd:
            flags = ((CANFD_BRS if msg.bitrate_switch else 0)
                     | (CANFD_ESI if msg.error_state_indicator else 0))
            mid += f"#{flags:X}"
        return mid, eol

    @property
    def flush_every(self) -> int:
        """Frames between write-outs (and flushes of text formats)."""
        return self._flush_every

    def _journal_message(self, record: tuple) -> can.Message:
        # the frame of a medium journal record as the receivers got it
        fields, data, end = record[0], record[1], record[5]
        return can.Message(timestamp=end / 1e9, channel=self._channel, is_rx=True, data=data,
                           **dict(zip(JOURNAL_FIELDS, fields, strict=True)))

    def records(self, records: list[tuple]) -> None:
        """As a medium journal reader (:meth:`rtemu.bus.Medium.add_journal`): log every frame
        of ``records`` that was not dropped, as :meth:`tap` logs its message."""
        if any(map(_DROPPED, records)):
            records = [r for r in records if not r[7]]
        if not records:
            return
        if not self._holding:  # another format (or closed): python-can's writer per frame
            for record in records:
                self.tap(self._journal_message(record), None, 0, 0, 0, 1, False)
            return
        # the batch in a few C-level passes: templates by the frames' fields, payload lengths,
        # stamps (end_ns / 1e9, the float the medium gives msg.timestamp)
        fields = list(map(_FIELDS, records))
        known = self._journal_ids
        templates = list(map(known.get, fields))
        if None in templates:
            for i, t in enumerate(templates):
                if t is None:
                    t = known.get(fields[i])
                    if t is None:
                        t = known[fields[i]] = self._template_of(
                            self._journal_message(records[i]))
                    templates[i] = t
        datas = list(map(_DATA, records))
        n = len(records)
        held = np.empty(n, dtype=_HELD_DTYPE)
        held["info"] = np.fromiter(templates, np.int64, n) | np.fromiter(map(len, datas),
                                                                          np.int64, n)
        held["stamp"] = np.fromiter(map(_END, records), np.int64, n) / 1e9
        self._held += held.tobytes()
        self._payloads += b"".join(datas)
        if len(self._held) >= self._hold_bytes:
            self._write_out_held()

    def __call__(self, delivery: object) -> None:
        """As a medium listener: log ``delivery.msg`` unless it was dropped."""
        self.tap(delivery.msg, None, 0, 0, 0, 1, delivery.dropped)

    def tap(self, msg: can.Message, sender: object, queued_ns: int, start_ns: int, end_ns: int,
            attempts: int, dropped: bool) -> None:
        """As a medium tap (:meth:`rtemu.bus.Medium.add_tap`): log ``msg`` unless dropped."""
        if dropped:
            return
        if self._holding:
            # a template number, the stamp and the payload are held; formatting comes later
            t = self._template_of(msg)
            held = self._held
            ts = msg.timestamp
            if type(ts) is not float:
                self._odd[len(held)] = ts
                ts = 0.0
            data = msg.data
            held += _PACK_HELD(t | len(data), ts)
            payloads = self._payloads
            payloads += data
            if len(held) >= self._hold_bytes:
                self._write_out_held()
            return
        if self._closed:
            return
        self._writer.on_message_received(msg)
        self._count += 1
        if self._flush is not None and self._count % self._flush_every == 0:
            self._flush()

    def _write_out_held(self) -> None:
        # the frames held reached the hold limit: write them out, and flush the file once
        # flush_every frames have been written since the last flush
        self._write_out()
        if self._count >= self._next_flush:
            self._next_flush = self._count + self._flush_every
            self._flush()

    def _write_out(self) -> None:
        # format the lines held and hand them to the file; cleared only once written
        held = self._held
        if not held:
            return
        frames = np.frombuffer(bytes(held), dtype=_HELD_DTYPE)
        odd = {k // _HELD.size: ts for k, ts in self._odd.items()}
        if self._floor is None:  # python-can: the first frame's stamp is the floor of later ones
            self._floor = odd.get(0, float(frames["stamp"][0])) or 0.0
        text = _candump_text(self._templates, self._lines, frames["info"].copy(),
                             frames["stamp"].copy(), bytes(self._payloads), odd, self._floor)
        self._file.write(text)
        self._count += len(frames)
        held.clear()
        self._payloads.clear()
        self._odd.clear()

    @property
    def frames_written(self) -> int:
        """Frames written so far (held ones included)."""
        return self._count + len(self._held) // _HELD.size

    def flush(self) -> None:
        """Write out the lines held and push them to the file (text formats)."""
        if not self._closed:
            self._write_out()
            self._next_flush = self._count + self._flush_every
            if self._flush is not None:
                self._flush()

    def close(self) -> None:
        """Finish the file (python-can ``stop()``); safe to call twice."""
        if not self._closed:
            self._closed = True
            self._holding = False
            try:
                self._write_out()
            finally:
                self._writer.stop()
