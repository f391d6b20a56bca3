"""JAX peer of the Warp kernels (issue 24): what a Python user would pick instead -- the same
model as a ``jax.vmap`` over instances of a ``lax.fori_loop`` of fixed-step RK4, ``jax.jit``
compiled by XLA for the CPU, float64 or float32 (time and phases in float64, as in the kernel).

Scope, and what it leaves out against the Warp kernels (so that it does less work per step,
never more): steady speed, linear contact, no friction, no Lyapunov tangent (the rows with
``lyapunov = on`` have no JAX peer); plain RK4 on every step (no impact substeps: under
``vmap`` a ``lax.cond`` turns into a select that pays for both branches on every step, so a
user leaves them out); the W-M backlash from the kernel's merged coefficients, ``b_m = b_0 -
sum_n (C_n cos(w_n f) - S_n sin(w_n f))``, evaluated directly at each of the three
excitation times of a step (a cosine and a sine per term); three streaming statistics (the
mean and RMS of the dynamic transmission error and the largest |mesh force|), so the
compiled loop cannot drop the work; no runaway test.

:func:`validate` checks it against the Warp scalar kernel on a periodic case where no flank
ever touches (the plain defaults): the final state after the same steps from the same
initial state, and the RMS of the dynamic transmission error.

Optional: needs ``jax`` (``pip install jax``); :func:`available` says whether it is there.
``python -m gearsweep.bench.lanes --jax`` adds these rows to the lane table.
"""

from __future__ import annotations

import functools
import time

import numpy as np

from gearsweep.bench import numpy_rk4
from gearsweep.bench.common import cols as bench_cols
from gearsweep.kernels.structs import CONTACT_LINEAR

#: Params fields the JAX step reads (the kernel's names); the first group stays float64.
TIME_FIELDS = ("omega", "mesh_turns", "flank_turns", "dt")
REAL_FIELDS = (
    "R1",
    "R2",
    "spsi",
    "cpsi",
    "cb",
    "inv_m1",
    "inv_m2",
    "inv_I1",
    "inv_I2",
    "kx1",
    "ky1",
    "kx2",
    "ky2",
    "cx1",
    "cy1",
    "cx2",
    "cy2",
    "k_mean",
    "kappa",
    "phase_k",
    "e1",
    "phase_e",
    "c_m",
    "b0",
    "flank_rate",
    "T1",
    "T2",
    "k_in",
    "c_in",
)


def available() -> bool:
    """Whether JAX can be imported."""
    try:
        import jax  # noqa: F401
    except ImportError:
        return False
    return True


@functools.cache
def _jax():
    """(jax, jax.numpy, jax.lax) with 64-bit types enabled."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from jax import lax

    return jax, jnp, lax


def unsupported(params: np.ndarray) -> str | None:
    """Why the JAX peer cannot run these instances (Params rows), or None."""
    checks = (
        ((params["ramp_time"] > 0).any(), "a start-up ramp"),
        ((params["mu"] > 0).any(), "friction"),
        ((params["contact"] != CONTACT_LINEAR).any(), "Hertz contact"),
        ((params["lle"] != 0).any(), "the Lyapunov tangent"),
        (len(np.unique(params["n_terms"])) > 1, "instances with different W-M term counts"),
    )
    for bad, what in checks:
        if bad:
            return f"the JAX peer has no {what}"
    return None


@functools.cache
def _runner(precision: str):
    """The jitted ``run(p, wm_w, wm_c, wm_s, q0, v0, n_steps)`` of one precision: every
    instance's RK4 loop (vmapped), returning the final (q, v) and (sum dte, sum dte^2,
    max |F|) over the steps."""
    jax, jnp, lax = _jax()
    real = jnp.float32 if precision == "float32" else jnp.float64
    two_pi = 6.283185307179586
    tol = numpy_rk4.WRAP_TOL

    def frac(u, side):
        f = u - jnp.floor(u)
        at = jnp.abs(u - jnp.floor(u + 0.5)) < tol
        return jnp.where(at, 1.0 if side < 0 else 0.0, f)

    def excitation(p, w, c, s, t, side):
        phi = p["omega"] * t
        phm = (two_pi * frac(p["mesh_turns"] * phi, side)).astype(real)
        km = p["k_mean"] * (1.0 + p["kappa"] * jnp.cos(phm + p["phase_k"]))
        rate = (two_pi * p["mesh_turns"] * p["omega"]).astype(real)
        e = p["e1"] * jnp.sin(phm + p["phase_e"])
        edot = p["e1"] * jnp.cos(phm + p["phase_e"]) * rate
        ff = frac(p["flank_turns"] * phi, side).astype(real)
        cw, sw = jnp.cos(w * ff), jnp.sin(w * ff)
        bm = p["b0"] - jnp.sum(c * cw - s * sw)
        bmdot = jnp.sum(w * (c * sw + s * cw)) * p["flank_rate"] * p["omega"].astype(real)
        return km, e, edot, bm, bmdot

    def accel(p, q, v, ex):
        km, e, edot, bm, _ = ex
        d = p["R1"] * q[2] - p["R2"] * q[5] + (q[0] - q[3]) * p["spsi"]
        d = d + (q[1] - q[4]) * p["cpsi"] - e
        dd = p["R1"] * v[2] - p["R2"] * v[5] + (v[0] - v[3]) * p["spsi"]
        dd = dd + (v[1] - v[4]) * p["cpsi"] - edot
        touching = (d > bm) | (-d > bm)
        fp = jnp.maximum(d - bm, 0.0) + jnp.minimum(d + bm, 0.0)
        always = p["damp_contact_only"] == 0
        force = km * fp + jnp.where(always | touching, p["c_m"] * dd, 0.0)
        gx, gy = p["cb"] * p["spsi"], p["cb"] * p["cpsi"]
        a = jnp.stack(
            [
                (-force * gx - p["cx1"] * v[0] - p["kx1"] * q[0]) * p["inv_m1"],
                (-force * gy - p["cy1"] * v[1] - p["ky1"] * q[1]) * p["inv_m1"],
                (p["T1"] - p["R1"] * force * p["cb"] - p["k_in"] * q[2] - p["c_in"] * v[2])
                * p["inv_I1"],
                (force * gx - p["cx2"] * v[3] - p["kx2"] * q[3]) * p["inv_m2"],
                (force * gy - p["cy2"] * v[4] - p["ky2"] * q[4]) * p["inv_m2"],
                (p["R2"] * force * p["cb"] - p["T2"]) * p["inv_I2"],
            ]
        )
        return a, force, d

    def one(p, w, c, s, q0, v0, n_steps):
        h = p["dt"]
        hr = h.astype(real)

        def body(k, carry):
            q, v, s1, s2, fmax = carry
            t = k.astype(jnp.float64) * h
            a1, force, d = accel(p, q, v, excitation(p, w, c, s, t, 1))
            exh = excitation(p, w, c, s, t + 0.5 * h, 0)
            q2, v2 = q + 0.5 * hr * v, v + 0.5 * hr * a1
            a2, _, _ = accel(p, q2, v2, exh)
            q3, v3 = q + 0.5 * hr * v2, v + 0.5 * hr * a2
            a3, _, _ = accel(p, q3, v3, exh)
            q4, v4 = q + hr * v3, v + hr * a3
            ex1 = excitation(p, w, c, s, (k + 1).astype(jnp.float64) * h, -1)
            a4, _, _ = accel(p, q4, v4, ex1)
            qn = q + hr / 6.0 * (v + 2.0 * (v2 + v3) + v4)
            vn = v + hr / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)
            df = d.astype(jnp.float64)
            fa = jnp.abs(force).astype(jnp.float64)
            return qn, vn, s1 + df, s2 + df * df, jnp.maximum(fmax, fa)

        zero = jnp.zeros((), jnp.float64)
        return lax.fori_loop(0, n_steps, body, (q0, v0, zero, zero, zero))

    batched = jax.vmap(one, in_axes=(0, 0, 0, 0, 0, 0, None))
    return jax.jit(batched)


def inputs(cols: dict, instance: np.ndarray, precision: str) -> dict:
    """The JAX peer's arrays of these instances: the kernel's own Params rows, merged W-M
    coefficients and initial state (``numpy_rk4.prepare``), in the working precision."""
    prep = numpy_rk4.prepare(cols, instance, np.float32 if precision == "float32" else np.float64)
    params = prep.inputs.params
    why = unsupported(params)
    if why:
        raise ValueError(why)
    real = prep.real
    p = {k: np.asarray(params[k], np.float64) for k in TIME_FIELDS}
    p |= {k: np.asarray(params[k], real) for k in REAL_FIELDS}
    p["damp_contact_only"] = np.asarray(params["damp_contact_only"], np.int32)
    n_terms = int(params["n_terms"][0]) if len(params) else 0
    state = prep.inputs.state
    return {
        "p": p,
        "wm": tuple(
            np.ascontiguousarray(a[:, :n_terms], real) for a in (prep.wm_w, prep.wm_c, prep.wm_s)
        ),
        "q0": np.asarray(state["q"], real),
        "v0": np.asarray(state["v"], real),
        "spp": int(params["spp"][0]),
        "precision": precision,
    }


def run(arrays: dict, n_steps: int) -> tuple[dict, float]:
    """``n_steps`` steps of every instance: ({q, v, dte_mean, dte_rms, force_peak}, wall time
    [s] of the compiled loop, the first call's compilation included)."""
    fn = _runner(arrays["precision"])
    start = time.perf_counter()
    q, v, s1, s2, fmax = fn(arrays["p"], *arrays["wm"], arrays["q0"], arrays["v0"], n_steps)
    q.block_until_ready()
    wall = time.perf_counter() - start
    n = max(n_steps, 1)
    out = {
        "q": np.asarray(q),
        "v": np.asarray(v),
        "dte_mean": np.asarray(s1) / n,
        "dte_rms": np.sqrt(np.asarray(s2) / n),
        "force_peak": np.asarray(fmax),
    }
    return out, wall


def split(arrays: dict, parts: int) -> list[dict]:
    """The instances of ``arrays`` in ``parts`` contiguous chunks (one per thread)."""
    n = len(arrays["q0"])
    cuts = np.linspace(0, n, parts + 1).astype(int)
    return [
        {
            **arrays,
            "p": {k: v[a:b] for k, v in arrays["p"].items()},
            "wm": tuple(x[a:b] for x in arrays["wm"]),
            "q0": arrays["q0"][a:b],
            "v0": arrays["v0"][a:b],
        }
        for a, b in zip(cuts[:-1], cuts[1:], strict=True)
        if b > a
    ]


def run_threads(chunks: list[dict], n_steps: int) -> float:
    """Wall time [s] of ``n_steps`` steps of every chunk, each on its own thread (a compiled
    XLA call releases the GIL, as ``wp.launch`` does; the chunks of equal size share one
    compilation)."""
    from concurrent.futures import ThreadPoolExecutor

    start = time.perf_counter()
    with ThreadPoolExecutor(len(chunks)) as pool:
        list(pool.map(lambda c: run(c, n_steps), chunks))
    return time.perf_counter() - start


def validate(precision: str = "float64", *, n: int = 16, periods: int = 20) -> dict:
    """The JAX peer against the Warp scalar kernel on the plain defaults with random W-M phases
    (a periodic response; no flank touches, so the kernel's impact substeps never run): the
    largest relative difference of the final state (per component, over instances, against
    the largest |value|) and of the RMS dynamic transmission error after ``periods`` mesh
    periods from the same initial state."""
    from gearsweep.study.run import engine

    extra = {"wm_phases": "random", "kernel_variant": "scalar"}
    cols = bench_cols(n, periods, precision, extra)
    ids = np.arange(n)
    ref = engine.run_ensemble(cols, ids, threads=1)
    arrays = inputs(cols, ids, precision)
    got, _ = run(arrays, periods * arrays["spp"])
    worst = 0.0
    for name in ("q", "v"):
        a, b = got[name].astype(float), np.asarray(ref.state[name], float)
        scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
        worst = max(worst, float((np.abs(a - b).max(axis=0) / scale).max()))
    rms = np.asarray(ref.stats["dte_rms"], float)
    d_rms = float(np.abs(got["dte_rms"] - rms).max() / np.abs(rms).max())
    touched = int(np.asarray(ref.stats["frac_gap"], float).min() < 1.0)
    return {"precision": precision, "state": worst, "dte_rms": d_rms, "touched": touched}


__all__ = ["available", "inputs", "run", "run_threads", "split", "unsupported", "validate"]
