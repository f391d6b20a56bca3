"""``gearsweep report DATASET``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gearsweep.errors import InputError
from gearsweep.study import console
from gearsweep.study.cli.common import check_out_dir

#: Largest ``report --bootstrap`` (memory and time grow with it).
MAX_BOOTSTRAP = 100_000


def run(args: argparse.Namespace) -> int:
    if not 100 <= args.bootstrap <= MAX_BOOTSTRAP:
        raise InputError(f"--bootstrap {args.bootstrap}: allowed 100 <= N <= {MAX_BOOTSTRAP}")
    if not 0.0 < args.threshold < 1.0:
        raise InputError(f"--threshold {args.threshold}: allowed 0 < T < 1 (0.10 is +-10 %)")
    if args.no_paper and args.paper is not None:
        raise InputError("--paper and --no-paper: give one of them")
    if args.output:
        check_out_dir(args.output)
    return _build(args)


def _print_summary(summary: dict) -> None:
    if summary.get("incomplete"):
        console.warn(f"this report is of an {summary['incomplete']}")
    if console.VERBOSITY < 0:
        print(summary["html"])
        return
    print(
        f"report {summary['html']}: {summary['files']} files in {summary['out']}, "
        f"{summary['wall_time']:.1f} s"
    )
    if summary.get("map"):
        print(f"  stability map: {Path(summary['out']) / (summary['map'] + '.png')}")
    for stem in summary["histories"]:
        print(f"  time histories: {Path(summary['out']) / (stem + '.png')}")
    for v in summary.get("verdicts", []):
        print(f"  claim {v['group']}: {v['verdict']} ({v['parts']})")
    if summary.get("best_reading"):
        print(
            f"  reading that reproduces most (for information, not a choice: docs/report.md "
            f"section 4 names the physically defensible ones): {summary['best_reading']}"
        )
    if "balance" in summary:
        print(
            f"  D = 1.5 balance: {summary['balance']['verdict']} ({summary['balance']['reason']})"
        )
    for v in summary.get("conventions", []):
        print(f"  claim {v['group']} under {v['convention']}: {v['verdict']} ({v['parts']})")
    for v in summary.get("steady", []):
        print(
            f"  claim {v['group']} on data/default (steady window): {v['verdict']} ({v['parts']})"
        )
    sys.stdout.flush()


def _build(args: argparse.Namespace) -> int:
    """Build the report and print its summary."""
    from gearsweep.study.report.build import PAPER_THRESHOLD, report

    def split(text):
        return [a.strip() for a in text.split(",") if a.strip()] if text else None

    summary = report(
        args.dataset,
        out=args.output,
        axes=split(args.axes),
        stats=split(args.stat),
        paper=False if args.no_paper else (True if args.paper is not None else None),
        paper_arg=args.paper or None,
        conventions=args.conventions,
        bifurcation=args.bifurcation,
        n_boot=args.bootstrap,
        allow_incomplete=args.allow_incomplete,
        facets=args.facets,
        threshold=getattr(args, "threshold", PAPER_THRESHOLD),
    )
    _print_summary(summary)
    return 0


def add_parser(sub) -> None:
    """Register ``gearsweep report``."""
    rp = sub.add_parser(
        "report",
        help="stability maps, bifurcation diagram, histories and paper verdicts of a dataset",
        description="Turn a dataset into reports/<name>/: an HTML page with the figures "
        "(PNG, SVG) and the CSV tables behind them (docs/report.md).",
    )
    rp.add_argument("dataset", metavar="DATASET", help="dataset directory, e.g. data/default")
    rp.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        help="output directory (default reports/<dataset directory name>)",
    )
    rp.add_argument("--out", dest="output", help=argparse.SUPPRESS)  # deprecated spelling
    rp.add_argument(
        "--allow-incomplete",
        action="store_true",
        help="report a dataset whose run is not finished (flagged on the page and figures)",
    )
    rp.add_argument(
        "--facets",
        metavar="AXIS=V[|V],...",
        help="combinations the bifurcation and history sections show (default: all)",
    )
    rp.add_argument(
        "--axes",
        metavar="A[,B]",
        help="one or two swept axes of the maps (default: the first two grid axes)",
    )
    rp.add_argument(
        "--stat", metavar="NAME[,NAME]", help="statistic(s) of the median maps (default dte_rms)"
    )
    rp.add_argument(
        "--paper",
        nargs="?",
        const="",
        metavar="C1,C2,C3",
        help="add the paper's claims (default: only for the paper studies paper_*, readings_*, "
        "robust_*); with C1,C2,C3 the three paper-case datasets (default: paper_case1..3 "
        "beside a paper case)",
    )
    rp.add_argument(
        "--no-paper",
        action="store_true",
        help="no paper section, even for a paper study",
    )
    rp.add_argument(
        "--conventions",
        metavar="DIR",
        help="amplitude-convention comparison dataset (default: paper_conventions next to the "
        "paper datasets)",
    )
    rp.add_argument("--bifurcation", metavar="AXIS", help="axis of the bifurcation diagram")
    rp.add_argument(
        "--bootstrap", type=int, default=2000, metavar="N", help="bootstrap resamples (2000)"
    )
    rp.add_argument(
        "--threshold",
        type=float,
        default=0.10,
        metavar="T",
        help="practical threshold of the paper verdicts' effect sizes (0.10: +-10 %%)",
    )
    rp.set_defaults(func=run)
