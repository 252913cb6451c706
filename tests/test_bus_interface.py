"""The python-can contract of the ``rtemu`` interface: send, recv, filters, shutdown."""

from __future__ import annotations

import threading
import time

import can
import pytest
from conftest import leaked_buses

from rtemu.bus import CanFdTiming, CanTiming, Medium, RtemuBus, get_medium
from rtemu.errors import BusError


@pytest.fixture
def medium():
    with Medium(CanTiming(1_000_000), channel="iface") as m:
        yield m


def _msg(ident: int, n: int = 1, ext: bool = False) -> can.Message:
    return can.Message(arbitration_id=ident, is_extended_id=ext, data=bytes(n))


def test_entry_point_attaches_to_named_medium(medium):
    with can.Bus(interface="rtemu", channel="iface") as a, \
            can.Bus(interface="rtemu", channel="iface", node_name="B") as b:
        assert isinstance(a, RtemuBus) and a.medium is medium
        assert "B" in medium.nodes
        a.send(_msg(0x10))
        medium.advance(1_000_000)
        got = b.recv(timeout=0)
        assert got.arbitration_id == 0x10 and got.is_rx and got.channel == "iface"
        assert got.timestamp == pytest.approx(65e-6)
        assert a.protocol == can.CanProtocol.CAN_20


def test_detect_available_configs_lists_open_media(medium):
    assert {"interface": "rtemu", "channel": "iface"} in can.detect_available_configs(["rtemu"])


def test_unknown_channel_is_a_clear_error_for_a_lookup():
    # can.Bus(interface="rtemu") creates a medium on first use (tests/test_bus_interface_auto.py);
    # looking one up by name still fails clearly
    with pytest.raises(BusError, match="no rtemu medium named 'nowhere'"):
        get_medium("nowhere")


def test_fd_medium_reports_fd_protocol():
    with Medium(CanFdTiming(1e6, 2e6), channel="fd") as m:
        assert m.bus("a").protocol == can.CanProtocol.CAN_FD


def test_recv_timeout_zero_and_positive_return_none_when_empty(medium):
    a = medium.bus("a")
    assert a.recv(timeout=0) is None
    t0 = time.perf_counter()
    assert a.recv(timeout=0.05) is None
    assert time.perf_counter() - t0 >= 0.04


@pytest.mark.parametrize("timeout", [5.0, None])
def test_recv_waits_for_another_thread_to_advance(medium, timeout):
    a, b = medium.bus("a"), medium.bus("b")
    a.send(_msg(0x42))

    def driver() -> None:
        time.sleep(0.05)
        medium.advance(1_000_000)

    thread = threading.Thread(target=driver)
    thread.start()
    got = b.recv(timeout=timeout)
    thread.join()
    assert got is not None and got.arbitration_id == 0x42


def test_iteration_and_notifier_work(medium):
    a, b = medium.bus("a"), medium.bus("b")
    reader = can.BufferedReader()
    notifier = can.Notifier(b, [reader], timeout=0.01)
    try:
        for ident in (3, 1, 2):
            a.send(_msg(ident))
        medium.advance(1_000_000)
        got = [reader.get_message(1.0) for _ in range(3)]
    finally:
        notifier.stop()
    assert [m.arbitration_id for m in got] == [1, 2, 3]


# (filters, (id, extended) sent, ids expected to pass)
FILTERS = [
    (None, [(0x10, False), (0x20, False)], [0x10, 0x20]),
    ([], [(0x10, False)], [0x10]),
    ([{"can_id": 0x10, "can_mask": 0x7FF}], [(0x10, False), (0x11, False)], [0x10]),
    ([{"can_id": 0x10, "can_mask": 0x7F0}], [(0x10, False), (0x1F, False), (0x20, False)],
     [0x10, 0x1F]),
    ([{"can_id": 0x10, "can_mask": 0x7FF, "extended": True}], [(0x10, False), (0x10, True)],
     [0x10]),
    ([{"can_id": 0x10, "can_mask": 0x7FF}, {"can_id": 0x20, "can_mask": 0x7FF}],
     [(0x10, False), (0x20, False), (0x30, False)], [0x10, 0x20]),
]


@pytest.mark.parametrize(("filters", "sent", "passed"), FILTERS)
def test_filters(medium, filters, sent, passed):
    tx = medium.bus("tx")
    rx = medium.bus("rx", can_filters=filters)
    for ident, ext in sent:
        tx.send(_msg(ident, ext=ext))
    medium.advance(10_000_000)
    got = []
    while (m := rx.recv(timeout=0)) is not None:
        got.append(m)
    assert [m.arbitration_id for m in got] == passed
    if filters and "extended" in filters[0]:
        assert all(m.is_extended_id for m in got)


def test_set_filters_later(medium):
    tx, rx = medium.bus("tx"), medium.bus("rx")
    rx.set_filters([{"can_id": 0x20, "can_mask": 0x7FF}])
    tx.send(_msg(0x10))
    tx.send(_msg(0x20))
    medium.advance(1_000_000)
    assert rx.recv(0).arbitration_id == 0x20 and rx.recv(0) is None


def test_receive_own_messages(medium):
    own = medium.bus("own", receive_own_messages=True)
    plain = medium.bus("plain")
    own.send(_msg(0x10))
    plain.send(_msg(0x20))
    medium.advance(1_000_000)
    got = [own.recv(0), own.recv(0), own.recv(0)]
    assert [(m.arbitration_id, m.is_rx) for m in got[:2]] == [(0x10, False), (0x20, True)]
    assert got[2] is None
    assert plain.recv(0).arbitration_id == 0x10 and plain.recv(0) is None


def test_shutdown(medium):
    a, b = medium.bus("a"), medium.bus("b")
    b.shutdown()
    b.shutdown()  # twice is fine
    assert "b" not in medium.nodes
    with pytest.raises(can.CanOperationError, match="shut down"):
        b.send(_msg(1))
    with pytest.raises(can.CanOperationError, match="shut down"):
        b.recv(timeout=0)
    a.send(_msg(1))
    medium.advance(1_000_000)  # nobody else attached: delivered to no one, no error
    medium.bus("b")  # the name is free again


def test_shutdown_wakes_a_blocked_reader(medium):
    a = medium.bus("a")
    errors = []

    def reader() -> None:
        try:
            a.recv(timeout=None)
        except can.CanOperationError as exc:
            errors.append(exc)

    thread = threading.Thread(target=reader)
    thread.start()
    time.sleep(0.05)
    a.shutdown()
    thread.join(2.0)
    assert not thread.is_alive() and errors


def test_flush_tx_buffer_drops_only_unstarted_frames(medium):
    a, rx = medium.bus("a"), medium.bus("rx")
    a.send(_msg(0x10))
    medium.advance(1)  # 0x10 is now in flight
    a.send(_msg(0x20))
    a.flush_tx_buffer()
    medium.advance(1_000_000)
    assert rx.recv(0).arbitration_id == 0x10 and rx.recv(0) is None


def test_medium_close_shuts_down_its_buses():
    m = Medium(CanTiming(), channel="closing")
    a = m.bus("a")
    m.close()
    assert a._is_shutdown and m.closed
    with pytest.raises(BusError, match="closed"):
        m.advance(1)
    with pytest.raises(BusError, match="no rtemu medium"):
        get_medium("closing")  # the name is free again


def test_leak_check_reports_and_closes_open_media():
    leaked = Medium(CanTiming(), channel="leaky")
    leaked.bus("n1")
    virtual = can.Bus(interface="virtual", channel="leaky-virtual")
    try:
        report = leaked_buses(frozenset())
    finally:
        virtual.shutdown()
    assert any("'leaky'" in r and "n1" in r for r in report)
    assert any("leaky-virtual" in r for r in report)
    assert leaked.closed


def test_leak_fixture_fails_a_leaking_test(tmp_path):
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    shutil.copy(Path(__file__).with_name("conftest.py"), tmp_path / "conftest.py")
    (tmp_path / "test_leaky.py").write_text(
        "from rtemu.bus import CanTiming, Medium\n\n"
        "def test_leaks():\n"
        "    Medium(CanTiming(), channel='left-open').bus('n1')\n\n"
        "def test_clean():\n"
        "    with Medium(CanTiming(), channel='closed') as m:\n"
        "        m.bus('n1')\n"
    )
    got = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tmp_path)],
        capture_output=True, text=True, cwd=tmp_path,
    )
    assert got.returncode == 1, got.stdout
    assert "test leaked buses: rtemu medium 'left-open'" in got.stdout
    # the leaking test errors at teardown; the clean one passes
    assert "ERROR test_leaky.py::test_leaks" in got.stdout
    assert "2 passed, 1 error" in got.stdout


def test_receivers_follow_filter_attach_and_own_changes_after_traffic(medium):
    # the medium remembers who receives each identifier: every change must be seen at once
    tx, rx = medium.bus("tx"), medium.bus("rx")
    t = 0

    def deliver(ident):
        nonlocal t
        tx.send(_msg(ident))
        t += 1_000_000
        medium.advance(t)

    deliver(0x10)
    assert rx.recv(0).arbitration_id == 0x10
    rx.set_filters([{"can_id": 0x20, "can_mask": 0x7FF}])
    deliver(0x10)
    assert rx.recv(0) is None
    late = medium.bus("late")
    deliver(0x10)
    assert late.recv(0).arbitration_id == 0x10 and rx.recv(0) is None
    tx.receive_own_messages = True
    deliver(0x10)
    own = tx.recv(0)
    assert own.arbitration_id == 0x10 and own.is_rx is False
    late.shutdown()
    rx.set_filters(None)
    deliver(0x10)
    assert rx.recv(0).arbitration_id == 0x10 and tx.recv(0) is not None


def test_every_receiver_gets_its_own_message(medium):
    tx = medium.bus("tx", receive_own_messages=True)
    rxs = [medium.bus(f"rx{i}") for i in range(3)]
    seen = []
    medium.add_listener(seen.append)
    tx.send(can.Message(arbitration_id=0x10, is_extended_id=False, data=b"\x01\x02"))
    medium.advance(1_000_000)
    got = [b.recv(0) for b in (tx, *rxs)]
    assert len({id(m) for m in got}) == 4 and len({id(m.data) for m in got}) == 4
    assert [m.is_rx for m in got] == [False, True, True, True]
    assert all(m.equals(seen[0].msg, timestamp_delta=0) for m in got[1:])
    got[1].data[0] = 0xFF  # one receiver's change reaches no other receiver
    assert [bytes(m.data) for m in got[2:]] == [b"\x01\x02", b"\x01\x02"]
