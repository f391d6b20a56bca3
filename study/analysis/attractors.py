"""Coexisting attractors: the instances of a grid cell grouped by the orbit they settled on,
and each attractor's basin stability (the fraction of the cell's initial states that reach it,
with its Wilson interval).

Rule (docs/study.md, "Attractors"): instances are compared within a cell, in instance order,
each against the first member of every group found so far, and join the first group they
match; two instances match when

* both diverged; or
* both have the same Poincaré period p >= 1 and the same impact class, and their last p strobe
  points (delta once per mesh period, rotated so that the cycle starts at its smallest value,
  which removes the phase of a period-p orbit) differ by at most ``tol`` times the cell's scale
  (the median peak-to-peak delta of its instances); or
* both are non-periodic (p = 0: chaotic, quasi-periodic or not settled) with the same regime
  and impact class and their ``dte_rms`` values are not separated: the non-periodic instances
  of a (regime, impact class) are sorted by ``dte_rms`` and split where two neighbours differ
  by more than the factor 1 + ``rms_tol`` (single linkage on log dte_rms; the statistics of a
  chaotic orbit scatter over a finite window, so only a clear gap separates two such
  attractors).

The statistics cover the recorded window. Groups are numbered by basin size (0 = the largest),
ties by first instance, so the assignment depends only on the instances' results, never on the
chunking, partition or row order of a run.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from gearsweep.study.analysis import maps

#: Default tolerances of the matching rule.
TOL = 0.02
RMS_TOL = 0.25
#: Impact classes that count as "safe": no impact, or single-sided impacts only.
SAFE_CLASSES = ("NC", "NI", "SSI")


def _signature(row, period: int) -> np.ndarray:
    points = np.asarray(row["poincare_dte"], dtype=float)[-period:]
    return np.roll(points, -int(np.argmin(points)))


def _same_periodic(a, b, scale: float, tol: float) -> bool:
    if a["diverged"] or b["diverged"]:
        return bool(a["diverged"] and b["diverged"])
    p = int(a["poincare_period"])
    if p != int(b["poincare_period"]) or a["impact_class"] != b["impact_class"]:
        return False
    sa, sb = _signature(a, p), _signature(b, p)
    return bool(np.all(np.isfinite(sa)) and np.max(np.abs(sa - sb)) <= tol * scale)


def _cell_groups(part: pd.DataFrame, tol: float, rms_tol: float) -> np.ndarray:
    """Group number per row of one cell's rows (in instance order), before renumbering."""
    p2p = (part["dte_max"] - part["dte_min"]).to_numpy(dtype=float)
    scale = max(float(np.nanmedian(p2p)) if np.isfinite(p2p).any() else 1.0, 1e-15)
    label = np.full(len(part), -1, dtype=np.int64)
    unsettled = part["regime"].to_numpy() == "unsettled"
    periodic = (part["diverged"].to_numpy(bool)) | (part["poincare_period"].to_numpy() >= 1)
    periodic &= ~unsettled
    reps: list[int] = []
    for j in np.flatnonzero(periodic):
        a = part.iloc[j]
        match = [g for g, r in enumerate(reps) if _same_periodic(a, part.iloc[r], scale, tol)]
        if match:
            label[j] = match[0]
        else:
            reps.append(j)
            label[j] = len(reps) - 1
    n_groups = len(reps)
    rest = np.flatnonzero(~periodic)  # unsettled rows: one group of their own (key "unsettled")
    regime, cls = part["regime"].to_numpy(), part["impact_class"].to_numpy()
    keys = np.array(
        ["unsettled" if unsettled[j] else f"{regime[j]}|{cls[j]}" for j in rest], dtype=object
    )
    for key in dict.fromkeys(keys):
        rows = rest[keys == key]
        if key == "unsettled":
            label[rows] = n_groups
            n_groups += 1
            continue
        rms = np.log(np.maximum(part["dte_rms"].to_numpy(dtype=float)[rows], 1e-300))
        order = np.argsort(rms, kind="stable")
        cut = np.concatenate([[0], np.cumsum(np.diff(rms[order]) > np.log1p(rms_tol))])
        label[rows[order]] = n_groups + cut
        n_groups += int(cut[-1]) + 1
    return label


def one_start_per_cell(frame: pd.DataFrame) -> bool:
    """Whether every instance of each cell started from the same state (e.g. all from the
    static equilibrium): its basin tables then measure no basin of attraction."""
    start = frame.groupby("cell")[["dte_initial", "dte_rate_initial"]].nunique()
    return bool((start <= 1).all().all())


def assign(frame: pd.DataFrame, *, tol: float = TOL, rms_tol: float = RMS_TOL) -> np.ndarray:
    """Attractor number per instance of ``frame`` (within its cell; see the module rule)."""
    out = np.full(len(frame), -1, dtype=np.int64)
    order = np.argsort(frame["instance"].to_numpy(), kind="stable")
    cells = frame["cell"].to_numpy()
    for cell in np.unique(cells):
        rows = order[cells[order] == cell]
        label = _cell_groups(frame.iloc[rows], tol, rms_tol)
        first = np.array([np.flatnonzero(label == g)[0] for g in range(label.max() + 1)])
        sizes = np.bincount(label)
        rank = np.lexsort((first, -sizes))  # by basin size, ties by first instance
        renumber = np.empty_like(rank)
        renumber[rank] = np.arange(len(rank))
        out[rows] = renumber[label]
    return out


def basins(frame: pd.DataFrame, attractor: np.ndarray, axes: list[str]) -> pd.DataFrame:
    """One row per (cell, attractor): the grid values, basin count k of n, the basin
    stability k/n with its Wilson 95 % interval, the attractor's period, impact class, regime,
    median dte_rms [m] and median peak-to-peak delta [m], and ``safe`` (no double-sided
    impacts, not diverged, not chaotic) and the number of attractors in the cell."""
    work = frame.assign(attractor=attractor)
    rows = []
    for cell, part in work.groupby("cell", sort=True):
        n = len(part)
        # an unsettled instance reached no attractor: its row is kept, not counted as one
        n_att = part.loc[part["regime"] != "unsettled", "attractor"].nunique()
        for att, members in part.groupby("attractor", sort=True):
            first = members.iloc[0]
            k = len(members)
            p, lo, hi = maps.wilson(k, n)
            safe = first["impact_class"] in SAFE_CLASSES and first["regime"] not in (
                "chaotic",
                "diverged",
            )
            rows.append(
                {
                    "cell": int(cell),
                    **{ax: first[ax] for ax in axes},
                    "attractor": int(att),
                    "k": k,
                    "n": n,
                    "basin": float(p),
                    "basin_low": float(lo),
                    "basin_high": float(hi),
                    "n_attractors": int(n_att),
                    "poincare_period": int(first["poincare_period"]),
                    "impact_class": first["impact_class"],
                    "regime": first["regime"],
                    "dte_rms": float(members["dte_rms"].median()),
                    "dte_p2p": float((members["dte_max"] - members["dte_min"]).median()),
                    "safe": bool(safe),
                }
            )
    return pd.DataFrame(rows)


def result_frame(result, cell: np.ndarray | int = 0) -> pd.DataFrame:
    """The columns :func:`assign` needs from an :class:`~gearsweep.study.run.engine.EnsembleResult`
    (one cell unless ``cell`` gives each instance's)."""
    frame = pd.DataFrame({k: np.asarray(v) for k, v in result.stats.items()})
    frame.insert(0, "instance", result.instance)
    frame.insert(1, "cell", np.broadcast_to(np.asarray(cell), len(frame)))
    frame["poincare_dte"] = list(result.strobes[:, :, 0])
    return frame


def cell_summary(table: pd.DataFrame, axes: list[str]) -> pd.DataFrame:
    """Per cell: the number of attractors and the summed basin stability of its safe
    attractors with a Wilson interval."""
    rows = []
    for cell, part in table.groupby("cell", sort=True):
        n = int(part["n"].iloc[0])
        k_safe = int(part.loc[part["safe"], "k"].sum())
        p, lo, hi = maps.wilson(k_safe, n)
        rows.append(
            {
                "cell": cell,
                **{ax: part[ax].iloc[0] for ax in axes},
                "n": n,
                "n_attractors": int(part["n_attractors"].iloc[0]),
                "safe_basin": float(p),
                "safe_basin_low": float(lo),
                "safe_basin_high": float(hi),
            }
        )
    return pd.DataFrame(rows)
