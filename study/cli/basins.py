"""``gearsweep basins DATASET``: coexisting attractors and basin stability per grid cell."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from gearsweep.errors import InputError
from gearsweep.study import console
from gearsweep.study.analysis import attractors
from gearsweep.study.cli.common import out_dir, print_frame, table_options


def run(args: argparse.Namespace) -> int:
    """``gearsweep basins DATASET``."""
    from gearsweep.study.dataset.read import load
    from gearsweep.study.figures.basins import basin_figure, basin_maps
    from gearsweep.study.figures.style import level_text, save_or_return

    if not (math.isfinite(args.tol) and args.tol > 0):
        raise InputError(f"--tol {args.tol}: allowed a tolerance > 0 (default {attractors.TOL})")
    data = load(args.dataset)
    frame = data.frame
    needed = ("dte_initial", "dte_rate_initial", "poincare_dte")
    if any(c not in frame for c in needed):
        raise InputError(
            f"'{args.dataset}' has no initial-state columns (made before they existed): "
            "rerun it with --overwrite"
        )
    if attractors.one_start_per_cell(frame):
        console.warn(
            f"every instance of each cell of '{args.dataset}' started from the same state "
            "(initial = 'equilibrium'?): the tables show where the W-M phases lead, not basins "
            "of attraction; set initial = 'random' for basin stability (docs/study.md)"
        )
    label = attractors.assign(frame, tol=args.tol)
    axes = list(data.grid_axes)
    table = attractors.basins(frame, label, axes)
    summary = attractors.cell_summary(table, axes)
    cell = (
        args.cell
        if args.cell is not None
        else int(summary.loc[summary["n_attractors"].idxmax(), "cell"])
    )
    if cell not in set(summary["cell"]):
        raise InputError(f"--cell {cell}: allowed one of the cells 0..{summary['cell'].max()}")
    out = out_dir(args.out, f"{Path(args.dataset).resolve().name}-basins")
    table.to_csv(out / "attractors.csv", index=False)
    summary.to_csv(out / "basins.csv", index=False)
    if axes:
        for stem, fig in basin_maps(summary, axes, data.name).items():
            save_or_return(fig, out / f"{stem}.png")
    levels = summary.set_index("cell").loc[cell]
    where = ", ".join(f"{ax} = {level_text(levels[ax])}" for ax in axes)
    basin_figure(frame, label, cell, out / f"basin_cell{cell}.png", f"{data.name}: {where}")
    print_frame(summary, args)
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
    table_options(ba, what="the table", out="CSV and figures (reports/<dataset>-basins)", old=True)
    ba.set_defaults(func=run)
