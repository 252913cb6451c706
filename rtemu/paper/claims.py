"""The paper's claims, each a small function from measured data to (rtemu value, holds).

Nothing here is written by hand: every rtemu figure is computed from a :class:`PaperData`
(or, for the cost claims, from the Table 1 comparison rows); the test and tolerance of each
claim are constants of this module and are stated in the row it produces.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np

from firmware_model.table1 import SECTION4
from rtemu.errors import InputError
from rtemu.paper.data import LABELS, STRUCTURES, IdentTrace, PaperData

#: "About N times" holds when the measured ratio is within this factor of N either way.
ABOUT_FACTOR = 2.0
#: "Identical" parameters: relative RMS difference of the a, b histories below this.
IDENTICAL_RTOL = 0.01
#: Window over which the initial rise of the loss is measured (the paper's convergence sign).
INITIAL_WINDOW_S = 0.25
#: "Almost 90 % free" holds when at least this fraction of the 1 ms interval is left.
FREE_FRACTION_MIN = 0.85
#: Sampling interval and control-law (NLQG estimate) time of the paper's 1 ms claims.
PERIOD_NS = int(SECTION4["period_ns"])
CONTROL_LAW_NS = int(SECTION4["nlqg_ns"])


@dataclass(frozen=True)
class ClaimResult:
    """One row of the claims table.

    Parameters
    ----------
    key : str
        Stable identifier (``loss_ordering``, ``marma_3x``, ...).
    claim : str
        The paper's claim in words.
    paper_value : str
        What the paper reports.
    rtemu_value : str
        What rtemu measured, in words and numbers.
    holds : bool or None
        Whether the claim holds under the stated test; None when it cannot be evaluated.
    measured : float or None
        The headline number behind ``rtemu_value`` (for tests and plots).
    test : str
        The test applied, with its tolerance.
    """

    key: str
    claim: str
    paper_value: str
    rtemu_value: str
    holds: bool | None
    measured: float | None
    test: str

    def as_dict(self) -> dict[str, object]:
        """Return the row as a JSON-ready dict (claim, paper_value, rtemu_value, holds, ...)."""
        return {
            "key": self.key,
            "claim": self.claim,
            "paper_value": self.paper_value,
            "rtemu_value": self.rtemu_value,
            "holds": self.holds,
            "measured": self.measured,
            "test": self.test,
        }


@dataclass(frozen=True)
class CostRow:
    """One structure's Table 1 figures, paper and rtemu, as the claims need them.

    Parameters
    ----------
    structure : str
        One of :data:`STRUCTURES`.
    paper_mul, paper_add : int
        Table 1 multiplies and adds.
    paper_us : float
        Table 1 execution time in microseconds.
    rtemu_mul, rtemu_add : int
        Counted by rtemu's identification kernel for one update.
    rtemu_us : dict
        ``{processor profile: predicted time in us}`` of rtemu's counted operations.
    paper_ops_us : dict, optional
        ``{processor profile: time in us}`` of the paper's own operation counts.
    """

    structure: str
    paper_mul: int
    paper_add: int
    paper_us: float
    rtemu_mul: int
    rtemu_add: int
    rtemu_us: dict[str, float]
    paper_ops_us: dict[str, float] = field(default_factory=dict)


def gmean(values: np.ndarray) -> float:
    """Geometric mean of non-negative values (0 when any value is 0; NaN for no values)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < 0):
        return float("nan")
    if np.any(v == 0):
        return 0.0
    return float(np.exp(np.mean(np.log(v))))


def final_loss(tr: IdentTrace) -> float:
    """Cumulative loss at the end of the trajectory."""
    return float(tr.loss[-1])


def loss_rate(tr: IdentTrace) -> float:
    """Mean rate of change of the cumulative loss over the second half of the run (rad^2/s)."""
    half = len(tr.t_s) // 2
    dt = float(tr.t_s[-1] - tr.t_s[half])
    return float(tr.loss[-1] - tr.loss[half]) / dt if dt > 0 else float("nan")


def initial_rise(tr: IdentTrace) -> float:
    """Cumulative loss reached ``INITIAL_WINDOW_S`` after the start (the initial rise)."""
    i = int(np.searchsorted(tr.t_s, tr.t_s[0] + INITIAL_WINDOW_S, side="right")) - 1
    return float(tr.loss[max(i, 0)])


def _positive_cases(per: dict[str, np.ndarray]) -> np.ndarray:
    """Mask of the cases where every structure's value is > 0 (a geometric mean is defined).

    A joint that has not moved yet (a short run starting in a dwell at 0 rad) has zero loss
    under every structure and says nothing about their ranking.
    """
    return np.all(np.vstack([per[s] > 0 for s in per]), axis=0)


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def _ranked(values: dict[str, float]) -> str:
    order = sorted(values, key=lambda s: -values[s])
    return " > ".join(f"{LABELS[s]} {_fmt(values[s])}" for s in order)


def claim_loss_ordering(data: PaperData) -> ClaimResult:
    """ARMA > MARMA > ARMAX > HARMAX > VARMAX in final cumulative loss."""
    per = data.per_case(final_loss)
    ok = _positive_cases(per)
    agg = {s: gmean(per[s][ok]) for s in STRUCTURES}
    n_cases = int(ok.sum())
    in_case = sum(
        all(per[a][i] > per[b][i] for a, b in pairwise(STRUCTURES))
        for i in np.flatnonzero(ok)
    )
    return ClaimResult(
        key="loss_ordering",
        claim="Final cumulative loss ordering ARMA > MARMA > ARMAX > HARMAX > VARMAX",
        paper_value="ARMA > MARMA > ARMAX > HARMAX > VARMAX",
        rtemu_value=(f"{_ranked(agg)} (rad^2); order exact in {in_case}/{n_cases} cases"
                     if n_cases else "no case with a non-zero loss"),
        holds=all(agg[a] > agg[b] for a, b in pairwise(STRUCTURES)) if n_cases else None,
        measured=float(in_case),
        test="geometric mean over joints and trajectories of the final loss, strictly ordered",
    )


def _ratio_claim(data: PaperData, key: str, lower: str, paper: float, words: str) -> ClaimResult:
    per = data.per_case(final_loss, ("arma", lower))
    lo, hi = paper / ABOUT_FACTOR, paper * ABOUT_FACTOR
    # A case where both losses are 0 (a joint that never moved in a short run) has no ratio.
    ok = per[lower] > 0
    spread = per["arma"][ok] / per[lower][ok]
    ratio = gmean(spread)
    if spread.size:
        value = (f"{_fmt(ratio)}x lower (cases {_fmt(float(spread.min()))}x to "
                 f"{_fmt(float(spread.max()))}x)")
    else:
        value = "no case with a non-zero loss"
    return ClaimResult(
        key=key,
        claim=f"{LABELS[lower]} final loss {words} than ARMA's",
        paper_value=f"{paper:g}x lower",
        rtemu_value=value,
        holds=bool(lo <= ratio <= hi) if spread.size else None,
        measured=ratio,
        test=f"geometric-mean loss ratio ARMA/{LABELS[lower]} within [{lo:g}, {hi:g}]",
    )


def claim_marma_3x(data: PaperData) -> ClaimResult:
    """MARMA about three times lower loss than ARMA."""
    return _ratio_claim(data, "marma_3x", "marma", 3.0, "about 3x lower")


def claim_armax_10x(data: PaperData) -> ClaimResult:
    """ARMAX about ten times lower loss than ARMA."""
    return _ratio_claim(data, "armax_10x", "armax", 10.0, "about 10x lower")


def claim_varmax_rate(data: PaperData) -> ClaimResult:
    """VARMAX has the lowest rate of change of the loss."""
    per = data.per_case(loss_rate)
    ok = _positive_cases(per)
    agg = {s: gmean(per[s][ok]) for s in STRUCTURES}
    n_cases = int(ok.sum())
    if not n_cases:
        value, holds = "no case with a growing loss", None
    else:
        lowest = min(agg, key=agg.__getitem__)
        in_case = sum(min(STRUCTURES, key=lambda s: per[s][i]) == "varmax"
                      for i in np.flatnonzero(ok))
        value = (f"lowest: {LABELS[lowest]} ({_ranked(agg)} rad^2/s); VARMAX lowest in "
                 f"{in_case}/{n_cases} cases")
        holds = lowest == "varmax"
    return ClaimResult(
        key="varmax_rate",
        claim="VARMAX has the lowest rate of change of the loss function",
        paper_value="VARMAX lowest",
        rtemu_value=value,
        holds=holds,
        measured=agg["varmax"],
        test="geometric mean of the loss slope over the second half of each run, VARMAX lowest",
    )


def claim_marma_identical(data: PaperData) -> ClaimResult:
    """MARMA's a and b parameters identical to ARMA's."""
    diffs = []
    for tr, j in data.cases:
        arma, marma = data.trace(tr, j, "arma"), data.trace(tr, j, "marma")
        ab = [n for n in arma.names if n[0] in "ab"]
        x = np.column_stack([arma.param(n) for n in ab])
        y = np.column_stack([marma.param(n) for n in ab])
        scale = float(np.sqrt(np.mean(x**2)))
        diff = float(np.sqrt(np.mean((x - y) ** 2)))
        diffs.append(diff / scale if scale > 0 else (0.0 if diff == 0 else np.inf))
    worst = float(max(diffs))
    return ClaimResult(
        key="marma_identical",
        claim="MARMA identifies a_i, b_i identical to ARMA's",
        paper_value="identical",
        rtemu_value=(
            f"relative RMS difference {_fmt(float(np.median(diffs)))} (median), "
            f"{_fmt(worst)} (worst case)"
        ),
        holds=worst < IDENTICAL_RTOL,
        measured=worst,
        test=f"relative RMS difference of the a, b histories < {IDENTICAL_RTOL:g} in every case",
    )


def claim_fast_convergence(data: PaperData) -> ClaimResult:
    """ARMAX and the nonlinear models converge faster without good initial estimates."""
    per = data.per_case(initial_rise)
    # Arithmetic mean: the loss in the window can be 0 on a joint that has not moved yet
    # (a joint starting at 0 rad during the initial dwell), where a geometric mean says nothing.
    agg = {s: float(np.mean(per[s])) for s in STRUCTURES}
    slow_worst = min(agg["arma"], agg["marma"])
    fast_best = max(agg["armax"], agg["harmax"], agg["varmax"])
    n_cases = len(data.cases)
    in_case = sum(
        max(per[s][i] for s in ("armax", "harmax", "varmax"))
        < min(per["arma"][i], per["marma"][i])
        for i in range(n_cases)
    )
    window = f"{INITIAL_WINDOW_S * 1e3:g} ms"
    return ClaimResult(
        key="fast_convergence",
        claim=(
            "ARMAX, HARMAX and VARMAX converge faster than ARMA and MARMA without good "
            "initial estimates (smaller initial rise of the loss)"
        ),
        paper_value="initial loss rise much less pronounced",
        rtemu_value=(
            f"loss after {window}: {_ranked(agg)} rad^2; holds in {in_case}/{n_cases} cases"
        ),
        holds=fast_best < slow_worst,
        measured=fast_best / slow_worst if slow_worst > 0 else float("nan"),
        test=(
            f"mean over joints and trajectories of the loss after the first {window} "
            "(theta0 = 0): each of ARMAX, HARMAX, VARMAX below both ARMA and MARMA"
        ),
    )


def startup_share(data: PaperData, samples: int = 10) -> dict[str, float]:
    """Median share of the final loss accrued in the first ``samples`` updates, per structure.

    A diagnostic printed beside the claims: with theta(0) = 0 the first predictions miss the
    joint's absolute position, and when that dominates the cumulative loss, loss comparisons
    between structures say more about the start-up than about the models.
    """
    def share(tr: IdentTrace) -> float:
        last = float(tr.loss[-1])
        return float(tr.loss[min(samples, len(tr.loss)) - 1]) / last if last > 0 else np.nan

    per = data.per_case(share)
    return {s: float(np.nanmedian(per[s])) if np.any(np.isfinite(per[s])) else float("nan")
            for s in STRUCTURES}


#: The claims computed from identification data, in table order.
DATA_CLAIMS: tuple[Callable[[PaperData], ClaimResult], ...] = (
    claim_loss_ordering,
    claim_marma_3x,
    claim_armax_10x,
    claim_varmax_rate,
    claim_marma_identical,
    claim_fast_convergence,
)


def cost_claims(rows: Sequence[CostRow], profiles: Sequence[str]) -> list[ClaimResult]:
    """Table 1 op counts and times, and the two 1 ms claims, from the Table 1 comparison.

    Parameters
    ----------
    rows : sequence of CostRow
        One per structure (from ``rtemu table1``'s data).
    profiles : sequence of str
        Processor profiles whose predicted times are reported (each must be in every row).
    """
    by = {r.structure: r for r in rows}
    missing = [s for s in STRUCTURES if s not in by]
    if missing:
        raise InputError(f"cost rows: expected every structure {STRUCTURES}, missing {missing}")
    out = []
    for s in STRUCTURES:
        r = by[s]
        same = r.rtemu_mul == r.paper_mul and r.rtemu_add == r.paper_add
        out.append(ClaimResult(
            key=f"table1_ops_{s}",
            claim=f"Table 1: {LABELS[s]} operations per update (n = m = 2)",
            paper_value=f"{r.paper_mul} mult, {r.paper_add} add",
            rtemu_value=f"{r.rtemu_mul} mult, {r.rtemu_add} add (counted)",
            holds=same,
            measured=float(r.rtemu_mul + r.rtemu_add),
            test="counted multiplies and adds equal to Table 1's",
        ))
    for p in profiles:
        for s in STRUCTURES:
            r = by[s]
            if p not in r.rtemu_us:
                raise InputError(f"cost rows: profile {p!r} has no time for {s!r}")
            us = r.rtemu_us[p]
            err = (us - r.paper_us) / r.paper_us
            theirs = (f"; the paper's op counts: {r.paper_ops_us[p]:.4g} us"
                      if p in r.paper_ops_us else "")
            out.append(ClaimResult(
                key=f"table1_time_{s}_{p}",
                claim=f"Table 1: {LABELS[s]} execution time on the uPD77230 ({p} profile)",
                paper_value=f"{r.paper_us:g} us",
                rtemu_value=f"{us:.4g} us for rtemu's counted ops ({err:+.1%}){theirs}",
                holds=abs(err) <= 0.05,
                measured=us,
                test="predicted time within 5 % of Table 1's",
            ))
    v = by["varmax"]
    for p in profiles:
        ns = v.rtemu_us[p] * 1e3
        free = 1.0 - ns / PERIOD_NS
        out.append(ClaimResult(
            key=f"varmax_free_{p}",
            claim=f"VARMAX leaves almost 90 % of a 1 ms sampling interval free ({p} profile)",
            paper_value=f"{1 - v.paper_us * 1e3 / PERIOD_NS:.1%} free (108 us)",
            rtemu_value=f"{free:.1%} free ({v.rtemu_us[p]:.4g} us on {p})",
            holds=free >= FREE_FRACTION_MIN,
            measured=free,
            test=f"free fraction of 1 ms >= {FREE_FRACTION_MIN:.0%}",
        ))
        total = ns + CONTROL_LAW_NS
        out.append(ClaimResult(
            key=f"varmax_plus_law_{p}",
            claim=f"VARMAX plus a 0.6 ms control law fits in 1 ms ({p} profile)",
            paper_value="0.7 ms total",
            rtemu_value=f"{total / 1e6:.3f} ms total on {p}",
            holds=total <= PERIOD_NS,
            measured=total / 1e6,
            test="VARMAX time + 0.6 ms <= 1 ms",
        ))
    return out


def evaluate(data: PaperData, cost_rows: Sequence[CostRow] | None = None,
             profiles: Sequence[str] = ()) -> list[ClaimResult]:
    """Compute the whole claims table: the data claims, then the cost claims when given."""
    rows = [fn(data) for fn in DATA_CLAIMS]
    if cost_rows is not None:
        rows += cost_claims(cost_rows, profiles)
    return rows
