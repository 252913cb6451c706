"""Backplane (PC/AT ISA) transfer costs: the numbers the ``backplane`` bus timing model uses.

A bus profile is a TOML file in ``firmware_model/buses/``; every number has a source and a mark.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from firmware_model._profile import (
    Number,
    Reader,
    format_fraction,
    profile_path,
    read_toml,
    shipped_profiles,
)

__all__ = ["BackplaneCosts", "available_backplanes", "load_backplane"]


def available_backplanes() -> list[str]:
    """Return the names of the shipped bus profiles, sorted."""
    return shipped_profiles("buses")


@dataclass(frozen=True, slots=True)
class BackplaneCosts:
    """Transfer costs of one backplane, integer nanoseconds (rounded up).

    Attributes
    ----------
    name : str
        Profile name.
    word16_ns : int
        One 16-bit I/O transfer: ``(base_bclk + io16_wait_states) * bclk_ns``.
    byte_ns : int
        One 8-bit I/O transfer: ``(base_bclk + io8_wait_states) * bclk_ns``.
    frame_overhead_ns : int
        Per-frame handshake: ``frame_io16_cycles * word16_ns``.
    summary : str
        One-line description from the profile.
    path : Path
        The profile file.
    numbers : tuple of Number
        Every number read from the file, with its source and mark.
    """

    name: str
    word16_ns: int
    byte_ns: int
    frame_overhead_ns: int
    summary: str
    path: Path
    numbers: tuple[Number, ...]

    def describe(self) -> str:
        """Return a multi-line text naming the costs and the source of every number."""
        lines = [
            f"{self.name}: {self.summary}",
            f"  file: {self.path}",
            f"  word16 {self.word16_ns} ns, byte {self.byte_ns} ns, "
            f"frame overhead {self.frame_overhead_ns} ns (rounded up to whole ns)",
            "  numbers:",
        ]
        lines.extend("    " + n.describe() for n in self.numbers)
        return "\n".join(lines)


def load_backplane(name: str | Path = "pc-at") -> BackplaneCosts:
    """Load and validate a bus profile by shipped name or path.

    Parameters
    ----------
    name : str or Path
        ``"pc-at"`` (the default) or the path of a ``.toml`` bus profile.

    Returns
    -------
    BackplaneCosts

    Raises
    ------
    ProfileError
        Unknown name, unreadable file, or a missing or malformed field (names the file, the
        field and the problem).
    """
    path = profile_path(name, "buses", caller="load_backplane", what="bus profile")
    doc = read_toml(path)
    r = Reader(path)
    r.only_keys(doc, {"bus", "clock", "cost"}, "")
    bus = r.table(doc, "bus", "")
    r.only_keys(bus, {"name", "summary"}, "bus")
    clock = r.table(doc, "clock", "")
    r.only_keys(clock, {"bclk_ns"}, "clock")
    bclk = r.number(clock, "bclk_ns", "clock", positive=True).value
    cost = r.table(doc, "cost", "")
    keys = ("base_bclk", "io16_wait_states", "io8_wait_states", "frame_io16_cycles")
    r.only_keys(cost, set(keys), "cost")
    base, ws16, ws8, frame = (r.number(cost, k, "cost", integer=True).value for k in keys)
    if base < 1:
        raise r.fail("cost.base_bclk.value", f"expected an integer >= 1, found "
                                             f"{format_fraction(base)}")
    word16 = (base + ws16) * bclk
    return BackplaneCosts(
        name=r.string(bus, "name", "bus"),
        word16_ns=_ceil(word16),
        byte_ns=_ceil((base + ws8) * bclk),
        frame_overhead_ns=_ceil(frame * word16),
        summary=r.string(bus, "summary", "bus"),
        path=path,
        numbers=tuple(r.numbers),
    )


def _ceil(value: Fraction) -> int:
    return -(-value.numerator // value.denominator)
