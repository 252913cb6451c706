"""The scenario's frozen objects and the vocabularies of its keys, below both the reader that
builds them and :mod:`rtemu.scenario`, which loads files and hands these names on.

Private; import the public names from :mod:`rtemu.scenario`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rtemu.errors import ScenarioError

DEFAULT_SCENARIO = "paper-1ms"
OVERRUN_POLICIES = ("hold", "apply-late", "skip-next")
TIMING_MODELS = ("backplane", "can", "canfd", "ideal")
STUFFING = ("worst", "exact", "none")
TRAJECTORIES = ("slow", "fast", "file")
CONTROL_LAWS = ("pd", "stpp")
THETA0 = ("zero", "physical")
OUTPUT_CHOICES = ("all", "misses", "none")
JOINTS = (1, 2, 3, 4, 5, 6)
#: The plant's watchdog: cycles without a valid voltage before a joint is braked.
DEFAULT_WATCHDOG_CYCLES = 10
#: Longest run a scenario file or ``--duration`` may ask for, emulated seconds (an hour: at
#: 3-5x real time a few hours of wall time; memory stays flat, the outputs' size is checked
#: against the free disk before a run starts).
MAX_DURATION_S = 3600.0


@dataclass(frozen=True, slots=True)
class NodeSpec:
    """A controller node: its name, processor profile, clock override and assigned joints."""

    name: str
    processor: str
    clock_mhz: float | None
    joints: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class IdentSpec:
    """Identification of one joint: model structure, orders, forgetting factor, initial P."""

    structure: str
    na: int
    nb: int
    nc: int
    nk: int
    m: int
    forgetting: float
    p0: float
    #: RLS start: ``zero``, or ``physical`` (the first 4 parameters from
    #: :func:`rtemu.control.stpp.joint_model` at the start pose; na = nb = 2, nk = 1 only).
    theta0: str = "zero"


@dataclass(frozen=True, slots=True)
class ControlSpec:
    """The control law and its gains (per joint 1..6, index 0..5)."""

    law: str
    kp: tuple[float, ...]
    kd: tuple[float, ...]
    #: Closed-loop bandwidth wn of the self-tuning law (rad/s; s^2 + 2 zeta wn s + wn^2).
    stpp_bandwidth_rad_s: float = 60.0
    #: Samples the self-tuning law waits, on the PD baseline, before trusting the estimate.
    stpp_warmup: int = 40
    #: Damping zeta of the closed-loop spec.
    stpp_damping: float = 1.0
    #: Real observer pole of Ao, or None: the fastest Am pole squared.
    stpp_observer_pole: float | None = None
    #: T = Ao (t0 + t1 q^-1) with zero ramp error (else T = t0 Ao).
    stpp_ramp_tracking: bool = True
    #: Clamp an adaptive output beyond the drive range (else hand that sample to PD).
    stpp_clamp_output: bool = True
    #: Reject designs whose R' is unstable (Schur-Cohn).
    stpp_check_r_stable: bool = True
    #: Guard window on |B(1)|: [b_nom / w, b_nom * w] around the joint's physical model.
    stpp_b_window: float = 4.0


@dataclass(frozen=True, slots=True)
class BusSpec:
    """The emulated bus: timing model and its parameters, faults, log and mirror."""

    timing: str
    bitrate: int
    data_bitrate: int
    stuffing: str
    backplane: str
    dbc: Path
    drop_rate: float
    bit_error_rate: float
    log: str
    mirror_interface: str | None
    mirror_channel: str | None


@dataclass(frozen=True, slots=True)
class PlantSpec:
    """The PUMA 560 set-up: active joints, payload, trajectory, parameter overrides."""

    active_joints: tuple[int, ...]
    payload_kg: float
    trajectory: str
    trajectory_file: Path | None
    substep_ns: int
    overrides: tuple[tuple[str, Any], ...]
    #: cycles without a valid voltage after which the plant brakes a joint (0: no watchdog)
    watchdog_cycles: int = DEFAULT_WATCHDOG_CYCLES


@dataclass(frozen=True, slots=True)
class Scenario:
    """A whole validated scenario (frozen; derive variants with :func:`with_overrides`)."""

    name: str
    description: str
    path: Path
    period_ns: int
    deadline_ns: int
    duration_s: float
    seed: int
    overrun: str
    plant: PlantSpec
    host: NodeSpec
    boards: tuple[NodeSpec, ...]
    ident: tuple[tuple[int, IdentSpec], ...]
    control: ControlSpec
    bus: BusSpec
    extra: Mapping[str, Any] = field(default_factory=dict)
    #: ``[outputs]``: what trace.json, frames.log and jobs.csv keep (all, misses, none);
    #: ``(("trace", "all"), ("frames", "all"), ("jobs", "all"))`` unless the file says
    outputs: tuple[tuple[str, str], ...] = (("trace", "all"), ("frames", "all"),
                                            ("jobs", "all"))

    @property
    def n_cycles(self) -> int:
        """Number of sampling cycles in the run."""
        return max(1, round(self.duration_s * 1e9 / self.period_ns))

    @property
    def nodes(self) -> tuple[NodeSpec, ...]:
        """The host first, then the boards in file order."""
        return (self.host, *self.boards)

    def ident_for(self, joint: int) -> IdentSpec:
        """The identification set-up of ``joint``."""
        return dict(self.ident)[joint]

    def controller_of(self, joint: int) -> NodeSpec:
        """The node that runs the identification and control of ``joint``."""
        for node in self.nodes:
            if joint in node.joints:
                return node
        raise KeyError(joint)


# --- checks against the rest of the system ------------------------------------------------


def load_model(processor: str, clock_mhz: float | None, *, where: str = "processor"):
    """Load a processor profile (at ``clock_mhz`` when given) as a ScenarioError on failure."""
    import firmware_model

    try:
        if clock_mhz is None:
            return firmware_model.load_processor(processor)
        return firmware_model.load_processor(processor, clock_mhz=clock_mhz)
    except (ValueError, OSError, KeyError, TypeError) as exc:
        raise ScenarioError(
            f"{where}.processor: expected an existing processor profile"
            f"{'' if clock_mhz is None else f' at clock_mhz={clock_mhz:g}'}, found "
            f"{processor!r} ({exc})"
        ) from None
