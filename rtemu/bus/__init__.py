"""CAN bus of the emulated computer: frame timing, the arbitrating medium (python-can interface
``rtemu``), response-time analysis, logs, mirrors and the DBC codec.

Submodules import lazily on attribute access, so ``import rtemu.bus`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "frame_bits": "frame",
    "frame_phase_bits": "frame",
    "PhaseBits": "frame",
    "STUFFING_MODES": "frame",
    "CanTiming": "timing",
    "CanFdTiming": "timing",
    "BackplaneTiming": "timing",
    "IdealTiming": "timing",
    "make_timing": "timing",
    "Medium": "medium",
    "Delivery": "medium",
    "get_medium": "medium",
    "RtemuBus": "node",
    "BusStats": "stats",
    "IdStats": "stats",
    "RtaFrame": "rta",
    "RtaResult": "rta",
    "response_times": "rta",
    "utilisation": "rta",
    "FrameCodec": "codec",
    "load_dbc": "codec",
    "FrameLog": "log",
    "Mirror": "mirror",
    "layout_frames": "layouts",
    "chain_bounds": "layouts",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'rtemu.bus' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"rtemu.bus.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
