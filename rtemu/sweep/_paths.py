"""Key paths and merges over raw scenario TOML: ``a.b``, ``board[*].x``, ``board[0].x``, deep
merges of partial scenarios, and which axis a reader's error key belongs to."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any

from rtemu.errors import ScenarioError

_SEGMENT = re.compile(r"^([A-Za-z0-9_-]+)(?:\[(\*|\d+)\])?$")
#: Scenario keys holding file paths, relative to the file that wrote them.
_PATH_KEYS = (("bus", "dbc"), ("plant", "trajectory_file"))



def text(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def quote(axis: str) -> str:
    return f'"{axis}"' if not re.fullmatch(r"[A-Za-z0-9_-]+", axis) else axis


def segments(axis: str, where: str, path: Path) -> list[tuple[str, str | None]]:
    parts = axis.split(".")
    out = []
    for part in parts:
        m = _SEGMENT.match(part)
        if m is None:
            raise ScenarioError(f"{path}: {where}: expected a key path into the scenario "
                                f"(host.clock_mhz, board[*].processor, board[0].joints) or a "
                                f"variant axis, found {axis!r}")
        out.append((m.group(1), m.group(2)))
    return out


def set_path(raw: dict, segments: list[tuple[str, str | None]], value: Any) -> None:
    """Set a key path in raw TOML; ``name[*]`` sets it in every table of an array."""
    (name, index), rest = segments[0], segments[1:]
    done = ".".join(f"{n}[{i}]" if i else n for n, i in segments[:1])
    if index is None:
        if not rest:
            raw[name] = value
            return
        sub = raw.setdefault(name, {})
        if not isinstance(sub, dict):
            raise ScenarioError(f"{done}: expected a table to set {_join(rest)} in, found "
                                f"{sub!r}")
        set_path(sub, rest, value)
        return
    items = raw.get(name, [])
    if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
        raise ScenarioError(f"{name}: expected an array of tables, found {items!r}")
    targets = items if index == "*" else None
    if targets is None:
        k = int(index)
        if k >= len(items):
            raise ScenarioError(f"{name}[{k}]: expected an existing entry (this point has "
                                f"{len(items)}), found none")
        targets = [items[k]]
    for i, t in enumerate(targets):
        if rest:
            set_path(t, rest, copy.deepcopy(value))
        else:
            items[i if index == "*" else int(index)] = copy.deepcopy(value)


def _join(segments: list[tuple[str, str | None]]) -> str:
    return ".".join(f"{n}[{i}]" if i else n for n, i in segments)


def merge(raw: dict, partial: dict) -> None:
    """Deep-merge ``partial`` over ``raw``: tables merge, anything else (arrays too) replaces."""
    for k, v in partial.items():
        if isinstance(v, dict) and isinstance(raw.get(k), dict):
            merge(raw[k], v)
        else:
            raw[k] = v


def absolute_paths(raw: dict, anchor: Path) -> dict:
    """Relative file keys resolved from the file that wrote them, so merged points keep them."""
    for table, key in _PATH_KEYS:
        t = raw.get(table)
        if isinstance(t, dict) and isinstance(t.get(key), str):
            t[key] = str((anchor / t[key]).resolve())
    return raw


def _touched(value: Any, prefix: str) -> list[str]:
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in _touched(v, f"{prefix}.{k}" if prefix
                                                               else k)]
    return [prefix]


def blame(key: str, values: dict, variants: dict) -> str | None:
    """The axis whose key path the reader's error names (None: the combination)."""
    norm = re.sub(r"\[\d+\]", "[*]", key)

    def hits(path: str) -> bool:
        p = re.sub(r"\[\d+\]", "[*]", path)
        return any(a == b or a.startswith(b + ".") or a.startswith(b + "[")
                   for a, b in ((norm, p), (p, norm)))

    for axis in values:
        if axis not in variants and hits(axis):
            return axis
    for axis, value in values.items():
        if axis in variants and any(hits(p) for p in _touched(variants[axis][value], "")):
            return axis
    return None
