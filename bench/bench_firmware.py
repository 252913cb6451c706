"""How cheap is ``ProcessorModel.cost_ns``? Ratios against peers in the same run.

Peers: building the job's ``OpCount`` (which every job does anyway) and a bare Python
expression of five multiplies and a sum. Run: ``python bench/bench_firmware.py``.
"""

from __future__ import annotations

import timeit

from firmware_model import OpCount, load_processor

N = 200_000


def main() -> None:
    ops = OpCount(mul=359, add=257, div=1, cmp=1)
    w = (258, 291, 2850, 4050, 300)
    peers = {
        "OpCount(...) construction": lambda: OpCount(mul=359, add=257, div=1, cmp=1),
        "5 multiplies + sum (bare)": lambda: (ops.mul * w[0] + ops.add * w[1] + ops.div * w[2]
                                              + ops.sqrt * w[3] + ops.cmp * w[4]),
    }
    models = {name: load_processor(name) for name in ("upd77230", "upd77230-table1",
                                                      "i386-387@33MHz")}
    best = {}
    for label, fn in peers.items():
        best[label] = min(timeit.repeat(fn, number=N, repeat=5)) / N
    for name, model in models.items():
        best[f"cost_ns on {name}"] = min(
            timeit.repeat(lambda m=model: m.cost_ns(ops), number=N, repeat=5)) / N
    load = min(timeit.repeat(lambda: load_processor("upd77230"), number=200, repeat=3)) / 200
    base = best["OpCount(...) construction"]
    print(f"{'case':36s} {'ns/call':>9s} {'vs OpCount()':>13s}")
    for label, t in best.items():
        print(f"{label:36s} {t * 1e9:9.0f} {t / base:13.2f}")
    print(f"{'load_processor (parse + validate)':36s} {load * 1e9:9.0f} {load / base:13.1f}")


if __name__ == "__main__":
    main()
