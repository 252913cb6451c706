"""Frame bit lengths: hardware.md 4.2/4.4 tables, CRCs, exact stuffing, bounds."""

from __future__ import annotations

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from naive import bus as naive

from rtemu.bus import frame_bits, frame_phase_bits
from rtemu.bus.frame import (
    CRC15_POLY,
    CRC17_POLY,
    CRC21_POLY,
    FD_LENGTHS,
    classic_bitstream,
    crc_bits,
    fd_bitstream,
    fd_stuff_count_field,
    stuff_positions,
)
from rtemu.errors import InputError

_STD_NONE = [47, 55, 63, 71, 79, 87, 95, 103, 111]
_STD_WORST = [55, 65, 75, 85, 95, 105, 115, 125, 135]
_EXT_NONE = [67, 75, 83, 91, 99, 107, 115, 123, 131]
_EXT_WORST = [80, 90, 100, 110, 120, 130, 140, 150, 160]
_FD_N = [0, 8, 12, 16, 20, 24, 32, 48, 64]
_FD_STD_NONE = [62, 126, 158, 190, 227, 259, 323, 451, 579]
_FD_STD_WORST_DATA = [34, 114, 154, 194, 239, 279, 359, 519, 679]
_FD_EXT_WORST_DATA = [35, 115, 155, 195, 240, 280, 360, 520, 680]

# (fd, extended, payload bytes, stuffing, total bits, (nominal, data) split or None):
# hardware.md 4.2 (classic, intermission included) and 4.4 (CAN FD with bit-rate switch).
LENGTH_TABLE = (
    [(False, False, n, "none", b, None) for n, b in enumerate(_STD_NONE)]
    + [(False, False, n, "worst", b, None) for n, b in enumerate(_STD_WORST)]
    + [(False, True, n, "none", b, None) for n, b in enumerate(_EXT_NONE)]
    + [(False, True, n, "worst", b, None) for n, b in enumerate(_EXT_WORST)]
    + [(True, False, n, "none", b, None) for n, b in zip(_FD_N, _FD_STD_NONE, strict=True)]
    + [(True, False, n, "worst", 33 + d, (33, d))
       for n, d in zip(_FD_N, _FD_STD_WORST_DATA, strict=True)]
    + [(True, True, n, "worst", 56 + d, (56, d))
       for n, d in zip(_FD_N, _FD_EXT_WORST_DATA, strict=True)]
    + [(True, True, 64, "none", 598, None)]  # Linux length.h maximum, 29-bit, no dynamic stuff
)


@pytest.mark.parametrize(("fd", "ext", "n", "stuffing", "bits", "split"), LENGTH_TABLE)
def test_frame_length_table(fd, ext, n, stuffing, bits, split):
    msg = can.Message(arbitration_id=0x123, is_extended_id=ext, is_fd=fd, bitrate_switch=fd,
                      data=bytes(n))
    assert frame_bits(msg, stuffing=stuffing) == bits
    if split is not None:
        got = frame_phase_bits(msg, stuffing=stuffing)
        assert (got.arbitration, got.data) == split


@pytest.mark.parametrize(
    ("width", "poly", "check"),
    [(15, CRC15_POLY, 0x059E), (17, CRC17_POLY, 0x04F03), (21, CRC21_POLY, 0x0ED841)],
)
def test_crc_catalogue_check_values(width, poly, check):
    # reveng catalogue CRC-15/CAN, CRC-17/CAN-FD, CRC-21/CAN-FD: CRC of ASCII "123456789".
    bits = "".join(format(b, "08b") for b in b"123456789")
    assert crc_bits(bits, width, poly) == check
    assert naive.crc_register([int(c) for c in bits], width, poly) == check


# Hand-checked classic frames (11-bit ID). The CRC-15 of each is given; stuff bits counted by
# hand in the comments (a stuff bit follows five equal bits, itself starting the next run).
HAND_CHECKED = [
    # all 34 bits SOF..CRC dominant (CRC of zeros is 0): a stuff bit after every 5th -> 6
    (0x000, 0, b"", 0x0000, 53),
    # 0 10101010101 000|0001 01010101 CRC 111100010010111: 6 dominant in RTR..DLC -> 1; the
    # last data bit 1 + CRC 1111 -> 1; total 2
    (0x555, 1, b"\x55", 0x7897, 57),
    # 0 11111111111 000|0000 CRC 010011100101111: 11 ones -> 2, 7 zeros -> 1; total 3
    (0x7FF, 0, b"", 0x272F, 50),
    # 0 00100100011 000|0010 FF 00 CRC 011001111101010: RTR..DLC 00000 -> 1, FF -> 1,
    # 00 -> 1, CRC 11111 -> 1; total 4
    (0x123, 2, b"\xff\x00", 0x33EA, 67),
]


@pytest.mark.parametrize(("ident", "dlc", "data", "crc", "bits"), HAND_CHECKED)
def test_exact_stuffing_hand_checked(ident, dlc, data, crc, bits):
    stream = classic_bitstream(ident, False, False, dlc, data)
    assert int(stream[-15:], 2) == crc
    msg = can.Message(arbitration_id=ident, is_extended_id=False, data=data)
    assert frame_bits(msg, stuffing="exact") == bits


frames = st.builds(
    lambda ident, ext, data, remote: (ident if ext else ident & 0x7FF, ext, data, remote),
    st.integers(0, 0x1FFFFFFF), st.booleans(), st.binary(max_size=8), st.booleans(),
)


@settings(max_examples=300, deadline=None)
@given(frames)
def test_classic_exact_matches_bit_by_bit_reference(frame):
    ident, ext, data, remote = frame
    msg = can.Message(arbitration_id=ident, is_extended_id=ext, is_remote_frame=remote,
                      data=b"" if remote else data, dlc=len(data))
    expected = naive.classic_frame_bits_exact(ident, ext, remote, len(data),
                                              b"" if remote else data)
    assert frame_bits(msg, stuffing="exact") == expected


@settings(max_examples=300, deadline=None)
@given(frames)
def test_classic_none_le_exact_le_worst(frame):
    ident, ext, data, _ = frame
    msg = can.Message(arbitration_id=ident, is_extended_id=ext, data=data)
    none, exact, worst = (frame_bits(msg, stuffing=s) for s in ("none", "exact", "worst"))
    assert none <= exact <= worst


fd_frames = st.builds(
    lambda ident, ext, n, seed, brs: (ident if ext else ident & 0x7FF, ext,
                                      seed.to_bytes(64, "little")[:n], brs),
    st.integers(0, 0x1FFFFFFF), st.booleans(), st.sampled_from(FD_LENGTHS),
    st.integers(0, 2**512 - 1), st.booleans(),
)


@settings(max_examples=300, deadline=None)
@given(fd_frames)
def test_fd_exact_between_none_and_worst_and_matches_reference(frame):
    ident, ext, data, brs = frame
    msg = can.Message(arbitration_id=ident, is_extended_id=ext, is_fd=True, bitrate_switch=brs,
                      data=data)
    none, exact, worst = (frame_phase_bits(msg, stuffing=s) for s in ("none", "exact", "worst"))
    assert none.total <= exact.total <= worst.total
    # time with a faster data phase keeps the order (nominal 1 us, data 0.2 us)
    times = [p.arbitration * 5 + p.data for p in (none, exact, worst)]
    assert times[0] <= times[1] <= times[2]
    region = naive.fd_region(ident, ext, brs, False, FD_LENGTHS.index(len(data)), data)
    n_stuff = len(naive.stuff(region)) - len(region)
    crc_field = 28 if len(data) <= 16 else 33
    assert exact.total == len(region) + n_stuff + crc_field + 12
    # the stream as sent: dynamic stuffing, stuff count, CRC and fixed stuff bits
    stream = fd_bitstream(ident, ext, brs, False, data)
    assert len(stream) == len(region) + n_stuff + crc_field - 1  # CRC delimiter not included


def test_fd_stuff_count_is_gray_code_with_parity():
    got = [fd_stuff_count_field(n) for n in range(9)]
    assert got == ["0000", "0011", "0110", "0101", "1100", "1111", "1010", "1001", "0000"]


def test_stuff_positions_carry_into_next_run():
    # 00000 then 1111: the stuff bit (1) joins the ones, so a second stuff bit follows them
    assert stuff_positions("000001111") == [4, 8]
    assert len(naive.stuff([0] * 5 + [1] * 4)) == 11


@pytest.mark.parametrize(
    ("kwargs", "stuffing", "match"),
    [
        ({"data": bytes(9)}, "worst", "at most 8 bytes"),
        ({"data": bytes(9), "is_fd": True}, "worst", "CAN FD payload"),
        ({"data": bytes(65), "is_fd": True}, "exact", "CAN FD payload"),
        ({"data": bytes(2)}, "some", "stuffing"),
        ({"is_fd": True, "is_remote_frame": True}, "worst", "no remote frames"),
        ({"arbitration_id": 0x800}, "worst", "11-bit"),
        ({"arbitration_id": 0x20000000, "is_extended_id": True}, "exact", "29-bit"),
        ({"arbitration_id": -1}, "none", "arbitration_id"),
    ],
)
def test_bad_frames_are_clear_errors(kwargs, stuffing, match):
    kwargs = {"arbitration_id": 1, "is_extended_id": False, **kwargs}
    msg = can.Message(**kwargs)
    with pytest.raises(InputError, match=match):
        frame_bits(msg, stuffing=stuffing)
