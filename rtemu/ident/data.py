"""Input/output data files for identification: CSV with columns u,y or u1,y1,u2,y2,...."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

from rtemu.errors import DataFileError

_COLUMN = re.compile(r"^([uy])(\d*)$")


def read_io_csv(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read joint input/output pairs from a CSV file with a header row.

    The header holds ``u`` and ``y`` (one joint) or ``u1, y1, u2, y2, ...`` (one pair per
    joint); other columns (a time column, say) are ignored.

    Returns
    -------
    dict
        ``{joint label: (u, y)}`` in joint order; the label is ``""`` for plain ``u, y``
        columns, else the joint number as text (``"1"``, ``"2"``, ...).

    Raises
    ------
    DataFileError
        Missing or unreadable file, no u/y column pair, a pair with one column missing, a
        cell that is not a finite number. The message names the file, column and row.
    """
    path = Path(path)
    try:
        with path.open(newline="") as handle:
            rows = list(csv.reader(handle))
    except OSError as exc:
        raise DataFileError(f"{path}: cannot read the data file ({exc.strerror})") from None
    if not rows:
        raise DataFileError(f"{path}: expected a header row with columns u,y or u1,y1,...; "
                            "the file is empty")
    header = [h.strip().lower() for h in rows[0]]
    found: dict[str, dict[str, int]] = {}
    for index, name in enumerate(header):
        match = _COLUMN.match(name)
        if match:
            found.setdefault(match.group(2), {})[match.group(1)] = index
    if not found:
        raise DataFileError(
            f"{path}: expected columns u,y or u1,y1,u2,y2,..., found {', '.join(header)}"
        )
    for label, pair in found.items():
        missing = {"u", "y"} - set(pair)
        if missing:
            raise DataFileError(
                f"{path}: column {missing.pop()}{label} is missing"
                f" (found {', '.join(header)})"
            )
    data = rows[1:]
    if not data:
        raise DataFileError(f"{path}: expected data rows after the header, found none")
    out = {}
    for label in sorted(found, key=lambda s: int(s) if s else 0):
        pair = found[label]
        out[label] = (
            _column(path, data, pair["u"], f"u{label}"),
            _column(path, data, pair["y"], f"y{label}"),
        )
    return out


def _column(path: Path, rows: list[list[str]], index: int, name: str) -> np.ndarray:
    values = np.empty(len(rows))
    for n, row in enumerate(rows):
        line = n + 2  # 1-based, after the header
        try:
            value = float(row[index])
        except (IndexError, ValueError):
            cell = row[index] if index < len(row) else "<missing>"
            raise DataFileError(
                f"{path}: line {line}, column {name}: expected a number, found {cell!r}"
            ) from None
        if not math.isfinite(value):
            raise DataFileError(
                f"{path}: line {line}, column {name}: expected a finite number, found {value}"
            )
        values[n] = value
    return values
