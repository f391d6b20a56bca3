"""Numba baselines: ``@njit(parallel=True)`` kernels, ``prange`` over instances, time loop inside.

Two algorithms, both classic fixed-step RK4 of the kernel's equations (``kernels/integrator.py``)
from the kernel's initial state, with the kernel's impact substeps and streaming accumulators:

* :func:`run_numba` -- the *direct* algorithm, as :mod:`bench.numpy_rk4`: the excitation is
  evaluated afresh at each of the four RK4 stages and the W-M roughness term by term per gear,
  ``sum_i sum_n a_{i,n} cos(w_n f + phi_{i,n})`` (2 T cosines and 2 T sines per evaluation).
* :func:`run_numba_merged` -- a port of the project's own optimised algorithm as it is in the
  Warp kernel: merged coefficients ``Z_1 + Z_2 = sum_n C_n cos(w_n f) - S_n sin(w_n f)``
  (T cosines and T sines), the excitation at t, t + h/2 and t + h with the t + h/2 value shared
  by stages 2 and 3 and the t + h value reused as the next step's t (with the b_m right limit
  at a flank wrap), and -- with ``wm_evaluation = phasor``, the default -- the mesh and W-M
  harmonics advanced by phasor rotation (the W-M terms as amplitude phasors
  ``(C_n + i S_n) e^{i w_n f}``), re-anchored exactly once per mesh period, the W-M sums at
  t + h/2 and t + h accumulated in one pass over the terms (``backlash_pair``).

The per-instance inputs are plain arrays extracted from the structured ``Params`` array: ``pf``
[N, 16] float64 (time / phase rates, high-pass coefficients), ``pr`` [N, 50] in the working
precision, ``pi`` [N, 8] int64, plus the W-M arrays. The streaming accumulators are ``acc``
[N, A] float64 (``outputs.ACCUMULATORS``), updated by a loop over the rows of ``prog`` [M, 3]
int64 (accumulator index, op code, signal index of every per-step accumulator, built from the
table by :func:`accumulator_program`) from the signals of ``outputs.STEP_SIGNALS``
(:func:`_step_signals`): an accumulator or statistic added to the table needs no edit here.
``dtype=np.float32`` keeps the state, the forces and the W-M sums in float32 with time and
phases in float64, like the kernel.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit, prange, types
from numba.extending import overload

from gearsweep.bench import numpy_rk4
from gearsweep.bench.numpy_rk4 import (
    F64_FIELDS,
    HP_FIELDS,
    INT_FIELDS,
    LP_FIELDS,
    REAL_FIELDS,
    TWO_PI,
    finish,
    prepare,
)
from gearsweep.kernels import outputs, structs

# --- column indices of the plain parameter arrays (compile-time constants for Numba) --------
(
    F_OMEGA, F_RAMP, F_ZRATIO, F_MESH, F_FLANK, F_DT,
    F_HB0, F_HB1, F_HB2, F_HA1, F_HA2, F_HC0, F_HC1, F_HC2, F_HD1, F_HD2,
    F_LB0, F_LB1, F_LB2, F_LA1, F_LA2, F_LC0, F_LC1, F_LC2, F_LD1, F_LD2,
) = range(26)  # fmt: skip
(
    R_R1, R_R2, R_SPSI, R_CPSI, R_CB, R_SB, R_INV_M1, R_INV_M2, R_INV_I1, R_INV_I2,
    R_KX1, R_KY1, R_KX2, R_KY2, R_CX1, R_CY1, R_CX2, R_CY2,
    R_K_MEAN, R_KAPPA, R_PHASE_K, R_E1, R_PHASE_E, R_C_M, R_B0, R_FLANK_RATE,
    R_HERTZ_K, R_HERTZ_EXP, R_HERTZ_CMAX, R_INV_DMAX,
    R_MU, R_RHO_START, R_RHO_END, R_RHO_PITCH, R_P_BT, R_LOS, R_T1, R_T2, R_K_IN, R_C_IN,
    R_DIV_LIMIT, R_ZRATIO, R_CPK, R_SPK, R_CPE, R_SPE, R_MRH_C, R_MRH_S, R_MRF_C, R_MRF_S,
) = range(50)  # fmt: skip
(
    I_DAMP_CONTACT_ONLY, I_N_TERMS, I_CONTACT, I_SPP, I_WARMUP, I_TOTAL, I_SUBSTEPS, I_PHASOR,
) = range(8)  # fmt: skip
#: State integers per instance: step, flags (of the last step start), diverged.
S_STEP, S_FLAGS, S_DIVERGED = range(3)

_PF_NAMES = F64_FIELDS + HP_FIELDS + LP_FIELDS
#: fields of the merged (kernel) algorithm only: phase cos/sin and the phasor rotations
_PR_MERGED = ("cpk", "spk", "cpe", "spe", "mrh_c", "mrh_s", "mrf_c", "mrf_s")
_PR_NAMES = tuple(REAL_FIELDS) + ("z_ratio",) + _PR_MERGED
_PI_NAMES = tuple(INT_FIELDS) + ("phasor",)
assert len(_PF_NAMES) == 26 and len(_PR_NAMES) == 50 and len(_PI_NAMES) == 8

# Constants frozen into the compiled code. Numba's cache is invalidated only when this file
# changes, so they are literals here and checked against the project at import.
FLAG_DRIVE = 1
FLAG_BACK = 2
CONTACT_LINEAR = 0
MAX_PAIRS = 4
WRAP_TOL = 1e-9
assert (FLAG_DRIVE, FLAG_BACK, CONTACT_LINEAR, MAX_PAIRS) == (
    structs.FLAG_DRIVE,
    structs.FLAG_BACK,
    structs.CONTACT_LINEAR,
    structs.MAX_PAIRS,
), "kernels.structs constants changed: update bench/numba_rk4.py"
assert numpy_rk4.WRAP_TOL == WRAP_TOL and numpy_rk4.TWO_PI == 6.283185307179586
#: Op codes of :func:`_accumulate` per ``outputs.Accumulator`` op.
OP_CODES = {"sum": 0, "sq": 1, "min": 2, "max": 3, "peak": 4, "quad": 5}
#: The signals :func:`_step_signals` writes, in its order: must be ``outputs.STEP_SIGNALS``.
_SIGNALS = (
    "one", "dte", "force", "in_drive", "in_back", "in_gap", "interference", "enter_drive",
    "enter_back", "omega_pinion", "omega_gear", "alpha_pinion", "alpha_gear", "torque_gear",
    "radial2_pinion", "radial2_gear", "force_hf", "omega_gear_lf",
)  # fmt: skip
N_SIGNALS = 18
assert len(_SIGNALS) == N_SIGNALS and tuple(s.name for s in outputs.STEP_SIGNALS) == _SIGNALS, (
    "outputs.STEP_SIGNALS changed: update bench/numba_rk4.py _step_signals"
)

_JIT = {"cache": True, "fastmath": False}


def cast(x, like):
    """``x`` converted to the floating type of ``like`` (float32 or float64) -- Numba only."""
    return type(like)(x)


@overload(cast, jit_options={"cache": True})
def _cast_ol(x, like):
    if isinstance(like, types.Float) and like.bitwidth == 32:
        return lambda x, like: np.float32(x)
    return lambda x, like: np.float64(x)


# ---------------------------------------------------------------------------------------------
# model functions (per instance, scalars; ``pf`` / ``pr`` / ``pi`` are one instance's rows)
# ---------------------------------------------------------------------------------------------


@njit(**_JIT)
def _nominal(t, pf):
    """Nominal pinion rotation, speed and acceleration (float64) with the start-up ramp."""
    omega = pf[F_OMEGA]
    rt = pf[F_RAMP]
    phi = omega * t
    dphi = omega
    ddphi = 0.0
    if rt > 0.0:
        if t < rt:
            u = t / rt
            phi = omega * rt * u * u * u * (1.0 - 0.5 * u)
            dphi = omega * u * u * (3.0 - 2.0 * u)
            ddphi = omega * 6.0 * u * (1.0 - u) / rt
        else:
            phi = omega * (t - 0.5 * rt)
    return phi, dphi, ddphi


@njit(**_JIT)
def _friction(fm, pr):
    """Mean sliding direction and friction arms of the pairs in contact."""
    z = pr[R_R1]
    zero = cast(0.0, z)
    one = cast(1.0, z)
    lam_m = zero
    fr1 = zero
    fr2 = zero
    if pr[R_MU] > zero:
        nc = zero
        lsum = zero
        s1 = zero
        s2 = zero
        fmr = cast(fm, z)
        for j in range(MAX_PAIRS):
            rho = pr[R_RHO_START] + (fmr + cast(j, z)) * pr[R_P_BT]
            if rho <= pr[R_RHO_END]:
                lam = one
                if rho >= pr[R_RHO_PITCH]:
                    lam = -one
                nc += one
                lsum += lam
                s1 += lam * rho / pr[R_R1]
                s2 += lam * (pr[R_LOS] - rho) / pr[R_R2]
        if nc > zero:
            lam_m = lsum / nc
            fr1 = s1 / nc
            fr2 = s2 / nc
    return lam_m, fr1, fr2


@njit(**_JIT)
def _flank_fraction(phi, side, pf, pr):
    """Flank fraction f = frac(R1 Phi1 / L) in the working precision and whether it is a wrap
    (then f = 1, the left limit, for ``side < 0``; f = 0, the right limit, otherwise)."""
    u = pf[F_FLANK] * phi
    ffd = u - math.floor(u)
    at_wrap = 0
    if abs(u - math.floor(u + 0.5)) < WRAP_TOL:
        at_wrap = 1
        ffd = 1.0 if side < 0 else 0.0
    return cast(ffd, pr[R_R1]), at_wrap


@njit(**_JIT)
def excitation_direct(t, side, pf, pr, w2, a2, ph2, aw2):
    """The kernel's excitation() at ``t``, evaluated "the user's way": cos(phi_m + phase) and
    the W-M sum per gear and term, sum_i sum_n a_in cos(w_n f + phi_in).

    Returns ``(km, e, edot, bm, bmdot, dphi1, ddphi1, lam, fr1, fr2, at_wrap, mzc, mzs)`` (the
    mesh phasor ``mzc, mzs`` is not used by the direct algorithm: 0).
    """
    z = pr[R_R1]
    one = cast(1.0, z)
    phi, dphi, ddphi = _nominal(t, pf)
    um = pf[F_MESH] * phi
    fm = um - math.floor(um)
    if abs(um - math.floor(um + 0.5)) < WRAP_TOL:  # pair entry: left / right limit (kernel)
        fm = 1.0 if side < 0 else 0.0
    phm = cast(TWO_PI * fm, z)
    km = pr[R_K_MEAN] * (one + pr[R_KAPPA] * math.cos(phm + pr[R_PHASE_K]))
    z1dphi = cast(TWO_PI * pf[F_MESH] * dphi, z)
    e = pr[R_E1] * math.sin(phm + pr[R_PHASE_E])
    edot = pr[R_E1] * math.cos(phm + pr[R_PHASE_E]) * z1dphi
    ff, at_wrap = _flank_fraction(phi, side, pf, pr)
    zs = cast(0.0, ff)
    zd = cast(0.0, ff)
    for m in range(w2.shape[0]):
        arg = w2[m] * ff + ph2[m]
        zs += a2[m] * math.cos(arg)
        zd -= aw2[m] * math.sin(arg)
    bm = pr[R_B0] - zs
    bmdot = -zd * pr[R_FLANK_RATE] * cast(dphi, ff)
    lam, fr1, fr2 = _friction(fm, pr)
    zero = cast(0.0, z)
    return km, e, edot, bm, bmdot, dphi, cast(ddphi, z), lam, fr1, fr2, at_wrap, zero, zero


@njit(**_JIT)
def backlash_merged(ff, n_terms, pr, ww, wc, ws, dphi):
    """The kernel's backlash(): b_m and its rate from the merged C / S coefficients."""
    zs = cast(0.0, ff)
    zd = cast(0.0, ff)
    for n in range(n_terms):
        w = ww[n]
        c = wc[n]
        s = ws[n]
        cw = math.cos(w * ff)
        sw = math.sin(w * ff)
        zs += c * cw - s * sw
        zd -= w * (c * sw + s * cw)
    return pr[R_B0] - zs, -zd * pr[R_FLANK_RATE] * cast(dphi, pr[R_R1])


@njit(**_JIT)
def backlash_pair(n_terms, pr, ww, wz, rot, dphi_h, dphi_1):
    """The kernel's backlash_pair(): b_m and its rate half a step and a full step after the
    step start in one pass over the terms, from the amplitude phasors
    ``wz`` = Q_n = (C_n + i S_n) e^{i w_n f} [T, 2] rotated by half and by a full step (the
    kernel's operations in the kernel's order, so the same bits); the full-step phasors are
    stored back into ``wz``."""
    z = pr[R_R1]
    zh = cast(0.0, z)
    zdh = cast(0.0, z)
    z1 = cast(0.0, z)
    zd1 = cast(0.0, z)
    for n in range(n_terms):
        qc = wz[n, 0]
        qs = wz[n, 1]
        w = ww[n]
        hc = rot[n, 0]
        hs = rot[n, 1]
        fc = rot[n, 2]
        fs = rot[n, 3]
        zh += qc * hc - qs * hs
        zdh -= w * (qc * hs + qs * hc)
        c1 = qc * fc - qs * fs
        s1 = qc * fs + qs * fc
        wz[n, 0] = c1
        wz[n, 1] = s1
        z1 += c1
        zd1 -= w * s1
    return (
        pr[R_B0] - zh,
        -zdh * pr[R_FLANK_RATE] * cast(dphi_h, z),
        pr[R_B0] - z1,
        -zd1 * pr[R_FLANK_RATE] * cast(dphi_1, z),
    )


@njit(**_JIT)
def _with_backlash(ex, bm, bmdot):
    """``ex`` (an excitation tuple) with b_m and its rate replaced."""
    return (
        ex[0],
        ex[1],
        ex[2],
        bm,
        bmdot,
        ex[5],
        ex[6],
        ex[7],
        ex[8],
        ex[9],
        ex[10],
        ex[11],
        ex[12],
    )


@njit(**_JIT)
def anchor_phasors(t, pf, pr, n_terms, ww, wc, ws, wz):
    """The kernel's anchor_phasors(): W-M amplitude phasors Q_n = (C_n + i S_n) e^{i w_n f(t)}
    exactly at a step start."""
    u = pf[F_FLANK] * pf[F_OMEGA] * t
    ffd = u - math.floor(u)
    if abs(u - math.floor(u + 0.5)) < WRAP_TOL:
        ffd = 0.0
    ff = cast(ffd, pr[R_R1])
    for n in range(n_terms):
        a = ww[n] * ff
        ca = math.cos(a)
        sa = math.sin(a)
        c = wc[n]
        s = ws[n]
        wz[n, 0] = c * ca - s * sa
        wz[n, 1] = c * sa + s * ca


@njit(**_JIT)
def _at_mesh(t, pf):
    """Whether ``t`` is a mesh-period boundary (the kernel's Exc.at_mesh)."""
    phi, _, _ = _nominal(t, pf)
    um = pf[F_MESH] * phi
    return abs(um - math.floor(um + 0.5)) < WRAP_TOL


@njit(**_JIT)
def excitation_merged(t, side, mode, mzc, mzs, pf, pr, n_terms, ww, wc, ws, wz, rot):
    """The kernel's excitation(): ``mode`` 0 evaluates the harmonics directly (one cos/sin of
    phi_m, merged W-M coefficients); 1 and 2 rotate the step-start mesh phasor ``mzc, mzs``
    by half and by a full step and leave b_m and its rate 0: the caller takes them from
    :func:`backlash_pair` (the kernel's main loop)."""
    z = pr[R_R1]
    one = cast(1.0, z)
    phi, dphi, ddphi = _nominal(t, pf)
    um = pf[F_MESH] * phi
    fm = um - math.floor(um)
    if abs(um - math.floor(um + 0.5)) < WRAP_TOL:  # pair entry: left / right limit (kernel)
        fm = 1.0 if side < 0 else 0.0
    if mode == 0:
        phm = cast(TWO_PI * fm, z)
        cm = math.cos(phm)
        sm = math.sin(phm)
    elif mode == 1:
        cm = mzc * pr[R_MRH_C] - mzs * pr[R_MRH_S]
        sm = mzc * pr[R_MRH_S] + mzs * pr[R_MRH_C]
    else:
        cm = mzc * pr[R_MRF_C] - mzs * pr[R_MRF_S]
        sm = mzc * pr[R_MRF_S] + mzs * pr[R_MRF_C]
    km = pr[R_K_MEAN] * (one + pr[R_KAPPA] * (cm * pr[R_CPK] - sm * pr[R_SPK]))
    z1dphi = cast(TWO_PI * pf[F_MESH] * dphi, z)
    e = pr[R_E1] * (sm * pr[R_CPE] + cm * pr[R_SPE])
    edot = pr[R_E1] * (cm * pr[R_CPE] - sm * pr[R_SPE]) * z1dphi
    ff, at_wrap = _flank_fraction(phi, side, pf, pr)
    if mode == 0:
        bm, bmdot = backlash_merged(ff, n_terms, pr, ww, wc, ws, dphi)
    else:
        bm = cast(0.0, z)
        bmdot = cast(0.0, z)
    lam, fr1, fr2 = _friction(fm, pr)
    return km, e, edot, bm, bmdot, dphi, cast(ddphi, z), lam, fr1, fr2, at_wrap, cm, sm


@njit(**_JIT)
def _flank_force(pen, rate, pr):
    zero = cast(0.0, pen)
    one = cast(1.0, pen)
    if pen <= zero:
        return zero
    u = min(pen * pr[R_INV_DMAX], one)
    f = (
        pr[R_HERTZ_K] * pen ** pr[R_HERTZ_EXP]
        + pr[R_HERTZ_CMAX] * u * u * (cast(3.0, pen) - cast(2.0, pen) * u) * rate
    )
    return max(f, zero)


@njit(**_JIT)
def dte(q, v, e, edot, pr):
    """Dynamic transmission error delta [m] and its rate [m/s]."""
    d = (
        pr[R_R1] * q[2]
        - pr[R_R2] * q[5]
        + (q[0] - q[3]) * pr[R_SPSI]
        + (q[1] - q[4]) * pr[R_CPSI]
        - e
    )
    dd = (
        pr[R_R1] * v[2]
        - pr[R_R2] * v[5]
        + (v[0] - v[3]) * pr[R_SPSI]
        + (v[1] - v[4]) * pr[R_CPSI]
        - edot
    )
    return d, dd


@njit(**_JIT)
def accel(q, v, ex, pr, pi, a):
    """Kernel accel(): writes the accelerations into ``a``; returns (force, torque2, d, flags)."""
    km, e, edot, bm, bmdot, _dphi, ddphi1, lam, fr1, fr2, _wrap, _mzc, _mzs = ex
    zero = cast(0.0, km)
    d, dd = dte(q, v, e, edot, pr)
    flags = 0
    if d > bm:
        flags = flags | FLAG_DRIVE
    if -d > bm:
        flags = flags | FLAG_BACK
    if pi[I_CONTACT] == CONTACT_LINEAR:
        fp = max(d - bm, zero) + min(d + bm, zero)
        force = km * fp
        if pi[I_DAMP_CONTACT_ONLY] == 0 or flags != 0:
            force += pr[R_C_M] * dd
    else:
        force = _flank_force(d - bm, dd - bmdot, pr) - _flank_force(-d - bm, -dd - bmdot, pr)
    mu = pr[R_MU]
    cb = pr[R_CB]
    sb = pr[R_SB]
    spsi = pr[R_SPSI]
    cpsi = pr[R_CPSI]
    gx = cb * spsi - mu * (sb * cpsi + lam * spsi)
    gy = cb * cpsi + mu * (sb * spsi - lam * cpsi)
    torque2 = pr[R_R2] * force * (cb + mu * (sb + fr2))
    ddphi2 = ddphi1 * pr[R_ZRATIO]
    a[0] = (-force * gx - pr[R_CX1] * v[0] - pr[R_KX1] * q[0]) * pr[R_INV_M1]
    a[1] = (-force * gy - pr[R_CY1] * v[1] - pr[R_KY1] * q[1]) * pr[R_INV_M1]
    a[2] = (
        pr[R_T1] - pr[R_R1] * force * (cb - mu * (sb + fr1)) - pr[R_K_IN] * q[2] - pr[R_C_IN] * v[2]
    ) * pr[R_INV_I1] - ddphi1
    a[3] = (force * gx - pr[R_CX2] * v[3] - pr[R_KX2] * q[3]) * pr[R_INV_M2]
    a[4] = (force * gy - pr[R_CY2] * v[4] - pr[R_KY2] * q[4]) * pr[R_INV_M2]
    a[5] = (torque2 - pr[R_T2]) * pr[R_INV_I2] - ddphi2
    return force, torque2, d, flags


@njit(**_JIT)
def _combine(q, v, a1, v2, a2, v3, a3, v4, a4, sixth, qn, vn):
    two = cast(2.0, sixth)
    for c in range(6):
        qn[c] = q[c] + sixth * (v[c] + two * (v2[c] + v3[c]) + v4[c])
        vn[c] = v[c] + sixth * (a1[c] + two * (a2[c] + a3[c]) + a4[c])


@njit(**_JIT)
def _axpy(x, s, y, out):
    for c in range(6):
        out[c] = x[c] + s * y[c]


@njit(**_JIT)
def rk4_direct(q, v, a1, flags, t, h, t_end, end_side, pf, pr, pi, w2, a2w, ph2, aw2, wk, qn, vn):
    """Classic RK4 step from ``t`` (float64) of length ``h`` (float64), the excitation
    evaluated afresh at every stage (stage 4 at ``t_end`` with wrap side ``end_side``); result
    in ``qn``, ``vn``; returns ``crossed``. ``t_end`` is ``(k + 1) h`` for a whole step, as in
    the kernel (see :func:`bench.numpy_rk4.rk4_step` for why the time value matters)."""
    hr = cast(h, q[0])
    half = cast(0.5, hr) * hr
    q2, v2, ac2, q3, v3, ac3, q4, v4, ac4 = (
        wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7], wk[8],
    )  # fmt: skip
    _axpy(q, half, v, q2)
    _axpy(v, half, a1, v2)
    ex = excitation_direct(t + 0.5 * h, 0, pf, pr, w2, a2w, ph2, aw2)
    _, _, _, g2 = accel(q2, v2, ex, pr, pi, ac2)
    _axpy(q, half, v2, q3)
    _axpy(v, half, ac2, v3)
    ex = excitation_direct(t + 0.5 * h, 0, pf, pr, w2, a2w, ph2, aw2)
    _, _, _, g3 = accel(q3, v3, ex, pr, pi, ac3)
    _axpy(q, hr, v3, q4)
    _axpy(v, hr, ac3, v4)
    ex = excitation_direct(t_end, end_side, pf, pr, w2, a2w, ph2, aw2)
    _, _, _, g4 = accel(q4, v4, ex, pr, pi, ac4)
    _combine(q, v, a1, v2, ac2, v3, ac3, v4, ac4, hr / cast(6.0, hr), qn, vn)
    return g2 != flags or g3 != flags or g4 != flags


@njit(**_JIT)
def rk4_merged(q, v, a1, flags, exh, ex1, hr, pr, pi, wk, qn, vn):
    """The kernel's rk4_step: stages 2 and 3 share ``exh`` (t + h/2), stage 4 uses ``ex1``."""
    half = cast(0.5, hr) * hr
    q2, v2, ac2, q3, v3, ac3, q4, v4, ac4 = (
        wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7], wk[8],
    )  # fmt: skip
    _axpy(q, half, v, q2)
    _axpy(v, half, a1, v2)
    _, _, _, g2 = accel(q2, v2, exh, pr, pi, ac2)
    _axpy(q, half, v2, q3)
    _axpy(v, half, ac2, v3)
    _, _, _, g3 = accel(q3, v3, exh, pr, pi, ac3)
    _axpy(q, hr, v3, q4)
    _axpy(v, hr, ac3, v4)
    _, _, _, g4 = accel(q4, v4, ex1, pr, pi, ac4)
    _combine(q, v, a1, v2, ac2, v3, ac3, v4, ac4, hr / cast(6.0, hr), qn, vn)
    return g2 != flags or g3 != flags or g4 != flags


@njit(**_JIT)
def _highpass(fx, pf, filt):
    """One sample of the streaming 4th-order Butterworth high-pass; returns its output."""
    y1 = pf[F_HB0] * fx + filt[0]
    filt[0] = pf[F_HB1] * fx - pf[F_HA1] * y1 + filt[1]
    filt[1] = pf[F_HB2] * fx - pf[F_HA2] * y1
    y2 = pf[F_HC0] * y1 + filt[2]
    filt[2] = pf[F_HC1] * y1 - pf[F_HD1] * y2 + filt[3]
    filt[3] = pf[F_HC2] * y1 - pf[F_HD2] * y2
    return y2


@njit(**_JIT)
def _lowpass(x, pf, filt):
    """One sample of the streaming 4th-order Butterworth low-pass of the gear's vibratory
    speed (delay lines ``filt[4:8]``); returns its output."""
    y1 = pf[F_LB0] * x + filt[4]
    filt[4] = pf[F_LB1] * x - pf[F_LA1] * y1 + filt[5]
    filt[5] = pf[F_LB2] * x - pf[F_LA2] * y1
    y2 = pf[F_LC0] * y1 + filt[6]
    filt[6] = pf[F_LC1] * y1 - pf[F_LD1] * y2 + filt[7]
    filt[7] = pf[F_LC2] * y1 - pf[F_LD2] * y2
    return y2


@njit(**_JIT)
def _step_signals(sig, d, fx, flags, prev_flags, bm, q, v, a1, torque2, y2, u2):
    """The signals of ``outputs.STEP_SIGNALS`` at a step start (stage-1 values; ``fx`` and
    ``y2`` float64) into ``sig`` [S] float64, in the table's order (``observers.step_signals``)."""
    drive = (flags & FLAG_DRIVE) != 0
    back = (flags & FLAG_BACK) != 0
    sig[0] = 1.0
    sig[1] = np.float64(d)
    sig[2] = fx
    sig[3] = 1.0 if drive else 0.0
    sig[4] = 1.0 if back else 0.0
    sig[5] = 1.0 if flags == 0 else 0.0
    sig[6] = 1.0 if bm < 0.0 else 0.0
    sig[7] = 1.0 if drive and (prev_flags & FLAG_DRIVE) == 0 else 0.0
    sig[8] = 1.0 if back and (prev_flags & FLAG_BACK) == 0 else 0.0
    sig[9] = np.float64(v[2])
    sig[10] = np.float64(v[5])
    sig[11] = np.float64(a1[2])
    sig[12] = np.float64(a1[5])
    sig[13] = np.float64(torque2)
    sig[14] = np.float64(q[0] * q[0] + q[1] * q[1])
    sig[15] = np.float64(q[3] * q[3] + q[4] * q[4])
    sig[16] = y2
    sig[17] = u2


@njit(**_JIT)
def _accumulate(ac, sig, prog):
    """Apply every accumulator of ``prog`` [M, 3] (accumulator index, op code of
    :data:`OP_CODES`, signal index) to the signals ``sig`` -- ``observers.apply_op``."""
    for j in range(prog.shape[0]):
        k = prog[j, 0]
        op = prog[j, 1]
        x = sig[prog[j, 2]]
        if op == 0:
            ac[k] = ac[k] + x
        elif op == 1:
            ac[k] = ac[k] + x * x
        elif op == 2:
            ac[k] = min(ac[k], x)
        elif op == 3:
            ac[k] = max(ac[k], x)
        elif op == 4:
            ac[k] = max(ac[k], abs(x))
        else:
            x2 = x * x
            ac[k] = ac[k] + x2 * x2


@njit(**_JIT)
def _diverged(q, v, d, pr):
    """The kernel's runaway test: non-finite state, |delta| or a bearing displacement above
    the limit (``d`` is delta at the new step start)."""
    lim = pr[R_DIV_LIMIT]
    size = max(max(abs(q[0]), abs(q[1])), max(abs(q[3]), abs(q[4])))
    fin = True
    for c in range(6):
        if not (math.isfinite(q[c]) and math.isfinite(v[c])):
            fin = False
    return (not fin) or abs(d) > lim or size > lim


# ---------------------------------------------------------------------------------------------
# per-instance time loops
# ---------------------------------------------------------------------------------------------


@njit(**_JIT)
def _instance_direct(
    i,
    pf_all,
    pr_all,
    pi_all,
    w2_all,
    a2_all,
    ph2_all,
    aw2_all,
    q_all,
    v_all,
    acc,
    filt_all,
    ist,
    prog,
):
    """Direct algorithm for instance ``i``: excitation afresh at every RK4 stage."""
    if ist[i, S_DIVERGED] != 0:
        return
    pf = pf_all[i]
    pr = pr_all[i]
    pi = pi_all[i]
    w2 = w2_all[i]
    a2w = a2_all[i]
    ph2 = ph2_all[i]
    aw2 = aw2_all[i]
    q = q_all[i].copy()
    v = v_all[i].copy()
    qn = np.empty(6, dtype=q.dtype)
    vn = np.empty(6, dtype=q.dtype)
    qs = np.empty(6, dtype=q.dtype)
    vs = np.empty(6, dtype=q.dtype)
    a1 = np.empty(6, dtype=q.dtype)
    wk = np.empty((9, 6), dtype=q.dtype)
    ac = acc[i].copy()
    sig = np.empty(N_SIGNALS, dtype=np.float64)
    filt = filt_all[i].copy()
    h = pf[F_DT]
    k = ist[i, S_STEP]
    k_start = k
    prev = ist[i, S_FLAGS]
    n_sub = pi[I_SUBSTEPS]
    div = 0
    while True:
        t = np.float64(k) * h
        ex0 = excitation_direct(t, 1, pf, pr, w2, a2w, ph2, aw2)
        force, torque2, d, flags = accel(q, v, ex0, pr, pi, a1)
        # the kernel's runaway test of the previous step, on delta at this step start
        if k > k_start and _diverged(q, v, d, pr):
            div = 1
            break
        if k >= pi[I_TOTAL]:
            break
        if k == 0:
            prev = flags  # the initial contact state is not an entry into contact
        fx = np.float64(force)
        y2 = _highpass(fx, pf, filt)
        u2 = _lowpass(np.float64(v[5]), pf, filt)
        if k >= pi[I_WARMUP]:
            _step_signals(sig, d, fx, flags, prev, ex0[3], q, v, a1, torque2, y2, u2)
            _accumulate(ac, sig, prog)
        prev = flags
        crossed = rk4_direct(
            q,
            v,
            a1,
            flags,
            t,
            h,
            np.float64(k + 1) * h,
            -1,
            pf,
            pr,
            pi,
            w2,
            a2w,
            ph2,
            aw2,
            wk,
            qn,
            vn,
        )
        if crossed and n_sub > 1:
            hs = h / np.float64(n_sub)
            qn[:] = q
            vn[:] = v
            for j in range(n_sub):
                ts = t + np.float64(j) * hs
                exs = excitation_direct(ts, 1 if j == 0 else 0, pf, pr, w2, a2w, ph2, aw2)
                _, _, _, gs = accel(qn, vn, exs, pr, pi, a1)
                rk4_direct(
                    qn, vn, a1, gs, ts, hs, ts + hs, -1, pf, pr, pi, w2, a2w, ph2, aw2, wk, qs, vs
                )
                qn[:] = qs
                vn[:] = vs
        q[:] = qn
        v[:] = vn
        k += 1
    q_all[i] = q
    v_all[i] = v
    acc[i] = ac
    filt_all[i] = filt
    ist[i, S_STEP] = k
    ist[i, S_FLAGS] = prev
    ist[i, S_DIVERGED] = div


@njit(**_JIT)
def _instance_merged(
    i,
    pf_all,
    pr_all,
    pi_all,
    ww_all,
    wc_all,
    ws_all,
    rot_all,
    q_all,
    v_all,
    acc,
    filt_all,
    ist,
    prog,
):
    """The Warp kernel's advance() for instance ``i`` (one launch over the whole run)."""
    if ist[i, S_DIVERGED] != 0:
        return
    pf = pf_all[i]
    pr = pr_all[i]
    pi = pi_all[i]
    ww = ww_all[i]
    wc = wc_all[i]
    ws = ws_all[i]
    rot = rot_all[i]
    nt = pi[I_N_TERMS]
    phasor = pi[I_PHASOR]
    spp = pi[I_SPP]
    q = q_all[i].copy()
    v = v_all[i].copy()
    qn = np.empty(6, dtype=q.dtype)
    vn = np.empty(6, dtype=q.dtype)
    qs = np.empty(6, dtype=q.dtype)
    vs = np.empty(6, dtype=q.dtype)
    a1 = np.empty(6, dtype=q.dtype)
    wk = np.empty((9, 6), dtype=q.dtype)
    wz = np.zeros((ww.shape[0], 2), dtype=q.dtype)  # step-start W-M phasors
    ac = acc[i].copy()
    sig = np.empty(N_SIGNALS, dtype=np.float64)
    filt = filt_all[i].copy()
    h = pf[F_DT]
    hr = cast(h, q[0])
    one = cast(1.0, hr)
    zero = cast(0.0, hr)
    k = ist[i, S_STEP]
    prev = ist[i, S_FLAGS]
    n_sub = pi[I_SUBSTEPS]
    div = 0
    ex0 = excitation_merged(np.float64(k) * h, 1, 0, one, zero, pf, pr, nt, ww, wc, ws, wz, rot)
    mzc = ex0[11]
    mzs = ex0[12]
    if phasor != 0:
        anchor_phasors(np.float64(k) * h, pf, pr, nt, ww, wc, ws, wz)
    while k < pi[I_TOTAL]:
        t = np.float64(k) * h
        if phasor != 0 and k % spp == 0:
            # once per mesh period (where ex0 is exact): re-anchor the phasors
            mzc = ex0[11]
            mzs = ex0[12]
            anchor_phasors(t, pf, pr, nt, ww, wc, ws, wz)
        # the phasor path: the mesh phasor rotated in excitation_merged (modes 1, 2), both
        # W-M sums in one pass over the terms (the kernel's backlash_pair)
        exh = excitation_merged(t + 0.5 * h, 0, phasor, mzc, mzs, pf, pr, nt, ww, wc, ws, wz, rot)
        ex1 = excitation_merged(
            np.float64(k + 1) * h, -1, 2 * phasor, mzc, mzs, pf, pr, nt, ww, wc, ws, wz, rot
        )
        if phasor != 0:
            bh, bhd, b1, b1d = backlash_pair(nt, pr, ww, wz, rot, exh[5], ex1[5])
            exh = _with_backlash(exh, bh, bhd)
            ex1 = _with_backlash(ex1, b1, b1d)
        mzc = ex1[11]
        mzs = ex1[12]
        force, torque2, d, flags = accel(q, v, ex0, pr, pi, a1)
        if k == 0:
            prev = flags  # the initial contact state is not an entry into contact
        fx = np.float64(force)
        y2 = _highpass(fx, pf, filt)
        u2 = _lowpass(np.float64(v[5]), pf, filt)
        if k >= pi[I_WARMUP]:
            _step_signals(sig, d, fx, flags, prev, ex0[3], q, v, a1, torque2, y2, u2)
            _accumulate(ac, sig, prog)
        prev = flags
        crossed = rk4_merged(q, v, a1, flags, exh, ex1, hr, pr, pi, wk, qn, vn)
        if crossed and n_sub > 1:
            hs = h / np.float64(n_sub)
            qn[:] = q
            vn[:] = v
            exs = ex0
            for j in range(n_sub):
                ts = t + np.float64(j) * hs
                exm = excitation_merged(
                    ts + 0.5 * hs, 0, 0, mzc, mzs, pf, pr, nt, ww, wc, ws, wz, rot
                )
                exe = excitation_merged(ts + hs, -1, 0, mzc, mzs, pf, pr, nt, ww, wc, ws, wz, rot)
                _, _, _, gs = accel(qn, vn, exs, pr, pi, a1)
                rk4_merged(qn, vn, a1, gs, exm, exe, cast(hs, hr), pr, pi, wk, qs, vs)
                qn[:] = qs
                vn[:] = vs
                exs = exe
        q[:] = qn
        v[:] = vn
        k += 1
        ex0 = ex1
        if ex1[10] != 0 or _at_mesh(np.float64(k) * h, pf):
            # b_m or the pairs in contact jump here: restart from the exact right limit
            ex0 = excitation_merged(
                np.float64(k) * h, 1, 0, one, zero, pf, pr, nt, ww, wc, ws, wz, rot
            )
        dn, _ = dte(q, v, ex0[1], ex0[2], pr)
        if _diverged(q, v, dn, pr):
            div = 1
            break
    q_all[i] = q
    v_all[i] = v
    acc[i] = ac
    filt_all[i] = filt
    ist[i, S_STEP] = k
    ist[i, S_FLAGS] = prev
    ist[i, S_DIVERGED] = div


@njit(parallel=True, **_JIT)
def kernel_direct(pf, pr, pi, w2, a2, ph2, aw2, q, v, acc, filt, ist, prog):
    """Direct algorithm, ``prange`` over instances (state arrays updated in place)."""
    for i in prange(pf.shape[0]):
        _instance_direct(i, pf, pr, pi, w2, a2, ph2, aw2, q, v, acc, filt, ist, prog)


@njit(**_JIT)
def kernel_direct_serial(pf, pr, pi, w2, a2, ph2, aw2, q, v, acc, filt, ist, prog):
    """Direct algorithm, serial loop over instances."""
    for i in range(pf.shape[0]):
        _instance_direct(i, pf, pr, pi, w2, a2, ph2, aw2, q, v, acc, filt, ist, prog)


@njit(parallel=True, **_JIT)
def kernel_merged(pf, pr, pi, ww, wc, ws, rot, q, v, acc, filt, ist, prog):
    """The project's merged algorithm, ``prange`` over instances."""
    for i in prange(pf.shape[0]):
        _instance_merged(i, pf, pr, pi, ww, wc, ws, rot, q, v, acc, filt, ist, prog)


@njit(**_JIT)
def kernel_merged_serial(pf, pr, pi, ww, wc, ws, rot, q, v, acc, filt, ist, prog):
    """The project's merged algorithm, serial loop over instances."""
    for i in range(pf.shape[0]):
        _instance_merged(i, pf, pr, pi, ww, wc, ws, rot, q, v, acc, filt, ist, prog)


# ---------------------------------------------------------------------------------------------
# drivers
# ---------------------------------------------------------------------------------------------


def accumulator_program() -> np.ndarray:
    """``prog`` [M, 3] int64 of the kernels: (accumulator index, op code, signal index) of
    every per-step accumulator of ``outputs.ACCUMULATORS``."""
    rows = [(k, OP_CODES[op], j) for k, op, j in numpy_rk4.accumulator_program("step")]
    return np.array(rows, dtype=np.int64).reshape(-1, 3)


def plain_arrays(prep, substeps: int | None = None) -> dict:
    """The structured Params / State of ``prep`` as the plain arrays the kernels take."""
    p = prep.inputs.params
    st = prep.inputs.state
    real = prep.real
    pf = np.ascontiguousarray(np.stack([p[k].astype(np.float64) for k in _PF_NAMES], axis=1))
    pr = np.ascontiguousarray(np.stack([p[k].astype(real) for k in _PR_NAMES], axis=1))
    pi = np.ascontiguousarray(np.stack([p[k].astype(np.int64) for k in _PI_NAMES], axis=1))
    if substeps is not None:
        pi[:, I_SUBSTEPS] = int(substeps)
    return {
        "pf": pf,
        "pr": pr,
        "pi": pi,
        "q": np.ascontiguousarray(st["q"], dtype=real),
        "v": np.ascontiguousarray(st["v"], dtype=real),
        "acc": np.ascontiguousarray(st["acc"], dtype=np.float64),
        "filt": np.ascontiguousarray(
            np.concatenate([st["hp"], st["lp"]], axis=1), dtype=np.float64
        ),
        "ist": np.ascontiguousarray(
            np.stack([st["step"], st["flags"], st["diverged"]], axis=1), dtype=np.int64
        ),
        "prog": accumulator_program(),
    }


def kernel_args(prep, a: dict, merged: bool) -> tuple:
    """The arguments of :func:`kernel_direct` (``merged`` False) or :func:`kernel_merged`
    from ``prep`` and its :func:`plain_arrays` ``a`` (the state arrays of ``a`` are updated
    in place by the kernel)."""
    if merged:
        rot = np.ascontiguousarray(prep.inputs.wm_rot, dtype=prep.real)
        wm = (prep.wm_w, prep.wm_c, prep.wm_s, rot)
    else:
        wm = (prep.wm_w2, prep.wm_a2, prep.wm_ph2, np.ascontiguousarray(prep.wm_a2 * prep.wm_w2))
    return (
        a["pf"],
        a["pr"],
        a["pi"],
        *wm,
        a["q"],
        a["v"],
        a["acc"],
        a["filt"],
        a["ist"],
        a["prog"],
    )


def _state_out(prep, a: dict) -> np.ndarray:
    st = prep.inputs.state.copy()
    st["q"], st["v"] = a["q"], a["v"]
    st["acc"] = a["acc"]
    st["hp"] = a["filt"][:, :4]
    st["lp"] = a["filt"][:, 4:]
    st["step"] = a["ist"][:, S_STEP]
    st["flags"] = a["ist"][:, S_FLAGS]
    st["diverged"] = a["ist"][:, S_DIVERGED]
    return st


def run_numba(
    cols: dict, instance, *, dtype=np.float64, parallel: bool = True, substeps: int | None = None
) -> dict:
    """Direct algorithm (per-gear W-M terms, excitation at every RK4 stage) in Numba.

    ``parallel=True`` runs ``prange`` over instances on ``numba.get_num_threads()`` threads;
    ``substeps`` as in :func:`bench.numpy_rk4.run_numpy`. Returns the same dict as
    :func:`bench.numpy_rk4.run_numpy` (``wall_time`` includes compilation on a first call
    that misses the cache; warm up first to time it).
    """
    prep = prepare(cols, instance, dtype)
    a = plain_arrays(prep, substeps)
    kern = kernel_direct if parallel else kernel_direct_serial
    args = kernel_args(prep, a, merged=False)
    start = time.perf_counter()
    kern(*args)
    wall = time.perf_counter() - start
    return finish(prep, _state_out(prep, a), wall)


def run_numba_merged(
    cols: dict, instance, *, dtype=np.float64, parallel: bool = True, substeps: int | None = None
) -> dict:
    """Numba port of the project's own algorithm (merged C / S, shared t + h/2 excitation)."""
    prep = prepare(cols, instance, dtype)
    a = plain_arrays(prep, substeps)
    kern = kernel_merged if parallel else kernel_merged_serial
    args = kernel_args(prep, a, merged=True)
    start = time.perf_counter()
    kern(*args)
    wall = time.perf_counter() - start
    return finish(prep, _state_out(prep, a), wall)
