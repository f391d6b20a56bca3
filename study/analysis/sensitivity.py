"""Global sensitivity indices of a dataset: which drawn or swept parameters drive irregular
motion (and any chosen statistic), with bootstrap confidence intervals, computed with SALib.

* A study designed for it (``[sampling] method = "saltelli"``): first-order and total Sobol
  indices (``SALib.analyze.sobol``) of the random parameters, per grid cell (the Saltelli
  design is built within each cell, so the grid parameters are fixed there).
* Any other dataset: the given-data PAWN index (a distribution-based measure that also suits
  the 0/1 instability indicator; KS distances by ``scipy.stats.ks_2samp``) over the whole
  dataset with every varying grid and random parameter as an input, with percentile-bootstrap
  intervals and its excess over a dummy input without effect (the finite-sample bias).

The output "irregular" (the default) is the 0/1 indicator of
:func:`gearsweep.study.analysis.maps.irregular` over the settled, non-diverged instances: its
first-order Sobol index is the share of the variance of the indicator, i.e. of P(irregular),
explained by one parameter. Unsettled and diverged instances are dropped from it (counted in
the ``dropped`` column), as diverged instances (NaN statistics) are from a statistic's
analysis. Statistics cover the recorded window of each instance. The output "unstable" is the
old rule (:func:`gearsweep.study.analysis.maps.unstable`: chaotic or diverged or aperiodic-DSI,
every instance counted), kept so that scripts that asked for it still run.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from gearsweep.errors import InputError
from gearsweep.study.analysis import maps

#: Columns of the result table.
COLUMNS = (
    "output",
    "parameter",
    "method",
    "index",
    "value",
    "low",
    "high",
    "n",
    "dropped",
    "cell",
)
CONF_LEVEL = 0.95
#: Said when ``--of`` names the old rule.
OLD_RULE_NOTE = (
    "--of unstable is the old rule (chaotic or diverged or aperiodic-DSI, every instance "
    "counted); the maps use 'irregular' (chaotic or aperiodic-DSI over the settled, "
    "non-diverged instances)"
)
#: PAWN conditioning groups per input (and the most levels treated as discrete).
SLICES = 10
#: Fewest instances for given-data indices.
MIN_GIVEN_DATA = 50


def _rows(output, names, method, index, interval, n, dropped, cell) -> list[dict]:
    """Result rows of one index; ``interval`` = (value, low, high) arrays over ``names``."""
    return [
        {
            "output": output,
            "parameter": name,
            "method": method,
            "index": index,
            "value": float(v),
            "low": float(lo),
            "high": float(hi),
            "n": int(n),
            "dropped": int(dropped),
            "cell": cell,
        }
        for name, v, lo, hi in zip(names, *interval, strict=True)
    ]


def sobol_saltelli(
    y: np.ndarray, names: list[str], *, resamples: int, seed: int
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """First-order and total Sobol indices (value, low, high of SALib's 95 % bootstrap
    interval, value -+ 1.96 std) from outputs ``y`` in the order of a Saltelli design without
    second-order rows."""
    from SALib.analyze import sobol

    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    res = sobol.analyze(
        problem,
        np.asarray(y, dtype=float),
        calc_second_order=False,
        num_resamples=resamples,
        conf_level=CONF_LEVEL,
        seed=seed,
    )
    return {k: (res[k], res[k] - res[f"{k}_conf"], res[k] + res[f"{k}_conf"]) for k in ("S1", "ST")}


def pawn_given_data(
    x: np.ndarray, y: np.ndarray, names: list[str], *, resamples: int, seed: int
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Given-data PAWN index of inputs ``x`` [N, d] on output ``y``, its value for a dummy input
    that provably has no effect, and the excess over the dummy: (value, low, high), the excess
    with a 95 % percentile-bootstrap interval over ``resamples`` row resamples. (A bootstrap
    resample repeats rows, and the ties raise every KS distance: intervals of the raw index
    would sit above the estimate. In the excess over the dummy, resampled alike, that bias
    cancels, so only the excess carries an interval; low and high of the others are NaN.)

    PAWN (Pianosi & Wagener 2015): the median, over conditioning groups of one input, of the
    Kolmogorov-Smirnov distance (``scipy.stats.ks_2samp``) between the output's distribution
    in the group and overall. Groups: each level of an input with at most :data:`SLICES`
    distinct values (a grid axis), else :data:`SLICES` equal-probability slices. (SALib's
    ``pawn.analyze`` slices by quantiles only, which collapses for a grid axis with few levels
    and drops its top level.) A finite sample gives every input a positive KS distance; the
    dummy (an independent input with the same number of equally likely groups) measures that
    bias, so a parameter without effect has an excess interval around 0."""
    if len(y) < MIN_GIVEN_DATA:
        raise InputError(
            f"given-data indices need at least {MIN_GIVEN_DATA} instances with a finite output "
            f"(got {len(y)}): run more replicates"
        )
    gen = np.random.default_rng(seed)
    groups = [_groups(x[:, j]) for j in range(x.shape[1])]
    dummies = {k: gen.integers(0, k, len(y)) for k in {int(g.max()) + 1 for g in groups}}
    cols = [*groups, *(dummies[int(g.max()) + 1] for g in groups)]

    def indices(rows: np.ndarray) -> np.ndarray:
        return np.array([_pawn(g[rows], y[rows]) for g in cols])

    value = indices(np.arange(len(y)))
    boots = np.array([indices(r) for r in gen.integers(0, len(y), (resamples, len(y)))])
    d = len(names)
    alpha = 100 * (1 - CONF_LEVEL) / 2
    excess = boots[:, :d] - boots[:, d:]
    elo, ehi = np.percentile(excess, [alpha, 100 - alpha], axis=0)
    none = np.full(d, np.nan)
    return {
        "pawn": (value[:d], none, none),
        "pawn_dummy": (value[d:], none, none),
        "pawn_excess": (value[:d] - value[d:], elo, ehi),
    }


def _groups(col: np.ndarray) -> np.ndarray:
    """Conditioning group index per instance (levels, or equal-probability slices)."""
    levels, inverse = np.unique(col, return_inverse=True)
    if len(levels) <= SLICES:
        return inverse
    edges = np.quantile(col, np.linspace(0.0, 1.0, SLICES + 1))
    return np.clip(np.searchsorted(edges, col, side="right") - 1, 0, SLICES - 1)


def _pawn(group: np.ndarray, y: np.ndarray) -> float:
    """Median over the non-empty groups of the two-sample Kolmogorov-Smirnov distance between
    ``y`` in the group and ``y`` overall (``scipy.stats.ks_2samp``'s statistic, computed for
    all groups at once from the ECDFs at the distinct values of ``y``)."""
    order = np.argsort(y, kind="stable")
    ys, gs = y[order], group[order]
    last = np.append(ys[1:] != ys[:-1], True)  # the last of each run of equal values
    onehot = gs[:, None] == np.unique(gs)[None, :]
    ecdf_g = np.cumsum(onehot, axis=0)[last] / onehot.sum(axis=0)
    ecdf = (np.flatnonzero(last) + 1.0) / len(y)
    return float(np.median(np.abs(ecdf_g - ecdf[:, None]).max(axis=0)))


def outputs_of(frame: pd.DataFrame, of: list[str]) -> dict[str, np.ndarray]:
    """The analysed outputs per instance: ``irregular`` (0/1, NaN where unsettled or
    diverged), ``unstable`` (the old rule, 0/1) or a numeric statistic column."""
    out = {}
    for name in of:
        if name == "irregular":
            out[name] = np.where(maps.counted(frame), maps.irregular(frame), np.nan)
        elif name == "unstable":
            out[name] = maps.unstable(frame).astype(float)
        elif name in frame and pd.api.types.is_numeric_dtype(frame[name]):
            out[name] = frame[name].to_numpy(dtype=float)
        else:
            numeric = [c for c in frame.columns if pd.api.types.is_numeric_dtype(frame[c])]
            raise InputError(
                f"--of {name!r} is not a numeric column of the dataset: allowed 'irregular', "
                f"'unstable' (the old rule) or "
                f"one of {', '.join(numeric[:12])}, ..."
            )
    return out


def _levels(column: pd.Series) -> np.ndarray:
    """An input column as numbers: its values, or for a choice-valued grid axis (``contact =
    ["linear", "hertz"]``) the code of each level (PAWN conditions on levels, not on order)."""
    if pd.api.types.is_numeric_dtype(column):
        return column.to_numpy(dtype=float)
    return pd.factorize(column.astype(str))[0].astype(float)


def _varying(frame: pd.DataFrame, columns: list[str]) -> list[str]:
    return [c for c in columns if c in frame and frame[c].nunique() > 1]


def analyze(
    frame: pd.DataFrame,
    *,
    grid: list[str],
    drawn: list[str],
    method: str,
    replicates: int,
    of: list[str],
    resamples: int = 200,
    seed: int = 0,
) -> pd.DataFrame:
    """Sensitivity table (:data:`COLUMNS`) of the outputs ``of`` of an instance table sorted by
    instance id, whose study has grid columns ``grid``, random columns ``drawn``, sampling
    ``method`` and ``replicates`` per cell."""
    ys = outputs_of(frame, of)
    rows: list[dict] = []
    if method == "saltelli":
        names = list(drawn)
        for cell in np.unique(frame["cell"]):
            sel = (frame["cell"] == cell).to_numpy()
            if sel.sum() != replicates:
                raise InputError(
                    f"cell {cell} has {sel.sum()} of its {replicates} instances: Sobol indices "
                    "need the complete Saltelli design of a cell (finish the run first)"
                )
            for out, y in ys.items():
                rows += _one_sobol(out, y[sel], names, int(cell), resamples, seed)
        return pd.DataFrame(rows, columns=list(COLUMNS))
    names = _varying(frame, [*grid, *drawn])
    if not names:
        raise InputError("the dataset varies no parameter: nothing to analyse")
    x = np.column_stack([_levels(frame[c]) for c in names])
    for out, y in ys.items():
        ok = np.isfinite(y)
        if not ok.any() or np.ptp(y[ok]) == 0:
            rows += _constant(out, names, "pawn", ok, "all")
            continue
        res = pawn_given_data(x[ok], y[ok], names, resamples=resamples, seed=seed)
        for index, interval in res.items():
            rows += _rows(out, names, "pawn", index, interval, ok.sum(), (~ok).sum(), "all")
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _constant(out: str, names: list[str], method: str, ok: np.ndarray, cell) -> list[dict]:
    """An output without variation explains nothing: every index is 0, stated as such."""
    zero = np.zeros(len(names))
    index = ("S1", "ST") if method == "sobol" else ("pawn", "pawn_dummy", "pawn_excess")
    return [
        r
        for i in index
        for r in _rows(out, names, method, i, (zero, zero, zero), ok.sum(), (~ok).sum(), cell)
    ]


def _one_sobol(out, y, names, cell: int, resamples: int, seed: int) -> list[dict]:
    ok = np.isfinite(y)
    if not ok.all():
        raise InputError(
            f"output {out!r} is NaN for {(~ok).sum()} instances of cell {cell} (diverged or "
            "unsettled): "
            "Sobol indices need every point of the design; analyse 'unstable' (the old rule, "
            "every instance counted) instead"
        )
    if np.ptp(y) == 0:
        return _constant(out, names, "sobol", ok, cell)
    res = sobol_saltelli(y, names, resamples=resamples, seed=seed)
    rows = []
    for index, interval in res.items():
        rows += _rows(out, names, "sobol", index, interval, len(y), 0, cell)
    return rows
