"""The continuation figure: up and down branches over the swept parameter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.study.analysis import continuation
from gearsweep.study.figures import style


def continuation_figure(
    table: pd.DataFrame,
    summary: pd.DataFrame,
    axis: str,
    path: Path,
    title: str,
    *,
    unit: str = "",
) -> None:
    """:func:`branches_figure` saved as the PNG ``path``."""
    style.save_png(branches_figure(table, summary, axis, title, unit=unit), path)


def branches_figure(
    table: pd.DataFrame, summary: pd.DataFrame, axis: str, title: str, *, unit: str = ""
):
    """Poincaré delta points of both branches (or the one a chain has) against the axis
    (values in ``unit``, SI), one panel per grid cell, the ranges where the branches differ
    shaded (a panel of both branches without one says so)."""
    plt = style.plt()

    fixed = continuation.grid_columns(table, axis)
    groups = list(table.groupby(fixed, sort=False)) if fixed else [((), table)]
    fig, axes = plt.subplots(
        len(groups), 1, figsize=(7.5, 2.6 * len(groups) + 0.6), squeeze=False, sharex=True
    )
    branches = [b for b in ("up", "down") if (table["branch"] == b).any()]
    both = len(branches) == 2
    for ax, (key, part) in zip(axes[:, 0], groups, strict=True):
        key = key if isinstance(key, tuple) else (key,)
        sel = np.logical_and.reduce(
            [summary[c].to_numpy() == v for c, v in zip(fixed, key, strict=True)]
            or [np.ones(len(summary), bool)]
        )
        half = 0.5 * float(np.diff(np.unique(table[axis])).min())
        found = continuation.ranges(summary[sel], axis)
        for lo, hi in found:
            ax.axvspan(lo - half, hi + half, color="0.88", zorder=0)
        for branch, colour, dx in (("up", "tab:blue", -0.004), ("down", "tab:red", 0.004)):
            if branch not in branches:
                continue
            rows = part[part["branch"] == branch]
            span = float(np.ptp(table[axis])) or 1.0
            for value, pts in zip(rows[axis], rows["poincare_dte"], strict=True):
                pts = np.asarray(pts, dtype=float)
                pts = pts[np.isfinite(pts)][-16:] * 1e6  # the last 16 points taken
                ax.plot(np.full(len(pts), value + dx * span), pts, ".", ms=2.5, color=colour)
            ax.plot([], [], ".", color=colour, label=f"{branch} sweep")
        span = float(np.ptp(table[axis])) or 1.0
        ax.set_xlim(table[axis].min() - 0.06 * span, table[axis].max() + 0.06 * span)
        ax.set_ylabel("Poincaré δ [µm]")
        label = ", ".join(f"{c} = {v:g}" for c, v in zip(fixed, key, strict=True))
        if both and not found:
            label += ("; " if label else "") + "no hysteresis range"
        ax.set_title(label, fontsize=9, loc="left")
    axes[0, 0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    shown = "" if unit in ("", "-") else f" [{unit}]"  # SI: the values are not rescaled
    axes[-1, 0].set_xlabel(style.PRETTY.get(axis, axis) + shown)
    what = "up and down continuation\n(shaded: more than half of the chains end on different "
    fig.suptitle(
        f"{title}: " + (what + "attractors)" if both else f"{branches[0]} continuation"),
        fontsize=10,
    )
    fig.tight_layout()
    return fig
