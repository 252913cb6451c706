"""Section 3's experiment: gather joint voltage/position pairs, identify all five structures.

:func:`gather` runs the PUMA 560 plant along the slow or fast trajectory under the baseline PD
controller and samples (u, y) every 5 ms; :func:`identify_tracks` fits every structure to every
joint; :func:`run_experiment` does both for a variant (unloaded, payload, encoder noise).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from rtemu.errors import InputError
from rtemu.paper.data import STRUCTURES, IdentTrace, PaperData, TrackRecord

#: The paper's identification settings (section 3).
FORGETTING = 0.95
ORDER_N = 2
ORDER_M = 2
SAMPLE_NS = 5_000_000
#: The baseline controller's period: the existing PUMA servo samples at about 1 ms.
CONTROL_NS = 1_000_000
JOINTS: tuple[int, ...] = (1, 2, 3)
TRAJECTORIES: tuple[str, ...] = ("slow", "fast")


@dataclass(frozen=True)
class Variant:
    """One version of the experiment's plant and sensors.

    Parameters
    ----------
    name : str
        Label in the tables (``unloaded``, ``payload``, ``encoder noise``).
    payload_kg : float
        Point mass at the flange, kg.
    payload_com : tuple of 3 floats
        Its position in the link-6 frame, m.
    encoder_noise_counts : float
        Standard deviation of Gaussian noise added to every encoder reading, in counts
        (the controller and the identifier both see the noisy reading).
    """

    name: str
    payload_kg: float = 0.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    encoder_noise_counts: float = 0.0

    def as_dict(self) -> dict[str, object]:
        """The variant's settings, for the tables."""
        return {"payload_kg": self.payload_kg, "payload_com_m": list(self.payload_com),
                "encoder_noise_counts_rms": self.encoder_noise_counts}


#: The paper's experiment, and the two variants of the second table. The payload is the
#: Robotics Toolbox's standard 2.5 kg at 0.1 m along the flange axis (RVC3 chapter 9); the
#: encoder noise is 3 counts rms, a few counts of electrical noise on a 1000-count encoder.
UNLOADED = Variant("unloaded")
PAYLOAD = Variant("payload", payload_kg=2.5, payload_com=(0.0, 0.0, 0.1))
NOISE = Variant("encoder noise", encoder_noise_counts=3.0)
VARIANTS: tuple[Variant, ...] = (PAYLOAD, NOISE)


@dataclass(frozen=True)
class ExperimentSettings:
    """Inputs of :func:`run_experiment` (recorded beside the results).

    Parameters
    ----------
    forgetting : float
        RLS forgetting factor mu (the paper: 0.95).
    n, m : int
        Linear order (na = nb = nc = n) and nonlinear order m (the paper: 2, 2).
    p0 : float
        Initial covariance P(0) = p0 I; theta(0) = 0 ("without good initial estimates").
    duration_s : float or None
        Truncate each trajectory to this many seconds (None: the whole trajectory).
    joints, trajectories : tuple
        What to record and identify.
    seed : int
        Seed of the encoder-noise generator.
    """

    forgetting: float = FORGETTING
    n: int = ORDER_N
    m: int = ORDER_M
    p0: float = 1000.0
    duration_s: float | None = None
    joints: tuple[int, ...] = JOINTS
    trajectories: tuple[str, ...] = TRAJECTORIES
    seed: int = 0
    sample_ns: int = SAMPLE_NS
    control_ns: int = CONTROL_NS
    structures: tuple[str, ...] = field(default=STRUCTURES)

    def as_dict(self) -> dict[str, object]:
        """The settings as plain values."""
        return {"forgetting": self.forgetting, "n": self.n, "m": self.m, "p0": self.p0,
                "theta0": 0.0, "duration_s": self.duration_s, "joints": list(self.joints),
                "trajectories": list(self.trajectories), "seed": self.seed,
                "sample_ms": self.sample_ns / 1e6, "control_ms": self.control_ns / 1e6}


def identify_tracks(
    tracks: Mapping[str, TrackRecord],
    *,
    forgetting: float = FORGETTING,
    n: int = ORDER_N,
    m: int = ORDER_M,
    p0: float = 1000.0,
    structures: Sequence[str] = STRUCTURES,
) -> dict[tuple[str, int, str], IdentTrace]:
    """Identify every structure on every joint of every track (u: volts, y: rad).

    Returns
    -------
    dict
        ``{(trajectory, joint, structure): IdentTrace}``.
    """
    from rtemu.ident import identify, make_structure

    # one structure per kind for every track and joint (a bad kind fails before any run)
    built = {kind: make_structure(kind, na=n, nb=n, nc=n, m=m) for kind in structures}
    out = {}
    for name, rec in tracks.items():
        for c, joint in enumerate(rec.joints):
            u = np.ascontiguousarray(rec.u[:, c], dtype=np.float64)
            y = np.ascontiguousarray(rec.q[:, c], dtype=np.float64)
            for kind, st in built.items():
                res = identify(st, u, y, forgetting=forgetting, p0=p0)
                out[(name, joint, kind)] = IdentTrace(
                    trajectory=name, joint=joint, structure=kind, t_s=rec.t_s,
                    theta=res.theta, names=tuple(st.names), error=res.error, loss=res.loss,
                    ops_per_update=res.ops_per_update.as_dict(),
                )
    return out


def run_experiment(settings: ExperimentSettings = ExperimentSettings(),
                   variant: Variant = UNLOADED) -> PaperData:
    """Gather every trajectory for ``variant`` and identify every structure on every joint."""
    tracks = {
        tr: gather(tr, settings.joints, duration_s=settings.duration_s,
                   payload_kg=variant.payload_kg, payload_com=variant.payload_com,
                   encoder_noise_counts=variant.encoder_noise_counts, seed=settings.seed,
                   sample_ns=settings.sample_ns, control_ns=settings.control_ns)
        for tr in settings.trajectories
    }
    traces = identify_tracks(tracks, forgetting=settings.forgetting, n=settings.n,
                             m=settings.m, p0=settings.p0, structures=settings.structures)
    return PaperData(tracks=tracks, traces=traces,
                     settings={**settings.as_dict(), "variant": variant.name,
                               **variant.as_dict()})


def gather(
    trajectory: str,
    joints: Sequence[int] = JOINTS,
    *,
    duration_s: float | None = None,
    payload_kg: float = 0.0,
    payload_com: Sequence[float] = (0.0, 0.0, 0.0),
    encoder_noise_counts: float = 0.0,
    seed: int = 0,
    sample_ns: int = SAMPLE_NS,
    control_ns: int = CONTROL_NS,
) -> TrackRecord:
    """Track ``trajectory`` with the PUMA 560 under the baseline PD law; sample (u, y) pairs.

    The plant's active joints are ``joints`` (the others locked, brakes on), the PD law runs
    every ``control_ns`` on the encoder readings (gains from :func:`rtemu.control.pd.pd_gains`
    at the start pose, no gravity feed-forward), and every ``sample_ns`` the encoder position
    y(k) and the voltage u(k) commanded right after reading it are recorded, as the paper's
    data-gathering set-up logged joint voltage / joint position pairs.

    Parameters
    ----------
    trajectory : {'slow', 'fast'}
        50 % or 100 % of the maximum joint speed (:func:`rtemu.plant.trajectory.trajectory`).
    joints : sequence of int
        Joints to move and record (1..6).
    duration_s : float, optional
        Truncate the trajectory (default: its whole length, two round trips).
    payload_kg, payload_com
        Flange payload (mass in kg, position in the link-6 frame in m).
    encoder_noise_counts : float
        Standard deviation of Gaussian noise added to each encoder reading, counts.
    seed : int
        Seed of the noise generator (the run is bit-for-bit repeatable).
    sample_ns, control_ns : int
        Identification sampling and controller period, ns (sample_ns a multiple of control_ns).

    Returns
    -------
    TrackRecord
    """
    from rtemu.control.pd import PdController, pd_gains
    from rtemu.plant import Puma560
    from rtemu.plant.sim import PlantSim
    from rtemu.plant.trajectory import trajectory as make_trajectory

    js = _check_joints(joints)
    if control_ns <= 0 or sample_ns % control_ns:
        raise InputError(
            f"sample_ns: expected a multiple of control_ns={control_ns}, found {sample_ns}"
        )
    if not (np.isfinite(encoder_noise_counts) and encoder_noise_counts >= 0):
        raise InputError(f"encoder_noise_counts: expected >= 0, found {encoder_noise_counts!r}")
    robot = Puma560(payload_kg=payload_kg, payload_com=tuple(payload_com))
    ref = make_trajectory(trajectory, joints=js, duration_s=duration_s, dt_ns=control_ns)
    idx = np.array(js) - 1
    q0 = ref.q[0]
    sim = PlantSim(robot, q0, active_joints=js)
    kp, kd = pd_gains(np.diag(robot.inertia(q0))[idx], robot.volts_per_newton_metre[idx])
    u_max = float(robot.param("dac_range")[0])
    pd = PdController(kp, kd, period_ns=control_ns, u_max=u_max)
    cpr = robot.counts_per_rad[idx]
    rng = np.random.default_rng(seed)
    every = sample_ns // control_ns
    n_samples = (len(ref) - 1) // every + 1
    t_s = ref.t_ns[::every][:n_samples] / 1e9
    q_ref = np.empty((n_samples, len(js)))
    q_meas = np.empty_like(q_ref)
    u_rec = np.empty_like(q_ref)
    for k in range(len(ref)):
        t = int(ref.t_ns[k])
        sim.advance(t)
        counts = sim.encoders()[idx].astype(np.float64)
        if encoder_noise_counts > 0:
            counts = counts + rng.normal(0.0, encoder_noise_counts, len(js))
        y = counts / cpr
        u = pd.step(ref.q[k, idx], ref.qd[k, idx], y).u
        for c, j in enumerate(js):
            sim.set_voltage(j, float(u[c]), t)
        if k % every == 0:
            i = k // every
            q_ref[i], q_meas[i], u_rec[i] = ref.q[k, idx], y, u
    return TrackRecord(trajectory=trajectory, joints=js, t_s=t_s, q_ref=q_ref, q=q_meas,
                       u=u_rec)


def gather_io(trajectory: str, joints: Sequence[int] = JOINTS,
              **kwargs) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """:func:`gather`, shaped like :func:`rtemu.ident.data.read_io_csv`: ``{"1": (u, y), ...}``.

    For ``rtemu ident --trajectory slow|fast [--joints ...]``: the simulated data set takes the
    place of a CSV file. Keyword arguments go to :func:`gather`.
    """
    rec = gather(trajectory, joints, **kwargs)
    return {str(j): (rec.u[:, c].copy(), rec.q[:, c].copy()) for c, j in enumerate(rec.joints)}


def _check_joints(joints: Sequence[int]) -> tuple[int, ...]:
    js = tuple(int(j) for j in joints)
    if not js or any(j < 1 or j > 6 for j in js) or len(set(js)) != len(js):
        raise InputError(f"joints: expected distinct joint numbers 1..6, found {list(joints)!r}")
    return js
