"""The readings x claims matrix, the reading that reproduces most, invalid readings counted
with their reasons (never dropped silently, never called diverged), the robustness counts,
on tiny synthetic instance tables; and the shipped readings / robustness study files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gearsweep.kernels import geometry
from gearsweep.study.config import studyfile
from gearsweep.study.dataset.read import Data
from gearsweep.study.paper import seed_claims, verdicts
from gearsweep.study.report import readings

STUDIES = Path(__file__).parent.parent / "study" / "studies"
STATS = sorted({c.stat for c in verdicts.CLAIMS} - {"settling_time"})


def _data(direction: int, *, n=12, seed=0, extra=None, invalid_low_d=False) -> Data:
    """The three cases and 150 N / 18,000 r/h; every claim statistic moves by 40 % from
    D = 1.1 to 1.9 in its claimed direction (``direction`` +1) or against it (-1); case 2
    halves and case 3 doubles every statistic against case 1."""
    rng = np.random.default_rng(seed)
    rows = []
    for (load, speed), scale in (((0, 12000), 1), ((150, 12000), 0.5), ((0, 18000), 2)) + (
        ((150, 18000), 1),
    ):
        for d in verdicts.PAPER_D:
            for r in range(n):
                row = {"D": d, "load": float(load), "speed_rph": float(speed), "replicate": r}
                row.update(extra or {})
                rows.append(row)
                case = next(
                    k
                    for k, v in verdicts.ALL_CASES.items()
                    if v["load"] == load and v["speed_rph"] == speed
                )
                for stat in STATS:
                    claim = next(
                        (c for c in verdicts.CLAIMS if c.stat == stat and c.case == case), None
                    )
                    sign = claim.sign if claim else 0
                    trend = (1 + 0.4 * direction * sign) ** ((d - 1.1) / 0.8)
                    row[stat] = scale * trend * np.exp(0.02 * rng.normal())
    frame = pd.DataFrame(rows)
    frame["diverged"] = False
    frame["reading_valid"] = ~(invalid_low_d & (frame["D"] < 1.2))
    frame["reading_issue"] = np.where(frame["reading_valid"], "", "roughness_closes_backlash")
    content = {"study": {"name": "r", "resolved_model": {"warmup_periods": 75}}}
    axes = ["D", "load", "speed_rph"] + list(extra or {})
    return Data(Path("r"), content, frame, None, {}, {}, "", axes, [])


def test_matrix_counts_and_best_reading():
    kw = {"n_boot": 200, "seed": 0, "threshold": 0.1}
    evals = {
        "good": readings.evaluate_reading(_data(+1), **kw),
        "bad": readings.evaluate_reading(_data(-1, seed=1, invalid_low_d=True), **kw),
    }
    good = evals["good"].set_index("claim")["verdict"]
    bad = evals["bad"].set_index("claim")["verdict"]
    for cid in ("1a", "2b", "3a", "3e", "A2"):
        assert good[cid] == "reproduced" and bad[cid] == "opposite", cid
    assert good["X1a"] == "reproduced" and good["X2c"] == "reproduced"  # cross-case
    mat = readings.matrix(evals)
    assert list(mat.columns) == ["claim", "good", "bad"]
    assert mat["claim"].iloc[-1] == readings.TALLY
    rep, opp, n = readings.score(evals["good"])
    assert rep >= 15 and opp == 0 and mat["good"].iloc[-1].startswith(f"{rep} / {n}")
    # distinct tests: A1 is 3c's test (case 3, omega_gear_std), 2c 2b's, 1c 1b's, X2c X2b's
    claims = int(evals["good"]["claim"].isin(readings.matrix_claims()).sum())
    assert n == claims - 4 and f"{claims} claims" in mat["good"].iloc[-1]
    assert mat.set_index("claim").loc["A1", "good"].endswith("the test of 3c")
    assert readings.best_reading(evals) == "good"


def test_invalid_readings_are_counted_with_their_reason():
    d = _data(+1, invalid_low_d=True)
    row = readings.instances_row("mb", d)
    assert row["instances"] == 240 and row["invalid readings"] == 48
    assert row["reasons"] == "roughness_closes_backlash: 48"
    assert row["diverged (valid readings)"] == 0 and row["used"] == 192


def test_robustness_counts_settings():
    base = {"rms": readings.evaluate_reading(_data(+1), n_boot=200, seed=0, threshold=0.1)}
    frames = [_data(+1, extra={"te_amplitude": 2e-6}), _data(-1, extra={"te_amplitude": 6e-6})]
    both = Data(
        Path("robust_rms_e1"),
        {"study": {"name": "robust_rms_e1", "resolved_model": {"warmup_periods": 75}}},
        pd.concat([f.frame for f in frames], ignore_index=True),
        None,
        {},
        {},
        "",
        frames[0].grid_axes,
        [],
    )
    per, counts = readings.robustness({"rms_e1": both}, base, n_boot=200, seed=0, threshold=0.1)
    assert set(per["setting"]) == {"e1: te_amplitude=2e-06", "e1: te_amplitude=6e-06"}
    c = counts.set_index("claim").loc["1a"]
    assert c["settings"] == 3 and c["baseline verdict holds"] == 2 and c["reproduced"] == 2


@pytest.mark.parametrize(
    "path",
    sorted(STUDIES.glob("readings_*.toml")) + sorted(STUDIES.glob("robust_*.toml")),
    ids=lambda p: p.stem,
)
def test_shipped_readings_studies_are_valid_and_small(path):
    study = studyfile.load(path)
    assert study.name == path.stem
    assert study.n_instances <= 480  # minutes on 2 cores


def test_never_settled_is_censored_not_dropped():
    from gearsweep.study.paper import claims

    frame = pd.DataFrame(
        {
            "D": [1.1, 1.1, 1.9, 1.9],
            "mesh_frequency": [100.0] * 4,
            "settling_time": [np.nan, np.nan, 0.05, 0.06],
            "diverged": [False, True, False, False],
        }
    )
    content = {
        "study": {
            "name": "s",
            "resolved_model": {"warmup_periods": 75, "record_periods": 25, "ramp_time": 0.1},
        }
    }
    d = Data(Path("s"), content, frame, None, {}, {}, "", ["D"], [])
    out = claims.censor_settling({1: frame}, d)[1]
    assert out["settling_time"].iloc[0] == pytest.approx(100 / 100.0 - 0.1)  # end of the record
    assert np.isnan(out["settling_time"].iloc[1])  # diverged stays without a value
    assert list(out["settling_censored"]) == [True, False, False, False]


def test_identical_replicates_are_counted_per_reading():
    """A deterministic reading's replicates repeat one run: counted per cell."""
    frame = pd.DataFrame(
        {
            "cell": [0, 0, 0, 1, 1, 1],
            "dte_rms": [1.0, 1.0, 1.0, 2.0, 2.5, 2.0],
            "force_std": [3.0, 3.0, 3.0, 4.0, 4.0, 4.0],
        }
    )
    assert readings.identical_cells(frame) == (1, 2)
    frame.loc[4, "dte_rms"] = 2.0
    assert readings.identical_cells(frame) == (2, 2)


def test_seed_table_readings_draw_the_te_phase():
    """The seed-table reading has no W-M term, so its Monte Carlo is over the TE phase (with
    random W-M phases alone every replicate would be the same run)."""
    for path in sorted(STUDIES.glob("*seed_table*.toml")):
        study = studyfile.load(path)
        assert study.model["backlash_model"] in geometry.SEED_TABLE_READINGS, path.name
        assert set(study.random) == {"te_phase"}, path.name
    # every reading of the seed table has its readings study
    names = {p.stem for p in STUDIES.glob("readings_seed_table*.toml")}
    assert names == {f"readings_{r}" for r in geometry.SEED_TABLE_READINGS}


def test_band_split_says_which_part_of_the_speed_moves():
    """1a on the two bands of the start-up speed: a flat low band and a mesh band that rises
    40 % with D (against the claim): the verdict says the mesh band moves, the low band stays."""
    rng = np.random.default_rng(3)
    d = np.repeat(verdicts.PAPER_D, 16)
    frame = pd.DataFrame(
        {
            "D": d,
            "startup_omega_gear_lf_rms": 0.13 * np.exp(0.01 * rng.normal(size=len(d))),
            "startup_omega_gear_mb_rms": 0.05
            * 1.4 ** ((d - 1.1) / 0.8)
            * np.exp(0.02 * rng.normal(size=len(d))),
        }
    )
    bands = tuple(c for c in verdicts.CLAIMS if c.id in verdicts.BAND_SPLITS["1a"])
    tab = verdicts.evaluate_claims({1: frame}, bands, n_boot=200, rule="effect")
    by = tab.set_index("claim")["verdict"]
    assert by["1a-lf"] == "no effect" and by["1a-mb"] == "opposite"
    text = seed_claims.band_split(tab, "1a")
    assert text.startswith("the mesh band moves:") and "low band stays" in text
    # without the mesh-band column there is no split to state
    assert seed_claims.band_split(tab[tab["claim"] == "1a-lf"], "1a") == ""
    (row,) = seed_claims.band_rows(tab)
    assert row["claim"] == "1a bands" and row["verdict"] == text


def test_every_shipped_reading_is_assessed_physically_not_by_its_verdicts():
    """The page states per reading whether it is physically defensible (a fixed table, the same
    whatever the verdicts); exactly one seed-table reading is."""
    shipped = [p.stem.removeprefix(readings.READINGS) for p in STUDIES.glob("readings_*.toml")]
    tab = readings.physical_table(sorted(shipped))
    assert "not assessed" not in set(tab["physically defensible"])
    seed = tab[tab["reading"].str.startswith("seed_table")].set_index("reading")
    assert list(seed.index[seed["physically defensible"].str.startswith("yes")]) == [
        "seed_table_total"
    ]
    assert readings.physical_table(["other"])["physically defensible"].iloc[0] == "not assessed"


def test_steady_contact_case2_differs_from_case2_only_in_e1_and_rq():
    """paper_case2_contact.toml is the shipped Case 2 with e_1 = 0.05 um and R_q = 0.02 um (the
    issue's steady-contact variant); every other setting, the grid and the windows are equal."""
    base = studyfile.load(STUDIES / "paper_case2.toml")
    contact = studyfile.load(STUDIES / "paper_case2_contact.toml")
    assert contact.model["te_amplitude"] == 5e-8 and contact.model["roughness_rms"] == 2e-8
    drop = {"te_amplitude", "roughness_rms"}
    assert {k: v for k, v in contact.model.items() if k not in drop} == {
        k: v for k, v in base.model.items() if k not in drop
    }
    assert contact.grid == base.grid and contact.replicates == base.replicates
    assert contact.integration == base.integration


def test_variant_table_puts_a_variant_beside_the_shipped_case():
    d = _data(+1)
    case2 = d.frame[(d.frame["load"] == 150.0) & (d.frame["speed_rph"] == 12000.0)]
    own = tuple(c for c in verdicts.CLAIMS if c.case == 2)
    kw = {"n_boot": 200, "rule": "effect"}
    shipped = verdicts.evaluate_claims({2: case2}, own, **kw)
    flipped = case2.assign(omega_gear_std=case2["omega_gear_std"].to_numpy()[::-1])
    variant = verdicts.evaluate_claims({2: flipped}, own, **kw)
    mat = readings.variant_table(shipped, {"contact": variant}).set_index("claim")
    assert list(mat.columns) == ["statistic", "shipped", "contact"]
    assert mat.loc["2b", "shipped"].startswith("reproduced (ρ -")
    assert mat.loc["2b", "contact"] == mat.loc["2b", "shipped"]  # force_std unchanged
    # D descending in the rows reversed: omega_gear_std now rises with D
    assert mat.loc["2a", "contact"].startswith("opposite (ρ +")
    assert "reproduced / reproduced / reproduced" in mat.loc["2a", "shipped"]
