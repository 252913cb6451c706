"""The key of a sweep point: a hash of its resolved scenario (what resume and caching go by)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

from rtemu.scenario import Scenario

#: Bump when a row's content for the same scenario changes meaning (new columns are fine).
ROW_SCHEMA = 1
#: Fields that name or describe a scenario without changing what it does.
_NAMING = ("name", "description", "path")


def scenario_key(scenario: Scenario) -> str:
    """A 16-hex-digit hash of everything that decides a run of ``scenario``.

    The validated scenario with its defaults filled in (so two files that say the same thing
    get the same key), without its name, description and file path; files it names (the DBC,
    a trajectory CSV) count by their content, not their path. Processor profiles count by name
    and clock.
    """
    d = {f.name: getattr(scenario, f.name) for f in dataclasses.fields(scenario)
         if f.name not in _NAMING}
    text = json.dumps({"schema": ROW_SCHEMA, "scenario": _plain(d)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Path):
        return {"file_sha256": _file_hash(str(value))}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float):
        return repr(value)  # exact: 0.1 and 0.1000000001 differ
    return value


@lru_cache(maxsize=64)
def _file_hash(path: str) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return f"unreadable:{path}"
