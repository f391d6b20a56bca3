"""Heat maps: regime probabilities and P(irregular) with Wilson intervals (with the unsettled
and diverged counts of each cell), dominant regimes, medians and severity quantities with
bootstrap intervals."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from gearsweep.study.analysis import maps
from gearsweep.study.figures.style import (
    MAX_ANNOTATED_CELLS,
    fit,
    footnote,
    grid_axes,
    label,
    n_text,
    plt,
    suptitle,
    text_colour,
)

#: Colours of the regime labels (fixed, so every figure uses the same).
REGIME_COLOURS = {
    "periodic-NC": "#1f77b4",
    "periodic-NI": "#17becf",
    "periodic-SSI": "#2ca02c",
    "periodic-DSI": "#bcbd22",
    "subharmonic": "#9467bd",
    "chaotic": "#d62728",
    "aperiodic": "#ff7f0e",
    "diverged": "#000000",
    "unsettled": "#8c8c8c",
}


#: Font size that ``fit`` assumes when it wraps a 7-point footnote (a margin for wide glyphs).
FOOT_FIT = 7.8


def _cell_size(
    spec: maps.MapSpec, *, w: float = 0.95, h: float = 0.62, min_h: float = 1.4
) -> tuple[int, int, bool, float, float]:
    """(x cells, y cells, whether cells are annotated, panel width, height [in]) of a map panel:
    ``w`` / ``h`` inches per annotated cell (0.12 / 0.2 when too many to annotate), at least
    2.6 wide and ``min_h`` high (1.3 high for a one-row panel)."""
    nx = spec.x.size
    ny = spec.y.size if spec.y is not None else 1
    annotated = nx * ny <= MAX_ANNOTATED_CELLS
    cell_w = max(2.6, (w if annotated else 0.12) * nx)
    cell_h = max(min_h, (h if annotated else 0.2) * ny) if spec.y is not None else 1.3
    return nx, ny, annotated, cell_w, cell_h


def heat_panel(ax, arr, spec: maps.MapSpec, *, cmap, vmin, vmax, texts=None, wide=None, fs=7):
    from matplotlib.patches import Rectangle

    ny, nx = arr.shape
    im = ax.imshow(
        np.ma.masked_invalid(arr.astype(float)),
        origin="lower",
        aspect="auto",
        cmap=cmap,
        vmin=vmin,
        vmax=vmax,
        extent=(-0.5, nx - 0.5, -0.5, ny - 0.5),
        interpolation="nearest",
    )
    step = max(1, math.ceil(nx / 12))
    ax.set_xticks(range(0, nx, step))
    ax.set_xticklabels(
        spec.x.labels[::step], rotation=30 if spec.x.binned or nx > 6 else 0, fontsize=8
    )
    if spec.y is not None:
        ystep = max(1, math.ceil(ny / 12))
        ax.set_yticks(range(0, ny, ystep))
        ax.set_yticklabels(spec.y.labels[::ystep], fontsize=8)
    else:
        ax.set_yticks([])
    if wide is not None:
        for iy in range(ny):
            for ix in range(nx):
                if wide[iy, ix]:
                    ax.add_patch(
                        Rectangle(
                            (ix - 0.5, iy - 0.5),
                            1,
                            1,
                            fill=False,
                            hatch="///",
                            edgecolor="0.55",
                            linewidth=0,
                        )
                    )
    if texts is not None and nx * ny <= MAX_ANNOTATED_CELLS:
        for iy in range(ny):
            for ix in range(nx):
                ax.text(
                    ix,
                    iy,
                    texts[iy][ix],
                    ha="center",
                    va="center",
                    fontsize=fs,
                    color=text_colour(float(arr[iy, ix]), cmap, vmin, vmax),
                    linespacing=1.1,
                )
    return im


def axis_labels(axes, spec: maps.MapSpec, units: dict[str, str]) -> None:
    def unit(axis: maps.Axis) -> str:  # no unit for a choice axis (contact = linear/hertz)
        return "" if any(isinstance(v, str) for v in axis.values) else units.get(axis.name, "")

    for ax in axes[-1, :]:
        ax.set_xlabel(label(spec.x.name, unit(spec.x)))
    if spec.y is not None:
        for ax in axes[:, 0]:
            ax.set_ylabel(label(spec.y.name, unit(spec.y)))


def probability_figure(
    table: pd.DataFrame,
    spec: maps.MapSpec,
    labels: list[str],
    *,
    units: dict[str, str],
    title: str,
    note: str = "",
):
    """Heatmaps of P(label) per cell, one row per label, one column per facet, each cell
    annotated with p, its Wilson 95 % interval and n; wide intervals hatched. For
    ``irregular`` (a table with ``n_unsettled`` / ``n_diverged``) n is the settled,
    non-diverged instances and the cell adds "u=" / "d=" where some were unsettled or
    diverged; the footnote gives the totals."""
    pyplot = plt()
    cmap = pyplot.get_cmap("viridis")
    nx, ny, annotated, cell_w, cell_h = _cell_size(spec, min_h=1.3)
    fig, axes = grid_axes(len(labels), spec.n_facets, cell_w=cell_w, cell_h=cell_h, extra_h=1.4)
    im = None
    for r, lab in enumerate(labels):
        sub = table[table["label"] == lab]
        for c, facet in enumerate(spec.facet_labels):
            ax = axes[r, c]
            p = maps.grid_of(sub, spec, facet, "p")
            lo = maps.grid_of(sub, spec, facet, "lo")
            hi = maps.grid_of(sub, spec, facet, "hi")
            n = maps.grid_of(sub, spec, facet, "n")
            wide = maps.grid_of(sub, spec, facet, "wide").astype(bool)
            extra = _excluded_texts(sub, spec, facet) if lab == "irregular" else None
            texts = [
                [
                    (
                        f"{p[iy, ix]:.2f}\n[{lo[iy, ix]:.2f},{hi[iy, ix]:.2f}]\n"
                        if n[iy, ix] > 0
                        else ""
                    )
                    + f"n={int(n[iy, ix])}"
                    + (extra[iy][ix] if extra is not None else "")
                    for ix in range(nx)
                ]
                for iy in range(ny)
            ]
            im = heat_panel(
                ax, p, spec, cmap=cmap, vmin=0.0, vmax=1.0, texts=texts, wide=wide, fs=6.5
            )
            head = f"P({lab})"
            ax.set_title(f"{head}, {facet}" if facet else head, fontsize=9)
    axis_labels(axes, spec, units)
    fig.colorbar(im, ax=axes.ravel().tolist(), label="probability", shrink=0.9)
    suptitle(fig, title)
    n_all = table["n"].to_numpy()
    cells = (
        "cells: p, Wilson 95 % interval, n"
        if annotated
        else f"{n_text(n_all)} (values in the CSV table)"
    )
    foot = f"{cells}; hatched: Wilson 95 % interval wider than {maps.WIDE_INTERVAL:g}"
    if "irregular" in labels and "n_unsettled" in table:
        foot += "\n" + excluded_note(table[table["label"] == "irregular"], annotated)
    if spec.pooled:
        foot += f"; pooled over {', '.join(spec.pooled)}"
    if note:
        foot += "\n" + note
    footnote(fig, fit(foot, fig, FOOT_FIT))
    return fig


#: Short cell labels of the regimes in the dominant-regime map.
REGIME_SHORT = {
    "periodic-NC": "P-NC",
    "periodic-NI": "P-NI",
    "periodic-SSI": "P-SSI",
    "periodic-DSI": "P-DSI",
    "subharmonic": "sub",
    "chaotic": "chaos",
    "aperiodic": "aper",
    "diverged": "div",
    "unsettled": "unset",
}


def dominant_cells(table: pd.DataFrame, spec: maps.MapSpec, labels: list[str], facet: str):
    """(index into ``labels`` of the most frequent regime [ny, nx] (-1: no instance), its
    share p, n) of one facet of the long probability table."""
    p = np.stack([maps.grid_of(table[table["label"] == lab], spec, facet, "p") for lab in labels])
    n = maps.grid_of(table[table["label"] == labels[0]], spec, facet, "n")
    filled = np.nan_to_num(p.astype(float), nan=-1.0)
    best = np.argmax(filled, axis=0)
    share = np.take_along_axis(filled, best[None], axis=0)[0]
    best = np.where(n > 0, best, -1)
    return best, share, n


def dominant_figure(
    table: pd.DataFrame,
    spec: maps.MapSpec,
    labels: list[str],
    *,
    units: dict,
    title: str,
    note: str = "",
):
    """One map per facet, each cell in the colour of its most frequent regime (the colours of
    ``REGIME_COLOURS``), annotated with the regime, its share and n; hatched where no regime
    holds a majority. The legend sits beside the top right panel, under the title."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    colours = [REGIME_COLOURS.get(lab, "0.5") for lab in labels]
    cmap = ListedColormap(colours)
    nx, ny, annotated, cell_w, cell_h = _cell_size(spec, w=0.8, h=0.5)
    ncol = min(spec.n_facets, 2 if nx > 4 else 3)
    nrow = math.ceil(spec.n_facets / ncol)
    fig, axes = grid_axes(nrow, ncol, cell_w=cell_w, cell_h=cell_h, extra_w=2.6, extra_h=1.4)
    seen: set[int] = set()
    for k, facet in enumerate(spec.facet_labels):
        ax = axes[k // ncol, k % ncol]
        best, share, n = dominant_cells(table, spec, labels, facet)
        seen |= {int(b) for b in best.ravel() if b >= 0}
        arr = np.where(best >= 0, best, np.nan)
        texts = [
            [
                f"{REGIME_SHORT.get(labels[best[iy, ix]], labels[best[iy, ix]])}\n"
                f"{share[iy, ix]:.2f}, n={int(n[iy, ix])}"
                if best[iy, ix] >= 0
                else "n=0"
                for ix in range(nx)
            ]
            for iy in range(ny)
        ]
        heat_panel(
            ax,
            arr,
            spec,
            cmap=cmap,
            vmin=-0.5,
            vmax=len(labels) - 0.5,
            texts=texts,
            wide=(share < 0.5) | (n == 0),
            fs=6.5,
        )
        ax.set_title(facet or "most frequent regime", fontsize=9)
    for k in range(spec.n_facets, nrow * ncol):
        axes[k // ncol, k % ncol].set_visible(False)
    axis_labels(axes, spec, units)
    handles = [Patch(color=colours[i], label=labels[i]) for i in sorted(seen)]
    axes[0, -1].legend(  # beside the top right panel: under the title, inside the layout
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(1.03, 1.0),
        borderaxespad=0.0,
        fontsize=8,
        title="most frequent regime",
        title_fontsize=8,
        frameon=False,
    )
    suptitle(fig, title)
    foot = "cells: the most frequent regime, its share of the cell's instances, n; hatched: no "
    foot += "regime holds a majority (shares of every regime in the CSV table)"
    if spec.pooled:
        foot += f"; pooled over {', '.join(spec.pooled)}"
    footnote(fig, fit(foot + ("\n" + note if note else ""), fig, FOOT_FIT))
    return fig


def median_figure(
    table: pd.DataFrame,
    spec: maps.MapSpec,
    stat: str,
    stat_unit: str,
    *,
    units: dict[str, str],
    title: str,
):
    """Heatmap of the median of ``stat`` per cell (display units), annotated with the bootstrap
    95 % interval and n; one panel per facet, one shared colour bar."""
    pyplot = plt()
    cmap = pyplot.get_cmap("magma")
    scale, shown = maps.display_scale(stat_unit)
    nx, ny, annotated, cell_w, cell_h = _cell_size(spec)
    fig, axes = grid_axes(1, spec.n_facets, cell_w=cell_w, cell_h=cell_h, extra_h=1.5)
    values = table["median"].to_numpy(dtype=float) * scale
    finite = values[np.isfinite(values)]
    vmin = float(finite.min()) if len(finite) else 0.0
    vmax = float(finite.max()) if len(finite) else 1.0
    if vmax == vmin:
        vmax = vmin + (abs(vmin) or 1.0) * 1e-6
    im = None
    for c, facet in enumerate(spec.facet_labels):
        ax = axes[0, c]
        med = maps.grid_of(table, spec, facet, "median") * scale
        lo = maps.grid_of(table, spec, facet, "lo") * scale
        hi = maps.grid_of(table, spec, facet, "hi") * scale
        n = maps.grid_of(table, spec, facet, "n")
        texts = [
            [
                (
                    f"{med[iy, ix]:.3g}\n[{lo[iy, ix]:.3g},{hi[iy, ix]:.3g}]\nn={int(n[iy, ix])}"
                    if n[iy, ix] > 0
                    else "n=0"
                )
                for ix in range(nx)
            ]
            for iy in range(ny)
        ]
        im = heat_panel(ax, med, spec, cmap=cmap, vmin=vmin, vmax=vmax, texts=texts, fs=6.5)
        ax.set_title(facet or f"median {stat}", fontsize=9)
    axis_labels(axes, spec, units)
    fig.colorbar(
        im,
        ax=axes.ravel().tolist(),
        label=f"median {stat} [{shown}]" if shown else stat,
        shrink=0.9,
    )
    suptitle(fig, title)
    foot = (
        "cells: median, percentile-bootstrap 95 % interval, n (finite values)"
        if annotated
        else f"{n_text(table['n'].to_numpy())} (values in the CSV table)"
    )
    if spec.pooled:
        foot += f"; pooled over {', '.join(spec.pooled)}"
    footnote(fig, foot)
    return fig


def _excluded_texts(table: pd.DataFrame, spec: maps.MapSpec, facet: str) -> list[list[str]]:
    """Per cell " u=.. d=.." (a new line; only the non-zero counts) of the unsettled and
    diverged instances left out of P(irregular)."""
    nx = spec.x.size
    ny = spec.y.size if spec.y is not None else 1
    if "n_unsettled" not in table:
        return [[""] * nx for _ in range(ny)]
    u = maps.grid_of(table, spec, facet, "n_unsettled")
    d = maps.grid_of(table, spec, facet, "n_diverged")

    def one(iy: int, ix: int) -> str:
        parts = [f"{s}={int(v)}" for s, v in (("u", u[iy, ix]), ("d", d[iy, ix])) if v > 0]
        return "\n" + " ".join(parts) if parts else ""

    return [[one(iy, ix) for ix in range(nx)] for iy in range(ny)]


def excluded_note(table: pd.DataFrame, annotated: bool) -> str:
    """Footnote line: what n is for P(irregular) and how many instances were unsettled or
    diverged (never counted as irregular)."""
    u = int(table["n_unsettled"].sum())
    d = int(table["n_diverged"].sum())
    where = "u=, d= in a cell where not 0" if annotated else "per cell in the CSV table"
    return (
        f"n: settled, non-diverged instances; unsettled ({u} in all) and diverged ({d} in all) "
        f"instances are not in n and never irregular ({where})"
    )


def _severity_scale(unit: str, values: np.ndarray) -> tuple[float, str]:
    """Display factor and unit of a severity quantity: µm for metres, kN for forces of 1 kN
    and more."""
    if unit == "N":
        finite = np.abs(values[np.isfinite(values)])
        return (1e-3, "kN") if len(finite) and finite.max() >= 1e3 else (1.0, "N")
    return maps.display_scale(unit)


def severity_figure(
    table: pd.DataFrame,
    spec: maps.MapSpec,
    quantities: tuple[maps.Severity, ...],
    *,
    units: dict[str, str],
    title: str,
    note: str = "",
):
    """Heatmaps of the median of each severity quantity per cell (one row per quantity, one
    column per facet, a colour bar per row), annotated with the bootstrap 95 % interval and
    n; the dynamic factor on a log scale where it spans more than a decade, its load-free
    cells (reference k_m e_1) marked with a dagger."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LogNorm, Normalize

    pyplot = plt()
    cmap = pyplot.get_cmap("magma")
    nx, ny, annotated, cell_w, cell_h = _cell_size(spec)
    fig, axes = grid_axes(
        len(quantities), spec.n_facets, cell_w=cell_w, cell_h=cell_h, extra_w=2.0, extra_h=1.8
    )
    daggers = False
    for r, q in enumerate(quantities):
        sub = table[table["stat"] == q.name]
        scale, shown = _severity_scale(q.unit, sub["median"].to_numpy(dtype=float))
        values = sub["median"].to_numpy(dtype=float) * scale
        finite = values[np.isfinite(values)]
        vmin = float(finite.min()) if len(finite) else 0.0
        vmax = float(finite.max()) if len(finite) else 1.0
        if vmax == vmin:
            vmax = vmin + (abs(vmin) or 1.0) * 1e-6
        log = q.name == "dynamic_factor" and vmin > 0 and vmax / vmin > 10.0
        norm = LogNorm(vmin, vmax) if log else Normalize(vmin, vmax)
        for c, facet in enumerate(spec.facet_labels):
            ax = axes[r, c]
            med = maps.grid_of(sub, spec, facet, "median") * scale
            lo = maps.grid_of(sub, spec, facet, "lo") * scale
            hi = maps.grid_of(sub, spec, facet, "hi") * scale
            n = maps.grid_of(sub, spec, facet, "n")
            if "reference" in sub:
                ref = maps.grid_of(sub, spec, facet, "reference")
                mark = np.vectorize(lambda v: "†" if v == "k_m e_1" else "")(ref)
            else:
                mark = np.full(med.shape, "")
            daggers = daggers or bool((mark == "†").any())
            texts = [
                [
                    (
                        f"{med[iy, ix]:.3g}{mark[iy, ix]}\n[{lo[iy, ix]:.3g},{hi[iy, ix]:.3g}]"
                        f"\nn={int(n[iy, ix])}"
                        if n[iy, ix] > 0
                        else "n=0"
                    )
                    for ix in range(nx)
                ]
                for iy in range(ny)
            ]
            with np.errstate(invalid="ignore", divide="ignore"):
                shade = np.log10(med) if log else med
            lim = (np.log10(vmin), np.log10(vmax)) if log else (vmin, vmax)
            heat_panel(ax, shade, spec, cmap=cmap, vmin=lim[0], vmax=lim[1], texts=texts)
            head = q.name
            ax.set_title(f"{head}, {facet}" if facet else head, fontsize=9)
        bar_label = f"{q.name} [{shown}]" if shown and shown != "-" else q.name
        if spec.y is None:  # one-row panels: the unit on a second line, so that the stacked
            bar_label = bar_label.replace(" [", "\n[")  # bars' labels stay apart
        bar = ScalarMappable(norm=norm, cmap=cmap)
        fig.colorbar(bar, ax=axes[r, :].tolist(), label=bar_label, shrink=0.9)
    axis_labels(axes, spec, units)
    suptitle(fig, title)
    foot = (
        "cells: median over the settled, non-diverged instances, percentile-bootstrap 95 % "
        "interval, n"
        if annotated
        else f"{n_text(table['n'].to_numpy())} (values in the CSV table)"
    )
    if daggers:
        foot += "; †: load\u00a00, dynamic factor over k_m e_1 instead of the static mesh force"
    foot += "\n" + "\n".join(f"{q.name}: {q.meaning}" for q in quantities)
    if spec.pooled:
        foot += f"\npooled over {', '.join(spec.pooled)}"
    if note:
        foot += "\n" + note
    foot = foot.replace("k_m e_1", "k_m\u00a0e_1")  # never wrapped apart
    footnote(fig, fit(foot, fig, FOOT_FIT))
    return fig
