"""Reading datasets for the report: the instance table, histories, study file, units and
versions of one dataset, and where the report looks for the datasets it compares with (the
paper cases, the amplitude-convention study, the default study)."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from gearsweep.errors import InputError
from gearsweep.study.dataset import layout, record, schema, verify


@dataclass
class Data:
    """A dataset read back for the report."""

    root: Path
    content: dict
    frame: pd.DataFrame
    hist: pd.DataFrame | None
    units: dict[str, str]
    versions: dict
    device: str
    grid_axes: list[str] = field(default_factory=list)
    drawn_axes: list[str] = field(default_factory=list)
    #: Every column of the dataset with its Arrow type (also those a projected read left out).
    schema: pa.Schema | None = None

    def empty(self) -> pd.DataFrame:
        """A frame of every column of the dataset (also those a projected read left out) with
        its dtypes as read, and no rows: for checking names against the whole dataset."""
        if self.schema is None:
            return self.frame.iloc[:0]
        return self.schema.empty_table().to_pandas()

    def numeric_columns(self) -> list[str]:
        """The dataset's integer and floating-point columns (read or not), in stored order;
        those of ``frame`` where there is no ``schema`` (a frame built by hand)."""
        if self.schema is None:
            f = self.frame
            return [
                c
                for c in f.columns
                if pd.api.types.is_numeric_dtype(f[c]) and not pd.api.types.is_bool_dtype(f[c])
            ]
        return [
            f.name
            for f in self.schema
            if pa.types.is_integer(f.type) or pa.types.is_floating(f.type)
        ]

    @property
    def name(self) -> str:
        return self.content["study"]["name"]

    @property
    def study(self) -> dict:
        return self.content["study"]

    @property
    def model(self) -> dict:
        return self.study.get("resolved_model", {})

    @property
    def n(self) -> int:
        return len(self.frame)

    def setting(self, name: str):
        """A fixed setting from the resolved study, or the single value of a swept column."""
        if name in self.model:
            return self.model[name]
        for col in (name, f"{name}_pinion"):
            if col in self.frame and self.frame[col].nunique() == 1:
                return self.frame[col].iloc[0]
        return None

    def mesh_frequency(self, inst: int) -> float:
        row = self.frame.loc[self.frame["instance"] == inst]
        return float(row["mesh_frequency"].iloc[0])

    def settle_periods(self, inst: int) -> int | None:
        """The warm-up [mesh periods] instance ``inst`` took (None: the dataset predates the
        ``settle_periods`` column)."""
        if "settle_periods" not in self.frame:
            return None
        row = self.frame.loc[self.frame["instance"] == inst]
        return int(row["settle_periods"].iloc[0])

    def ramp(self) -> float:
        """The start-up ramp time (0 without one)."""
        r = self.setting("ramp_time")
        try:
            return float(r or 0.0)
        except (TypeError, ValueError):
            return 0.0

    def periods(self) -> tuple[int, int, int] | None:
        """(warm-up, recorded, start-up) mesh periods of the windows, or None where the study
        does not give them as single integers (e.g. swept)."""
        try:
            return (
                int(self.setting("warmup_periods")),
                int(self.setting("record_periods")),
                int(self.setting("startup_periods") or 0),
            )
        except (TypeError, ValueError):
            return None

    def convention(self) -> str:
        """The W-M amplitude convention(s) of the dataset."""
        return str(
            self.setting("wm_amplitude") or ", ".join(sorted(self.frame["wm_amplitude"].unique()))
        )


def _column(schema: pa.Schema, name: str) -> str:
    return name if name in schema.names else f"{name}_requested"


def _histories(got: verify.Verified) -> pd.DataFrame | None:
    table = got.histories()
    if table is None:
        return None
    return table.to_pandas().sort_values(["instance", "sample"]).reset_index(drop=True)


def open_record(path: str | Path) -> tuple[Path, dict]:
    """The folder and the record (``_study.json``, checked) of the dataset ``path``; refused
    (:class:`InputError`) where ``path`` is not a dataset folder."""
    if not isinstance(path, str | os.PathLike):
        raise InputError(f"dataset = {path!r} is not a path: give the dataset folder")
    root = Path(path)
    if not root.is_dir():
        raise InputError(f"dataset '{root}' does not exist (run `gearsweep run STUDY.toml` first)")
    content = record.read_study_file(root)
    if content is None:
        raise InputError(f"'{root}' is not a gearsweep dataset (no {layout.STUDY_FILE})")
    return root, content


def load(path: str | Path, *, columns: Collection[str] | None = None) -> Data:
    """Read a dataset (instance table, histories, study file, units, versions): exactly its
    verified parts (:func:`gearsweep.study.dataset.verify.readable`); refused where a part is
    broken. ``columns``: read only these of the instance table (each part is checked whole,
    then projected, so memory holds one whole part and the projected columns; names the
    dataset lacks are skipped; None: every column). ``Data.schema`` lists every column."""
    root, content = open_record(path)
    study = content["study"]
    swept = [*study.get("grid", {}), *study.get("random", {})]
    wanted = None
    if columns is not None:  # the ids and the swept axes are always read
        wanted = {"instance", "cell", "replicate", *columns}
        wanted |= {*swept, *(f"{s}_requested" for s in swept)}
    got = verify.readable(root, content, columns=wanted)
    full = _schema(root, got)
    table = got.table()
    hist = _histories(got)
    del got  # the parts' tables: to_pandas below frees the table's buffers as it goes
    units = {fld.name: schema.field_units(fld) for fld in table.schema}
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    # consolidated blocks (split_blocks gave one block per column: pandas then warned "highly
    # fragmented" on every added column of a full read; measured at 10^5 instances, peak RSS
    # 594 MiB against 633 MiB for all 183 columns, 378 against 404 MiB for the report's 29)
    frame = table.to_pandas(self_destruct=True)
    del table
    if not frame["instance"].is_monotonic_increasing:  # parts are stored in instance order
        frame = frame.sort_values("instance").reset_index(drop=True)
    try:
        versions = json.loads(meta.get("gearsweep.versions", "{}"))
    except ValueError:
        versions = {}
    grid = [_column(full, g) for g in study.get("grid", {})]
    drawn = [_column(full, r) for r in study.get("random", {})]
    return Data(
        root,
        content,
        frame,
        hist,
        units,
        versions,
        meta.get("gearsweep.device", ""),
        [g for g in grid if g in frame],
        [r for r in drawn if r in frame],
        full,
    )


def _schema(root: Path, got: verify.Verified) -> pa.Schema:
    """Every column of the dataset (the parts' footers, unified; a refined dataset's later
    parts may add columns)."""
    lay = layout.Layout(root, got.content["n_parts"])
    schemas = [pq.read_schema(lay.instance_part(c.index)) for c in got.parts]
    return pa.unify_schemas([s.remove_metadata() for s in schemas])


# --- the other datasets of a report ------------------------------------------------------------


def _is_dataset(path: Path) -> bool:
    return (path / layout.STUDY_FILE).exists()


def find_paper(data: Data, paper_arg: str | None) -> dict[int, Data]:
    """The paper-case datasets: from ``--paper A,B,C`` or next to a paper-case dataset
    (``paper_case1..3`` in the same parent directory)."""
    if paper_arg:
        paths = [p.strip() for p in paper_arg.split(",")]
        if len(paths) != 3 or not all(paths):
            raise InputError(
                f"--paper {paper_arg!r}: give three datasets, case 1,2,3 "
                "(e.g. data/paper_case1,data/paper_case2,data/paper_case3)"
            )
        return {
            c: (data if Path(p).resolve() == data.root.resolve() else load(p))
            for c, p in zip((1, 2, 3), paths, strict=True)
        }
    m = re.fullmatch(r"paper_case([123])", data.name)
    if not m:
        return {}
    out = {}
    for c in (1, 2, 3):
        if c == int(m.group(1)):
            out[c] = data
            continue
        sib = data.root.parent / f"paper_case{c}"
        if _is_dataset(sib):
            out[c] = load(sib)
    return out


def find_conventions(cases: dict[int, Data], conventions_arg: str | None) -> Data | None:
    """The amplitude-convention dataset: ``--conventions DIR`` or ``paper_conventions`` next
    to the first paper dataset; None where there is none."""
    if conventions_arg:
        path = Path(conventions_arg)
    else:
        first = next(iter(cases.values()))
        path = first.root.parent / "paper_conventions"
    return load(path) if _is_dataset(path) else None


def find_steady(first: Data) -> Data | None:
    """The default study next to the paper datasets (the steady-state check), if any."""
    steady = first.root.parent / "default"
    return load(steady) if _is_dataset(steady) else None
