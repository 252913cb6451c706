"""Frame logs: every delivered frame through python-can's writer for the file suffix."""

from __future__ import annotations

from pathlib import Path

import can

from rtemu.errors import DataFileError, InputError

#: Suffixes rtemu writes (python-can writers); ``.log`` is candump format.
LOG_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc")


class FrameLog:
    """A medium listener that writes each delivered frame (emulated timestamps).

    Parameters
    ----------
    path : str or Path
        Output file; its suffix picks the format (``.log`` when the name has none).
    channel : str
        Channel written for frames that carry none.
    flush_every : int
        Flush text formats after this many frames, so an interrupted run leaves a valid log.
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
        # candump lines: what follows the timestamp up to the payload, and the line's end,
        # depend only on a few fields per identifier; both are built once (python-can's writer
        # builds the whole line per frame). Same text and same timestamp rule as
        # CanutilsLogWriter.on_message_received.
        self._candump = type(self._writer) is can.CanutilsLogWriter
        self._file = file
        self._heads: dict[tuple, tuple[str, str]] = {}
        self._last_ts: float | None = None

    def _candump_line(self, msg: can.Message) -> None:
        ts = msg.timestamp
        last = self._last_ts
        if last is None:  # python-can: the first frame's stamp is the floor of later ones
            last = self._last_ts = ts or 0.0
        if ts is None or ts < last:
            ts = last
        key = (msg.channel, msg.arbitration_id, msg.is_extended_id, msg.is_error_frame,
               msg.is_rx, msg.is_remote_frame, msg.is_fd, msg.bitrate_switch,
               msg.error_state_indicator)
        head = self._heads.get(key)
        if head is None:
            head = self._heads[key] = self._head(msg)
        mid, eol = head
        if msg.is_remote_frame:
            self._file.write(f"({ts:f}) {mid}")
        else:
            self._file.write(f"({ts:f}) {mid}{msg.data.hex().upper()}{eol}")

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
        if delivery.dropped or self._closed:
            return
        if self._candump:
            self._candump_line(delivery.msg)
        else:
            self._writer.on_message_received(delivery.msg)
        self._count += 1
        if self._flush is not None and self._count % self._flush_every == 0:
            self._flush()

    @property
    def frames_written(self) -> int:
        """Frames written so far."""
        return self._count

    def flush(self) -> None:
        """Push buffered lines to the file (text formats)."""
        if self._flush is not None and not self._closed:
            self._flush()

    def close(self) -> None:
        """Finish the file (python-can ``stop()``); safe to call twice."""
        if not self._closed:
            self._closed = True
            self._writer.stop()
