"""What the commands share: ``--set`` parsing, tables on stdout, output folders and
writable-file checks."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from gearsweep.errors import InputError
from gearsweep.study import console

if TYPE_CHECKING:
    import pandas as pd


def split_list(text: str | None, default: list[str], option: str = "--of") -> list[str]:
    """``A,B`` -> ``["A", "B"]``; ``default`` where the option is not given; an option that
    names nothing (``--of ,``) is refused in one line."""
    if text is None:
        return default
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise InputError(f"{option} {text!r} names nothing: give NAME[,NAME...]")
    return items


def print_frame(
    frame: pd.DataFrame, args: argparse.Namespace, *, units: Mapping[str, str] | None = None
) -> None:
    """A table on stdout: strict JSON records with ``--json``, else text in engineering units
    (``units``: column -> unit, derived columns such as ``dte_rms_median_a`` take theirs)."""
    if args.json:
        sys.stdout.write(console.dumps(frame.to_dict(orient="records"), indent=1) + "\n")
        return
    rows = frame.itertuples(index=False, name=None)
    sys.stdout.write(console.table_text(list(map(str, frame.columns)), rows, units or {}) + "\n")


def out_dir(arg: str | None, default: str) -> Path:
    """The output folder ``arg`` (default ``reports/<default>``), created; a file system that
    refuses (read-only, a file in the way) is an ``OSError`` naming the folder (exit 3)."""
    path = Path(arg) if arg else Path("reports") / default
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OSError(err.errno, err.strerror, str(path)) from None
    return path


def parse_sets(pairs: Sequence[str], *, study_level: Sequence[str] = ()) -> dict[str, str]:
    """``--set KEY=VALUE`` pairs -> settings (one line on a malformed pair or an unknown
    model key). ``study_level``: further names the command takes (``run``: ``name``, ``seed``,
    ``replicates``, ...), and with them ``TABLE.KEY`` entries, checked where they are applied
    (:func:`gearsweep.study.run.plan.with_sets`)."""
    out: dict[str, str] = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or not name.strip():
            raise InputError(f"--set {pair!r} is not KEY=VALUE (e.g. --set D=1.3)")
        out[name.strip()] = value.strip()
    model = {
        k: v for k, v in out.items() if not study_level or (k not in study_level and "." not in k)
    }
    _check_set_keys(model, extra=study_level)
    return out


def _check_set_keys(settings: dict[str, str], *, extra: Sequence[str] = ()) -> None:
    """An unknown ``--set`` key: one line with the keys it begins or is a few edits from."""
    from gearsweep.study.config import keys

    for name, value in settings.items():
        try:
            keys.lookup(name)
        except InputError:
            hint = console.did_you_mean(name, [*keys.KEYS, *keys.column_names(), *extra])
            raise InputError(
                f"--set {name}={value}: unknown key '{name}'{hint}; `gearsweep keys` lists them"
            ) from None


def check_writable_file(path: str, option: str) -> None:
    """Refuse, before any computing, a file path that cannot be written (one line)."""
    target = os.path.abspath(path)
    folder = os.path.dirname(target)
    if os.path.isdir(target):
        raise InputError(f"{option} {path}: is a folder: give a file name")
    if not os.path.isdir(folder):
        raise InputError(f"{option} {path}: folder {folder} does not exist: create it first")
    existed = os.path.exists(target)
    with open(target, "ab"):  # an OSError (read-only, permissions) names the path: exit 3
        pass
    if not existed:
        os.unlink(target)


def check_out_dir(path: str) -> None:
    """Refuse, before any computing, an output folder that cannot be written (a folder this
    check had to create is removed again: a later refusal leaves nothing behind)."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise InputError(f"--output {path}: is a file, not a folder: remove it or choose another")
    made = not os.path.exists(path)
    os.makedirs(path, exist_ok=True)
    try:
        check_writable_file(os.path.join(path, ".gearsweep-write-check"), "--output")
    finally:
        if made:
            os.rmdir(path)


def table_options(parser: argparse.ArgumentParser, *, what: str, out: str, old: bool) -> None:
    """The analysis commands' output options: ``--json`` (``what`` as strict JSON on stdout)
    and ``-o/--output DIR`` (``out`` describes the files and the default folder); ``old``
    keeps the deprecated ``--out`` spelling."""
    parser.add_argument("--json", action="store_true", help=f"print {what} as strict JSON")
    parser.add_argument("-o", "--output", dest="out", metavar="DIR", help=out)
    if old:
        parser.add_argument("--out", dest="out", help=argparse.SUPPRESS)  # old spelling
