"""Section "Coexisting attractors" (studies whose instances start from random or drawn initial
states): the number of attractors per cell, the basin stability of the safe attractors, the
multistability map (the probability that a random start ends on a harsh attractor), the basin
entropy per cell, the basin of the cell with the most attractors, and the attractor table;
the rules are :mod:`gearsweep.study.analysis.attractors` (docs/analysis.md)."""

from __future__ import annotations

import numpy as np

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
    out["dynamic factor"] = found["dynamic_factor"]
    out["harsh"] = ["yes" if h else "no" for h in found["harsh"]]
    return out


def _interval(v: float, lo: float, hi: float, digits: int = 3) -> str:
    """``v [lo, hi]``, an en dash where ``v`` is not finite."""
    if not np.isfinite(v):
        return "–"
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _cells(summary, axes: list[str]):
    """The per-cell table as shown: P(harsh), S_b and S_bb with their intervals."""
    out = summary[axes].copy()
    out["attractors"] = summary["n_attractors"]
    out["P(harsh) [95 %]"] = [
        f"{_interval(r.p_harsh, r.p_harsh_low, r.p_harsh_high)} ({r.n_harsh} / {r.n_counted})"
        for r in summary.itertuples()
    ]
    out["S_b [95 %]"] = [_interval(r.s_b, r.s_b_low, r.s_b_high) for r in summary.itertuples()]
    out["S_bb [95 %]"] = [_interval(r.s_bb, r.s_bb_low, r.s_bb_high) for r in summary.itertuples()]
    out["boundary boxes"] = [f"{r.n_boundary} / {r.n_boxes}" for r in summary.itertuples()]
    out["S_bb > ln 2"] = ["yes" if f else "no" for f in summary["fractal_log2"]]
    return out


def attractor_section(rep: Report, data: Data) -> bool:
    """Add the section where the study has initial-state draws; whether it did."""
    if not has_initial_states(data):
        return False
    frame = data.frame
    label = attractors.assign(frame)
    axes = list(data.grid_axes)
    found = attractors.basins(
        frame,
        label,
        axes,
        load=data.setting("load"),
        te_amplitude=data.setting("te_amplitude"),
    )
    summary = attractors.with_entropy(attractors.cell_summary(found, axes), frame, label)
    sec = rep.section("Coexisting attractors")
    maps = {}
    if axes:
        figs = basin_maps(summary, axes, data.name)
        maps["count"] = rep.figure(figs["n_attractors"], "attractors_count")
        maps["safe"] = rep.figure(figs["safe_basin"], "attractors_safe_basin")
        if "p_harsh" in figs:
            maps["harsh"] = rep.figure(figs["p_harsh"], "attractors_harsh")
        if "basin_entropy" in figs:
            maps["entropy"] = rep.figure(figs["basin_entropy"], "attractors_entropy")
    cell = int(summary.loc[summary["n_attractors"].idxmax(), "cell"])
    levels = summary.set_index("cell").loc[cell]
    where = ", ".join(f"{ax} = {style.level_text(levels[ax])}" for ax in axes)
    loose = attractors.picture_not_converged(levels)
    basin = rep.figure(
        basin_figure(
            frame,
            label,
            cell,
            None,
            f"{data.name}: {where or 'the study'}",
            note=attractors.PICTURE_NOTE if loose else "",
        ),
        "attractors_basin",
    )
    rep.add(
        sec,
        "attractors.html",
        maps=maps,
        basin=basin,
        where=where,
        found=table(_display(found, axes)),
        cells=table(_cells(summary, axes)),
        csv=rep.csv(found, "attractors"),
        cells_csv=rep.csv(summary, "attractor_cells"),
        multistable=int((summary["n_attractors"] > 1).sum()),
        n_cells=len(summary),
        harsh_definition=attractors.HARSH_DEFINITION,
        not_converged=[
            int(c)
            for c, r in summary.set_index("cell").iterrows()
            if attractors.picture_not_converged(r)
        ],
        per_box=float(summary["points_per_box"].median()),
    )
    return True
