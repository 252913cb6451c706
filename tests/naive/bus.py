"""Slow references for the bus: bit-by-bit CAN frame construction, CRC register, bit stuffing,
and a brute-force CAN schedule."""

from __future__ import annotations


def int_bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def crc_register(bits: list[int], width: int, poly: int, init: int = 0) -> int:
    """The ISO 11898-1 CRC shift register, one bit at a time."""
    crc = init
    for bit in bits:
        nxt = bit ^ ((crc >> (width - 1)) & 1)
        crc = (crc << 1) & ((1 << width) - 1)
        if nxt:
            crc ^= poly
    return crc


def classic_frame(arbitration_id: int, ext: bool, rtr: bool, dlc: int, data: bytes) -> list[int]:
    """SOF..CRC sequence, unstuffed, field by field."""
    bits = [0]  # SOF
    if ext:
        bits += int_bits(arbitration_id >> 18, 11)
        bits += [1, 1]  # SRR, IDE
        bits += int_bits(arbitration_id & 0x3FFFF, 18)
        bits += [int(rtr), 0, 0]  # RTR, r1, r0
    else:
        bits += int_bits(arbitration_id, 11)
        bits += [int(rtr), 0, 0]  # RTR, IDE, r0
    bits += int_bits(dlc, 4)
    for byte in data:
        bits += int_bits(byte, 8)
    return bits + int_bits(crc_register(bits, 15, 0x4599), 15)


def stuff(bits: list[int]) -> list[int]:
    """Insert a complementary bit after every 5 equal bits (stuff bits count in the run)."""
    out: list[int] = []
    run_value, run = None, 0
    for bit in bits:
        out.append(bit)
        if bit == run_value:
            run += 1
        else:
            run_value, run = bit, 1
        if run == 5:
            out.append(1 - bit)
            run_value, run = 1 - bit, 1
    return out


def classic_frame_bits_exact(arbitration_id: int, ext: bool, rtr: bool, dlc: int,
                             data: bytes) -> int:
    """Stuffed SOF..CRC plus CRC delimiter, ACK 2, EOF 7, intermission 3."""
    return len(stuff(classic_frame(arbitration_id, ext, rtr, dlc, data))) + 13


def fd_region(arbitration_id: int, ext: bool, brs: bool, esi: bool, dlc: int,
              data: bytes) -> list[int]:
    bits = [0]
    if ext:
        bits += int_bits(arbitration_id >> 18, 11)
        bits += [1, 1]  # SRR, IDE
        bits += int_bits(arbitration_id & 0x3FFFF, 18)
    else:
        bits += int_bits(arbitration_id, 11)
    bits += [0]  # RRS
    if not ext:
        bits += [0]  # IDE
    bits += [1, 0, int(brs), int(esi)]  # FDF, res, BRS, ESI
    bits += int_bits(dlc, 4)
    for byte in data:
        bits += int_bits(byte, 8)
    return bits


def simulate_schedule(frames: list[tuple[int, int, int]]) -> list[tuple[int, int, int]]:
    """Non-preemptive priority schedule: frames (id, release_ns, c_ns) -> (id, start, end).

    At each idle instant, the lowest id among released frames starts; if none is released, the
    bus waits for the earliest release.
    """
    pending = sorted(frames, key=lambda f: (f[1], f[0]))
    out = []
    t = 0
    while pending:
        ready = [f for f in pending if f[1] <= t]
        if not ready:
            t = min(f[1] for f in pending)
            continue
        best = min(ready, key=lambda f: f[0])
        pending.remove(best)
        out.append((best[0], t, t + best[2]))
        t += best[2]
    return out


def fifo_schedule(ops: list[tuple], horizon_ns: int) -> list[tuple[int, str, int, int]]:
    """First come, first served, stepped one nanosecond at a time.

    ``ops`` in time order: ``(t, "send", node, ident, dur_ns)`` (dur_ns > 0) or
    ``(t, "flush", node)``, which discards the node's frames that have not started. At each
    instant: the frame on the bus completes, the operations of the instant apply, then an idle
    bus starts the first frame in line. Returns ``(ident, node, start_ns, end_ns)`` per frame.
    """
    queue: list[tuple] = []
    flight = None
    out = []
    i = 0
    for t in range(horizon_ns + 1):
        if flight is not None and flight[3] == t:
            out.append(flight)
            flight = None
        while i < len(ops) and ops[i][0] == t:
            op = ops[i]
            if op[1] == "send":
                queue.append((op[3], op[2], op[4]))
            else:
                queue = [f for f in queue if f[1] != op[2]]
            i += 1
        if flight is None and queue:
            ident, node, dur = queue.pop(0)
            flight = (ident, node, t, t + dur)
    return out


def bus_stats(records: list[tuple[int, int, int, int, bool]], window_ns: int, now_ns: int):
    """BusStats of finished frames ``(ident, queued, start, end, dropped)``, frame by frame:
    busy time split at every window edge, per-identifier counts and worst delays."""
    from rtemu.bus.stats import BusStats, IdStats

    busy: dict[int, int] = {}
    per_id: dict[int, list[int]] = {}
    worst_q = dropped_total = busy_ns = 0
    for ident, queued, start, end, dropped in records:
        busy_ns += end - start
        t = start
        while t < end:
            w = t // window_ns
            stop = min(end, (w + 1) * window_ns)
            busy[w] = busy.get(w, 0) + stop - t
            t = stop
        worst_q = max(worst_q, start - queued)
        rec = per_id.setdefault(ident, [0, 0, 0, 0])
        rec[0] += 1
        rec[1] += int(dropped)
        dropped_total += int(dropped)
        rec[2] = max(rec[2], start - queued)
        rec[3] = max(rec[3], end - queued)
    n_windows = max(busy, default=-1) + 1
    return BusStats(
        elapsed_ns=now_ns, frames=len(records), dropped=dropped_total, error_frames=0,
        busy_ns=busy_ns, load=busy_ns / now_ns if now_ns > 0 else 0.0, window_ns=window_ns,
        window_load=[busy.get(i, 0) / window_ns for i in range(n_windows)],
        worst_queuing_ns=worst_q, per_id={k: IdStats(*v) for k, v in sorted(per_id.items())})


def table_decode(plan, data: bytes) -> dict[str, float]:
    """The codec's fast decode path, signal table by signal table (``plan`` is a
    ``rtemu.bus._codegen._Plan``): the definition the unrolled ``plan.dec_fn`` must agree with."""
    import struct

    from rtemu.bus._codegen import _FLOAT, _IDENTITY

    word = int.from_bytes(data[: plan.length], "little")
    out = {}
    for sname, start, mask, sign, mode, scale, offset, fmt in plan.dec:
        raw = (word >> start) & mask
        if mode == _FLOAT:
            width = 4 if fmt == "<f" else 8
            out[sname] = struct.unpack(fmt, raw.to_bytes(width, "little"))[0] * scale + offset
            continue
        if raw & sign:
            raw -= sign << 1
        out[sname] = raw if mode == _IDENTITY else raw * scale + offset
    return out
