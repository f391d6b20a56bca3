"""Contact forces: the dynamic transmission error, the linear dead-zone and Hertz/impact
flank laws, and the accelerations of the six degrees of freedom with friction projections
(docs/model.md section 6).
"""

import functools
from types import SimpleNamespace

import warp as wp

from gearsweep.kernels import structs
from gearsweep.kernels.structs import CONTACT_LINEAR, FLAG_BACK, FLAG_DRIVE


@functools.cache
def build(precision: str) -> SimpleNamespace:
    """Device functions of this part for ``precision`` (cached)."""
    t = structs.build(precision)
    real, vec6, Params, Exc = t.real, t.vec6, t.Params, t.Exc

    @wp.func
    def flank_force(pen: real, rate: real, p: Params) -> real:
        """Hertz/impact force of one flank for penetration ``pen`` [m] and its rate [m/s]."""
        if pen <= real(0.0):
            return real(0.0)
        u = wp.min(pen * p.inv_dmax, real(1.0))
        f = (
            p.hertz_K * wp.pow(pen, p.hertz_exp)
            + p.hertz_cmax * u * u * (real(3.0) - real(2.0) * u) * rate
        )
        return wp.max(f, real(0.0))

    @wp.func
    def dte(q: vec6, v: vec6, x: Exc, p: Params):
        """Dynamic transmission error delta [m] and its rate [m/s] (linear in q, v)."""
        d = p.R1 * q[2] - p.R2 * q[5] + (q[0] - q[3]) * p.spsi + (q[1] - q[4]) * p.cpsi - x.e
        dd = p.R1 * v[2] - p.R2 * v[5] + (v[0] - v[3]) * p.spsi + (v[1] - v[4]) * p.cpsi - x.edot
        return d, dd

    @wp.func
    def accel(q: vec6, v: vec6, x: Exc, p: Params):
        """Accelerations [m/s^2, rad/s^2], mesh force [N], gear torque [N m], delta [m], its
        rate [m/s] and the contact flags."""
        d, dd = dte(q, v, x, p)
        flags = 0
        if d > x.bm:
            flags = flags | FLAG_DRIVE
        if -d > x.bm:
            flags = flags | FLAG_BACK
        force = real(0.0)
        if p.contact == CONTACT_LINEAR:
            fp = wp.max(d - x.bm, real(0.0)) + wp.min(d + x.bm, real(0.0))
            force = x.km * fp
            if p.damp_contact_only == 0 or flags != 0:
                force += p.c_m * dd
        else:
            force = flank_force(d - x.bm, dd - x.bmdot, p) - flank_force(
                -d - x.bm, -dd - x.bmdot, p
            )
        gx = x.gx
        gy = x.gy
        torque2 = p.R2 * force * x.arm2
        a = vec6(
            (-force * gx - p.cx1 * v[0] - p.kx1 * q[0]) * p.inv_m1,
            (-force * gy - p.cy1 * v[1] - p.ky1 * q[1]) * p.inv_m1,
            (p.T1 - p.R1 * force * x.arm1 - p.k_in * q[2] - p.c_in * v[2]) * p.inv_I1 - x.ddphi1,
            (force * gx - p.cx2 * v[3] - p.kx2 * q[3]) * p.inv_m2,
            (force * gy - p.cy2 * v[4] - p.ky2 * q[4]) * p.inv_m2,
            (torque2 - p.T2) * p.inv_I2 - x.ddphi2,
        )
        return a, force, torque2, d, dd, flags

    return SimpleNamespace(
        flank_force=flank_force,
        dte=dte,
        accel=accel,
    )
