"""Start-up / steady windows and the burst, low-frequency and settling statistics
(kernels/outputs.py, observers.py): closed-form values of the new statistics, the low-pass
filter on a known two-tone signal through a small Warp kernel, the settling time of a known
decaying envelope, and the start-up window of a short run against its own steady window."""

import functools

import numpy as np
import pytest
import warp as wp
from scipy import signal
from test_study_common import finalize_from

from gearsweep.errors import InputError
from gearsweep.kernels import inputs, observers, outputs, structs
from gearsweep.study.config import keys
from gearsweep.study.run import engine

P = "float64"
T = structs.build(P)


def test_burst_measures_of_a_sine_and_of_gaussian_noise():
    n = 200_000
    sine = 40.0 * np.sin(2 * np.pi * np.arange(n) / 1000.0)  # whole periods, peaks sampled
    s = finalize_from(force_hf=sine)
    assert s["force_hf_crest"][0] == pytest.approx(np.sqrt(2.0), rel=1e-9)
    assert s["force_hf_kurtosis"][0] == pytest.approx(1.5, rel=1e-9)
    noise = np.random.default_rng(7).normal(0.0, 3.0, n)
    g = finalize_from(force_hf=noise)
    assert g["force_hf_kurtosis"][0] == pytest.approx(3.0, abs=0.05)  # SE ~ sqrt(24/n) = 0.011
    assert g["force_hf_crest"][0] > 4.0  # max of 2e5 Gaussian samples: ~4.5 sigma
    # the start-up columns are NaN when the start-up window is empty
    assert np.isnan(s["startup_force_hf_crest"][0]) and np.isnan(s["settling_time"][0])


def test_lf_rms_statistic_is_the_rms_of_the_lowpassed_speed():
    x = 0.3 * np.cos(np.arange(10_000) * 0.01)
    s = finalize_from(omega_gear_lf=x)
    assert s["omega_gear_lf_rms"][0] == pytest.approx(np.sqrt(np.mean(x * x)), rel=1e-12)


@functools.cache
def _lowpass_kernel():
    ob = observers.build(P)

    @wp.kernel
    def lowpass(
        p: wp.array(dtype=T.Params), x: wp.array(dtype=wp.float64), y: wp.array(dtype=wp.float64)
    ):
        z = wp.vec4d()
        for k in range(x.shape[0]):
            out, z = ob.lowpass(x[k], z, p[0])
            y[k] = out

    return lowpass


def test_lowpass_keeps_the_slow_tone_and_removes_the_mesh_tone():
    cols = keys.resolve({"precision": P, "lf_cutoff_orders": 0.5}, 1)
    built = inputs.build(cols, np.array([0]), precision=P)
    p = built.params
    spp = int(p["spp"][0])
    k = np.arange(400 * spp)
    slow = 2.0 * np.sin(2 * np.pi * 0.05 * k / spp)  # 0.05 mesh orders: passed
    fast = 5.0 * np.sin(2 * np.pi * 1.0 * k / spp)  # 1 mesh order: 24 dB/octave above f_c
    y = wp.zeros(len(k), dtype=wp.float64)
    wp.launch(_lowpass_kernel(), dim=1, inputs=[wp.array(p, dtype=T.Params), slow + fast, y])
    y = y.numpy()
    r = p[0]
    sos = np.array(
        [
            [r["l_b0"], r["l_b1"], r["l_b2"], 1.0, r["l_a1"], r["l_a2"]],
            [r["l_c0"], r["l_c1"], r["l_c2"], 1.0, r["l_d1"], r["l_d2"]],
        ]
    )
    np.testing.assert_allclose(y, signal.sosfilt(sos, slow + fast), rtol=1e-9, atol=1e-10)
    tail = slice(len(k) // 2, None)  # after the filter's transient, whole periods of both tones
    # Butterworth gains: |H| = 1 / sqrt(1 + (f / f_c)^8): 0.1^8 and 2^8
    rms = np.sqrt(np.mean(y[tail] ** 2))
    expect = np.sqrt((2.0**2 / (1 + 0.1**8) + 5.0**2 / (1 + 2.0**8)) / 2.0)
    assert rms == pytest.approx(expect, rel=2e-3)
    assert rms == pytest.approx(2.0 / np.sqrt(2.0), rel=0.02)


def test_settling_time_of_a_decaying_envelope():
    t_mesh, t_r, tau, band, level = 1e-3, 0.0125, 0.01, 0.1, 2.0
    j = np.arange(300)
    t_mid = (j + 0.5) * t_mesh
    env = level * (1.0 + 3.0 * np.exp(-(t_mid - t_r) / tau))
    env[t_mid < t_r] = 0.0  # inside the ramp: ignored
    st = outputs.settling_time(env[None], [level], [band], [t_mesh], [t_r])[0]
    # the envelope leaves the band for the last time at t_mid = t_r + tau ln(3 / band)
    t_cross = t_r + tau * np.log(3.0 / band)
    last = int(np.floor(t_cross / t_mesh - 0.5))  # last period whose mid lies before t_cross
    assert st == pytest.approx((last + 1) * t_mesh - t_r, rel=1e-12)
    assert abs(st - (t_cross - t_r)) <= t_mesh
    # never settles: the last period is outside the band
    env2 = env.copy()
    env2[-1] = 1.5 * level
    assert np.isnan(outputs.settling_time(env2[None], [level], [band], [t_mesh], [t_r])[0])
    # inside the band from the start: 0
    flat = np.full(50, level)
    assert outputs.settling_time(flat[None], [level], [band], [t_mesh], [0.0])[0] == 0.0


SHORT = {
    "warmup_periods": 0,
    "record_periods": 12,
    "startup_periods": 12,
    "speed_rph": 12000.0,
    "load": 150.0,
}


def test_startup_window_over_the_whole_record_equals_the_steady_window():
    cols = keys.resolve(dict(SHORT), 1)
    r = engine.run_ensemble(cols, np.arange(1), history_ids=[0], history_samples_per_period=10**6)
    s = r.stats
    for stat in outputs.STARTUP_TABLE:
        if stat.rule is not None:
            base = stat.name.removeprefix(outputs.STARTUP_COLUMN)
            np.testing.assert_array_equal(s[stat.name], s[base], err_msg=stat.name)
    # the kernel's settling envelope: sqrt(2) x std of theta_2 dot per mesh period (history,
    # stride 1; the nominal speed is constant without a ramp)
    h = r.histories[0]["omega_gear"]
    spp = int(r.derived["steps_per_period"][0])
    env = np.sqrt(2.0) * h.reshape(-1, spp).std(axis=1)
    level = np.sqrt(2.0) * s["omega_gear_std"]
    expect = outputs.settling_time(
        env[None], level, [0.1], 1.0 / r.derived["mesh_frequency"], [0.0]
    )
    np.testing.assert_allclose(s["settling_time"], expect, rtol=1e-9, atol=1e-12)
    assert np.array_equal(s["startup_settling_time"], s["settling_time"], equal_nan=True)


def test_windows_off_by_default_and_scalar_kernel_for_windows():
    cols = keys.resolve({**SHORT, "startup_periods": 0, "record_periods": 2}, 1)
    s = engine.run_ensemble(cols, np.arange(1)).stats
    assert np.isnan(s["startup_omega_gear_std"][0]) and np.isnan(s["settling_time"][0])
    assert np.isfinite(s["force_hf_kurtosis"][0]) and np.isfinite(s["omega_gear_lf_rms"][0])
    on = keys.resolve({**SHORT, "record_periods": 2}, 1)
    built = inputs.build(on, np.arange(1), precision=P)
    assert engine.kernel_variant(on, built, True) == "scalar"
    with pytest.raises(InputError, match="startup_periods"):
        engine.kernel_variant(dict(on, kernel_variant=np.array(["lanes"])), built, True)
    off = keys.resolve({**SHORT, "startup_periods": 0}, 1)
    assert engine.kernel_variant(off, inputs.build(off, np.arange(1), precision=P), True) == "lanes"
    # histories from t = 0 past a warm-up: scalar kernel (with no warm-up nothing differs)
    warm = dict(off, warmup_periods=np.array([2]))
    from_start = inputs.build(warm, np.arange(1), precision=P, history_from_start=True)
    assert engine.kernel_variant(warm, from_start, True) == "scalar"
    from_start = inputs.build(off, np.arange(1), precision=P, history_from_start=True)
    assert engine.kernel_variant(off, from_start, True) == "lanes"


def test_startup_window_covers_the_ramp_and_the_periods_after_it():
    cols = keys.resolve(
        {**SHORT, "ramp_time": 0.01, "drive_stiffness": 1e4, "startup_periods": 3}, 1
    )
    p = inputs.build(cols, np.arange(1), precision=P).params
    assert p["startup_end"][0] == np.ceil(0.01 / p["dt"][0] - 1e-9) + 3 * p["spp"][0]


def test_histories_from_start_cover_the_warm_up_and_change_nothing_else():
    """``history_from_start`` (``[histories] from_start``): the history starts at t = 0 and
    holds every step of the warm-up; where its samples meet those of a history of the
    recorded window they are equal bit for bit, and every statistic is unchanged (the
    windows of the statistics do not depend on where a history starts)."""
    cols = keys.resolve({**SHORT, "warmup_periods": 4, "record_periods": 3}, 2)
    spp = int(inputs.build(cols, np.arange(2), precision=P).params["spp"][0])
    runs = [
        engine.run_ensemble(
            cols,
            np.arange(2),
            history_ids=[1],
            history_samples_per_period=spp,
            history_from_start=start,
        )
        for start in (False, True)
    ]
    rec, full = runs[0].histories[1], runs[1].histories[1]
    assert len(rec["t"]) == 3 * spp and len(full["t"]) == 7 * spp and full["t"][0] == 0.0
    for name in rec:
        assert np.array_equal(full[name][4 * spp :], rec[name]), name
    for name, value in runs[0].stats.items():
        a, b = np.asarray(value), np.asarray(runs[1].stats[name])
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
