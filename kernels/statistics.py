"""Per-instance statistics from the kernel's streaming accumulators (pure NumPy)."""

from __future__ import annotations

import numpy as np

#: Statistic names with units and meaning, in output order.
STATISTICS: dict[str, str] = {
    "dte_mean": "[m] mean dynamic transmission error delta",
    "dte_rms": "[m] RMS of delta, sqrt(mean(delta^2))",
    "dte_min": "[m] minimum of delta",
    "dte_max": "[m] maximum of delta",
    "force_mean": "[N] mean mesh force F_m",
    "force_std": "[N] standard deviation of F_m",
    "force_min": "[N] minimum of F_m",
    "force_max": "[N] maximum of F_m",
    "frac_drive": "[-] fraction of time in drive-flank contact (delta > b_m)",
    "frac_back": "[-] fraction of time in back-flank contact (-delta > b_m)",
    "frac_gap": "[-] fraction of time with neither flank in contact",
    "frac_interference": "[-] fraction of time with b_m < 0 (both flanks can touch)",
    "impacts_drive": "[1/period] drive-flank contact entries per mesh period",
    "impacts_back": "[1/period] back-flank contact entries per mesh period",
    "omega_pinion_std": "[rad/s] std of the pinion's vibratory angular velocity",
    "omega_pinion_p2p": "[rad/s] peak-to-peak of the pinion's vibratory angular velocity",
    "omega_pinion_rel": "[-] omega_pinion_std / nominal pinion speed",
    "omega_gear_std": "[rad/s] std of the gear's vibratory angular velocity",
    "omega_gear_p2p": "[rad/s] peak-to-peak of the gear's vibratory angular velocity",
    "omega_gear_rel": "[-] omega_gear_std / nominal gear speed",
    "accel_pinion_rms": "[rad/s^2] RMS of the pinion's vibratory angular acceleration",
    "accel_pinion_peak": "[rad/s^2] peak |vibratory angular acceleration| of the pinion",
    "accel_gear_rms": "[rad/s^2] RMS of the gear's vibratory angular acceleration",
    "accel_gear_peak": "[rad/s^2] peak |vibratory angular acceleration| of the gear",
    "torque_gear_std": "[N m] std of the mesh torque on the driven gear",
    "bearing_pinion_rms": "[m] RMS radial bearing displacement of the pinion",
    "bearing_gear_rms": "[m] RMS radial bearing displacement of the gear",
    "force_hf_rms": "[N] RMS of F_m above hf_cutoff_orders x mesh frequency (4th-order "
    "Butterworth high-pass)",
    "force_hf_ratio": "[-] force_hf_rms / force_std (0 where force_std = 0)",
    "diverged": "[bool] state became non-finite or exceeded divergence_limit; stats are NaN",
    "poincare_period": "[periods] period of the mesh-period Poincare section (0: none found)",
    "poincare_distinct": "[-] distinct points among the last poincare_points strobe points",
    "lle": "[1/s] largest Lyapunov exponent (NaN unless lyapunov = on)",
    "lle_per_period": "[1/period] largest Lyapunov exponent times the mesh period",
    "impact_class": "[label] NC, NI, SSI or DSI (Kahraman & Singh; NC: never in contact)",
    "regime": "[label] periodic-NC/NI/SSI/DSI, subharmonic, chaotic, aperiodic or diverged",
}


def _std(s: np.ndarray, sq: np.ndarray, n: np.ndarray) -> np.ndarray:
    mean = s / n
    return np.sqrt(np.maximum(sq / n - mean * mean, 0.0))


def finalize(
    state: np.ndarray,
    *,
    steps_per_period: np.ndarray,
    omega_pinion: np.ndarray,
    omega_gear: np.ndarray,
) -> dict[str, np.ndarray]:
    """Statistics (see :data:`STATISTICS`) from a structured ``State`` array after the run."""
    s = state
    with np.errstate(invalid="ignore", divide="ignore"):
        n = s["n_rec"]
        f_std = _std(s["f_sum"], s["f_sq"], n)
        hf = np.sqrt(s["hf_sq"] / n)
        w1 = _std(s["w1_sum"], s["w1_sq"], n)
        w2 = _std(s["w2_sum"], s["w2_sq"], n)
        out = {
            "dte_mean": s["d_sum"] / n,
            "dte_rms": np.sqrt(s["d_sq"] / n),
            "dte_min": s["d_min"],
            "dte_max": s["d_max"],
            "force_mean": s["f_sum"] / n,
            "force_std": f_std,
            "force_min": s["f_min"],
            "force_max": s["f_max"],
            "frac_drive": s["n_drive"] / n,
            "frac_back": s["n_back"] / n,
            "frac_gap": s["n_gap"] / n,
            "frac_interference": s["n_interf"] / n,
            "impacts_drive": s["imp_drive"] / (n / steps_per_period),
            "impacts_back": s["imp_back"] / (n / steps_per_period),
            "omega_pinion_std": w1,
            "omega_pinion_p2p": s["w1_max"] - s["w1_min"],
            "omega_pinion_rel": w1 / omega_pinion,
            "omega_gear_std": w2,
            "omega_gear_p2p": s["w2_max"] - s["w2_min"],
            "omega_gear_rel": w2 / omega_gear,
            "accel_pinion_rms": np.sqrt(s["a1_sq"] / n),
            "accel_pinion_peak": s["a1_pk"],
            "accel_gear_rms": np.sqrt(s["a2_sq"] / n),
            "accel_gear_peak": s["a2_pk"],
            "torque_gear_std": _std(s["t2_sum"], s["t2_sq"], n),
            "bearing_pinion_rms": np.sqrt(s["x1_sq"] / n),
            "bearing_gear_rms": np.sqrt(s["x2_sq"] / n),
            "force_hf_rms": hf,
            "force_hf_ratio": np.where(f_std > 0, hf / np.where(f_std > 0, f_std, 1.0), 0.0),
        }
    diverged = s["diverged"] != 0
    for v in out.values():
        v[diverged] = np.nan
    out["diverged"] = diverged
    return out
