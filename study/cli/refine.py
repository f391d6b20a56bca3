"""``gearsweep refine DATASET``."""

from __future__ import annotations

import argparse


def run(args: argparse.Namespace) -> int:
    """``gearsweep refine DATASET``: :func:`gearsweep.study.run.notebook.refine`, its rounds
    printed."""
    import sys

    from gearsweep.study.run.notebook import refine

    got = refine(
        args.dataset,
        target_width=args.target_width,
        max_instances=args.max_instances,
        dry_run=args.dry_run,
        device=args.device,
        threads=args.threads,
        check=False,
        out=sys.stdout,
        err=sys.stderr,
    )
    return got.code


def add_parser(sub) -> None:
    """Register ``gearsweep refine``."""
    p = sub.add_parser(
        "refine",
        help="add replicates to the cells whose P(irregular) interval is too wide",
        description="In rounds, add replicates to every grid cell whose Wilson 95 % interval "
        "of P(irregular) (over the settled, non-diverged instances) is wider than "
        "--target-width, until every cell meets it or the dataset would hold more than "
        "--max-instances; resumable like `gearsweep run` (docs/study.md). Exit 0: every cell "
        "meets the target; exit 4: the budget was spent with cells still too wide.",
    )
    p.add_argument("dataset", metavar="DATASET", help="dataset directory, e.g. data/default")
    p.add_argument(
        "--target-width",
        type=float,
        default=0.1,
        metavar="W",
        help="widest Wilson 95 %% interval of P(irregular) a cell may keep (default 0.1)",
    )
    p.add_argument(
        "--max-instances",
        type=int,
        metavar="N",
        # analysis.refine.DEFAULT_BUDGET_FACTOR (tests/test_cli.py checks it), not imported:
        # the analysis modules import scipy, which `gearsweep --help` must not pay for
        help="the most instances the dataset may hold (default 10 x the study's)",
    )
    p.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0 (default cpu)")
    p.add_argument("--threads", type=int, metavar="N", help="CPU threads (default: all cores)")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print the per-cell counts the next round would add; write nothing",
    )
    p.set_defaults(func=run)
