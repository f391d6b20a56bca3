"""Warp kernel: fixed-step RK4 of N independent 6-DOF helical gear pairs, one thread each.

The time loop runs inside the kernel with the state in registers; a launch advances every
instance by a whole number of mesh periods (a *segment*) and leaves the state, the streaming
statistics and the optional decimated time histories in device arrays, so the caller can report
progress and stop between segments. The model is ``docs/model.md`` (MODEL.md of the project).

Time, the nominal rotation and the mesh / flank phases are always float64 (they grow without
bound); the state, the forces and the W-M sums use ``real`` (float32 or float64); the streaming
accumulators and the high-pass filter are float64.
"""

import functools

import warp as wp

#: Time-history channels, in the order of the last axis of the history array.
HISTORY_CHANNELS = (
    "t",  # time [s]
    "omega_pinion",  # total angular velocity of the pinion [rad/s]
    "omega_gear",  # total angular velocity of the gear [rad/s]
    "alpha_pinion",  # total angular acceleration of the pinion [rad/s^2]
    "alpha_gear",  # total angular acceleration of the gear [rad/s^2]
    "mesh_force",  # F_m [N]
    "torque_gear",  # mesh torque on the driven gear [N m]
    "dte",  # dynamic transmission error delta [m]
    "backlash",  # b_m [m]
)

#: Bits of ``State.flags``.
FLAG_DRIVE = 1
FLAG_BACK = 2

CONTACT_LINEAR = 0
CONTACT_HERTZ = 1

#: |u - round(u)| below which a mesh or flank phase u [cycles] counts as exactly on a boundary.
BOUNDARY_TOL = 1e-9

#: Largest number of tooth pairs looked at on the path of contact (needs eps_alpha < 4).
MAX_PAIRS = 4

_ACCUMULATORS = (
    "n_rec",
    "d_sum",
    "d_sq",
    "d_min",
    "d_max",
    "f_sum",
    "f_sq",
    "f_min",
    "f_max",
    "n_drive",
    "n_back",
    "n_gap",
    "n_interf",
    "imp_drive",
    "imp_back",
    "w1_sum",
    "w1_sq",
    "w1_min",
    "w1_max",
    "w2_sum",
    "w2_sq",
    "w2_min",
    "w2_max",
    "a1_sq",
    "a1_pk",
    "a2_sq",
    "a2_pk",
    "t2_sum",
    "t2_sq",
    "x1_sq",
    "x2_sq",
    "hf_sq",
    "lle_sum",
    "lle_periods",
)


@functools.cache
def build(precision: str):
    """Warp structs and kernel for ``precision`` in {"float32", "float64"} (cached)."""
    real = {"float32": wp.float32, "float64": wp.float64}[precision]
    f64 = wp.float64
    vec6 = wp.types.vector(length=6, dtype=real)
    #: one W-M term of the phasor path: w_n, the rotation by half a step and by a full step
    #: (cos, sin each), padding -- one contiguous load per term
    vec8 = wp.types.vector(length=8, dtype=real)

    @wp.struct
    class Params:
        # kinematics (float64)
        omega: f64  # steady pinion speed [rad/s]
        ramp_time: f64  # start-up ramp length t_r [s] (0: steady)
        z_ratio: f64  # z1 / z2
        mesh_turns: f64  # z1 / (2 pi): mesh cycles per pinion radian
        flank_turns: f64  # R1 / L: sample lengths per pinion radian
        dt: f64  # time step [s]
        # geometry and inertia (real)
        R1: real
        R2: real
        spsi: real
        cpsi: real
        cb: real
        sb: real
        inv_m1: real
        inv_m2: real
        inv_I1: real
        inv_I2: real
        kx1: real
        ky1: real
        kx2: real
        ky2: real
        cx1: real
        cy1: real
        cx2: real
        cy2: real
        # mesh
        k_mean: real
        kappa: real
        phase_k: real
        e1: real
        phase_e: real
        cpk: real  # cos / sin of the stiffness and TE phases
        spk: real
        cpe: real
        spe: real
        phasor: int  # 1: steady speed, L = p_bt: harmonics by phasor rotation
        mrh_c: real  # mesh phasor rotation by half a step and by a full step
        mrh_s: real
        mrf_c: real
        mrf_s: real
        c_m: real
        damp_contact_only: int
        b0: real
        n_terms: int
        flank_rate: real  # 2 pi-free rate d f / d Phi1 = R1 / L [1/rad]
        contact: int
        hertz_K: real
        hertz_exp: real
        hertz_cmax: real
        inv_dmax: real
        # friction
        mu: real
        rho_start: real
        rho_end: real
        rho_pitch: real
        p_bt: real
        los: real
        # loads and drive
        T1: real
        T2: real
        k_in: real
        c_in: real
        # run control
        spp: int  # steps per mesh period
        warmup: int  # steps discarded
        total: int  # warm-up + recorded steps
        div_limit: real  # runaway limit on |delta| and bearing displacements [m]
        hist_slot: int  # history row, -1 for none
        hist_stride: int  # steps between history samples
        substeps: int  # RK4 substeps for a step in which a flank opens or closes
        lle: int  # 1: integrate the tangent vector for the largest Lyapunov exponent
        tan_wv: real  # velocity weight of the tangent norm, 1 / (mesh angular frequency) [s]
        rig_a: real  # rigid-body projection coefficients (0 with drive coupling)
        rig_b: real
        # 4th-order Butterworth high-pass (two biquads) on F_m
        h_b0: f64
        h_b1: f64
        h_b2: f64
        h_a1: f64
        h_a2: f64
        h_c0: f64
        h_c1: f64
        h_c2: f64
        h_d1: f64
        h_d2: f64

    state_fields = {
        "q": vec6,
        "v": vec6,
        "dq": vec6,
        "dv": vec6,
        "step": int,
        "strobes": int,
        "flags": int,
        "diverged": int,
        "z1a": f64,
        "z2a": f64,
        "z1b": f64,
        "z2b": f64,
    }
    state_fields.update({name: f64 for name in _ACCUMULATORS})
    State = wp.struct(type("State", (), {"__annotations__": state_fields}))

    @wp.struct
    class Exc:
        km: real  # mesh stiffness [N/m]
        e: real  # static transmission error [m]
        edot: real  # its rate [m/s]
        bm: real  # fractal backlash [m]
        bmdot: real  # its rate [m/s]
        dphi1: f64  # nominal pinion speed [rad/s]
        ddphi1: real  # nominal pinion acceleration [rad/s^2]
        lam: real  # mean sliding direction of the pairs in contact
        fr1: real  # mean lambda_j S_1j
        fr2: real  # mean lambda_j S_2j
        at_wrap: int  # 1 where the flank position wraps (b_m may jump)
        at_mesh: int  # 1 at a mesh-period boundary (a tooth pair enters: friction may jump)
        mzc: real  # mesh phasor cos(phi_m) at this time
        mzs: real  # mesh phasor sin(phi_m)
        # force projections and torque arms (depend on t through the friction terms only;
        # hoisted out of accel(), which uses each excitation up to twice)
        gx: real
        gy: real
        arm1: real  # cos(beta) - mu (sin(beta) + fr1)
        arm2: real  # cos(beta) + mu (sin(beta) + fr2)
        ddphi2: real  # nominal gear acceleration [rad/s^2]

    @wp.func
    def frac(x: f64) -> f64:
        return x - wp.floor(x)

    @wp.func
    def boundary_frac(u: f64, side: int):
        """Fractional part of ``u`` and whether ``u`` sits on an integer (a wrap); there the
        left limit 1 is taken for ``side`` < 0, the right limit 0 otherwise."""
        f = frac(u)
        at = 0
        if wp.abs(u - wp.round(u)) < f64(BOUNDARY_TOL):
            at = 1
            f = f64(0.0)
            if side < 0:
                f = f64(1.0)
        return f, at

    @wp.func
    def backlash(
        ff: real,
        n_terms: int,
        p: Params,
        i: int,
        wm_w: wp.array2d(dtype=real),
        wm_c: wp.array2d(dtype=real),
        wm_s: wp.array2d(dtype=real),
        dphi: f64,
    ):
        """Fractal backlash b_m [m] and its rate [m/s] at flank fraction ``ff``."""
        z = real(0.0)
        zd = real(0.0)
        for n in range(n_terms):
            w = wm_w[i, n]
            c = wm_c[i, n]
            s = wm_s[i, n]
            cw = wp.cos(w * ff)
            sw = wp.sin(w * ff)
            z += c * cw - s * sw
            zd -= w * (c * sw + s * cw)
        return p.b0 - z, -zd * p.flank_rate * real(dphi)

    @wp.func
    def backlash_pair(
        p: Params,
        i: int,
        wm_t: wp.array2d(dtype=vec8),
        wm_z: wp.array3d(dtype=real),
        dphi_h: f64,
        dphi_1: f64,
    ):
        """Fractal backlash and its rate half a step and a full step after a step start (steady
        speed), in one pass over the terms, from the step-start amplitude phasors
        Q_n = (C_n + i S_n) e^{i w_n f} rotated by half and by a full step:
        Z_1 + Z_2 = sum_n Re Q_n, dZ/df = -sum_n w_n Im Q_n. The full-step phasors are stored
        as the next step's."""
        zh = real(0.0)
        zdh = real(0.0)
        z1 = real(0.0)
        zd1 = real(0.0)
        for n in range(p.n_terms):
            qc = wm_z[i, n, 0]
            qs = wm_z[i, n, 1]
            tt = wm_t[i, n]
            w = tt[0]
            hc = tt[1]
            hs = tt[2]
            fc = tt[3]
            fs = tt[4]
            zh += qc * hc - qs * hs
            zdh -= w * (qc * hs + qs * hc)
            c1 = qc * fc - qs * fs
            s1 = qc * fs + qs * fc
            wm_z[i, n, 0] = c1
            wm_z[i, n, 1] = s1
            z1 += c1
            zd1 -= w * s1
        return (
            p.b0 - zh,
            -zdh * p.flank_rate * real(dphi_h),
            p.b0 - z1,
            -zd1 * p.flank_rate * real(dphi_1),
        )

    @wp.func
    def anchor_phasors(
        t: f64,
        p: Params,
        i: int,
        wm_w: wp.array2d(dtype=real),
        wm_c: wp.array2d(dtype=real),
        wm_s: wp.array2d(dtype=real),
        wm_z: wp.array3d(dtype=real),
    ):
        """Re-anchor the W-M amplitude phasors exactly at a step start (steady speed):
        Q_n = (C_n + i S_n) e^{i w_n f(t)}."""
        fu, at = boundary_frac(p.flank_turns * p.omega * t, 1)
        ff = real(fu)
        for n in range(p.n_terms):
            a = wm_w[i, n] * ff
            ca = wp.cos(a)
            sa = wp.sin(a)
            c = wm_c[i, n]
            s = wm_s[i, n]
            wm_z[i, n, 0] = c * ca - s * sa
            wm_z[i, n, 1] = c * sa + s * ca

    @wp.func
    def excitation(
        t: f64,
        p: Params,
        i: int,
        wm_w: wp.array2d(dtype=real),
        wm_c: wp.array2d(dtype=real),
        wm_s: wp.array2d(dtype=real),
        side: int,
        mode: int,
        mzc: real,
        mzs: real,
    ) -> Exc:
        """Excitation at time ``t``; at a flank-sample wrap (x = s mod L jumps back to 0) the
        left limit is taken for ``side`` < 0 (end of a step), the right limit otherwise.

        ``mode`` 0 evaluates the harmonics directly; 1 and 2 (steady speed only) rotate the
        step-start mesh phasor ``mzc, mzs`` by half and by a full step and leave ``bm`` and
        ``bmdot`` at 0: the caller fills them from :func:`backlash_pair` (both W-M sums in one
        pass over the terms)."""
        x = Exc()
        # nominal rotation with the smoothstep start-up ramp
        phi = p.omega * t
        dphi = p.omega
        ddphi = f64(0.0)
        if p.ramp_time > f64(0.0):
            if t < p.ramp_time:
                u = t / p.ramp_time
                phi = p.omega * p.ramp_time * u * u * u * (f64(1.0) - f64(0.5) * u)
                dphi = p.omega * u * u * (f64(3.0) - f64(2.0) * u)
                ddphi = p.omega * f64(6.0) * u * (f64(1.0) - u) / p.ramp_time
            else:
                phi = p.omega * (t - f64(0.5) * p.ramp_time)
        x.dphi1 = dphi
        x.ddphi1 = real(ddphi)
        # a tooth pair enters at a mesh-period boundary: left / right limit as for b_m
        fm, at_mesh = boundary_frac(p.mesh_turns * phi, side)
        x.at_mesh = at_mesh
        cm = real(0.0)
        sm = real(0.0)
        if mode == 0:
            phm = real(f64(6.283185307179586) * fm)
            cm = wp.cos(phm)
            sm = wp.sin(phm)
        elif mode == 1:
            cm = mzc * p.mrh_c - mzs * p.mrh_s
            sm = mzc * p.mrh_s + mzs * p.mrh_c
        else:
            cm = mzc * p.mrf_c - mzs * p.mrf_s
            sm = mzc * p.mrf_s + mzs * p.mrf_c
        x.mzc = cm
        x.mzs = sm
        # cos(phi_m + phase) and sin(phi_m + phase) from the mesh phasor
        x.km = p.k_mean * (real(1.0) + p.kappa * (cm * p.cpk - sm * p.spk))
        z1dphi = real(f64(6.283185307179586) * p.mesh_turns * dphi)
        x.e = p.e1 * (sm * p.cpe + cm * p.spe)
        x.edot = p.e1 * (cm * p.cpe - sm * p.spe) * z1dphi
        # W-M roughness at the flank fraction f = (R1 Phi1 / L) mod 1
        fu, at_wrap = boundary_frac(p.flank_turns * phi, side)
        ff = real(fu)
        x.at_wrap = at_wrap
        bm = real(0.0)
        bmdot = real(0.0)
        if mode == 0:
            bm, bmdot = backlash(ff, p.n_terms, p, i, wm_w, wm_c, wm_s, dphi)
        x.bm = bm
        x.bmdot = bmdot
        # friction: tooth pairs on the path of contact, spaced one base pitch apart
        x.lam = real(0.0)
        x.fr1 = real(0.0)
        x.fr2 = real(0.0)
        if p.mu > real(0.0):
            nc = real(0.0)
            lsum = real(0.0)
            s1 = real(0.0)
            s2 = real(0.0)
            for j in range(MAX_PAIRS):
                rho = p.rho_start + (real(fm) + real(j)) * p.p_bt
                if rho <= p.rho_end:
                    lam = real(1.0)
                    if rho >= p.rho_pitch:
                        lam = real(-1.0)
                    nc += real(1.0)
                    lsum += lam
                    s1 += lam * rho / p.R1
                    s2 += lam * (p.los - rho) / p.R2
            if nc > real(0.0):
                x.lam = lsum / nc
                x.fr1 = s1 / nc
                x.fr2 = s2 / nc
        x.gx = p.cb * p.spsi - p.mu * (p.sb * p.cpsi + x.lam * p.spsi)
        x.gy = p.cb * p.cpsi + p.mu * (p.sb * p.spsi - x.lam * p.cpsi)
        x.arm1 = p.cb - p.mu * (p.sb + x.fr1)
        x.arm2 = p.cb + p.mu * (p.sb + x.fr2)
        x.ddphi2 = x.ddphi1 * real(p.z_ratio)
        return x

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
        strobe: wp.array3d(dtype=f64),
        n_periods: int,
    ):
        i = wp.tid()
        p = params[i]
        st = states[i]
        if st.diverged != 0:
            return
        n_do = wp.min(n_periods * p.spp, p.total - st.step)
        h = p.dt
        hr = real(h)
        q = st.q
        v = st.v
        dq = st.dq
        dv = st.dv
        k = st.step
        n_strobe = strobe.shape[1]
        ex0 = excitation(f64(k) * h, p, i, wm_w, wm_c, wm_s, 1, 0, real(1.0), real(0.0))
        # k mod spp, kept as a counter (no integer division per step); warm-up is a whole
        # number of periods, so it is also (k - warmup) mod spp
        kp = k % p.spp
        mzc = ex0.mzc
        mzs = ex0.mzs
        if p.phasor != 0:
            anchor_phasors(f64(k) * h, p, i, wm_w, wm_c, wm_s, wm_z)
        for _it in range(n_do):
            t = f64(k) * h
            if p.phasor != 0 and kp == 0:
                # once per mesh period, where ex0 is exact: re-anchor the phasors (bounds their
                # rotation drift; a segment start is then the same as a step inside a segment)
                mzc = ex0.mzc
                mzs = ex0.mzs
                anchor_phasors(t, p, i, wm_w, wm_c, wm_s, wm_z)
            exh = excitation(t + f64(0.5) * h, p, i, wm_w, wm_c, wm_s, 0, p.phasor, mzc, mzs)
            ex1 = excitation(f64(k + 1) * h, p, i, wm_w, wm_c, wm_s, -1, 2 * p.phasor, mzc, mzs)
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
            # streaming 4th-order high-pass of the mesh force
            fx = f64(force)
            y1 = p.h_b0 * fx + st.z1a
            st.z1a = p.h_b1 * fx - p.h_a1 * y1 + st.z2a
            st.z2a = p.h_b2 * fx - p.h_a2 * y1
            y2 = p.h_c0 * y1 + st.z1b
            st.z1b = p.h_c1 * y1 - p.h_d1 * y2 + st.z2b
            st.z2b = p.h_c2 * y1 - p.h_d2 * y2
            if k >= p.warmup:
                dl = f64(d)
                w1 = f64(v[2])
                w2 = f64(v[5])
                al1 = f64(a1[2])
                al2 = f64(a1[5])
                tq = f64(torque2)
                st.n_rec += f64(1.0)
                st.d_sum += dl
                st.d_sq += dl * dl
                st.d_min = wp.min(st.d_min, dl)
                st.d_max = wp.max(st.d_max, dl)
                st.f_sum += fx
                st.f_sq += fx * fx
                st.f_min = wp.min(st.f_min, fx)
                st.f_max = wp.max(st.f_max, fx)
                if (flags & FLAG_DRIVE) != 0:
                    st.n_drive += f64(1.0)
                    if (st.flags & FLAG_DRIVE) == 0:
                        st.imp_drive += f64(1.0)
                if (flags & FLAG_BACK) != 0:
                    st.n_back += f64(1.0)
                    if (st.flags & FLAG_BACK) == 0:
                        st.imp_back += f64(1.0)
                if flags == 0:
                    st.n_gap += f64(1.0)
                if ex0.bm < real(0.0):
                    st.n_interf += f64(1.0)
                st.w1_sum += w1
                st.w1_sq += w1 * w1
                st.w1_min = wp.min(st.w1_min, w1)
                st.w1_max = wp.max(st.w1_max, w1)
                st.w2_sum += w2
                st.w2_sq += w2 * w2
                st.w2_min = wp.min(st.w2_min, w2)
                st.w2_max = wp.max(st.w2_max, w2)
                st.a1_sq += al1 * al1
                st.a1_pk = wp.max(st.a1_pk, wp.abs(al1))
                st.a2_sq += al2 * al2
                st.a2_pk = wp.max(st.a2_pk, wp.abs(al2))
                st.t2_sum += tq
                st.t2_sq += tq * tq
                st.x1_sq += f64(q[0] * q[0] + q[1] * q[1])
                st.x2_sq += f64(q[3] * q[3] + q[4] * q[4])
                st.hf_sq += y2 * y2
                if p.hist_slot >= 0:
                    r = k - p.warmup
                    if r % p.hist_stride == 0:
                        j = r // p.hist_stride
                        if j < history.shape[1]:
                            s = p.hist_slot
                            history[s, j, 0] = real(t)
                            history[s, j, 1] = real(ex0.dphi1) + v[2]
                            history[s, j, 2] = real(ex0.dphi1 * p.z_ratio) + v[5]
                            history[s, j, 3] = ex0.ddphi1 + a1[2]
                            history[s, j, 4] = ex0.ddphi1 * real(p.z_ratio) + a1[5]
                            history[s, j, 5] = force
                            history[s, j, 6] = torque2
                            history[s, j, 7] = d
                            history[s, j, 8] = ex0.bm
            st.flags = flags
            qn, vn, dqn, dvn, crossed = rk4_step(q, v, a1, flags, dq, dv, ex0, exh, ex1, hr, p)
            if crossed and p.substeps > 1:
                # a flank opened or closed inside the step: redo it in substeps so the kink of
                # the contact force costs less accuracy (energy error per impact ~ 1/substeps^2)
                hs = h / f64(p.substeps)
                qn = q
                vn = v
                dqn = dq
                dvn = dv
                exs = ex0
                for j in range(p.substeps):
                    ts = t + f64(j) * hs
                    exm = excitation(ts + f64(0.5) * hs, p, i, wm_w, wm_c, wm_s, 0, 0, mzc, mzs)
                    exe = excitation(ts + hs, p, i, wm_w, wm_c, wm_s, -1, 0, mzc, mzs)
                    a_s, f_s, t_s, d_s, e_s, g_s = accel(qn, vn, exs, p)
                    qn, vn, dqn, dvn, c_s = rk4_step(
                        qn, vn, a_s, g_s, dqn, dvn, exs, exm, exe, real(hs), p
                    )
                    exs = exe
            q = qn
            v = vn
            dq = dqn
            dv = dvn
            k += 1
            kp += 1
            if kp == p.spp:
                kp = 0
            if p.lle != 0 and kp == 0:
                # Benettin: renormalise the tangent vector once per mesh period
                if p.rig_a != real(0.0) or p.rig_b != real(0.0):
                    # remove the neutral rigid-body rotation (no drive coupling)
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
                wq = vec6(real(1.0), real(1.0), p.R1, real(1.0), real(1.0), p.R2)
                sq = wp.cw_mul(wq, dq)
                sv = wp.cw_mul(wq, dv) * p.tan_wv
                norm = wp.sqrt(wp.dot(sq, sq) + wp.dot(sv, sv))
                if k > p.warmup:
                    st.lle_sum += wp.log(f64(norm))
                    st.lle_periods += f64(1.0)
                dq = dq / norm
                dv = dv / norm
            ex0 = ex1
            if ex1.at_wrap != 0 or ex1.at_mesh != 0:
                # b_m or the set of pairs in contact jumps here: the next step starts from the
                # right limit, evaluated exactly (the phasor path re-anchors on it)
                ex0 = excitation(f64(k) * h, p, i, wm_w, wm_c, wm_s, 1, 0, real(1.0), real(0.0))
            lim = p.div_limit
            dn, ddn = dte(q, v, ex0, p)
            size = wp.max(wp.max(wp.abs(q[0]), wp.abs(q[1])), wp.max(wp.abs(q[3]), wp.abs(q[4])))
            # finite <=> |x| < inf (false for inf and NaN): inline, where wp.isfinite calls into
            # the Warp runtime once per component on the CPU
            big = real(wp.inf)
            fin = True
            for c in range(6):
                if not (wp.abs(q[c]) < big and wp.abs(v[c]) < big):
                    fin = False
            if not fin or wp.abs(dn) > lim or size > lim:
                st.diverged = 1
                break
        st.q = q
        st.v = v
        st.dq = dq
        st.dv = dv
        st.step = k
        states[i] = st

    return Params, State, advance


def accumulator_names() -> tuple[str, ...]:
    """Names of the streaming accumulators held in ``State``."""
    return tuple(_ACCUMULATORS)
