"""Basin figures: the maps of the number of attractors and of the safe basin per cell, and the
basin of one grid cell (each initial state coloured by the attractor it reached)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.study.analysis import attractors, basin_entropy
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
    boxes: bool = True,
    note: str = "",
):
    """Initial delta_0 / b_0 against delta_dot_0 / (b_0 w_m) of one cell's instances, coloured
    by the attractor each reached (unsettled ones as grey crosses); with ``boxes`` the basin
    entropy's boxes drawn (:func:`attractors.entropy_boxes`), those on a boundary (more than
    one attractor) shaded; ``uncertain`` (instance ids whose attractor changed under a
    perturbation) ringed in black, the legend then saying that the per-point colours are not a
    converged result; ``note`` a line under the title; saved to ``path`` or returned where
    ``path`` is None."""
    plt = style.plt()

    sel = (frame["cell"] == cell).to_numpy()
    part = frame[sel]
    x, y = attractors.initial_coordinates(part)
    fig, ax = plt.subplots(figsize=(8.6, 4.6), layout="constrained")
    if boxes and len(part) > 1:
        _draw_boxes(ax, x, y, label[sel])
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
    ax.set_title(title + ("\n" + textwrap.fill(note, 80) if note else ""), fontsize=9)
    return style.save_or_return(fig, path)


def _draw_boxes(ax, x: np.ndarray, y: np.ndarray, label: np.ndarray) -> None:
    """The basin-entropy boxes of one cell as thin grey lines, boundary boxes shaded."""
    n, (x0, x1, y0, y1) = attractors.entropy_boxes(x, y)
    number = basin_entropy.scatter_boxes(x, y, n, (x0, x1, y0, y1))
    settled = label >= 0
    filled = np.unique(number[settled & (number >= 0)])
    mixed = [b for b in filled if len(np.unique(label[settled & (number == b)])) > 1]
    w, h = (x1 - x0) / n, (y1 - y0) / n
    for j, b in enumerate(mixed):
        corner = (x0 + (b % n) * w, y0 + (b // n) * h)
        name = f"box on a basin boundary: {len(mixed)}/{len(filled)}" if j == 0 else None
        ax.add_patch(style.plt().Rectangle(corner, w, h, color="0.88", zorder=0, lw=0, label=name))
    for k in range(n + 1):
        ax.axvline(x0 + k * (x1 - x0) / n, color="0.75", linewidth=0.5, zorder=0.5)
        ax.axhline(y0 + k * (y1 - y0) / n, color="0.75", linewidth=0.5, zorder=0.5)


def basin_maps(
    summary: pd.DataFrame, axes: list[str], name: str, *, units: dict[str, str] | None = None
) -> dict:
    """The per-cell maps (matplotlib figures by file stem): the number of coexisting
    attractors (an integer colour bar), the summed basin stability of the safe attractors
    with its interval, and where ``summary`` has them the multistability map ``p_harsh``
    (:data:`attractors.HARSH_DEFINITION`) with its interval and the basin entropy
    ``basin_entropy`` (S_b, S_bb); ``units``: column -> unit of the axis labels."""
    out = {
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
    if "p_harsh" in summary and summary["p_harsh"].notna().any():
        out["p_harsh"] = cell_map(
            summary,
            axes,
            "p_harsh",
            None,
            text=lambda r: (
                f"{r['p_harsh']:.2f}\n[{r['p_harsh_low']:.2f}, {r['p_harsh_high']:.2f}]"
                f"\n{int(r['n_harsh'])}/{int(r['n_counted'])}"
            ),
            title=f"{name}: P(a random start ends on a harsh attractor)",
            label="P(harsh) (Wilson 95 %)",
            cmap="RdYlGn_r",
            limits=(0.0, 1.0),
            units=units,
        )
    if "s_b" in summary and summary["s_b"].notna().any():
        out["basin_entropy"] = cell_map(
            summary,
            axes,
            "s_b",
            None,
            text=lambda r: (
                f"S_b {r['s_b']:.2f}\n"
                + (f"S_bb {r['s_bb']:.2f}" if np.isfinite(r["s_bb"]) else "no boundary")
            ),
            title=f"{name}: basin entropy S_b, boundary entropy S_bb [nats] (ln 2 = 0.69)",
            label="S_b [nats]",
            cmap="magma_r",
            limits=(0.0, basin_entropy.LOG2),
            units=units,
        )
    return out
