"""``gearsweep examples [NAME] [-o DIR]``: the bundled study files, or a copy of one."""

from __future__ import annotations

import argparse
import shutil
import textwrap


def run(args: argparse.Namespace) -> int:
    from gearsweep.study import console
    from gearsweep.study.config import examples

    if args.name is None:
        found = examples.bundled()
        if args.json:
            rows = [{"name": e.name, "kind": e.kind, "description": e.description} for e in found]
            print(console.dumps(rows))
            return 0
        width = max(shutil.get_terminal_size((100, 24)).columns, 60)
        print("\n".join(table_lines(found, width)))
        print("\ncopy one to edit: gearsweep examples NAME [-o DIR]")
        return 0
    example = examples.find(args.name)
    target = examples.copy(example.name, directory=args.output or ".")
    print(f"wrote {target}  (a {example.kind} file: gearsweep {example.command} {target})")
    return 0


def table_lines(found, width: int) -> list[str]:
    """Name, kind and description of each bundled file, wrapped to ``width`` characters."""
    name_w = max(len(e.name) for e in found) + 2
    head = name_w + max(len(e.kind) for e in found) + 2
    lines = []
    for e in found:
        lines += textwrap.wrap(
            e.description or "-",
            width=max(width, head + 20),
            initial_indent=f"{e.name:<{name_w}s}{e.kind:<{head - name_w}s}",
            subsequent_indent=" " * head,
        )
    return lines


def add_parser(sub) -> None:
    """Register ``gearsweep examples``."""
    e = sub.add_parser(
        "examples",
        help="list the bundled study files, or copy one to edit",
        description="Without NAME: the study files shipped with gearsweep (continuations "
        "included) with their one-line description. With NAME: copy that file into the "
        "current folder (or DIR); an existing file is never overwritten.",
    )
    e.add_argument("name", nargs="?", metavar="NAME", help="bundled file to copy, e.g. default")
    e.add_argument("-o", "--output", metavar="DIR", help="folder to copy into (default: .)")
    e.add_argument("--json", action="store_true", help="list as JSON records")
    e.set_defaults(func=run)
