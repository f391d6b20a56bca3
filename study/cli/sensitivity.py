"""``gearsweep sensitivity DATASET``: sensitivity indices with bootstrap intervals."""

from __future__ import annotations

import argparse
from pathlib import Path

from gearsweep.errors import InputError
from gearsweep.study import console
from gearsweep.study.cli.common import (
    check_of,
    check_seed,
    out_dir,
    print_frame,
    split_list,
    table_options,
)


def run(args: argparse.Namespace) -> int:
    """``gearsweep sensitivity DATASET``."""
    from gearsweep.study.analysis import sensitivity
    from gearsweep.study.dataset.layout import write_csv
    from gearsweep.study.dataset.read import load

    if args.resamples < 10 or args.resamples > 100_000:
        raise InputError(f"--resamples {args.resamples}: allowed 10 <= N <= 100000")
    if args.permutations is None:  # resolved here: the analysis module imports scipy
        args.permutations = sensitivity.PERMUTATIONS
    if args.permutations < 19 or args.permutations > 100_000:
        raise InputError(f"--permutations {args.permutations}: allowed 19 <= N <= 100000")
    check_seed(args.seed)
    of = split_list(args.of, ["irregular"])
    data = load(args.dataset, columns=sensitivity.columns(of))
    method = data.study.get("sampling", {}).get("method", "random")
    check_of(of, [data.empty()], extra=("irregular", "unstable"))
    if "unstable" in of:
        console.note(sensitivity.OLD_RULE_NOTE)
    table = sensitivity.analyze(
        data.frame,
        grid=data.grid_axes,
        drawn=data.drawn_axes,
        method=method,
        replicates=int(data.study["replicates"]),
        of=of,
        resamples=args.resamples,
        seed=args.seed,
        permutations=args.permutations,
    )
    print_frame(with_cell_values(table, data) if not args.json else table, args)
    if args.json and args.out is None:  # machine-readable: stdout only, no files
        return 0
    from gearsweep.study.figures.analysis import sensitivity_figure

    out = out_dir(args.out, f"{Path(args.dataset).resolve().name}-sensitivity")
    write_csv(table, out / "sensitivity.csv")
    sensitivity_figure(table, out / "sensitivity.png", title=data.name)
    console.note(f"wrote {out / 'sensitivity.csv'} and {out / 'sensitivity.png'}")
    return 0


def add_parser(sub) -> None:
    """Register ``gearsweep sensitivity``."""
    se = sub.add_parser(
        "sensitivity",
        help="sensitivity indices of P(irregular) and statistics to every varied parameter",
        description="Sobol S1/ST (studies with [sampling] method = 'saltelli', per grid cell); "
        "any other study: PAWN indices against a stratified permutation null, the factorial "
        "variance decomposition of the cell means and, for a 0/1 output, Mantel's stratified "
        "trend test, with 95 % bootstrap intervals and p-values (docs/analysis.md).",
    )
    se.add_argument("dataset", metavar="DATASET")
    se.add_argument(
        "--of",
        metavar="NAME,...",
        help="outputs: 'irregular' (default), statistic columns, or 'unstable' (the old rule)",
    )
    se.add_argument("--resamples", type=int, default=200, metavar="N", help="bootstrap (200)")
    se.add_argument(
        "--permutations",
        type=int,
        metavar="N",
        help="permutations per stratified null (999)",
    )
    se.add_argument("--seed", type=int, default=0, help="bootstrap and permutation seed (0)")
    table_options(
        se,
        what="the table (and write no files unless -o is given)",
        out="CSV and figure (default reports/<dataset>-sensitivity; with --json only if given)",
        old=True,
    )
    se.set_defaults(func=run)


def with_cell_values(table, data):
    """The table with the grid values of each per-cell row beside its ``cell`` id (text
    output; the CSV and JSON keep the id; pooled rows, cell 'all', get none)."""
    import pandas as pd

    axes = [a for a in data.grid_axes if a in data.frame]
    ids = pd.to_numeric(table["cell"], errors="coerce") if "cell" in table else None
    if ids is None or not axes or ids.isna().all():
        return table
    grid = data.frame.drop_duplicates("cell").set_index("cell")[axes]
    shown = table.copy()
    at = list(table.columns).index("cell") + 1
    for k, axis in enumerate(axes):
        shown.insert(at + k, axis, ids.map(grid[axis]))
    return shown
