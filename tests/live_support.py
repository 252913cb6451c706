"""Helpers of the cross-process live tests: the buses to run them on, rtemu as a user starts
it (a subprocess), and a scripted python-can peer. Every wait is bounded."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import can
import pytest

DBC = Path(__file__).parents[1] / "scenarios" / "rtemu.dbc"


def _have_unixcan() -> bool:
    try:
        import rtemu.bus.unixcan  # noqa: F401
    except ImportError:
        return False
    return "unixcan" in can.interfaces.VALID_INTERFACES


def _have_vcan0() -> bool:
    return os.path.exists("/sys/class/net/vcan0")


#: The kinds of real bus the live tests run on: unixcan always, vcan0 where the kernel has it.
KINDS = [
    pytest.param("unixcan", marks=pytest.mark.skipif(not _have_unixcan(),
                                                     reason="no unixcan interface")),
    pytest.param("socketcan", marks=pytest.mark.skipif(not _have_vcan0(),
                                                       reason="no vcan0 on this machine")),
]


def bus_spec(request):
    """Fixture: ``INTERFACE:CHANNEL`` of a fresh bus of the parametrized kind (a module takes
    it with ``bus_spec = pytest.fixture(live_support.bus_spec)``)."""
    kind = request.param
    if kind == "socketcan":
        yield "socketcan:vcan0"
        return
    # short: AF_UNIX socket paths are limited to 107 bytes
    path = tempfile.mkdtemp(prefix="rtl", dir="/tmp")
    yield f"unixcan:{path}"
    shutil.rmtree(path, ignore_errors=True)


def open_peer(spec: str, **kwargs) -> can.BusABC:
    """The test's own member of the bus."""
    interface, _, channel = spec.partition(":")
    return can.Bus(interface=interface, channel=channel, **kwargs)


class Proc:
    """A subprocess with its output in files; killed at :meth:`stop` if still alive."""

    def __init__(self, args: list[str], log: Path) -> None:
        self.log = log
        self._out = open(log, "w")
        self.p = subprocess.Popen(args, stdout=self._out, stderr=subprocess.STDOUT,
                                  start_new_session=True)

    def signal(self, sig: int) -> None:
        self.p.send_signal(sig)

    def wait(self, timeout: float) -> int:
        return self.p.wait(timeout=timeout)

    def text(self) -> str:
        self._out.flush()
        return self.log.read_text()

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGKILL)
            self.p.wait(timeout=10)
        self._out.close()


def rtemu(*args: str, log: Path) -> Proc:
    """``python -m rtemu ARGS`` as a user runs it."""
    return Proc([sys.executable, "-m", "rtemu", *args], log)


def wait_for(peer: can.BusABC, ident: int, timeout: float) -> can.Message | None:
    """The first frame with identifier ``ident`` within ``timeout`` s, else None."""
    end = time.monotonic() + timeout
    while (left := end - time.monotonic()) > 0:
        msg = peer.recv(left)
        if msg is not None and msg.arbitration_id == ident:
            return msg
    return None
