"""Slow reference for firmware_model: evaluate a processor profile's cost straight from its TOML.

Reads the raw file on every call, sums the parts with exact fractions, applies the issue rule
as written in the profile, and rounds up at the end. No precomputation, no shared code with
firmware_model.cost.
"""

from __future__ import annotations

import math
import tomllib
from fractions import Fraction
from pathlib import Path


def _value(entry: dict) -> Fraction:
    raw = entry["value"]
    return Fraction(raw) if isinstance(raw, int) else Fraction(str(raw))


def _cost(entry: dict) -> Fraction:
    if "value" in entry:
        return _value(entry)
    total = Fraction(0)
    for name, part in entry.items():
        if name == "per_iteration":
            continue
        if name == "iterations":
            total += _value(part) * _value(entry["per_iteration"])
        else:
            total += _value(part)
    return total


def _scale(doc: dict, clock_mhz: float | None) -> Fraction:
    clock = doc["clock"]
    if "cycle_ns" in clock:
        cycle = _value(clock["cycle_ns"])
    else:
        mhz = _value(clock["mhz"]) if clock_mhz is None else Fraction(str(clock_mhz))
        cycle = Fraction(1000) / mhz
    return cycle if doc["cost"]["unit"] == "cycles" else Fraction(1)


def cost_ns(path: Path, counts: dict[str, int], clock_mhz: float | None = None) -> int:
    """Reference cost of one job with ``counts`` ({kind: n}) on the profile at ``path``."""
    doc = tomllib.loads(Path(path).read_text())
    cost = doc["cost"]
    c = {k: _cost(cost[k]) for k in ("job", "mul", "add", "div", "sqrt", "cmp")}
    n = {k: counts.get(k, 0) for k in ("mul", "add", "div", "sqrt", "cmp")}
    if cost["issue"] == "paired":
        slot = max(n["mul"] * c["mul"], n["add"] * c["add"])
        unpaired = cost["unpaired"]
        slot += n["mul"] * _cost(unpaired["mul"]) + n["add"] * _cost(unpaired["add"])
    else:
        slot = n["mul"] * c["mul"] + n["add"] * c["add"]
    cycles = c["job"] + slot + n["div"] * c["div"] + n["sqrt"] * c["sqrt"] + n["cmp"] * c["cmp"]
    return math.ceil(cycles * _scale(doc, clock_mhz))


def frame_ns(path: Path, n_bytes: int, clock_mhz: float | None = None) -> int:
    """Reference CPU cost of moving one frame of ``n_bytes`` on the profile at ``path``."""
    doc = tomllib.loads(Path(path).read_text())
    frame = doc["frame"]
    words = math.ceil(n_bytes / _value(frame["word_bytes"])) + _value(frame["header_words"])
    cycles = _cost(frame["per_frame"]) + words * _cost(frame["per_word"])
    return math.ceil(cycles * _scale(doc, clock_mhz))


def sourced_paths(path: Path) -> list[str]:
    """Dotted paths of every {value, source, mark} number in the raw file."""
    doc = tomllib.loads(Path(path).read_text())
    found: list[str] = []

    def walk(node: dict, prefix: str) -> None:
        for key, value in node.items():
            full = f"{prefix}.{key}" if prefix else key
            if isinstance(value, dict) and "value" in value:
                found.append(full)
            elif isinstance(value, dict) and "values" in value:
                found.extend(f"{full}[{i}]" for i in range(len(value["values"])))
            elif isinstance(value, dict):
                walk(value, full)

    walk(doc, "")
    return found
