"""Time stepping: one classic RK4 step (with the tangent vector carried along), the same
step redone in substeps where a flank opens or closes inside it, and the runaway test
(docs/model.md section 7).
"""

import functools
from types import SimpleNamespace

import warp as wp

from gearsweep.kernels import contact, excitation, structs, tangent, twins
from gearsweep.kernels.twins import Mat, Num, gt, ne, times


def beyond(q: Mat, v: Mat, dn: Num, lim: Num, zero: Num) -> Num:
    """Template (:mod:`~gearsweep.kernels.twins`) of :func:`runaway`: 1 where the state ``q``,
    ``v`` is non-finite or |delta| ``dn`` or a bearing displacement exceeds ``lim`` [m], else
    0."""
    size = wp.max(wp.max(wp.abs(q[0]), wp.abs(q[1])), wp.max(wp.abs(q[3]), wp.abs(q[4])))
    # 0 |x| is NaN exactly where x is not finite (where |x| < inf is false), else 0: inline and
    # branch-free, where wp.isfinite calls into the Warp runtime once per component on the CPU
    nan = zero
    for c in range(6):
        nan = nan + times(zero, wp.abs(q[c])) + times(zero, wp.abs(v[c]))
    return wp.max(ne(nan, zero), wp.max(gt(wp.abs(dn), lim), gt(size, lim)))


#: Most impact substeps the phasor substeps take (their W-M sums at the 2 x substeps half-substep
#: times are held in a vector of this twice this length); more substeps evaluate directly.
SUB_MAX = 16


@functools.cache
def build(precision: str) -> SimpleNamespace:
    """Device functions of this part for ``precision`` (cached)."""
    t = structs.build(precision)
    real, f64, vec6, vec8, Params, Exc = t.real, t.f64, t.vec6, t.vec8, t.Params, t.Exc
    vecZ = wp.types.vector(length=2 * SUB_MAX, dtype=real)
    accel = contact.build(precision).accel
    dte = contact.build(precision).dte
    tangent_accel = tangent.build(precision).tangent_accel
    evaluate = excitation.build(precision).excitation

    @wp.func
    def rk4_step(
        q: vec6,
        v: vec6,
        a1: vec6,
        flags: int,
        dq: vec6,
        dv: vec6,
        ex0: Exc,
        exh: Exc,
        ex1: Exc,
        h: real,
        p: Params,
    ):
        """One classic RK4 step from stage-1 acceleration ``a1``, with the tangent vector
        (dq, dv) carried along when ``p.lle`` is set; also says whether any stage saw a contact
        state other than ``flags`` (a flank opened or closed inside the step)."""
        half = real(0.5) * h
        sixth = h / real(6.0)
        q2 = q + half * v
        v2 = v + half * a1
        a2, f2, t2, d2, e2, g2 = accel(q2, v2, exh, p)
        q3 = q + half * v2
        v3 = v + half * a2
        a3, f3, t3, d3, e3, g3 = accel(q3, v3, exh, p)
        q4 = q + h * v3
        v4 = v + h * a3
        a4, f4, t4, d4, e4, g4 = accel(q4, v4, ex1, p)
        qn = q + sixth * (v + real(2.0) * (v2 + v3) + v4)
        vn = v + sixth * (a1 + real(2.0) * (a2 + a3) + a4)
        crossed = g2 != flags or g3 != flags or g4 != flags
        dqn = dq
        dvn = dv
        if p.lle != 0:
            b1 = tangent_accel(q, v, dq, dv, ex0, p)
            dq2 = dq + half * dv
            dv2 = dv + half * b1
            b2 = tangent_accel(q2, v2, dq2, dv2, exh, p)
            dq3 = dq + half * dv2
            dv3 = dv + half * b2
            b3 = tangent_accel(q3, v3, dq3, dv3, exh, p)
            dq4 = dq + h * dv3
            dv4 = dv + h * b3
            b4 = tangent_accel(q4, v4, dq4, dv4, ex1, p)
            dqn = dq + sixth * (dv + real(2.0) * (dv2 + dv3) + dv4)
            dvn = dv + sixth * (b1 + real(2.0) * (b2 + b3) + b4)
        return qn, vn, dqn, dvn, crossed

    @wp.func
    def substep_sum(
        w: real,
        fc: real,
        fs: real,
        rc: real,
        rs: real,
        qc: real,
        qs: real,
        m: int,
        zs: vecZ,
        zds: vecZ,
    ):
        """One W-M term's part of :func:`substep_sums`: its phasor ``(qc, qs)`` one step after
        the step start turned back by the full-step rotation ``(fc, fs)``, then rotated by
        ``(rc, rs)`` ``m`` times, each time added to ``zs`` (Re Q) and ``zds`` (-w Im Q)."""
        c0 = qc * fc + qs * fs
        s0 = qs * fc - qc * fs
        z = zs
        zd = zds
        for k in range(m):
            c1 = c0 * rc - s0 * rs
            s1 = c0 * rs + s0 * rc
            z[k] = z[k] + c1
            zd[k] = zd[k] - w * s1
            c0 = c1
            s0 = s1
        return z, zd

    @wp.func
    def rotated_substeps(p: Params) -> int:
        """1 where a redone step takes rotated phasors (the phasor path, up to
        :data:`SUB_MAX` substeps), 0 where it evaluates its excitations directly."""
        if p.phasor != 0 and p.substeps <= SUB_MAX:
            return 1
        return 0

    @wp.func
    def substep_sums(p: Params, i: int, wm_t: wp.array2d(dtype=vec8), wm_z: wp.array3d(dtype=real)):
        """The W-M sums Z_1 + Z_2 and dZ/df at the 2 x ``p.substeps`` half-substep times of
        the step (entry k: ``(k + 1) h / (2 substeps)`` after its start), from the phasors
        ``wm_z`` of the step's end (stored by :func:`excitation.backlash_pair`) turned back to
        its start and rotated by half a substep at a time (``wm_t`` slots 5, 6): a rotation
        per term and time instead of a cosine and a sine."""
        zs = vecZ()
        zds = vecZ()
        m = 2 * p.substeps
        for n in range(p.n_terms):
            tt = wm_t[i, n]
            zs, zds = substep_sum(
                tt[0], tt[3], tt[4], tt[5], tt[6], wm_z[i, n, 0], wm_z[i, n, 1], m, zs, zds
            )
        return zs, zds

    @wp.func
    def substeps(
        q: vec6,
        v: vec6,
        dq: vec6,
        dv: vec6,
        ex0: Exc,
        t: f64,
        p: Params,
        i: int,
        wm_w: wp.array2d(dtype=real),
        wm_c: wp.array2d(dtype=real),
        wm_s: wp.array2d(dtype=real),
        rotated: int,
        zs: vecZ,
        zds: vecZ,
    ):
        """The step of ``p.dt`` from ``t`` (state at its start) redone in ``p.substeps`` RK4
        substeps: the branch of :func:`impact_step` where a flank opened or closed, and the lane
        kernel's per-lane fallback. ``rotated`` 1 (the phasor path, a wrap only at step ends):
        the W-M sums ``zs``, ``zds`` of :func:`substep_sums` and the step-start mesh phasor of
        ``ex0`` rotated by half a substep at a time (``excitation`` mode 3), no cosine or sine
        per W-M term; 0: every excitation evaluated directly (``zs``, ``zds`` unused). The
        friction geometry is evaluated at each time either way."""
        hs = p.dt / f64(p.substeps)
        rc = real(1.0)
        rs = real(0.0)
        if rotated != 0:
            th = f64(3.141592653589793) / f64(p.spp * p.substeps)
            rc = real(wp.cos(th))
            rs = real(wp.sin(th))
        cm = ex0.mzc
        sm = ex0.mzs
        qn = q
        vn = v
        dqn = dq
        dvn = dv
        exs = ex0
        for j in range(p.substeps):
            ts = t + f64(j) * hs
            ch = cm * rc - sm * rs
            sh = cm * rs + sm * rc
            ce = ch * rc - sh * rs
            se = ch * rs + sh * rc
            exm = evaluate(ts + f64(0.5) * hs, p, i, wm_w, wm_c, wm_s, 0, 3 * rotated, ch, sh)
            exe = evaluate(ts + hs, p, i, wm_w, wm_c, wm_s, -1, 3 * rotated, ce, se)
            if rotated != 0:
                exm.bm = p.b0 - zs[2 * j]
                exm.bmdot = -zds[2 * j] * p.flank_rate * real(exm.dphi1)
                exe.bm = p.b0 - zs[2 * j + 1]
                exe.bmdot = -zds[2 * j + 1] * p.flank_rate * real(exe.dphi1)
            a_s, f_s, t_s, d_s, e_s, g_s = accel(qn, vn, exs, p)
            qn, vn, dqn, dvn, c_s = rk4_step(qn, vn, a_s, g_s, dqn, dvn, exs, exm, exe, real(hs), p)
            exs = exe
            cm = ce
            sm = se
        return qn, vn, dqn, dvn

    @wp.func
    def impact_step(
        q: vec6,
        v: vec6,
        a1: vec6,
        flags: int,
        dq: vec6,
        dv: vec6,
        ex0: Exc,
        exh: Exc,
        ex1: Exc,
        t: f64,
        p: Params,
        i: int,
        wm_w: wp.array2d(dtype=real),
        wm_c: wp.array2d(dtype=real),
        wm_s: wp.array2d(dtype=real),
        wm_t: wp.array2d(dtype=vec8),
        wm_z: wp.array3d(dtype=real),
    ):
        """One step of ``p.dt`` from time ``t``: RK4, redone in ``p.substeps`` substeps where a
        flank opened or closed inside it, so the kink of the contact force costs less accuracy
        (energy error per impact ~ 1/substeps^2); on the phasor path (up to :data:`SUB_MAX`
        substeps) with rotated phasors, else with directly evaluated
        excitations (:func:`substeps`)."""
        h = p.dt
        qn, vn, dqn, dvn, crossed = rk4_step(q, v, a1, flags, dq, dv, ex0, exh, ex1, real(h), p)
        if crossed and p.substeps > 1:
            zs = vecZ()
            zds = vecZ()
            rotated = rotated_substeps(p)
            if rotated != 0:
                zs, zds = substep_sums(p, i, wm_t, wm_z)
            qn, vn, dqn, dvn = substeps(
                q, v, dq, dv, ex0, t, p, i, wm_w, wm_c, wm_s, rotated, zs, zds
            )
        return qn, vn, dqn, dvn

    beyond_s = twins.instantiate(beyond, twins.scalar_names(precision))

    @wp.func
    def runaway(q: vec6, v: vec6, ex: Exc, p: Params) -> bool:
        """True where the state is non-finite or |delta| or a bearing displacement exceeds
        ``p.div_limit`` [m] (:func:`beyond`)."""
        dn, ddn = dte(q, v, ex, p)
        return beyond_s(q, v, dn, p.div_limit, real(0.0)) != real(0.0)

    return SimpleNamespace(
        rk4_step=rk4_step,
        substeps=substeps,
        substep_sum=substep_sum,
        rotated_substeps=rotated_substeps,
        impact_step=impact_step,
        runaway=runaway,
        vecZ=vecZ,
    )
