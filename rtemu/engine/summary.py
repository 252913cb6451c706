"""The summary of a run (summary.json): verdict, nodes, bus, joints, from an Emulation's state."""

from __future__ import annotations

import math
from typing import Any, Protocol


class RunState(Protocol):
    """What a summary reads off a run (:class:`rtemu.engine.run.Emulation` is one); the
    summary depends on this shape, not on the run loop. Optional too: ``interrupted: bool``
    (stopped cleanly before its end: Ctrl-C, SIGTERM) and ``failure: str | None`` (the one-line
    text of the exception a run failed with)."""

    scenario: Any
    monitor: Any
    processors: dict[str, Any]
    controllers: list[Any]
    plant: Any
    sim: Any
    bus_stats: Any
    structures: dict[int, str]
    worst_chain: dict[int, int | None]
    err_sq: Any
    err_max: Any
    cycles_done: int
    complete: bool
    wall_s: float
    worst_lateness: int | None


#: the states of a run a summary records (``state``); only the first two carry a verdict
STATES = ("finished", "interrupted", "running", "failed")


def run_state(emu: RunState) -> str:
    """``finished``, ``interrupted`` (stopped cleanly), ``failed`` or ``running`` (the summary
    written at the start, and what a killed run leaves)."""
    if emu.complete:
        return "finished"
    if getattr(emu, "failure", None):
        return "failed"
    if getattr(emu, "interrupted", False):
        return "interrupted"
    return "running"


def verdict_fields(emu: RunState, state: str) -> dict[str, Any]:
    """The verdict of a run and the cycles it covers: ``meets`` or ``misses`` only for a
    finished run or a cleanly interrupted one that ran at least one cycle (its verdict then
    covers those cycles only and ``verdict_scope`` says so); ``None`` otherwise."""
    n, planned = emu.cycles_done, emu.scenario.n_cycles
    if state == "finished" or (state == "interrupted" and n > 0):
        verdict = "meets" if emu.monitor.count == 0 else "misses"
        scope = (f"all {n} cycles" if state == "finished"
                 else f"the first {n} of {planned} planned cycles (interrupted)")
        return {"verdict": verdict, "verdict_cycles": n, "verdict_scope": scope}
    why = {"running": "the run has not finished (or was killed)",
           "failed": "the run failed", "interrupted": "interrupted before its first cycle"}
    return {"verdict": None, "verdict_cycles": 0, "verdict_scope": f"none: {why[state]}"}


def build_summary(emu: RunState) -> dict[str, Any]:
    """The summary of ``emu`` as it stands (complete or not); see :func:`verdict_fields`."""
    s = emu.scenario
    n = emu.cycles_done
    mon = emu.monitor
    state = run_state(emu)
    nodes = {}
    for spec in s.nodes:
        proc = emu.processors.get(spec.name)
        if proc is None:  # an external node (a live run): its figures are in its own run
            continue
        mean, peak = proc.utilization(n)
        nodes[spec.name] = {
            "processor": proc.model.name,
            "utilization_mean": mean,
            "utilization_max": peak,
            "tasks": {
                task: {
                    "jobs": st.jobs,
                    "worst_response_ns": st.worst_response_ns,
                    "mean_response_ns": st.mean_response_ns,
                    "worst_cost_ns": st.worst_cost_ns,
                    "misses": st.misses,
                }
                for task, st in proc.stats.items()
            },
        }
    bus = {"timing": s.bus.timing, "load_mean": 0.0, "load_max": 0.0,
           "worst_frame_latency_ns": 0, "worst_queuing_ns": 0, "frames": 0, "dropped": 0,
           "error_frames": 0}
    st = emu.bus_stats
    if st is not None:  # the medium's statistics, taken when the run ended
        load_sum, load_peak = st.load_over(n)
        bus.update(
            load_mean=(load_sum / n) if n else 0.0,
            load_max=load_peak,
            worst_frame_latency_ns=max((i.worst_response_ns for i in st.per_id.values()),
                                       default=0),
            worst_queuing_ns=st.worst_queuing_ns, frames=st.frames, dropped=st.dropped,
            error_frames=st.error_frames)
    bus["late_voltages_dropped_by_plant"] = (int(emu.plant.dropped_late)
                                             if emu.plant is not None else None)
    live = getattr(emu, "live", None)
    # samples of the tracking error per joint: every cycle, or the external plant's encoder
    # frames that came in; None where this process has no reference to track (the plant alone)
    err_n = live.err_n if live is not None and live.plant_external else None
    tracked = getattr(emu, "_track_here", True) or err_n is not None
    joints = {}
    for node in emu.controllers:
        work = node.work
        for i, j in enumerate(node.joints):
            m = n if err_n is None else int(err_n[j - 1])
            rms = (math.sqrt(emu.err_sq[j - 1] / m) if m else 0.0) if tracked else None
            switches = [(c, a) for c, jj, a in node.guard_log if jj == j]
            joints[str(j)] = {
                "controller": node.name,
                "structure": emu.structures[j],
                "law": s.control.law,
                "rms_tracking_error_rad": rms,
                "max_tracking_error_rad": float(emu.err_max[j - 1]) if tracked else None,
                "final_loss": float(work.loss[i]),
                "updates": int(work.updates[i]),
                "worst_chain_ns": emu.worst_chain[j],
                "adaptive_at_end": bool(work.active[i]) if s.control.law == "stpp" else None,
                "adaptive_share": (_adaptive_share(switches, n)
                                   if s.control.law == "stpp" else None),
                "guard_switches": [{"cycle": c, "adaptive": a} for c, a in switches[:20]],
                "guard_switch_count": len(switches),
            }
    chains = [v for v in emu.worst_chain.values() if v is not None]
    out = {
        "scenario": s.name,
        "description": s.description,
        "complete": bool(emu.complete),
        "state": state,
        "seed": s.seed,
        "period_ns": s.period_ns,
        "deadline_ns": s.deadline_ns,
        "overrun": s.overrun,
        "emulated_s": n * s.period_ns / 1e9,
        "wall_s": emu.wall_s,
        "cycles": n,
        "cycles_planned": s.n_cycles,
        **verdict_fields(emu, state),
        "failure": getattr(emu, "failure", None),
        "misses": mon.count,
        "misses_by_cause": dict(mon.by_cause),
        "skipped_releases": mon.skipped,
        "worst_lateness_ns": emu.worst_lateness,
        "worst_chain_ns": max(chains) if chains else None,
        "nodes": nodes,
        "bus": bus,
        "joints": joints,
        "plant_limit_events": len(emu.sim.events) if emu.sim is not None else None,
        "frame_log": s.bus.log,
        **({"outputs": emu.outputs.as_dict()} if getattr(emu, "outputs", None) else {}),
    }
    if live is not None:
        out["live"] = live.summary()
    return out


def _adaptive_share(switches: list[tuple[int, bool]], n_cycles: int) -> float:
    """Share of the run's cycles in which the adaptive law (not the fallback) was in charge,
    from the guard's switches (cycle, adaptive after the switch); the law starts guarded."""
    if n_cycles <= 0:
        return 0.0
    on, since, active = 0, 0, False
    for cycle, adaptive in switches:
        c = min(max(cycle, 0), n_cycles)
        if active:
            on += c - since
        active, since = adaptive, c
    if active:
        on += n_cycles - since
    return on / n_cycles
