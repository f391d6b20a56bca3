"""Warp kernel: fixed-step RK4 of N independent 6-DOF helical gear pairs, one thread each.

The time loop runs inside the kernel with the state in registers; a launch advances every
instance by a whole number of mesh periods (a *segment*) and leaves the state, the streaming
accumulators and the optional decimated time histories in device arrays, so the caller can
report progress and stop between segments. The model is ``docs/model.md``.

The kernel is assembled from parts, each a module of device functions built per precision:
:mod:`~gearsweep.kernels.structs` (Params, State, Exc), :mod:`~gearsweep.kernels.excitation`
(ramp, mesh harmonics, W-M backlash, friction geometry), :mod:`~gearsweep.kernels.contact`
(flank laws, accelerations), :mod:`~gearsweep.kernels.tangent` (Lyapunov tangent equations),
:mod:`~gearsweep.kernels.stepping` (RK4, impact substeps, runaway test) and
:mod:`~gearsweep.kernels.observers` (filters, signals, accumulators, histories). Parts the lane
kernel shares are written once and compiled for both (:mod:`~gearsweep.kernels.twins`).
"""

import functools

import warp as wp

from gearsweep.kernels import contact, excitation, observers, stepping, structs, tangent
from gearsweep.kernels.outputs import HISTORY_CHANNELS
from gearsweep.kernels.structs import CONTACT_HERTZ, CONTACT_LINEAR, MAX_PAIRS

__all__ = ["CONTACT_HERTZ", "CONTACT_LINEAR", "HISTORY_CHANNELS", "MAX_PAIRS", "build"]


@functools.cache
def build(precision: str):
    """``(Params, State, advance)`` for ``precision`` in {"float32", "float64"} (cached)."""
    t = structs.build(precision)
    real, f64, vec8, Params, State = t.real, t.f64, t.vec8, t.Params, t.State
    ex = excitation.build(precision)
    evaluate, backlash_pair, anchor_phasors = ex.excitation, ex.backlash_pair, ex.anchor_phasors
    accel = contact.build(precision).accel
    renormalise = tangent.build(precision).renormalise
    st_ = stepping.build(precision)
    impact_step, runaway = st_.impact_step, st_.runaway
    ob = observers.build(precision)
    highpass, step_signals, write_history = ob.highpass, ob.step_signals, ob.write_history
    lowpass, accumulate_startup = ob.lowpass, ob.accumulate_startup
    accumulate_step, accumulate_period = ob.accumulate_step, ob.accumulate_period

    @wp.kernel(enable_backward=False, module="unique")
    def advance(
        params: wp.array(dtype=Params),
        states: wp.array(dtype=State),
        wm_w: wp.array2d(dtype=real),
        wm_c: wp.array2d(dtype=real),
        wm_s: wp.array2d(dtype=real),
        wm_z: wp.array3d(dtype=real),
        wm_t: wp.array2d(dtype=vec8),
        history: wp.array3d(dtype=real),
        hist_row: wp.array(dtype=int),
        strobe: wp.array3d(dtype=f64),
        envelope: wp.array2d(dtype=f64),
        n_periods: int,
    ):
        i = wp.tid()
        p = params[i]
        st = states[i]
        if st.diverged != 0:
            return
        n_do = wp.min(n_periods * p.spp, p.total - st.step)
        h = p.dt
        q = st.q
        v = st.v
        dq = st.dq
        dv = st.dv
        k = st.step
        n_strobe = strobe.shape[1]
        row = hist_row[i]  # time-history row, -1 for none
        ex0 = evaluate(f64(k) * h, p, i, wm_w, wm_c, wm_s, 1, 0, real(1.0), real(0.0))
        # k mod spp, kept as a counter (no integer division per step); warm-up is a whole
        # number of periods, so it is also (k - warmup) mod spp
        kp = k % p.spp
        mzc = ex0.mzc
        mzs = ex0.mzs
        if p.phasor != 0:
            anchor_phasors(f64(k) * h, p, i, wm_w, wm_c, wm_s, wm_z)
        # settling-time envelope (start-up window on): sums of theta_2 dot over the current mesh
        # period (a launch starts on a period boundary)
        e_sum = f64(0.0)
        e_sq = f64(0.0)
        for _it in range(n_do):
            tk = f64(k) * h
            if p.phasor != 0 and kp == 0:
                # once per mesh period, where ex0 is exact: re-anchor the phasors (bounds their
                # rotation drift; a segment start is then the same as a step inside a segment)
                mzc = ex0.mzc
                mzs = ex0.mzs
                anchor_phasors(tk, p, i, wm_w, wm_c, wm_s, wm_z)
            exh = evaluate(tk + f64(0.5) * h, p, i, wm_w, wm_c, wm_s, 0, p.phasor, mzc, mzs)
            ex1 = evaluate(f64(k + 1) * h, p, i, wm_w, wm_c, wm_s, -1, 2 * p.phasor, mzc, mzs)
            if p.phasor != 0:
                bh, bhd, b1, b1d = backlash_pair(p, i, wm_t, wm_z, exh.dphi1, ex1.dphi1)
                exh.bm = bh
                exh.bmdot = bhd
                ex1.bm = b1
                ex1.bmdot = b1d
            mzc = ex1.mzc
            mzs = ex1.mzs
            a1, force, torque2, d, dd, flags = accel(q, v, ex0, p)
            if k == 0:
                st.flags = flags  # the initial contact state is not an entry into contact
            # Poincare section: (delta, delta_dot) once per mesh period, last n_strobe kept
            if k >= p.warmup and kp == 0:
                slot = st.strobes % n_strobe
                strobe[i, slot, 0] = f64(d)
                strobe[i, slot, 1] = f64(dd)
                st.strobes += 1
            hf, hp = highpass(f64(force), st.hp, p)
            st.hp = hp
            lf, lp = lowpass(f64(v[5]), st.lp, p)
            st.lp = lp
            if p.startup_end > 0:
                # per-mesh-period envelope sqrt(2) std(theta_2 dot) of the settling time
                w2 = f64(v[5])
                e_sum += w2
                e_sq += w2 * w2
                if kp == p.spp - 1:
                    em = e_sum / f64(p.spp)
                    ev = wp.max(e_sq / f64(p.spp) - em * em, f64(0.0))
                    jp = k // p.spp
                    if jp < envelope.shape[1]:
                        envelope[i, jp] = wp.sqrt(f64(2.0) * ev)
                    e_sum = f64(0.0)
                    e_sq = f64(0.0)
            if row >= 0 and k >= p.hist_from:
                write_history(history, row, k - p.hist_from, tk, ex0, v, a1, force, torque2, d, p)
            steady = k >= p.warmup
            if steady or k < p.startup_end:
                sig = step_signals(q, v, a1, force, torque2, d, flags, st.flags, ex0, hf, lf)
                if steady:
                    st.acc = accumulate_step(st.acc, sig)
                if k < p.startup_end:
                    st.acc = accumulate_startup(st.acc, sig)
            st.flags = flags
            q, v, dq, dv = impact_step(
                q, v, a1, flags, dq, dv, ex0, exh, ex1, tk, p, i, wm_w, wm_c, wm_s, wm_t, wm_z
            )
            k += 1
            kp += 1
            if kp == p.spp:
                kp = 0
            if p.lle != 0 and kp == 0:
                dq, dv, norm = renormalise(dq, dv, p)
                if k > p.warmup:
                    st.acc = accumulate_period(st.acc, wp.log(f64(norm)))
            ex0 = ex1
            if ex1.at_wrap != 0 or ex1.at_mesh != 0:
                # b_m or the set of pairs in contact jumps here: the next step starts from the
                # right limit, evaluated exactly (the phasor path re-anchors on it)
                ex0 = evaluate(f64(k) * h, p, i, wm_w, wm_c, wm_s, 1, 0, real(1.0), real(0.0))
            if runaway(q, v, ex0, p):
                st.diverged = 1
                break
        st.q = q
        st.v = v
        st.dq = dq
        st.dv = dv
        st.step = k
        states[i] = st

    return Params, State, advance
