"""What the fuzz tests share: a TOML writer for generated trees, the count of distinct inputs
each fuzzer tried, and the check that an error is one clear line.

``RTEMU_FUZZ_EXAMPLES`` scales every fuzzer's example count (default: the bounded counts of
the default test run); ``RTEMU_FUZZ_LOG`` names a file that each fuzzer appends its counts to.
"""

from __future__ import annotations

import hashlib
import os
from collections import Counter
from pathlib import Path

from hypothesis import HealthCheck, settings

from rtemu.sweep._toml import inline

#: the default run's examples are scaled by this (RTEMU_FUZZ_EXAMPLES=10 for a long session)
SCALE = float(os.environ.get("RTEMU_FUZZ_EXAMPLES", "1"))


def fuzz_settings(examples: int) -> settings:
    """Bounded, reproducible settings: a fixed example count, derandomized (the same inputs
    every default run; ``RTEMU_FUZZ_RANDOM=1`` for fresh ones), no deadline per example."""
    return settings(max_examples=max(1, int(examples * SCALE)), deadline=None, database=None,
                    derandomize=not os.environ.get("RTEMU_FUZZ_RANDOM"),
                    suppress_health_check=list(HealthCheck))


class Tally:
    """Distinct inputs a fuzzer tried and how each ended."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.seen: set[str] = set()
        self.outcomes: Counter[str] = Counter()

    def input(self, *parts: object) -> None:
        h = hashlib.sha256()
        for p in parts:
            h.update(p if isinstance(p, bytes) else repr(p).encode("utf-8", "replace"))
            h.update(b"\0")
        self.seen.add(h.hexdigest())

    def outcome(self, what: str) -> None:
        self.outcomes[what] += 1

    def report(self) -> str:
        line = (f"FUZZ {self.name}: {len(self.seen)} distinct inputs; "
                + ", ".join(f"{k} {v}" for k, v in sorted(self.outcomes.items())))
        print(line)
        log = os.environ.get("RTEMU_FUZZ_LOG")
        if log:
            with open(log, "a", encoding="utf-8") as f:
                f.write(line + "\n")
        return line


def one_line_error(text: str, *, prefix: str) -> str:
    """The one error line of ``text`` (stderr of a failed command), or an AssertionError."""
    lines = [ln for ln in text.strip().splitlines() if not ln.startswith("rtemu: note:")]
    assert len(lines) == 1, f"expected one error line, found {len(lines)}: {text!r}"
    assert "Traceback" not in text and lines[0].startswith(prefix), text
    return lines[0]


# --- TOML ------------------------------------------------------------------------------------

#: A TOML document for a tree: top-level keys, each value inline (the sweep's writer).
toml_text = inline


def write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path
