"""Mirrors: copy every delivered frame onto another python-can bus (vcan0, virtual, ...)."""

from __future__ import annotations

import logging

from rtemu.bus.realbus import BusAddress, check_interface, open_bus

_LOG = logging.getLogger(__name__)


class Mirror:
    """A medium listener that re-sends each delivered frame on a python-can bus.

    The bus is opened here, so a missing interface or channel fails at start with a
    :class:`~rtemu.errors.BusError`; a send that fails later is counted and logged, never
    raised into the emulation.

    Parameters
    ----------
    interface : str
        python-can interface name (``socketcan``, ``unixcan``, ``virtual``, ...).
    channel : object
        Channel of that interface (``vcan0``, a unixcan directory, a virtual channel name).
    **kwargs
        Further python-can bus arguments.
    """

    def __init__(self, interface: str, channel: object, **kwargs: object) -> None:
        self.interface, self.channel = interface, channel
        check_interface(interface, "mirror")
        self._bus = open_bus(BusAddress(interface, channel, "mirror"), **kwargs)
        self.sent = 0
        self.failed = 0
        self._closed = False

    def __call__(self, delivery: object) -> None:
        if delivery.dropped or self._closed:
            return
        try:
            self._bus.send(delivery.msg, timeout=0)
            self.sent += 1
        except Exception as exc:  # keep the run going; report through counters and the log
            self.failed += 1
            if self.failed == 1:
                _LOG.warning("mirror %s/%s: send failed: %s", self.interface, self.channel, exc)

    def close(self) -> None:
        """Shut the mirror bus down; safe to call twice."""
        if not self._closed:
            self._closed = True
            self._bus.shutdown()
