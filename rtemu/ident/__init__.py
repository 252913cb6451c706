"""Identification of single-joint models: structures, the compiled RLS kernel, op counts.

The compiled kernels live in :mod:`rtemu.ident.kernel` (``_rls_update``, ``_push_input``) and
are imported on first use, so importing this package does not compile anything.
"""

from firmware_model.ops import OpCount
from rtemu.ident.counts import ops_per_update
from rtemu.ident.rls import IdentResult, Rls, identify, min_samples, regressors
from rtemu.ident.structures import KINDS, Structure, make_structure

__all__ = [
    "KINDS",
    "IdentResult",
    "OpCount",
    "Rls",
    "Structure",
    "identify",
    "make_structure",
    "min_samples",
    "ops_per_update",
    "regressors",
]
