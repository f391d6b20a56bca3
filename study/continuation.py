"""Continuation sweeps: one parameter stepped up and down as a chain, each step starting from
the final state of the step before it, so that a branch is followed past the point where an
independent run from equilibrium would jump; every replicate (and every setting held fixed)
runs in parallel in one ensemble per step. Where the up and down branches end on different
orbits, the sweep shows hysteresis.

Each step integrates ``warmup_periods`` + ``record_periods`` whole mesh periods and restarts
its clock at 0; with L = p_bt the mesh phase and the W-M flank fraction are then the same at
the end of a step and the start of the next, so the chain continues the same orbit. The step's
statistics cover its recorded window. The tangent vector of the Lyapunov exponent restarts.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from gearsweep.errors import InputError
from gearsweep.study import keys


def run_chain(
    settings: dict,
    axis: str,
    values: list[float],
    *,
    grid: dict[str, list] | None = None,
    direction: str = "both",
    replicates: int = 1,
    threads: int | None = None,
) -> pd.DataFrame:
    """Long table of a continuation sweep: one row per (branch, grid cell, axis value,
    replicate) with every statistic and the Poincaré points ``poincare_dte`` of the recorded
    window. The ``grid`` settings (each a list; their cartesian product, last fastest) and the
    replicates are chained side by side: one ensemble per step holds all of them."""
    from gearsweep.study import engine

    if direction not in ("up", "down", "both"):
        raise InputError(f"direction = {direction!r}: allowed 'up', 'down' or 'both'")
    key, _ = keys.lookup(axis)
    if key.kind != "float" or len(values) < 2:
        raise InputError(
            f"continuation axis {axis!r} with {len(values)} value(s): allowed a float key "
            "with at least 2 values"
        )
    ordered = [float(v) for v in values]
    if sorted(ordered) != ordered or len(set(ordered)) != len(ordered):
        raise InputError(f"continuation values of {axis!r}: allowed increasing values")
    cells = _cells(grid or {}, replicates)
    n = len(cells)
    ids = np.arange(n, dtype=np.int64)
    frames = []
    for branch in ("up", "down") if direction == "both" else (direction,):
        state = None
        for value in ordered if branch == "up" else ordered[::-1]:
            fixed = cells.drop(columns="replicate").to_dict("list")
            cols = keys.resolve({**settings, **fixed, axis: value}, n)
            res = engine.run_ensemble(cols, ids, initial_state=state, threads=threads)
            state = (res.state["q"].astype(float), res.state["v"].astype(float))
            frame = pd.DataFrame({k: np.asarray(v) for k, v in res.stats.items()})
            frame = pd.concat(
                [cells.drop(columns="replicate").reset_index(drop=True), frame], axis=1
            )
            frame.insert(0, "branch", branch)
            frame.insert(1, axis, value)
            frame.insert(2, "replicate", cells["replicate"].to_numpy())
            frame["poincare_dte"] = list(res.strobes[:, :, 0])
            frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def _cells(grid: dict[str, list], replicates: int) -> pd.DataFrame:
    """Grid cells (C order) x replicates, one row per chain, with a ``replicate`` column."""
    names = list(grid)
    index = np.indices([len(grid[k]) for k in names]).reshape(len(names), -1) if names else None
    n_cells = index.shape[1] if names else 1
    data = {k: np.repeat([grid[k][i] for i in index[a]], replicates) for a, k in enumerate(names)}
    data["replicate"] = np.tile(np.arange(replicates), n_cells)
    return pd.DataFrame(data)


def hysteresis(table: pd.DataFrame, axis: str) -> pd.DataFrame:
    """Per grid cell and axis value: the up and down branches' median peak-to-peak delta [m]
    and most common regimes, the share of replicates whose two branches settled on different
    attractors (the rule of :func:`gearsweep.study.attractors.assign`, applied to each
    up/down pair) and ``differs`` (that share > 1/2)."""
    from gearsweep.study import attractors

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

    both = key.assign(
        differ=per_pair(label, "up") != per_pair(label, "down"),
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
