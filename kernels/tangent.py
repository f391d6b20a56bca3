"""Tangent (variational) equations for the largest Lyapunov exponent: the Jacobian of the
contact accelerations applied to a tangent vector, and the Benettin renormalisation once per
mesh period (docs/model.md section 8).
"""

import functools
from types import SimpleNamespace

import warp as wp

from gearsweep.kernels import contact, structs
from gearsweep.kernels.structs import CONTACT_LINEAR


@functools.cache
def build(precision: str) -> SimpleNamespace:
    """Device functions of this part for ``precision`` (cached)."""
    t = structs.build(precision)
    real, vec6, Params, Exc = t.real, t.vec6, t.Params, t.Exc
    dte = contact.build(precision).dte

    @wp.func
    def flank_tangent(pen: real, rate: real, dpen: real, drate: real, p: Params) -> real:
        """Linearisation of :func:`flank_force` along (dpen, drate)."""
        if pen <= real(0.0):
            return real(0.0)
        u = pen * p.inv_dmax
        step = real(1.0)
        dstep = real(0.0)
        if u < real(1.0):
            step = u * u * (real(3.0) - real(2.0) * u)
            dstep = real(6.0) * u * (real(1.0) - u) * p.inv_dmax
        f = p.hertz_K * wp.pow(pen, p.hertz_exp) + p.hertz_cmax * step * rate
        if f <= real(0.0):
            return real(0.0)
        stiff = p.hertz_exp * p.hertz_K * wp.pow(pen, p.hertz_exp - real(1.0))
        return (stiff + p.hertz_cmax * dstep * rate) * dpen + p.hertz_cmax * step * drate

    @wp.func
    def tangent_accel(q: vec6, v: vec6, dq: vec6, dv: vec6, x: Exc, p: Params) -> vec6:
        """Jacobian of :func:`accel` applied to the tangent vector (dq, dv)."""
        d, dd = dte(q, v, x, p)
        tx = Exc()
        tx.e = real(0.0)
        tx.edot = real(0.0)
        ddl, dddl = dte(dq, dv, tx, p)
        df = real(0.0)
        if p.contact == CONTACT_LINEAR:
            touching = False
            if d > x.bm:
                df += x.km * ddl
                touching = True
            if -d > x.bm:
                df += x.km * ddl
                touching = True
            if p.damp_contact_only == 0 or touching:
                df += p.c_m * dddl
        else:
            df = flank_tangent(d - x.bm, dd - x.bmdot, ddl, dddl, p) - flank_tangent(
                -d - x.bm, -dd - x.bmdot, -ddl, -dddl, p
            )
        gx = x.gx
        gy = x.gy
        return vec6(
            (-df * gx - p.cx1 * dv[0] - p.kx1 * dq[0]) * p.inv_m1,
            (-df * gy - p.cy1 * dv[1] - p.ky1 * dq[1]) * p.inv_m1,
            (-p.R1 * df * x.arm1 - p.k_in * dq[2] - p.c_in * dv[2]) * p.inv_I1,
            (df * gx - p.cx2 * dv[3] - p.kx2 * dq[3]) * p.inv_m2,
            (df * gy - p.cy2 * dv[4] - p.ky2 * dq[4]) * p.inv_m2,
            p.R2 * df * x.arm2 * p.inv_I2,
        )

    @wp.func
    def renormalise(dq: vec6, dv: vec6, p: Params):
        """Benettin step, once per mesh period: remove the neutral rigid-body rotation (no drive
        coupling), then scale the tangent vector to unit energy norm (docs/model.md section 8).
        Returns the new vector and the norm it had (its growth over the period)."""
        if p.rig_a != real(0.0) or p.rig_b != real(0.0):
            cq = p.rig_a * dq[2] + p.rig_b * dq[5]
            cv = p.rig_a * dv[2] + p.rig_b * dv[5]
            rig = vec6(
                real(0.0),
                real(0.0),
                real(1.0) / p.R1,
                real(0.0),
                real(0.0),
                real(1.0) / p.R2,
            )
            dq = dq - cq * rig
            dv = dv - cv * rig
        # twice the energy of the perturbation in the mean linear system [J]: bearing springs,
        # drive coupling and the mean mesh spring (weight cos beta, MODEL.md section 7), masses
        # and inertias; a lightly damped mode keeps its norm over its cycle
        dl = p.R1 * dq[2] - p.R2 * dq[5] + (dq[0] - dq[3]) * p.spsi + (dq[1] - dq[4]) * p.cpsi
        kq = vec6(p.kx1, p.ky1, p.k_in, p.kx2, p.ky2, real(0.0))
        mv = vec6(
            real(1.0) / p.inv_m1,
            real(1.0) / p.inv_m1,
            real(1.0) / p.inv_I1,
            real(1.0) / p.inv_m2,
            real(1.0) / p.inv_m2,
            real(1.0) / p.inv_I2,
        )
        energy = wp.dot(wp.cw_mul(kq, dq), dq) + p.cb * p.k_mean * dl * dl
        energy += wp.dot(wp.cw_mul(mv, dv), dv)
        norm = wp.sqrt(energy)
        return dq / norm, dv / norm, norm

    return SimpleNamespace(
        flank_tangent=flank_tangent, tangent_accel=tangent_accel, renormalise=renormalise
    )
