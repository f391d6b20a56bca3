"""The figures' style: Agg backend (imported lazily), one dpi, one save (PNG + SVG),
labels with units, titles that fit."""

from __future__ import annotations

import math
import numbers
from pathlib import Path

import numpy as np

from gearsweep.study.analysis import maps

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
    if fig.get_layout_engine() is not None:  # laid out by the PNG's draw: the SVG keeps it
        fig.set_layout_engine("none")  # (a second constrained layout cost half the time)
    fig.savefig(paths[1])
    plt().close(fig)
    return paths


def save_png(fig, path: Path) -> None:
    """Write one PNG at ``DPI`` (tight bounding box) and close the figure (the analysis
    commands' single-file figures; the report writes PNG + SVG with :func:`save`)."""
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt().close(fig)


def save_or_return(fig, path: Path | None):
    """:func:`save_png` to ``path``; or return the figure where ``path`` is None (the report
    saves it)."""
    if path is None:
        return fig
    save_png(fig, path)
    return None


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


def level_text(value: object) -> str:
    """A grid level as a label: a number in ``:g`` form, a choice (``'hertz'``) as it is."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return f"{value:g}"
    return str(value)


def text_colour(value: float, cmap, vmin: float, vmax: float) -> str:
    if not math.isfinite(value):
        return "black"
    u = 0.0 if vmax == vmin else (value - vmin) / (vmax - vmin)
    r, g, b, _ = cmap(min(max(u, 0.0), 1.0))
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"


def grid_axes(n_rows: int, n_cols: int, *, cell_w: float, cell_h: float, extra_w=1.4, extra_h=1.2):
    pyplot = plt()
    fig, axes = pyplot.subplots(
        n_rows,
        n_cols,
        figsize=(extra_w + cell_w * n_cols, extra_h + cell_h * n_rows),
        squeeze=False,
        layout="constrained",
    )
    return fig, axes


def thousands(axis) -> None:
    """Tick labels with thousands separators where the values are large (12,000 r/h); a
    formatter that pickles (the report draws figures in other processes)."""
    from matplotlib.ticker import StrMethodFormatter

    lo, hi = axis.get_view_interval()
    if max(abs(lo), abs(hi)) >= 10000:
        axis.set_major_formatter(StrMethodFormatter("{x:,.0f}"))


def n_text(n: np.ndarray) -> str:
    lo, hi = int(np.min(n)), int(np.max(n))
    return f"n = {lo} per cell" if lo == hi else f"n per cell {lo}–{hi}"


def footnote(fig, text: str) -> None:
    """Small text under the panels, with room kept free for it."""
    height = fig.get_figheight()
    lines = text.count("\n") + 1
    bottom = (0.06 + 0.13 * lines) / height
    fig.get_layout_engine().set(rect=(0, bottom, 1, 1 - bottom))
    fig.text(0.01, 0.02 / height, text, fontsize=7, va="bottom")
