"""What a scenario's computer does in one sampling cycle, as data for the static analysis.

Per cycle type (the first cycle, a heartbeat cycle, a status cycle, an ordinary one) a list of
:class:`Step` records: every frame queued and every job released, its resource (the bus or a
node's processor), its worst and best time there, what releases it (a fixed offset from t_k, or
the completion of other steps) and the order of sends made by one event. The numbers come from
the same places the emulation takes them: the codec's messages on the scenario's timing model
(:mod:`rtemu.engine.system`), :func:`rtemu.engine.system.frame_charges`, the closed-form
worst-case op counts of the jobs (:func:`rtemu.engine.budget.joint_job_ops`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rtemu.engine import system
from rtemu.engine.frames import HEARTBEAT_EVERY, STATUS_EVERY, Codec
from rtemu.scenario import Scenario

#: Cycle types: the first cycle (setpoints of cycles 0 and 1, heartbeats, status), a heartbeat
#: cycle (also a status cycle), a status cycle, an ordinary cycle.
FIRST, HEARTBEAT, STATUS, PLAIN = "F", "H", "S", "N"
BUS = "bus"


def cycle_type(k: int) -> str:
    """The type of cycle ``k`` (0-based)."""
    if k == 0:
        return FIRST
    if k % HEARTBEAT_EVERY == 0:
        return HEARTBEAT
    if k % STATUS_EVERY == 0:
        return STATUS
    return PLAIN


@dataclass(frozen=True, slots=True)
class Step:
    """One frame or job of a cycle.

    Attributes
    ----------
    label : tuple
        Identity within the cycle: ``("frame", name, serves)`` (``serves``: 0 for the cycle's
        own frames, 1 for the setpoints of the next cycle) or ``("job", node, task)``.
    kind : str
        ``frame`` or ``job``.
    name : str
        Message name, or the task (``host``, ``j2``).
    resource : str
        ``bus`` or the node's name.
    key : int
        Arbitration key of a frame (lower wins), 0 for jobs.
    c_max, c_min : int
        Worst and best time on the resource (ns).
    offset : int or None
        Release at t_k + offset (a source), or None: released by ``preds``.
    preds : tuple
        What must have completed for the release: ``(dcycle, label)`` pairs (``dcycle`` 0 for
        this cycle, -1 for the previous one); a predecessor outside the analysed span completed
        before it began.
    event : int
        Id of the event that sends or releases it (-1: none shared); ``rank`` its place among
        that event's sends.
    rank : int
    joint : int or None
    ahead : int
        Best-case time of the frames sent by the same event that surely go first (higher
        priority, or sent earlier on a first-come-first-served bus): they are queued at the same
        instant, so this frame starts no earlier than its release plus that.
    """

    label: tuple
    kind: str
    name: str
    resource: str
    key: int
    c_max: int
    c_min: int
    offset: int | None
    preds: tuple
    event: int = -1
    rank: int = 0
    joint: int | None = None
    ahead: int = 0


@dataclass(slots=True)
class SystemModel:
    """The cycle templates of a scenario and what the analysis needs around them.

    Attributes
    ----------
    period_ns, deadline_ns, n_cycles : int
    fifo : dict
        Per resource: True when served first come first served (processors, the backplane),
        False for arbitration by identifier.
    templates : dict
        Cycle type -> list of :class:`Step` in causal order.
    joints : tuple of int
        Active joints.
    controller : dict
        Joint -> node name.
    unbounded : list of str
        Why no finite bound exists (bit errors), empty otherwise.
    timing : object
        The scenario's timing model.
    """

    period_ns: int
    deadline_ns: int
    n_cycles: int
    fifo: dict[str, bool]
    templates: dict[str, list[Step]]
    joints: tuple[int, ...]
    controller: dict[int, str]
    unbounded: list[str] = field(default_factory=list)
    timing: object = None
    messages: dict = field(default_factory=dict)
    job_ops: dict = field(default_factory=dict)


def _timings(s: Scenario):
    """(timing for the worst length, timing for the best length) of the scenario's frames."""
    from rtemu.bus.timing import CanFdTiming, CanTiming

    run = system.make_timing(s)
    if s.bus.timing not in ("can", "canfd") or s.bus.stuffing != "exact":
        return run, run  # lengths do not depend on the payload's bits
    b = s.bus
    if b.timing == "can":
        return CanTiming(b.bitrate, "worst"), CanTiming(b.bitrate, "none")
    return (CanFdTiming(b.bitrate, b.data_bitrate, "worst"),
            CanFdTiming(b.bitrate, b.data_bitrate, "none"))


def sample_messages(s: Scenario, codec: Codec) -> dict:
    """One message of every kind the run sends, as the codec builds it (name -> can.Message)."""
    out = {"SYNC": codec.sync_msg(0)}
    for msg in codec.encoder_msgs(0, [0] * 6):
        out[codec.names_by_id[msg.arbitration_id]] = msg
    for j in s.plant.active_joints:
        out[f"SP_J{j}"] = codec.setpoint_msg(0, j, 0.0, 0.0)
        out[f"VOLT_J{j}"] = codec.voltage_msg(0, j, 0.0)
    for i in range(1, len(s.boards) + 1):
        out[f"STATUS_DSP{i}"] = codec.status_msg(i, 0)
        out[f"HB_DSP{i}"] = codec.heartbeat_msg(f"DSP{i}")
    out["HB_HOST"] = codec.heartbeat_msg("HOST")
    out["HB_PLANT"] = codec.heartbeat_msg("PLANT")
    return out


def _ahead(steps: list[Step], fifo: bool) -> list[Step]:
    """``steps`` with :attr:`Step.ahead` set."""
    import dataclasses

    out = []
    for n, st in enumerate(steps):
        if st.event < 0 or st.kind != "frame":
            out.append(st)
            continue
        ahead = 0
        for m, x in enumerate(steps):
            if x.event != st.event or x.kind != "frame" or m == n:
                continue
            first = (x.rank < st.rank) if fifo else (x.key < st.key or (x.key == st.key
                                                                        and m < n))
            if first:
                ahead += x.c_min
        out.append(dataclasses.replace(st, ahead=ahead))
    return out


def build_model(s: Scenario, *, job_cost_ns: int | None = None) -> SystemModel:
    """The :class:`SystemModel` of scenario ``s``.

    Parameters
    ----------
    s : Scenario
    job_cost_ns : int, optional
        Use this worst (and best) cost for every joint job instead of the costed op counts
        (``rtemu bus rta --dsp-us`` on a built-in layout).
    """
    from functools import partial

    from rtemu.bus._medium_base import _arbitration_key
    from rtemu.engine.analysis.ops import joint_job_min_ops, joint_job_ops
    from rtemu.engine.frames import frame_bytes_of
    from rtemu.engine.work import HOST_OPS_PER_JOINT

    codec = Codec(s)
    worst, best = _timings(s)
    msgs = sample_messages(s, codec)
    c_max = {n: int(worst.frame_ns(m)) for n, m in msgs.items()}
    c_min = {n: int(best.frame_ns(m)) for n, m in msgs.items()}
    key = {n: _arbitration_key(m) for n, m in msgs.items()}
    fifo = {BUS: getattr(worst, "arbitration", "id") == "fifo"}
    joints = s.plant.active_joints
    size = partial(frame_bytes_of, codec)
    controller = {j: s.controller_of(j).name for j in joints}
    job_ops: dict = {}

    def frame(name: str, offset, preds, event, rank, serves=0, joint=None) -> Step:
        return Step(("frame", name, serves), "frame", name, BUS, key[name], c_max[name],
                    c_min[name], offset, tuple(preds), event, rank, joint)

    templates: dict[str, list[Step]] = {}
    for typ in (FIRST, HEARTBEAT, STATUS, PLAIN):
        steps: list[Step] = []
        hb = typ in (FIRST, HEARTBEAT)
        status = typ != PLAIN
        # t_k: the plant's encoder frames (and heartbeat), then the host's SYNC (and heartbeat)
        at_tk = [codec.names_by_id[m.arbitration_id] for m in codec.encoder_msgs(0, [0] * 6)]
        if hb:
            at_tk.append("HB_PLANT")
        at_tk.append("SYNC")
        if hb:
            at_tk.append("HB_HOST")
        for rank, name in enumerate(at_tk):
            steps.append(frame(name, 0, (), 0, rank))
        event = 1
        models = {}
        for index, spec in enumerate(s.nodes):
            model = models[spec.name] = system.processor_model(spec)
            fifo[spec.name] = True
            remote = tuple(j for j in joints if j not in spec.joints)
            charge = system.frame_charges(model, size, spec.joints, remote,
                                            codec.encoder_message)
            if index == 0:
                n_sets = 2 if typ == FIRST else 1
                ops = HOST_OPS_PER_JOINT * (n_sets * len(joints))
                extra = charge.sync + n_sets * charge.setpoints
                # the setpoint kernel's count does not depend on the data: best = worst
                cost = low = int(model.cost_ns(ops)) + extra
                job_ops[(spec.name, "host")] = ops
                steps.append(Step(("job", spec.name, "host"), "job", "host", spec.name, 0, cost,
                                  low, 0, ()))
                sends = [(0, j) for j in joints if j in remote] if typ == FIRST else []
                sends += [(1, j) for j in joints if j in remote]
                for rank, (serves, j) in enumerate(sends):
                    steps.append(frame(f"SP_J{j}", None, [(0, ("job", spec.name, "host"))],
                                       event, rank, serves, j))
                event += 1
        # joint jobs, released by their encoder frame and setpoint, then their frames
        for index, spec in enumerate(s.nodes):
            model = models[spec.name]
            remote = tuple(j for j in joints if j not in spec.joints)
            charge = system.frame_charges(model, size, spec.joints, remote,
                                            codec.encoder_message)
            for pos, j in enumerate(spec.joints):
                enc = codec.encoder_message(j)
                if index == 0:  # the host's own joint: its setpoint is set by its host job
                    sp = (0, ("job", spec.name, "host")) if typ == FIRST else \
                        (-1, ("job", spec.name, "host"))
                else:
                    sp = (0, ("frame", f"SP_J{j}", 0)) if typ == FIRST else \
                        (-1, ("frame", f"SP_J{j}", 1))
                extra = charge.job
                last = index > 0 and pos == len(spec.joints) - 1
                if last and status:
                    extra += charge.status * (1 + hb)
                if job_cost_ns is not None:
                    cost = low = int(job_cost_ns)
                else:
                    ops = joint_job_ops(s, j)
                    job_ops[(spec.name, f"j{j}")] = ops
                    cost = int(model.cost_ns(ops)) + extra
                    low = int(model.cost_ns(joint_job_min_ops(s, j))) + extra
                # no order among the jobs of a node: a late setpoint releases its job on its
                # own arrival, so even jobs of one encoder frame may come in any order
                label = ("job", spec.name, f"j{j}")
                steps.append(Step(label, "job", f"j{j}", spec.name, 0, cost, low, None,
                                  ((0, ("frame", enc, 0)), sp), -1, 0, j))
                sends = [f"VOLT_J{j}"]
                if last and status:
                    sends.append(f"STATUS_DSP{index}")
                    if hb:
                        sends.append(f"HB_DSP{index}")
                for r, name in enumerate(sends):
                    steps.append(frame(name, None, [(0, label)], event, r, 0, j))
                event += 1
        templates[typ] = _ahead(steps, fifo[BUS])
    unbounded = []
    if s.bus.bit_error_rate > 0:
        unbounded.append(f"bus.bit_error_rate = {s.bus.bit_error_rate:g}: a frame can be hit "
                         "by any number of bit errors, so no finite bound exists")
    return SystemModel(s.period_ns, s.deadline_ns, s.n_cycles, fifo, templates, joints,
                       controller, unbounded, system.make_timing(s), msgs, job_ops)
