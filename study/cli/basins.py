"""``gearsweep basins DATASET``: coexisting attractors and basin stability per grid cell."""

from __future__ import annotations

import argparse
from pathlib import Path

from gearsweep.errors import InputError
from gearsweep.study import console
from gearsweep.study.cli.common import out_dir, print_frame, table_options


def run(args: argparse.Namespace) -> int:
    """``gearsweep basins DATASET``."""
    from gearsweep.study.analysis import attractors
    from gearsweep.study.dataset.layout import write_csv
    from gearsweep.study.figures.basins import basin_figure, basin_maps
    from gearsweep.study.figures.style import level_text, save_or_return
    from gearsweep.study.run import notebook

    if args.uncertainty:
        from gearsweep.study.run import boundaries

        eps = boundaries.check_eps(args.eps or boundaries.DEFAULT_EPS)
    try:
        found_basins = notebook.basins(args.dataset, tol=args.tol)
    except InputError as e:  # the API's spelling of the option is the CLI's --tol
        raise InputError(str(e).replace("tol ", "--tol ", 1)) from None
    data, frame, label = found_basins.data, found_basins.data.frame, found_basins.attractor
    same = found_basins.one_start
    if len(same):
        console.warn(
            f"{len(same)} of {frame['cell'].nunique()} cells start every instance from one "
            f"state (cells {', '.join(map(str, same[:5]))}{', ...' if len(same) > 5 else ''}): "
            "their basin stability measures nothing; give the study initial = 'random' or "
            "drawn initial states"
        )
    axes = list(data.grid_axes)
    table, summary = found_basins.attractors, found_basins.cells
    cell = (
        args.cell
        if args.cell is not None
        else int(summary.loc[summary["n_attractors"].idxmax(), "cell"])
    )
    if cell not in set(summary["cell"]):
        raise InputError(f"--cell {cell}: allowed one of the cells 0..{summary['cell'].max()}")
    out = out_dir(args.out, f"{Path(args.dataset).resolve().name}-basins")
    write_csv(table, out / "attractors.csv")
    if axes:
        for stem, fig in basin_maps(summary, axes, data.name, units=data.units).items():
            save_or_return(fig, out / f"{stem}.png")
    levels = summary.set_index("cell").loc[cell]
    where = ", ".join(f"{ax} = {level_text(levels[ax])}" for ax in axes)
    uncertain = None
    if args.uncertainty:
        found = boundaries.measure(
            args.dataset, cell, eps=eps, dt_half=args.dt_half, tol=args.tol or attractors.TOL
        )
        write_csv(found.table, out / f"uncertainty_cell{cell}.csv")
        summary = attractors.with_uncertainty(summary, found.table)
        uncertain = found.instance[found.uncertain]
        t = found.table
        console.note(
            f"cell {cell}: "
            + "; ".join(
                f"{r.perturbation}: f = {r.f:.3g} [{r.f_low:.3g}, {r.f_high:.3g}] ({r.k}/{r.n})"
                for r in t.itertuples()
            )
            + f"; alpha = {console.eng(t['alpha'].iloc[0])} "
            f"[{console.eng(t['alpha_low'].iloc[0])}, {console.eng(t['alpha_high'].iloc[0])}]"
        )
    row = summary.set_index("cell").loc[cell]
    console.note(
        f"cell {cell}: S_b = {row['s_b']:.3f} [{row['s_b_low']:.3f}, {row['s_b_high']:.3f}], "
        f"S_bb = {row['s_bb']:.3f} [{row['s_bb_low']:.3f}, {row['s_bb_high']:.3f}] nats "
        f"({int(row['n_boundary'])} of {int(row['n_boxes'])} boxes on a boundary, "
        f"{row['points_per_box']:.1f} states per box; ln 2 = 0.693)"
    )
    loose = [
        int(c)
        for c, r in summary.set_index("cell").iterrows()
        if attractors.picture_not_converged(r)
    ]
    if loose:
        console.note(f"cells {', '.join(map(str, loose))}: {attractors.PICTURE_NOTE}")
    basin_figure(
        frame,
        label,
        cell,
        out / f"basin_cell{cell}.png",
        f"{data.name}: {where}",
        uncertain=uncertain,
        note=attractors.PICTURE_NOTE if attractors.picture_not_converged(row) else "",
    )
    write_csv(summary, out / "basins.csv")
    print_frame(summary, args, units=data.units)
    console.note(f"wrote {out}/attractors.csv, basins.csv and figures")
    return 0


def _eps_list(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: allowed a comma list of numbers 0 < eps <= 1"
        ) from None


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
    # the default (attractors.TOL, tests/test_cli.py checks the help) resolves in run(): the
    # analysis modules import scipy, which `gearsweep --help` must not pay for
    ba.add_argument("--tol", type=float, help="strobe tolerance (0.02)")
    ba.add_argument(
        "--uncertainty",
        action="store_true",
        help="rerun the drawn cell's initial states with twins started eps b_0 away: the "
        "uncertainty fraction f(eps) and exponent alpha (uncertainty_cell<N>.csv)",
    )
    ba.add_argument(
        "--eps",
        type=_eps_list,
        default=None,
        help="perturbations of delta_0 in b_0, comma list (default 1e-5,1e-4,1e-3,1e-2)",
    )
    ba.add_argument(
        "--dt-half", action="store_true", help="with --uncertainty: also a twin at dt / 2"
    )
    table_options(ba, what="the table", out="CSV and figures (reports/<dataset>-basins)", old=True)
    ba.set_defaults(func=run)
