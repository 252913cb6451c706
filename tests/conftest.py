"""Shared test fixtures."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

#: True in the subprocess :func:`run_nojit` starts (the JIT off)
NOJIT = os.environ.get("NUMBA_DISABLE_JIT") == "1"


def run_nojit(test_file: str) -> subprocess.CompletedProcess:
    """Run the tests marked `nojit` of ``test_file`` in a subprocess with NUMBA_DISABLE_JIT=1,
    so the compiled kernels run as plain Python (tracebacks and coverage reach their bodies)."""
    return subprocess.run(
        [sys.executable, "-m", "pytest", test_file, "-q", "-m", "nojit", "-p", "no:cacheprovider",
         "--rootdir", str(Path(__file__).parent.parent)],
        env={**os.environ, "NUMBA_DISABLE_JIT": "1"}, capture_output=True, text=True,
        timeout=300,
    )


def nojit_python(code: str) -> str:
    """Run ``code`` in a fresh interpreter with NUMBA_DISABLE_JIT=1 (the kernels as plain
    Python) from the project root; return what it printed."""
    return subprocess.run(
        [sys.executable, "-c", code], env={**os.environ, "NUMBA_DISABLE_JIT": "1"},
        cwd=Path(__file__).parent.parent, capture_output=True, text=True, check=True,
        timeout=300,
    ).stdout


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: every random test is reproducible."""
    return np.random.default_rng(20261213)


def leaked_buses(virtual_before: frozenset[object] = frozenset()) -> list[str]:
    """Describe every rtemu medium still open (closing it, so one leak does not cascade into
    later tests) and every python-can virtual channel opened since ``virtual_before``."""
    leaks = []
    medium_mod = sys.modules.get("rtemu.bus.medium")
    if medium_mod is not None:
        for medium in medium_mod.open_media():
            leaks.append(f"rtemu medium {medium.channel!r} (nodes {medium.nodes})")
            medium.close()
    virtual = sys.modules.get("can.interfaces.virtual")
    if virtual is not None:
        with virtual.channels_lock:
            new = [c for c in virtual.channels if c not in virtual_before]
        leaks.extend(f"python-can virtual channel {channel!r}" for channel in new)
    return leaks


@pytest.fixture(autouse=True)
def _no_leaked_buses() -> Iterator[None]:
    """Fail any test that leaves a bus open (rtemu media, python-can virtual channels)."""
    virtual = sys.modules.get("can.interfaces.virtual")
    before = frozenset(virtual.channels) if virtual is not None else frozenset()
    yield
    leaks = leaked_buses(before)
    if leaks:
        pytest.fail("test leaked buses: " + "; ".join(leaks))
