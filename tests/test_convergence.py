"""MODEL.md section 7: RK4 convergence order on a trajectory that stays in contact."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run

T_MESH = 3600.0 / (88 * 12000.0)
# Heavy load: the drive flank never opens. gamma = 2 makes every W-M term an integer number of
# cycles per sample length, so b_m(t) is smooth (no jump where the flank position wraps).
IN_CONTACT = {
    "load": 20000.0,
    "gamma": 2.0,
    "n_min": 0,
    "n_max": 4,
    "roughness_rms": 0.3e-6,
    "warmup_periods": 0,
    "record_periods": 10,
    "precision": "float64",
}


def final_state(steps: int, **extra) -> tuple[np.ndarray, float]:
    r = run(dict(IN_CONTACT, dt=T_MESH / steps, **extra))
    assert int(r.derived["steps_per_period"][0]) == steps
    return np.concatenate([r.state["q"][0], r.state["v"][0]]), float(r.stats["frac_drive"][0])


@pytest.mark.parametrize("contact", ["linear", "hertz"])
def test_rk4_order_four_in_contact(contact):
    """Per state component, errors against a 4x finer run shrink ~16x per halving of dt.

    Measured (linear): observed orders 3.81-4.02 for 512 -> 1024 and 3.90-4.02 for 1024 -> 2048
    steps per mesh period (positions approach 4 from below; at 256 steps they are 3.3-3.5).
    """
    steps = [512, 1024, 2048]
    ref, frac = final_state(4 * steps[-1], contact=contact)
    assert frac == 1.0
    err = np.array([np.abs(final_state(s, contact=contact)[0] - ref) for s in steps])
    order = np.log2(err[:-1] / err[1:])
    assert np.all(order > 3.7) and np.all(order < 4.3), order
