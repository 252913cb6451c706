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

    def __call__(self, delivery: object) -> None:
        if delivery.dropped or self._closed:
            return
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
