"""rtemu._numba: cached kernels are dropped when any kernel source changes."""

from __future__ import annotations

from pathlib import Path

from rtemu._numba import _drop_stale_caches, kernel_sources_digest


def _tree(tmp_path: Path) -> tuple[Path, Path, Path]:
    (tmp_path / "sub" / "__pycache__").mkdir(parents=True)
    kernel = tmp_path / "sub" / "kern.py"
    kernel.write_text("from rtemu._numba import njit\n")
    (tmp_path / "plain.py").write_text("x = 1\n")
    cached = tmp_path / "sub" / "__pycache__" / "caller.f-1.py311.nbi"
    cached.write_text("index")
    return kernel, tmp_path / "plain.py", cached


def test_caches_survive_while_sources_are_unchanged(tmp_path: Path) -> None:
    _, plain, cached = _tree(tmp_path)
    _drop_stale_caches(tmp_path)  # first sight: no stamp yet, so caches are dropped
    assert not cached.exists()
    cached.write_text("index")
    _drop_stale_caches(tmp_path)
    assert cached.exists()
    plain.write_text("x = 2\n")  # not a kernel source: caches stay
    _drop_stale_caches(tmp_path)
    assert cached.exists()


def test_a_changed_kernel_source_drops_every_cache(tmp_path: Path) -> None:
    kernel, _, cached = _tree(tmp_path)
    _drop_stale_caches(tmp_path)
    cached.write_text("index")
    before = kernel_sources_digest(tmp_path)
    kernel.write_text("from rtemu._numba import njit\n# changed\n")
    assert kernel_sources_digest(tmp_path) != before
    _drop_stale_caches(tmp_path)
    assert not cached.exists()
    assert (tmp_path / "__pycache__" / "numba-kernels.sha256").read_text() == kernel_sources_digest(
        tmp_path
    )
