"""``gearsweep compare A B``: difference of two datasets per shared grid cell."""

from __future__ import annotations

import argparse
from pathlib import Path

from gearsweep.errors import InputError
from gearsweep.study import console
from gearsweep.study.cli.common import check_seed, out_dir, print_frame, split_list, table_options


def run(args: argparse.Namespace) -> int:
    """``gearsweep compare A B``."""
    from gearsweep.study.analysis import compare
    from gearsweep.study.dataset.read import load
    from gearsweep.study.figures.analysis import compare_figure

    check_seed(args.seed)
    a, b = load(args.a), load(args.b)
    axes = [ax for ax in a.grid_axes if ax in b.grid_axes]
    if not axes:
        raise InputError(
            f"'{args.a}' (grid {', '.join(a.grid_axes) or 'none'}) and '{args.b}' (grid "
            f"{', '.join(b.grid_axes) or 'none'}) have no grid axis in common: nothing to match"
        )
    for label, data in (("A", a), ("B", b)):
        pooled = compare.pooled_axes(data.frame, data.grid_axes, axes)
        if pooled:
            console.warn(
                f"{label} ('{data.root}') also varies {', '.join(pooled)}, which the other "
                f"dataset does not: each of {label}'s cells pools over {', '.join(pooled)} "
                f"(its n counts every value), compared on {', '.join(axes)} only"
            )
    table = compare.compare(a.frame, b.frame, axes, of=split_list(args.of, []), seed=args.seed)
    name = f"{Path(args.a).resolve().name}-vs-{Path(args.b).resolve().name}"
    out = out_dir(args.out, name)
    table.to_csv(out / "compare.csv", index=False)
    compare_figure(table, axes, out / "compare_irregular.png", title=f"{b.name} - {a.name}")
    print_frame(table, args)
    n_sig = int(table["dp_excludes_0"].sum())
    console.note(
        f"{len(table)} shared cells, {n_sig} with a difference in P(irregular) whose 95 % "
        f"interval excludes 0; wrote {out / 'compare.csv'}"
    )
    return 0


def add_parser(sub) -> None:
    """Register ``gearsweep compare``."""
    co = sub.add_parser(
        "compare",
        help="difference of two datasets per shared grid cell",
        description="P(irregular) (chaotic, or aperiodic with double-sided impacts, over the "
        "settled, non-diverged instances) of B minus A per shared cell with Newcombe's hybrid "
        "score interval, the unsettled and diverged counts of each side beside it; medians of "
        "--of statistics with bootstrap intervals (docs/analysis.md).",
    )
    co.add_argument("a", metavar="A")
    co.add_argument("b", metavar="B")
    co.add_argument("--of", metavar="STAT,...", help="statistics whose medians are compared")
    co.add_argument("--seed", type=int, default=0, help="bootstrap seed (0)")
    table_options(co, what="the table", out="CSV and figure (reports/<A>-vs-<B>)", old=True)
    co.set_defaults(func=run)
