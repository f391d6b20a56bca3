"""``gearsweep compare A B``: difference of two datasets per shared grid cell."""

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
    """``gearsweep compare A B``."""
    from gearsweep.study.analysis import compare
    from gearsweep.study.dataset.layout import write_csv
    from gearsweep.study.dataset.read import load
    from gearsweep.study.figures.analysis import compare_figure

    check_seed(args.seed)
    of = split_list(args.of, [])
    a, b = (load(path, columns=compare.columns(of)) for path in (args.a, args.b))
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
    check_of(of, [a.empty(), b.empty()])
    table = compare.compare(a.frame, b.frame, axes, of=of, seed=args.seed)
    name = f"{Path(args.a).resolve().name}-vs-{Path(args.b).resolve().name}"
    out = out_dir(args.out, name)
    write_csv(table, out / "compare.csv")
    figure = out / "compare_irregular.png"
    compare_figure(table, axes, figure, title=f"{b.name} - {a.name}", units=a.units)
    if not args.json:
        _print_differences(a, b)
    print_frame(table, args, units=a.units)
    n_sig = int(table["dp_excludes_0"].sum())
    console.note(
        f"{len(table)} shared cells, {n_sig} with a difference in P(irregular) whose 95 % "
        f"interval excludes 0; wrote {out / 'compare.csv'} and {figure}"
    )
    return 0


#: Study-file entries that do not change the results (left out of "what differs").
NOT_COMPARED = ("name", "description", "model", "histories")

#: The most differences listed.
SHOWN_DIFFERENCES = 12


def _print_differences(a, b) -> None:
    """What differs between the two studies (the resolved settings, grid, draws, sizes)."""
    from gearsweep.study.config.keys import KEYS

    kept = [{k: v for k, v in d.study.items() if k not in NOT_COMPARED} for d in (a, b)]
    found: dict[str, tuple] = {}
    for name, va, vb in console.differences(*kept):
        found.setdefault(name.removeprefix("resolved_model."), (va, vb))
    if not found:
        print(f"A = {a.root} and B = {b.root}: same settings, grid and draws")
        return
    print(f"A = {a.root} ({a.name}), B = {b.root} ({b.name}); they differ in:")
    for name, (va, vb) in list(found.items())[:SHOWN_DIFFERENCES]:
        key = KEYS.get(name.rpartition(".")[2])
        unit = key.unit if key is not None else ""
        print(f"  {name}: A {_shown(va, unit)}, B {_shown(vb, unit)}")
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
