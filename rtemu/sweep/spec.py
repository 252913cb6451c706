"""Sweep files: TOML -> a validated list of points, each a resolved scenario with its key.

A sweep names a ``base`` scenario, ``[grid]`` axes (key paths into the scenario's TOML, or the
names of ``[variants.AXIS.NAME]`` partial scenarios merged over the base) and optional
``[[point]]`` explicit points. Every point is built and validated by the scenario reader before
anything runs; an error names the sweep file, the axis and the point.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rtemu.errors import ScenarioError
from rtemu.scenario import Scenario, resolve, scenario_from_dict
from rtemu.sweep._paths import absolute_paths as _absolute_paths
from rtemu.sweep._paths import blame as _blame
from rtemu.sweep._paths import merge as _merge
from rtemu.sweep._paths import quote as _quote
from rtemu.sweep._paths import segments as _segments
from rtemu.sweep._paths import set_path as _set_path
from rtemu.sweep._paths import text as _text
from rtemu.sweep.key import scenario_key

#: Columns every row has; an axis may not take one of these names.
RESULT_COLUMNS = ("point", "verdict", "misses", "error", "wall_s", "mode")
_TOP_KEYS = {"name", "description", "base", "duration_s", "grid", "variants", "point", "map",
             "labels"}


def sweep_dir() -> Path:
    """The directory of the shipped sweep files (``rtemu/sweeps`` installed, else the
    repository's top-level ``sweeps/``)."""
    here = Path(__file__).resolve().parent.parent
    installed = here / "sweeps"
    return installed if installed.is_dir() else here.parent / "sweeps"


def sweep_names() -> list[str]:
    """Names of the shipped sweep files."""
    return sorted(p.stem for p in sweep_dir().glob("*.toml"))


@dataclass(frozen=True, slots=True)
class Point:
    """One point of a sweep: its axis values (as written), resolved TOML, scenario and key."""

    index: int
    values: dict[str, Any]
    raw: dict[str, Any]
    scenario: Scenario
    key: str


@dataclass(frozen=True, slots=True)
class Sweep:
    """A validated sweep file.

    Attributes
    ----------
    path : Path
        The sweep file.
    name : str
    base : Path
        The base scenario's file.
    axes : list of str
        Axis names in file order (grid axes, then axes only explicit points name).
    variants : dict
        Per variant axis, its value names in file order.
    labels : dict
        Axis -> label for plots (units included).
    map_axes : list of str
        The default ``--map`` (x, y[, column facet[, row facet]]).
    points : list of Point
    duration_s : float or None
    """

    path: Path
    name: str
    description: str
    base: Path
    axes: list[str]
    variants: dict[str, list[str]]
    labels: dict[str, str]
    map_axes: list[str]
    points: list[Point]
    duration_s: float | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def deadline_ns(self) -> int:
        """The deadline of the first point (every point's, unless an axis changes it)."""
        return self.points[0].scenario.deadline_ns


def resolve_sweep(name_or_path: str | Path) -> Path:
    """The file of a shipped sweep name, or the given path."""
    text = str(name_or_path)
    path = Path(text)
    if path.suffix == ".toml" or path.exists() or "/" in text:
        if not path.is_file():
            raise ScenarioError(f"{path}: sweep file not found")
        return path
    shipped = sweep_dir() / f"{text}.toml"
    if not shipped.is_file():
        raise ScenarioError(f"unknown sweep {text!r}: expected a shipped name "
                            f"({', '.join(sweep_names())}) or a path to a .toml file")
    return shipped


def load_sweep(name_or_path: str | Path, *, duration_s: float | None = None) -> Sweep:
    """Read a sweep file and build and validate every point.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped sweep name (``design-space``) or a path.
    duration_s : float, optional
        Overrides the file's ``duration_s`` (the command line wins).

    Returns
    -------
    Sweep

    Raises
    ------
    ScenarioError
        One message naming the sweep file, the axis and the point; nothing has run.
    """
    path = resolve_sweep(name_or_path)
    try:
        top = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    return _Builder(path, top, duration_s).build()


class _Builder:
    """Checks the sweep file's own keys, then builds every point."""

    def __init__(self, path: Path, top: dict, duration_s: float | None) -> None:
        self.path, self.top, self.duration = path, top, duration_s

    def fail(self, key: str, expected: str, found: object) -> ScenarioError:
        return ScenarioError(f"{self.path}: {key}: expected {expected}, found {found!r}")

    def build(self) -> Sweep:
        top = self.top
        unknown = sorted(set(top) - _TOP_KEYS)
        if unknown:
            raise self.fail(unknown[0], f"one of the known keys ({', '.join(sorted(_TOP_KEYS))})",
                            f"unknown key {unknown[0]!r}")
        base_path, base_raw = self.base()
        duration = self.duration if self.duration is not None else top.get("duration_s")
        if duration is not None and (isinstance(duration, bool) or not isinstance(
                duration, (int, float)) or not math.isfinite(duration) or duration <= 0):
            raise self.fail("duration_s", "a number of seconds > 0", duration)
        variants = self.variants()
        grid = self.grid(variants)
        explicit = self.explicit(variants)
        axes = list(grid)
        for values in explicit:
            axes += [a for a in values if a not in axes]
        for axis in axes:
            if axis in RESULT_COLUMNS:
                raise self.fail(f"grid.{axis}", "an axis name that is not a result column "
                                f"({', '.join(RESULT_COLUMNS)})", axis)
        combos = [dict(zip(grid, c, strict=True)) for c in itertools.product(*grid.values())]
        combos += explicit
        if not combos:
            raise self.fail("grid", "at least one axis in [grid] or one [[point]]", "none")
        name = top.get("name", self.path.stem)
        points = []
        for i, values in enumerate(combos):
            points.append(self.point(i, len(combos), values, base_path, base_raw, variants,
                                     duration, name))
        self.check_axes_matter(grid, points[: len(combos) - len(explicit)])
        labels = top.get("labels", {})
        if not isinstance(labels, Mapping) or not all(
                isinstance(v, str) for v in labels.values()):
            raise self.fail("labels", "a table of axis = \"label (unit)\"", labels)
        for a in labels:
            if a not in axes:
                raise self.fail(f"labels.{a}", f"an axis of this sweep ({', '.join(axes)})", a)
        map_axes = top.get("map")
        if map_axes is None:
            map_axes = default_map(axes, points)
        map_axes = check_map_axes(map_axes, axes, where=f"{self.path}: map")
        dups = len(points) - len({p.key for p in points})
        notes = [f"{dups} points resolve to a scenario another point already has; they share "
                 f"its result"] if dups else []
        return Sweep(path=self.path, name=str(name), description=str(top.get("description", "")),
                     base=base_path, axes=axes, variants={a: list(v) for a, v in variants.items()},
                     labels=dict(labels), map_axes=map_axes, points=points,
                     duration_s=None if duration is None else float(duration), notes=notes)

    # --- the sweep file's own tables -----------------------------------------------------

    def base(self) -> tuple[Path, dict]:
        base = self.top.get("base")
        if not isinstance(base, str):
            raise self.fail("base", "a shipped scenario name or a path to a .toml file "
                            "(required key)", base if base is not None else "nothing")
        looks_like_path = base.endswith(".toml") or "/" in base
        try:
            file = resolve(self.path.parent / base if looks_like_path else base)
        except ScenarioError as exc:
            raise self.fail("base", "a shipped scenario name or an existing .toml file",
                            f"{base} ({exc})") from None
        try:
            raw = tomllib.loads(file.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, OSError) as exc:
            raise self.fail("base", "a readable scenario TOML file", f"{file} ({exc})") from None
        return file, _absolute_paths(raw, file.parent)

    def variants(self) -> dict[str, dict[str, dict]]:
        raw = self.top.get("variants", {})
        if not isinstance(raw, Mapping):
            raise self.fail("variants", "tables [variants.AXIS.NAME] of partial scenarios", raw)
        out: dict[str, dict[str, dict]] = {}
        for axis, named in raw.items():
            if not isinstance(named, Mapping) or not named:
                raise self.fail(f"variants.{axis}", "tables [variants.AXIS.NAME] of partial "
                                "scenarios (at least one)", named)
            for name, partial in named.items():
                if not isinstance(partial, Mapping):
                    raise self.fail(f"variants.{axis}.{name}", "a table (a partial scenario)",
                                    partial)
            out[axis] = {n: _absolute_paths(dict(p), self.path.parent) for n, p in named.items()}
        return out

    def grid(self, variants: dict) -> dict[str, list]:
        grid = self.top.get("grid", {})
        if not isinstance(grid, Mapping):
            raise self.fail("grid", "a table of axis = [values]", grid)
        for axis, values in grid.items():
            where = f"grid.{_quote(axis)}"
            if not isinstance(values, list) or not values:
                raise self.fail(where, "a non-empty list of values", values)
            texts = [_text(v) for v in values]
            dup = next((v for v, t in zip(values, texts, strict=True) if texts.count(t) > 1),
                       None)
            if dup is not None:
                raise self.fail(where, "each value once", f"{dup!r} twice")
            if axis in variants:
                for v in values:
                    if v not in variants[axis]:
                        raise self.fail(where, f"names of the variants in [variants.{axis}] "
                                        f"({', '.join(variants[axis])})", v)
            else:
                _segments(axis, where, self.path)
        unused = [a for a in variants if a not in grid and not any(
            a in p for p in self.top.get("point", []) if isinstance(p, Mapping))]
        if unused:
            raise self.fail(f"variants.{unused[0]}", "an axis used in [grid] or a [[point]]",
                            "an unused variant axis")
        return dict(grid)

    def explicit(self, variants: dict) -> list[dict]:
        points = self.top.get("point", [])
        if not isinstance(points, list) or not all(isinstance(p, Mapping) for p in points):
            raise self.fail("point", "an array of tables [[point]]", points)
        out = []
        for i, p in enumerate(points):
            if not p:
                raise self.fail(f"point[{i}]", "at least one axis = value", {})
            for axis, value in p.items():
                if axis in variants:
                    if value not in variants[axis]:
                        raise self.fail(f"point[{i}].{_quote(axis)}", "the name of a variant "
                                        f"in [variants.{axis}] ({', '.join(variants[axis])})",
                                        value)
                else:
                    _segments(axis, f"point[{i}].{_quote(axis)}", self.path)
            out.append(dict(p))
        return out

    # --- points --------------------------------------------------------------------------

    def point(self, i: int, n: int, values: dict, base_path: Path, base_raw: dict,
              variants: dict, duration: float | None, name: str) -> Point:
        where = (f"{self.path}: point {i + 1} of {n} ("
                 + ", ".join(f"{a} = {_text(v)}" for a, v in values.items()) + ")")
        raw = copy.deepcopy(base_raw)
        # variants first (they may change the layout), then key paths over the result
        for axis, value in values.items():
            if axis in variants:
                _merge(raw, copy.deepcopy(variants[axis][value]))
        for axis, value in values.items():
            if axis not in variants:
                try:
                    _set_path(raw, _segments(axis, axis, self.path), copy.deepcopy(value))
                except ScenarioError as exc:
                    raise ScenarioError(f"{where}: axis {axis!r} = {_text(value)}: "
                                        f"{exc}") from None
        if duration is not None:
            raw["duration_s"] = float(duration)
        raw["name"] = str(name)
        label = "\0"
        try:
            scenario = scenario_from_dict(raw, path=base_path, label=label)
        except ScenarioError as exc:
            msg = str(exc).replace(f"{label}: ", "")
            axis = _blame(getattr(exc, "key", None) or msg, values, variants)
            who = (f"axis {axis!r} = {_text(values[axis])}" if axis is not None
                   else "this combination")
            raise ScenarioError(f"{where}: {who}: {msg}") from None
        key = scenario_key(scenario)
        raw["name"] = f"{name}-{key[:8]}"
        return Point(index=i, values=dict(values), raw=raw,
                     scenario=scenario, key=key)

    def check_axes_matter(self, grid: dict, points: list[Point]) -> None:
        """An axis whose every value gives the same scenarios is a key accepted and ignored."""
        for axis, values in grid.items():
            if len(values) < 2:
                continue
            groups: dict[str, set[str]] = {}
            for p in points:
                rest = json.dumps({a: _text(v) for a, v in p.values.items() if a != axis},
                                  sort_keys=True)
                groups.setdefault(rest, set()).add(p.key)
            if all(len(keys) == 1 for keys in groups.values()):
                raise self.fail(f"grid.{_quote(axis)}", "values that change the scenario",
                                "every point the same whatever its value (for example "
                                "board[*] in a sweep with no boards)")


def default_map(axes: list[str], points: list[Point]) -> list[str]:
    """The first two axes with several values as x and y, and the next two, when they have at
    most four values, as column and row facets (so fewer axes are reduced to their worst)."""
    counts = {a: len({_text(p.values.get(a)) for p in points}) for a in axes}
    multi = [a for a in axes if counts[a] > 1]
    chosen = (multi + [a for a in axes if a not in multi])[:2]
    for a in multi[2:4]:
        if counts[a] > 4:
            break
        chosen.append(a)
    return chosen


def check_map_axes(map_axes: object, axes: list[str], *, where: str) -> list[str]:
    """``map`` / ``--map``: 1 to 4 distinct axes of the sweep (x, y, column, row facets)."""
    if isinstance(map_axes, str):
        map_axes = [a.strip() for a in map_axes.split(",") if a.strip()]
    if (not isinstance(map_axes, list) or not 1 <= len(map_axes) <= 4
            or not all(isinstance(a, str) for a in map_axes)):
        raise ScenarioError(f"{where}: expected X,Y[,COLUMN[,ROW]] (axes of the sweep), "
                            f"found {map_axes!r}")
    for a in map_axes:
        if a not in axes:
            raise ScenarioError(f"{where}: expected axes of the sweep ({', '.join(axes)}), "
                                f"found {a!r}")
    if len(set(map_axes)) != len(map_axes):
        raise ScenarioError(f"{where}: expected distinct axes, found {map_axes!r}")
    return list(map_axes)
