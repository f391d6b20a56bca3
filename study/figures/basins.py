"""Basin figures: the maps of the number of attractors and of the safe basin per cell, and the
basin of one grid cell (each initial state coloured by the attractor it reached)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.study.analysis.attractors import UNSETTLED
from gearsweep.study.figures import style
from gearsweep.study.figures.analysis import cell_map


def basin_figure(
    frame: pd.DataFrame,
    label: np.ndarray,
    cell: int,
    path: Path | None,
    title: str,
    *,
    uncertain: np.ndarray | None = None,
):
    """Initial delta_0 / b_0 against delta_dot_0 / (b_0 w_m) of one cell's instances, coloured
    by the attractor each reached (unsettled ones as grey crosses); ``uncertain`` (instance ids
    whose attractor changed under a perturbation) ringed in black, the legend then saying that
    the per-point colours are not a converged result; saved to ``path`` or returned where
    ``path`` is None."""
    plt = style.plt()

    sel = (frame["cell"] == cell).to_numpy()
    part = frame[sel]
    col = next((c for c in ("backlash_used", "backlash") if c in part), None)  # b_0 as used
    b0 = part[col].to_numpy(dtype=float) if col else np.full(len(part), 5e-6)
    unit = np.where(b0 > 0, b0, 1e-6)
    w_m = 2.0 * np.pi * part["mesh_frequency"].to_numpy(dtype=float)
    x = part["dte_initial"].to_numpy(dtype=float) / unit
    y = part["dte_rate_initial"].to_numpy(dtype=float) / (unit * w_m)
    fig, ax = plt.subplots(figsize=(8.6, 4.6), layout="constrained")
    for att in sorted(np.unique(label[sel]), key=lambda a: (a == UNSETTLED, a)):
        m = label[sel] == att
        if att == UNSETTLED:  # reached no attractor: grey crosses, their own legend entry
            ax.scatter(
                x[m], y[m], s=22, marker="x", color="0.45", label=f"unsettled, {m.sum()}/{len(m)}"
            )
            continue
        first = part[m].iloc[0]
        name = f"{att}: {first['regime']}, p = {first['poincare_period']}, {m.sum()}/{len(m)}"
        ax.scatter(x[m], y[m], s=18, label=name)
    if uncertain is not None:
        ring = part["instance"].isin(np.asarray(uncertain)).to_numpy()
        ax.scatter(
            x[ring],
            y[ring],
            s=70,
            facecolors="none",
            edgecolors="black",
            linewidths=0.9,
            label=f"attractor changes under a perturbation: {ring.sum()}/{len(ring)}"
            + ("\n(per-point colours not converged)" if ring.any() else ""),
        )
    ax.set_xlabel("initial dynamic TE δ₀ / b₀ [-]")
    ax.set_ylabel("initial DTE rate (dδ/dt)₀ / (b₀ ω_m) [-]")
    fig.legend(fontsize=7, loc="outside right upper", frameon=False)
    ax.set_title(title, fontsize=9)
    return style.save_or_return(fig, path)


def basin_maps(
    summary: pd.DataFrame, axes: list[str], name: str, *, units: dict[str, str] | None = None
) -> dict:
    """The two per-cell maps (matplotlib figures by file stem): the number of coexisting
    attractors (an integer colour bar) and the summed basin stability of the safe attractors
    with its interval; ``units``: column -> unit of the axis labels."""
    return {
        "n_attractors": cell_map(
            summary,
            axes,
            "n_attractors",
            None,
            text=lambda r: (
                f"{int(r['n_attractors'])}"
                + (f"\n+{int(r['n_unsettled'])} unsettled" if r["n_unsettled"] else "")
            ),
            title=f"{name}: coexisting attractors per cell (n = {summary['n'].max()})",
            label="number of attractors",
            cmap="viridis",
            limits=(1, max(2, int(summary["n_attractors"].max()))),
            units=units,
            integer=True,
        ),
        "safe_basin": cell_map(
            summary,
            axes,
            "safe_basin",
            None,
            text=lambda r: (
                f"{r['safe_basin']:.2f}\n[{r['safe_basin_low']:.2f}, {r['safe_basin_high']:.2f}]"
            ),
            title=f"{name}: basin stability of the safe attractors (NC, NI, SSI; not chaotic)",
            label="basin stability (Wilson 95 %)",
            cmap="RdYlGn",
            limits=(0.0, 1.0),
            units=units,
        ),
    }
