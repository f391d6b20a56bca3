"""Lane kernel: one Warp thread advances K instances held in Warp vector types (SIMD lanes).

Same model and, per instance, the same floating-point operations in the same order as the
scalar kernel of :mod:`~gearsweep.kernels.integrator`, so the results are bit-identical
(``docs/model.md`` section 8, *Lane kernel*). What differs is the layout: every per-instance
quantity of the hot loop (state, tangent vector, excitation, forces) is a K-vector or a 6 x K
matrix, the streaming accumulators K-vectors in a per-thread scratch array updated in place,
and Warp's vector templates are small fixed-length loops that clang vectorises
(``-march=native``).

Scope: the steady phasor path (``wm_evaluation = phasor``, no start-up ramp), linear
contact, no friction, with or without the Lyapunov exponent -- the default model and most
sweeps. Anything else (:func:`unsupported` says why) runs the scalar kernel. Inside that scope:

- the contact law, dead zone, damping switch and the tangent's Jacobian are branch-free per
  lane (min / max and selects on 0/1 masks);
- control flow is uniform per thread: lanes are grouped (:func:`plan`) by every integer that
  steers the loop (steps per period, warm-up, length, W-M terms, substeps, history stride,
  start step, contact-only damping, Lyapunov on / off), a short last group repeats its last
  instance;
- the rare per-lane events run the scalar kernel's own device functions for that lane only (a
  masked scalar fallback): the impact substeps of a lane whose contact state changed inside
  the step (:func:`stepping.substeps`, rotated phasors, with the lane's W-M sums from its phasors by
  :func:`stepping.substep_sum`, tangent vector included; a group-wide vector version of the
  direct substeps was measured slower, reports/benchmarks.md), the exact re-evaluation of the
  excitation at a
  mesh or flank boundary, the phasor re-anchoring (a cosine and sine per term), the tangent's
  renormalisation once per mesh period, Poincare strobes and history samples;
- the windows are per lane: each lane's warm-up, total and history start are read from its
  Params row at every launch (adaptive settling moves them between blocks), the strobes,
  accumulator updates and history samples of a step go to the lanes inside their windows only
  (exact per-lane selects);
- a lane that runs away or reaches its total is written out at once (as the scalar kernel
  stops) and then carried along masked (its arithmetic continues but is never stored).

The observers and tests are the scalar kernel's own parts, not copies: the per-step signals and
the accumulator ops are generated from the outputs table (:func:`observers.generated`) and the
updates run its program (:func:`observers.program`, per step and per period), the W-M sums of
the backlash pair and the runaway test are templates compiled for lanes
(:func:`excitation.wm_sums`, :func:`stepping.beyond`; :mod:`~gearsweep.kernels.twins`), and the
phasor anchoring, renormalisation and history writes call the scalar device functions per lane.
"""

import functools
import zlib
from types import SimpleNamespace

import numpy as np
import warp as wp

from gearsweep.kernels import (
    lane_stepping,
    lane_types,
    observers,
    outputs,
    stepping,
    structs,
    tangent,
)
from gearsweep.kernels.structs import CONTACT_LINEAR, FLAG_BACK, FLAG_DRIVE

__all__ = ["DEFAULT_LANES", "build", "pack", "plan", "unsupported"]

#: Lanes per thread by precision (measured on the AVX2 CPU of reports/benchmarks.md).
DEFAULT_LANES = {"float32": 8, "float64": 4}

#: Integer Params fields that steer the loop: equal within a lane group when it is planned
#: (the kernel reads each lane's own warm-up and total, which adaptive settling then moves).
GROUP_FIELDS = (
    "spp",
    "warmup",
    "total",
    "n_terms",
    "substeps",
    "hist_stride",
    "damp_contact_only",
    "lle",
)


def unsupported(params: np.ndarray) -> str | None:
    """Why the lane kernel cannot run these instances (Params rows), or None if it can."""
    checks = (
        (params["phasor"] == 0, "wm_evaluation = direct or a start-up ramp (phasor path only)"),
        (params["contact"] != CONTACT_LINEAR, "contact = hertz (linear contact only)"),
        (params["mu"] != 0, "friction (mu > 0)"),
        (
            params["startup_end"] != 0,
            "startup_periods > 0 (start-up window and settling time: scalar kernel)",
        ),
        (
            params["hist_from"] < params["warmup"],
            "histories from t = 0 past a warm-up (scalar kernel)",
        ),
    )
    for bad, why in checks:
        if np.any(bad):
            return why
    return None


def plan(params: np.ndarray, state: np.ndarray, lanes: int) -> np.ndarray:
    """Lane groups [G, lanes] of row indices: rows with equal loop-steering integers (and start
    step) together, in their order; a short last group repeats its last row."""
    keys = np.stack([params[f] for f in GROUP_FIELDS] + [state["step"]], axis=1)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    out = []
    for g in range(int(group.max()) + 1 if len(group) else 0):
        rows = np.flatnonzero(group.ravel() == g)
        pad = -len(rows) % lanes
        rows = np.concatenate([rows, np.full(pad, rows[-1])])
        out.append(rows.reshape(-1, lanes))
    if not out:
        return np.zeros((0, lanes), dtype=np.int32)
    return np.concatenate(out).astype(np.int32)


def pack(lane_params_dtype: np.dtype, params: np.ndarray, table: np.ndarray, idx: np.ndarray):
    """Lane-major copies: LaneParams rows [G] and the phasor table [G, T, 7, lanes]."""
    lp = np.zeros(len(idx), dtype=lane_params_dtype)
    for name in lane_params_dtype.names:
        lp[name] = params[name][idx]
    lt = np.ascontiguousarray(np.moveaxis(table[idx][..., :7], 1, -1))  # [G, T, 7, K]
    return lp, lt


@functools.cache
def build(precision: str, lanes: int) -> SimpleNamespace:
    """``LaneParams`` and the ``advance_lanes`` kernel for ``precision`` and K = ``lanes``
    (types and helpers from :mod:`~gearsweep.kernels.lane_types`, the contact law and step from
    :mod:`~gearsweep.kernels.lane_stepping`, the signals and accumulator updates generated by
    :mod:`~gearsweep.kernels.observers`)."""
    K = lanes
    t = structs.build(precision)
    real, f64, Params, State = t.real, t.f64, t.Params, t.State
    lt = lane_types.build(precision, K)
    vK, vD, vI, M6, LaneParams = lt.vK, lt.vD, lt.vI, lt.M6, lt.LaneParams
    LExc, LConst, Fallback = lt.LExc, lt.LConst, lt.Fallback
    put_d, rotate, at_boundary, biquads_l = lt.put_d, lt.rotate, lt.at_boundary, lt.biquads_l
    scalar_exc, column, consts = lt.scalar_exc, lt.column, lt.consts
    anchor_l, wm_sums_l = lt.anchor_l, lt.wm_sums_l
    ls = lane_stepping.build(precision, K)
    accel_l, rk4_l, runaway_l = ls.accel_l, ls.rk4_l, ls.runaway_l
    exact_l = ls.exact_l
    st_ = stepping.build(precision)
    substeps, substep_sum, vecZ = st_.substeps, st_.substep_sum, st_.vecZ
    rotated_substeps = st_.rotated_substeps
    gen = observers.generated(lt.names)
    signals_l, apply_l = gen.signals, gen.apply_op
    s_acc, s_op, s_sig = zip(*observers.program("step"), strict=True)
    write_history = observers.build(precision).write_history
    renormalise = tangent.build(precision).renormalise
    p_acc, p_op, p_sig = zip(*observers.program("period"), strict=True)
    n_acc = len(outputs.ACCUMULATORS)
    # wp.static values inside unrolled loops are not in Warp's cache key: a digest of them,
    # kept to 31 bits so the generated C++ constant fits an int32 (the full CRC-32 drew a
    # truncation warning; the constant is unused, so no result depended on it)
    digest = repr((K, precision, n_acc, s_acc, s_op, s_sig, p_acc, p_op, p_sig))
    program = zlib.crc32(digest.encode()) & 0x7FFFFFFF

    @wp.func
    def gather(
        params: wp.array(dtype=Params),
        states: wp.array(dtype=State),
        idx: vI,
        hist_row: wp.array(dtype=int),
        lacc: wp.array2d(dtype=vD),
        g: int,
    ):
        """The lanes' state (q, v, the tangent vector dq, dv, the filters' delay lines, strobes,
        contact masks, history rows, live lanes, the step of the live lanes or -1, whether any
        has a history row) and their per-lane windows (warm-up, total and history start steps:
        moved between segments by adaptive settling); the accumulators into ``lacc``. A lane is
        live while it has not run away and has steps left."""
        q = M6()
        v = M6()
        dq = M6()
        dv = M6()
        hp0 = vD()
        hp1 = vD()
        hp2 = vD()
        hp3 = vD()
        lp0 = vD()
        lp1 = vD()
        lp2 = vD()
        lp3 = vD()
        strobes = vI()
        rows = vI()
        drive_p = vK()
        back_p = vK()
        alive = vI()
        warm = vI()
        total = vI()
        hfrom = vI()
        k = int(-1)  # noqa: UP018 (a dynamic Warp variable)
        any_row = int(0)  # noqa: UP018
        nl = int(K)  # noqa: UP018 (a loop over lanes, not K inlined copies)
        for l in range(nl):
            st = states[idx[l]]
            for c6 in range(6):
                q[c6, l] = st.q[c6]
                v[c6, l] = st.v[c6]
                dq[c6, l] = st.dq[c6]
                dv[c6, l] = st.dv[c6]
            for a in range(wp.static(n_acc)):
                lacc[g, a] = put_d(lacc[g, a], l, st.acc[a])
            hp0[l] = st.hp[0]
            hp1[l] = st.hp[1]
            hp2[l] = st.hp[2]
            hp3[l] = st.hp[3]
            lp0[l] = st.lp[0]
            lp1[l] = st.lp[1]
            lp2[l] = st.lp[2]
            lp3[l] = st.lp[3]
            strobes[l] = st.strobes
            drive_p[l] = wp.where((st.flags & FLAG_DRIVE) != 0, real(1.0), real(0.0))
            back_p[l] = wp.where((st.flags & FLAG_BACK) != 0, real(1.0), real(0.0))
            rows[l] = hist_row[idx[l]]
            if rows[l] >= 0:
                any_row = 1
            pl = params[idx[l]]
            warm[l] = pl.warmup
            total[l] = pl.total
            hfrom[l] = pl.hist_from
            if st.diverged == 0 and st.step < pl.total:
                alive[l] = 1
                k = st.step
        return (
            q, v, dq, dv, hp0, hp1, hp2, hp3, lp0, lp1, lp2, lp3,
            strobes, drive_p, back_p, rows, alive, k, any_row, warm, total, hfrom,
        )  # fmt: skip

    @wp.func
    def write_lane(
        states: wp.array(dtype=State),
        i: int,
        l: int,
        q: M6,
        v: M6,
        dq: M6,
        dv: M6,
        step: int,
        strobes: vI,
        drive: vK,
        back: vK,
        diverged: int,
        hp0: vD,
        hp1: vD,
        hp2: vD,
        hp3: vD,
        lacc: wp.array2d(dtype=vD),
        g: int,
        lp0: vD,
        lp1: vD,
        lp2: vD,
        lp3: vD,
    ):
        """Store lane ``l`` as the State of instance ``i``."""
        st = states[i]
        st.q = column(q, l)
        st.v = column(v, l)
        st.dq = column(dq, l)
        st.dv = column(dv, l)
        st.step = step
        st.strobes = strobes[l]
        fl = 0
        if drive[l] != real(0.0):
            fl = fl | FLAG_DRIVE
        if back[l] != real(0.0):
            fl = fl | FLAG_BACK
        st.flags = fl
        st.diverged = diverged
        st.hp = wp.vec4d(hp0[l], hp1[l], hp2[l], hp3[l])
        st.lp = wp.vec4d(lp0[l], lp1[l], lp2[l], lp3[l])
        for a in range(wp.static(n_acc)):
            st.acc[a] = lacc[g, a][l]
        states[i] = st

    @wp.func(inline=True)
    def after(k: int, start: vI, alive: vI, strict: int):
        """Mask of the live lanes with ``k`` >= ``start`` (> with ``strict``) and its count."""
        m = vI()
        n = int(0)  # noqa: UP018 (a dynamic Warp variable)
        for l in range(wp.static(K)):
            if alive[l] != 0 and k >= start[l] + strict:
                m[l] = 1
                n += 1
        return m, n

    @wp.func(inline=True)
    def keep_d(m: vI, new: vD, old: vD) -> vD:
        """``new`` in the lanes of mask ``m``, ``old`` elsewhere (an exact per-lane select)."""
        out = old
        for l in range(wp.static(K)):
            if m[l] != 0:
                out[l] = new[l]
        return out

    @wp.func(inline=True)
    def strobe_l(strobe: wp.array3d(dtype=f64), idx: vI, alive: vI, strobes: vI, d: vK, dd: vK):
        """Poincare section: (delta, delta_dot) of the live lanes, the last n_strobe kept;
        returns the new strobe counts."""
        n_strobe = strobe.shape[1]
        out = strobes
        for l in range(wp.static(K)):
            if alive[l] != 0:
                slot = strobes[l] % n_strobe
                strobe[idx[l], slot, 0] = f64(d[l])
                strobe[idx[l], slot, 1] = f64(dd[l])
                out[l] = strobes[l] + 1
        return out

    @wp.func
    def history_l(
        history: wp.array3d(dtype=real),
        rows: vI,
        alive: vI,
        k: int,
        hfrom: vI,
        t: vD,
        ex: LExc,
        c: LConst,
        v: M6,
        a1: M6,
        force: vK,
        torque2: vK,
        d: vK,
        fb: Fallback,
    ):
        """:func:`observers.write_history` per live lane with a history row from its history
        start ``hfrom`` on, at step ``k`` (recorded step k - hfrom)."""
        nl = int(K)  # noqa: UP018 (a loop over lanes, not K inlined copies)
        for l in range(nl):
            r = k - hfrom[l]
            if rows[l] >= 0 and alive[l] != 0 and r >= 0:
                x = scalar_exc(ex, c, l)
                vl = column(v, l)
                al = column(a1, l)
                pl = fb.params[fb.idx[l]]
                write_history(history, rows[l], r, t[l], x, vl, al, force[l], torque2[l], d[l], pl)

    @wp.kernel(enable_backward=False, module="unique")
    def advance_lanes(
        lanes_idx: wp.array(dtype=vI),
        lparams: wp.array(dtype=LaneParams),
        params: wp.array(dtype=Params),
        states: wp.array(dtype=State),
        wm_w: wp.array2d(dtype=real),
        wm_c: wp.array2d(dtype=real),
        wm_s: wp.array2d(dtype=real),
        lwm_t: wp.array3d(dtype=vK),
        lwm_z: wp.array3d(dtype=vK),
        lacc: wp.array2d(dtype=vD),
        history: wp.array3d(dtype=real),
        hist_row: wp.array(dtype=int),
        strobe: wp.array3d(dtype=f64),
        n_periods: int,
    ):
        g = wp.tid()
        _digest = wp.static(program)  # noqa: F841 (cache key, see above)
        idx = lanes_idx[g]
        p = lparams[g]
        fb = Fallback()
        fb.idx = idx
        fb.params = params
        fb.wm_w = wm_w
        fb.wm_c = wm_c
        fb.wm_s = wm_s
        # lanes that ran away or finished before stay as they are
        (q, v, dq, dv, hp0, hp1, hp2, hp3, lp0, lp1, lp2, lp3, strobes, drive_p, back_p, rows,
         alive, k, any_row, warm, total, hfrom,
         ) = gather(params, states, idx, hist_row, lacc, g)  # fmt: skip
        if k < 0:
            return
        spp = p.spp[0]
        c = consts(p)
        # a dynamic lane count for the per-lane stores: a loop over lanes, not K inlined copies
        nl = int(K)  # noqa: UP018
        # the longest of the live lanes' runs; a lane that reaches its total stops there (written
        # out, then carried along masked) while the others go on
        n_do = int(0)  # noqa: UP018
        for l in range(nl):
            if alive[l] != 0:
                n_do = wp.max(n_do, wp.min(n_periods * spp, total[l] - k))
        all_lanes = vI(1)
        ex0 = exact_l(LExc(), wp.cw_mul(vD(f64(k)), p.dt), all_lanes, fb)
        kp = k % spp
        mzc = ex0.mzc
        mzs = ex0.mzs
        exh = LExc()
        ex1 = LExc()
        for _it in range(n_do):
            tk = wp.cw_mul(vD(f64(k)), p.dt)
            if kp == 0 or _it == 0:
                # re-anchor the W-M amplitude phasors exactly where ex0 is exact
                mzc = ex0.mzc
                mzs = ex0.mzs
                u = wp.cw_mul(wp.cw_mul(p.flank_turns, p.omega), tk)
                anchor_l(u, p.n_terms[0], fb, lwm_z, g)
            exh = rotate(mzc, mzs, p.mrh_c, p.mrh_s, p, c, exh)
            ex1 = rotate(mzc, mzs, p.mrf_c, p.mrf_s, p, c, ex1)
            # both W-M sums of the step in one pass (backlash_pair; bmdot enters the Hertz
            # law only)
            zh, zdh, z1, zd1 = wm_sums_l(p.n_terms[0], g, lwm_t, lwm_z, vK())
            exh.bm = p.b0 - zh
            ex1.bm = p.b0 - z1
            mzc = ex1.mzc
            mzs = ex1.mzs
            a1, force, torque2, d, dd, drive, back = accel_l(q, v, ex0, p, c)
            if k == 0:
                drive_p = drive
                back_p = back
            # the lanes past their warm-up (per lane: adaptive settling moves each lane's window)
            steady, n_steady = after(k, warm, alive, 0)
            if n_steady != 0 and kp == 0:
                strobes = strobe_l(strobe, idx, steady, strobes, d, dd)
            # high-pass filter of the mesh force and low-pass filter of the gear's vibratory
            # speed (float64, observers.highpass / lowpass)
            hf, hp0, hp1, hp2, hp3 = biquads_l(
                vD(force), hp0, hp1, hp2, hp3,
                p.h_b0, p.h_b1, p.h_b2, p.h_a1, p.h_a2, p.h_c0, p.h_c1, p.h_c2, p.h_d1, p.h_d2,
            )  # fmt: skip
            lf, lp0, lp1, lp2, lp3 = biquads_l(
                vD(v[5]), lp0, lp1, lp2, lp3,
                p.l_b0, p.l_b1, p.l_b2, p.l_a1, p.l_a2, p.l_c0, p.l_c1, p.l_c2, p.l_d1, p.l_d2,
            )  # fmt: skip
            if n_steady != 0:
                sig = signals_l(
                    q, v, a1, force, torque2, d, drive, back, drive_p, back_p, ex0.bm, hf, lf
                )
                for j in range(wp.static(len(s_acc))):
                    ka = wp.static(s_acc[j])
                    new = apply_l(wp.static(s_op[j]), lacc[g, ka], sig[wp.static(s_sig[j])])
                    if n_steady != nl:
                        new = keep_d(steady, new, lacc[g, ka])
                    lacc[g, ka] = new
            if any_row != 0:
                history_l(history, rows, alive, k, hfrom, tk, ex0, c, v, a1, force, torque2, d, fb)
            drive_p = drive
            back_p = back
            qn, vn, dqn, dvn, change = rk4_l(q, v, a1, drive, back, dq, dv, ex0, exh, ex1, p, c)
            if p.substeps[0] > 1:
                # a flank opened or closed inside the step: redo it in substeps, that lane only
                # (the scalar kernel's substeps, tangent vector included)
                for l in range(nl):
                    if change[l] != real(0.0) and alive[l] != 0:
                        i = idx[l]
                        pl = params[i]
                        zs = vecZ()
                        zds = vecZ()
                        rotated = rotated_substeps(pl)
                        if rotated != 0:
                            # the phasor substeps: the lane's W-M sums from its phasors
                            # (stepping.substep_sums, term by term in the same operations)
                            for n in range(p.n_terms[0]):
                                zs, zds = substep_sum(
                                    lwm_t[g, n, 0][l], lwm_t[g, n, 3][l], lwm_t[g, n, 4][l],
                                    lwm_t[g, n, 5][l], lwm_t[g, n, 6][l], lwm_z[g, n, 0][l],
                                    lwm_z[g, n, 1][l], 2 * pl.substeps, zs, zds,
                                )  # fmt: skip
                        qs, vs, dqs, dvs = substeps(
                            column(q, l), column(v, l), column(dq, l), column(dv, l),
                            scalar_exc(ex0, c, l), tk[l], pl, i, wm_w, wm_c, wm_s, rotated, zs,
                            zds,
                        )  # fmt: skip
                        for c6 in range(6):
                            qn[c6, l] = qs[c6]
                            vn[c6, l] = vs[c6]
                            dqn[c6, l] = dqs[c6]
                            dvn[c6, l] = dvs[c6]
            q = qn
            v = vn
            dq = dqn
            dv = dvn
            k += 1
            kp += 1
            if kp == spp:
                kp = 0
            if p.lle[0] != 0 and kp == 0:
                # Benettin renormalisation per lane (the scalar tangent.renormalise), once per
                # mesh period
                growth = vD()
                for l in range(nl):
                    dql, dvl, norm = renormalise(column(dq, l), column(dv, l), params[idx[l]])
                    for c6 in range(6):
                        dq[c6, l] = dql[c6]
                        dv[c6, l] = dvl[c6]
                    growth[l] = wp.log(f64(norm))
                past, n_past = after(k, warm, alive, 1)
                if n_past != 0:
                    psig = wp.matrix_from_rows(vD(f64(1.0)), growth)
                    for j in range(wp.static(len(p_acc))):
                        ka = wp.static(p_acc[j])
                        new = apply_l(wp.static(p_op[j]), lacc[g, ka], psig[wp.static(p_sig[j])])
                        if n_past != nl:
                            new = keep_d(past, new, lacc[g, ka])
                        lacc[g, ka] = new
            ex0 = ex1
            t1 = wp.cw_mul(vD(f64(k)), p.dt)
            hit, n_hit = at_boundary(t1, p)
            if n_hit != 0:
                # b_m or the pairs in contact jump here: the next step starts from the exact
                # right limit, in the lanes at a boundary
                ex0 = exact_l(ex0, t1, hit, fb)
            # a lane that runs away or reaches its total is written out at once and then carried
            # along masked
            bad = runaway_l(q, v, ex0, p)
            n_alive = int(0)  # noqa: UP018
            for l in range(nl):
                if alive[l] != 0:
                    if bad[l] != real(0.0) or k >= total[l]:
                        ran = wp.where(bad[l] != real(0.0), 1, 0)
                        write_lane(
                            states, idx[l], l, q, v, dq, dv, k, strobes, drive_p, back_p, ran,
                            hp0, hp1, hp2, hp3, lacc, g, lp0, lp1, lp2, lp3,
                        )  # fmt: skip
                        alive[l] = 0
                    else:
                        n_alive += 1
            if n_alive == 0:
                break
        for l in range(nl):
            if alive[l] != 0:
                write_lane(
                    states, idx[l], l, q, v, dq, dv, k, strobes, drive_p, back_p, 0,
                    hp0, hp1, hp2, hp3, lacc, g, lp0, lp1, lp2, lp3,
                )  # fmt: skip

    return SimpleNamespace(
        lanes=K, LaneParams=LaneParams, advance=advance_lanes, vI=vI, vK=vK, vD=vD, real=real
    )
