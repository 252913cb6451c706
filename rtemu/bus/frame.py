"""CAN and CAN FD frame bit layout: field sizes, CRC-15/17/21, bit stuffing and frame lengths.

Lengths follow reference/hardware.md section 4 (Linux ``can/length.h``, Davis et al. 2007) and
always include the 3-bit intermission, so back-to-back frames are spaced by exactly their length.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

import can

from rtemu.errors import InputError

STUFFING_MODES = ("none", "exact", "worst")

#: Valid CAN FD payload sizes (bytes), indexed by DLC code.
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
_FD_DLC = {n: dlc for dlc, n in enumerate(FD_LENGTHS)}

# Classic frame: stuffed region SOF..CRC sequence is g + 8n bits; the tail (CRC delimiter 1,
# ACK slot and delimiter 2, EOF 7, intermission 3) is 13 bits and never stuffed.
_CLASSIC_G = {False: 34, True: 54}
_CLASSIC_TAIL = 13
# CAN FD: header SOF..DLC, of which SOF..BRS is sent at the nominal rate.
_FD_HEADER = {False: 22, True: 41}
_FD_ARB = {False: 17, True: 36}
_FD_FOOTER = 12  # ACK slot 1 + ACK delimiter 1 + EOF 7 + intermission 3, nominal rate

CRC15_POLY = 0x4599
CRC17_POLY = 0x1685B
CRC21_POLY = 0x102899

_LONG_RUNS = re.compile("0{4,}|1{4,}")


@dataclass(frozen=True, slots=True)
class PhaseBits:
    """Bits of one frame split by bit rate.

    Attributes
    ----------
    arbitration : int
        Bits sent at the nominal (arbitration) rate, intermission included.
    data : int
        Bits sent at the data rate (CAN FD with bit-rate switch; 0 for classic frames).
    """

    arbitration: int
    data: int

    @property
    def total(self) -> int:
        """All bits of the frame."""
        return self.arbitration + self.data


def worst_stuff_bits(n_bits: int) -> int:
    """Davis et al. worst-case number of stuff bits in a stuffed region of ``n_bits`` bits."""
    return (n_bits - 1) // 4 if n_bits > 0 else 0


def payload_length(msg: can.Message) -> int:
    """Return the number of data bytes on the wire, validating it for the frame type.

    Raises
    ------
    InputError
        If the payload does not fit the frame type (classic > 8 bytes, FD not a valid size).
    """
    check_identifier(msg)
    if msg.is_remote_frame:
        if msg.is_fd:
            raise InputError("msg: CAN FD has no remote frames (is_remote_frame=True, is_fd=True)")
        return 0
    n = len(msg.data)
    if msg.is_fd:
        if n not in _FD_DLC:
            raise InputError(
                f"msg.data: CAN FD payload must be one of {FD_LENGTHS} bytes, found {n}"
            )
    elif n > 8:
        raise InputError(f"msg.data: classic CAN carries at most 8 bytes, found {n} (is_fd=False)")
    return n


def check_identifier(msg: can.Message) -> None:
    """Raise InputError unless the identifier fits 11 bits (29 with ``is_extended_id``)."""
    top = 0x1FFFFFFF if msg.is_extended_id else 0x7FF
    if not 0 <= msg.arbitration_id <= top:
        kind = "29-bit" if msg.is_extended_id else "11-bit (is_extended_id=False)"
        raise InputError(f"msg.arbitration_id: a {kind} identifier must be in 0..0x{top:X}, "
                         f"found 0x{msg.arbitration_id:X}")


def _check_stuffing(stuffing: str) -> None:
    if stuffing not in STUFFING_MODES:
        raise InputError(f"stuffing: expected one of {STUFFING_MODES}, found {stuffing!r}")


def frame_bits(msg: can.Message, *, stuffing: str = "worst") -> int:
    """Return the length in bits of ``msg`` on the wire, intermission included.

    Parameters
    ----------
    msg : can.Message
        Classic or FD (``msg.is_fd``), 11- or 29-bit identifier (``msg.is_extended_id``).
    stuffing : {"worst", "exact", "none"}
        ``worst``: the Davis et al. (2007) bound; ``exact``: count the stuff bits of the frame's
        real bit stream (identifier, control, data and CRC); ``none``: no stuff bits (the fixed
        stuff bits of the CAN FD CRC field are always counted).

    Returns
    -------
    int
        Bits from SOF to the end of the 3-bit intermission.
    """
    arb, data = phase_bits(msg, stuffing)
    return arb + data


def frame_phase_bits(msg: can.Message, *, stuffing: str = "worst") -> PhaseBits:
    """Return the bits of ``msg`` split into arbitration-rate and data-rate bits.

    Classic frames and FD frames without bit-rate switch are all arbitration-rate. For FD the
    nominal phase is SOF..BRS plus its stuff bits and ACK, EOF, intermission; the rest (ESI, DLC,
    data, remaining stuff bits, CRC field with its fixed stuff bits) is data phase
    (reference/hardware.md 4.4).
    """
    return PhaseBits(*phase_bits(msg, stuffing))


def phase_bits(msg: can.Message, stuffing: str) -> tuple[int, int]:
    """:func:`frame_phase_bits` as a plain ``(arbitration, data)`` tuple (the timing models'
    hot path: building the frozen dataclass costs more than the arithmetic)."""
    _check_stuffing(stuffing)
    n = payload_length(msg)
    ext = bool(msg.is_extended_id)
    if not msg.is_fd:
        region = _CLASSIC_G[ext] + 8 * n
        if stuffing == "none":
            stuff = 0
        elif stuffing == "worst":
            stuff = worst_stuff_bits(region)
        else:
            stuff = _exact_classic_stuff(msg.arbitration_id, ext, bool(msg.is_remote_frame),
                                         int(msg.dlc), bytes(msg.data[:n]))
        return region + stuff + _CLASSIC_TAIL, 0
    header = _FD_HEADER[ext]
    arb = _FD_ARB[ext]
    crc_field = 28 if n <= 16 else 33
    region = header + 8 * n
    if stuffing == "none":
        stuff_arb, stuff_data = 0, 0
    elif stuffing == "worst":
        stuff_arb = worst_stuff_bits(arb)
        stuff_data = worst_stuff_bits(region) - stuff_arb
    else:
        stuff_arb, stuff_data = _exact_fd_stuff(msg.arbitration_id, ext, bool(msg.bitrate_switch),
                                                bool(msg.error_state_indicator), bytes(msg.data))
    nominal = arb + stuff_arb + _FD_FOOTER
    rest = region - arb + stuff_data + crc_field
    if not msg.bitrate_switch:
        return nominal + rest, 0
    return nominal, rest


# --- bit streams -----------------------------------------------------------------------------


def _bits(value: int, width: int) -> str:
    return format(value, f"0{width}b") if width else ""


def _data_bits(data: bytes) -> str:
    return format(int.from_bytes(data, "big"), f"0{8 * len(data)}b") if data else ""


def classic_header_bits(arbitration_id: int, ext: bool, remote: bool, dlc: int) -> str:
    """Return SOF..DLC of a classic frame as a string of '0'/'1' (dominant = '0')."""
    rtr = "1" if remote else "0"
    if ext:
        base, low = arbitration_id >> 18, arbitration_id & 0x3FFFF
        # SOF, base ID, SRR (recessive), IDE (recessive), ID extension, RTR, r1, r0, DLC
        return "0" + _bits(base, 11) + "11" + _bits(low, 18) + rtr + "00" + _bits(dlc, 4)
    # SOF, ID, RTR, IDE (dominant), r0, DLC
    return "0" + _bits(arbitration_id, 11) + rtr + "00" + _bits(dlc, 4)


def fd_header_bits(arbitration_id: int, ext: bool, brs: bool, esi: bool, dlc: int) -> str:
    """Return SOF..DLC of an FD frame (RRS dominant, FDF recessive, res dominant)."""
    tail = "010" + ("1" if brs else "0") + ("1" if esi else "0") + _bits(dlc, 4)
    if ext:
        base, low = arbitration_id >> 18, arbitration_id & 0x3FFFF
        return "0" + _bits(base, 11) + "11" + _bits(low, 18) + "0" + tail[1:]
    return "0" + _bits(arbitration_id, 11) + "0" + tail


@lru_cache(maxsize=8)
def _crc_table(width: int, poly: int) -> tuple[int, ...]:
    top, mask = 1 << (width - 1), (1 << width) - 1
    table = []
    for byte in range(256):
        crc = byte << (width - 8)
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & mask if crc & top else (crc << 1) & mask
        table.append(crc)
    return tuple(table)


def crc_bits(bits: str, width: int, poly: int, init: int = 0) -> int:
    """CRC (MSB first, no reflection, no final XOR) of a bit string of any length.

    Bytes go through a 256-entry table; the leading ``len(bits) % 8`` bits go one at a time.
    """
    mask, top = (1 << width) - 1, 1 << (width - 1)
    crc = init
    head = len(bits) % 8
    for ch in bits[:head]:
        crc = (crc << 1) ^ (top << 1 if ch == "1" else 0)
        crc = (crc ^ poly) & mask if crc >> width else crc & mask
    table = _crc_table(width, poly)
    shift = width - 8
    for i in range(head, len(bits), 8):
        byte = int(bits[i : i + 8], 2)
        crc = ((crc << 8) & mask) ^ table[((crc >> shift) ^ byte) & 0xFF]
    return crc


def stuff_positions(bits: str) -> list[int]:
    """Indices (into ``bits``) of the bits after which a stuff bit is inserted.

    Works on runs of at least 4 equal bits (shorter runs never reach five equal bits, even
    with a carried stuff bit): a stuff bit follows every fifth equal bit, and a stuff bit after
    the last bit of a run has the next run's value, so that run starts with one bit counted.
    """
    out = []
    carry_at = -1  # index where a run starts with a carried stuff bit
    for m in _LONG_RUNS.finditer(bits):
        start, end = m.span()
        first = start + (3 if start == carry_at else 4)
        for pos in range(first, end, 5):
            out.append(pos)
        if out and out[-1] == end - 1:
            carry_at = end
    return out


def classic_bitstream(arbitration_id: int, ext: bool, remote: bool, dlc: int, data: bytes) -> str:
    """SOF..CRC sequence of a classic frame, unstuffed (the region that bit stuffing covers)."""
    region = classic_header_bits(arbitration_id, ext, remote, dlc) + _data_bits(data)
    return region + _bits(crc_bits(region, 15, CRC15_POLY), 15)


@lru_cache(maxsize=4096)
def _exact_classic_stuff(
    arbitration_id: int, ext: bool, remote: bool, dlc: int, data: bytes
) -> int:
    return len(stuff_positions(classic_bitstream(arbitration_id, ext, remote, dlc, data)))


def fd_stuff_count_field(n_stuff: int) -> str:
    """The 4-bit FD stuff count: Gray code of (count mod 8) followed by even parity."""
    gray = (n_stuff % 8) ^ ((n_stuff % 8) >> 1)
    g = _bits(gray, 3)
    return g + str(g.count("1") % 2)


def fd_bitstream(arbitration_id: int, ext: bool, brs: bool, esi: bool, data: bytes) -> str:
    """SOF..CRC sequence of an FD frame as sent: dynamic stuff bits in SOF..data, then the stuff
    count and CRC with the fixed stuff bits (one before the stuff count, then one every 4 bits).

    The CRC-17/21 covers SOF..data including the dynamic stuff bits and the stuff count, with
    the register initialised to a leading 1 (ISO 11898-1:2015). The CRC value never changes the
    frame length; it is computed so that the stream is the real one.
    """
    region = fd_header_bits(arbitration_id, ext, brs, esi, _FD_DLC[len(data)]) + _data_bits(data)
    positions = stuff_positions(region)
    stuffed = _insert_stuff(region, positions)
    count = fd_stuff_count_field(len(positions))
    width, poly = (17, CRC17_POLY) if len(data) <= 16 else (21, CRC21_POLY)
    crc = _bits(crc_bits(stuffed + count, width, poly, init=1 << (width - 1)), width)
    tail = count + crc
    fixed = []
    prev = stuffed[-1]
    for i in range(0, len(tail), 4):
        fsb = "1" if prev == "0" else "0"
        chunk = tail[i : i + 4]
        fixed.append(fsb + chunk)
        prev = chunk[-1]
    return stuffed + "".join(fixed)


def _insert_stuff(bits: str, positions: list[int]) -> str:
    out, last = [], 0
    for pos in positions:
        out.append(bits[last : pos + 1])
        out.append("1" if bits[pos] == "0" else "0")
        last = pos + 1
    out.append(bits[last:])
    return "".join(out)


@lru_cache(maxsize=4096)
def _exact_fd_stuff(
    arbitration_id: int, ext: bool, brs: bool, esi: bool, data: bytes
) -> tuple[int, int]:
    # A dynamic stuff bit due after the last data bit is counted, as the Linux worst-case bound
    # does, so that exact <= worst holds for every frame.
    region = fd_header_bits(arbitration_id, ext, brs, esi, _FD_DLC[len(data)]) + _data_bits(data)
    positions = stuff_positions(region)
    arb = _FD_ARB[ext]
    n_arb = sum(1 for p in positions if p < arb)
    return n_arb, len(positions) - n_arb
