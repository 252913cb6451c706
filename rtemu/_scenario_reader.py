"""The TOML walker behind :func:`rtemu.scenario.load_scenario`: checks every key, builds the specs.

Private; import the public names from :mod:`rtemu.scenario`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rtemu._scenario_types import (
    CONTROL_LAWS,
    DEFAULT_WATCHDOG_CYCLES,
    JOINTS,
    MAX_DURATION_S,
    OUTPUT_CHOICES,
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
from rtemu.resources import dbc_path


class _Reader:
    """Walks the raw TOML tables, checking each key against what it may hold."""

    def __init__(self, path: Path, check_deps: bool, label: str | None = None) -> None:
        self.path = path
        self.check_deps = check_deps
        #: what error messages name: the file, or the caller's label for a scenario that
        #: was built in memory (a sweep point); relative paths still resolve from ``path``
        self.label = label if label is not None else str(path)

    def fail(self, key: str, expected: str, found: object) -> ScenarioError:
        # a key path with spaces, line ends or other unprintable characters is quoted, so
        # the message stays one line that shows the key as it is
        shown = key if all(c.isprintable() and not c.isspace() for c in key) else repr(key)
        exc = ScenarioError(f"{self.label}: {shown}: expected {expected}, found {found!r}")
        exc.key = key  # the key path alone, for callers that attribute the error (sweeps)
        return exc

    def table(self, raw: Mapping, key: str, allowed: set[str]) -> dict:
        if not isinstance(raw, Mapping):
            raise self.fail(key or "(top level)", "a table", raw)
        unknown = sorted(set(raw) - allowed)
        if unknown:
            where = f"{key}.{unknown[0]}" if key else unknown[0]
            raise self.fail(where, f"one of the known keys ({', '.join(sorted(allowed))})",
                            f"unknown key {unknown[0]!r}")
        return dict(raw)

    def get(self, raw: Mapping, key: str, prefix: str, kind: str, default: Any = ..., *,
            lo: float | None = None, hi: float | None = None, lo_open: bool = False,
            choices: tuple[str, ...] | None = None) -> Any:
        path = f"{prefix}.{key}" if prefix else key
        if key not in raw:
            if default is ...:
                raise self.fail(path, f"a {kind} (required key)", "nothing")
            return default
        value = raw[key]
        if kind == "int":
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif kind == "number":
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            ok = ok and math.isfinite(value)
        elif kind == "str":
            ok = isinstance(value, str)
        elif kind == "bool":
            ok = isinstance(value, bool)
        else:  # pragma: no cover - internal misuse
            raise AssertionError(kind)
        if not ok:
            raise self.fail(path, f"a {kind}", value)
        if choices is not None and value not in choices:
            raise self.fail(path, f"one of {', '.join(choices)}", value)
        if lo is not None and (value <= lo if lo_open else value < lo):
            raise self.fail(path, f"a {kind} {'>' if lo_open else '>='} {lo:g}", value)
        if hi is not None and value > hi:
            raise self.fail(path, f"a {kind} <= {hi:g}", value)
        return float(value) if kind == "number" else value

    def joints(self, raw: Mapping, key: str, prefix: str, default: Any = ...) -> tuple[int, ...]:
        path = f"{prefix}.{key}"
        if key not in raw:
            if default is ...:
                raise self.fail(path, "a list of joints 1..6 (required key)", "nothing")
            return default
        value = raw[key]
        if not isinstance(value, list) or not all(
            isinstance(j, int) and not isinstance(j, bool) for j in value
        ):
            raise self.fail(path, "a list of joint numbers 1..6", value)
        for j in value:
            if j not in JOINTS:
                raise self.fail(path, "joint numbers 1..6", j)
        if len(set(value)) != len(value):
            dup = next(j for j in value if value.count(j) > 1)
            raise self.fail(path, "each joint once", f"joint {dup} twice")
        return tuple(value)

    def per_joint(self, raw: Mapping, key: str, prefix: str, default: float) -> tuple[float, ...]:
        path = f"{prefix}.{key}"
        value = raw.get(key, default)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value] * 6
        if (not isinstance(value, list) or len(value) != 6 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                and v >= 0 for v in value)):
            raise self.fail(path, "a number >= 0 or a list of 6 numbers >= 0 (joints 1..6)",
                            value)
        return tuple(float(v) for v in value)

    # --- sections --------------------------------------------------------------------

    def scenario(self, raw: Mapping) -> Scenario:
        top = self.table(raw, "", {
            "name", "description", "period_us", "deadline_us", "duration_s", "seed", "overrun",
            "plant", "host", "board", "identification", "control", "bus", "outputs",
        })
        name = self.get(top, "name", "", "str", self.path.stem)
        description = self.get(top, "description", "", "str", "")
        period_us = self.get(top, "period_us", "", "int", lo=1, hi=1_000_000)
        deadline_us = self.get(top, "deadline_us", "", "int", period_us, lo=1, hi=period_us)
        period_ns = period_us * 1000
        duration_s = self.get(top, "duration_s", "", "number", lo=period_ns / 1e9,
                              hi=MAX_DURATION_S)
        seed = self.get(top, "seed", "", "int", 0, lo=0)
        overrun = self.get(top, "overrun", "", "str", "hold", choices=OVERRUN_POLICIES)
        plant = self.plant(top.get("plant", {}))
        host = self.node(top.get("host", {}), "host", default_name="host",
                         default_processor="i386-387")
        boards_raw = top.get("board", [])
        if not isinstance(boards_raw, list):
            raise self.fail("board", "an array of tables ([[board]])", boards_raw)
        boards = tuple(
            self.node(b, f"board[{i}]", default_name=f"dsp{i + 1}",
                      default_processor="upd77230")
            for i, b in enumerate(boards_raw)
        )
        self.check_assignment(plant, host, boards)
        ident = self.ident(top.get("identification", {}), plant.active_joints)
        control = self.control(top.get("control", {}))
        bus = self.bus(top.get("bus", {}))
        outputs = self.outputs(top.get("outputs", {}))
        return Scenario(
            name=name, description=description, path=self.path, period_ns=period_ns,
            deadline_ns=deadline_us * 1000, duration_s=duration_s, seed=seed, overrun=overrun,
            plant=plant, host=host, boards=boards, ident=ident, control=control, bus=bus,
            outputs=outputs,
        )

    def outputs(self, raw: Mapping) -> tuple[tuple[str, str], ...]:
        p = "outputs"
        t = self.table(raw, p, {"trace", "frames", "jobs"})
        return tuple((k, self.get(t, k, p, "str", "all", choices=OUTPUT_CHOICES))
                     for k in ("trace", "frames", "jobs"))

    def plant(self, raw: Mapping) -> PlantSpec:
        p = "plant"
        t = self.table(raw, p, {"active_joints", "payload_kg", "trajectory", "trajectory_file",
                                "substep_us", "overrides", "watchdog_cycles"})
        trajectory = self.get(t, "trajectory", p, "str", "slow", choices=TRAJECTORIES)
        traj_file = None
        if trajectory == "file":
            name = self.get(t, "trajectory_file", p, "str")
            traj_file = (self.path.parent / name).resolve()
            if not traj_file.is_file():
                raise self.fail(f"{p}.trajectory_file", "an existing CSV file", name)
        elif "trajectory_file" in t:
            raise self.fail(f"{p}.trajectory_file", "no file unless trajectory = \"file\"",
                            t["trajectory_file"])
        overrides = t.get("overrides", {})
        if not isinstance(overrides, Mapping):
            raise self.fail(f"{p}.overrides", "a table of parameter overrides", overrides)
        substep_us = self.get(t, "substep_us", p, "number", 200.0, lo=0, lo_open=True, hi=10_000)
        substep_ns = round(substep_us * 1000)
        if substep_ns <= 0 or abs(substep_ns - substep_us * 1000) > 1e-6:
            raise self.fail(f"{p}.substep_us", "a whole number of nanoseconds", substep_us)
        if self.check_deps and overrides:
            from rtemu.plant.params import apply_overrides, default_table

            for name, value in overrides.items():
                try:
                    apply_overrides(default_table(), {name: value})
                except ValueError as exc:
                    raise self.fail(f"{p}.overrides.{name}",
                                    f"a valid PUMA 560 parameter override ({exc})",
                                    value) from None
        if self.check_deps and traj_file is not None:
            from rtemu.plant.trajectory import trajectory_from_csv

            try:
                traj = trajectory_from_csv(traj_file)
            except ValueError as exc:
                raise self.fail(f"{p}.trajectory_file", f"a readable trajectory CSV ({exc})",
                                t["trajectory_file"]) from None
            self.check_trajectory_range(traj, overrides, f"{p}.trajectory_file")
        active = self.joints(t, "active_joints", p, (1, 2, 3))
        if not active:
            raise self.fail(f"{p}.active_joints", "at least one joint", [])
        return PlantSpec(
            active_joints=active,
            payload_kg=self.get(t, "payload_kg", p, "number", 0.0, lo=0, hi=10),
            trajectory=trajectory,
            trajectory_file=traj_file,
            substep_ns=substep_ns,
            overrides=tuple(sorted(overrides.items())),
            watchdog_cycles=self.get(t, "watchdog_cycles", p, "int", DEFAULT_WATCHDOG_CYCLES,
                                     lo=0, hi=1_000_000),
        )

    def check_trajectory_range(self, traj, overrides: Mapping, key: str) -> None:
        """Every reference position within the joint limits (``qlim_lower``/``qlim_upper``,
        overrides applied): a setpoint beyond them cannot be sent (its frame's range) or
        followed, and would fail mid-run."""
        import numpy as np

        from rtemu.plant.params import apply_overrides, default_table

        table = apply_overrides(default_table(), dict(overrides))
        lo, hi = table["qlim_lower"].array(), table["qlim_upper"].array()
        bad = (traj.q < lo) | (traj.q > hi)
        if bad.any():
            k, j = (int(v) for v in np.argwhere(bad)[0])
            raise self.fail(key, f"joint positions within the joint limits (q{j + 1} in "
                            f"[{lo[j]:.4g}, {hi[j]:.4g}] rad)",
                            f"q{j + 1} = {traj.q[k, j]:.6g} rad at t = {traj.t_ns[k] / 1e9:g} s")

    def node(self, raw: Mapping, p: str, *, default_name: str, default_processor: str
             ) -> NodeSpec:
        t = self.table(raw, p, {"name", "processor", "clock_mhz", "joints"})
        clock = self.get(t, "clock_mhz", p, "number", None, lo=0, lo_open=True, hi=1000)
        processor = self.get(t, "processor", p, "str", default_processor)
        if self.check_deps:
            load_model(processor, clock, where=f"{self.label}: {p}")
        return NodeSpec(
            name=self.get(t, "name", p, "str", default_name),
            processor=processor,
            clock_mhz=clock,
            joints=self.joints(t, "joints", p, () if p == "host" else ...),
        )

    def check_assignment(self, plant: PlantSpec, host: NodeSpec, boards: tuple[NodeSpec, ...]
                         ) -> None:
        names = [host.name] + [b.name for b in boards]
        for i, b in enumerate(boards):
            if b.name in names[: i + 1] or b.name == "plant":
                raise self.fail(f"board[{i}].name", "a node name used once (not 'plant')", b.name)
        owner: dict[int, str] = {}
        for key, node in [("host.joints", host)] + [
                (f"board[{i}].joints", b) for i, b in enumerate(boards)]:
            for j in node.joints:
                if j in owner:
                    raise self.fail(key, "each joint assigned to one node",
                                    f"joint {j} already assigned to {owner[j]}")
                if j not in plant.active_joints:
                    raise self.fail(key, f"active joints only ({list(plant.active_joints)})",
                                    f"joint {j}")
                owner[j] = node.name
        for j in plant.active_joints:
            if j not in owner:
                raise self.fail("plant.active_joints", "every active joint assigned to the host "
                                "or a board", f"joint {j} assigned to no node")

    def ident(self, raw: Mapping, active: tuple[int, ...]) -> tuple[tuple[int, IdentSpec], ...]:
        p = "identification"
        keys = {"structure", "na", "nb", "nc", "nk", "m", "forgetting", "p0", "theta0"}
        t = self.table(raw, p, keys | {"joint"})
        base = self.ident_spec(t, p, None)
        per = t.get("joint", {})
        if not isinstance(per, Mapping):
            raise self.fail(f"{p}.joint", "a table of per-joint tables ([identification.joint.N])",
                            per)
        for key in per:
            if key not in {str(j) for j in active}:
                raise self.fail(f"{p}.joint.{key}", f"an active joint ({list(active)})", key)
        out = []
        for j in active:
            sub = per.get(str(j))
            if sub is None:
                out.append((j, base))
            else:
                q = f"{p}.joint.{j}"
                out.append((j, self.ident_spec(self.table(sub, q, keys), q, base)))
        return tuple(out)

    def ident_spec(self, t: Mapping, p: str, base: IdentSpec | None) -> IdentSpec:
        d = base
        spec = IdentSpec(
            structure=self.get(t, "structure", p, "str", d.structure if d else "varmax"),
            na=self.get(t, "na", p, "int", d.na if d else 2, lo=1, hi=8),
            nb=self.get(t, "nb", p, "int", d.nb if d else 2, lo=1, hi=8),
            nc=self.get(t, "nc", p, "int", d.nc if d else 2, lo=1, hi=8),
            nk=self.get(t, "nk", p, "int", d.nk if d else 1, lo=1, hi=8),
            m=self.get(t, "m", p, "int", d.m if d else 2, lo=1, hi=6),
            forgetting=self.get(t, "forgetting", p, "number", d.forgetting if d else 0.95,
                                lo=0, lo_open=True, hi=1),
            p0=self.get(t, "p0", p, "number", d.p0 if d else 1000.0, lo=0, lo_open=True,
                        hi=1e12),
            theta0=self.get(t, "theta0", p, "str", d.theta0 if d else "zero", choices=THETA0),
        )
        if spec.theta0 == "physical" and (spec.na, spec.nb, spec.nk) != (2, 2, 1):
            key = "theta0" if "theta0" in t else next(
                (k for k in ("na", "nb", "nk") if k in t), "theta0")
            raise self.fail(f"{p}.{key}", "na = nb = 2 and nk = 1 with theta0 = \"physical\" "
                            "(the joint's physical model has 2 poles and 2 zeros, delay 1)",
                            f"na={spec.na}, nb={spec.nb}, nk={spec.nk}")
        if self.check_deps and (base is None or spec != base):
            from rtemu.ident import make_structure

            try:
                make_structure(spec.structure, na=spec.na, nb=spec.nb, nc=spec.nc, nk=spec.nk,
                               m=spec.m)
            except ValueError as exc:
                raise self.fail(f"{p}.structure", f"a known model structure ({exc})",
                                spec.structure) from None
        return spec

    def control(self, raw: Mapping) -> ControlSpec:
        p = "control"
        t = self.table(raw, p, {"law", "kp", "kd", "stpp_bandwidth_rad_s", "stpp_warmup",
                                "stpp_damping", "stpp_observer_pole", "stpp_ramp_tracking",
                                "stpp_clamp_output", "stpp_check_r_stable", "stpp_b_window"})
        observer = self.get(t, "stpp_observer_pole", p, "number", None, lo=-1, hi=1)
        if observer is not None and abs(observer) >= 1.0:
            raise self.fail(f"{p}.stpp_observer_pole", "a number in (-1, 1) (a stable pole)",
                            observer)
        return ControlSpec(
            law=self.get(t, "law", p, "str", "pd", choices=CONTROL_LAWS),
            kp=self.per_joint(t, "kp", p, 0.0) if "kp" in t else (),
            kd=self.per_joint(t, "kd", p, 0.0) if "kd" in t else (),
            stpp_bandwidth_rad_s=self.get(t, "stpp_bandwidth_rad_s", p, "number", 60.0, lo=0,
                                          lo_open=True, hi=1e4),
            stpp_warmup=self.get(t, "stpp_warmup", p, "int", 40, lo=0, hi=1_000_000),
            stpp_damping=self.get(t, "stpp_damping", p, "number", 1.0, lo=0, lo_open=True,
                                  hi=100),
            stpp_observer_pole=observer,
            stpp_ramp_tracking=self.get(t, "stpp_ramp_tracking", p, "bool", True),
            stpp_clamp_output=self.get(t, "stpp_clamp_output", p, "bool", True),
            stpp_check_r_stable=self.get(t, "stpp_check_r_stable", p, "bool", True),
            stpp_b_window=self.get(t, "stpp_b_window", p, "number", 4.0, lo=1, lo_open=True,
                                   hi=1e6),
        )

    def bus(self, raw: Mapping) -> BusSpec:
        p = "bus"
        t = self.table(raw, p, {"timing", "bitrate", "data_bitrate", "stuffing", "backplane",
                                "dbc", "drop_rate", "bit_error_rate", "log", "mirror"})
        timing = self.get(t, "timing", p, "str", "backplane", choices=TIMING_MODELS)
        bitrate = self.get(t, "bitrate", p, "int", 1_000_000, lo=1000, hi=10_000_000)
        data_bitrate = self.get(t, "data_bitrate", p, "int", max(bitrate, 2_000_000),
                                lo=bitrate, hi=20_000_000)
        dbc = t.get("dbc")
        if dbc is None:
            dbc_file = dbc_path()
        else:
            if not isinstance(dbc, str):
                raise self.fail(f"{p}.dbc", "a path to a .dbc file", dbc)
            dbc_file = (self.path.parent / dbc).resolve()
            if not dbc_file.is_file():
                raise self.fail(f"{p}.dbc", "an existing .dbc file", dbc)
        log = self.get(t, "log", p, "str", "frames.log")
        if Path(log).name != log or Path(log).suffix not in (".log", ".asc", ".blf", ".csv"):
            raise self.fail(f"{p}.log", "a file name ending .log, .asc, .blf or .csv", log)
        backplane = self.get(t, "backplane", p, "str", "pc-at")
        if self.check_deps and timing == "backplane":
            import firmware_model

            try:
                firmware_model.load_backplane(backplane)
            except (ValueError, OSError, KeyError) as exc:
                raise self.fail(f"{p}.backplane", f"an existing backplane profile ({exc})",
                                backplane) from None
        mirror = t.get("mirror")
        m_iface = m_chan = None
        if isinstance(mirror, str):  # the --bus form, INTERFACE:CHANNEL
            m_iface, sep, m_chan = mirror.partition(":")
            if not (sep and m_iface.strip() and m_chan):
                raise self.fail(f"{p}.mirror", "INTERFACE:CHANNEL (e.g. \"socketcan:vcan0\") "
                                "or a table {interface, channel}", mirror)
            m_iface = m_iface.strip()
        elif mirror is not None:
            mt = self.table(mirror, f"{p}.mirror", {"interface", "channel"})
            m_iface = self.get(mt, "interface", f"{p}.mirror", "str")
            m_chan = self.get(mt, "channel", f"{p}.mirror", "str")
        return BusSpec(
            timing=timing,
            bitrate=bitrate,
            data_bitrate=data_bitrate,
            stuffing=self.get(t, "stuffing", p, "str", "worst", choices=STUFFING),
            backplane=backplane,
            dbc=dbc_file,
            drop_rate=self.get(t, "drop_rate", p, "number", 0.0, lo=0, hi=1),
            bit_error_rate=self.get(t, "bit_error_rate", p, "number", 0.0, lo=0, hi=0.1),
            log=log,
            mirror_interface=m_iface,
            mirror_channel=m_chan,
        )


# --- checks before a run ---------------------------------------------------------------------


def pre_run_checks(scenario: Scenario) -> None:
    """What a run would find only once it had started, checked before anything is written:
    the start pose's joint inertias (a zero one leaves the joint without a control law), and
    that the mirror bus opens. Each failure is a :class:`ScenarioError` naming the file and
    the key.
    """
    _check_start_inertia(scenario)
    _check_mirror(scenario)


def _check_start_inertia(s: Scenario) -> None:
    import numpy as np

    from rtemu.plant import Puma560
    from rtemu.plant.trajectory import HOME

    keys = [k for k, _ in s.plant.overrides if k in ("inertia", "Jm", "mass", "G", "r")]
    where = f"plant.overrides.{keys[0]}" if keys else "plant.overrides"
    try:
        robot = Puma560(payload_kg=s.plant.payload_kg, **dict(s.plant.overrides))
        q0 = HOME
        if s.plant.trajectory == "file":
            from rtemu.plant.trajectory import trajectory_from_csv

            q0 = trajectory_from_csv(s.plant.trajectory_file).q[0]
        inertia = np.diag(robot.inertia(q0)).copy()
    except (ValueError, TypeError, ArithmeticError) as exc:
        raise ScenarioError(f"{s.path}: {where}: expected parameters the PUMA 560 model "
                            f"accepts, found {dict(s.plant.overrides)!r} ({exc})") from None
    for j in s.plant.active_joints:
        value = float(inertia[j - 1])
        if not (value > 0 and np.isfinite(value)):
            raise ScenarioError(
                f"{s.path}: {where}: expected a positive effective inertia of every active "
                f"joint at the start pose (link inertia + Jm G^2), found joint {j}: "
                f"{value:g} kg m^2")


def _check_mirror(s: Scenario) -> None:
    if s.bus.mirror_interface is None:
        return
    import can

    try:
        bus = can.Bus(interface=s.bus.mirror_interface, channel=s.bus.mirror_channel)
    except Exception as exc:  # python-can raises CanError, OSError, ImportError, ...
        raise ScenarioError(
            f"{s.path}: bus.mirror: expected a python-can bus that opens, found interface="
            f"{s.bus.mirror_interface!r} channel={s.bus.mirror_channel!r} "
            f"({type(exc).__name__}: {exc})") from None
    bus.shutdown()
