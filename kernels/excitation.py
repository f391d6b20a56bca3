"""Excitation at one time: the nominal rotation with its start-up ramp, the mesh stiffness
and static transmission error harmonics, the fractal (W-M) backlash and its rate, and the
friction geometry of the tooth pairs in contact (docs/model.md sections 3-5).

Two ways to the harmonics: direct cosines at every evaluation, or (steady speed, L = p_bt)
phasors rotated by half and full steps and re-anchored exactly once per mesh period.
"""

import functools
from types import SimpleNamespace

import warp as wp

from gearsweep.kernels import structs, twins
from gearsweep.kernels.structs import MAX_PAIRS
from gearsweep.kernels.twins import Num, Phasors, Terms, term, times

#: |u - round(u)| below which a mesh or flank phase u [cycles] counts as exactly on a boundary.
BOUNDARY_TOL = 1e-9


def wm_sums(n_terms: int, i: int, wm_t: Terms, wm_z: Phasors, zero: Num):
    """Template (:mod:`~gearsweep.kernels.twins`) of :func:`backlash_pair`: the W-M sums
    Z_1 + Z_2 = sum_n Re Q_n and dZ/df = -sum_n w_n Im Q_n half a step and a full step after a
    step start, in one pass over the terms, from the step-start amplitude phasors
    Q_n = (C_n + i S_n) e^{i w_n f} rotated by half and by a full step. The full-step phasors
    are stored as the next step's."""
    zh = zero
    zdh = zero
    z1 = zero
    zd1 = zero
    for n in range(n_terms):
        qc = wm_z[i, n, 0]
        qs = wm_z[i, n, 1]
        w, hc, hs, fc, fs = term(wm_t, i, n)
        zh = zh + (times(qc, hc) - times(qs, hs))
        zdh = zdh - times(w, times(qc, hs) + times(qs, hc))
        c1 = times(qc, fc) - times(qs, fs)
        s1 = times(qc, fs) + times(qs, fc)
        wm_z[i, n, 0] = c1
        wm_z[i, n, 1] = s1
        z1 = z1 + c1
        zd1 = zd1 - times(w, s1)
    return zh, zdh, z1, zd1


@functools.cache
def build(precision: str) -> SimpleNamespace:
    """Device functions of this part for ``precision`` (cached)."""
    t = structs.build(precision)
    real, f64, vec8, Params, Exc = t.real, t.f64, t.vec8, t.Params, t.Exc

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

    wm_sums_s = twins.instantiate(wm_sums, twins.scalar_names(precision))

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
        speed) from the W-M sums of :func:`wm_sums`; the full-step phasors are stored as the
        next step's."""
        zh, zdh, z1, zd1 = wm_sums_s(p.n_terms, i, wm_t, wm_z, real(0.0))
        return (
            p.b0 - zh,
            -zdh * p.flank_rate * real(dphi_h),
            p.b0 - z1,
            -zd1 * p.flank_rate * real(dphi_1),
        )

    @wp.func
    def flank_frac(u: f64) -> real:
        """The flank fraction at flank phase ``u`` [cycles] at a step start (the right limit
        at a wrap)."""
        fu, at = boundary_frac(u, 1)
        return real(fu)

    @wp.func
    def anchored(
        ff: real,
        i: int,
        n: int,
        wm_w: wp.array2d(dtype=real),
        wm_c: wp.array2d(dtype=real),
        wm_s: wp.array2d(dtype=real),
    ):
        """W-M amplitude phasor n of instance i at flank fraction ``ff``:
        Q_n = (C_n + i S_n) e^{i w_n ff} (cos, sin)."""
        a = wm_w[i, n] * ff
        ca = wp.cos(a)
        sa = wp.sin(a)
        c = wm_c[i, n]
        s = wm_s[i, n]
        return c * ca - s * sa, c * sa + s * ca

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
        ff = flank_frac(p.flank_turns * p.omega * t)
        for n in range(p.n_terms):
            zc, zs = anchored(ff, i, n, wm_w, wm_c, wm_s)
            wm_z[i, n, 0] = zc
            wm_z[i, n, 1] = zs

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
        step-start mesh phasor ``mzc, mzs`` by half and by a full step, 3 takes ``mzc, mzs``
        as the mesh phasor at ``t`` (the phasor impact substeps rotate it themselves); modes
        1-3 leave ``bm`` and ``bmdot`` at 0: the caller fills them from the W-M sums
        (:func:`backlash_pair`, ``stepping.substep_sums``)."""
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
        elif mode == 3:
            cm = mzc
            sm = mzs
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

    return SimpleNamespace(
        frac=frac,
        boundary_frac=boundary_frac,
        backlash=backlash,
        backlash_pair=backlash_pair,
        flank_frac=flank_frac,
        anchored=anchored,
        anchor_phasors=anchor_phasors,
        excitation=excitation,
    )
