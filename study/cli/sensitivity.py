"""``gearsweep sensitivity DATASET``: sensitivity indices with bootstrap intervals."""

from __future__ import annotations

import argparse
from pathlib import Path

from gearsweep.errors import InputError
from gearsweep.study import console
from gearsweep.study.cli.common import check_seed, out_dir, print_frame, split_list, table_options


def run(args: argparse.Namespace) -> int:
    """``gearsweep sensitivity DATASET``."""
    from gearsweep.study.analysis import sensitivity
    from gearsweep.study.dataset.read import load
    from gearsweep.study.figures.analysis import sensitivity_figure

    if args.resamples < 10 or args.resamples > 100_000:
        raise InputError(f"--resamples {args.resamples}: allowed 10 <= N <= 100000")
    check_seed(args.seed)
    data = load(args.dataset)
    method = data.study.get("sampling", {}).get("method", "random")
    of = split_list(args.of, ["irregular"])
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
    )
    out = out_dir(args.out, f"{Path(args.dataset).resolve().name}-sensitivity")
    table.to_csv(out / "sensitivity.csv", index=False)
    sensitivity_figure(table, out / "sensitivity.png", title=data.name)
    print_frame(table, args)
    console.note(f"wrote {out / 'sensitivity.csv'} and {out / 'sensitivity.png'}")
    return 0


def add_parser(sub) -> None:
    """Register ``gearsweep sensitivity``."""
    se = sub.add_parser(
        "sensitivity",
        help="sensitivity indices of P(irregular) and statistics to every varied parameter",
        description="Sobol S1/ST (studies with [sampling] method = 'saltelli', per grid cell) "
        "or given-data PAWN indices with their excess over a dummy input (any other study), "
        "with 95 % bootstrap intervals (docs/study.md).",
    )
    se.add_argument("dataset", metavar="DATASET")
    se.add_argument(
        "--of",
        metavar="NAME,...",
        help="outputs: 'irregular' (default), statistic columns, or 'unstable' (the old rule)",
    )
    se.add_argument("--resamples", type=int, default=200, metavar="N", help="bootstrap (200)")
    se.add_argument("--seed", type=int, default=0, help="bootstrap seed (0)")
    table_options(
        se, what="the table", out="CSV and figure (reports/<dataset>-sensitivity)", old=True
    )
    se.set_defaults(func=run)
