"""Dynamics figures: bifurcation diagrams, time histories with their windows, spectra in
mesh orders."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from gearsweep.study.analysis import maps
from gearsweep.study.figures.maps import REGIME_COLOURS
from gearsweep.study.figures.style import fit, label, plt, suptitle, thousands

#: History channels of the paper-like figures: (column, label, unit).
HISTORY_ROWS = (
    ("omega_gear", "gear angular velocity", "rad/s"),
    ("alpha_gear", "gear angular acceleration", "rad/s²"),
    ("mesh_force", "mesh force F_m", "N"),
    ("torque_gear", "driven-gear torque", "N m"),
)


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
        thousands(ax.xaxis)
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
    windows: dict[str, tuple[float, float]] | list[dict[str, tuple[float, float]]] | None = None,
    zoom: list[float] | None = None,
):
    """Paper-like time histories: one column per entry of ``columns`` (label, history rows
    of one instance), rows gear angular velocity, angular acceleration, mesh force and
    driven-gear torque against time (shared y per row). With ``nominal`` (the nominal gear
    speed [rad/s] of each column) a second row shows the velocity fluctuation about the
    nominal motion (ramp included). ``windows`` (label -> (start, end) [s], or one such dict
    per column where the windows differ by instance) shades the time windows the statistics
    cover. ``zoom`` (seconds per column) shows only the last ``zoom[c]`` s of each record, over a
    grey band of the range over the whole record (a long record is a wall of colour)."""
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
        sharex=True if zoom is None else "col",
        sharey="row",
    )
    for c, (name, h) in enumerate(columns):
        t = h["t"].to_numpy()
        shown = slice(None) if zoom is None else t >= t.max() - zoom[c]
        for r, (col, lab, unit) in enumerate(rows):
            ax = axes[r, c]
            if col == "omega_gear_fluct":
                y = h["omega_gear"].to_numpy() - nominal_speed(t, nominal[c], ramp_time)
            else:
                y = h[col].to_numpy()
            shaded = windows[c] if isinstance(windows, list) else windows
            for k, (wname, (t0, t1)) in enumerate((shaded or {}).items()):
                ax.axvspan(t0, t1, color=WINDOW_COLOURS[k % 2], alpha=0.35, lw=0, label=wname)
            if zoom is not None:
                ax.axhspan(np.nanmin(y), np.nanmax(y), color="0.88", lw=0, label="record's range")
            ax.plot(t[shown], y[shown], lw=0.6 if zoom else 0.35, color="C0", rasterized=True)
            if ramp_time > 0 and t[shown].min() < ramp_time:
                ax.axvline(ramp_time, color="0.5", lw=0.6, ls="--")
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if c == 0:
                ax.set_ylabel(f"{lab}\n[{unit}]", fontsize=8)
            if r == 0:
                ax.set_title(name, fontsize=9)
        axes[-1, c].set_xlabel("time t [s]" + (", end of the record" if zoom else ""), fontsize=8)
        if zoom is not None:  # long decimals: three ticks a column, not a run-together row
            from matplotlib.ticker import MaxNLocator

            axes[-1, c].xaxis.set_major_locator(MaxNLocator(3))
    if zoom is not None or (windows and (windows[0] if isinstance(windows, list) else windows)):
        axes[0, 0].legend(loc="lower right", fontsize=6, framealpha=0.9)
    suptitle(fig, title)
    _history_margins(fig, title)
    return fig


def _history_margins(fig, title: str) -> None:
    """Fixed margins [inch] of the history grid instead of a constrained layout (the layout of
    its 16-25 panels was half of the report's drawing time); tests/test_figure_layout.py checks
    that nothing is clipped or overlaps."""
    width, height = fig.get_size_inches()
    lines = fit(title, fig, 10.0).count("\n") + 1
    top = 0.42 + 0.17 * lines  # the title's lines and the column titles
    fig.subplots_adjust(
        left=1.0 / width,
        right=1.0 - 0.3 / width,  # half of a time tick label at the right edge
        bottom=0.5 / height,
        top=1.0 - top / height,
        wspace=0.08,
        hspace=0.12,
    )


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


#: Most decades a spectrum panel shows below its peak (the rest is the numerical noise floor).
SPECTRUM_DECADES = 6


def spectrum_limits(amplitudes: list[np.ndarray]) -> tuple[float, float] | None:
    """y limits of a log spectrum panel: from its smallest positive amplitude, but at most
    :data:`SPECTRUM_DECADES` below its peak, to twice the peak; None where nothing is positive."""
    values = np.concatenate([a[np.isfinite(a) & (a > 0)] for a in amplitudes] or [np.zeros(0)])
    if not len(values):
        return None
    top = float(values.max())
    return max(float(values.min()), top * 10.0**-SPECTRUM_DECADES) / 2.0, top * 2.0


def spectrum_figure(
    columns: list[tuple[str, pd.DataFrame, float]],
    *,
    title: str,
    t0: float,
    max_order: float = 20.0,
):
    """Amplitude spectra in mesh orders of the mesh force, gear angular acceleration and gear
    angular velocity, one line per entry (label, history, mesh frequency [Hz]); each panel
    over at most :data:`SPECTRUM_DECADES` below its peak."""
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
        drawn = []
        for (name, h, fm), colour in zip(columns, colours, strict=True):
            order, amp = amplitude_spectrum(h["t"].to_numpy(), h[col].to_numpy(), fm, t0)
            keep = (order > 0) & (order <= max_order)
            top = max(top, float(order[keep].max()) if keep.any() else 0.0)
            ax.semilogy(order[keep], amp[keep], lw=0.8, color=colour, label=name)
            drawn.append(amp[keep])
        limits = spectrum_limits(drawn)
        if limits is not None:
            ax.set_ylim(*limits)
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
