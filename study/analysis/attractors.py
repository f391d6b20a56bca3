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

Per cell beside the basin stability: the probability that a random start ends on a harsh
attractor (``HARSH_DEFINITION``, :func:`cell_summary`), the basin entropy of the initial states
(:func:`with_entropy`, :mod:`~gearsweep.study.analysis.basin_entropy`) and the uncertainty
fraction and exponent of twin runs (:func:`uncertainty`, :func:`with_uncertainty`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from gearsweep.study.analysis import basin_entropy, maps
from gearsweep.study.analysis.basin_entropy import LOG2

#: Default tolerances of the matching rule.
TOL = 0.02
RMS_TOL = 0.25
#: Impact classes that count as "safe": no impact, or single-sided impacts only.
SAFE_CLASSES = ("NC", "NI", "SSI")
#: Attractor number of an instance that did not settle (it reached no attractor).
UNSETTLED = -1
#: An attractor whose median dynamic factor exceeds this is harsh (``HARSH_DEFINITION``).
HARSH_FACTOR = 2.0
HARSH_DEFINITION = (
    "harsh attractor = an attractor whose orbit is irregular (regime 'chaotic', or 'aperiodic' "
    "with double-sided impacts: the maps' irregular class) or whose median dynamic factor K "
    "(peak |F_m| over F_static, or over k_m e_1 without load: the maps' severity) exceeds "
    f"{HARSH_FACTOR:g}; P(harsh) = the share of the cell's settled, non-diverged instances "
    "that end on a harsh attractor, with its Wilson 95 % interval (unsettled and diverged "
    "instances are counted apart, as in the maps)"
)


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


def dynamic_factor(
    frame: pd.DataFrame, *, load: float | None = None, te_amplitude: float | None = None
) -> np.ndarray:
    """The dynamic factor K [-] per instance (:func:`maps.severity_columns`; ``load`` [N] and
    ``te_amplitude`` [m]: the fixed settings where the frame has no such column); NaN where a
    quantity it needs is missing (a frame without force statistics) or for unsettled and
    diverged instances."""
    needed = (
        *("force_max", "force_min", "force_mean", "force_std", "mesh_stiffness_used"),
        *("frac_back", "impacts_drive", "impacts_back", "dte_max", "dte_min"),
    )
    if any(c not in frame for c in needed) or ("load" not in frame and load is None):
        return np.full(len(frame), np.nan)
    amp = te_amplitude if te_amplitude is not None or "te_amplitude" in frame else np.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        sev = maps.severity_columns(frame, load=load, te_amplitude=amp)
    return sev["dynamic_factor"].to_numpy(dtype=float)


def basins(
    frame: pd.DataFrame,
    attractor: np.ndarray,
    axes: list[str],
    *,
    load: float | None = None,
    te_amplitude: float | None = None,
) -> pd.DataFrame:
    """One row per (cell, attractor): the grid values, basin count k of n, the basin
    stability k/n with its Wilson 95 % interval, the attractor's period, impact class, regime,
    median dte_rms [m] and median peak-to-peak delta [m], and ``safe`` (no double-sided
    impacts, not diverged, not chaotic) and the number of attractors in the cell, its median
    dynamic factor [-] (:func:`dynamic_factor`; ``load`` [N], ``te_amplitude`` [m]: fixed
    settings the frame has no column for) and ``harsh`` (``HARSH_DEFINITION``). A cell's
    unsettled instances (attractor :data:`UNSETTLED`) are one row of their own, regime
    ``unsettled``, never safe or harsh and not counted among the attractors; k/n of every row
    is over all n instances of the cell."""
    work = frame.assign(
        attractor=attractor,
        dyn_factor=dynamic_factor(frame, load=load, te_amplitude=te_amplitude),
        is_irregular=maps.irregular(frame),
    )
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
            factors = members["dyn_factor"].to_numpy(dtype=float)
            factor = float(np.median(factors)) if np.isfinite(factors).all() else np.nan
            harsh = not none and bool(
                first["is_irregular"] or (np.isfinite(factor) and factor > HARSH_FACTOR)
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
                    "dynamic_factor": factor,
                    "harsh": harsh,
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
    """Per cell: the number of attractors, the summed basin stability of its safe attractors,
    the share of its instances that did not settle, and ``p_harsh``, the probability that a
    random start ends on a harsh attractor (``HARSH_DEFINITION``; over the settled,
    non-diverged instances ``n_counted``), each with a Wilson interval."""
    rows = []
    for cell, part in table.groupby("cell", sort=True):
        n = int(part["n"].iloc[0])
        k_safe = int(part.loc[part["safe"], "k"].sum())
        k_none = int(part.loc[part["attractor"] == UNSETTLED, "k"].sum())
        k_div = int(part.loc[part["regime"] == "diverged", "k"].sum())
        harsh = part["harsh"] if "harsh" in part else pd.Series(False, index=part.index)
        k_harsh = int(part.loc[harsh.astype(bool) & (part["regime"] != "diverged"), "k"].sum())
        p, lo, hi = maps.wilson(k_safe, n)
        u, u_lo, u_hi = maps.wilson(k_none, n)
        h, h_lo, h_hi = maps.wilson(k_harsh, n - k_none - k_div)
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
                "n_counted": n - k_none - k_div,
                "n_harsh": k_harsh,
                "p_harsh": float(h),
                "p_harsh_low": float(h_lo),
                "p_harsh_high": float(h_hi),
            }
        )
    return pd.DataFrame(rows)


def initial_coordinates(part: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Per row the initial delta_0 / b_0 and delta_dot_0 / (b_0 w_m) [-] (b_0 as used,
    ``backlash_used`` or ``backlash``, 5 um where the frame has neither; 1 um where b_0 = 0;
    w_m the mesh angular frequency [rad/s])."""
    col = next((c for c in ("backlash_used", "backlash") if c in part), None)
    b0 = part[col].to_numpy(dtype=float) if col else np.full(len(part), 5e-6)
    unit = np.where(b0 > 0, b0, 1e-6)
    w_m = 2.0 * np.pi * part["mesh_frequency"].to_numpy(dtype=float)
    x = part["dte_initial"].to_numpy(dtype=float) / unit
    return x, part["dte_rate_initial"].to_numpy(dtype=float) / (unit * w_m)


def entropy_boxes(
    x: np.ndarray, y: np.ndarray, *, per_box: int = 4
) -> tuple[int, tuple[float, float, float, float]]:
    """The box partition of one cell's initial states (x, y) for the basin entropy: boxes per
    side (about ``per_box`` states per box, :func:`basin_entropy.boxes_for`) and the bounds,
    the states' bounding rectangle (``(x_low, x_high, y_low, y_high)``, widened to a unit
    width where all states share a coordinate)."""
    bounds = []
    for v in (x, y):
        lo, hi = float(np.min(v)), float(np.max(v))
        bounds += [lo, hi] if hi > lo else [lo - 0.5, lo + 0.5]
    return basin_entropy.boxes_for(len(x), per_box), tuple(bounds)


def with_entropy(
    summary: pd.DataFrame,
    frame: pd.DataFrame,
    attractor: np.ndarray,
    *,
    per_box: int = 4,
    n_boot: int = basin_entropy.N_BOOT,
) -> pd.DataFrame:
    """``summary`` (:func:`cell_summary`) with each cell's basin entropy over its initial
    states (:func:`entropy_boxes`, :func:`basin_entropy.scatter_entropy`; unsettled instances
    left out): ``s_b``, ``s_bb`` [nats] with their bootstrap intervals, ``n_boxes``,
    ``n_boundary``, ``points_per_box`` and ``fractal_log2`` (S_bb > ln 2)."""
    attractor = np.asarray(attractor)
    cells = frame["cell"].to_numpy()
    rows = {}
    for cell in summary["cell"]:
        sel = cells == cell
        x, y = initial_coordinates(frame[sel])
        boxes, bounds = entropy_boxes(x, y, per_box=per_box)
        found = basin_entropy.scatter_entropy(
            x, y, attractor[sel], boxes=boxes, bounds=bounds, n_boot=n_boot, seed=int(cell)
        )
        rows[cell] = found.as_dict()
    return summary.join(pd.DataFrame.from_dict(rows, orient="index"), on="cell")


#: What a cell's basin figure says where :func:`picture_not_converged`.
PICTURE_NOTE = (
    "alpha < 1 or S_bb > ln 2: the per-point basin picture is not a converged result, "
    "while the basin fractions are"
)


def picture_not_converged(row: pd.Series) -> bool:
    """Whether a cell's boundary measures show that its per-point basin picture is not a
    converged result (its fractions can still be): the uncertainty exponent's 95 % interval
    lies below 1 (``alpha_high`` < 1, a fractal boundary) or S_bb > ln 2 (the ln 2
    criterion); False where neither is measured or neither fires (which proves nothing)."""
    alpha_hi = row.get("alpha_high", np.nan)
    s_bb = row.get("s_bb", np.nan)
    return bool((pd.notna(alpha_hi) and alpha_hi < 1.0) or (pd.notna(s_bb) and s_bb > LOG2))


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
