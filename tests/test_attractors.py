"""Multistability: random initial states find the coexisting branches of the single-DOF
dead-zone oscillator at its jump (harmonic balance gives both amplitudes), a linear case has a
single attractor, and the attractor assignment does not depend on the chunking."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest
from conftest import run
from test_sdof_reduction import SDOF, speed_for, stable_branches

from gearsweep.study.analysis import attractors
from gearsweep.study.cli import main as cli_main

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
    assert cli_main.main(["run", str(study), "--output", str(ds)]) == 0
    capsys.readouterr()
    assert cli_main.main(["basins", str(ds), "--json", "--out", str(out)]) == 0
    printed = capsys.readouterr()
    rows = json.loads(printed.out, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert [r["n"] for r in rows] == [8, 8]
    for r in rows:  # basin entropy and P(harsh) beside the basin fractions
        assert r["s_b"] >= 0.0 and r["n_boxes"] == 1  # 8 states: one box
        assert r["n_harsh"] <= r["n_counted"] == 8 and 0.0 <= r["p_harsh"] <= 1.0
    assert "S_b = " in printed.err
    names = ("attractors.csv", "basins.csv", "n_attractors.png", "safe_basin.png", "p_harsh.png")
    for name in (*names, "basin_entropy.png"):
        assert (out / name).exists(), name
    assert list(out.glob("basin_cell*.png"))
    # basin boundaries: every initial state of cell 1 rerun beside its twins
    args = ["basins", str(ds), "--cell", "1", "--out", str(out), "--uncertainty"]
    assert cli_main.main([*args, "--eps", "1e-3,1e-1", "--dt-half", "-q"]) == 0
    f = pd.read_csv(out / "uncertainty_cell1.csv")
    assert list(f["perturbation"]) == ["eps=0.001", "eps=0.1", "dt/2"]
    assert (f["n"] == 8).all() and ((f["k"] >= 0) & (f["k"] <= f["n"])).all()
    assert f["alpha"].isna().all()  # two eps values: no exponent with an interval
    summary = pd.read_csv(out / "basins.csv").set_index("cell")  # f beside the basin fractions
    assert summary.loc[1, "eps_min"] == 1e-3 and summary.loc[1, "f_eps_min"] == f["f"].iloc[0]
    assert summary.loc[0, ["eps_min", "f_eps_min", "alpha"]].isna().all()
    assert cli_main.main([*args, "--eps", "0,1e-3"]) == 2
    assert "--eps 0.0: allowed 0 < eps <= 1" in capsys.readouterr().err
    for tol in ("nan", "-1"):
        assert cli_main.main(["basins", str(ds), "--tol", tol, "--out", str(tmp_path / "t")]) == 2
        assert f"--tol {float(tol)}: allowed 0 < tol < 1" in capsys.readouterr().err
    assert not (tmp_path / "t").exists()
    # the report has the attractor section for such a study
    rep = tmp_path / "rep"
    assert cli_main.main(["report", str(ds), "-o", str(rep), "-q"]) == 0
    assert "Coexisting attractors" in (rep / "index.html").read_text(encoding="utf-8")
    for name in ("attractors_count.png", "attractors_safe_basin.png", "attractors_basin.png"):
        assert (rep / name).exists(), name
    for name in ("attractors_harsh.png", "attractors_entropy.png", "attractor_cells.csv"):
        assert (rep / name).exists(), name
    # the drawn initial states are the ones the instances started from
    table = __import__("gearsweep").open_table(ds)
    np.testing.assert_allclose(table["dte_initial"] / 5e-6, table["initial_dte"], rtol=1e-12)


#: Each step settled adaptively (at least 50 periods; no slow-mode floor: the reduction's
#: rigid-bearing masses of 1e12 kg have a linearised mode too slow for any record to start).
ADAPTIVE = {"settling": "adaptive", "warmup_periods": 50, "settle_tau_multiple": 0.0}


@pytest.mark.parametrize("settling", [{}, ADAPTIVE], ids=["fixed", "adaptive"])
def test_continuation_follows_both_branches_through_the_jump(settling):
    """Up and down chains over the single-DOF jump (as the harmonic-balance sweep test, but
    every step of both directions in one run): at 0.925 w_n the up branch stays on the resonant
    orbit and the down branch on the lightly impacting one, both at the HB amplitudes within
    5 %; the hysteresis range found is inside HB's window 0.8875-0.964 w_n; the same with each
    step settling adaptively."""
    from gearsweep.study.analysis import continuation as hysteresis
    from gearsweep.study.run import continuation

    ratios = [0.85, 0.90, 0.925, 0.945, 0.97, 1.0]
    speeds = [speed_for(r) for r in ratios]
    table = continuation.run_chain({**SDOF, **settling}, "speed_rph", speeds, replicates=2)
    assert (table["regime"] != "unsettled").all()
    at = table[np.isclose(table["speed_rph"], speed_for(0.925))]
    amp = {b: (g["dte_max"] - g["dte_min"]).median() / 2 for b, g in at.groupby("branch")}
    low, high = sorted(stable_branches(0.925))
    assert amp["up"] == pytest.approx(high, rel=0.05)
    assert amp["down"] == pytest.approx(low, rel=0.05)
    summary = hysteresis.hysteresis(table, "speed_rph")
    ((lo, hi),) = hysteresis.ranges(summary, "speed_rph")
    assert 0.8875 < lo / speed_for(1.0) <= 0.925 <= hi / speed_for(1.0) < 0.964
    assert not summary.loc[summary["speed_rph"] == speed_for(0.85), "differs"].item()


def test_continuation_command_writes_its_tables_and_refuses_a_bad_file(tmp_path, capsys):
    """``gearsweep continuation`` (an alias of ``gearsweep run`` for a [continuation] study)
    writes the dataset, then the tables and the figure."""
    import json

    good = tmp_path / "c.toml"
    good.write_text(
        'name = "c"\nreplicates = 2\n[model]\nwm_phases = "random"\nte_amplitude = 4e-6\n'
        "[integration]\nwarmup_periods = 3\nrecord_periods = 3\n[grid]\nload = [0.0, 150.0]\n"
        '[continuation]\naxis = "speed_rph"\nvalues = [12000, 18000, 24000]\n'
    )
    out, data = tmp_path / "out", tmp_path / "data"
    args = ["continuation", str(good), "--json", "-o", str(out), "--data", str(data)]
    assert cli_main.main(args) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 6 and {r["load"] for r in rows} == {0.0, 150.0}
    for name in ("continuation.csv", "hysteresis.csv", "bifurcation_continuation.png"):
        assert (out / name).exists(), name
    assert len(list((data / "instances").glob("part-*.parquet"))) == 6  # one part per step
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\n[continuation]\naxis = "speed_rph"\nvalues = [18000, 12000]\n')
    assert cli_main.main(["continuation", str(bad), "-o", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln]
    assert len(err) == 1 and "increasing" in err[0]


def _periodic_rows(points: list[np.ndarray], regime: str = "periodic-DSI") -> pd.DataFrame:
    """Synthetic settled period-1 rows of one cell with the given strobe arrays."""
    n = len(points)
    return pd.DataFrame(
        {
            "instance": np.arange(n),
            "cell": 0,
            "diverged": False,
            "poincare_period": 1,
            "impact_class": "DSI",
            "regime": regime,
            "dte_rms": 1e-6,
            "dte_max": 2e-6,
            "dte_min": -2e-6,
            "poincare_dte": points,
        }
    )


def test_a_record_shorter_than_the_strobe_buffer_does_not_split_an_orbit():
    # 30 recorded periods, 32 strobe slots: ordered_strobes leaves the last 2 slots NaN; the
    # comparison uses the points taken (it used to call every such pair different)
    from gearsweep.kernels.regime import ordered_strobes

    ring = np.zeros((2, 32, 2))
    ring[:, :30, 0] = 1e-6
    short = ordered_strobes(ring, np.array([30, 30]))[:, :, 0]
    assert np.isnan(short[:, -2:]).all()
    frame = _periodic_rows([short[0], short[1]])
    assert list(attractors.assign(frame)) == [0, 0]
    # a full record of the same orbit matches the short one; a different orbit does not
    frame = _periodic_rows([short[0], np.full(32, 1e-6), np.full(32, 1.5e-6)])
    assert list(attractors.assign(frame)) == [0, 0, 1]


def test_an_unsettled_instance_is_never_an_attractor():
    points = [np.full(8, 1e-6)] * 4
    frame = _periodic_rows(points)
    frame.loc[[1, 3], "regime"] = "unsettled"  # periodic-looking, but not settled
    frame.loc[[1, 3], "impact_class"] = "SSI"
    label = attractors.assign(frame)
    assert list(label) == [0, attractors.UNSETTLED, 0, attractors.UNSETTLED]
    table = attractors.basins(frame, label, [])
    assert list(table["attractor"]) == [0, attractors.UNSETTLED]
    none = table.iloc[1]
    assert none["regime"] == "unsettled" and not none["safe"]  # SSI, yet never safe
    assert (none["k"], none["n"], int(table["n_attractors"].iloc[0])) == (2, 4, 1)
    summary = attractors.cell_summary(table, [])
    assert summary["n_unsettled"].item() == 2 and summary["unsettled"].item() == 0.5
    assert summary["safe_basin"].item() == 0.0
    # a cell where nothing settled has no attractor at all
    frame["regime"] = "unsettled"
    assert set(attractors.assign(frame)) == {attractors.UNSETTLED}
    assert attractors.basins(frame, attractors.assign(frame), [])["n_attractors"].item() == 0


def test_continuation_without_hysteresis_gives_identical_branches():
    """A linear case (no backlash: one periodic orbit) recorded over fewer periods than its
    strobe buffer holds: up and down branches are the same orbit at every step."""
    from gearsweep.study.analysis import continuation as hysteresis
    from gearsweep.study.run import continuation

    settings = dict(SDOF, backlash=0.0, warmup_periods=120, record_periods=20)
    ratios = [0.9, 0.95, 1.0]
    table = continuation.run_chain(settings, "speed_rph", [speed_for(r) for r in ratios])
    assert (table["poincare_period"] == 1).all()
    summary = hysteresis.hysteresis(table, "speed_rph")
    assert (summary["differ_share"] == 0.0).all(), summary
    assert hysteresis.ranges(summary, "speed_rph") == []
    up, down = (g.sort_values("speed_rph") for _, g in table.groupby("branch"))
    np.testing.assert_allclose(up["dte_rms"].to_numpy(), down["dte_rms"].to_numpy(), rtol=1e-6)


def test_random_initial_states_with_zero_phases_make_a_basin_study(tmp_path, capsys):
    # one roughness realisation, replicates differing only by their drawn initial state
    study = tmp_path / "r.toml"
    study.write_text(
        'name = "r"\nreplicates = 4\n[model]\nwm_phases = "zero"\ninitial = "random"\n'
        "te_amplitude = 4e-6\n[integration]\nwarmup_periods = 5\nrecord_periods = 5\n"
    )
    ds, out = tmp_path / "ds", tmp_path / "out"
    assert cli_main.main(["run", str(study), "--output", str(ds), "-q"]) == 0
    table = __import__("gearsweep").open_table(ds)
    assert table["dte_initial"].nunique() == 4 and table["dte_rate_initial"].nunique() == 4
    capsys.readouterr()
    assert cli_main.main(["basins", str(ds), "--json", "--out", str(out)]) == 0
    assert [r["n"] for r in __import__("json").loads(capsys.readouterr().out)] == [4]
    # twins of drawn (initial = "random") starts: rebuilt as initial = "set" from the dataset's
    # delta_0 (the base runs reproduce the dataset, else refused); 1e-9 b_0 changes nothing here
    args = ["basins", str(ds), "--out", str(out), "--uncertainty", "--eps", "1e-9,1e-8", "-q"]
    assert cli_main.main(args) == 0
    f = pd.read_csv(out / "uncertainty_cell0.csv")
    assert list(f["n"]) == [4, 4] and list(f["k"]) == [0, 0]
    # without the initial-state draws the replicates would be identical: still refused
    study.write_text(study.read_text().replace('initial = "random"\n', ""))
    assert cli_main.main(["run", str(study), "--output", str(tmp_path / "no")]) == 2
    assert "every replicate identical" in capsys.readouterr().err
    # every instance from the equilibrium (random phases): basins warns that it measures nothing
    study.write_text(study.read_text().replace('wm_phases = "zero"\n', ""))
    eq = tmp_path / "eq"
    assert cli_main.main(["run", str(study), "--output", str(eq), "-q"]) == 0
    assert cli_main.main(["basins", str(eq), "--out", str(tmp_path / "eq-out"), "-q"]) == 0
    assert "1 of 1 cells start every instance from one state" in capsys.readouterr().err
    assert cli_main.main(["basins", str(ds), "--out", str(out), "-q"]) == 0
    assert "one state" not in capsys.readouterr().err


def test_twins_on_the_same_orbit_never_change_attractor():
    points = [np.full(8, 1e-6), np.full(8, 1.5e-6), np.full(8, 1e-6)]
    base = _periodic_rows(points)
    np.testing.assert_array_equal(attractors.twin_changed(base, base.copy()), [0, 0, 0])
    twin = _periodic_rows([points[1], points[1], points[0]])  # first and last swapped orbit
    twin.loc[1, "regime"] = "unsettled"
    np.testing.assert_array_equal(attractors.twin_changed(base, twin), [1, np.nan, 0])


def _cantor_label(x: np.ndarray, depth: int = 14) -> np.ndarray:
    """1 + parity of the first ternary digit 1 of x (0 for x in the Cantor set to ``depth``):
    a labelling whose boundary is the middle-thirds Cantor set (dimension ln 2 / ln 3)."""
    label, done, y = np.zeros(len(x), dtype=int), np.zeros(len(x), dtype=bool), x.copy()
    for level in range(depth):
        digit = np.floor(3.0 * y)
        hit = (digit == 1) & ~done
        label[hit], done, y = 1 + level % 2, done | hit, 3.0 * y - digit
    return label


def test_uncertainty_exponent_of_a_smooth_and_a_fractal_boundary():
    """Known answers (Grebogi et al. 1983): alpha = 1 for a smooth boundary (a point), alpha =
    1 - d = 1 - ln 2 / ln 3 for a Cantor-set boundary of box dimension d; twins eps away."""
    x = np.linspace(-1.0, 1.0, 100_001)
    eps = 10.0 ** -np.arange(1.0, 5.0)
    k = np.array([np.sum((x > 0.3) != (x + e > 0.3)) for e in eps])
    alpha, lo, hi = attractors.uncertainty_exponent(eps, k, np.full(len(eps), len(x)))
    assert alpha == pytest.approx(1.0, abs=1e-3) and lo <= 1.0 <= hi
    n = 3**11
    x = (np.arange(n) + 0.5) / n
    eps = 3.0 ** -np.arange(2.0, 9.0)
    base = _cantor_label(x)
    k = np.array([np.sum(_cantor_label(np.mod(x + e, 1.0)) != base) for e in eps])
    alpha, lo, hi = attractors.uncertainty_exponent(eps, k, np.full(len(eps), n))
    expected = 1.0 - np.log(2.0) / np.log(3.0)  # 0.369
    assert lo <= expected <= hi and alpha == pytest.approx(expected, abs=0.05)
    assert hi < 0.5  # told apart from a smooth boundary
    # the per-cell table: f per perturbation with the exponent beside it
    table = attractors.uncertainty({f"eps={e:g}": (e, np.ones(10) * (e > 0.05)) for e in eps}, 3)
    assert list(table["k"]) == [10, 0, 0, 0, 0, 0, 0] and table["alpha"].isna().all()


@pytest.mark.parametrize(
    ("tables", "expected"),
    [
        ("[model]\nD_pinion = 1.3\n", "axis = 'D': [model] D_pinion sets D_pinion too"),
        ("[grid]\nD_gear = [1.3, 1.5]\n", "axis = 'D': [grid] D_gear sets D_gear too"),
        ("[model]\nD = 1.3\n", "axis = 'D': allowed a model key that is neither in [model]"),
        ('replicates = 4\n[model]\nwm_phases = "zero"\n', "makes every replicate identical"),
    ],
)
def test_continuation_refuses_conflicting_keys(tmp_path, tables, expected):
    from gearsweep.errors import StudyError
    from gearsweep.study.config.studyfile import loads

    head = 'name = "c"\n'
    with pytest.raises(StudyError, match=re.escape(expected)):
        loads(head + tables + '[continuation]\naxis = "D"\nvalues = [1.1, 1.5]\n')
    # the pinion-only axis with the same fixed gear setting is refused the same way
    text = '[model]\nD = 1.3\n[continuation]\naxis = "D_pinion"\nvalues = [1.1, 1.5]\n'
    with pytest.raises(StudyError, match=re.escape("axis = 'D_pinion': [model] D sets D_pinion")):
        loads(head + text)
    # a setting of the other gear only is no conflict
    text = '[model]\nD_gear = 1.3\n[continuation]\naxis = "D_pinion"\nvalues = [1.1, 1.5]\n'
    assert loads(head + text).continuation["axis"] == "D_pinion"


def test_twins_start_in_units_of_the_backlash_used(tmp_path, capsys):
    # the seed table's b_0 (6.29 um at D = 1.5), not the backlash key's 5 um, is the unit
    study = tmp_path / "st.toml"
    study.write_text(
        'name = "st"\nreplicates = 3\n[model]\nbacklash_model = "seed_table"\nD = 1.5\n'
        'initial = "random"\nwm_phases = "zero"\n[integration]\nwarmup_periods = 5\n'
        "record_periods = 5\n"
    )
    ds, out = tmp_path / "ds", tmp_path / "out"
    assert cli_main.main(["run", str(study), "--output", str(ds), "-q"]) == 0
    assert __import__("gearsweep").open_table(ds)["backlash_used"].iloc[0] == pytest.approx(
        6.2937e-6
    )
    args = ["basins", str(ds), "--out", str(out), "--uncertainty", "--eps", "1e-3", "-q"]
    assert cli_main.main(args) == 0, capsys.readouterr().err
    assert pd.read_csv(out / "uncertainty_cell0.csv")["n"].tolist() == [3]


def synthetic_cells() -> pd.DataFrame:
    """Two cells of 16 initial states on a 4 x 4 grid over [-1, 1]^2 (b_0 = 1 m, w_m = 1 rad/s,
    load 100 N, mean mesh force 100 N): in cell 0 the column x = 0.75 reaches a period-1 orbit
    with peak force 300 N (dynamic factor 3), the rest one of 150 N (factor 1.5); in cell 1 the
    column x = 0.75 is chaotic with double-sided impacts."""
    g = np.array([-0.75, -0.25, 0.25, 0.75])
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    rows = []
    for cell in (0, 1):
        for i, (xi, yi) in enumerate(zip(x, y, strict=True)):
            edge = xi > 0.5
            chaotic = cell == 1 and edge
            rows.append(
                {
                    "cell": cell,
                    "instance": 16 * cell + i,
                    "speed_rph": 1000.0 * (cell + 1),
                    "dte_initial": xi,
                    "dte_rate_initial": yi,
                    "backlash_used": 1.0,
                    "mesh_frequency": 1.0 / (2 * np.pi),
                    "load": 100.0,
                    "regime": "chaotic" if chaotic else "periodic",
                    "impact_class": "DSI" if chaotic else "NI",
                    "poincare_period": 0 if chaotic else 1,
                    "diverged": False,
                    "poincare_dte": np.array([1.0 if edge else 2.0]),
                    "dte_min": 0.0,
                    "dte_max": 1.0,
                    "dte_rms": 0.5 if edge else 0.3,
                    "force_mean": 100.0,
                    "force_max": 300.0 if edge and cell == 0 else 150.0,
                    "force_min": 0.0,
                    "force_std": 10.0,
                    "mesh_stiffness_used": 1e8,
                    "frac_back": 0.0,
                    "impacts_drive": 0.0,
                    "impacts_back": 0.0,
                }
            )
    return pd.DataFrame(rows)


def test_harsh_probability_and_basin_entropy_per_cell():
    frame = synthetic_cells()
    label = attractors.assign(frame)
    table = attractors.basins(frame, label, ["speed_rph"])
    assert len(table) == 4
    edge = table[table["k"] == 4]
    np.testing.assert_allclose(edge["dynamic_factor"], [3.0, 1.5])  # peak force / 100 N
    assert edge["harsh"].tolist() == [True, True]  # factor 3 > 2; chaotic
    assert not table.loc[table["k"] == 12, "harsh"].any()  # factor 1.5, periodic
    summary = attractors.with_entropy(attractors.cell_summary(table, ["speed_rph"]), frame, label)
    p, lo, hi = (np.asarray(v) for v in attractors.maps.wilson(4, 16))
    np.testing.assert_allclose(summary["p_harsh"], [p, p])
    np.testing.assert_allclose(summary["p_harsh_low"], [lo, lo])
    assert summary["n_harsh"].tolist() == [4, 4] and summary["n_counted"].tolist() == [16, 16]
    # 2 x 2 boxes of 4 states: the two right boxes hold x = 0.25 and 0.75, shares 1/2 each
    assert summary["n_boxes"].tolist() == [4, 4] and summary["n_boundary"].tolist() == [2, 2]
    np.testing.assert_allclose(summary["s_bb"], np.log(2.0))
    np.testing.assert_allclose(summary["s_b"], np.log(2.0) / 2)
    assert not summary["fractal_log2"].any()
    row = summary.iloc[0].copy()
    assert not attractors.picture_not_converged(row)
    row["alpha_high"] = 0.4  # a fractal boundary measured by the twins
    assert attractors.picture_not_converged(row)


def test_harsh_needs_the_force_statistics():
    frame = synthetic_cells().drop(columns=["mesh_stiffness_used"])
    table = attractors.basins(frame, attractors.assign(frame), ["speed_rph"])
    assert table["dynamic_factor"].isna().all()
    assert table["harsh"].sum() == 1  # only the chaotic attractor


def test_multistability_and_entropy_maps_and_the_basin_figure_fit():
    from figure_layout import layout_problems

    from gearsweep.study.figures import style
    from gearsweep.study.figures.basins import basin_figure, basin_maps

    grid = {"speed_rph": [18000, 36000, 54000], "load": [0.0, 150.0], "D": [1.1, 1.5, 1.9]}
    cells = pd.MultiIndex.from_product(list(grid.values()), names=list(grid)).to_frame(index=False)
    rng = np.random.default_rng(2)
    p = rng.random(len(cells))
    summary = cells.assign(
        cell=np.arange(len(cells)),
        n=64,
        n_attractors=rng.integers(1, 4, len(cells)),
        n_unsettled=0,
        safe_basin=0.0,
        safe_basin_low=0.0,
        safe_basin_high=0.06,
        n_counted=64,
        n_harsh=np.round(64 * p).astype(int),
        p_harsh=np.round(64 * p) / 64,
        p_harsh_low=np.maximum(p - 0.1, 0),
        p_harsh_high=np.minimum(p + 0.1, 1),
        s_b=0.3 * p,
        s_bb=np.where(p > 0.3, 0.6, np.nan),
    )
    figs = basin_maps(summary, list(grid), "synthetic", units={"speed_rph": "r/h", "load": "N"})
    assert {"p_harsh", "basin_entropy"} <= set(figs)
    problems = {stem: layout_problems(fig) for stem, fig in figs.items()}
    frame = synthetic_cells()
    label = attractors.assign(frame)
    fig = basin_figure(frame, label, 0, None, "synthetic", note=attractors.PICTURE_NOTE)
    problems["basin"] = layout_problems(fig)
    style.plt().close("all")
    assert not {k: v for k, v in problems.items() if v}, problems
