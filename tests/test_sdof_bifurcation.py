"""Issue 4, item 5: the dimensionless single-DOF reduction (Kahraman & Singh form) reproduces the
classic period-doubling route to chaos, and its Lyapunov exponents meet exact facts."""

from __future__ import annotations

import numpy as np
import pytest
from sdof_kernel import run_sdof

from gearsweep.kernels import regime

ZETA, FM, FA = 0.05, 0.1, 0.1


def _period(r: dict) -> np.ndarray:
    pts = np.stack([r["strobe"][:, -32:], np.zeros_like(r["strobe"][:, -32:])], axis=-1)
    scale = r["x_max"] - r["x_min"]
    return regime.poincare_period(pts, scale=scale, w_mesh=np.ones(len(scale)), tol=1e-4)


@pytest.fixture(scope="module")
def cascade():
    w = np.array([0.8, 1.25, 1.47, 1.7])
    return run_sdof(
        zeta=ZETA, mean_force=FM, alternating_force=FA, stiffness_variation=0.0, frequency_ratio=w
    )


def test_period_doubling_route_to_chaos(cascade):
    """Measured windows on a 0.01 grid of W: period 1 up to W = 1.10, period 2 for 1.11-1.38,
    period 4 for 1.39-1.53, period 8 at 1.54, chaos from 1.55 (zeta 0.05, F_m = F_a = 0.1)."""
    assert list(_period(cascade)) == [1, 2, 4, 0]
    assert cascade["lle1"][3] > 0.01  # chaotic: positive largest exponent
    assert np.all(cascade["lle1"][:3] < 0)  # periodic orbits attract
    assert np.all(cascade["frac_contact"] > 0)  # impacting throughout


@pytest.mark.parametrize("zeta", [0.02, 0.05, 0.1])
def test_exponents_sum_to_trace(zeta):
    """Exact: lle1 + lle2 = trace of the Jacobian = -2 zeta, for periodic and chaotic orbits."""
    w = np.linspace(0.5, 1.8, 6)
    r = run_sdof(
        zeta=zeta,
        mean_force=FM,
        alternating_force=FA,
        stiffness_variation=0.2,
        frequency_ratio=w,
        warmup_periods=50,
        record_periods=64,
    )
    assert np.allclose(r["lle1"] + r["lle2"], -2 * zeta, rtol=0, atol=1e-5)


@pytest.mark.parametrize("w", [0.5, 0.9, 1.3])
def test_linear_non_impacting_orbit_exponents_equal_minus_zeta(w):
    """Large mean force: the drive flank never opens, the system is linear and underdamped,
    so both exponents equal -zeta (the real part of the eigenvalues)."""
    r = run_sdof(
        zeta=ZETA,
        mean_force=10.0,
        alternating_force=0.05,
        stiffness_variation=0.0,
        frequency_ratio=np.array([w]),
        record_periods=400,
    )
    assert r["x_min"][0] > 1.0  # always in contact
    # finite-time estimates of a complex pair oscillate ~1/T: measured within 6e-5 at 400 periods
    assert r["lle1"][0] == pytest.approx(-ZETA, rel=1e-3)
    assert r["lle2"][0] == pytest.approx(-ZETA, rel=1e-3)
