"""Worst-case and best-case op counts of the computer's jobs, in closed form (what the
analysis costs on each node's profile)."""

from __future__ import annotations

from firmware_model import OpCount
from rtemu.scenario import Scenario

#: Worst-case ops of the PD law per joint and sample (rtemu.control.pd: 3 mul, 4 add, and
#: 2 compares when the clamp does not fire; the engine sends no feed-forward).
PD_WORST = OpCount(mul=3, add=4, cmp=2)


def joint_job_ops(s: Scenario, joint: int) -> OpCount:
    """Worst-case ops of one joint job: RLS (safeguard firing), law, glue."""
    from rtemu.engine.work import GLUE_OPS
    from rtemu.ident import make_structure, ops_per_update

    p = s.ident_for(joint)
    st = make_structure(p.structure, na=p.na, nb=p.nb, nc=p.nc, nk=p.nk, m=p.m)
    ops = ops_per_update(st, safeguard_active=True) + PD_WORST + GLUE_OPS
    if s.control.law == "stpp":
        from rtemu.control.stpp import ops_per_step

        # the same options as the run's law (rtemu.engine.system.make_stpp); a (wn, zeta)
        # spec gives deg Am = 2. The adaptive branch is the dearest of the three.
        c = s.control
        ops = ops + ops_per_step(p.na, p.nb, p.nk, integral=True, am_degree=2,
                                 check_r_stable=c.stpp_check_r_stable,
                                 ramp_tracking=c.stpp_ramp_tracking, branch="adaptive")
    return ops


def joint_job_min_ops(s: Scenario, joint: int) -> OpCount:
    """Ops every joint job does whatever its data: the RLS update without its safeguard (the
    kernel runs it every job; the closed form equals the counted path) and the DAC glue; the
    law counts nothing (its cheapest branch is not known in closed form)."""
    from rtemu.engine.work import GLUE_OPS
    from rtemu.ident import make_structure, ops_per_update

    p = s.ident_for(joint)
    st = make_structure(p.structure, na=p.na, nb=p.nb, nc=p.nc, nk=p.nk, m=p.m)
    return ops_per_update(st, safeguard_active=False) + GLUE_OPS
