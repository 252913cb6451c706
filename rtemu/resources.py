"""Where the shipped data lives: scenarios and the frame database, installed or in a checkout."""

from __future__ import annotations

from pathlib import Path


def scenario_dir() -> Path:
    """Return the directory of the shipped scenarios and ``rtemu.dbc``.

    A wheel installs them as ``rtemu/scenarios``; in a source checkout (editable install)
    they are the repository's top-level ``scenarios/`` directory.
    """
    here = Path(__file__).resolve().parent
    installed = here / "scenarios"
    if installed.is_dir():
        return installed
    return here.parent / "scenarios"


def dbc_path() -> Path:
    """Return the path of the shipped frame database ``rtemu.dbc``."""
    return scenario_dir() / "rtemu.dbc"
