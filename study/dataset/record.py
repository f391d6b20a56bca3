"""The study record ``_study.json``: reading, checking, writing and updating it, and
what an output folder may hold before a run writes into it."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import uuid
from pathlib import Path

from gearsweep.errors import DatasetError
from gearsweep.study.dataset.layout import (
    FORMAT,
    FORMAT_CELL_MAJOR,
    FORMATS,
    HISTORIES,
    INSTANCES,
    LOCKS,
    STRAY,
    STUDY_FILE,
    TMP,
    partition,
)

#: Keys every ``_study.json`` holds (a file without them is damaged).
STUDY_KEYS = ("format", "hash", "study", "n_instances", "part_size", "n_parts", "history_instances")


#: The key of ``_study.json`` that holds the hash of the rest of its content.
RECORD_HASH = "record_hash"


def record_hash(content: dict) -> str:
    """SHA-256 (16 hex digits) of a study record's content without its own ``record_hash``."""
    rest = {k: v for k, v in content.items() if k != RECORD_HASH}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()[:16]


def _with_hash(content: dict) -> str:
    """The text of ``_study.json``: ``content`` with its record hash."""
    return json.dumps({**content, RECORD_HASH: record_hash(content)}, indent=2) + "\n"


def read_study_file(root: Path) -> dict | None:
    """Contents of ``_study.json``, or None where there is none."""
    path = Path(root) / STUDY_FILE
    if not path.exists():
        return None
    if not path.is_file():
        raise DatasetError(f"{path} is not a file: remove it, or use --overwrite to start over")
    try:
        content = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as err:
        raise DatasetError(
            f"{path} is unreadable ({err}): use --overwrite to start the dataset over"
        ) from None
    missing = [k for k in STUDY_KEYS if not isinstance(content, dict) or k not in content]
    if missing or not study_record_ok(content):
        what = f"lacks {', '.join(missing)}" if missing else "holds wrong types"
        raise DatasetError(
            f"{path} is not a gearsweep study record ({what}; it holds "
            f"{type(content).__name__}): use --overwrite to start the dataset over"
        )
    if RECORD_HASH in content and content[RECORD_HASH] != record_hash(content):
        raise DatasetError(
            f"{path} was changed after gearsweep wrote it (its {RECORD_HASH} "
            f"{content[RECORD_HASH]!r} is not the hash of its content, {record_hash(content)}): "
            "restore it, or use --overwrite to start the dataset over"
        )
    return content


def _is_count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _rounds_ok(c: dict) -> bool:
    """Refinement rounds: each a list of per-cell counts, never below the previous ones, with
    ``n_instances`` and ``n_parts`` matching the partition they give."""
    rounds = c.get("rounds", [])
    if not rounds:
        return "rounds" not in c or rounds == []
    if c.get("format") != FORMAT or not all(_is_count(c.get(k)) for k in ("n_cells", "replicates")):
        return False
    before = [c["replicates"]] * c["n_cells"]
    for r in rounds:
        counts = r.get("counts") if isinstance(r, dict) else None
        if not isinstance(counts, list) or len(counts) != c["n_cells"]:
            return False
        if not all(_is_count(n) and n >= b for n, b in zip(counts, before, strict=True)):
            return False
        before = counts
    n_parts = len(partition(c))
    return sum(before) == c["n_instances"] and n_parts == c["n_parts"]


def study_record_ok(c: dict) -> bool:
    """Types of the fields every reader of ``_study.json`` uses."""
    ints = ("n_instances", "part_size", "n_parts")
    return (
        all(_is_count(c[k]) for k in ints)
        and c["part_size"] > 0
        and c["format"] in FORMATS
        and _rounds_ok(c)
        and isinstance(c["hash"], str)
        and isinstance(c["study"], dict)
        and isinstance(c["study"].get("name"), str)
        and isinstance(c["history_instances"], list)
        and all(isinstance(i, int) for i in c["history_instances"])
    )


def check_output(root: Path, content: dict, overwrite: bool) -> str:
    """Decide, without writing, what a run does with ``root``: 'new', 'resume' or 'replace'."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise DatasetError(
            f"output '{root}' exists and is not a directory: choose another --output"
        )
    if not root.exists() or not any(root.iterdir()):
        return "new"
    locks = root / LOCKS
    if locks.exists() and not locks.is_dir() and not overwrite:
        raise DatasetError(
            f"'{locks}' is a file where the dataset keeps its lock directory: remove it "
            "(no run can hold a lock there), or use --overwrite to start the dataset over"
        )
    try:
        old = read_study_file(root)
    except DatasetError:
        if overwrite:
            return "replace"
        raise
    if old is None:
        if not own_files(root):
            if all(_empty_layout_entry(p) for p in root.iterdir()):
                return "new"
            raise DatasetError(
                f"output '{root}' is a non-empty directory without {STUDY_FILE} and without "
                "gearsweep part files, not a gearsweep dataset (--overwrite deletes only a "
                "dataset's own files): choose another --output"
            )
        if overwrite:
            return "replace"
        raise DatasetError(
            f"output '{root}' holds dataset files but no {STUDY_FILE} (damaged): use "
            "--overwrite to start it over (it deletes only the dataset's own files), or "
            "another --output"
        )
    if overwrite:
        return "replace"
    refuse_old_keying(root, old, "resumed")
    if old.get("hash") != content["hash"]:
        raise DatasetError(
            f"output '{root}' holds study '{old.get('study', {}).get('name')}' (hash "
            f"{old.get('hash')}), not this study (hash {content['hash']}): use --overwrite to "
            "replace it, or another --output"
        )
    return "resume"


def refuse_old_keying(root: Path, content: dict, what: str) -> None:
    """Refuse to add instances to a dataset of the cell-major format (its ids depend on the
    replicate count); it stays readable."""
    if content.get("format") == FORMAT_CELL_MAJOR:
        raise DatasetError(
            f"dataset '{root}' is in the old cell-major format {FORMAT_CELL_MAJOR} (instance ids "
            f"and W-M phases depend on the replicate count): it can be read but not {what}; "
            "use --overwrite to recompute it in the current format"
        )


#: Names of the files a run writes, by folder: what ``--overwrite`` may delete.
OWN_NAMES = {
    INSTANCES: re.compile(r"part-\d{5,}\.parquet"),
    HISTORIES: re.compile(r"part-\d{5,}\.pq"),
    TMP: re.compile(r".+\.\d+\.[0-9a-f]{8}\.tmp"),
}


def _regular(path: Path) -> bool:
    return path.is_file() and not path.is_symlink()


def _folder(path: Path) -> bool:
    return path.is_dir() and not path.is_symlink()


def _empty_layout_entry(path: Path) -> bool:
    """A layout entry a new run may start on: ``.locks``, ``.tmp``, or an empty
    ``instances/`` or ``_histories/`` folder."""
    if path.name in (LOCKS, TMP):
        return True
    return path.name in (INSTANCES, HISTORIES) and _folder(path) and not any(path.iterdir())


def own_files(root: Path) -> list[Path]:
    """The files of ``root`` that are provably a gearsweep dataset's own: ``_study.json`` and
    the regular files in ``instances/``, ``_histories/`` and ``.tmp/`` (and its run folders)
    named as a run names them. A user's file is never among them."""
    root = Path(root)
    found = [root / STUDY_FILE] if _regular(root / STUDY_FILE) else []
    for name, pattern in OWN_NAMES.items():
        folder = root / name
        if not _folder(folder):
            continue
        entries = list(folder.iterdir())
        if name == TMP:  # .tmp/<run>/ holds the parts being written
            entries += [f for d in entries if _folder(d) for f in d.iterdir()]
        found += sorted(f for f in entries if _regular(f) and pattern.fullmatch(f.name))
    return found


def clear(root: Path) -> tuple[int, list[Path]]:
    """Delete a dataset's own files (:func:`own_files`; not its locks, not ``.stray``) and the
    layout folders left empty; returns (files deleted, the entries left that are not its
    own)."""
    root = Path(root)
    own = own_files(root)
    for path in own:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    tmp = root / TMP
    folders = [d for d in tmp.iterdir() if _folder(d)] if _folder(tmp) else []
    for folder in [*folders, tmp, root / INSTANCES, root / HISTORIES]:
        with contextlib.suppress(OSError):  # only an empty folder goes
            folder.rmdir()
    left = []
    for entry in sorted(root.iterdir()):
        if entry.name in (LOCKS, STRAY):
            continue
        if entry.name in (INSTANCES, HISTORIES, TMP) and _folder(entry):
            left += sorted(p for p in entry.rglob("*") if not _folder(p)) or [entry]
        else:
            left.append(entry)
    return len(own), left


def write_study_file(root: Path, content: dict) -> None:
    """Create ``_study.json`` atomically, or check that the existing one matches."""
    root = Path(root)
    path = root / STUDY_FILE
    tmp_dir = root / TMP
    tmp_dir.mkdir(parents=True, exist_ok=True)
    tmp = tmp_dir / f"{STUDY_FILE}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    tmp.write_text(_with_hash(content), encoding="utf-8")
    try:
        os.link(tmp, path)  # atomic create-if-absent
    except FileExistsError:
        old = read_study_file(root)
        if old is None or old.get("hash") != content["hash"]:
            raise DatasetError(
                f"{path} changed while this run started: another study was written there"
            ) from None
    finally:
        tmp.unlink()


def update_study_file(root: Path, content: dict) -> None:
    """Replace ``_study.json`` atomically (write, fsync, rename): a refinement round is
    recorded before its parts are computed, so a resume computes the same instances."""
    root = Path(root)
    tmp_dir = root / TMP
    tmp_dir.mkdir(parents=True, exist_ok=True)
    tmp = tmp_dir / f"{STUDY_FILE}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(_with_hash(content))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, root / STUDY_FILE)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
