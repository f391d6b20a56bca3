"""The dataset's layout on disk: folder and file names, instance numbering and the
partition into parts, and atomic writes of part files and of the commands' CSV tables."""

from __future__ import annotations

import contextlib
import json
import os
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

if TYPE_CHECKING:
    import pandas as pd

#: The dataset format written now: instances numbered replicate-major (replicates can grow).
FORMAT = "gearsweep-dataset/2"


#: The first format: instances numbered cell-major, ``instance = cell * replicates +
#: replicate``. Such datasets stay readable; resuming or refining one is refused.
FORMAT_CELL_MAJOR = "gearsweep-dataset/1"


#: The formats the readers understand.
FORMATS = (FORMAT_CELL_MAJOR, FORMAT)
STUDY_FILE = "_study.json"


INSTANCES = "instances"


HISTORIES = "_histories"


TMP = ".tmp"


LOCKS = ".locks"


STRAY = ".stray"


COMPRESSION = "zstd"


#: What the root of a dataset may hold; anything else is a stray (see :func:`strays`).
LAYOUT = {
    STUDY_FILE: "file",
    INSTANCES: "dir",
    HISTORIES: "dir",
    TMP: "dir",
    LOCKS: "dir",
    STRAY: "dir",
}


def cell_replicate(inst: np.ndarray, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """(cell, replicate) of replicate-major instance ids: ``inst = replicate * n_cells +
    cell``, so raising the replicate count appends ids and keeps every existing one."""
    inst = np.asarray(inst, dtype=np.int64)
    return inst % n_cells, inst // n_cells


def round_ids(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Sorted ids a refinement round adds: replicates ``before[c] <= r < after[c]`` of each
    cell ``c`` (replicate-major)."""
    before = np.asarray(before, dtype=np.int64)
    extra = np.asarray(after, dtype=np.int64) - before
    cells = np.repeat(np.arange(len(before), dtype=np.int64), extra)
    first = np.repeat(np.cumsum(extra) - extra, extra)
    within = np.arange(int(extra.sum()), dtype=np.int64) - first
    return np.sort((np.repeat(before, extra) + within) * len(before) + cells)


def cell_counts(content: dict) -> np.ndarray:
    """Instances per grid cell the dataset plans (the last round's counts, else replicates)."""
    rounds = content.get("rounds") or []
    if rounds:
        return np.asarray(rounds[-1]["counts"], dtype=np.int64)
    n_cells = int(content.get("n_cells") or 1)
    return np.full(n_cells, int(content.get("replicates") or 1), dtype=np.int64)


def stored_order(ids: np.ndarray, content: dict) -> np.ndarray:
    """``ids`` in the order a part file stores its rows: by (cell, replicate) for replicate-major
    datasets (so each row group covers few cells and a query by cell skips the others), as
    they are for the cell-major format."""
    if content.get("format") == FORMAT_CELL_MAJOR:
        return ids
    cell, rep = cell_replicate(ids, int(content["n_cells"]))
    return ids[np.lexsort((rep, cell))]


def partition(content: dict) -> list[np.ndarray]:
    """Instance ids of every part of a dataset, each in its stored order (:func:`stored_order`).

    Part k < ``base_parts`` holds ids ``k * part_size`` up to ``(k + 1) * part_size`` - 1 of the
    study's ``n_cells * replicates`` instances; each refinement round (``rounds``, the counts per
    cell after it) adds the ids of :func:`round_ids`, cut into parts of ``part_size`` in
    ascending order."""
    size = int(content["part_size"])
    chain = content.get("chain")
    if chain:  # a continuation: part k holds step k of every chain (grid cell x replicate)
        return [chain_step_ids(k, content) for k in range(int(chain["steps"]))]
    rounds = content.get("rounds") or []
    if rounds:
        n_base = int(content["n_cells"]) * int(content["replicates"])
    else:
        n_base = int(content["n_instances"])
    groups = [np.arange(n_base, dtype=np.int64)]
    before = np.full(int(content.get("n_cells") or 1), int(content.get("replicates") or 1))
    for r in rounds:
        after = np.asarray(r["counts"], dtype=np.int64)
        groups.append(round_ids(before, after))
        before = after
    out = []
    for ids in groups:
        for a in range(0, max(len(ids), 1), size):
            out.append(stored_order(ids[a : a + size], content))
    return out


def chain_step_ids(k: int, content: dict) -> np.ndarray:
    """Ids of step ``k`` of a continuation dataset (``chain``: its ``steps`` and
    ``grid_cells`` G; cell = step * G + grid cell), in stored order."""
    g = int(content["chain"]["grid_cells"])
    reps = np.arange(int(content["replicates"]), dtype=np.int64)[:, None]
    ids = reps * int(content["n_cells"]) + k * g + np.arange(g, dtype=np.int64)
    return stored_order(np.sort(ids.ravel()), content)


@dataclass
class Layout:
    """Paths of one dataset."""

    root: Path
    n_parts: int = 0

    @property
    def study_file(self) -> Path:
        return self.root / STUDY_FILE

    def width(self) -> int:
        return max(5, len(str(max(self.n_parts - 1, 0))))

    def instance_part(self, k: int) -> Path:
        return self.root / INSTANCES / f"part-{k:0{self.width()}d}.parquet"

    def history_part(self, k: int) -> Path:
        return self.root / HISTORIES / f"part-{k:0{self.width()}d}.pq"

    def tmp_dir(self, run: str) -> Path:
        return self.root / TMP / run


def write_atomic(
    table: pa.Table,
    path: Path,
    tmp_dir: Path,
    may_write=None,
    *,
    statistics: bool | list[str] = True,
) -> bool:
    """Write a Parquet file under a temporary name in ``tmp_dir``, then rename it to ``path``;
    where ``may_write()`` says False just before the rename, nothing is renamed (False).
    ``statistics``: the columns that keep Parquet min/max statistics (True: all)."""
    tmp_dir.mkdir(parents=True, exist_ok=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_dir / f"{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        pq.write_table(table, tmp, compression=COMPRESSION, write_statistics=statistics)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        if may_write is not None and not may_write():
            return False
        os.replace(tmp, path)
    except OSError as err:  # pyarrow's errors name no file: name the part being written
        raise OSError(err.errno, strerror(err), str(path)) from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    with contextlib.suppress(OSError):
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    return True


def write_csv(frame: pd.DataFrame, path: str | Path) -> Path:
    """Write ``frame`` (no index) as the CSV file ``path``, atomically: into a temporary file in
    the same folder, renamed over ``path`` once complete. A full disk or Ctrl-C leaves the old
    file or none, never a partial one; the temporary file is removed."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        frame.to_csv(tmp, index=False)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    return path


def strerror(err: OSError) -> str:
    """The OS's text for ``err`` (pyarrow wraps it in a longer sentence)."""
    return os.strerror(err.errno) if err.errno else str(err)


def with_metadata(table: pa.Table, meta: dict[str, object]) -> pa.Table:
    """``table`` with schema-level key/value metadata (values JSON-encoded unless str)."""
    kv = {k: (v if isinstance(v, str) else json.dumps(v, sort_keys=True)) for k, v in meta.items()}
    return table.replace_schema_metadata(kv)


def read_metadata(path: Path) -> dict[str, str]:
    """Schema-level metadata of a Parquet file (footer only)."""
    meta = pq.read_schema(path).metadata or {}
    return {k.decode(): v.decode() for k, v in meta.items()}
