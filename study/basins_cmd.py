"""``gearsweep basins DATASET``: coexisting attractors per grid cell of a study with random or
drawn initial states (``initial = "random"``, or ``"set"`` with ``[random.initial_dte]``):
the attractor table with basin stabilities (:mod:`gearsweep.study.attractors`), a map of the
number of attractors, a map of the basin stability of the safe attractors (no impact or
single-sided impacts only, not chaotic) and, for one cell, the basin itself: the initial
(delta_0, delta_dot_0) of each instance coloured by the attractor it reached."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.errors import InputError
from gearsweep.study import attractors, console, maps
from gearsweep.study.analysis_cmds import _out_dir, _print, cell_map, save_or_return


def cell_summary(table: pd.DataFrame, axes: list[str]) -> pd.DataFrame:
    """Per cell: the number of attractors and the summed basin stability of its safe
    attractors with a Wilson interval."""
    rows = []
    for cell, part in table.groupby("cell", sort=True):
        n = int(part["n"].iloc[0])
        k_safe = int(part.loc[part["safe"], "k"].sum())
        p, lo, hi = maps.wilson(k_safe, n)
        rows.append(
            {
                "cell": cell,
                **{ax: part[ax].iloc[0] for ax in axes},
                "n": n,
                "n_attractors": int(part["n_attractors"].iloc[0]),
                "safe_basin": float(p),
                "safe_basin_low": float(lo),
                "safe_basin_high": float(hi),
            }
        )
    return pd.DataFrame(rows)


def basin_maps(summary: pd.DataFrame, axes: list[str], name: str) -> dict:
    """The two per-cell maps (matplotlib figures by file stem): the number of coexisting
    attractors and the summed basin stability of the safe attractors with its interval."""
    return {
        "n_attractors": cell_map(
            summary,
            axes,
            "n_attractors",
            None,
            text=lambda r: f"{int(r['n_attractors'])}",
            title=f"{name}: coexisting attractors per cell (n = {summary['n'].max()})",
            label="number of attractors",
            cmap="viridis",
            limits=(1, max(2, int(summary["n_attractors"].max()))),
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
        ),
    }


def basin_figure(frame: pd.DataFrame, label: np.ndarray, cell: int, path: Path | None, title: str):
    """Initial delta_0 / b_0 against delta_dot_0 / (b_0 w_m) of one cell's instances, coloured
    by the attractor each reached; saved to ``path`` or returned where ``path`` is None."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel = (frame["cell"] == cell).to_numpy()
    part = frame[sel]
    b0 = part["backlash"].to_numpy(dtype=float) if "backlash" in part else np.full(len(part), 5e-6)
    unit = np.where(b0 > 0, b0, 1e-6)
    w_m = 2.0 * np.pi * part["mesh_frequency"].to_numpy(dtype=float)
    x = part["dte_initial"].to_numpy(dtype=float) / unit
    y = part["dte_rate_initial"].to_numpy(dtype=float) / (unit * w_m)
    fig, ax = plt.subplots(figsize=(8.6, 4.6), layout="constrained")
    for att in np.unique(label[sel]):
        m = label[sel] == att
        first = part[m].iloc[0]
        name = f"{att}: {first['regime']}, p = {first['poincare_period']}, {m.sum()}/{len(m)}"
        ax.scatter(x[m], y[m], s=18, label=name)
    ax.set_xlabel("initial delta_0 / b_0")
    ax.set_ylabel("initial delta_dot_0 / (b_0 w_m)")
    fig.legend(fontsize=7, loc="outside right upper", frameon=False)
    ax.set_title(title, fontsize=9)
    return save_or_return(fig, path)


def basins_main(args: argparse.Namespace) -> int:
    """``gearsweep basins DATASET``."""
    from gearsweep.study.report.data import load

    data = load(args.dataset)
    frame = data.frame
    needed = ("dte_initial", "dte_rate_initial", "poincare_dte")
    if any(c not in frame for c in needed):
        raise InputError(
            f"'{args.dataset}' has no initial-state columns (made before they existed): "
            "rerun it with --overwrite"
        )
    label = attractors.assign(frame, tol=args.tol)
    axes = list(data.grid_axes)
    table = attractors.basins(frame, label, axes)
    summary = cell_summary(table, axes)
    out = _out_dir(args.out, f"{Path(args.dataset).resolve().name}-basins")
    table.to_csv(out / "attractors.csv", index=False)
    summary.to_csv(out / "basins.csv", index=False)
    if axes:
        for stem, fig in basin_maps(summary, axes, data.name).items():
            save_or_return(fig, out / f"{stem}.png")
    cell = (
        args.cell
        if args.cell is not None
        else int(summary.loc[summary["n_attractors"].idxmax(), "cell"])
    )
    if cell not in set(summary["cell"]):
        raise InputError(f"--cell {cell}: allowed one of the cells 0..{summary['cell'].max()}")
    where = ", ".join(f"{ax} = {summary.set_index('cell').loc[cell, ax]:g}" for ax in axes)
    basin_figure(frame, label, cell, out / f"basin_cell{cell}.png", f"{data.name}: {where}")
    _print(summary, args)
    console.note(f"wrote {out}/attractors.csv, basins.csv and figures")
    return 0


def add_parser(sub) -> None:
    """Register ``basins`` on the CLI's subparsers."""
    ba = sub.add_parser(
        "basins",
        help="coexisting attractors and basin stability per grid cell",
        description="Group each cell's instances by the attractor they reached (docs/analysis.md)"
        "; basin stability with Wilson intervals; maps and the basin of one cell.",
    )
    ba.add_argument("dataset", metavar="DATASET")
    ba.add_argument("--cell", type=int, help="cell whose basin is drawn (default: most attractors)")
    ba.add_argument("--tol", type=float, default=attractors.TOL, help="strobe tolerance (0.02)")
    ba.add_argument("--json", action="store_true", help="print the table as strict JSON")
    ba.add_argument(
        "-o",
        "--output",
        dest="out",
        metavar="DIR",
        help="CSV and figures (reports/<dataset>-basins)",
    )
    ba.add_argument("--out", dest="out", help=argparse.SUPPRESS)  # old spelling
    ba.set_defaults(func=basins_main)
