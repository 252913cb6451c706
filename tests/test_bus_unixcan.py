"""The ``unixcan`` interface: one contract suite run on it and on python-can's ``virtual``, then
what only a cross-process bus has (subprocess members, stale files, congestion, long paths)."""

from __future__ import annotations

import asyncio
import os
import select
import shutil
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Iterator

import can
import pytest

from rtemu.bus.unixcan import SUFFIX, UnixCanBus
from rtemu.errors import BusError

RECV = 2.0  # generous receive timeout: a frame normally arrives in microseconds


@pytest.fixture
def chan() -> Iterator[str]:
    """A short channel directory (socket paths are limited to 107 bytes); it must be empty of
    member files after the test, or a bus leaked."""
    path = tempfile.mkdtemp(prefix="uc-")
    yield path
    left = [n for n in os.listdir(path) if n.endswith(SUFFIX)]
    shutil.rmtree(path, ignore_errors=True)
    assert not left, f"member socket files left behind: {left}"


class BusContract:
    """What every bus backend promises (in the manner of python-can's back2back tests)."""

    interface: str

    @pytest.fixture
    def make(self, chan: str) -> Iterator:
        opened: list[can.BusABC] = []

        def make(**kwargs: object) -> can.BusABC:
            bus = can.Bus(interface=self.interface, channel=self.channel(chan), **kwargs)
            opened.append(bus)
            return bus

        yield make
        for bus in opened:
            bus.shutdown()

    def channel(self, chan: str) -> str:
        return chan

    def check_same(self, got: can.Message, sent: can.Message) -> None:
        assert got is not None, "no frame received"
        assert got.arbitration_id == sent.arbitration_id
        assert got.is_extended_id == sent.is_extended_id
        assert got.is_remote_frame == sent.is_remote_frame
        assert got.is_error_frame == sent.is_error_frame
        assert got.is_fd == sent.is_fd
        assert got.bitrate_switch == sent.bitrate_switch
        assert got.error_state_indicator == sent.error_state_indicator
        assert got.dlc == sent.dlc
        assert bytes(got.data) == bytes(sent.data)

    def test_nothing_to_receive(self, make) -> None:
        _a, b = make(), make()
        assert b.recv(0) is None
        assert b.recv(0.02) is None

    @pytest.mark.parametrize("msg", [
        can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\x01\x02\x03"),
        can.Message(arbitration_id=0x1ABCDEF0, is_extended_id=True, data=bytes(8)),
        can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b""),
        can.Message(arbitration_id=0x10, is_extended_id=False, is_remote_frame=True, dlc=6),
        can.Message(arbitration_id=0x20000000, is_extended_id=True, is_error_frame=True,
                    data=bytes(8)),
        can.Message(arbitration_id=0x30, is_extended_id=False, is_fd=True,
                    bitrate_switch=True, error_state_indicator=True, data=bytes(range(64))),
        can.Message(arbitration_id=0x1FFFFFFF, is_extended_id=True, is_fd=True,
                    data=bytes(range(12)), dlc=12),
    ], ids=["std", "ext", "empty", "remote", "error", "fd64-brs-esi", "fd-ext-12"])
    def test_frame_arrives_unchanged(self, make, msg: can.Message) -> None:
        a, b = make(), make()
        before = time.time()
        a.send(msg)
        got = b.recv(RECV)
        after = time.time()
        self.check_same(got, msg)
        assert got.is_rx
        assert got.channel == self.channel_of(a)
        assert before <= got.timestamp <= after  # when it came, as socketcan stamps it

    def channel_of(self, bus: can.BusABC) -> object:
        """The channel a received frame must name."""
        raise NotImplementedError

    def test_both_directions_and_every_member(self, make) -> None:
        a, b, c = make(), make(), make()
        a.send(can.Message(arbitration_id=1, is_extended_id=False))
        assert b.recv(RECV).arbitration_id == 1
        assert c.recv(RECV).arbitration_id == 1
        c.send(can.Message(arbitration_id=3, is_extended_id=False))
        assert a.recv(RECV).arbitration_id == 3
        assert b.recv(RECV).arbitration_id == 3
        assert a.recv(0) is None and c.recv(0) is None  # nobody hears itself by default

    def test_receive_own_messages(self, make) -> None:
        a, b = make(receive_own_messages=True), make()
        msg = can.Message(arbitration_id=0x42, is_extended_id=False, data=b"own")
        a.send(msg)
        own = a.recv(RECV)
        self.check_same(own, msg)
        assert not own.is_rx
        self.check_same(b.recv(RECV), msg)
        assert a.recv(0) is None

    def test_order_of_a_burst(self, make) -> None:
        a, b = make(), make()
        for i in range(8):
            a.send(can.Message(arbitration_id=0x100 + i, is_extended_id=False, data=[i]))
        got = [b.recv(RECV).arbitration_id for _ in range(8)]
        assert got == [0x100 + i for i in range(8)]

    def test_filters(self, make) -> None:
        a = make()
        b = make(can_filters=[{"can_id": 0x20, "can_mask": 0x7F0, "extended": False}])
        for ident, ext in [(0x21, False), (0x31, False), (0x2F, False), (0x21, True)]:
            a.send(can.Message(arbitration_id=ident, is_extended_id=ext))
        got = []
        while (m := b.recv(0.2)) is not None:
            got.append((m.arbitration_id, m.is_extended_id))
        assert got == [(0x21, False), (0x2F, False)]
        b.set_filters(None)
        a.send(can.Message(arbitration_id=0x31, is_extended_id=False))
        assert b.recv(RECV).arbitration_id == 0x31

    def test_threaded_notifier(self, make) -> None:
        a, b = make(), make()
        reader = can.BufferedReader()
        notifier = can.Notifier(b, [reader], timeout=0.05)
        try:
            for i in range(5):
                a.send(can.Message(arbitration_id=i, is_extended_id=False))
            got = [reader.get_message(RECV) for _ in range(5)]
        finally:
            notifier.stop()
        assert [m.arbitration_id for m in got] == list(range(5))

    def test_send_periodic(self, make) -> None:
        a, b = make(), make()
        task = a.send_periodic(can.Message(arbitration_id=0x77, is_extended_id=False), 0.01)
        try:
            got = [b.recv(RECV) for _ in range(3)]
        finally:
            task.stop()
        assert [m.arbitration_id for m in got] == [0x77] * 3

    def test_send_after_shutdown_raises(self, make) -> None:
        a = make()
        a.shutdown()
        with pytest.raises(can.CanOperationError):
            a.send(can.Message(arbitration_id=1))


class TestVirtualContract(BusContract):
    """The contract on python-can's own ``virtual``: proves the suite itself is right."""

    interface = "virtual"

    def channel_of(self, bus: can.BusABC) -> object:
        return bus.channel_id


class TestUnixCanContract(BusContract):
    interface = "unixcan"

    def channel_of(self, bus: can.BusABC) -> object:
        return bus.channel

    def test_asyncio_notifier_selects_on_fileno(self, make) -> None:
        a, b = make(), make()
        assert b.fileno() >= 0

        async def main() -> list[int]:
            reader = can.AsyncBufferedReader()
            notifier = can.Notifier(b, [reader], loop=asyncio.get_running_loop())
            try:
                for i in range(3):
                    a.send(can.Message(arbitration_id=i, is_extended_id=False))
                return [(await asyncio.wait_for(reader.get_message(), RECV)).arbitration_id
                        for _ in range(3)]
            finally:
                notifier.stop()

        assert asyncio.run(main()) == [0, 1, 2]

    def test_a_frame_read_late_keeps_the_instant_it_came(self, make) -> None:
        a, b = make(), make()
        assert a.peers
        sent = time.time()
        a.send(can.Message(arbitration_id=7))
        time.sleep(0.05)  # the reader is busy; on vcan the kernel stamps the frame meanwhile
        read = time.time()
        got = b.recv(RECV)
        assert sent <= got.timestamp < read - 0.04

    def test_waits_shorter_than_a_millisecond(self, make) -> None:
        # epoll's own timeout is in whole milliseconds, rounded up: every 0.1 ms wait would
        # take at least 1 ms, which a live run's deadline loop cannot spin away
        b = make()
        took = []
        for _ in range(21):
            t0 = time.monotonic()
            assert b.recv(0.0001) is None
            took.append(time.monotonic() - t0)
        assert sorted(took)[10] < 0.0008

    def test_fileno_readable_when_a_frame_waits(self, make) -> None:
        a, b = make(), make()
        assert a.peers  # a connects to b
        assert b.recv(0) is None  # b accepts the connections: readable for those, no frame
        assert select.select([b], [], [], 0)[0] == []
        a.send(can.Message(arbitration_id=5))
        assert select.select([b], [], [], RECV)[0] == [b]


# --- what only a cross-process bus has ------------------------------------------------------

def _python(code: str, *args: str, **kwargs: object) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def _wait_members(bus: UnixCanBus, n: int, limit: float = 30.0) -> None:
    end = time.monotonic() + limit
    while len(bus.peers) < n:
        assert time.monotonic() < end, f"expected {n} other members, found {bus.peers}"
        time.sleep(0.01)


def test_frames_from_another_process(chan: str) -> None:
    sender = _python("""
        import sys, can
        bus = can.Bus(interface="unixcan", channel=sys.argv[1])
        while not bus.peers:   # wait for the test's member
            pass
        for i in range(200):
            bus.send(can.Message(arbitration_id=i, is_extended_id=False, is_fd=True,
                                 data=i.to_bytes(2, "little") * 16))
        bus.shutdown()
    """, chan)
    with UnixCanBus(chan) as bus:
        got = []
        while len(got) < 200 and (m := bus.recv(30)) is not None:
            got.append(m)
        assert sender.wait(60) == 0, sender.stderr.read()
    assert [m.arbitration_id for m in got] == list(range(200))
    assert all(m.is_fd and m.is_rx and len(m.data) == 32 for m in got)
    assert bytes(got[7].data) == (7).to_bytes(2, "little") * 16


def test_members_joining_and_leaving_are_seen(chan: str) -> None:
    with UnixCanBus(chan) as a:
        assert a.peers == []
        b = UnixCanBus(chan)
        assert len(a.peers) == 1  # seen by the next send or peers lookup
        a.send(can.Message(arbitration_id=1))
        assert b.recv(RECV).arbitration_id == 1
        c = UnixCanBus(chan)  # joins right after: same mtime tick is possible
        a.send(can.Message(arbitration_id=2))
        _wait_members(a, 2)
        b.shutdown()
        c.shutdown()
        a.send(can.Message(arbitration_id=3))
        assert a.peers == []
        assert a.tx_dropped == 0


def _member(chan: str):
    """Another process that joins ``chan`` and stays (until killed); returned once it is in."""
    proc = _python("""
        import sys, time, can
        bus = can.Bus(interface="unixcan", channel=sys.argv[1])
        print("up", flush=True)
        time.sleep(60)
    """, chan)
    assert proc.stdout.readline().strip() == "up"
    return proc


def test_stale_socket_file_of_a_killed_process(chan: str) -> None:
    victim = _member(chan)
    victim.kill()
    victim.wait(30)
    stale = [n for n in os.listdir(chan) if n.endswith(SUFFIX)]
    assert len(stale) == 1  # SIGKILL left its file behind
    # and a file bound by nobody at all
    orphan = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    orphan.bind(os.path.join(chan, "1-dead" + SUFFIX))
    orphan.close()
    with UnixCanBus(chan) as a, UnixCanBus(chan) as b:
        a.send(can.Message(arbitration_id=9))
        assert b.recv(RECV).arbitration_id == 9
        assert a.tx_dropped == 0
        left = sorted(n for n in os.listdir(chan) if n.endswith(SUFFIX))
        assert left == sorted([a._name, b._name])  # stale files were removed


def test_member_that_dies_after_joining(chan: str) -> None:
    member = _member(chan)
    with UnixCanBus(chan) as a:
        assert len(a.peers) == 1
        member.kill()
        member.wait(30)
        for i in range(3):
            a.send(can.Message(arbitration_id=i))
        assert a.peers == []
        assert os.listdir(chan) == [a._name]


def test_full_receiver_drops_and_never_blocks_the_sender(chan: str) -> None:
    with UnixCanBus(chan, peer_wait=0.01) as a, UnixCanBus(chan) as deaf:
        n = 3000  # more than a connection holds (about 270 frames)
        for i in range(n):
            a.send(can.Message(arbitration_id=i))
        got = []
        while (m := deaf.recv(0.1)) is not None:
            got.append(m.arbitration_id)
        assert 100 < len(got) < n  # a connection holds a vcan socket's worth of frames
        assert a.tx_dropped == n - len(got)  # every lost frame is counted
        assert a.unread() == 0  # the deaf member took what it holds
        assert got == list(range(len(got)))  # the first ones, in order
        a.send(can.Message(arbitration_id=500))  # a reader that drained is served again
        assert deaf.recv(RECV).arbitration_id == 500


def test_path_too_long_names_the_channel() -> None:
    long = os.path.join(tempfile.gettempdir(), "x" * 120)
    with pytest.raises(BusError, match=r"unixcan channel '.*x{120}'.*too long"):
        can.Bus(interface="unixcan", channel=long)
    assert not os.path.exists(long)


def test_channel_that_is_a_file(chan: str) -> None:
    path = os.path.join(chan, "plain")
    open(path, "w").close()
    with pytest.raises(BusError, match="unixcan channel .*plain"):
        UnixCanBus(path)


def test_channel_directory_created(chan: str) -> None:
    sub = os.path.join(chan, "new", "bus")
    with UnixCanBus(sub):
        assert os.path.isdir(sub)
    assert os.listdir(sub) == []


def test_detect_available_configs_lists_used_channels(monkeypatch, chan: str) -> None:
    monkeypatch.setattr(tempfile, "tempdir", chan)
    sub = os.path.join(chan, f"unixcan-{os.getuid()}", "vbus")
    with UnixCanBus(sub):
        configs = can.detect_available_configs(interfaces=["unixcan"])
    assert {"interface": "unixcan", "channel": sub} in configs
    assert {"interface": "unixcan",
            "channel": os.path.join(chan, f"unixcan-{os.getuid()}", "can0")} in configs


def test_unread_counts_what_members_have_not_taken(chan: str) -> None:
    with UnixCanBus(chan) as a, UnixCanBus(chan) as b:
        assert a.unread() == 0
        a.send(can.Message(arbitration_id=1))
        a.send(can.Message(arbitration_id=2))
        pending = a.unread()
        assert pending > 0
        b.recv(RECV)
        assert 0 < a.unread() < pending
        b.recv(RECV)
        assert a.unread() == 0


def test_frames_of_several_senders_are_taken_in_send_order(chan: str) -> None:
    with UnixCanBus(chan) as a, UnixCanBus(chan) as b, UnixCanBus(chan) as c:
        for i in range(12):
            (a if i % 2 == 0 else c).send(can.Message(arbitration_id=i))
        got = [b.recv(RECV).arbitration_id for _ in range(12)]
        assert got == list(range(12))


def test_a_burst_waits_in_the_receiver_like_on_vcan(chan: str) -> None:
    # a vcan socket's receive buffer holds a few hundred frames; so does a unixcan member
    with UnixCanBus(chan, receive_own_messages=True) as a, UnixCanBus(chan) as b:
        for i in range(200):
            a.send(can.Message(arbitration_id=i, is_fd=True, data=bytes(64)))
        assert a.tx_dropped == 0
        assert [b.recv(RECV).arbitration_id for _ in range(200)] == list(range(200))
        assert [a.recv(RECV).arbitration_id for _ in range(200)] == list(range(200))


def test_members_joining_while_others_send_and_leave_never_fail(chan: str) -> None:
    # A member that had bound its file but not yet listened looked stale to a sender (refused),
    # which removed the file, and the joining member then failed with ENOENT. Members now bind
    # under an ignored name, listen, then rename into place.
    import threading

    errors: list[BaseException] = []
    stop = threading.Event()

    def sender() -> None:
        with UnixCanBus(chan) as bus:
            while not stop.is_set():
                bus.send(can.Message(arbitration_id=0x123, data=b"\x01"), timeout=0)
                time.sleep(0.0002)

    def churn() -> None:
        try:
            for _ in range(40):
                UnixCanBus(chan).shutdown()
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=sender)] + [threading.Thread(target=churn)
                                                   for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads[1:]:
        t.join(timeout=60)
    stop.set()
    threads[0].join(timeout=10)
    assert errors == []
    assert not [n for n in os.listdir(chan) if not n.endswith(SUFFIX)]  # no pending names left
