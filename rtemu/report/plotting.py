"""The one place rtemu loads matplotlib (headless, on first use) and saves a figure."""

from __future__ import annotations

from pathlib import Path


def pyplot():
    """Return ``matplotlib.pyplot`` on the Agg backend; imported on first use only, so that
    importing any rtemu module never loads matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, *, dpi: int = 100) -> Path:
    """Lay out, write and close ``fig``; return ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path
