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
* both are non-periodic (p = 0) with the same regime and impact class, their ``dte_rms``
  differ by at most ``rms_tol`` relative and their gap fractions by at most ``rms_tol``.

The statistics cover the recorded window. Groups are numbered by basin size (0 = the largest),
ties by first instance, so the assignment depends only on the instances' results, never on the
chunking or partition of a run.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from gearsweep.study import maps

#: Default tolerances of the matching rule.
TOL = 0.02
RMS_TOL = 0.05
#: Impact classes that count as "safe": no impact, or single-sided impacts only.
SAFE_CLASSES = ("NC", "NI", "SSI")


def _signature(row, period: int) -> np.ndarray:
    points = np.asarray(row["poincare_dte"], dtype=float)[-period:]
    return np.roll(points, -int(np.argmin(points)))


def _same(a, b, scale: float, tol: float, rms_tol: float) -> bool:
    if a["diverged"] or b["diverged"]:
        return bool(a["diverged"] and b["diverged"])
    p = int(a["poincare_period"])
    if p != int(b["poincare_period"]) or a["impact_class"] != b["impact_class"]:
        return False
    if p >= 1:
        sa, sb = _signature(a, p), _signature(b, p)
        return bool(np.all(np.isfinite(sa)) and np.max(np.abs(sa - sb)) <= tol * scale)
    if a["regime"] != b["regime"]:
        return False
    rms = max(abs(a["dte_rms"]), abs(b["dte_rms"]), 1e-300)
    return bool(
        abs(a["dte_rms"] - b["dte_rms"]) <= rms_tol * rms
        and abs(a["frac_gap"] - b["frac_gap"]) <= rms_tol
    )


def assign(frame: pd.DataFrame, *, tol: float = TOL, rms_tol: float = RMS_TOL) -> np.ndarray:
    """Attractor number per instance of ``frame`` (within its cell; see the module rule)."""
    out = np.full(len(frame), -1, dtype=np.int64)
    order = np.argsort(frame["instance"].to_numpy(), kind="stable")
    cells = frame["cell"].to_numpy()
    for cell in np.unique(cells):
        rows = [i for i in order if cells[i] == cell]
        part = frame.iloc[rows]
        p2p = (part["dte_max"] - part["dte_min"]).to_numpy(dtype=float)
        scale = float(np.nanmedian(p2p)) if np.isfinite(p2p).any() else 1.0
        scale = max(scale, 1e-15)
        reps: list[int] = []
        label = np.empty(len(rows), dtype=np.int64)
        for j in range(len(rows)):
            a = part.iloc[j]
            for g, r in enumerate(reps):
                if _same(a, part.iloc[r], scale, tol, rms_tol):
                    label[j] = g
                    break
            else:
                reps.append(j)
                label[j] = len(reps) - 1
        sizes = np.bincount(label)
        rank = np.argsort(-sizes, kind="stable")  # stable: ties keep first-found order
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
        n_att = part["attractor"].nunique()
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
    """The columns :func:`assign` needs from an :class:`~gearsweep.study.engine.EnsembleResult`
    (one cell unless ``cell`` gives each instance's)."""
    frame = pd.DataFrame({k: np.asarray(v) for k, v in result.stats.items()})
    frame.insert(0, "instance", result.instance)
    frame.insert(1, "cell", np.broadcast_to(np.asarray(cell), len(frame)))
    frame["poincare_dte"] = list(result.strobes[:, :, 0])
    return frame
