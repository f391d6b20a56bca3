"""Labelled views of a dataset: the instance table with units and ordered categoricals
(pandas), and the study as an N-d labelled array (xarray) with the grid axes and the
replicate as dimensions (written to netCDF part by part by
:func:`gearsweep.study.dataset.netcdf.export_netcdf`).

Both read the same parts as the report (:func:`gearsweep.study.dataset.read.load`).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from gearsweep.errors import InputError
from gearsweep.kernels.outputs import STATISTICS
from gearsweep.kernels.regime import IMPACT_CLASSES, REGIMES
from gearsweep.study.dataset import layout as dataset_layout
from gearsweep.study.dataset.read import load

#: Ordered categories of the label columns.
#: The labels of the categorical columns, in order: the kernel's regimes, then the labels the
#: engine gives on top (``unsettled``: adaptive settling did not settle; ``invalid-reading``:
#: a runaway of an invalid reading); a value outside these would read as missing.
CATEGORIES = {
    "regime": [*REGIMES, "unsettled", "invalid-reading"],
    "impact_class": [*IMPACT_CLASSES, "diverged", "invalid-reading"],
}


def descriptions(root: Path, columns: Iterable[str]) -> dict[str, str]:
    """Column descriptions from the Parquet field metadata (the same in every part)."""
    import pyarrow.parquet as pq

    parts = sorted((root / dataset_layout.INSTANCES).glob("part-*.parquet"))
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
    frame.attrs["descriptions"] = descriptions(data.root, frame.columns)
    frame.attrs["study"] = data.study["name"]
    return frame


#: The layouts of :func:`open_dataset`.
LAYOUTS = ("padded", "stacked")


def open_dataset(path: str | Path, *, layout: str = "padded"):
    """The dataset as an ``xarray.Dataset`` (``frame.set_index(...).to_xarray()`` of its
    instance table); every statistic, derived value and drawn parameter is a variable with
    ``units`` and ``description`` attributes, the Poincaré points add a ``strobe`` dimension.

    ``layout = "padded"`` (default): dimensions are the grid axes (in the study's order, with
    their values as coordinates) and ``replicate``; instances not (yet) computed, and the
    missing replicates of the smaller cells of a refined dataset, are NaN (empty strings for
    labels, instance -1); ``attrs["n_planned"]`` is the array's size. ``layout = "stacked"``:
    one ``instance`` dimension (the computed instances, by id) with the grid axes, ``cell``
    and ``replicate`` as coordinates along it, no padding (for unequal replicate counts);
    ``attrs["n_planned"]`` counts the instances the study plans. ``attrs["n_instances"]``
    counts the computed ones. A grid axis named like a result column (only ``dt``) holds the
    requested values as its coordinate; the result (the step used, s) is the variable
    ``<name>_used`` (``dt_used``)."""
    if layout not in LAYOUTS:
        raise InputError(f"layout = {layout!r}: allowed {', '.join(map(repr, LAYOUTS))}")
    data = load(path)
    frame = data.frame
    study = data.study
    axes = {name: list(values) for name, values in study.get("grid", {}).items()}
    if data.content.get("chain"):  # a continuation: cell = step * grid cells + grid cell
        axes = {"step": list(range(int(data.content["chain"]["steps"]))), **axes}
    # the parameter column of such an axis is <name>_requested, <name> is the result
    used = {a: f"{a}_used" for a in axes if f"{a}_requested" in frame and a in frame}
    column = {v: k for k, v in used.items()} | {a: f"{a}_requested" for a in used}
    skip = {"instance", "cell", "replicate", "poincare_dte", *(a for a in axes if a not in used)}
    table = pd.DataFrame({used.get(c, c): _plain(frame[c]) for c in frame.columns if c not in skip})
    strobes = (
        np.stack(frame["poincare_dte"].to_numpy())
        if "poincare_dte" in frame and len(frame)
        else None
    )
    if layout == "stacked":
        ds = _stacked(frame, table, axes)
        n_planned = int(dataset_layout.cell_counts(data.content).sum())
    else:
        ds = _padded(frame, table, axes, int(study["replicates"]))
        n_planned = int(np.prod([ds.sizes[d] for d in (*axes, "replicate")]))
    if strobes is not None:
        ds["poincare_dte"] = _strobe_array(frame, strobes, axes, ds, layout)
    desc = descriptions(data.root, frame.columns)
    for name in ds.variables:
        col = column.get(name, name)
        ds[name].attrs["units"] = data.units.get(col, "") or "-"
        ds[name].attrs["description"] = desc.get(col) or stat_doc(col)
    ds.attrs.update(
        study=study["name"],
        description=study.get("description", ""),
        n_instances=len(frame),
        n_planned=n_planned,
    )
    return ds


def _plain(values: pd.Series) -> pd.Series:
    """A column as the labelled array holds it: labels as strings, numbers as float."""
    if values.dtype == object or isinstance(values.dtype, pd.StringDtype):
        return values.astype(str)
    return values.astype(float)


def _codes(frame: pd.DataFrame, axes: dict[str, list]) -> dict[str, np.ndarray]:
    """Each instance's level index on every grid axis (cells in C order over the axes)."""
    if not axes:
        return {}
    found = np.unravel_index(frame["cell"].to_numpy(), [len(v) for v in axes.values()])
    return dict(zip(axes, found, strict=True))


def _padded(frame: pd.DataFrame, table: pd.DataFrame, axes: dict[str, list], replicates: int):
    """Grid axes x replicate (the study's ``replicates``, or the most a refined cell holds),
    the cells' missing replicates padded."""
    reps = max(replicates, int(frame["replicate"].max()) + 1 if len(frame) else 0)
    index = _index(frame, axes)
    work = table.assign(**index, instance=frame["instance"].to_numpy())
    ds = work.set_index(list(index)).to_xarray().reindex(_full(axes, reps))
    for name in table.columns:
        if not pd.api.types.is_numeric_dtype(table[name]):  # labels: '' where missing
            ds[name] = ds[name].fillna("").astype(object)
    ds["instance"] = ds["instance"].fillna(-1).astype(np.int64)
    return ds.assign_coords({a: v for a, v in axes.items()})


def _index(frame: pd.DataFrame, axes: dict[str, list]) -> dict[str, np.ndarray]:
    """The padded layout's index of every instance: its grid level codes and replicate."""
    return {**_codes(frame, axes), "replicate": frame["replicate"].to_numpy()}


def _full(axes: dict[str, list], reps: int) -> dict[str, np.ndarray]:
    """Every level code of the padded layout's dimensions."""
    return {**{a: np.arange(len(v)) for a, v in axes.items()}, "replicate": np.arange(reps)}


def _strobe_array(frame: pd.DataFrame, strobes: np.ndarray, axes: dict[str, list], ds, layout):
    """The Poincaré points [m] of every instance, a ``strobe`` dimension after the others."""
    wide = pd.DataFrame(strobes)
    if layout == "stacked":
        wide.index = pd.Index(frame["instance"].to_numpy(np.int64), name="instance")
    else:
        index = _index(frame, axes)
        wide.index = pd.MultiIndex.from_arrays(list(index.values()), names=list(index))
    long = wide.rename_axis(columns="strobe").stack(future_stack=True)
    arr = long.to_xarray()
    if layout != "stacked":
        arr = arr.reindex(_full(axes, ds.sizes["replicate"])).assign_coords(axes)
    return arr.drop_vars("strobe")


def _stacked(frame: pd.DataFrame, table: pd.DataFrame, axes: dict[str, list]):
    """One ``instance`` dimension, the grid values, cell and replicate as coordinates."""
    values = {
        a: np.asarray(v, dtype=object if isinstance(v[0], str) else None)[frame_codes]
        for (a, v), frame_codes in zip(axes.items(), _codes(frame, axes).values(), strict=True)
    }
    coords = {
        **values,
        "cell": frame["cell"].to_numpy(np.int64),
        "replicate": frame["replicate"].to_numpy(np.int64),
    }
    work = table.assign(instance=frame["instance"].to_numpy(np.int64), **coords)
    return work.set_index("instance").to_xarray().set_coords(list(coords))


def stat_doc(name: str) -> str:
    """The kernel's description of the statistic ``name`` without its unit ('' if none)."""
    text = STATISTICS.get(name, "")
    return text.partition("] ")[2] if text.startswith("[") else text
