"""Label convergence (issue 19, part 2): ``gearsweep converge`` reruns a stratified subsample of
a dataset with a doubled warm-up, a doubled record, dt/2 and all three; the reruns rebuild each
instance exactly (a variant that changes nothing reproduces the labels bit for bit)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from gearsweep.kernels.regime import CHAOS_TOL
from gearsweep.study.analysis import converge as stats
from gearsweep.study.analysis import maps
from gearsweep.study.cli import main
from gearsweep.study.config import keys
from gearsweep.study.run import converge

#: A small study (1 x 2 x 2 cells x 4 replicates) of the default study's model at the speeds
#: where periodic orbits settle within 30 mesh periods: a mix of periodic-DSI, subharmonic,
#: chaotic and aperiodic labels in about a second.
TEXT = """\
name = "conv"
seed = 2024
replicates = 4

[model]
wm_phases = "random"
lyapunov = "on"
te_amplitude = 4e-6
roughness_rms = 2e-6
ramp_time = 0.0
drive_stiffness = 5e4
drive_damping = 20.0

[grid]
D = [1.5]
speed_rph = [54000, 72000]
load = [0.0, 150.0]

[random.backlash]
dist = "truncnormal"
mean = 5e-6
std = 0.5e-6
low = 4e-6
high = 6e-6

[random.mesh_damping]
dist = "uniform"
low = 2000.0
high = 3000.0

[sampling]
method = "sobol"

[integration]
warmup_periods = 30
record_periods = 15
part_size = 5

[histories]
replicates = [0]
samples_per_period = 8
"""


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """The small study, run (16 instances in 4 parts)."""
    tmp = tmp_path_factory.mktemp("converge")
    study = tmp / "conv.toml"
    study.write_text(TEXT)
    root = tmp / "data"
    assert main.main(["-q", "run", str(study), "--output", str(root)]) == 0
    return root


def _bits(values) -> list:
    arr = np.asarray(values)
    return [x.tobytes() for x in arr] if arr.dtype.kind in "fiub" else [str(x) for x in arr]


def test_stratified_sample_covers_every_cell_and_is_seeded():
    cell = np.concatenate([np.full(k, c) for c, k in enumerate([1, 3, 8, 20, 2])])
    inst = np.arange(len(cell)) * 7 + 3
    for n in (1, 5, 9, 17, 34, 1000):
        ids = stats.stratified_sample(cell, inst, n, seed=4)
        got = cell[np.searchsorted(inst, ids)]
        assert set(got) == set(cell)  # every cell
        assert len(ids) == min(max(n, 5), len(inst)) == len(set(ids))
        assert set(ids) <= set(inst) and list(ids) == sorted(ids)
        counts = np.bincount(got, minlength=5)
        assert (counts <= np.bincount(cell)).all()
        np.testing.assert_array_equal(ids, stats.stratified_sample(cell, inst, n, seed=4))
    # the big cell gets the most, in proportion
    counts = np.bincount(cell[np.searchsorted(inst, stats.stratified_sample(cell, inst, 17, 0))])
    assert counts.argmax() == 3 and counts.sum() == 17
    a, b = (stats.stratified_sample(cell, inst, 9, seed=s) for s in (1, 2))
    assert not np.array_equal(a, b)


def test_rerun_columns_change_only_the_varied_keys(dataset):
    prep = converge.prepare(dataset, converge.ConvergeOptions(sample=6, seed=3))
    assert len(prep.ids) == 6 and set(prep.original["cell"]) == {0, 1, 2, 3}
    base = prep.plan.design.columns(prep.ids)
    assert prep.dt.dtype == np.float64 and (prep.dt > 0).all()
    np.testing.assert_array_equal(prep.dt, prep.original["dt"].to_numpy())
    for variant in (*converge.VARIANTS, converge.SAME):
        cols = converge.rerun_columns(prep, variant)
        changed = variant.changed()
        assert set(cols) == set(base)
        for name, values in cols.items():
            if name not in changed:
                assert _bits(values) == _bits(base[name]), (variant.name, name)
        if variant.warmup != 1:
            np.testing.assert_array_equal(cols["warmup_periods"], 2 * base["warmup_periods"])
        if variant.record != 1:
            np.testing.assert_array_equal(cols["record_periods"], 2 * base["record_periods"])
        if variant.dt_divisor != 1:
            assert np.isnan(base["dt"]).all()  # the study asked for dt = auto ...
            assert _bits(cols["dt"]) == _bits(prep.dt / 2)  # ... the rerun sets half of it
    assert converge.SAME.changed() == {}
    assert set(converge.BY_NAME["all"].changed()) == {*converge.WARMUP_KEYS, "record_periods", "dt"}


def test_max_warmup_periods_is_doubled_where_the_key_exists():
    adaptive = ("max_warmup_periods",) if "max_warmup_periods" in keys.KEYS else ()
    assert ("warmup_periods", *adaptive) == converge.WARMUP_KEYS


def test_a_variant_that_changes_nothing_reproduces_the_labels(dataset):
    options = converge.ConvergeOptions(sample=16, variants=(converge.SAME,), threads=2)
    result = converge.converge(dataset, options)
    old, new = result.prepared.original, result.reruns["same"]
    assert len(old) == 16  # every instance
    assert old["regime"].nunique() >= 3  # a mix of labels (periodic ones among them)
    for name in converge.KEPT:
        assert _bits(new[name]) == _bits(old[name]), name
    assert _bits(new["dt"]) == _bits(old["dt"])
    row = result.agreement.iloc[0]
    assert row["share"] == 1.0 and row["unchanged"] == 16 and row["changed"] == "none"
    assert (result.confusion["old"] == result.confusion["new"]).all()
    cells = result.cells
    assert (cells["shift"] == 0).all() and not cells["beyond_half_width"].any()
    assert ((cells["shift_low"] <= 0) & (cells["shift_high"] >= 0)).all()
    floor = result.floor.set_index("source")
    assert floor.loc["same", "n"] == floor.loc["sample", "n"] == floor.loc["dataset", "n"] > 0


def test_the_dt_half_rerun_runs_at_half_the_step(dataset):
    options = converge.ConvergeOptions(sample=4, variants=(converge.BY_NAME["dt_half"],))
    result = converge.converge(dataset, options)
    new = result.reruns["dt_half"]
    assert _bits(new["dt"]) == _bits(result.prepared.dt / 2)  # exactly half
    assert result.dt_change["n"] <= 4


def test_paired_interval_contains_0_for_identical_labels_and_excludes_it_for_a_shift():
    rng = np.random.default_rng(1)
    for x in (np.zeros(30, bool), np.ones(30, bool), rng.random(30) < 0.4):
        d, lo, hi = stats.newcombe_paired(x, x)
        assert d == 0 and lo <= 0 <= hi
    before = np.zeros(40, bool)
    after = before.copy()
    after[:20] = True
    d, lo, hi = stats.newcombe_paired(before, after)
    assert d == 0.5 and 0 < lo < 0.5 < hi <= 1
    d2, lo2, hi2 = stats.newcombe_paired(after, before)  # mirrored
    assert (d2, lo2, hi2) == pytest.approx((-d, -hi, -lo))
    # a paired table: narrower than the independent-samples interval of the same margins
    b = np.array([1] * 19 + [0] * 22, bool)
    a = np.array([1] * 14 + [0] * 27, bool)
    d, lo, hi = stats.newcombe_paired(b, a)
    assert d == pytest.approx(-5 / 41) and lo < d < hi < 0
    assert all(math.isnan(v) for v in stats.newcombe_paired([], []))


def test_cell_shift_flags_a_shift_beyond_the_map_half_width():
    full = pd.DataFrame(
        {
            "cell": np.repeat([0, 1], 50),
            "regime": ["periodic-NI"] * 100,
            "impact_class": ["NI"] * 100,
        }
    )
    old = full.iloc[[0, 1, 2, 3, 50, 51]].reset_index(drop=True)
    new = old.copy()
    new.loc[:3, "regime"] = "chaotic"  # cell 0: every rerun turns unstable
    cells = stats.cell_shift(full, old, new).set_index("cell")
    assert cells.loc[0, "shift"] == 1.0 and cells.loc[0, "beyond_half_width"]
    assert cells.loc[0, "shift_excludes_0"]
    assert cells.loc[1, "shift"] == 0.0 and not cells.loc[1, "beyond_half_width"]
    assert cells.loc[0, "half_width_full"] == pytest.approx(maps.wilson(0, 50)[2] / 2)


def test_lle_floor_counts_only_periodic_orbits():
    frame = pd.DataFrame(
        {
            "regime": ["periodic-NI"] * 96 + ["subharmonic"] * 4 + ["chaotic"] * 10,
            "lle_per_period": list(np.linspace(-0.1, 0.0, 96)) + [0.02] * 4 + [0.5] * 10,
        }
    )
    floor = stats.lle_floor(frame)
    assert floor["n"] == floor["n_periodic"] == 100
    assert floor["above"] == 4 and floor["false_positive_rate"] == 0.04
    assert floor["fpr_low"] < 0.04 < floor["fpr_high"]
    assert floor["max"] == 0.02 and floor["threshold"] == CHAOS_TOL
    assert floor["p95"] == pytest.approx(np.percentile(frame["lle_per_period"][:100], 95))
    none = stats.lle_floor(frame.assign(lle_per_period=np.nan))
    assert none["n"] == 0 and math.isnan(none["p99"])
    change = stats.lle_dt_change(frame, frame.assign(lle_per_period=frame["lle_per_period"] / 2))
    assert change["n"] == 100 and change["ratio"] == pytest.approx(0.5)


def test_report_warns_where_the_threshold_sits_in_the_noise():
    """The stability section states the chaos threshold's false-positive rate on the dataset's
    own periodic orbits, and warns only where its Wilson interval lies above 1 %."""
    from gearsweep.study.report.stability import chaos_floor

    quiet = pd.DataFrame(
        {"regime": ["periodic-DSI"] * 200, "lle_per_period": np.linspace(-0.02, 0.0, 200)}
    )
    assert chaos_floor(quiet)["warn"] is False and chaos_floor(quiet)["above"] == 0
    noisy = quiet.assign(lle_per_period=np.linspace(-0.05, 0.05, 200))  # half above 0.01
    assert chaos_floor(noisy)["warn"] is True
    assert chaos_floor(quiet.assign(lle_per_period=np.nan)) is None  # lyapunov = off


def test_cli_writes_strict_json_and_csvs(dataset, tmp_path, capsys):
    out = tmp_path / "conv"
    argv = ["converge", str(dataset), "--sample", "4", "--seed", "5", "-o", str(out)]
    assert main.main(argv) == 0
    printed = capsys.readouterr().out
    assert "unchanged share" in printed and "LLE noise floor" in printed
    for name in ("agreement", "confusion", "cells", "lle_floor", "reruns"):
        assert (out / f"{name}.csv").stat().st_size > 0
    assert (out / "converge_shift.png").stat().st_size > 0

    def refuse(token):
        raise AssertionError(f"non-strict JSON constant {token}")

    data = json.loads((out / "converge.json").read_text(), parse_constant=refuse)
    assert [v["variant"] for v in data["variants"]] == ["warmup_x2", "record_x2", "dt_half", "all"]
    assert data["sample"]["n"] == 4 and data["sample"]["per_cell_min"] == 1
    assert data["shift_variant"] == "all" and len(data["cells"]) == 4
    assert data["lle_floor"]["threshold"] == CHAOS_TOL
    assert main.main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out, parse_constant=refuse)["hash"] == data["hash"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--sample", "0"], "--sample 0: allowed N >= 1"),
        (["--seed", "-1"], "--seed -1: allowed 0 <= S < 2**63"),
        (["--variants", "twice"], "--variants 'twice': allowed a comma list of"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(dataset, tmp_path, capsys, extra, message):
    assert main.main(["converge", str(dataset), "-o", str(tmp_path / "x"), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_a_missing_dataset_is_refused(tmp_path, capsys):
    assert main.main(["converge", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0]
