"""Section 4, the statistics: the paper's claims evaluated on datasets (Spearman ρ against D
with bootstrap intervals and verdicts, :mod:`study.paper`), the D = 1.5 balance, the
amplitude conventions, the seed's backlash table and the start-up peaks, as tables."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd

from gearsweep.kernels.geometry import seed_table_comparison
from gearsweep.study.analysis import maps
from gearsweep.study.dataset.read import Data
from gearsweep.study.paper import seed_claims, verdicts


def case_warnings(cases: dict[int, Data]) -> list[str]:
    """Where a paper-case dataset differs from the paper's case (load, speed, D levels)."""
    out = []
    for c, d in cases.items():
        want = verdicts.CASES[c]
        for key in ("load", "speed_rph"):
            got = d.setting(key)
            try:
                ok = got is not None and math.isclose(float(got), want[key])
            except (TypeError, ValueError):
                ok = False
            if not ok:
                out.append(
                    f"case {c} ({d.root}): {key} = {got}, the paper's case has {want[key]:g}"
                )
        if "D" not in d.frame:
            out.append(f"case {c} ({d.root}): no D column")
        elif sorted(d.frame["D"].unique()) != list(verdicts.PAPER_D):
            out.append(
                f"case {c} ({d.root}): D = {sorted(d.frame['D'].unique())}, the paper "
                f"has {list(verdicts.PAPER_D)}"
            )
    return out


def _fmt_medians(med: dict) -> str:
    return ", ".join(f"{d:g}: {v:.3g}" for d, v in med.items())


def claims_table(tab: pd.DataFrame, units: dict[str, str]) -> pd.DataFrame:
    """The claim statistics as the page shows them (display units)."""
    rows = []
    for r in tab.itertuples(index=False):
        scale, shown = maps.display_scale(units.get(r.stat, ""))
        rows.append(
            {
                "claim": r.claim,
                "case": r.case,
                "paper's claim": r.text,
                "statistic": f"{r.stat} [{shown}]",
                "claimed trend": r.expected,
                "n": r.n,
                "Spearman rho": r.rho,
                "95 % CI (bootstrap)": f"[{r.rho_lo:+.3f}, {r.rho_hi:+.3f}]",
                "95 % CI (Fisher z)": f"[{r.fisher_lo:+.3f}, {r.fisher_hi:+.3f}]",
                "medians by D": _fmt_medians({d: v * scale for d, v in r.medians.items()}),
                "median ratio D=1.9/1.1": r.ratio_hi_lo_D,
                "verdict": r.verdict,
                "why": r.reason,
            }
        )
    return pd.DataFrame(rows)


def with_json_medians(tab: pd.DataFrame) -> pd.DataFrame:
    """A claims table with its ``medians`` column as JSON (for the CSV)."""
    return tab.assign(medians=tab["medians"].map(json.dumps))


def case_frames(d: Data, cases: dict | None = None) -> dict[int, pd.DataFrame]:
    """The rows of a dataset at each paper case's operating point (load and speed, swept or
    fixed), where it has a D column with at least three levels."""
    if "D" not in d.frame or d.frame["D"].nunique() < 3:
        return {}
    frames = {}
    for c, want in (cases or verdicts.CASES).items():
        rows = np.ones(len(d.frame), dtype=bool)
        for key in ("load", "speed_rph"):
            if key in d.frame:
                rows &= np.isclose(d.frame[key].to_numpy(dtype=float), want[key])
            else:
                try:
                    ok = math.isclose(float(d.setting(key) or 0.0), want[key])
                except (TypeError, ValueError):
                    ok = False
                rows &= ok
        if rows.any():
            frames[c] = d.frame[rows]
    return frames


def primary_claims() -> tuple:
    return tuple(c for c in verdicts.CLAIMS if c.primary)


def convention_claims(
    conv: Data, n_boot: int, seed: int, threshold: float = verdicts.THRESHOLD
) -> pd.DataFrame | None:
    """The primary claims on the convention dataset, per ``wm_amplitude`` it holds."""
    frames = case_frames(conv)
    out = []
    if "wm_amplitude" in conv.frame:
        groups = list(conv.frame.groupby("wm_amplitude"))
    else:
        groups = [(conv.setting("wm_amplitude"), conv.frame)]
    for name, _ in groups:
        fr = {
            c: f[f["wm_amplitude"] == name] if "wm_amplitude" in f else f for c, f in frames.items()
        }
        tab = evaluate(
            fr,
            n_boot=n_boot,
            seed=seed,
            threshold=threshold,
            label=steady_label(conv),
            claims=primary_claims(),
        )
        tab.insert(0, "convention", name)
        out.append(tab)
    return pd.concat(out, ignore_index=True) if out else None


def convention_rows(conv_tab: pd.DataFrame, primary: pd.DataFrame, conv: str) -> pd.DataFrame:
    """The convention comparison beside the main datasets' ρ and verdict per claim."""
    main = primary.set_index("claim")
    rows = []
    for r in conv_tab.itertuples(index=False):
        base = main.loc[r.claim] if r.claim in main.index else None
        rows.append(
            {
                "claim": r.claim,
                "statistic": r.stat,
                "convention": r.convention,
                "n": r.n,
                "rho": r.rho,
                "95 % CI": f"[{r.rho_lo:+.3f}, {r.rho_hi:+.3f}]",
                "verdict": r.verdict,
                f"rho ({conv}, main datasets)": base["rho"] if base is not None else math.nan,
                f"verdict ({conv})": base["verdict"] if base is not None else "",
            }
        )
    return pd.DataFrame(rows)


def convention_groups(conv_tab: pd.DataFrame) -> pd.DataFrame:
    """The claim verdicts per convention."""
    gv = []
    for name, sub in conv_tab.groupby("convention", sort=False):
        g = verdicts.group_verdicts(sub)
        g.insert(0, "convention", name)
        gv.append(g)
    return pd.concat(gv, ignore_index=True)


def balance_table(bal: dict) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "D": bal["D"],
            "score": bal["score"],
            "score 95 % lo": bal["score_lo"],
            "score 95 % hi": bal["score_hi"],
            "minimax score": bal["minimax_score"],
        }
    )


def amplitude_table(first: Data) -> pd.DataFrame | None:
    """RMS roughness per D under the three conventions (G matched at D = 1.5)."""
    m = first.model
    try:
        return verdicts.amplitude_conventions(
            roughness_rms=float(m.get("roughness_rms_pinion", 2e-6)),
            backlash=float(m.get("backlash", first.setting("backlash") or 5e-6)),
            gamma=float(m.get("gamma", 1.5)),
            n_min=int(m.get("n_min", 0)),
            n_max=int(m.get("n_max", 10)),
            sample_length=float(first.frame["sample_length_used"].iloc[0]),
        )
    except (TypeError, ValueError, KeyError):
        return None


def amplitude_shown(amp: pd.DataFrame) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "D": amp["D"],
            "rms: R_q [µm]": amp["Rq_rms_m"] * 1e6,
            "mb: R_q [µm]": amp["Rq_mb_m"] * 1e6,
            "seed: R_q [µm]": amp["Rq_seed_m"] * 1e6,
            "rms: R_q/b_0": amp["Rq_rms_over_b0"],
            "mb: R_q/b_0": amp["Rq_mb_over_b0"],
            "seed: R_q/b_0": amp["Rq_seed_over_b0"],
        }
    )


def seed_tables() -> tuple[pd.DataFrame, pd.DataFrame]:
    """(the seed table comparison as computed, as the page shows it)."""

    rows = pd.DataFrame(seed_table_comparison())
    shown = pd.DataFrame(
        {
            "D": rows["D"],
            "printed b": rows["seed_backlash_mm"],
            "printed a_w [mm]": rows["seed_centre_distance_mm"],
            "standard, b in µm [mm]": rows["standard_um_reading_mm"],
            "diff [µm]": rows["standard_um_reading_diff_mm"] * 1e3,
            "standard, b in mm [mm]": rows["standard_mm_reading_mm"],
            "diff [mm]": rows["standard_mm_reading_diff_mm"],
            "seed formula, b in µm [mm]": rows["seed_formula_um_reading_mm"],
            "diff [mm] ": rows["seed_formula_um_reading_diff_mm"],
            "seed formula, b in mm [mm]": rows["seed_formula_mm_reading_mm"],
            "diff [mm]  ": rows["seed_formula_mm_reading_diff_mm"],
        }
    )
    return rows, shown


#: Columns of the start-up peaks shown on the page.
PEAK_COLUMNS = [
    "D",
    "instance",
    "alpha_peak_startup",
    "alpha_peak_after",
    "force_peak_startup",
    "force_peak_after",
]


def startup_peaks(d: Data) -> pd.DataFrame:
    """Peaks of each kept history during the ramp and after it, with its D."""
    peaks = verdicts.startup_peaks(d.hist, d.ramp())
    return peaks.merge(d.frame[["instance", "D"]], on="instance")


# --- effect-size verdicts, windows, quoted claims, readings, robustness -------------------------


def steady_label(d: Data) -> str:
    """What the unprefixed columns of ``d`` cover: the steady window, or the whole record where
    the study records from t = 0."""
    w = d.setting("warmup_periods")
    try:
        w = int(w)
    except (TypeError, ValueError):
        return "steady"
    return verdicts.WHOLE_RECORD if w == 0 else f"steady (after {w} warm-up periods)"


def readings_frames(d: Data) -> dict[int, pd.DataFrame]:
    """The paper cases of a dataset, and the abstract's 150 N at 18,000 r/h where it has it."""
    return case_frames(d, verdicts.ALL_CASES)


def paired(d: Data) -> bool:
    """Whether a dataset's replicates are paired across its cells (common random numbers: the
    study's ``pairing = "replicate"``; a record without ``pairing`` is instance-keyed)."""
    return d.study.get("pairing") == "replicate"


def evaluate(
    frames,
    *,
    n_boot: int,
    seed: int,
    threshold: float,
    label: str,
    claims=None,
    paired: tuple[int, ...] = (),
):
    """The effect-size rule on ``frames`` (all claims by default); ``paired``: the cases whose
    frames are replicate-paired (paired effects, :func:`verdicts.evaluate_claims`)."""
    return verdicts.evaluate_claims(
        frames,
        claims or verdicts.CLAIMS,
        n_boot=n_boot,
        seed=seed,
        threshold=threshold,
        rule="effect",
        steady_label=label,
        paired=paired,
    )


def effect_table(tab: pd.DataFrame, units: dict[str, str]) -> pd.DataFrame:
    """The claim statistics under the effect-size rule as the page shows them."""
    rows = []
    for r in tab.itertuples(index=False):
        scale, shown = maps.display_scale(units.get(r.column, units.get(r.stat, "")))
        rows.append(
            {
                "claim": r.claim,
                "case": r.case,
                "statistic [unit]": f"{r.column} [{shown}]",
                "window": r.window_used + ("" if r.window_ok else f" (claimed: {r.window})"),
                "claimed trend": r.expected,
                "n (invalid, no value)": f"{r.n} ({r.n_invalid}, {r.n_nonfinite})",
                "Spearman rho [95 %]": f"{r.rho:+.3f} [{r.rho_lo:+.3f}, {r.rho_hi:+.3f}]",
                "effect [95 %]": (
                    verdicts.survival_effect(r._asdict())
                    if r.km_medians
                    else f"{r.effect_kind} D={r.D_cmp:g}/{r.D_ref:g}: {1 + r.effect:.3g} "
                    f"[{1 + r.effect_lo:.3g}, {1 + r.effect_hi:.3g}]" + _unpaired(r)
                ),
                "threshold (resolution)": _threshold_text(r),
                "HL shift / median(D_ref) [95 %]": (
                    f"{r.hl_rel:+.3f} [{r.hl_rel_lo:+.3f}, {r.hl_rel_hi:+.3f}]"
                ),
                "medians by D": f"Kaplan-Meier [s]: {r.km_medians}"
                if r.km_medians
                else _fmt_medians({d: v * scale for d, v in r.medians.items()}),
                "verdict": r.verdict,
                seed_claims.AT_THRESHOLDS: seed_claims.at_thresholds(r._asdict()),
                "rank-only rule": r.rank_verdict,
                "why": r.reason,
            }
        )
    return pd.DataFrame(rows)


def _unpaired(r) -> str:
    """The unpaired ratio of medians beside a paired effect (the interval pairing shrinks)."""
    if r.pairing != "paired":
        return ""
    return (
        f"; unpaired {r.ratio_unpaired:.3g} [{r.ratio_unpaired_lo:.3g}, {r.ratio_unpaired_hi:.3g}]"
    )


def _threshold_text(r) -> str:
    """The threshold beside the statistic's resolution, flagged where it is below."""
    if r.km_medians or not np.isfinite(r.resolution):
        return f"{r.threshold:.0%}"
    flag = ": threshold below resolution" if r.below_resolution else ""
    return f"{r.threshold:.0%} ({r.resolution:.1%}{flag})"


def contradictions_table() -> pd.DataFrame:

    return pd.DataFrame(
        [{"what": w, "one place": a, "another place": b} for w, a, b in seed_claims.CONTRADICTIONS]
    )


def censor_settling(frames: dict[int, pd.DataFrame], d: Data) -> dict[int, pd.DataFrame]:
    """``settling_time`` NaN means "never settled within the record" for a run that did not
    diverge: such instances are the slowest, so they are censored at the end of the record
    (``(warm-up + record) / f_mesh - ramp_time``, the instance's own warm-up
    ``settle_periods`` where the dataset has it) instead of dropping out (which would make a
    D whose runs rarely settle look fast). The censored count is in ``settling_censored``."""
    windows = d.periods()
    if windows is None:
        return frames
    periods = windows[0] + windows[1]
    out = {}
    for c, f in frames.items():
        f = f.copy()
        for col in verdicts.CENSORED_COLUMNS:
            if col not in f or "mesh_frequency" not in f or not np.isfinite(f[col]).any():
                continue
            n_periods = (
                f["settle_periods"].to_numpy(dtype=float) + windows[1]
                if "settle_periods" in f
                else periods
            )
            end = n_periods / f["mesh_frequency"].to_numpy(dtype=float) - d.ramp()
            miss = ~np.isfinite(f[col].to_numpy(dtype=float))
            if "diverged" in f:
                miss &= ~f["diverged"].astype(bool).to_numpy()
            f.loc[miss, col] = end[miss]
            f["settling_censored"] = miss
        out[c] = f
    return out
