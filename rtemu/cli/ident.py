"""``rtemu ident``: identify joint models by RLS from input/output data; table, CSV, plots."""

from __future__ import annotations

import argparse
from pathlib import Path

from rtemu.cli._common import format_table, positive_float

# Kept literal so that building the parser imports neither numpy nor numba; a test checks it
# equals rtemu.ident.KINDS.
STRUCTURES = ("arma", "marma", "armax", "harmax", "varmax")


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Register the ``ident`` subcommand."""
    parser = subparsers.add_parser(
        "ident",
        help="identify single-joint models (ARMA ... VARMAX) by RLS from input/output data",
        description=(
            "Identify single-joint models by recursive least squares with forgetting (the "
            "paper's eq. 7-8). Prints the final cumulative loss (eq. 6) and the floating-point "
            "operations per update of each structure; writes the estimate histories (CSV) and "
            "plots of the cumulative loss and the parameter convergence."
        ),
    )
    # A group, so that later data sources (a simulated trajectory) can join it as alternatives.
    source = parser.add_argument_group("data source").add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--data", type=Path, metavar="FILE.csv",
        help="CSV with a header row and columns u,y (one joint) or u1,y1,u2,y2,...",
    )
    source.add_argument(
        "--trajectory", choices=("slow", "fast"),
        help="simulate the paper's data gathering instead: the PUMA 560 plant tracks the slow "
             "(50 %% speed) or fast (100 %%) trajectory under the PD baseline, sampled every 5 ms",
    )
    parser.add_argument(
        "--joints", type=int, nargs="+", default=[1, 2, 3], metavar="J",
        help="joints to simulate with --trajectory (default: 1 2 3)",
    )
    parser.add_argument(
        "--duration", type=positive_float, default=None, metavar="S",
        help="simulated seconds with --trajectory (default: the whole trajectory)",
    )
    parser.add_argument(
        "--structure", choices=(*STRUCTURES, "all"), default="all",
        help="model structure to identify (default: all)",
    )
    for name, default, what in (
        ("na", 2, "order of A (past outputs)"),
        ("nb", 2, "order of B (past inputs)"),
        ("nc", 2, "order of C (past residuals; ARMAX, HARMAX, VARMAX)"),
        ("nk", 1, "input delay"),
        ("m", 2, "nonlinear order (HARMAX, VARMAX)"),
    ):
        parser.add_argument(f"--{name}", type=int, default=default,
                            help=f"{what} (default: {default})")
    parser.add_argument("--forgetting", type=float, default=0.95,
                        help="forgetting factor mu in (0, 1] (default: 0.95, as in the paper)")
    parser.add_argument("--p0", type=positive_float, default=1000.0,
                        help="initial covariance P(0) = p0 I (default: 1000)")
    parser.add_argument("--max-trace", type=positive_float, default=None,
                        help="bounded-trace safeguard on P (default: the initial trace p*p0)")
    parser.add_argument("--out", type=Path, default=Path("runs/ident"),
                        help="output directory (default: runs/ident)")
    parser.add_argument("--no-plots", action="store_true", help="write the CSV files only")
    parser.set_defaults(func=_do_ident, command="ident")


def _load_series(args: argparse.Namespace) -> dict[str, tuple]:
    """{joint label: (u, y)} from the chosen data source."""
    if args.trajectory is not None:
        from rtemu.paper.experiment import gather_io

        kwargs = {} if args.duration is None else {"duration_s": args.duration}
        return gather_io(args.trajectory, tuple(args.joints), **kwargs)
    from rtemu.ident.data import read_io_csv

    return read_io_csv(args.data)


def _do_ident(args: argparse.Namespace) -> int:
    from rtemu.ident import identify, make_structure

    kinds = STRUCTURES if args.structure == "all" else (args.structure,)
    structures = [
        make_structure(k, na=args.na, nb=args.nb, nc=args.nc, nk=args.nk, m=args.m)
        for k in kinds
    ]
    series = _load_series(args)
    results = {}
    for label, (u, y) in series.items():
        for s in structures:
            results[label, s.kind] = identify(
                s, u, y, forgetting=args.forgetting, p0=args.p0, max_trace=args.max_trace
            )
    args.out.mkdir(parents=True, exist_ok=True)
    headers = ["joint", "structure", "p", "final loss", "2nd-half loss", "mul", "add", "div",
               "cmp", "safeguard %"]
    rows = []
    for (label, _), r in results.items():
        ops = r.ops_per_update
        rows.append([label or "-", r.structure.kind.upper(), r.structure.n_params,
                     r.final_loss, r.final_loss - float(r.loss[r.loss.size // 2 - 1]),
                     ops.mul, ops.add, ops.div, ops.cmp,
                     round(100.0 * float(r.safeguard.mean()), 1)])
    table = format_table(headers, rows)
    n_samples = len(next(iter(series.values()))[1])
    source = args.data if args.trajectory is None else f"simulated {args.trajectory} trajectory"
    print(f"rtemu ident: {source}, {len(series)} joint(s) x {n_samples} samples,"
          f" forgetting {args.forgetting}, p0 {args.p0:g}")
    print(table)
    print("final loss: eq. 6 at the last sample; 2nd-half loss: what it gained over the second "
          "half (the start-up transient excluded).\nops per update: counted, without the "
          "bounded-trace safeguard; when it fires it adds p(p+1)/2 mul and 1 div.")
    _write_csv(args.out, headers, rows, results, series)
    if not args.no_plots:
        _plot(args.out, results, series)
    print(f"wrote {args.out}/")
    return 0


def _write_csv(out: Path, headers, rows, results, series) -> None:
    import numpy as np

    with (out / "summary.csv").open("w") as handle:
        handle.write(",".join(h.replace(" ", "_").replace("%", "pct") for h in headers) + "\n")
        for row in rows:
            handle.write(",".join(f"{v:.10g}" if isinstance(v, float) else str(v) for v in row)
                         + "\n")
    for (label, kind), r in results.items():
        _, y = series[label]
        columns = np.column_stack([np.arange(y.size), y, r.error, r.loss, r.safeguard, r.theta])
        header = ",".join(["k", "y", "error", "loss", "safeguard", *r.structure.names])
        name = f"history_joint{label}_{kind}.csv" if label else f"history_{kind}.csv"
        fmt = ["%d", "%.10g", "%.10g", "%.10g", "%d"] + ["%.10g"] * r.structure.n_params
        np.savetxt(out / name, columns, delimiter=",", header=header, comments="", fmt=fmt)


def _plot(out: Path, results, series) -> None:
    from rtemu.report.plotting import pyplot, save_figure

    plt = pyplot()

    labels = list(series)
    kinds = list(dict.fromkeys(kind for _, kind in results))
    fig, axes = plt.subplots(len(labels), 1, figsize=(8, 2.8 * len(labels)), squeeze=False)
    for ax, label in zip(axes[:, 0], labels, strict=True):
        for kind in kinds:
            ax.semilogy(results[label, kind].loss, label=kind.upper(), lw=1.2)
        ax.set_title(f"cumulative loss, joint {label}" if label else "cumulative loss")
        ax.set_ylabel("loss (eq. 6)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, ncol=len(kinds))
    axes[-1, 0].set_xlabel("sample k")
    save_figure(fig, out / "loss.png", dpi=110)

    fig, axes = plt.subplots(len(labels), len(kinds), figsize=(3.2 * len(kinds),
                             2.6 * len(labels)), squeeze=False, sharex=True)
    for i, label in enumerate(labels):
        for j, kind in enumerate(kinds):
            r, ax = results[label, kind], axes[i, j]
            for n, name in enumerate(r.structure.names):
                ax.plot(r.theta[:, n], lw=0.9, label=name)
            # the start-up transient can be orders of magnitude larger: scale to the rest
            settled = r.theta[r.theta.shape[0] // 10 :]
            low, high = float(settled.min()), float(settled.max())
            pad = 0.1 * (high - low) or 0.1
            ax.set_ylim(low - pad, high + pad)
            ax.set_title(f"{kind.upper()}, joint {label}" if label else kind.upper(), fontsize=9)
            ax.grid(True, alpha=0.3)
            if i == 0:
                ax.legend(fontsize=6, ncol=2)
    fig.supxlabel("sample k")
    fig.supylabel("parameter estimate")
    save_figure(fig, out / "params.png", dpi=110)
