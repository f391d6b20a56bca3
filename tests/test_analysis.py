"""The overnight-sweep analysis: sensitivity indices against the analytic Ishigami values and
on a kernel study with a parameter that provably has no effect, Newcombe's interval against
the published example, compare and export through the CLI, polars reading a dataset."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pandas as pd
import pytest
from scipy.stats import chi2_contingency
from test_study_common import error_lines

import gearsweep
from gearsweep.study.analysis import compare, sensitivity
from gearsweep.study.cli import main
from gearsweep.study.config import sampling

SALTELLI = {"method": "saltelli", "scramble": True, "strength": 1, "optimization": "none"}
#: Ishigami (a = 7, b = 0.1) on [-pi, pi]^3: first-order and total Sobol indices.
ISHIGAMI_S1 = (0.3139, 0.4424, 0.0)
ISHIGAMI_ST = (0.5576, 0.4424, 0.2437)


def write_study(directory, text: str, name: str = "study.toml"):
    path = directory / name
    path.write_text(text)
    return path


def ishigami(x: np.ndarray) -> np.ndarray:
    return np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])


def test_sobol_indices_of_ishigami_match_the_analytic_values():
    u = sampling.unit_draws(SALTELLI, 3, 4096 * 5, seed=3, cell=0)
    y = ishigami(-np.pi + 2 * np.pi * u)
    res = sensitivity.sobol_saltelli(y, ["x1", "x2", "x3"], resamples=300, seed=1)
    for index, exact in (("S1", ISHIGAMI_S1), ("ST", ISHIGAMI_ST)):
        value, low, high = res[index]
        assert np.all(np.abs(value - exact) < 0.02), (index, value)
        assert np.all((low <= exact) & (exact <= high)), (index, low, high)


def test_pawn_excess_separates_an_effect_from_none():
    """x0 acts on a 0/1 output, a uniform input and a 3-level one do not: x0's excess is far
    above its null in every data set; the two without effect test positive at about the 5 %
    level over 20 data sets (40 tests) and their intervals cover 0 about 95 % of the time."""
    false_positive = not_covered = 0
    for seed in range(20):
        gen = np.random.default_rng(seed)
        x = np.column_stack([gen.uniform(size=800), gen.uniform(size=800), gen.integers(0, 3, 800)])
        y = (x[:, 0] + 0.3 * gen.normal(size=800) > 0.7).astype(float)  # only x0 acts
        res = sensitivity.pawn_given_data(
            x, y, ["x0", "none", "level"], resamples=100, seed=seed, permutations=99
        )
        value, low, high, p = res["pawn_excess"]
        assert low[0] > 0.1 and p[0] == pytest.approx(0.01)  # above all 99 permutations
        assert np.all(res["pawn_null"][0] > 0)  # the finite-sample bias the excess removes
        false_positive += int((p[1:] < 0.05).sum())
        not_covered += int(((low[1:] > 0) | (high[1:] < 0)).sum())
    # Binomial(40, 0.05): P(>= 6) = 0.014
    assert false_positive <= 5 and not_covered <= 5, (false_positive, not_covered)


def factorial(seed: int, effect: float, reps: int = 8) -> pd.DataFrame:
    """A 5 x 3 x 2 factorial (D x speed x load) of a 0/1 flag whose probability rises with
    speed and falls by ``effect`` per unit D; load and the drawn ``bl`` do nothing."""
    gen = np.random.default_rng(seed)
    d, speed, load = (a.ravel() for a in np.meshgrid([1.1, 1.3, 1.5, 1.7, 1.9], [1, 2, 3], [0, 1]))
    d, speed, load = (np.repeat(a, reps) for a in (d, speed, load))
    prob = 0.2 + 0.25 * (speed - 1) - effect * (d - 1.5)
    flag = (gen.random(len(d)) < prob).astype(float)
    return pd.DataFrame(
        {"D": d, "speed_rph": speed, "load": load, "y": flag, "bl": gen.random(len(d))}
    )


def test_stratified_permutation_stays_within_its_strata():
    strata = np.random.default_rng(0).integers(0, 4, 50)
    perm = sensitivity.stratified_permutation(np.random.default_rng(1), strata)
    assert sorted(perm) == list(range(50)) and np.all(strata[perm] == strata)
    assert np.any(perm != np.arange(50))


def test_factorial_decomposition_is_exact_on_additive_cell_means():
    # y = a(D) + b(load), identical replicates: main shares 2/3 and 1/3, nothing else
    d, load = (a.ravel() for a in np.meshgrid(np.arange(5), np.arange(2)))
    codes = np.column_stack([np.repeat(d, 3), np.repeat(load, 3)])
    y = codes[:, 0] + 2.0 * codes[:, 1]  # var a = 2, var b = 1
    labels, kinds, (share, low, high, p) = sensitivity.factorial_decomposition(
        codes, y.astype(float), ["D", "load"], resamples=20, seed=0, permutations=19
    )
    assert labels == ["D", "load", "D:load", sensitivity.WITHIN]
    assert kinds == ["main", "main", "interaction", "within"]
    np.testing.assert_allclose(share, [2 / 3, 1 / 3, 0.0, 0.0], atol=1e-12)
    assert share.sum() == pytest.approx(1.0)
    assert p[0] == pytest.approx(0.05) and p[1] == pytest.approx(0.05)  # above all 19


def test_resamples_without_variance_are_left_out_of_the_interval():
    """A rare outcome: one 1 among 16 rows of a 2 x 2 factorial. A resample that does not draw
    it has no variance and no shares; the interval is the percentiles of the others (it was
    NaN), and equals them exactly."""
    codes = np.array([(a, b) for a in range(2) for b in range(2) for _ in range(4)])
    y = np.zeros(16)
    y[0] = 1.0
    _, _, (share, low, high, _) = sensitivity.factorial_decomposition(
        codes, y, ["a", "b"], resamples=200, seed=3, permutations=9
    )
    assert np.isfinite(low).all() and np.isfinite(high).all()
    assert (low <= high).all() and (low >= -1).all() and (high <= 1 + 1e-12).all()
    # the same resamples by hand: a 0/1 output's resample holds Binomial(n_c, k_c / n_c) 1s in
    # each cell, as the decomposition draws them; each varying resample's shares from its rows
    flat = codes[:, 0] * 2 + codes[:, 1]
    count, ones = np.bincount(flat), np.bincount(flat, weights=y).astype(int)
    picks = np.random.default_rng(3).binomial(count, ones / count, size=(200, 4))
    varies = (picks > 0).any(axis=1)
    assert 0 < (~varies).sum() < 200  # some resamples lost the one 1
    cell_codes = np.repeat([(a, b) for a in range(2) for b in range(2)], count, axis=0)
    ratios = [
        sensitivity.factorial_decomposition(
            cell_codes,
            np.concatenate(
                [np.r_[np.ones(k), np.zeros(n - k)] for k, n in zip(row, count, strict=True)]
            ),
            ["a", "b"],
            resamples=2,
            seed=0,
            permutations=1,
        )[2][0]
        for row in picks[varies]
    ]
    np.testing.assert_allclose(low, np.percentile(ratios, 2.5, axis=0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(high, np.percentile(ratios, 97.5, axis=0), rtol=0, atol=1e-12)


def test_dealt_ones_are_the_multivariate_hypergeometric_of_a_permutation():
    """A 0/1 output's 1s per group when labels are permuted within strata, drawn from the table
    (``dealt_ones``), follow scipy's multivariate hypergeometric law and the frequencies of
    actual row permutations (``stratified_permutation``): chi-square goodness of fit."""
    from scipy.stats import chisquare, multivariate_hypergeom

    rows = np.array([[3, 2, 4], [5, 5, 0]])  # 2 strata x 3 groups (one empty in stratum 1)
    ones = np.array([4, 6])
    dealt = sensitivity.dealt_ones(np.random.default_rng(0), rows, ones, 20000)
    assert (dealt.sum(axis=2) == ones).all() and (dealt <= rows).all()
    for s in range(2):
        support = [
            k for k in itertools.product(*(range(r + 1) for r in rows[s])) if sum(k) == ones[s]
        ]
        pmf = multivariate_hypergeom.pmf(np.array(support), rows[s], ones[s])
        seen = {k: 0 for k in support}
        for k in map(tuple, dealt[:, s]):
            seen[k] += 1
        assert chisquare(list(seen.values()), pmf * 20000).pvalue > 1e-3
    # the same law from permuted rows: stratum 0's group 0 holds its first 3 rows, and so on
    stratum = np.repeat([0, 1], rows.sum(axis=1))
    group = np.concatenate([np.repeat(np.arange(3), r) for r in rows])
    flag = np.concatenate(
        [np.r_[np.ones(k), np.zeros(r.sum() - k)] for k, r in zip(ones, rows, strict=True)]
    )
    gen = np.random.default_rng(1)
    perms = [sensitivity.stratified_permutation(gen, stratum) for _ in range(20000)]
    by_rows = np.array([np.bincount(group + 3 * stratum, flag[q], 6) for q in perms])
    for s in range(2):
        drawn = [tuple(k) for k in by_rows.reshape(-1, 2, 3)[:, s].astype(int)]
        dealt_s = [tuple(k) for k in dealt[:, s]]
        support = sorted(set(drawn) | set(dealt_s))
        table = [[drawn.count(k) for k in support], [dealt_s.count(k) for k in support]]
        assert chi2_contingency(np.array(table))[1] > 1e-3


def test_a_flag_analysed_from_counts_equals_its_rows_within_the_monte_carlo_error():
    """A 0/1 output takes the table path; the same output scaled by 2 (not 0/1: the row path)
    has the same ranks and variance shares. Observed indices agree to rounding, and p-values
    and interval ends to within the Monte Carlo error of 999 permutations and 1000 resamples."""
    f = factorial(7, 0.15, reps=12)
    kw = {"grid": ["D", "speed_rph", "load"], "drawn": ["bl"], "method": "sobol"}
    kw |= {"replicates": 12, "resamples": 1000, "seed": 4, "permutations": 999}
    counts = sensitivity.analyze(f, of=["y"], **kw)
    rows = sensitivity.analyze(f.assign(y=2 * f["y"]), of=["y"], **kw)
    rows = rows[rows["method"] != "mantel"]  # a 0/1 output only
    counts = counts[counts["method"] != "mantel"].reset_index(drop=True)
    rows = rows.reset_index(drop=True)
    assert (counts[["parameter", "method", "index"]] == rows[["parameter", "method", "index"]]).all(
        axis=None
    )
    observed = counts["index"].isin(["pawn", "main", "interaction", "within"])
    np.testing.assert_allclose(
        counts.loc[observed, "value"], rows.loc[observed, "value"], rtol=1e-12, atol=1e-15
    )
    p = counts["p"].notna()
    assert p.sum() >= 7 and ((counts.loc[p, "p"] > 0.02) & (counts.loc[p, "p"] < 0.98)).sum() >= 2
    assert (
        np.abs(counts.loc[p, "p"] - rows.loc[p, "p"]).max() < 0.07
    )  # 3.5 x the SE of a difference
    ends = counts["low"].notna()
    width = (rows.loc[ends, "high"] - rows.loc[ends, "low"]).to_numpy()
    for end in ("low", "high"):
        assert (
            np.abs(counts.loc[ends, end] - rows.loc[ends, end]).to_numpy() < 0.2 * width
        ).all(), end


def test_a_known_main_effect_is_detected_and_a_null_factorial_is_not():
    kw = {"grid": ["D", "speed_rph", "load"], "drawn": ["bl"], "method": "sobol"}
    tab = sensitivity.analyze(
        factorial(0, 0.5), **kw, replicates=8, of=["y"], resamples=50, seed=0, permutations=99
    ).set_index(["parameter", "method", "index"])
    main = tab.loc[("D", "anova", "main")]
    assert main["low"] > 0 and main["p"] < 0.05
    assert tab.loc[("D", "mantel", "trend_z"), "value"] < -2  # P falls with D
    assert tab.loc[("speed_rph", "anova", "main"), "p"] < 0.05
    assert tab.loc[("load", "anova", "main"), "p"] > 0.05
    # no effect of D: false positives at about the 5 % level over 20 seeds
    hits = {"main": 0, "trend": 0}
    for seed in range(20):
        f = factorial(100 + seed, 0.0)
        codes = np.column_stack(
            [np.unique(f[c], return_inverse=True)[1] for c in ("D", "speed_rph", "load")]
        )
        y = f["y"].to_numpy()
        dec = sensitivity.factorial_decomposition(
            codes, y, ["D", "speed_rph", "load"], resamples=10, seed=seed, permutations=99
        )
        hits["main"] += dec[2][3][0] < 0.05
        strata = codes[:, 1] * 2 + codes[:, 2]  # the cells of speed x load
        hits["trend"] += sensitivity.mantel_trend(f["D"].to_numpy(), y, strata)[1] < 0.05
    assert hits["main"] <= 3 and hits["trend"] <= 3, hits


def test_mantel_trend_matches_agresti_and_the_chi_square_of_a_2x2_table():
    # Agresti (2002), Categorical Data Analysis, 2nd ed., section 3.4: infant malformation by
    # alcohol consumption, scores 0, 0.5, 1.5, 4, 7: M^2 = 6.57, P = 0.01
    counts = [(17066, 48), (14464, 38), (788, 5), (126, 1), (37, 1)]
    x = np.repeat([0.0, 0.5, 1.5, 4.0, 7.0], [a + b for a, b in counts])
    y = np.concatenate([[0.0] * a + [1.0] * b for a, b in counts])
    z, p = sensitivity.mantel_trend(x, y, np.zeros(len(x), dtype=int))
    assert z**2 == pytest.approx(6.57, abs=0.005) and p == pytest.approx(0.0104, abs=5e-4)
    # two levels, one stratum: M^2 = (N - 1) / N x Pearson's chi-square of the 2 x 2 table
    table = np.array([[30, 10], [18, 22]])
    x = np.repeat([0.0, 0.0, 1.0, 1.0], table.ravel())
    y = np.repeat([0.0, 1.0, 0.0, 1.0], table.ravel())
    z, _ = sensitivity.mantel_trend(x, y, np.zeros(len(x), dtype=int))
    chi2 = chi2_contingency(table, correction=False)[0]
    assert z**2 == pytest.approx(chi2 * (len(x) - 1) / len(x), rel=1e-12)


def test_a_constant_output_is_undefined_not_zero():
    f = factorial(0, 0.0).assign(y=1.0)
    kw = {"grid": ["D", "speed_rph", "load"], "drawn": ["bl"], "method": "sobol"}
    tab = sensitivity.analyze(f, **kw, replicates=8, of=["y"], resamples=10, permutations=19)
    assert len(tab) and (tab["note"] == sensitivity.UNDEFINED).all()
    assert tab[["value", "low", "high", "p"]].isna().all(axis=None)


def test_a_constant_saltelli_output_is_undefined_and_bad_permutations_one_line(tmp_path, capsys):
    frame = pd.DataFrame({"cell": 0, "a": np.arange(8.0), "b": np.arange(8.0), "y": 2.0})
    tab = sensitivity.analyze(
        frame, grid=[], drawn=["a", "b"], method="saltelli", replicates=8, of=["y"]
    )
    assert set(tab["index"]) == {"S1", "ST"} and (tab["note"] == sensitivity.UNDEFINED).all()
    assert tab["value"].isna().all()
    assert main.main(["sensitivity", str(tmp_path), "--permutations", "5"]) == 2
    (line,) = error_lines(capsys.readouterr().err)
    assert "--permutations 5" in line and "19 <= N <= 100000" in line


def test_newcombe_hybrid_interval_matches_the_published_example():
    # Newcombe (1998), Stat. Med. 17, 873, table II: 56/70 - 48/80 = 0.2, method 10
    d, lo, hi = compare.newcombe(48, 80, 56, 70)
    assert d == pytest.approx(0.2)
    assert lo == pytest.approx(0.0524, abs=1e-4)
    assert hi == pytest.approx(0.3339, abs=1e-4)


SALTELLI_STUDY = """
name = "saltelli"
seed = 3
replicates = 32            # 8 base samples x (2 parameters + 2)
[model]
wm_phases = "zero"         # one roughness realisation: the output is a function of the draws
te_amplitude = 4e-6
roughness_rms = 2e-6
load = 150.0
drive_stiffness = 5e4
drive_damping = 20.0
[random.backlash]
dist = "uniform"
low = 4e-6
high = 6e-6
[random.hertz_cmax]        # linear contact: the impact damping of the Hertz law never acts
dist = "uniform"
low = 1e3
high = 5e3
[sampling]
method = "saltelli"
[integration]
warmup_periods = 10
record_periods = 10
"""


def test_saltelli_study_gives_zero_total_index_to_a_parameter_without_effect(
    tmp_path, capsys, monkeypatch
):
    study = write_study(tmp_path, SALTELLI_STUDY)
    ds = tmp_path / "ds"
    assert main.main(["run", str(study), "--output", str(ds)]) == 0
    capsys.readouterr()
    out = tmp_path / "sens"
    args = ["sensitivity", str(ds), "--of", "force_std,dte_rms", "--json", "--out", str(out)]
    assert main.main(args) == 0
    rows = pd.DataFrame(json.loads(capsys.readouterr().out))
    assert (out / "sensitivity.csv").exists() and (out / "sensitivity.png").exists()
    # --json without -o: the JSON on stdout and no file written (no ./reports)
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main.main(["sensitivity", str(ds), "--of", "force_std", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) and not any(work.iterdir())
    for stat in ("force_std", "dte_rms"):
        part = rows[rows["output"] == stat].set_index(["parameter", "index"])
        # f(A) and f(AB_i) are the same bits when parameter i has no effect: ST = 0 exactly
        assert part.loc[("hertz_cmax", "ST"), "value"] == 0.0
        s1 = part.loc[("hertz_cmax", "S1")]
        assert s1["low"] <= 0.0 <= s1["high"]
        assert part.loc[("backlash", "ST"), "low"] > 0.0


def test_saltelli_study_with_random_phases_is_refused(tmp_path, capsys):
    study = write_study(
        tmp_path, SALTELLI_STUDY.replace('wm_phases = "zero"', 'wm_phases = "random"')
    )
    assert main.main(["run", str(study), "--output", str(tmp_path / "ds")]) == 2
    (line,) = error_lines(capsys.readouterr().err)
    assert "wm_phases" in line and "saltelli" in line
    assert not (tmp_path / "ds").exists()


def test_compare_a_dataset_with_itself_and_with_a_disjoint_grid(tmp_path, capsys):
    tiny = """
name = "{name}"
seed = 1
replicates = 4
[model]
wm_phases = "random"
[grid]
load = {loads}
[integration]
warmup_periods = 2
record_periods = 2
"""
    a = write_study(tmp_path, tiny.format(name="a", loads="[0.0, 150.0]"), "a.toml")
    b = write_study(tmp_path, tiny.format(name="b", loads="[300.0]"), "b.toml")
    for study, ds in ((a, "da"), (b, "db")):
        assert main.main(["run", str(study), "--output", str(tmp_path / ds)]) == 0
    capsys.readouterr()
    da, db = str(tmp_path / "da"), str(tmp_path / "db")
    out = tmp_path / "cmp"
    assert main.main(["compare", da, da, "--of", "force_std", "--json", "--out", str(out)]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 2 and all(r["dp"] == 0 and not r["dp_excludes_0"] for r in rows)
    assert all(r["force_std_shift"] == 0 for r in rows)
    assert (out / "compare_irregular.png").exists()
    assert main.main(["compare", da, da, "--of", "force_std", "--out", str(out)]) == 0
    text = capsys.readouterr()
    assert "same settings, grid and draws" in text.out and "nan" not in text.out.lower()
    assert "150.0 N" in text.out and str(out / "compare_irregular.png") in text.err
    assert main.main(["compare", da, da, "--of", "force_sd", "--out", str(out)]) == 2
    assert "(did you mean 'force_std'?)" in capsys.readouterr().err
    assert main.main(["compare", da, db, "--out", str(out)]) == 2
    (line,) = error_lines(capsys.readouterr().err)
    assert "share no grid cell" in line


def test_export_and_readers_label_the_dataset(tmp_path, capsys):
    study = write_study(
        tmp_path,
        """
name = "labelled"
seed = 2
replicates = 3
[model]
wm_phases = "random"
[grid]
D = [1.2, 1.5, 1.8]
load = [0.0, 150.0]
[integration]
warmup_periods = 2
record_periods = 2
""",
    )
    ds = tmp_path / "ds"
    assert main.main(["run", str(study), "--output", str(ds)]) == 0
    xr_ds = gearsweep.open_dataset(ds)
    assert dict(xr_ds.sizes) == {"D": 3, "load": 2, "replicate": 3, "strobe": 32}
    assert xr_ds["dte_rms"].attrs["units"] == "m"
    table = gearsweep.open_table(ds)
    assert table["regime"].cat.ordered and table.attrs["units"]["force_std"] == "N"
    # the labelled array holds the table's values in place
    row = table.iloc[7]
    cell = xr_ds["force_std"].sel(D=row["D"], load=row["load"], replicate=row["replicate"])
    assert float(cell) == row["force_std"]
    nc = tmp_path / "out.nc"
    assert main.main(["export", str(ds), "--netcdf", str(nc)]) == 0
    import xarray as xr

    back = xr.open_dataset(nc, engine="h5netcdf")
    np.testing.assert_array_equal(back["force_std"].values, xr_ds["force_std"].values)
    assert back["force_std"].attrs["units"] == "N"
    polars = pytest.importorskip("polars")
    frame = polars.read_parquet(str(ds / "instances" / "*.parquet"))
    assert frame.height == 18 and "poincare_dte" in frame.columns
