"""The DBC codec: fast path agrees with cantools both ways; bad DBC files and frames."""

from __future__ import annotations

from pathlib import Path

import can
import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import bus as naive

from rtemu.bus import FrameCodec
from rtemu.bus.codec import load_dbc
from rtemu.errors import DbcError, InputError
from rtemu.resources import dbc_path

CODEC = FrameCodec()
SLOW = FrameCodec(fast=False)
DB = cantools.database.load_file(str(dbc_path()))


def _values(message):
    return st.fixed_dictionaries({
        s.name: st.floats(s.minimum, s.maximum, allow_nan=False)
        if s.scale != 1 else st.integers(int(s.minimum), int(s.maximum))
        for s in message.signals
    })


messages = st.sampled_from(DB.messages).flatmap(lambda m: st.tuples(st.just(m), _values(m)))


@settings(max_examples=400, deadline=None)
@given(messages)
def test_fast_encode_matches_cantools(case):
    message, values = case
    got = CODEC.encode(message.name, values)
    expected = message.encode(values, scaling=True, strict=True)
    assert bytes(got.data) == expected
    assert (got.arbitration_id, got.is_extended_id, got.dlc) == (message.frame_id, False,
                                                                 message.length)
    assert bytes(SLOW.encode(message.name, values).data) == expected


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(DB.messages), st.binary(min_size=16, max_size=16))  # ENC_FD: 16 bytes
def test_fast_decode_matches_cantools(message, payload):
    data = payload[: message.length]
    msg = can.Message(arbitration_id=message.frame_id, is_extended_id=False, data=data)
    name, got = CODEC.decode(msg)
    expected = message.decode(data, decode_choices=False, scaling=True)
    assert name == message.name
    assert got == expected
    assert SLOW.decode(msg) == (name, expected)


def test_round_trip_of_engine_messages():
    msg = CODEC.encode("ENC_A", {"enc_1": -123456, "enc_2": 0, "enc_3": 524287, "cycle": 15})
    assert CODEC.decode(msg) == ("ENC_A", {"enc_1": -123456, "enc_2": 0, "enc_3": 524287,
                                           "cycle": 15})
    name, values = CODEC.decode(CODEC.encode("SP_J2", {"q_ref": -1.25, "ff": 2.0, "cycle": 3}))
    assert name == "SP_J2" and values["q_ref"] == pytest.approx(-1.25, abs=1e-6)
    assert CODEC.message("VOLT_J1").senders == ["DSP1"]
    # choice names (VAL_) go through cantools
    assert bytes(CODEC.encode("HB_HOST", {"state": "operational"}).data) == b"\x05"
    assert "HB_DSP3" in CODEC.names


@pytest.mark.parametrize(
    ("name", "signals", "error", "match"),
    [
        ("NOPE", {}, DbcError, "no message 'NOPE'"),
        ("SYNC", {}, InputError, "needs signal 'cycle'"),
        ("SYNC", {"cycle": 256}, InputError, "SYNC.cycle must be in"),
        ("VOLT_J1", {"dac": -10.5, "cycle": 1}, InputError, "VOLT_J1.dac"),
    ],
)
def test_bad_encode(name, signals, error, match):
    with pytest.raises(error, match=match):
        CODEC.encode(name, signals)
    with pytest.raises(error):
        SLOW.encode(name, signals)


def test_unknown_identifier_in_decode():
    with pytest.raises(DbcError, match="0x7FF is not in the frame database"):
        CODEC.decode(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=[1]))


def test_dbc_missing_or_malformed(tmp_path):
    with pytest.raises(DbcError, match="does not exist"):
        load_dbc(tmp_path / "missing.dbc")
    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ 16 SYNC: 1 HOST\n SG_ cycle : 0|8@1+ (1,0) [0|255 \"\" X\n")
    with pytest.raises(DbcError, match="not a valid DBC"):
        FrameCodec(bad)


@settings(max_examples=400, deadline=None)
@given(messages)
def test_unrolled_encode_same_bytes_as_signal_table(case):
    message, values = case
    plan = CODEC._plan(message.name)
    got = plan.enc_fn(values)
    expected = FrameCodec._fast_encode(plan, values)
    assert got == expected


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(DB.messages), st.binary(min_size=16, max_size=16))  # ENC_FD: 16 bytes
def test_unrolled_decode_same_values_and_order_as_signal_table(message, payload):
    plan = CODEC._plan(message.name)
    got = plan.dec_fn(bytearray(payload))
    expected = naive.table_decode(plan, payload)
    assert list(got.items()) == list(expected.items())  # exact floats, same key order
    assert [type(v) for v in got.values()] == [type(v) for v in expected.values()]


@pytest.mark.parametrize("signals, match", [
    ({"dac": 1.0}, "needs signal 'cycle'"),
    ({"dac": 99.0, "cycle": 1}, "must be in"),
    ({"dac": float("nan"), "cycle": 1}, "must be in"),
])
def test_unrolled_encode_leaves_errors_to_the_table(signals, match):
    with pytest.raises(InputError, match=match):
        CODEC.encode("VOLT_J1", signals)


def test_fast_decoder_and_short_payload():
    fn = CODEC.fast_decoder("VOLT_J1")
    msg = CODEC.encode("VOLT_J1", {"dac": 1.5, "cycle": 7})
    assert fn(msg.data) == CODEC.decode(msg)[1]
    assert fn(msg.data[:1]) is None  # too short: decode() takes cantools' path and says why
    short = can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False,
                        data=msg.data[:1])
    with pytest.raises(DbcError):
        CODEC.decode(short)
    assert SLOW.fast_decoder("VOLT_J1") is None


def test_a_relative_dbc_path_in_another_directory_is_another_file(tmp_path, monkeypatch):
    # databases are parsed once per file version; two files of the same size and mtime that
    # one relative path names from two directories are two versions
    import os

    from rtemu.resources import dbc_path

    text = Path(dbc_path()).read_text()
    assert "BO_ 16 SYNC:" in text
    paths = []
    for d, name in (("a", "SYNC"), ("b", "SYNX")):
        (tmp_path / d).mkdir()
        paths.append(tmp_path / d / "frames.dbc")
        paths[-1].write_text(text.replace("BO_ 16 SYNC:", f"BO_ 16 {name}:"))
        os.utime(paths[-1], ns=(10**18, 10**18))
    got = []
    for p in paths:
        monkeypatch.chdir(p.parent)
        got.append(load_dbc("frames.dbc").get_message_by_frame_id(16).name)
    assert got == ["SYNC", "SYNX"]
