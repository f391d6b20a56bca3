"""``gearsweep compare A B``: difference of two datasets per shared grid cell."""

from __future__ import annotations

import argparse
from pathlib import Path

from gearsweep.study import console
from gearsweep.study.cli.common import out_dir, print_frame, split_list, table_options

#: The most differences listed.
SHOWN_DIFFERENCES = 12


def run(args: argparse.Namespace) -> int:
    """``gearsweep compare A B``: :func:`gearsweep.study.run.notebook.compare` printed, its
    CSV and figure written."""
    from gearsweep.study.dataset.layout import write_csv
    from gearsweep.study.figures.analysis import compare_figure
    from gearsweep.study.run.notebook import check_seed, compare

    check_seed(args.seed, name="--seed")
    got = compare(args.a, args.b, of=split_list(args.of, []), seed=args.seed)
    a, b = got.data
    for label, data in zip(("A", "B"), got.data, strict=True):
        pooled = got.pooled[label]
        if pooled:
            console.warn(
                f"{label} ('{data.root}') also varies {', '.join(pooled)}, which the other "
                f"dataset does not: each of {label}'s cells pools over {', '.join(pooled)} "
                f"(its n counts every value), compared on {', '.join(got.axes)} only"
            )
    table = got.table
    name = f"{Path(args.a).resolve().name}-vs-{Path(args.b).resolve().name}"
    out = out_dir(args.out, name)
    write_csv(table, out / "compare.csv")
    figure = out / "compare_irregular.png"
    compare_figure(table, got.axes, figure, title=f"{b.name} - {a.name}", units=a.units)
    if not args.json:
        _print_differences(got)
    print_frame(table, args, units=a.units)
    n_sig = int(table["dp_excludes_0"].sum())
    console.note(
        f"{len(table)} shared cells, {n_sig} with a difference in P(irregular) whose 95 % "
        f"interval excludes 0; wrote {out / 'compare.csv'} and {figure}"
    )
    return 0


def _print_differences(got) -> None:
    """What differs between the two studies (``Comparison.differences``)."""
    a, b = got.data
    found = got.differences
    if found.empty:
        print(f"A = {a.root} and B = {b.root}: same settings, grid and draws")
        return
    print(f"A = {a.root} ({a.name}), B = {b.root} ({b.name}); they differ in:")
    for row in found.head(SHOWN_DIFFERENCES).itertuples():
        print(f"  {row.setting}: A {_shown(row.a, row.unit)}, B {_shown(row.b, row.unit)}")
    if len(found) > SHOWN_DIFFERENCES:
        print(f"  ... and {len(found) - SHOWN_DIFFERENCES} more")


def _shown(value, unit: str) -> str:
    if value is None:
        return "(not set)"
    if isinstance(value, list):
        return "[" + ", ".join(_shown(v, unit) for v in value) + "]"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        plain = isinstance(value, float) or unit in ("", "-")
        return console.eng(value if plain else float(value), unit)
    return str(value)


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
