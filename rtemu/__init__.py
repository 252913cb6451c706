"""rtemu: a real-time controller emulator with a DSP cost model.

The emulated computer (an 80386 host and NEC uPD77230 DSP boards on a CAN or PC/AT bus) runs
adaptive PUMA 560 joint control cycle by cycle in integer-nanosecond emulated time.
"""

__version__ = "0.1.0"

from rtemu.errors import RtemuError

__all__ = ["RtemuError", "__version__"]
