"""``--bus INTERFACE:CHANNEL`` (and python-can's own configuration without it), driven as a user
would: ``rtemu bus replay`` in a subprocess, and a scenario's mirror in the spec form."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from rtemu.bus.realbus import BusAddress, open_bus, parse_bus, resolve_bus
from rtemu.bus.unixcan import UnixCanBus
from rtemu.errors import BusError
from rtemu.scenario import load_scenario


@pytest.fixture
def chan() -> Iterator[str]:
    path = tempfile.mkdtemp(prefix="uc-")
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture
def log_file(tmp_path: Path) -> Path:
    path = tmp_path / "frames.log"
    with can.Logger(str(path)) as writer:
        for k in range(20):
            writer(can.Message(timestamp=1.0 + k * 1e-3, arbitration_id=0x30 + k % 3,
                               is_extended_id=False, data=[k, 0, k], channel="vcan0"))
    return path


def _rtemu(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rtemu", *args], capture_output=True,
                          text=True, timeout=300, env=env)


def _clean_env(tmp_path: Path, **extra: str) -> dict:
    """No python-can configuration at all: no CAN_* variables, a HOME without ~/.canrc."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAN_")}
    home = tmp_path / "home"
    home.mkdir(exist_ok=True)
    return {**env, "HOME": str(home), **extra}


def _received(bus: can.BusABC) -> list[can.Message]:
    got = []
    while (m := bus.recv(0.5)) is not None:
        got.append(m)
    return got


def test_spec_parsing() -> None:
    expected = BusAddress("socketcan", "vcan0", "--bus 'socketcan:vcan0'")
    assert parse_bus("socketcan:vcan0") == expected
    assert parse_bus("virtual:a:b").channel == "a:b"  # the channel is all after the first ':'
    assert parse_bus("unixcan:/tmp/x", what="mirror").source == "mirror 'unixcan:/tmp/x'"


@pytest.mark.parametrize("spec, message", [
    ("vcan0", r"--bus 'vcan0': expected INTERFACE:CHANNEL .*found no ':'"),
    ("socketcan:", "found no channel"),
    (":vcan0", "found no interface"),
    ("nope:x", r"unknown python-can interface 'nope' \(known: .*socketcan.*unixcan.*virtual"),
])
def test_bad_specs(spec: str, message: str) -> None:
    with pytest.raises(BusError, match=message):
        parse_bus(spec)


def test_both_forms_at_once_is_an_error() -> None:
    with pytest.raises(BusError, match="either --bus or --interface/--channel"):
        resolve_bus("virtual:x", interface="virtual")


def test_python_can_configuration_decides_without_a_spec(monkeypatch, chan: str) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "unixcan")
    monkeypatch.setenv("CAN_CHANNEL", chan)
    address = resolve_bus()
    assert (address.interface, address.channel) == ("unixcan", chan)
    assert address.source == f"python-can configuration (unixcan:{chan})"
    with open_bus(address) as bus:
        assert isinstance(bus, UnixCanBus)


def test_replay_onto_unixcan(log_file: Path, chan: str) -> None:
    with UnixCanBus(chan) as watcher:
        got = _rtemu("bus", "replay", str(log_file), "--bus", f"unixcan:{chan}")
        assert got.returncode == 0, got.stderr
        frames = _received(watcher)
    assert f"replayed 20 frames from {log_file} onto unixcan:{chan}" in got.stdout
    assert [(m.arbitration_id, bytes(m.data)) for m in frames] == [
        (0x30 + k % 3, bytes([k, 0, k])) for k in range(20)]


def test_replay_with_interface_and_channel_still_works(log_file: Path, chan: str) -> None:
    with UnixCanBus(chan) as watcher:
        got = _rtemu("bus", "replay", str(log_file), "--interface", "unixcan", "--channel", chan)
        assert got.returncode == 0, got.stderr
        assert len(_received(watcher)) == 20


def test_replay_onto_the_bus_python_can_is_configured_for(log_file: Path, chan: str,
                                                         tmp_path: Path) -> None:
    env = _clean_env(tmp_path, CAN_INTERFACE="unixcan", CAN_CHANNEL=chan)
    with UnixCanBus(chan) as watcher:
        got = _rtemu("bus", "replay", str(log_file), env=env)
        assert got.returncode == 0, got.stderr
        assert len(_received(watcher)) == 20
    assert "onto unixcan:" in got.stdout


def test_replay_reads_a_canrc(log_file: Path, chan: str, tmp_path: Path) -> None:
    env = _clean_env(tmp_path)
    Path(env["HOME"], ".canrc").write_text(f"[default]\ninterface = unixcan\nchannel = {chan}\n")
    with UnixCanBus(chan) as watcher:
        got = _rtemu("bus", "replay", str(log_file), env=env)
        assert got.returncode == 0, got.stderr
        assert len(_received(watcher)) == 20


@pytest.mark.parametrize("args, message", [
    (["--bus", "nope:x"], "--bus 'nope:x': cannot open: unknown python-can interface 'nope' "
                          "(known: "),
    (["--bus", "vcan0"], "--bus 'vcan0': expected INTERFACE:CHANNEL"),
    (["--bus", "socketcan:rtemu-no-such0"],
     "--bus 'socketcan:rtemu-no-such0': cannot open interface 'socketcan' channel "
     "'rtemu-no-such0': "),
    (["--bus", "unixcan:/" + "d" * 120], "the directory path is too long"),
    (["--bus", "virtual:x", "--channel", "y"], "give either --bus or --interface/--channel"),
    ([], "no bus given: pass --bus INTERFACE:CHANNEL"),
])
def test_replay_bad_bus_is_one_clear_line(log_file: Path, tmp_path: Path, args: list,
                                          message: str) -> None:
    got = _rtemu("bus", "replay", str(log_file), *args, env=_clean_env(tmp_path))
    assert got.returncode == 1  # a bus that cannot be used: bad input
    assert got.stderr.startswith("rtemu bus replay: error: ")
    assert message in got.stderr
    assert len(got.stderr.strip().splitlines()) == 1 and "Traceback" not in got.stderr


def test_replay_help_names_the_spec() -> None:
    got = _rtemu("bus", "replay", "--help")
    assert "--bus BUS" in got.stdout and "INTERFACE:CHANNEL" in got.stdout


def _variant(tmp_path: Path, mirror: str, duration: float = 0.01) -> Path:
    text = (load_scenario("paper-1ms").path.read_text()
            .replace("duration_s = 2.0", f"duration_s = {duration}")
            .replace('log = "frames.log"', f'log = "frames.log"\nmirror = {mirror}'))
    path = tmp_path / "mirrored.toml"
    path.write_text(text)
    return path


def test_scenario_mirror_in_the_spec_form(tmp_path: Path, chan: str) -> None:
    path = _variant(tmp_path, f'"unixcan:{chan}"')
    with UnixCanBus(chan) as watcher:
        got = _rtemu("run", str(path), "--out", str(tmp_path / "run"), "--quiet", "--json")
        assert got.returncode == 0, got.stderr
        frames = _received(watcher)
    logged = list(can.LogReader(tmp_path / "run" / "frames.log"))
    assert len(frames) == len(logged) > 0
    assert [m.arbitration_id for m in frames] == [m.arbitration_id for m in logged]


@pytest.mark.parametrize("mirror, message", [
    ('"vcan0"', "bus.mirror: expected INTERFACE:CHANNEL"),
    # checked before the run (the mirror is opened once up front), naming the file and key
    ('"nope:x"', "bus.mirror: expected a python-can bus that opens, found interface='nope'"),
])
def test_scenario_mirror_bad_spec(tmp_path: Path, mirror: str, message: str) -> None:
    got = _rtemu("run", str(_variant(tmp_path, mirror)), "--out", str(tmp_path / "run"),
                 "--quiet")
    assert got.returncode == 1
    assert message in got.stderr and "Traceback" not in got.stderr
