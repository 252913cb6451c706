"""The PUMA 560 parameter table: every number with its source, assumptions marked as such.

Sources are the ones of ``reference/puma560.md``: RTB-Py = roboticstoolbox-python 1.5.0
``models/DH/Puma560.py`` (the toolbox's transcription of Armstrong-Khatib-Burdick 1986 and Corke &
Armstrong-Helouvry 1994/95, "params of 8/95"); RVC = the RVC joint-2 velocity-loop example.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from rtemu.errors import InputError

N_JOINTS = 6
_RTB = "RTB-Py 1.5.0 models/DH/Puma560.py (= RTB-M mdl_puma560.m)"
_RTB_MOTOR = _RTB + "; referred to the motor"


@dataclass(frozen=True, slots=True)
class Param:
    """One entry of the parameter table.

    Parameters
    ----------
    name : str
        Key used in ``Puma560(**overrides)`` and scenario files.
    value : tuple
        Per-joint values (6 entries; 6 rows of 3 for ``com`` and ``inertia``) or a 1-tuple for a
        scalar.
    unit : str
        SI unit.
    source : str
        Where the number comes from; ``"override"`` when a caller replaced it.
    assumption : bool
        True when no source gives the number and it is an explicit modelling choice.
    reasoning : str
        Why the number (or the assumption) is what it is.
    """

    name: str
    value: tuple
    unit: str
    source: str
    assumption: bool = False
    reasoning: str = ""

    def array(self) -> np.ndarray:
        """Return the value as a float64 array (scalar entries as shape ``(1,)``)."""
        return np.array(self.value, dtype=np.float64)


def _p(name, value, unit, source, assumption=False, reasoning=""):
    return Param(name, tuple(value), unit, source, assumption, reasoning)


_DEG = math.pi / 180.0

#: The shape of every table entry: "joint" (6,), "joint3" (6, 3) or "scalar" (1,).
SHAPES: dict[str, str] = {}

_TABLE: tuple[Param, ...] = (
    # ---- kinematics (standard DH, A_j = Rz(q) Tz(d) Tx(a) Rx(alpha)) ----
    _p("d", (0.67183, 0.0, 0.15005, 0.4318, 0.0, 0.0), "m", _RTB,
       reasoning="d1 includes the 26.45 in pedestal (RTB-Py); dynamics do not depend on it"),
    _p("a", (0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0), "m", _RTB),
    _p("alpha", (math.pi / 2, 0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0), "rad", _RTB),
    _p("qlim_lower", tuple(v * _DEG for v in (-160, -45, -225, -110, -100, -266)), "rad",
       _RTB + " citing Wang & Chen, IEEE T-RA 7(4) 1991",
       reasoning="the installed oracle's set; GitHub main differs and no manual settles it"),
    _p("qlim_upper", tuple(v * _DEG for v in (160, 225, 45, 170, 100, 266)), "rad",
       _RTB + " citing Wang & Chen, IEEE T-RA 7(4) 1991"),
    # ---- rigid bodies (COM and inertia about the COM, in link frame j) ----
    _p("mass", (0.0, 17.4, 4.8, 0.82, 0.34, 0.09), "kg", _RTB,
       reasoning="m1 = 0: Armstrong found no value and it does not enter tau1"),
    _p("com", ((0.0, 0.0, 0.0), (-0.3638, 0.006, 0.2275), (-0.0203, -0.0141, 0.070),
               (0.0, 0.019, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.032)), "m", _RTB),
    _p("inertia", ((0.0, 0.35, 0.0), (0.13, 0.524, 0.539), (0.066, 0.086, 0.0125),
                   (1.8e-3, 1.3e-3, 1.8e-3), (0.3e-3, 0.4e-3, 0.3e-3),
                   (0.15e-3, 0.15e-3, 0.04e-3)), "kg m^2", _RTB,
       reasoning="diagonal (Ixx, Iyy, Izz) about the COM; all products of inertia are 0"),
    _p("gravity", (9.81,), "m/s^2", "RTB-Py default gravity [0, 0, -9.81]"),
    # ---- drive mechanics, referred to the motor ----
    _p("Jm", (200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6), "kg m^2", _RTB_MOTOR,
       reasoning="least certain large term: AKB 1986 gives 291e-6..409e-6 for joints 1-3"),
    _p("G", (-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686), "1", _RTB,
       reasoning="signed: theta_motor = G q and tau_joint = G tau_motor"),
    _p("B", (1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6), "N m s/rad", _RTB_MOTOR),
    _p("Tc_pos", (0.395, 0.126, 0.132, 11.2e-3, 9.26e-3, 3.96e-3), "N m", _RTB_MOTOR,
       reasoning="Coulomb level for qd > 0 (Tc[0], as Link.friction uses it)"),
    _p("Tc_neg", (-0.435, -0.071, -0.105, -16.9e-3, -14.5e-3, -10.5e-3), "N m", _RTB_MOTOR,
       reasoning="Coulomb level for qd < 0 (Tc[1]); negative"),
    _p("breakaway_ratio", (1.0,), "1", "assumption", True,
       "static (breakaway) friction = ratio x Coulomb level; no source gives stiction, and the "
       "toolbox's model has none, so 1.0 (breakaway at the Coulomb level, no Stribeck drop) keeps "
       "the moving plant identical to RTB's; raise it to study stiction"),
    # ---- electrical drive chain ----
    _p("Km", (0.228, 0.228, 0.228, 0.085, 0.085, 0.085), "N m/A",
       "joint 2: RVC vloop example (roblocks.slx, RVC3 vloop.py); others: assumption", True,
       "only joint 2 is sourced (0.228); joints 1-3 share Jm = 200e-6 in the table, so the same "
       "motor type and Km are assumed; joints 4-6 (Jm = 33e-6, a smaller motor) take 0.085, the "
       "middle of the unverified 0.07-0.1 range of puma560.md 3.3"),
    _p("Ka", (0.4, 0.4, 0.4, 0.4, 0.4, 0.4), "A/V", "assumption", True,
       "current-amplifier transconductance [X]; 0.4 A/V at the 10 V limit gives 4 A, i.e. "
       "0.912 N m on the joint-2 motor, matching the RVC example's +-0.9 N m motor torque limit; "
       "joint limits then are about 57/98/49/26/24/26 N m, enough to hold the arm (max gravity "
       "load 46 N m on joint 2) and to drive the 'fast' trajectory mostly unsaturated"),
    _p("Vmax", (10.0, 10.0, 10.0, 10.0, 10.0, 10.0), "V", "assumption", True,
       "amplifier input saturation i = Ka sat(v, +-Vmax); equal to the DAC range by default so "
       "the full DAC span is usable; lower it to emulate a current limit"),
    _p("dac_range", (10.0,), "V", "assumption", True,
       "bipolar +-10 V, the usual analog servo-command span of 1980s motion interfaces; a "
       "command outside it is an input error, as a DAC cannot produce it"),
    _p("dac_bits", (12.0,), "bit", "assumption", True,
       "12-bit DAC (LSB 4.88 mV), the common width for servo outputs of the period [X]"),
    _p("encoder_cpr", (1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0), "count/motor rev",
       "assumption", True,
       "incremental encoder on the motor shaft, 250 lines x4 quadrature [X]; with the gears this "
       "gives 5.8e-5 rad per count on joint 2 and 1.0e-4 rad on joint 1"),
    _p("qd_max", (1.0, 1.0, 1.0, 2.0, 2.0, 2.0), "rad/s", "assumption", True,
       "maximum joint speeds [X] (ARTE: 'not available'; 0.5 m/s tool speed 'from datasheet'). "
       "1 rad/s on the major axes moves the wrist centre of the stretched arm at about 0.9 m/s, "
       "the order of the quoted tool speed (0.5-1 krpm at the motors); the lighter wrist gets "
       "2 rad/s (about 1.5 krpm). The 'fast' trajectory runs at 100 % and 'slow' at 50 %"),
)

for _entry in _TABLE:
    _arr = _entry.array()
    SHAPES[_entry.name] = "scalar" if _arr.shape == (1,) else (
        "joint3" if _arr.shape == (N_JOINTS, 3) else "joint")
del _entry, _arr

_EXPECTED = {"scalar": (1,), "joint": (N_JOINTS,), "joint3": (N_JOINTS, 3)}


def default_table() -> dict[str, Param]:
    """Return a fresh copy of the default table, ``{name: Param}`` in table order."""
    return {p.name: p for p in _TABLE}


def apply_overrides(
    table: Mapping[str, Param], overrides: Mapping[str, object]
) -> dict[str, Param]:
    """Return ``table`` with ``overrides`` applied; scalars broadcast to all joints.

    Raises
    ------
    InputError
        For an unknown name, a wrong shape or a non-finite value.
    """
    out = dict(table)
    for name, value in overrides.items():
        if name not in out:
            raise InputError(f"unknown PUMA 560 parameter {name!r}; known: {sorted(out)}")
        kind = SHAPES[name]
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"parameter {name!r} must be numeric, got {value!r}") from exc
        if kind == "joint" and arr.shape == ():
            arr = np.full(N_JOINTS, float(arr))
        elif kind == "scalar" and arr.shape == ():
            arr = arr.reshape(1)
        if arr.shape != _EXPECTED[kind]:
            raise InputError(
                f"parameter {name!r} must have shape {_EXPECTED[kind]}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputError(f"parameter {name!r} must be finite, got {arr.tolist()}")
        old = out[name]
        value_t = tuple(tuple(r) for r in arr.tolist()) if kind == "joint3" else tuple(arr.tolist())
        out[name] = Param(name, value_t, old.unit, "override", False,
                          f"overridden by the caller (default from: {old.source})")
    _check(out)
    return out


def _check(table: Mapping[str, Param]) -> None:
    """Physical sanity checks that keep the kernels well defined."""
    def arr(n):
        return table[n].array()
    if np.any(arr("mass") < 0) or np.any(arr("inertia") < 0) or np.any(arr("Jm") < 0):
        raise InputError("parameters 'mass', 'inertia' and 'Jm' must be >= 0")
    if np.any(arr("G") == 0):
        raise InputError(f"parameter 'G' must be non-zero, got {arr('G').tolist()}")
    if np.any(arr("B") < 0) or np.any(arr("Tc_pos") < 0) or np.any(arr("Tc_neg") > 0):
        raise InputError("need B >= 0, Tc_pos >= 0 and Tc_neg <= 0")
    if np.any(arr("qlim_lower") >= arr("qlim_upper")):
        raise InputError("every 'qlim_lower' must be below its 'qlim_upper'")
    if arr("breakaway_ratio")[0] < 0 or arr("dac_range")[0] <= 0:
        raise InputError("need breakaway_ratio >= 0 and dac_range > 0")
    bits = arr("dac_bits")[0]
    if bits != int(bits) or not 2 <= bits <= 32:
        raise InputError(f"parameter 'dac_bits' must be an integer in 2..32, got {bits}")
    for n in ("Km", "Ka", "Vmax", "encoder_cpr", "qd_max"):
        if np.any(arr(n) <= 0):
            raise InputError(f"parameter {n!r} must be > 0, got {arr(n).tolist()}")


def frozen(table: Mapping[str, Param]) -> Mapping[str, Param]:
    """A read-only view of a table."""
    return MappingProxyType(dict(table))


def as_markdown(table: Mapping[str, Param]) -> str:
    """Render a table as Markdown (name, value, unit, assumption, source, reasoning)."""
    rows = ["| name | value | unit | assumption | source | reasoning |",
            "|---|---|---|---|---|---|"]
    for p in table.values():
        val = ", ".join(f"{v:g}" if not isinstance(v, tuple) else "(" + " ".join(
            f"{x:g}" for x in v) + ")" for v in p.value)
        rows.append(f"| {p.name} | {val} | {p.unit} | {'yes' if p.assumption else 'no'} | "
                    f"{p.source} | {p.reasoning} |")
    return "\n".join(rows)
