"""Processor cost models: operation counts -> target cycles -> integer nanoseconds.

A profile is a TOML file in ``firmware_model/processors/``; every number in it carries a source
and a mark (see :data:`firmware_model._profile.MARKS`). Profiles are parsed and validated once,
at load; :meth:`ProcessorModel.cost_ns` is then a handful of integer multiplies.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping
from fractions import Fraction
from numbers import Integral
from pathlib import Path
from types import MappingProxyType
from typing import Any

from firmware_model._profile import (
    MARKS,
    Number,
    ProfileError,
    Reader,
    format_fraction,
    profile_path,
    read_toml,
    shipped_profiles,
)
from firmware_model.ops import OP_KINDS, OpCount

__all__ = ["ProcessorModel", "ProfileError", "available_processors", "load_processor"]

_TOP_KEYS = {"profile", "clock", "cost", "frame"}
_COST_KEYS = {"unit", "issue", "job", "unpaired", *OP_KINDS}
_FRAME_KEYS = {"unit", "word_bytes", "header_words", "per_word", "per_frame"}
_CLOCK_SUFFIX = re.compile(r"^(?P<name>.+?)@(?P<mhz>\d+(?:\.\d+)?)\s*(?:mhz)?$", re.IGNORECASE)


def available_processors() -> list[str]:
    """Return the names of the shipped processor profiles, sorted."""
    return shipped_profiles("processors")


class ProcessorModel:
    """The cost of target work on one processor, from a validated profile.

    Cost of a job (exact rational nanoseconds, then rounded **up** to an integer once)::

        sequential issue:  job + mul*c_mul + add*c_add + div*c_div + sqrt*c_sqrt + cmp*c_cmp
        paired issue:      job + max(mul*c_mul, add*c_add) + mul*u_mul + add*u_add
                               + div*c_div + sqrt*c_sqrt + cmp*c_cmp

    where ``c_*`` are the per-kind costs and ``u_*`` the per-op costs that cannot share an
    instruction word (operand moves). Rounding up means a job never finishes earlier than its
    modelled cost.

    Attributes
    ----------
    name : str
        Profile name (with ``@<clock>MHz`` for a profile whose clock is a parameter).
    kind : str
        ``datasheet`` or ``calibrated``.
    summary : str
        One-line description from the profile.
    path : Path
        The profile file.
    cycle_ns_exact : Fraction
        Instruction cycle (or clock period) in nanoseconds, exact.
    clock_mhz : Fraction or None
        Clock frequency when the profile is given by its clock.
    issue : str
        ``sequential`` or ``paired``.
    costs : mapping of str to Fraction (read-only)
        Cost per kind in the profile's ``unit`` (``cycles`` or ``ns``): ``job``, the op kinds,
        ``unpaired_mul``/``unpaired_add`` (paired issue only), ``frame``, ``frame_word``.
    numbers : tuple of Number
        Every number read from the file, with its source and mark.
    """

    __slots__ = (
        "_den", "_frame_fixed", "_frame_word", "_header_words", "_paired", "_w",
        "_word_bytes", "clock_mhz", "costs", "cycle_ns_exact", "default_clock_mhz", "issue",
        "issue_note", "kind", "name", "numbers", "path", "summary", "unit",
    )

    def __init__(self, *, name: str, kind: str, summary: str, path: Path,
                 cycle_ns_exact: Fraction, clock_mhz: Fraction | None, issue: str,
                 issue_note: str, unit: str, job: Fraction, per_kind: Mapping[str, Fraction],
                 unpaired: Mapping[str, Fraction], word_bytes: int, header_words: int,
                 per_word: Fraction, per_frame: Fraction, numbers: tuple[Number, ...],
                 default_clock_mhz: Fraction | None = None) -> None:
        self.name = name
        self.kind = kind
        self.summary = summary
        self.path = path
        self.cycle_ns_exact = cycle_ns_exact
        self.clock_mhz = clock_mhz
        self.default_clock_mhz = default_clock_mhz
        self.issue = issue
        self.issue_note = issue_note
        self.unit = unit
        self.numbers = numbers
        self.costs = MappingProxyType({
            "job": job, **per_kind, **{"unpaired_" + k: v for k, v in unpaired.items()},
            "frame": per_frame, "frame_word": per_word})
        scale = cycle_ns_exact if unit == "cycles" else Fraction(1)
        exact = {"job": job * scale, "frame": per_frame * scale, "word": per_word * scale}
        for k in OP_KINDS:
            exact[k] = per_kind[k] * scale
            exact["u_" + k] = unpaired.get(k, Fraction(0)) * scale
        # One common denominator, so cost_ns is integer arithmetic and one ceiling division.
        den = math.lcm(*(v.denominator for v in exact.values()))
        w = {k: int(v * den) for k, v in exact.items()}
        self._den = den
        self._w = (w["job"], w["mul"], w["add"], w["div"], w["sqrt"], w["cmp"],
                   w["u_mul"], w["u_add"])
        self._paired = issue == "paired"
        self._frame_fixed = w["frame"]
        self._frame_word = w["word"]
        self._word_bytes = word_bytes
        self._header_words = header_words

    @property
    def cycle_ns(self) -> float:
        """Instruction cycle or clock period in ns, for display (exact: ``cycle_ns_exact``)."""
        return float(self.cycle_ns_exact)

    def cost_ns(self, ops: OpCount) -> int:
        """Return the target time of one job doing ``ops``, fixed per-job overhead included.

        Parameters
        ----------
        ops : OpCount
            Operation counts of the job.

        Returns
        -------
        int
            Nanoseconds, rounded up.
        """
        job, wm, wa, wd, ws, wc, um, ua = self._w
        m = ops.mul
        a = ops.add
        if self._paired:
            t = max(m * wm, a * wa) + m * um + a * ua
        else:
            t = m * wm + a * wa
        t += job + ops.div * wd + ops.sqrt * ws + ops.cmp * wc
        return -(-t // self._den)

    def kind_cost_ns(self, kind: str) -> float:
        """Cost of one operation of ``kind`` issued alone, in ns (for reports; not rounded)."""
        names = ("job", *OP_KINDS)
        if kind not in names:
            raise ProfileError(f"kind_cost_ns: kind must be one of {list(names)}, got {kind!r}")
        index = names.index(kind)
        extra = {"mul": 6, "add": 7}.get(kind)
        total = self._w[index] + (self._w[extra] if extra else 0)
        return total / self._den

    def frame_ns(self, n_bytes: int) -> int:
        """Return the CPU time this node spends moving one frame of ``n_bytes`` payload bytes.

        ``per_frame + (ceil(n_bytes / word_bytes) + header_words) * per_word``, rounded up.
        The bus's own transfer time is the bus timing model's business, not included here.
        """
        if isinstance(n_bytes, bool) or not isinstance(n_bytes, Integral) or n_bytes < 0:
            raise ProfileError(f"frame_ns: n_bytes must be an int >= 0, got {n_bytes!r}")
        words = -(-int(n_bytes) // self._word_bytes) + self._header_words
        t = self._frame_fixed + words * self._frame_word
        return -(-t // self._den)

    def describe(self) -> str:
        """Return a multi-line text naming the model and the source of every number."""
        clock = (f"{format_fraction(self.clock_mhz)} MHz, " if self.clock_mhz is not None
                 else "")
        lines = [
            f"{self.name} ({self.kind}): {self.summary}",
            f"  file: {self.path}",
            f"  clock: {clock}cycle {format_fraction(self.cycle_ns_exact)} ns; "
            f"costs in {self.unit}; issue: {self.issue}",
        ]
        if self.clock_mhz is not None:
            lines.append(f"  clock parameter: {format_fraction(self.clock_mhz)} MHz (profile "
                         f"default {format_fraction(self.default_clock_mhz or self.clock_mhz)}"
                         " MHz)")
        lines.append(f"  cost model: {self.formula()}")
        if self.issue_note:
            lines.append(f"  issue model: {self.issue_note}")
        lines.append("  one op alone, ns: " + ", ".join(
            f"{k} {self.kind_cost_ns(k):.6g}" for k in ("job", *OP_KINDS)))
        lines.append("  rounding: exact rational cost, rounded up to whole ns once per job")
        lines.append("  numbers (marks: " + ", ".join(f"{k} {v.split(':')[0]}"
                                                      for k, v in MARKS.items()) + "):")
        lines.extend("    " + n.describe() for n in self.numbers)
        return "\n".join(lines)

    def formula(self) -> str:
        """Return the cost formula with this profile's numbers, in the profile's unit."""
        c = {k: format_fraction(v) for k, v in self.costs.items()}
        if self.issue == "paired":
            core = (f"max({c['mul']}*mul, {c['add']}*add) + {c['unpaired_mul']}*mul"
                    f" + {c['unpaired_add']}*add")
        else:
            core = f"{c['mul']}*mul + {c['add']}*add"
        return (f"{self.unit} = {c['job']} + {core} + {c['div']}*div + {c['sqrt']}*sqrt"
                f" + {c['cmp']}*cmp; frame {self.unit} = {c['frame']} + {c['frame_word']}"
                f"*(ceil(bytes/{self._word_bytes}) + {self._header_words})")

    def __repr__(self) -> str:
        return f"ProcessorModel(name={self.name!r}, kind={self.kind!r}, issue={self.issue!r})"


def load_processor(name_or_path: str | Path, *, clock_mhz: float | None = None) -> ProcessorModel:
    """Load and validate a processor profile.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped profile name (``"upd77230"``, ``"upd77230-table1"``, ``"i386-387"``), a name
        with a clock suffix (``"i386-387@25MHz"``; ``"i386-387@25"`` means the same), or the
        path of a ``.toml`` profile.
    clock_mhz : float, optional
        Clock for a profile whose clock is a parameter; must be one of the profile's
        ``clock.choices_mhz``. Giving it and a name suffix that disagree is an error.

    Returns
    -------
    ProcessorModel

    Raises
    ------
    ProfileError
        Unknown name, unreadable file, missing or malformed field (the message names the file,
        the field and the problem), or a clock the profile does not offer.
    """
    text = str(name_or_path)
    match = _CLOCK_SUFFIX.match(text)
    if match and not Path(text).is_file():
        suffix_mhz = Fraction(match["mhz"])
        if clock_mhz is not None and Fraction(repr(float(clock_mhz))) != suffix_mhz:
            raise ProfileError(f"load_processor: clock {match['mhz']} MHz in the name "
                               f"{text!r} disagrees with clock_mhz={clock_mhz!r}")
        text, clock = match["name"], suffix_mhz
    else:
        clock = None if clock_mhz is None else _clock_arg(clock_mhz)
    path = profile_path(text, "processors", caller="load_processor", what="processor profile")
    try:
        stat = path.stat()
    except OSError:  # read_toml says what is wrong with the path
        return _parse(path, read_toml(path), clock)
    return _load(path, (stat.st_dev, stat.st_ino, stat.st_mtime_ns, stat.st_size), clock)


@functools.lru_cache(maxsize=64)
def _load(path: Path, version: tuple[int, int, int, int], clock: Fraction | None,
          ) -> ProcessorModel:
    # One parse per file version and clock: a run asks for each node's profile several times
    # (scenario check, engine, static budget). ``version`` is the file's device, inode, mtime
    # and size: an edited profile is read again, and so is another file that a relative path
    # names after a change of directory. Models are never modified after construction.
    return _parse(path, read_toml(path), clock)


def _clock_arg(clock_mhz: float) -> Fraction:
    if isinstance(clock_mhz, bool) or not isinstance(clock_mhz, (int, float)) or clock_mhz <= 0:
        raise ProfileError(f"load_processor: clock_mhz must be a number > 0, got {clock_mhz!r}")
    return Fraction(clock_mhz) if isinstance(clock_mhz, int) else Fraction(repr(clock_mhz))


def _parse(path: Path, doc: Mapping[str, Any], clock: Fraction | None) -> ProcessorModel:
    r = Reader(path)
    r.only_keys(doc, _TOP_KEYS, "")
    prof = r.table(doc, "profile", "")
    r.only_keys(prof, {"name", "kind", "summary"}, "profile")
    name = r.string(prof, "name", "profile")
    kind = r.string(prof, "kind", "profile", choices=("datasheet", "calibrated"))
    summary = r.string(prof, "summary", "profile")

    cycle_ns, clock_mhz, default_mhz = _parse_clock(r, r.table(doc, "clock", ""), clock, name)
    if clock_mhz is not None:
        name = f"{name}@{format_fraction(clock_mhz)}MHz"

    cost = r.table(doc, "cost", "")
    unknown = sorted(set(cost) - _COST_KEYS)
    if unknown:  # any other key under [cost] would be read as an operation kind
        raise r.fail(f"cost.{unknown[0]}",
                     f"unknown op kind {unknown[0]!r}; known kinds: {list(OP_KINDS)}"
                     " (other keys: unit, issue, job, unpaired)")
    unit = r.string(cost, "unit", "cost", choices=("cycles", "ns"))
    issue = r.string(cost, "issue", "cost", choices=("sequential", "paired"))
    job = r.cost(cost, "job", "cost")
    per_kind = {k: r.cost(cost, k, "cost") for k in OP_KINDS}
    unpaired: dict[str, Fraction] = {}
    issue_note = ""
    if issue == "paired":
        up = r.table(cost, "unpaired", "cost")
        r.only_keys(up, {"mul", "add", "note"}, "cost.unpaired")
        unpaired = {k: r.cost(up, k, "cost.unpaired") for k in ("mul", "add")}
        issue_note = r.string(up, "note", "cost.unpaired")
    elif "unpaired" in cost:
        raise r.fail("cost.unpaired", "only meaningful with issue = 'paired'")

    frame = r.table(doc, "frame", "")
    r.only_keys(frame, _FRAME_KEYS, "frame")
    frame_unit = r.string(frame, "unit", "frame", choices=(unit,))
    del frame_unit  # must equal the cost unit: one scale for the whole profile
    word_bytes = r.number(frame, "word_bytes", "frame", integer=True, positive=True)
    header_words = r.number(frame, "header_words", "frame", integer=True)
    per_word = r.cost(frame, "per_word", "frame")
    per_frame = r.cost(frame, "per_frame", "frame")

    return ProcessorModel(
        name=name, kind=kind, summary=summary, path=path, cycle_ns_exact=cycle_ns,
        clock_mhz=clock_mhz, issue=issue, issue_note=issue_note, unit=unit, job=job,
        per_kind=per_kind, unpaired=unpaired, word_bytes=int(word_bytes.value),
        header_words=int(header_words.value), per_word=per_word, per_frame=per_frame,
        numbers=tuple(r.numbers), default_clock_mhz=default_mhz,
    )


def _parse_clock(r: Reader, clk: Mapping[str, Any], clock: Fraction | None,
                 name: str) -> tuple[Fraction, Fraction | None, Fraction | None]:
    r.only_keys(clk, {"cycle_ns", "mhz", "choices_mhz"}, "clock")
    if ("cycle_ns" in clk) == ("mhz" in clk):
        raise r.fail("clock", "give exactly one of 'cycle_ns' and 'mhz'")
    if "cycle_ns" in clk:
        cycle = r.number(clk, "cycle_ns", "clock", positive=True).value
        if clock is not None:
            raise ProfileError(f"load_processor: profile {name!r} has a fixed cycle time "
                               f"({format_fraction(cycle)} ns); it takes no clock parameter")
        return cycle, None, None
    default = r.number(clk, "mhz", "clock", positive=True).value
    choices = _parse_choices(r, clk)
    if default not in choices:
        offered = ", ".join(format_fraction(c) for c in choices)
        raise r.fail("clock.mhz", f"default {format_fraction(default)} MHz is not among "
                                  f"clock.choices_mhz [{offered}]")
    mhz = default if clock is None else clock
    if mhz not in choices:
        offered = ", ".join(format_fraction(c) for c in choices)
        raise ProfileError(f"load_processor: profile {name!r} offers clocks [{offered}] MHz, "
                           f"not {format_fraction(mhz)} MHz")
    return Fraction(1000) / mhz, mhz, default


def _parse_choices(r: Reader, clk: Mapping[str, Any]) -> tuple[Fraction, ...]:
    entry = r.table(clk, "choices_mhz", "clock")
    r.only_keys(entry, {"values", "source", "mark", "note"}, "clock.choices_mhz")
    values = entry.get("values")
    if not isinstance(values, list) or not values or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in values):
        raise r.fail("clock.choices_mhz.values",
                     f"expected a non-empty list of numbers > 0, found {values!r}")
    choices = tuple(Fraction(v) if isinstance(v, int) else Fraction(repr(v)) for v in values)
    for i, c in enumerate(choices):
        r.numbers.append(Number(
            path=f"clock.choices_mhz[{i}]", value=c,
            source=r.string(entry, "source", "clock.choices_mhz"),
            mark=r.string(entry, "mark", "clock.choices_mhz", choices=tuple(MARKS)),
            note=r.string(entry, "note", "clock.choices_mhz", required=False)))
    return choices
