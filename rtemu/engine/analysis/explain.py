"""``rtemu budget --explain JOINT``: the critical chain of a joint, step by step.

From the voltage frame whose bound is the joint's chain bound back to the sampling instant:
each frame and job on the way, its release window, its start and finish bounds, and what the
analysis counted against it (the busy window's start, the frame that may block it, the frames
or jobs that may go first).
"""

from __future__ import annotations

from rtemu.engine.analysis import Analysis
from rtemu.errors import InputError


def critical_path(analysis: Analysis, joint: int) -> list[int]:
    """Instances of the critical chain of ``joint`` (in its span), sampling first."""
    if joint not in analysis.chains:
        raise InputError(f"--explain: expected an active joint "
                         f"({', '.join(map(str, analysis.chains))}), found {joint}")
    c = analysis.chains[joint]
    if c.span is None:
        return []
    span, i = c.span, c.instance
    path = [i]
    while span.preds[i]:
        i = max(span.preds[i], key=span.fmax.__getitem__)  # the one released last
        path.append(i)
    return path[::-1]


def explain_chain(analysis: Analysis, joint: int) -> str:
    """The text of ``rtemu budget --explain JOINT``."""
    path = critical_path(analysis, joint)
    c = analysis.chains[joint]
    if not path:
        why = "; ".join(analysis.reasons) or "no voltage frame in the analysed cycles"
        return f"joint {joint}: no finite chain bound ({why})"
    span = c.span
    period = analysis.model.period_ns
    base = span.cycle[c.instance] * period  # t_k of the chain's cycle, in span time

    def us(t: int) -> str:
        return f"{(t - base) / 1000:.1f}"

    def name(x: int) -> str:
        k = c.first_cycle + span.cycle[x]
        st = span.steps[x]
        if st.kind == "job":
            return f"{st.resource}/{st.name}[k={k}]"
        if st.label[2]:  # a setpoint sent in cycle k for cycle k + 1
            return f"{st.name}[sent k={k}, for k={k + st.label[2]}]"
        return f"{st.name}[k={k}]"

    out = [f"joint {joint} ({c.node}): chain bound {c.bound_ns / 1000:.1f} us, reached by the "
           f"voltage frame of cycle {c.cycle} (times in us after that cycle's sampling "
           f"instant t_k; cycle {c.first_cycle} starts the span of "
           f"{len(span.types)} cycles analysed with it)"]
    for n, x in enumerate(path, 1):
        st = span.steps[x]
        where = "bus" if st.resource == "bus" else f"processor of {st.resource}"
        start, t0, other, counted = span.detail(x)
        release = (f"released at {us(span.a[x])}" if span.a[x] == span.A[x]
                   else f"released in [{us(span.a[x])}, {us(span.A[x])}]")
        out.append(f"{n}. {name(x)} on the {where}: {release}, starts by {us(start)}, "
                   f"takes {st.c_min / 1000:g}..{st.c_max / 1000:g}, finishes in "
                   f"[{us(span.fmin[x])}, {us(span.fmax[x])}]")
        if analysis.model.fifo[st.resource]:
            if t0 is None:
                out.append(f"     first come first served: waits at most until "
                           f"{name(other)} (which may be queued before it) finishes by "
                           f"{us(span.fmax[other])}")
            elif counted:
                total = sum(span.steps[y].c_max for y in counted)
                out.append(f"     first come first served: busy from {us(t0)}, "
                           f"{total / 1000:g} us of work that may be queued before it: "
                           + ", ".join(f"{name(y)} {span.steps[y].c_max / 1000:g}"
                                       for y in counted))
            else:
                out.append("     nothing that may be queued before it is still running: starts "
                           "when released")
            continue
        parts = []
        if other is not None:
            parts.append(f"blocked by at most {name(other)} (lower priority, may be on the "
                         f"bus at {us(t0)}, done by {us(span.fmax[other])})")
        if counted:
            total = sum(span.steps[y].c_max for y in counted)
            parts.append(f"{total / 1000:g} us of higher-priority frames that may be queued "
                         f"from {us(t0)}: " + ", ".join(
                             f"{name(y)} {span.steps[y].c_max / 1000:g}" for y in counted))
        out.append("     " + ("; ".join(parts) if parts else
                              "wins arbitration as soon as it is queued"))
    slack = analysis.model.deadline_ns - c.bound_ns
    out.append(f"chain: {c.bound_ns / 1000:.1f} us against the "
               f"{analysis.model.deadline_ns / 1000:g} us deadline, "
               + (f"{slack / 1000:.1f} us to spare" if slack >= 0 else
                  f"{-slack / 1000:.1f} us too long"))
    return "\n".join(out)
