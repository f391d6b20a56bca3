"""Figures of the analysis commands: sensitivity indices, the comparison of two datasets,
and the per-cell map they share."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.study.figures import style


def sensitivity_figure(table: pd.DataFrame, path: Path, *, title: str) -> None:
    """Point-range chart of the main indices per output and parameter with their 95 %
    intervals (Sobol: S1 and ST; PAWN: the excess over the dummy input), averaged over cells
    for per-cell indices; an output without variation is said so in its panel."""
    plt = style.plt()

    shown = table[table["index"].isin(["S1", "ST", "pawn_excess"])]
    cols = ["value", "low", "high", "n"]
    agg = shown.groupby(["output", "index", "parameter"], sort=False)[cols].mean().reset_index()
    outputs = list(dict.fromkeys(agg["output"]))
    n_cells = table["cell"].nunique()
    fig, axes = plt.subplots(
        len(outputs), 1, figsize=(7.5, 1.0 + 1.5 * len(outputs)), squeeze=False, sharex=True
    )
    for k, (ax, name) in enumerate(zip(axes[:, 0], outputs, strict=True)):
        part = agg[agg["output"] == name]
        params = list(dict.fromkeys(part["parameter"]))
        indices = list(dict.fromkeys(part["index"]))
        constant = bool((part[["value", "low", "high"]] == 0).all(axis=None))
        for j, index in enumerate(indices):
            rows = part[part["index"] == index].set_index("parameter").loc[params]
            y = np.arange(len(params)) + (j - (len(indices) - 1) / 2) * 0.25
            err = np.abs(np.stack([rows["value"] - rows["low"], rows["high"] - rows["value"]]))
            ax.errorbar(rows["value"], y, xerr=err, fmt="o", ms=4, capsize=3, label=index)
        ax.set_yticks(np.arange(len(params)), params)
        ax.set_ylim(-0.6, len(params) - 0.4)
        ax.axvline(0.0, color="k", lw=0.6)
        note = "  (no variation in this output: every index is 0)" if constant else ""
        ax.set_title(f"{name}{note}", fontsize=9, loc="left")
        if k == 0:
            ax.legend(fontsize=8, loc="lower left", bbox_to_anchor=(1.01, 0.0), frameon=False)
    sobol = "ST" in set(agg["index"])
    method = "Sobol indices (Saltelli design)" if sobol else "PAWN excess over a dummy input"
    scope = (
        f"mean over {n_cells} cells" if n_cells > 1 else "one cell" if sobol else "all instances"
    )
    axes[-1, 0].set_xlabel("index with 95 % bootstrap interval")
    fig.suptitle(f"{title}: {method}, n = {int(agg['n'].max())} ({scope})", fontsize=10)
    fig.tight_layout()
    style.save_png(fig, path)


def compare_figure(table: pd.DataFrame, axes: list[str], path: Path, *, title: str) -> None:
    """Heat map of the difference in P(irregular) per shared cell (a star where its interval
    excludes 0)."""

    def text(row) -> str:
        return f"{row['dp']:+.2f}" + ("*" if row["dp_excludes_0"] else "")

    cell_map(
        table,
        axes,
        "dp",
        path,
        text=text,
        title=title,
        label="ΔP(irregular), * : 95 % interval excludes 0",
        cmap="RdBu_r",
        limits=(-1.0, 1.0),
    )


def cell_map(
    table: pd.DataFrame,
    axes: list[str],
    column: str,
    path: Path | None,
    *,
    text,
    title: str,
    label: str,
    cmap: str,
    limits: tuple[float, float],
) -> None:
    """Heat map of ``column`` per grid cell over the first two ``axes`` (further axes as
    panels), each cell annotated with ``text(row)``; saved to ``path``, or returned as a
    matplotlib figure where ``path`` is None."""
    plt = style.plt()

    x = axes[0]
    y = axes[1] if len(axes) > 1 else None
    rest = axes[2:]
    groups = list(table.groupby(rest, sort=False)) if rest else [((), table)]
    fig, panels = plt.subplots(
        1, len(groups), figsize=(4.2 * len(groups) + 1.2, 3.6), squeeze=False
    )
    xs = list(dict.fromkeys(table[x]))
    ys = list(dict.fromkeys(table[y])) if y else [0]
    image = None
    colours = plt.get_cmap(cmap)
    for ax, (key, part) in zip(panels[0], groups, strict=True):
        grid = np.full((len(ys), len(xs)), np.nan)
        for _, row in part.iterrows():
            i, j = (ys.index(row[y]) if y else 0), xs.index(row[x])
            grid[i, j] = row[column]
            ink = style.text_colour(row[column], colours, *limits)
            ax.text(j, i, text(row), ha="center", va="center", fontsize=7, color=ink)
        image = ax.imshow(
            grid, cmap=cmap, vmin=limits[0], vmax=limits[1], origin="lower", aspect="auto"
        )
        ax.set_xticks(range(len(xs)), [style.level_text(v) for v in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [style.level_text(v) for v in ys] if y else [""], fontsize=7)
        ax.set_xlabel(x)
        if y:
            ax.set_ylabel(y)
        if rest:
            key = key if isinstance(key, tuple) else (key,)
            ax.set_title(
                ", ".join(f"{n} = {style.level_text(v)}" for n, v in zip(rest, key, strict=True))
            )
    fig.colorbar(image, ax=panels[0].tolist(), label=label)
    fig.suptitle(title, fontsize=10)
    return style.save_or_return(fig, path)
