"""firmware_model: what runs on the target processors and what it costs there.

This package never imports rtemu. Its input is an :class:`OpCount`; its output is integer
nanoseconds of target time.
"""

from firmware_model._profile import ProfileError
from firmware_model.backplane import BackplaneCosts, available_backplanes, load_backplane
from firmware_model.cost import ProcessorModel, available_processors, load_processor
from firmware_model.ops import N_OP_KINDS, OP_KINDS, OpCount, new_counter

__all__ = [
    "N_OP_KINDS",
    "OP_KINDS",
    "BackplaneCosts",
    "OpCount",
    "ProcessorModel",
    "ProfileError",
    "available_backplanes",
    "available_processors",
    "load_backplane",
    "load_processor",
    "new_counter",
]
