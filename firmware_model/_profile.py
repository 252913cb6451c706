"""Reading profile TOML files: sourced numbers, cost entries and the errors they raise.

Shared by the processor profiles (``cost.py``) and the bus profiles (``backplane.py``).
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import Any

#: Source marks, as in ``reference/hardware.md`` plus ``A`` for this model's own assumptions.
MARKS: dict[str, str] = {
    "V": "read in the cited source",
    "S": "secondary source (emulator/assembler code, third-party reference page)",
    "D": "derived: arithmetic on V/S facts, working in the source note",
    "U": "unverified: recollection, unopened source or conflicting sources",
    "A": "assumption of this cost model (no source gives the number)",
}

#: Marks that flag a number as not established by a source.
ASSUMPTION_MARKS = frozenset({"U", "A"})

_NUMBER_KEYS = frozenset({"value", "source", "mark", "note"})


class ProfileError(ValueError):
    """A profile (processor or bus) is missing, malformed, or asked for with a bad argument.

    The message names the file, the field (a dotted key path) and the problem, quoting the
    value found.
    """


@dataclass(frozen=True, slots=True)
class Number:
    """One number of a profile with where it comes from.

    Attributes
    ----------
    path : str
        Dotted key path in the file, e.g. ``cost.div.iterations``.
    value : Fraction
        The value, exact (a TOML float is read through its decimal text).
    source : str
        Where the number comes from.
    mark : str
        One of :data:`MARKS`; ``U`` and ``A`` flag assumptions.
    note : str
        Optional working or caveat.
    """

    path: str
    value: Fraction
    source: str
    mark: str
    note: str = ""

    @property
    def is_assumption(self) -> bool:
        """True when the mark is ``U`` (unverified) or ``A`` (assumption)."""
        return self.mark in ASSUMPTION_MARKS

    def describe(self) -> str:
        """One line: ``path = value [mark] source (note)``."""
        text = f"{self.path} = {format_fraction(self.value)} [{self.mark}] {self.source}"
        return f"{text} ({self.note})" if self.note else text


def format_fraction(value: Fraction) -> str:
    """Format an exact value compactly: integers plainly, others to 6 significant digits."""
    if value.denominator == 1:
        return str(value.numerator)
    return f"{float(value):.6g}"


def read_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file, turning every failure into a :class:`ProfileError` naming the file."""
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ProfileError(f"{path}: no such profile file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{path}: invalid TOML: {exc}") from None


class Reader:
    """Validating accessors over one parsed profile; every error names the file and key path."""

    def __init__(self, file: Path | str) -> None:
        self.file = str(file)
        self.numbers: list[Number] = []

    def fail(self, path: str, problem: str) -> ProfileError:
        """Build the error for ``path`` (does not raise, so callers write ``raise r.fail``)."""
        return ProfileError(f"{self.file}: field {path!r}: {problem}")

    def table(self, doc: Mapping[str, Any], key: str, path: str) -> Mapping[str, Any]:
        """Return the required sub-table ``doc[key]``."""
        full = f"{path}.{key}" if path else key
        if key not in doc:
            raise self.fail(full, "missing (expected a table)")
        value = doc[key]
        if not isinstance(value, Mapping):
            raise self.fail(full, f"expected a table, found {type(value).__name__} {value!r}")
        return value

    def string(self, doc: Mapping[str, Any], key: str, path: str, *,
               choices: tuple[str, ...] | None = None, required: bool = True) -> str:
        """Return the string ``doc[key]`` (empty when optional and absent)."""
        full = f"{path}.{key}" if path else key
        if key not in doc:
            if required:
                raise self.fail(full, "missing (expected a string)")
            return ""
        value = doc[key]
        if not isinstance(value, str) or not value.strip():
            raise self.fail(full, f"expected a non-empty string, found {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(full, f"expected one of {list(choices)}, found {value!r}")
        return value

    def only_keys(self, doc: Mapping[str, Any], allowed: set[str] | frozenset[str],
                  path: str) -> None:
        """Reject keys outside ``allowed`` (a typo must not silently drop a number)."""
        extra = sorted(set(doc) - set(allowed))
        if extra:
            where = path or "top level"
            raise self.fail(f"{path}.{extra[0]}" if path else extra[0],
                            f"unknown key in {where}; allowed keys: {sorted(allowed)}")

    def number(self, doc: Mapping[str, Any], key: str, path: str, *, integer: bool = False,
               positive: bool = False) -> Number:
        """Return the sourced number ``doc[key] = {value, source, mark[, note]}``.

        ``value`` must be a non-negative int or float (``> 0`` when ``positive``, an integer
        when ``integer``); ``source`` a non-empty string; ``mark`` one of :data:`MARKS`.
        """
        full = f"{path}.{key}" if path else key
        if key not in doc:
            raise self.fail(full, "missing (expected {value, source, mark})")
        entry = doc[key]
        if not isinstance(entry, Mapping):
            raise self.fail(full, "expected a sourced number {value = ..., source = ..., "
                                  f"mark = ...}}, found {type(entry).__name__} {entry!r}")
        self.only_keys(entry, _NUMBER_KEYS, full)
        number = Number(
            path=full,
            value=self._value(entry, full, integer=integer, positive=positive),
            source=self.string(entry, "source", full),
            mark=self.string(entry, "mark", full, choices=tuple(MARKS)),
            note=self.string(entry, "note", full, required=False),
        )
        self.numbers.append(number)
        return number

    def _value(self, entry: Mapping[str, Any], path: str, *, integer: bool,
               positive: bool) -> Fraction:
        full = f"{path}.value"
        if "value" not in entry:
            raise self.fail(full, "missing (expected a number)")
        raw = entry["value"]
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise self.fail(full, f"expected a number, found {type(raw).__name__} {raw!r}")
        if isinstance(raw, float) and not (raw == raw and abs(raw) != float("inf")):
            raise self.fail(full, f"expected a finite number, found {raw!r}")
        # Through the decimal text, so 0.1 in the file is exactly 1/10 (deterministic).
        value = Fraction(raw) if isinstance(raw, int) else Fraction(repr(raw))
        if integer and value.denominator != 1:
            raise self.fail(full, f"expected an integer, found {raw!r}")
        if positive and value <= 0:
            raise self.fail(full, f"expected a number > 0, found {raw!r}")
        if value < 0:
            raise self.fail(full, f"expected a number >= 0, found {raw!r}")
        return value

    def cost(self, doc: Mapping[str, Any], key: str, path: str) -> Fraction:
        """Return a cost entry: a sourced number, or a table of sourced parts that add up.

        In a table of parts, ``iterations`` (an integer) multiplies ``per_iteration``; every
        other part is added. This is how a software routine (the uPD77230's reciprocal) or an
        instruction sequence (an 80387 multiply with its operand transfer) is written down.
        """
        full = f"{path}.{key}" if path else key
        if key not in doc:
            raise self.fail(full, "missing (expected a sourced number or a table of parts)")
        entry = doc[key]
        if isinstance(entry, Mapping) and "value" in entry:
            return self.number(doc, key, path).value
        if not isinstance(entry, Mapping) or not entry:
            raise self.fail(full, "expected a sourced number {value, source, mark} or a "
                                  f"table of sourced parts, found {entry!r}")
        if ("iterations" in entry) != ("per_iteration" in entry):
            raise self.fail(full, "'iterations' and 'per_iteration' must be given together")
        total = Fraction(0)
        for part in entry:
            if part == "per_iteration":
                continue
            if part == "iterations":
                n = self.number(entry, "iterations", full, integer=True)
                each = self.number(entry, "per_iteration", full)
                total += n.value * each.value
            else:
                total += self.number(entry, part, full).value
        return total


def shipped_profiles(folder: str) -> list[str]:
    """Names of the profiles shipped in ``firmware_model/<folder>/``, sorted."""
    return sorted(p.stem for p in _folder(folder).glob("*.toml"))


def profile_path(name: str | Path, folder: str, *, caller: str, what: str) -> Path:
    """Resolve a profile given as a path to a TOML file or as the name of a shipped one.

    Raises
    ------
    ProfileError
        The name is neither a file nor a shipped profile (lists the shipped ones).
    """
    path = Path(name)
    if path.suffix == ".toml" or path.is_file():
        return path
    path = _folder(folder) / f"{name}.toml"
    if not path.is_file():
        raise ProfileError(f"{caller}: unknown {what} {str(name)!r}; "
                           f"shipped profiles: {shipped_profiles(folder)}")
    return path


def _folder(folder: str) -> Path:
    return Path(str(resources.files("firmware_model") / folder))
