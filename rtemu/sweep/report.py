"""The report of a sweep directory (`rtemu report DIR`): the map redrawn, counts, one page."""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from rtemu.errors import DataFileError
from rtemu.sweep import outputs
from rtemu.sweep.budget_map import axis_label, draw_budget_map


def sweep_summary(rows: list[dict[str, Any]], manifest: dict[str, Any]) -> str:
    """Verdict counts and the tightest and worst points, as text."""
    verdicts = [r.get("verdict") for r in rows]
    none = sum(1 for v in verdicts if v not in ("meets", "misses"))
    head = (f"{manifest.get('name')}: {len(rows)} of {manifest.get('points')} points "
            f"({manifest.get('mode')}{', unfinished' if not manifest.get('finished') else ''}): "
            f"{verdicts.count('meets')} meet, {verdicts.count('misses')} miss, {none} without a "
            f"verdict")
    lines = [head]
    axes = manifest.get("axes", [])
    meets = sorted((r for r in rows if r.get("verdict") == "meets"
                    and r.get("chain_ratio") is not None), key=lambda r: -r["chain_ratio"])
    if meets:
        r = meets[0]
        lines.append("tightest point that meets (chain / deadline "
                     f"{r['chain_ratio']:.3f}): " + _values(r, axes))
    errors = [r for r in rows if r.get("verdict") == "error"]
    for r in errors[:5]:
        lines.append(f"error at {_values(r, axes)}: {r.get('error')}")
    return "\n".join(lines)


def _values(row: dict[str, Any], axes: list[str]) -> str:
    return ", ".join(f"{a} = {row.get(a)}" for a in axes)


def write_sweep_report(sweep_dir: str | Path, out: str | Path | None = None) -> Path:
    """Redraw the budget map of ``sweep_dir`` and write ``report.html`` (map embedded, summary,
    every row); return the HTML path.

    Raises
    ------
    DataFileError
        ``sweep_dir`` has no results.
    """
    d = Path(sweep_dir)
    manifest = outputs.read_manifest(d)
    rows = outputs.read_rows(d)
    if not rows:
        raise DataFileError(f"{d / outputs.RESULTS_JSONL}: expected rows of a sweep, found none")
    png = draw_budget_map(rows, manifest, manifest.get("map") or manifest["axes"][:2],
                          d / outputs.MAP_PNG)
    text = sweep_summary(rows, manifest)
    labels = manifest.get("labels", {})
    cols = outputs.columns(rows, manifest.get("axes", []))
    head = "".join(f"<th>{html.escape(axis_label(c, labels) if c in manifest['axes'] else c)}"
                   f"</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(r.get(c)))}</td>" for c in cols)
                   + "</tr>" for r in rows)
    img = base64.b64encode(png.read_bytes()).decode()
    page = (f"<!doctype html><meta charset='utf-8'><title>{html.escape(manifest['name'])}"
            f"</title><style>body{{font-family:sans-serif}}table{{border-collapse:collapse;"
            f"font-size:12px}}td,th{{border:1px solid #ccc;padding:2px 4px}}</style>"
            f"<h1>{html.escape(manifest['name'])}</h1><pre>{html.escape(text)}</pre>"
            f"<img alt='budget map' src='data:image/png;base64,{img}'>"
            f"<table><tr>{head}</tr>{body}</table>")
    path = Path(out) if out is not None else d / "report.html"
    path.write_text(page, encoding="utf-8")
    print(text)
    return path


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
