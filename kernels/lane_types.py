"""Types and per-lane helpers of the lane kernel (:mod:`~gearsweep.kernels.lanes`).

K-vectors of the precision's real (``vK``), of float64 (``vD``) and of int32 (``vI``), the
6 x K state matrix ``M6``, the lane-major ``LaneParams`` (every ``Params`` field as a K-vector),
the per-lane excitation ``LExc`` and step constants ``LConst``, and the small branch-free
helpers (masks, selects, lane writes, the phasor rotation, the boundary test) shared by the
lane stepping and the lane kernel.
"""

import functools
from types import SimpleNamespace

import warp as wp

from gearsweep.kernels import structs
from gearsweep.kernels.excitation import BOUNDARY_TOL

__all__ = ["build"]


@functools.cache
def build(precision: str, lanes: int) -> SimpleNamespace:
    """The lane types and helpers for ``precision`` and K = ``lanes``."""
    K = lanes
    t = structs.build(precision)
    real, f64, vec6, Params, Exc = t.real, t.f64, t.vec6, t.Params, t.Exc
    vK = wp.types.vector(length=K, dtype=real)
    vD = wp.types.vector(length=K, dtype=f64)
    vI = wp.types.vector(length=K, dtype=wp.int32)
    M6 = wp.types.matrix(shape=(6, K), dtype=real)
    lane_of = {wp.float32: vK if real == wp.float32 else None, wp.float64: vD, wp.int32: vI}
    fields = {name: lane_of[var.type] for name, var in Params.vars.items()}
    LaneParams = wp.struct(
        type("LaneParams", (), {"__annotations__": fields, "__module__": __name__})
    )

    @wp.struct
    class LExc:
        km: vK
        e: vK
        edot: vK
        bm: vK
        mzc: vK
        mzs: vK

    @wp.struct
    class LConst:
        gx: vK
        gy: vK
        arm1: vK
        arm2: vK
        rom: vK  # real(omega)
        z1dphi: vK
        h: vK  # real(dt)
        half: vK
        sixth: vK

    @wp.func(inline=True)
    def bc(h: vK) -> M6:
        """A 6 x K matrix whose every row is ``h`` (per-lane scale of a state matrix)."""
        one = real(1.0)
        return wp.outer(vec6(one, one, one, one, one, one), h)

    @wp.func(inline=True)
    def gt(a: vK, b: vK) -> vK:
        """1 per lane where a > b, else 0."""
        r = vK()
        for l in range(wp.static(K)):
            r[l] = wp.where(a[l] > b[l], real(1.0), real(0.0))
        return r

    @wp.func(inline=True)
    def sel(m: vK, a: vK, b: vK) -> vK:
        """``a`` where the mask ``m`` is non-zero, else ``b``, per lane."""
        r = vK()
        for l in range(wp.static(K)):
            r[l] = wp.where(m[l] != real(0.0), a[l], b[l])
        return r

    @wp.func(inline=True)
    def put(u: vK, l: int, x: real) -> vK:
        r = u
        r[l] = x
        return r

    @wp.func(inline=True)
    def put_d(u: vD, l: int, x: f64) -> vD:
        r = u
        r[l] = x
        return r

    @wp.func(inline=True)
    def lane_exc(x: Exc, ex: LExc, l: int) -> LExc:
        out = LExc()
        out.km = put(ex.km, l, x.km)
        out.e = put(ex.e, l, x.e)
        out.edot = put(ex.edot, l, x.edot)
        out.bm = put(ex.bm, l, x.bm)
        out.mzc = put(ex.mzc, l, x.mzc)
        out.mzs = put(ex.mzs, l, x.mzs)
        return out

    @wp.func(inline=True)
    def biquads_l(
        x: vD,
        s0: vD,
        s1: vD,
        s2: vD,
        s3: vD,
        b0: vD,
        b1: vD,
        b2: vD,
        a1: vD,
        a2: vD,
        c0: vD,
        c1: vD,
        c2: vD,
        d1: vD,
        d2: vD,
    ):
        """:func:`observers.biquads` per lane: the output and the four new delay lines."""
        y1 = wp.cw_mul(b0, x) + s0
        z0 = wp.cw_mul(b1, x) - wp.cw_mul(a1, y1) + s1
        z1 = wp.cw_mul(b2, x) - wp.cw_mul(a2, y1)
        y2 = wp.cw_mul(c0, y1) + s2
        z2 = wp.cw_mul(c1, y1) - wp.cw_mul(d1, y2) + s3
        z3 = wp.cw_mul(c2, y1) - wp.cw_mul(d2, y2)
        return y2, z0, z1, z2, z3

    @wp.func(inline=True)
    def apply_op(op: int, a: vD, x: vD) -> vD:
        """:func:`observers.apply_op` per lane (``op`` a compile-time constant)."""
        if op == 0:
            return a + x
        if op == 1:
            return a + wp.cw_mul(x, x)
        if op == 2:
            return wp.min(a, x)
        if op == 3:
            return wp.max(a, x)
        if op == 4:
            return wp.max(a, wp.abs(x))
        x2 = wp.cw_mul(x, x)
        return a + wp.cw_mul(x2, x2)

    @wp.func
    def scalar_exc(ex: LExc, c: LConst, l: int) -> Exc:
        """The scalar Exc of lane ``l`` (steady, no friction: ddphi = 0, lam = fr = 0)."""
        x = Exc()
        x.km = ex.km[l]
        x.e = ex.e[l]
        x.edot = ex.edot[l]
        x.bm = ex.bm[l]
        x.mzc = ex.mzc[l]
        x.mzs = ex.mzs[l]
        x.gx = c.gx[l]
        x.gy = c.gy[l]
        x.arm1 = c.arm1[l]
        x.arm2 = c.arm2[l]
        return x

    @wp.func(inline=True)
    def rotate(mzc: vK, mzs: vK, rc: vK, rs: vK, p: LaneParams, c: LConst, ex: LExc) -> LExc:
        """Mesh harmonics of excitation() modes 1 / 2: the phasor rotated by (rc, rs)."""
        x = ex
        cm = wp.cw_mul(mzc, rc) - wp.cw_mul(mzs, rs)
        sm = wp.cw_mul(mzc, rs) + wp.cw_mul(mzs, rc)
        x.mzc = cm
        x.mzs = sm
        one = vK(real(1.0))
        x.km = wp.cw_mul(
            p.k_mean, one + wp.cw_mul(p.kappa, wp.cw_mul(cm, p.cpk) - wp.cw_mul(sm, p.spk))
        )
        x.e = wp.cw_mul(p.e1, wp.cw_mul(sm, p.cpe) + wp.cw_mul(cm, p.spe))
        x.edot = wp.cw_mul(wp.cw_mul(p.e1, wp.cw_mul(cm, p.cpe) - wp.cw_mul(sm, p.spe)), c.z1dphi)
        return x

    @wp.func(inline=True)
    def at_boundary(t: vD, p: LaneParams):
        """1 in the lanes whose mesh or flank phase at ``t`` sits on a wrap (boundary_frac's
        test |u - round(u)| < tol, as min(f, 1 - f) < tol with f = u - floor(u): the same
        truth value, floor only)."""
        hit = vI()
        n = int(0)  # noqa: UP018
        for l in range(wp.static(K)):
            phi = p.omega[l] * t[l]
            um = p.mesh_turns[l] * phi
            uf = p.flank_turns[l] * phi
            fm = um - wp.floor(um)
            ff = uf - wp.floor(uf)
            am = wp.min(fm, f64(1.0) - fm) < f64(BOUNDARY_TOL)
            af = wp.min(ff, f64(1.0) - ff) < f64(BOUNDARY_TOL)
            if am or af:
                hit[l] = 1
                n = n + 1
        return hit, n

    return SimpleNamespace(
        K=K,
        vK=vK,
        vD=vD,
        vI=vI,
        M6=M6,
        LaneParams=LaneParams,
        LExc=LExc,
        LConst=LConst,
        bc=bc,
        gt=gt,
        sel=sel,
        put=put,
        put_d=put_d,
        lane_exc=lane_exc,
        apply_op=apply_op,
        biquads_l=biquads_l,
        scalar_exc=scalar_exc,
        rotate=rotate,
        at_boundary=at_boundary,
    )
