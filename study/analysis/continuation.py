"""Hysteresis of continuation chains: where the up and down branches differ."""

from __future__ import annotations

import numpy as np
import pandas as pd

from gearsweep.study.analysis import attractors


def hysteresis(table: pd.DataFrame, axis: str) -> pd.DataFrame:
    """Per grid cell and axis value: the up and down branches' median peak-to-peak delta [m]
    and most common regimes, ``unsettled_pairs`` (replicates with a branch that did not settle:
    no attractor to compare), the share of the other replicates whose two branches settled on
    different attractors (the rule of :func:`gearsweep.study.analysis.attractors.assign`,
    applied to each up/down pair; NaN where no pair settled) and ``differs`` (that share
    > 1/2)."""

    fixed = grid_columns(table, axis)
    index = [*fixed, axis, "replicate"]
    work = table.assign(p2p=table["dte_max"] - table["dte_min"])
    pairs = work.set_index(index)
    key = pairs.index.to_frame(index=False).drop_duplicates().reset_index(drop=True)
    pair_of = {tuple(row): k for k, row in enumerate(key.itertuples(index=False))}
    pair = np.array([pair_of[tuple(r)] for r in work[index].itertuples(index=False)])
    frame = work.assign(cell=pair, instance=(work["branch"] == "down").astype(int) + 2 * pair)
    label = attractors.assign(frame)

    def per_pair(values: np.ndarray, branch: str) -> np.ndarray:
        out = np.empty(len(key), dtype=np.asarray(values).dtype)
        sel = (work["branch"] == branch).to_numpy()
        out[pair[sel]] = np.asarray(values)[sel]
        return out

    up, down = per_pair(label, "up"), per_pair(label, "down")
    settled = (up != attractors.UNSETTLED) & (down != attractors.UNSETTLED)
    both = key.assign(
        differ=np.where(settled, up != down, np.nan),
        unsettled=~settled,
        p2p_up=per_pair(work["p2p"].to_numpy(), "up"),
        p2p_down=per_pair(work["p2p"].to_numpy(), "down"),
        regime_up=per_pair(work["regime"].to_numpy(), "up"),
        regime_down=per_pair(work["regime"].to_numpy(), "down"),
    )
    out = both.groupby([*fixed, axis], sort=True).agg(
        p2p_up=("p2p_up", "median"),
        p2p_down=("p2p_down", "median"),
        regime_up=("regime_up", lambda s: s.mode().iloc[0]),
        regime_down=("regime_down", lambda s: s.mode().iloc[0]),
        unsettled_pairs=("unsettled", "sum"),
        differ_share=("differ", "mean"),
    )
    out["differs"] = out["differ_share"] > 0.5
    return out.reset_index()


def grid_columns(table: pd.DataFrame, axis: str) -> list[str]:
    """The columns of the chains' fixed grid settings (between ``replicate`` and the stats)."""
    cols = list(table.columns)
    return cols[cols.index("replicate") + 1 : cols.index("dte_mean")]


def ranges(summary: pd.DataFrame, axis: str) -> list[tuple[float, float]]:
    """Contiguous axis ranges (first, last value) where the branches differ (one chain
    summary: select a grid cell first)."""
    values, flags = summary[axis].tolist(), summary["differs"].tolist()
    out: list[tuple[float, float]] = []
    for i, (value, differs) in enumerate(zip(values, flags, strict=True)):
        if differs and i > 0 and flags[i - 1]:
            out[-1] = (out[-1][0], value)
        elif differs:
            out.append((value, value))
    return out


def chain_table(frame: pd.DataFrame, content: dict) -> tuple[pd.DataFrame, str]:
    """A continuation dataset's instance frame as the long table of
    :func:`gearsweep.study.run.continuation.run_chain` (columns branch, axis, replicate, the
    grid columns, then the statistics from ``dte_mean`` on), and the axis."""
    study = content["study"]
    axis = study["continuation"]["axis"]
    first = ["branch", axis, "replicate", *[g for g in study.get("grid", {}) if g in frame]]
    cols = list(frame.columns)
    table = frame[first + [c for c in cols[cols.index("dte_mean") :] if c not in first]]
    return table.reset_index(drop=True), axis
