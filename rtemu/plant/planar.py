"""Independent pymunk model of joints 2-3 (joint 1 and the wrist locked): the 2-D cross-check.

With q1 and q4..6 fixed the arm moves in the vertical plane (world x, z) about the parallel
joint-2 and joint-3 axes (both world -y at q1 = 0), and link 2 and links 3-6 act as two rigid
planar bodies: the reduction is exact (``reference/puma560.md`` section 6). The planar masses,
centres of mass and moments come from the parameter table through a plain homogeneous-transform
forward kinematics here, not through the compiled kernels. Only this module imports pymunk.
"""

from __future__ import annotations

import math

import numpy as np

from rtemu.errors import InputError
from rtemu.plant.robot import Puma560


def _dh(q: float, d: float, a: float, alpha: float) -> np.ndarray:
    """A = Rz(q) Tz(d) Tx(a) Rx(alpha) as a 4x4 matrix."""
    c, s, ca, sa = math.cos(q), math.sin(q), math.cos(alpha), math.sin(alpha)
    return np.array([[c, -s * ca, s * sa, a * c], [s, c * ca, -c * sa, a * s],
                     [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]])


def planar_bodies(robot: Puma560, q) -> dict[str, tuple]:
    """Planar rigid bodies at pose ``q`` (q1 = 0): ``{name: (mass, com_xz, moment, pivot_xz)}``.

    ``moment`` is about the body's own COM around the plane normal; ``link2`` is link 2 with
    its pivot at joint 2, ``link3_6`` is links 3-6 as one body with its pivot at joint 3.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (6,) or q[0] != 0.0:
        raise InputError(f"q must be 6 joint angles with q1 = 0 (the plane x-z), got {q.tolist()}")
    p = {n: robot.param(n) for n in ("d", "a", "alpha", "mass", "com", "inertia")}
    p["com"] = p["com"].reshape(6, 3)
    p["inertia"] = p["inertia"].reshape(6, 3)
    T = np.eye(4)
    frames = []
    for j in range(6):
        T = T @ _dh(q[j], p["d"][j], p["a"][j], p["alpha"][j])
        frames.append(T.copy())
    links = []
    for j in range(6):
        R, o = frames[j][:3, :3], frames[j][:3, 3]
        c = R @ p["com"][j] + o
        i_world = R @ np.diag(p["inertia"][j]) @ R.T
        links.append((p["mass"][j], np.array([c[0], c[2]]), i_world[1, 1]))
    # joint j+1 sits on the origin of frame j (standard DH)
    pivot2 = frames[0][:3, 3][[0, 2]]
    pivot3 = frames[1][:3, 3][[0, 2]]
    m2, c2, i2 = links[1]
    m36 = sum(links[j][0] for j in range(2, 6))
    c36 = sum(links[j][0] * links[j][1] for j in range(2, 6)) / m36
    i36 = sum(links[j][2] + links[j][0] * float(np.sum((links[j][1] - c36) ** 2))
              for j in range(2, 6))
    return {"link2": (m2, c2, i2, pivot2), "link3_6": (m36, c36, i36, pivot3)}


class PlanarPuma:
    """Joints 2 and 3 of the PUMA 560 as two pymunk bodies on pivot joints.

    Parameters
    ----------
    robot : Puma560
        Parameter table (rigid bodies only: pymunk has no motor inertia or friction; build the
        robot with ``Jm=0`` to compare dynamics).
    q0 : array_like, shape (6,)
        Initial pose; q1 must be 0; q4..q6 stay locked at their values.
    qd0 : (float, float)
        Initial velocities of joints 2 and 3, rad/s.
    iterations : int
        pymunk solver iterations.
    """

    def __init__(self, robot: Puma560, q0, *, qd0=(0.0, 0.0), iterations: int = 10) -> None:
        import pymunk  # the only pymunk import in rtemu

        bodies = planar_bodies(robot, q0)
        self._q0 = np.asarray(q0, dtype=np.float64)
        self.space = pymunk.Space()
        self.space.iterations = int(iterations)
        self.space.gravity = (0.0, -float(robot.param("gravity")[0]))
        made = []
        for name in ("link2", "link3_6"):
            m, c, i, _ = bodies[name]
            b = pymunk.Body(float(m), float(i))
            b.position = (float(c[0]), float(c[1]))
            made.append(b)
        self.link2, self.link3_6 = made
        p2, p3 = bodies["link2"][3], bodies["link3_6"][3]
        self.space.add(self.link2, self.link3_6,
                       pymunk.PivotJoint(self.space.static_body, self.link2, tuple(p2)),
                       pymunk.PivotJoint(self.link2, self.link3_6, tuple(p3)))
        self._anchor3 = self.link2.world_to_local(tuple(p3))
        self._anchor2 = tuple(p2)
        # initial velocities: body 2 spins about pivot 2, body 3 about pivot 3 riding on body 2
        w2, w3 = float(qd0[0]), float(qd0[0] + qd0[1])
        self.link2.angular_velocity = w2
        self.link2.velocity = _spin(w2, p2, self.link2.position)
        v3, rel = _spin(w2, p2, p3), _spin(w3, p3, self.link3_6.position)
        self.link3_6.angular_velocity = w3
        self.link3_6.velocity = (v3[0] + rel[0], v3[1] + rel[1])

    def step(self, dt_s: float, tau2: float = 0.0, tau3: float = 0.0) -> None:
        """Advance ``dt_s`` with joint torques tau2 (base -> link 2) and tau3 (link 2 -> 3)."""
        self.link2.torque = tau2 - tau3
        self.link3_6.torque = tau3
        self.space.step(dt_s)

    def angles(self) -> tuple[float, float]:
        """Joint angles (q2, q3), rad."""
        a2, a3 = self.link2.angle, self.link3_6.angle
        return float(self._q0[1] + a2), float(self._q0[2] + a3 - a2)

    def gravity_torques(self) -> tuple[float, float]:
        """Gravity load (j2, j3), N m, from the bodies' current COM and pivot positions."""
        g = -self.space.gravity[1]
        p2 = self._anchor2
        p3 = self.link2.local_to_world(self._anchor3)
        c2 = self.link2.local_to_world(self.link2.center_of_gravity)
        c3 = self.link3_6.local_to_world(self.link3_6.center_of_gravity)
        m2, m3 = self.link2.mass, self.link3_6.mass
        t3 = m3 * g * (c3[0] - p3[0])
        t2 = m2 * g * (c2[0] - p2[0]) + m3 * g * (c3[0] - p2[0])
        return float(t2), float(t3)


def _spin(w: float, pivot, point) -> tuple[float, float]:
    """Velocity of ``point`` on a body spinning at ``w`` about a fixed ``pivot`` (2-D)."""
    return (-w * (point[1] - pivot[1]), w * (point[0] - pivot[0]))
