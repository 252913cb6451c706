"""The paper's Table 1 as data, the least-squares calibration, and the paper's inconsistencies.

Table 1 of the paper ("Identification Implementation Details") gives, per identification method
at n = 2, m = 2: a parameter-count formula, multiplies, adds and an execution time on the
uPD77230 boards. Section 4 builds a 1 ms budget claim on the VARMAX row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "CONSISTENT_METHODS",
    "METHODS",
    "ROWS",
    "SECTION4",
    "Calibration",
    "Flag",
    "Table1Row",
    "calibrate",
    "inconsistencies",
    "leave_one_out",
    "row",
]

#: The model orders of Table 1 ("n=2 & m=2").
ORDER_N = 2
ORDER_M = 2


@dataclass(frozen=True, slots=True)
class Table1Row:
    """One row of Table 1, as printed, plus the parameter count of the paper's own equations.

    Attributes
    ----------
    method : str
        ``ARMA``, ``MARMA``, ``ARMAX``, ``HARMAX`` or ``VARMAX``.
    params_formula : str
        The "No. of PARAMETERS" cell as printed (HARMAX has a stray second cell ``m+1``).
    params_table : int or None
        That formula at n = m = 2; None where the printed formula is incomplete.
    params_equations : int or None
        Length of the parameter vector theta the paper defines in section 2 (eq. given in
        ``equations``) at n = m = 2; None where the equations do not fix it.
    equations : str
        Where ``params_equations`` comes from.
    mult, add : int
        Multiplies and adds per update.
    time_ns : int
        Execution time per update in ns (the paper gives microseconds).
    """

    method: str
    params_formula: str
    params_table: int | None
    params_equations: int | None
    equations: str
    mult: int
    add: int
    time_ns: int

    @property
    def time_us(self) -> float:
        """Execution time in microseconds, as printed."""
        return self.time_ns / 1000


ROWS: tuple[Table1Row, ...] = (
    Table1Row("ARMA", "n^2", 4, 4, "eq. (3): a1..an, b1..bn = 2n", 42, 45, 24_000),
    Table1Row("MARMA", "n^2+1", 5, 5, "eq. (10): a, b, h1 = 2n+1", 65, 62, 34_850),
    Table1Row("ARMAX", "n^3", 8, 6,
              "eq. (13): a, b, c1..cn = 3n (eq. (14)'s regressor has e(k)..e(k-n): 3n+1 = 7)",
              83, 81, 45_050),
    Table1Row("HARMAX", "n^3+m | m+1", 10, 8,
              "eq. (17): a, b, c, n1, n2 = 3n+2 (eq. (18)'s regressor: 3n+3 = 9)",
              163, 125, 78_500),
    Table1Row("VARMAX", "n^3 + sum_i (truncated)", None, None,
              "eqs. (19)-(22): A, C and the upper-triangular Volterra matrix B_n "
              "((m+1)(m+2)/2 = 6 terms) without a stated theta", 429, 269, 108_050),
)

METHODS: tuple[str, ...] = tuple(r.method for r in ROWS)

#: The rows whose times agree with one linear cost model (see :func:`leave_one_out`).
CONSISTENT_METHODS: tuple[str, ...] = ("ARMA", "MARMA", "ARMAX", "HARMAX")

#: Section 4's budget claim, in ns: the VARMAX time, the sampling period, the NLQG estimate,
#: the stated total, and the free share it states ("almost 90%").
SECTION4: dict[str, float] = {
    "varmax_ns": 108_000,
    "period_ns": 1_000_000,
    "nlqg_ns": 600_000,
    "total_ns": 700_000,
    "free_share_claimed": 0.90,
    "ident_sampling_ns": 5_000_000,  # section 3: "The sampling interval ... was 5ms"
}


def row(method: str) -> Table1Row:
    """Return the row of ``method`` (case-insensitive)."""
    for r in ROWS:
        if r.method.lower() == str(method).lower():
            return r
    raise ValueError(f"method: expected one of {list(METHODS)}, got {method!r}")


@dataclass(frozen=True, slots=True)
class Calibration:
    """Least-squares fit ``time = a*mult + b*add + c`` to some Table 1 rows.

    Attributes
    ----------
    methods : tuple of str
        Rows used in the fit.
    a_ns, b_ns, c_ns : float
        Cost per multiply, per add, and the intercept (per-update overhead), ns.
    predicted_ns : dict of str to float
        The fit's time for every row of Table 1 (fitted or not).
    rel_error : dict of str to float
        ``predicted / paper - 1`` for every row.
    """

    methods: tuple[str, ...]
    a_ns: float
    b_ns: float
    c_ns: float
    predicted_ns: dict[str, float]
    rel_error: dict[str, float]

    @property
    def max_fit_error(self) -> float:
        """Largest ``|rel_error|`` over the fitted rows."""
        return max(abs(self.rel_error[m]) for m in self.methods)


def calibrate(methods: tuple[str, ...] = CONSISTENT_METHODS) -> Calibration:
    """Fit ``time = a*mult + b*add + c`` to the rows ``methods`` by least squares.

    Parameters
    ----------
    methods : tuple of str
        At least three Table 1 methods (three unknowns).

    Returns
    -------
    Calibration
    """
    chosen = [row(m) for m in methods]
    if len(chosen) < 3:
        raise ValueError(f"methods: need at least 3 rows for 3 coefficients, got {methods!r}")
    x = np.array([[r.mult, r.add, 1.0] for r in chosen])
    y = np.array([float(r.time_ns) for r in chosen])
    (a, b, c), *_ = np.linalg.lstsq(x, y, rcond=None)
    predicted = {r.method: float(a * r.mult + b * r.add + c) for r in ROWS}
    return Calibration(
        methods=tuple(r.method for r in chosen), a_ns=float(a), b_ns=float(b), c_ns=float(c),
        predicted_ns=predicted,
        rel_error={r.method: predicted[r.method] / r.time_ns - 1 for r in ROWS},
    )


def leave_one_out() -> dict[str, Calibration]:
    """Fit to every set of four rows; key = the row left out.

    Only leaving out VARMAX gives positive per-op costs and a fit within 0.1 %; every fit that
    includes VARMAX needs a negative cost per multiply. This is why the calibration uses the
    other four rows.
    """
    return {m: calibrate(tuple(x for x in METHODS if x != m)) for m in METHODS}


@dataclass(frozen=True, slots=True)
class Flag:
    """One place where the paper disagrees with itself.

    Attributes
    ----------
    method : str
        Table 1 row, or ``"section 3/4"`` for the text.
    field : str
        ``params``, ``time`` or ``text``.
    severity : str
        ``inconsistent`` (the paper contradicts itself) or ``note`` (right at the paper's
        order, wrong in general).
    message : str
        What disagrees with what, with the numbers.
    """

    method: str
    field: str
    severity: str
    message: str


def inconsistencies(calibration: Calibration | None = None, *,
                    time_tolerance: float = 0.05) -> list[Flag]:
    """Check Table 1 against the paper's own equations and against one linear cost model.

    Parameters
    ----------
    calibration : Calibration, optional
        The cost model to test the times against; :func:`calibrate` by default.
    time_tolerance : float
        Relative disagreement of a time with the calibration above which it is flagged.

    Returns
    -------
    list of Flag
    """
    cal = calibration or calibrate()
    flags: list[Flag] = []
    for r in ROWS:
        if r.params_table is None:
            flags.append(Flag(r.method, "params", "inconsistent",
                              f"parameter formula {r.params_formula!r} is incomplete; "
                              f"{r.equations}"))
        elif r.params_equations is not None and r.params_table != r.params_equations:
            flags.append(Flag(r.method, "params", "inconsistent",
                              f"formula {r.params_formula} gives {r.params_table} at n=m=2 but "
                              f"{r.equations}"))
        elif r.params_formula.startswith("n^2"):
            flags.append(Flag(r.method, "params", "note",
                              f"formula {r.params_formula} equals {r.equations} only at n=2"))
        err = cal.rel_error[r.method]
        if abs(err) > time_tolerance:
            per_op = r.time_ns / (r.mult + r.add)
            others = [x for x in ROWS if x.method in cal.methods]
            typical = sum(x.time_ns / (x.mult + x.add) for x in others) / len(others)
            flags.append(Flag(
                r.method, "time", "inconsistent",
                f"{r.time_us:g} us for {r.mult} mult + {r.add} add, but the fit to "
                f"{', '.join(cal.methods)} predicts {cal.predicted_ns[r.method] / 1000:.1f} us "
                f"({err:+.0%}); {per_op:.0f} ns per op ({per_op / 150:.2f} cycles of 150 ns) "
                f"vs {typical:.0f} ns in the fitted rows"))
    s4 = SECTION4
    flags.append(Flag(
        "section 3/4", "text", "note",
        f"identification data were sampled at {s4['ident_sampling_ns'] / 1e6:g} ms (section 3) "
        f"while the budget claim uses a {s4['period_ns'] / 1e6:g} ms period (section 4); "
        f"section 4 rounds VARMAX to {s4['varmax_ns'] / 1000:g} us and "
        f"{s4['varmax_ns'] / 1e6:g} + {s4['nlqg_ns'] / 1e6:g} ms to {s4['total_ns'] / 1e6:g} ms, "
        "consistent with its own numbers but not with the VARMAX op counts"))
    return flags
