"""Observers of a running instance: the streaming high-pass filter of the mesh force, the
Poincare strobe, the signals and accumulator updates of :mod:`gearsweep.kernels.outputs`
(code generated from its table with ``wp.static``) and the decimated time histories.
"""

import functools
import zlib
from types import SimpleNamespace

import warp as wp

from gearsweep.kernels import outputs, structs
from gearsweep.kernels.structs import FLAG_BACK, FLAG_DRIVE

#: Accumulator ops of outputs.Accumulator, as the compile-time codes of :func:`apply_op`.
OP_CODES = {"sum": 0, "sq": 1, "min": 2, "max": 3, "peak": 4, "quad": 5}


@wp.func
def apply_op(op: int, a: wp.float64, x: wp.float64) -> wp.float64:
    """Accumulator ``a`` updated by observation ``x``; ``op`` is a compile-time constant, so
    the branches fold away."""
    if op == 0:
        return a + x
    if op == 1:
        return a + x * x
    if op == 2:
        return wp.min(a, x)
    if op == 3:
        return wp.max(a, x)
    if op == 4:
        return wp.max(a, wp.abs(x))
    x2 = x * x
    return a + x2 * x2


def _program(when: str, signals: tuple[outputs.Signal, ...]) -> tuple[list, list, list]:
    """(accumulator index, op code, signal index) of every accumulator updated ``when``."""
    index = {s.name: k for k, s in enumerate(signals)}
    rows = [(k, a) for k, a in enumerate(outputs.ACCUMULATORS) if a.when == when]
    return (
        [k for k, _ in rows],
        [OP_CODES[a.op] for _, a in rows],
        [index[a.signal] for _, a in rows],
    )


@functools.cache
def build(precision: str) -> SimpleNamespace:
    """Device functions of this part for ``precision`` (cached)."""
    t = structs.build(precision)
    real, f64, vec6, vecA, Params, Exc = t.real, t.f64, t.vec6, t.vecA, t.Params, t.Exc
    vecS = wp.types.vector(length=len(outputs.STEP_SIGNALS), dtype=f64)
    vecP = wp.types.vector(length=len(outputs.PERIOD_SIGNALS), dtype=f64)
    s_acc, s_op, s_sig = _program("step", outputs.STEP_SIGNALS)
    u_acc, u_op, u_sig = _program("startup", outputs.STEP_SIGNALS)
    p_acc, p_op, p_sig = _program("period", outputs.PERIOD_SIGNALS)
    # Warp's kernel cache key does not see wp.static() values inside unrolled loops: a digest of
    # the generated program, read once below, makes every change of the outputs table recompile
    program = zlib.crc32(
        repr((s_acc, s_op, s_sig, u_acc, u_op, u_sig, p_acc, p_op, p_sig)).encode()
    )

    @wp.func
    def biquads(
        x: f64,
        z: wp.vec4d,
        b0: f64,
        b1: f64,
        b2: f64,
        a1: f64,
        a2: f64,
        c0: f64,
        c1: f64,
        c2: f64,
        d1: f64,
        d2: f64,
    ):
        """One sample of two cascaded biquads (transposed direct form II; numerators b, c,
        denominators 1, a and 1, d); ``z`` holds the delay lines. Returns the output and the
        new delays."""
        y1 = b0 * x + z[0]
        z0 = b1 * x - a1 * y1 + z[1]
        z1 = b2 * x - a2 * y1
        y2 = c0 * y1 + z[2]
        z2 = c1 * y1 - d1 * y2 + z[3]
        z3 = c2 * y1 - d2 * y2
        return y2, wp.vec4d(z0, z1, z2, z3)

    @wp.func
    def highpass(fx: f64, z: wp.vec4d, p: Params):
        """One sample of the 4th-order Butterworth high-pass of the mesh force [N]."""
        return biquads(
            fx, z, p.h_b0, p.h_b1, p.h_b2, p.h_a1, p.h_a2, p.h_c0, p.h_c1, p.h_c2, p.h_d1, p.h_d2
        )

    @wp.func
    def lowpass(x: f64, z: wp.vec4d, p: Params):
        """One sample of the 4th-order Butterworth low-pass of the gear's vibratory speed
        [rad/s]."""
        return biquads(
            x, z, p.l_b0, p.l_b1, p.l_b2, p.l_a1, p.l_a2, p.l_c0, p.l_c1, p.l_c2, p.l_d1, p.l_d2
        )

    @wp.func
    def indicator(c: bool) -> f64:
        if c:
            return f64(1.0)
        return f64(0.0)

    @wp.func
    def step_signals(
        q: vec6,
        v: vec6,
        a1: vec6,
        force: real,
        torque2: real,
        d: real,
        flags: int,
        prev_flags: int,
        ex: Exc,
        hf: f64,
        lf: f64,
    ) -> vecS:
        """The signals of ``outputs.STEP_SIGNALS``, in its order."""
        drive = (flags & FLAG_DRIVE) != 0
        back = (flags & FLAG_BACK) != 0
        return vecS(
            f64(1.0),
            f64(d),
            f64(force),
            indicator(drive),
            indicator(back),
            indicator(flags == 0),
            indicator(ex.bm < real(0.0)),
            indicator(drive and (prev_flags & FLAG_DRIVE) == 0),
            indicator(back and (prev_flags & FLAG_BACK) == 0),
            f64(v[2]),
            f64(v[5]),
            f64(a1[2]),
            f64(a1[5]),
            f64(torque2),
            f64(q[0] * q[0] + q[1] * q[1]),
            f64(q[3] * q[3] + q[4] * q[4]),
            hf,
            lf,
        )

    @wp.func
    def accumulate_step(acc: vecA, s: vecS) -> vecA:
        """Apply every per-step accumulator of the outputs table to the signals ``s``."""
        _table = wp.static(program)  # noqa: F841 (cache key, see above)
        out = acc
        for j in range(wp.static(len(s_acc))):
            k = wp.static(s_acc[j])
            out[k] = apply_op(wp.static(s_op[j]), acc[k], s[wp.static(s_sig[j])])
        return out

    @wp.func
    def accumulate_startup(acc: vecA, s: vecS) -> vecA:
        """Apply every start-up accumulator of the outputs table to the signals ``s``."""
        out = acc
        for j in range(wp.static(len(u_acc))):
            k = wp.static(u_acc[j])
            out[k] = apply_op(wp.static(u_op[j]), acc[k], s[wp.static(u_sig[j])])
        return out

    @wp.func
    def accumulate_period(acc: vecA, log_growth: f64) -> vecA:
        """Apply every per-period accumulator of the outputs table."""
        s = vecP(f64(1.0), log_growth)
        out = acc
        for j in range(wp.static(len(p_acc))):
            k = wp.static(p_acc[j])
            out[k] = apply_op(wp.static(p_op[j]), acc[k], s[wp.static(p_sig[j])])
        return out

    @wp.func
    def write_history(
        history: wp.array3d(dtype=real),
        row: int,
        r: int,
        tk: f64,
        ex: Exc,
        v: vec6,
        a1: vec6,
        force: real,
        torque2: real,
        d: real,
        p: Params,
    ):
        """Store the channels of ``outputs.HISTORY`` in history ``row`` at recorded step ``r``
        (every ``p.hist_stride``-th step, while the row has room)."""
        if r % p.hist_stride == 0:
            j = r // p.hist_stride
            if j < history.shape[1]:
                s = row
                history[s, j, 0] = real(tk)
                history[s, j, 1] = real(ex.dphi1) + v[2]
                history[s, j, 2] = real(ex.dphi1 * p.z_ratio) + v[5]
                history[s, j, 3] = ex.ddphi1 + a1[2]
                history[s, j, 4] = ex.ddphi1 * real(p.z_ratio) + a1[5]
                history[s, j, 5] = force
                history[s, j, 6] = torque2
                history[s, j, 7] = d
                history[s, j, 8] = ex.bm

    return SimpleNamespace(
        highpass=highpass,
        lowpass=lowpass,
        accumulate_startup=accumulate_startup,
        step_signals=step_signals,
        accumulate_step=accumulate_step,
        accumulate_period=accumulate_period,
        write_history=write_history,
    )
