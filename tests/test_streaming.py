"""Streaming analysis (issue 23, item 4): the report, the notebook ``maps``, ``sensitivity`` and
``compare`` read only the columns they need (each part checked whole, then projected); the
tables they compute from the projected read equal those from the whole table, bit for bit.
The golden study's design with 16 replicates and short windows (64 instances: a 2 x 2 grid,
drawn backlash and mesh damping)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gearsweep.study.analysis import compare, maps, sensitivity
from gearsweep.study.cli import main
from gearsweep.study.dataset.read import load
from gearsweep.study.report import build

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def golden(tmp_path_factory) -> Path:
    """The dataset, run once (sensitivity's given-data indices need 50 instances)."""
    tmp = tmp_path_factory.mktemp("streaming")
    text = (DATA / "golden_study.toml").read_text()
    for old, new in (
        ("replicates = 4", "replicates = 16"),
        ('lyapunov = "on"', 'lyapunov = "off"'),
        ("warmup_periods = 20", "warmup_periods = 5"),
        ("record_periods = 10", "record_periods = 5"),
    ):
        assert old in text
        text = text.replace(old, new)
    study = tmp / "streaming.toml"
    study.write_text(text)
    out = tmp / "streaming"
    assert main.main(["-q", "run", str(study), "--output", str(out)]) == 0
    return out


def _setting(data, name: str) -> float | None:
    """A fixed setting as a float (None where it is not one number: swept)."""
    value = data.setting(name)
    return float(value) if isinstance(value, int | float) else None


def _map_tables(data) -> dict[str, pd.DataFrame]:
    """Every table of the report's map section of ``data`` over its two grid axes."""
    spec = maps.map_spec(
        data.frame,
        data.grid_axes,
        grid_axes=data.grid_axes,
        drawn_axes=data.drawn_axes,
        units=data.units,
    )
    labels = maps.regime_labels(data.frame)
    return {
        "probability": maps.probability_map(data.frame, spec, labels, old_rule=True),
        "severity": maps.severity_maps(
            data.frame,
            spec,
            load=_setting(data, "load"),
            te_amplitude=_setting(data, "te_amplitude"),
            n_boot=200,
        ),
        "median": maps.median_map(data.frame, spec, "dte_rms", n_boot=200),
        "classes": maps.class_counts(data.frame),
    }


def test_report_reads_fewer_columns_same_maps(golden):
    """The report's projection holds far fewer columns than the dataset, every column
    ``maps.COLUMNS`` names, and gives the same map tables as the whole table."""
    whole = load(golden)
    columns = build.report_columns(str(golden), ["dte_rms"], None, None)
    part = load(golden, columns=columns)
    assert set(part.frame.columns) < set(whole.frame.columns)
    assert len(part.frame.columns) < len(whole.frame.columns) / 3
    assert set(maps.COLUMNS) <= set(part.frame.columns)
    assert part.grid_axes == whole.grid_axes and part.drawn_axes == whole.drawn_axes
    assert list(part.empty().columns) == list(whole.frame.columns)
    pd.testing.assert_frame_equal(part.frame, whole.frame[part.frame.columns])
    new, old = _map_tables(part), _map_tables(whole)
    for name in old:
        pd.testing.assert_frame_equal(new[name], old[name], check_exact=True, obj=name)


def test_report_columns_none_where_sections_read_more(golden, tmp_path):
    """A paper section (many statistics) reads every column."""
    assert build.report_columns(str(golden), ["dte_rms"], True, None) is None
    assert build.report_columns(str(tmp_path / "nothing"), ["dte_rms"], None, None) is None


def test_numeric_columns_as_the_frame_had(golden):
    """``Data.numeric_columns`` (from the schema, also the columns not read) lists exactly
    the numeric, non-boolean columns of the whole frame."""
    whole = load(golden)
    frame = whole.frame
    old = [
        c
        for c in frame.columns
        if pd.api.types.is_numeric_dtype(frame[c]) and not pd.api.types.is_bool_dtype(frame[c])
    ]
    part = load(golden, columns=["regime"])
    assert part.numeric_columns() == old
    assert dataclasses.replace(whole, schema=None).numeric_columns() == old  # a built frame
    assert "dte_rms" not in part.frame and "dte_rms" in part.numeric_columns()


def test_sensitivity_and_compare_same_from_projection(golden):
    """``sensitivity.analyze`` and ``compare.compare`` on their projections equal the whole
    table's results."""
    of = ["irregular", "dte_rms"]
    whole = load(golden)
    part = load(golden, columns=sensitivity.columns(of))
    assert len(part.frame.columns) < len(whole.frame.columns) / 3

    def sens(data):
        return sensitivity.analyze(
            data.frame,
            grid=data.grid_axes,
            drawn=data.drawn_axes,
            method="sobol",
            replicates=16,
            of=of,
            resamples=20,
            permutations=19,
        )

    pd.testing.assert_frame_equal(sens(part), sens(whole), check_exact=True)
    stats = ["dte_rms"]
    part = load(golden, columns=compare.columns(stats))
    new = compare.compare(part.frame, part.frame, part.grid_axes, of=stats, n_boot=200)
    old = compare.compare(whole.frame, whole.frame, whole.grid_axes, of=stats, n_boot=200)
    pd.testing.assert_frame_equal(new, old, check_exact=True)


def test_notebook_maps_from_projection_equal_the_whole_tables(golden):
    """``gearsweep.maps`` (its own projected read) gives the tables computed from the whole
    table."""
    import gearsweep

    whole = load(golden)
    spec = maps.map_spec(
        whole.frame,
        whole.grid_axes,
        grid_axes=whole.grid_axes,
        drawn_axes=whole.drawn_axes,
        units=whole.units,
    )
    old = maps.probability_map(whole.frame, spec, [])
    old = old[old["label"] == "irregular"].drop(columns="label").reset_index(drop=True)
    pd.testing.assert_frame_equal(gearsweep.maps(golden, of="irregular"), old, check_exact=True)
    old = maps.median_map(whole.frame, spec, "dte_rms", n_boot=200)
    new = gearsweep.maps(golden, of="dte_rms", n_boot=200)
    pd.testing.assert_frame_equal(new, old, check_exact=True)


@pytest.mark.parametrize("command", ["sensitivity", "compare"])
def test_of_names_are_checked_against_every_column(golden, command, capsys):
    """A projected read still checks ``--of`` against every column of the dataset: a
    statistic it did not read is suggested."""
    datasets = [str(golden)] * (2 if command == "compare" else 1)
    assert main.main([command, *datasets, "--of", "force_sd", "--json"]) == 2
    err = capsys.readouterr().err
    assert "'force_sd' is not a numeric column" in err and "did you mean 'force_std'" in err


def _percentile_bootstrap(x: np.ndarray, n_boot: int, rng: np.random.Generator) -> tuple:
    """The percentile bootstrap of the median as bootstrap_median computed it before the
    order-statistic branch (the reference for small n)."""
    meds = np.median(x[rng.integers(0, len(x), size=(n_boot, len(x)))], axis=1)
    return tuple(float(v) for v in np.percentile(meds, [2.5, 97.5]))


@pytest.mark.parametrize("n", [2, 32, maps.ORDER_STAT_N])
def test_median_interval_up_to_the_threshold_is_the_bootstrap(n):
    """Up to ORDER_STAT_N values the interval is the percentile bootstrap, bit for bit, and it
    draws the same resamples from a shared generator (the default study's tables unchanged)."""
    x = np.random.default_rng(n).lognormal(size=n)
    shared = np.random.default_rng(7)
    med, lo, hi, k = maps.bootstrap_median(x, n_boot=200, rng=shared)
    ref = np.random.default_rng(7)
    assert (lo, hi) == _percentile_bootstrap(x, 200, ref)
    assert med == float(np.median(x)) and k == n
    assert shared.integers(0, 2**62) == ref.integers(0, 2**62)


def test_median_interval_above_the_threshold_covers_at_95_percent():
    """Above ORDER_STAT_N the binomial order-statistic interval covers the known median of a
    skewed distribution (exponential: ln 2) in about 95 % of samples, never below 95 % by more
    than the Monte Carlo error of 1000 samples (3 sigma = 0.021), and it is what
    bootstrap_median returns there."""
    rng = np.random.default_rng(3)
    n = maps.ORDER_STAT_N + 1
    hits = 0
    for _ in range(1000):
        x = rng.exponential(size=n)
        lo, hi = maps.median_interval(x)
        hits += lo <= np.log(2) <= hi
    assert 0.929 <= hits / 1000 <= 0.98
    x = rng.exponential(size=n)
    assert maps.bootstrap_median(x)[1:3] == maps.median_interval(x)


def test_median_interval_agrees_with_the_bootstrap_at_large_n():
    """At n = 3000 the order-statistic interval's ends lie within a tenth of the interval's
    width of the percentile bootstrap's (2000 resamples)."""
    x = np.random.default_rng(5).normal(size=3000)
    lo, hi = maps.median_interval(x)
    blo, bhi = _percentile_bootstrap(x, 2000, np.random.default_rng(0))
    assert abs(lo - blo) < 0.1 * (bhi - blo) and abs(hi - bhi) < 0.1 * (bhi - blo)


def test_sensitivity_in_blocks_equals_one_block(golden, monkeypatch):
    """The decomposition's resamples and permutations computed a few rows at a time
    (``BLOCK_VALUES``, bounded memory) give the table of one block, bit for bit."""
    data = load(golden, columns=sensitivity.columns(["irregular", "dte_rms"]))

    def sens():
        return sensitivity.analyze(
            data.frame,
            grid=data.grid_axes,
            drawn=data.drawn_axes,
            method="sobol",
            replicates=16,
            of=["irregular", "dte_rms"],
            resamples=30,
            permutations=39,
        )

    whole = sens()
    assert (whole["method"] == "anova").any()
    monkeypatch.setattr(sensitivity, "BLOCK_VALUES", 7 * len(data.frame))
    pd.testing.assert_frame_equal(sens(), whole, check_exact=True)


def test_pawn_of_ranked_output_is_the_median_ks_distance():
    """PAWN, from the output ranked once and reused for every permutation, is the median over
    groups of scipy's two-sample KS statistic, ties included."""
    from scipy import stats

    gen = np.random.default_rng(2)
    y = np.round(gen.normal(size=300), 1)  # ties
    group = gen.integers(0, 4, size=300)
    ks = [stats.ks_2samp(y[group == k], y).statistic for k in range(4)]
    res = sensitivity.pawn_given_data(
        group[:, None].astype(float), y, ["g"], resamples=10, seed=0, permutations=19
    )
    assert res["pawn"][0][0] == pytest.approx(np.median(ks), rel=1e-12)
