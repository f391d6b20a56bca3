"""Section 2: the bifurcation diagram, the Poincaré points ``poincare_dte`` against one axis
(replicate 0 of each cell, one panel per combination of the other grid axes)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from gearsweep.study import figures
from gearsweep.study.report.common import MAX_FIGURES, combos, select, value_text
from gearsweep.study.report.data import Data
from gearsweep.study.report.render import Report


def default_axis(data: Data) -> str | None:
    """``speed_rph`` where it has more than 2 levels, else the grid axis with most levels."""
    swept = [g for g in data.grid_axes + data.drawn_axes if data.frame[g].nunique() > 1]
    if "speed_rph" in swept and data.frame["speed_rph"].nunique() > 2:
        return "speed_rph"
    if swept:
        return max(swept, key=lambda g: data.frame[g].nunique() if g in data.grid_axes else 0)
    return None


def panels(
    data: Data, axis: str
) -> tuple[list[tuple[str, pd.DataFrame]], list[str], list[str], int]:
    """(panels (name, rows), the other axes, notes on what is shown, instances drawn from)."""
    frame = data.frame
    note = []
    if data.content.get("replicates", 1) > 1:
        frame = frame[frame["replicate"] == 0]
        note.append("replicate 0 of each cell")
    others = [g for g in data.grid_axes if g != axis and frame[g].nunique() > 1]
    found = combos(frame, others)
    if len(found) > MAX_FIGURES:
        note.append(f"the first {MAX_FIGURES} of {len(found)} combinations of {', '.join(others)}")
        found = found[:MAX_FIGURES]
    if axis in data.drawn_axes:
        note.append(f"{axis} is a drawn parameter: the other draws vary with it")
    out = []
    for combo in found:
        rows = select(frame, others, combo)
        name = ", ".join(value_text(n, v, data.units) for n, v in zip(others, combo, strict=True))
        out.append((name or "all other parameters fixed", frame[rows]))
    return out, others, note, len(frame)


def points_table(panels_: list, axis: str, others: list[str]) -> pd.DataFrame:
    """One row per Poincaré point of every instance shown."""
    long = []
    for _, sub in panels_:
        for r in sub.itertuples(index=False):
            d = r._asdict()
            for k, v in enumerate(np.asarray(d["poincare_dte"], dtype=float)):
                long.append(
                    {
                        "instance": d["instance"],
                        axis: d[axis],
                        **{o: d[o] for o in others},
                        "regime": d["regime"],
                        "k": k,
                        "poincare_dte": v,
                    }
                )
    return pd.DataFrame(long)


def bifurcation_section(rep: Report, data: Data, axis: str | None) -> None:
    sec = rep.section("Bifurcation diagram")
    if "poincare_dte" not in data.frame:
        rep.add(sec, "bifurcation.html", missing=True)
        return
    axis = axis if axis is not None else default_axis(data)
    if axis is None:
        rep.add(sec, "bifurcation.html", missing=False, axis=None)
        return
    shown, others, note, frame_n = panels(data, axis)
    fixed = ", ".join(note)
    fig = figures.bifurcation_figure(
        shown,
        axis,
        units=data.units,
        title=f"{data.name}: Poincaré section of δ against {axis} — {frame_n} of "
        f"{data.n} instances" + (f" ({fixed})" if fixed else ""),
    )
    csv = rep.csv(points_table(shown, axis, others), f"bifurcation_{axis}")
    rep.add(
        sec,
        "bifurcation.html",
        missing=False,
        axis=axis,
        fig=rep.figure(fig, f"bifurcation_{axis}"),
        csv=csv,
        points=data.model.get("poincare_points", "K"),
    )
