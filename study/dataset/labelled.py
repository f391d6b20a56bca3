"""Labelled views of a dataset: the instance table with units and ordered categoricals
(pandas), and the study as an N-d labelled array (xarray) with the grid axes and the
replicate as dimensions, for netCDF export.

Both read the same parts as the report (:func:`gearsweep.study.dataset.read.load`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.kernels.outputs import STATISTICS
from gearsweep.kernels.regime import IMPACT_CLASSES, REGIMES
from gearsweep.study.dataset import layout
from gearsweep.study.dataset.read import load

#: Ordered categories of the label columns.
#: The labels of the categorical columns, in order: the kernel's regimes, then the labels the
#: engine gives on top (``unsettled``: adaptive settling did not settle; ``invalid-reading``:
#: a runaway of an invalid reading); a value outside these would read as missing.
CATEGORIES = {
    "regime": [*REGIMES, "unsettled", "invalid-reading"],
    "impact_class": [*IMPACT_CLASSES, "diverged", "invalid-reading"],
}


def _descriptions(root: Path, columns) -> dict[str, str]:
    """Column descriptions from the Parquet field metadata (the same in every part)."""
    import pyarrow.parquet as pq

    parts = sorted((root / layout.INSTANCES).glob("part-*.parquet"))
    schema = pq.read_schema(parts[0]) if parts else None
    out = {}
    for name in columns:
        meta = (schema.field(name).metadata or {}) if schema and name in schema.names else {}
        out[name] = meta.get(b"description", b"").decode()
    return out


def open_table(path: str | Path) -> pd.DataFrame:
    """The instance table of a dataset: one row per instance, sorted by instance id;
    ``regime`` and ``impact_class`` as ordered categoricals; ``frame.attrs["units"]`` and
    ``frame.attrs["descriptions"]`` per column. Raises the project's error types when
    ``path`` is not a readable dataset."""

    data = load(path)
    frame = data.frame.copy()
    for name, cats in CATEGORIES.items():
        if name in frame:
            frame[name] = pd.Categorical(frame[name], categories=cats, ordered=True)
    frame.attrs["units"] = dict(data.units)
    frame.attrs["descriptions"] = _descriptions(data.root, frame.columns)
    frame.attrs["study"] = data.study["name"]
    return frame


def open_dataset(path: str | Path):
    """The dataset as an ``xarray.Dataset``: dimensions are the grid axes (in the study's
    order, with their values as coordinates) and ``replicate``; every statistic, derived value
    and drawn parameter is a variable with ``units`` and ``description`` attributes; the
    Poincaré points add a ``strobe`` dimension. Instances not (yet) computed are NaN (empty
    strings for labels); ``attrs["n_instances"]`` counts the computed ones. A grid axis named
    like a result column (only ``dt``) holds the requested values as its coordinate; the
    result (the step used, s) is the variable ``<name>_used`` (``dt_used``)."""
    import xarray as xr

    data = load(path)
    frame = data.frame
    study = data.study
    axes = {name: list(values) for name, values in study.get("grid", {}).items()}
    if data.content.get("chain"):  # a continuation: cell = step * grid cells + grid cell
        axes = {"step": list(range(int(data.content["chain"]["steps"]))), **axes}
    # a refined dataset: the cells hold different counts, the dimension the largest
    reps = max(int(study["replicates"]), int(frame["replicate"].max()) + 1 if len(frame) else 0)
    shape = (*(len(v) for v in axes.values()), reps)
    dims = (*axes, "replicate")
    cells = np.unravel_index(frame["cell"].to_numpy(), shape[:-1]) if axes else ()
    where = (*cells, frame["replicate"].to_numpy())
    desc = _descriptions(data.root, frame.columns)
    # the parameter column of such an axis is <name>_requested, <name> is the result
    used = {a: f"{a}_used" for a in axes if f"{a}_requested" in frame and a in frame}
    skip = {"instance", "cell", "replicate", *(a for a in axes if a not in used)}
    column = {v: k for k, v in used.items()} | {a: f"{a}_requested" for a in used}
    variables = {}
    for col in frame.columns:
        if col in skip:
            continue
        name = used.get(col, col)
        values = frame[col]
        if name == "poincare_dte":
            stacked = np.stack(values.to_numpy())
            arr = np.full((*shape, stacked.shape[1]), np.nan)
            arr[where] = stacked
            variables[name] = ((*dims, "strobe"), arr)
        elif values.dtype == object or isinstance(values.dtype, pd.StringDtype):
            arr = np.full(shape, "", dtype=object)
            arr[where] = values.astype(str).to_numpy()
            variables[name] = (dims, arr)
        else:
            arr = np.full(shape, np.nan)
            arr[where] = values.to_numpy(dtype=float)
            variables[name] = (dims, arr)
    coords = {name: values for name, values in axes.items()}
    coords["replicate"] = np.arange(reps)
    instance = np.full(shape, -1, dtype=np.int64)
    instance[where] = frame["instance"].to_numpy()
    variables["instance"] = (dims, instance)
    ds = xr.Dataset(variables, coords=coords)
    for name in ds.variables:
        col = column.get(name, name)
        ds[name].attrs["units"] = data.units.get(col, "") or "-"
        ds[name].attrs["description"] = desc.get(col) or _stat_doc(col)
    ds.attrs.update(
        study=study["name"],
        description=study.get("description", ""),
        n_instances=len(frame),
        n_planned=int(np.prod(shape)),
    )
    return ds


def _stat_doc(name: str) -> str:
    text = STATISTICS.get(name, "")
    return text.partition("] ")[2] if text.startswith("[") else text


def export_netcdf(path: str | Path, out: str | Path) -> Path:
    """Write :func:`open_dataset` of ``path`` to the netCDF-4 file ``out`` (h5netcdf).

    The file is built in memory (about the dataset's size once more), then written under a
    temporary name beside ``out`` and renamed: HDF5 never writes to the disk itself, so a full
    disk is one ``OSError`` (HDF5's own failing writes printed dozens of tracebacks and
    crashed the process) and no partial file is left."""
    image = open_dataset(path).to_netcdf(engine="h5netcdf")
    out = Path(out)
    tmp = out.with_name(f".{out.name}.tmp")  # a killed export's is overwritten by the next
    try:
        with open(tmp, "wb") as fh:
            fh.write(image)
            fh.flush()
            os.fsync(fh.fileno())
        tmp.replace(out)
    except BaseException as err:  # a full disk, Ctrl-C: no partial file is left
        tmp.unlink(missing_ok=True)
        if isinstance(err, OSError) and err.filename is None:  # a failed write names no file
            raise OSError(err.errno, err.strerror or str(err), str(out)) from None
        raise
    return out
