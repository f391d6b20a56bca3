"""The seed paper's claims as statistics over Monte Carlo replicates, with verdicts.

Every claim of the paper's three cases ("lower D gives stronger angular-velocity fluctuation",
...) is a statistic of the instance table and the sign of its trend with D. Over all replicates
of a case the Spearman rank correlation rho(statistic, D) is computed with a stratified bootstrap
95 % interval (replicates resampled within each D); the effect is the median ratio D = 1.9 / 1.1,
for a replicate-paired dataset (common random numbers) the median per-replicate ratio with a
paired bootstrap, beside each statistic's resolution (:func:`resolution`). One vocabulary
serves every rule:

- a claim's verdict (``VERDICTS``, both the rank rule :func:`verdict` and the effect-size rule
  :func:`effect_verdict`): ``reproduced`` (the claimed side), ``opposite`` (the other side),
  ``no effect`` (a negligible trend: inside the equivalence band, significant or not),
  ``inconclusive`` (neither);
- a summary of several claims or a composite (``SUMMARY_VERDICTS``: claim groups, the D = 1.5
  balance): ``reproduced``, ``not reproduced``, ``inconclusive``.

The rank rule: ``no effect`` where the interval lies inside the equivalence band |rho| <
``NULL_BAND``; ``reproduced`` / ``opposite`` where it excludes 0 on the claimed / other side;
``inconclusive`` otherwise (the interval contains 0 and reaches outside the band).

"D = 1.5 as a balance" is operationalised (our choice, ``balance``) as: D = 1.5 is among the two
best D of a combined score, the mean over the claims' statistics of each statistic's median at
that D divided by the mean of its medians over the five D (lower is better: every statistic is a
vibration amplitude); reproduced where that holds in at least 95 % of the bootstrap resamples,
not reproduced where it holds in at most 5 %, inconclusive otherwise. See ``docs/report.md``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

from gearsweep.kernels import wm
from gearsweep.study.paper import survival

#: The paper's fractal dimensions.
PAPER_D = (1.1, 1.3, 1.5, 1.7, 1.9)
#: |rho| below this is "no trend" (equivalence band of the verdict).
NULL_BAND = 0.1
REPRODUCED, OPPOSITE, NO_EFFECT, INCONCLUSIVE = (
    "reproduced",
    "opposite",
    "no effect",
    "inconclusive",
)
NOT_REPRODUCED = "not reproduced"
#: A claim's verdict (rank and effect-size rules alike).
VERDICTS = (REPRODUCED, OPPOSITE, NO_EFFECT, INCONCLUSIVE)
#: The verdict of a summary: a claim group, the D = 1.5 balance.
SUMMARY_VERDICTS = (REPRODUCED, NOT_REPRODUCED, INCONCLUSIVE)
#: Bootstrap resamples for the rank-correlation intervals and the balance criterion.
N_BOOT = 2000
#: Fraction of bootstrap resamples that decides the balance verdict.
BALANCE_LEVEL = 0.95

#: The paper's three cases: operating point and the paper's description.
CASES = {
    1: {"load": 0.0, "speed_rph": 12000.0, "title": "Case 1: no load, 12,000 r/h"},
    2: {"load": 150.0, "speed_rph": 12000.0, "title": "Case 2: 150 N, 12,000 r/h"},
    3: {"load": 0.0, "speed_rph": 18000.0, "title": "Case 3: no load, 18,000 r/h"},
}
#: An operating point the seed names but does not simulate as a case (the abstract's "under
#: load ... at elevated speeds"): evaluated where a dataset has it (the readings studies).
EXTRA_CASES = {
    4: {"load": 150.0, "speed_rph": 18000.0, "title": "150 N, 18,000 r/h (abstract only)"},
}
ALL_CASES = {**CASES, **EXTRA_CASES}


@dataclass(frozen=True)
class Claim:
    """One testable part of a paper claim: ``stat`` should move with D with sign ``sign``."""

    id: str
    case: int
    text: str
    stat: str
    sign: int  # +1: increases with D, -1: decreases with D
    primary: bool = True
    #: the window the seed's sentence speaks of: "startup" (ramp and first engagements, the
    #: ``startup_*`` columns) or "steady" (the settled running, the unprefixed columns)
    window: str = "steady"


#: The paper's claims (primary statistics) and alternative statistics (sensitivity).
CLAIMS: tuple[Claim, ...] = (
    Claim(
        "1a",
        1,
        "lower D: stronger (transient) angular-velocity fluctuation",
        "omega_gear_std",
        -1,
        window="startup",
    ),
    Claim(
        "1b",
        1,
        "lower D: larger impulsive acceleration peaks (start-up, engagement)",
        "accel_gear_peak",
        -1,
        window="startup",
    ),
    Claim(
        "1c",
        1,
        "lower D: larger impulsive mesh-force peaks (start-up, engagement)",
        "force_max",
        -1,
        window="startup",
    ),
    Claim(
        "1e",
        1,
        "higher D: the angular velocity stabilises more quickly (settling time)",
        "settling_time",
        -1,
        window="startup",
    ),
    Claim("1d", 1, "lower D: larger driven-gear torque fluctuation", "torque_gear_std", -1),
    Claim(
        "2a", 2, "higher D: smaller angular-velocity oscillation under load", "omega_gear_std", -1
    ),
    Claim(
        "2b",
        2,
        "higher D: better-controlled mesh force (smaller fluctuation about the mean)",
        "force_std",
        -1,
    ),
    Claim("3a", 3, "higher D: high-frequency bursts in the mesh force", "force_hf_rms", +1),
    Claim(
        "3b",
        3,
        "higher D: high-amplitude bursts in the angular acceleration",
        "accel_gear_peak",
        +1,
    ),
    Claim("3c", 3, "higher D: steadier angular velocity", "omega_gear_std", -1),
    Claim("3d", 3, "higher D: bursts (crest factor of the HF mesh force)", "force_hf_crest", +1),
    Claim(
        "3e", 3, "lower D: larger low-frequency swings of the gear speed", "omega_gear_lf_rms", -1
    ),
    # sensitivity: other statistics for the same claims
    Claim(
        "1a'",
        1,
        "lower D: stronger angular-velocity fluctuation (peak-to-peak)",
        "omega_gear_p2p",
        -1,
        False,
        "startup",
    ),
    Claim(
        "1a-s",
        1,
        "lower D: stronger angular-velocity fluctuation (settled running)",
        "omega_gear_std",
        -1,
        False,
    ),
    Claim(
        "1a''",
        1,
        "lower D: stronger angular-velocity fluctuation (pinion)",
        "omega_pinion_std",
        -1,
        False,
    ),
    Claim("1b'", 1, "lower D: larger acceleration peaks (pinion)", "accel_pinion_peak", -1, False),
    Claim(
        "2a'",
        2,
        "higher D: smaller angular-velocity oscillation (peak-to-peak)",
        "omega_gear_p2p",
        -1,
        False,
    ),
    Claim("2b'", 2, "higher D: smaller mesh-force peaks", "force_max", -1, False),
    Claim("2c", 2, "higher D: more consistent torque", "torque_gear_std", -1, False),
    Claim(
        "3a'",
        3,
        "higher D: larger high-frequency share of the mesh force",
        "force_hf_ratio",
        +1,
        False,
    ),
    Claim("3b'", 3, "higher D: larger RMS angular acceleration", "accel_gear_rms", +1, False),
    Claim(
        "3d'", 3, "higher D: bursts (kurtosis of the HF mesh force)", "force_hf_kurtosis", +1, False
    ),
    Claim(
        "A1",
        3,
        "abstract: at high speed, no load, lower D exacerbates nonlinear vibrations",
        "omega_gear_std",
        -1,
        False,
    ),
    Claim(
        "A2",
        4,
        "abstract: under load at elevated speed, higher D intensifies high-frequency disturbances",
        "force_hf_rms",
        +1,
        False,
    ),
    Claim(
        "C1",
        2,
        "conclusion: under load, higher D gives more continuous contact",
        "frac_gap",
        -1,
        False,
    ),
    Claim(
        "3c'", 3, "higher D: steadier angular velocity (peak-to-peak)", "omega_gear_p2p", -1, False
    ),
    # the frequency bands of 1a and 3c (BAND_SPLITS: which part of the speed moves with D) and
    # the peaks of 1c and 2b' as peak |F_m| (force_max is a signed maximum)
    Claim(
        "1a-lf",
        1,
        "lower D: stronger angular-velocity fluctuation, low band (below lf_cutoff_orders)",
        "omega_gear_lf_rms",
        -1,
        False,
        "startup",
    ),
    Claim(
        "1a-mb",
        1,
        "lower D: stronger angular-velocity fluctuation, mesh band (omega_gear - omega_gear_lf)",
        "omega_gear_mb_rms",
        -1,
        False,
        "startup",
    ),
    Claim(
        "3c-mb",
        3,
        "higher D: steadier angular velocity, mesh band (omega_gear - omega_gear_lf)",
        "omega_gear_mb_rms",
        -1,
        False,
    ),
    Claim(
        "1c-pk",
        1,
        "lower D: larger impulsive mesh-force peaks (peak |F_m|, start-up)",
        "force_peak",
        -1,
        False,
        "startup",
    ),
    Claim("2b-pk", 2, "higher D: smaller mesh-force peaks (peak |F_m|)", "force_peak", -1, False),
)

#: The claims on the gear speed split into frequency bands: claim -> (its low-band claim, its
#: mesh-band claim); 3c's low band is 3e's statistic (omega_gear_lf_rms, the same test).
BAND_SPLITS = {"1a": ("1a-lf", "1a-mb"), "3c": ("3e", "3c-mb")}

#: The issue's claim groups (one verdict each) and the claim parts they consist of.
GROUPS = {
    "1": (
        "Case 1: lower D gives stronger angular-velocity fluctuation and larger impulsive "
        "peaks at start-up and engagement",
        ("1a", "1b", "1c", "1d", "1e"),
    ),
    "2": (
        "Case 2: higher D gives smaller oscillation and a better-controlled mesh force under load",
        ("2a", "2b"),
    ),
    "3": (
        "Case 3: at 18,000 r/h higher D gives high-frequency bursts in mesh force and "
        "acceleration while angular velocity is steadier",
        ("3a", "3b", "3c", "3d", "3e"),
    ),
}


#: Claims whose statistic is the same test as another claim's by the model's equations (besides
#: those with the same case and column, which :func:`leads_of` finds): (claim, the claim it
#: repeats, why).
SAME_TEST = (
    ("2c", "2b", "torque_gear = R_2 F_m (mu = 0): its fluctuation is the force fluctuation x R_2"),
    (
        "1c",
        "1b",
        "no load: alpha_gear = R_2 F_m / I_2 - (the nominal ramp acceleration), so the "
        "acceleration and force peaks are the same impacts (approximately: peak |alpha| "
        "against the signed force maximum)",
    ),
    (
        "X2c",
        "X2b",
        "no load: alpha_gear = R_2 F_m / I_2 (approximately: RMS of alpha against the std of "
        "F, both cases)",
    ),
)


def leads_of(rows: list[tuple[str, str, str]]) -> dict[str, tuple[str, str]]:
    """(claim, case key, column) per evaluated claim -> (the claim whose test it is, why): one
    test per distinct (case, column, hence window), and the pairs of :data:`SAME_TEST`; a
    claim that tests something of its own leads itself (why "")."""
    out: dict[str, tuple[str, str]] = {}
    seen: dict[tuple[str, str], str] = {}
    for cid, case, col in rows:
        lead = seen.setdefault((str(case), col), cid)
        out[cid] = (lead, "" if lead == cid else f"same case {case} and column {col}")
    for cid, lead, why in SAME_TEST:
        if cid in out and lead in out and out[cid][0] == cid:
            out[cid] = (out[lead][0], why)
    return out


def distinct_tests(table: pd.DataFrame) -> pd.DataFrame:
    """One row per distinct test of a claims table (columns ``claim``, ``case``, ``column``,
    ``verdict``): the leading claim, every claim it covers, and the verdict; where the covered
    claims disagree (an approximate equivalence, e.g. 1b / 1c) the verdicts are listed and the
    test is ``inconclusive``."""
    leads = leads_of(list(zip(table["claim"], table["case"], table["column"], strict=True)))
    rows = []
    for lead in dict.fromkeys(v[0] for v in leads.values()):
        members = [c for c, (ld, _) in leads.items() if ld == lead]
        sub = table.set_index("claim").loc[members]
        verdicts_ = list(dict.fromkeys(sub["verdict"]))
        why = "; ".join(f"{c}: {leads[c][1]}" for c in members if leads[c][1])
        rows.append(
            {
                "test": lead,
                "claims": ", ".join(members),
                "case": sub["case"].iloc[0],
                "column": sub["column"].iloc[0],
                "verdict": verdicts_[0] if len(verdicts_) == 1 else INCONCLUSIVE,
                "claims' verdicts": ", ".join(f"{c}: {v}" for c, v in sub["verdict"].items()),
                "same test because": why or "–",
            }
        )
    return pd.DataFrame(rows)


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation (:func:`scipy.stats.spearmanr`, average ranks for ties); NaN
    if either is constant (without scipy's warning)."""
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan
    return float(sps.spearmanr(x, y).statistic)


def spearman_ci(
    d: np.ndarray, s: np.ndarray, *, n_boot: int = N_BOOT, seed: int = 0
) -> tuple[float, float, float]:
    """rho(s, d) with a stratified percentile-bootstrap 95 % interval: the values of ``s`` are
    resampled with replacement within each level of ``d`` (the design stays balanced)."""
    d = np.asarray(d, dtype=float)
    s = np.asarray(s, dtype=float)
    ok = np.isfinite(s) & np.isfinite(d)
    d, s = d[ok], s[ok]
    if len(s) < 4 or len(np.unique(d)) < 2:
        return math.nan, math.nan, math.nan
    rho = spearman(d, s)
    rng = np.random.default_rng(seed)
    order = np.argsort(d, kind="stable")
    d, s = d[order], s[order]
    idx = np.empty((n_boot, len(s)), dtype=np.int64)
    for level in np.unique(d):
        rows = np.flatnonzero(d == level)
        idx[:, rows] = rng.choice(rows, size=(n_boot, len(rows)), replace=True)
    sb = s[idx]
    # rho of every resample at once (spearmanr of a 2-D array would correlate all resamples
    # with each other: an n_boot x n_boot matrix); tests/test_report.py checks rho against it
    rd = sps.rankdata(d)
    rs = sps.rankdata(sb, axis=1)
    rd_c = rd - rd.mean()
    rs_c = rs - rs.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        rhos = (rs_c @ rd_c) / (np.sqrt((rs_c**2).sum(axis=1)) * np.sqrt((rd_c**2).sum()))
    rhos = rhos[np.isfinite(rhos)]
    if len(rhos) == 0:
        return rho, math.nan, math.nan
    lo, hi = np.percentile(rhos, [2.5, 97.5])
    return rho, float(lo), float(hi)


def fisher_ci(rho: float, n: int) -> tuple[float, float]:
    """Fisher-z 95 % interval of a Spearman rho (standard error 1.03 / sqrt(n - 3), Fieller et
    al. 1957); reported beside the bootstrap interval."""
    if not math.isfinite(rho) or n < 5:
        return math.nan, math.nan
    z = math.atanh(max(min(rho, 0.999999), -0.999999))
    se = 1.03 / math.sqrt(n - 3)
    return math.tanh(z - 1.959963984540054 * se), math.tanh(z + 1.959963984540054 * se)


def verdict(lo: float, hi: float, sign: int, band: float = NULL_BAND) -> tuple[str, str]:
    """The rank rule: verdict (one of ``VERDICTS``) of a claimed trend sign from the
    rank-correlation interval [lo, hi], and the reason."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return INCONCLUSIVE, "no interval (too few finite values or a constant statistic)"
    if -band < lo and hi < band:  # first: a negligible trend, significant or not
        return NO_EFFECT, f"no trend: the 95 % interval lies inside |rho| < {band:g}"
    if sign * lo > 0 and sign * hi > 0:
        return REPRODUCED, "the 95 % interval excludes 0 on the claimed side"
    if sign * lo < 0 and sign * hi < 0:
        return OPPOSITE, "opposite trend: the 95 % interval excludes 0 on the other side"
    return INCONCLUSIVE, "the 95 % interval contains 0"


def medians_by_d(frame: pd.DataFrame, stat: str) -> dict[float, float]:
    """Median of ``stat`` (finite values) per D."""
    out = {}
    for d, sub in frame.groupby("D"):
        x = sub[stat].to_numpy(dtype=float)
        x = x[np.isfinite(x)]
        out[float(d)] = float(np.median(x)) if len(x) else math.nan
    return out


#: Practical threshold of the effect size: a median ratio within [1 / (1 + THRESHOLD),
#: 1 + THRESHOLD] (|log ratio| < log(1 + THRESHOLD)) is "no effect".
THRESHOLD = 0.10
#: The thresholds every claim's verdict is also shown at (its sensitivity to the choice).
THRESHOLDS = (0.05, 0.10, 0.20)
#: Label of the unprefixed columns where a dataset records from t = 0 (no warm-up).
WHOLE_RECORD = "whole record (from t = 0, ramp included)"


def column(claim: Claim, frame: pd.DataFrame) -> tuple[str | None, bool]:
    """(the column that tests ``claim`` in ``frame``, whether it is the claim's window): a
    start-up claim takes ``startup_<stat>`` (or a statistic that only exists for the start-up,
    ``settling_time``); without one it falls back to the unprefixed column, flagged."""
    if claim.window == "startup":
        candidates = [f"startup_{claim.stat}"]
        if claim.stat == "settling_time":  # a start-up statistic in either column
            candidates.append(claim.stat)
        for col in candidates:
            if col in frame and _has_values(frame[col]):
                return col, True
    if claim.stat not in frame or not _measured(frame, claim.stat):
        return None, False
    return claim.stat, claim.window == "steady"


def _measured(frame: pd.DataFrame, col: str) -> bool:
    """A column with a value, or whose instances diverged (a statistic that is off: NaN in
    every instance that ran to the end)."""
    if _has_values(frame[col]):
        return True
    return "diverged" in frame and bool(frame["diverged"].astype(bool).any())


def _has_values(col: pd.Series) -> bool:
    """Whether a column has a finite value (a window that is off gives NaN everywhere)."""
    return bool(np.isfinite(pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)).any())


def usable(frame: pd.DataFrame) -> tuple[pd.DataFrame, int, dict[str, int]]:
    """(the rows whose reading is valid, how many are not, their count per ``reading_issue``):
    an invalid reading (a W-M amplitude exceeding the backlash) is counted, never dropped
    silently and never called diverged. (A roughness that only closes the backlash locally
    is a note in ``reading_issue``; those rows stay.)"""
    if "reading_valid" not in frame:
        return frame, 0, {}
    ok = frame["reading_valid"].fillna(False).astype(bool).to_numpy()
    bad = frame[~ok]
    issues = {}
    if len(bad):
        col = bad["reading_issue"] if "reading_issue" in bad else pd.Series(["invalid"] * len(bad))
        issues = {str(k): int(v) for k, v in col.fillna("invalid").value_counts().items()}
    return frame[ok], int((~ok).sum()), issues


def _finite(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return x[np.isfinite(x)]


def ratio_ci(
    a: np.ndarray, b: np.ndarray, *, n_boot: int = N_BOOT, seed: int = 0
) -> tuple[float, float, float]:
    """median(b) / median(a) with a percentile-bootstrap 95 % interval (each group resampled
    on its own); NaN where a group has fewer than 2 values or median(a) <= 0."""
    a, b = _finite(a), _finite(b)
    if len(a) < 2 or len(b) < 2 or np.median(a) <= 0 or np.median(b) < 0:
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    ma = np.median(a[rng.integers(0, len(a), (n_boot, len(a)))], axis=1)
    mb = np.median(b[rng.integers(0, len(b), (n_boot, len(b)))], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = mb / ma
    r = r[np.isfinite(r)]
    if len(r) == 0:
        return math.nan, math.nan, math.nan
    lo, hi = np.percentile(r, [2.5, 97.5])
    return float(np.median(b) / np.median(a)), float(lo), float(hi)


def paired_ratio_ci(
    a: np.ndarray, b: np.ndarray, *, n_boot: int = N_BOOT, seed: int = 0
) -> tuple[float, float, float]:
    """Median of the per-replicate ratios b_r / a_r with a paired percentile-bootstrap 95 %
    interval (replicates resampled, each keeping its pair); ``a`` and ``b`` are aligned by
    replicate. Pairs with a non-finite value or a_r <= 0 are left out; NaN where fewer than 2
    pairs remain or a ratio is negative."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b) & (a > 0)
    r = b[ok] / a[ok]
    if len(r) < 2 or np.any(r < 0):
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    boot = np.median(r[rng.integers(0, len(r), (n_boot, len(r)))], axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(np.median(r)), float(lo), float(hi)


def pairs(frame: pd.DataFrame, col: str, d_ref: float, d_cmp: float) -> tuple[np.ndarray, ...]:
    """Values of ``col`` at ``d_ref`` and ``d_cmp`` aligned by ``replicate`` (the replicates
    both D have), for the paired statistics of a replicate-paired dataset."""
    a = frame.loc[np.isclose(frame["D"], d_ref)].set_index("replicate")[col]
    b = frame.loc[np.isclose(frame["D"], d_cmp)].set_index("replicate")[col]
    if not (a.index.is_unique and b.index.is_unique):  # several cells per D: no pairing
        return np.array([]), np.array([])
    both = a.index.intersection(b.index).sort_values()
    return a.loc[both].to_numpy(dtype=float), b.loc[both].to_numpy(dtype=float)


def resolution(frame: pd.DataFrame, col: str, *, n_boot: int = N_BOOT, seed: int = 0) -> float:
    """The statistic's resolution as a relative change: at each D the 95 % half-width of the
    log ratio of two independent bootstrap medians of the same replicates (the median ratio of
    a D against itself, which is 1 but for the replicate-to-replicate spread), as exp(half-width)
    - 1, the median over D. A threshold below it cannot show "no effect" (nor an effect of its
    size) with these replicates. NaN where no D has 2 positive finite values."""
    rng = np.random.default_rng(seed)
    widths = []
    for _, sub in frame.groupby("D"):
        x = _finite(sub[col])
        x = x[x > 0]
        if len(x) < 2:
            continue
        m1 = np.median(x[rng.integers(0, len(x), (n_boot, len(x)))], axis=1)
        m2 = np.median(x[rng.integers(0, len(x), (n_boot, len(x)))], axis=1)
        lr = np.log(m1 / m2)
        widths.append(0.5 * float(np.subtract(*np.percentile(lr, [97.5, 2.5]))))
    return float(np.expm1(np.median(widths))) if widths else math.nan


def hodges_lehmann(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Hodges-Lehmann shift of b against a (median of all b_i - a_j) with its distribution-free
    95 % interval (Moses: the k-th smallest and largest pairwise differences, k from the
    Mann-Whitney normal approximation)."""
    a, b = _finite(a), _finite(b)
    na, nb = len(a), len(b)
    if na < 2 or nb < 2:
        return math.nan, math.nan, math.nan
    diff = np.sort((b[:, None] - a[None, :]).ravel())
    z = 1.959963984540054
    k = int(math.floor(na * nb / 2.0 - z * math.sqrt(na * nb * (na + nb + 1) / 12.0)))
    k = min(max(k, 0), len(diff) - 1)
    return float(np.median(diff)), float(diff[k]), float(diff[len(diff) - 1 - k])


def _log_ratio(effect: float) -> float:
    """log(1 + effect), -inf where the ratio is not positive (a relative HL shift <= -1)."""
    return math.log1p(effect) if effect > -1.0 else -math.inf


def effect_verdict(
    rho_ci: tuple[float, float], eff_ci: tuple[float, float], sign: int, threshold: float
) -> tuple[str, str]:
    """The effect-size rule (docs/report.md §4): ``rho_ci`` the Spearman interval, ``eff_ci``
    the interval of the relative change (median ratio - 1), ``sign`` the claimed direction.
    The threshold t is symmetric in the log ratio: negligible is |log ratio| < log(1 + t), so
    a ratio of 1 / (1 + t) is as far from 1 as 1 + t."""
    (rlo, rhi), (elo, ehi) = rho_ci, eff_ci
    if not all(math.isfinite(v) for v in (rlo, rhi, elo, ehi)):
        return "inconclusive", "no interval (too few finite values or a constant statistic)"
    t = threshold
    band = math.log1p(t)
    llo, lhi = _log_ratio(elo), _log_ratio(ehi)
    rank_claimed = sign * rlo > 0 and sign * rhi > 0
    rank_other = sign * rlo < 0 and sign * rhi < 0
    eff_claimed = min(sign * llo, sign * lhi) > band
    eff_other = max(sign * llo, sign * lhi) < -band
    if rank_claimed and eff_claimed:
        return "reproduced", f"rho and the effect beyond {t:.0%} both on the claimed side"
    if rank_other and eff_other:
        return "opposite", f"rho and the effect beyond {t:.0%} both on the other side"
    if -band < llo and lhi < band:
        return "no effect", (
            f"the effect's 95 % interval lies inside [1/{1 + t:.2f}, {1 + t:.2f}] "
            f"(|log ratio| < log {1 + t:.2f})"
        )
    return "inconclusive", _why_inconclusive(rank_claimed, rank_other, eff_claimed, eff_other)


def rho_trend(rho: float, lo: float, hi: float) -> str:
    """Direction and strength of a rank trend in words: "rho +0.76 [+0.71, +0.80]: a strong
    increasing trend" (strength by |rho|: < 0.1 negligible, < 0.3 weak, < 0.5 moderate, else
    strong; a direction only where the interval excludes 0)."""
    if not all(math.isfinite(v) for v in (rho, lo, hi)):
        return "rho undefined"
    a = abs(rho)
    strength = (
        "negligible" if a < 0.1 else "weak" if a < 0.3 else "moderate" if a < 0.5 else "strong"
    )
    if lo > 0 or hi < 0:
        trend = f"a {strength} {'increasing' if lo > 0 else 'decreasing'} trend"
    else:
        trend = "no significant rank trend"
    return f"rho {rho:+.2f} [{lo:+.2f}, {hi:+.2f}]: {trend}"


def _why_inconclusive(rank_claimed, rank_other, eff_claimed, eff_other) -> str:
    rank = "claimed side" if rank_claimed else "other side" if rank_other else "contains 0"
    eff = (
        "beyond the threshold, claimed side"
        if eff_claimed
        else "beyond the threshold, other side"
        if eff_other
        else "reaches across the threshold"
    )
    return f"rho interval: {rank}; effect interval: {eff}"


def _effects(frame: pd.DataFrame, col: str, n_boot: int, seed: int, paired: bool) -> dict:
    """Median ratio (largest / smallest D with values) and the relative HL shift; for a
    replicate-paired frame the ratio is the median of the per-replicate ratios with a paired
    bootstrap (:func:`paired_ratio_ci`), the unpaired ratio of medians kept beside it."""
    levels = sorted(d for d, sub in frame.groupby("D") if len(_finite(sub[col])) >= 2)
    out = {"D_ref": math.nan, "D_cmp": math.nan}
    nan3 = (math.nan, math.nan, math.nan)
    ratio, hl, unpaired = nan3, nan3, nan3
    if len(levels) >= 2:
        a = frame.loc[np.isclose(frame["D"], levels[0]), col].to_numpy(dtype=float)
        b = frame.loc[np.isclose(frame["D"], levels[-1]), col].to_numpy(dtype=float)
        out.update(D_ref=float(levels[0]), D_cmp=float(levels[-1]))
        unpaired = ratio_ci(a, b, n_boot=n_boot, seed=seed)
        if paired:
            ratio = paired_ratio_ci(
                *pairs(frame, col, levels[0], levels[-1]), n_boot=n_boot, seed=seed
            )
        # no pairs (repeated replicate ids, non-positive values): the unpaired ratio
        paired = paired and math.isfinite(ratio[0])
        ratio = ratio if paired else unpaired
        med_a = float(np.median(_finite(a)))
        hl = tuple(v / med_a for v in hodges_lehmann(a, b)) if med_a > 0 else nan3
    out["pairing"] = "paired" if paired and len(levels) >= 2 else "unpaired"
    out.update(zip(("ratio", "ratio_lo", "ratio_hi"), ratio, strict=True))
    out.update(
        zip(("ratio_unpaired", "ratio_unpaired_lo", "ratio_unpaired_hi"), unpaired, strict=True)
    )
    out.update(zip(("hl_rel", "hl_rel_lo", "hl_rel_hi"), hl, strict=True))
    # the verdict's effect: the median ratio - 1, or the relative HL shift where no ratio
    use = ratio if math.isfinite(ratio[0]) else (1.0 + hl[0], 1.0 + hl[1], 1.0 + hl[2])
    kind = "median per-replicate ratio" if out["pairing"] == "paired" else "median ratio"
    out["effect_kind"] = kind if math.isfinite(ratio[0]) else "relative HL shift"
    out.update(zip(("effect", "effect_lo", "effect_hi"), (v - 1.0 for v in use), strict=True))
    return out


def replicate_spread(d: np.ndarray, s: np.ndarray) -> str:
    """How the finite values ``s`` vary: "constant" (one value at every D and replicate),
    "single" (the replicates of each D are identical: one distinct run per D, e.g. a
    deterministic reading), else "spread"."""
    ok = np.isfinite(s)
    d, s = d[ok], s[ok]
    if len(s) and np.all(s == s[0]):
        return "constant"
    if len(s) and all(len(np.unique(s[d == level])) == 1 for level in np.unique(d)):
        return "single"
    return "spread"


def _spread_verdict(spread: str, eff: dict) -> tuple[str, str] | None:
    """The effect rule's answer where the values do not vary between replicates."""
    if spread == "constant":
        return "no effect", "the statistic has the same value at every D and replicate"
    if spread == "single":
        return "inconclusive", (
            "replicates identical (one distinct run per D): no sampling interval; "
            f"single-run change {eff['effect']:+.0%}"
        )
    return None


#: Columns whose never-settled values are censored at the end of the record
#: (``settling_censored``, see ``report.claims.censor_settling``).
CENSORED_COLUMNS = ("settling_time", "startup_settling_time")


#: Significance level of the log-rank trend test of a censored claim.
ALPHA = 0.05


def survival_stats(frame: pd.DataFrame, col: str) -> dict | None:
    """Kaplan-Meier medians per D (``km``: D -> (median, low, high) [s], inf where not reached)
    and the log-rank trend test across D (``logrank_z`` > 0: settling faster at higher D) of a
    censored column (``settling_censored``); ``km_ratio`` the KM median at the largest over
    the smallest D; None for an uncensored column."""
    if col not in CENSORED_COLUMNS or "settling_censored" not in frame:
        return None
    t = frame[col].to_numpy(dtype=float)
    ok = np.isfinite(t)  # diverged runs have no settling time at all
    t, d = t[ok], frame["D"].to_numpy(dtype=float)[ok]
    event = ~frame["settling_censored"].astype(bool).to_numpy()[ok]
    km = {float(x): survival.km_median(t[d == x], event[d == x]) for x in np.unique(d)}
    z, p = survival.logrank_trend(t, event, d)
    ratio = math.nan
    if len(km) >= 2:
        lo, hi = km[min(km)][0], km[max(km)][0]
        ratio = hi / lo if math.isfinite(lo) and math.isfinite(hi) and lo > 0 else math.nan
    return {
        "km": km,
        "logrank_z": z,
        "logrank_p": p,
        "km_ratio": ratio,
        "censored": 1 - event.mean(),
    }


def survival_effect(row) -> str:
    """The effect column of a censored claim: its log-rank trend test."""
    return f"log-rank trend z = {row['logrank_z']:+.2f}, p = {row['logrank_p']:.2g}"


def _km_text(km: dict) -> str:
    def one(v: float) -> str:
        return "not reached" if math.isinf(v) else f"{v:.3g}"

    return "; ".join(f"{d:g}: {one(m)} [{one(lo)}, {one(hi)}]" for d, (m, lo, hi) in km.items())


def survival_verdict(surv: dict, sign: int, threshold: float) -> tuple[str, str]:
    """The verdict of a censored duration claimed to move with D with sign ``sign``: the
    log-rank trend test decides the direction (p < :data:`ALPHA`); a significant trend whose KM
    medians at the smallest and largest D (where both are reached) differ by less than the
    threshold (symmetric in the log ratio) is inconclusive; no significant trend is
    inconclusive (a log-rank test cannot show equivalence)."""
    z, p, r = surv["logrank_z"], surv["logrank_p"], surv["km_ratio"]
    if not math.isfinite(p):
        return INCONCLUSIVE, "no log-rank test (no settled run, or one D only)"
    test = (
        f"log-rank trend across D z = {z:+.2f}, p = {p:.2g} "
        f"({surv['censored']:.0%} of the runs censored)"
    )
    if p >= ALPHA:
        return INCONCLUSIVE, f"{test}: no significant trend"
    if math.isfinite(r) and abs(math.log(r)) < math.log1p(threshold):
        return INCONCLUSIVE, f"{test}, but the KM medians differ by less than {threshold:.0%}"
    side = -1 if z > 0 else +1  # a hazard rising with D: shorter durations at higher D
    ratio = f"KM median ratio {r:.3g}" if math.isfinite(r) else "a KM median not reached"
    if side == sign:
        return REPRODUCED, f"{test} on the claimed side ({ratio})"
    return OPPOSITE, f"{test} on the other side ({ratio})"


def threshold_column(t: float) -> str:
    """The claims-table column of the verdict at threshold ``t`` ("verdict_10" for 10 %)."""
    return f"verdict_{round(100 * t)}"


def _claim_row(claim: Claim, frame, col, k, n_boot, seed, band, threshold, label, paired) -> dict:
    d = frame["D"].to_numpy(dtype=float)
    s = frame[col].to_numpy(dtype=float)
    n = int(np.isfinite(s).sum())
    rho, lo, hi = spearman_ci(d, s, n_boot=n_boot, seed=seed + k)
    flo, fhi = fisher_ci(rho, n)
    rv, rwhy = verdict(lo, hi, claim.sign, band)
    eff = _effects(frame, col, n_boot, seed + 7919 * (k + 1), paired)
    res = resolution(frame, col, n_boot=n_boot, seed=seed + 104729 * (k + 1))
    spread = replicate_spread(d, s)
    surv = survival_stats(frame, col)

    def effect_rule(t: float) -> tuple[str, str]:
        if surv is not None:
            return survival_verdict(surv, claim.sign, t)
        return _spread_verdict(spread, eff) or effect_verdict(
            (lo, hi), (eff["effect_lo"], eff["effect_hi"]), claim.sign, t
        )

    ev, ewhy = effect_rule(threshold)
    trend = rho_trend(rho, lo, hi)
    if ev == NO_EFFECT:
        ewhy = f"{ewhy}; {trend}"
    below = surv is None and math.isfinite(res) and threshold < res
    if below:
        ewhy = f"{ewhy}; FLAG: threshold {threshold:.0%} below the statistic's resolution {res:.1%}"
    at = {threshold_column(t): effect_rule(t)[0] for t in THRESHOLDS}
    med = medians_by_d(frame, col)
    return {
        "claim": claim.id,
        "case": claim.case,
        "primary": claim.primary,
        "text": claim.text,
        "stat": claim.stat,
        "window": claim.window,
        "column": col,
        "window_used": label,
        "expected": "decreases with D" if claim.sign < 0 else "increases with D",
        "sign": claim.sign,
        "n": n,
        "n_nonfinite": int(len(s) - n),
        "spread": spread,
        "rho": rho,
        "rho_lo": lo,
        "rho_hi": hi,
        "fisher_lo": flo,
        "fisher_hi": fhi,
        "ratio_hi_lo_D": eff["ratio"],
        **eff,
        "threshold": threshold,
        "resolution": res,
        "below_resolution": below,
        "medians": med,
        "rank_verdict": rv,
        "rank_reason": rwhy,
        "effect_verdict": ev,
        "effect_reason": ewhy,
        "rho_trend": trend,
        **at,
        "km_medians": _km_text(surv["km"]) if surv else "",
        "logrank_z": surv["logrank_z"] if surv else math.nan,
        "logrank_p": surv["logrank_p"] if surv else math.nan,
    }


def _window_label(claim: Claim, col: str, steady_label: str) -> tuple[str, bool]:
    if col.startswith("startup_") or col == "settling_time":
        return "start-up", claim.window == "startup"
    return steady_label, claim.window == "steady" and steady_label != WHOLE_RECORD


def evaluate_claims(
    frames: dict[int, pd.DataFrame],
    claims: tuple[Claim, ...] = CLAIMS,
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
    band: float = NULL_BAND,
    threshold: float = THRESHOLD,
    rule: str = "rank",
    steady_label: str = "steady",
    paired: tuple[int, ...] = (),
) -> pd.DataFrame:
    """One row per claim part whose case is in ``frames`` (case -> instance table with ``D``)
    and whose statistic the frame has, on the column of the claim's window (:func:`column`).
    Both rules are computed; ``verdict`` is the one of ``rule``: "effect" (rho and the median
    ratio against ``threshold``, the report's rule) or "rank" (rho alone, the earlier rule).
    Invalid readings are left out and counted (``n_invalid``). ``paired``: the cases whose
    frames are replicate-paired (common random numbers, a study's ``pairing = "replicate"``):
    their effect is the median per-replicate ratio with a paired bootstrap (rho as before)."""
    rows = []
    first: dict[tuple[int, str], int] = {}  # the bootstrap seed of each (case, column)
    for k, claim in enumerate(claims):
        frame = frames.get(claim.case)
        if frame is None:
            continue
        col, _ = column(claim, frame)
        if col is None:
            continue
        frame, n_bad, issues = usable(frame)
        label, ok = _window_label(claim, col, steady_label)
        kk = first.setdefault((claim.case, col), k)  # one test, one set of resamples
        pair = claim.case in paired and "replicate" in frame
        row = _claim_row(claim, frame, col, kk, n_boot, seed, band, threshold, label, pair)
        row.update(window_ok=ok, n_invalid=n_bad, invalid_issues=json.dumps(issues))
        use = "effect" if rule == "effect" else "rank"
        row["verdict"], row["reason"] = row[f"{use}_verdict"], row[f"{use}_reason"]
        rows.append(row)
    return pd.DataFrame(rows)


def group_verdicts(table: pd.DataFrame) -> pd.DataFrame:
    """One verdict per claim group of the issue from its primary parts: reproduced if every part
    is, not reproduced if any part is opposite or shows no effect, else inconclusive (with the
    parts named)."""
    rows = []
    for gid, (text, parts) in GROUPS.items():
        sub = table[table["claim"].isin(parts) & table["primary"]]
        if sub.empty:
            continue
        by = {r.claim: r.verdict for r in sub.itertuples()}
        if all(v == REPRODUCED for v in by.values()):
            v = REPRODUCED
        elif any(v in (OPPOSITE, NO_EFFECT) for v in by.values()):
            v = NOT_REPRODUCED
        else:
            v = INCONCLUSIVE
        detail = "; ".join(f"{c}: {by[c]}" for c in parts if c in by)
        rows.append({"group": gid, "claim": text, "verdict": v, "parts": detail})
    return pd.DataFrame(rows)


def _components(claims: tuple[Claim, ...], frames) -> list[tuple[int, str]]:
    seen = []
    for c in claims:
        if not (c.primary and c.case in frames and c.case in CASES):
            continue
        col, _ = column(c, frames[c.case])
        if col is not None and (c.case, col) not in seen:
            seen.append((c.case, col))
    return seen


def balance(
    frames: dict[int, pd.DataFrame],
    claims: tuple[Claim, ...] = CLAIMS,
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
    target: float = 1.5,
    best: int = 2,
    level: float = BALANCE_LEVEL,
) -> dict:
    """The "D = 1.5 as a balance" criterion (module docstring) with its bootstrap support."""
    frames = {c: usable(f)[0] for c, f in frames.items()}
    comps = _components(claims, frames)
    if len(comps) == 0 or any(c not in frames for c in CASES):
        return {
            "verdict": "inconclusive",
            "reason": "needs all three paper cases",
            "components": comps,
        }
    levels = sorted({float(d) for f in frames.values() for d in f["D"].unique()})
    if target not in levels:
        return {"verdict": "inconclusive", "reason": f"D = {target} not in the data"}
    rng = np.random.default_rng(seed)
    # values per (component, D)
    data = {}
    for case, stat in comps:
        f = frames[case]
        for d in levels:
            x = f.loc[np.isclose(f["D"], d), stat].to_numpy(dtype=float)
            data[(case, stat, d)] = x[np.isfinite(x)]

    def score(med: dict) -> tuple[np.ndarray, np.ndarray]:
        norm = []
        for case, stat in comps:
            m = np.array([med[(case, stat, d)] for d in levels])
            norm.append(m / np.nanmean(m))
        norm = np.array(norm)  # [components, D]
        return np.nanmean(norm, axis=0), np.nanmax(norm, axis=0)

    point = {k: float(np.median(v)) if len(v) else math.nan for k, v in data.items()}
    mean_score, max_score = score(point)
    t = levels.index(target)
    in_best = np.zeros(n_boot, dtype=bool)
    minimax = np.zeros(n_boot, dtype=bool)
    scores = np.zeros((n_boot, len(levels)))
    for b in range(n_boot):
        med = {
            k: float(np.median(v[rng.integers(0, len(v), len(v))])) if len(v) else math.nan
            for k, v in data.items()
        }
        s_mean, s_max = score(med)
        scores[b] = s_mean
        in_best[b] = t in np.argsort(s_mean, kind="stable")[:best]
        minimax[b] = int(np.nanargmin(s_max)) == t
    frac = float(in_best.mean())
    if frac >= level:
        v, why = REPRODUCED, f"D = {target} is among the best {best} in {frac:.0%} of resamples"
    elif frac <= 1.0 - level:
        v, why = (
            NOT_REPRODUCED,
            f"D = {target} is among the best {best} in only {frac:.0%} of resamples",
        )
    else:
        v, why = (
            "inconclusive",
            f"D = {target} is among the best {best} in {frac:.0%} of resamples",
        )
    lo, hi = np.percentile(scores, [2.5, 97.5], axis=0)
    order = np.argsort(mean_score, kind="stable")
    return {
        "verdict": v,
        "reason": why,
        "components": comps,
        "D": levels,
        "score": mean_score.tolist(),
        "score_lo": lo.tolist(),
        "score_hi": hi.tolist(),
        "minimax_score": max_score.tolist(),
        "rank_of_target": int(np.flatnonzero(order == t)[0]) + 1,
        "fraction_in_best": frac,
        "fraction_minimax": float(minimax.mean()),
        "best_D": levels[int(order[0])],
        "minimax_D": levels[int(np.nanargmin(max_score))],
    }


def amplitude_conventions(
    *,
    roughness_rms: float,
    backlash: float,
    gamma: float,
    n_min: int,
    n_max: int,
    sample_length: float,
    d_values: tuple[float, ...] = PAPER_D,
    match_at: float = 1.5,
) -> pd.DataFrame:
    """W-M prefactor A and RMS of one flank's roughness per D under the three amplitude
    conventions, with G of ``seed`` and ``mb`` chosen so that they equal ``rms`` at D =
    ``match_at``: where the conventions differ, a trend with D under ``seed``/``mb`` is a trend
    of the roughness amplitude."""

    n = np.arange(n_min, n_max + 1)[None, :]
    valid = np.ones_like(n, dtype=bool)

    def amp(conv: str, d: float, g: float) -> float:
        return float(
            wm.amplitude(
                np.array([conv]),
                D=np.array([d]),
                G=np.array([g]),
                roughness_rms=np.array([roughness_rms]),
                gamma=np.array([gamma]),
                sample_length=np.array([sample_length]),
                n=n,
                valid=valid,
            )[0]
        )

    def rms_factor(d: float) -> float:
        return math.sqrt(0.5 * float(np.sum(gamma ** (-2.0 * (2.0 - d) * n))))

    a_ref = amp("rms", match_at, 1.0)
    g_seed = a_ref ** (1.0 / (match_at - 1.0))
    g_mb = (a_ref / sample_length ** (2.0 - match_at)) ** (1.0 / (match_at - 1.0))
    rows = []
    for d in d_values:
        row = {"D": d}
        for conv, g in (("rms", 1.0), ("mb", g_mb), ("seed", g_seed)):
            a = amp(conv, d, g)
            row[f"A_{conv}_m"] = a
            row[f"Rq_{conv}_m"] = a * rms_factor(d)
            row[f"Rq_{conv}_over_b0"] = a * rms_factor(d) / backlash
        rows.append(row)
    out = pd.DataFrame(rows)
    out.attrs["G_mb"] = g_mb
    out.attrs["G_seed"] = g_seed
    return out


def startup_peaks(hist: pd.DataFrame, ramp_time: float) -> pd.DataFrame:
    """Per kept history: peak |alpha_gear| and peak F_m during the start-up ramp (t <= t_r)
    and after it (one replicate per D: an illustration, not a Monte Carlo statistic)."""
    rows = []
    for inst, h in hist.groupby("instance"):
        t = h["t"].to_numpy()
        a = np.abs(h["alpha_gear"].to_numpy())
        f = h["mesh_force"].to_numpy()
        early = t <= ramp_time
        late = ~early
        rows.append(
            {
                "instance": int(inst),
                "alpha_peak_startup": float(a[early].max()) if early.any() else math.nan,
                "alpha_peak_after": float(a[late].max()) if late.any() else math.nan,
                "force_peak_startup": float(f[early].max()) if early.any() else math.nan,
                "force_peak_after": float(f[late].max()) if late.any() else math.nan,
            }
        )
    return pd.DataFrame(rows)
