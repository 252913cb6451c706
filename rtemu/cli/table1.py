"""``rtemu table1``: the paper's Table 1 next to rtemu's op counts, costed on every profile."""

from __future__ import annotations

import argparse
import json


def add_subparser(subparsers) -> None:
    """Register ``rtemu table1``."""
    parser = subparsers.add_parser(
        "table1",
        help="the paper's Table 1 next to rtemu's op counts on every processor profile",
        description=(
            "Print, per identification method, the paper's parameters, mults, adds and time; "
            "rtemu's parameters and op counts; the predicted time on each processor profile, "
            "the ratio to the paper and the share of the sampling budget left; and the rows "
            "where the paper is inconsistent with itself."
        ),
    )
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")
    parser.add_argument(
        "--processor", action="append", metavar="NAME",
        help="profile to cost on (repeatable; e.g. i386-387@33MHz); "
             "default: upd77230, upd77230-table1, i386-387",
    )
    parser.add_argument("--budget-us", type=int, default=1000, metavar="US",
                        help="sampling budget for the free share (default 1000)")
    parser.set_defaults(func=_do_table1, command="table1")


def _do_table1(args: argparse.Namespace) -> int:
    from rtemu.errors import InputError

    try:
        from rtemu.report.table1 import DEFAULT_PROFILES, build_table1, format_text, to_dict
    except ImportError as exc:  # rtemu.ident is built separately; say so plainly
        raise InputError(f"rtemu.ident is not available ({exc})") from None
    if args.budget_us <= 0:
        raise InputError(f"--budget-us: expected a positive integer, got {args.budget_us}")
    profiles = tuple(args.processor) if args.processor else DEFAULT_PROFILES
    report = build_table1(profiles, budget_ns=args.budget_us * 1000)
    if args.json:
        print(json.dumps(to_dict(report), indent=2))
    else:
        print(format_text(report))
    return 0
