"""The static budget of a scenario: worst-case costs, bus bounds and sampling-to-voltage chains.

No simulation. Per job the worst-case op counts (closed forms of the kernels, safeguard and
adaptive branches included) costed on the node's profile plus its frame handling; per
processor the sum per period; per frame a worst-case latency (CAN: the Davis et al. analysis
with queuing jitter; the FIFO backplane: every frame of the worst cycle ahead of it); per joint
the chain from sampling to the voltage's arrival. Each bound covers what the emulation can
observe (cycle 0 included, when the setpoints of the first cycle are computed in that cycle):
the budget is never more optimistic than a run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import can

from firmware_model import OpCount
from rtemu.engine import system
from rtemu.engine.frames import encoder_message, needed_messages
from rtemu.scenario import Scenario

#: Worst-case ops of the PD law per joint and sample (rtemu.control.pd: 3 mul, 4 add, and
#: 2 compares when the clamp does not fire; the engine sends no feed-forward).
PD_WORST = OpCount(mul=3, add=4, cmp=2)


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
        Worst-case bus time of the frames sent every cycle (worst-case stuffing).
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


def joint_job_ops(s: Scenario, joint: int) -> OpCount:
    """Worst-case ops of one joint job: RLS (safeguard firing), law, glue."""
    from rtemu.engine.work import GLUE_OPS
    from rtemu.ident import make_structure, ops_per_update

    p = s.ident_for(joint)
    st = make_structure(p.structure, na=p.na, nb=p.nb, nc=p.nc, nk=p.nk, m=p.m)
    ops = ops_per_update(st, safeguard_active=True) + PD_WORST + GLUE_OPS
    if s.control.law == "stpp":
        from rtemu.control.stpp import ops_per_step

        # the same options as the run's law (rtemu.engine.system.make_stpp); a (wn, zeta)
        # spec gives deg Am = 2. The adaptive branch is the dearest of the three.
        c = s.control
        ops = ops + ops_per_step(p.na, p.nb, p.nk, integral=True, am_degree=2,
                                 check_r_stable=c.stpp_check_r_stable,
                                 ramp_tracking=c.stpp_ramp_tracking, branch="adaptive")
    return ops


def static_budget(s: Scenario) -> Budget:
    """The static budget of ``s`` (see the module docstring)."""
    from rtemu.engine.frames import Codec, frame_bytes_of
    from rtemu.engine.work import HOST_OPS_PER_JOINT

    codec = Codec(s)
    period, deadline = s.period_ns, s.deadline_ns
    reasons: list[str] = []
    timing = system.worst_timing(s)
    msgs = needed_messages(s.plant.active_joints, len(s.boards))
    length = {n: frame_bytes_of(codec, n) for n, _ in msgs}
    ident = {n: codec.frame_id(n) for n, _ in msgs}
    c_of = {n: int(timing.frame_ns(can.Message(arbitration_id=ident[n], is_extended_id=False,
                                               data=bytes(length[n])))) for n, _ in msgs}
    per_cycle = sum(c_of[n] for n, p in msgs if p == 1)
    worst_cycle = sum(c_of[n] for n, _ in msgs)

    # --- processors ---------------------------------------------------------------------
    tasks: list[TaskBound] = []
    nodes: dict[str, dict[str, Any]] = {}
    job_bound: dict[str, int | None] = {}
    for index, spec in enumerate(s.nodes):
        model = system.processor_model(spec)
        remote = tuple(j for j in s.plant.active_joints if j not in spec.joints)
        charge = system.frame_charges(model, length.__getitem__, spec.joints, remote)
        own: list[tuple[str, int | None, OpCount, int]] = []
        if index == 0:
            # cycle 0 computes the setpoints of cycles 0 and 1
            ops = HOST_OPS_PER_JOINT * (2 * len(s.plant.active_joints))
            own.append(("host", None, ops, charge.sync + 2 * charge.setpoints))
        for pos, j in enumerate(spec.joints):
            extra = charge.job
            if index > 0 and pos == len(spec.joints) - 1:
                extra += 2 * charge.status  # status and heartbeat, on the board's last job
            own.append((f"j{j}", j, joint_job_ops(s, j), extra))
        costs = [model.cost_ns(ops) + extra for _, _, ops, extra in own]
        total = sum(costs)
        bounded = total <= period
        if not bounded:
            reasons.append(f"{spec.name}: worst work per period {total / 1000:.1f} us exceeds "
                           f"the {period / 1000:g} us period on {model.name}")
        for (task, j, ops, _), cost in zip(own, costs, strict=True):
            # non-preemptive FIFO, processor idle at each release instant when total <= T:
            # a job waits at most for every other job of its cycle
            bound = total if bounded else None
            tasks.append(TaskBound(spec.name, task, j, ops.as_dict(), cost, bound))
            job_bound[task] = bound
        nodes[spec.name] = {"processor": model.name, "work_per_period_ns": total,
                            "utilization": total / period}
    host_bound = job_bound.get("host")
    if host_bound is not None and host_bound > period:
        reasons.append(f"host job bound {host_bound / 1000:.1f} us exceeds the period")

    # --- bus ----------------------------------------------------------------------------
    frames_bound = _bus_bounds(s, msgs, ident, length, c_of, timing, job_bound, host_bound,
                               per_cycle, worst_cycle, reasons)

    # --- chains -------------------------------------------------------------------------
    chains = []
    for j in s.plant.active_joints:
        node = s.controller_of(j)
        # a bus that cannot carry a cycle's frames bounds none of them (absent: unbounded)
        enc = frames_bound.get(encoder_message(j))
        if node is s.host:
            sp = host_bound  # computed on the node itself
        else:
            sp = frames_bound.get(f"SP_J{j}")
        release = None if enc is None or sp is None else max(enc, sp)
        jb = job_bound[f"j{j}"]
        volt = frames_bound.get(("chain", j))
        chain = None if release is None or jb is None or volt is None else volt
        cb = ChainBound(j, node.name, release, jb, chain, deadline)
        if not cb.met:
            reasons.append(f"joint {j}: sampling-to-voltage bound "
                           f"{'unbounded' if chain is None else f'{chain / 1000:.1f} us'} "
                           f"exceeds the {deadline / 1000:g} us deadline")
        chains.append(cb)
    fb = [FrameBound(n, ident[n], length[n], p, c_of[n], frames_bound.get(n)) for n, p in msgs]
    verdict = "meets" if not reasons else "misses"
    return Budget(s.name, period, deadline, tasks, nodes, fb, per_cycle, worst_cycle, chains,
                  verdict, reasons)


def _bus_bounds(s, msgs, ident, length, c_of, timing, job_bound, host_bound, per_cycle,
                worst_cycle, reasons) -> dict:
    """Worst latency from t_k per message, and per joint the voltage arrival (key ("chain", j))."""
    period = s.period_ns
    out: dict = {}
    if getattr(timing, "arbitration", "id") == "fifo":
        # FIFO: a frame waits at most for every frame of the worst cycle (itself included),
        # provided the bus is never backlogged across cycles (worst cycle <= period).
        if worst_cycle > period:
            reasons.append(f"bus: the worst cycle needs {worst_cycle / 1000:.1f} us of the "
                           f"{period / 1000:g} us period")
            return out
        b = worst_cycle
        for n, _ in msgs:
            out[n] = b
        sp_arrival = None if host_bound is None else host_bound + b
        for n, _ in msgs:
            if n.startswith("SP_J"):
                out[n] = sp_arrival
        for j in s.plant.active_joints:
            jb = job_bound[f"j{j}"]
            sp = host_bound if s.controller_of(j) is s.host else sp_arrival
            if jb is None or sp is None:
                continue
            out[("chain", j)] = max(b, sp) + jb + b
        return out
    # Priority arbitration: Davis et al. with queuing jitter (offset of queuing after t_k),
    # iterated because voltage jitter depends on setpoint latency and vice versa.
    from rtemu.bus.rta import RtaFrame, analyse

    tau = timing.bits_ns(1) if hasattr(timing, "bits_ns") else 1
    jitter = dict.fromkeys((n for n, _ in msgs), 0)
    for n, _ in msgs:
        if n.startswith("SP_J") and host_bound is not None:
            jitter[n] = host_bound
        if n.startswith("STATUS") or n.startswith("HB_DSP"):
            jitter[n] = max((b for b in job_bound.values() if b is not None), default=0)
    result: dict[str, int | None] = {}
    for _ in range(50):
        order = sorted(msgs, key=lambda m: ident[m[0]])
        frames = [RtaFrame(n, ident[n], length[n], p * period, jitter[n], p * period)
                  for n, p in order]
        res = analyse(frames, [c_of[n] for n, _ in order], tau)
        result = {r.frame.name: r.response_ns for r in res}
        changed = False
        for j in s.plant.active_joints:
            jb = job_bound[f"j{j}"]
            enc = result[encoder_message(j)]
            sp = host_bound if s.controller_of(j) is s.host else result[f"SP_J{j}"]
            if jb is None or enc is None or sp is None:
                continue
            new = max(enc, sp) + jb  # the voltage frame is queued at most this late
            if new != jitter[f"VOLT_J{j}"]:
                jitter[f"VOLT_J{j}"] = new
                changed = True
        if not changed:
            break
    out.update(result)
    for j in s.plant.active_joints:
        if job_bound[f"j{j}"] is not None:
            out[("chain", j)] = result.get(f"VOLT_J{j}")
    unbounded = [n for n, v in result.items() if v is None]
    if unbounded:
        reasons.append(f"bus: no bounded latency for {', '.join(unbounded)} (load of the "
                       f"higher-priority frames reaches 100 %)")
    return out
