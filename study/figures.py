"""Matplotlib figures of the report (Agg backend, imported lazily): stability maps, median maps,
bifurcation diagrams, time histories, spectra in mesh orders, paper-claim trends.

Every figure is written as PNG and SVG by :func:`save`; the functions return the figure so the
tests can look at its axes. Units: metres are shown in micrometres (``maps.display_scale``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.study import maps

#: PNG resolution.
DPI = 120
#: Cells per panel above which the per-cell annotations are left out (the CSV has them).
MAX_ANNOTATED_CELLS = 60
#: Readable names of common columns (axis labels get the unit appended).
PRETTY = {
    "D": "fractal dimension D",
    "D_pinion": "fractal dimension D (pinion)",
    "D_gear": "fractal dimension D (gear)",
    "speed_rph": "input speed",
    "load": "load",
    "backlash": "nominal backlash b_0",
    "mesh_damping": "mesh damping c_m",
    "te_amplitude": "TE amplitude e_1",
    "roughness_rms": "RMS roughness R_q",
    "ramp_time": "ramp time",
    "mu": "friction coefficient",
    "wm_amplitude": "W-M amplitude convention",
    "contact": "contact law",
}
#: History channels of the paper-like figures: (column, label, unit).
HISTORY_ROWS = (
    ("omega_gear", "gear angular velocity", "rad/s"),
    ("alpha_gear", "gear angular acceleration", "rad/s²"),
    ("mesh_force", "mesh force F_m", "N"),
    ("torque_gear", "driven-gear torque", "N m"),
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
}
VERDICT_COLOURS = {
    "reproduced": "#2ca02c",
    "not reproduced": "#d62728",
    "inconclusive": "#7f7f7f",
}


def plt():
    """``matplotlib.pyplot`` on the Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as pyplot

    return pyplot


def label(name: str, unit: str) -> str:
    """Axis label with the display unit, e.g. ``nominal backlash b_0 [µm]``."""
    _, shown = maps.display_scale(unit)
    base = PRETTY.get(name, name)
    return f"{base} [{shown}]" if shown else base


def save(fig, out_dir: Path, stem: str) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg`` into ``out_dir``; close the figure."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.svg"]
    fig.savefig(paths[0], dpi=DPI)
    fig.savefig(paths[1])
    plt().close(fig)
    return paths


def fit(text: str, fig, fontsize: float = 10.0) -> str:
    """``text`` wrapped so that every line fits the figure's width (about 0.6 em a glyph)."""
    import textwrap

    chars = max(int(fig.get_figwidth() * 72.0 / (0.6 * fontsize)), 20)
    return "\n".join(
        "\n".join(textwrap.wrap(line, chars, break_on_hyphens=False)) or line
        for line in text.split("\n")
    )


def suptitle(fig, text: str, fontsize: float = 10.0, **kwargs) -> None:
    """The figure title, wrapped to fit (a long title is never clipped at the sides)."""
    fig.suptitle(fit(text, fig, fontsize), fontsize=fontsize, **kwargs)


def flag_title(fig, flag: str) -> None:
    """Put ``flag`` (e.g. INCOMPLETE DATASET ...) in front of the figure title, in red."""
    old = fig._suptitle.get_text() if fig._suptitle is not None else ""
    suptitle(fig, f"{flag}\n{old}" if old else flag, color="#a94442")


def _text_colour(value: float, cmap, vmin: float, vmax: float) -> str:
    if not math.isfinite(value):
        return "black"
    u = 0.0 if vmax == vmin else (value - vmin) / (vmax - vmin)
    r, g, b, _ = cmap(min(max(u, 0.0), 1.0))
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"


def _grid_axes(n_rows: int, n_cols: int, *, cell_w: float, cell_h: float, extra_w=1.4, extra_h=1.2):
    pyplot = plt()
    fig, axes = pyplot.subplots(
        n_rows,
        n_cols,
        figsize=(extra_w + cell_w * n_cols, extra_h + cell_h * n_rows),
        squeeze=False,
        layout="constrained",
    )
    return fig, axes


def _heat_panel(ax, arr, spec: maps.MapSpec, *, cmap, vmin, vmax, texts=None, wide=None, fs=7):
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
                    color=_text_colour(float(arr[iy, ix]), cmap, vmin, vmax),
                    linespacing=1.1,
                )
    return im


def _thousands(axis) -> None:
    """Tick labels with thousands separators where the values are large (12,000 r/h)."""
    from matplotlib.ticker import FuncFormatter

    lo, hi = axis.get_view_interval()
    if max(abs(lo), abs(hi)) >= 10000:
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}"))


def _n_text(n: np.ndarray) -> str:
    lo, hi = int(np.min(n)), int(np.max(n))
    return f"n = {lo} per cell" if lo == hi else f"n per cell {lo}–{hi}"


def _footnote(fig, text: str) -> None:
    """Small text under the panels, with room kept free for it."""
    height = fig.get_figheight()
    lines = text.count("\n") + 1
    bottom = (0.06 + 0.13 * lines) / height
    fig.get_layout_engine().set(rect=(0, bottom, 1, 1 - bottom))
    fig.text(0.01, 0.02 / height, text, fontsize=7, va="bottom")


def _axis_labels(axes, spec: maps.MapSpec, units: dict[str, str]) -> None:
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
    annotated with p, its Wilson 95 % interval and n; wide intervals hatched."""
    pyplot = plt()
    cmap = pyplot.get_cmap("viridis")
    nx = spec.x.size
    ny = spec.y.size if spec.y is not None else 1
    annotated = nx * ny <= MAX_ANNOTATED_CELLS
    cell_w = max(2.6, (0.95 if annotated else 0.12) * nx)
    cell_h = max(1.3, (0.62 if annotated else 0.2) * ny) if spec.y is not None else 1.3
    fig, axes = _grid_axes(len(labels), spec.n_facets, cell_w=cell_w, cell_h=cell_h, extra_h=1.4)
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
            texts = [
                [
                    (
                        f"{p[iy, ix]:.2f}\n[{lo[iy, ix]:.2f},{hi[iy, ix]:.2f}]\nn={int(n[iy, ix])}"
                        if n[iy, ix] > 0
                        else "n=0"
                    )
                    for ix in range(nx)
                ]
                for iy in range(ny)
            ]
            im = _heat_panel(
                ax, p, spec, cmap=cmap, vmin=0.0, vmax=1.0, texts=texts, wide=wide, fs=6.5
            )
            head = f"P({lab})"
            ax.set_title(f"{head}, {facet}" if facet else head, fontsize=9)
    _axis_labels(axes, spec, units)
    fig.colorbar(im, ax=axes.ravel().tolist(), label="probability", shrink=0.9)
    suptitle(fig, title)
    n_all = table["n"].to_numpy()
    cells = (
        "cells: p, Wilson 95 % interval, n"
        if annotated
        else f"{_n_text(n_all)} (values in the CSV table)"
    )
    foot = f"{cells}; hatched: Wilson 95 % interval wider than {maps.WIDE_INTERVAL:g}"
    if spec.pooled:
        foot += f"; pooled over {', '.join(spec.pooled)}"
    if note:
        foot += "\n" + note
    _footnote(fig, foot)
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
    holds a majority. The legend sits outside the panels."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    colours = [REGIME_COLOURS.get(lab, "0.5") for lab in labels]
    cmap = ListedColormap(colours)
    nx = spec.x.size
    ny = spec.y.size if spec.y is not None else 1
    annotated = nx * ny <= MAX_ANNOTATED_CELLS
    ncol = min(spec.n_facets, 2 if nx > 4 else 3)
    nrow = math.ceil(spec.n_facets / ncol)
    cell_w = max(2.6, (0.8 if annotated else 0.12) * nx)
    cell_h = max(1.4, (0.5 if annotated else 0.2) * ny) if spec.y is not None else 1.3
    fig, axes = _grid_axes(nrow, ncol, cell_w=cell_w, cell_h=cell_h, extra_w=2.6, extra_h=1.4)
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
        _heat_panel(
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
    _axis_labels(axes, spec, units)
    handles = [Patch(color=colours[i], label=labels[i]) for i in sorted(seen)]
    fig.legend(
        handles=handles,
        loc="outside right upper",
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
    _footnote(fig, foot + ("\n" + note if note else ""))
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
    nx = spec.x.size
    ny = spec.y.size if spec.y is not None else 1
    annotated = nx * ny <= MAX_ANNOTATED_CELLS
    cell_w = max(2.6, (0.95 if annotated else 0.12) * nx)
    cell_h = max(1.4, (0.62 if annotated else 0.2) * ny) if spec.y is not None else 1.3
    fig, axes = _grid_axes(1, spec.n_facets, cell_w=cell_w, cell_h=cell_h, extra_h=1.5)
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
        im = _heat_panel(ax, med, spec, cmap=cmap, vmin=vmin, vmax=vmax, texts=texts, fs=6.5)
        ax.set_title(facet or f"median {stat}", fontsize=9)
    _axis_labels(axes, spec, units)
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
        else f"{_n_text(table['n'].to_numpy())} (values in the CSV table)"
    )
    if spec.pooled:
        foot += f"; pooled over {', '.join(spec.pooled)}"
    _footnote(fig, foot)
    return fig


def bifurcation_figure(
    panels: list[tuple[str, pd.DataFrame]],
    axis: str,
    *,
    units: dict[str, str],
    title: str,
):
    """Poincare DTE samples (``poincare_dte``, µm) against ``axis``, one panel per fixed
    combination of the other parameters; points coloured by the instance's regime."""
    pyplot = plt()
    from matplotlib.lines import Line2D

    scale, _ = maps.display_scale(units.get(axis, ""))
    ncol = 1 if len(panels) <= 3 else 2
    nrow = math.ceil(len(panels) / ncol)
    fig, axes = pyplot.subplots(
        nrow,
        ncol,
        figsize=(8.0 if ncol == 1 else 11.0, 1.4 + (2.6 if ncol == 1 else 2.2) * nrow),
        squeeze=False,
        layout="constrained",
        sharex=True,
    )
    for k in range(len(panels), nrow * ncol):
        axes[k // ncol, k % ncol].set_visible(False)
    seen = set()
    for ax, (name, frame) in zip(axes.ravel(), panels, strict=False):
        for reg, sub in frame.groupby(frame["regime"].astype(str)):
            xs, ys = [], []
            for xv, pts in zip(sub[axis].to_numpy(dtype=float), sub["poincare_dte"], strict=True):
                pts = np.asarray(pts, dtype=float)
                pts = pts[np.isfinite(pts)]
                xs.append(np.full(len(pts), xv * scale))
                ys.append(pts * 1e6)
            if xs:
                ax.scatter(
                    np.concatenate(xs),
                    np.concatenate(ys),
                    s=3.0,
                    lw=0,
                    color=REGIME_COLOURS.get(reg, "0.5"),
                    rasterized=True,
                )
                seen.add(reg)
        ax.set_ylabel("Poincaré δ [µm]", fontsize=8)
        ax.set_title(fit(name, fig, 9) if ncol == 1 else name, fontsize=9 if ncol == 1 else 8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[max(len(panels) - ncol, 0) : len(panels)]:
        ax.set_xlabel(label(axis, units.get(axis, "")), fontsize=8)
        ax.xaxis.set_tick_params(labelbottom=True)
        _thousands(ax.xaxis)
    handles = [
        Line2D([], [], ls="", marker="o", ms=5, color=REGIME_COLOURS.get(r, "0.5"), label=r)
        for r in REGIME_COLOURS
        if r in seen
    ]
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncol=min(len(handles), 6),
        fontsize=8,
        title="regime",
        title_fontsize=8,
    )
    suptitle(fig, title)
    return fig


def nominal_speed(t: np.ndarray, omega: float, ramp_time: float) -> np.ndarray:
    """Nominal angular velocity with the smoothstep start-up ramp of docs/model.md section 3:
    omega h(t / t_r), h(u) = 3u^2 - 2u^3 for u < 1, 1 after."""
    if ramp_time <= 0:
        return np.full_like(t, omega, dtype=float)
    u = np.clip(t / ramp_time, 0.0, 1.0)
    return omega * u * u * (3.0 - 2.0 * u)


#: Shading of the statistics' time windows in the history figures (start-up, steady).
WINDOW_COLOURS = ("#f6c89f", "#b9e3b2")


def history_figure(
    columns: list[tuple[str, pd.DataFrame]],
    *,
    title: str,
    ramp_time: float = 0.0,
    nominal: list[float] | None = None,
    windows: dict[str, tuple[float, float]] | None = None,
):
    """Paper-like time histories: one column per entry of ``columns`` (label, history rows
    of one instance), rows gear angular velocity, angular acceleration, mesh force and
    driven-gear torque against time (shared y per row). With ``nominal`` (the nominal gear
    speed [rad/s] of each column) a second row shows the velocity fluctuation about the
    nominal motion (ramp included). ``windows`` (label -> (start, end) [s]) shades the time
    windows the statistics cover."""
    pyplot = plt()
    n = len(columns)
    rows = list(HISTORY_ROWS)
    if nominal is not None:
        rows.insert(1, ("omega_gear_fluct", "gear angular velocity\n− nominal", "rad/s"))
    fig, axes = pyplot.subplots(
        len(rows),
        n,
        figsize=(1.2 + 2.5 * n, 1.0 + 1.75 * len(rows)),
        squeeze=False,
        sharex=True,
        sharey="row",
        layout="constrained",
    )
    for c, (name, h) in enumerate(columns):
        t = h["t"].to_numpy()
        for r, (col, lab, unit) in enumerate(rows):
            ax = axes[r, c]
            if col == "omega_gear_fluct":
                y = h["omega_gear"].to_numpy() - nominal_speed(t, nominal[c], ramp_time)
            else:
                y = h[col].to_numpy()
            for k, (label, (t0, t1)) in enumerate((windows or {}).items()):
                ax.axvspan(t0, t1, color=WINDOW_COLOURS[k % 2], alpha=0.35, lw=0, label=label)
            ax.plot(t, y, lw=0.35, color="C0", rasterized=True)
            if ramp_time > 0 and t.min() < ramp_time:
                ax.axvline(ramp_time, color="0.5", lw=0.6, ls="--")
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if c == 0:
                ax.set_ylabel(f"{lab}\n[{unit}]", fontsize=8)
            if r == 0:
                ax.set_title(name, fontsize=9)
        axes[-1, c].set_xlabel("time t [s]", fontsize=8)
    if windows:
        axes[0, 0].legend(loc="lower right", fontsize=6, framealpha=0.9)
    suptitle(fig, title)
    return fig


def amplitude_spectrum(
    t: np.ndarray, y: np.ndarray, f_mesh: float, t0: float, *, segment_periods: float = 16.0
) -> tuple[np.ndarray, np.ndarray]:
    """RMS amplitude spectrum of y(t) for t >= t0 by Welch's method (Hann windows of
    ``segment_periods`` mesh periods, half overlap, mean removed), frequency in mesh orders
    (f / f_mesh). A sinusoid of amplitude A shows as A / sqrt(2)."""
    from scipy import signal

    sel = t >= t0
    t, y = t[sel], y[sel]
    if len(y) < 16:
        return np.zeros(0), np.zeros(0)
    dt = float(np.median(np.diff(t)))
    nper = int(min(len(y), max(16, round(segment_periods / (f_mesh * dt)))))
    freq, power = signal.welch(
        y, fs=1.0 / dt, window="hann", nperseg=nper, detrend="constant", scaling="spectrum"
    )
    return freq / f_mesh, np.sqrt(power)


def spectrum_figure(
    columns: list[tuple[str, pd.DataFrame, float]],
    *,
    title: str,
    t0: float,
    max_order: float = 20.0,
):
    """Amplitude spectra in mesh orders of the mesh force, gear angular acceleration and gear
    angular velocity, one line per entry (label, history, mesh frequency [Hz])."""
    pyplot = plt()
    rows = (HISTORY_ROWS[2], HISTORY_ROWS[1], HISTORY_ROWS[0])
    fig, axes = pyplot.subplots(
        len(rows),
        1,
        figsize=(8.0, 1.3 + 2.0 * len(rows)),
        squeeze=False,
        sharex=True,
        layout="constrained",
    )
    colours = pyplot.get_cmap("viridis")(np.linspace(0.0, 0.9, max(len(columns), 1)))
    top = 0.0
    for r, (col, lab, unit) in enumerate(rows):
        ax = axes[r, 0]
        for (name, h, fm), colour in zip(columns, colours, strict=True):
            order, amp = amplitude_spectrum(h["t"].to_numpy(), h[col].to_numpy(), fm, t0)
            keep = (order > 0) & (order <= max_order)
            top = max(top, float(order[keep].max()) if keep.any() else 0.0)
            ax.semilogy(order[keep], amp[keep], lw=0.8, color=colour, label=name)
        ax.set_ylabel(f"{lab}\nRMS amplitude [{unit}]", fontsize=8)
        ax.grid(alpha=0.3, which="both")
        ax.tick_params(labelsize=7)
        for k in range(1, int(max_order) + 1):
            ax.axvline(k, color="0.85", lw=0.4, zorder=0)
    axes[-1, 0].set_xlabel("frequency / mesh frequency (mesh order)")
    right = min(max_order, math.ceil(top)) if top > 0 else max_order
    axes[-1, 0].set_xlim(0, right)
    axes[-1, 0].set_xticks(range(0, int(right) + 1, 1 if right <= 10 else 2))
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(
        handles,
        names,
        loc="outside lower center",
        ncol=min(len(names), 6),
        fontsize=7,
        frameon=False,
    )
    suptitle(fig, title)
    return fig


def claims_figure(
    frames: dict[int, pd.DataFrame], table: pd.DataFrame, units: dict[str, str], *, title: str
):
    """One panel per claim part: box plots of the claim statistic per D over the replicates,
    titled with rho, its 95 % interval and the verdict."""
    pyplot = plt()
    rows = table.reset_index(drop=True)
    n = len(rows)
    ncol = 3
    nrow = max(1, math.ceil(n / ncol))
    fig, axes = pyplot.subplots(
        nrow, ncol, figsize=(11.0, 0.8 + 2.6 * nrow), squeeze=False, layout="constrained"
    )
    for k, row in rows.iterrows():
        ax = axes[k // ncol, k % ncol]
        frame = frames[int(row["case"])]
        unit = units.get(row["stat"], "")
        scale, shown = maps.display_scale(unit)
        levels = sorted(frame["D"].unique())
        data = []
        for d in levels:
            x = frame.loc[frame["D"] == d, row["stat"]].to_numpy(dtype=float) * scale
            data.append(x[np.isfinite(x)])
        sizes = {len(x) for x in data}
        ticks = [
            f"{d:g}" if len(sizes) == 1 else f"{d:g}\nn={len(x)}"
            for d, x in zip(levels, data, strict=True)
        ]
        try:
            ax.boxplot(data, tick_labels=ticks, widths=0.55, flierprops={"markersize": 2})
        except TypeError:  # matplotlib < 3.9
            ax.boxplot(data, labels=ticks, widths=0.55, flierprops={"markersize": 2})
        pos = np.concatenate([x[x > 0] for x in data]) if data else np.zeros(0)
        if (
            len(pos)
            and pos.min() > 0
            and pos.max() / pos.min() > 30
            and all((x > 0).all() for x in data)
        ):
            _readable_log(ax)  # a range over orders of magnitude (the mb convention)
        colour = VERDICT_COLOURS.get(row["verdict"], "black")
        ax.set_title(
            f"{row['claim']} (case {int(row['case'])}): {row['stat']}\n"
            f"ρ = {row['rho']:+.2f} [{row['rho_lo']:+.2f}, {row['rho_hi']:+.2f}], "
            f"claimed {'−' if row['sign'] < 0 else '+'}: {row['verdict']}",
            fontsize=8,
            color=colour,
        )
        ax.set_xlabel("fractal dimension D [-]", fontsize=8)
        ax.set_ylabel(f"{row['stat']} [{shown}]" if shown else row["stat"], fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, axis="y")
    for k in range(n, nrow * ncol):
        axes[k // ncol, k % ncol].set_visible(False)
    suptitle(fig, title)
    return fig


def _readable_log(ax) -> None:
    """A log y axis with plain-number labels at 1-2-5 steps and a light minor grid."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.grid(alpha=0.15, axis="y", which="minor")


def balance_figure(result: dict, *, title: str):
    """Combined normalised score per D (lower is better) with its bootstrap 95 % interval, and
    the minimax variant."""
    pyplot = plt()
    fig, ax = pyplot.subplots(figsize=(6.0, 3.6), layout="constrained")
    d = np.asarray(result["D"])
    s = np.asarray(result["score"])
    lo = np.asarray(result["score_lo"])
    hi = np.asarray(result["score_hi"])
    ax.errorbar(d, s, yerr=[s - lo, hi - s], marker="o", capsize=3, label="mean normalised median")
    ax.plot(
        d,
        result["minimax_score"],
        marker="s",
        ls="--",
        color="C1",
        label="max normalised median (minimax)",
    )
    ax.axvline(1.5, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("fractal dimension D [-]")
    ax.set_ylabel("score [-] (1 = mean over D; lower is better)")
    ax.set_xticks(d)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    return fig
