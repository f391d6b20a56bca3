"""``gearsweep sensitivity DATASET``: sensitivity indices with bootstrap intervals."""

from __future__ import annotations

import argparse
from pathlib import Path

from gearsweep.study import console
from gearsweep.study.cli.common import out_dir, print_frame, split_list, table_options


def run(args: argparse.Namespace) -> int:
    """``gearsweep sensitivity DATASET``: :func:`gearsweep.study.run.notebook.sensitivity`
    printed, its CSV and figure written."""
    from gearsweep.study.analysis.sensitivity import OLD_RULE_NOTE, PERMUTATIONS
    from gearsweep.study.dataset.layout import write_csv
    from gearsweep.study.run.notebook import check_count, check_seed, sensitivity

    permutations = PERMUTATIONS if args.permutations is None else args.permutations
    check_count(args.resamples, name="--resamples", low=10, high=100_000)
    check_count(permutations, name="--permutations", low=19, high=100_000)
    check_seed(args.seed, name="--seed")
    of = split_list(args.of, ["irregular"])
    table = sensitivity(
        args.dataset,
        of=of,
        resamples=args.resamples,
        permutations=permutations,
        seed=args.seed,
        cell_values=not args.json,
    )
    if "unstable" in of:
        console.note(OLD_RULE_NOTE)
    print_frame(table, args)
    if args.json and args.out is None:  # machine-readable: stdout only, no files
        return 0
    from gearsweep.study.figures.analysis import sensitivity_figure

    plain = table.drop(columns=table.attrs.get("cell_values", []))
    out = out_dir(args.out, f"{Path(args.dataset).resolve().name}-sensitivity")
    write_csv(plain, out / "sensitivity.csv")
    sensitivity_figure(plain, out / "sensitivity.png", title=table.attrs["study"])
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
