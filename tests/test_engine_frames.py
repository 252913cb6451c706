"""The engine's frame helpers: the positional encoders the nodes use against the named ones."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rtemu.engine.frames import Codec
from rtemu.scenario import load_scenario

CODEC = Codec(load_scenario("paper-1ms"))
#: a run with joints 1 and 2 only: ENC_A's enc_3 belongs to no joint of the run
CODEC_2J = Codec(dataclasses.replace(
    load_scenario("paper-1ms"),
    plant=dataclasses.replace(load_scenario("paper-1ms").plant, active_joints=(1, 2))))


def _same(got, expected) -> None:
    assert got.arbitration_id == expected.arbitration_id
    assert got.is_extended_id == expected.is_extended_id
    assert bytes(got.data) == bytes(expected.data)


@settings(max_examples=200, deadline=None)
@given(joint=st.sampled_from([1, 2, 3]), cycle=st.integers(0, 10**6),
       volts=st.floats(-10.0, 9.99, allow_nan=False))
def test_voltage_encoder_is_voltage_msg(joint: int, cycle: int, volts: float) -> None:
    enc, modulus = CODEC.voltage_encoder(joint)
    _same(enc(volts, cycle % modulus), CODEC.voltage_msg(cycle, joint, volts))


@settings(max_examples=200, deadline=None)
@given(joint=st.sampled_from([1, 2, 3]), cycle=st.integers(0, 10**6),
       q_ref=st.floats(-3.0, 3.0, allow_nan=False), ff=st.floats(-5.0, 5.0, allow_nan=False))
def test_setpoint_encoder_is_setpoint_msg(joint: int, cycle: int, q_ref: float,
                                          ff: float) -> None:
    enc, modulus = CODEC.setpoint_encoder(joint)
    _same(enc(q_ref, ff, cycle % modulus), CODEC.setpoint_msg(cycle, joint, q_ref, ff))


@settings(max_examples=100, deadline=None)
@given(cycle=st.integers(0, 10**6),
       counts=st.lists(st.integers(-(1 << 19), (1 << 19) - 1), min_size=6, max_size=6))
def test_encoder_msgs_carry_the_counts_of_the_run_s_joints(cycle: int, counts: list) -> None:
    for codec, joints in ((CODEC, (1, 2, 3)), (CODEC_2J, (1, 2))):
        from_list = codec.encoder_msgs(cycle, counts)
        from_array = codec.encoder_msgs(cycle, np.array(counts, dtype=np.int64))
        assert len(from_list) == len(from_array) == 1
        _same(from_list[0], from_array[0])
        name, kind, values = codec.decode(from_list[0])
        assert (name, kind) == ("ENC_A", "encoder")
        assert values["cycle"] == cycle % codec.modulus["ENC_A"]
        for j in (1, 2, 3):  # a signal of a joint the run does not have reads 0
            assert values[f"enc_{j}"] == (counts[j - 1] if j in joints else 0)


def test_every_heartbeat_cycle_is_a_status_cycle() -> None:
    # ControllerNode sends a board's heartbeat inside its status branch and charges both
    # from one table by cycle % HEARTBEAT_EVERY: that needs HEARTBEAT_EVERY % STATUS_EVERY == 0
    from rtemu.engine.frames import HEARTBEAT_EVERY, STATUS_EVERY

    assert HEARTBEAT_EVERY % STATUS_EVERY == 0
