"""Multistability: random initial states find the coexisting branches of the single-DOF
dead-zone oscillator at its jump (harmonic balance gives both amplitudes), a linear case has a
single attractor, and the attractor assignment does not depend on the chunking."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run
from test_sdof_reduction import SDOF, speed_for, stable_branches

from gearsweep.study import attractors

RANDOM = {"initial": "random", "initial_dte_range": 12.0, "initial_rate_range": 12.0}


@pytest.fixture(scope="module")
def jump_cell():
    result = run(dict(SDOF, speed_rph=speed_for(0.925), **RANDOM), n=32)
    frame = attractors.result_frame(result)
    return frame, attractors.assign(frame)


def test_random_initial_states_find_both_harmonic_balance_branches(jump_cell):
    frame, label = jump_cell
    table = attractors.basins(frame, label, [])
    assert len(table) == 2, table
    low, high = sorted(stable_branches(0.925))
    amp = np.sort(table["dte_p2p"].to_numpy() / 2.0)
    assert amp[0] == pytest.approx(low, rel=0.05)
    assert amp[1] == pytest.approx(high, rel=0.05)
    assert ((table["basin"] > 0) & (table["basin"] < 1)).all()
    assert table["k"].sum() == 32
    # the Wilson interval of each basin excludes 0 and 1
    assert (table["basin_low"] > 0).all() and (table["basin_high"] < 1).all()
    assert set(table["poincare_period"]) == {1}


def test_a_linear_case_has_one_attractor():
    # no backlash: no dead zone, a linear periodically forced system with one periodic orbit
    settings = dict(SDOF, speed_rph=speed_for(0.925), backlash=0.0, **RANDOM)
    frame = attractors.result_frame(run(settings, n=16))
    label = attractors.assign(frame)
    assert set(label) == {0}
    assert set(frame["poincare_period"]) == {1}  # (impact class DSI: with b_0 = 0 both
    # flank flags follow the sign of delta; the force law itself is linear)


def test_assignment_does_not_depend_on_the_chunking(jump_cell):
    frame, label = jump_cell
    again = attractors.result_frame(
        run(dict(SDOF, speed_rph=speed_for(0.925), **RANDOM), n=32, chunks=5, threads=2)
    )
    np.testing.assert_array_equal(attractors.assign(again), label)
    shuffled = again.sample(frac=1.0, random_state=3)  # row order does not matter either
    np.testing.assert_array_equal(
        attractors.assign(shuffled), label[shuffled["instance"].to_numpy()]
    )


def test_initial_keys_are_refused_with_a_ramp():
    from gearsweep.errors import InputError

    with pytest.raises(InputError, match="initial = 'random' needs steady speed"):
        run({"initial": "random", "ramp_time": 0.05, "drive_stiffness": 5e4})


def test_basins_command_on_a_study_with_drawn_initial_states(tmp_path, capsys):
    import json

    from gearsweep.study import cli

    study = tmp_path / "b.toml"
    study.write_text(
        """
name = "b"
seed = 4
replicates = 8
[model]
wm_phases = "zero"
te_amplitude = 4e-6
initial = "set"
[grid]
load = [0.0, 150.0]
[random.initial_dte]
dist = "uniform"
low = -3.0
high = 3.0
[random.initial_dte_rate]
dist = "uniform"
low = -3.0
high = 3.0
[integration]
warmup_periods = 5
record_periods = 5
"""
    )
    ds, out = tmp_path / "ds", tmp_path / "out"
    assert cli.main(["run", str(study), "--output", str(ds)]) == 0
    capsys.readouterr()
    assert cli.main(["basins", str(ds), "--json", "--out", str(out)]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["n"] for r in rows] == [8, 8]
    for name in ("attractors.csv", "basins.csv", "n_attractors.png", "safe_basin.png"):
        assert (out / name).exists(), name
    assert list(out.glob("basin_cell*.png"))
    # the drawn initial states are the ones the instances started from
    table = __import__("gearsweep").open_table(ds)
    np.testing.assert_allclose(table["dte_initial"] / 5e-6, table["initial_dte"], rtol=1e-12)
