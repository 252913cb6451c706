"""All Numba options in one place: every compiled kernel in rtemu is decorated with `njit`.

`cache=True` keeps the cold start of `rtemu run` short; `fastmath` stays off so results are
bit-identical across runs; the numpy error model skips Python's zero-division checks.
"""

from __future__ import annotations

import numba

NJIT_OPTIONS = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


def njit(*args, **kwargs):
    """`numba.njit` with rtemu's options; usable bare (``@njit``) or with extra options."""
    options = {**NJIT_OPTIONS, **kwargs}
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return numba.njit(**options)(args[0])
    return numba.njit(*args, **options)
