"""The claims table and the variant table as ``claims.json`` and ``claims.md``."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from rtemu.paper.claims import ClaimResult


def _mark(holds: bool | None) -> str:
    return {True: "yes", False: "**no**", None: "n/a"}[holds]


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def claims_markdown(rows: Sequence[ClaimResult]) -> str:
    """Render the claims table as Markdown (claim, paper, rtemu, holds)."""
    lines = ["| claim | paper | rtemu | holds |", "|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {_cell(r.claim)} | {_cell(r.paper_value)} | {_cell(r.rtemu_value)} "
            f"| {_mark(r.holds)} |"
        )
    return "\n".join(lines)


def variants_markdown(variants: Mapping[str, Sequence[ClaimResult]]) -> str:
    """Render which conclusions survive each variant: one row per claim, one column per variant."""
    names = list(variants)
    if not names:
        return ""
    header = "| claim | " + " | ".join(names) + " |"
    lines = [header, "|---|" + "---|" * len(names)]
    first = variants[names[0]]
    for i, r in enumerate(first):
        cells = []
        for v in names:
            row = variants[v][i]
            cells.append(f"{_mark(row.holds)}: {_cell(row.rtemu_value)}")
        lines.append(f"| {_cell(r.claim)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _settings_lines(settings: Mapping[str, object]) -> list[str]:
    return [f"- {k}: {v}" for k, v in settings.items()]


def write_claims(
    out_dir: Path,
    rows: Sequence[ClaimResult],
    *,
    variants: Mapping[str, Sequence[ClaimResult]] | None = None,
    settings: Mapping[str, object] | None = None,
    variant_settings: Mapping[str, Mapping[str, object]] | None = None,
    diagnostics: Mapping[str, str] | None = None,
) -> tuple[Path, Path]:
    """Write ``claims.json`` and ``claims.md`` into ``out_dir``; return their paths.

    Parameters
    ----------
    out_dir : Path
        Output directory (created if needed).
    rows : sequence of ClaimResult
        The claims table of the default experiment.
    variants : dict, optional
        ``{variant name: claim rows}`` for the second table (payload, encoder noise, ...).
    settings, variant_settings : dict, optional
        The experiment's inputs, recorded beside the tables.
    diagnostics : dict, optional
        ``{name: sentence}`` of computed observations that help read the table.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = {
        "settings": dict(settings or {}),
        "claims": [r.as_dict() for r in rows],
        "diagnostics": dict(diagnostics or {}),
        "variants": {
            name: {
                "settings": dict((variant_settings or {}).get(name, {})),
                "claims": [r.as_dict() for r in vrows],
            }
            for name, vrows in (variants or {}).items()
        },
    }
    json_path = out_dir / "claims.json"
    json_path.write_text(json.dumps(doc, indent=2, default=str) + "\n")
    held = sum(r.holds is True for r in rows)
    md = ["# rtemu vs the paper: claims", ""]
    if settings:
        md += ["Experiment:", "", *_settings_lines(settings), ""]
    md += [
        f"{held} of {len(rows)} claims hold.",
        "",
        claims_markdown(rows),
        "",
        "Tests applied:",
        "",
    ]
    md += [f"- {r.claim}: {r.test}" for r in rows]
    if diagnostics:
        md += ["", "Diagnostics (computed from the same data):", ""]
        md += [f"- {text}" for text in diagnostics.values()]
    if variants:
        md += ["", "## Which conclusions survive a payload and encoder noise", ""]
        for name, s in (variant_settings or {}).items():
            md.append(f"- {name}: " + ", ".join(f"{k} = {v}" for k, v in s.items()))
        md += ["", variants_markdown(variants)]
    md_path = out_dir / "claims.md"
    md_path.write_text("\n".join(md) + "\n")
    return json_path, md_path
