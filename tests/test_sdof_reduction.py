"""MODEL.md section 7: the 6-DOF kernel reduced to the classic single-DOF dead-zone oscillator
(rigid bearings, constant k and b, sinusoidal TE, no load) against harmonic balance.

With m_1 = m_2 -> infinity the translations freeze and delta obeys
m_e delta'' + c_m cos(beta_b) delta' + k cos(beta_b) f(delta) = m_e e w^2 sin(w t),
m_e = 1 / (R1^2/I1 + R2^2/I2). Harmonic balance (describing function) is tests/harmonic_balance.py,
itself validated against SciPy DOP853 in tests/test_harmonic_balance.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import SEED_GEOMETRY, run
from harmonic_balance import hb_solutions

from gearsweep.kernels import geometry

GEO = SEED_GEOMETRY
COS_B = math.cos(float(GEO.beta_b))
M_E = float(
    geometry.mesh_equivalent_mass(rb1=GEO.rb1, rb2=GEO.rb2, inertia_pinion=0.4, inertia_gear=0.4)
)
K_MESH = 1.2e9
ZETA = 0.05
B = 5e-6
E = 1.1 * B  # e/b = 1.1 gives a hysteresis window below w_n (see test_harmonic_balance.py)
K_EFF = K_MESH * COS_B
C_EFF = 2.0 * ZETA * math.sqrt(K_EFF * M_E)
W_N = math.sqrt(K_EFF / M_E)
SDOF = {
    "mass": 1e12,  # rigid bearings in effect
    "mesh_stiffness": K_MESH,
    "stiffness_variation": 0.0,
    "mesh_damping": C_EFF / COS_B,
    "backlash": B,
    "te_amplitude": E,
    "roughness_rms": 0.0,
    "load": 0.0,
    "warmup_periods": 200,
    "record_periods": 50,
}
HB = dict(m_e=M_E, c=C_EFF, k=K_EFF, b=B, e=E)


def speed_for(ratio: float) -> float:
    """Pinion speed [r/h] whose mesh frequency is ``ratio`` * w_n."""
    return ratio * W_N * 3600.0 / (2.0 * math.pi * 88)


def amplitude(result) -> float:
    return float(result.stats["dte_max"][0] - result.stats["dte_min"][0]) / 2.0


def stable_branches(ratio: float) -> np.ndarray:
    amps, stable = hb_solutions(omega=ratio * W_N, **HB)
    return amps[stable]


@pytest.mark.parametrize("ratio", [0.6, 0.75, 0.85, 1.0, 1.1])
def test_amplitude_matches_harmonic_balance(ratio):
    """Single HB solution here; measured kernel-vs-HB errors +3.9, +1.8, +0.9, +1.5, +0.8 %
    (the same as SciPy's DOP853 in test_harmonic_balance.py), tolerance 5 %."""
    branches = stable_branches(ratio)
    assert len(branches) == 1
    r = run(dict(SDOF, speed_rph=speed_for(ratio)))
    assert amplitude(r) == pytest.approx(branches[0], rel=0.05)


def _sweep(ratios: list[float]) -> float:
    state = None
    for ratio in ratios:
        r = run(dict(SDOF, speed_rph=speed_for(ratio)), initial_state=state)
        state = (r.state["q"].copy(), r.state["v"].copy())
    return amplitude(r)


def test_jump_up_and_down_sweeps_end_on_different_branches():
    """At 0.925 w_n HB has two stable branches (~10.0 b and ~1.22 b): the upward sweep stays on
    the resonant one, the downward sweep on the lightly impacting one, as HB predicts."""
    low, high = sorted(stable_branches(0.925))
    up = _sweep([0.85, 0.90, 0.925])
    down = _sweep([1.0, 0.97, 0.945, 0.925])
    assert up == pytest.approx(high, rel=0.05)
    assert down == pytest.approx(low, rel=0.05)
    assert up > 4 * down
