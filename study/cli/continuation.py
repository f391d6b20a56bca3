"""``gearsweep continuation STUDY.toml``: a thin alias of ``gearsweep run`` for a study with a
``[continuation]`` table, followed by its hysteresis table."""

from __future__ import annotations

import argparse
import sys

from gearsweep.study import console
from gearsweep.study.cli.common import out_dir, print_frame, table_options


def run(args: argparse.Namespace) -> int:
    """``gearsweep continuation STUDY.toml``: ``gearsweep run`` (resumable), then the
    hysteresis table and figure of the dataset."""
    from gearsweep.errors import InputError
    from gearsweep.kernels.outputs import STATISTIC_TABLE
    from gearsweep.study.analysis import continuation as hysteresis
    from gearsweep.study.config import keys
    from gearsweep.study.dataset import read
    from gearsweep.study.dataset.layout import write_csv
    from gearsweep.study.figures.continuation import continuation_figure
    from gearsweep.study.run import context, local
    from gearsweep.study.run.plan import load_study

    study = load_study(args.file)
    if study.continuation is None:
        raise InputError(
            f"{args.file}: no [continuation] table: allowed a study file with one "
            "(or run it with `gearsweep run`)"
        )
    data_dir = args.data or f"data/{study.name}"
    options = context.RunOptions(output=data_dir, threads=args.threads)
    code = local.run(args.file, options, out=sys.stderr if args.json else None)
    if code != 0:
        return code
    data = read.load(data_dir)
    table, axis = hysteresis.chain_table(data.frame, data.content)
    out = out_dir(args.out, study.name)
    write_csv(table.drop(columns="poincare_dte"), out / "continuation.csv")
    both = study.continuation["direction"] == "both"
    summary = hysteresis.hysteresis(table, axis) if both else None
    if summary is not None:
        write_csv(summary, out / "hysteresis.csv")
        units = {s.name: s.unit for s in STATISTIC_TABLE} | {"p2p": "m"}  # p2p: dte_max - min
        units |= {g: keys.lookup(g)[0].unit for g in [axis, *study.grid]}
        figure = out / "bifurcation_continuation.png"
        continuation_figure(table, summary, axis, figure, study.name, unit=units[axis])
        print_frame(summary, args, units=units)
    console.note(
        f"dataset {data_dir}; wrote {out}/continuation.csv"
        + (", hysteresis.csv and the figure" if summary is not None else "")
    )
    return 0


def add_parser(sub) -> None:
    """Register ``continuation`` on the CLI's subparsers."""
    co = sub.add_parser(
        "continuation",
        help="run a [continuation] study (as gearsweep run) and print its hysteresis table",
        description="`gearsweep run STUDY.toml` for a study with a [continuation] table (one "
        "part per step, resumable), then the up/down hysteresis table and figure of the "
        "dataset (docs/analysis.md).",
    )
    co.add_argument("file", metavar="STUDY.toml")
    co.add_argument("--data", metavar="DIR", help="dataset directory (default data/<name>)")
    co.add_argument("--threads", type=int, metavar="N", help="CPU threads (default: all)")
    table_options(
        co, what="the hysteresis table", out="tables and figure (default reports/<name>)", old=False
    )
    co.set_defaults(func=run)
