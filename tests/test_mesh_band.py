"""The mesh-band and peak-magnitude statistics (kernels/outputs.py): ``omega_gear_mb_rms`` is
the RMS of the gear's vibratory speed less its low-passed part and ``force_peak`` the peak
|F_m|, checked against a stride-1 time history of a short run, and in closed form."""

import numpy as np
import pytest
from scipy import signal

from gearsweep.kernels import inputs, outputs
from gearsweep.study.config import keys
from gearsweep.study.run import engine

SHORT = {"warmup_periods": 0, "record_periods": 12, "speed_rph": 12000.0, "load": 150.0}


def _finals(**signals: np.ndarray) -> dict[str, np.ndarray]:
    n = len(next(iter(signals.values())))
    sig = {s.name: np.zeros(n) for s in outputs.STEP_SIGNALS}
    sig.update(one=np.ones(n), **signals)
    ops = {"sum": np.sum, "sq": lambda x: np.sum(x * x), "min": np.min, "max": np.max}
    ops.update(peak=lambda x: np.max(np.abs(x)), quad=lambda x: np.sum(x**4))
    acc = outputs.initial_accumulators(1)
    for k, a in enumerate(outputs.ACCUMULATORS):
        if a.when == "step":
            acc[0, k] = ops[a.op](sig[a.signal])
    one = np.ones(1)
    return outputs.finalize(
        acc, np.zeros(1), steps_per_period=one, omega_pinion=one, omega_gear=one
    )


def test_force_peak_is_the_largest_magnitude_not_the_signed_maximum():
    f = np.array([10.0, 40.0, -90.0, 5.0])  # a back-flank impact larger than any drive force
    s = _finals(force=f)
    assert s["force_max"][0] == 40.0 and s["force_peak"][0] == 90.0


def test_mesh_band_statistics_from_a_stride_one_history():
    cols = keys.resolve(dict(SHORT), 1)
    r = engine.run_ensemble(cols, np.arange(1), history_ids=[0], history_samples_per_period=10**6)
    s, h = r.stats, r.histories[0]
    # the gear's vibratory speed: the history's total speed less the (constant) nominal one
    w = h["omega_gear"] - r.derived["omega_gear"][0]
    p = inputs.build(cols, np.arange(1), precision="float64").params[0]
    sos = np.array(
        [
            [p["l_b0"], p["l_b1"], p["l_b2"], 1.0, p["l_a1"], p["l_a2"]],
            [p["l_c0"], p["l_c1"], p["l_c2"], 1.0, p["l_d1"], p["l_d2"]],
        ]
    )
    lf = signal.sosfilt(sos, w)
    assert s["omega_gear_lf_rms"][0] == pytest.approx(np.sqrt(np.mean(lf**2)), rel=1e-6)
    mb = np.sqrt(np.mean((w - lf) ** 2))
    assert s["omega_gear_mb_rms"][0] == pytest.approx(mb, rel=1e-6)
    # the mesh band is a real part of the motion here, and differs from the low band
    assert mb > 0.05 * s["omega_gear_std"][0] and mb != pytest.approx(s["omega_gear_lf_rms"][0])
    assert s["force_peak"][0] == pytest.approx(np.max(np.abs(h["mesh_force"])), rel=1e-12)
    assert s["force_peak"][0] >= s["force_max"][0]
