"""Text tables of a run summary: the verdict line, per-node, bus and per-joint tables."""

from __future__ import annotations

from typing import Any

from rtemu.report.text import format_table


def verdict_line(summary: dict[str, Any]) -> str:
    """The verdict first: meets the budget or not, and by how much."""
    name = summary["scenario"]
    deadline_us = summary["deadline_ns"] / 1000
    state = "" if summary.get("complete", False) else " (INCOMPLETE: interrupted run)"
    worst = summary.get("worst_chain_ns")
    if summary["verdict"] == "meets":
        if worst is None:
            return f"{name}: MEETS its {deadline_us:g} us deadline (no voltage frames){state}"
        spare = summary["deadline_ns"] - worst
        return (
            f"{name}: MEETS its {deadline_us:g} us deadline in every one of "
            f"{summary['cycles']} cycles: worst voltage arrival {worst / 1000:.1f} us after "
            f"sampling, {spare / 1000:.1f} us ({100 * spare / summary['deadline_ns']:.0f} %) "
            f"to spare{state}"
        )
    causes = ", ".join(f"{c} {n}" for c, n in summary["misses_by_cause"].items() if n)
    late = summary.get("worst_lateness_ns")
    late_text = f", worst {late / 1000:.1f} us late" if late is not None else ""
    return (
        f"{name}: MISSES its {deadline_us:g} us deadline: {summary['misses']} misses in "
        f"{summary['cycles']} cycles ({causes}){late_text}{state}"
    )


def node_tables(summary: dict[str, Any]) -> str:
    """One table per node: utilisation, worst and mean response per task, misses."""
    blocks = []
    for name, node in summary["nodes"].items():
        head = (
            f"node {name} ({node['processor']}): utilisation mean "
            f"{100 * node['utilization_mean']:.1f} %, max {100 * node['utilization_max']:.1f} %"
        )
        rows = [
            [task, t["jobs"], t["worst_cost_ns"] / 1000, t["worst_response_ns"] / 1000,
             t["mean_response_ns"] / 1000, t["misses"]]
            for task, t in node["tasks"].items()
        ]
        table = format_table(
            ["task", "jobs", "worst cost us", "worst resp us", "mean resp us", "misses"], rows
        )
        blocks.append(head + "\n" + table)
    return "\n\n".join(blocks)


def bus_table(summary: dict[str, Any]) -> str:
    """The bus: timing model, load, worst frame latency, frames."""
    bus = summary["bus"]
    rows = [[bus["timing"], 100 * bus["load_mean"], 100 * bus["load_max"],
             bus["worst_frame_latency_ns"] / 1000, bus["frames"], bus.get("dropped", 0)]]
    return "bus\n" + format_table(
        ["timing", "load mean %", "load max %", "worst latency us", "frames", "dropped"], rows
    )


def joint_table(summary: dict[str, Any]) -> str:
    """Per joint: controller, structure, tracking error and final identification loss."""
    rows = []
    for joint, j in summary["joints"].items():
        share = j.get("adaptive_share")
        # an adaptive law with a guard: say how much of the run it was in charge
        law = j["law"] if share is None else f"{j['law']} ({100 * share:.0f} % in charge)"
        rows.append([
            joint, j["controller"], j["structure"], law,
            _milli(j["rms_tracking_error_rad"]), _milli(j["max_tracking_error_rad"]),
            j["final_loss"],
            None if j["worst_chain_ns"] is None else j["worst_chain_ns"] / 1000,
        ])
    return "joints\n" + format_table(
        ["joint", "node", "structure", "law", "rms err mrad", "max err mrad", "final loss",
         "worst chain us"],
        rows,
    )


def _milli(value: float | None) -> float | None:
    # None: not measured in this process (a live run's plant elsewhere)
    return None if value is None else 1000 * value


def summary_text(summary: dict[str, Any]) -> str:
    """Everything ``rtemu run`` prints after the run: verdict first, then the tables."""
    return "\n\n".join(
        [verdict_line(summary), node_tables(summary), bus_table(summary), joint_table(summary)]
    )
