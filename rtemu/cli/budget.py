"""``rtemu budget [SCENARIO]``: the static timing check of a scenario, without simulation."""

from __future__ import annotations

import argparse


def add_subparser(subparsers) -> None:
    """Register ``rtemu budget``."""
    parser = subparsers.add_parser(
        "budget",
        help="static worst-case budget of a scenario (no simulation)",
        description=(
            "Static check: per node and job the worst-case ops and their cost on the node's "
            "processor profile, the work per period against the period, the bus time per "
            "period with worst-case stuffing, the sampling-to-voltage chain of every joint and "
            "the verdict. The bounds come from an offset-aware analysis of every frame and job "
            "over the run's cycles (docs/analysis.md); `rtemu bus rta` shows the same chain "
            "bounds. Never more optimistic than `rtemu run` observes. Exit status 1 when a "
            "chain misses its deadline."
        ),
    )
    parser.add_argument("scenario", nargs="?", default="paper-1ms",
                        help="shipped scenario name or .toml path (default paper-1ms)")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.add_argument("--explain", type=int, metavar="JOINT",
                        help="print the critical chain of JOINT step by step: each frame and "
                             "job, its release, start and finish bounds and the interference "
                             "counted")
    parser.set_defaults(func=_do_budget, command="budget")


def _us(ns: int | None) -> object:
    return "unbounded" if ns is None else ns / 1000


def budget_text(b) -> str:
    """The budget as text: verdict first, then the tables."""
    from rtemu.cli._common import format_table

    worst = [c.chain_bound_ns for c in b.chains]
    if b.verdict == "meets":
        top = max(worst)
        head = (f"{b.scenario}: MEETS its {b.deadline_ns / 1000:g} us deadline statically: "
                f"worst sampling-to-voltage bound {top / 1000:.1f} us, "
                f"{(b.deadline_ns - top) / 1000:.1f} us to spare")
    else:
        head = f"{b.scenario}: MISSES its {b.deadline_ns / 1000:g} us deadline statically:\n  " \
            + "\n  ".join(b.reasons)
    rows = [[t.node, t.task, t.ops["mul"], t.ops["add"], t.ops["div"], t.ops["cmp"],
             t.cost_ns / 1000, _us(t.bound_ns)] for t in b.tasks]
    jobs = format_table(["node", "job", "mul", "add", "div", "cmp", "cost us", "bound us"], rows)
    node_rows = [[n, d["processor"], d["work_per_period_ns"] / 1000, b.period_ns / 1000,
                  100 * d["utilization"]] for n, d in b.nodes.items()]
    nodes = format_table(["node", "processor", "work/period us", "period us", "share %"],
                         node_rows)
    frame_rows = [[f.name, f"0x{f.arbitration_id:03X}", f.n_bytes, f.period_cycles,
                   f.c_ns / 1000, _us(f.response_ns)] for f in b.frames]
    frames = format_table(["frame", "id", "bytes", "every", "C us", "worst latency us"],
                          frame_rows)
    chain_rows = [[c.joint, c.node, _us(c.release_ns), _us(c.job_ns), _us(c.chain_bound_ns),
                   c.deadline_ns / 1000, "yes" if c.met else "NO"] for c in b.chains]
    chains = format_table(["joint", "node", "release us", "job us", "chain us", "deadline us",
                           "fits"], chain_rows)
    bus = (f"bus time per period (worst-case stuffing): {b.bus_ns_per_period / 1000:.2f} us "
           f"every cycle, {b.bus_ns_worst_cycle / 1000:.2f} us in a cycle with status and "
           f"heartbeats, of {b.period_ns / 1000:g} us")
    return "\n\n".join([head, "jobs\n" + jobs, "processors\n" + nodes, bus, "frames\n" + frames,
                        "critical chain per joint (sampling -> voltage received)\n" + chains])


def _do_budget(args: argparse.Namespace) -> int:
    import json

    from rtemu.engine.analysis import analyse
    from rtemu.engine.budget import static_budget
    from rtemu.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    a = analyse(scenario)
    if args.explain is not None:
        from rtemu.engine.analysis.explain import explain_chain

        print(explain_chain(a, args.explain))
        chain = a.chains[args.explain]
        return 0 if chain.bound_ns is not None and chain.bound_ns <= scenario.deadline_ns else 1
    b = static_budget(scenario, a)
    if args.json:
        print(json.dumps(b.as_dict(), indent=2))
    else:
        print(budget_text(b))
    return 0 if b.verdict == "meets" else 1
