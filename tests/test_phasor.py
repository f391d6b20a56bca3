"""The fast path (harmonics and W-M terms by phasor rotation, re-anchored exactly every mesh
period) agrees with the direct path (a cosine per term and stage)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run

PERIODIC = {
    "load": 5000.0,
    "wm_phases": "random",
    "seed": 2,
    "warmup_periods": 30,
    "record_periods": 10,
}


@pytest.mark.parametrize(("precision", "tol"), [("float64", 1e-9), ("float32", 2e-4)])
def test_fast_path_matches_direct_path(precision, tol):
    """Measured worst relative differences of the statistics: 9e-13 (float64), 4.4e-6 (float32)."""
    fast = run(dict(PERIODIC, precision=precision, wm_evaluation="phasor"), n=4)
    direct = run(dict(PERIODIC, precision=precision, wm_evaluation="direct"), n=4)
    for name in (
        "dte_rms",
        "dte_max",
        "force_std",
        "force_max",
        "omega_pinion_std",
        "accel_pinion_rms",
        "torque_gear_std",
    ):
        a, b = fast.stats[name], direct.stats[name]
        assert np.all(np.abs(a - b) <= tol * np.abs(b)), (name, a, b)


@pytest.mark.parametrize(("precision", "bound"), [("float64", 1e-18), ("float32", 5e-11)])
def test_backlash_drift_bound(precision, bound):
    """b_m from rotated phasors stays within ``bound`` [m] of the direct cosines over a whole
    mesh period at every step (462 steps between re-anchorings; measured 5.5e-20 / 1.2e-11 m
    against a W-M amplitude of about 1.4e-6 m)."""
    settings = {
        "wm_phases": "random",
        "seed": 5,
        "warmup_periods": 0,
        "record_periods": 2,
        "precision": precision,
    }
    kw = {"history_ids": [0], "history_samples_per_period": 10_000}
    fast = run(dict(settings, wm_evaluation="phasor"), **kw).histories[0]["backlash"]
    direct = run(dict(settings, wm_evaluation="direct"), **kw).histories[0]["backlash"]
    assert len(fast) > 800
    assert np.max(np.abs(fast - direct)) <= bound


def test_phasor_falls_back_to_direct_for_ramps_and_other_sample_lengths():
    """Start-up ramps and L != p_bt are not linear/mesh-periodic: both keys give one answer."""
    for extra in (
        {"ramp_time": 0.005, "drive_stiffness": 1e5, "drive_damping": 50.0},
        {"sample_length": 7e-3},
    ):
        base = dict(extra, warmup_periods=0, record_periods=5)
        a = run(dict(base, wm_evaluation="phasor"))
        b = run(dict(base, wm_evaluation="direct"))
        assert a.state.tobytes() == b.state.tobytes()
