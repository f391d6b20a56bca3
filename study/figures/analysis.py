"""Figures of the analysis commands: sensitivity indices, the comparison of two datasets,
and the per-cell map they share."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.study.analysis import maps
from gearsweep.study.figures import style


def sensitivity_figure(table: pd.DataFrame, path: Path, *, title: str) -> None:
    """Point-range chart of the main indices per output and parameter with their 95 %
    intervals (Sobol: S1 and ST; given data: the PAWN excess over its stratified permutation
    null and the factorial main-effect shares), averaged over cells for per-cell indices; an
    output without variation is said so in its panel."""
    plt = style.plt()

    shown = table[table["index"].isin(["S1", "ST", "pawn_excess", "main"])]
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
        constant = bool(part["value"].isna().all())
        for j, index in enumerate(indices):
            rows = part[part["index"] == index].set_index("parameter").reindex(params)
            y = np.arange(len(params)) + (j - (len(indices) - 1) / 2) * 0.25
            err = np.abs(np.stack([rows["value"] - rows["low"], rows["high"] - rows["value"]]))
            label = {"main": "main-effect share"}.get(index, index)
            ax.errorbar(rows["value"], y, xerr=err, fmt="o", ms=4, capsize=3, label=label)
        ax.set_yticks(np.arange(len(params)), params)
        ax.set_ylim(-0.6, len(params) - 0.4)
        ax.axvline(0.0, color="k", lw=0.6)
        note = "  (no variation in this output: every index undefined)" if constant else ""
        ax.set_title(f"{name}{note}", fontsize=9, loc="left")
        if k == 0:
            ax.legend(fontsize=8, loc="lower left", bbox_to_anchor=(1.01, 0.0), frameon=False)
    sobol = "ST" in set(agg["index"])
    method = (
        "Sobol indices (Saltelli design)"
        if sobol
        else "PAWN excess over a stratified null; main-effect shares"
    )
    scope = (
        f"mean over {n_cells} cells" if n_cells > 1 else "one cell" if sobol else "all instances"
    )
    axes[-1, 0].set_xlabel("index with 95 % bootstrap interval")
    fig.suptitle(f"{title}: {method}, n = {int(agg['n'].max())} ({scope})", fontsize=10)
    fig.tight_layout()
    style.save_png(fig, path)


def compare_figure(
    table: pd.DataFrame,
    axes: list[str],
    path: Path,
    *,
    title: str,
    units: Mapping[str, str] | None = None,
) -> None:
    """Heat map of the difference in P(irregular) per shared cell (a star where its interval
    excludes 0); ``units``: column -> unit of the axis labels."""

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
        units=units,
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
    units: Mapping[str, str] | None = None,
    integer: bool = False,
):
    """Heat map of ``column`` per grid cell over the first two ``axes`` (further axes as
    panels, axis labels with the ``units``), each cell annotated with ``text(row)``; an
    ``integer`` column gets one colour per whole number and integer colour-bar ticks; saved
    to ``path``, or returned as a matplotlib figure where ``path`` is None."""
    plt = style.plt()
    units = units or {}

    x = axes[0]
    y = axes[1] if len(axes) > 1 else None
    rest = axes[2:]
    groups = list(table.groupby(rest, sort=False)) if rest else [((), table)]
    fig, panels = plt.subplots(
        1, len(groups), figsize=(4.2 * len(groups) + 1.2, 3.6), squeeze=False, layout="constrained"
    )
    xs = list(dict.fromkeys(table[x]))
    ys = list(dict.fromkeys(table[y])) if y else [0]
    image = None
    colours = plt.get_cmap(cmap)
    norm = None
    if integer:  # one colour per whole number, boundaries half-way between them
        from matplotlib.colors import BoundaryNorm

        lo, hi = int(limits[0]), int(limits[1])
        colours = colours.resampled(hi - lo + 1)
        norm = BoundaryNorm(np.arange(lo - 0.5, hi + 1.0), colours.N)
    for ax, (key, part) in zip(panels[0], groups, strict=True):
        grid = np.full((len(ys), len(xs)), np.nan)
        for _, row in part.iterrows():
            i, j = (ys.index(row[y]) if y else 0), xs.index(row[x])
            grid[i, j] = row[column]
            ink = style.text_colour(row[column], colours, *limits)
            ax.text(j, i, text(row), ha="center", va="center", fontsize=7, color=ink)
        scale = {"vmin": limits[0], "vmax": limits[1]} if norm is None else {"norm": norm}
        image = ax.imshow(grid, cmap=colours, origin="lower", aspect="auto", **scale)
        ax.set_xticks(range(len(xs)), [_tick(v, units.get(x, "")) for v in xs], fontsize=7)
        if y:
            ax.set_yticks(range(len(ys)), [_tick(v, units.get(y, "")) for v in ys], fontsize=7)
        else:
            ax.set_yticks([])
        ax.set_xlabel(style.label(x, _axis_unit(xs, units.get(x, ""))))
        if y and ax is panels[0, 0]:  # one y label: the panels share the axis
            ax.set_ylabel(style.label(y, _axis_unit(ys, units.get(y, ""))))
        if rest:
            key = key if isinstance(key, tuple) else (key,)
            shown = [_setting(n, v, units.get(n, "")) for n, v in zip(rest, key, strict=True)]
            ax.set_title(", ".join(shown), fontsize=9)
    bar = fig.colorbar(image, ax=panels[0].tolist(), label=label)
    if integer:
        bar.set_ticks(range(int(limits[0]), int(limits[1]) + 1))
    fig.suptitle(title, fontsize=10)
    return style.save_or_return(fig, path)


def _axis_unit(values: list, unit: str) -> str:
    """No unit for a choice axis (contact = linear/hertz)."""
    return "" if any(isinstance(v, str) for v in values) else unit


def _tick(value, unit: str) -> str:
    """A tick of a grid axis in the display unit of its label (µm for metres)."""
    if isinstance(value, str):
        return value
    factor, _ = maps.display_scale(unit)
    return f"{value * factor:g}"


def _setting(name: str, value, unit: str) -> str:
    """``load = 150 N`` (the value in the display unit)."""
    _, shown = maps.display_scale(unit)
    suffix = "" if isinstance(value, str) or shown in ("", "-") else f" {shown}"
    return f"{name} = {_tick(value, unit)}{suffix}"
