"""Frame logs: every delivered frame through python-can's writer for the file suffix; candump
``.log`` lines (python-can's text) are captured per frame and formatted in bulk."""

from __future__ import annotations

from pathlib import Path

import can

from rtemu.errors import DataFileError, InputError

#: Suffixes rtemu writes (python-can writers); ``.log`` is candump format.
LOG_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc")


def _candump_text(templates, lines: list, held: list, floor) -> str:
    """candump lines of held frames (template, timestamp, payload hex digits per frame);
    ``floor`` is the first frame's stamp (python-can's timestamp rule)."""
    from rtemu.report._format import candump_records

    stamps, hexes = held[1::3], held[2::3]
    got = candump_records(held[0::3], stamps, hexes, floor)
    if got is None:  # a stamp that is not a number (None): every line through Python
        return "".join(_candump_py(lines, held[i], held[i + 1], held[i + 2], floor)
                       for i in range(0, len(held), 3))
    rec, data = got
    literals = []
    for i in (rec[:, 0] < 0).nonzero()[0].tolist():
        literals.append(_candump_py(lines, held[3 * i], stamps[i], hexes[i], floor
                                    ).encode("utf-8"))
        rec[i, 0] = -len(literals)
    # literal lines keep their record: the renderer skips its other 3 values
    text = templates.render(rec.ravel(), literals, data, lit_skip=3)
    if text is None:  # not reached (stamps below 1e6 s, small integers): kept exact anyway
        return "".join(_candump_py(lines, held[i], held[i + 1], held[i + 2], floor)
                       for i in range(0, len(held), 3))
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
        self._ids: dict[tuple, int] = {}
        # plain frames (standard identifier, data, not FD): template by identifier, checked
        # against the channel and direction by identity, cheaper than a tuple key per frame
        self._plain: dict[int, tuple] = {}
        self._lines: list[tuple[str, str, bool]] = []  # per template: mid, eol, remote
        self._templates = None
        self._held: list = []  # template, timestamp, payload hex digits per frame held
        self._held_max = 3 * self._flush_every
        self._floor: float | None = None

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
        t = self._ids[key] = self._templates.add(parts, fields=3)  # remote frames too
        self._lines.append((mid, eol, remote))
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

    def __call__(self, delivery: object) -> None:
        if delivery.dropped:
            return
        if self._holding:
            # the hot path: a template number, the stamp and the payload's digits are held;
            # formatting comes later
            msg = delivery.msg
            if msg.is_fd or msg.is_remote_frame or msg.is_error_frame or msg.is_extended_id:
                t = self._template_of(msg)
            else:
                c = self._plain.get(msg.arbitration_id)
                if c is not None and c[0] is msg.channel and c[1] is msg.is_rx:
                    t = c[2]
                else:
                    t = self._template_of(msg)
                    self._plain[msg.arbitration_id] = (msg.channel, msg.is_rx, t)
            held = self._held
            held += (t, msg.timestamp, msg.data.hex())
            if len(held) >= self._held_max:
                self._write_out()
                self._flush()
            return
        if self._closed:
            return
        self._writer.on_message_received(delivery.msg)
        self._count += 1
        if self._flush is not None and self._count % self._flush_every == 0:
            self._flush()

    def _write_out(self) -> None:
        # format the lines held and hand them to the file; cleared only once written
        held = self._held
        if not held:
            return
        if self._floor is None:  # python-can: the first frame's stamp is the floor of later ones
            self._floor = held[1] or 0.0
        self._file.write(_candump_text(self._templates, self._lines, held, self._floor))
        self._count += len(held) // 3
        held.clear()

    @property
    def frames_written(self) -> int:
        """Frames written so far (held ones included)."""
        return self._count + len(self._held) // 3

    def flush(self) -> None:
        """Write out the lines held and push them to the file (text formats)."""
        if not self._closed:
            self._write_out()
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
