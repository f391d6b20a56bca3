"""``gearsweep run STUDY.toml``."""

from __future__ import annotations

import argparse


def run(args: argparse.Namespace) -> int:
    from gearsweep.study.cli.common import parse_sets
    from gearsweep.study.run import context, local
    from gearsweep.study.run.plan import SET_TOP_LEVEL

    options = context.RunOptions(
        output=args.output,
        device=args.device,
        overwrite=args.overwrite,
        shard=args.shard,
        dask=args.dask,
        threads=args.threads,
    )
    sets = parse_sets(args.set, study_level=SET_TOP_LEVEL)
    return local.run(args.study, options, sets=sets, dry_run=args.dry_run)


def add_parser(sub) -> None:
    """Register ``gearsweep run``."""
    r = sub.add_parser(
        "run",
        help="run (or resume) a study file into a Parquet dataset",
        description="Run a TOML study file into data/<name>/ (docs/study.md); "
        "running it again resumes, and with a higher `replicates` appends the new replicates.",
    )
    r.add_argument(
        "study", metavar="STUDY.toml", help="study file, e.g. study/studies/default.toml"
    )
    r.add_argument("-o", "--output", metavar="DIR", help="dataset directory (default data/<name>)")
    r.add_argument("--device", default="cpu", help="Warp device: cpu or cuda:0 (default cpu)")
    r.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing dataset (another study, or a fresh start)",
    )
    r.add_argument(
        "--shard",
        metavar="I/N",
        help="run only the I-th of N disjoint shares of the parts (default: from "
        "SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT, else all)",
    )
    r.add_argument(
        "--dask",
        metavar="tcp://HOST:PORT",
        help="run the parts on this Dask distributed scheduler's workers",
    )
    r.add_argument(
        "--threads",
        type=int,
        metavar="N",
        help="CPU threads of a local run (default: every core this process may use)",
    )
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override the study file: a [model] or [integration] key (fixes it where it was "
        "swept), name / seed / replicates / description, or TABLE.KEY (e.g. sampling.method); "
        "VALUE as TOML reads it; repeatable",
    )
    r.add_argument(
        "--dry-run",
        action="store_true",
        help="print the plan and its cost (instances, instance-steps, parts, and what is left "
        "to compute); write nothing",
    )
    r.set_defaults(func=run)
