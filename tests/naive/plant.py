"""Slow, obviously correct PUMA 560 references: homogeneous transforms and link Jacobians.

Independent of Newton-Euler: M(q) = sum_j m_j Jv_j^T Jv_j + Jw_j^T I_j^world Jw_j + diag(Jm G^2),
gravity load g(q) = dV/dq = sum_j m_j g Jv_j^T z, energy = 1/2 qd^T M qd + V; the bodies are the
links plus the payload (a point mass on link 6).
"""

from __future__ import annotations

import math

import numpy as np


def _table(robot):
    p = {n: robot.param(n) for n in ("d", "a", "alpha", "mass", "Jm", "G")}
    p["com"] = robot.param("com").reshape(6, 3)
    p["inertia"] = robot.param("inertia").reshape(6, 3)
    p["g"] = float(robot.param("gravity")[0])
    return p


def frames(robot, q) -> list[np.ndarray]:
    """World transforms T_0 (base), T_1 .. T_6 of the standard-DH frames."""
    p = _table(robot)
    T = np.eye(4)
    out = [T.copy()]
    for j in range(6):
        c, s = math.cos(q[j]), math.sin(q[j])
        ca, sa = math.cos(p["alpha"][j]), math.sin(p["alpha"][j])
        A = np.array([[c, -s * ca, s * sa, p["a"][j] * c], [s, c * ca, -c * sa, p["a"][j] * s],
                      [0, sa, ca, p["d"][j]], [0, 0, 0, 1.0]])
        T = T @ A
        out.append(T.copy())
    return out


def bodies(robot) -> list[tuple[int, float, np.ndarray, np.ndarray]]:
    """Rigid bodies as (link j = 0..5, mass, COM in frame j+1, inertia about the COM in frame
    j+1): the six links, then the payload as a point mass of link 6 when there is one."""
    p = _table(robot)
    out = [(j, float(p["mass"][j]), p["com"][j], np.diag(p["inertia"][j])) for j in range(6)]
    m = float(robot.param("payload_kg")[0])
    if m > 0.0:
        out.append((5, m, robot.param("payload_com"), np.zeros((3, 3))))
    return out


def com_jacobians(robot, q):
    """Per body (see :func:`bodies`): world COM, Jv (3x6), Jw (3x6), world inertia about the
    COM, mass."""
    Ts = frames(robot, q)
    result = []
    for j, m, com, inertia_j in bodies(robot):
        Tj = Ts[j + 1]
        c = Tj[:3, :3] @ com + Tj[:3, 3]
        Jv, Jw = np.zeros((3, 6)), np.zeros((3, 6))
        for k in range(j + 1):  # joint k+1 rotates about z of frame k
            z, o = Ts[k][:3, 2], Ts[k][:3, 3]
            Jv[:, k] = np.cross(z, c - o)
            Jw[:, k] = z
        R = Tj[:3, :3]
        result.append((c, Jv, Jw, R @ inertia_j @ R.T, m))
    return result


def inertia(robot, q) -> np.ndarray:
    p = _table(robot)
    M = np.diag(p["Jm"] * p["G"] ** 2)
    for _c, Jv, Jw, I, m in com_jacobians(robot, q):
        M = M + m * Jv.T @ Jv + Jw.T @ I @ Jw
    return M


def gravity(robot, q) -> np.ndarray:
    p = _table(robot)
    tau = np.zeros(6)
    for _c, Jv, _Jw, _I, m in com_jacobians(robot, q):
        tau += m * p["g"] * Jv[2]
    return tau


def energy(robot, q, qd) -> tuple[float, float]:
    """(total, kinetic) mechanical energy, J."""
    p = _table(robot)
    ke = 0.5 * qd @ inertia(robot, q) @ qd
    pe = sum(m * p["g"] * c[2] for c, _Jv, _Jw, _I, m in com_jacobians(robot, q))
    return float(ke + pe), float(ke)


def composite(robot, q, k: int) -> tuple[float, np.ndarray, np.ndarray]:
    """Links k..6 (1-based) and the payload as one body at ``q``, in world coordinates:
    (mass, COM, inertia about that COM), summed body by body (parallel axes)."""
    parts = [(m, c, I) for (j, *_), (c, _Jv, _Jw, I, m) in
             zip(bodies(robot), com_jacobians(robot, q), strict=True) if j + 1 >= k]
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    total = np.zeros((3, 3))
    for m, c, I in parts:
        d = c - com
        total += I + m * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, total


def drive_torque(robot, volts: float, joint: int) -> float:
    """Drive chain of one joint (1..6), step by step."""
    bits = int(robot.param("dac_bits")[0])
    rng = float(robot.param("dac_range")[0])
    lsb = rng / 2 ** (bits - 1)
    code = math.floor(volts / lsb + 0.5)
    code = max(-(2 ** (bits - 1)), min(2 ** (bits - 1) - 1, code))
    v = code * lsb
    vmax = robot.param("Vmax")[joint - 1]
    v = max(-vmax, min(vmax, v))
    current = robot.param("Ka")[joint - 1] * v
    motor_torque = robot.param("Km")[joint - 1] * current
    return float(robot.param("G")[joint - 1] * motor_torque)
