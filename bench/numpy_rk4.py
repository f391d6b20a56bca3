"""NumPy baseline: N gear pairs integrated with classic fixed-step RK4 "the way a user would".

Vectorised over instances (arrays ``[N]`` / ``[N, 6]``), a Python loop over time steps. The
equations are those of the Warp kernel (``kernels/integrator.py`` and its parts: ``excitation``,
``accel``, ``rk4_step``, the impact substeps and the streaming accumulators of the outputs
table, :mod:`kernels.outputs`), but the algorithm is the plain one:

* the excitation (mesh stiffness, static TE, fractal backlash, friction arms) is evaluated
  afresh at each of the four RK4 stages (t, t + h/2, t + h/2, t + h);
* the W-M roughness is evaluated directly, term by term and gear by gear,
  ``Z_1 + Z_2 = sum_i sum_n a_{i,n} cos(w_n f + phi_{i,n})`` -- not the kernel's merged C/S
  coefficients.

Precision: ``dtype=np.float32`` keeps the state, the forces and the W-M sums in float32 while
time, the nominal rotation and the mesh / flank phases stay float64, as in the kernel.

The accumulators and statistics come from :mod:`kernels.outputs`: :func:`step_signals` computes
the signals of ``outputs.STEP_SIGNALS`` (as ``kernels/observers.py`` does), every per-step
accumulator of ``outputs.ACCUMULATORS`` is applied by its op (:data:`OPS`) and
``outputs.finalize`` gives the statistics; an accumulator or statistic added to the table needs
no edit here. The baselines do not integrate the Lyapunov tangent equations (``lyapunov = off``),
so the per-period accumulators keep their initial values.

Entry points: :func:`prepare` (inputs shared with :mod:`bench.numba_rk4`) and :func:`run_numpy`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from gearsweep.kernels import outputs, rng, wm
from gearsweep.kernels.inputs import ModelInputs, build
from gearsweep.kernels.structs import CONTACT_HERTZ, FLAG_BACK, FLAG_DRIVE, MAX_PAIRS

TWO_PI = 6.283185307179586
#: |f - round(f)| below which the flank fraction counts as exactly at a wrap (as the kernel).
WRAP_TOL = 1e-9

#: Params fields kept in float64 whatever the precision (time and phase rates).
F64_FIELDS = ("omega", "ramp_time", "z_ratio", "mesh_turns", "flank_turns", "dt")
#: Params fields in the working precision ("real" in the kernel).
_REAL_NAMES = (
    "R1 R2 spsi cpsi cb sb inv_m1 inv_m2 inv_I1 inv_I2 kx1 ky1 kx2 ky2 cx1 cy1 cx2 cy2 "
    "k_mean kappa phase_k e1 phase_e c_m b0 flank_rate hertz_K hertz_exp hertz_cmax inv_dmax "
    "mu rho_start rho_end rho_pitch p_bt los T1 T2 k_in c_in div_limit"
)
REAL_FIELDS = tuple(_REAL_NAMES.split())
#: Integer Params fields.
INT_FIELDS = ("damp_contact_only", "n_terms", "contact", "spp", "warmup", "total", "substeps")
#: High-pass filter coefficients (float64).
HP_FIELDS = ("h_b0", "h_b1", "h_b2", "h_a1", "h_a2", "h_c0", "h_c1", "h_c2", "h_d1", "h_d2")
#: Low-pass filter coefficients (float64) of the omega_gear_lf signal.
LP_FIELDS = ("l_b0", "l_b1", "l_b2", "l_a1", "l_a2", "l_c0", "l_c1", "l_c2", "l_d1", "l_d2")
#: The accumulator ops of ``outputs.Accumulator``, ``(a, x) -> a'`` on float64 arrays (the
#: kernel's ``observers.apply_op``: the same IEEE operations).
OPS = {
    "sum": lambda a, x: a + x,
    "sq": lambda a, x: a + x * x,
    "min": np.minimum,
    "max": np.maximum,
    "peak": lambda a, x: np.maximum(a, np.abs(x)),
    "quad": lambda a, x: a + (x * x) * (x * x),
}


def accumulator_program(when: str = "step") -> list[tuple[int, str, int]]:
    """``(accumulator index, op, signal index)`` of every accumulator of
    ``outputs.ACCUMULATORS`` updated ``when`` (``step``: signal index into
    ``outputs.STEP_SIGNALS``; ``period``: into ``outputs.PERIOD_SIGNALS``)."""
    signals = outputs.STEP_SIGNALS if when == "step" else outputs.PERIOD_SIGNALS
    index = {s.name: j for j, s in enumerate(signals)}
    return [
        (k, a.op, index[a.signal]) for k, a in enumerate(outputs.ACCUMULATORS) if a.when == when
    ]


def _op_groups(program) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The program grouped by op: ``(op, accumulator indices, signal indices)``."""
    ops = dict.fromkeys(op for _, op, _ in program)
    return [
        (
            op,
            np.array([k for k, o, _ in program if o == op]),
            np.array([j for _, o, j in program if o == op]),
        )
        for op in ops
    ]


_STEP_GROUPS = _op_groups(accumulator_program("step"))
assert {op for op, _, _ in _STEP_GROUPS} <= set(OPS), "outputs: an accumulator op OPS lacks"


@dataclass
class Prepared:
    """Kernel inputs plus the per-gear W-M terms of the direct evaluation."""

    real: type  # np.float32 or np.float64
    inputs: ModelInputs  # from kernels.inputs.build (precision matching ``real``)
    cols: dict
    instance: np.ndarray
    # per-gear W-M terms, both gears side by side: [N, 2T] (pinion terms, then gear terms)
    wm_w2: np.ndarray  # angular wavenumber per sample length, 2 pi gamma^n [rad] (real)
    wm_a2: np.ndarray  # amplitude a_{i,n} [m] (real)
    wm_ph2: np.ndarray  # phase phi_{i,n} [rad] (real)
    # merged coefficients of the kernel, cast to the working precision: [N, T]
    wm_w: np.ndarray = field(repr=False, default=None)
    wm_c: np.ndarray = field(repr=False, default=None)
    wm_s: np.ndarray = field(repr=False, default=None)


def _precision(dtype) -> tuple[type, str]:
    real = np.dtype(dtype).type
    if real not in (np.float32, np.float64):
        raise ValueError(f"dtype must be float32 or float64, got {np.dtype(dtype)}")
    return real, ("float32" if real is np.float32 else "float64")


def per_gear_wm_terms(cols: dict, instance: np.ndarray, sample_length: np.ndarray):
    """Per-gear W-M terms ``(w [N, T], a [2, N, T], phi [2, N, T])`` from the settings.

    ``a_{i,n} = A_i gamma^{-(2 - D_i) n}`` (zero for padded terms) with the prefactor ``A_i`` of
    :func:`kernels.wm.amplitude` and the phases of :func:`kernels.wm.phases`, exactly as
    :func:`kernels.inputs.build` derives them before it merges the two gears.
    """
    c = {k: np.asarray(v) for k, v in cols.items()}
    f = {k: v.astype(float) for k, v in c.items() if v.dtype.kind in "fiu"}
    nn, valid = wm.term_indices(c["n_min"], c["n_max"])
    gamma = f["gamma"]
    amps, phases = [], []
    for gear, stream in (
        ("pinion", rng.STREAM_WM_PHASE_PINION),
        ("gear", rng.STREAM_WM_PHASE_GEAR),
    ):
        D = f[f"D_{gear}"]
        A = wm.amplitude(
            c["wm_amplitude"],
            D=D,
            G=f[f"G_{gear}"],
            roughness_rms=f[f"roughness_rms_{gear}"],
            gamma=gamma,
            sample_length=sample_length,
            n=nn,
            valid=valid,
        )
        amps.append(np.where(valid, A[:, None] * gamma[:, None] ** (-(2.0 - D[:, None]) * nn), 0.0))
        phases.append(
            wm.phases(c["wm_phases"], seed=c["seed"], instance=instance, stream=stream, n=nn)
        )
    w = 2.0 * np.pi * gamma[:, None] ** nn
    return w, np.stack(amps), np.stack(phases)


def prepare(cols: dict, instance, dtype=np.float64) -> Prepared:
    """Build the kernel inputs (params, initial state) and the per-gear W-M terms."""
    real, precision = _precision(dtype)
    instance = np.asarray(instance, dtype=np.int64)
    inp = build(cols, instance, precision=precision)
    names = inp.params.dtype.names
    if "lle" in names and np.any(inp.params["lle"] != 0):
        raise ValueError(
            "the baselines do not integrate the Lyapunov tangent equations: set lyapunov = off"
        )
    w, a, ph = per_gear_wm_terms(cols, instance, inp.derived["sample_length_used"])
    # the direct terms must be the ones the kernel merged into C / S
    c_chk = np.sum(a * np.cos(ph), axis=0)
    s_chk = np.sum(a * np.sin(ph), axis=0)
    scale = np.abs(inp.wm_c).max(initial=0.0) + np.abs(inp.wm_s).max(initial=0.0) + 1e-300
    if not (
        np.allclose(w, inp.wm_w, rtol=1e-14, atol=0.0)
        and np.abs(c_chk - inp.wm_c).max(initial=0.0) <= 1e-12 * scale
        and np.abs(s_chk - inp.wm_s).max(initial=0.0) <= 1e-12 * scale
    ):
        raise RuntimeError("per-gear W-M terms do not reproduce kernels.inputs.build's C / S")
    inactive = inp.params["n_terms"] == 0  # the kernel skips the W-M sum there
    a[:, inactive, :] = 0.0
    return Prepared(
        real=real,
        inputs=inp,
        cols=cols,
        instance=instance,
        wm_w2=np.ascontiguousarray(np.concatenate([w, w], axis=1), dtype=real),
        wm_a2=np.ascontiguousarray(np.concatenate([a[0], a[1]], axis=1), dtype=real),
        wm_ph2=np.ascontiguousarray(np.concatenate([ph[0], ph[1]], axis=1), dtype=real),
        wm_w=np.ascontiguousarray(inp.wm_w, dtype=real),
        wm_c=np.ascontiguousarray(inp.wm_c, dtype=real),
        wm_s=np.ascontiguousarray(inp.wm_s, dtype=real),
    )


def finish(prep: Prepared, state: np.ndarray, wall: float) -> dict:
    """Result dict from a filled ``State`` structured array."""
    inp = prep.inputs
    stats = outputs.finalize(
        state["acc"],
        state["diverged"],
        steps_per_period=inp.params["spp"].astype(float),
        omega_pinion=inp.derived["omega_pinion"],
        omega_gear=inp.derived["omega_gear"],
    )
    return {
        "q": np.array(state["q"]),
        "v": np.array(state["v"]),
        "stats": stats,
        "state": state,
        "derived": inp.derived,
        "instance_steps": int(state["step"].sum()),
        "wall_time": wall,
    }


# ---------------------------------------------------------------------------------------------
# NumPy model
# ---------------------------------------------------------------------------------------------


class _P:
    """Per-instance parameters as plain arrays (attributes), with row selection."""

    def __init__(self, d: dict):
        self.__dict__.update(d)

    def take(self, idx: np.ndarray) -> _P:
        per_row = {
            k
            for k, v in self.__dict__.items()
            if isinstance(v, np.ndarray) and v.ndim and k != "j4"
        }
        return _P({k: (v[idx] if k in per_row else v) for k, v in self.__dict__.items()})


def _params(prep: Prepared) -> _P:
    p = prep.inputs.params
    real = prep.real
    d = {
        k: np.ascontiguousarray(p[k], dtype=np.float64) for k in F64_FIELDS + HP_FIELDS + LP_FIELDS
    }
    d.update({k: np.ascontiguousarray(p[k], dtype=real) for k in REAL_FIELDS})
    d.update({k: np.ascontiguousarray(p[k], dtype=np.int64) for k in INT_FIELDS})
    d["z_ratio_r"] = d["z_ratio"].astype(real)
    d["w2"], d["a2"], d["ph2"] = prep.wm_w2, prep.wm_a2, prep.wm_ph2
    d["aw2"] = prep.wm_a2 * prep.wm_w2
    d["real"] = real
    d["any_ramp"] = bool((d["ramp_time"] > 0).any())
    d["any_mu"] = bool((d["mu"] > 0).any())
    d["any_hertz"] = bool((d["contact"] == CONTACT_HERTZ).any())
    d["hertz"] = d["contact"] == CONTACT_HERTZ
    d["damp_always"] = d["damp_contact_only"] == 0
    d["j4"] = np.arange(MAX_PAIRS, dtype=real)
    return _P(d)


def excitation(P: _P, t: np.ndarray, side: int = 1):
    """Kernel ``excitation()`` at times ``t`` [N] (float64), W-M evaluated per gear per term.

    At a flank-sample wrap (``f = x / L`` an integer to 1e-9, where b_m jumps) the left limit
    ``f = 1`` is taken for ``side < 0`` (the end of a step), the right limit ``f = 0`` otherwise.
    Returns ``(km, e, edot, bm, bmdot, dphi1, ddphi1, lam, fr1, fr2)``.
    """
    real = P.real
    phi = P.omega * t
    dphi = P.omega
    ddphi = np.zeros_like(t)
    if P.any_ramp:
        rt = P.ramp_time
        ramp = rt > 0.0
        inside = ramp & (t < rt)
        rts = np.where(ramp, rt, 1.0)
        u = np.where(inside, t / rts, 0.0)
        phi = np.where(
            inside,
            P.omega * rt * u * u * u * (1.0 - 0.5 * u),
            np.where(ramp, P.omega * (t - 0.5 * rt), phi),
        )
        dphi = np.where(inside, P.omega * u * u * (3.0 - 2.0 * u), dphi)
        ddphi = np.where(inside, P.omega * 6.0 * u * (1.0 - u) / rts, 0.0)
    um = P.mesh_turns * phi
    fm = um - np.floor(um)
    # a tooth pair enters at a mesh-period boundary: left / right limit, as in the kernel
    fm = np.where(np.abs(um - np.floor(um + 0.5)) < WRAP_TOL, 1.0 if side < 0 else 0.0, fm)
    phm = (TWO_PI * fm).astype(real)
    km = P.k_mean * (1.0 + P.kappa * np.cos(phm + P.phase_k))
    z1dphi = (TWO_PI * P.mesh_turns * dphi).astype(real)
    e = P.e1 * np.sin(phm + P.phase_e)
    edot = P.e1 * np.cos(phm + P.phase_e) * z1dphi
    u = P.flank_turns * phi
    ff = u - np.floor(u)
    at_wrap = np.abs(u - np.floor(u + 0.5)) < WRAP_TOL
    if at_wrap.any():
        ff = np.where(at_wrap, 1.0 if side < 0 else 0.0, ff)
    ff = ff.astype(real)
    # W-M: sum over both gears and all terms of a cos(w f + phi), evaluated term by term
    arg = P.w2 * ff[:, None] + P.ph2
    z = np.sum(P.a2 * np.cos(arg), axis=1)
    zd = -np.sum(P.aw2 * np.sin(arg), axis=1)
    bm = P.b0 - z
    bmdot = -zd * P.flank_rate * dphi.astype(real)
    if P.any_mu:
        rho = P.rho_start[:, None] + (fm.astype(real)[:, None] + P.j4) * P.p_bt[:, None]
        inc = rho <= P.rho_end[:, None]
        lamj = np.where(rho >= P.rho_pitch[:, None], real(-1.0), real(1.0))
        nc = inc.sum(axis=1).astype(real)
        zero = real(0.0)
        lsum = np.where(inc, lamj, zero).sum(axis=1)
        s1 = np.where(inc, lamj * rho / P.R1[:, None], zero).sum(axis=1)
        s2 = np.where(inc, lamj * (P.los[:, None] - rho) / P.R2[:, None], zero).sum(axis=1)
        ok = (nc > 0) & (P.mu > 0)
        ncs = np.where(ok, nc, real(1.0))
        lam = np.where(ok, lsum / ncs, zero)
        fr1 = np.where(ok, s1 / ncs, zero)
        fr2 = np.where(ok, s2 / ncs, zero)
    else:
        lam = fr1 = fr2 = np.zeros(len(t), dtype=real)
    return km, e, edot, bm, bmdot, dphi, ddphi.astype(real), lam, fr1, fr2


def _flank_force(P: _P, pen, rate):
    real = P.real
    pp = np.maximum(pen, real(0.0))
    u = np.minimum(pp * P.inv_dmax, real(1.0))
    f = P.hertz_K * pp**P.hertz_exp + P.hertz_cmax * u * u * (3.0 - 2.0 * u) * rate
    return np.where(pen > 0.0, np.maximum(f, real(0.0)), real(0.0))


def accel(P: _P, q: np.ndarray, v: np.ndarray, ex):
    """Kernel ``accel()``: ``(a [N, 6], force, torque2, delta, flags)``."""
    km, e, edot, bm, bmdot, _dphi, ddphi1, lam, fr1, fr2 = ex
    d = (
        P.R1 * q[:, 2]
        - P.R2 * q[:, 5]
        + (q[:, 0] - q[:, 3]) * P.spsi
        + (q[:, 1] - q[:, 4]) * P.cpsi
        - e
    )
    dd = (
        P.R1 * v[:, 2]
        - P.R2 * v[:, 5]
        + (v[:, 0] - v[:, 3]) * P.spsi
        + (v[:, 1] - v[:, 4]) * P.cpsi
        - edot
    )
    flags = (d > bm).astype(np.int64) * FLAG_DRIVE | (-d > bm).astype(np.int64) * FLAG_BACK
    zero = P.real(0.0)
    fp = np.maximum(d - bm, zero) + np.minimum(d + bm, zero)
    force = km * fp
    force = force + np.where(P.damp_always | (flags != 0), P.c_m * dd, zero)
    if P.any_hertz:
        fh = _flank_force(P, d - bm, dd - bmdot) - _flank_force(P, -d - bm, -dd - bmdot)
        force = np.where(P.hertz, fh, force)
    mu = P.mu
    gx = P.cb * P.spsi - mu * (P.sb * P.cpsi + lam * P.spsi)
    gy = P.cb * P.cpsi + mu * (P.sb * P.spsi - lam * P.cpsi)
    torque2 = P.R2 * force * (P.cb + mu * (P.sb + fr2))
    ddphi2 = ddphi1 * P.z_ratio_r
    a = np.empty_like(q)
    a[:, 0] = (-force * gx - P.cx1 * v[:, 0] - P.kx1 * q[:, 0]) * P.inv_m1
    a[:, 1] = (-force * gy - P.cy1 * v[:, 1] - P.ky1 * q[:, 1]) * P.inv_m1
    a[:, 2] = (
        P.T1 - P.R1 * force * (P.cb - mu * (P.sb + fr1)) - P.k_in * q[:, 2] - P.c_in * v[:, 2]
    ) * P.inv_I1 - ddphi1
    a[:, 3] = (force * gx - P.cx2 * v[:, 3] - P.kx2 * q[:, 3]) * P.inv_m2
    a[:, 4] = (force * gy - P.cy2 * v[:, 4] - P.ky2 * q[:, 4]) * P.inv_m2
    a[:, 5] = (torque2 - P.T2) * P.inv_I2 - ddphi2
    return a, force, torque2, d, flags


def rk4_step(P: _P, q, v, a1, flags, t, h, end_side: int = -1, t_end=None):
    """One classic RK4 step of length ``h`` [N] (float64) from ``t`` [N], stage-1 accel ``a1``.

    The excitation is evaluated at every stage: stage 4 at ``t_end`` (default ``t + h``; the
    main loop passes ``(k + 1) h`` like the kernel, see below) with wrap side ``end_side``.
    The time value matters at a mesh-period boundary: there the set of tooth pairs in contact
    (friction) is decided by the rounding of ``frac(mesh_turns * phi)``, so ``t + h`` and
    ``(k + 1) h``, one ulp apart, can give different friction terms. Returns
    ``(qn, vn, crossed)``; ``crossed`` says whether a stage saw contact flags other than
    ``flags`` (as the kernel's rk4_step).
    """
    hr = h.astype(P.real)[:, None]
    half = 0.5 * hr
    q2 = q + half * v
    v2 = v + half * a1
    a2, _, _, _, g2 = accel(P, q2, v2, excitation(P, t + 0.5 * h, 0))
    q3 = q + half * v2
    v3 = v + half * a2
    a3, _, _, _, g3 = accel(P, q3, v3, excitation(P, t + 0.5 * h, 0))
    q4 = q + hr * v3
    v4 = v + hr * a3
    t4 = t + h if t_end is None else t_end
    a4, _, _, _, g4 = accel(P, q4, v4, excitation(P, t4, end_side))
    sixth = hr / 6.0
    qn = q + sixth * (v + 2.0 * (v2 + v3) + v4)
    vn = v + sixth * (a1 + 2.0 * (a2 + a3) + a4)
    crossed = (g2 != flags) | (g3 != flags) | (g4 != flags)
    return qn, vn, crossed


def _substeps(P: _P, q, v, t, h, n_sub: int):
    """Redo a step as ``n_sub`` RK4 substeps (the kernel's impact substepping)."""
    hs = h / float(n_sub)
    for j in range(n_sub):
        ts = t + float(j) * hs
        a_s, _, _, _, g_s = accel(P, q, v, excitation(P, ts, 1 if j == 0 else 0))
        q, v, _ = rk4_step(P, q, v, a_s, g_s, ts, hs, -1)
    return q, v


def run_numpy(
    cols: dict,
    instance,
    *,
    dtype=np.float64,
    substeps: int | None = None,
    max_steps: int | None = None,
) -> dict:
    """Integrate the instances with the NumPy baseline; same outputs as the Warp engine.

    Args:
        cols: settings from :func:`gearsweep.study.config.keys.resolve`.
        instance: instance ids (they key the random W-M phases).
        dtype: ``np.float64`` or ``np.float32`` (state, forces and W-M sums).
        substeps: RK4 substeps for a step in which a flank opens or closes; ``None`` takes
            ``impact_substeps`` from ``cols`` (what the kernel does), 1 is plain RK4.
        max_steps: stop after this many time steps (for timing; the run is then incomplete).

    Returns a dict with ``q``, ``v`` [N, 6], ``stats`` (:func:`kernels.outputs.finalize`),
    ``state`` (a ``State``-like structured array), ``derived``, ``instance_steps`` and
    ``wall_time`` [s] of the time loop.
    """
    prep = prepare(cols, instance, dtype)
    P = _params(prep)
    if substeps is not None:
        P.substeps = np.full_like(P.substeps, int(substeps))
    spp = np.unique(P.spp)
    assert spp.size == 1, f"run_numpy needs one steps_per_period for all instances, got {spp}"
    real = P.real
    st = prep.inputs.state.copy()
    n = len(st)
    q = np.ascontiguousarray(st["q"], dtype=real)
    v = np.ascontiguousarray(st["v"], dtype=real)
    acc = np.array(st["acc"], dtype=np.float64)  # [N, A], outputs.ACCUMULATORS
    z1a, z2a, z1b, z2b = np.array(st["hp"], dtype=np.float64).T  # high-pass delay lines
    lz = list(np.array(st["lp"], dtype=np.float64).T)  # low-pass delay lines
    prev_flags = np.array(st["flags"], dtype=np.int64)
    step = np.array(st["step"], dtype=np.int64)
    alive = np.asarray(st["diverged"]) == 0
    diverged = ~alive
    h = P.dt
    n_steps = int(P.total.max()) if n else 0
    if max_steps is not None:
        n_steps = min(n_steps, int(max_steps))
    start = time.perf_counter()
    for k in range(n_steps + 1):
        t = float(k) * h
        ex0 = excitation(P, t, 1)
        a1, force, torque2, d, flags = accel(P, q, v, ex0)
        if k > 0:
            # the kernel's runaway test of the previous step, on delta at this step start
            did = alive & (k <= P.total)
            fin = np.isfinite(q).all(axis=1) & np.isfinite(v).all(axis=1)
            size = np.max(np.abs(q[:, [0, 1, 3, 4]]), axis=1)
            div = did & (~fin | (np.abs(d) > P.div_limit) | (size > P.div_limit))
            if div.any():
                diverged |= div
                alive &= ~div
        act = alive & (k < P.total)
        if k == n_steps or not act.any():
            break
        all_act = bool(act.all())
        if k == 0:
            prev_flags = np.where(act, flags, prev_flags)  # the initial contact: no entry
        # streaming 4th-order high-pass of the mesh force
        fx = force.astype(np.float64)
        y1 = P.h_b0 * fx + z1a
        nz1a = P.h_b1 * fx - P.h_a1 * y1 + z2a
        nz2a = P.h_b2 * fx - P.h_a2 * y1
        y2 = P.h_c0 * y1 + z1b
        nz1b = P.h_c1 * y1 - P.h_d1 * y2 + z2b
        nz2b = P.h_c2 * y1 - P.h_d2 * y2
        if all_act:
            z1a, z2a, z1b, z2b = nz1a, nz2a, nz1b, nz2b
        else:
            z1a, z2a = np.where(act, nz1a, z1a), np.where(act, nz2a, z2a)
            z1b, z2b = np.where(act, nz1b, z1b), np.where(act, nz2b, z2b)
        # streaming 4th-order low-pass of the gear's vibratory speed (observers.lowpass)
        wx = v[:, 5].astype(np.float64)
        u1 = P.l_b0 * wx + lz[0]
        nlz = [
            P.l_b1 * wx - P.l_a1 * u1 + lz[1],
            P.l_b2 * wx - P.l_a2 * u1,
        ]
        u2 = P.l_c0 * u1 + lz[2]
        nlz += [P.l_c1 * u1 - P.l_d1 * u2 + lz[3], P.l_c2 * u1 - P.l_d2 * u2]
        lz = nlz if all_act else [np.where(act, a, b) for a, b in zip(nlz, lz, strict=True)]
        rec = act & (k >= P.warmup)
        if rec.any():
            sig = step_signals(q, v, a1, fx, torque2, d, flags, prev_flags, ex0[3], y2, u2)
            accumulate(acc, sig, rec, _STEP_GROUPS)
        prev_flags = np.where(act, flags, prev_flags)
        qn, vn, crossed = rk4_step(P, q, v, a1, flags, t, h, -1, float(k + 1) * h)
        redo = act & crossed & (P.substeps > 1)
        if redo.any():
            for ns in np.unique(P.substeps[redo]):
                idx = np.flatnonzero(redo & (P.substeps == ns))
                qn[idx], vn[idx] = _substeps(P.take(idx), q[idx], v[idx], t[idx], h[idx], int(ns))
        if all_act:
            q, v = qn, vn
        else:
            q = np.where(act[:, None], qn, q)
            v = np.where(act[:, None], vn, v)
        step += act
    wall = time.perf_counter() - start
    st["q"], st["v"] = q, v
    st["step"] = step
    st["flags"] = prev_flags
    st["diverged"] = diverged.astype(st["diverged"].dtype)
    st["hp"] = np.stack([z1a, z2a, z1b, z2b], axis=1)
    st["lp"] = np.stack(lz, axis=1)
    st["acc"] = acc
    return finish(prep, st, wall)


def step_signals(q, v, a1, force, torque2, d, flags, prev_flags, bm, hf, lf) -> np.ndarray:
    """The signals of ``outputs.STEP_SIGNALS`` at a step start (stage-1 values; ``force`` and
    ``hf`` float64), [N, S] float64 in the table's order -- ``observers.step_signals``."""
    f64 = np.float64
    drive = (flags & FLAG_DRIVE) != 0
    back = (flags & FLAG_BACK) != 0
    s = {
        "one": np.ones(len(d)),
        "dte": d.astype(f64),
        "force": force,
        "in_drive": drive,
        "in_back": back,
        "in_gap": flags == 0,
        "interference": bm < 0.0,
        "enter_drive": drive & ((prev_flags & FLAG_DRIVE) == 0),
        "enter_back": back & ((prev_flags & FLAG_BACK) == 0),
        "omega_pinion": v[:, 2].astype(f64),
        "omega_gear": v[:, 5].astype(f64),
        "alpha_pinion": a1[:, 2].astype(f64),
        "alpha_gear": a1[:, 5].astype(f64),
        "torque_gear": torque2.astype(f64),
        "radial2_pinion": (q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1]).astype(f64),
        "radial2_gear": (q[:, 3] * q[:, 3] + q[:, 4] * q[:, 4]).astype(f64),
        "force_hf": hf,
        "omega_gear_lf": lf,
    }
    if len(s) != len(outputs.STEP_SIGNALS):
        raise RuntimeError("outputs.STEP_SIGNALS changed: update bench step_signals")
    return np.stack([np.asarray(s[x.name], dtype=f64) for x in outputs.STEP_SIGNALS], axis=1)


def accumulate(acc: np.ndarray, sig: np.ndarray, rec: np.ndarray, groups) -> None:
    """Apply the accumulators of ``groups`` (:func:`_op_groups`) to the signals ``sig`` [N, S],
    in place on ``acc`` [N, A], for the rows where ``rec``."""
    every = bool(rec.all())
    for op, ka, ks in groups:
        new = OPS[op](acc[:, ka], sig[:, ks])
        acc[:, ka] = new if every else np.where(rec[:, None], new, acc[:, ka])
