"""Coexisting attractors: the instances of a grid cell grouped by the orbit they settled on,
and each attractor's basin stability (the fraction of the cell's initial states that reach it,
with its Wilson interval).

Rule (docs/study.md, "Attractors"): instances are compared within a cell, in instance order,
each against the first member of every group found so far, and join the first group they
match; two instances match when

* both diverged; or
* both have the same Poincaré period p >= 1 and the same impact class, and their last p strobe
  points taken (delta once per mesh period, rotated so that the cycle starts at its smallest
  value, which removes the phase of a period-p orbit) differ by at most ``tol`` times the
  cell's scale (the median peak-to-peak delta of its settled instances); a record shorter than
  ``poincare_points`` leaves NaN slots, which are skipped, so the comparison never depends on
  the record length; or
* both are non-periodic (p = 0: chaotic, quasi-periodic or aperiodic) with the same regime
  and impact class and their ``dte_rms`` values are not separated: the non-periodic instances
  of a (regime, impact class) are sorted by ``dte_rms`` and split where two neighbours differ
  by more than the factor 1 + ``rms_tol`` (single linkage on log dte_rms; the statistics of a
  chaotic orbit scatter over a finite window, so only a clear gap separates two such
  attractors).

An instance that did not settle (``regime = unsettled``, adaptive settling) matches none and
founds no group: it reached no attractor (:data:`UNSETTLED`). The statistics cover the
recorded window. Groups are numbered by basin size (0 = the largest),
ties by first instance, so the assignment depends only on the instances' results, never on the
chunking, partition or row order of a run.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from gearsweep.study.analysis import maps

#: Default tolerances of the matching rule.
TOL = 0.02
RMS_TOL = 0.25
#: Impact classes that count as "safe": no impact, or single-sided impacts only.
SAFE_CLASSES = ("NC", "NI", "SSI")
#: Attractor number of an instance that did not settle (it reached no attractor).
UNSETTLED = -1


def _signature(row, period: int) -> np.ndarray:
    """The last ``period`` strobe points actually taken, rotated to start at their smallest.

    A record shorter than ``poincare_points`` leaves NaN after the points taken
    (:func:`gearsweep.kernels.regime.ordered_strobes`); only the finite points count, so two
    equal orbits compare equal whatever the record length (a period p >= 1 is only found with
    at least 2p points, so p finite points are there)."""
    points = np.asarray(row["poincare_dte"], dtype=float)
    points = points[np.isfinite(points)][-period:]
    return np.roll(points, -int(np.argmin(points))) if len(points) else points


def _same_periodic(a, b, scale: float, tol: float) -> bool:
    if a["diverged"] or b["diverged"]:
        return bool(a["diverged"] and b["diverged"])
    p = int(a["poincare_period"])
    if p != int(b["poincare_period"]) or a["impact_class"] != b["impact_class"]:
        return False
    sa, sb = _signature(a, p), _signature(b, p)
    return bool(len(sa) == len(sb) == p and np.max(np.abs(sa - sb)) <= tol * scale)


def _cell_groups(part: pd.DataFrame, tol: float, rms_tol: float) -> np.ndarray:
    """Group number per row of one cell's rows (in instance order), before renumbering;
    :data:`UNSETTLED` for the rows that did not settle."""
    unsettled = part["regime"].to_numpy() == "unsettled"
    p2p = (part["dte_max"] - part["dte_min"]).to_numpy(dtype=float)[~unsettled]  # settled only
    scale = max(float(np.nanmedian(p2p)) if np.isfinite(p2p).any() else 1.0, 1e-15)
    label = np.full(len(part), UNSETTLED, dtype=np.int64)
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
    rest = np.flatnonzero(~periodic & ~unsettled)
    regime, cls = part["regime"].to_numpy(), part["impact_class"].to_numpy()
    keys = np.array([f"{regime[j]}|{cls[j]}" for j in rest], dtype=object)
    for key in dict.fromkeys(keys):
        rows = rest[keys == key]
        rms = np.log(np.maximum(part["dte_rms"].to_numpy(dtype=float)[rows], 1e-300))
        order = np.argsort(rms, kind="stable")
        cut = np.concatenate([[0], np.cumsum(np.diff(rms[order]) > np.log1p(rms_tol))])
        label[rows[order]] = n_groups + cut
        n_groups += int(cut[-1]) + 1
    return label


def assign(frame: pd.DataFrame, *, tol: float = TOL, rms_tol: float = RMS_TOL) -> np.ndarray:
    """Attractor number per instance of ``frame`` (within its cell; see the module rule);
    :data:`UNSETTLED` (-1) for an instance that did not settle (``regime = unsettled``): it
    reached no attractor and never joins or founds one."""
    out = np.full(len(frame), UNSETTLED, dtype=np.int64)
    order = np.argsort(frame["instance"].to_numpy(), kind="stable")
    cells = frame["cell"].to_numpy()
    for cell in np.unique(cells):
        rows = order[cells[order] == cell]
        label = _cell_groups(frame.iloc[rows], tol, rms_tol)
        settled = label != UNSETTLED
        if not settled.any():
            continue
        first = np.array([np.flatnonzero(label == g)[0] for g in range(label.max() + 1)])
        sizes = np.bincount(label[settled])
        rank = np.lexsort((first, -sizes))  # by basin size, ties by first instance
        renumber = np.empty_like(rank)
        renumber[rank] = np.arange(len(rank))
        out[rows[settled]] = renumber[label[settled]]
    return out


def basins(frame: pd.DataFrame, attractor: np.ndarray, axes: list[str]) -> pd.DataFrame:
    """One row per (cell, attractor): the grid values, basin count k of n, the basin
    stability k/n with its Wilson 95 % interval, the attractor's period, impact class, regime,
    median dte_rms [m] and median peak-to-peak delta [m], and ``safe`` (no double-sided
    impacts, not diverged, not chaotic) and the number of attractors in the cell. A cell's
    unsettled instances (attractor :data:`UNSETTLED`) are one row of their own, regime
    ``unsettled``, never safe and not counted among the attractors; k/n of every row is over
    all n instances of the cell."""
    work = frame.assign(attractor=attractor)
    rows = []
    for cell, part in work.groupby("cell", sort=True):
        n = len(part)
        n_att = int(part.loc[part["attractor"] != UNSETTLED, "attractor"].nunique())
        groups = dict(list(part.groupby("attractor", sort=True)))
        for att in sorted(groups, key=lambda a: (a == UNSETTLED, a)):  # unsettled last
            members = groups[att]
            first = members.iloc[0]
            k = len(members)
            p, lo, hi = maps.wilson(k, n)
            none = att == UNSETTLED
            safe = (
                not none
                and first["impact_class"] in SAFE_CLASSES
                and first["regime"] not in ("chaotic", "diverged")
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
                    "n_attractors": n_att,
                    "poincare_period": 0 if none else int(first["poincare_period"]),
                    "impact_class": "-" if none else first["impact_class"],
                    "regime": "unsettled" if none else first["regime"],
                    "dte_rms": float(members["dte_rms"].median()),
                    "dte_p2p": float((members["dte_max"] - members["dte_min"]).median()),
                    "safe": bool(safe),
                }
            )
    return pd.DataFrame(rows)


def one_start_cells(frame: pd.DataFrame) -> list[int]:
    """The cells with more than one instance whose instances all start from the same
    (delta_0, delta_dot_0): no basin to measure there."""
    start = frame.groupby("cell")[["dte_initial", "dte_rate_initial"]].nunique()
    size = frame.groupby("cell").size()
    return [int(c) for c in start.index if size[c] > 1 and start.loc[c].max() <= 1]


def result_frame(result, cell: np.ndarray | int = 0) -> pd.DataFrame:
    """The columns :func:`assign` needs from an :class:`~gearsweep.study.run.engine.EnsembleResult`
    (one cell unless ``cell`` gives each instance's)."""
    frame = pd.DataFrame({k: np.asarray(v) for k, v in result.stats.items()})
    frame.insert(0, "instance", result.instance)
    frame.insert(1, "cell", np.broadcast_to(np.asarray(cell), len(frame)))
    frame["poincare_dte"] = list(result.strobes[:, :, 0])
    return frame


def cell_summary(table: pd.DataFrame, axes: list[str]) -> pd.DataFrame:
    """Per cell: the number of attractors, the summed basin stability of its safe attractors
    and the share of its instances that did not settle, each with a Wilson interval."""
    rows = []
    for cell, part in table.groupby("cell", sort=True):
        n = int(part["n"].iloc[0])
        k_safe = int(part.loc[part["safe"], "k"].sum())
        k_none = int(part.loc[part["attractor"] == UNSETTLED, "k"].sum())
        p, lo, hi = maps.wilson(k_safe, n)
        u, u_lo, u_hi = maps.wilson(k_none, n)
        rows.append(
            {
                "cell": cell,
                **{ax: part[ax].iloc[0] for ax in axes},
                "n": n,
                "n_attractors": int(part["n_attractors"].iloc[0]),
                "safe_basin": float(p),
                "safe_basin_low": float(lo),
                "safe_basin_high": float(hi),
                "n_unsettled": k_none,
                "unsettled": float(u),
                "unsettled_low": float(u_lo),
                "unsettled_high": float(u_hi),
            }
        )
    return pd.DataFrame(rows)


def twin_changed(
    base: pd.DataFrame, twin: pd.DataFrame, *, tol: float = TOL, rms_tol: float = RMS_TOL
) -> np.ndarray:
    """Per row of ``base``: 1.0 where its twin (the same row of ``twin``: the same instance
    started from a perturbed state or integrated otherwise) reached another attractor, 0.0
    where the same, NaN where either did not settle. Each base/twin pair is grouped together
    with its cell (the :func:`assign` rule over base and twin rows), so the two labels are
    comparable."""
    if len(base) != len(twin) or not np.array_equal(
        base["instance"].to_numpy(), twin["instance"].to_numpy()
    ):
        raise ValueError("twin rows must be the base rows' instances, in the same order")
    n = len(base)
    both = pd.concat([base, twin], ignore_index=True)
    both["instance"] = np.concatenate([2 * np.arange(n), 2 * np.arange(n) + 1])
    label = assign(both, tol=tol, rms_tol=rms_tol)
    a, b = label[:n], label[n:]
    return np.where((a == UNSETTLED) | (b == UNSETTLED), np.nan, (a != b).astype(float))


def uncertainty_exponent(eps: np.ndarray, k: np.ndarray, n: np.ndarray) -> tuple[float, ...]:
    """Uncertainty exponent alpha of f(eps) = k/n ~ eps**alpha (Grebogi, McDonald, Ott & Yorke
    1983; alpha < 1: a fractal basin boundary, alpha = 1: a smooth one): the least-squares slope
    of log f on log eps over the eps with k > 0, with its 95 % (Student t) interval;
    ``(alpha, low, high)``, NaN where fewer than 3 eps have k > 0 (no interval from 2 points)."""
    eps, k, n = (np.asarray(v, dtype=float) for v in (eps, k, n))
    ok = (k > 0) & (n > 0) & np.isfinite(eps) & (eps > 0)
    if ok.sum() < 3:
        return (np.nan, np.nan, np.nan)
    x, y = np.log(eps[ok]), np.log(k[ok] / n[ok])
    slope, icept = np.polyfit(x, y, 1)
    resid = y - (slope * x + icept)
    dof = len(x) - 2
    se = np.sqrt(resid @ resid / dof / np.sum((x - x.mean()) ** 2)) if dof > 0 else np.nan
    half = float(stats.t.ppf(0.975, dof) * se)
    return (float(slope), float(slope - half), float(slope + half))


def uncertainty(changed: dict[str, tuple[float, np.ndarray]], cell: int) -> pd.DataFrame:
    """One row per perturbation of one cell (``changed``: name -> (eps [b_0], NaN for a
    perturbation that is no shift of the start, :func:`twin_changed`'s array)): the initial
    states compared (both settled) n, those whose attractor changed k, the uncertainty fraction
    f = k/n with its Wilson 95 % interval, and per cell the uncertainty exponent over the eps
    rows (the same on each row; :func:`uncertainty_exponent`)."""
    rows = []
    for name, (eps, flags) in changed.items():
        flags = np.asarray(flags, dtype=float)
        n, k = int(np.isfinite(flags).sum()), int(np.nansum(flags))
        f, lo, hi = maps.wilson(k, n)
        rows.append(
            {
                "cell": int(cell),
                "perturbation": name,
                "eps": float(eps),
                "k": k,
                "n": n,
                "f": float(f),
                "f_low": float(lo),
                "f_high": float(hi),
            }
        )
    out = pd.DataFrame(rows)
    alpha = uncertainty_exponent(out["eps"], out["k"], out["n"])
    return out.assign(alpha=alpha[0], alpha_low=alpha[1], alpha_high=alpha[2])


def with_uncertainty(summary: pd.DataFrame, table: pd.DataFrame) -> pd.DataFrame:
    """``summary`` (:func:`cell_summary`) with the boundary measures of the cells in ``table``
    (:func:`uncertainty` rows) beside the basin fractions: ``eps_min`` [b_0] and the
    uncertainty fraction there ``f_eps_min`` with its interval, and the exponent ``alpha`` with
    its interval (NaN for cells not measured)."""
    eps = table[np.isfinite(table["eps"])]
    first = eps.loc[eps.groupby("cell")["eps"].idxmin()].set_index("cell")
    cols = {
        "eps": "eps_min",
        "f": "f_eps_min",
        "f_low": "f_eps_min_low",
        "f_high": "f_eps_min_high",
    }
    extra = first[list(cols) + ["alpha", "alpha_low", "alpha_high"]].rename(columns=cols)
    return summary.join(extra, on="cell")
