"""``rtemu log summary|misses RUN_DIR``: inspect the deadline-miss log of a run directory."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from rtemu.cli._common import format_table, nonnegative_int
from rtemu.engine.monitor import CAUSES
from rtemu.errors import InputError


def add_subparser(subparsers) -> None:
    """Register ``rtemu log`` with its ``summary`` and ``misses`` actions."""
    parser = subparsers.add_parser(
        "log", help="inspect the deadline misses of a run directory",
        description="Inspect misses.jsonl of a run directory written by `rtemu run`.",
    )
    actions = parser.add_subparsers(title="actions", metavar="ACTION", dest="action")
    summary = actions.add_parser(
        "summary", help="counts by node, task and cause; worst lateness; first and last miss"
    )
    summary.add_argument("run_dir", metavar="RUN_DIR", type=Path)
    misses = actions.add_parser("misses", help="the miss records, filtered, as a table")
    misses.add_argument("run_dir", metavar="RUN_DIR", type=Path)
    misses.add_argument("--node", help="only this node")
    misses.add_argument("--task", help="only this task")
    misses.add_argument("--cause", choices=CAUSES)
    misses.add_argument("--cycles", metavar="A:B", type=_cycles,
                        help="only cycles A <= k < B (either side may be empty)")
    misses.add_argument("--limit", metavar="K", type=nonnegative_int, default=50,
                        help="show at most K records (default 50; 0 for all)")
    parser.set_defaults(func=_do_log, command="log")


def _cycles(text: str) -> tuple[int | None, int | None]:
    lo, sep, hi = text.partition(":")
    try:
        if not sep:
            raise ValueError
        a = int(lo) if lo.strip() else None
        b = int(hi) if hi.strip() else None
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected A:B (integers, either may be empty), got {text!r}"
        ) from None
    return a, b


def filter_misses(records: list[dict], *, node: str | None = None, task: str | None = None,
                  cause: str | None = None, cycles: tuple[int | None, int | None] | None = None
                  ) -> list[dict]:
    """The records matching every given filter (cycles as a half-open range A <= k < B)."""
    lo, hi = cycles if cycles is not None else (None, None)
    return [
        r for r in records
        if (node is None or r["node"] == node) and (task is None or r["task"] == task)
        and (cause is None or r["cause"] == cause)
        and (lo is None or r["cycle"] >= lo) and (hi is None or r["cycle"] < hi)
    ]


def summarize_misses(records: list[dict]) -> str:
    """Text summary: counts by node, task and cause; worst lateness; first and last miss."""
    if not records:
        return "no deadline misses"
    lines = [f"{len(records)} deadline misses"]
    for key in ("node", "task", "cause"):
        counts = Counter(str(r[key]) for r in records)
        lines.append(f"by {key}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    late = [r for r in records if r["lateness_ns"] is not None]
    if late:
        worst = max(late, key=lambda r: (r["lateness_ns"], -r["cycle"]))
        lines.append(
            f"worst lateness: {worst['lateness_ns'] / 1000:.3f} us (cycle {worst['cycle']}, "
            f"{worst['node']}/{worst['task']}, cause {worst['cause']})"
        )
    lost = len(records) - len(late)
    if lost:
        lines.append(f"never arrived: {lost}")
    first = min(records, key=lambda r: r["cycle"])
    last = max(records, key=lambda r: r["cycle"])
    lines.append(f"first miss: cycle {first['cycle']} ({first['node']}/{first['task']}, "
                 f"{first['cause']})")
    lines.append(f"last miss: cycle {last['cycle']} ({last['node']}/{last['task']}, "
                 f"{last['cause']})")
    return "\n".join(lines)


def misses_table(records: list[dict]) -> str:
    """The records as a table (times in microseconds)."""
    headers = ["cycle", "node", "task", "joint", "release_us", "deadline_us", "finish_us",
               "late_us", "cause"]
    rows = [
        [r["cycle"], r["node"], r["task"], r["joint"], r["release_ns"] / 1000,
         r["deadline_ns"] / 1000, None if r["finish_ns"] is None else r["finish_ns"] / 1000,
         None if r["lateness_ns"] is None else r["lateness_ns"] / 1000, r["cause"]]
        for r in records
    ]
    return format_table(headers, rows)


def _do_log(args: argparse.Namespace) -> int:
    from rtemu.report.rundir import read_misses, read_summary

    if args.action is None:
        raise InputError("rtemu log: expected an action: summary or misses")
    records = read_misses(args.run_dir)
    if args.action == "summary":
        from rtemu.report.tables import run_state_text, summary_verdict

        summary = read_summary(args.run_dir)
        verdict = summary_verdict(summary)
        # the summary written at the start (still running, or killed) counts no cycles yet
        cycles = "" if summary.get("state") == "running" else f"{summary.get('cycles')} cycles, "
        print(f"run {args.run_dir}: scenario {summary.get('scenario')}, "
              f"{cycles}{run_state_text(summary)}, "
              + ("no verdict" if verdict is None else f"verdict {verdict}"
                 + ("" if summary.get("complete") is True
                    else f" (over the first {summary.get('verdict_cycles')} cycles only)")))
        print(summarize_misses(records))
        return 0
    chosen = filter_misses(records, node=args.node, task=args.task, cause=args.cause,
                           cycles=args.cycles)
    shown = chosen if args.limit == 0 else chosen[: args.limit]
    print(f"{len(chosen)} of {len(records)} misses match" +
          (f"; showing the first {len(shown)}" if len(shown) < len(chosen) else ""))
    if shown:
        print(misses_table(shown))
    return 0
