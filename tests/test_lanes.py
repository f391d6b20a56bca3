"""The lane kernel (kernels/lanes.py, K instances per thread in SIMD lanes) gives every instance
the scalar kernel's results bit for bit: final state, statistics, Poincare points and time
histories, whatever the lane grouping, chunking, threads or segments; the engine picks it per
device and the ``kernel_variant`` key forces either kernel."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run

from gearsweep.errors import InputError
from gearsweep.kernels import lanes, rng
from gearsweep.kernels.inputs import build
from gearsweep.study.config import keys
from gearsweep.study.run import engine

#: Rattling at the seed's load, random phases, per-instance D, speed (time step) and damping
#: mode (several lane groups: contact-only damping steers the loop).
N = 23


def _mixed(precision: str) -> dict:
    u = rng.uniform(5, np.arange(N), 99, 0)
    return {
        "load": 150.0,
        "wm_phases": "random",
        "seed": 3,
        "n_max": 6,
        "warmup_periods": 2,
        "record_periods": 4,
        "precision": precision,
        "D": 1.1 + 0.8 * u,
        # 9000 and 12,500 r/h: two time steps (at 12,000 r/h dt would equal 9000 r/h's)
        "speed_rph": np.where(np.arange(N) % 3 == 0, 9000.0, 12500.0),
        "mesh_damping_mode": np.where(np.arange(N) % 4 == 0, "contact", "always"),
    }


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == object:
        return a.tolist() == b.tolist()
    return a.tobytes() == b.tobytes()


def _assert_identical(a: engine.EnsembleResult, b: engine.EnsembleResult) -> None:
    for name in a.state.dtype.names:
        assert _same(a.state[name], b.state[name]), f"state field {name} differs"
    for name in a.stats:
        assert _same(a.stats[name], b.stats[name]), f"statistic {name} differs"
    assert _same(a.strobes, b.strobes)
    assert a.histories.keys() == b.histories.keys()
    for i, h in a.histories.items():
        for ch, values in h.items():
            assert _same(values, b.histories[i][ch]), f"history {i} {ch} differs"


def _pair(settings: dict, **kw):
    scalar = run({**settings, "kernel_variant": "scalar"}, n=N, **kw)
    lane = run({**settings, "kernel_variant": "lanes"}, n=N, **kw)
    return scalar, lane


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_lanes_bit_identical_to_scalar(precision):
    settings = _mixed(precision)
    scalar, lane = _pair(settings, history_ids=[0, 5, 22], threads=1)
    # the case is what it claims: impacts (substeps), both flanks, several lane groups
    assert np.nanmax(scalar.stats["impacts_drive"]) > 0
    assert np.nanmax(scalar.stats["frac_back"]) > 0
    cols = keys.resolve({**settings, "kernel_variant": "lanes"}, N)
    p = build(cols, np.arange(N), precision=precision).params
    assert len(np.unique(p["dt"])) == 2 and len(np.unique(p["damp_contact_only"])) == 2
    _assert_identical(scalar, lane)
    # chunking, threads and segments change nothing either (other lane groupings)
    again = run(
        {**settings, "kernel_variant": "lanes"},
        n=N,
        history_ids=[0, 5, 22],
        threads=2,
        chunks=3,
        segment_periods=1,
    )
    _assert_identical(scalar, again)


def test_lanes_runaway_lanes_stop_like_the_scalar_kernel():
    # a tight divergence limit: some instances run away at different steps, the others go on
    settings = {**_mixed("float64"), "divergence_limit": 6.86e-6}
    scalar, lane = _pair(settings, threads=1, segment_periods=2)
    diverged = scalar.state["diverged"] != 0
    assert 0 < diverged.sum() < N
    assert len(np.unique(scalar.state["step"][diverged])) > 1
    _assert_identical(scalar, lane)


def test_variant_selection():
    cols = keys.resolve({}, 4)
    inputs = build(cols, np.arange(4), precision="float64")
    assert engine.kernel_variant(cols, inputs, cpu=True) == "lanes"
    assert engine.kernel_variant(cols, inputs, cpu=False) == "scalar"
    scalar = keys.resolve({"kernel_variant": "scalar"}, 4)
    assert engine.kernel_variant(scalar, inputs, cpu=True) == "scalar"
    hertz = keys.resolve({"contact": "hertz"}, 4)
    h_inputs = build(hertz, np.arange(4), precision="float64")
    assert lanes.unsupported(h_inputs.params) is not None
    assert engine.kernel_variant(hertz, h_inputs, cpu=True) == "scalar"
    forced = keys.resolve({"contact": "hertz", "kernel_variant": "lanes"}, 4)
    with pytest.raises(InputError, match="kernel_variant = lanes"):
        engine.kernel_variant(forced, h_inputs, cpu=True)
    with pytest.raises(InputError, match="CPU only"):
        engine.kernel_variant(keys.resolve({"kernel_variant": "lanes"}, 4), inputs, cpu=False)


def test_plan_groups_equal_loop_integers_and_pads():
    cols = keys.resolve({"warmup_periods": [2, 3, 3, 2, 3]}, 5)
    inputs = build(cols, np.arange(5), precision="float64")
    idx = lanes.plan(inputs.params, inputs.state, 4)
    assert idx.shape == (2, 4)
    warmup = inputs.params["warmup"]
    for row in idx:
        assert len(np.unique(warmup[row])) == 1
    assert sorted(set(idx.ravel().tolist())) == [0, 1, 2, 3, 4]
    # the short groups repeat their last row
    assert sorted(idx.tolist()) == [[0, 3, 3, 3], [1, 2, 4, 4]]


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_lanes_double_sided_impact_mix_bit_identical(precision):
    # the default study's model at 36,000 r/h (double-sided impacts in most instances: several
    # lanes of a group change contact state in the same steps, others not), two substep counts
    # (two lane groups, one padded): the lanes' impact substeps give the scalar kernel's bits
    n = 11
    settings = {
        "wm_phases": "random",
        "te_amplitude": 4e-6,
        "roughness_rms": 2e-6,
        "drive_stiffness": 5e4,
        "drive_damping": 20.0,
        "speed_rph": 36000.0,
        "load": np.where(np.arange(n) % 2 == 0, 150.0, 0.0),
        "D": 1.1 + 0.08 * np.arange(n),
        "impact_substeps": np.where(np.arange(n) < 7, 8, 3),
        "warmup_periods": 1,
        "record_periods": 3,
        "precision": precision,
    }
    scalar = run({**settings, "kernel_variant": "scalar"}, n=n, history_ids=[1, 8], threads=1)
    lane = run({**settings, "kernel_variant": "lanes"}, n=n, history_ids=[1, 8], threads=1)
    assert np.nanmin(scalar.stats["impacts_drive"]) > 0
    assert np.sum(scalar.stats["impacts_back"] > 0) > n // 2
    _assert_identical(scalar, lane)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_lanes_lyapunov_bit_identical(precision):
    # lyapunov = on in the lanes: the tangent vector through the plain steps and the impact
    # substeps, the renormalisation and the exponent's accumulators; a mix with it off
    # (two lane groups) and a few instances running away
    settings = {
        **_mixed(precision),
        "lyapunov": np.where(np.arange(N) % 5 == 0, "off", "on"),
        "divergence_limit": np.where(np.arange(N) % 7 == 3, 6.86e-6, 1e-3),
    }
    cols = keys.resolve({**settings, "kernel_variant": "lanes"}, N)
    assert lanes.unsupported(build(cols, np.arange(N), precision=precision).params) is None
    scalar, lane = _pair(settings, history_ids=[0, 6], threads=1)
    assert np.isfinite(scalar.stats["lle"]).sum() > N // 2
    assert 0 < (scalar.state["diverged"] != 0).sum() < N
    assert np.nanmax(scalar.stats["impacts_drive"]) > 0
    _assert_identical(scalar, lane)


def test_lane_bench_cases():
    from gearsweep.bench import lanes as lane_bench

    cfgs = lane_bench.configs([16], [1], 64, widths=False, cases=["paper case 2 steady, LLE"])
    assert [(c.impl, c.precision) for c in cfgs] == [
        ("Warp scalar", "float32"),
        ("Warp lanes K=8", "float32"),
        ("Warp scalar", "float64"),
        ("Warp lanes K=4", "float64"),
    ]
    # every case is a model the lane kernel covers (else kernel_variant = lanes is an error)
    for case, extra in lane_bench.CASES.items():
        cols = keys.resolve({**extra, "kernel_variant": "lanes"}, 2)
        params = build(cols, np.arange(2), precision="float64").params
        assert lanes.unsupported(params) is None, case
    with pytest.raises(SystemExit):
        lane_bench.main(["--cases", "no such case"])
    with pytest.raises(SystemExit):
        lane_bench.main(["--adaptive", "-1"])


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_lanes_adaptive_settling_bit_identical(precision):
    # adaptive settling in the lanes: one lane group holds lanes that settle at different
    # blocks (per-instance minimum warm-up), lanes that never settle (run to the maximum) and
    # one that runs away; a settled lane records and stops while the others of its group go on
    n = 9
    settings = {
        "wm_phases": "random",
        "te_amplitude": 4e-6,
        "roughness_rms": 2e-6,
        "drive_stiffness": 5e4,
        "drive_damping": 20.0,
        "lyapunov": "on",
        "speed_rph": 18000.0,
        "load": [0.0, 0.0, 150.0, 150.0, 0.0, 150.0, 150.0, 0.0, 150.0],
        "D": [1.1, 1.5, 1.9, 1.3, 1.7, 1.5, 1.2, 1.8, 1.4],
        "settling": "adaptive",
        "warmup_periods": [8, 16, 8, 24, 8, 32, 8, 16, 8],
        "record_periods": 6,
        "poincare_points": 8,
        "settle_block_periods": 8,
        "max_warmup_periods": 48,
        "settle_tau_multiple": 0.0,
        "divergence_limit": np.where(np.arange(n) == 6, 6.9e-6, 1e-3),
        "precision": precision,
    }
    cols = keys.resolve({**settings, "kernel_variant": "auto"}, n)
    inputs = build(cols, np.arange(n), precision=precision)
    assert engine.kernel_variant(cols, inputs, cpu=True) == "lanes"

    def pair(**kw):
        return tuple(run({**settings, "kernel_variant": v}, n=n, **kw) for v in ("scalar", "lanes"))

    scalar, lane = pair(history_ids=[0, 3, 6], threads=1)
    s = scalar.stats
    live = scalar.state["diverged"] == 0
    assert (scalar.state["diverged"] != 0).sum() == 1
    assert len(np.unique(s["settle_periods"][live & s["settled"]])) >= 3
    assert (live & ~s["settled"]).any()
    width = lanes.DEFAULT_LANES[precision]
    first = np.arange(width)  # the first lane group: different blocks, unsettled and settled
    assert len(np.unique(s["settle_periods"][first])) >= 3
    _assert_identical(scalar, lane)
    if precision == "float64":
        # histories from t = 0 (a history start other than the warm-up) and other chunks
        kw = {"history_ids": [0, 3, 6], "history_from_start": True}
        scalar, lane = pair(threads=1, **kw)
        assert scalar.histories[0]["t"][0] == 0.0
        _assert_identical(scalar, lane)
        _assert_identical(scalar, run({**settings, "kernel_variant": "lanes"}, n=n, chunks=2, **kw))
