"""The budget map: worst sampling-to-voltage chain over the deadline across two sweep axes.

One figure for one question (does it fit?): a colour field centred on the deadline, a circle
for cells that meet in every point and a cross for cells that miss in any (shape as well as
colour), the ratio written in each cell, optional column and row facets, every other axis
reduced to its worst value (and the caption says which).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

#: Axis labels with units for the keys a sweep commonly varies (a sweep's [labels] win).
LABELS = {
    "identification.structure": "model structure",
    "identification.na": "model order na",
    "identification.m": "nonlinearity order m",
    "host.clock_mhz": "80386 host clock (MHz)",
    "host.processor": "host processor profile",
    "board[*].processor": "DSP board processor profile",
    "bus.timing": "bus timing model",
    "bus.bitrate": "bus bitrate (bit/s)",
    "period_us": "sampling period (µs)",
    "deadline_us": "deadline (µs)",
    "overrun": "overrun policy",
    "control.law": "control law",
}
_MAX_SHOWN = 3.0  # ratios above this share the top colour (the bar says so)


def axis_label(axis: str, labels: dict[str, str]) -> str:
    """The label of ``axis``: the sweep's, a known key's, or the axis name."""
    return labels.get(axis) or LABELS.get(axis) or axis


def _show(v: Any) -> str:
    if isinstance(v, float) and v.is_integer():
        return f"{v:g}"
    return str(v) if not isinstance(v, (list, dict)) else json.dumps(v)


def _order(rows: list[dict], axis: str | None) -> list[str]:
    seen: dict[str, None] = {}
    if axis is None:
        return [""]
    for r in rows:
        seen.setdefault(_show(r.get(axis)), None)
    return list(seen)


def _cells(rows: list[dict], axes: list[str | None]) -> dict[tuple, dict]:
    """Per (x, y, column, row) value: the worst ratio, the status and the point count."""
    cells: dict[tuple, dict] = {}
    for r in rows:
        k = tuple("" if a is None else _show(r.get(a)) for a in axes)
        c = cells.setdefault(k, {"ratio": 0.0, "misses": 0, "meets": 0, "none": 0, "n": 0})
        c["n"] += 1
        verdict = r.get("verdict")
        if verdict == "meets":
            c["meets"] += 1
        elif verdict == "misses":
            c["misses"] += 1
        else:
            c["none"] += 1
            continue
        ratio = r.get("chain_ratio")
        # a miss with no chain at all (unbounded, or no voltage ever arrived) is the worst
        ratio = math.inf if ratio is None and verdict == "misses" else ratio
        if ratio is not None:
            c["ratio"] = max(c["ratio"], ratio)
    return cells


def draw_budget_map(rows: list[dict[str, Any]], manifest: dict[str, Any], map_axes: list[str],
                    path: str | Path) -> Path:
    """Draw the map of ``rows`` (a sweep's) to ``path`` (PNG); return the path.

    Parameters
    ----------
    rows : list of dict
        results.jsonl rows.
    manifest : dict
        sweep.json (axes, labels, mode, deadline, name).
    map_axes : list of str
        x, y[, column facet[, row facet]].
    path : path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.lines import Line2D

    labels = manifest.get("labels", {})
    axes4: list[str | None] = [*map_axes, None, None, None][:4]
    if axes4[1] is None:
        axes4[1] = None
    xa, ya, ca, ra = axes4
    xs, ys, cs, rs = (_order(rows, a) for a in axes4)
    cells = _cells(rows, axes4)
    finite = [c["ratio"] for c in cells.values() if math.isfinite(c["ratio"])]
    top = min(_MAX_SHOWN, max([1.5, *finite]))
    norm = TwoSlopeNorm(vmin=0.0, vcenter=1.0, vmax=top)
    cmap = plt.get_cmap("RdYlBu_r")
    w = max(3.2, 0.95 * len(xs) + 1.6)
    h = max(2.6, 0.62 * len(ys) + 1.4)
    size = (max(7.5, w * len(cs) + 2.4), h * len(rs) + 1.8)
    fig, grid = plt.subplots(len(rs), len(cs), figsize=size,
                             squeeze=False, sharex=True, sharey=True, layout="constrained")
    image = None
    for ri, rv in enumerate(rs):
        for ci, cv in enumerate(cs):
            ax = grid[ri][ci]
            field = [[math.nan] * len(xs) for _ in ys]
            for yi, yv in enumerate(ys):
                for xi, xv in enumerate(xs):
                    c = cells.get((xv, yv if ya else "", cv, rv))
                    if c is None:
                        ax.text(xi, yi, "–", ha="center", va="center", color="0.5")
                        continue
                    ratio = c["ratio"]
                    if c["meets"] + c["misses"] == 0:
                        ax.add_patch(plt.Rectangle((xi - 0.5, yi - 0.5), 1, 1, fill=False,
                                                   hatch="///", color="0.6", lw=0))
                        ax.text(xi, yi, "no\nverdict", ha="center", va="center", fontsize=7)
                        continue
                    field[yi][xi] = min(ratio, top)
                    shade = cmap(norm(min(ratio, top)))
                    ink = "white" if (0.299 * shade[0] + 0.587 * shade[1]
                                      + 0.114 * shade[2]) < 0.5 else "black"
                    marker = "X" if c["misses"] else "o"
                    ax.plot(xi - 0.2, yi, marker=marker, ms=8 if marker == "X" else 7,
                            mfc=ink if marker == "X" else "none", mec=ink, mew=1.5)
                    # the number is exact even where the colour saturates
                    text = ("∞" if math.isinf(ratio) else f"{ratio:.2f}" if ratio < 10
                            else f"{ratio:.0f}")
                    if c["none"]:
                        text += f"\n{c['none']} err"
                    ax.text(xi - 0.08, yi, text, ha="left", va="center", fontsize=9,
                            color=ink)
            image = ax.imshow(field, cmap=cmap, norm=norm, aspect="auto",
                              extent=(-0.5, len(xs) - 0.5, len(ys) - 0.5, -0.5))
            ax.set_xticks(range(len(xs)), xs, rotation=30 if max(map(len, xs)) > 6 else 0,
                          ha="right" if max(map(len, xs)) > 6 else "center")
            ax.set_yticks(range(len(ys)), ys if ya else [""])
            ax.set_xticks([i - 0.5 for i in range(1, len(xs))], minor=True)
            ax.set_yticks([i - 0.5 for i in range(1, len(ys))], minor=True)
            ax.grid(which="minor", color="white", lw=1.5)
            ax.tick_params(which="minor", length=0)
            facet = [f"{axis_label(a, labels)} = {v}" for a, v in ((ca, cv), (ra, rv)) if a]
            if facet:
                ax.set_title(", ".join(facet), fontsize=9)
            if ri == len(rs) - 1:
                ax.set_xlabel(axis_label(xa, labels))
            if ci == 0 and ya:
                ax.set_ylabel(axis_label(ya, labels))
    deadline = manifest.get("deadline_us")
    bar = fig.colorbar(image, ax=grid.ravel().tolist(), extend="max", fraction=0.04, pad=0.02)
    bar.set_label("worst sampling-to-voltage chain / deadline")
    bar.ax.axhline(1.0, color="black", lw=2.5)
    ticks = [t for t in (0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0) if t <= top]
    bar.set_ticks(ticks, labels=[f"1 = deadline ({deadline:g} µs)" if t == 1.0 and deadline
                                 else f"{t:g}" for t in ticks])
    mode = manifest.get("mode")
    how = ("static bound (rtemu budget, no simulation)" if mode == "static" else
           f"emulated, {manifest.get('duration_s') or 'scenario'} s per point"
           if manifest.get("duration_s") else "emulated for each scenario's duration")
    others = [a for a in manifest.get("axes", []) if a not in map_axes]
    reduced = [f"{axis_label(a, labels)} ({len(_order(rows, a))})" for a in others
               if len(_order(rows, a)) > 1]
    what = "worst chain bound" if mode == "static" else "worst observed chain"
    fig.suptitle(f"{manifest.get('name', 'sweep')}: {what} / deadline, {how}", fontsize=11)
    note = ("each cell is the worst over " + ", ".join(reduced) + "; "
            if reduced else "")
    import textwrap

    text = note + "numbers: ratio (1 = deadline); ∞: unbounded or no voltage arrived"
    fig.supxlabel("\n".join(textwrap.wrap(text, int(size[0] * 14))), fontsize=8, x=0.01,
                  ha="left")
    handles = [Line2D([], [], marker="o", ls="", mfc="none", mec="black", label="meets (all)"),
               Line2D([], [], marker="X", ls="", mfc="black", mec="black",
                      label="misses (any point)")]
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
