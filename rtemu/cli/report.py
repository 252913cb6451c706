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
    p.add_argument("run_dir", metavar="RUN_DIR", type=Path,
                   help="a directory written by rtemu run, or by rtemu sweep (then: the map "
                        "redrawn, counts and every row)")
    p.add_argument("--out", type=Path, default=None,
                   help="HTML file to write (default RUN_DIR/report.html)")
    p.set_defaults(func=_do_report, command="report")


def _do_report(args: argparse.Namespace) -> int:
    from rtemu.report.html import write_report
    from rtemu.sweep.outputs import is_sweep_dir

    if is_sweep_dir(args.run_dir):  # a directory written by `rtemu sweep`
        from rtemu.sweep.report import write_sweep_report

        print(f"report: {write_sweep_report(args.run_dir, args.out)}")
        return 0
    path = write_report(args.run_dir, args.out)
    print(f"report: {path}")
    return 0
