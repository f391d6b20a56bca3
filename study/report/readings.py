"""Section 4, readings and robustness: the paper's claims under every reading of the seed
(``readings_<name>`` datasets beside the paper datasets: amplitude conventions, the seed
table's constant backlash under its three readings, the W-M coordinate, gamma), the readings x
claims matrix, which reading is physically defensible (:data:`PHYSICAL`, independent of the
verdicts), invalid readings counted with their reasons, and the robustness
of each verdict over one-at-a-time settings (``robust_<reading>_<factor>`` datasets), and the
paper-case variants beside the shipped cases (``paper_case<c>_<variant>`` datasets, e.g. the
steady-contact Case 2)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pandas as pd

from gearsweep.study.dataset import layout
from gearsweep.study.dataset.read import Data, load
from gearsweep.study.paper import claims, seed_claims, verdicts
from gearsweep.study.report.render import Report, Section, table

READINGS = "readings_"
ROBUST = "robust_"
#: The grid axes that define the cases (not robustness settings).
CASE_AXES = ("D", "load", "speed_rph")


def _datasets(parent: Path, prefix: str) -> dict[str, Data]:
    out = {}
    for path in sorted(parent.glob(f"{prefix}*")):
        if (path / layout.STUDY_FILE).exists():
            try:
                out[path.name[len(prefix) :]] = load(path)
            except Exception:  # noqa: BLE001 - a broken dataset is named, not fatal
                out[path.name[len(prefix) :]] = None
    return out


#: Statistics compared to tell whether a cell's replicates are one and the same run.
RUN_SIGNATURE = ("dte_rms", "force_std", "omega_gear_std")


def identical_cells(frame: pd.DataFrame) -> tuple[int, int]:
    """(cells whose replicates all gave the same run, cells with more than one replicate): the
    replicates of a deterministic reading repeat one run, so their intervals say nothing."""
    cols = [c for c in RUN_SIGNATURE if c in frame]
    if "cell" not in frame or not cols:
        return 0, 0
    groups = [g for _, g in frame.groupby("cell") if len(g) > 1]
    same = sum(all(g[c].nunique(dropna=False) == 1 for c in cols) for g in groups)
    return int(same), len(groups)


def instances_row(name: str, d: Data) -> dict:
    """Instances, invalid readings (with their reasons), diverged among the valid ones, and
    the cells whose replicates are identical runs."""
    valid, n_bad, issues = verdicts.usable(d.frame)
    div = int(valid["diverged"].astype(bool).sum()) if "diverged" in valid else 0
    same, cells = identical_cells(valid)
    return {
        "reading": name,
        "dataset": str(d.root),
        "instances": d.n,
        "invalid readings": n_bad,
        "reasons": "; ".join(f"{k}: {v}" for k, v in issues.items()) or "–",
        "diverged (valid readings)": div,
        "used": len(valid) - div,
        "cells with identical replicates (valid rows)": f"{same} of {cells}",
    }


def evaluate_reading(d: Data, *, n_boot: int, seed: int, threshold: float) -> pd.DataFrame:
    """The claims (per D and cross-case) on one reading's dataset, one verdict per claim."""
    frames = claims.censor_settling(claims.readings_frames(d), d)
    label = claims.steady_label(d)
    tab = claims.evaluate(frames, n_boot=n_boot, seed=seed, threshold=threshold, label=label)
    cross = seed_claims.evaluate_cross(
        frames, n_boot=n_boot, seed=seed, threshold=threshold, steady_label=label
    )
    keep = ["claim", "case", "column", "verdict", "rho", "effect"]
    parts = [tab.assign(case=tab["case"].astype(str))[keep]] if len(tab) else []
    if len(cross):
        parts.append(cross.assign(effect=cross["ratio"] - 1.0, case=cross["cases"])[keep])
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=keep)


def matrix_claims() -> list[str]:
    """The claims of the matrix: the quoted ones, then the cross-case ones."""
    return list(seed_claims.QUOTED) + [c.id for c in seed_claims.CROSS]


def matrix(evals: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Claims x readings: the verdict with rho and the effect (a claim that repeats another's
    test says so); a last row counts the reproduced distinct tests."""
    rows = []
    leads = {name: _leads(ev) for name, ev in evals.items()}
    for cid in matrix_claims():
        row = {"claim": cid}
        for name, ev in evals.items():
            hit = ev[ev["claim"] == cid]
            lead = leads[name].get(cid, cid)
            text = "–" if hit.empty else _cell_text(hit.iloc[0])
            row[name] = text if lead == cid else f"{text}; the test of {lead}"
        rows.append(row)
    rows.append({"claim": TALLY} | {k: _score_text(v) for k, v in evals.items()})
    return pd.DataFrame(rows)


#: The label of the matrix's tally row.
TALLY = "reproduced / distinct tests"


def _leads(ev: pd.DataFrame) -> dict[str, str]:
    """Claim -> the claim whose test it is (over the matrix claims of one reading)."""
    sub = ev[ev["claim"].isin(matrix_claims())]
    rows = list(zip(sub["claim"], sub["case"], sub["column"], strict=True))
    return {c: lead for c, (lead, _) in verdicts.leads_of(rows).items()}


def _cell_text(hit: pd.Series) -> str:
    """``verdict (ρ, effect)``; a statistic with one value everywhere has neither."""
    rho, eff = float(hit["rho"]), float(hit["effect"])
    if not (math.isfinite(rho) and math.isfinite(eff)):
        return f"{hit['verdict']} (constant)" if hit["verdict"] == "no effect" else hit["verdict"]
    return f"{hit['verdict']} (ρ {rho:+.2f}, {eff:+.0%})"


def score(ev: pd.DataFrame) -> tuple[int, int, int]:
    """(reproduced, opposite, tested) over the distinct tests of the matrix claims (claims that
    repeat another's test, :func:`verdicts.leads_of`, count once)."""
    sub = ev[ev["claim"].isin(matrix_claims())]
    if sub.empty:
        return 0, 0, 0
    tests = verdicts.distinct_tests(sub)
    return (
        int((tests["verdict"] == "reproduced").sum()),
        int((tests["verdict"] == "opposite").sum()),
        len(tests),
    )


def _score_text(ev: pd.DataFrame) -> str:
    rep, opp, n = score(ev)
    claims = int(ev["claim"].isin(matrix_claims()).sum())
    return f"{rep} / {n} ({opp} opposite; {claims} claims)"


#: Which readings of the seed are physically defensible, and why: stated from the model and the
#: seed's text alone, before and independent of any verdict (choosing the reading that
#: reproduces most would be circular). docs/report.md section 4.
PHYSICAL: dict[str, tuple[str, str]] = {
    "rms": (
        "yes",
        "the roughness RMS R_q is fixed, so D changes the spectral shape of the flank only: a "
        "test of D at a given roughness, dimensionally consistent",
    ),
    "continuous": ("yes", "as rms, with new roughness at every engagement (no wrap at p_bt)"),
    "gamma2": ("yes", "as rms, with another admissible W-M scaling constant (gamma = 2)"),
    "mb": (
        "no",
        "with G fixed the roughness amplitude changes by orders of magnitude with D (RMS 12 to "
        "13,700 b_0 at D = 1.1-1.3): the trend is the amplitude's, not D's",
    ),
    "seed": ("no", "as mb, and A = G^(D-1) with G in metres is dimensionally inconsistent"),
    "seed_table": (
        "no",
        "takes the printed b_tb as the dead zone's half-width b_0, but the seed's own "
        "centre-distance equation takes b_tb as the total backlash (twice b_0)",
    ),
    "seed_table_total": (
        "yes (of the seed-table readings)",
        "b_0 = b_tb / 2: the printed value is the total backlash its equation uses, in um, the "
        "unit in which the standard relation reproduces the first row's centre distance",
    ),
    "seed_table_centre": (
        "no",
        "j_bt from the printed centre distances (5.2 to 226 um): they rise about 70 times faster "
        "than the printed backlash through an equation printed with a wrong sign and no cos(beta), "
        "and a 40-fold clearance change from a surface fractal dimension is not physical",
    ),
}


def physical_table(names: list[str]) -> pd.DataFrame:
    """:data:`PHYSICAL` for the readings ``names`` (those present), in the order given."""
    rows = [
        {"reading": n, "physically defensible": PHYSICAL[n][0], "why": PHYSICAL[n][1]}
        if n in PHYSICAL
        else {"reading": n, "physically defensible": "not assessed", "why": "–"}
        for n in names
    ]
    return pd.DataFrame(rows, columns=["reading", "physically defensible", "why"])


def best_reading(evals: dict[str, pd.DataFrame]) -> str | None:
    """The reading with most claims reproduced (ties: fewer opposite, then the first): a tally
    shown for information, never the choice of a reading (:data:`PHYSICAL` is)."""
    if not evals:
        return None
    return max(evals, key=lambda k: (score(evals[k])[0], -score(evals[k])[1]))


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _settings(d: Data) -> list[tuple[str, pd.DataFrame]]:
    """(label, rows) per value combination of the grid axes that are not case axes."""
    axes = [a for a in d.grid_axes if a not in CASE_AXES and d.frame[a].nunique() > 1]
    if not axes:
        return [(d.name, d.frame)]
    out = []
    for key, sub in d.frame.groupby(axes, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        out.append((", ".join(f"{a}={_fmt(v)}" for a, v in zip(axes, key, strict=True)), sub))
    return out


def robustness(
    robust: dict[str, Data],
    base: dict[str, pd.DataFrame],
    *,
    n_boot: int,
    seed: int,
    threshold: float,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(per setting: reading, setting, claim, verdict; per claim and reading: in how many
    settings the baseline verdict holds and in how many the claim is reproduced)."""
    rows = []
    for name, d in robust.items():
        reading = next((r for r in sorted(base, key=len, reverse=True) if name.startswith(r)), None)
        if d is None or reading is None:
            continue
        for label, sub in _settings(d):
            one = Data(d.root, d.content, sub, None, d.units, d.versions, d.device, d.grid_axes)
            ev = evaluate_reading(one, n_boot=n_boot, seed=seed, threshold=threshold)
            for r in ev.itertuples(index=False):
                rows.append(
                    {"reading": reading, "setting": f"{name[len(reading) + 1 :]}: {label}"}
                    | {"claim": r.claim, "verdict": r.verdict, "rho": r.rho}
                )
    per = pd.DataFrame(rows)
    return per, _robust_counts(per, base)


def _robust_counts(per: pd.DataFrame, base: dict[str, pd.DataFrame]) -> pd.DataFrame:
    out = []
    if per.empty:
        return pd.DataFrame(out)
    for (reading, cid), sub in per.groupby(["reading", "claim"], sort=False):
        if cid not in matrix_claims():
            continue
        b = base[reading]
        bv = b.loc[b["claim"] == cid, "verdict"]
        bv = bv.iloc[0] if len(bv) else "–"
        n = len(sub) + 1  # the baseline is a setting too
        out.append(
            {
                "reading": reading,
                "claim": cid,
                "baseline verdict": bv,
                "settings": n,
                "baseline verdict holds": int((sub["verdict"] == bv).sum()) + 1,
                "reproduced": int((sub["verdict"] == "reproduced").sum()) + int(bv == "reproduced"),
                "verdicts in the settings": json.dumps(sub["verdict"].value_counts().to_dict()),
            }
        )
    return pd.DataFrame(out)


def _replicates(datasets: dict[str, Data]) -> str:
    """ "n (names)" per distinct replicate count of ``datasets``."""
    by: dict[int, list[str]] = {}
    for name, d in datasets.items():
        by.setdefault(int(d.content.get("study", {}).get("replicates", 0)), []).append(name)
    return "; ".join(f"{n} ({', '.join(sorted(v))})" for n, v in sorted(by.items()))


def readings_section(
    rep: Report, sec: Section, first: Data, *, n_boot: int, seed: int, threshold: float
) -> dict:
    """The readings matrix and the robustness counts (from the datasets beside ``first``)."""
    found = _datasets(first.root.parent, READINGS)
    ok = {k: d for k, d in found.items() if d is not None}
    if not ok:
        rep.add(sec, "paper_readings.html", found=False, broken=sorted(found))
        return {}
    inst = pd.DataFrame([instances_row(k, d) for k, d in ok.items()])
    rep.csv(inst, "paper_readings_instances")
    evals = {
        k: evaluate_reading(d, n_boot=n_boot, seed=seed, threshold=threshold) for k, d in ok.items()
    }
    mat = matrix(evals)
    rep.csv(mat, "paper_readings_matrix")
    # the defensible best: among readings whose every instance is a valid reading and ran to
    # the end (a trend carried by diverged or meaningless inputs is not a reproduction)
    clean = [r["reading"] for r in inst.to_dict("records") if r["used"] == r["instances"]]
    overall = best_reading(evals)
    best = best_reading({k: evals[k] for k in clean}) or overall
    robust = _datasets(first.root.parent, ROBUST)
    per, counts = robustness(robust, evals, n_boot=n_boot, seed=seed, threshold=threshold)
    if len(per):
        rep.csv(per, "paper_robustness_settings")
        rep.csv(counts, "paper_robustness")
    rep.add(
        sec,
        "paper_readings.html",
        found=True,
        broken=sorted(k for k, d in found.items() if d is None),
        threshold=threshold,
        instances=table(inst),
        physical=table(physical_table(list(ok))),
        matrix=table(mat, classes="small"),
        best=best,
        best_score=_score_text(evals[best]) if best else "",
        overall=overall,
        overall_score=_score_text(evals[overall]) if overall else "",
        clean=clean,
        robust=table(counts, classes="small") if len(counts) else None,
        robust_sets=sorted(robust),
        replicates=_replicates({**ok, **{k: d for k, d in robust.items() if d is not None}}),
        n_settings=per.groupby("reading")["setting"].nunique().to_dict() if len(per) else {},
    )
    return {
        "readings": evals,
        "readings_matrix": mat,
        "best_reading": best,
        "best_overall": overall,
        "robust": counts,
    }


#: A paper-case variant's dataset: ``paper_case<case>_<variant>`` beside the paper datasets.
VARIANT = re.compile(r"paper_case([123])_(\w+)")


def variant_table(shipped: pd.DataFrame, variants: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per claim of the shipped case's claims table ``shipped`` (columns ``claim``,
    ``column``, ``rho``, ``effect``, ``verdict`` and the threshold verdicts): its rho, median
    ratio and verdict at the three thresholds, then the same for each variant's table."""

    def cell(r) -> str:
        ratio = f"{1 + r['effect']:.3g}" if math.isfinite(r["effect"]) else "–"
        return f"{r['verdict']} (ρ {r['rho']:+.2f}, ratio {ratio}; {seed_claims.at_thresholds(r)})"

    rows = []
    by = {name: t.set_index("claim") for name, t in variants.items()}
    for r in shipped.to_dict("records"):
        row = {"claim": r["claim"], "statistic": r["column"], "shipped": cell(r)}
        for name, t in by.items():
            row[name] = cell(t.loc[r["claim"]]) if r["claim"] in t.index else "–"
        rows.append(row)
    return pd.DataFrame(rows)


def _case_claims(d: Data, case: int, *, n_boot: int, seed: int, threshold: float) -> pd.DataFrame:
    """The claims of paper case ``case`` (all its rows) on the whole of dataset ``d``."""
    frames = claims.censor_settling({case: d.frame}, d)
    own = tuple(c for c in verdicts.CLAIMS if c.case == case)
    kw = dict(n_boot=n_boot, seed=seed, threshold=threshold)
    return claims.evaluate(frames, **kw, label=claims.steady_label(d), claims=own)


def variants_section(
    rep: Report, sec: Section, cases: dict[int, Data], *, n_boot: int, seed: int, threshold: float
) -> dict:
    """The verdicts of each paper-case variant beside its shipped case (the variants found
    beside the paper datasets, :data:`VARIANT`)."""
    first = cases[min(cases)]
    found: dict[int, dict[str, Data]] = {}
    for path in sorted(first.root.parent.glob("paper_case*_*")):
        m = VARIANT.fullmatch(path.name)
        if m and int(m.group(1)) in cases and (path / layout.STUDY_FILE).exists():
            found.setdefault(int(m.group(1)), {})[m.group(2)] = load(path)
    out = {}
    for case, named in found.items():
        kw = dict(n_boot=n_boot, seed=seed, threshold=threshold)
        shipped = _case_claims(cases[case], case, **kw)
        mat = variant_table(shipped, {n: _case_claims(d, case, **kw) for n, d in named.items()})
        rep.csv(mat, f"paper_case{case}_variants")
        rep.add(
            sec,
            "paper_variants.html",
            case=case,
            title=verdicts.CASES[case]["title"],
            variants={name: d.model for name, d in named.items()},
            shipped=cases[case].model,
            matrix=table(mat, classes="small"),
            threshold=threshold,
        )
        out[f"case{case}_variants"] = mat
    return out
