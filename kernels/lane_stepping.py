"""The lane kernel's physics (:mod:`~gearsweep.kernels.lanes`): the linear contact law, its
Jacobian on the tangent vector and the RK4 step for K lanes at once, branch-free (the
operations of :func:`contact.accel`, :func:`tangent.tangent_accel` and
:func:`stepping.rk4_step` in the same order, per lane), the runaway test (the template
:func:`stepping.beyond` compiled for lanes) and the exact excitation of the lanes at a mesh or
flank boundary (the scalar :func:`excitation.excitation` per lane). A lane whose contact state
changed inside a step redoes it with the scalar :func:`stepping.substeps` (in the kernel).
"""

import functools
from types import SimpleNamespace

import warp as wp

from gearsweep.kernels import excitation, lane_types, stepping, structs, twins

__all__ = ["build"]


@functools.cache
def build(precision: str, lanes: int) -> SimpleNamespace:
    """``along_loa``, ``accel_l``, ``tangent_accel_l``, ``rk4_l``, ``runaway_l`` and ``exact_l``
    for ``precision`` and K = ``lanes``."""
    K = lanes
    t = structs.build(precision)
    real = t.real
    lt = lane_types.build(precision, K)
    vK, vD, vI, M6, LaneParams = lt.vK, lt.vD, lt.vI, lt.M6, lt.LaneParams
    LExc, LConst, Fallback = lt.LExc, lt.LConst, lt.Fallback
    bc, gt, sel, lane_exc = lt.bc, lt.gt, lt.sel, lt.lane_exc
    evaluate = excitation.build(precision).excitation

    @wp.func(inline=True)
    def along_loa(q: M6, e: vK, p: LaneParams) -> vK:
        """Per lane: the mesh displacement along the line of action minus ``e`` (with the
        positions and e, delta [m]; with the velocities and de/dt, its rate [m/s]), as
        :func:`contact.dte`."""
        return (
            wp.cw_mul(p.R1, q[2])
            - wp.cw_mul(p.R2, q[5])
            + wp.cw_mul(q[0] - q[3], p.spsi)
            + wp.cw_mul(q[1] - q[4], p.cpsi)
            - e
        )

    @wp.func(inline=True)
    def accel_l(q: M6, v: M6, x: LExc, p: LaneParams, c: LConst):
        """:func:`contact.accel` per lane (linear contact): accelerations, force, gear
        torque, delta, its rate and the drive / back contact masks."""
        d = along_loa(q, x.e, p)
        dd = along_loa(v, x.edot, p)
        drive = gt(d, x.bm)
        back = gt(-d, x.bm)
        zero = vK()
        fp = wp.max(d - x.bm, zero) + wp.min(d + x.bm, zero)
        fk = wp.cw_mul(x.km, fp)
        force = fk + wp.cw_mul(p.c_m, dd)
        if p.damp_contact_only[0] != 0:
            force = sel(drive + back, force, fk)
        torque2 = wp.cw_mul(wp.cw_mul(p.R2, force), c.arm2)
        nf = -force
        a = wp.matrix_from_rows(
            wp.cw_mul(
                wp.cw_mul(nf, c.gx) - wp.cw_mul(p.cx1, v[0]) - wp.cw_mul(p.kx1, q[0]), p.inv_m1
            ),
            wp.cw_mul(
                wp.cw_mul(nf, c.gy) - wp.cw_mul(p.cy1, v[1]) - wp.cw_mul(p.ky1, q[1]), p.inv_m1
            ),
            wp.cw_mul(
                p.T1
                - wp.cw_mul(wp.cw_mul(p.R1, force), c.arm1)
                - wp.cw_mul(p.k_in, q[2])
                - wp.cw_mul(p.c_in, v[2]),
                p.inv_I1,
            ),
            wp.cw_mul(
                wp.cw_mul(force, c.gx) - wp.cw_mul(p.cx2, v[3]) - wp.cw_mul(p.kx2, q[3]), p.inv_m2
            ),
            wp.cw_mul(
                wp.cw_mul(force, c.gy) - wp.cw_mul(p.cy2, v[4]) - wp.cw_mul(p.ky2, q[4]), p.inv_m2
            ),
            wp.cw_mul(torque2 - p.T2, p.inv_I2),
        )
        # (the scalar code subtracts ddphi1 = ddphi2 = +0 here: x - 0 is x, bit for bit)
        return a, force, torque2, d, dd, drive, back

    @wp.func(inline=True)
    def tangent_accel_l(q: M6, v: M6, dq: M6, dv: M6, x: LExc, p: LaneParams, c: LConst) -> M6:
        """:func:`tangent.tangent_accel` per lane (linear contact; its branches as selects)."""
        zero = vK()
        d = along_loa(q, x.e, p)
        ddl = along_loa(dq, zero, p)
        dddl = along_loa(dv, zero, p)
        drive = gt(d, x.bm)
        back = gt(-d, x.bm)
        kd = wp.cw_mul(x.km, ddl)
        df = sel(drive, zero + kd, zero)
        df = sel(back, df + kd, df)
        dfc = df
        df = df + wp.cw_mul(p.c_m, dddl)
        if p.damp_contact_only[0] != 0:
            df = sel(drive + back, df, dfc)
        ndf = -df
        return wp.matrix_from_rows(
            wp.cw_mul(
                wp.cw_mul(ndf, c.gx) - wp.cw_mul(p.cx1, dv[0]) - wp.cw_mul(p.kx1, dq[0]), p.inv_m1
            ),
            wp.cw_mul(
                wp.cw_mul(ndf, c.gy) - wp.cw_mul(p.cy1, dv[1]) - wp.cw_mul(p.ky1, dq[1]), p.inv_m1
            ),
            wp.cw_mul(
                wp.cw_mul(wp.cw_mul(-p.R1, df), c.arm1)
                - wp.cw_mul(p.k_in, dq[2])
                - wp.cw_mul(p.c_in, dv[2]),
                p.inv_I1,
            ),
            wp.cw_mul(
                wp.cw_mul(df, c.gx) - wp.cw_mul(p.cx2, dv[3]) - wp.cw_mul(p.kx2, dq[3]), p.inv_m2
            ),
            wp.cw_mul(
                wp.cw_mul(df, c.gy) - wp.cw_mul(p.cy2, dv[4]) - wp.cw_mul(p.ky2, dq[4]), p.inv_m2
            ),
            wp.cw_mul(wp.cw_mul(wp.cw_mul(p.R2, df), c.arm2), p.inv_I2),
        )

    @wp.func(inline=True)
    def rk4_l(
        q: M6,
        v: M6,
        a1: M6,
        drive: vK,
        back: vK,
        dq: M6,
        dv: M6,
        ex0: LExc,
        exh: LExc,
        ex1: LExc,
        p: LaneParams,
        c: LConst,
    ):
        """:func:`stepping.rk4_step` per lane, with the tangent vector (dq, dv) carried along
        when the group has ``lle`` set; ``crossed`` is 1 in the lanes where a stage saw another
        contact state than (drive, back)."""
        hh = bc(c.half)
        q2 = q + wp.cw_mul(hh, v)
        v2 = v + wp.cw_mul(hh, a1)
        a2, f2, t2, d2, e2, dr2, bk2 = accel_l(q2, v2, exh, p, c)
        q3 = q + wp.cw_mul(hh, v2)
        v3 = v + wp.cw_mul(hh, a2)
        a3, f3, t3, d3, e3, dr3, bk3 = accel_l(q3, v3, exh, p, c)
        hf = bc(c.h)
        q4 = q + wp.cw_mul(hf, v3)
        v4 = v + wp.cw_mul(hf, a3)
        a4, f4, t4, d4, e4, dr4, bk4 = accel_l(q4, v4, ex1, p, c)
        hs = bc(c.sixth)
        qn = q + wp.cw_mul(hs, v + real(2.0) * (v2 + v3) + v4)
        vn = v + wp.cw_mul(hs, a1 + real(2.0) * (a2 + a3) + a4)
        change = (
            wp.abs(dr2 - drive)
            + wp.abs(bk2 - back)
            + wp.abs(dr3 - drive)
            + wp.abs(bk3 - back)
            + wp.abs(dr4 - drive)
            + wp.abs(bk4 - back)
        )
        dqn = dq
        dvn = dv
        if p.lle[0] != 0:
            b1 = tangent_accel_l(q, v, dq, dv, ex0, p, c)
            dq2 = dq + wp.cw_mul(hh, dv)
            dv2 = dv + wp.cw_mul(hh, b1)
            b2 = tangent_accel_l(q2, v2, dq2, dv2, exh, p, c)
            dq3 = dq + wp.cw_mul(hh, dv2)
            dv3 = dv + wp.cw_mul(hh, b2)
            b3 = tangent_accel_l(q3, v3, dq3, dv3, exh, p, c)
            dq4 = dq + wp.cw_mul(hf, dv3)
            dv4 = dv + wp.cw_mul(hf, b3)
            b4 = tangent_accel_l(q4, v4, dq4, dv4, ex1, p, c)
            dqn = dq + wp.cw_mul(hs, dv + real(2.0) * (dv2 + dv3) + dv4)
            dvn = dv + wp.cw_mul(hs, b1 + real(2.0) * (b2 + b3) + b4)
        return qn, vn, dqn, dvn, change

    beyond_l = twins.instantiate(stepping.beyond, lt.names)

    @wp.func(inline=True)
    def runaway_l(q: M6, v: M6, x: LExc, p: LaneParams) -> vK:
        """:func:`stepping.runaway` per lane: 1 where the lane ran away, else 0."""
        return beyond_l(q, v, along_loa(q, x.e, p), p.div_limit, vK())

    @wp.func
    def exact_l(ex: LExc, t: vD, hit: vI, fb: Fallback) -> LExc:
        """``ex`` with the lanes in ``hit`` evaluated exactly at their step start ``t`` [s]
        (the right limit: the scalar :func:`excitation.excitation`, per lane)."""
        out = ex
        nl = int(K)  # noqa: UP018 (a loop over lanes, not K inlined copies of the excitation)
        for l in range(nl):
            if hit[l] != 0:
                i = fb.idx[l]
                x = evaluate(
                    t[l], fb.params[i], i, fb.wm_w, fb.wm_c, fb.wm_s,
                    1, 0, real(1.0), real(0.0),
                )  # fmt: skip
                out = lane_exc(x, out, l)
        return out

    return SimpleNamespace(
        along_loa=along_loa,
        accel_l=accel_l,
        tangent_accel_l=tangent_accel_l,
        rk4_l=rk4_l,
        runaway_l=runaway_l,
        exact_l=exact_l,
    )
