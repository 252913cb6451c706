"""The plant's own trace of a live plant run (plant_trace.csv): reading it and its picture,
joint positions, velocities and applied voltages per cycle with the watchdog's brakes marked."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rtemu.errors import DataFileError
from rtemu.report.plotting import pyplot, save_figure

PLANT_TRACE = "plant_trace.csv"


def read_plant_trace(path: Path) -> dict[str, np.ndarray]:
    """Columns of plant_trace.csv by name (``t_s``, ``cycle``, ``q<j>``, ``qd<j>``, ``v<j>``,
    ``braked``); a last line cut short by a kill is left out."""
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as exc:
        raise DataFileError(f"{path}: cannot be read: {exc}") from None
    if not lines:
        raise DataFileError(f"{path}: empty; expected a header row t_s,cycle,q1,...")
    head = lines[0].split(",")
    rows = [r.split(",") for r in lines[1:]]
    rows = [r for r in rows if len(r) == len(head)]
    try:
        data = np.array(rows, dtype=np.float64).reshape(len(rows), len(head))
    except ValueError as exc:
        raise DataFileError(f"{path}: expected numbers in every column: {exc}") from None
    return {name: data[:, i] for i, name in enumerate(head)}


def plot_plant_trace(path: Path, out: Path) -> Path:
    """q, qd and the applied voltage per active joint over time; braked spans shaded."""
    cols = read_plant_trace(path)
    joints = [int(n[1:]) for n in cols if n.startswith("q") and n[1:].isdigit()]
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    t = cols["t_s"]
    braked = cols["braked"].astype(np.int64)
    for j in joints:
        for ax, key in zip(axes, ("q", "qd", "v"), strict=True):
            ax.plot(t, cols[f"{key}{j}"], lw=1, label=f"joint {j}")
        on = (braked >> (j - 1)) & 1
        if on.any():
            axes[0].fill_between(t, 0, 1, where=on.astype(bool), alpha=0.12, step="post",
                                 transform=axes[0].get_xaxis_transform(), color="tab:red",
                                 label=f"joint {j} braked (watchdog)")
    for ax, label in zip(axes, ("position q (rad)", "velocity qd (rad/s)",
                                "applied voltage (V)"), strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=2, loc="best")
    axes[-1].set_xlabel("time since the plant started (s)")
    axes[0].set_title("The plant's own trace, per sampling cycle")
    return save_figure(fig, out)
