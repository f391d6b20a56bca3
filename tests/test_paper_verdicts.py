"""The effect-size verdict rule on synthetic data where the answer is known (each of the four
verdicts), the windows the claims are tested on, invalid readings counted and never dropped
silently, the cross-case claims, and the seed's claims quoted verbatim."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from gearsweep.study.paper import seed_claims, survival, verdicts

SEED_FILE = Path(__file__).parent / "data" / "seed_000_25d661e514b9c1c8.txt"
SHARED_SEED = Path("/work/shared/seeds/000_25d661e514b9c1c8.txt")


def _case(effect: float, *, n: int = 48, noise: float = 0.03, seed: int = 0, cols=None):
    """A frame over the paper's D whose every column is 1 * (1 + effect)^((D - 1.1)/0.8) with
    multiplicative noise: the median ratio D = 1.9 / 1.1 is 1 + effect."""
    rng = np.random.default_rng(seed)
    d = np.repeat(verdicts.PAPER_D, n)
    out = {"D": d, "replicate": np.tile(np.arange(n), len(verdicts.PAPER_D))}
    for c in cols or ("omega_gear_std",):
        trend = (1.0 + effect) ** ((d - 1.1) / 0.8)
        out[c] = trend * np.exp(noise * rng.normal(size=len(d)))
    return pd.DataFrame(out)


CLAIM = verdicts.Claim("t", 1, "test: decreases with D", "omega_gear_std", -1)


def _verdict(frame, claim=CLAIM, **kw):
    tab = verdicts.evaluate_claims({1: frame}, (claim,), n_boot=300, rule="effect", **kw)
    return tab.iloc[0]


@pytest.mark.parametrize(
    ("effect", "noise", "n", "want"),
    [
        (-0.40, 0.03, 48, "reproduced"),  # 40 % lower at D = 1.9, claimed lower
        (+0.40, 0.03, 48, "opposite"),  # 40 % higher
        (+0.01, 0.03, 48, "no effect"),  # 1 %: significant rho, negligible effect
        (-0.15, 0.60, 6, "inconclusive"),  # a real effect, too few and too noisy
    ],
)
def test_each_verdict_on_known_data(effect, noise, n, want):
    r = _verdict(_case(effect, noise=noise, n=n))
    assert r["verdict"] == want, r["reason"]
    assert r["effect_lo"] <= r["effect"] <= r["effect_hi"]
    assert math.isclose(r["ratio"], 1.0 + r["effect"])
    if want != "inconclusive":  # the interval covers the true ratio
        assert r["ratio_lo"] <= 1.0 + effect <= r["ratio_hi"]


def test_significant_one_percent_is_no_effect_not_opposite():
    # the 3c: a tiny, firmly significant change must not read as a verdict
    r = _verdict(_case(+0.01, noise=0.005, n=64))
    assert r["rho_lo"] > 0.3  # rank rule alone: a firm opposite trend
    assert r["rank_verdict"] == "opposite"
    assert r["verdict"] == "no effect"


def test_threshold_is_configurable():
    frame = _case(-0.15, noise=0.01, n=64)
    assert _verdict(frame, threshold=0.10)["verdict"] == "reproduced"
    assert _verdict(frame, threshold=0.20)["verdict"] == "no effect"


def test_effect_verdict_rule_directly():
    ev = verdicts.effect_verdict
    assert ev((0.2, 0.5), (0.15, 0.3), +1, 0.1)[0] == "reproduced"
    assert ev((0.2, 0.5), (0.05, 0.3), +1, 0.1)[0] == "inconclusive"  # effect reaches into band
    assert ev((0.2, 0.5), (-0.3, -0.15), +1, 0.1)[0] == "inconclusive"  # rho and effect disagree
    assert ev((-0.5, -0.2), (-0.4, -0.2), +1, 0.1)[0] == "opposite"
    assert ev((-0.5, -0.2), (-0.4, -0.2), -1, 0.1)[0] == "reproduced"
    assert ev((0.3, 0.6), (-0.05, 0.08), -1, 0.1)[0] == "no effect"
    assert ev((math.nan, 0.1), (0.0, 0.1), 1, 0.1)[0] == "inconclusive"


def test_threshold_is_symmetric_in_the_log_ratio():
    ev = verdicts.effect_verdict
    # ratio 0.905: |log| = 0.0998 > log 1.1 = 0.0953, beyond; 1.095 is inside the band
    assert ev((-0.5, -0.2), (-0.095, -0.094), -1, 0.1)[0] == "reproduced"
    assert ev((0.2, 0.5), (0.094, 0.095), +1, 0.1)[0] == "no effect"
    # 1/1.25 and 1.25 are equally far from 1: both just beyond t = 24 %, both inside t = 26 %
    for lo, hi, sign in ((1 / 1.25 - 1, 1 / 1.25 - 1, -1), (0.25, 0.25, +1)):
        assert ev((0.3 * sign, 0.6 * sign), (lo, hi), sign, 0.24)[0] == "reproduced"
        assert ev((0.3 * sign, 0.6 * sign), (lo, hi), sign, 0.26)[0] == "no effect"
    # a relative HL shift of -100 % or below has no log ratio: beyond any threshold
    assert ev((-0.5, -0.2), (-1.5, -1.0), -1, 0.2)[0] == "reproduced"


def test_every_verdict_is_shown_at_three_thresholds_and_no_effect_states_rho():
    r = _verdict(_case(-0.15, noise=0.01, n=64))  # ratio 0.85: beyond 5 % and 10 %, not 20 %
    assert [r[verdicts.threshold_column(t)] for t in verdicts.THRESHOLDS] == [
        "reproduced",
        "reproduced",
        "no effect",
    ]
    assert r["verdict"] == r["verdict_10"]
    r = _verdict(_case(+0.01, noise=0.005, n=64))  # significant, negligible, increasing
    assert r["verdict"] == "no effect"
    assert "increasing trend" in r["reason"] and f"rho {r['rho']:+.2f}" in r["reason"]
    assert verdicts.rho_trend(0.05, -0.05, 0.15).endswith("no significant rank trend")
    assert verdicts.rho_trend(-0.76, -0.8, -0.71).endswith("a strong decreasing trend")


def test_claims_that_test_the_same_thing_count_once():
    tab = pd.DataFrame(
        {
            "claim": ["1b", "1c", "2b", "2c", "3c", "A1", "3a"],
            "case": [1, 1, 2, 2, 3, 3, 3],
            "column": [
                "startup_accel_gear_peak",
                "startup_force_max",
                "force_std",
                "torque_gear_std",
                "omega_gear_std",
                "omega_gear_std",
                "force_hf_rms",
            ],
            "verdict": [
                "opposite",
                "opposite",
                "opposite",
                "opposite",
                "no effect",
                "no effect",
                "reproduced",
            ],
        }
    )
    tests = verdicts.distinct_tests(tab).set_index("test")
    assert list(tests.index) == ["1b", "2b", "3c", "3a"]
    assert (
        tests.loc["3c", "claims"] == "3c, A1"
        and "same case 3" in tests.loc["3c", "same test because"]
    )
    assert tests.loc["2b", "claims"] == "2b, 2c" and tests.loc["2b", "verdict"] == "opposite"
    # an approximate equivalence whose claims disagree is inconclusive, both listed
    tab.loc[1, "verdict"] = "inconclusive"
    t = verdicts.distinct_tests(tab).set_index("test").loc["1b"]
    assert t["verdict"] == "inconclusive" and t["claims' verdicts"] == (
        "1b: opposite, 1c: inconclusive"
    )
    # the same (case, column) gets the same bootstrap: identical intervals and verdicts
    frames = {3: _case(-0.4, cols=("omega_gear_std",))}
    ev = verdicts.evaluate_claims(frames, n_boot=200, rule="effect").set_index("claim")
    assert ev.loc["A1", ["rho_lo", "rho_hi", "ratio_lo", "ratio_hi"]].tolist() == (
        ev.loc["3c", ["rho_lo", "rho_hi", "ratio_lo", "ratio_hi"]].tolist()
    )


def test_identical_replicates_get_no_interval_based_verdict():
    """A deterministic reading (every replicate of a D the same run) has no sampling interval:
    a 40 % single-run change is inconclusive, not reproduced, and says so; a statistic with one
    value everywhere is exactly no effect."""
    frame = _case(-0.40, noise=0.0)
    assert verdicts.replicate_spread(frame["D"].to_numpy(), frame["omega_gear_std"].to_numpy()) == (
        "single"
    )
    r = _verdict(frame)
    assert r["spread"] == "single" and r["verdict"] == "inconclusive"
    assert "replicates identical" in r["reason"] and "-40%" in r["reason"]
    assert r["rank_verdict"] == "reproduced"  # the rank rule alone would have called it
    frame["omega_gear_std"] = 0.0
    r = _verdict(frame)
    assert r["spread"] == "constant" and r["verdict"] == "no effect"
    # one replicate that differs is enough for the interval rule to apply
    frame = _case(-0.40, noise=0.0)
    frame.loc[0, "omega_gear_std"] *= 1.001
    assert _verdict(frame)["spread"] == "spread"


def test_kaplan_meier_median_of_censored_exponential_samples():
    """Exponential durations (rate 2 /s: median ln 2 / 2 = 0.347 s), right-censored at uniform
    times on [0, 2] s (about 28 % censored): the KM median is unbiased to a few per cent and
    its 95 % interval covers the true median at about the nominal rate."""
    true = math.log(2) / 2.0
    meds, covered = [], 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        t, c = rng.exponential(0.5, 200), rng.uniform(0.0, 2.0, 200)
        med, lo, hi = survival.km_median(np.minimum(t, c), t <= c)
        meds.append(med)
        covered += lo <= true <= hi
    assert abs(np.mean(meds) / true - 1) < 0.03 and covered >= 34, (np.mean(meds), covered)
    # more than half censored before the median: not reached, never a number
    med, lo, hi = survival.km_median(np.array([1.0, 2.0, 3.0, 3.0, 3.0]), np.array([1, 1, 0, 0, 0]))
    assert math.isinf(med) and math.isinf(hi) and lo in (1.0, 2.0)


def test_logrank_trend_is_scipys_logrank_for_two_groups():
    rng = np.random.default_rng(1)
    t = np.r_[rng.exponential(0.5, 150), rng.exponential(0.3, 150)]
    c = rng.uniform(0.0, 1.5, 300)
    obs, event = np.minimum(t, c), t <= c
    z, p = survival.logrank_trend(obs, event, np.r_[np.zeros(150), np.ones(150)])
    ref = sps.logrank(
        sps.CensoredData(uncensored=obs[:150][event[:150]], right=obs[:150][~event[:150]]),
        sps.CensoredData(uncensored=obs[150:][event[150:]], right=obs[150:][~event[150:]]),
    )
    assert z > 0 and abs(z) == pytest.approx(abs(ref.statistic), rel=1e-10)  # faster group 1
    assert p == pytest.approx(ref.pvalue, rel=1e-8)


def test_a_censored_settling_time_is_survival_data():
    """Runs that would settle after the end of the record are censored there (60 % of all,
    more at the slow D): the medians of the slow D are not reached, yet the log-rank trend
    finds the claimed faster settling at high D (reproduced), the opposite trend (opposite),
    and no trend (inconclusive, never "no effect"), at every threshold alike."""
    claim = verdicts.Claim(
        "s", 1, "settles faster at high D", "settling_time", -1, window="startup"
    )
    for effect, want in ((-0.40, "reproduced"), (0.0, "inconclusive"), (+0.40, "opposite")):
        frame = _case(effect, cols=("settling_time",), noise=0.3)
        end = float(frame["settling_time"].quantile(0.4))
        cen = frame["settling_time"] > end
        frame["settling_censored"] = cen
        frame.loc[cen, "settling_time"] = end
        r = _verdict(frame, claim)
        assert r["verdict"] == want and r["reason"].startswith("log-rank trend"), r["reason"]
        assert "not reached" in r["km_medians"] and (r["logrank_p"] < 0.05) == (effect != 0)
        assert r["verdict_5"] == r["verdict_20"] == want


def test_hodges_lehmann_known_shift():
    rng = np.random.default_rng(5)
    a = rng.normal(10.0, 1.0, 200)
    b = rng.normal(12.0, 1.0, 200)
    hl, lo, hi = verdicts.hodges_lehmann(a, b)
    assert lo < 2.0 < hi and abs(hl - 2.0) < 0.3 and hi - lo < 0.6


def test_claims_use_the_window_they_speak_of():
    cols = ("omega_gear_std", "startup_omega_gear_std", "accel_gear_peak", "settling_time")
    frame = _case(-0.4, cols=cols)
    frame["startup_accel_gear_peak"] = frame["accel_gear_peak"]
    frame["omega_gear_std"] = 1.0 + 0.01 * np.random.default_rng(1).normal(size=len(frame))
    tab = verdicts.evaluate_claims({1: frame}, n_boot=200, rule="effect")
    by = tab.set_index("claim")
    assert by.loc["1a", "column"] == "startup_omega_gear_std" and by.loc["1a", "window_ok"]
    assert by.loc["1a", "verdict"] == "reproduced"
    assert by.loc["1a-s", "column"] == "omega_gear_std"
    assert by.loc["1a-s", "verdict"] == "no effect"  # the steady window has no trend
    assert by.loc["1e", "column"] == "settling_time" and by.loc["1e", "window_used"] == "start-up"
    # no start-up column: the unprefixed one, flagged as not the claim's window
    tab = verdicts.evaluate_claims({1: _case(-0.4)}, n_boot=200, steady_label=verdicts.WHOLE_RECORD)
    r = tab.set_index("claim").loc["1a"]
    assert r["column"] == "omega_gear_std" and not r["window_ok"]
    assert r["window_used"] == verdicts.WHOLE_RECORD


def test_invalid_readings_are_counted_not_dropped_silently():
    frame = _case(-0.4)
    bad = frame["D"] < 1.2
    frame["reading_valid"] = ~bad
    frame["reading_issue"] = np.where(bad, "roughness exceeds the backlash", "")
    frame.loc[bad, "omega_gear_std"] = np.nan
    r = _verdict(frame)
    assert r["n_invalid"] == int(bad.sum()) == 48
    assert '"roughness exceeds the backlash": 48' in r["invalid_issues"]
    assert r["n"] == len(frame) - 48 and r["n_nonfinite"] == 0
    assert r["D_ref"] == 1.3 and r["D_cmp"] == 1.9  # the effect from the smallest valid D


def test_cross_case_claims():
    rng = np.random.default_rng(3)
    frames = {}
    for case, scale in ((1, 1.0), (2, 0.5), (3, 2.0)):
        f = _case(0.0, seed=case)
        for col in ("omega_gear_std", "accel_gear_rms", "force_std", "force_max"):
            f[col] = scale * np.exp(0.05 * rng.normal(size=len(f)))
        frames[case] = f
    tab = seed_claims.evaluate_cross(frames, n_boot=300).set_index("claim")
    assert set(tab["verdict"]) == {"reproduced"}  # 150 N halves, 18,000 r/h doubles
    assert abs(tab.loc["X1a", "ratio"] - 0.5) < 0.05 and abs(tab.loc["X2c", "ratio"] - 2) < 0.2
    frames[2], frames[3] = frames[3], frames[2]
    tab = seed_claims.evaluate_cross(frames, n_boot=300)
    assert set(tab["verdict"]) == {"opposite"}


def test_every_quoted_sentence_is_verbatim_in_the_seed():
    text = SEED_FILE.read_text(encoding="utf-8")
    if SHARED_SEED.exists():  # the shipped copy is the seed
        assert SHARED_SEED.read_text(encoding="utf-8") == text
    quotes = seed_claims.all_quotes()
    assert len(quotes) >= 20
    missing = [q for q in quotes if q not in text]
    assert missing == []
    # every quoted claim is a claim of the paper module, and every primary claim is quoted
    ids = {c.id for c in verdicts.CLAIMS}
    assert set(seed_claims.QUOTED) <= ids and set(seed_claims.SOURCES) <= ids
    assert {c.id for c in verdicts.CLAIMS if c.primary} <= set(seed_claims.QUOTED)


def test_quoted_table_marks_cost_untestable():
    frames = {c: _case(-0.4, cols=("omega_gear_std", "force_std"), seed=c) for c in (1, 2, 3)}
    tab = verdicts.evaluate_claims(frames, n_boot=200, rule="effect")
    q = seed_claims.quoted_table(tab, seed_claims.evaluate_cross(frames, n_boot=200), None)
    cost = q[q["claim"].str.startswith("B-cost")]
    assert len(cost) == 2 and cost["verdict"].str.startswith("untestable").all()
    assert not q["verdict"].str.contains("not reproduced").any()
    assert (q.set_index("claim").loc["1e", "verdict"]) == "not measured"  # no settling column
    assert q["seed's sentence"].map(len).min() > 30


def _paired_case(effect: float, *, n: int = 48, spread: float = 0.5, noise: float = 0.03, seed=0):
    """Paired replicates: value(D, r) = (1 + effect)^((D - 1.1)/0.8) x u_r x e_(D, r), a large
    replicate factor u_r (lognormal, sigma ``spread``) shared by every D and a small noise e."""
    rng = np.random.default_rng(seed)
    u = np.exp(spread * rng.normal(size=n))
    d = np.repeat(verdicts.PAPER_D, n)
    r = np.tile(np.arange(n), len(verdicts.PAPER_D))
    trend = (1.0 + effect) ** ((d - 1.1) / 0.8)
    s = trend * u[r] * np.exp(noise * rng.normal(size=len(d)))
    return pd.DataFrame({"D": d, "replicate": r, "omega_gear_std": s})


def test_paired_ratio_interval_is_narrower_and_holds_the_true_ratio():
    """A multiplicative effect x replicate noise: the median per-replicate ratio with a paired
    bootstrap is much narrower than the ratio of medians, and both contain the true ratio."""
    frame = _paired_case(-0.3)
    a, b = verdicts.pairs(frame, "omega_gear_std", 1.1, 1.9)
    ratio, lo, hi = verdicts.paired_ratio_ci(a, b, n_boot=500)
    ulo, uhi = verdicts.ratio_ci(a, b, n_boot=500)[1:]
    assert lo < 0.7 < hi and ulo < 0.7 < uhi
    assert abs(ratio - 0.7) < 0.02
    assert (hi - lo) < 0.25 * (uhi - ulo)
    paired = _verdict(frame, paired=(1,))
    unpaired = _verdict(frame)
    assert paired["pairing"] == "paired" and unpaired["pairing"] == "unpaired"
    assert paired["effect_kind"] == "median per-replicate ratio"
    assert paired["ratio_unpaired_lo"] == unpaired["ratio_lo"]  # the unpaired one kept beside
    assert paired["ratio_hi"] - paired["ratio_lo"] < 0.25 * (
        unpaired["ratio_hi"] - unpaired["ratio_lo"]
    )
    assert paired["verdict"] == verdicts.REPRODUCED
    assert unpaired["rho"] == paired["rho"]  # rho as before


def test_paired_ratio_needs_unique_replicates_per_d():
    """Several cells at one D (replicate ids repeat): no pairing, the unpaired ratio is used."""
    frame = pd.concat([_paired_case(-0.3), _paired_case(-0.3, seed=1)])
    assert len(verdicts.pairs(frame, "omega_gear_std", 1.1, 1.9)[0]) == 0
    assert _verdict(frame, paired=(1,))["pairing"] == "unpaired"


def test_resolution_is_the_spread_of_a_median_and_flags_a_smaller_threshold():
    """Lognormal replicates (sigma 0.2, 64 per D, no trend): the median's 95 % half-width of a
    D against itself is about 1.96 sqrt(2) sqrt(pi / 2) sigma / sqrt(n) = 8.7 % in log."""
    frame = _case(0.0, n=64, noise=0.2, seed=3)
    res = verdicts.resolution(frame, "omega_gear_std", n_boot=1000)
    want = math.expm1(1.96 * math.sqrt(2.0) * math.sqrt(math.pi / 2.0) * 0.2 / 8.0)
    assert 0.7 * want < res < 1.4 * want
    low = _verdict(frame, threshold=0.05)
    assert low["below_resolution"] and "below the statistic's resolution" in low["effect_reason"]
    high = _verdict(frame, threshold=0.20)
    assert not high["below_resolution"] and "resolution" not in high["effect_reason"]
    assert high["resolution"] == pytest.approx(low["resolution"])
