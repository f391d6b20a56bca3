"""Integrity of a dataset's parts: footer and checksum checks, strays, and the verified
read of all parts."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import time
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gearsweep.errors import DatasetError
from gearsweep.study.dataset.layout import (
    HISTORIES,
    INSTANCES,
    LAYOUT,
    STRAY,
    Layout,
    partition,
    read_metadata,
)
from gearsweep.study.dataset.schema import digest


@dataclass
class PartCheck:
    """Result of reading a part back."""

    index: int
    state: str  # "complete", "missing" or "broken"
    reason: str = ""
    rows: int = 0
    diverged: int = 0
    device: str = ""
    table: pa.Table | None = None  # the instance table read back (``keep=True``)
    history: pa.Table | None = None  # its history table, where it has one (``keep=True``)


def check_part(
    layout: Layout,
    k: int,
    ids: np.ndarray,
    study_hash: str,
    history_ids: np.ndarray,
    *,
    full: bool = True,
    keep: bool = False,
) -> PartCheck:
    """Read part ``k`` back: its row count, instance range, study hash and checksums;
    ``ids`` are the instances it must hold, in stored order (:func:`partition`).

    ``full=False`` reads only the footers (for a quick status); ``keep=True`` returns the
    tables read (a reader then reads exactly the verified data, once).
    """
    path = layout.instance_part(k)
    if not path.exists():
        return PartCheck(k, "missing")
    if not path.is_file():  # a FIFO would block the read
        return PartCheck(k, "broken", "not a regular file")
    start, stop, n_rows = int(ids.min()), int(ids.max()) + 1, len(ids)
    try:
        meta = read_metadata(path)
        part = json.loads(meta["gearsweep.part"])
        if meta.get("gearsweep.study_hash") != study_hash:
            return PartCheck(k, "broken", "written for another study")
        if (part["start"], part["stop"]) != (start, stop):
            return PartCheck(
                k,
                "broken",
                f"holds instances {part['start']}..{part['stop'] - 1},"
                f" expected {start}..{stop - 1}",
            )
        device = meta.get("gearsweep.device", "")
        if not full:
            rows = pq.ParquetFile(path).metadata.num_rows
            if rows != n_rows:
                return PartCheck(k, "broken", f"{rows} rows, expected {n_rows}")
            return PartCheck(
                k, "complete", rows=rows, diverged=part.get("diverged", 0), device=device
            )
        table = pq.read_table(path)
        if table.num_rows != n_rows:
            return PartCheck(k, "broken", f"{table.num_rows} rows, expected {n_rows}")
        inst = table.column("instance").to_numpy()
        if not np.array_equal(inst, ids):
            return PartCheck(k, "broken", "instance column does not match the part's instances")
        if digest(table.replace_schema_metadata(None)) != part["checksum"]:
            return PartCheck(k, "broken", "checksum mismatch")
        hist = history_ids[np.isin(history_ids, ids)]
        htable = None
        if len(hist):
            hpath = layout.history_part(k)
            if not hpath.exists():
                return PartCheck(k, "broken", "its history file is missing")
            if not hpath.is_file():
                return PartCheck(k, "broken", "its history file is not a regular file")
            htable = pq.read_table(hpath)
            if digest(htable.replace_schema_metadata(None)) != part["history_checksum"]:
                return PartCheck(k, "broken", "history checksum mismatch")
            if not np.array_equal(np.unique(htable.column("instance").to_numpy()), hist):
                return PartCheck(k, "broken", "history instances do not match")
        diverged = int(np.count_nonzero(table.column("diverged").to_numpy()))
        done = PartCheck(k, "complete", rows=table.num_rows, diverged=diverged, device=device)
        if keep:
            done.table, done.history = table, htable
        return done
    except Exception as err:  # any unreadable file is a broken part
        return PartCheck(k, "broken", f"unreadable ({type(err).__name__}: {err})")


def with_grid(check: PartCheck, content: dict) -> PartCheck:
    """``check`` of a complete part read back (``keep=True``), turned broken where its rows'
    own grid values are not those the record gives their cells (a hand-edited record)."""
    if check.state != "complete" or check.table is None:
        return check
    reason = grid_mismatch(check.table, content)
    return PartCheck(check.index, "broken", reason) if reason else check


def grid_mismatch(table: pa.Table, content: dict) -> str:
    """Where the rows' grid values differ from ``_study.json``'s grid (cells in C order over
    the axes, the last fastest): a one-line reason, or '' where they agree."""
    grid = content["study"].get("grid") or {}
    if not grid or table.num_rows == 0:
        return ""
    shape = tuple(len(v) for v in grid.values())
    cell = table.column("cell").to_numpy()
    if content.get("chain"):  # a continuation: cell = step * grid cells + grid cell
        cell = cell % int(content["chain"]["grid_cells"])
    if cell.min() < 0 or cell.max() >= np.prod(shape):
        return f"cell {int(cell.max())} is outside the recorded grid of {int(np.prod(shape))}"
    index = np.unravel_index(cell, shape)
    for axis, (name, values) in zip(index, grid.items(), strict=True):
        col = f"{name}_requested" if f"{name}_requested" in table.column_names else name
        if col not in table.column_names:
            return f"grid axis '{name}' of the record has no column"
        got = table.column(col)
        if pa.types.is_integer(got.type) or pa.types.is_floating(got.type):
            try:  # an 'auto' level of a numeric key is NaN in its column
                auto = [math.nan if str(v).lower() == "auto" else v for v in values]
                want = np.asarray(auto, dtype=float)[axis]
            except (TypeError, ValueError):
                return f"grid axis '{name}': the record's values {values!r} are not numbers"
            have = got.to_numpy(zero_copy_only=False).astype(float)
            bad = (have != want) & ~(np.isnan(have) & np.isnan(want))
        else:
            want = np.asarray([str(v) for v in values], dtype=object)[axis]
            bad = np.asarray([str(v) for v in got.to_pylist()], dtype=object) != want
        if bad.any():
            i = int(np.argmax(bad))
            recorded = want[i].item() if isinstance(want[i], np.generic) else want[i]
            return (
                f"row {i} (cell {int(cell[i])}) holds {name} = {got[i].as_py()!r}, the record "
                f"{recorded!r}: _study.json or the part was edited"
            )
    return ""


def remove_part(layout: Layout, k: int) -> None:
    for path in (layout.instance_part(k), layout.history_part(k)):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def strays(root: Path, content: dict) -> list[Path]:
    """Everything in a dataset that is not part of its layout: files and folders beside the
    layout's entries, layout entries of the wrong type, in ``instances/`` anything but the
    part files of parts 0 .. ``n_parts`` - 1 (copies, junk, parts of another partition), and in
    ``_histories/`` anything but the history files of the parts that keep histories. pandas,
    pyarrow and duckdb would read these; gearsweep's own readers never do. ``.tmp``,
    ``.locks`` and ``.stray`` are not looked into."""
    root = Path(root)
    n_parts = content["n_parts"]
    layout = Layout(root, n_parts)
    wanted = {
        INSTANCES: {layout.instance_part(k).name for k in range(n_parts)},
        HISTORIES: {layout.history_part(k).name for k in history_parts(content)},
    }
    out: list[Path] = []
    for entry in sorted(root.iterdir()):
        kind = LAYOUT.get(entry.name)
        is_dir = entry.is_dir() and not entry.is_symlink()
        if kind is None or (kind == "dir") != is_dir or (kind == "file" and not entry.is_file()):
            out.append(entry)
        elif entry.name in wanted:
            out.extend(
                p
                for p in sorted(entry.iterdir())
                if p.name not in wanted[entry.name] or not p.is_file() or p.is_symlink()
            )
    return out


def history_parts(content: dict) -> list[int]:
    """The parts that keep histories (hold an id of ``history_instances``)."""
    hist = np.asarray(content["history_instances"], dtype=np.int64)
    if not content.get("rounds"):  # part k holds ids k * part_size ... (k + 1) * part_size - 1
        return sorted(set((hist // int(content["part_size"])).tolist()))
    return [k for k, ids in enumerate(partition(content)) if np.isin(hist, ids).any()]


def move_strays(root: Path, found: list[Path]) -> Path:
    """Move ``found`` (from :func:`strays`) into ``.stray/<time>/``, each file renamed with a
    ``.stray`` suffix so that no ``*.parquet`` glob reads it; returns that folder."""
    root = Path(root)
    dest = root / STRAY / time.strftime("%Y%m%d-%H%M%S")
    for path in found:
        rel = path.relative_to(root)
        files = [path] if not path.is_dir() or path.is_symlink() else sorted(path.rglob("*"))
        for f in files:
            if f.is_dir() and not f.is_symlink():
                continue
            target = dest / rel / f.relative_to(path) if f != path else dest / rel
            target = target.with_name(target.name + ".stray")
            target.parent.mkdir(parents=True, exist_ok=True)
            with contextlib.suppress(FileNotFoundError):  # another run moved it first
                os.replace(f, target)
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)  # only empty folders are left
    return dest


@dataclass
class Verified:
    """The parts of a dataset read back and checked (:func:`read_verified`)."""

    content: dict
    parts: list[PartCheck]  # the complete parts, tables kept
    broken: list[PartCheck]
    missing: list[int]
    strays: list[Path]

    def table(self) -> pa.Table:
        """The instance table of the complete parts (schema-level metadata dropped)."""
        return concat_tables([c.table for c in self.parts])

    def histories(self) -> pa.Table | None:
        """The history table of the complete parts, or None where none has histories."""
        tables = [c.history for c in self.parts if c.history is not None]
        return concat_tables(tables) if tables else None


def concat_tables(tables: list[pa.Table]) -> pa.Table:
    """The tables one after the other; a column that older parts lack (a dataset resumed
    or refined by a later version) reads as null there."""
    first = tables[0].schema.metadata
    return pa.concat_tables(
        [t.replace_schema_metadata(None) for t in tables], promote_options="default"
    ).replace_schema_metadata(first)


def verified_parts(
    root: Path,
    content: dict,
    *,
    columns: Collection[str] | None = None,
    parts: Collection[int] | None = None,
) -> Iterator[PartCheck]:
    """Each part of a dataset (of ``parts``, indices; None: all), in order, read back with its
    checks (row count, range, hash, checksums, grid values), the tables of a complete part
    kept: one part in memory at a time where the caller drops each before the next.
    ``columns``: keep only these of the instance table once it is checked (None: every one)."""
    root = Path(root)
    layout = Layout(root, content["n_parts"])
    hist = np.asarray(content["history_instances"], dtype=np.int64)
    wanted = None if parts is None else set(parts)
    for k, ids in enumerate(partition(content)):
        if wanted is not None and k not in wanted:
            continue
        check = with_grid(check_part(layout, k, ids, content["hash"], hist, keep=True), content)
        if check.state == "complete" and columns is not None:
            check.table = check.table.select([c for c in check.table.column_names if c in columns])
        yield check


def read_verified(root: Path, content: dict, *, columns: Collection[str] | None = None) -> Verified:
    """Read every part of a dataset back with its checks (:func:`verified_parts`) and keep the
    complete ones: what every gearsweep reader reads. Strays are listed, never read.
    ``columns``: keep only these of each part's instance table once it is checked (one whole
    part in memory at a time; None: every column)."""
    got = Verified(content, [], [], [], strays(Path(root), content))
    for check in verified_parts(root, content, columns=columns):
        if check.state == "complete":
            got.parts.append(check)
        elif check.state == "broken":
            got.broken.append(check)
        else:
            got.missing.append(check.index)
    return got


def readable(root: Path, content: dict, *, columns: Collection[str] | None = None) -> Verified:
    """:func:`read_verified` (of ``columns``), refusing a dataset with a broken part or no
    complete part."""
    got = read_verified(root, content, columns=columns)
    if got.broken or not got.parts:
        raise refusal(root, content, got.broken[0] if got.broken else None)
    return got


def refusal(root: Path, content: dict, broken: PartCheck | None) -> DatasetError:
    """Why the readers refuse a dataset: its part ``broken`` is, or (None) it has no complete
    part yet."""
    if broken is None:
        return DatasetError(f"dataset '{root}' has no complete parts yet: run the study first")
    path = Layout(Path(root), content["n_parts"]).instance_part(broken.index)
    return DatasetError(
        f"dataset '{root}': part {broken.index} ({path}) is broken ({broken.reason}): run "
        "`gearsweep run STUDY.toml` again to redo it"
    )
