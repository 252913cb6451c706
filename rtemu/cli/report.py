"""``rtemu report RUN_DIR``: one self-contained HTML report of a run directory."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Register the ``report`` subcommand."""
    p = subparsers.add_parser(
        "report",
        help="write a self-contained HTML report of a run directory",
        description=(
            "Write one HTML file (PNG images embedded and also written beside it) for a run "
            "directory: verdict, per-node and bus tables, the worst cycle's timeline, "
            "response times per task, bus load over time, tracking error and loss per joint."
        ),
    )
    p.add_argument("run_dir", metavar="RUN_DIR", type=Path, help="a directory written by rtemu run")
    p.add_argument("--out", type=Path, default=None,
                   help="HTML file to write (default RUN_DIR/report.html)")
    p.set_defaults(func=_do_report, command="report")


def _do_report(args: argparse.Namespace) -> int:
    from rtemu.report.html import write_report

    path = write_report(args.run_dir, args.out)
    print(f"report: {path}")
    return 0
