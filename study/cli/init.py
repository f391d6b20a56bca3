"""``gearsweep init [NAME]``: a small commented starter study file NAME.toml."""

from __future__ import annotations

import argparse


def run(args: argparse.Namespace) -> int:
    from gearsweep.study.config import starter

    target = starter.write_starter(args.name, directory=args.output or ".")
    print(f"wrote {target}  (check it: gearsweep run {target} --dry-run)")
    return 0


def add_parser(sub) -> None:
    """Register ``gearsweep init``."""
    i = sub.add_parser(
        "init",
        help="write a small commented starter study file NAME.toml",
        description="Write NAME.toml (default mystudy.toml) in the current folder (or DIR): a "
        "small commented study (D x speed x load, 32 instances) to edit and run; an existing "
        "file is never overwritten.",
    )
    i.add_argument("name", nargs="?", default="mystudy", metavar="NAME", help="study name")
    i.add_argument("-o", "--output", metavar="DIR", help="folder to write into (default: .)")
    i.set_defaults(func=run)
