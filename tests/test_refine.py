"""Replicates that grow (issue 11, item 2): replicate-major ids, extensible designs,
``gearsweep refine`` and the detection of datasets of the old cell-major format."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import gearsweep
from gearsweep.study.analysis import maps, refine
from gearsweep.study.cli import main
from gearsweep.study.config import sampling
from gearsweep.study.config.studyfile import load
from gearsweep.study.dataset import layout, record
from gearsweep.study.dataset import schema as dataset_schema
from gearsweep.study.run import refine as refine_run
from gearsweep.study.run.plan import make_plan

DATA = Path(__file__).parent / "data"
TARGET = 0.5


def _bits(value) -> bytes | str:
    arr = np.asarray(value)
    return arr.tobytes() if arr.dtype.kind in "fiub" else repr(value)


def _table(root: Path) -> pd.DataFrame:
    return gearsweep.open_table(root).sort_values("instance").reset_index(drop=True)


def _widths(frame: pd.DataFrame) -> pd.Series:
    """Wilson width of P(irregular) per cell (irregular of the settled, non-diverged)."""
    cell = frame["cell"].to_numpy()
    k = pd.Series(maps.irregular(frame)).groupby(cell).sum()
    m = pd.Series(maps.counted(frame)).groupby(cell).sum()
    return pd.Series(refine.wilson_width(k.to_numpy(), m.to_numpy()), index=k.index)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    """The golden study (4 cells x 4 Sobol replicates): as run, refined to TARGET, and a
    plain run with 16 replicates."""
    tmp = tmp_path_factory.mktemp("refine")
    study = DATA / "golden_study.toml"
    base = tmp / "base"
    assert main.main(["-q", "run", str(study), "--output", str(base)]) == 0
    refined = tmp / "refined"
    shutil.copytree(base, refined)
    assert main.main(["refine", str(refined), "--target-width", str(TARGET)]) == 0
    text = study.read_text().replace("replicates = 4", "replicates = 16")
    (tmp / "g16.toml").write_text(text)
    plain = tmp / "plain16"
    assert main.main(["-q", "run", str(tmp / "g16.toml"), "--output", str(plain)]) == 0
    return study, base, refined, plain


def test_refined_instances_equal_a_plain_run_with_more_replicates(datasets):
    _, base, refined, plain = datasets
    ref, big, before = _table(refined), _table(plain), _table(base)
    assert len(ref) > len(before)  # something was added
    n = ref.groupby("cell").size()
    assert n.max() <= 16 and n.min() < n.max()  # only some cells grew
    # the refined dataset holds replicates 0 .. n_c - 1 of each cell c, ids r * 4 + c
    for c, rows in ref.groupby("cell"):
        assert sorted(rows["replicate"]) == list(range(n[c]))
    assert list(ref["instance"]) == sorted(ref["replicate"] * 4 + ref["cell"])
    same = big.set_index("instance").loc[ref["instance"]].reset_index()
    for name in ref.columns:
        a, b = ref[name].to_numpy(), same[name].to_numpy()
        assert all(_bits(x) == _bits(y) for x, y in zip(a, b, strict=True)), name
    # the instances the study had before are untouched
    old = ref[ref["instance"] < len(before)].reset_index(drop=True)
    for name in before.columns:
        assert all(_bits(x) == _bits(y) for x, y in zip(old[name], before[name], strict=True))


def test_refine_stops_at_the_target(datasets, tmp_path, capsys):
    study, base, refined, _ = datasets
    start, end = _widths(_table(base)), _widths(_table(refined))
    assert (start > TARGET).any() and (end <= TARGET).all()
    n0, n1 = _table(base).groupby("cell").size(), _table(refined).groupby("cell").size()
    assert (n1[start <= TARGET] == n0[start <= TARGET]).all()  # cells that met it: no more
    assert (n1[start > TARGET] > n0[start > TARGET]).all()
    rounds = json.loads((refined / "_study.json").read_text())["rounds"]
    again = tmp_path / "again"
    shutil.copytree(refined, again)
    capsys.readouterr()
    assert main.main(["refine", str(again), "--target-width", str(TARGET)]) == 0
    out = capsys.readouterr()
    assert "every cell's Wilson 95 % interval of P(irregular) is at most 0.5 wide" in out.out
    # nothing to compute: no empty run summary before the answer
    assert "instances run now" not in out.out and "refine round" not in out.err
    assert json.loads((again / "_study.json").read_text())["rounds"] == rounds
    # `gearsweep run` on a refined dataset: nothing to do, nothing moved aside
    assert main.main(["run", str(study), "--output", str(again)]) == 0
    out = capsys.readouterr()
    assert "0 instances run now" in out.out and "complete" in out.out and "moved" not in out.err
    assert gearsweep.open_table(again).shape[0] == n1.sum()


def test_refine_budget_and_growth_refusals(datasets, tmp_path, capsys):
    _, base, _, _ = datasets
    small = tmp_path / "small"
    shutil.copytree(base, small)
    capsys.readouterr()
    # cell 0 needs 16 (Sobol: a power of two), which does not fit into 20 instances
    code = main.main(["refine", str(small), "--target-width", "0.5", "--max-instances", "20"])
    assert code == refine_run.EXIT_TARGET_MISSED == 4  # the target missed: scripts can tell
    out = capsys.readouterr().out
    assert "target width missed (exit 4)" in out and "instances run now" not in out
    assert "the budget of 20 instances (--max-instances) is spent" in out
    assert "rounds" not in json.loads((small / "_study.json").read_text())
    assert main.main(["refine", str(small), "--target-width", "1.5"]) == 2
    assert "--target-width 1.5: allowed 0 < width < 1" in capsys.readouterr().err
    content = json.loads((small / "_study.json").read_text())
    content["study"]["sampling"]["method"] = "lhs"
    record.update_study_file(small, content)  # a record of an lhs study (with its hash)
    assert main.main(["refine", str(small)]) == 2
    err = capsys.readouterr().err
    assert "method = 'lhs'" in err and "replicates cannot be added" in err
    assert len(err.strip().splitlines()) == 1


def test_a_recorded_round_is_completed_on_resume(datasets, tmp_path, capsys):
    """An interrupted refinement (the round recorded, its parts not all written) is finished
    by the next `gearsweep refine`, equal to the uninterrupted one."""
    _, base, refined, _ = datasets
    resumed = tmp_path / "resumed"
    shutil.copytree(base, resumed)
    content = json.loads((refined / "_study.json").read_text())
    record.update_study_file(resumed, content)  # the round is recorded, nothing computed
    assert gearsweep.open_table(resumed).shape[0] == len(_table(base))  # readers: done parts
    capsys.readouterr()
    assert main.main(["refine", str(resumed), "--target-width", str(TARGET)]) == 0
    out = capsys.readouterr()
    assert f"{len(_table(refined)) - len(_table(base))} instances run now" in out.out
    a, b = _table(resumed), _table(refined)
    assert a.shape == b.shape
    for name in a.columns:
        assert all(_bits(x) == _bits(y) for x, y in zip(a[name], b[name], strict=True)), name


def test_readers_handle_cells_with_different_n(datasets):
    _, _, refined, _ = datasets
    frame = _table(refined)
    n = frame.groupby("cell").size()
    ds = gearsweep.open_dataset(refined)
    assert ds.sizes["replicate"] == n.max() and ds.attrs["n_instances"] == len(frame)
    small = int(n.idxmin())
    d_i, l_i = np.unravel_index(small, (2, 2))
    rms = ds["dte_rms"].isel(D=d_i, load=l_i).to_numpy()
    assert np.isfinite(rms[: n.min()]).all() and np.isnan(rms[n.min() :]).all()
    from gearsweep.study.dataset import read

    assert read.load(refined).n == len(frame)


def _old_format_dataset(root: Path) -> Path:
    """A dataset of format 1 (cell-major ids), from the golden table written that way."""
    plan = make_plan(load(DATA / "golden_study.toml"))
    table = pq.read_table(DATA / "golden_study_cell_major.parquet")
    table = table.sort_by("instance")
    content = dict(plan.content, format=layout.FORMAT_CELL_MAJOR, n_parts=1, part_size=16)
    content.pop("keying")
    part = {
        "index": 0,
        "start": 0,
        "stop": 16,
        "rows": 16,
        "checksum": dataset_schema.digest(table),
    }
    meta = {"gearsweep.study_hash": content["hash"], "gearsweep.part": part}
    (root / "instances").mkdir(parents=True)
    pq.write_table(layout.with_metadata(table, meta), root / "instances" / "part-00000.parquet")
    (root / "_study.json").write_text(json.dumps(content))
    return root


def test_old_cell_major_dataset_is_readable_but_not_resumed(tmp_path, capsys):
    root = _old_format_dataset(tmp_path / "old")
    frame = gearsweep.open_table(root)
    assert len(frame) == 16 and list(frame.sort_values("instance")["cell"]) == [
        i // 4 for i in range(16)
    ]
    assert main.main(["status", str(root), "--verify"]) == 0
    assert "16 of 16 instances done" in capsys.readouterr().out
    study = DATA / "golden_study.toml"
    for args in (["run", str(study), "--output", str(root)], ["refine", str(root)]):
        assert main.main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "old cell-major format gearsweep-dataset/1" in err
    assert json.loads((root / "_study.json").read_text())["format"] == layout.FORMAT_CELL_MAJOR


@pytest.mark.parametrize("method", ["random", "sobol", "halton"])
def test_extensible_designs_keep_their_first_points(method):
    options = {"method": method, "scramble": True, "strength": 1, "optimization": "none"}
    assert sampling.growth_refusal(options, 3) is None
    short = sampling.unit_draws(options, 3, 8, seed=5, cell=2)
    for longer in (9, 16, 100):
        assert np.array_equal(sampling.unit_draws(options, 3, longer, seed=5, cell=2)[:8], short)


def test_lhs_saltelli_and_optimized_designs_refuse_growth():
    lhs = {"method": "lhs", "scramble": True, "strength": 1, "optimization": "none"}
    short = sampling.unit_draws(lhs, 2, 8, seed=5, cell=0)
    assert not np.array_equal(sampling.unit_draws(lhs, 2, 16, seed=5, cell=0)[:8], short)
    assert "cannot be added" in sampling.growth_refusal(lhs, 2)
    assert "cannot be added" in sampling.growth_refusal(dict(lhs, method="saltelli"), 2)
    assert "cannot be added" in sampling.growth_refusal(
        dict(lhs, method="sobol", optimization="random-cd"), 2
    )


def test_partition_of_rounds_and_next_counts():
    before, after = np.array([4, 4, 4]), np.array([8, 4, 6])
    ids = layout.round_ids(before, after)
    cell, rep = layout.cell_replicate(ids, 3)
    assert sorted(zip(cell.tolist(), rep.tolist(), strict=True)) == [
        (0, 4), (0, 5), (0, 6), (0, 7), (2, 4), (2, 5)
    ]  # fmt: skip
    content = {"format": layout.FORMAT, "n_cells": 3, "replicates": 4, "part_size": 5}
    content.update(n_instances=18, rounds=[{"counts": after.tolist()}])
    parts = layout.partition(content)
    assert [len(p) for p in parts] == [5, 5, 2, 5, 1]
    assert sorted(np.concatenate(parts).tolist()) == sorted([*range(12), *ids.tolist()])
    for p in parts:  # stored by (cell, replicate)
        c, r = layout.cell_replicate(p, 3)
        assert list(zip(c, r, strict=True)) == sorted(zip(c, r, strict=True))
    # k = 0 of 4: Wilson width 0.49; 0.1 needs 35, capped at 4 x per round; Sobol: powers of 2
    new = refine.next_counts(np.array([4, 400]), np.array([0, 200]), 0.1, 1000, pow2=False)
    assert new.tolist() == [16, 400]
    assert refine.required_n(0, 4, 0.1) == 35
    assert float(refine.wilson_width(0, 35)) <= 0.1 < float(refine.wilson_width(0, 34))
    assert refine.next_counts(np.array([4]), np.array([0]), 0.3, 100, pow2=True).tolist() == [16]
    assert refine.next_counts(np.array([4]), np.array([0]), 0.3, 3, pow2=False).tolist() == [7]
