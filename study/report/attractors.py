"""Section "Coexisting attractors" (studies whose instances start from random or drawn initial
states): the number of attractors per cell, the basin stability of the safe attractors, the
basin of the cell with the most attractors, and the attractor table; the rules are
:mod:`gearsweep.study.analysis.attractors` (docs/analysis.md)."""

from __future__ import annotations

from gearsweep.study.analysis import attractors
from gearsweep.study.dataset.read import Data
from gearsweep.study.figures import style
from gearsweep.study.figures.basins import basin_figure, basin_maps
from gearsweep.study.report.render import Report, table


def has_initial_states(data: Data) -> bool:
    """Whether the instances start from random or drawn initial states."""
    initial = data.setting("initial")
    return initial in ("random", "set") and "dte_initial" in data.frame


def _display(found, axes: list[str]):
    """The attractor table as shown on the page (the CSV beside it has every column)."""
    out = found[axes].copy()
    out["attractor"] = [
        "unsettled" if a == attractors.UNSETTLED else str(a) for a in found["attractor"]
    ]
    out["k / n"] = [f"{k} / {n}" for k, n in zip(found["k"], found["n"], strict=True)]
    out["basin stability [95 %]"] = [
        f"{b:.3f} [{lo:.3f}, {hi:.3f}]"
        for b, lo, hi in zip(found["basin"], found["basin_low"], found["basin_high"], strict=True)
    ]
    out["period"] = found["poincare_period"]
    out["impacts"] = found["impact_class"]
    out["regime"] = found["regime"]
    out["dte_rms [µm]"] = found["dte_rms"] * 1e6
    return out


def attractor_section(rep: Report, data: Data) -> bool:
    """Add the section where the study has initial-state draws; whether it did."""
    if not has_initial_states(data):
        return False
    frame = data.frame
    label = attractors.assign(frame)
    axes = list(data.grid_axes)
    found = attractors.basins(frame, label, axes)
    summary = attractors.cell_summary(found, axes)
    sec = rep.section("Coexisting attractors")
    maps = {}
    if axes:
        figs = basin_maps(summary, axes, data.name)
        maps["count"] = rep.figure(figs["n_attractors"], "attractors_count")
        maps["safe"] = rep.figure(figs["safe_basin"], "attractors_safe_basin")
    cell = int(summary.loc[summary["n_attractors"].idxmax(), "cell"])
    levels = summary.set_index("cell").loc[cell]
    where = ", ".join(f"{ax} = {style.level_text(levels[ax])}" for ax in axes)
    basin = rep.figure(
        basin_figure(frame, label, cell, None, f"{data.name}: {where or 'the study'}"),
        "attractors_basin",
    )
    rep.add(
        sec,
        "attractors.html",
        maps=maps,
        basin=basin,
        where=where,
        found=table(_display(found, axes)),
        csv=rep.csv(found, "attractors"),
        multistable=int((summary["n_attractors"] > 1).sum()),
        n_cells=len(summary),
    )
    return True
