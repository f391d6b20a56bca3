"""Readings that the kernel inputs carry (issue 10, item 4; issue 22, item 5): the seed table's
constant backlash under its three readings (half-width, total backlash, the centre distances'
backlash), the continuous W-M flank coordinate, and the per-instance flag of invalid readings
(the RMS of Z_1 + Z_2 against b_0)."""

import numpy as np
import pytest

from gearsweep.errors import InputError
from gearsweep.kernels import geometry, inputs
from gearsweep.study.config import keys
from gearsweep.study.run import engine

P = "float64"


SEED_GEARS = dict(
    teeth_pinion=88, teeth_gear=88, normal_module=3.5e-3, pressure_angle_deg=15, helix_angle_deg=18
)


def _build(n=1, **settings):
    cols = keys.resolve({"precision": P, **settings}, n)
    return inputs.build(cols, np.arange(n), precision=P)


@pytest.mark.parametrize("row", geometry.SEED_TABLE)
def test_seed_table_backlash_is_the_table_in_um_without_wm(row):
    d, b_um, _ = row
    b = _build(backlash_model="seed_table", D=d)
    assert b.params["b0"][0] == pytest.approx(b_um * 1e-6, rel=1e-15)
    assert b.params["n_terms"][0] == 0
    assert b.derived["backlash_mean"][0] == b.params["b0"][0]
    assert b.readings["reading_valid"][0]


def test_centre_distance_inversion_is_the_standard_relation_backwards():
    """j_bt from the printed centre distances: 5.2, 19.3, 47.6, 129.5, 226.1 um (issue 22),
    and the standard relation gives the printed a_w back from it."""
    j = geometry.backlash_from_centre_distance(
        centre_distance=np.array([r[2] for r in geometry.SEED_TABLE]) * 1e-3, **SEED_GEARS
    )
    np.testing.assert_allclose(j * 1e6, [5.23, 19.34, 47.61, 129.48, 226.13], atol=0.005)
    a_w = geometry.centre_distance_standard(backlash=j, **SEED_GEARS)
    np.testing.assert_allclose(a_w * 1e3, [r[2] for r in geometry.SEED_TABLE], rtol=1e-12)
    # with a profile shift the inversion still returns the backlash it was given
    shifted = dict(SEED_GEARS, shift_pinion=0.3, shift_gear=-0.1)
    a = geometry.centre_distance_standard(backlash=3e-5, **shifted)
    back = geometry.backlash_from_centre_distance(centre_distance=a, **shifted)
    assert float(back) == pytest.approx(3e-5, rel=1e-7)


@pytest.mark.parametrize("d", [1.1, 1.4, 1.9])
def test_seed_table_readings_half_width_total_and_centre(d):
    rows = np.array(geometry.SEED_TABLE)
    b_tb = np.interp(d, rows[:, 0], rows[:, 1]) * 1e-6
    half = _build(backlash_model="seed_table", D=d).params["b0"][0]
    total = _build(backlash_model="seed_table_total", D=d)
    centre = _build(backlash_model="seed_table_centre", D=d)
    assert half == pytest.approx(b_tb, rel=1e-15)
    assert total.params["b0"][0] == pytest.approx(b_tb / 2, rel=1e-15)
    b_um = geometry.seed_table_backlash_um("seed_table_centre")
    assert centre.params["b0"][0] == pytest.approx(np.interp(d, rows[:, 0], b_um) * 1e-6)
    np.testing.assert_allclose(b_um * 2, [5.23, 19.34, 47.61, 129.48, 226.13], atol=0.005)
    for b in (total, centre):  # constant backlash, no W-M term, in both readings
        assert b.params["n_terms"][0] == 0 and b.readings["reading_valid"][0]
    with pytest.raises(InputError, match="seed_table_centre"):
        _build(backlash_model="seed_table_centre", D=1.0 + 1e-3)


def test_seed_table_needs_one_d_within_the_table():
    with pytest.raises(InputError, match="seed_table"):
        _build(backlash_model="seed_table", D_pinion=1.3, D_gear=1.5)
    with pytest.raises(InputError, match="seed_table"):
        _build(backlash_model="seed_table", D=1.95)


def test_continuous_coordinate_never_wraps_and_phasor_equals_direct():
    base = {"warmup_periods": 4, "record_periods": 6, "wm_phases": "random", "load": 5000.0}
    b = _build(2, wm_coordinate="continuous", **base)
    n_wrap = b.derived["wm_n_wrap"]
    u_max = (
        b.params["flank_turns"] * n_wrap * b.params["omega"] * b.params["total"] * b.params["dt"]
    )
    assert np.all(u_max < n_wrap - 1.0 + 1e-9) and np.all(u_max > n_wrap - 2.0)
    # the wrapped coordinate is unchanged (n_wrap = 1, the same Params bits)
    w = _build(2, **base)
    assert np.all(w.derived["wm_n_wrap"] == 1.0)
    assert np.array_equal(
        w.params["flank_turns"], _build(2, wm_coordinate="wrapped", **base).params["flank_turns"]
    )
    stats = {}
    for ev in ("phasor", "direct"):
        cols = keys.resolve({"wm_coordinate": "continuous", "wm_evaluation": ev, **base}, 2)
        stats[ev] = engine.run_ensemble(cols, np.arange(2)).stats
    np.testing.assert_allclose(stats["phasor"]["dte_rms"], stats["direct"]["dte_rms"], rtol=1e-9)
    wrapped = engine.run_ensemble(keys.resolve(base, 2), np.arange(2)).stats
    assert not np.allclose(wrapped["dte_rms"], stats["phasor"]["dte_rms"], rtol=1e-6)


def test_invalid_readings_are_flagged_with_the_reason():
    # one zero-phase term of prefactor A: max over the flank of Z_1 + Z_2 is 2 A at f = 0
    one = {"n_min": 0, "n_max": 0, "wm_amplitude": "seed", "backlash": 5e-6}
    a = 1.2e-6  # A = G^(D-1) with D = 1.5
    ok = _build(G=(a**2), D=1.5, **one)
    assert ok.derived["wm_amplitude_pinion"][0] == pytest.approx(a)
    assert ok.readings["reading_valid"][0] and ok.readings["reading_issue"][0] == ""
    a = 3e-6  # 2 A >= b_0 > A: the backlash closes locally -- a note, the reading is valid
    closes = _build(G=(a**2), D=1.5, **one)
    assert closes.readings["reading_valid"][0] and closes.readings["reading_issue"][0] == ""
    mb = _build(wm_amplitude="mb", D=1.1)  # the example: A ~ 2 mm against 5 um
    assert not mb.readings["reading_valid"][0]
    assert mb.readings["reading_issue"][0] == "wm_rms_exceeds_backlash"
    # reported, never dropped: the engine puts the flags in the statistics
    cols = keys.resolve({"G": a**2, "D": 1.5, **one, "warmup_periods": 1, "record_periods": 2}, 1)
    s = engine.run_ensemble(cols, np.arange(1)).stats
    assert s["reading_valid"][0] and s["reading_issue"][0] == "roughness_closes_backlash"
    if s["diverged"][0]:
        assert s["regime"][0] == "invalid-reading"


def test_reading_valid_is_the_rms_of_the_roughness_sum_not_the_prefactor():
    """Under ``rms`` at D = 1.9 the prefactor (1.2 um for R_q = 2 um) is below a 3 um backlash,
    but with equal (zero) phases Z_1 + Z_2 = 2 Z_1 has an RMS of 4 um: invalid; with a 5 um
    backlash it is valid. The RMS is that of the sum sampled over a long flank."""
    rq = {"wm_amplitude": "rms", "roughness_rms": 2e-6, "D": 1.9, "wm_phases": "zero"}
    b = _build(backlash=3e-6, **rq)
    assert b.derived["wm_amplitude_pinion"][0] < 3e-6  # the old test would pass it
    assert not b.readings["reading_valid"][0]
    assert b.readings["reading_issue"][0] == "wm_rms_exceeds_backlash"
    assert _build(backlash=5e-6, **rq).readings["reading_valid"][0]
    # the criterion's RMS against Z_1 + Z_2 summed on a long, fine grid (random phases)
    r = _build(backlash=5e-6, **{**rq, "wm_phases": "random"})
    f = np.linspace(0.0, 2000.0, 4_000_001)
    terms = zip(r.wm_w[0], r.wm_c[0], r.wm_s[0], strict=True)
    z = sum(c * np.cos(w * f) - s * np.sin(w * f) for w, c, s in terms)
    rms = np.sqrt(0.5 * np.sum(r.wm_c[0] ** 2 + r.wm_s[0] ** 2))
    assert np.sqrt(np.mean(z * z)) == pytest.approx(rms, rel=0.01)
    assert 2e-6 < rms < 4e-6  # between one flank's R_q and the in-phase sum
