"""Plant benchmark: forward dynamics per call vs the Robotics Toolbox and pinocchio; 1 s of plant;
the merged plant (locked wrist folded into link 3) vs the same plant over all 6 links.

Run: ``python bench/bench_plant.py`` (needs the bench extra: roboticstoolbox-python, pin), or
``python bench/bench_plant.py --merged`` for the merged-plant figure alone (no extra needed;
``--before REV`` adds the PlantSim of an older git revision, e.g. ``bee925a``, to the same run).
Times are process CPU time (``time.process_time``, robust on a shared machine), best of several
repeats; the ratios against the peers of the same run are what to compare.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from rtemu._numba import njit
from rtemu.plant import HOME, PlantSim, Puma560
from rtemu.plant import _dynamics as dyn

N_STATES = 2000


@njit(cache=False)
def _fd_loop(q, qd, tau, P, reps):
    """Forward dynamics (toolbox semantics) over all rows, ``reps`` times, from compiled code."""
    W = dyn.new_work()
    R, pstar, F, N, M, L, h, b = W
    held = np.zeros(6, dtype=np.int64)
    dirn, qdd, drive = np.zeros(6), np.zeros(6), np.zeros(6)
    acc = 0.0
    for _ in range(reps):
        for r in range(q.shape[0]):
            for i in range(6):
                dirn[i] = dyn._sign(qd[r, i])
            dyn._forward(q[r], qd[r], tau[r], held, dirn, P, R, pstar, F, N, M, L, h, b, qdd,
                         drive)
            acc += qdd[0]
    return acc


def _best(fn, repeats=5) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def _pin_model(robot):
    import pinocchio as pin

    d, a, al = robot.param("d"), robot.param("a"), robot.param("alpha")
    com, inertia = robot.param("com").reshape(6, 3), robot.param("inertia").reshape(6, 3)

    def tf(j):
        c, s = math.cos(al[j]), math.sin(al[j])
        return (pin.SE3(np.eye(3), np.array([0, 0, d[j]])) * pin.SE3(np.eye(3), np.array(
            [a[j], 0, 0])) * pin.SE3(np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), np.zeros(3)))

    model, parent = pin.Model(), 0
    for j in range(6):
        parent = model.addJoint(parent, pin.JointModelRZ(),
                                pin.SE3.Identity() if j == 0 else tf(j - 1), f"j{j + 1}")
        model.appendBodyToJoint(parent, pin.Inertia(robot.param("mass")[j], com[j],
                                                    np.diag(inertia[j])), tf(j))
    model.armature = robot.param("Jm") * robot.param("G") ** 2
    return pin, model


def bench_forward_dynamics() -> dict[str, float]:
    import roboticstoolbox as rtb

    robot = Puma560()
    rng = np.random.default_rng(1)
    q = rng.uniform(-np.pi, np.pi, (N_STATES, 6))
    qd = rng.uniform(-2, 2, (N_STATES, 6))
    tau = rng.uniform(-30, 30, (N_STATES, 6))
    _fd_loop(q[:2], qd[:2], tau[:2], robot.packed, 1)  # compile outside the timing
    ours = _best(lambda: _fd_loop(q, qd, tau, robot.packed, 5)) / (5 * N_STATES)
    wrapper = _best(lambda: [robot.forward_dynamics(q[k], qd[k], tau[k])
                             for k in range(N_STATES)]) / N_STATES
    puma = rtb.models.DH.Puma560()
    n_rtb = N_STATES // 4
    rtb_t = _best(lambda: [puma.accel(q[k], qd[k], tau[k]) for k in range(n_rtb)], 3) / n_rtb
    pin, model = _pin_model(robot)
    data = model.createData()
    pin_t = _best(lambda: [pin.aba(model, data, q[k], qd[k], tau[k])
                           for k in range(N_STATES)]) / N_STATES
    return {"ours_compiled": ours, "ours_python_wrapper": wrapper, "rtb_accel": rtb_t,
            "pin_aba": pin_t}


def _peer_second(robot, boundaries_ns, inputs):
    """The same second in Python: RK4 over pinocchio's aba plus toolbox friction (no stick-slip),
    with the same step boundaries and zero-order-hold inputs as PlantSim."""
    pin, model = _pin_model(robot)
    data = model.createData()
    q, qd, tau = HOME.copy(), np.zeros(6), np.zeros(6)
    gain = robot.param("G") * robot.param("Km") * robot.param("Ka")
    k_in = 0

    def f(q, qd):
        return qd, pin.aba(model, data, q, qd, tau + robot.friction(qd))

    t = 0
    for t_next in boundaries_ns:
        while k_in < len(inputs) and inputs[k_in][0] <= t:
            tau[inputs[k_in][1]] = gain[inputs[k_in][1]] * inputs[k_in][2]
            k_in += 1
        h = (t_next - t) * 1e-9
        k1 = f(q, qd)
        k2 = f(q + 0.5 * h * k1[0], qd + 0.5 * h * k1[1])
        k3 = f(q + 0.5 * h * k2[0], qd + 0.5 * h * k2[1])
        k4 = f(q + h * k3[0], qd + h * k3[1])
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qd = qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        t = t_next


def bench_one_second() -> dict[str, float]:
    """One simulated second, 6 joints, 1 ms sampling, one voltage per joint at its own instant."""
    robot = Puma560()
    volts = robot.gravity(HOME) * robot.volts_per_newton_metre
    inputs = [(k * 1_000_000 + 120_000 * (j + 1), j,
               float(volts[j] + 0.5 * math.sin(0.01 * k + j))) for k in range(1000)
              for j in range(6)]

    def run(with_inputs: bool, substep_ns: int = 200_000):
        sim = PlantSim(robot, HOME, substep_ns=substep_ns)
        it = iter(inputs)
        for k in range(1000):
            t = k * 1_000_000
            if with_inputs:
                for _ in range(6):
                    t_in, j, v = next(it)
                    sim.set_voltage(j + 1, v, t_in)
            sim.advance(t + 1_000_000)

    run(True)  # compile
    out = {"plantsim_200us_6_inputs_per_cycle": _best(lambda: run(True), 3),
           "plantsim_200us_no_inputs": _best(lambda: run(False), 3),
           "plantsim_1ms_no_inputs": _best(lambda: run(False, 1_000_000), 3)}
    grid = set(range(200_000, 1_000_000_001, 200_000)) | {t for t, _, _ in inputs}
    split = sorted(grid)
    out["python_rk4_pin_aba_same_steps_6_inputs"] = _best(
        lambda: _peer_second(robot, split, inputs), 1)
    out["python_rk4_pin_aba_1ms_no_inputs"] = _best(
        lambda: _peer_second(robot, range(1_000_000, 1_000_000_001, 1_000_000), []), 1)
    return out


def _plant_sim_at(rev: str, tmp: str):
    """``PlantSim`` of an older commit: its plant kernels and simulator, from ``git show``,
    imported as a package under ``tmp`` (the rest of rtemu is today's)."""
    import importlib
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parent.parent
    pkg = Path(tmp) / "plant_before"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for name in ("_dynamics", "_integrate", "sim"):
        src = subprocess.run(["git", "show", f"{rev}:rtemu/plant/{name}.py"], cwd=repo,
                             capture_output=True, text=True, check=True).stdout
        for mod in ("_dynamics", "_integrate"):
            src = src.replace(f"rtemu.plant.{mod}", f"plant_before.{mod}")
        (pkg / f"{name}.py").write_text(src)
    sys.path.insert(0, tmp)
    return importlib.import_module("plant_before.sim").PlantSim


def bench_merged(seconds: float = 1.0, repeats: int = 7, before: str | None = None,
                 ) -> dict[str, float]:
    """CPU per emulated 1 ms cycle of PlantSim as in paper-1ms (its active joints, sub-step and
    start), merged (default) vs forced over all 6 links, and optionally the ``PlantSim`` of
    commit ``before``; runs interleaved, best of ``repeats``.

    Per cycle, as the engine's plant node: advance 1 ms, read the encoders, queue one voltage
    per active joint (``bench_engine.py``'s ``_plant_alone``).
    """
    import tempfile

    from rtemu.engine import system
    from rtemu.scenario import load_scenario, with_overrides

    s = with_overrides(load_scenario("paper-1ms"), duration_s=seconds)
    robot, q0, active = system.make_robot(s), system.reference(s)[0], s.plant.active_joints
    period, cycles = s.period_ns, s.n_cycles

    def run(cls, **kw) -> float:
        sim = cls(robot, q0, substep_ns=s.plant.substep_ns, active_joints=active, **kw)
        c0 = time.process_time()
        for k in range(1, cycles + 1):
            sim.advance(k * period)
            sim.encoders()
            for i, j in enumerate(active):
                sim.set_voltage(j, 0.1, k * period + 170_000 + 2_000 * i)
        return (time.process_time() - c0) / cycles

    with tempfile.TemporaryDirectory() as tmp:
        variants = {"merged": lambda: run(PlantSim),
                    "full": lambda: run(PlantSim, _full_model=True)}
        if before is not None:
            old = _plant_sim_at(before, tmp)
            variants["before"] = lambda: run(old)
        for fn in variants.values():
            fn()  # compile / load the cached kernels outside the timing
        best = dict.fromkeys(variants, math.inf)
        for _ in range(repeats):  # interleaved: a busy spell on a shared machine hits all
            for name, fn in variants.items():
                best[name] = min(best[name], fn())
    best["links_merged"] = float(PlantSim(robot, q0, active_joints=active)._n_links)
    return best


def _print_merged(m: dict[str, float], before: str | None = None) -> None:
    print("PlantSim per 1 ms cycle, paper-1ms active joints (best of repeats, CPU)")
    print(f"  merged ({m['links_merged']:.0f} links)            {m['merged'] * 1e6:8.2f} us")
    print(f"  full (6 links)              {m['full'] * 1e6:8.2f} us")
    if "before" in m:
        print(f"  PlantSim of {before:15s} {m['before'] * 1e6:8.2f} us")
    print(f"  merged/full                 {m['merged'] / m['full']:8.2f}")
    if "before" in m:
        print(f"  merged/before               {m['merged'] / m['before']:8.2f}")
        print(f"  full/before                 {m['full'] / m['before']:8.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--merged", action="store_true",
                        help="only the merged-plant figure (no peers needed)")
    parser.add_argument("--before", metavar="REV",
                        help="with --merged: also time the PlantSim of git revision REV")
    args = parser.parse_args()
    if args.merged:
        _print_merged(bench_merged(before=args.before), args.before)
        return
    fd = bench_forward_dynamics()
    print("forward dynamics, per call (best of repeats)")
    for k, v in fd.items():
        print(f"  {k:24s} {v * 1e6:8.2f} us")
    print(f"  ours/pin_aba            {fd['ours_compiled'] / fd['pin_aba']:8.2f}  (target <= 3)")
    print(f"  rtb_accel/ours          {fd['rtb_accel'] / fd['ours_compiled']:8.1f}  (target >= 20)")
    sec = bench_one_second()
    print("one simulated second, 6 joints, 1 ms sampling (RK4)")
    for k, v in sec.items():
        print(f"  {k:40s} {v * 1e3:8.1f} ms")
    same = (sec["python_rk4_pin_aba_same_steps_6_inputs"]
            / sec["plantsim_200us_6_inputs_per_cycle"])
    coarse = sec["python_rk4_pin_aba_1ms_no_inputs"] / sec["plantsim_1ms_no_inputs"]
    print(f"  peer/ours, same steps and inputs         {same:8.1f}")
    print(f"  peer/ours, 1 ms steps, no inputs         {coarse:8.1f}")
    _print_merged(bench_merged())


if __name__ == "__main__":
    main()
