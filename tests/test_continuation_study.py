"""A study file with a ``[continuation]`` table run by ``gearsweep run``: one verified part per
step, the chain resumed step by step after kill -9 (bit-identical), the same chains as the
in-memory ``run_chain``, both branches in the report, and the table's refusals."""

from __future__ import annotations

import os
import re
import signal

import numpy as np
import pandas as pd
import pytest
from test_study_common import (
    assert_same_dataset,
    gearsweep,
    part_files,
    run_until_first_part,
)

from gearsweep.errors import StudyError
from gearsweep.study.cli import main
from gearsweep.study.config import studyfile

CHAIN = """\
name = "chain"
replicates = 2

[model]
wm_phases = "random"
te_amplitude = 4e-6
n_max = 6

[integration]
warmup_periods = 4
record_periods = {record}

[grid]
load = [0.0, 150.0]

[continuation]
axis = "speed_rph"
values = [12000, 18000, 24000]
direction = "both"
"""


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """The tiny chain (2 loads x 2 replicates, 3 speeds up and down: 6 parts of 4) run once."""
    tmp = tmp_path_factory.mktemp("chain")
    path = tmp / "chain.toml"
    path.write_text(CHAIN.format(record=4))
    out = tmp / "data"
    assert main.main(["run", str(path), "--output", str(out), "--threads", "2"]) == 0
    return path, out


def test_each_step_is_a_verified_part_of_the_chain(chain, capsys):
    from gearsweep.study.analysis import continuation as hysteresis
    from gearsweep.study.run import continuation

    path, out = chain
    capsys.readouterr()
    assert len(part_files(out)) == 6
    assert main.main(["status", str(out), "--verify"]) == 0
    text = capsys.readouterr().out
    assert "parts: 6 complete, 0 missing, 0 broken, of 6 (part size 4)" in text
    frame = pd.read_parquet(out).sort_values("instance").reset_index(drop=True)
    # part k is step k: up 12,000 .. 24,000 r/h, then down 24,000 .. 12,000 r/h
    steps = frame.groupby(frame["cell"] // 2)[["branch", "speed_rph"]].first()
    assert steps["branch"].tolist() == ["up"] * 3 + ["down"] * 3
    assert steps["speed_rph"].tolist() == [12000, 18000, 24000, 24000, 18000, 12000]
    # the labelled view: a step dimension before the grid axes
    from gearsweep.study.dataset.labelled import open_dataset

    labelled = open_dataset(out)
    assert dict(labelled.sizes) == {"step": 6, "load": 2, "replicate": 2, "strobe": 32}
    assert labelled["branch"].values[:, 1, 1].tolist() == steps["branch"].tolist()
    # the same chains as the in-memory run_chain: every statistic bit-identical
    study = studyfile.load(path)
    mem = continuation.run_chain(
        study.constant_settings(), "speed_rph", [12000, 18000, 24000],
        grid=study.grid, replicates=2, threads=2,
    )  # fmt: skip
    table, axis = hysteresis.chain_table(frame, {"study": study.to_dict()})
    key = ["branch", axis, "load", "replicate"]
    a = table.sort_values(key).reset_index(drop=True)
    b = mem.sort_values(key).reset_index(drop=True)
    for name in ("dte_rms", "dte_max", "frac_back", "regime", "settled"):
        assert a[name].tolist() == b[name].tolist(), name
    np.testing.assert_array_equal(np.stack(a["poincare_dte"]), np.stack(b["poincare_dte"]))
    # a step starts where the step before ended: the up branch's second step differs from a
    # run of 18,000 r/h from equilibrium
    fresh = continuation.run_chain(
        study.constant_settings(), "speed_rph", [18000, 24000],
        grid=study.grid, replicates=2, direction="up", threads=2,
    )  # fmt: skip
    up18 = b[(b["branch"] == "up") & (b[axis] == 18000)]["dte_rms"].to_numpy()
    assert not np.array_equal(up18, fresh[fresh[axis] == 18000]["dte_rms"].to_numpy())


def test_kill_9_mid_chain_then_resume_equals_an_uninterrupted_run(chain, tmp_path):
    """The chain killed after its first step(s) is written, run again: it continues from the
    last written step's stored end state, and the dataset is bit-identical."""
    path, ref = chain
    out = tmp_path / "killed"
    with run_until_first_part(path, out, tmp_path / "killed.log") as proc:
        assert proc.poll() is None, "the chain finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    done = len(part_files(out))
    assert 1 <= done < 6, f"{done} steps at the kill"
    status = gearsweep("status", str(out))
    assert f"parts: {done} complete, {6 - done} missing" in status.stdout
    rerun = gearsweep("run", str(path), "--output", str(out), "--threads", "2")
    assert rerun.returncode == 0, rerun.stderr
    assert f"{24 - 4 * done} instances run now, {4 * done} already done" in rerun.stdout
    assert_same_dataset(out, ref)


def test_report_shows_both_branches_and_the_verdict(chain, tmp_path, capsys):
    _, out = chain
    rep = tmp_path / "rep"
    assert main.main(["report", str(out), "-o", str(rep), "-q"]) == 0
    html = (rep / "index.html").read_text(encoding="utf-8")
    assert "A continuation study: speed_rph is stepped up and then down" in html
    assert "Hysteresis criterion:" in html and "Verdict:" in html
    assert html.count("hysteresis at") + html.count("no hysteresis (no step") == 2  # 2 loads
    summary = pd.read_csv(rep / "hysteresis_speed_rph.csv")
    assert len(summary) == 6 and set(summary["load"]) == {0.0, 150.0}
    assert (rep / "bifurcation_speed_rph.png").exists()


def test_continuation_alias_runs_the_study_and_prints_its_table(chain, tmp_path, capsys):
    import json

    path, ref = chain
    data = tmp_path / "d"
    reports = tmp_path / "r"
    args = ["continuation", str(path), "--data", str(data), "-o", str(reports), "--json"]
    assert main.main([*args, "--threads", "2"]) == 0
    rows = json.loads(capsys.readouterr().out)  # strict JSON: the run's summary on stderr
    assert len(rows) == 6 and {r["load"] for r in rows} == {0.0, 150.0}
    assert_same_dataset(data, ref)
    for name in ("continuation.csv", "hysteresis.csv", "bifurcation_continuation.png"):
        assert (reports / name).exists(), name
    plain = tmp_path / "plain.toml"
    plain.write_text('name = "plain"\n')
    assert main.main(["continuation", str(plain), "--data", str(tmp_path / "p")]) == 2
    assert "no [continuation] table" in capsys.readouterr().err


BODY = 'name = "c"\n'
TABLE = '[continuation]\naxis = "speed_rph"\nvalues = [12000, 18000]\n'


@pytest.mark.parametrize(
    "text, needle",
    [
        (BODY + "[model]\nspeed_rph = 1000.0\n" + TABLE, "axis = 'speed_rph': allowed a model"),
        (BODY + "[grid]\nspeed_rph = [1.0, 2.0]\n" + TABLE, "neither in [model] nor in [grid]"),
        ('pairing = "replicate"\n' + BODY + TABLE, "allowed only 'instance' (each chain's"),
        (
            BODY + 'replicates = 3\n[model]\nwm_phases = "zero"\n' + TABLE,
            "makes every replicate identical",
        ),
        (
            BODY + '[random.load]\ndist = "uniform"\nlow = 0.0\nhigh = 1.0\n' + TABLE,
            "[random] is not part of a continuation study",
        ),
        (BODY + "[histories]\ninstances = [0]\n" + TABLE, "[histories] is not part"),
        (
            BODY + TABLE.replace("[12000, 18000]", "[18000, 12000]"),
            "values = [18000, 12000]: allowed at least 2 strictly increasing values",
        ),
        (BODY + TABLE.replace("[12000, 18000]", "[12000]"), "allowed at least 2 strictly"),
        (
            BODY + TABLE.replace("[12000, 18000]", "[-5.0, 1.0]"),
            "'speed_rph' = -5.0 is out of range: allowed 0 < speed_rph",
        ),
        (BODY + TABLE + 'direction = "sideways"\n', "direction = 'sideways': allowed up"),
        (BODY + TABLE + "steps = 3\n", "[continuation] steps: allowed axis, values"),
        (
            BODY + TABLE + 'settling = "adaptive"\n',
            "[continuation] settling: a step's settling and windows are [integration]'s",
        ),
        (BODY + TABLE.replace('"speed_rph"', '"contact"'), "allowed a real-valued key"),
        (BODY + TABLE.replace('"speed_rph"', '"sped_rph"'), "[continuation] axis:"),
    ],
)
def test_the_continuation_table_is_checked(text, needle):
    with pytest.raises(StudyError, match=re.escape(needle)):
        studyfile.loads(text, source="c.toml")


def test_a_chain_refuses_dask_and_shards_and_keeps_its_hash(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(BODY + "[integration]\nwarmup_periods = 1\nrecord_periods = 1\n" + TABLE)
    for extra in (["--shard", "1/2"], ["--dask", "tcp://127.0.0.1:1"]):
        assert main.main(["run", str(path), "-o", str(tmp_path / "o"), *extra]) == 2
        assert "has a [continuation] table: its steps run one after another" in (
            capsys.readouterr().err
        )
    assert not (tmp_path / "o").exists()
    # a plain study's resolved record has no continuation entry (its hash is unchanged)
    assert "continuation" not in studyfile.loads(BODY).to_dict()
    assert studyfile.loads(BODY + TABLE).to_dict()["continuation"] == {
        "axis": "speed_rph",
        "values": [12000.0, 18000.0],
        "direction": "both",
    }


def test_a_one_way_chain_without_grid_runs_and_reports_its_branch(tmp_path, capsys):
    path = tmp_path / "up.toml"
    path.write_text(
        BODY
        + "[model]\nn_max = 6\n[integration]\nwarmup_periods = 2\nrecord_periods = 2\n"
        + TABLE.replace("speed_rph", "load").replace("[12000, 18000]", "[0.0, 100.0]")
        + 'direction = "up"\n'
    )
    out, rep = tmp_path / "d", tmp_path / "r"
    assert main.main(["run", str(path), "-o", str(out), "--threads", "2"]) == 0
    frame = pd.read_parquet(out).sort_values("instance")
    assert frame["branch"].tolist() == ["up", "up"] and frame["load"].tolist() == [0.0, 100.0]
    assert main.main(["report", str(out), "-o", str(rep), "-q"]) == 0
    html = (rep / "index.html").read_text(encoding="utf-8")
    assert "load is stepped up, each step" in html and "the up branch against load" in html
    assert "Verdict:" not in html and not list(rep.glob("hysteresis_*.csv"))
