"""Worst-case response-time analysis of periodic frames on CAN and CAN FD (Davis, Burns, Bril,
Lukkien 2007, revised analysis with the busy period; recurrences in reference/hardware.md 4.3):
the per-frame view of ``rtemu bus rta``, every frame released at the same instant each period.
The control chains of a scenario come from the offset-aware analysis
(:mod:`rtemu.engine.analysis`), not from here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import can

from rtemu.bus.frame import FD_LENGTHS, phase_bits
from rtemu.errors import InputError

_MAX_ITER = 100_000


@dataclass(frozen=True, slots=True)
class RtaFrame:
    """One periodic message of a frame set.

    Attributes
    ----------
    name : str
        Label in the result table.
    arbitration_id : int
        Identifier (its priority: lower wins).
    n_bytes : int
        Payload length, 0..8 (a CAN FD length up to 64 with ``fd``).
    period_ns : int
        Minimum time between releases (> 0).
    jitter_ns : int
        Queuing jitter: latest queuing after the nominal release.
    deadline_ns : int, optional
        Deadline after the nominal release; the period when omitted.
    extended : bool
        29-bit identifier.
    fd : bool
        A CAN FD frame with bit-rate switching (data phase at the timing's data bit rate).
    """

    name: str
    arbitration_id: int
    n_bytes: int
    period_ns: int
    jitter_ns: int = 0
    deadline_ns: int | None = None
    extended: bool = False
    fd: bool = False


@dataclass(frozen=True, slots=True)
class RtaResult:
    """Analysis of one message. Times are ns; ``response_ns`` is None when unbounded.

    Attributes
    ----------
    frame : RtaFrame
        The input.
    c_ns : int
        Worst-case transmission time C_m (worst-case stuffing, intermission included).
    blocking_ns : int
        B_m, the longest lower-priority frame.
    queuing_ns : int or None
        Worst queuing delay w_m(q) - q·T_m of the worst instance.
    response_ns : int or None
        R_m = J_m + queuing + C_m; None when the higher-or-equal priority load is >= 1.
    deadline_ns : int
        D_m.
    instances : int
        Q_m, instances examined in the busy period (0 when unbounded).
    utilisation : float
        Σ C_k/T_k over higher-or-equal priority messages.
    schedulable : bool
        R_m <= D_m.
    """

    frame: RtaFrame
    c_ns: int
    blocking_ns: int
    queuing_ns: int | None
    response_ns: int | None
    deadline_ns: int
    instances: int
    utilisation: float
    schedulable: bool

    @property
    def unbounded(self) -> bool:
        """True when the response time grows without bound."""
        return self.response_ns is None


def _ceil_div(a: int, b: int) -> int:
    return -(-a // b)


def _check(frames: Sequence[RtaFrame]) -> None:
    seen: dict[tuple[int, bool], str] = {}
    for f in frames:
        if not isinstance(f, RtaFrame):
            raise InputError(f"frames: expected RtaFrame items, found {f!r}")
        if f.fd and f.n_bytes not in FD_LENGTHS:
            raise InputError(f"frames[{f.name}].n_bytes: a CAN FD frame carries one of "
                             f"{FD_LENGTHS} bytes, found {f.n_bytes}")
        if not f.fd and not 0 <= f.n_bytes <= 8:
            raise InputError(f"frames[{f.name}].n_bytes: classic CAN carries 0..8 bytes, "
                             f"found {f.n_bytes}")
        if f.period_ns <= 0:
            raise InputError(f"frames[{f.name}].period_ns: expected > 0, found {f.period_ns}")
        if f.jitter_ns < 0:
            raise InputError(f"frames[{f.name}].jitter_ns: expected >= 0, found {f.jitter_ns}")
        if f.deadline_ns is not None and f.deadline_ns <= 0:
            raise InputError(f"frames[{f.name}].deadline_ns: expected > 0, found {f.deadline_ns}")
        key = (f.arbitration_id, f.extended)
        if key in seen:
            raise InputError(f"frames: {f.name} and {seen[key]} share identifier "
                             f"0x{f.arbitration_id:X}; CAN identifiers must be unique")
        seen[key] = f.name


def worst_case_ns(frame: RtaFrame, timing: object) -> int:
    """C_m of ``frame``: worst-case stuffing at the timing model's bit rates (an FD frame's
    data phase at ``timing.data_bit_ns``)."""
    msg = can.Message(arbitration_id=frame.arbitration_id, is_extended_id=frame.extended,
                      is_fd=frame.fd, bitrate_switch=frame.fd, data=bytes(frame.n_bytes))
    arb, data = phase_bits(msg, "worst")
    if data and not hasattr(timing, "data_bit_ns"):
        raise InputError(f"frames[{frame.name}]: a CAN FD frame needs a CAN FD timing "
                         f"(CanFdTiming), found {timing!r}")
    return _ceil_ns(arb * timing.bit_ns + data * getattr(timing, "data_bit_ns", 0.0))


def _ceil_ns(ns: float) -> int:
    import math

    return math.ceil(round(ns, 6))


def utilisation(frames: Sequence[RtaFrame], timing: object) -> float:
    """Σ C_m / T_m over the frame set."""
    _check(frames)
    return float(sum(Fraction(worst_case_ns(f, timing), f.period_ns) for f in frames))


def response_times(frames: Sequence[RtaFrame], timing: object) -> list[RtaResult]:
    """Worst-case response time of every message of a periodic frame set on CAN (FD).

    Parameters
    ----------
    frames : sequence of RtaFrame
        The frame set (unique identifiers).
    timing : CanTiming or CanFdTiming
        Gives the bit times; C_m always uses worst-case stuffing whatever ``timing.stuffing``.

    Returns
    -------
    list of RtaResult
        In priority order (highest first).
    """
    if not hasattr(timing, "bit_ns"):
        raise InputError(f"timing: response-time analysis needs classic CAN or CAN FD "
                         f"(CanTiming, CanFdTiming), found {timing!r}")
    _check(frames)
    from rtemu.bus.medium import _arbitration_key

    def key(f: RtaFrame) -> int:
        return _arbitration_key(can.Message(arbitration_id=f.arbitration_id,
                                            is_extended_id=f.extended))

    order = sorted(frames, key=key)
    cost = [worst_case_ns(f, timing) for f in order]
    return analyse(order, cost, _ceil_ns(timing.bit_ns))


def analyse(order: Sequence[RtaFrame], cost: Sequence[int], tau_ns: int) -> list[RtaResult]:
    """The recurrences themselves, for frames already in priority order with given C_m.

    Parameters
    ----------
    order : sequence of RtaFrame
        Highest priority first.
    cost : sequence of int
        C_m of each frame (ns).
    tau_ns : int
        The bit time (ns).
    """
    results = []
    for m, fm in enumerate(order):
        c_m, t_m, j_m = cost[m], fm.period_ns, fm.jitter_ns
        d_m = fm.deadline_ns if fm.deadline_ns is not None else t_m
        b_m = max(cost[m + 1 :], default=0)
        hep = range(m + 1)
        u = sum(Fraction(cost[k], order[k].period_ns) for k in hep)
        if u >= 1:
            results.append(RtaResult(fm, c_m, b_m, None, None, d_m, 0, float(u), False))
            continue
        # Busy period: t = B + sum_hep ceil((t + J_k)/T_k) C_k, from t = C_m.
        t = c_m
        for _ in range(_MAX_ITER):
            nxt = b_m + sum(_ceil_div(t + order[k].jitter_ns, order[k].period_ns) * cost[k]
                            for k in hep)
            if nxt == t:
                break
            t = nxt
        q_count = _ceil_div(t + j_m, t_m)
        worst_r, worst_w = -1, 0
        for q in range(q_count):
            w = b_m + q * c_m
            for _ in range(_MAX_ITER):
                nxt = b_m + q * c_m + sum(
                    _ceil_div(w + order[k].jitter_ns + tau_ns, order[k].period_ns) * cost[k]
                    for k in range(m)
                )
                if nxt == w:
                    break
                w = nxt
            r = j_m + w - q * t_m + c_m
            if r > worst_r:
                worst_r, worst_w = r, w - q * t_m
        results.append(RtaResult(fm, c_m, b_m, worst_w, worst_r, d_m, q_count, float(u),
                                 worst_r <= d_m))
    return results
