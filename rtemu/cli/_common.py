"""Helpers shared by subcommand modules (argument types, table printing)."""

from __future__ import annotations

import argparse
import math

from rtemu.report.text import format_table  # the subcommands' tables, from the report layer

__all__ = ["format_table", "nonnegative_int", "positive_float"]


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):  # inf: a live factor or duration of NaN
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value
