"""FrameCodec.encoder and .tuple_decoder against encode() and decode(): same messages, values,
types, bits and errors, over the shipped DBC and a hand-made one (scales, offsets, floats,
extended and FD frames, big-endian, choices, multiplexing, an empty message)."""

from __future__ import annotations

import math
import struct

import can
import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtemu.bus import FrameCodec
from rtemu.errors import DbcError, InputError
from rtemu.resources import dbc_path

TEST_DBC = """VERSION ""

NS_ :
\tBA_DEF_
\tBA_
\tBA_DEF_DEF_
\tVAL_
\tSIG_VALTYPE_

BS_:

BU_: A B

BO_ 256 SCALED: 8 A
 SG_ u_off : 0|12@1+ (0.5,-20) [-20|2027.5] "" B
 SG_ s_off : 12|10@1- (0.1,3.7) [-47.5|54.8] "" B
 SG_ neg : 22|8@1- (-0.25,0) [-31.75|32] "" B
 SG_ intlin : 30|6@1+ (2,3) [3|129] "" B
 SG_ int4 : 36|8@1+ (4,0) [0|1020] "" B
 SG_ free : 44|20@1- (1,0) [0|0] "" B

BO_ 257 FLOATS: 8 A
 SG_ f32 : 0|32@1- (1,0) [-1e+30|1e+30] "" B
 SG_ f32s : 32|32@1- (0.5,1) [-1e+30|1e+30] "" B

BO_ 258 DOUBLE: 8 A
 SG_ f64 : 0|64@1- (1,0) [0|0] "" B

BO_ 2147484672 EXT_MSG: 4 A
 SG_ a : 0|16@1+ (1,0) [0|65535] "" B
 SG_ b : 16|16@1- (0.01,0) [-327.68|327.67] "" B

BO_ 512 FD_MSG: 64 A
 SG_ first : 0|8@1+ (1,0) [0|255] "" B
 SG_ mid : 100|32@1- (0.001,-5) [-2147488.648|2147478.647] "" B
 SG_ last : 504|8@1+ (1,0) [0|255] "" B

BO_ 513 BIG: 4 A
 SG_ be : 7|16@0- (0.1,0) [-3276.8|3276.7] "" B
 SG_ le : 16|8@1+ (1,0) [0|255] "" B

BO_ 514 SHORT_FIELDS: 8 A
 SG_ lo : 0|4@1+ (1,0) [0|15] "" B
 SG_ mode : 8|8@1+ (1,0) [0|255] "" B

BO_ 515 EMPTY: 2 A

BO_ 516 MUXED: 4 A
 SG_ sel M : 0|8@1+ (1,0) [0|1] "" B
 SG_ x m0 : 8|16@1+ (1,0) [0|65535] "" B
 SG_ y m1 : 8|16@1- (1,0) [-32768|32767] "" B

BA_DEF_ BO_  "VFrameFormat" ENUM  "StandardCAN","ExtendedCAN","reserved","reserved","reserved",\
"reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved",\
"reserved","StandardCAN_FD","ExtendedCAN_FD";
BA_DEF_DEF_  "VFrameFormat" "StandardCAN";
BA_ "VFrameFormat" BO_ 512 14;
VAL_ 514 mode 0 "off" 1 "on" 7 "fault" ;
SIG_VALTYPE_ 257 f32 : 1;
SIG_VALTYPE_ 257 f32s : 1;
SIG_VALTYPE_ 258 f64 : 2;
"""

SLOTS = [s for s in can.Message.__slots__ if s != "__weakref__"]
SHIPPED = cantools.database.load_file(str(dbc_path()))
HANDMADE = cantools.database.load_string(TEST_DBC, database_format="dbc", strict=True)
CASES = [("shipped", m) for m in SHIPPED.messages] + [("handmade", m) for m in HANDMADE.messages]


@pytest.fixture(scope="module")
def codecs(tmp_path_factory):
    path = tmp_path_factory.mktemp("dbc") / "handmade.dbc"
    path.write_text(TEST_DBC)
    return {("shipped", True): FrameCodec(), ("shipped", False): FrameCodec(fast=False),
            ("handmade", True): FrameCodec(path), ("handmade", False): FrameCodec(path,
                                                                                 fast=False)}


def _muxed(message):
    return any(s.is_multiplexer or s.multiplexer_ids for s in message.signals)


def _in_range(s):
    if s.is_float:
        lo, hi = (-1e30, 1e30) if s.minimum is None else (s.minimum, s.maximum)
        return st.floats(lo, hi, allow_nan=False)
    if s.minimum is None:  # no range in the file: any raw value
        half = 1 << (s.length - 1)
        return st.integers(-half, half - 1) if s.is_signed else st.integers(0, 2 * half - 1)
    if s.scale == 1 and s.offset == 0:
        ints = st.integers(int(s.minimum), int(s.maximum))
        return st.one_of(ints, ints.map(float))  # a float goes through encode()'s own path
    return st.floats(s.minimum, s.maximum, allow_nan=False)


WILD = st.one_of(st.floats(), st.integers(-(2**70), 2**70), st.none(), st.booleans(),
                 st.sampled_from(["off", "fault", "operational", ""]))


def _signals_for(message, draw):
    """Signal names in a drawn order: all of them, or for a multiplexed message one branch."""
    names = [s.name for s in message.signals]
    if _muxed(message):
        sel = draw(st.integers(0, 1))
        names = ["sel", "x" if sel == 0 else "y"]
    return draw(st.permutations(names))


def _outcome(call):
    try:
        return "ok", call()
    except Exception as exc:  # compared as type, message and chain
        return "error", _chain(exc)


def _chain(exc, depth=6):
    """The exception and those it was raised from or during, as (type, message) pairs."""
    if exc is None or depth == 0:
        return None
    return (type(exc), str(exc), _chain(exc.__cause__, depth - 1),
            _chain(exc.__context__, depth - 1))


def _same_message(got, expected):
    assert type(got) is can.Message
    for slot in SLOTS:
        g, e = getattr(got, slot), getattr(expected, slot)
        assert type(g) is type(e), slot
        assert g == e, slot


def _key(v):
    # value, type and bits (-0.0 vs 0.0, NaN payloads)
    return type(v), struct.pack("<d", v) if isinstance(v, float) else v


def _encode_both_ways(codec, message, draw, values_of, *, valid_mux=False):
    # (encoder's outcome, encode's outcome) for signals and values drawn for message;
    # valid_mux sets a multiplexed message's selector to match the signals drawn
    names = _signals_for(message, draw)
    by_name = {s.name: s for s in message.signals}
    values = [draw(values_of(by_name[n]), label=n) for n in names]
    if valid_mux and _muxed(message):
        values[names.index("sel")] = 0 if "x" in names else 1
    got = _outcome(lambda: codec.encoder(message.name, names)(*values))
    expected = _outcome(lambda: codec.encode(message.name, dict(zip(names, values, strict=True))))
    return got, expected


@settings(max_examples=500, deadline=None)
@given(st.sampled_from(CASES), st.booleans(), st.data())
def test_encoder_gives_encode_message_attribute_by_attribute(codecs, case, fast, data):
    db, message = case
    got, expected = _encode_both_ways(codecs[(db, fast)], message, data.draw, _in_range,
                                      valid_mux=True)
    assert got[0] == expected[0] == "ok", (got, expected)
    _same_message(got[1], expected[1])


@settings(max_examples=500, deadline=None)
@given(st.sampled_from(CASES), st.booleans(), st.data())
def test_encoder_raises_what_encode_raises(codecs, case, fast, data):
    db, message = case
    got, expected = _encode_both_ways(codecs[(db, fast)], message, data.draw,
                                      lambda sig: st.one_of(_in_range(sig), WILD))
    if expected[0] == "ok":
        assert got[0] == "ok", got
        _same_message(got[1], expected[1])
    else:
        assert got == expected


@pytest.mark.parametrize(("name", "values", "error"), [
    ("SYNC", {"cycle": 256}, InputError),
    ("SYNC", {"cycle": -1}, InputError),
    ("SYNC", {"cycle": float("nan")}, InputError),
    ("SYNC", {"cycle": "one"}, InputError),
    ("SYNC", {"cycle": None}, InputError),
    ("ENC_A", {"enc_1": 1 << 19, "enc_2": 0, "enc_3": 0, "cycle": 0}, InputError),
    ("VOLT_J1", {"dac": 10.5, "cycle": 1}, InputError),
    ("SP_J1", {"cycle": 1, "q_ref": 0.0, "ff": float("-inf")}, InputError),
    ("HB_HOST", {"state": "sleeping"}, InputError),
    ("STATUS_DSP1", {"cycle": 0, "overrun_a": 2, "overrun_b": 0, "guard_a": 0, "guard_b": 0,
                     "misses": 0, "loss_a": 0.0, "loss_b": 0.0}, InputError),
])
def test_out_of_range_and_non_numeric_values_give_encode_error(codecs, name, values, error):
    codec = codecs[("shipped", True)]
    fn = codec.encoder(name, list(values))
    got = _outcome(lambda: fn(*values.values()))
    expected = _outcome(lambda: codec.encode(name, values))
    assert expected[0] == "error" and expected[1][0] is error
    # same type, message and chain: the generated path's own failure is not attached
    assert got == expected


def test_choice_name_and_float_counter_go_through_encode(codecs):
    codec = codecs[("shipped", True)]
    assert bytes(codec.encoder("HB_HOST", ["state"])("operational").data) == b"\x05"
    assert bytes(codec.encoder("SYNC", ["cycle"])(7.0).data) == b"\x07"


def test_fast_path_does_not_call_encode_for_valid_values(codecs):
    codec = FrameCodec()
    calls = []
    encode = codec.encode
    codec.encode = lambda name, signals: calls.append(name) or encode(name, signals)
    sp = codec.encoder("SP_J1", ["cycle", "ff", "q_ref"])
    msg = sp(3, -1.5, 0.25)
    assert calls == []
    assert bytes(msg.data) == bytes(encode("SP_J1", {"q_ref": 0.25, "ff": -1.5, "cycle": 3}).data)
    with pytest.raises(InputError, match="SP_J1.cycle must be in"):
        sp(300, -1.5, 0.25)
    assert calls == ["SP_J1"]


def test_extended_and_fd_frames(codecs):
    codec = codecs[("handmade", True)]
    ext = codec.encoder("EXT_MSG", ["b", "a"])(-1.5, 7)
    assert (ext.arbitration_id, ext.is_extended_id, ext.dlc) == (0x400, True, 4)
    fd = codec.encoder("FD_MSG", ["last", "mid", "first"])(255, -1.0, 1)
    # python-can's dlc is the payload length in bytes for FD frames too (Message(data=...) sets
    # it so, as the slow path does), not the 4-bit DLC code 15
    assert (fd.is_fd, fd.bitrate_switch, fd.dlc, len(fd.data)) == (True, True, 64, 64)
    assert fd.dlc == codec.encode("FD_MSG", {"last": 255, "mid": -1.0, "first": 1}).dlc
    assert codec.tuple_decoder("FD_MSG", ["first", "last"])(fd.data) == (1, 255)
    assert codec.tuple_decoder("EXT_MSG", ["a"])(ext.data) == (7,)


def test_encoder_wrong_number_of_values(codecs):
    fn = codecs[("shipped", True)].encoder("VOLT_J1", ["dac", "cycle"])
    with pytest.raises(TypeError):
        fn(1.0)


@settings(max_examples=600, deadline=None)
@given(st.sampled_from(CASES), st.booleans(), st.data())
def test_tuple_decoder_gives_decode_values_types_and_bits(codecs, case, fast, data):
    db, message = case
    codec = codecs[(db, fast)]
    names = [s.name for s in message.signals]
    picks = data.draw(st.lists(st.sampled_from(names), max_size=len(names) + 2)
                      if names else st.just([]))
    payload = data.draw(st.binary(min_size=0, max_size=message.length + 8))
    if data.draw(st.booleans()):
        payload = bytearray(payload)
    got = _outcome(lambda: codec.tuple_decoder(message.name, picks)(payload))
    if len(payload) < message.length:
        assert got == ("ok", None)
        return
    msg = can.Message(arbitration_id=message.frame_id, is_extended_id=message.is_extended_frame,
                      is_fd=message.is_fd, data=payload, check=False)
    expected = _outcome(lambda: codec.decode(msg))
    if expected[0] == "error":
        assert got == expected
    elif all(p in expected[1][1] for p in picks):
        assert got[0] == "ok", got
        assert [_key(v) for v in got[1]] == [_key(expected[1][1][p]) for p in picks]
    else:  # a multiplexed signal this frame does not carry
        assert _muxed(message) and got[0] == "error" and got[1][0] is DbcError


def test_tuple_decoder_fast_path_does_not_use_cantools(codecs, monkeypatch):
    codec = FrameCodec()
    dec = codec.tuple_decoder("ENC_A", ["cycle", "enc_3", "enc_1"])
    monkeypatch.setattr(codec.message("ENC_A"), "decode", None)
    msg = codec.encode("ENC_A", {"enc_1": -5, "enc_2": 9, "enc_3": 524287, "cycle": 15})
    assert dec(msg.data) == (15, 524287, -5)
    assert dec(msg.data[:7]) is None


def test_tuple_decoder_of_negative_scale_keeps_the_sign_of_zero(codecs):
    # neg has scale -0.25 and offset 0: decode gives 0.0 for a raw 0 (-0.0 + 0), not -0.0
    codec = codecs[("handmade", True)]
    (got,) = codec.tuple_decoder("SCALED", ["neg"])(bytes(8))
    expected = codec.decode(can.Message(arbitration_id=256, is_extended_id=False,
                                       data=bytes(8)))[1]["neg"]
    assert math.copysign(1.0, got) == math.copysign(1.0, expected) == 1.0


@pytest.mark.parametrize(("method", "name", "signals", "match"), [
    ("encoder", "NOPE", ["cycle"], r"no message 'NOPE'"),
    ("encoder", "SP_J1", ["q_ref", "ff"], r"missing \['cycle'\]"),
    ("encoder", "SP_J1", ["q_ref", "ff", "cycle", "x"], r"unknown \['x'\]"),
    ("encoder", "SP_J1", ["q_ref", "ff", "cycle", "ff"], r"repeated \['ff'\]"),
    ("encoder", "SP_J1", [], r"missing \['q_ref', 'ff', 'cycle'\]"),
    ("encoder", "SYNC", "cycle", r"as a sequence of names; given 'cycle'"),
    ("tuple_decoder", "NOPE", ["cycle"], r"no message 'NOPE'"),
    ("tuple_decoder", "SP_J1", ["q_ref", "qref"], r"unknown \['qref'\]"),
    ("tuple_decoder", "SYNC", "cycle", r"a sequence of names was expected"),
])
def test_wrong_signal_lists(codecs, method, name, signals, match):
    for fast in (True, False):
        codec = codecs[("shipped", fast)]
        with pytest.raises(DbcError, match=match) as info:
            getattr(codec, method)(name, signals)
        if name != "NOPE":  # the message and the signals it has
            expected = [s.name for s in codec.message(name).signals]
            assert name in str(info.value) and str(expected) in str(info.value)
