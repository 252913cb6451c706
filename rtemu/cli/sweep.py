"""``rtemu sweep SWEEP.toml``: run a grid of scenario variants in parallel; table and budget map."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rtemu.cli._common import positive_float


def _jobs(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def add_subparser(subparsers) -> None:
    """Register ``rtemu sweep``."""
    parser = subparsers.add_parser(
        "sweep",
        help="run a grid of scenario variants (local cores or a Dask cluster), map the budget",
        description=(
            "Run every point of a sweep file (a base scenario, [grid] axes that are key paths "
            "into the scenario such as host.clock_mhz or board[*].processor, or named partial "
            "scenarios from [variants.AXIS.NAME], and optional [[point]] tables) and write "
            "DIR/results.csv, DIR/results.jsonl (one row per point: verdict, misses by cause, "
            "worst chain and static bound per joint, utilisation per node, tracking error, "
            "loss, wall time) and DIR/budget_map.png. Every point is validated before anything "
            "runs. Points are keyed by a hash of their resolved scenario: --resume runs only "
            "the missing ones (after Ctrl-C, or after editing the sweep file). Each point's "
            "scenario is in DIR/points/KEY.toml for `rtemu run`."
        ),
        epilog="exit status: 0 every point has a verdict, 1 some point failed (verdict error), "
               "2 bad input, 130 interrupted (the results so far stay valid)",
    )
    parser.add_argument("sweep", metavar="SWEEP",
                        help="a shipped sweep name (design-space) or a path to a sweep .toml")
    parser.add_argument("--jobs", type=_jobs, metavar="N",
                        help="local worker processes (default: the number of cores); with "
                             "--dask local, the number of workers")
    parser.add_argument("--dask", metavar="ADDRESS",
                        help="run on a dask.distributed scheduler (tcp://HOST:8786), or 'local' "
                             "for a LocalCluster (needs the extra: pip install 'rtemu[sweep]')")
    parser.add_argument("--out", metavar="DIR",
                        help="sweep directory (default runs/sweep-<sweep name>)")
    parser.add_argument("--static", action="store_true",
                        help="only the static budget of each point (rtemu budget), no emulation")
    parser.add_argument("--resume", action="store_true",
                        help="keep DIR's rows for points of this sweep and run only the others")
    parser.add_argument("--keep-runs", action="store_true",
                        help="keep each point's run directory in DIR/runs/KEY")
    parser.add_argument("--map", metavar="X,Y[,COL[,ROW]]",
                        help="axes of the budget map: x, y and optional column and row facets "
                             "(default: the sweep file's map, else its first two axes)")
    parser.add_argument("--duration", type=positive_float, metavar="S",
                        help="emulated seconds per point (overrides the sweep file)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.set_defaults(func=_do_sweep, command="sweep")


def _stop_cleanly_on_signals() -> None:
    """SIGTERM stops a sweep the way Ctrl-C does: the rows so far stay valid."""
    import signal

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, interrupt)


def _do_sweep(args: argparse.Namespace) -> int:
    from rtemu.sweep import load_sweep, run_sweep
    from rtemu.sweep.spec import check_map_axes

    sweep = load_sweep(args.sweep, duration_s=args.duration)
    map_axes = (check_map_axes(args.map, sweep.axes, where="--map") if args.map
                else sweep.map_axes)
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{sweep.name}"
    mode = "static" if args.static else "emulate"
    n_unique = len({p.key for p in sweep.points})
    where = f"dask {args.dask}" if args.dask else f"{args.jobs or 'all'} local jobs"
    if not args.quiet:
        print(f"rtemu sweep: {sweep.name}: {len(sweep.points)} points ({n_unique} distinct "
              f"scenarios), {mode}, on {where}, into {out}", file=sys.stderr, flush=True)
    _stop_cleanly_on_signals()
    try:
        result = run_sweep(sweep, out, mode=mode, jobs=args.jobs, dask=args.dask,
                           resume=args.resume, keep_runs=args.keep_runs, map_axes=map_axes,
                           stderr=None if args.quiet else sys.stderr)
    except KeyboardInterrupt:
        return 130
    verdicts = [r.get("verdict") for r in result.rows]
    print(f"{sweep.name}: {len(result.rows)} points ({result.ran} run now, {result.reused} "
          f"reused): {verdicts.count('meets')} meet, {verdicts.count('misses')} miss, "
          f"{result.errors} without a verdict; {result.wall_s:.1f} s")
    print(f"results: {out / 'results.csv'}  map: {out / 'budget_map.png'}")
    return 1 if result.errors else 0
