"""Generate ``scenarios/data/ident-example.csv``: synthetic joint-like identification data.

Three "joints", sampled at 5 ms (as in the paper), each a known second-order nonlinear
ARMAX-type system driven by a voltage-like excitation u (random levels held 1-8 samples plus a
small multisine), with coloured noise w(k) = v(k) + 0.5 v(k-1), v white:

joint 1 (Volterra-like):   y = 1.65 y1 - 0.665 y2 + 0.010 u1 + 0.005 u2
                               + 0.0010 u1^2 + 0.0015 u1 u2 + w
joint 2 (Hammerstein-like): y = 1.70 y1 - 0.7225 y2 + 0.008 u1 + 0.004 u2
                               + 0.0008 u1^2 + 0.0004 u1^3 + w
joint 3 (offset + saturation, in no structure exactly):
                            y = 1.60 y1 - 0.63 y2 + 0.012 tanh(u1) + 0.006 tanh(u2)
                               + 0.0005 + w

(y1 = y(k-1), u2 = u(k-2), ...). The poles (0.95 and 0.70, 0.85 twice, 0.90 and 0.70) keep
each joint stable, like a joint under an inner position loop. Everything comes from one
seeded generator, so the file is byte-for-byte reproducible:

    python tools/make_ident_example.py            # writes scenarios/data/ident-example.csv
    python tools/make_ident_example.py --rows 500 --out /tmp/small.csv
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

SAMPLE_S = 0.005
HOLD = (1, 8)  # samples each random level is held
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "scenarios" / "data" / "ident-example.csv"


def excitation(rng: np.random.Generator, n: int, amplitude: float) -> np.ndarray:
    """Random levels held for HOLD samples each, plus a small multisine."""
    u = np.empty(n)
    k = 0
    while k < n:
        hold = int(rng.integers(HOLD[0], HOLD[1] + 1))
        u[k : k + hold] = rng.uniform(-amplitude, amplitude)
        k += hold
    t = np.arange(n) * SAMPLE_S
    u += 0.1 * amplitude * (np.sin(2 * np.pi * 0.7 * t) + np.sin(2 * np.pi * 3.1 * t + 1.0))
    return u


def coloured_noise(rng: np.random.Generator, n: int, sigma: float) -> np.ndarray:
    v = rng.normal(0.0, sigma, n + 1)
    return v[1:] + 0.5 * v[:-1]


def joint_output(joint: int, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Output of the true system of ``joint`` (1, 2 or 3) for input u and noise w."""
    y = np.zeros(u.size)
    for k in range(u.size):
        y1 = y[k - 1] if k >= 1 else 0.0
        y2 = y[k - 2] if k >= 2 else 0.0
        u1 = u[k - 1] if k >= 1 else 0.0
        u2 = u[k - 2] if k >= 2 else 0.0
        if joint == 1:
            y[k] = (1.65 * y1 - 0.665 * y2 + 0.010 * u1 + 0.005 * u2
                    + 0.0010 * u1 * u1 + 0.0015 * u1 * u2)
        elif joint == 2:
            y[k] = (1.70 * y1 - 0.7225 * y2 + 0.008 * u1 + 0.004 * u2
                    + 0.0008 * u1**2 + 0.0004 * u1**3)
        else:
            y[k] = 1.60 * y1 - 0.63 * y2 + 0.012 * np.tanh(u1) + 0.006 * np.tanh(u2) + 0.0005
        y[k] += w[k]
    return y


def make(rows: int, seed: int) -> str:
    """Return the CSV text (header ``t,u1,y1,u2,y2,u3,y3``)."""
    rng = np.random.default_rng(seed)
    columns = [np.arange(rows) * SAMPLE_S]
    for joint in (1, 2, 3):
        u = excitation(rng, rows, amplitude=2.0)
        w = coloured_noise(rng, rows, sigma=2e-4)
        columns += [u, joint_output(joint, u, w)]
    lines = ["t,u1,y1,u2,y2,u3,y3"]
    for row in zip(*columns, strict=True):
        lines.append(f"{row[0]:.3f}," + ",".join(f"{v:.7g}" for v in row[1:]))
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=2000, help="samples per joint (2000)")
    parser.add_argument("--seed", type=int, default=560, help="generator seed (560)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output CSV file")
    args = parser.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(make(args.rows, args.seed))
    print(f"wrote {args.out} ({args.rows} rows)")


if __name__ == "__main__":
    main()
