"""``rtemu paper [--out DIR]``: reproduce the paper's experiments, figures and claims."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rtemu.cli._common import format_table, positive_float


def _forgetting(text: str) -> float:
    value = positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"expected a forgetting factor in (0, 1], got {text!r}")
    return value


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Register the ``paper`` subcommand."""
    p = subparsers.add_parser(
        "paper",
        help="reproduce the paper: identification experiments, Figs. 1-10, claims tables",
        description=(
            "Run section 3's data gathering (PUMA 560 on the slow and fast trajectories, "
            "unloaded, baseline PD, 5 ms samples), identify the five structures per joint "
            "(mu = 0.95, n = m = 2), write Figs. 1-10, claims.json and claims.md with the "
            "paper's claims beside rtemu's measured figures, and the payload / encoder-noise "
            "variants as a second table."
        ),
    )
    p.add_argument("--out", type=Path, default=Path("paper-out"),
                   help="output directory (default ./paper-out)")
    p.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="truncate each trajectory to S seconds (default: whole trajectory)")
    p.add_argument("--forgetting", type=_forgetting, default=0.95, metavar="MU",
                   help="RLS forgetting factor (default 0.95, the paper's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the encoder-noise variant")
    p.add_argument("--no-variants", action="store_true",
                   help="skip the payload and encoder-noise variants")
    p.add_argument("--no-figures", action="store_true", help="do not write the PNG figures")
    p.set_defaults(func=_do_paper, command="paper")


def _do_paper(args: argparse.Namespace) -> int:
    from rtemu.paper.experiment import VARIANTS, ExperimentSettings
    from rtemu.paper.reproduce import reproduce

    settings = ExperimentSettings(forgetting=args.forgetting, duration_s=args.duration,
                                  seed=args.seed)
    start = time.perf_counter()
    res = reproduce(
        args.out, settings, variants=() if args.no_variants else VARIANTS,
        figures=not args.no_figures,
        progress=lambda msg: print(f"[{time.perf_counter() - start:6.1f} s] {msg}",
                                   file=sys.stderr),
    )
    held = sum(r.holds is True for r in res.claims)
    print(f"{held} of {len(res.claims)} claims hold "
          f"(mu = {settings.forgetting:g}, n = {settings.n}, m = {settings.m})")
    print(format_table(["claim", "paper", "rtemu", "holds"],
                       [[r.claim, r.paper_value, r.rtemu_value,
                         {True: "yes", False: "NO", None: "n/a"}[r.holds]] for r in res.claims]))
    if len(res.variants) > 1:
        print("\nwhich conclusions survive (holds per variant):")
        names = list(res.variants)
        first = res.variants[names[0]]
        print(format_table(["claim", *names], [
            [r.claim] + ["yes" if res.variants[n][i].holds else "NO" for n in names]
            for i, r in enumerate(first)]))
    print(f"\nwrote {res.md_path}, {res.json_path} and {len(res.figures)} figures in {args.out}")
    return 0
