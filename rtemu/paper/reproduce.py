"""``rtemu paper``: the whole reproduction, from plant runs to figures and the claims tables."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from rtemu.paper.claims import ClaimResult, CostRow, evaluate, startup_share
from rtemu.paper.data import PaperData
from rtemu.paper.experiment import UNLOADED, VARIANTS, ExperimentSettings, Variant, run_experiment

#: The processor profiles the cost claims are evaluated on: the datasheet uPD77230 and the
#: profile calibrated to Table 1.
COST_PROFILES: tuple[str, ...] = ("upd77230", "upd77230-table1")


@dataclass(frozen=True)
class PaperResult:
    """What :func:`reproduce` produced.

    Parameters
    ----------
    data : PaperData
        The default (unloaded) experiment's measurements.
    claims : list of ClaimResult
        The claims table.
    variants : dict
        ``{variant name: claim rows}`` of the data claims, unloaded first.
    figures : dict
        ``{figure id: PNG path}``.
    json_path, md_path : Path
        ``claims.json`` and ``claims.md``.
    """

    data: PaperData
    claims: list[ClaimResult]
    variants: dict[str, list[ClaimResult]]
    figures: dict[str, Path]
    json_path: Path
    md_path: Path


def cost_rows(profiles: Sequence[str] = COST_PROFILES) -> list[CostRow]:
    """Table 1 beside rtemu's counted ops and predicted times, from ``rtemu table1``'s data.

    The rows come from :func:`rtemu.report.table1.build_table1` (what ``rtemu table1 --json``
    prints), so the claims table and ``rtemu table1`` can never disagree.
    """
    from rtemu.report.table1 import build_table1

    report = build_table1(tuple(profiles))
    rows = []
    for r in report.rows:
        costs = {c.profile: c for c in r.costs}
        rows.append(CostRow(
            structure=r.method.lower(), paper_mul=r.paper_mult, paper_add=r.paper_add,
            paper_us=r.paper_time_ns / 1e3, rtemu_mul=r.rtemu_ops["mul"],
            rtemu_add=r.rtemu_ops["add"],
            rtemu_us={p: c.ns / 1e3 for p, c in costs.items()},
            paper_ops_us={p: c.paper_ops_ns / 1e3 for p, c in costs.items()},
        ))
    return rows


def reproduce(
    out_dir: Path,
    settings: ExperimentSettings | None = None,
    *,
    variants: Sequence[Variant] = VARIANTS,
    figures: bool = True,
    progress: Callable[[str], None] | None = None,
) -> PaperResult:
    """Run the paper's experiment and its variants; write figures, claims.json and claims.md.

    Parameters
    ----------
    out_dir : Path
        Output directory (created).
    settings : ExperimentSettings, optional
        Forgetting factor, orders, duration, joints, trajectories, seed (default: the paper's).
    variants : sequence of Variant
        The second table's variants (payload, encoder noise by default).
    figures : bool
        Write Figs. 1-10 as PNG.
    progress : callable, optional
        Called with a short message before each stage.
    """
    from rtemu.paper.figures import paper_figures
    from rtemu.paper.tables import write_claims

    settings = settings if settings is not None else ExperimentSettings()
    say = progress or (lambda _msg: None)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    say(f"experiment: {UNLOADED.name}")
    data = run_experiment(settings, UNLOADED)
    rows = evaluate(data, cost_rows(), COST_PROFILES)
    table2 = {UNLOADED.name: evaluate(data)}
    variant_settings = {UNLOADED.name: UNLOADED.as_dict()}
    for v in variants:
        say(f"experiment: {v.name}")
        table2[v.name] = evaluate(run_experiment(settings, v))
        variant_settings[v.name] = v.as_dict()
    figs = {}
    if figures:
        say("figures")
        figs = paper_figures(data, out_dir)
    js, md = write_claims(out_dir, rows, variants=table2, settings=dict(data.settings),
                          variant_settings=variant_settings, diagnostics=diagnostics(data))
    return PaperResult(data, rows, table2, figs, js, md)


def diagnostics(data: PaperData) -> dict[str, str]:
    """Computed observations printed under the claims table."""
    from rtemu.paper.data import LABELS

    n = 10
    share = startup_share(data, n)
    ms = n * float(data.settings.get("sample_ms", 5.0))
    text = ", ".join(f"{LABELS[s]} {v:.1%}" for s, v in share.items())
    return {"startup_share": (
        f"share of the final cumulative loss accrued in the first {n} updates ({ms:g} ms), "
        f"median over joints and trajectories: {text}. With theta(0) = 0 the first "
        "predictions miss each joint's absolute position; where this share is near 100 %, "
        "the loss comparisons reflect the start-up more than the models."
    )}
