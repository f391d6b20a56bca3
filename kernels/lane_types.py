"""Types and per-lane helpers of the lane kernel (:mod:`~gearsweep.kernels.lanes`).

K-vectors of the precision's real (``vK``), of float64 (``vD``) and of int32 (``vI``), the
6 x K state matrix ``M6``, the lane-major ``LaneParams`` (every ``Params`` field as a K-vector),
the per-lane excitation ``LExc`` and step constants ``LConst``, the scalar inputs of the
per-lane fallbacks ``Fallback``, the small branch-free helpers (masks, selects, lane writes, the
phasor rotation, the boundary test) shared by the lane stepping and the lane kernel, the lane
vocabulary ``names`` of :mod:`~gearsweep.kernels.twins` and, from the scalar parts, the phasor
anchoring (``anchor_l``) and the W-M sums of the backlash pair (``wm_sums_l``).
"""

import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from gearsweep.kernels import excitation, outputs, structs, twins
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
    class Fallback:
        """What the per-lane scalar fallbacks read: the lanes' instances and the scalar
        kernel's inputs."""

        idx: vI
        params: wp.array(dtype=Params)
        wm_w: wp.array2d(dtype=real)
        wm_c: wp.array2d(dtype=real)
        wm_s: wp.array2d(dtype=real)

    @wp.struct
    class LConst:
        gx: vK
        gy: vK
        arm1: vK
        arm2: vK
        rom: vK  # real(omega)
        omega: vD  # omega [rad/s] (the scalar Exc's dphi1)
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

    @wp.func
    def scalar_exc(ex: LExc, c: LConst, l: int) -> Exc:
        """The scalar Exc of lane ``l`` (steady, no friction: ddphi = 0, lam = fr = 0)."""
        x = Exc()
        x.dphi1 = c.omega[l]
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

    @wp.func(inline=True)
    def consts(p: LaneParams) -> LConst:
        """The per-lane constants of the steady, friction-free excitation (the scalar
        formulas)."""
        c = LConst()
        lam = vK()
        c.gx = wp.cw_mul(p.cb, p.spsi) - wp.cw_mul(
            p.mu, wp.cw_mul(p.sb, p.cpsi) + wp.cw_mul(lam, p.spsi)
        )
        c.gy = wp.cw_mul(p.cb, p.cpsi) + wp.cw_mul(
            p.mu, wp.cw_mul(p.sb, p.spsi) - wp.cw_mul(lam, p.cpsi)
        )
        c.arm1 = p.cb - wp.cw_mul(p.mu, p.sb + lam)
        c.arm2 = p.cb + wp.cw_mul(p.mu, p.sb + lam)
        c.rom = vK(p.omega)
        c.omega = p.omega
        c.z1dphi = vK(wp.cw_mul(f64(6.283185307179586) * p.mesh_turns, p.omega))
        c.h = vK(p.dt)
        c.half = real(0.5) * c.h
        c.sixth = c.h / real(6.0)
        return c

    @wp.func(inline=True)
    def column(m: M6, l: int) -> vec6:
        """Lane ``l`` of a state matrix."""
        return vec6(m[0, l], m[1, l], m[2, l], m[3, l], m[4, l], m[5, l])

    # the lane kernel's vocabulary of the templates and generated code (kernels/twins.py)
    @wp.func(inline=True)
    def times_l(a: Any, b: Any):
        return wp.cw_mul(a, b)

    @wp.func(inline=True)
    def ne(a: vK, b: vK) -> vK:
        """1 per lane where a != b, else 0."""
        r = vK()
        for l in range(wp.static(K)):
            r[l] = wp.where(a[l] != b[l], real(1.0), real(0.0))
        return r

    @wp.func(inline=True)
    def term_l(wm_t: wp.array3d(dtype=vK), g: int, n: int):
        return wm_t[g, n, 0], wm_t[g, n, 1], wm_t[g, n, 2], wm_t[g, n, 3], wm_t[g, n, 4]

    names = twins.names(
        f"{precision}x{K}",
        (real, vK, vD, M6),
        (times_l, gt, ne),
        (wp.array3d(dtype=vK), wp.array3d(dtype=vK), term_l),
        (wp.types.matrix(shape=(len(outputs.STEP_SIGNALS), K), dtype=f64), wp.matrix_from_rows),
        inline=True,
    )
    ex = excitation.build(precision)
    flank_frac, anchored = ex.flank_frac, ex.anchored
    wm_sums_l = twins.instantiate(excitation.wm_sums, names)

    @wp.func(inline=True)
    def anchor_l(
        u: vD,
        n_terms: int,
        fb: Fallback,
        lwm_z: wp.array3d(dtype=vK),
        g: int,
    ):
        """:func:`excitation.anchor_phasors` per lane: the lanes' W-M amplitude phasors
        re-anchored exactly at a step start, flank phase ``u`` [cycles] (lane-major, group
        ``g``)."""
        nl = int(K)  # noqa: UP018 (a loop over lanes, not K inlined copies)
        ffl = vK()
        for l in range(wp.static(K)):
            ffl[l] = flank_frac(u[l])
        for n in range(n_terms):
            zc = vK()
            zs = vK()
            for l in range(nl):
                cn, sn = anchored(ffl[l], fb.idx[l], n, fb.wm_w, fb.wm_c, fb.wm_s)
                zc[l] = cn
                zs[l] = sn
            lwm_z[g, n, 0] = zc
            lwm_z[g, n, 1] = zs

    return SimpleNamespace(
        K=K,
        vK=vK,
        vD=vD,
        vI=vI,
        M6=M6,
        LaneParams=LaneParams,
        LExc=LExc,
        LConst=LConst,
        Fallback=Fallback,
        bc=bc,
        gt=gt,
        sel=sel,
        put=put,
        put_d=put_d,
        lane_exc=lane_exc,
        biquads_l=biquads_l,
        scalar_exc=scalar_exc,
        rotate=rotate,
        at_boundary=at_boundary,
        consts=consts,
        column=column,
        names=names,
        anchor_l=anchor_l,
        wm_sums_l=wm_sums_l,
    )
