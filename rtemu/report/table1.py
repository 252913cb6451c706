"""The paper's Table 1 next to rtemu's own op counts, costed on every processor profile.

Also costs section 4's budget claim (VARMAX identification + a control law in 1 ms) with
rtemu's own law when :mod:`rtemu.control.stpp` is there.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from firmware_model import OpCount, load_processor
from firmware_model import table1 as t1

#: Profiles costed by default: datasheet DSP, DSP calibrated to Table 1, the host alone.
DEFAULT_PROFILES: tuple[str, ...] = ("upd77230", "upd77230-table1", "i386-387")
#: Joints per DSP board in the paper's system (six joints on three boards).
JOINTS_PER_BOARD = 2


@dataclass(frozen=True, slots=True)
class ProfileCost:
    """One method costed on one profile.

    Attributes
    ----------
    profile : str
        Profile name as loaded (with its clock).
    ns : int
        Cost of one update with rtemu's op counts, per-job overhead included.
    ratio_to_paper : float
        ``ns`` over the paper's time for the method.
    free_share : float
        ``1 - ns / budget``: share of the sampling budget this job leaves (negative = overrun).
    paper_ops_ns : int
        Cost of the paper's own mult/add counts on the same profile.
    worst_ns : int
        Cost of rtemu's update when the bounded-trace safeguard fires (its data-dependent
        worst case).
    """

    profile: str
    ns: int
    ratio_to_paper: float
    free_share: float
    paper_ops_ns: int
    worst_ns: int


@dataclass(frozen=True, slots=True)
class MethodRow:
    """One method: the paper's row, rtemu's counts, the costs and the flags."""

    method: str
    paper_params_formula: str
    paper_params: int | None
    paper_params_equations: int | None
    paper_mult: int
    paper_add: int
    paper_time_ns: int
    rtemu_structure: str
    rtemu_params: int
    rtemu_ops: dict[str, int]
    rtemu_ops_safeguard: dict[str, int]
    costs: tuple[ProfileCost, ...]
    flags: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class LawBudget:
    """Section 4's claim costed with rtemu's own control law, per profile.

    ``status`` is ``"ok"`` or ``"not yet"`` (then ``message`` says what is missing and the
    other fields are empty).
    """

    status: str
    message: str
    law: str
    law_ops: dict[str, int]
    job_ops: dict[str, int]
    per_profile: tuple[dict[str, Any], ...]


@dataclass(frozen=True, slots=True)
class Table1Report:
    """Everything ``rtemu table1`` prints; :func:`to_dict` gives the JSON form."""

    budget_ns: int
    profiles: tuple[str, ...]
    calibration: dict[str, Any]
    rows: tuple[MethodRow, ...]
    flags: tuple[dict[str, str], ...]
    section4: dict[str, float]
    control_law: LawBudget


def build_table1(profiles: tuple[str, ...] = DEFAULT_PROFILES, *,
                 budget_ns: int = 1_000_000) -> Table1Report:
    """Compare Table 1 with rtemu's op counts at the paper's orders, on every profile.

    Parameters
    ----------
    profiles : tuple of str
        Processor profile names (``load_processor`` syntax, e.g. ``"i386-387@33MHz"``).
    budget_ns : int
        Sampling budget the free shares refer to (the paper's 1 ms).

    Returns
    -------
    Table1Report
    """
    from rtemu.ident import make_structure, ops_per_update

    models = [load_processor(p) for p in profiles]
    cal = t1.calibrate()
    flags = t1.inconsistencies(cal)
    rows = []
    for r in t1.ROWS:
        structure = make_structure(r.method.lower())
        ops = ops_per_update(structure)
        worst = ops_per_update(structure, safeguard_active=True)
        paper_ops = OpCount(mul=r.mult, add=r.add)
        costs = []
        for model in models:
            ns = model.cost_ns(ops)
            costs.append(ProfileCost(model.name, ns, ns / r.time_ns, 1 - ns / budget_ns,
                                     model.cost_ns(paper_ops), model.cost_ns(worst)))
        rows.append(MethodRow(
            method=r.method, paper_params_formula=r.params_formula, paper_params=r.params_table,
            paper_params_equations=r.params_equations, paper_mult=r.mult, paper_add=r.add,
            paper_time_ns=r.time_ns, rtemu_structure=str(structure),
            rtemu_params=structure.n_params, rtemu_ops=ops.as_dict(),
            rtemu_ops_safeguard=worst.as_dict(),
            costs=tuple(costs),
            flags=tuple(f"{f.severity}: {f.field}: {f.message}" for f in flags
                        if f.method == r.method),
        ))
    calibration = {
        "methods": list(cal.methods), "a_ns_per_mult": cal.a_ns, "b_ns_per_add": cal.b_ns,
        "c_ns": cal.c_ns, "max_fit_error": cal.max_fit_error,
        "predicted_ns": cal.predicted_ns, "rel_error": cal.rel_error,
    }
    return Table1Report(
        budget_ns=budget_ns, profiles=tuple(m.name for m in models), calibration=calibration,
        rows=tuple(rows), flags=tuple({k: str(v) for k, v in asdict(f).items()} for f in flags),
        section4=dict(t1.SECTION4), control_law=_law_budget(models, budget_ns),
    )


def _law_budget(models: list, budget_ns: int) -> LawBudget:
    try:
        from rtemu.control.stpp import ops_per_step
    except (ImportError, AttributeError):
        return LawBudget("not yet", "not yet: needs rtemu.control.stpp (rtemu's own control "
                         "law and its op count)", "", {}, {}, ())
    from rtemu.ident import make_structure, ops_per_update

    law = ops_per_step(na=2, nb=2, nk=1, branch="adaptive")
    ident = ops_per_update(make_structure("varmax"))
    job = ident + law
    per_profile = []
    for model in models:
        law_ns = model.cost_ns(job) - model.cost_ns(ident)
        job_ns = model.cost_ns(job)
        per_profile.append({
            "profile": model.name, "ident_ns": model.cost_ns(ident), "law_ns": law_ns,
            "job_ns": job_ns, "free_share": 1 - job_ns / budget_ns,
            "free_share_per_board": 1 - JOINTS_PER_BOARD * job_ns / budget_ns,
        })
    return LawBudget(
        "ok",
        "rtemu's law is indirect self-tuning pole placement (rtemu.control.stpp, adaptive "
        "branch, na=nb=2, nk=1, integral action), not the paper's NLQG law; one job = VARMAX "
        "update + law",
        "stpp", law.as_dict(), job.as_dict(), tuple(per_profile))


def to_dict(report: Table1Report) -> dict[str, Any]:
    """Return the report as plain JSON-able data (dicts, lists, str, int, float, None)."""
    data = asdict(report)
    data["profiles"] = list(data["profiles"])
    data["flags"] = list(data["flags"])
    for row in data["rows"]:
        row["costs"] = list(row["costs"])
        row["flags"] = list(row["flags"])
    data["control_law"]["per_profile"] = list(data["control_law"]["per_profile"])
    return data


def format_text(report: Table1Report) -> str:
    """Return the report as the plain-text tables ``rtemu table1`` prints."""
    us = 1000.0
    out = ["Table 1 of the paper next to rtemu's op counts (n = m = 2; rtemu: na=nb=nc=m=2, "
           "nk=1; one RLS update, nominal path)", ""]
    counts = [
        [r.method, r.paper_params_formula, _opt(r.paper_params), _opt(r.paper_params_equations),
         r.paper_mult, r.paper_add, r.rtemu_params, r.rtemu_ops["mul"], r.rtemu_ops["add"],
         r.rtemu_ops["div"], r.rtemu_ops["cmp"], _mark(r)]
        for r in report.rows
    ]
    out.append(_table(
        ["method", "paper formula", "= p", "eqs p", "paper mult", "paper add", "rtemu p",
         "rtemu mul", "rtemu add", "div", "cmp", "flag"], counts, left={0, 1, 11}))
    out += ["(eqs p: length of theta in the paper's own equations of section 2)", "",
            f"Time per update, us; x = ratio to the paper's time; free = share of the "
            f"{report.budget_ns / 1e6:g} ms budget left by one job (negative: over budget)"]
    headers = ["method", "paper us"]
    for name in report.profiles:
        headers += [f"{name} us", "x", "free"]
    headers.append("fit(paper ops) us")
    times = []
    for r in report.rows:
        line: list[object] = [r.method, f"{r.paper_time_ns / us:.2f}"]
        for c in r.costs:
            line += [f"{c.ns / us:.2f}", f"{c.ratio_to_paper:.2f}", f"{c.free_share:.0%}"]
        fit = next((c for c in r.costs if c.profile == "upd77230-table1"), None)
        line.append(f"{fit.paper_ops_ns / us:.2f}" if fit else "-")
        times.append(line)
    out.append(_table(headers, times, left={0}))
    varmax = report.rows[-1]
    out.append(f"Worst case of one {varmax.method} update (bounded-trace safeguard fires, "
               f"{varmax.rtemu_ops_safeguard['mul']} mul, {varmax.rtemu_ops_safeguard['div']} "
               "div): " + ", ".join(f"{c.profile} {c.worst_ns / us:.2f} us"
                                     for c in varmax.costs))
    cal = report.calibration
    out += ["", f"Calibration (upd77230-table1): time = {cal['a_ns_per_mult']:.2f} ns*mult + "
            f"{cal['b_ns_per_add']:.2f} ns*add + {cal['c_ns']:.2f} ns, least squares over "
            f"{', '.join(cal['methods'])}: within {cal['max_fit_error']:.3%} of those rows; "
            f"predicts {cal['predicted_ns']['VARMAX'] / us:.1f} us for VARMAX "
            f"(paper: {t1.row('VARMAX').time_us:g} us)."]
    out += ["", "Where the paper disagrees with itself (the flag column names the "
            "inconsistent fields):"]
    out += [f"  {f['method']} [{f['field']}, {f['severity']}]: {f['message']}"
            for f in report.flags]
    out += ["", _format_law(report)]
    return "\n".join(out)


def _format_law(report: Table1Report) -> str:
    s4 = report.section4
    head = (f"Section 4 budget: paper estimates NLQG law {s4['nlqg_ns'] / 1e6:g} ms + VARMAX "
            f"{s4['varmax_ns'] / 1e6:g} ms = {s4['total_ns'] / 1e6:g} ms of "
            f"{s4['period_ns'] / 1e6:g} ms.")
    law = report.control_law
    if law.status != "ok":
        return f"{head}\n  rtemu's control law: {law.message}"
    rows = [[p["profile"], f"{p['ident_ns'] / 1000:.2f}", f"{p['law_ns'] / 1000:.2f}",
             f"{p['job_ns'] / 1000:.2f}", f"{p['free_share']:.0%}",
             f"{p['free_share_per_board']:.0%}"] for p in law.per_profile]
    ops = ", ".join(f"{k} {v}" for k, v in law.law_ops.items() if v)
    return "\n".join([
        head, f"  {law.message}; law ops per joint and sample: {ops}",
        _table(["profile", "VARMAX us", "law us", "job us", "free (1 joint)",
                f"free ({JOINTS_PER_BOARD} joints/board)"], rows, left={0}),
    ])


def _table(headers: list[str], rows: list[list[object]], *, left: set[int]) -> str:
    """Plain-text table of the values as ``str`` gives them; columns in ``left``
    left-aligned, the others right-aligned."""
    from rtemu.report.text import format_table

    return format_table(headers, [[str(v) for v in row] for row in rows], left=left)


def _opt(value: int | None) -> object:
    return "?" if value is None else value


def _mark(row: MethodRow) -> str:
    """The fields of the row the paper contradicts itself on: ``params``, ``time``."""
    return ", ".join(f.split(":")[1].strip() for f in row.flags if f.startswith("inconsistent"))
