"""Regime indicators per instance: Poincare period, distinct strobe points, largest Lyapunov
exponent, impact class (Kahraman & Singh) and the combined ``regime`` label. Pure NumPy.

Rules (docs/model.md):
- period p: smallest p in 1..K/2 with max_j dist(s_j, s_{j-p}) <= tol over the last K strobe
  points s = (delta, delta_dot) taken once per mesh period; dist = max(|d delta| / S,
  |d delta_dot| / (S w_m)), S = dte_max - dte_min (floored at 1e-15 m), w_m the mesh angular
  frequency. 0 = no period found (quasi-periodic, chaotic or not settled).
- impact class from the contact fractions: NC (never in contact, frac_gap = 1), NI (no
  impact: drive flank always in contact), SSI (single-sided: separations, no back contact),
  DSI (double-sided: back-flank contact).
- regime: ``diverged``; ``periodic-<class>`` for p = 1; ``subharmonic`` for p >= 2;
  ``chaotic`` for p = 0 with a largest Lyapunov exponent above CHAOS_TOL per mesh period;
  ``aperiodic`` for p = 0 otherwise (including runs without the exponent).
"""

from __future__ import annotations

import numpy as np

#: Largest Lyapunov exponent per mesh period above which a non-periodic orbit is "chaotic".
CHAOS_TOL = 0.01
IMPACT_CLASSES = ("NC", "NI", "SSI", "DSI")
REGIMES = (
    "periodic-NC",
    "periodic-NI",
    "periodic-SSI",
    "periodic-DSI",
    "subharmonic",
    "chaotic",
    "aperiodic",
    "diverged",
)


def ordered_strobes(strobe: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Ring buffer [N, K, 2] -> chronological [N, K, 2], NaN where fewer than K were taken."""
    n, k, _ = strobe.shape
    count = np.asarray(count, dtype=np.int64)
    j = np.arange(k)[None, :]
    start = np.where(count > k, count % k, 0)[:, None]
    idx = (start + j) % k
    out = np.take_along_axis(strobe, idx[:, :, None], axis=1).astype(float)
    out[j.repeat(n, 0) >= count[:, None]] = np.nan
    return out


def _scaled(points: np.ndarray, scale: np.ndarray, w_mesh: np.ndarray) -> np.ndarray:
    s = np.maximum(scale, 1e-15)[:, None]
    return np.stack([points[..., 0] / s, points[..., 1] / (s * w_mesh[:, None])], axis=-1)


def poincare_period(
    points: np.ndarray, *, scale: np.ndarray, w_mesh: np.ndarray, tol: np.ndarray | float
) -> np.ndarray:
    """Smallest period p (1..K/2) of chronological strobe points [N, K, 2]; 0 if none."""
    x = _scaled(points, scale, w_mesh)
    n, k, _ = x.shape
    tol = np.broadcast_to(np.asarray(tol, dtype=float), (n,))
    period = np.zeros(n, dtype=np.int64)
    for p in range(1, k // 2 + 1):
        diff = np.abs(x[:, p:] - x[:, :-p]).max(axis=2)
        ok = np.all(np.isnan(diff) | (diff <= tol[:, None]), axis=1)
        ok &= np.isfinite(diff).sum(axis=1) >= p  # at least one full repeat observed
        period = np.where((period == 0) & ok, p, period)
    return period


def distinct_points(
    points: np.ndarray, *, scale: np.ndarray, w_mesh: np.ndarray, tol: np.ndarray | float
) -> np.ndarray:
    """Number of strobe points that differ by more than ``tol`` (greedy clustering)."""
    x = _scaled(points, scale, w_mesh)
    tol = np.broadcast_to(np.asarray(tol, dtype=float), (x.shape[0],))
    out = np.zeros(x.shape[0], dtype=np.int64)
    for i in range(x.shape[0]):
        pts = x[i][np.all(np.isfinite(x[i]), axis=1)]
        centres: list[np.ndarray] = []
        for pt in pts:
            if not any(np.abs(pt - c).max() <= tol[i] for c in centres):
                centres.append(pt)
        out[i] = len(centres)
    return out


def impact_class(frac_drive, frac_back, frac_gap) -> np.ndarray:
    """Kahraman & Singh impact class per instance (NC / NI / SSI / DSI)."""
    frac_drive, frac_back, frac_gap = (
        np.asarray(a, float) for a in (frac_drive, frac_back, frac_gap)
    )
    return np.select(
        [frac_back > 0, frac_gap >= 1.0, frac_gap > 0, frac_drive > 0],
        ["DSI", "NC", "SSI", "NI"],
        "NC",
    ).astype(object)


def regime_label(diverged, period, lle_per_period, cls) -> np.ndarray:
    """Combined regime label (see the module docstring)."""
    lle = np.nan_to_num(np.asarray(lle_per_period, float), nan=-np.inf)
    cls = np.asarray(cls, dtype=object)
    periodic = np.array([f"periodic-{c}" for c in cls], dtype=object)
    return np.select(
        [np.asarray(diverged, bool), period == 1, period >= 2, lle > CHAOS_TOL],
        ["diverged", periodic, "subharmonic", "chaotic"],
        "aperiodic",
    ).astype(object)


def indicators(
    stats: dict[str, np.ndarray],
    strobe: np.ndarray,
    strobe_count: np.ndarray,
    per_period: np.ndarray,
    *,
    mesh_frequency: np.ndarray,
    tol: np.ndarray,
) -> dict[str, np.ndarray]:
    """All regime columns for one ensemble from the statistics, the strobe ring buffer
    [N, K, 2] with the number of points taken, and the largest Lyapunov exponent per mesh
    period (NaN where it was not computed)."""
    points = ordered_strobes(strobe, strobe_count)
    scale = stats["dte_max"] - stats["dte_min"]
    w_mesh = 2.0 * np.pi * mesh_frequency
    cls = impact_class(stats["frac_drive"], stats["frac_back"], stats["frac_gap"])
    period = poincare_period(points, scale=scale, w_mesh=w_mesh, tol=tol)
    diverged = stats["diverged"]
    period[diverged] = 0
    return {
        "poincare_period": period,
        "poincare_distinct": distinct_points(points, scale=scale, w_mesh=w_mesh, tol=tol),
        "lle": per_period * mesh_frequency,
        "lle_per_period": per_period,
        "impact_class": np.where(diverged, "diverged", cls).astype(object),
        "regime": regime_label(diverged, period, per_period, cls),
    }
