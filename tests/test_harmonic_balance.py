"""Validate the single-harmonic balance backlash model against direct time integration.

SDOF gear pair with backlash (Kahraman & Singh 1990), no mean load::

    m_e x'' + c x' + k f(x) = m_e e w^2 sin(w t),   f = dead zone of half-width b

Parameters: m_e = 8.23 kg, k = 1.145e9 N/m (w_n = sqrt(k/m_e) ~ 1.18e4 rad/s),
zeta = c / (2 sqrt(k m_e)) = 0.05, b = 5e-6 m, e = 1.1 b = 5.5e-6 m.

Why e/b = 1.1: in HB the softening of the resonance shift relative to the
damping bandwidth scales like 4 / (pi e/b), independent of zeta, so for
e/b >~ 1.3 (e.g. the 4 of e = 2e-5 m) there is no multi-valued region at all.
With e/b = 1.1 and zeta = 0.05 HB predicts a clear hysteresis window
0.8875 w_n < w < 0.9640 w_n below w_n, bounded by two folds: the
large-amplitude resonant branch (a ~ 9-10 b) coexists with a small,
barely-impacting branch (a ~ 1.2 b).  (A second, low-frequency three-solution
window 0.094-0.218 w_n, where the non-contact solution coexists with contact
ones, lies outside the scanned range.)
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from harmonic_balance import (
    describing_function,
    hb_amplitudes,
    hb_solutions,
    hb_stability,
    jump_frequencies,
)
from scipy.integrate import solve_ivp

M_E = 8.23  # kg
K = 1.145e9  # N/m
ZETA = 0.05
C = 2.0 * ZETA * math.sqrt(K * M_E)  # N s/m
B = 5e-6  # m, half backlash
E = 1.1 * B  # m, transmission-error amplitude
W_N = math.sqrt(K / M_E)  # rad/s
PARAMS = dict(m_e=M_E, c=C, k=K, b=B, e=E)

N_TRANSIENT = 200  # forcing periods discarded
N_MEASURE = 50  # forcing periods measured
SAMPLES_PER_PERIOD = 400

# Relative tolerance on |A_sim - a_HB| / a_HB.  Measured errors (sim - HB) / HB
# with the settings above (A_sim = (max - min) / 2 over the last 50 periods):
#   w/w_n = 0.60: +3.93 %   0.75: +1.82 %   0.85: +0.91 %   1.00: +1.47 %
#   1.10: +0.83 %   1.50: +0.27 % (started on the HB orbit, see below)
#   sweeps at 0.925: upward +0.50 % (upper branch), downward +3.56 % (lower)
# The single-harmonic amplitude always slightly underestimates the true peak
# (odd higher harmonics of the impacting waveform), most on the lower branch
# and far below resonance.  5 % covers the worst measured case (3.93 %).
REL_TOL = 0.05


def _rhs(w: float):
    """Right-hand side of the SDOF ODE, state y = (x [m], v [m/s])."""
    force = E * w * w  # acceleration amplitude [m/s^2]
    cm, km = C / M_E, K / M_E
    sin = math.sin

    def rhs(t: float, y: np.ndarray) -> tuple[float, float]:
        x, v = y[0], y[1]
        if x > B:
            f = x - B
        elif x < -B:
            f = x + B
        else:
            f = 0.0
        return (v, force * sin(w * t) - cm * v - km * f)

    return rhs


@cache
def simulate(
    ratio: float, y0: tuple[float, float] = (0.0, 0.0)
) -> tuple[float, float, tuple[float, float]]:
    """Integrate at w = ratio * w_n from y0 at t = 0.

    Returns (steady amplitude (max - min)/2 [m], spread of the once-per-period
    Poincare samples of x [m] (~0 for a period-1 orbit), final state).
    """
    w = ratio * W_N
    period = 2.0 * math.pi / w
    t_end = (N_TRANSIENT + N_MEASURE) * period
    t_eval = np.linspace(N_TRANSIENT * period, t_end, N_MEASURE * SAMPLES_PER_PERIOD + 1)
    sol = solve_ivp(
        _rhs(w),
        (0.0, t_end),
        y0,
        method="DOP853",
        rtol=1e-10,
        atol=[1e-12 * B, 1e-12 * B * W_N],
        t_eval=t_eval,
    )
    assert sol.success, sol.message
    x = sol.y[0]
    amplitude = 0.5 * (x.max() - x.min())
    poincare_spread = float(np.ptp(x[::SAMPLES_PER_PERIOD]))
    # restart time at 0 is consistent: t_end is an integer number of periods
    return amplitude, poincare_spread, (float(sol.y[0, -1]), float(sol.y[1, -1]))


def hb_initial_state(ratio: float, a: float) -> tuple[float, float]:
    """State (x, v) at t = 0 of the HB orbit x = a sin(w t - psi)."""
    w = ratio * W_N
    psi = math.atan2(C * w, K * describing_function(a, B) - M_E * w * w)
    return (-a * math.sin(psi), a * w * math.cos(psi))


def stable_branches(ratio: float) -> np.ndarray:
    amps, stable = hb_solutions(omega=ratio * W_N, **PARAMS)
    return amps[stable]


@pytest.fixture(scope="module")
def jumps() -> np.ndarray:
    grid = np.linspace(0.3, 1.5, 241) * W_N
    return jump_frequencies(omega_grid=grid, **PARAMS) / W_N


# --------------------------------------------------------------------------- HB unit checks


def test_describing_function_matches_fourier_integral() -> None:
    a = np.array([0.5, 1.0, 1.0001, 1.3, 2.0, 5.0, 50.0]) * B
    theta = np.linspace(0.0, 2.0 * np.pi, 200001)
    for ai, ni in zip(a, describing_function(a, B), strict=True):
        x = ai * np.sin(theta)
        f = np.maximum(x - B, 0.0) + np.minimum(x + B, 0.0)
        n_num = np.trapezoid(f * np.sin(theta), theta) / (np.pi * ai)
        assert ni == pytest.approx(n_num, abs=1e-8)
    assert describing_function(B, B) == 0.0
    assert describing_function(1e6 * B, B) == pytest.approx(1.0, abs=1e-5)


def test_hb_linear_limit_and_non_contact_solution() -> None:
    # Tiny backlash: the one solution is the linear FRF amplitude.
    w = 0.7 * W_N
    amps = hb_amplitudes(omega=w, m_e=M_E, c=C, k=K, b=1e-6 * E, e=E)
    linear = M_E * E * w**2 / math.hypot(K - M_E * w**2, C * w)
    assert amps.size == 1
    assert amps[0] == pytest.approx(linear, rel=1e-4)
    # Very low frequency: the non-contact (in-gap) solution is included.
    w = 0.05 * W_N
    amps = hb_amplitudes(omega=w, **PARAMS)
    a0 = M_E * E * w**2 / math.hypot(M_E * w**2, C * w)
    assert a0 <= B
    assert np.any(np.isclose(amps, a0, rtol=1e-12))
    assert np.all(np.diff(amps) > 0)


def test_solution_count_matches_jump_frequencies(jumps: np.ndarray) -> None:
    assert jumps.size == 2
    lo, hi = jumps
    assert 0.85 < lo < hi < 1.0  # hysteresis window below w_n
    assert lo == pytest.approx(0.8875, abs=5e-4)
    assert hi == pytest.approx(0.9640, abs=5e-4)
    d = 1e-4
    outside = [0.3, 0.6, lo * (1 - d), hi * (1 + d), 1.1, 1.5]
    inside = [lo * (1 + d), 0.5 * (lo + hi), hi * (1 - d)]
    for r in outside:
        amps = hb_amplitudes(omega=r * W_N, **PARAMS)
        assert amps.size == 1, r
        assert hb_stability(amps, omega=r * W_N, **PARAMS).all()
    for r in inside:
        amps, stable = hb_solutions(omega=r * W_N, **PARAMS)
        assert amps.size == 3, r
        assert stable.tolist() == [True, False, True], r  # middle branch unstable


# --------------------------------------------------------------------------- HB vs time integration

# From rest, w/w_n >= 1.2 settles on a coexisting *non*-period-1 impacting
# motion (Poincare spread 0.7-3.8 b at 1.2-2.0 w_n) that a single-harmonic
# balance cannot describe; there the run starts on the HB orbit instead and
# the test checks that this orbit is an attracting period-1 motion.
FIXED_CASES = [
    (0.60, "rest"),  # below resonance
    (0.75, "rest"),  # below resonance
    (0.85, "rest"),  # near resonance, large branch, just below the window
    (1.00, "rest"),  # near resonance, just above the window
    (1.10, "rest"),  # above resonance
    (1.50, "hb"),  # well above resonance
]


@pytest.mark.parametrize(("ratio", "start"), FIXED_CASES)
def test_steady_amplitude_matches_hb(ratio: float, start: str) -> None:
    branches = stable_branches(ratio)
    assert branches.size == 1
    a_hb = float(branches[0])
    y0 = (0.0, 0.0) if start == "rest" else hb_initial_state(ratio, a_hb)
    amp, spread, _ = simulate(ratio, y0)
    assert spread < 1e-4 * B  # period-1 steady state reached
    assert abs(amp - a_hb) / a_hb < REL_TOL


SWEEP_TARGET = 0.925  # inside the hysteresis window
UP_STEPS = (0.85, 0.90, SWEEP_TARGET)
DOWN_STEPS = (1.00, 0.97, 0.945, SWEEP_TARGET)


def _sweep(steps: tuple[float, ...]) -> float:
    """Amplitude at the last step; each step starts from the previous final state."""
    y: tuple[float, float] = (0.0, 0.0)
    amp = math.nan
    for r in steps:
        amp, spread, y = simulate(r, y)
        assert spread < 1e-4 * B
    return amp


def test_up_and_down_sweeps_end_on_different_branches(jumps: np.ndarray) -> None:
    assert jumps[0] < SWEEP_TARGET < jumps[1]
    lower, upper = stable_branches(SWEEP_TARGET)
    amp_up = _sweep(UP_STEPS)
    amp_down = _sweep(DOWN_STEPS)
    # Softening: the upward sweep stays on the resonant (upper) branch until the
    # upper fold; the downward sweep stays on the barely-impacting lower branch.
    assert abs(amp_up - upper) / upper < REL_TOL
    assert abs(amp_down - lower) / lower < REL_TOL
    assert amp_up > 5.0 * amp_down
