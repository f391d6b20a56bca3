"""Where a report goes, and how it gets there safely: the default folder follows the dataset
folder's name, the build happens in a temporary folder beside the target, and the finished
build replaces the old report in one swap, so a report folder only ever holds the files of one
complete build (no stale figures of an earlier one)."""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import os
import re
import shutil
import time
from pathlib import Path

from gearsweep.errors import InputError

#: The file that marks a folder as a gearsweep report (what may be replaced).
MARKER = ".gearsweep-report"
#: ``renameat2`` flag that swaps two paths atomically (Linux).
_RENAME_EXCHANGE = 2


def default_output(dataset: str | Path) -> Path:
    """``reports/<dataset folder name>`` under the current directory."""
    return Path("reports") / Path(dataset).resolve().name


def check_target(out: Path) -> None:
    """Refuse an output folder that holds anything but an earlier report (one line): only a
    folder with the report's own marker file (a regular file) is ever replaced."""
    if out.is_symlink():
        raise InputError(f"--output '{out}' is a symbolic link: give the directory itself")
    if out.exists() and not out.is_dir():
        raise InputError(f"--output '{out}' is a file: give a directory")
    marker = out / MARKER
    is_report = marker.is_file() and not marker.is_symlink()
    if out.is_dir() and any(out.iterdir()) and not is_report:
        raise InputError(
            f"--output '{out}' is not empty and is not a gearsweep report (no {MARKER} file): "
            "nothing in it was changed; give a new or empty directory, or an earlier report"
        )


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale(out: Path) -> list[Path]:
    """Remove the ``.<name>.building-<pid>-*`` and ``.<name>.old-<pid>-*`` folders beside
    ``out`` that a killed build (kill -9) left, those whose process no longer runs; returns
    them."""
    pattern = re.compile(rf"\.{re.escape(out.name)}\.(building|old)-(\d+)-\d+")
    gone = []
    for path in out.parent.iterdir() if out.parent.is_dir() else ():
        match = pattern.fullmatch(path.name)
        if match and path.is_dir() and not path.is_symlink() and not _alive(int(match[2])):
            shutil.rmtree(path, ignore_errors=True)
            gone.append(path)
    return gone


def staging(out: Path) -> Path:
    """A fresh temporary folder beside ``out`` (same file system, so the swap is a rename);
    the leftovers of killed builds of ``out`` are removed first."""
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(out)
    tmp = out.parent / f".{out.name}.building-{os.getpid()}-{time.monotonic_ns()}"
    tmp.mkdir()
    return tmp


def write_marker(tmp: Path, dataset: Path, study_hash: str, complete: bool) -> None:
    """The marker file: which dataset the report was built from, and when."""
    info = {
        "dataset": str(dataset.resolve()),
        "hash": study_hash,
        "complete": complete,
        "built": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    (tmp / MARKER).write_text(json.dumps(info, indent=1) + "\n", encoding="utf-8")


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths atomically with ``renameat2(RENAME_EXCHANGE)``; False where the
    system has no such call."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE)
    return rc == 0


def swap(tmp: Path, out: Path) -> None:
    """Put the finished build ``tmp`` in place of ``out`` and delete the old report."""
    if not out.exists():
        os.rename(tmp, out)
        return
    if _exchange(tmp, out):
        shutil.rmtree(tmp)  # now the old report
        return
    old = out.parent / f".{out.name}.old-{os.getpid()}-{time.monotonic_ns()}"
    os.rename(out, old)
    os.rename(tmp, out)
    shutil.rmtree(old)


def discard(tmp: Path) -> None:
    """Remove an unfinished build."""
    shutil.rmtree(tmp, ignore_errors=True)
