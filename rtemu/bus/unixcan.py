"""The python-can interface ``unixcan``: a vcan-like bus shared by the processes of one machine.

A channel is a directory; each member listens on one AF_UNIX socket file in it and holds a
connection to every other member's file, over which it sends each frame. No server, nothing
leaves the machine.
"""

from __future__ import annotations

import fcntl
import logging
import os
import select
import socket
import stat
import struct
import tempfile
import termios
import threading
import time
from typing import Any

import can
from can import CanProtocol

from rtemu.bus._unixcan_wire import HEADER_SIZE, MAX_RECORD, decode, encode, sent_at
from rtemu.errors import BusError

_LOG = logging.getLogger(__name__)

#: Suffix of a member's socket file in the channel directory.
SUFFIX = ".ucan"
_SUN_PATH_MAX = 107  # Linux: 108 bytes of sun_path including the terminating NUL
# A directory's mtime may be coarse (a timer tick): a member that joins in the same tick as
# the last re-scan leaves the mtime unchanged. Until a scan sees an mtime this old, senders
# keep re-scanning (at most once per _RESCAN_NS) so that such a member is found quickly.
_SETTLE_NS = 50_000_000
_RESCAN_NS = 1_000_000
# A sender looks at the directory's mtime at most this often (a stat per frame would cost
# more than the send itself): a member that joins during a burst misses at most this much.
_CHECK_NS = 500_000
_SEND_FLAGS = socket.MSG_DONTWAIT | socket.MSG_NOSIGNAL
_GONE = (BrokenPipeError, ConnectionResetError, ConnectionRefusedError, FileNotFoundError)


def default_channel() -> str:
    """The channel used when none is given: ``<tmp>/unixcan-<uid>/can0``."""
    return os.path.join(_base_dir(), "can0")


def _base_dir() -> str:
    return os.path.join(tempfile.gettempdir(), f"unixcan-{os.getuid()}")


def _outq(sock: socket.socket) -> int:
    # SIOCOUTQ (= TIOCOUTQ): an AF_UNIX socket's bytes sent and not yet read by its peer
    return struct.unpack("i", fcntl.ioctl(sock, termios.TIOCOUTQ, b"\0\0\0\0"))[0]


def _seqpacket() -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    sock.setblocking(False)
    return sock


class _Peer:
    """Another member: our connection to its socket file, and the frames it did not take."""

    __slots__ = ("congested", "dropped", "name", "sock")

    def __init__(self, name: str, sock: socket.socket) -> None:
        self.name, self.sock = name, sock
        self.congested = False
        self.dropped = 0


class UnixCanBus(can.BusABC):
    """A member of a machine-local CAN bus whose channel is a directory.

    Every member receives every frame another member sends, as on a Linux ``vcan``.

    Parameters
    ----------
    channel : str or os.PathLike, optional
        The bus's directory, created if missing; ``<tmp>/unixcan-<uid>/can0`` when omitted.
    can_filters : list of dict, optional
        python-can filters, applied by python-can in ``recv``.
    receive_own_messages : bool
        Also receive this member's own frames (``is_rx=False``), through the same path.
    peer_wait : float
        Seconds ``send`` waits for room when a member's queue is full (a member holds about
        270 unread frames from each sender, as many as a vcan socket's receive buffer);
        ``send(msg, timeout=T)`` waits ``T`` instead (0: never). A member
        still full after that wait is marked congested: its frames are dropped and counted
        without waiting until it takes one again, so a stopped or dead process costs a
        sender at most one wait, as a dead node on a real bus costs nothing.
    **kwargs
        Further python-can arguments (ignored, as python-can's ``virtual`` does).

    Attributes
    ----------
    tx_dropped : int
        Frames (per receiving member) this member could not deliver.

    Raises
    ------
    BusError
        The directory cannot be created or used, or its path is too long for a socket address.

    Notes
    -----
    Frames from one sender arrive in order; frames of several senders waiting at once are
    taken in the order they were sent. ``fileno`` is an epoll descriptor: readable when a
    frame (or a new member's connection) waits.
    """

    def __init__(
        self,
        channel: Any = None,
        can_filters: can.typechecking.CanFilters | None = None,
        *,
        receive_own_messages: bool = False,
        peer_wait: float = 0.02,
        **kwargs: object,
    ) -> None:
        path = default_channel() if channel is None else os.fspath(channel)
        if not isinstance(path, str) or not path:
            raise BusError(f"unixcan channel: expected a directory path, found {channel!r}")
        self._dir = os.path.abspath(path)
        self._token = int.from_bytes(os.urandom(8), "little")
        self._name = f"{os.getpid()}-{self._token:016x}{SUFFIX}"
        self._path = os.path.join(self._dir, self._name)
        # bound under a name the members ignore, listening, then renamed into place: a member
        # that finds a file under SUFFIX can connect at once, and takes a refusal for a stale
        # file it may remove (a bound but not yet listening socket would be taken for one)
        pending = self._path + ".tmp"
        size = len(os.fsencode(pending))
        if size > _SUN_PATH_MAX:
            raise BusError(
                f"unixcan channel {path!r}: the directory path is too long for an AF_UNIX "
                f"socket address ({size} bytes with the member's file name, at most "
                f"{_SUN_PATH_MAX}); choose a shorter directory"
            )
        try:
            os.makedirs(self._dir, exist_ok=True)
        except OSError as exc:
            raise BusError(f"unixcan channel {path!r}: cannot create the directory: {exc}") from exc
        listener = _seqpacket()
        try:
            listener.bind(pending)
            listener.listen(128)
            os.rename(pending, self._path)
            own = _seqpacket()
            own.connect(self._path)
        except OSError as exc:
            listener.close()
            for name in (pending, self._path):
                try:
                    os.unlink(name)
                except OSError:
                    pass
            raise BusError(f"unixcan channel {path!r}: cannot listen there: {exc}") from exc
        self._listener, self._own = listener, own
        self._ep = select.epoll()
        self._ep.register(listener.fileno(), select.EPOLLIN)
        # select() takes descriptors below FD_SETSIZE only: above, waits use epoll's own
        # (millisecond) timeout
        self._ep_fds = (self._ep.fileno(),) if self._ep.fileno() < 1024 else ()
        self._conns: dict[int, socket.socket] = {}  # fd -> accepted connection
        self.channel = path
        self.channel_info = f"unixcan directory {path!r}"
        self._can_protocol = CanProtocol.CAN_FD
        self.receive_own_messages = bool(receive_own_messages)
        self.peer_wait = float(peer_wait)
        self.tx_dropped = 0
        self._lock = threading.Lock()
        self._peers: dict[str, _Peer] = {}
        self._peer_list: tuple[_Peer, ...] = ()
        self._seen_mtime = -1
        self._unsettled = False
        self._last_scan = 0
        self._last_check = -_CHECK_NS
        self._closed = False
        super().__init__(channel=path, can_filters=can_filters, **kwargs)

    # --- membership ------------------------------------------------------------------------

    @property
    def peers(self) -> list[str]:
        """File names of the other members this member currently sends to."""
        with self._lock:
            self._refresh(force=True)
            return sorted(self._peers)

    def unread(self) -> int:
        """Bytes of this member's frames that some member has not read yet (0 once every
        member took every frame this one sent): a sender can wait for its readers with it."""
        with self._lock:
            total = 0
            for peer in self._peer_list:
                try:
                    total += _outq(peer.sock)
                except OSError:
                    pass
            return total

    def _refresh(self, force: bool = False) -> None:
        """Re-scan the directory when its mtime changed (or may hide a change)."""
        now = time.monotonic_ns()
        if not force and now - self._last_check < _CHECK_NS:
            return
        self._last_check = now
        try:
            mtime = os.stat(self._dir).st_mtime_ns
        except OSError:
            return
        if mtime != self._seen_mtime or (self._unsettled and now - self._last_scan >= _RESCAN_NS):
            self._rescan(mtime)

    def _rescan(self, mtime: int) -> None:
        self._seen_mtime = mtime
        self._unsettled = time.time_ns() - mtime < _SETTLE_NS
        self._last_scan = time.monotonic_ns()
        try:
            with os.scandir(self._dir) as entries:
                names = {e.name for e in entries if e.name.endswith(SUFFIX)}
        except OSError:
            return
        names.discard(self._name)
        for name in [n for n in self._peers if n not in names]:
            self._peers.pop(name).sock.close()
        for name in names.difference(self._peers):
            sock = self._connect(name)
            if sock is not None:
                self._peers[name] = _Peer(name, sock)
        self._peer_list = tuple(self._peers.values())

    def _connect(self, name: str) -> socket.socket | None:
        """A connection to member ``name``; None (and its file removed if stale) if it is gone."""
        sock = _seqpacket()
        try:
            sock.connect(os.path.join(self._dir, name))
            return sock
        except ConnectionRefusedError:  # a file left by a killed process
            sock.close()
            self._remove_stale(name)
        except BlockingIOError:  # its backlog is full (it has not accepted for long): later
            sock.close()
            self._unsettled = True
        except OSError as exc:  # vanished meanwhile, or not ours to use
            sock.close()
            if not isinstance(exc, FileNotFoundError):
                _LOG.debug("unixcan %s: skipping %s: %s", self.channel, name, exc)
        return None

    def _remove_stale(self, name: str) -> None:
        path = os.path.join(self._dir, name)
        try:
            if stat.S_ISSOCK(os.lstat(path).st_mode):
                os.unlink(path)
        except OSError:
            pass  # another member removed it first, or it is not ours to remove

    def _lose_peer(self, peer: _Peer) -> None:
        """The member closed our connection: forget it, and remove its file if nobody listens."""
        self._peers.pop(peer.name, None)
        self._peer_list = tuple(self._peers.values())
        peer.sock.close()
        probe = self._connect(peer.name)  # refused (stale file removed) unless it came back
        if probe is not None:
            self._peers[peer.name] = _Peer(peer.name, probe)
            self._peer_list = tuple(self._peers.values())

    # --- python-can verbs ------------------------------------------------------------------

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` to every other member (and to this one with ``receive_own_messages``).

        Never blocks on a member longer than ``timeout`` (``peer_wait`` when None); frames a
        member cannot take are counted in ``tx_dropped``, not raised.
        """
        if self._closed:
            raise can.CanOperationError(f"{self.channel_info}: bus is shut down")
        data = encode(msg, self._token)
        wait = self.peer_wait if timeout is None else max(0.0, float(timeout))
        with self._lock:
            self._refresh()
            for peer in self._peer_list:
                self._send_to(peer, data, wait)
            if self.receive_own_messages:
                try:
                    self._own.send(data, _SEND_FLAGS)
                except OSError:  # our own queue is full: nobody reads it now, do not wait
                    self.tx_dropped += 1

    def _send_to(self, peer: _Peer, data: bytes, wait: float) -> None:
        sock = peer.sock
        try:
            sock.send(data, _SEND_FLAGS)
            peer.congested = False
            return
        except BlockingIOError:
            pass
        except _GONE:
            self._lose_peer(peer)
            return
        except OSError as exc:
            _LOG.debug("unixcan %s: send to %s failed: %s", self.channel, peer.name, exc)
            self._count_drop(peer)
            return
        if not peer.congested and wait > 0:
            select.select([], [sock], [], wait)
            try:
                sock.send(data, _SEND_FLAGS)
                return
            except BlockingIOError:
                peer.congested = True
            except _GONE:
                self._lose_peer(peer)
                return
            except OSError:
                pass
        self._count_drop(peer)

    def _count_drop(self, peer: _Peer) -> None:
        peer.dropped += 1
        self.tx_dropped += 1
        if peer.dropped == 1:
            _LOG.warning("unixcan %s: member %s does not take frames; dropping them",
                         self.channel, peer.name)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        listen_fd = self._listener.fileno() if not self._closed else -1
        while True:
            if self._closed:
                raise can.CanOperationError(f"{self.channel_info}: bus is shut down")
            wait = -1.0 if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                if wait > 0.0 and self._ep_fds:
                    # epoll's timeout is in whole milliseconds, rounded up (a 0.1 ms wait
                    # sleeps 1.1 ms, which a live run's deadline loop cannot spin away);
                    # select's is in microseconds, and the epoll descriptor is readable
                    # exactly when a poll would return events
                    select.select(self._ep_fds, (), (), wait)
                    events = self._ep.poll(0)
                else:
                    events = self._ep.poll(wait)
            except (OSError, ValueError) as exc:  # closed by shutdown() in another thread
                raise can.CanOperationError(f"{self.channel_info}: {exc}") from exc
            ready = []
            for fd, _ in events:
                if fd == listen_fd:
                    self._accept()
                else:
                    ready.append(fd)
            if ready:
                data = self._take(ready)
                if data is not None:
                    return decode(data, self._token, self.channel), False
            elif not events and wait == 0.0:
                return None, False

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self._listener.accept()
            except (BlockingIOError, OSError):
                return
            conn.setblocking(False)
            self._conns[conn.fileno()] = conn
            self._ep.register(conn.fileno(), select.EPOLLIN)

    def _take(self, ready: list[int]) -> bytes | None:
        """Read the earliest-sent record waiting on the ready connections."""
        if len(ready) > 1:  # several senders wait: take them in the order they sent
            stamps = []
            for fd in ready:
                try:
                    head = self._conns[fd].recv(HEADER_SIZE, socket.MSG_PEEK)
                except OSError:
                    head = b""
                stamps.append((sent_at(head), fd))
            ready = [min(stamps)[1]]
        fd = ready[0]
        conn = self._conns[fd]
        try:
            data = conn.recv(MAX_RECORD)
        except BlockingIOError:
            return None
        except OSError:
            data = b""
        if not data:  # the sender left
            self._ep.unregister(fd)
            del self._conns[fd]
            conn.close()
            return None
        return data

    def fileno(self) -> int:
        """An epoll descriptor, readable when a frame (or a new member) waits."""
        return self._ep.fileno()

    def shutdown(self) -> None:
        """Leave the bus: remove this member's socket file and close its sockets."""
        if self._closed:
            return
        self._closed = True
        super().shutdown()
        try:
            os.unlink(self._path)
        except OSError:
            pass
        with self._lock:
            for peer in self._peer_list:
                peer.sock.close()
            self._peers.clear()
            self._peer_list = ()
        for conn in self._conns.values():
            conn.close()
        self._conns.clear()
        self._own.close()
        self._listener.close()
        self._ep.close()

    @staticmethod
    def _detect_available_configs() -> list[dict[str, Any]]:
        """The default channel and every directory under its parent that has a member."""
        base = _base_dir()
        found = {default_channel()}
        try:
            with os.scandir(base) as entries:
                for entry in entries:
                    if entry.is_dir() and any(n.endswith(SUFFIX) for n in os.listdir(entry.path)):
                        found.add(entry.path)
        except OSError:
            pass
        return [{"interface": "unixcan", "channel": c} for c in sorted(found)]

