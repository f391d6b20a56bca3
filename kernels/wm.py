"""Weierstrass-Mandelbrot (W-M) flank roughness and the fractal backlash b_m(t).

Z_i(x) = A_i sum_{n=n_min}^{n_max} gamma^{-(2-D_i) n} cos(2 pi gamma^n x / L + phi_{i,n}),
b_m = b_0 - Z_1 - Z_2, with x the rolling position within the sample length L.
"""

from __future__ import annotations

import numpy as np

from gearsweep.kernels import rng

#: Amplitude conventions (MODEL.md section 4).
AMPLITUDE_CONVENTIONS = ("seed", "mb", "rms")
PHASE_MODES = ("zero", "random")


def term_indices(n_min: np.ndarray, n_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-instance W-M term numbers, padded: ``(n [N, T], valid [N, T])``, T = max count."""
    n_min = np.asarray(n_min, dtype=np.int64)
    n_max = np.asarray(n_max, dtype=np.int64)
    width = int(np.max(n_max - n_min)) + 1
    n = n_min[:, None] + np.arange(width)[None, :]
    return n, n <= n_max[:, None]


def amplitude(
    convention: np.ndarray,
    *,
    D: np.ndarray,
    G: np.ndarray,
    roughness_rms: np.ndarray,
    gamma: np.ndarray,
    sample_length: np.ndarray,
    n: np.ndarray,
    valid: np.ndarray,
) -> np.ndarray:
    """Prefactor A_i [m] of one gear's W-M sum for each instance (shape [N]).

    ``convention`` holds strings from ``AMPLITUDE_CONVENTIONS``: ``seed`` A = G^(D-1) (G in
    metres, the paper's letter), ``mb`` A = G^(D-1) L^(2-D) (Majumdar-Bhushan), ``rms``
    A = R_q / sqrt(sum_n gamma^(-2(2-D)n) / 2) so that the RMS of Z over x is R_q.
    """
    conv = np.asarray(convention)
    seed = G ** (D - 1.0)
    mb = seed * sample_length ** (2.0 - D)
    weights = np.where(valid, gamma[:, None] ** (-2.0 * (2.0 - D[:, None]) * n), 0.0)
    rms = roughness_rms / np.sqrt(0.5 * weights.sum(axis=1))
    return np.select([conv == "seed", conv == "mb"], [seed, mb], rms)


def phases(
    mode: np.ndarray, *, seed: np.ndarray, instance: np.ndarray, stream: int, n: np.ndarray
) -> np.ndarray:
    """W-M phases [rad], shape [N, T]: 0 for ``zero``, U[0, 2 pi) keyed by (seed, instance, n);
    ``instance`` holds the ids that key the draws (instance ids, or a study's replicate numbers
    under common random numbers)."""
    out = np.zeros(n.shape)
    rand = np.asarray(mode) == "random"
    for s in np.unique(np.asarray(seed)[rand]):
        rows = rand & (np.asarray(seed) == s)
        out[rows] = 2.0 * np.pi * rng.uniform(int(s), instance[rows, None], stream, n[rows])
    return out


def combined_coefficients(
    *,
    amp_pinion: np.ndarray,
    amp_gear: np.ndarray,
    D_pinion: np.ndarray,
    D_gear: np.ndarray,
    gamma: np.ndarray,
    n: np.ndarray,
    valid: np.ndarray,
    phase_pinion: np.ndarray,
    phase_gear: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge both gears' terms: Z_1 + Z_2 = sum_n C_n cos(w_n f) - S_n sin(w_n f).

    ``f = x / L`` in [0, 1); returns ``(w [rad], C [m], S [m])``, each [N, T], with w_n =
    2 pi gamma^n. Padded terms get zero amplitude. One sine/cosine pair per term and time then
    serves both gears.
    """
    g = gamma[:, None]
    a1 = np.where(valid, amp_pinion[:, None] * g ** (-(2.0 - D_pinion[:, None]) * n), 0.0)
    a2 = np.where(valid, amp_gear[:, None] * g ** (-(2.0 - D_gear[:, None]) * n), 0.0)
    c = a1 * np.cos(phase_pinion) + a2 * np.cos(phase_gear)
    s = a1 * np.sin(phase_pinion) + a2 * np.sin(phase_gear)
    return 2.0 * np.pi * g**n, c, s


def mean_roughness(w: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Exact mean of Z_1 + Z_2 over one sample length, f in [0, 1) [m] (shape [N])."""
    mean_cos = np.sin(w) / w
    mean_sin = (1.0 - np.cos(w)) / w
    return np.sum(c * mean_cos - s * mean_sin, axis=1)
