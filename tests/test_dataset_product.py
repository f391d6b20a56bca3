"""The dataset as a product (issue 23): self-describing rows read by duckdb, pandas and polars
without gearsweep; ``refine`` of a plain-random study; ``run --set`` and ``--dry-run`` (with
its estimated time); a raised ``replicates`` appended bit for bit; ``open_dataset`` padded (the
same array as filled by hand) and stacked; the analysis API on a small dataset."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import gearsweep
from gearsweep.study.analysis import maps
from gearsweep.study.cli import main
from gearsweep.study.dataset import layout, schema

DATA = Path(__file__).parent / "data"

#: Two cells x 4 plain-random replicates (no [sampling] table: the default design).
STUDY = """\
name = "plain"
seed = 3
replicates = {replicates}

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
warmup_periods = 3
record_periods = 3
part_size = 4

[histories]
replicates = [0]
samples_per_period = 8
"""


def _bits(value) -> bytes | str:
    arr = np.asarray(value)
    return arr.tobytes() if arr.dtype.kind in "fiub" else repr(value)


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    for name in a.columns:
        same = [_bits(x) == _bits(y) for x, y in zip(a[name], b[name], strict=True)]
        assert all(same), name


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """The study at load 100 N (its file) and at 200 N (``--set load=200``)."""
    tmp = tmp_path_factory.mktemp("product")
    study = tmp / "plain.toml"
    study.write_text(STUDY.format(replicates=4))
    a, b = tmp / "a", tmp / "b"
    assert main.main(["-q", "run", str(study), "--output", str(a)]) == 0
    assert main.main(["-q", "run", str(study), "-o", str(b), "--set", "load=200"]) == 0
    return tmp, study, a, b


def test_two_datasets_told_apart_by_load_and_irregular_counted_without_the_tool(pair):
    """The recipes of docs/analysis.md: duckdb, pandas and polars on the instance files of
    two folders; ``load`` is a column, ``irregular`` is the map's class."""
    _, _, a, b = pair
    parts = [str(a / "instances" / "*.parquet"), str(b / "instances" / "*.parquet")]
    truth = {}
    for load, root in ((100.0, a), (200.0, b)):
        frame = gearsweep.open_table(root)
        assert frame["load"].unique().tolist() == [load]
        assert frame["irregular"].tolist() == maps.irregular(frame).tolist()
        assert frame["regime"].notna().all()  # the label stays beside the class
        truth[load] = (len(frame), int(maps.irregular(frame).sum()))
        counted = int(maps.counted(frame).sum())
        sql = (  # the denominator of P(irregular), as docs/analysis.md writes it
            "select sum((settled and regime not in ('diverged', 'unsettled'))::int) "
            f"from read_parquet('{root}/instances/*.parquet')"
        )
        assert duckdb.sql(sql).fetchall() == [(counted,)]
    assert sum(k for _, k in truth.values()) > 0  # the counts are not all zero
    # the three recipes of docs/analysis.md, the folders substituted
    rows = duckdb.sql(
        f"select load, count(*), sum(irregular::int) from read_parquet({parts}) group by load"
    ).fetchall()
    assert {r[0]: (r[1], int(r[2])) for r in rows} == truth
    agg = pd.concat(map(pd.read_parquet, [a, b])).groupby("load").irregular.agg(["size", "sum"])
    assert {float(k): (int(r["size"]), int(r["sum"])) for k, r in agg.iterrows()} == truth
    pl = pytest.importorskip("polars")
    out = pl.scan_parquet(parts).group_by("load").agg(pl.len(), pl.col("irregular").sum()).collect()
    assert {r[0]: (r[1], r[2]) for r in out.iter_rows()} == truth


def test_fixed_settings_are_constant_dictionary_encoded_columns_with_units(pair):
    _, _, a, _ = pair
    record = json.loads((a / layout.STUDY_FILE).read_text())
    fixed = record["study"]["resolved_model"]
    part = sorted((a / "instances").glob("*.parquet"))[0]
    table = pq.read_table(part)
    assert len(fixed) > 50
    for col, value in fixed.items():
        name = f"{col}_requested" if col == "dt" else col  # dt: the step used
        values = table.column(name).to_pylist()
        assert len(set(map(repr, values))) == 1, name
        if value == "auto" and isinstance(values[0], float):  # a float key left at 'auto'
            assert np.isnan(values[0]), name
        else:
            assert values[0] == value, name
    meta = pq.ParquetFile(part).metadata.row_group(0)
    chunks = {meta.column(i).path_in_schema: meta.column(i) for i in range(meta.num_columns)}
    assert "RLE_DICTIONARY" in chunks["load"].encodings
    # no min/max statistics on a constant column (they would repeat its value in every part)
    assert not chunks["load"].is_stats_set and not chunks["contact"].is_stats_set
    assert chunks["instance"].statistics.has_min_max and chunks["dte_rms"].is_stats_set
    assert table.schema.field("load").metadata[b"units"] == b"N"
    assert table.schema.field("irregular").type == "bool"
    units = gearsweep.open_table(a).attrs["units"]
    assert units["load"] == "N" and units["dte_rms"] == "m" and units["irregular"] == "-"
    ds = gearsweep.open_dataset(a)  # the class is a variable of the labelled array too
    assert "irregular" in ds and ds["load"].attrs["units"] == "N"
    assert int(ds["irregular"].sum()) == int(gearsweep.open_table(a)["irregular"].sum())


def test_datasets_with_the_old_unit_key_still_read_their_units(tmp_path):
    """A part written with the field-metadata key ``unit`` (the golden table's spelling)."""
    table = pq.read_table(DATA / "golden_study.parquet")
    assert table.schema.field("dte_rms").metadata[b"unit"] == b"m"
    assert schema.field_units(table.schema.field("dte_rms")) == "m"
    from gearsweep.study.config.studyfile import load
    from gearsweep.study.run.plan import make_plan

    plan = make_plan(load(DATA / "golden_study.toml"))
    table = table.sort_by([("cell", "ascending"), ("replicate", "ascending")])  # stored order
    content = dict(plan.content, n_parts=1, part_size=16)
    part = {"index": 0, "start": 0, "stop": 16, "rows": 16, "checksum": schema.digest(table)}
    meta = {"gearsweep.study_hash": content["hash"], "gearsweep.part": part}
    root = tmp_path / "old"
    (root / "instances").mkdir(parents=True)
    pq.write_table(layout.with_metadata(table, meta), root / "instances" / "part-00000.parquet")
    (root / layout.STUDY_FILE).write_text(json.dumps(content))
    frame = gearsweep.open_table(root)
    assert len(frame) == 16 and frame.attrs["units"]["dte_rms"] == "m"
    assert frame.attrs["units"]["load"] == "N" and frame.attrs["units"]["D"] == "-"


def test_refine_of_a_study_without_sampling_table(pair, capsys):
    """Regression: the record's filled-in [sampling] defaults were refused on re-reading."""
    tmp, _, a, _ = pair
    root = tmp / "refined"
    shutil.copytree(a, root)
    assert "sampling" not in STUDY
    args = ["refine", str(root), "--target-width", "0.6", "--max-instances", "12"]
    before = sorted((p.relative_to(root), p.stat().st_mtime_ns) for p in root.rglob("*"))
    capsys.readouterr()
    assert main.main([*args, "--dry-run"]) == 0  # the next round's counts, nothing written
    said = capsys.readouterr().out
    assert sorted((p.relative_to(root), p.stat().st_mtime_ns) for p in root.rglob("*")) == before
    first = said.splitlines()[0]
    assert "dry run: nothing written" in first and "the next round adds" in first, said
    add, cells = int(first.split(" adds ")[1].split()[0]), len(said.splitlines()) - 1
    assert add > 0 and cells > 0
    assert main.main(args) == 0, capsys.readouterr().err
    assert f"adding {add} instances to {cells} cells" in capsys.readouterr().err
    frame = gearsweep.open_table(root)
    assert 8 < len(frame) <= 12
    assert json.loads((root / layout.STUDY_FILE).read_text())["rounds"]


def test_dry_run_says_the_cost_and_writes_nothing(pair, capsys):
    tmp, study, a, _ = pair
    out = tmp / "never"
    args = ["run", str(study), "-o", str(out), "--dry-run", "--set", "replicates=8"]
    assert main.main(args) == 0
    text = capsys.readouterr().out
    assert "16 instances (2 cells x 8 replicates)" in text and "4 parts of up to 4" in text
    assert "to compute: 16 instances" in text and "nothing written" in text
    assert not out.exists()
    before = sorted(p.relative_to(a) for p in a.rglob("*"))
    assert main.main(["run", str(study), "-o", str(a), "--dry-run"]) == 0
    assert "to compute: 0 instances, 0 instance-steps, 0 parts" in capsys.readouterr().out
    assert sorted(p.relative_to(a) for p in a.rglob("*")) == before


def test_set_errors_name_the_key(pair, capsys):
    _, study, a, _ = pair
    for pair_text, words in (
        ("replicates=x", "replicates: 'x' is not an integer"),
        ("no_such_key=1", "unknown key 'no_such_key'"),
        ("grid.D=1", "'grid' is not a table --set writes"),
    ):
        args = ["run", str(study), "-o", str(a), "--dry-run", "--set", pair_text]
        assert main.main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err


def test_raising_replicates_appends_bit_identically(pair, capsys):
    """replicates 4 -> 8 in the study file: the rerun computes only the new replicates, and the
    dataset equals a plain run with 8 replicates in every column."""
    tmp, study, a, _ = pair
    grown = tmp / "grown"
    shutil.copytree(a, grown)
    bigger = tmp / "plain8.toml"
    bigger.write_text(STUDY.format(replicates=8))
    assert main.main(["-q", "run", str(bigger), "-o", str(grown)]) == 0
    assert "8 instances run now, 8 already done" in capsys.readouterr().out
    plain = tmp / "plain8"
    assert main.main(["-q", "run", str(bigger), "-o", str(plain)]) == 0
    _same(gearsweep.open_table(grown), gearsweep.open_table(plain))
    record = json.loads((grown / layout.STUDY_FILE).read_text())
    assert record["hash"] == json.loads((a / layout.STUDY_FILE).read_text())["hash"]
    assert record["rounds"] == [{"counts": [8, 8]}]
    assert main.main(["-q", "run", str(bigger), "-o", str(grown)]) == 0  # nothing more
    assert "0 instances run now, 16 already done" in capsys.readouterr().out
    assert main.main(["-q", "run", str(study), "-o", str(grown)]) == 0  # the file it started as
    assert "0 instances run now, 16 already done" in capsys.readouterr().out


def test_growth_of_a_design_that_cannot_grow_is_refused(tmp_path, capsys):
    lhs = STUDY.replace("[integration]", '[sampling]\nmethod = "lhs"\n\n[integration]')
    study = tmp_path / "lhs.toml"
    study.write_text(lhs.format(replicates=2))
    root = tmp_path / "lhs"
    assert main.main(["-q", "run", str(study), "-o", str(root)]) == 0
    capsys.readouterr()
    args = ["run", str(study), "-o", str(root), "--set", "replicates=4"]
    assert main.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "replicates 2 -> 4" in err and "cannot be added" in err and len(err.splitlines()) == 1


def test_a_dataset_with_parts_from_before_the_new_columns_reads(pair):
    """A dataset resumed by this version after an older one wrote some parts: the old parts
    lack the fixed-setting and ``irregular`` columns, which read as missing there."""
    tmp, _, a, _ = pair
    root = tmp / "mixed"
    shutil.copytree(a, root)
    fixed = set(json.loads((root / layout.STUDY_FILE).read_text())["study"]["resolved_model"])
    path = sorted((root / "instances").glob("*.parquet"))[0]
    table = pq.read_table(path)
    new = [c for c in table.column_names if c in fixed | {"dt_requested", "irregular"}]
    old = table.drop_columns(new)
    meta = layout.read_metadata(path)
    part = dict(json.loads(meta["gearsweep.part"]), checksum=schema.digest(old))
    meta = dict(meta, **{"gearsweep.part": json.dumps(part)})
    pq.write_table(old.replace_schema_metadata(meta), path)
    frame = gearsweep.open_table(root)
    assert len(frame) == 8
    rows = frame["instance"].isin(table.column("instance").to_pylist())
    assert frame.loc[rows, "irregular"].isna().all() and frame.loc[~rows, "irregular"].notna().all()
    assert frame.loc[~rows, "load"].eq(100.0).all() and frame.loc[rows, "load"].isna().all()


def _by_hand(path):
    """The labelled array as ``open_dataset`` built it before it used ``to_xarray``: every
    variable filled by hand at (grid level indices, replicate) -- the oracle of the rebuild."""
    import xarray as xr

    from gearsweep.study.dataset.labelled import descriptions, stat_doc
    from gearsweep.study.dataset.read import load

    data = load(path)
    frame, study = data.frame, data.study
    axes = {name: list(values) for name, values in study.get("grid", {}).items()}
    reps = max(int(study["replicates"]), int(frame["replicate"].max()) + 1 if len(frame) else 0)
    shape = (*(len(v) for v in axes.values()), reps)
    dims = (*axes, "replicate")
    cells = np.unravel_index(frame["cell"].to_numpy(), shape[:-1]) if axes else ()
    where = (*cells, frame["replicate"].to_numpy())
    desc = descriptions(data.root, frame.columns)
    used = {a: f"{a}_used" for a in axes if f"{a}_requested" in frame and a in frame}
    skip = {"instance", "cell", "replicate", *(a for a in axes if a not in used)}
    column = {v: k for k, v in used.items()} | {a: f"{a}_requested" for a in used}
    variables = {}
    for col in frame.columns:
        if col in skip:
            continue
        name, values = used.get(col, col), frame[col]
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
    coords = dict(axes, replicate=np.arange(reps))
    instance = np.full(shape, -1, dtype=np.int64)
    instance[where] = frame["instance"].to_numpy()
    variables["instance"] = (dims, instance)
    ds = xr.Dataset(variables, coords=coords)
    for name in ds.variables:
        col = column.get(name, name)
        ds[name].attrs["units"] = data.units.get(col, "") or "-"
        ds[name].attrs["description"] = desc.get(col) or stat_doc(col)
    ds.attrs.update(
        study=study["name"],
        description=study.get("description", ""),
        n_instances=len(frame),
        n_planned=int(np.prod(shape)),
    )
    return ds


@pytest.fixture(scope="module")
def refined(pair):
    """A copy of dataset A refined through the API: cells with unequal replicate counts."""
    tmp, _, a, _ = pair
    root = tmp / "api-refined"
    shutil.copytree(a, root)
    plan = gearsweep.refine(root, target_width=0.6, max_instances=12, dry_run=True)
    assert plan.cells["add"].sum() > 0 and plan.code == 0 and not plan.met
    got = gearsweep.refine(root, target_width=0.6, max_instances=12)
    assert got.code in (0, 4) and got.met == (got.code == 0) and (got.cells["add"] == 0).all()
    assert list(got.cells.columns) == ["cell", "D", "n", "k", "counted", "width", "add"]
    assert got.cells["D"].tolist() == [1.3, 1.7] and got.cells["n"].nunique() == 2
    assert got.cells["n"].sum() == len(gearsweep.open_table(root))
    return root


def test_open_dataset_from_to_xarray_equals_the_hand_filled_array(pair, refined):
    import xarray as xr

    _, _, a, _ = pair
    for root in (a, refined):
        xr.testing.assert_identical(gearsweep.open_dataset(root), _by_hand(root))
    with pytest.raises(gearsweep.InputError, match="layout = 'ragged': allowed 'padded'"):
        gearsweep.open_dataset(a, layout="ragged")


def test_the_stacked_layout_holds_every_instance_once_without_padding(pair, refined):
    _, _, a, _ = pair
    for root in (a, refined):
        frame = gearsweep.open_table(root)
        ds = gearsweep.open_dataset(root, layout="stacked")
        assert ds.sizes["instance"] == len(frame) == ds.attrs["n_instances"]
        assert ds.attrs["n_planned"] == len(frame)  # complete: every planned instance
        assert (ds["instance"].values == frame["instance"].to_numpy()).all()
        for name in ("D", "cell", "replicate"):
            assert name in ds.coords and (ds[name].values == frame[name].to_numpy()).all()
        assert (ds["dte_rms"].values == frame["dte_rms"].to_numpy()).all()  # no NaN padding
        assert ds["poincare_dte"].dims == ("instance", "strobe")
        strobes = np.stack(frame["poincare_dte"])  # NaN past an instance's strobe count
        assert np.array_equal(ds["poincare_dte"].values, strobes, equal_nan=True)
        assert list(ds["regime"].values) == list(frame["regime"].astype(str))
        assert ds["dte_rms"].attrs["units"] == "m" and ds["D"].attrs["units"] == "-"
        counts = ds["cell"].to_series().value_counts().sort_index()
        assert counts.tolist() == frame.groupby("cell").size().tolist()
    padded = gearsweep.open_dataset(refined)
    assert np.isnan(padded["dte_rms"].values).any()  # the smaller cell is padded there


def test_the_analysis_api_on_a_small_dataset(pair, refined):
    _, _, a, b = pair
    got = gearsweep.compare(a, b, of="dte_rms")
    assert isinstance(got, gearsweep.Comparison) and got.axes == ["D"]
    assert len(got.table) == 2 and {"dp", "dp_low", "dp_high", "dte_rms_shift"} <= set(got.table)
    assert got.differences.set_index("setting").loc["load", "b"] == 200.0
    assert got.differences.set_index("setting").loc["load", "unit"] == "N"
    same = gearsweep.compare(a, a)
    assert same.differences.empty and (same.table["dp"] == 0).all()
    with pytest.raises(gearsweep.InputError, match=r"of = 'dte_rmss'.*did you mean 'dte_rms'"):
        gearsweep.compare(a, b, of="dte_rmss")
    with pytest.raises(gearsweep.InputError, match="seed = -1: allowed"):
        gearsweep.compare(a, b, seed=-1)
    found = gearsweep.basins(refined)
    frame = gearsweep.open_table(refined)
    assert isinstance(found, gearsweep.Basins) and len(found.attractor) == len(frame)
    assert found.cells["n"].tolist() == frame.groupby("cell").size().tolist()
    assert (found.attractors.groupby("cell")["k"].sum() == found.cells["n"].to_numpy()).all()
    with pytest.raises(gearsweep.InputError, match="tol 0.0: allowed 0 < tol < 1"):
        gearsweep.basins(a, tol=0.0)
    with pytest.raises(gearsweep.InputError, match="resamples = 5: allowed 10 <= N"):
        gearsweep.sensitivity(a, resamples=5)
    with pytest.raises(gearsweep.InputError, match="at least 50 instances"):
        gearsweep.sensitivity(a)  # 8 instances: too few for given-data indices


def test_study_plan_and_the_dry_run_give_an_estimated_time(pair, capsys):
    tmp, study, _, _ = pair
    cost = gearsweep.Study.from_file(study).plan(tmp / "nowhere")
    assert cost["estimated_seconds"] > 0 and cost["calibration"]["instances"] > 0
    assert cost["calibration"]["rate"] > 0 and json.dumps(cost)  # strict JSON
    assert not (tmp / "nowhere").exists()
    assert main.main(["run", str(study), "-o", str(tmp / "nowhere"), "--dry-run"]) == 0
    assert "estimated time: " in capsys.readouterr().out
