"""The benchmark baselines (bench/) integrate the kernel's equations: they must agree with it.

* Non-chaotic regimes (load = 5000 N: the drive flank never opens, also with the Hertz law,
  friction and the kernel's direct harmonics; no load: no flank ever touches): NumPy,
  Numba-direct and Numba-merged final states match the Warp kernel's in float64 to 1e-9
  relative (measured: <= 4e-13 for the direct algorithms -- rounding only; the merged port is
  bit-identical to the CPU kernel), and in float32 to 1e-4 (measured ~2e-5 direct; merged
  bit-identical).
* The default rattling regime (150 N, chaotic: after 20 periods the direct algorithms' final
  states differ from the kernel's by O(1), from rounding alone): ensemble means of frac_drive
  and dte_rms over 32 random-phase instances agree within 3 standard errors of the difference.

Numba compilation is slow (tens of seconds), so the kernels use ``cache=True`` and the tests
are few; the Numba tests are skipped when Numba is not installed.
"""

from __future__ import annotations

import numpy as np
import pytest

from gearsweep.bench import numpy_rk4
from gearsweep.study.config import keys
from gearsweep.study.run import engine

try:
    import numba  # noqa: F401

    from gearsweep.bench import numba_rk4
except ImportError:  # pragma: no cover - depends on the environment
    numba_rk4 = None

needs_numba = pytest.mark.skipif(
    numba_rk4 is None, reason="numba is not installed (pip install numba) -- Numba baselines"
)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest deviation per state component, relative to that component's largest |value|."""
    scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
    return float((np.abs(np.asarray(a, float) - np.asarray(b, float)) / scale).max())


def _methods(with_numba: bool):
    out = [("numpy", numpy_rk4.run_numpy, {})]
    if with_numba:
        out += [
            ("numba", numba_rk4.run_numba, {}),
            ("numba_merged", numba_rk4.run_numba_merged, {}),
            ("numba_merged_serial", numba_rk4.run_numba_merged, {"parallel": False}),
        ]
    return out


#: Non-chaotic cases: (settings, frac_drive every instance must have).
SMOOTH_CASES = {
    "load_5000": ({"load": 5000.0}, 1.0),  # the drive flank stays closed
    "no_load": ({"load": 0.0}, 0.0),  # no flank ever touches
    "hertz_friction": (  # Hertz law, friction and drive coupling, drive flank closed; the
        # kernel's direct harmonics (no phasor rotation)
        {
            "load": 5000.0,
            "contact": "hertz",
            "mu": 0.05,
            "drive_stiffness": 1e5,
            "drive_damping": 10.0,
            "wm_evaluation": "direct",
        },
        1.0,
    ),
}


@pytest.mark.parametrize("case", list(SMOOTH_CASES))
def test_nonchaotic_final_state_matches_warp_float64(case):
    n = 16
    settings, frac_drive = SMOOTH_CASES[case]
    cols = keys.resolve(
        {**settings, "wm_phases": "random", "warmup_periods": 3, "record_periods": 3}, n=n
    )
    ids = np.arange(n)
    ref = engine.run_ensemble(cols, ids)
    # the regime really is smooth: no flank opens or closes
    np.testing.assert_array_equal(ref.stats["frac_drive"], frac_drive)
    for name, fn, kw in _methods(numba_rk4 is not None):
        out = fn(cols, ids, dtype=np.float64, **kw)
        err = max(_rel(out["q"], ref.state["q"]), _rel(out["v"], ref.state["v"]))
        print(f"{case} {name}: max relative final-state deviation {err:.2e}")
        assert err < 1e-9, name
        assert out["instance_steps"] == ref.instance_steps
        for stat in (
            "dte_mean",
            "dte_rms",
            "force_mean",
            "force_std",
            "frac_drive",
            "frac_back",
            "frac_gap",
            "omega_pinion_std",
            "accel_pinion_rms",
        ):
            np.testing.assert_allclose(
                out["stats"][stat],
                ref.stats[stat],
                rtol=1e-8,
                atol=1e-12 * np.abs(ref.stats[stat]).max(),
                err_msg=stat,
            )


@needs_numba
def test_nonchaotic_final_state_matches_warp_float32():
    n = 8
    cols = keys.resolve(
        {
            "load": 5000.0,
            "wm_phases": "random",
            "warmup_periods": 2,
            "record_periods": 2,
            "precision": "float32",
        },
        n=n,
    )
    ids = np.arange(n)
    ref = engine.run_ensemble(cols, ids)
    for name, fn, kw in _methods(True)[:3]:
        out = fn(cols, ids, dtype=np.float32, **kw)
        assert out["q"].dtype == np.float32
        err = max(_rel(out["q"], ref.state["q"]), _rel(out["v"], ref.state["v"]))
        print(f"float32 {name}: max relative final-state deviation {err:.2e}")
        assert err < 1e-4, name


def test_rattling_ensemble_statistics_agree():
    """Chaotic regime: trajectories separate, the ensemble statistics must not (5 + 5 periods:
    the NumPy baseline steps in Python, about 1.5 s per period here)."""
    n = 32
    cols = keys.resolve(
        {"load": 150.0, "wm_phases": "random", "warmup_periods": 5, "record_periods": 5},
        n=n,
    )
    ids = np.arange(n)
    ref = engine.run_ensemble(cols, ids)
    assert 0.0 < ref.stats["frac_drive"].mean() < 1.0  # it does rattle
    for name, fn, kw in _methods(numba_rk4 is not None)[:3]:
        out = fn(cols, ids, dtype=np.float64, **kw)
        for stat in ("frac_drive", "dte_rms"):
            a, b = out["stats"][stat], ref.stats[stat]
            se = np.sqrt((a.var(ddof=1) + b.var(ddof=1)) / n)
            diff = abs(a.mean() - b.mean())
            print(
                f"150 N {name} {stat}: mean {a.mean():.6g} vs Warp {b.mean():.6g}, "
                f"|diff| {diff:.3g}, 3 SE {3 * se:.3g}"
            )
            assert diff <= 3.0 * se + 1e-12 * abs(b.mean()), (name, stat)
