"""The on-disk dataset of a study: layout, part files, checksums, locks and status.

Layout of ``data/<name>/`` (``docs/schema.md`` documents the columns)::

    _study.json                   resolved study, its hash and the partition into parts
    instances/part-00000.parquet  one row per instance (the instance table)
    _histories/part-00000.pq      time histories of the kept instances (Parquet, .pq)
    .tmp/<run>/                   files being written; renamed into place when complete
    .locks/<run>.lock             flock'ed by the run writing that shard

Every file that is not an instance part starts with ``_`` or ``.`` (pyarrow's dataset discovery
skips those) and no file but the instance parts ends in ``.parquet`` (duckdb's
``read_parquet('data/<name>/**/*.parquet')`` takes exactly the instance table).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import shutil
import socket
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from gearsweep.errors import DatasetError
from gearsweep.kernels.outputs import HISTORY, HISTORY_CHANNELS, STATISTICS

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
#: Keys every ``_study.json`` holds (a file without them is damaged).
STUDY_KEYS = ("format", "hash", "study", "n_instances", "part_size", "n_parts", "history_instances")

#: Units and meaning of the identifier columns.
ID_COLUMNS = {
    "instance": (
        "-",
        "instance id, replicate-major: instance = replicate * n_cells + cell (the W-M phases "
        "and initial states are keyed by it)",
    ),
    "cell": ("-", "grid cell (combination of grid-axis values, C order, last axis fastest)"),
    "replicate": ("-", "replicate within the grid cell, 0..n-1 (n: the cell's instance count)"),
}
#: Units and meaning of the derived per-instance quantities reported by the engine.
DERIVED = {
    "dt": ("s", "time step used (a whole number of steps per mesh period)"),
    "dte_initial": ("m", "delta at t = 0 of the initial state used"),
    "dte_rate_initial": ("m/s", "delta_dot at t = 0 of the initial state used"),
    "steps_per_period": ("-", "RK4 steps per mesh period"),
    "mesh_frequency": ("Hz", "mesh frequency z_pinion * n_pinion"),
    "mesh_stiffness_used": ("N/m", "mean mesh stiffness used (after 'auto')"),
    "stiffness_variation_used": ("-", "first-harmonic mesh-stiffness variation used"),
    "stiffness_phase_used": ("rad", "phase of the stiffness harmonic used"),
    "hertz_stiffness_used": ("N/m^e", "Hertz constant used"),
    "sample_length_used": ("m", "W-M sample length L used"),
    "wm_amplitude_pinion": ("m", "W-M prefactor A of the pinion"),
    "wm_amplitude_gear": ("m", "W-M prefactor A of the gear"),
    "wm_top_frequency": ("Hz", "frequency of the highest W-M term at the rolling speed"),
    "backlash_mean": ("m", "mean backlash b_0 - mean(Z_1 + Z_2) over a sample length"),
    "backlash_used": (
        "m",
        "nominal backlash b_0 used (the seed table's with backlash_model = seed_table)",
    ),
    "wm_n_wrap": (
        "-",
        "sample lengths per W-M flank-coordinate wrap (1: wrapped; continuous: no wrap in the run)",
    ),
    "natural_frequency_max": ("Hz", "highest natural frequency of the linearised system"),
    "eps_alpha": ("-", "transverse contact ratio"),
    "eps_beta": ("-", "overlap ratio"),
    "base_radius_pinion": ("m", "base radius of the pinion"),
    "base_radius_gear": ("m", "base radius of the gear"),
    "omega_pinion": ("rad/s", "nominal pinion speed"),
    "omega_gear": ("rad/s", "nominal gear speed"),
}
#: Unit and meaning of the per-instance Poincare-section column (list<float64>).
POINCARE_COLUMN = (
    "m",
    "delta at the start of each of the last poincare_points recorded mesh periods, oldest "
    "first (NaN where fewer were recorded)",
)
#: Units and meaning of the history channels.
HISTORY_COLUMNS = {
    "sample": ("-", "sample index within the recorded window"),
    **{c.name: (c.unit, c.doc) for c in HISTORY},
}


def stat_unit(name: str) -> tuple[str, str]:
    """(unit, meaning) of a statistic from ``STATISTICS`` ("[m] text")."""
    text = STATISTICS.get(name, "statistic reported by the engine")
    if text.startswith("["):
        unit, _, rest = text[1:].partition("] ")
        return unit, rest
    return "", text


def _field(name: str, typ: pa.DataType, unit: str, doc: str) -> pa.Field:
    return pa.field(name, typ, nullable=False, metadata={"unit": unit, "description": doc})


def param_column(name: str, taken: set[str]) -> str:
    """Column name of a study parameter; ``<name>_requested`` where a result has the name."""
    return f"{name}_requested" if name in taken else name


def _arrow(values: np.ndarray) -> tuple[pa.Array, pa.DataType]:
    if values.dtype == object:
        return pa.array([str(v) for v in values], pa.string()), pa.string()
    arr = pa.array(values)
    return arr, arr.type


def digest(table: pa.Table) -> str:
    """SHA-256 of a table's column names and values (not its metadata)."""
    h = hashlib.sha256()
    for name, col in zip(table.column_names, table.columns, strict=True):
        h.update(name.encode() + b"\0")
        if pa.types.is_string(col.type) or pa.types.is_large_string(col.type):
            h.update("\0".join(col.to_pylist()).encode())
        elif pa.types.is_list(col.type):  # lengths, then the flattened values
            lengths = pc.list_value_length(col).to_numpy().astype(np.int64)
            values = np.ascontiguousarray(pc.list_flatten(col).to_numpy())
            h.update(lengths.tobytes() + values.dtype.str.encode() + b"\0" + values.tobytes())
        else:
            values = np.ascontiguousarray(col.to_numpy())
            h.update(values.dtype.str.encode() + b"\0")
            h.update(values.tobytes())
    return h.hexdigest()


def instance_table(
    ids: tuple[np.ndarray, np.ndarray, np.ndarray],
    params: dict[str, np.ndarray],
    stats: dict[str, np.ndarray],
    derived: dict[str, np.ndarray],
    param_units: dict[str, tuple[str, str]],
    poincare_dte: np.ndarray | None = None,
) -> pa.Table:
    """The instance table of a part: ids, parameters, statistics, derived quantities and
    (``poincare_dte`` [N, K], optional) the Poincare-section DTE samples as a list column."""
    arrays, fields = [], []
    for (name, (unit, doc)), values in zip(ID_COLUMNS.items(), ids, strict=True):
        arrays.append(pa.array(values, pa.int64()))
        fields.append(_field(name, pa.int64(), unit, doc))
    taken = set(stats) | set(derived) | set(ID_COLUMNS)
    for name, values in params.items():
        arr, typ = _arrow(np.asarray(values))
        unit, doc = param_units[name]
        arrays.append(arr)
        fields.append(_field(param_column(name, taken), typ, unit, doc))
    for name, values in stats.items():
        arr, typ = _arrow(np.asarray(values))
        unit, doc = stat_unit(name)
        arrays.append(arr)
        fields.append(_field(name, typ, unit, doc))
    for name, values in derived.items():
        arr, typ = _arrow(np.asarray(values))
        unit, doc = DERIVED.get(name, ("", "derived quantity reported by the engine"))
        arrays.append(arr)
        fields.append(_field(name, typ, unit, doc))
    if poincare_dte is not None:
        typ = pa.list_(pa.field("item", pa.float64(), nullable=False))
        arrays.append(pa.array([np.asarray(row, np.float64) for row in poincare_dte], typ))
        fields.append(_field("poincare_dte", typ, *POINCARE_COLUMN))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def history_table(histories: dict[int, dict[str, np.ndarray]], n_cells: int) -> pa.Table:
    """Long-format history table: one row per (instance, sample); ids replicate-major over
    ``n_cells`` grid cells."""
    ids = sorted(histories)
    lengths = [len(histories[i][HISTORY_CHANNELS[0]]) for i in ids]
    inst = np.repeat(np.asarray(ids, dtype=np.int64), lengths)
    cell, rep = cell_replicate(inst, n_cells)
    cols: dict[str, np.ndarray] = {
        "instance": inst,
        "cell": cell,
        "replicate": rep,
        "sample": np.concatenate(
            [np.arange(m, dtype=np.int64) for m in lengths] or [np.zeros(0, np.int64)]
        ),
    }
    for ch in HISTORY_CHANNELS:
        cols[ch] = np.concatenate([histories[i][ch] for i in ids] or [np.zeros(0)])
    fields = []
    for name, values in cols.items():
        unit, doc = ID_COLUMNS.get(name) or HISTORY_COLUMNS.get(name, ("", name))
        fields.append(_field(name, pa.from_numpy_dtype(values.dtype), unit, doc))
    return pa.Table.from_arrays([pa.array(v) for v in cols.values()], schema=pa.schema(fields))


# --- the partition: which instances each part holds -----------------------------------------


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


def write_atomic(table: pa.Table, path: Path, tmp_dir: Path, may_write=None) -> bool:
    """Write a Parquet file under a temporary name in ``tmp_dir``, then rename it to ``path``;
    where ``may_write()`` says False just before the rename, nothing is renamed (False)."""
    tmp_dir.mkdir(parents=True, exist_ok=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_dir / f"{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        pq.write_table(table, tmp, compression=COMPRESSION)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        if may_write is not None and not may_write():
            return False
        os.replace(tmp, path)
    except OSError as err:  # pyarrow's errors name no file: name the part being written
        raise OSError(err.errno, _strerror(err), str(path)) from None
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


def _strerror(err: OSError) -> str:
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


def remove_part(layout: Layout, k: int) -> None:
    for path in (layout.instance_part(k), layout.history_part(k)):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


# --- the resolved study on disk -------------------------------------------------------------


def read_study_file(root: Path) -> dict | None:
    """Contents of ``_study.json``, or None where there is none."""
    path = Path(root) / STUDY_FILE
    if not path.exists():
        return None
    if not path.is_file():
        raise DatasetError(f"{path} is not a file: remove it, or use --overwrite to start over")
    try:
        content = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise DatasetError(
            f"{path} is unreadable ({err}): use --overwrite to start the dataset over"
        ) from None
    missing = [k for k in STUDY_KEYS if not isinstance(content, dict) or k not in content]
    if missing or not _study_record_ok(content):
        what = f"lacks {', '.join(missing)}" if missing else "holds wrong types"
        raise DatasetError(
            f"{path} is not a gearsweep study record ({what}; it holds "
            f"{type(content).__name__}): use --overwrite to start the dataset over"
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


def _study_record_ok(c: dict) -> bool:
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
        names = {p.name for p in root.iterdir()}
        if names <= {LOCKS, TMP}:
            return "new"
        if names <= set(LAYOUT):  # a dataset that lost its _study.json
            if overwrite:
                return "replace"
            raise DatasetError(
                f"output '{root}' holds dataset files but no {STUDY_FILE} (damaged): use "
                "--overwrite to start it over, or another --output"
            )
        raise DatasetError(
            f"output '{root}' is a non-empty directory without {STUDY_FILE}, "
            "not a gearsweep dataset: choose another --output"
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


def clear(root: Path) -> None:
    """Remove a dataset's contents (not its locks)."""
    for name in (INSTANCES, HISTORIES, TMP, STUDY_FILE):
        path = Path(root) / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()


# --- files that are not parts of the study ----------------------------------------------------


def strays(root: Path, n_parts: int) -> list[Path]:
    """Everything in a dataset that is not part of its layout: files and folders beside the
    layout's entries, layout entries of the wrong type, and in ``instances/`` and
    ``_histories/`` anything but the part files of parts 0 .. ``n_parts`` - 1 (copies, junk,
    parts of another partition). pandas, pyarrow and duckdb would read these; gearsweep's own
    readers never do. ``.tmp``, ``.locks`` and ``.stray`` are not looked into."""
    root = Path(root)
    layout = Layout(root, n_parts)
    wanted = {
        INSTANCES: {layout.instance_part(k).name for k in range(n_parts)},
        HISTORIES: {layout.history_part(k).name for k in range(n_parts)},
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


# --- readers: exactly the verified parts -----------------------------------------------------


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
        return _concat([c.table for c in self.parts])

    def histories(self) -> pa.Table | None:
        """The history table of the complete parts, or None where none has histories."""
        tables = [c.history for c in self.parts if c.history is not None]
        return _concat(tables) if tables else None


def _concat(tables: list[pa.Table]) -> pa.Table:
    first = tables[0].schema.metadata
    return pa.concat_tables(
        [t.replace_schema_metadata(None) for t in tables]
    ).replace_schema_metadata(first)


def read_verified(root: Path, content: dict) -> Verified:
    """Read every part of a dataset back with its checks (row count, range, hash, checksums)
    and keep the complete ones: what every gearsweep reader reads. Strays are listed, never
    read."""
    root = Path(root)
    n_parts = content["n_parts"]
    layout = Layout(root, n_parts)
    hist = np.asarray(content["history_instances"], dtype=np.int64)
    got = Verified(content, [], [], [], strays(root, n_parts))
    for k, ids in enumerate(partition(content)):
        check = check_part(layout, k, ids, content["hash"], hist, keep=True)
        if check.state == "complete":
            got.parts.append(check)
        elif check.state == "broken":
            got.broken.append(check)
        else:
            got.missing.append(k)
    return got


def readable(root: Path, content: dict) -> Verified:
    """:func:`read_verified`, refusing a dataset with a broken part or no complete part."""
    got = read_verified(root, content)
    if got.broken:
        c = got.broken[0]
        path = Layout(Path(root), content["n_parts"]).instance_part(c.index)
        raise DatasetError(
            f"dataset '{root}': part {c.index} ({path}) is broken ({c.reason}): run "
            "`gearsweep run STUDY.toml` again to redo it"
        )
    if not got.parts:
        raise DatasetError(f"dataset '{root}' has no complete parts yet: run the study first")
    return got


def write_study_file(root: Path, content: dict) -> None:
    """Create ``_study.json`` atomically, or check that the existing one matches."""
    root = Path(root)
    path = root / STUDY_FILE
    tmp_dir = root / TMP
    tmp_dir.mkdir(parents=True, exist_ok=True)
    tmp = tmp_dir / f"{STUDY_FILE}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    tmp.write_text(json.dumps(content, indent=2, sort_keys=False) + "\n", encoding="utf-8")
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
            fh.write(json.dumps(content, indent=2, sort_keys=False) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, root / STUDY_FILE)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


# --- locks -----------------------------------------------------------------------------------


@dataclass
class RunLock:
    """An exclusive ``flock`` on ``.locks/<run>.lock``; released when the process ends."""

    path: Path
    fd: int | None = None
    info: dict = field(default_factory=dict)

    @property
    def token(self) -> str:
        """A random id of this holding of the lock (Dask workers check it before writing)."""
        return self.info.get("token", "")

    def mark_stopping(self) -> None:
        """Record in the lock file that this run stops: its Dask tasks then write nothing."""
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, 0)
                os.pwrite(self.fd, json.dumps({**self.info, "stopping": True}).encode(), 0)

    def release(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _try_flock(fd: int, kind: int) -> bool:
    for _ in range(5):
        try:
            fcntl.flock(fd, kind | fcntl.LOCK_NB)
            return True
        except OSError as err:
            if err.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            time.sleep(0.05)
    return False


def _holder(path: Path) -> str:
    try:
        info = json.loads(path.read_text())
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(info["started"]))
        return f"pid {info['pid']} on {info['host']}, since {since}"
    except (OSError, ValueError, KeyError):
        return "unknown process"


def running(root: Path) -> dict[str, str]:
    """Runs holding a lock on ``root`` now: run name -> who."""
    out = {}
    lock_dir = Path(root) / LOCKS
    if not lock_dir.is_dir():
        return out
    for path in sorted(lock_dir.glob("*.lock")):
        fd = os.open(path, os.O_RDONLY)
        try:
            if not _try_flock(fd, fcntl.LOCK_SH):
                out[path.stem] = _holder(path)
        finally:
            os.close(fd)
    return out


def lock_live(root: str | Path, run: str, token: str) -> bool:
    """Whether the lock of ``run`` on ``root`` is still held by the holding ``token`` and not
    stopping: a Dask task asks between segments and before it writes a part, so no part is
    written after its client stopped or released the lock."""
    path = Path(root) / LOCKS / f"{run}.lock"
    try:
        info = json.loads(path.read_text())
        fd = os.open(path, os.O_RDONLY)
    except (OSError, ValueError):
        return False
    try:
        if not isinstance(info, dict) or info.get("token") != token or info.get("stopping"):
            return False
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)  # succeeds only where nobody holds it
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    except OSError as err:
        return err.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK)
    finally:
        os.close(fd)


def acquire(root: Path, run: str, conflicts) -> RunLock:
    """Lock ``run`` on ``root``; refuse where it or a conflicting run is running.

    ``conflicts(other_run_name) -> bool`` says whether another run overlaps this one.
    """
    lock_dir = Path(root) / LOCKS
    lock_dir.mkdir(parents=True, exist_ok=True)
    path = lock_dir / f"{run}.lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    if not _try_flock(fd, fcntl.LOCK_EX):
        who = _holder(path)
        os.close(fd)
        raise DatasetError(
            f"another gearsweep run ({who}) is writing {run} of '{root}': wait "
            "for it to finish (`gearsweep status` shows progress)"
        )
    info = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": time.time(),
        "run": run,
        "token": uuid.uuid4().hex,
    }
    os.ftruncate(fd, 0)
    os.write(fd, json.dumps(info).encode())
    lock = RunLock(path, fd, info)
    for other, who in running(root).items():
        if other != run and conflicts(other):
            lock.release()
            raise DatasetError(
                f"another gearsweep run ({who}) is writing {other} of '{root}', "
                f"which overlaps {run}: wait for it to finish"
            )
    return lock
