"""Warp kernel: the classic dimensionless single-DOF gear-pair model with backlash
(Kahraman & Singh 1990), the reduction of the 6-DOF model to delta, for bifurcation sweeps
and exact Lyapunov checks:

    x'' + 2 zeta x' + (1 + alpha cos(W tau)) g(x) = F_m + F_a W^2 cos(W tau),
    g(x) = max(x - 1, 0) + min(x + 1, 0)     (lengths in units of the half backlash b),

with tau = w_n t and W = w_mesh / w_n. One thread integrates one (zeta, F_m, F_a, alpha, W) by
RK4 (fixed steps per forcing period), strobes x once per period and carries two tangent vectors
with Gram-Schmidt renormalisation each period, so both Lyapunov exponents come out; their sum
is exactly -2 zeta (the trace of the Jacobian), a check on the machinery.
"""

import functools

import numpy as np
import warp as wp


@functools.cache
def build():
    """The float64 SDOF kernel (cached)."""
    f64 = wp.float64
    two_pi = f64(6.283185307179586)

    @wp.func
    def dead_zone(x: f64) -> f64:
        return wp.max(x - f64(1.0), f64(0.0)) + wp.min(x + f64(1.0), f64(0.0))

    @wp.func
    def slope(x: f64) -> f64:
        s = f64(0.0)
        if wp.abs(x) > f64(1.0):
            s = f64(1.0)
        return s

    @wp.func
    def rhs(x: f64, v: f64, tau: f64, zeta: f64, fm: f64, fa: f64, alpha: f64, w: f64) -> f64:
        c = wp.cos(w * tau)
        return fm + fa * w * w * c - f64(2.0) * zeta * v - (f64(1.0) + alpha * c) * dead_zone(x)

    @wp.func
    def jac(x: f64, tau: f64, alpha: f64, w: f64) -> f64:
        return -(f64(1.0) + alpha * wp.cos(w * tau)) * slope(x)

    @wp.func
    def tangent_step(dx: f64, dv: f64, j1: f64, j2: f64, j3: f64, j4: f64, zeta: f64, h: f64):
        """One RK4 step of the tangent equations d' = (dv, J dx - 2 zeta dv), with the
        Jacobians J at the state's four stages."""
        tz = f64(2.0) * zeta
        a1x = dv
        a1v = j1 * dx - tz * dv
        a2x = dv + f64(0.5) * h * a1v
        a2v = j2 * (dx + f64(0.5) * h * a1x) - tz * a2x
        a3x = dv + f64(0.5) * h * a2v
        a3v = j3 * (dx + f64(0.5) * h * a2x) - tz * a3x
        a4x = dv + h * a3v
        a4v = j4 * (dx + h * a3x) - tz * a4x
        return (
            dx + h / f64(6.0) * (a1x + f64(2.0) * (a2x + a3x) + a4x),
            dv + h / f64(6.0) * (a1v + f64(2.0) * (a2v + a3v) + a4v),
        )

    @wp.kernel(enable_backward=False, module="unique")
    def sweep(
        par: wp.array2d(dtype=f64),  # [N, 5]: zeta, F_m, F_a, alpha, W
        steps_per_period: int,
        warmup: int,
        record: int,
        strobe: wp.array2d(dtype=f64),  # [N, record]: x at the start of each recorded period
        lyap: wp.array2d(dtype=f64),  # [N, 2]: sums of log growth (first, second exponent)
        extent: wp.array2d(dtype=f64),  # [N, 3]: min x, max x, fraction in contact
    ):
        i = wp.tid()
        zeta = par[i, 0]
        fm = par[i, 1]
        fa = par[i, 2]
        alpha = par[i, 3]
        w = par[i, 4]
        h = two_pi / w / f64(steps_per_period)
        x = fm  # static deflection side of the gap
        v = f64(0.0)
        # two tangent vectors (dx, dv)
        ax = f64(1.0)
        av = f64(0.0)
        bx = f64(0.0)
        bv = f64(1.0)
        s1 = f64(0.0)
        s2 = f64(0.0)
        xmin = f64(1e300)
        xmax = f64(-1e300)
        contact = f64(0.0)
        for per in range(warmup + record):
            if per >= warmup:
                strobe[i, per - warmup] = x
            for j in range(steps_per_period):
                tau = (f64(per * steps_per_period + j)) * h
                th = tau + f64(0.5) * h
                te = tau + h
                if per >= warmup:
                    xmin = wp.min(xmin, x)
                    xmax = wp.max(xmax, x)
                    if wp.abs(x) > f64(1.0):
                        contact += f64(1.0)
                k1x = v
                k1v = rhs(x, v, tau, zeta, fm, fa, alpha, w)
                x2 = x + f64(0.5) * h * k1x
                v2 = v + f64(0.5) * h * k1v
                k2x = v2
                k2v = rhs(x2, v2, th, zeta, fm, fa, alpha, w)
                x3 = x + f64(0.5) * h * k2x
                v3 = v + f64(0.5) * h * k2v
                k3x = v3
                k3v = rhs(x3, v3, th, zeta, fm, fa, alpha, w)
                x4 = x + h * k3x
                v4 = v + h * k3v
                k4x = v4
                k4v = rhs(x4, v4, te, zeta, fm, fa, alpha, w)
                # tangent vectors with the same stages: d' = (dv, J dx - 2 zeta dv)
                j1 = jac(x, tau, alpha, w)
                j2 = jac(x2, th, alpha, w)
                j3 = jac(x3, th, alpha, w)
                j4 = jac(x4, te, alpha, w)
                ax, av = tangent_step(ax, av, j1, j2, j3, j4, zeta, h)
                bx, bv = tangent_step(bx, bv, j1, j2, j3, j4, zeta, h)
                x = x + h / f64(6.0) * (k1x + f64(2.0) * (k2x + k3x) + k4x)
                v = v + h / f64(6.0) * (k1v + f64(2.0) * (k2v + k3v) + k4v)
            # Gram-Schmidt once per period
            na = wp.sqrt(ax * ax + av * av)
            ax = ax / na
            av = av / na
            dot = bx * ax + bv * av
            bx = bx - dot * ax
            bv = bv - dot * av
            nb = wp.sqrt(bx * bx + bv * bv)
            bx = bx / nb
            bv = bv / nb
            if per >= warmup:
                s1 += wp.log(na)
                s2 += wp.log(nb)
        lyap[i, 0] = s1
        lyap[i, 1] = s2
        n = f64(record * steps_per_period)
        extent[i, 0] = xmin
        extent[i, 1] = xmax
        extent[i, 2] = contact / n

    return sweep


def run_sdof(
    *,
    zeta: np.ndarray,
    mean_force: np.ndarray,
    alternating_force: np.ndarray,
    stiffness_variation: np.ndarray,
    frequency_ratio: np.ndarray,
    steps_per_period: int = 256,
    warmup_periods: int = 300,
    record_periods: int = 64,
    device: str = "cpu",
) -> dict[str, np.ndarray]:
    """Integrate N dimensionless SDOF instances (arrays broadcast to N).

    Returns ``strobe`` [N, record] (x once per forcing period, units of b), ``lle1`` and
    ``lle2`` (both Lyapunov exponents per unit dimensionless time, lle1 >= lle2 on average),
    ``x_min``, ``x_max`` and ``frac_contact``.
    """
    par = np.stack(
        np.broadcast_arrays(
            zeta, mean_force, alternating_force, stiffness_variation, frequency_ratio
        ),
        axis=-1,
    ).astype(np.float64)
    n = par.shape[0]
    kernel = build()
    strobe = wp.zeros((n, record_periods), dtype=wp.float64, device=device)
    lyap = wp.zeros((n, 2), dtype=wp.float64, device=device)
    extent = wp.zeros((n, 3), dtype=wp.float64, device=device)
    wp.launch(
        kernel,
        dim=n,
        inputs=[
            wp.array(par, dtype=wp.float64, device=device),
            steps_per_period,
            warmup_periods,
            record_periods,
            strobe,
            lyap,
            extent,
        ],
        device=device,
    )
    period = 2.0 * np.pi / par[:, 4]
    ly = lyap.numpy() / (record_periods * period)[:, None]
    ext = extent.numpy()
    return {
        "strobe": strobe.numpy(),
        "lle1": ly[:, 0],
        "lle2": ly[:, 1],
        "x_min": ext[:, 0],
        "x_max": ext[:, 1],
        "frac_contact": ext[:, 2],
    }
