"""``gearsweep continuation FILE.toml``: up and down continuation sweeps over one parameter."""

from __future__ import annotations

import argparse

from gearsweep.study import console
from gearsweep.study.cli.common import out_dir, print_frame, table_options


def run(args: argparse.Namespace) -> int:
    """``gearsweep continuation FILE.toml``."""
    from gearsweep.kernels.outputs import STATISTIC_TABLE
    from gearsweep.study.analysis import continuation as hysteresis
    from gearsweep.study.config import keys
    from gearsweep.study.config.continuation import load
    from gearsweep.study.dataset.layout import write_csv
    from gearsweep.study.figures.continuation import continuation_figure
    from gearsweep.study.run import continuation

    c = load(args.file)
    name, axis = c.study.name, c.axis
    table = continuation.run_chain(
        c.study.constant_settings(),
        axis,
        c.values,
        grid=c.study.grid,
        direction=c.direction,
        replicates=c.study.replicates,
    )
    out = out_dir(args.out, name)
    write_csv(table.drop(columns="poincare_dte"), out / "continuation.csv")
    summary = hysteresis.hysteresis(table, axis) if c.direction == "both" else None
    if summary is not None:
        write_csv(summary, out / "hysteresis.csv")
        swept = [axis, *c.study.grid]
        units = {s.name: s.unit for s in STATISTIC_TABLE} | {"p2p": "m"}  # p2p: dte_max - min
        units |= {g: keys.lookup(g)[0].unit for g in swept}
        figure = out / "bifurcation_continuation.png"
        continuation_figure(table, summary, axis, figure, name, unit=units[axis])
        print_frame(summary, args, units=units)
    console.note(
        f"wrote {out}/continuation.csv"
        + (", hysteresis.csv and the figure" if summary is not None else "")
    )
    return 0


def add_parser(sub) -> None:
    """Register ``continuation`` on the CLI's subparsers."""
    co = sub.add_parser(
        "continuation",
        help="up and down continuation sweep over one parameter (hysteresis)",
        description="Each step starts from the final state of the step before; every grid "
        "cell and replicate chained in parallel (docs/analysis.md).",
    )
    co.add_argument("file", metavar="FILE.toml")
    table_options(co, what="the hysteresis table", out="default reports/<name>", old=False)
    co.set_defaults(func=run)
