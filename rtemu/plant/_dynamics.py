"""Compiled rigid-body dynamics of a 6-joint standard-DH arm: RNE, mass matrix, forward dynamics.

Kernels take the packed parameter array ``P`` (one row per joint, columns ``C_*``) built by
:func:`pack`, and preallocated work arrays from :func:`new_work`, so that the plant simulator can
call them from its own compiled loop without allocating.

The per-evaluation kernels never allocate, so they are compiled without Numba's reference
counting (``_nrt=False``): with it, every array passed down a call was increfed and decrefed
(about 70 atomic operations per forward-dynamics evaluation, ~40 % of its time). The link count
is ``P.shape[0]`` (6, or fewer for a merged table); loops run over the constant ``NJ`` with a
guarded body, which the compiler unrolls, where a loop over ``n`` cost the 6-link case ~20 %.
"""

from __future__ import annotations

import math

import numpy as np

from rtemu._numba import njit

# Columns of the packed per-joint parameter array P.
C_D, C_A, C_SA, C_CA, C_M = 0, 1, 2, 3, 4
C_RX, C_RY, C_RZ, C_IXX, C_IYY, C_IZZ = 5, 6, 7, 8, 9, 10
C_ARM = 11  # armature Jm G^2 (joint-referred motor inertia)
C_VISC = 12  # viscous B G^2
C_CPOS, C_CNEG = 13, 14  # Coulomb |G| Tc+ (>= 0) and |G| Tc- (<= 0)
C_QLO, C_QHI = 15, 16  # hard joint limits
C_BPOS, C_BNEG = 17, 18  # breakaway magnitudes (>= 0) for motion in + and - direction
C_GRAV = 19  # gravity magnitude (same on every row)
C_IXY, C_IYZ, C_IXZ = 20, 21, 22  # products of inertia (0 for the bare PUMA; a payload adds them)
N_COLS = 23
NJ = 6
#: ``held`` value of a joint that is locked for good (braked, inactive): it never moves, so
#: the dynamics skip its mass-matrix column and its drive torque; 1 marks a joint held for now
#: (stiction, a hard stop), whose drive torque decides when it breaks away.
LOCKED_HELD = 2


def pack(table: dict, payload_kg: float = 0.0, payload_com=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Pack a parameter table (``{name: Param}``) into the kernels' ``(6, N_COLS)`` array.

    A payload is a point mass at ``payload_com`` in the link-6 (flange) frame, combined with link
    6 by the parallel-axis theorem, as the toolbox's ``payload(m, p)`` does.
    """
    def a(n):
        return table[n].array()
    P = np.zeros((NJ, N_COLS))
    P[:, C_D], P[:, C_A] = a("d"), a("a")
    P[:, C_SA], P[:, C_CA] = np.sin(a("alpha")), np.cos(a("alpha"))
    P[:, C_M] = a("mass")
    P[:, C_RX:C_RZ + 1] = a("com")
    P[:, C_IXX:C_IZZ + 1] = a("inertia")
    if payload_kg > 0.0:
        mc, rc, ic = composite_body(
            [P[5, C_M], payload_kg],
            [P[5, C_RX:C_RZ + 1].copy(), np.asarray(payload_com, dtype=np.float64)],
            [np.diag(P[5, C_IXX:C_IZZ + 1]), np.zeros((3, 3))])
        P[5, C_M] = mc
        P[5, C_RX:C_RZ + 1] = rc
        P[5, C_IXX], P[5, C_IYY], P[5, C_IZZ] = ic[0, 0], ic[1, 1], ic[2, 2]
        P[5, C_IXY], P[5, C_IYZ], P[5, C_IXZ] = ic[0, 1], ic[1, 2], ic[0, 2]
    G = a("G")
    P[:, C_ARM] = a("Jm") * G**2
    P[:, C_VISC] = a("B") * G**2
    P[:, C_CPOS] = np.abs(G) * a("Tc_pos")
    P[:, C_CNEG] = np.abs(G) * a("Tc_neg")
    P[:, C_QLO], P[:, C_QHI] = a("qlim_lower"), a("qlim_upper")
    ratio = a("breakaway_ratio")[0]
    P[:, C_BPOS] = ratio * P[:, C_CPOS]
    P[:, C_BNEG] = -ratio * P[:, C_CNEG]
    P[:, C_GRAV] = a("gravity")[0]
    return P


def composite_body(masses, coms, inertias) -> tuple[float, np.ndarray, np.ndarray]:
    """Rigid bodies fixed to each other as one: total mass, COM and inertia about that COM.

    All in one frame: ``coms[i]`` (3,) and ``inertias[i]`` (3, 3), body i's tensor about its own
    COM; the tensors are moved to the common COM by the parallel-axis theorem. The COM is 0
    when the total mass is.
    """
    m = float(sum(masses))
    com = sum(mi * ci for mi, ci in zip(masses, coms, strict=True)) / m if m > 0.0 \
        else np.zeros(3)
    total = np.zeros((3, 3))
    for mi, ci, ii in zip(masses, coms, inertias, strict=True):
        d = ci - com
        total += ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, com, total


@njit
def new_work():
    """Work arrays for the kernels: (R, pstar, F, N, M, L, h, b); callable from compiled code."""
    return (np.zeros((NJ, 3, 3)), np.zeros((NJ, 3)), np.zeros((NJ, 3)), np.zeros((NJ, 3)),
            np.zeros((NJ, NJ)), np.zeros((NJ, NJ)), np.zeros(NJ), np.zeros(NJ))


@njit(_nrt=False)
def _links(q, P, R, pstar):
    """Fill R[j] = Rz(q_j) Rx(alpha_j) and pstar[j] (O_{j-1} to O_j in frame j), j < n links."""
    n = P.shape[0]
    for j in range(NJ):
        if j < n:
            c, s = math.cos(q[j]), math.sin(q[j])
            sa, ca, d = P[j, C_SA], P[j, C_CA], P[j, C_D]
            R[j, 0, 0], R[j, 0, 1], R[j, 0, 2] = c, -s * ca, s * sa
            R[j, 1, 0], R[j, 1, 1], R[j, 1, 2] = s, c * ca, -c * sa
            R[j, 2, 0], R[j, 2, 1], R[j, 2, 2] = 0.0, sa, ca
            pstar[j, 0], pstar[j, 1], pstar[j, 2] = P[j, C_A], d * sa, d * ca


@njit
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(_nrt=False)
def _rot(R, j, x, y, z):
    """``R[j] @ (x, y, z)``: a vector of frame j in frame j-1 (inlined by the compiler)."""
    return (R[j, 0, 0] * x + R[j, 0, 1] * y + R[j, 0, 2] * z,
            R[j, 1, 0] * x + R[j, 1, 1] * y + R[j, 1, 2] * z,
            R[j, 2, 0] * x + R[j, 2, 1] * y + R[j, 2, 2] * z)


@njit(_nrt=False)
def _rot_t(R, j, x, y, z):
    """``R[j].T @ (x, y, z)``: a vector of frame j-1 in frame j."""
    return (R[j, 0, 0] * x + R[j, 1, 0] * y + R[j, 2, 0] * z,
            R[j, 0, 1] * x + R[j, 1, 1] * y + R[j, 2, 1] * z,
            R[j, 0, 2] * x + R[j, 1, 2] * y + R[j, 2, 2] * z)


@njit(_nrt=False)
def _rne_core(R, pstar, P, qd, qdd, grav, F, N, tau):
    """Rigid-body + armature joint torques for given link rotations (no friction).

    Standard-DH Newton-Euler in link coordinates, as the toolbox's ``rne_python`` /
    ``frne``: forward pass for velocities and accelerations, backward pass for forces. The
    chain has ``n = P.shape[0]`` links (6, or fewer for a merged table, see
    :func:`~rtemu.plant.sim.merge_distal`); only ``tau[:n]`` is written.
    """
    n = P.shape[0]
    wx = wy = wz = 0.0
    ax = ay = az = 0.0  # angular acceleration
    vx, vy, vz = 0.0, 0.0, grav  # base acceleration = -gravity (gravity is -z)
    for j in range(NJ):
        if j < n:
            # wd = Rt (wd + z0 qdd + w x z0 qd); w = Rt (w + z0 qd)
            t0 = ax + wy * qd[j]
            t1 = ay - wx * qd[j]
            t2 = az + qdd[j]
            ax, ay, az = _rot_t(R, j, t0, t1, t2)
            wx, wy, wz = _rot_t(R, j, wx, wy, wz + qd[j])
            # vd = wd x p* + w x (w x p*) + Rt vd
            px, py, pz = pstar[j, 0], pstar[j, 1], pstar[j, 2]
            c0, c1, c2 = _cross(wx, wy, wz, px, py, pz)
            e0, e1, e2 = _cross(wx, wy, wz, c0, c1, c2)
            d0, d1, d2 = _cross(ax, ay, az, px, py, pz)
            rv0, rv1, rv2 = _rot_t(R, j, vx, vy, vz)
            vx, vy, vz = d0 + e0 + rv0, d1 + e1 + rv1, d2 + e2 + rv2
            # COM acceleration and the link's inertial force and moment
            rx, ry, rz = P[j, C_RX], P[j, C_RY], P[j, C_RZ]
            c0, c1, c2 = _cross(wx, wy, wz, rx, ry, rz)
            e0, e1, e2 = _cross(wx, wy, wz, c0, c1, c2)
            d0, d1, d2 = _cross(ax, ay, az, rx, ry, rz)
            m = P[j, C_M]
            F[j, 0], F[j, 1], F[j, 2] = m * (d0 + e0 + vx), m * (d1 + e1 + vy), m * (d2 + e2 + vz)
            ix, iy, iz = P[j, C_IXX], P[j, C_IYY], P[j, C_IZZ]
            ixy, iyz, ixz = P[j, C_IXY], P[j, C_IYZ], P[j, C_IXZ]
            g0, g1, g2 = _cross(wx, wy, wz, ix * wx + ixy * wy + ixz * wz,
                                ixy * wx + iy * wy + iyz * wz, ixz * wx + iyz * wy + iz * wz)
            N[j, 0] = ix * ax + ixy * ay + ixz * az + g0
            N[j, 1] = ixy * ax + iy * ay + iyz * az + g1
            N[j, 2] = ixz * ax + iyz * ay + iz * az + g2
    fx = fy = fz = 0.0
    nx = ny = nz = 0.0
    for j in range(NJ - 1, -1, -1):
        if j < n:
            if j < n - 1:
                # rotate the outer link's force and moment into frame j
                fx, fy, fz = _rot(R, j + 1, fx, fy, fz)
                nx, ny, nz = _rot(R, j + 1, nx, ny, nz)
            px, py, pz = pstar[j, 0], pstar[j, 1], pstar[j, 2]
            c0, c1, c2 = _cross(px, py, pz, fx, fy, fz)
            d0, d1, d2 = _cross(px + P[j, C_RX], py + P[j, C_RY], pz + P[j, C_RZ],
                                F[j, 0], F[j, 1], F[j, 2])
            nx, ny, nz = nx + c0 + d0 + N[j, 0], ny + c1 + d1 + N[j, 1], nz + c2 + d2 + N[j, 2]
            fx, fy, fz = fx + F[j, 0], fy + F[j, 1], fz + F[j, 2]
            # joint axis z_{j-1} in frame j is the last row of R[j]
            tau[j] = (nx * R[j, 2, 0] + ny * R[j, 2, 1] + nz * R[j, 2, 2]
                      + P[j, C_ARM] * qdd[j])


@njit(_nrt=False)
def _mass_matrix(R, pstar, P, F, N, M, skip):
    """M(q) column by column: RNE with qd = 0, qdd = e_k and no gravity (armature included).

    Specialised for speed: with qd = 0 every angular velocity is 0, and links before k do not
    move, so the forward pass starts at link k and drops the velocity terms. Columns k with
    ``skip[k] == LOCKED_HELD`` are not computed (they keep old values): a locked joint never
    moves and nothing reads its column (see :func:`_forward`). Fills ``M[:n, :n]``,
    ``n = P.shape[0]``.
    """
    n = P.shape[0]
    for k in range(NJ):
        if k < n:
            if skip[k] == LOCKED_HELD:
                continue
            ax = ay = az = 0.0
            vx = vy = vz = 0.0
            for j in range(k, NJ):
                if j < n:
                    t2 = az + (1.0 if j == k else 0.0)
                    ax, ay, az = _rot_t(R, j, ax, ay, t2)
                    d0, d1, d2 = _cross(ax, ay, az, pstar[j, 0], pstar[j, 1], pstar[j, 2])
                    rv0, rv1, rv2 = _rot_t(R, j, vx, vy, vz)
                    vx, vy, vz = d0 + rv0, d1 + rv1, d2 + rv2
                    d0, d1, d2 = _cross(ax, ay, az, P[j, C_RX], P[j, C_RY], P[j, C_RZ])
                    m = P[j, C_M]
                    F[j, 0], F[j, 1], F[j, 2] = m * (d0 + vx), m * (d1 + vy), m * (d2 + vz)
                    ixy, iyz, ixz = P[j, C_IXY], P[j, C_IYZ], P[j, C_IXZ]
                    N[j, 0] = P[j, C_IXX] * ax + ixy * ay + ixz * az
                    N[j, 1] = ixy * ax + P[j, C_IYY] * ay + iyz * az
                    N[j, 2] = ixz * ax + iyz * ay + P[j, C_IZZ] * az
            fx = fy = fz = 0.0
            nx = ny = nz = 0.0
            for j in range(NJ - 1, -1, -1):
                if j < n:
                    if j < n - 1:
                        fx, fy, fz = _rot(R, j + 1, fx, fy, fz)
                        nx, ny, nz = _rot(R, j + 1, nx, ny, nz)
                    c0, c1, c2 = _cross(pstar[j, 0], pstar[j, 1], pstar[j, 2], fx, fy, fz)
                    nx, ny, nz = nx + c0, ny + c1, nz + c2
                    if j >= k:
                        d0, d1, d2 = _cross(pstar[j, 0] + P[j, C_RX], pstar[j, 1] + P[j, C_RY],
                                            pstar[j, 2] + P[j, C_RZ], F[j, 0], F[j, 1], F[j, 2])
                        nx, ny, nz = nx + d0 + N[j, 0], ny + d1 + N[j, 1], nz + d2 + N[j, 2]
                        fx, fy, fz = fx + F[j, 0], fy + F[j, 1], fz + F[j, 2]
                    M[j, k] = nx * R[j, 2, 0] + ny * R[j, 2, 1] + nz * R[j, 2, 2]
            M[k, k] += P[k, C_ARM]
    for i in range(NJ):  # symmetrise: the columns agree to rounding, make it exact
        if i < n:
            for k in range(i + 1, NJ):
                if k < n:
                    s = 0.5 * (M[i, k] + M[k, i])
                    M[i, k] = s
                    M[k, i] = s


@njit(_nrt=False)
def _friction(P, j, qd_j, dirn):
    """Joint-referred viscous + Coulomb friction torque; Coulomb side chosen by ``dirn``."""
    f = -P[j, C_VISC] * qd_j
    if dirn > 0.0:
        f -= P[j, C_CPOS]
    elif dirn < 0.0:
        f -= P[j, C_CNEG]
    return f


@njit(_nrt=False)
def _solve_free(M, b, held, L, x, n):
    """Solve M_FF x_F = b_F by Cholesky on the free joints of the first ``n``; x = 0 on held.

    Works on the full n x n index range, treating a held row/column as the identity with a zero
    right-hand side: no index gathering and no allocation (this runs 5 times per sub-step).
    """
    for a in range(NJ):
        if a < n:
            if held[a] != 0:
                for c in range(a + 1):
                    L[a, c] = 0.0
                L[a, a] = 1.0
                continue
            for c in range(a + 1):
                if held[c] != 0:
                    L[a, c] = 0.0
                    continue
                s = M[a, c]
                for k in range(c):
                    s -= L[a, k] * L[c, k]
                if a == c:
                    L[a, a] = math.sqrt(s)
                else:
                    L[a, c] = s / L[c, c]
    for a in range(NJ):
        if a < n:
            s = 0.0 if held[a] != 0 else b[a]
            for k in range(a):
                s -= L[a, k] * x[k]
            x[a] = s / L[a, a]
    for a in range(NJ - 1, -1, -1):
        if a < n:
            s = x[a]
            for k in range(a + 1, NJ):
                if k < n:
                    s -= L[k, a] * x[k]
            x[a] = s / L[a, a]


@njit(_nrt=False)
def _forward(q, qd, tau, held, dirn, P, R, pstar, F, N, M, L, h, b, qdd, drive):
    """Accelerations with the ``held`` joints fixed (qdd = 0) and friction on the free ones.

    ``drive`` receives, for each held joint, the net torque (applied minus bias minus coupling)
    that its brake/stop/stiction must absorb to keep it still; 0 for free joints. Only the
    first ``n = P.shape[0]`` entries of ``qdd`` and ``drive`` are written: a merged table
    (:func:`~rtemu.plant.sim.merge_distal`) stands for joints n+1..6 locked, whose entries the
    caller keeps 0.
    """
    n = P.shape[0]
    _links(q, P, R, pstar)
    for i in range(NJ):
        drive[i] = 0.0  # doubles as the zero qdd of the bias pass; filled at the end
    _rne_core(R, pstar, P, qd, drive, P[0, C_GRAV], F, N, h)
    # Columns of locked joints are skipped: the solve reads only free rows and columns, and a
    # held joint's drive multiplies them by its zero acceleration; no drive of a locked joint
    # is computed (its brake absorbs anything).
    _mass_matrix(R, pstar, P, F, N, M, held)
    for i in range(NJ):
        if i < n:
            b[i] = tau[i] - h[i]
            if held[i] == 0:
                b[i] += _friction(P, i, qd[i], dirn[i])
    _solve_free(M, b, held, L, qdd, n)
    for i in range(NJ):
        if i < n:
            if held[i] != 0 and held[i] != LOCKED_HELD:
                s = b[i]
                for k in range(NJ):
                    if k < n:
                        s -= M[i, k] * qdd[k]
                drive[i] = s


@njit
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit
def _fd_batch(q, qd, tau, P, held, qdd):
    """Toolbox-style forward dynamics over rows: friction sign from qd; ``held`` joints locked."""
    R, pstar, F, N, M, L, h, b = new_work()
    drive, dirn = np.zeros(NJ), np.zeros(NJ)
    for r in range(q.shape[0]):
        for i in range(NJ):
            dirn[i] = _sign(qd[r, i])
        _forward(q[r], qd[r], tau[r], held, dirn, P, R, pstar, F, N, M, L, h, b, qdd[r], drive)


@njit
def _rne_batch(q, qd, qdd, P, grav_scale, with_friction, tau):
    """Inverse dynamics over rows (friction as the toolbox: sign of qd, 0 at qd = 0)."""
    R, pstar, F, N = new_work()[:4]
    for r in range(q.shape[0]):
        _links(q[r], P, R, pstar)
        _rne_core(R, pstar, P, qd[r], qdd[r], grav_scale * P[0, C_GRAV], F, N, tau[r])
        if with_friction:
            for i in range(P.shape[0]):
                tau[r, i] -= _friction(P, i, qd[r, i], _sign(qd[r, i]))


@njit
def _inertia_batch(q, P, M):
    """Mass matrices over rows."""
    R, pstar, F, N = new_work()[:4]
    every = np.zeros(NJ, dtype=np.int64)  # no column skipped
    for r in range(q.shape[0]):
        _links(q[r], P, R, pstar)
        _mass_matrix(R, pstar, P, F, N, M[r], every)


@njit
def _drive_torque(D, j, v):
    """Joint torque of command ``v`` on joint ``j``: DAC code (round half up, clipped),
    amplifier saturation at +-Vmax, then G Km Ka. ``D`` comes from ``robot.drive_table``."""
    code = math.floor(v / D[j, 0] + 0.5)
    code = min(max(code, D[j, 1]), D[j, 2])
    vs = min(max(code * D[j, 0], -D[j, 3]), D[j, 3])
    return D[j, 4] * vs
