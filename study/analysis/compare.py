"""Cell-by-cell comparison of two datasets (two designs, two readings): the difference in
P(irregular) (``maps.irregular`` over the settled, non-diverged instances of a cell) with
Newcombe's hybrid score interval, the unsettled and diverged counts of each side beside it, and
optionally the difference in the median of a statistic with a bootstrap interval. Cells are
matched by their grid-axis values."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from gearsweep.errors import InputError
from gearsweep.study.analysis import maps


def newcombe(k1, n1, k2, n2, z: float = maps.Z95) -> tuple[np.ndarray, ...]:
    """Difference p2 - p1 of two proportions with Newcombe's hybrid score interval (method 10
    of Newcombe 1998, from the two Wilson intervals): ``(d, lo, hi)``. Kept rather than
    statsmodels' ``confint_proportions_2indep(method="newcomb")``: four lines over arrays
    against a new dependency; tests/test_analysis.py checks Newcombe's published example."""
    p1, l1, u1 = maps.wilson(k1, n1, z)
    p2, l2, u2 = maps.wilson(k2, n2, z)
    d = p2 - p1
    lo = d - np.sqrt((p2 - l2) ** 2 + (u1 - p1) ** 2)
    hi = d + np.sqrt((u2 - p2) ** 2 + (p1 - l1) ** 2)
    return d, lo, hi


def _cells(frame: pd.DataFrame, axes: list[str]) -> pd.DataFrame:
    """Per grid cell: n (settled, non-diverged instances), k (irregular among them), and the
    cell's unsettled and diverged counts."""
    work = frame[axes].copy()
    work["counted"] = maps.counted(frame)
    work["irregular"] = maps.irregular(frame)
    work["unsettled"] = maps.unsettled(frame)
    work["diverged"] = maps.diverged(frame)
    return work.groupby(axes, sort=False).agg(
        n=("counted", "sum"),
        k=("irregular", "sum"),
        unsettled=("unsettled", "sum"),
        diverged=("diverged", "sum"),
    )


def columns(of: Sequence[str]) -> set[str]:
    """The instance columns :func:`compare` reads for the statistics ``of`` besides the grid
    axes (a reader can project a large dataset onto them)."""
    return {*maps.CLASS_COLUMNS, *of}


def pooled_axes(frame: pd.DataFrame, grid_axes: list[str], shared: list[str]) -> list[str]:
    """The grid axes of a dataset that are not among the ``shared`` ones and take more than
    one value: its cells pool their values in a comparison on the shared axes."""
    return [ax for ax in grid_axes if ax not in shared and frame[ax].nunique() > 1]


def compare(
    a: pd.DataFrame,
    b: pd.DataFrame,
    axes: list[str],
    *,
    of: list[str] = (),
    n_boot: int = maps.N_BOOT,
    seed: int = 0,
) -> pd.DataFrame:
    """One row per shared cell: ``n_a, k_a, n_b, k_b`` (settled, non-diverged instances and
    the irregular ones among them), ``unsettled_a, diverged_a, unsettled_b, diverged_b`` (not
    in n), ``p_a, p_b`` = P(irregular), ``dp = p_b - p_a`` with ``dp_low, dp_high`` and
    ``dp_excludes_0``; per statistic in ``of`` the medians and the
    difference of medians with a percentile-bootstrap interval. Raises :class:`InputError`
    when the grids share no cell."""
    ca, cb = _cells(a, axes), _cells(b, axes)
    shared = ca.index.intersection(cb.index)
    if len(shared) == 0:
        raise InputError(
            f"the two datasets share no grid cell on the axes {', '.join(axes)}: "
            "compare datasets whose grids have values in common"
        )
    out = pd.DataFrame(index=shared)
    out["n_a"], out["k_a"] = ca.loc[shared, "n"], ca.loc[shared, "k"]
    out["n_b"], out["k_b"] = cb.loc[shared, "n"], cb.loc[shared, "k"]
    for side, cells in (("a", ca), ("b", cb)):
        for col in ("unsettled", "diverged"):
            out[f"{col}_{side}"] = cells.loc[shared, col].astype(int)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["p_a"] = out["k_a"] / out["n_a"]
        out["p_b"] = out["k_b"] / out["n_b"]
    d, lo, hi = newcombe(out["k_a"], out["n_a"], out["k_b"], out["n_b"])
    out["dp"], out["dp_low"], out["dp_high"] = d, lo, hi
    out["dp_excludes_0"] = (lo > 0) | (hi < 0)
    gen = np.random.default_rng(seed)
    for stat in of:
        for col in (a, b):
            if stat not in col or not pd.api.types.is_numeric_dtype(col[stat]):
                raise InputError(f"--of {stat!r} is not a numeric column of both datasets")
        rows = [_median_shift(a, b, axes, cell, stat, n_boot, gen) for cell in shared]
        out = out.join(pd.DataFrame(rows, index=shared))
    return out.reset_index()


def _median_shift(a, b, axes, cell, stat: str, n_boot: int, gen) -> dict:
    """Medians of ``stat`` in one cell of each dataset and their difference (b - a) with a
    percentile-bootstrap 95 % interval (NaN values, i.e. diverged instances, left out and
    counted)."""
    key = cell if isinstance(cell, tuple) else (cell,)

    def values(frame):
        sel = np.logical_and.reduce(
            [frame[ax].to_numpy() == v for ax, v in zip(axes, key, strict=True)]
        )
        x = frame.loc[sel, stat].to_numpy(dtype=float)
        return x[np.isfinite(x)], int((~np.isfinite(x)).sum())

    xa, na = values(a)
    xb, nb = values(b)
    if not len(xa) or not len(xb):
        diff = lo = hi = np.nan
    else:
        diff = np.median(xb) - np.median(xa)
        boots = np.median(gen.choice(xb, (n_boot, len(xb))), 1) - np.median(
            gen.choice(xa, (n_boot, len(xa))), 1
        )
        lo, hi = np.percentile(boots, [2.5, 97.5])
    return {
        f"{stat}_median_a": np.median(xa) if len(xa) else np.nan,
        f"{stat}_median_b": np.median(xb) if len(xb) else np.nan,
        f"{stat}_shift": diff,
        f"{stat}_shift_low": lo,
        f"{stat}_shift_high": hi,
        f"{stat}_dropped": na + nb,
    }
