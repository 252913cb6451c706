"""The static budget of a scenario: worst-case costs, bus bounds and sampling-to-voltage chains.

No simulation. Per job the worst-case op counts (closed forms of the kernels, safeguard and
adaptive branches included) costed on the node's profile plus its frame handling; per frame and
job the offset-aware bounds of :mod:`rtemu.engine.analysis` over the run's cycles (cycle 0,
status and heartbeat cycles and what they leave queued included); per joint the chain from
sampling to the voltage's arrival. The budget is never more optimistic than a run
(docs/analysis.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from firmware_model import OpCount
from rtemu.engine.analysis.ops import PD_WORST, joint_job_ops  # re-exported: their old home
from rtemu.scenario import Scenario

__all__ = ["PD_WORST", "Budget", "ChainBound", "FrameBound", "TaskBound", "joint_job_ops",
           "static_budget"]

if TYPE_CHECKING:
    from rtemu.engine.analysis import Analysis

@dataclass(frozen=True, slots=True)
class TaskBound:
    """One task of a node: worst-case ops, cost and response bound (None: unbounded)."""

    node: str
    task: str
    joint: int | None
    ops: dict[str, int]
    cost_ns: int
    bound_ns: int | None


@dataclass(frozen=True, slots=True)
class FrameBound:
    """One message: worst-case time on the bus and worst latency from t_k (None: unbounded)."""

    name: str
    arbitration_id: int
    n_bytes: int
    period_cycles: int
    c_ns: int
    response_ns: int | None
    is_fd: bool = False


@dataclass(frozen=True, slots=True)
class ChainBound:
    """Sampling to voltage arrival for one joint: release, job response, voltage frame."""

    joint: int
    node: str
    release_ns: int | None
    job_ns: int | None
    chain_bound_ns: int | None
    deadline_ns: int

    @property
    def met(self) -> bool:
        """True when the chain is bounded within the deadline."""
        return self.chain_bound_ns is not None and self.chain_bound_ns <= self.deadline_ns


@dataclass(frozen=True, slots=True)
class Budget:
    """The static check of a scenario.

    Attributes
    ----------
    scenario : str
    period_ns, deadline_ns : int
    tasks : list of TaskBound
    nodes : dict
        Per node: processor, worst work per period (ns), its share of the period.
    frames : list of FrameBound
    bus_ns_per_period : int
        Worst-case bus time of the frames sent every cycle.
    bus_ns_worst_cycle : int
        Same, in a cycle that also carries the status and heartbeat frames.
    chains : list of ChainBound
    verdict : str
        ``meets`` or ``misses``.
    reasons : list of str
        What does not fit, in words.
    """

    scenario: str
    period_ns: int
    deadline_ns: int
    tasks: list[TaskBound]
    nodes: dict[str, dict[str, Any]]
    frames: list[FrameBound]
    bus_ns_per_period: int
    bus_ns_worst_cycle: int
    chains: list[ChainBound]
    verdict: str
    reasons: list[str]

    def as_dict(self) -> dict[str, Any]:
        """The ``rtemu budget --json`` document."""
        d = asdict(self)
        d["chains"] = [{**asdict(c), "met": c.met} for c in self.chains]
        return d


def static_budget(s: Scenario, analysis: Analysis | None = None) -> Budget:
    """The static budget of ``s`` (see the module docstring); ``analysis`` is
    :func:`rtemu.engine.analysis.analyse` of ``s`` when already at hand."""
    from rtemu.engine.analysis import analyse
    from rtemu.engine.analysis.model import HEARTBEAT, PLAIN
    from rtemu.engine.frames import HEARTBEAT_EVERY, STATUS_EVERY

    a = analyse(s) if analysis is None else analysis
    m = a.model
    period, deadline = s.period_ns, s.deadline_ns
    reasons = list(a.reasons)
    unbounded = bool(a.reasons)

    tasks = []
    nodes: dict[str, dict[str, Any]] = {}
    for spec in s.nodes:
        mine = [(task, cost, bound) for (node, task), (cost, bound) in a.tasks.items()
                if node == spec.name]
        for task, cost, bound in mine:
            joint = None if task == "host" else int(task[1:])
            ops = m.job_ops.get((spec.name, task), OpCount())
            tasks.append(TaskBound(spec.name, task, joint, ops.as_dict(), cost,
                                   None if unbounded else bound))
        work = sum(st.c_max for st in m.templates[PLAIN] if st.resource == spec.name)
        nodes[spec.name] = {"processor": str(_model_name(spec)), "work_per_period_ns": work,
                            "utilization": work / period}
        if work > period:
            reasons.append(f"{spec.name}: worst work per period {work / 1000:.1f} us exceeds "
                           f"the {period / 1000:g} us period on {_model_name(spec)}")

    every = {}
    for name in a.frames:
        every[name] = (HEARTBEAT_EVERY if name.startswith("HB_") else
                       STATUS_EVERY if name.startswith("STATUS") else 1)
    c_ns = {st.name: st.c_max for steps in m.templates.values() for st in steps
            if st.kind == "frame"}
    frames = [FrameBound(n, m.messages[n].arbitration_id, len(m.messages[n].data), every[n],
                         c_ns[n], None if unbounded else a.frames[n],
                         bool(m.messages[n].is_fd))
              for n in sorted(a.frames, key=lambda n: m.messages[n].arbitration_id)]
    per_cycle = sum(st.c_max for st in m.templates[PLAIN] if st.kind == "frame")
    worst_cycle = sum(st.c_max for st in m.templates[HEARTBEAT] if st.kind == "frame")

    chains = []
    for j in s.plant.active_joints:
        node = m.controller[j]
        c = a.chains[j]
        bound = None if unbounded else c.bound_ns
        job = a.tasks.get((node, f"j{j}"), (0, None))[1]
        cb = ChainBound(j, node, None if unbounded else a.releases.get((node, f"j{j}")),
                        None if unbounded else job, bound, deadline)
        chains.append(cb)
    for cb in chains:
        if not cb.met:
            reasons.append(f"joint {cb.joint}: sampling-to-voltage bound "
                           f"{'unbounded' if cb.chain_bound_ns is None else f'{cb.chain_bound_ns / 1000:.1f} us'} "  # noqa: E501
                           f"exceeds the {deadline / 1000:g} us deadline")
    verdict = "meets" if not reasons else "misses"
    return Budget(s.name, period, deadline, tasks, nodes, frames, per_cycle, worst_cycle,
                  chains, verdict, reasons)


def _model_name(spec) -> str:
    from rtemu.engine import system

    return system.processor_model(spec).name
