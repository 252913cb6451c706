"""All Numba options in one place: every compiled kernel in rtemu is decorated with `njit`.

`cache=True` keeps the cold start of `rtemu run` short; `fastmath` stays off so results are
bit-identical across runs; the numpy error model skips Python's zero-division checks.

Numba keys a cached kernel on its own source file only, so a cached caller in one module
keeps a stale copy of a kernel it inlined from another module after that module changes
(the engine's board kernel calls the ident and control kernels). On first import this module
therefore hashes every rtemu source that defines kernels and, when the hash differs from the
one stamped beside the caches, deletes rtemu's cache files, so every kernel recompiles once.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numba

NJIT_OPTIONS = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}

_STAMP = "numba-kernels.sha256"


def kernel_sources_digest(root: Path | None = None) -> str:
    """Return a SHA-256 over every rtemu source file that mentions ``njit``."""
    root = Path(__file__).resolve().parent if root is None else root
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        data = path.read_bytes()
        if b"njit" in data:
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(data)
    return digest.hexdigest()


def _drop_stale_caches(root: Path) -> None:
    stamp = root / "__pycache__" / _STAMP
    try:
        digest = kernel_sources_digest(root)
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for cached in root.rglob("*.nb[ic]"):
            cached.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        # A read-only install: numba then caches under the user's cache directory, and an
        # installed tree changes only as a whole (every file's stamp changes with it).
        return


_drop_stale_caches(Path(__file__).resolve().parent)


def njit(*args, **kwargs):
    """`numba.njit` with rtemu's options; usable bare (``@njit``) or with extra options."""
    options = {**NJIT_OPTIONS, **kwargs}
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return numba.njit(**options)(args[0])
    return numba.njit(*args, **options)
