"""Shared test fixtures."""

from __future__ import annotations

import sys
from collections.abc import Iterator

import numpy as np
import pytest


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
