"""Section 2: the bifurcation diagram, the Poincaré points ``poincare_dte`` against one axis
(replicate 0 of each cell, one panel per combination of the other grid axes)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from gearsweep.study.analysis import continuation as hysteresis
from gearsweep.study.dataset.read import Data
from gearsweep.study.figures import dynamics
from gearsweep.study.figures.continuation import branches_figure
from gearsweep.study.report.common import combos, keep_combos, select, value_text
from gearsweep.study.report.render import Report, Section, table


def default_axis(data: Data) -> str | None:
    """``speed_rph`` where it has more than 2 levels, else the numeric grid axis with most
    levels (a choice such as ``contact`` has no order to draw against)."""
    swept = [
        g
        for g in data.grid_axes + data.drawn_axes
        if data.frame[g].nunique() > 1 and pd.api.types.is_numeric_dtype(data.frame[g])
    ]
    if "speed_rph" in swept and data.frame["speed_rph"].nunique() > 2:
        return "speed_rph"
    if swept:
        return max(swept, key=lambda g: data.frame[g].nunique() if g in data.grid_axes else 0)
    return None


#: At most this many panels in one bifurcation figure (more: further pages, ``_2``, ``_3``, ...).
PANELS_PER_PAGE = 12


def panels(
    data: Data, axis: str, facets: dict | None = None
) -> tuple[list[tuple[str, pd.DataFrame]], list[str], list[str], int]:
    """(panels (name, rows), the other axes, notes on what is shown, instances drawn from);
    every combination of the other grid axes, or those ``facets`` selects."""
    frame = data.frame
    note = []
    if data.content.get("replicates", 1) > 1:
        frame = frame[frame["replicate"] == 0]
        note.append("replicate 0 of each cell")
    others = [g for g in data.grid_axes if g != axis and frame[g].nunique() > 1]
    found = combos(frame, others)
    kept = keep_combos(found, others, facets or {})
    if len(kept) < len(found):
        note.append(f"{len(kept)} of {len(found)} combinations of {', '.join(others)} (--facets)")
    found = kept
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


def bifurcation_section(
    rep: Report, data: Data, axis: str | None, facets: dict | None = None
) -> None:
    """The bifurcation section: one figure per page of at most ``PANELS_PER_PAGE`` panels."""
    sec = rep.section("Bifurcation diagram")
    if "poincare_dte" not in data.frame:
        rep.add(sec, "bifurcation.html", missing=True)
        return
    if data.study.get("continuation"):
        branches(rep, sec, data)
        return
    axis = axis if axis is not None else default_axis(data)
    if axis is None:
        rep.add(sec, "bifurcation.html", missing=False, axis=None)
        return
    shown, others, note, frame_n = panels(data, axis, facets)
    fixed = ", ".join(note)
    csv = rep.csv(points_table(shown, axis, others), f"bifurcation_{axis}")
    pages = [shown[k : k + PANELS_PER_PAGE] for k in range(0, len(shown), PANELS_PER_PAGE)]
    figs = []
    for page, part in enumerate(pages, 1):
        of = f", page {page} of {len(pages)}" if len(pages) > 1 else ""
        fig = dynamics.bifurcation_figure(
            part,
            axis,
            units=data.units,
            title=f"{data.name}: Poincaré section of δ against {axis} — {frame_n} of "
            f"{data.n} instances" + (f" ({fixed})" if fixed else "") + of,
        )
        stem = f"bifurcation_{axis}" + (f"_{page}" if page > 1 else "")
        figs.append(rep.figure(fig, stem))
    rep.add(
        sec,
        "bifurcation.html",
        missing=False,
        axis=axis,
        figs=figs,
        csv=csv,
        points=data.model.get("poincare_points", "K"),
    )


def branches(rep: Report, sec: Section, data: Data) -> None:
    """A continuation dataset: both branches' Poincaré points against the continued axis
    (one panel per grid cell), the steps where up and down differ, and the verdict."""
    long, axis = hysteresis.chain_table(data.frame, data.content)
    direction = data.study["continuation"]["direction"]
    grid = hysteresis.grid_columns(long, axis)
    shown = dict(missing=False, axis=axis, chain=direction, chains=data.content["replicates"])
    if direction == "both":
        summary = hysteresis.hysteresis(long, axis)
        shown["csv"] = rep.csv(summary, f"hysteresis_{axis}")
        found = summary[summary["differ_share"].fillna(0) > 0]
        shown["differ"] = table(_shown(found, axis, grid, data.units)) if len(found) else None
        shown["verdicts"] = _verdicts(summary, axis, grid, data.units)
        shown["unsettled"] = int(summary["unsettled_pairs"].sum())
    else:  # one branch: nothing to compare
        summary = long[[*grid, axis]].drop_duplicates().assign(differs=False)
        shown["csv"] = None
    unit = data.units.get(axis, "")
    fig = branches_figure(long, summary, axis, data.name, unit=unit)
    rep.add(sec, "bifurcation.html", figs=[rep.figure(fig, f"bifurcation_{axis}")], **shown)


def _verdicts(
    summary: pd.DataFrame, axis: str, grid: list[str], units: dict[str, str]
) -> list[tuple[str, str | None]]:
    """Per grid cell: (its values, the hysteresis ranges as text, None where there is none)."""
    out = []
    for key, part in summary.groupby(grid, sort=True) if grid else [((), summary)]:
        key = key if isinstance(key, tuple) else (key,)
        where = ", ".join(value_text(g, v, units) for g, v in zip(grid, key, strict=True))
        text = "; ".join(
            value_text(axis, lo, units)
            + ("" if hi == lo else " to " + value_text(axis, hi, units).split(" = ")[-1])
            for lo, hi in hysteresis.ranges(part, axis)
        )
        out.append((where or "all chains", text or None))
    return out


def _shown(found: pd.DataFrame, axis: str, grid: list[str], units: dict[str, str]) -> pd.DataFrame:
    """The hysteresis rows as the page shows them: axis and grid values with their units,
    peak-to-peak δ in µm."""
    out = pd.DataFrame(
        {c: [value_text(c, v, units).split(" = ")[-1] for v in found[c]] for c in [*grid, axis]}
    )
    for branch in ("up", "down"):
        out[f"p2p δ {branch} [µm]"] = found[f"p2p_{branch}"].to_numpy() * 1e6
        out[f"regime {branch}"] = found[f"regime_{branch}"].to_numpy()
    out["unsettled_pairs"] = found["unsettled_pairs"].to_numpy()
    out["differ_share"] = found["differ_share"].to_numpy()
    out["differs"] = np.where(found["differs"], "yes", "no")
    return out
