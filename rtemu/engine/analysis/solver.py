"""Release and finish windows of every frame and job of a span of cycles (an offset-aware,
holistic response-time analysis; docs/analysis.md gives the argument).

Each step instance i has a release window [a_i, A_i] (its source's offset from t_k, or the
completion windows of what releases it) and a finish window [Fmin_i, Fmax_i]. The upper ends
are the least fixed point of the busy-window bounds below, reached by iterating upwards from the
best case:

- a resource served by identifier (CAN, CAN FD, the ideal bus), non-preemptive: for every
  candidate start t0 of the level-i busy period, s = g(t0) + sum of C_x over the higher-priority
  instances x with A_x >= t0 and a_x <= s, where g(t0) adds what remains of one lower-priority
  frame that may have started before t0; S_i is the largest such s;
- a first-come-first-served resource (a processor, the backplane): t0 plus every instance that
  may be queued before i from t0 on.

Both bounds only grow with their inputs, and an instance that runs shorter than its bound, or
does not run at all, only shrinks what the bound counts: no non-preemptive anomaly can make a
real schedule exceed them.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right

from rtemu.engine.analysis.model import Step, SystemModel
from rtemu.errors import RtemuError

#: Sweeps of the fixed-point iteration over one span before giving up.
MAX_SWEEPS = 10_000
#: A bound that runs this many periods past the end of its span means the backlog grows.
MAX_LATE = 20


class Diverges(RtemuError):
    """The bounds of a span grow without limit (a resource that never catches up)."""


class Span:
    """The instances of consecutive cycles that the analysis treats together (times relative to
    the span's first sampling instant)."""

    def __init__(self, model: SystemModel) -> None:
        self.model = model
        self.types: tuple[str, ...] = ()
        self.steps: list[Step] = []
        self.cycle: list[int] = []
        self.preds: list[tuple[int, ...]] = []
        self.a: list[int] = []
        self.A: list[int] = []
        self.fmin: list[int] = []
        self.fmax: list[int] = []
        self.start: list[int] = []  # start bound (upper)
        self.smin: list[int] = []  # earliest start
        self.wait: list[int] = []  # bound on start - release (first-come-first-served only)
        # instances that surely start before this one is queued (a chain of releases with a
        # step of positive best-case time): they never compete with it for a resource
        self.anc: list[frozenset[int]] = []
        self.index: dict[tuple, int] = {}  # (cycle, label) -> instance
        self.members: dict[str, list[int]] = {}  # resource -> instances, sorted by a
        self.sweeps = 0
        self.is_closed = False  #: :meth:`closed`, as of the last :meth:`solve`

    def copy(self) -> Span:
        """An independent copy (the memo keeps the original)."""
        new = Span.__new__(Span)
        new.model = self.model
        new.types = self.types
        new.sweeps = self.sweeps
        new.is_closed = self.is_closed
        for name in ("steps", "cycle", "preds", "a", "A", "fmin", "fmax", "start", "smin",
                     "wait", "anc"):
            setattr(new, name, list(getattr(self, name)))
        new.index = dict(self.index)
        new.members = {r: list(v) for r, v in self.members.items()}
        return new

    @property
    def end_ns(self) -> int:
        """The sampling instant after the span's last cycle."""
        return len(self.types) * self.model.period_ns

    def add_cycle(self, typ: str) -> None:
        """Append one cycle of type ``typ``: its instances at their best-case windows."""
        c = len(self.types)
        self.types += (typ,)
        t_k = c * self.model.period_ns
        touched = set()
        for st in self.model.templates[typ]:
            i = len(self.steps)
            preds = []
            for dc, label in st.preds:
                p = self.index.get((c + dc, label))
                if p is not None:  # else: completed before the span began
                    preds.append(p)
            if st.offset is not None:
                a = t_k + st.offset
            else:
                if not preds:
                    raise RtemuError(f"analysis: {st.label} of cycle {c} has no predecessor")
                a = max(self.fmin[p] for p in preds)
            anc: set[int] = set()
            for p in preds:
                anc |= self.anc[p]
                if self.steps[p].c_min > 0:
                    anc.add(p)
            self.anc.append(frozenset(anc))
            self.steps.append(st)
            self.cycle.append(c)
            self.preds.append(tuple(preds))
            self.a.append(a)
            self.A.append(a)
            self.fmin.append(a + st.ahead + st.c_min)
            self.fmax.append(a + st.ahead + st.c_min)
            self.start.append(a + st.ahead)
            self.smin.append(a + st.ahead)
            self.wait.append(0)
            self.index[(c, st.label)] = i
            self.members.setdefault(st.resource, []).append(i)
            touched.add(st.resource)
        for r in touched:
            self.members[r].sort(key=self.a.__getitem__)

    def closed(self) -> bool:
        """True when every instance surely completes before the span's end: later cycles
        cannot delay them, nor they later cycles."""
        end = self.end_ns
        return all(f < end for f in self.fmax)

    # --- the fixed point ----------------------------------------------------------------

    def solve(self, frontier: int = 0) -> None:
        """Iterate the bounds up to their least fixed point.

        Instances that surely finish before ``frontier`` (the first instant of the cycles added
        since the last solve) cannot be delayed by anything queued from then on and keep their
        bounds.

        Raises
        ------
        Diverges
            When a bound runs past :data:`MAX_LATE` periods after the span's end.
        """
        fifo = self.model.fifo
        active = [i for i in range(len(self.steps)) if self.fmax[i] >= frontier]
        limit = self.end_ns + MAX_LATE * self.model.period_ns
        for _ in range(MAX_SWEEPS):
            changed = False
            taus = {r: self._idle_before(m) for r, m in self.members.items()}
            tops = {r: self._top_fmax(m) for r, m in self.members.items() if fifo[r]}
            for i in active:
                st = self.steps[i]
                if st.offset is None:
                    big = max(self.fmax[p] for p in self.preds[i])
                    if big > self.A[i]:
                        self.A[i] = big
                r = st.resource
                members, tau = self.members[r], taus[r][i]
                if fifo[r]:
                    s, wait = self._fifo_start(i, members, tau, tops[r])
                    if wait > self.wait[i]:
                        self.wait[i] = wait
                else:
                    s = self._prio_start(i, members, tau)
                f = s + st.c_max
                if f > self.fmax[i]:
                    if f > limit:
                        raise Diverges(f"{st.label[1]} of cycle {self.cycle[i]} would finish "
                                       f"more than {MAX_LATE} periods after its span")
                    self.fmax[i] = f
                    changed = True
                self.start[i] = max(self.start[i], s)
            self.sweeps += 1
            if not changed:
                self.is_closed = self.closed()
                return
        raise Diverges(f"no fixed point after {MAX_SWEEPS} sweeps")

    def _top_fmax(self, members: list[int]) -> list[list[int]]:
        """Per position in ``members`` (sorted by a) the three largest Fmax among the members
        up to it, as instance indices (largest first)."""
        out, top = [], []
        fmax = self.fmax
        for m in members:
            top = sorted([*top, m], key=fmax.__getitem__, reverse=True)[:3]
            out.append(top)
        return out

    def _idle_before(self, members: list[int]) -> dict[int, int]:
        """Per instance the latest instant tau <= a_i at which the resource is surely idle:
        every instance that may be queued before tau has finished by tau."""
        out = {}
        tau = 0
        top = 0  # largest Fmax of the instances with a < current a
        k = 0
        n = len(members)
        a, fmax = self.a, self.fmax
        while k < n:
            v = a[members[k]]
            if top <= v:
                tau = v
            j = k
            while j < n and a[members[j]] == v:
                out[members[j]] = tau
                j += 1
            for m in members[k:j]:
                if fmax[m] > top:
                    top = fmax[m]
            k = j
        return out

    def _relevant(self, members: list[int], tau: int) -> list[int]:
        # instances queued before tau finished by tau (definition of tau)
        lo = bisect_left(members, tau, key=self.a.__getitem__)
        return members[lo:]

    def _after(self, y: int, i: int) -> bool:
        """True when y is surely queued after i (released by i's completion, the same message or
        task later, or a later send of the same event)."""
        if i in self.anc[y]:
            return True
        sy, si = self.steps[y], self.steps[i]
        if sy.name == si.name and sy.kind == si.kind:
            return y > i
        return (sy.event >= 0 and sy.event == si.event and self.cycle[y] == self.cycle[i]
                and sy.rank > si.rank)

    def _fifo_start(self, i: int, members: list[int], tau: int, tops=None,
                    detail: bool = False):
        A_i = self.A[i]
        a, A = self.a, self.A
        hi = bisect_right(members, A_i, key=a.__getitem__)
        # b1: i starts once released and once the job queued just before it has finished,
        # which is one of those that may be queued before it
        b1, pred = None, None
        if tops is not None and hi:
            for y in tops[hi - 1]:
                if y != i and not self._after(y, i):
                    b1, pred = max(A_i, self.fmax[y]), y
                    break
            else:
                if len(tops[hi - 1]) < 3:
                    b1 = A_i  # nothing else may come first
        if b1 is not None and tau < A_i - 3 * self.model.period_ns:
            # a long busy window: the sum bound below would count all of it
            return (b1, None, pred, []) if detail else (b1, b1 - a[i])
        lo = bisect_left(members, tau, key=a.__getitem__)
        before = [y for y in members[lo:hi] if y != i and not self._after(y, i)]
        before.sort(key=A.__getitem__, reverse=True)
        a_i = a[i]
        base = sum(self.steps[y].c_max for y in before if A[y] >= A_i)
        best, best_t0, cum, count = A_i + base, A_i, 0, 0
        # the wait (start - release) of a release q >= max(t0, a_i): t0 + W(t0) - that
        wait = base
        for n, y in enumerate(before, 1):
            cum += self.steps[y].c_max
            t0 = A[y]
            if tau <= t0 <= A_i:
                if t0 + cum > best:
                    best, best_t0, count = t0 + cum, t0, n
                w = t0 + cum - (t0 if t0 > a_i else a_i)
                if w > wait:
                    wait = w
        if b1 is not None and b1 < best:
            if detail:
                return b1, None, pred, []
            best, wait = b1, min(wait, b1 - a_i)
        if not detail:
            return best, wait
        if best_t0 == A_i:
            counted = [y for y in before if A[y] >= A_i]
        else:
            counted = before[:count]
        return best, best_t0, None, counted

    def _prio_start(self, i: int, members: list[int], tau: int, detail: bool = False):
        st = self.steps[i]
        a, A, fmax, smin = self.a, self.A, self.fmax, self.smin
        A_i, key = A[i], st.key
        rel = self._relevant(members, tau)
        hep, lp = [], []
        for x in rel:
            if x == i or i in self.anc[x]:  # x is queued only after i has started
                continue
            kx = self.steps[x].key
            if kx < key or (kx == key and x < i):
                hep.append(x)
            elif kx > key:
                lp.append(x)
        cands = {A_i}
        for x in hep:
            if tau <= A[x] <= A_i:
                cands.add(A[x])
        best = -1
        why: tuple = (A_i, None, [])
        for t0 in sorted(cands):
            g, blocker = t0, None
            for x in lp:
                if smin[x] < t0 < fmax[x]:  # may have started before t0, still on the bus
                    end = min(t0 + self.steps[x].c_max, fmax[x])
                    if end > g:
                        g, blocker = end, x
            s = g
            counted = []
            for x in hep:  # sorted by a
                if a[x] > s:
                    break
                if A[x] >= t0:
                    s += self.steps[x].c_max
                    counted.append(x)
            if s > best:
                best = s
                why = (t0, blocker, counted)
        if not detail:
            return best
        return best, why[0], why[1], why[2]

    def detail(self, i: int) -> tuple[int, int, int | None, list[int]]:
        """(start bound, busy-period start t0, blocking instance or None, instances counted)
        of instance ``i`` at the fixed point. On a first-come-first-served resource, t0 None
        means the start is bounded by the finish of the instance in the third place (the one
        that may be queued just before it)."""
        st = self.steps[i]
        members = self.members[st.resource]
        tau = self._idle_before(members)[i]
        if self.model.fifo[st.resource]:
            return self._fifo_start(i, members, tau, self._top_fmax(members), detail=True)
        return self._prio_start(i, members, tau, detail=True)
