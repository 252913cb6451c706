"""The static analysis behind ``rtemu budget`` and ``rtemu bus rta``: bounds on every job's
response, every frame's latency and every joint's sampling-to-voltage chain, from the offsets
at which the computer releases its work (docs/analysis.md).

:func:`analyse` walks the run's cycles in spans that end where every resource is surely idle
at a sampling instant; a span's bounds depend only on its sequence of cycle types (first,
heartbeat, status, ordinary), so each distinct span is solved once (:mod:`.solver`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rtemu.engine.analysis.model import (
    BUS,
    HEARTBEAT,
    PLAIN,
    STATUS,
    SystemModel,
    build_model,
    cycle_type,
)
from rtemu.engine.analysis.solver import Diverges, Span
from rtemu.engine.frames import HEARTBEAT_EVERY
from rtemu.scenario import Scenario

__all__ = ["Analysis", "ChainResult", "analyse", "build_model"]

#: Longest run of cycles without an idle sampling instant that the analysis follows.
MAX_SPAN = 40


@dataclass(slots=True)
class ChainResult:
    """The bound of one joint's sampling-to-voltage chain and where it is reached."""

    joint: int
    node: str
    bound_ns: int | None
    cycle: int | None = None  #: the cycle (run numbering) whose voltage frame is latest
    span: Span | None = None
    instance: int | None = None  #: the voltage frame's instance in ``span``
    first_cycle: int = 0  #: the run's cycle number of the span's first cycle


@dataclass(slots=True)
class Analysis:
    """Result of :func:`analyse`.

    Attributes
    ----------
    model : SystemModel
    chains : dict
        Joint -> :class:`ChainResult`.
    tasks : dict
        (node, task) -> (worst cost ns, response bound ns or None).
    frames : dict
        Message name -> worst latency from the sampling instant of the cycle that sends it
        (ns, or None).
    reasons : list of str
        Why a bound is missing, in words.
    spans : list
        (first cycle, Span) of every distinct span solved, in run order.
    releases : dict
        (node, task) -> latest release after the sampling instant of the job's cycle (ns).
    """

    model: SystemModel
    chains: dict[int, ChainResult]
    tasks: dict[tuple[str, str], tuple[int, int | None]]
    frames: dict[str, int | None]
    reasons: list[str] = field(default_factory=list)
    spans: list = field(default_factory=list)
    releases: dict[tuple[str, str], int] = field(default_factory=dict)

    @property
    def chain_bound_ns(self) -> int | None:
        """The worst chain bound over the joints (None: unbounded)."""
        bounds = [c.bound_ns for c in self.chains.values()]
        return None if not bounds or None in bounds else max(bounds)


def _overloaded(model: SystemModel) -> list[str]:
    """Resources whose worst-case demand over a hyperperiod reaches its length."""
    demand: dict[str, int] = {}
    counts = {HEARTBEAT: 1, STATUS: HEARTBEAT_EVERY // 10 - 1,
              PLAIN: HEARTBEAT_EVERY - HEARTBEAT_EVERY // 10}
    for typ, n in counts.items():
        for st in model.templates[typ]:
            demand[st.resource] = demand.get(st.resource, 0) + n * st.c_max
    length = HEARTBEAT_EVERY * model.period_ns
    out = []
    for r, d in demand.items():
        if d >= length:
            what = "the bus" if r == BUS else f"node {r}"
            out.append(f"{what}: worst-case demand {d / HEARTBEAT_EVERY / 1000:.1f} us per "
                       f"cycle over a hyperperiod of {HEARTBEAT_EVERY} cycles reaches the "
                       f"{model.period_ns / 1000:g} us period: the backlog grows without bound")
    return out


def analyse(s: Scenario, *, job_cost_ns: int | None = None,
            n_cycles: int | None = None) -> Analysis:
    """Bound every job, frame and chain of scenario ``s`` over its run.

    Parameters
    ----------
    s : Scenario
    job_cost_ns : int, optional
        Cost of every joint job instead of its costed op counts (see
        :func:`~rtemu.engine.analysis.model.build_model`).
    n_cycles : int, optional
        Cycles of the run (default: the scenario's).

    Returns
    -------
    Analysis
    """
    model = build_model(s, job_cost_ns=job_cost_ns)
    n = s.n_cycles if n_cycles is None else int(n_cycles)
    reasons = list(model.unbounded) or _overloaded(model)
    chains = {j: ChainResult(j, model.controller[j], None) for j in model.joints}
    tasks: dict = {}
    frames: dict = {}
    for steps in model.templates.values():
        for st in steps:
            if st.kind == "job":
                cost = tasks.get((st.resource, st.name), (0, None))[0]
                tasks[(st.resource, st.name)] = (max(cost, st.c_max), None)
            else:
                frames[st.name] = None
    result = Analysis(model, chains, tasks, frames, reasons)
    if reasons:
        return result
    memo: dict[tuple, Span] = {}
    seen: set[tuple] = set()
    span: Span | None = None
    sig: tuple = ()
    for k in range(n):
        sig = (*sig, cycle_type(k))
        hit = memo.get(sig)
        if hit is None:
            span = span.copy() if span is not None else Span(model)
            frontier = span.end_ns
            span.add_cycle(sig[-1])
            try:
                span.solve(frontier)
            except Diverges as exc:
                reasons.append(f"the backlog grows from cycle {k + 1 - len(sig)} on: {exc}")
                return result
            memo[sig] = span
        else:
            span = hit
        if span.is_closed:
            if sig not in seen:
                seen.add(sig)
                result.spans.append((k + 1 - len(sig), span))
            sig, span = (), None
        elif len(sig) >= MAX_SPAN:
            reasons.append(f"no sampling instant within {MAX_SPAN} cycles from cycle "
                           f"{k + 1 - len(sig)} at which the bus and every processor are surely "
                           f"idle: the analysis does not follow a backlog that long")
            return result
    if span is not None and sig not in seen:
        result.spans.append((n - len(sig), span))
    _collect(result)
    return result


def _collect(result: Analysis) -> None:
    """The maxima over the spans: chains, task responses, frame latencies."""
    period = result.model.period_ns
    tasks = {key: (cost, 0) for key, (cost, _) in result.tasks.items()}
    frames = dict.fromkeys(result.frames, 0)
    for first, span in result.spans:
        for i, st in enumerate(span.steps):
            t_k = span.cycle[i] * period
            if st.kind == "job":
                key = (st.resource, st.name)
                cost, worst = tasks[key]
                # response = finish - release <= the wait bound + the cost
                tasks[key] = (cost, max(worst, span.wait[i] + st.c_max))
                release = result.releases.get(key, 0)
                result.releases[key] = max(release, span.A[i] - t_k)
                continue
            latency = span.fmax[i] - t_k
            frames[st.name] = max(frames[st.name], latency)
            if st.name.startswith("VOLT_J"):
                chain = result.chains[st.joint]
                if chain.bound_ns is None or latency > chain.bound_ns:
                    chain.bound_ns = latency
                    chain.cycle = first + span.cycle[i]
                    chain.span, chain.instance, chain.first_cycle = span, i, first
    result.tasks = {key: (cost, worst) for key, (cost, worst) in tasks.items()}
    result.frames = frames
