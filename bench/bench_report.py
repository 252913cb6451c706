"""CPU time and peak RSS of ``rtemu report RUN_DIR``, this tree against a baseline tree, A/B.

Run as ``python bench/bench_report.py RUN_DIR --baseline TREE [--rounds 3]``. Each report runs
in a fresh subprocess (``PYTHONPATH`` set to the tree), baseline and this tree alternated; CPU
seconds (user + system) and the peak resident set size come from the kernel's rusage of that
child (``os.wait4``, as ``/usr/bin/time -f "%U %S %M"`` reports them). Prints a Markdown table
and the medians' ratio; also says whether the two trees' report files are byte-identical.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def measure(tree: Path, run_dir: Path) -> tuple[float, int]:
    """CPU seconds (user + system) and peak RSS (KiB) of one ``rtemu report`` of ``run_dir``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.Popen([sys.executable, "-m", "rtemu", "report", str(run_dir)], cwd=tree,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"bench_report: rtemu report with {tree} failed: {err.strip()}")
    return usage.ru_utime + usage.ru_stime, usage.ru_maxrss


def _report_files(run_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(run_dir.glob("report*"))}


def main(argv: list[str] | None = None) -> int:
    """Measure and print the A/B table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a run directory (rtemu run --out)")
    ap.add_argument("--baseline", type=Path, required=True, help="the baseline tree")
    ap.add_argument("--rounds", type=int, default=3, help="A/B rounds (default 3)")
    args = ap.parse_args(argv)
    if not (args.baseline / "rtemu").is_dir():
        ap.error(f"--baseline: expected a tree holding rtemu/, found {str(args.baseline)!r}")
    with tempfile.TemporaryDirectory(prefix="rtemu-report-") as tmp:
        run = Path(tmp) / "run"  # a copy: the report writes into the run directory
        shutil.copytree(args.run_dir, run)
        rows, files = [], {}
        for k in range(1, args.rounds + 1):
            got = {}
            for name, tree in (("baseline", args.baseline), ("this", HERE)):
                got[name] = measure(tree, run)
                files[name] = _report_files(run)
            rows.append((k, got))
            print(f"round {k}: baseline {got['baseline'][0]:.2f} s, this {got['this'][0]:.2f} s",
                  file=sys.stderr, flush=True)
    print("| round | baseline CPU s | this CPU s | this / baseline | baseline peak RSS (KiB) "
          "| this peak RSS (KiB) |")
    print("|---|---|---|---|---|---|")
    for k, got in rows:
        (a, ra), (b, rb) = got["baseline"], got["this"]
        print(f"| {k} | {a:.2f} | {b:.2f} | {b / a:.2f} | {ra} | {rb} |")
    med = [statistics.median(g[n][0] for _, g in rows) for n in ("baseline", "this")]
    print(f"\nmedian CPU: baseline {med[0]:.2f} s, this {med[1]:.2f} s ({med[1] / med[0]:.2f}x); "
          f"report files byte-identical: {files['baseline'] == files['this']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
