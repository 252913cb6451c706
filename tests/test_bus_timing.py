"""Timing models: one contract suite run for every model, then model-specific figures."""

from __future__ import annotations

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtemu.bus import (
    BackplaneTiming,
    CanFdTiming,
    CanTiming,
    IdealTiming,
    frame_bits,
    frame_phase_bits,
    make_timing,
)
from rtemu.errors import InputError

MODELS = {
    "can-worst": lambda: CanTiming(1_000_000, "worst"),
    "can-exact": lambda: CanTiming(500_000, "exact"),
    "can-none": lambda: CanTiming(125_000, "none"),
    "canfd": lambda: CanFdTiming(1_000_000, 5_000_000),
    "backplane": lambda: BackplaneTiming(word16_ns=360, frame_overhead_ns=720, byte_ns=720),
    "ideal": IdealTiming,
}


@pytest.fixture(params=sorted(MODELS))
def timing(request):
    return MODELS[request.param]()


def _msg(n: int, ident: int = 0x123, ext: bool = False) -> can.Message:
    return can.Message(arbitration_id=ident, is_extended_id=ext, data=bytes(range(n)))


def test_contract_frame_ns_is_int_and_deterministic(timing):
    for n in range(9):
        got = timing.frame_ns(_msg(n))
        assert isinstance(got, int) and got >= 0
        assert timing.frame_ns(_msg(n)) == got


def test_contract_longer_payload_never_faster(timing):
    times = [timing.frame_ns(can.Message(arbitration_id=0, is_extended_id=False,
                                         data=bytes(n))) for n in range(9)]
    assert times == sorted(times)


def test_contract_error_cost_is_bounded(timing):
    msg = _msg(8)
    for fraction in (0.0, 0.5, 0.999):
        got = timing.error_ns(msg, fraction)
        assert isinstance(got, int) and got >= 0
    assert timing.arbitration in ("id", "fifo")


def test_contract_rejects_oversized_payload(timing):
    with pytest.raises(InputError, match="8 bytes"):
        timing.frame_ns(_msg(9))


def test_contract_repr_names_the_model(timing):
    assert type(timing).__name__ in repr(timing)


@pytest.mark.parametrize(
    ("bitrate", "n", "ext", "expected_ns"),
    [
        (1_000_000, 8, False, 135_000),
        (1_000_000, 0, False, 55_000),
        (1_000_000, 8, True, 160_000),
        (500_000, 8, False, 270_000),
        (125_000, 1, False, 520_000),
        (800_000, 8, False, 168_750),
        (333_333, 0, False, 165_001),  # 55 bits * 3000.003 ns, rounded up
    ],
)
def test_can_worst_case_times(bitrate, n, ext, expected_ns):
    assert CanTiming(bitrate).frame_ns(_msg(n, ext=ext)) == expected_ns


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 0x7FF), st.binary(max_size=8))
def test_can_exact_time_is_exact_bits(ident, data):
    msg = can.Message(arbitration_id=ident, is_extended_id=False, data=data)
    assert CanTiming(1_000_000, "exact").frame_ns(msg) == 1000 * frame_bits(msg, stuffing="exact")


def test_canfd_splits_rates_and_classic_frames_use_nominal_rate():
    t = CanFdTiming(1_000_000, 4_000_000)
    fd = can.Message(arbitration_id=1, is_extended_id=False, is_fd=True, bitrate_switch=True,
                     data=bytes(64))
    bits = frame_phase_bits(fd, stuffing="worst")
    assert (bits.arbitration, bits.data) == (33, 679)
    assert t.frame_ns(fd) == 33 * 1000 + 679 * 250
    no_brs = can.Message(arbitration_id=1, is_extended_id=False, is_fd=True, data=bytes(64))
    assert t.frame_ns(no_brs) == 712 * 1000
    assert t.frame_ns(_msg(8)) == 135_000


def test_classic_timing_rejects_fd_frames():
    fd = can.Message(arbitration_id=1, is_fd=True, data=bytes(12))
    with pytest.raises(InputError, match="CAN FD"):
        CanTiming().frame_ns(fd)


def test_backplane_words_and_odd_byte():
    t = BackplaneTiming(word16_ns=360, frame_overhead_ns=720, byte_ns=720)
    assert t.frame_ns(_msg(0)) == 720 + 360
    assert t.frame_ns(_msg(3)) == 720 + 2 * 360 + 360  # odd byte: padded word is faster
    slow_words = BackplaneTiming(word16_ns=900, frame_overhead_ns=0, byte_ns=500)
    assert slow_words.frame_ns(_msg(1)) == 900 + 500
    assert t.frame_ns(_msg(8, ext=True)) == 720 + 6 * 360
    assert t.arbitration == "fifo"


def test_backplane_from_firmware_model():
    firmware_model = pytest.importorskip("firmware_model")
    if not hasattr(firmware_model, "load_backplane"):
        pytest.skip("firmware_model.load_backplane not available")
    costs = firmware_model.load_backplane("pc-at")
    got = BackplaneTiming.from_firmware_model("pc-at")
    assert (got.word16_ns, got.byte_ns, got.frame_overhead_ns) == (
        costs.word16_ns, costs.byte_ns, costs.frame_overhead_ns)
    assert got.frame_ns(_msg(4)) == costs.frame_overhead_ns + 3 * costs.word16_ns


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: CanTiming(0), "bitrate"),
        (lambda: CanTiming(-5), "bitrate"),
        (lambda: CanTiming("fast"), "bitrate"),
        (lambda: CanTiming(1e6, "sometimes"), "stuffing"),
        (lambda: CanFdTiming(1e6, 0), "data_bitrate"),
        (lambda: BackplaneTiming(word16_ns=-1, frame_overhead_ns=0), "word16_ns"),
        (lambda: BackplaneTiming(word16_ns=1.5, frame_overhead_ns=0), "word16_ns"),
        (lambda: make_timing("token-ring"), "timing"),
    ],
)
def test_bad_timing_parameters(build, match):
    with pytest.raises(InputError, match=match):
        build()


def test_make_timing_by_name():
    assert isinstance(make_timing("can", bitrate=500_000), CanTiming)
    assert isinstance(make_timing("ideal"), IdealTiming)
    assert make_timing("canfd", bitrate=1e6, data_bitrate=2e6).data_bit_ns == 500
