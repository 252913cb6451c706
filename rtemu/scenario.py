"""Scenario files: TOML -> validated, frozen objects, before anything runs.

Every check happens in :func:`load_scenario`; an error names the file, the key path, what was
expected and what was found. Precedence when the command line overrides a value (``--duration``,
``--seed``): command line, then the file, then the defaults below (:func:`with_overrides`).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rtemu._scenario_reader import _Reader
from rtemu._scenario_types import (
    CONTROL_LAWS,
    DEFAULT_SCENARIO,
    JOINTS,
    MAX_DURATION_S,
    OVERRUN_POLICIES,
    STUFFING,
    THETA0,
    TIMING_MODELS,
    TRAJECTORIES,
    BusSpec,
    ControlSpec,
    IdentSpec,
    NodeSpec,
    PlantSpec,
    Scenario,
    load_model,
)
from rtemu.errors import ScenarioError
from rtemu.resources import scenario_dir

__all__ = [
    "CONTROL_LAWS", "DEFAULT_SCENARIO", "JOINTS", "MAX_DURATION_S", "OVERRUN_POLICIES",
    "STUFFING", "THETA0", "TIMING_MODELS", "TRAJECTORIES", "BusSpec", "ControlSpec",
    "IdentSpec", "NodeSpec", "PlantSpec", "Scenario", "load_model", "load_scenario", "resolve",
    "scenario_from_dict",
    "scenario_names", "with_overrides",
]


# --- loading -----------------------------------------------------------------------------


def scenario_names() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in scenario_dir().glob("*.toml"))


def resolve(name_or_path: str | Path) -> Path:
    """The file of a shipped scenario name, or the given path."""
    text = str(name_or_path)
    if not text.strip():
        raise ScenarioError(f"SCENARIO: expected a shipped scenario name "
                            f"({', '.join(scenario_names())}) or a .toml path, found {text!r}")
    path = Path(text)
    if path.suffix == ".toml" or path.exists() or "/" in text:
        if not path.is_file():
            what = "a directory" if path.is_dir() else "no such file"
            raise ScenarioError(f"{path}: scenario file not found: expected a scenario "
                                f".toml file, found {what}")
        return path
    shipped = scenario_dir() / f"{text}.toml"
    if not shipped.is_file():
        raise ScenarioError(
            f"unknown scenario {text!r}: expected a shipped name ({', '.join(scenario_names())})"
            " or a path to a .toml file"
        )
    return shipped


def load_scenario(
    name_or_path: str | Path = DEFAULT_SCENARIO, *, check_deps: bool = True
) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped scenario name (``paper-1ms``) or a path to a TOML file.
    check_deps : bool
        Also check that the processor profiles, model structures and frame database the
        scenario names exist (True; tests of the file grammar alone may switch it off).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Naming the file, the key path, the expectation and what was found.
    """
    path = resolve(name_or_path)
    try:
        data = path.read_bytes()
        # UTF-8 as TOML requires; a byte-order mark (some editors write one) is skipped
        raw = tomllib.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(f"{path}: line {line}: expected UTF-8 text (TOML), found byte "
                            f"0x{data[exc.start]:02X}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc}") from None
    return scenario_from_dict(raw, path=path, check_deps=check_deps)


def scenario_from_dict(raw: Mapping[str, Any], *, path: str | Path, check_deps: bool = True,
                       label: str | None = None) -> Scenario:
    """Validate a scenario given as its parsed TOML tables (the same checks as a file's).

    Parameters
    ----------
    raw : mapping
        What :func:`tomllib.loads` returns for a scenario file.
    path : str or Path
        The file the scenario stands for: relative ``bus.dbc`` and ``plant.trajectory_file``
        resolve from its directory, and its stem is the default name.
    check_deps : bool
        As for :func:`load_scenario`.
    label : str, optional
        What error messages name instead of ``path`` (for example a sweep file and point).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Naming ``label`` (or ``path``), the key path, the expectation and what was found; the
        exception's ``key`` attribute holds the key path when the reader knows it.
    """
    reader = _Reader(Path(path), check_deps, label)
    scenario = reader.scenario(raw)
    if check_deps:
        from rtemu.bus.layouts import check_dbc  # here: the rest of the module is stdlib only

        check_dbc(scenario.bus.dbc, scenario.plant.active_joints, len(scenario.boards),
                  where=f"{reader.label}: bus.dbc")
    return scenario


def with_overrides(
    scenario: Scenario, *, duration_s: float | None = None, seed: int | None = None
) -> Scenario:
    """A copy of ``scenario`` with command-line overrides applied (they win over the file)."""
    changes: dict[str, Any] = {}
    where = f"{scenario.path}: (command line)"
    if duration_s is not None:
        if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
                and duration_s * 1e9 >= scenario.period_ns):
            raise ScenarioError(
                f"{where} duration: expected at least one period "
                f"({scenario.period_ns / 1e9:g} s), found {duration_s!r}"
            )
        if duration_s > MAX_DURATION_S:
            raise ScenarioError(
                f"{where} duration: expected at most {MAX_DURATION_S:g} s (the longest run "
                f"a scenario may ask for), found {duration_s!r}"
            )
        changes["duration_s"] = float(duration_s)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError(f"{where} seed: expected an integer >= 0, found {seed!r}")
        changes["seed"] = seed
    return dataclasses.replace(scenario, **changes)
