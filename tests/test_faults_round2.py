"""Faults, round two (issue 26; the table is in docs/study.md, "Faults and what happens").

Each case is built from the adversarial round's report: a user's folder given as ``report -o``
or ``run -o`` (never deleted), hand-edited dataset records (detected), exact integer keys,
duplicate grid values spelled differently, FIFOs where files belong (refused, never opened),
and inputs that used to end in a traceback. ``FAULTS`` lists the classes and the test of each.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from test_study_common import cli_env, gearsweep, tiny_dataset, write_study
from test_study_common import copy_dataset as _copy
from test_study_common import one_error_line as _one_line
from test_study_common import run_main as _main

from gearsweep.errors import InputError
from gearsweep.study.config import studyfile

#: fault class -> [(fault, test that injects it)]
FAULTS: dict[str, list[tuple[str, str]]] = {
    "1 data loss": [
        (
            "report -o onto a user's folder of .html/.png/.csv files",
            "test_report_replaces_only_reports",
        ),
        (
            "run -o onto a folder holding instances/thesis_data.csv, with and without --overwrite",
            "test_overwrite_deletes_only_the_datasets_own_files",
        ),
        ("continuation name '../../victim', '/abs', 'tiny\\n'", "test_names_are_checked_whole"),
    ],
    "2 silent wrong results": [
        (
            "_study.json hand-edited: reversed grid D, resolved_model.load, history_instances",
            "test_edited_record_is_detected",
        ),
        (
            "a record without its hash (older): the rows' own grid values checked against it",
            "test_edited_record_is_detected",
        ),
        ("a stray history file of a part that keeps none", "test_stray_history_file_is_reported"),
        ("study name 'tiny\\n'", "test_names_are_checked_whole"),
        (
            "integer keys through float(): seed=9007199254740993, 2**62+1, study-file seed",
            "test_integer_keys_are_exact",
        ),
        (
            "duplicate grid values spelled differently: '1.3'/1.3, auto/AUTO, 20/'20'",
            "test_duplicate_grid_values_compared_resolved",
        ),
        ("compare of a D x speed dataset with a D-only one", "test_compare_says_what_it_pools"),
        (
            "open_dataset of a dt grid axis: the requested dt kept, the dt used dropped",
            "test_open_dataset_keeps_the_dt_used",
        ),
        (
            "basins on a study whose instances all start at equilibrium",
            "test_analyses_on_a_choice_axis",
        ),
        (
            "a grid cell with wm_phases = 'zero' and replicates > 1: identical replicates",
            "test_duplicate_grid_values_compared_resolved",
        ),
    ],
    "3 hangs": [
        ("a FIFO as the study file, in .locks/, as a part file", "test_fifos_are_never_opened"),
    ],
    "4 tracebacks": [
        (
            "integer keys given inf / nan / 400-digit literals (CLI, study file, API)",
            "test_integer_keys_are_exact",
        ),
        ("5,000-deep TOML, 100,000-deep _study.json", "test_deep_nesting_is_one_line"),
        (
            "continuation files: values = 5, axis = 5, grid = 5, an axis on [grid], deep TOML",
            "test_continuation_files_of_wrong_types",
        ),
        (
            "bench --sizes/--threads abc, --repeat -1; --seed -1 and --of , on the analyses",
            "test_bad_options_are_one_line",
        ),
        (
            "SLURM_ARRAY_TASK_STEP=0; run_ensemble(device=None)",
            "test_bad_shard_step_and_device",
        ),
        (
            "report, sensitivity, compare, basins on a choice-valued grid axis",
            "test_analyses_on_a_choice_axis",
        ),
        ("Ctrl-C while the commands load (before main's try)", "test_ctrl_c_while_loading"),
        ("a second SIGINT while a stopped run shuts down (exit -2)", "test_second_sigint"),
    ],
    "5 degraded": [
        ("resolve(n=2**24) ran out of memory", "test_resolve_refuses_above_its_memory_limit"),
        (
            "kill -9 during report leaves .NAME.building-* / .old-*: removed on the next start",
            "test_report_replaces_only_reports",
        ),
        ("np.array(1.5) as a setting; open_table(None)", "test_zero_d_settings_and_no_path"),
        (
            "report / basins write before refusing a flag; basins --tol nan/-1; -o '' and "
            "--dask '' taken as absent",
            "test_refusals_write_nothing",
        ),
        (
            "compare / basins (sensitivity) -o where the file system refuses: exit 3, not 2",
            "test_output_the_file_system_refuses",
        ),
        (
            "export --netcdf on a full disk: HDF5's tracebacks, a crash (rc -11), .x.nc.tmp left",
            "test_export_leaves_no_tmp",
        ),
        ("a full disk left partial CSVs (compare, basins, report)", "test_csvs_are_atomic"),
        (
            "Dask worker with --nthreads 2: a process's tasks compute one at a time",
            "test_dask_tasks_of_a_process_run_one_at_a_time",
        ),
        (
            "a real Dask worker with --nthreads 2 (every task failed on a Warp codegen race)",
            "test_dask_worker_with_two_threads",
        ),
        (
            "a killed Dask scheduler: ~30 logged traceback lines and 'N parts failed'",
            "test_killed_dask_scheduler_is_one_line",
        ),
    ],
}


def test_every_listed_fault_has_its_test():
    names = {t for cases in FAULTS.values() for _, t in cases}
    assert all(callable(globals().get(n)) for n in names), sorted(names - set(globals()))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny study (16 instances, 6 parts) run once; tests copy its dataset."""
    return tiny_dataset(tmp_path_factory, "faults2")


_TEXT = {"capture_output": True, "text": True, "check": True}


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# --- 1 data loss -------------------------------------------------------------------------------


def test_report_replaces_only_reports(tiny, tmp_path, capsys):
    _, src = tiny
    user = tmp_path / "site"
    user.mkdir()
    for name in ("index.html", "talk.html", "fig.png", "fig.svg", "data.csv", "meta.json"):
        (user / name).write_text(f"my {name}")
    before = _snapshot(user)
    code, _, err = _main(capsys, "report", str(src), "-o", str(user))
    assert code == 2 and "not a gearsweep report" in _one_line(err)
    assert _snapshot(user) == before and not list(tmp_path.glob(".site.building-*"))
    report = tmp_path / "r"
    code, _, err = _main(capsys, "report", str(src), "-o", str(report))
    assert code == 0, err
    assert (report / ".gearsweep-report").is_file()
    (report / "mine.txt").write_text("a report folder is the report's: replaced whole")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], **_TEXT)
    pid = int(dead.stdout)  # a process that has ended: its builds were killed
    for stale in (f".r.building-{pid}-1", f".r.old-{pid}-2", f".r.building-{os.getpid()}-3"):
        (tmp_path / stale).mkdir()
    code, _, err = _main(capsys, "report", str(src), "-o", str(report))
    assert code == 0 and not (report / "mine.txt").exists() and (report / "index.html").is_file()
    left = sorted(p.name for p in tmp_path.glob(".r.*"))
    assert left == [f".r.building-{os.getpid()}-3"]  # a live process's build is kept


def test_overwrite_deletes_only_the_datasets_own_files(tiny, tmp_path, capsys):
    study, src = tiny
    results = tmp_path / "results"
    (results / "instances").mkdir(parents=True)
    (results / "instances" / "thesis_data.csv").write_text("a,b\n1,2\n")
    for extra in ([], ["--overwrite"]):
        code, _, err = _main(capsys, "run", str(study), "--output", str(results), *extra)
        line = _one_line(err)
        assert code == 2 and "not a gearsweep dataset" in line and "--output" in line
        assert (results / "instances" / "thesis_data.csv").read_text() == "a,b\n1,2\n"
    # a real dataset with a user's files beside its own: --overwrite deletes only its own
    root = _copy(src, tmp_path / "d")
    (root / "_study.json").unlink()
    (root / "instances" / "thesis_data.csv").write_text("mine")
    (root / "_histories" / "notes.txt").write_text("mine too")
    code, _, err = _main(capsys, "run", str(study), "--output", str(root))
    assert code == 2 and "no _study.json (damaged)" in _one_line(err)
    code, out, err = _main(capsys, "run", str(study), "--output", str(root), "--overwrite")
    assert code == 0 and "complete, 6 of 6 parts" in out, err
    assert "left 2 entries that are not its own" in err and "thesis_data.csv" in err
    kept = sorted(p.name for p in (root / ".stray").rglob("*") if p.is_file())
    assert kept == ["notes.txt.stray", "thesis_data.csv.stray"]
    moved = next((root / ".stray").rglob("thesis_data.csv.stray"))
    assert moved.read_text() == "mine"


NAMED = """\
name = {name}
replicates = 1

[model]
n_max = 6

[integration]
warmup_periods = 1
record_periods = 1

[continuation]
axis = "speed_rph"
values = [12000, 18000]
"""


@pytest.mark.parametrize("name", ['"../../../victim"', '"/tmp/victim"', '"tiny\\n"', '"a/b"'])
def test_names_are_checked_whole(tmp_path, name):
    path = tmp_path / "c.toml"
    path.write_text(NAMED.format(name=name))
    with pytest.raises(InputError) as info:
        studyfile.load(path)
    assert "is not a valid study name" in str(info.value)
    body = NAMED.format(name=name).split("[continuation]")[0]
    with pytest.raises(InputError) as info:
        studyfile.loads(body)
    assert "is not a valid study name" in str(info.value)
    assert json.dumps(str(info.value))  # one line, JSON-safe


# --- 2 silent wrong results --------------------------------------------------------------------


def _edit(root: Path, change, *, keep_hash: bool = True) -> None:
    path = root / "_study.json"
    content = json.loads(path.read_text())
    change(content)
    if not keep_hash:
        content.pop("record_hash")
    path.write_text(json.dumps(content, indent=2))


def _reverse_d(c: dict) -> None:
    c["study"]["grid"]["D"] = c["study"]["grid"]["D"][::-1]


EDITS = {
    "reversed D": _reverse_d,
    "load": lambda c: c["study"]["resolved_model"].update(load=300.0),
    "history_instances": lambda c: c.update(history_instances=[]),
}


@pytest.mark.parametrize("edit", list(EDITS))
def test_edited_record_is_detected(tiny, tmp_path, capsys, edit):
    import gearsweep as api

    _, src = tiny
    root = _copy(src, tmp_path / "d")
    assert "record_hash" in json.loads((root / "_study.json").read_text())
    _edit(root, EDITS[edit])
    for args in (
        ["status", str(root), "--verify"],
        ["export", str(root), "--netcdf", str(tmp_path / "x.nc")],
    ):
        code, _, err = _main(capsys, *args)
        line = _one_line(err)
        assert code == 2 and "was changed after gearsweep wrote it" in line, line
    with pytest.raises(InputError, match="was changed after gearsweep wrote it"):
        api.open_dataset(root)
    if edit != "reversed D":
        return
    # an older record has no hash: the rows' own grid values are checked against it
    root = _copy(src, tmp_path / "old")
    _edit(root, _reverse_d, keep_hash=False)
    code, out, _ = _main(capsys, "status", str(root), "--verify")
    assert code == 0 and "broken part 0: row 0 (cell 0) holds D = 1.3, the record 1.7" in out
    assert "incomplete" in out
    with pytest.raises(InputError, match=r"part 0 .* is broken \(row 0 \(cell 0\) holds D = 1.3"):
        api.open_dataset(root)


def test_stray_history_file_is_reported(tiny, tmp_path, capsys):
    import pandas as pd

    _, src = tiny
    root = _copy(src, tmp_path / "d")
    content = json.loads((root / "_study.json").read_text())
    hist = sorted((root / "_histories").iterdir())
    assert content["n_parts"] == 6 and len(hist) < 6  # some parts keep no history
    names = {p.name for p in hist}
    free = next(f"part-{k:05d}.pq" for k in range(6) if f"part-{k:05d}.pq" not in names)
    shutil.copy(hist[0], root / "_histories" / free)
    code, out, _ = _main(capsys, "status", str(root))
    assert code == 0 and f"not a part of this study: _histories/{free}" in out
    assert "incomplete" in out
    n_before = len(pd.read_parquet(src / "_histories"))
    study = tmp_path / "tiny.toml"
    shutil.copy(Path(str(tiny[0])), study)
    code, out, err = _main(capsys, "run", str(study), "--output", str(root))
    assert code == 0 and "complete, 6 of 6 parts" in out and "moved 1 entries" in err
    assert len(pd.read_parquet(root / "_histories")) == n_before


# --- 3 hangs -----------------------------------------------------------------------------------


def _within(seconds: float, call):
    """``call()``'s result; fails where it does not return within ``seconds`` (a hang)."""
    got: list = []
    thread = threading.Thread(target=lambda: got.append(call()), daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), "hangs"
    return got[0]


def test_fifos_are_never_opened(tiny, tmp_path, capsys):
    study, src = tiny
    fifo = tmp_path / "study.toml"
    os.mkfifo(fifo)
    code, _, err = _within(20, lambda: _main(capsys, "run", str(fifo), "-o", str(tmp_path / "x")))
    assert code == 2 and "is not a regular file" in _one_line(err)
    root = _copy(src, tmp_path / "d")
    (root / ".locks").mkdir(exist_ok=True)
    os.mkfifo(root / ".locks" / "all.lock")
    code, out, _ = _within(20, lambda: _main(capsys, "status", str(root)))
    assert code == 0 and "6 complete" in out
    part = root / "instances" / "part-00002.parquet"
    part.unlink()
    os.mkfifo(part)
    code, out, _ = _within(20, lambda: _main(capsys, "status", str(root), "--verify"))
    assert code == 0 and "broken part 2: not a regular file" in out
    os.unlink(root / ".locks" / "all.lock")
    code, out, err = _within(120, lambda: _main(capsys, "run", str(study), "-o", str(root)))
    assert code == 0 and "moved 1 entries" in err and "instances/part-00002.parquet" in err
    assert "complete, 6 of 6 parts" in out


def test_integer_keys_are_exact(tmp_path, capsys):
    import numpy as np

    from gearsweep.study.config import design, keys

    assert keys.resolve({"seed": "9007199254740993"})["seed"][0] == 9007199254740993
    assert keys.resolve({"seed": 2**62})["seed"][0] == 2**62
    for value in (2**62 + 1, "4611686018427387905"):
        with pytest.raises(InputError, match="is out of range: allowed 0 <= seed <= 46116"):
            keys.resolve({"seed": value})
    for value in ("inf", "nan", np.inf, float("nan"), "1" * 400, 10**400, "1e999999999"):
        with pytest.raises(InputError) as info:
            keys.resolve({"teeth": value})
        msg = str(info.value)
        assert "key 'teeth'" in msg and "8 <= teeth <= 500" in msg and len(msg) < 140, msg
    with pytest.raises(InputError, match="'teeth' = 10000000000000000000000000000000 is out of"):
        keys.resolve({"teeth": 10**31})
    for args in (["--set", "teeth=inf"], ["--set", "teeth=" + "9" * 400]):
        code, out, err = _main(capsys, "simulate", *args)
        assert code == 2 and "8 <= teeth <= 500" in _one_line(err) and out == ""
    # a study file: the seed exact, a bad integer labelled with its own table
    text = 'name = "s"\nseed = 9007199254740993\n[model]\nn_max = 6\n'
    study = studyfile.loads(text)
    assert design.build_design(study).cell_cols["seed"][0] == 9007199254740993
    with pytest.raises(InputError, match=r"\[model\]: key 'teeth' = nan is out of range"):
        studyfile.loads('name = "s"\n[model]\nteeth = nan\n')


@pytest.mark.parametrize(
    "axis",
    ['D = ["1.3", 1.3]', 'dt = ["auto", "AUTO"]', 'teeth = [20, "20"]', "load = [150, 150.0]"],
)
def test_duplicate_grid_values_compared_resolved(axis):
    text = f'name = "s"\nreplicates = 2\n[model]\nn_max = 6\n[grid]\n{axis}\n'
    with pytest.raises(InputError, match="appears twice on the axis"):
        studyfile.loads(text)
    # identical replicates in some cells: refused like the same setting in [model]
    zero = 'name = "s"\nreplicates = 2\n[grid]\nwm_phases = ["random", "zero"]\n'
    with pytest.raises(InputError, match=r"\[grid\] wm_phases: 'zero' with replicates > 1"):
        studyfile.loads(zero)
    assert studyfile.loads(zero.replace("replicates = 2", "replicates = 1")).n_cells == 2


# --- 4 tracebacks ------------------------------------------------------------------------------


def test_deep_nesting_is_one_line(tiny, tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text('name = "deep"\nx = ' + "[" * 5000 + "]" * 5000 + "\n")
    code, _, err = _main(capsys, "run", str(deep), "-o", str(tmp_path / "x"))
    assert code == 2 and "nested too deeply" in _one_line(err)
    root = _copy(tiny[1], tmp_path / "d")
    (root / "_study.json").write_text("[" * 100_000 + "]" * 100_000)
    code, _, err = _main(capsys, "status", str(root))
    assert code == 2 and "_study.json is unreadable" in _one_line(err)


_CONT = NAMED.format(name='"c"').split("[continuation]")[0]


@pytest.mark.parametrize(
    "body, needle",
    [
        ('[continuation]\naxis = "speed_rph"\nvalues = 5\n', "values = 5: allowed a list"),
        ("[continuation]\naxis = 5\nvalues = [1.0, 2.0]\n", "axis = 5: allowed a model key"),
        (
            '[grid]\nload = [0.0, 1.0]\n[continuation]\naxis = "load"\nvalues = [1.0, 2.0]\n',
            "axis = 'load': allowed a model key that is neither in [model] nor in [grid]",
        ),
        ("continuation = 5\n", "[continuation] = 5: allowed a [continuation] table"),
        ("x = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
    ],
)
def test_continuation_files_of_wrong_types(tmp_path, capsys, body, needle):
    path = tmp_path / "c.toml"
    path.write_text(_CONT.replace("replicates = 1\n", "replicates = 1\n" + body, 1))
    code, out, err = _main(capsys, "continuation", str(path), "-o", str(tmp_path / "o"))
    line = _one_line(err)
    assert code == 2 and needle in line and out == "", err
    assert not (tmp_path / "o").exists()
    top = tmp_path / "g.toml"  # a top-level grid = 5: the study file's own rule
    top.write_text(
        'name = "g"\ngrid = 5\n[continuation]\naxis = "speed_rph"\nvalues = [1.0, 2.0]\n'
    )
    code, _, err = _main(capsys, "continuation", str(top))
    assert code == 2 and "'grid' must be a table ([grid]), not 5" in _one_line(err)


def test_resolve_refuses_above_its_memory_limit():
    import gearsweep
    from gearsweep.study.config import keys

    held = sum(col.nbytes for col in keys.resolve({}, 1024).values()) / 1024  # B per instance
    assert held * keys.MAX_INSTANCES <= 2 * 2**30, (held, keys.MAX_INSTANCES)  # 2 GiB held
    for n in (keys.MAX_INSTANCES + 1, 2**24):
        with pytest.raises(InputError) as info:
            gearsweep.resolve({"D": 1.3}, n)
        assert f"n = {n} instances: allowed 1 <= n <= {keys.MAX_INSTANCES}" in str(info.value)
        assert "\n" not in str(info.value)


def test_bad_options_are_one_line(tiny, capsys):
    _, src = tiny
    cases = [
        (["bench", "--sizes", "abc"], "--sizes 'abc'"),
        (["bench", "--threads", "abc"], "--threads 'abc'"),
        (["bench", "--sizes", "0"], "integers >= 1"),
        (["bench", "--repeat", "-1"], "--repeat -1"),
        (["bench", "--target", "nan"], "--target nan"),
        (["sensitivity", str(src), "--seed", "-1"], "--seed -1"),
        (["compare", str(src), str(src), "--seed", "-1"], "--seed -1"),
        (["sensitivity", str(src), "--of", ","], "--of ',' names nothing"),
        (["compare", str(src), str(src), "--of", ","], "--of ',' names nothing"),
    ]
    for args, needle in cases:
        code, out, err = _main(capsys, *args)
        assert code == 2 and needle in _one_line(err) and out == "", args


def test_bad_shard_step_and_device():
    import gearsweep as api
    from gearsweep.study.config import keys
    from gearsweep.study.run import plan

    env = {"SLURM_ARRAY_TASK_ID": "3", "SLURM_ARRAY_TASK_COUNT": "4", "SLURM_ARRAY_TASK_STEP": "0"}
    with pytest.raises(InputError, match="SLURM_ARRAY_TASK_STEP=0: allowed a step >= 1"):
        plan.parse_shard(None, env)
    cols = keys.resolve({"warmup_periods": 1, "record_periods": 1}, 2)
    with pytest.raises(InputError, match="device = None is not a device name"):
        api.run_ensemble(cols, [0, 1], device=None)


CHOICE = """\
name = "{name}"
replicates = 2

[model]
n_max = 6

[grid]
{axes}

[integration]
warmup_periods = 2
record_periods = 2
"""


def _choice_study(tmp_path: Path, name: str, axes: str) -> Path:
    study = tmp_path / f"{name}.toml"
    study.write_text(CHOICE.format(name=name, axes=axes))
    return study


def test_analyses_on_a_choice_axis(tmp_path, capsys):
    study = _choice_study(tmp_path, "choice", 'contact = ["linear", "hertz"]\nD = [1.3, 1.7]')
    root = tmp_path / "ch"
    code, _, err = _main(capsys, "run", str(study), "-o", str(root))
    assert code == 0, err
    for args, made in (
        (["sensitivity", str(root), "-o", str(tmp_path / "s")], "s/sensitivity.csv"),
        (["compare", str(root), str(root), "-o", str(tmp_path / "c")], "c/compare.csv"),
        (["basins", str(root), "-o", str(tmp_path / "b")], "b/basins.csv"),
        (["report", str(root), "-o", str(tmp_path / "r")], "r/index.html"),
    ):
        code, out, err = _main(capsys, *args)
        assert code == 0 and "Traceback" not in err, err
        assert (tmp_path / made).is_file()
        if args[0] == "basins":  # every instance started at the equilibrium: said so
            assert "cells start every instance from one state" in err
    assert "contact" in (tmp_path / "s" / "sensitivity.csv").read_text()
    code, _, err = _main(capsys, "report", str(root), "--bifurcation", "contact")
    assert code == 2 and "takes choices, not numbers" in _one_line(err)


def test_open_dataset_keeps_the_dt_used(tmp_path, capsys):
    from gearsweep.study.dataset import labelled

    study = tmp_path / "dtg.toml"
    study.write_text(
        'name = "dtg"\nreplicates = 2\n[model]\nn_max = 6\n[integration]\nwarmup_periods = 1\n'
        "record_periods = 1\n[grid]\ndt = [1e-6, 5e-7]\n"
    )
    code, _, err = _main(capsys, "run", str(study), "-o", str(tmp_path / "d"))
    assert code == 0, err
    table = labelled.open_table(tmp_path / "d")
    ds = labelled.open_dataset(tmp_path / "d")
    assert list(ds["dt"].values) == [1e-6, 5e-7]  # the requested steps label the axis
    for row in table.itertuples():
        assert ds["dt_used"].values[row.cell, row.replicate] == row.dt != row.dt_requested
    assert ds["dt_used"].attrs["units"] == "s" and "used" in ds["dt_used"].attrs["description"]
    assert "used" not in ds["dt"].attrs["description"]  # the coordinate is the request


def test_an_auto_level_on_a_numeric_grid_axis_reads_back(tmp_path, capsys):
    """``dt = ["auto", 5e-7]``: the 'auto' level is NaN in ``dt_requested``; the readers'
    check of the rows' grid values against the record must accept it (it refused every such
    dataset as broken)."""
    study = tmp_path / "dta.toml"
    study.write_text(
        'name = "dta"\nreplicates = 1\n[model]\nn_max = 6\n[integration]\nwarmup_periods = 1\n'
        'record_periods = 1\n[grid]\ndt = ["auto", 5e-7]\n'
    )
    code, _, err = _main(capsys, "run", str(study), "-o", str(tmp_path / "d"))
    assert code == 0, err
    from gearsweep.study.dataset.labelled import open_table

    table = open_table(tmp_path / "d")
    assert math.isnan(table["dt_requested"][0]) and table["dt_requested"][1] == 5e-7
    code, _, err = _main(capsys, "status", str(tmp_path / "d"), "--verify")
    assert code == 0, err


def test_compare_says_what_it_pools(tmp_path, capsys):
    both = _choice_study(tmp_path, "both", "D = [1.3, 1.7]\nspeed_rph = [12000, 18000]")
    only = _choice_study(tmp_path, "only", "D = [1.3, 1.7]")
    for study in (both, only):
        code, _, err = _main(capsys, "run", str(study), "-o", str(tmp_path / study.stem))
        assert code == 0, err
    a, b = str(tmp_path / "both"), str(tmp_path / "only")
    code, out, err = _main(capsys, "compare", a, b, "-o", str(tmp_path / "c"), "--json")
    assert code == 0
    warning = [ln for ln in err.splitlines() if ln.startswith("gearsweep: warning:")]
    assert len(warning) == 1 and "also varies speed_rph" in warning[0]
    assert "compared on D only" in warning[0] and "A (" in warning[0]
    rows = json.loads(out)
    assert [r["n_a"] for r in rows] == [4, 4] and [r["n_b"] for r in rows] == [2, 2]


def test_ctrl_c_while_loading(capsys, monkeypatch):
    import importlib

    def interrupted(name):
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib, "import_module", interrupted)
    code, out, err = _main(capsys, "keys")
    assert code == 130 and "interrupted" in err and "Traceback" not in err and out == ""
    # the console script imports only light modules before main's try
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import gearsweep.study.cli.main"],
        capture_output=True,
        text=True,
        env=cli_env(),
    )
    loaded = {ln.split("|")[-1].strip() for ln in proc.stderr.splitlines() if "|" in ln}
    assert not {"numpy", "pandas", "warp", "matplotlib"} & loaded, sorted(loaded)


def test_zero_d_settings_and_no_path():
    import numpy as np

    import gearsweep as api
    from gearsweep.study.config import keys

    cols = keys.resolve({"D": np.array(1.5), "teeth": np.array(20), "contact": np.array("hertz")})
    assert cols["D_pinion"][0] == 1.5 and cols["teeth_gear"][0] == 20
    assert cols["contact"][0] == "hertz"
    for bad in (None, 5):
        with pytest.raises(InputError, match="is not a path"):
            api.open_table(bad)


def test_refusals_write_nothing(tiny, tmp_path, capsys):
    study, src = tiny
    cases = [
        (["report", str(src), "-o", str(tmp_path / "r"), "--axes", "nope"], "nope"),
        (["basins", str(src), "-o", str(tmp_path / "b"), "--cell", "99"], "--cell 99"),
        (["basins", str(src), "-o", str(tmp_path / "b"), "--tol", "nan"], "--tol nan"),
        (["basins", str(src), "-o", str(tmp_path / "b"), "--tol", "-1"], "--tol -1.0"),
        (["run", str(study), "-o", ""], "--output '' is empty"),
        (["run", str(study), "-o", str(tmp_path / "d"), "--dask", ""], "--dask '' is empty"),
    ]
    for args, needle in cases:
        code, out, err = _main(capsys, *args)
        assert code == 2 and needle in _one_line(err) and out == "", (args, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_output_the_file_system_refuses(tiny, tmp_path, capsys):
    _, src = tiny
    (tmp_path / "afile").write_text("x")
    target = str(tmp_path / "afile" / "out")
    for args in (["compare", str(src), str(src)], ["basins", str(src)]):  # common.out_dir
        code, out, err = _main(capsys, *args, "-o", target)
        line = _one_line(err)
        assert code == 3 and "afile/out" in line and "a file stands where a folder" in line, line
    assert (tmp_path / "afile").read_text() == "x"


def test_dask_tasks_of_a_process_run_one_at_a_time():
    import time

    from gearsweep.study.run import cluster

    running, seen = [0], []
    guard = threading.Lock()

    def call():
        with guard:
            running[0] += 1
            seen.append(running[0])
        time.sleep(0.1)
        with guard:
            running[0] -= 1
        return [1]

    threads = [threading.Thread(target=cluster.one_at_a_time, args=(call,)) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert seen == [1, 1, 1, 1]


@contextlib.contextmanager
def _cluster(tmp_path: Path, nthreads: int):
    """A ``dask scheduler`` and one worker with ``nthreads`` threads on 127.0.0.1; yields
    (address, the scheduler's process)."""
    pytest.importorskip("distributed")
    import distributed
    from test_study_dask import _dask, _free_port

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = ["--host", "127.0.0.1", "--no-dashboard"]
    worker = ["worker", address, "--nthreads", str(nthreads), "--no-nanny", "--death-timeout", "10"]
    procs = []
    try:
        for name, args in (
            ("scheduler", ["scheduler", "--port", str(port), *common]),
            ("worker", [*worker, *common]),
        ):
            log = open(tmp_path / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
            procs.append(subprocess.Popen(_dask(*args), stdout=log, stderr=log, env=cli_env()))
            if name == "scheduler":
                with distributed.Client(address, timeout=60):
                    pass
        yield address, procs[0]
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_dask_worker_with_two_threads(tmp_path):
    with _cluster(tmp_path, 2) as (address, _):
        study = write_study(tmp_path, part_size=1)  # 16 parts: both threads take tasks
        proc = gearsweep("run", str(study), "--output", str(tmp_path / "d"), "--dask", address)
        assert proc.returncode == 0, proc.stderr
        assert "complete, 16 of 16 parts" in proc.stdout


def test_killed_dask_scheduler_is_one_line(tmp_path):
    import time

    study = write_study(tmp_path, part_size=1)
    study.write_text(study.read_text().replace("replicates = 4", "replicates = 64"))
    out = tmp_path / "d"
    with _cluster(tmp_path, 1) as (address, scheduler):
        cmd = [sys.executable, "-m", "gearsweep.study.cli", "run", str(study), "-o", str(out)]
        proc = subprocess.Popen(
            [*cmd, "--dask", address],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=cli_env(),
        )
        end = time.monotonic() + 120
        while len(list(out.glob("instances/part-*"))) < 3 and time.monotonic() < end:
            time.sleep(0.1)
        scheduler.kill()
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2 and "Traceback" not in err, err
    line = _one_line(err)
    assert "the connection to the Dask scheduler was lost" in line and "failed" not in line
    assert len(err.strip().splitlines()) <= 5, err


def test_export_leaves_no_tmp(tiny, tmp_path, capsys, monkeypatch):
    import errno

    pwrite, written = os.pwrite, [0]

    def filling(fd, data, offset):  # the disk fills 100 kB into the file HDF5 writes
        if written[0] + len(data) > 100_000:
            raise OSError(errno.ENOSPC, "No space left on device")
        written[0] += len(data)
        return pwrite(fd, data, offset)

    def full(fd):  # every byte went out, the disk is full when they reach it
        raise OSError(errno.ENOSPC, "No space left on device")

    for name, fault in (("pwrite", filling), ("fsync", full)):
        with monkeypatch.context() as patch:
            patch.setattr(os, name, fault)
            code, _, err = _main(capsys, "export", str(tiny[1]), "--netcdf", str(tmp_path / "x.nc"))
        line = _one_line(err)
        assert code == 3 and f"{tmp_path / 'x.nc'}: No space left on device" in line, line
        assert sorted(p.name for p in tmp_path.iterdir()) == []
    assert written[0] > 0  # the write failed midway, not before HDF5 wrote anything


def _full_disk(monkeypatch) -> None:
    """``DataFrame.to_csv`` writes part of its file, then the disk is full."""
    import errno

    import pandas as pd

    def full(self, path, **kwargs):
        Path(path).write_text("partial,")
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(pd.DataFrame, "to_csv", full)


def test_csvs_are_atomic(tiny, tmp_path, capsys, monkeypatch):
    import pandas as pd

    from gearsweep.study.dataset import layout

    old = tmp_path / "keep.csv"
    layout.write_csv(pd.DataFrame({"a": [1, 2]}), old)
    assert old.read_text() == "a\n1\n2\n"
    _full_disk(monkeypatch)
    with pytest.raises(OSError):
        layout.write_csv(pd.DataFrame({"a": [3]}), old)
    assert old.read_text() == "a\n1\n2\n" and sorted(os.listdir(tmp_path)) == ["keep.csv"]
    _, src = tiny
    for args in (["compare", str(src), str(src)], ["basins", str(src)]):
        out = tmp_path / args[0]
        code, _, err = _main(capsys, *args, "-o", str(out))
        assert code == 3 and "No space left on device" in _one_line(err), err
        assert not [p.name for p in out.rglob("*") if p.name.endswith((".csv", ".tmp"))]
    from gearsweep.study.report.render import Report

    rep = Report(tmp_path / "r")  # every report table goes through Report.csv
    with pytest.raises(OSError):
        rep.csv(pd.DataFrame({"a": [3]}), "map")
    assert os.listdir(tmp_path / "r") == []


def test_second_sigint(tmp_path):
    import signal
    import time

    study = write_study(tmp_path)
    text = study.read_text().replace("replicates = 4", "replicates = 64")
    study.write_text(text.replace("record_periods = 3", "record_periods = 200"))
    for k, delay in enumerate((0.2, 0.5)):
        out = tmp_path / f"d{k}"
        proc = subprocess.Popen(
            [sys.executable, "-m", "gearsweep.study.cli", "run", str(study), "-o", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=cli_env(),
        )
        end = time.monotonic() + 60
        while not (out / "instances").exists() and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(1.0)  # computing
        proc.send_signal(signal.SIGINT)
        time.sleep(delay)  # the run stops and the process shuts down
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130 and "Traceback" not in err, (delay, proc.returncode, err)
