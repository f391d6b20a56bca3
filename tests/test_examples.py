"""The notebook API (``gearsweep.Study``, ``maps``, ``sensitivity``, ``compare``, ``basins``,
``refine``) and ``examples/notebook.py``, run top to bottom."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from test_study_common import ROOT, cli_env

import gearsweep
from gearsweep.study.analysis import maps as map_tables


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    out = tmp_path_factory.mktemp("example") / "notebook"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "notebook.py"), str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env=cli_env(),
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_the_example_runs_top_to_bottom(example):
    out, text = example
    assert "plan: 16 instances" in text and "status: 16 instances done" in text
    assert "to add: 48 instances" in text and "64 rows; dte_rms in m" in text
    assert "estimated kernel time:" in text
    status = gearsweep.Study({"name": "notebook", "replicates": 16}).status(out)
    assert status["complete"] and status["instances_done"] == 64


def test_maps_counts_match_the_instance_table(example):
    out, _ = example
    frame = gearsweep.open_table(out)
    table = gearsweep.maps(out, axes=["D", "load"])
    assert len(table) == 4 and set(table.columns) >= {"D", "load", "k", "n", "p", "lo", "hi"}
    assert table["k"].sum() == map_tables.irregular(frame).sum()
    assert table["n"].sum() == map_tables.counted(frame).sum()
    for _, row in table.iterrows():
        cell = frame[(frame["D"] == row["D"]) & (frame["load"] == row["load"])]
        p, lo, hi = map_tables.wilson(map_tables.irregular(cell).sum(), row["n"])
        assert (row["p"], row["lo"], row["hi"]) == (float(p), float(lo), float(hi))
    label = frame["regime"].astype(str).mode()[0]
    regime = gearsweep.maps(out, axes=["D"], of=label)
    assert regime["n"].sum() == len(frame)  # a regime: over every instance
    assert regime["k"].sum() == (frame["regime"] == label).sum() > 0
    rms = gearsweep.maps(out, axes=["load", "D"], of="dte_rms", n_boot=50)
    assert len(rms) == 4 and (rms["facet"] == "").all()
    for _, row in rms.iterrows():
        values = frame.loc[(frame["load"] == row["load"]) & (frame["D"] == row["D"]), "dte_rms"]
        assert row["median"] == np.median(values) and row["lo"] <= row["median"] <= row["hi"]


def test_bad_arguments_are_one_clear_error(example):
    out, _ = example
    with pytest.raises(gearsweep.InputError, match="axes = \\['speed_rph'\\]: allowed"):
        gearsweep.maps(out, axes=["speed_rph"])
    with pytest.raises(gearsweep.InputError, match="of = 'nope': allowed 'irregular'"):
        gearsweep.maps(out, of="nope")
    with pytest.raises(gearsweep.StudyError, match="replicates"):
        gearsweep.Study({"name": "x", "replicates": 0})


def test_the_commands_print_what_the_api_returns(example, capsys):
    """One implementation: ``gearsweep sensitivity`` / ``compare --json`` are the API's tables."""
    import json

    import pandas as pd

    from gearsweep.study.cli import main

    out, _ = example
    other = out.parent / "reseeded"
    opts = ["--resamples", "10", "--permutations", "19", "--seed", "3"]
    assert main.main(["sensitivity", str(out), "--of", "irregular,dte_rms", *opts, "--json"]) == 0
    printed = pd.DataFrame(json.loads(capsys.readouterr().out))
    table = gearsweep.sensitivity(
        out, of=["irregular", "dte_rms"], resamples=10, permutations=19, seed=3, cell_values=False
    )
    assert len(printed) == len(table) > 0
    assert printed["value"].tolist() == [None if pd.isna(v) else v for v in table["value"]]
    assert printed["parameter"].tolist() == table["parameter"].tolist()
    args = ["compare", str(out), str(other), "--of", "dte_rms", "--json", "-o", str(out.parent)]
    assert main.main(args) == 0
    printed = pd.DataFrame(json.loads(capsys.readouterr().out))
    table = gearsweep.compare(out, other, of="dte_rms").table
    assert printed["dp"].tolist() == table["dp"].tolist()
    assert printed["dte_rms_shift"].tolist() == table["dte_rms_shift"].tolist()
    assert main.main(["refine", str(out), "--target-width", "0.3", "--dry-run"]) == 0
    said = capsys.readouterr().out
    plan = gearsweep.refine(out, target_width=0.3, dry_run=True)
    assert f"adds {plan.cells['add'].sum()} instances" in said
