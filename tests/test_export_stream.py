"""``gearsweep export --netcdf`` streams (issue 23, item 4): the file written part by part is,
opened with xarray, identical to the in-memory reference ``open_dataset(...).to_netcdf(...)``
(values, dtypes, fill values, attributes, coordinates) for the padded and the stacked layout
of a plain, a refined (unequal replicate counts, rows in later parts), a continuation, a
choice-axis, a partially computed and a mixed-version dataset; the write is really in blocks;
a broken part is refused as by every reader; a failed write leaves no file."""

from __future__ import annotations

import json
import math
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import xarray as xr
from test_study_common import cli_env, one_error_line, run_main

import gearsweep
from gearsweep.study.cli import main
from gearsweep.study.dataset import layout, netcdf, schema

#: Two cells x 4 random replicates in parts of 3 (parts end inside a cell's replicates).
PLAIN = """\
name = "plain"
seed = 3
replicates = 4

[model]
load = 100.0
n_max = 6

[grid]
D = [1.3, 1.7]

[random.mesh_damping]
dist = "uniform"
low = 2000.0
high = 3000.0

[integration]
warmup_periods = 2
record_periods = 2
part_size = 3
"""

#: A choice-valued grid axis and a grid axis named like a result column (``dt``: its
#: coordinate holds the requested steps, ``dt_used`` the steps used).
CHOICE = """\
name = "choice"
replicates = 2

[model]
n_max = 6

[grid]
contact = ["linear", "hertz"]
dt = [1e-6, 5e-7]

[integration]
warmup_periods = 1
record_periods = 1
part_size = 3
"""

#: A continuation: 2 loads x 2 replicates, the speed stepped up and down (a leading step axis).
CHAIN = """\
name = "chain"
replicates = 2

[model]
wm_phases = "random"
te_amplitude = 4e-6
n_max = 6

[integration]
warmup_periods = 2
record_periods = 2

[grid]
load = [0.0, 150.0]

[continuation]
axis = "speed_rph"
values = [12000, 18000]
direction = "both"
"""


def _run(tmp: Path, text: str, name: str) -> Path:
    study = tmp / f"{name}.toml"
    study.write_text(text)
    out = tmp / name
    assert main.main(["-q", "run", str(study), "--output", str(out), "--threads", "2"]) == 0
    return out


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> Path:
    return _run(tmp_path_factory.mktemp("export"), PLAIN, "plain")


@pytest.fixture(scope="module")
def refined(plain, tmp_path_factory) -> Path:
    """A copy of ``plain`` refined: unequal replicate counts, a round's rows in later parts."""
    root = tmp_path_factory.mktemp("refined") / "refined"
    shutil.copytree(plain, root)
    got = gearsweep.refine(root, target_width=0.6, max_instances=12)
    assert got.code in (0, 4) and got.cells["n"].nunique() == 2
    assert json.loads((root / layout.STUDY_FILE).read_text())["rounds"]
    return root


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".locks", ".tmp"))
    return dst


def _same_file(root: Path, out: Path, layout_name: str) -> None:
    """``out`` opened with xarray is identical to the in-memory reference of ``root``: the same
    variables, values, dtypes, fill values, attributes and coordinates."""
    ref = out.with_name(f"{out.stem}.reference.nc")
    gearsweep.open_dataset(root, layout=layout_name).to_netcdf(ref, engine="h5netcdf")
    with (
        xr.open_dataset(ref, engine="h5netcdf") as want,
        xr.open_dataset(out, engine="h5netcdf") as got,
    ):
        want, got = want.load(), got.load()
        xr.testing.assert_identical(got, want)
        assert {k: v.dtype for k, v in got.variables.items()} == {
            k: v.dtype for k, v in want.variables.items()
        }
        for name, var in want.variables.items():
            fill = var.encoding.get("_FillValue")
            other = got[name].encoding.get("_FillValue")
            assert (fill is None) == (other is None), name
            assert fill is None or np.array_equal(fill, other, equal_nan=True), name


def _export(root: Path, out: Path, layout_name: str = "padded") -> Path:
    args = ["-q", "export", str(root), "--netcdf", str(out)]
    assert main.main([*args, "--layout", layout_name]) == 0
    return out


@pytest.mark.parametrize("layout_name", ["padded", "stacked"])
def test_plain_dataset(plain, tmp_path, layout_name):
    _same_file(plain, _export(plain, tmp_path / "x.nc", layout_name), layout_name)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.nc", "x.reference.nc"]


@pytest.mark.parametrize("layout_name", ["padded", "stacked"])
def test_refined_dataset(refined, tmp_path, layout_name):
    out = _export(refined, tmp_path / "x.nc", layout_name)
    _same_file(refined, out, layout_name)
    if layout_name == "padded":  # the smaller cell is padded: NaN, '' and instance -1
        with xr.open_dataset(out, engine="h5netcdf") as ds:
            missing = ds["instance"].values == -1
            assert missing.any() and np.isnan(ds["dte_rms"].values[missing]).all()
            assert (ds["regime"].values[missing] == "").all()


@pytest.mark.parametrize("layout_name", ["padded", "stacked"])
def test_partially_computed_dataset(plain, tmp_path, layout_name):
    root = _copy(plain, tmp_path / "partial")
    (root / "instances" / "part-00001.parquet").unlink()  # instances 3..5: not computed
    out = _export(root, tmp_path / "x.nc", layout_name)
    _same_file(root, out, layout_name)
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert ds.attrs["n_instances"] == 5 and ds.attrs["n_planned"] == 8


def _both_layouts(root: Path, tmp_path: Path) -> Path:
    """Export ``root`` in both layouts, each identical to its reference; the padded file."""
    for layout_name in ("padded", "stacked"):
        _same_file(root, _export(root, tmp_path / f"{layout_name}.nc", layout_name), layout_name)
    return tmp_path / "padded.nc"


def test_choice_axis_and_dt_axis(tmp_path):
    root = _run(tmp_path, CHOICE, "choice")
    with xr.open_dataset(_both_layouts(root, tmp_path), engine="h5netcdf") as ds:
        assert list(ds["contact"].values) == ["linear", "hertz"] and "dt_used" in ds


def test_continuation_dataset(tmp_path):
    root = _run(tmp_path, CHAIN, "chain")
    with xr.open_dataset(_both_layouts(root, tmp_path), engine="h5netcdf") as ds:
        assert ds["dte_rms"].dims == ("step", "load", "replicate") and ds.sizes["step"] == 4


def test_parts_from_before_the_new_columns(plain, tmp_path):
    """An older version wrote part 0 without the fixed settings (strings among them) and
    ``irregular`` (booleans, then strings in the whole table): they read '' and 'True' there."""
    root = _copy(plain, tmp_path / "mixed")
    fixed = set(json.loads((root / layout.STUDY_FILE).read_text())["study"]["resolved_model"])
    path = root / "instances" / "part-00000.parquet"
    table = pq.read_table(path)
    old = table.drop_columns([c for c in table.column_names if c in fixed | {"irregular"}])
    meta = layout.read_metadata(path)
    part = dict(json.loads(meta["gearsweep.part"]), checksum=schema.digest(old))
    pq.write_table(
        old.replace_schema_metadata(dict(meta, **{"gearsweep.part": json.dumps(part)})), path
    )
    for layout_name in ("padded", "stacked"):
        _same_file(root, _export(root, tmp_path / f"{layout_name}.nc", layout_name), layout_name)
    with xr.open_dataset(tmp_path / "stacked.nc", engine="h5netcdf") as ds:
        old_rows = np.isin(ds["instance"].values, table.column("instance").to_numpy())
        assert set(ds["irregular"].values[~old_rows]) <= {"True", "False"}
        assert (ds["irregular"].values[old_rows] == "").all()
        assert (ds["wm_amplitude"].values[old_rows] == "").all()


def test_the_write_is_in_blocks(refined, tmp_path, monkeypatch):
    """With blocks of one element and chunks of 64 bytes every row is its own HDF5 write and
    the later rounds' rows land in chunks written before: the file is the same."""
    blocks = []
    split = netcdf.split

    def counted(*args):
        for block in split(*args):
            blocks.append(block)
            yield block

    monkeypatch.setattr(netcdf, "BLOCK_BYTES", 1)
    monkeypatch.setattr(netcdf, "CHUNK_BYTES", 64)
    monkeypatch.setattr(netcdf, "split", counted)
    out = _export(refined, tmp_path / "x.nc")
    _same_file(refined, out, "padded")
    n = len(gearsweep.open_table(refined))
    assert all(hi - lo == 1 for _, _, lo, hi in blocks) and len(blocks) >= 2 * n
    with h5py.File(out, "r") as f:
        assert math.prod(f["dte_rms"].chunks) * 8 <= 64 < f["dte_rms"].size * 8


def test_block_geometry_covers_every_row_once():
    """``blocks`` of scattered, cell-spanning and replicate-major runs, cut by ``split``: the
    rectangles hold exactly the given flat indices, in order."""
    shape = (3, 4, 5)
    rng = np.random.default_rng(1)
    cases = [
        np.arange(60),
        np.sort(rng.choice(60, 23, replace=False)),
        np.array([c * 5 + r for c in range(12) for r in (1, 2, 3)]),  # replicate-major part
        np.arange(7, 41),
    ]
    for pos in cases:
        for limit in (1, 4, 1000):
            got = []
            for start, count, lo, hi in netcdf.blocks(pos, shape):
                pieces = list(netcdf.split(start, count, lo, limit))
                assert pieces[0][2] == lo and pieces[-1][3] == hi
                for s, c, a, b in pieces:
                    assert np.prod(c) == b - a <= limit
                    idx = np.indices(c).reshape(len(c), -1).T + np.asarray(s)
                    got.extend(np.ravel_multi_index(idx.T, shape).tolist())
            assert got == pos.tolist()
    assert len(netcdf.blocks(cases[2], shape)) == 1  # one rectangle, not one per cell


def test_a_broken_part_is_refused_like_every_reader(plain, tmp_path, capsys):
    root = _copy(plain, tmp_path / "broken")
    path = root / "instances" / "part-00002.parquet"
    table = pq.read_table(path)
    i = table.column_names.index("dte_rms")
    doubled = pc.multiply(table.column(i), 2.0)  # an edit: the checksum no longer matches
    pq.write_table(table.set_column(i, table.field(i), doubled), path)
    with pytest.raises(gearsweep.DatasetError) as want:
        gearsweep.open_dataset(root)
    out = tmp_path / "x.nc"
    code, _, err = run_main(capsys, "export", str(root), "--netcdf", str(out))
    assert code == 2 and one_error_line(err) == f"gearsweep: error: {want.value}"
    assert "part 2" in err and "is broken" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken"]


def _fill_the_disk(limit: int) -> None:  # runs in the child before exec
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


def test_a_write_that_fails_midway_leaves_no_file(plain, tmp_path):
    """The kernel refuses a write past 200 kB (RLIMIT_FSIZE: EFBIG, as a full disk refuses
    with ENOSPC) while HDF5 writes the file: one line naming the file, exit 3, no
    traceback or crash, no partial or temporary file."""
    out = tmp_path / "x.nc"
    proc = subprocess.run(
        [sys.executable, "-m", "gearsweep.study.cli", "export", str(plain), "--netcdf", str(out)],
        capture_output=True,
        text=True,
        env=cli_env(),
        preexec_fn=lambda: _fill_the_disk(200_000),
        timeout=300,
    )
    assert proc.returncode == 3, proc.stderr
    assert f"{out}: File too large" in one_error_line(proc.stderr)
    assert os.listdir(tmp_path) == []


def test_a_full_disk_leaves_no_file(plain, tmp_path, capsys):
    """A 300 kB tmpfs fills while HDF5 writes the file (skipped where this process may not
    mount): one line naming the file, exit 3, nothing left on the file system."""
    from test_faults import _mount

    with _mount("tmpfs", tmp_path / "full", "300k") as full:
        out = full / "x.nc"
        code, _, err = run_main(capsys, "export", str(plain), "--netcdf", str(out))
        assert code == 3 and f"{out}: No space left on device" in one_error_line(err)
        assert os.listdir(full) == []


def test_ctrl_c_while_writing_leaves_no_file(plain, tmp_path, capsys, monkeypatch):
    """Ctrl-C inside one of HDF5's writes (the signal's KeyboardInterrupt raised in the
    file's write call): HDF5 sees the write succeed, the export stops, nothing is left."""
    pwrite, calls = os.pwrite, []

    def interrupted(fd, data, offset):
        calls.append(offset)
        if len(calls) == 40:
            raise KeyboardInterrupt
        return pwrite(fd, data, offset)

    monkeypatch.setattr(os, "pwrite", interrupted)
    code, _, err = run_main(capsys, "export", str(plain), "--netcdf", str(tmp_path / "x.nc"))
    assert code == 130 and "interrupted" in err and "Traceback" not in err, err
    assert len(calls) >= 40 and os.listdir(tmp_path) == []


def test_a_bad_layout_is_refused_before_anything_is_written(plain, tmp_path, capsys):
    """argparse's refusal: exit 2, the usage and one error line naming the allowed layouts."""
    with pytest.raises(SystemExit) as stop:
        main.main(["export", str(plain), "--netcdf", str(tmp_path / "x.nc"), "--layout", "flat"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert "--layout" in last and "'flat'" in last and "'padded', 'stacked'" in last, err
    assert not (tmp_path / "x.nc").exists()
