"""``gearsweep export --netcdf``: the labelled array of
:func:`gearsweep.study.dataset.labelled.open_dataset` written to a netCDF-4 file part by part.

Each verified part (:func:`gearsweep.study.dataset.verify.verified_parts`) is read, its rows
are sorted into the array's order and every variable is written as rectangular HDF5
hyperslabs of at most :data:`BLOCK_BYTES` each; then the part is dropped. Memory holds one
part, one block and HDF5's chunk caches (:data:`CHUNK_BYTES` per variable), never the whole
table or file.
Padded variables are stored in chunks that the rows of one part fill (:func:`chunks`); rows
that arrive after their chunk was written (a refined dataset's later rounds, a part that ends
inside a chunk) are merged by HDF5, which reads the chunk back. Where no row is written the
variables read their fill values: NaN, '' for labels, -1 for ``instance``.
``xarray.open_dataset`` of the file is identical to ``open_dataset`` of the dataset.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import h5netcdf
import h5py
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from gearsweep.errors import DatasetError, InputError
from gearsweep.study.dataset import labelled, read, schema, verify
from gearsweep.study.dataset import layout as dataset_layout

#: Largest HDF5 write of one variable [bytes]: a part's rows go out in blocks of at most this.
BLOCK_BYTES = 8 << 20

#: Largest HDF5 chunk of a padded-layout variable [bytes], and HDF5's chunk cache per variable
#: (HDF5 2 keeps 8 MiB per variable by default: 1.5 GB for a study's ~190), so the chunk that
#: two parts fill in turn stays in memory between them.
CHUNK_BYTES = 512 << 10

#: The file type of the label variables: variable-length UTF-8 strings (as xarray writes).
STRING = h5py.string_dtype()

#: A variable's values of a part's rows (in table order) from the part's table.
Getter = Callable[[pa.Table], np.ndarray]

#: A rectangular hyperslab (start, count) and the sorted rows first .. end - 1 it holds.
Block = tuple[tuple[int, ...], tuple[int, ...], int, int]


def export_netcdf(path: str | Path, out: str | Path, *, layout: str = "padded") -> Path:
    """Write :func:`gearsweep.study.dataset.labelled.open_dataset` of ``path`` (``layout``
    ``"padded"`` or ``"stacked"``) to the netCDF-4 file ``out``, part by part.

    Refused like every reader where a part is broken or none is complete. The file is written
    under a temporary name beside ``out`` and renamed: on a full disk (one ``OSError`` naming
    ``out``; HDF5 never sees the failed write, see :class:`Sink`) or Ctrl-C no partial file is
    left."""
    if layout not in labelled.LAYOUTS:
        raise InputError(f"layout = {layout!r}: allowed {', '.join(map(repr, labelled.LAYOUTS))}")
    plan = Plan.of(path, layout)
    out = Path(out)
    tmp = out.with_name(f".{out.name}.tmp")  # a killed export's is overwritten by the next
    try:
        with open(tmp, "w+b", buffering=0) as fh:
            sink = Sink(fh.fileno())
            try:
                _write(plan, sink)
                sink.check()
                os.fsync(fh.fileno())
            finally:
                sink.stop()  # an HDF5 close cut short by Ctrl-C never writes to the fd again
        tmp.replace(out)
    except BaseException as err:  # a full disk, Ctrl-C: no partial file is left
        tmp.unlink(missing_ok=True)
        if isinstance(err, OSError) and err.filename is None:  # a failed write names no file
            raise OSError(err.errno, err.strerror or str(err), str(out)) from None
        raise
    return out


class Sink:
    """The output file as HDF5's ``fileobj`` driver sees it, through calls that never fail:
    from the first error on (a full disk, Ctrl-C in a write; :meth:`stop`) the writes are kept
    in memory instead, reads see them, so HDF5 never meets a failure or a file that differs
    from what it wrote (on a full disk it printed dozens of tracebacks and crashed the
    process); :meth:`check` raises the error. Reads past the end are zeros, as with HDF5's
    own driver."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.pos = 0
        self.end = 0
        self.error: BaseException | None = None
        self.kept: list[tuple[int, bytes]] = []  # (offset, bytes) written after the error

    def seek(self, pos: int, whence: int = os.SEEK_SET) -> int:
        if whence == os.SEEK_END:
            pos += max(os.fstat(self.fd).st_size, self.end)
        elif whence == os.SEEK_CUR:
            pos += self.pos
        self.pos = pos
        return pos

    def tell(self) -> int:
        return self.pos

    def read(self, size: int = -1) -> bytes:
        data = b""
        for _ in range(2):  # once more after Ctrl-C: the signal ended the call
            try:
                data = os.pread(self.fd, size, self.pos)
                break
            except BaseException as err:  # kept for check()
                self.error = self.error or err
        buf = bytearray(data.ljust(size, b"\0"))
        for start, blob in self.kept:
            lo, hi = max(start, self.pos), min(start + len(blob), self.pos + size)
            if lo < hi:
                buf[lo - self.pos : hi - self.pos] = blob[lo - start : hi - start]
        self.pos += size
        return bytes(buf)

    def write(self, data: bytes) -> int:
        view = memoryview(data).cast("B")
        done = 0
        if self.error is None:
            try:
                while done < len(view):
                    done += os.pwrite(self.fd, view[done:], self.pos + done)
            except BaseException as err:  # kept for check()
                self.error = err
        if done < len(view):
            self.kept.append((self.pos + done, bytes(view[done:])))
        self.pos += len(view)
        self.end = max(self.end, self.pos)
        return len(view)

    def truncate(self, size: int | None = None) -> int:
        size = self.pos if size is None else size
        if self.error is None:
            try:
                os.ftruncate(self.fd, size)
            except BaseException as err:  # kept for check()
                self.error = err
        return size

    def flush(self) -> None:
        """Nothing to flush: every write went to the file (or, after an error, to memory)."""

    def stop(self) -> None:
        """Keep every later write in memory (an export given up: its file is removed)."""
        self.error = self.error or InterruptedError("export stopped")

    def check(self) -> None:
        """Raise the first error a call met."""
        if self.error is not None:
            raise self.error


@dataclass
class Plan:
    """What the file holds, from the record and the parts' footers (no rows read): the parts
    present, their instance ids, the columns and where they come from."""

    root: Path
    content: dict
    layout: str
    ids: dict[int, np.ndarray]  # part -> its instance ids, for the parts present
    table_schema: pa.Schema  # every column of the present parts (unified)
    absent: set[str]  # columns some present part lacks (null there)
    axes: dict[str, list]  # the array's grid axes and their values (a leading step)

    @classmethod
    def of(cls, path: str | Path, layout: str) -> Plan:
        """The plan of dataset ``path``; refused where it has no part yet."""
        root, content = read.open_record(path)
        lay = dataset_layout.Layout(root, content["n_parts"])
        ids = {
            k: got
            for k, got in enumerate(dataset_layout.partition(content))
            if lay.instance_part(k).exists()
        }
        if not ids:
            raise verify.refusal(root, content, None)
        schemas = []
        for k in ids:
            part = lay.instance_part(k)
            try:  # never a FIFO (it would block); an unreadable part is refused when read
                if part.is_file():
                    schemas.append(pq.read_schema(part).remove_metadata())
            except Exception:
                continue
        if not schemas:  # every part is unreadable: the first one is refused
            schemas = [pa.schema([])]
        unified = pa.unify_schemas(schemas)
        absent = {n for n in unified.names if any(n not in s.names for s in schemas)}
        study = content["study"]
        axes = {name: list(values) for name, values in study.get("grid", {}).items()}
        if content.get("chain"):  # a continuation: cell = step * grid cells + grid cell
            axes = {"step": list(range(int(content["chain"]["steps"]))), **axes}
        return cls(root, content, layout, ids, unified, absent, axes)

    @property
    def n_instances(self) -> int:
        return int(sum(len(v) for v in self.ids.values()))

    def replicates(self) -> int:
        """Length of the padded layout's replicate axis: the study's ``replicates``, or the
        most replicates a (refined) cell of the present parts holds."""
        reps = int(self.content["study"]["replicates"])
        if self.content.get("format") == dataset_layout.FORMAT_CELL_MAJOR:
            return reps  # instance = cell * replicates + replicate
        n_cells = int(self.content["n_cells"])
        top = max(int(v.max()) for v in self.ids.values() if len(v))
        return max(reps, top // n_cells + 1)

    def columns(self) -> tuple[list[tuple[str, str, bool]], dict[str, str]]:
        """The table's variables (name, column, is a label) as ``open_dataset`` names them,
        and the column each variable's units and description come from."""
        cols = self.table_schema.names
        axes = self.axes
        used = {a: f"{a}_used" for a in axes if f"{a}_requested" in cols and a in cols}
        column = {v: k for k, v in used.items()} | {a: f"{a}_requested" for a in used}
        grid = {a for a in axes if a not in used}  # coordinates, not variables
        skip = {"instance", "cell", "replicate", "poincare_dte", *grid}
        table = [(used.get(c, c), c, self._label(c)) for c in cols if c not in skip]
        return table, column

    def _label(self, name: str) -> bool:
        """Whether the whole table's column reads as strings (pandas object), as
        ``open_dataset`` sees it: strings, and booleans that some part lacks (None there)."""
        typ = self.table_schema.field(name).type
        if pa.types.is_string(typ) or pa.types.is_large_string(typ) or pa.types.is_null(typ):
            return True
        return pa.types.is_boolean(typ) and name in self.absent


def _write(plan: Plan, sink: Sink) -> None:
    """The netCDF file of ``plan`` into ``sink``: the variables, then every part's rows."""
    h5 = h5py.File(sink, "w", track_order=True, rdcc_nbytes=CHUNK_BYTES)
    nc = None
    try:
        nc = h5netcdf.File(h5, "w")
        writer = Writer(plan, nc, h5, sink)
        for check in verify.verified_parts(plan.root, plan.content, parts=list(plan.ids)):
            if check.state == "broken":
                raise verify.refusal(plan.root, plan.content, check)
            if check.state == "missing":
                raise DatasetError(
                    f"dataset '{plan.root}': part {check.index} was removed while it was "
                    "exported: export again"
                )
            table = check.table
            check.table = check.history = None  # the part is dropped once written
            writer.part(table)
            del table
        writer.finish()
        nc.close()
        sink.check()
    except BaseException:
        sink.stop()  # nothing more reaches the file: it is removed
        raise
    finally:
        if nc is not None:
            nc.close()  # before the HDF5 file it wraps (a no-op once closed)
        h5.close()


class Writer:
    """The variables of one netCDF file and the writes of each part's rows into them."""

    def __init__(self, plan: Plan, nc: h5netcdf.File, h5: h5py.File, sink: Sink) -> None:
        self.plan, self.nc, self.h5, self.sink = plan, nc, h5, sink
        self.written = 0
        self.strobes = 0  # Poincaré points per instance: set by the first part
        self.getters: dict[str, Getter] = {}
        self.datasets: dict[str, h5py.h5d.DatasetID] = {}
        content = plan.content
        table, self.column = plan.columns()
        self.units = {f.name: schema.field_units(f) for f in plan.table_schema}
        self.desc = labelled.descriptions(plan.root, plan.table_schema.names)
        self.grid = tuple(len(v) for v in plan.axes.values())
        if plan.layout == "stacked":
            self.dims: tuple[str, ...] = ("instance",)
            self.shape: tuple[int, ...] = (plan.n_instances,)
            self.order = np.sort(np.concatenate(list(plan.ids.values())))
            n_planned = int(dataset_layout.cell_counts(content).sum())
            self.coords = [*plan.axes, "cell", "replicate"]
        else:
            self.reps = plan.replicates()
            self.dims = (*plan.axes, "replicate")
            self.shape = (*self.grid, self.reps)
            n_planned = math.prod(self.shape)
            self.coords = []
        self.sizes = dict(zip(self.dims, self.shape, strict=True))
        for dim, size in self.sizes.items():
            nc.dimensions[dim] = size
        # coordinates first: h5netcdf re-attaches every variable to a later one's dimension
        if plan.layout == "stacked":
            self._stacked_coords()
        else:
            self._padded_coords()
        for name, col, label in table:
            self._create(name, self.dims, STRING if label else np.float64)
            convert = _labels if label else _numbers
            self.getters[name] = lambda t, c=col, f=convert: f(t, c)
        if plan.layout == "padded":
            self._create("instance", self.dims, np.int64, -1)
            self.getters["instance"] = _column("instance")
        study = content["study"]
        nc.attrs.update(
            study=study["name"],
            description=study.get("description", ""),
            n_instances=plan.n_instances,
            n_planned=n_planned,
        )

    # --- the variables ------------------------------------------------------------------------

    def _create(self, name: str, dims: tuple[str, ...], dtype: object, fill: object = None) -> None:
        """A netCDF variable with its units and description. Where no row is written it reads
        NaN (floats: ``_FillValue``, as xarray writes it), '' (labels: no fill value, an
        empty string would be stored once per element) or ``fill`` (an HDF5 fill value
        without ``_FillValue``: xarray would mask it). Padded data variables are chunked
        (:func:`chunks`), stacked ones written whole once (no fill pass)."""
        masked = np.dtype(dtype).kind == "f"
        if masked:
            fill = np.nan
        kwargs: dict[str, object] = {}
        if self.plan.layout == "stacked":
            if dtype != STRING:  # HDF5 refuses it for strings without a fill value
                kwargs["fill_time"] = "never"  # every element is written, once
        elif name not in dims:  # a padded data variable
            shape = tuple(self.sizes[d] for d in dims)
            size = 16 if dtype == STRING else 8  # a string is a 16-byte heap reference
            kwargs["chunks"] = chunks(shape, self._fill_order(dims), size)
        self.nc.create_variable(name, dims, dtype, fillvalue=fill, **kwargs)
        dset = self.h5[name]  # its attributes through h5py: as h5netcdf writes them, faster
        if fill is not None and not masked:
            del dset.attrs["_FillValue"]
        col = self.column.get(name, name)
        dset.attrs["units"] = self.units.get(col, "") or "-"
        dset.attrs["description"] = self.desc.get(col) or labelled.stat_doc(col)
        if self.coords and name not in self.coords and name != "instance":
            dset.attrs["coordinates"] = " ".join(sorted(self.coords))
        self.datasets[name] = dset.id

    def _fill_order(self, dims: tuple[str, ...]) -> list[int]:
        """The dimensions of a padded variable in the order its chunk takes them whole: the
        Poincaré points, then what one part covers (replicate-major: every cell of a few
        replicates, a continuation's step last; cell-major: every replicate of a few cells)."""
        grid = [i for i, d in enumerate(dims) if d in self.plan.axes and d != "step"][::-1]
        rep = [dims.index("replicate")]
        step = [dims.index("step")] if "step" in dims else []
        first = [dims.index("strobe")] if "strobe" in dims else []
        if self.plan.content.get("format") == dataset_layout.FORMAT_CELL_MAJOR:
            return [*first, *rep, *grid]
        return [*first, *grid, *rep, *step]

    def _padded_coords(self) -> None:
        """The padded layout's coordinates: the replicate and the grid values (in the order of
        ``open_dataset``'s file)."""
        self._create("replicate", ("replicate",), np.int64)
        self.nc.variables["replicate"][...] = np.arange(self.reps, dtype=np.int64)
        for a, values in self.plan.axes.items():
            arr = np.asarray(values)  # as xarray turns the list into a coordinate
            if arr.dtype.kind == "U":
                self._create(a, (a,), STRING)
                arr = arr.astype(object)
            else:
                self._create(a, (a,), arr.dtype)
            self.nc.variables[a][...] = arr

    def _stacked_coords(self) -> None:
        """The stacked layout's coordinates along ``instance``: the instance ids, the grid
        values, the cell and the replicate."""
        self._create("instance", self.dims, np.int64)
        self.getters["instance"] = _column("instance")
        for i, (a, values) in enumerate(self.plan.axes.items()):
            if isinstance(values[0], str):
                self._create(a, self.dims, STRING)
                arr = label_bytes([str(v) for v in values])
            else:
                arr = np.asarray(values)
                self._create(a, self.dims, arr.dtype)
            self.getters[a] = lambda t, v=arr, i=i: v[self._codes(t)[i]]
        for name in ("cell", "replicate"):
            self._create(name, self.dims, np.int64)
            self.getters[name] = _column(name)

    def _codes(self, table: pa.Table) -> tuple[np.ndarray, ...]:
        """Each row's level index on every grid axis (cells in C order over the axes)."""
        return np.unravel_index(table.column("cell").to_numpy(), self.grid)

    def _strobe_variable(self, table: pa.Table) -> None:
        """``poincare_dte`` (a ``strobe`` dimension after the others), at the first part."""
        lengths = pc.list_value_length(table.column("poincare_dte"))
        self.strobes = int(lengths[0].as_py() or 0)
        self.nc.dimensions["strobe"] = self.sizes["strobe"] = self.strobes
        self._create("poincare_dte", (*self.dims, "strobe"), np.float64)
        self.getters["poincare_dte"] = self._strobe_values

    def _strobe_values(self, table: pa.Table) -> np.ndarray:
        """The Poincaré points [m] of a part's rows, one row of ``strobes`` each."""
        col = table.column("poincare_dte")
        lengths = pc.list_value_length(col).to_numpy(zero_copy_only=False)
        if col.null_count or (lengths != self.strobes).any():
            raise DatasetError(
                f"dataset '{self.plan.root}': poincare_dte holds lists of unequal length "
                f"(not {self.strobes} each): no strobe dimension"
            )
        flat = pc.list_flatten(col).to_numpy(zero_copy_only=False)
        return flat.astype(np.float64, copy=False).reshape(table.num_rows, self.strobes)

    # --- the rows ---------------------------------------------------------------------------

    def positions(self, table: pa.Table) -> np.ndarray:
        """Each row's flat index in the array (C order over the dimensions but ``strobe``)."""
        if self.plan.layout == "stacked":
            inst = table.column("instance").to_numpy()
            pos = np.searchsorted(self.order, inst).clip(max=len(self.order) - 1)
            if not np.array_equal(self.order[pos], inst):  # a part the plan did not see
                raise self._changed()
            return pos
        cell = table.column("cell").to_numpy()
        rep = table.column("replicate").to_numpy()
        inside = (cell >= 0) & (cell < math.prod(self.grid)) & (rep >= 0) & (rep < self.reps)
        if not inside.all():
            raise self._changed()
        return cell * self.reps + rep

    def _changed(self) -> DatasetError:
        return DatasetError(
            f"dataset '{self.plan.root}' changed while it was exported: export again"
        )

    def part(self, table: pa.Table) -> None:
        """Write the rows of one verified part into every variable, block by block."""
        if table.num_rows == 0:
            return
        if "poincare_dte" in table.column_names and "poincare_dte" not in self.getters:
            self._strobe_variable(table)
        pos = self.positions(table)
        # a padded part's rows are stored in the array's order already (by cell, replicate)
        order = None if (np.diff(pos) > 0).all() else np.argsort(pos, kind="stable")
        rects = blocks(pos if order is None else pos[order], self.shape)
        spaces: dict[tuple[int, int], list] = {}
        for name, getter in self.getters.items():
            values = getter(table)
            if order is not None:
                values = values[order]
            width = values.shape[1] if values.ndim == 2 else 0
            limit = max(1, BLOCK_BYTES // (values.itemsize * max(width, 1)))
            if (width, limit) not in spaces:
                spaces[width, limit] = list(self._selections(rects, width, limit))
            mtype = _fixed_string(values.itemsize) if values.dtype.kind == "S" else None
            dset = self.datasets[name]
            for mem, space, lo, hi, shape in spaces[width, limit]:
                dset.write(mem, space, np.ascontiguousarray(values[lo:hi]).reshape(shape), mtype)
                self.sink.check()
        self.written += table.num_rows

    def _selections(self, rects: list[Block], width: int, limit: int) -> Iterator[tuple]:
        """(memory space, file selection, first row, end row, shape) of each block of at most
        ``limit`` rows, with a last ``strobe`` dimension of ``width`` where it is not 0."""
        full = (*self.shape, width) if width else self.shape
        for start, count, lo, _ in rects:
            for sub_start, sub_count, sub_lo, sub_hi in split(start, count, lo, limit):
                shape = (*sub_count, width) if width else sub_count
                space = h5py.h5s.create_simple(full)
                space.select_hyperslab((*sub_start, 0) if width else sub_start, shape)
                yield h5py.h5s.create_simple(shape), space, sub_lo, sub_hi, shape

    def finish(self) -> None:
        """Check that the stacked layout's every instance was written."""
        if self.plan.layout == "stacked" and self.written != self.plan.n_instances:
            raise self._changed()


def _column(name: str) -> Getter:
    """The values of an integer column as they are stored."""
    return lambda t: t.column(name).to_numpy()


def _numbers(table: pa.Table, column: str) -> np.ndarray:
    """A column as ``open_dataset`` holds a number: float64 (integers and booleans cast),
    NaN where null and where the part lacks the column."""
    col = table.column(column) if column in table.column_names else pa.nulls(table.num_rows)
    return pc.cast(col, pa.float64(), safe=False).to_numpy(zero_copy_only=False)


def _labels(table: pa.Table, column: str) -> np.ndarray:
    """A column as ``open_dataset`` holds a label: its text (``str`` of the value, so True is
    'True'), '' where null and where the part lacks the column; UTF-8 bytes of one width."""
    if column not in table.column_names:
        return np.zeros(table.num_rows, dtype="S1")
    enc = table.column(column).combine_chunks().dictionary_encode()
    texts = [str(v) for v in enc.dictionary.to_pylist()] + [""]
    index = enc.indices.fill_null(len(texts) - 1).to_numpy(zero_copy_only=False)
    return label_bytes(texts)[index]


def label_bytes(texts: list[str]) -> np.ndarray:
    """``texts`` as UTF-8 bytes of one width (numpy ``S``; HDF5 converts them to the file's
    variable-length strings in C, faster than from Python strings)."""
    encoded = [t.encode() for t in texts]
    return np.array(encoded, dtype=f"S{max(1, *map(len, encoded))}")


def _fixed_string(size: int) -> h5py.h5t.TypeID:
    """The HDF5 memory type of numpy ``S{size}`` UTF-8 labels."""
    typ = h5py.h5t.C_S1.copy()
    typ.set_size(size)
    typ.set_strpad(h5py.h5t.STR_NULLPAD)
    typ.set_cset(h5py.h5t.CSET_UTF8)
    return typ


def chunks(shape: tuple[int, ...], order: list[int], itemsize: int) -> tuple[int, ...]:
    """HDF5 chunk of at most :data:`CHUNK_BYTES` of a variable of ``shape`` (elements of
    ``itemsize`` bytes): the dimensions of ``order`` whole as far as they fit, then a share of
    the next, the others 1; so the rows of one part fill whole chunks."""
    budget = max(1, CHUNK_BYTES // itemsize)
    out = [1] * len(shape)
    for i in order:
        out[i] = max(1, min(shape[i], budget))
        budget //= out[i]
        if out[i] < shape[i]:  # equal shares: the last chunk is not mostly past the end
            out[i] = -(-shape[i] // -(-shape[i] // out[i]))
            break
    return tuple(out)


def blocks(pos: np.ndarray, shape: tuple[int, ...]) -> list[Block]:
    """Rectangular hyperslabs, in order, that cover the sorted flat indices ``pos`` of a C-order
    array of ``shape`` (grid axes, then replicate or instance): each run of consecutive
    indices, and the runs of consecutive cells that hold the same replicates taken together
    (a replicate-major part: a few rectangles, not one per cell)."""
    if not len(pos):
        return []
    cut = np.flatnonzero(np.diff(pos) != 1) + 1
    first = np.r_[0, cut]
    starts, stops = pos[first], pos[np.r_[cut - 1, len(pos) - 1]] + 1
    grid, reps = shape[:-1], shape[-1]
    cell, lo = np.divmod(starts, reps)
    hi = stops - cell * reps  # past reps: the run goes on into the next cells
    out: list[Block] = []
    i, n = 0, len(starts)
    while i < n:
        row = int(first[i])
        if hi[i] > reps or not grid:  # whole rows of the array: cut at its dimensions
            rects = _range_blocks(shape, int(starts[i]), int(stops[i]))
            i += 1
        else:  # the same replicates lo .. hi - 1 of the cells cell[i] .. cell[j - 1]
            j = i + 1
            while j < n and cell[j] == cell[j - 1] + 1 and lo[j] == lo[i] and hi[j] == hi[i]:
                j += 1
            rects = [
                ((*s, int(lo[i])), (*c, int(hi[i] - lo[i])))
                for s, c in _range_blocks(grid, int(cell[i]), int(cell[j - 1]) + 1)
            ]
            i = j
        for start, count in rects:
            size = math.prod(count)
            out.append((start, count, row, row + size))
            row += size
    return out


def split(start: tuple[int, ...], count: tuple[int, ...], lo: int, limit: int) -> Iterator[Block]:
    """The block at ``start`` of ``count`` elements (sorted rows from ``lo`` on) cut into
    rectangular blocks of at most ``limit`` elements, in order."""
    size = math.prod(count)
    if size <= limit:
        yield start, count, lo, lo + size
        return
    d = next(i for i, c in enumerate(count) if c > 1)
    inner = math.prod(count[d + 1 :])
    if inner > limit:  # one index of dimension d at a time, each cut further
        for k in range(count[d]):
            sub_start = (*start[:d], start[d] + k, *start[d + 1 :])
            sub_count = (*count[:d], 1, *count[d + 1 :])
            yield from split(sub_start, sub_count, lo + k * inner, limit)
        return
    step = limit // inner
    for k in range(0, count[d], step):
        n = min(step, count[d] - k)
        yield (
            (*start[:d], start[d] + k, *start[d + 1 :]),
            (*count[:d], n, *count[d + 1 :]),
            lo + k * inner,
            lo + (k + n) * inner,
        )


def _range_blocks(
    shape: tuple[int, ...], start: int, stop: int
) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
    """Hyperslabs (start, count), in order, covering the flat range ``start`` .. ``stop`` - 1
    of a C-order array of ``shape``: the partial rows at its ends, the whole rows between."""
    if start >= stop:
        return []
    if len(shape) == 1:
        return [((start,), (stop - start,))]
    inner = math.prod(shape[1:])
    i0, r0 = divmod(start, inner)
    i1, r1 = divmod(stop, inner)

    def row(i: int, a: int, b: int) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
        return [((i, *s), (1, *c)) for s, c in _range_blocks(shape[1:], a, b)]

    if i0 == i1:
        return row(i0, r0, r1)
    out = []
    if r0:
        out += row(i0, r0, inner)
        i0 += 1
    if i1 > i0:
        out.append(((i0, *(0,) * (len(shape) - 1)), (i1 - i0, *shape[1:])))
    if r1:
        out += row(i1, 0, r1)
    return out
