"""Memory and disk of a run against its length: peak RSS and bytes written per output choice.

Run as ``python bench/bench_memory.py [--durations 10 600] [--choices all misses none]
[--scenario paper-1ms]``. Each run is ``rtemu run SCENARIO --duration D --trace C --frames C
--jobs C`` in a fresh subprocess; its peak resident set size comes from the kernel's rusage
of that child (``os.wait4``, what ``/usr/bin/time -v`` reports as "Maximum resident set
size"), and the bytes written are the sizes of the run directory's files. Prints a Markdown
table with the ratio of each choice's peak RSS between the longest and the shortest run (the
goal: within 10 %).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def measure(scenario: str, duration: float, choice: str) -> dict:
    """Peak RSS (bytes), bytes written and wall seconds of one run in a subprocess."""
    with tempfile.TemporaryDirectory(prefix="rtemu-mem-") as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "rtemu", "run", scenario, "--duration", f"{duration:g}",
               "--trace", choice, "--frames", choice, "--jobs", choice, "--quiet",
               "--out", str(out)]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        err = proc.stderr.read().decode() if proc.stderr else ""
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode not in (0, 1):  # 1: the verdict is "misses", still a full run
            raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {err.strip()}")
        files = {p.name: p.stat().st_size for p in out.iterdir()}
    return {"rss": usage.ru_maxrss * 1024, "bytes": sum(files.values()), "files": files,
            "wall": wall}


def main() -> None:
    """Measure and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper-1ms")
    ap.add_argument("--durations", type=float, nargs="+", default=[10.0, 600.0])
    ap.add_argument("--choices", nargs="+", default=["all", "misses", "none"])
    args = ap.parse_args()
    rows = {}
    for choice in args.choices:
        for d in args.durations:
            m = rows[(choice, d)] = measure(args.scenario, d, choice)
            print(f"# {choice} {d:g} s: peak RSS {m['rss'] / 1e6:.1f} MB, "
                  f"{m['bytes'] / 1e6:.2f} MB written, {m['wall']:.0f} s wall, {m['files']}",
                  file=sys.stderr, flush=True)
    lo, hi = min(args.durations), max(args.durations)
    print(f"| {args.scenario} output choice | emulated s | peak RSS (MB) | written (MB) | "
          "written per emulated s (MB) | wall s |")
    print("|---|---|---|---|---|---|")
    for (choice, d), m in rows.items():
        print(f"| {choice} | {d:g} | {m['rss'] / 1e6:.1f} | {m['bytes'] / 1e6:.2f} | "
              f"{m['bytes'] / 1e6 / d:.3f} | {m['wall']:.0f} |")
    print()
    for choice in args.choices:
        a, b = rows[(choice, lo)], rows[(choice, hi)]
        print(f"- {choice}: peak RSS {hi:g} s / {lo:g} s = {b['rss'] / a['rss']:.3f}")


if __name__ == "__main__":
    main()
