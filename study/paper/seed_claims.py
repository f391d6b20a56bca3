"""The seed paper's claims in its own words: the sentence each tested claim comes from (quoted
verbatim from the seed text, ``tests/data/seed_000_25d661e514b9c1c8.txt``), the cross-case
claims (Case 2 and Case 3 against Case 1), the claims this model cannot test, and the seed's
internal contradictions. Statistics and verdicts come from :mod:`gearsweep.study.paper`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gearsweep.study.paper import verdicts

#: The seed's sentence behind each claim part of :data:`paper.CLAIMS` (verbatim).
SOURCES: dict[str, str] = {
    "1a": "Angular velocity fluctuations were most pronounced for lower fractal dimensions "
    "(D=1.1, 1.3), indicating stronger transient and nonlinear responses.",
    "1b": "The angular acceleration and mesh force responses mirrored this trend, with lower D "
    "values showing larger impulsive peaks during startup and engagement, signifying more "
    "severe impacts.",
    "1c": "The angular acceleration and mesh force responses mirrored this trend, with lower D "
    "values showing larger impulsive peaks during startup and engagement, signifying more "
    "severe impacts.",
    "1d": "The torque response on the driven helical gear also exhibited higher amplitude "
    "fluctuations for lower D, confirming that a smoother fractal surface (higher D) can "
    "mitigate self-excited vibrations in an unloaded state.",
    "1e": "As D increased to 1.7 and 1.9, the angular velocity stabilized more quickly, though "
    "high-frequency oscillations were still present.",
    "2a": "Their angular velocity traces settled into steady-state with smaller amplitude "
    "oscillations compared to the low-D models.",
    "2b": "The mesh force plots showed that while the mean force level increased due to the "
    "load, the dynamic fluctuation around this mean was better controlled for higher D values.",
    "2c": "The torque output became more consistent.",
    "3a": "For D=1.7 and 1.9, the mesh force and angular acceleration plots revealed bursts of "
    "high-frequency, high-amplitude oscillations.",
    "3b": "For D=1.7 and 1.9, the mesh force and angular acceleration plots revealed bursts of "
    "high-frequency, high-amplitude oscillations.",
    "3c": "While angular velocity stability improved with increasing D, the angular acceleration "
    "and mesh force responses told a different story.",
    "3d": "For D=1.7 and 1.9, the mesh force and angular acceleration plots revealed bursts of "
    "high-frequency, high-amplitude oscillations.",
    "3e": "The lower-D systems, while having larger low-frequency swings, did not exhibit these "
    "intense high-frequency spikes to the same degree.",
    "A1": "Findings reveal that under high-speed, no-load conditions, a lower fractal dimension "
    "exacerbates nonlinear vibrations.",
    "A2": "Conversely, under load, a higher fractal dimension contributes to improved system "
    "stability but can intensify high-frequency disturbances at elevated speeds.",
    "C1": "Under typical operational loads, a higher fractal dimension generally promotes "
    "stability by ensuring more continuous contact and better damping.",
}

#: The claims shown in the quoted table, in the seed's order.
QUOTED = ("A1", "A2", "1a", "1e", "1b", "1c", "1d", "2a", "2b", "2c", "C1")
QUOTED += ("3c", "3a", "3b", "3d", "3e")


@dataclass(frozen=True)
class CrossClaim:
    """``stat`` of case ``case`` against case ``ref`` (pooled over D): ``sign`` +1 larger."""

    id: str
    ref: int
    case: int
    text: str
    stat: str
    sign: int
    quote: str
    window: str = "steady"


_DAMPED = (
    "The load provided a constant resistive force, which dampened some of the free vibration "
    "seen in the no-load case."
)
_INTENSIFIED = (
    "Increasing the rotational speed of the helical gear system to 18,000 r/h intensified all "
    "dynamic responses."
)
CROSS: tuple[CrossClaim, ...] = (
    CrossClaim(
        "X1a", 1, 2, "150 N damps the gear-speed fluctuation", "omega_gear_std", -1, _DAMPED
    ),
    CrossClaim("X1b", 1, 2, "150 N damps the gear acceleration", "accel_gear_rms", -1, _DAMPED),
    CrossClaim(
        "X2a", 1, 3, "18,000 r/h: larger gear-speed fluctuation", "omega_gear_std", +1, _INTENSIFIED
    ),
    CrossClaim(
        "X2b", 1, 3, "18,000 r/h: larger gear acceleration", "accel_gear_rms", +1, _INTENSIFIED
    ),
    CrossClaim(
        "X2c", 1, 3, "18,000 r/h: larger mesh-force fluctuation", "force_std", +1, _INTENSIFIED
    ),
    CrossClaim("X2d", 1, 3, "18,000 r/h: larger mesh-force peaks", "force_max", +1, _INTENSIFIED),
)

#: Claims the model cannot test (the quote, what part, why).
UNTESTABLE = (
    (
        "B-cost",
        "A further, practical insight emerges: a fractal dimension of D=1.5 appears to offer a "
        "favorable balance between achieving dynamic stability and managing associated "
        "manufacturing costs.",
        "the manufacturing-cost side of the balance",
        "the model has no cost; only the stability side is tested (claim B, the D = 1.5 balance)",
    ),
    (
        "B-cost'",
        "The simulation results point to an optimal range, exemplified by D=1.5 in this study, "
        "which balances the trade-off between dynamic smoothness and the practical "
        "manufacturing cost associated with achieving very high surface fractal dimensions.",
        "the manufacturing cost of high D",
        "not a model output",
    ),
)
#: The quote of the balance claim's stability side (tested by :func:`paper.balance`).
BALANCE_QUOTE = UNTESTABLE[0][1]

#: The seed's internal contradictions: (what, quote A, quote B).
CONTRADICTIONS = (
    (
        "Where low-D instability is placed: the abstract puts it at high speed without load; "
        "the cases put the pronounced low-D fluctuation in Case 1 (12,000 r/h, the lower "
        "speed) and call the high-speed picture mixed.",
        "Findings reveal that under high-speed, no-load conditions, a lower fractal dimension "
        "exacerbates nonlinear vibrations.",
        "Angular velocity fluctuations were most pronounced for lower fractal dimensions "
        "(D=1.1, 1.3), indicating stronger transient and nonlinear responses.",
    ),
    (
        "Where high-D high-frequency disturbances are placed: the abstract puts them under load "
        "at elevated speed; the only high-speed case (Case 3) has no load, and no loaded "
        "high-speed case is reported.",
        "Conversely, under load, a higher fractal dimension contributes to improved system "
        "stability but can intensify high-frequency disturbances at elevated speeds.",
        "Case 3: High-Speed, No-Load Condition at 18,000 r/h.",
    ),
    (
        "The backlash unit: the table gives millimetres (5.5-8.7 mm, a thousand times a "
        "gear pair's backlash), the centre distances match micrometres only in row 1 "
        "(docs/model.md section 2).",
        "| Fractal Dimension (D) | Calculated Backlash (mm) | Required Center Distance (mm) |",
        "| 1.1 | 5.5094 | 323.860 |",
    ),
)


def all_quotes() -> list[str]:
    """Every sentence this module quotes from the seed (for the verbatim test)."""
    out = list(SOURCES.values()) + [c.quote for c in CROSS] + [u[1] for u in UNTESTABLE]
    for _, a, b in CONTRADICTIONS:
        out += [a, b]
    return out


def _cross_frame(frames, cc: CrossClaim):
    """(column, indicator 0/1, values, n_invalid) of a cross-case claim."""
    cols, ind, vals, n_bad = None, [], [], 0
    for k, c in enumerate((cc.ref, cc.case)):
        f, bad, _ = verdicts.usable(frames[c])
        n_bad += bad
        claim = verdicts.Claim(cc.id, c, cc.text, cc.stat, cc.sign, window=cc.window)
        col, _ = verdicts.column(claim, f)
        if col is None or (cols is not None and col != cols):
            return None, None, None, n_bad
        cols = col
        x = f[col].to_numpy(dtype=float)
        vals.append(x)
        ind.append(np.full(len(x), float(k)))
    return cols, np.concatenate(ind), np.concatenate(vals), n_bad


def evaluate_cross(
    frames: dict[int, pd.DataFrame],
    *,
    n_boot: int = verdicts.N_BOOT,
    seed: int = 0,
    threshold: float = verdicts.THRESHOLD,
    steady_label: str = "steady",
) -> pd.DataFrame:
    """The cross-case claims: rho of the statistic against the case indicator (0: the
    reference case, 1: the other; stratified bootstrap within each case, all D pooled) and the
    median ratio case / reference with its interval, under the effect-size rule."""
    rows = []
    for k, cc in enumerate(CROSS):
        if cc.ref not in frames or cc.case not in frames:
            continue
        col, ind, s, n_bad = _cross_frame(frames, cc)
        if col is None:
            continue
        rho, lo, hi = verdicts.spearman_ci(ind, s, n_boot=n_boot, seed=seed + 101 + k)
        r, rlo, rhi = verdicts.ratio_ci(
            s[ind == 0], s[ind == 1], n_boot=n_boot, seed=seed + 211 + k
        )
        v, why = verdicts.effect_verdict((lo, hi), (rlo - 1.0, rhi - 1.0), cc.sign, threshold)
        trend = verdicts.rho_trend(rho, lo, hi)
        if v == verdicts.NO_EFFECT:
            why = f"{why}; {trend}"
        at = {
            verdicts.threshold_column(t): verdicts.effect_verdict(
                (lo, hi), (rlo - 1.0, rhi - 1.0), cc.sign, t
            )[0]
            for t in verdicts.THRESHOLDS
        }
        label = "start-up" if col.startswith("startup_") else steady_label
        rows.append(
            {
                "claim": cc.id,
                "cases": f"{cc.case} vs {cc.ref}",
                "text": cc.text,
                "stat": cc.stat,
                "column": col,
                "window_used": label,
                "expected": f"{'smaller' if cc.sign < 0 else 'larger'} in case {cc.case}",
                "n": int(np.isfinite(s).sum()),
                "n_invalid": n_bad,
                "rho": rho,
                "rho_lo": lo,
                "rho_hi": hi,
                "ratio": r,
                "ratio_lo": rlo,
                "ratio_hi": rhi,
                "verdict": v,
                "reason": why,
                "rho_trend": trend,
                **at,
                "quote": cc.quote,
            }
        )
    return pd.DataFrame(rows)


#: The column of a claim's verdicts at :data:`verdicts.THRESHOLDS`.
AT_THRESHOLDS = "verdict at t = " + " / ".join(f"{t:.0%}" for t in verdicts.THRESHOLDS)


def at_thresholds(row) -> str:
    """A claim row's verdicts at :data:`verdicts.THRESHOLDS`, "no effect / reproduced / ..."."""
    return " / ".join(str(row[verdicts.threshold_column(t)]) for t in verdicts.THRESHOLDS)


def _interval(lo: float, hi: float, fmt: str = "+.2f") -> str:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "–"
    return f"[{lo:{fmt}}, {hi:{fmt}}]"


def _ratio_text(r, lo, hi, ref=None, cmp_=None) -> str:
    if not math.isfinite(r):
        return "–"
    what = f"D={cmp_:g}/D={ref:g}: " if ref is not None and math.isfinite(ref) else ""
    return f"{what}{r:.3g} {_interval(lo, hi, '.3g')}"


def quoted_table(tab: pd.DataFrame, cross: pd.DataFrame | None, bal: dict | None) -> pd.DataFrame:
    """Every claim with the sentence it comes from, the statistic and window that test it,
    rho and the effect with their intervals and the verdict; then the cross-case claims, the
    balance and the untestable claims."""
    rows = []
    by = tab.set_index("claim") if len(tab) else pd.DataFrame()
    for cid in QUOTED:
        rows.append(_quoted_row(cid, by.loc[cid] if cid in by.index else None))
    for r in cross.itertuples(index=False) if cross is not None and len(cross) else []:
        rows.append(
            {
                "claim": r.claim,
                "seed's sentence": r.quote,
                "case": r.cases,
                "statistic (window)": f"{r.column} ({r.window_used})",
                "claimed": r.expected,
                "n (invalid)": f"{r.n} ({r.n_invalid})",
                "rho [95 %]": f"{r.rho:+.2f} {_interval(r.rho_lo, r.rho_hi)}",
                "effect [95 %]": f"ratio {_ratio_text(r.ratio, r.ratio_lo, r.ratio_hi)}",
                "verdict": r.verdict,
                AT_THRESHOLDS: at_thresholds(r._asdict()),
            }
        )
    rows += band_rows(tab)
    rows.append(_balance_row(bal))
    for uid, quote, part, why in UNTESTABLE:
        rows.append(
            {
                "claim": uid,
                "seed's sentence": quote,
                "case": "–",
                "statistic (window)": f"none: {part}",
                "claimed": "–",
                "n (invalid)": "–",
                "rho [95 %]": "–",
                "effect [95 %]": "–",
                "verdict": f"untestable ({why})",
                AT_THRESHOLDS: "–",
            }
        )
    return pd.DataFrame(rows)


def _quoted_row(cid: str, r) -> dict:
    claim = next(c for c in verdicts.CLAIMS if c.id == cid)
    base = {
        "claim": cid,
        "seed's sentence": SOURCES[cid],
        "case": str(claim.case),
        "claimed": f"{claim.stat} {'decreases' if claim.sign < 0 else 'increases'} with D",
    }
    if r is None:
        return base | {
            "statistic (window)": f"{claim.stat} ({claim.window}): not in the data",
            "n (invalid)": "–",
            "rho [95 %]": "–",
            "effect [95 %]": "–",
            "verdict": "not measured",
            AT_THRESHOLDS: "–",
        }
    flag = "" if r["window_ok"] else f"; claimed window: {claim.window}"
    return base | {
        "statistic (window)": f"{r['column']} ({r['window_used']}{flag})",
        "n (invalid)": f"{r['n']} ({r['n_invalid']})",
        "rho [95 %]": f"{r['rho']:+.2f} {_interval(r['rho_lo'], r['rho_hi'])}",
        "effect [95 %]": verdicts.survival_effect(r)
        if r.get("km_medians")
        else f"{r['effect_kind']} "
        + _ratio_text(
            1 + r["effect"], 1 + r["effect_lo"], 1 + r["effect_hi"], r["D_ref"], r["D_cmp"]
        ),
        "verdict": r["verdict"],
        AT_THRESHOLDS: at_thresholds(r),
    }


def _balance_row(bal: dict | None) -> dict:
    v = bal["verdict"] if bal else "not evaluated"
    detail = bal.get("reason", "") if bal else ""
    return {
        "claim": "B",
        "seed's sentence": BALANCE_QUOTE,
        "case": "1, 2, 3",
        "statistic (window)": "combined normalised score of the primary claims (stability side)",
        "claimed": "D = 1.5 among the two best D",
        "n (invalid)": "–",
        "rho [95 %]": "–",
        "effect [95 %]": detail,
        "verdict": f"{v} (stability side; the cost side is untestable)",
        AT_THRESHOLDS: "–",
    }


#: What a band's verdict says of it: the band moves with D (either side), stays, or is unclear.
_MOVES = {verdicts.REPRODUCED: "moves", verdicts.OPPOSITE: "moves", verdicts.NO_EFFECT: "stays"}


def band_split(tab: pd.DataFrame, cid: str) -> str:
    """Which part of the gear speed moves with D for a claim of :data:`verdicts.BAND_SPLITS`
    (its low band below lf_cutoff_orders, its mesh band above), from the claims table's
    verdicts: "the mesh band moves: low band stays (1a-lf: no effect, ...); mesh band moves
    (1a-mb: opposite, ...)"; ""
    where the table lacks either band."""
    by = tab.set_index("claim") if len(tab) else pd.DataFrame()
    parts, moving = [], []
    for band, bid in zip(("low band", "mesh band"), verdicts.BAND_SPLITS[cid], strict=True):
        if bid not in by.index:
            return ""
        r = by.loc[bid]
        ratio = _ratio_text(1 + r["effect"], 1 + r["effect_lo"], 1 + r["effect_hi"])
        move = _MOVES.get(r["verdict"], "unclear")
        moving += [band] if move == "moves" else []
        parts.append(f"{band} {move} ({bid}: {r['verdict']}, {r['effect_kind']} {ratio})")
    if len(moving) == 1:
        lead = f"the {moving[0]} moves"
    elif moving:
        lead = "both bands move"
    else:
        lead = "neither band moves beyond the threshold"
    return f"{lead}: " + "; ".join(parts)


def band_rows(tab: pd.DataFrame) -> list[dict]:
    """The quoted table's rows of :func:`band_split`: for each claim on the gear speed, which
    of its frequency bands moves with D (the verdict column says it)."""
    rows = []
    for cid, (low, mesh) in verdicts.BAND_SPLITS.items():
        text = band_split(tab, cid)
        if not text:
            continue
        claim = next(c for c in verdicts.CLAIMS if c.id == cid)
        rows.append(
            {
                "claim": f"{cid} bands",
                "seed's sentence": SOURCES[cid],
                "case": str(claim.case),
                "statistic (window)": f"{low} / {mesh}: the speed below / above lf_cutoff_orders "
                f"({claim.window})",
                "claimed": "the fluctuation the sentence speaks of decreases with D",
                "n (invalid)": "–",
                "rho [95 %]": "–",
                "effect [95 %]": "–",
                "verdict": text,
                AT_THRESHOLDS: "–",
            }
        )
    return rows
