"""``gearsweep run`` end to end: the dataset and its readers, resume after kill -9, shards,
locks, refusal of another study, broken parts."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import duckdb
import pandas as pd
import pyarrow.dataset as ds
import pytest
from test_study_common import (
    ROOT,
    assert_same_dataset,
    cli_env,
    error_lines,
    gearsweep,
    part_files,
    part_meta,
    read_tables,
    run_until_first_part,
    write_study,
)

from gearsweep.kernels.outputs import HISTORY_CHANNELS, STATISTICS
from gearsweep.study.cli import main
from gearsweep.study.config import keys

#: A study slow enough on one thread to be killed in the middle: 48 instances in 16 parts.
SLOW = dict(warmup=20, record=240, part_size=3)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny study run once through the CLI (reference for the other tests)."""
    tmp = tmp_path_factory.mktemp("tiny")
    path = write_study(tmp)
    out = tmp / "data" / "tiny"
    proc = gearsweep(
        "run", str(path), "--output", str(out), env=cli_env(GEARSWEEP_LOG_INTERVAL="0")
    )
    assert proc.returncode == 0, proc.stderr
    return path, out, proc


def test_end_to_end_dataset_opens_in_three_readers(tiny):
    path, out, proc = tiny
    assert "16 instances run now, 0 already done, 0 diverged" in proc.stdout
    assert "instance-steps/s" in proc.stdout and "instances/s" in proc.stdout
    assert "wall time" in proc.stdout and "complete, 6 of 6 parts" in proc.stdout
    assert "ETA" in proc.stderr  # plain progress lines when stderr is not a terminal
    assert len(part_files(out)) == 6
    frame = pd.read_parquet(out)
    table = ds.dataset(out).to_table()
    rows = duckdb.sql(f"select * from read_parquet('{out}/**/*.parquet')").df()
    assert len(frame) == table.num_rows == len(rows) == 16
    assert sorted(frame["instance"]) == list(range(16))
    assert list(frame.columns) == table.column_names == list(rows.columns)
    for name in (
        "instance",
        "cell",
        "replicate",
        "D",
        "speed_rph",
        "mesh_damping",
        "te_amplitude",
        "dt",
        "steps_per_period",
        *STATISTICS,
    ):
        assert name in frame.columns, name
    assert (frame["frac_drive"] > 0).all() and not frame["diverged"].any()
    schema = ds.dataset(out).schema
    assert schema.field("dte_rms").metadata[b"units"] == b"m"
    assert schema.field("speed_rph").metadata[b"units"] == b"r/h"
    meta = {k.decode(): v.decode() for k, v in schema.metadata.items()}
    # the resolved study once, in _study.json; each part carries only its hash (issue 11)
    record = json.loads((out / "_study.json").read_text())
    study = record["study"]
    assert study["name"] == "tiny" and study["grid"]["D"] == [1.3, 1.7]
    assert study["resolved_model"]["load"] == 150.0 and study["resolved_model"]["n_max"] == 6
    assert "gearsweep.study" not in meta and record["format"] == "gearsweep-dataset/2"
    assert meta["gearsweep.study_hash"] == record["hash"]
    versions = json.loads(meta["gearsweep.versions"])
    assert {"gearsweep", "warp", "numpy"} <= set(versions)
    assert meta["gearsweep.device"].startswith("cpu")
    assert json.loads(meta["gearsweep.dt"])["min"] > 0
    assert pq_compression(part_files(out)[0]) == "ZSTD"
    hist = pd.read_parquet(out / "_histories")
    # replicate 0 of the 4 cells: ids replicate * n_cells + cell
    assert sorted(hist["instance"].unique()) == [0, 1, 2, 3]
    assert set(hist["replicate"]) == {0} and sorted(hist["cell"].unique()) == [0, 1, 2, 3]
    assert list(hist.columns) == ["instance", "cell", "replicate", "sample", *HISTORY_CHANNELS]
    assert duck_count(f"{out}/_histories/*.pq") == len(hist)
    status = gearsweep("status", str(out))
    assert status.returncode == 0 and "16 of 16 instances done (100.0 %)" in status.stdout
    assert "complete" in status.stdout


def test_every_column_is_documented_with_a_unit(tiny):
    _, out, _ = tiny
    doc = (ROOT / "docs" / "schema.md").read_text()
    params = {"D", "speed_rph", "mesh_damping", "te_amplitude"}
    record = json.loads((out / "_study.json").read_text())
    fixed = set(record["study"]["resolved_model"])  # constant columns, as `gearsweep keys`
    assert fixed and fixed <= set(keys.column_names()) and "dt" in fixed  # dt: dt_requested
    for field in ds.dataset(out).schema:
        assert field.metadata[b"units"] and field.metadata[b"description"], field.name
        if field.name in {"dt_requested" if c == "dt" else c for c in fixed}:
            assert field.metadata[b"description"].startswith(b"fixed setting: "), field.name
            continue
        assert field.name in params or f"| `{field.name}` |" in doc, field.name
    for field in ds.dataset(out / "_histories", format="parquet").schema:
        assert f"| `{field.name}` |" in doc, field.name


def duck_count(pattern: str) -> int:
    return duckdb.sql(f"select count(*) from read_parquet('{pattern}')").fetchall()[0][0]


def pq_compression(path: Path) -> str:
    import pyarrow.parquet as pq

    return pq.ParquetFile(path).metadata.row_group(0).column(0).compression


def test_temporary_files_are_invisible_to_the_readers(tiny, tmp_path):
    _, ref, _ = tiny
    out = tmp_path / "copy"
    shutil.copytree(ref, out)
    tmp = out / ".tmp" / "all"
    tmp.mkdir(parents=True, exist_ok=True)
    first = part_files(out)[0]
    shutil.copy(first, tmp / f"{first.name}.1234.deadbeef.tmp")
    (tmp / "part-00009.parquet.1.abcd.tmp").write_bytes(first.read_bytes()[:100])
    assert len(pd.read_parquet(out)) == 16
    assert ds.dataset(out).count_rows() == 16
    assert duck_count(f"{out}/**/*.parquet") == 16


def test_rerun_of_a_complete_dataset_runs_nothing(tiny, tmp_path, capsys):
    path, ref, _ = tiny
    out = tmp_path / "copy"
    shutil.copytree(ref, out)
    assert main.main(["run", str(path), "--output", str(out)]) == 0
    captured = capsys.readouterr()
    assert "0 instances run now, 16 already done" in captured.out
    assert_same_dataset(out, ref)


def test_kill_9_then_resume_equals_an_uninterrupted_run(tmp_path, capsys):
    path = write_study(tmp_path, "slow", **SLOW, text=None)
    path.write_text(
        path.read_text()
        .replace("D = [1.3, 1.7]", "D = [1.3, 1.5, 1.7]")
        .replace("replicates = 4", "replicates = 8")
    )
    ref = tmp_path / "ref"
    assert main.main(["run", str(path), "--output", str(ref), "--threads", "2"]) == 0
    capsys.readouterr()
    out = tmp_path / "killed"
    with run_until_first_part(path, out, tmp_path / "killed.log") as proc:
        os.kill(proc.pid, signal.SIGSTOP)  # frozen mid-run, still holding its lock
        assert proc.poll() is None, "the run finished before it could be killed"
        # a second run on the same output is refused while the first one runs ...
        assert main.main(["run", str(path), "--output", str(out)]) == 2
        err = error_lines(capsys.readouterr().err)[-1]
        assert "another gearsweep run (pid" in err and f"{proc.pid}" in err
        # ... and so is an overlapping shard
        assert main.main(["run", str(path), "--output", str(out), "--shard", "1/2"]) == 2
        assert "overlaps shard-1-of-2" in capsys.readouterr().err
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    done = len(part_files(out))
    assert 1 <= done < 16, f"{done} parts at the kill"
    # only complete parts are visible to the readers
    assert len(pd.read_parquet(out)) == done * 3
    assert duck_count(f"{out}/**/*.parquet") == done * 3
    status = gearsweep("status", str(out))
    assert f"parts: {done} complete, {16 - done} missing" in status.stdout
    assert main.main(["run", str(path), "--output", str(out)]) == 0
    assert f"{48 - 3 * done} instances run now, {3 * done} already done" in capsys.readouterr().out
    assert_same_dataset(out, ref)
    assert not any((out / ".tmp").rglob("*.tmp"))


def test_shards_filled_by_a_slurm_array_equal_the_unsharded_run(tiny, tmp_path):
    path, ref, _ = tiny
    out = tmp_path / "sharded"
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "gearsweep.study.cli", "run", str(path), "--output", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
            env=cli_env(
                SLURM_ARRAY_TASK_ID=str(task), SLURM_ARRAY_TASK_COUNT="2", SLURM_ARRAY_TASK_MIN="0"
            ),
        )
        for task in (0, 1)
    ]
    outputs = [p.communicate(timeout=300) for p in procs]
    for p, (_stdout, stderr) in zip(procs, outputs, strict=True):
        assert p.returncode == 0, stderr
    assert "(shard 1/2)" in outputs[0][0] and "(shard 2/2)" in outputs[1][0]
    assert_same_dataset(out, ref)
    one = tmp_path / "one-shard"
    proc = gearsweep("run", str(path), "--output", str(one), "--shard", "2/2")
    assert proc.returncode == 0 and "incomplete, 3 of 6 parts" in proc.stdout
    assert sorted(pd.read_parquet(one)["instance"]) == [3, 4, 5, 9, 10, 11, 15]


def test_another_study_is_refused_unless_overwrite(tiny, tmp_path, capsys):
    _, ref, _ = tiny
    out = tmp_path / "copy"
    shutil.copytree(ref, out)
    before = sorted(p.read_bytes() for p in part_files(out))
    other = write_study(tmp_path, "tiny", seed=8)
    assert main.main(["run", str(other), "--output", str(out)]) == 2
    err = error_lines(capsys.readouterr().err)
    assert len(err) == 1 and "holds study 'tiny' (hash" in err[0] and "--overwrite" in err[0]
    assert sorted(p.read_bytes() for p in part_files(out)) == before
    assert main.main(["run", str(other), "--output", str(out), "--overwrite"]) == 0
    capsys.readouterr()
    _, _, study = read_tables(out)
    assert study["study"]["seed"] == 8
    plain = tmp_path / "not-a-dataset"
    plain.mkdir()
    (plain / "notes.txt").write_text("mine")
    assert main.main(["run", str(other), "--output", str(plain), "--overwrite"]) == 2
    assert "not a gearsweep dataset" in capsys.readouterr().err
    assert (plain / "notes.txt").exists()


def test_corrupted_parts_are_detected_and_redone(tiny, tmp_path):
    path, ref, _ = tiny
    out = tmp_path / "corrupt"
    shutil.copytree(ref, out)
    parts = part_files(out)
    data = bytearray(parts[0].read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = bytes(b ^ 0xFF for b in data[mid : mid + 64])
    parts[0].write_bytes(bytes(data))  # flipped bytes in the middle
    # part 1 holds replicate 0 of cell 3 (ids replicate * 4 + cell), whose history is kept
    (out / "_histories" / "part-00001.pq").unlink()  # its history file lost
    parts[2].write_bytes(parts[2].read_bytes()[: len(data) // 3])  # truncated
    shutil.copy(parts[4], parts[3])  # a valid file under the wrong name
    status = gearsweep("status", str(out), "--verify", "--json")
    report = json.loads(status.stdout)
    assert report["parts_broken"] == 4 and report["parts_complete"] == 2
    proc = gearsweep("run", str(path), "--output", str(out))
    assert proc.returncode == 0, proc.stderr
    for k in range(4):
        assert f"part {k} is broken" in proc.stderr
    assert "12 instances run now, 4 already done" in proc.stdout
    assert_same_dataset(out, ref)
    assert json.loads(part_meta(part_files(out)[0])["gearsweep.part"])["rows"] == 3
