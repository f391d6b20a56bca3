"""The seed paper's claims as statistics over Monte Carlo replicates, with verdicts.

Every claim of the paper's three cases ("lower D gives stronger angular-velocity fluctuation",
...) is a statistic of the instance table and the sign of its trend with D. Over all replicates
of a case the Spearman rank correlation rho(statistic, D) is computed with a stratified bootstrap
95 % interval (replicates resampled within each D); the verdict is

- ``not reproduced``: the interval lies inside the equivalence band |rho| < ``NULL_BAND`` (no
  trend worth the name, whether or not it excludes 0), or it excludes 0 on the side opposite to
  the claim;
- ``reproduced``: the interval excludes 0 on the claimed side (and is not inside the band);
- ``inconclusive``: otherwise (the interval contains 0 and reaches outside the band).

"D = 1.5 as a balance" is operationalised (our choice, ``balance``) as: D = 1.5 is among the two
best D of a combined score, the mean over the claims' statistics of each statistic's median at
that D divided by the mean of its medians over the five D (lower is better: every statistic is a
vibration amplitude); reproduced where that holds in at least 95 % of the bootstrap resamples,
not reproduced where it holds in at most 5 %, inconclusive otherwise. See ``docs/report.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

#: The paper's fractal dimensions.
PAPER_D = (1.1, 1.3, 1.5, 1.7, 1.9)
#: |rho| below this is "no trend" (equivalence band of the verdict).
NULL_BAND = 0.1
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


@dataclass(frozen=True)
class Claim:
    """One testable part of a paper claim: ``stat`` should move with D with sign ``sign``."""

    id: str
    case: int
    text: str
    stat: str
    sign: int  # +1: increases with D, -1: decreases with D
    primary: bool = True


#: The paper's claims (primary statistics) and alternative statistics (sensitivity).
CLAIMS: tuple[Claim, ...] = (
    Claim("1a", 1, "lower D: stronger angular-velocity fluctuation", "omega_gear_std", -1),
    Claim(
        "1b",
        1,
        "lower D: larger impulsive acceleration peaks (start-up, engagement)",
        "accel_gear_peak",
        -1,
    ),
    Claim(
        "1c",
        1,
        "lower D: larger impulsive mesh-force peaks (start-up, engagement)",
        "force_max",
        -1,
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
    # sensitivity: other statistics for the same claims
    Claim(
        "1a'",
        1,
        "lower D: stronger angular-velocity fluctuation (peak-to-peak)",
        "omega_gear_p2p",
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
        "3c'", 3, "higher D: steadier angular velocity (peak-to-peak)", "omega_gear_p2p", -1, False
    ),
)

#: The issue's claim groups (one verdict each) and the claim parts they consist of.
GROUPS = {
    "1": (
        "Case 1: lower D gives stronger angular-velocity fluctuation and larger impulsive "
        "peaks at start-up and engagement",
        ("1a", "1b", "1c", "1d"),
    ),
    "2": (
        "Case 2: higher D gives smaller oscillation and a better-controlled mesh force under load",
        ("2a", "2b"),
    ),
    "3": (
        "Case 3: at 18,000 r/h higher D gives high-frequency bursts in mesh force and "
        "acceleration while angular velocity is steadier",
        ("3a", "3b", "3c"),
    ),
}


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation (average ranks for ties); NaN if either is constant."""
    rx = sps.rankdata(x)
    ry = sps.rankdata(y)
    if np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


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
    """Verdict of a claimed trend sign from the rank-correlation interval [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "inconclusive", "no interval (too few finite values or a constant statistic)"
    if -band < lo and hi < band:  # first: a negligible trend, significant or not
        return "not reproduced", f"no trend: the 95 % interval lies inside |rho| < {band:g}"
    if sign * lo > 0 and sign * hi > 0:
        return "reproduced", "the 95 % interval excludes 0 on the claimed side"
    if sign * lo < 0 and sign * hi < 0:
        return "not reproduced", "opposite trend: the 95 % interval excludes 0 on the other side"
    return "inconclusive", "the 95 % interval contains 0"


def medians_by_d(frame: pd.DataFrame, stat: str) -> dict[float, float]:
    """Median of ``stat`` (finite values) per D."""
    out = {}
    for d, sub in frame.groupby("D"):
        x = sub[stat].to_numpy(dtype=float)
        x = x[np.isfinite(x)]
        out[float(d)] = float(np.median(x)) if len(x) else math.nan
    return out


def evaluate_claims(
    frames: dict[int, pd.DataFrame],
    claims: tuple[Claim, ...] = CLAIMS,
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
    band: float = NULL_BAND,
) -> pd.DataFrame:
    """One row per claim part whose case is in ``frames`` (case -> instance table with ``D``)."""
    rows = []
    for k, claim in enumerate(claims):
        frame = frames.get(claim.case)
        if frame is None or claim.stat not in frame:
            continue
        d = frame["D"].to_numpy(dtype=float)
        s = frame[claim.stat].to_numpy(dtype=float)
        n = int(np.isfinite(s).sum())
        rho, lo, hi = spearman_ci(d, s, n_boot=n_boot, seed=seed + k)
        flo, fhi = fisher_ci(rho, n)
        v, why = verdict(lo, hi, claim.sign, band)
        med = medians_by_d(frame, claim.stat)
        d_lo, d_hi = min(med), max(med)
        ratio = med[d_hi] / med[d_lo] if med[d_lo] not in (0.0,) else math.nan
        rows.append(
            {
                "claim": claim.id,
                "case": claim.case,
                "primary": claim.primary,
                "text": claim.text,
                "stat": claim.stat,
                "expected": "decreases with D" if claim.sign < 0 else "increases with D",
                "sign": claim.sign,
                "n": n,
                "rho": rho,
                "rho_lo": lo,
                "rho_hi": hi,
                "fisher_lo": flo,
                "fisher_hi": fhi,
                "ratio_hi_lo_D": ratio,
                "medians": med,
                "verdict": v,
                "reason": why,
            }
        )
    return pd.DataFrame(rows)


def group_verdicts(table: pd.DataFrame) -> pd.DataFrame:
    """One verdict per claim group of the issue from its primary parts: reproduced if every part
    is, not reproduced if any part is not, else inconclusive (with the parts named)."""
    rows = []
    for gid, (text, parts) in GROUPS.items():
        sub = table[table["claim"].isin(parts) & table["primary"]]
        if sub.empty:
            continue
        by = {r.claim: r.verdict for r in sub.itertuples()}
        if all(v == "reproduced" for v in by.values()):
            v = "reproduced"
        elif any(v == "not reproduced" for v in by.values()):
            v = "not reproduced"
        else:
            v = "inconclusive"
        detail = "; ".join(f"{c}: {by[c]}" for c in parts if c in by)
        rows.append({"group": gid, "claim": text, "verdict": v, "parts": detail})
    return pd.DataFrame(rows)


def _components(claims: tuple[Claim, ...], frames) -> list[tuple[int, str]]:
    seen = []
    for c in claims:
        if c.primary and c.case in frames and (c.case, c.stat) not in seen:
            seen.append((c.case, c.stat))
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
        v, why = "reproduced", f"D = {target} is among the best {best} in {frac:.0%} of resamples"
    elif frac <= 1.0 - level:
        v, why = (
            "not reproduced",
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
    from gearsweep.kernels import wm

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
