"""The mesh-band and peak-magnitude statistics (kernels/outputs.py): ``omega_gear_mb_rms`` is
the RMS of the gear's vibratory speed above lf_cutoff_orders, from the mean squares of the
speed and of its low-passed part (the power-complementary Butterworth high-pass), checked
against a real high-pass on two tones and against a stride-1 time history of a short run;
``force_peak`` is the peak |F_m|."""

import numpy as np
import pytest
from scipy import signal
from test_study_common import finalize_from

from gearsweep.kernels import inputs
from gearsweep.study.config import keys
from gearsweep.study.run import engine

SHORT = {"warmup_periods": 0, "record_periods": 12, "speed_rph": 12000.0, "load": 150.0}


def test_force_peak_is_the_largest_magnitude_not_the_signed_maximum():
    f = np.array([10.0, 40.0, -90.0, 5.0])  # a back-flank impact larger than any drive force
    s = finalize_from(force=f)
    assert s["force_max"][0] == 40.0 and s["force_peak"][0] == 90.0


def test_mesh_band_equals_the_butterworth_high_pass_of_two_tones():
    """A slow swing (0.1 mesh orders), a mesh tone and an offset: the statistic is the RMS of
    the 4th-order Butterworth high-pass at the same cutoff (|H_hp|^2 + |H_lp|^2 = 1), while the
    plain complement omega - omega_lf keeps much of the slow swing (|1 - H_lp| = 0.52 there)."""
    spp, fc = 462, 0.5
    k = np.arange(400 * spp)
    w = 0.13 * np.sin(2 * np.pi * 0.1 * k / spp + 1) + 0.05 * np.sin(2 * np.pi * k / spp) + 0.01
    lp = signal.butter(4, 2 * fc / spp, "lowpass", output="sos")
    hp = signal.butter(4, 2 * fc / spp, "highpass", output="sos")
    tail = slice(len(k) // 2, None)  # after the filters' transients
    lf, hf = signal.sosfilt(lp, w)[tail], signal.sosfilt(hp, w)[tail]
    s = finalize_from(omega_gear=w[tail], omega_gear_lf=lf)
    assert s["omega_gear_mb_rms"][0] == pytest.approx(np.sqrt(np.mean(hf**2)), rel=1e-6)
    assert s["omega_gear_mb_rms"][0] == pytest.approx(0.05 / np.sqrt(2), rel=0.01)
    assert np.sqrt(np.mean((w[tail] - lf) ** 2)) > 1.5 * s["omega_gear_mb_rms"][0]
    # no part above the cutoff: 0, never the square root of a negative rounding
    assert finalize_from(omega_gear=lf, omega_gear_lf=lf)["omega_gear_mb_rms"][0] == 0.0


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
    mb = np.sqrt(np.mean(w**2) - np.mean(lf**2))
    assert s["omega_gear_mb_rms"][0] == pytest.approx(mb, rel=1e-6)
    assert mb > 0.05 * s["omega_gear_std"][0]  # the mesh band is a real part of the motion
    assert s["force_peak"][0] == pytest.approx(np.max(np.abs(h["mesh_force"])), rel=1e-12)
    assert s["force_peak"][0] >= s["force_max"][0]
