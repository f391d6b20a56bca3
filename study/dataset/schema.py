"""The dataset's schema: formats, identifier and derived columns with units, and the
Arrow tables of instances and histories (units in the field metadata, key ``units``; datasets
written before used ``unit``, still read by :func:`field_units`)."""

from __future__ import annotations

import hashlib

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from gearsweep.kernels.outputs import HISTORY, HISTORY_CHANNELS, STATISTICS
from gearsweep.study.dataset.layout import cell_replicate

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
    # a continuation step's final state, the next step's start (study/run/continuation.py)
    **{f"end_q{i}": ("m or rad", f"coordinate q[{i}] at the end of the step") for i in range(6)},
    **{f"end_v{i}": ("m/s or rad/s", f"rate v[{i}] at the end of the step") for i in range(6)},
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


#: Field-metadata key of a column's unit (the CF / xarray / pandas-attrs spelling) ...
UNITS_KEY = "units"
#: ... and the key the datasets written before used (still read).
OLD_UNITS_KEY = "unit"


def field_units(fld: pa.Field) -> str:
    """The unit of a column from its field metadata (``units``, or the older ``unit``)."""
    meta = fld.metadata or {}
    return meta.get(UNITS_KEY.encode(), meta.get(OLD_UNITS_KEY.encode(), b"")).decode()


def _field(name: str, typ: pa.DataType, unit: str, doc: str) -> pa.Field:
    return pa.field(name, typ, nullable=False, metadata={UNITS_KEY: unit, "description": doc})


def _constant(value: object, n: int) -> pa.Array:
    """``n`` copies of one value (Parquet stores such a column dictionary/RLE encoded: a few
    bytes per part)."""
    if isinstance(value, (bool, np.bool_)):
        return pa.array(np.full(n, bool(value)))
    if isinstance(value, str):
        return pa.array([value] * n, pa.string())
    return pa.array(np.full(n, value))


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


#: The description prefix of a fixed-setting column (one value in every row of a part).
FIXED_SETTING = "fixed setting: "


def with_statistics(table: pa.Table) -> list[str]:
    """The columns whose Parquet min/max statistics a part keeps: all but the constant
    fixed-setting columns (their statistics would only repeat the one value, about 5 KB per
    part on the default study; docs/schema.md)."""
    fixed = FIXED_SETTING.encode()
    return [
        f.name
        for f in table.schema
        if not (f.metadata or {}).get(b"description", b"").startswith(fixed)
    ]


def instance_table(
    ids: tuple[np.ndarray, np.ndarray, np.ndarray],
    params: dict[str, np.ndarray],
    stats: dict[str, np.ndarray],
    derived: dict[str, np.ndarray],
    param_units: dict[str, tuple[str, str]],
    poincare_dte: np.ndarray | None = None,
    *,
    settings: dict[str, tuple[object, str, str]] | None = None,
    classes: dict[str, tuple[np.ndarray, str, str]] | None = None,
) -> pa.Table:
    """The instance table of a part: ids, parameters, the study's fixed ``settings`` as
    constant columns ((value, unit, meaning) per column), statistics, the map ``classes``
    ((bool per instance, unit, meaning)), derived quantities and (``poincare_dte`` [N, K],
    optional) the Poincare-section DTE samples as a list column."""
    arrays, fields = [], []
    n = len(ids[0])
    for (name, (unit, doc)), values in zip(ID_COLUMNS.items(), ids, strict=True):
        arrays.append(pa.array(values, pa.int64()))
        fields.append(_field(name, pa.int64(), unit, doc))
    classes = classes or {}
    taken = set(stats) | set(derived) | set(ID_COLUMNS) | set(classes)
    for name, values in params.items():
        arr, typ = _arrow(np.asarray(values))
        unit, doc = param_units[name]
        arrays.append(arr)
        fields.append(_field(param_column(name, taken), typ, unit, doc))
    taken |= {param_column(name, taken) for name in params}
    for name, (value, unit, doc) in (settings or {}).items():
        arr = _constant(value, n)
        arrays.append(arr)
        fields.append(_field(param_column(name, taken), arr.type, unit, f"{FIXED_SETTING}{doc}"))
    for name, values in stats.items():
        arr, typ = _arrow(np.asarray(values))
        unit, doc = stat_unit(name)
        arrays.append(arr)
        fields.append(_field(name, typ, unit, doc))
    for name, (values, unit, doc) in classes.items():
        arrays.append(pa.array(np.asarray(values, dtype=bool)))
        fields.append(_field(name, pa.bool_(), unit, doc))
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
