"""MODEL.md section 7: energy conservation of the undamped, unforced, frictionless 6-DOF model."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SEED_GEOMETRY, run

T_MESH = 3600.0 / (88 * 12000.0)  # mesh period at 12,000 r/h [s]
CONSERVATIVE = {
    "mesh_damping": 0.0,
    "bearing_damping": 0.0,
    "stiffness_variation": 0.0,
    "te_amplitude": 0.0,
    "roughness_rms": 0.0,
    "load": 0.0,
    "backlash": 5e-6,
    "precision": "float64",
    "warmup_periods": 0,
}
GEO = SEED_GEOMETRY


def total_energy(q: np.ndarray, v: np.ndarray, k: float, b: float) -> float:
    """Kinetic + bearing + mesh potential energy [J] (seed masses, inertias, bearings)."""
    m, inertia, kb = 25.0, 0.4, 6e8
    psi, beta = float(GEO.alpha_wt), float(GEO.beta_b)
    kinetic = 0.5 * m * (v[0] ** 2 + v[1] ** 2 + v[3] ** 2 + v[4] ** 2)
    kinetic += 0.5 * inertia * (v[2] ** 2 + v[5] ** 2)
    bearing = 0.5 * kb * (q[0] ** 2 + q[1] ** 2 + q[3] ** 2 + q[4] ** 2)
    d = (
        float(GEO.rb1) * q[2]
        - float(GEO.rb2) * q[5]
        + (q[0] - q[3]) * np.sin(psi)
        + (q[1] - q[4]) * np.cos(psi)
    )
    gap = max(abs(d) - b, 0.0)
    return kinetic + bearing + np.cos(beta) * k * 0.5 * gap**2


def drift(speed: float, steps_per_period: int, periods: int, substeps: int, dof: int = 2):
    """Relative energy change and impact count after starting with velocity ``speed`` in ``dof``."""
    q0 = np.zeros((1, 6))
    v0 = np.zeros((1, 6))
    v0[0, dof] = speed
    r = run(
        dict(
            CONSERVATIVE,
            record_periods=periods,
            dt=T_MESH / steps_per_period,
            impact_substeps=substeps,
        ),
        initial_state=(q0, v0),
    )
    k = float(r.derived["mesh_stiffness_used"][0])
    e0 = total_energy(q0[0], v0[0], k, 5e-6)
    e1 = total_energy(r.state["q"][0], r.state["v"][0], k, 5e-6)
    impacts = float(r.stats["impacts_drive"][0] + r.stats["impacts_back"][0]) * periods
    return (e1 - e0) / e0, impacts


@pytest.mark.parametrize("steps", [167, 334, 668])
def test_energy_free_flight_matches_rk4_amplification(steps):
    """No contact (pinion bearing vibrating inside the gap): the energy changes exactly by RK4's
    amplification factor |R(i w h)|^(2n), R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 (closed form).
    Measured: -4.634e-4, -1.450e-5, -4.53e-7 for 167, 334, 668 steps per mesh period."""
    periods = 200
    rel, impacts = drift(1e-3, steps, periods, 8, dof=0)
    assert impacts == 0
    z = 1j * np.sqrt(6e8 / 25.0) * T_MESH / steps
    amplification = abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) ** (2 * steps * periods)
    assert rel == pytest.approx(amplification - 1.0, rel=1e-3)


def test_energy_with_impacts_long_run():
    """297 flank impacts in 200 mesh periods: measured relative drift -2.4e-6 (float64)."""
    rel, impacts = drift(0.05, 1336, 200, 8)
    assert impacts > 200
    assert abs(rel) < 1e-5


@pytest.mark.parametrize("steps", [167, 334])
def test_energy_error_shrinks_fast_with_dt(steps):
    """Between impacts RK4 loses energy ~ h^5 per unit time: halving dt cuts the drift >= 16x."""
    coarse, _ = drift(0.05, steps, 100, 8)
    fine, _ = drift(0.05, 2 * steps, 100, 8)
    assert abs(fine) < abs(coarse) / 16


def test_impact_substeps_reduce_kink_error():
    """At a fine dt the error is made at the kinks; substepping the crossing steps cuts it
    (measured over 100 periods: 3.1e-4 plain RK4, -3.7e-6 with 8 substeps)."""
    plain, _ = drift(0.05, 1336, 100, 1)
    sub, _ = drift(0.05, 1336, 100, 8)
    assert abs(sub) < abs(plain) / 20
