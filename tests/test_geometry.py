"""Tests of kernels.geometry: seed-gear geometry, ISO stiffness, harmonics, Hertz, backlash."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gearsweep.kernels.geometry import (
    SEED_TABLE,
    HelicalGeometry,
    centre_distance_seed_formula,
    centre_distance_standard,
    helical_geometry,
    hertz_constant,
    inv,
    inv_inverse,
    iso6336_mesh_stiffness,
    mesh_equivalent_mass,
    seed_table_comparison,
    stiffness_harmonics,
)

SEED = {
    "teeth_pinion": 88,
    "teeth_gear": 88,
    "normal_module": 3.5e-3,
    "pressure_angle_deg": 15.0,
    "helix_angle_deg": 18.0,
    "face_width": 50e-3,
}
SEED_NO_B = {k: v for k, v in SEED.items() if k != "face_width"}


@pytest.fixture(scope="module")
def seed_geom() -> HelicalGeometry:
    return helical_geometry(**SEED)


# ------------------------------------------------------------------------------ involute


def test_inv_known_value() -> None:
    # inv(20 deg) from involute tables
    assert inv(math.radians(20.0)) == pytest.approx(0.014904383867336446, abs=1e-16)
    assert float(inv(0.0)) == 0.0


@pytest.mark.parametrize("alpha", [1e-4, 0.05, math.radians(15.0), 0.5, 1.0, 1.4, 1.55])
def test_inv_inverse_round_trip_scalar(alpha: float) -> None:
    assert abs(float(inv_inverse(inv(alpha))) - alpha) < 1e-14


def test_inv_inverse_round_trip_array_and_odd() -> None:
    alpha = np.linspace(1e-3, 1.5, 2001)
    back = inv_inverse(inv(alpha))
    assert back.shape == alpha.shape
    assert np.max(np.abs(back - alpha)) < 1e-14
    np.testing.assert_allclose(
        inv(inv_inverse(np.array([1e-6, 0.01, 3.0]))), [1e-6, 0.01, 3.0], rtol=1e-14
    )
    assert float(inv_inverse(0.0)) == 0.0
    assert float(inv_inverse(-inv(0.3))) == pytest.approx(-0.3, abs=1e-14)


# ------------------------------------------------------------------------------ geometry


@pytest.mark.parametrize(
    ("name", "scale", "printed", "half_digit"),
    [
        ("alpha_t", 180.0 / math.pi, 15.735, 5e-4),
        ("rb1", 1e3, 155.858, 5e-4),
        ("rb2", 1e3, 155.858, 5e-4),
        ("beta_b", 180.0 / math.pi, 17.37, 5e-3),
        ("p_bt", 1e3, 11.128, 5e-4),
        ("a", 1e3, 323.850, 5e-4),
        ("a_w", 1e3, 323.850, 5e-4),
        ("eps_alpha", 1.0, 2.07, 5e-3),
        ("eps_beta", 1.0, 1.41, 5e-3),
    ],
)
def test_seed_geometry_printed_digits(
    seed_geom: HelicalGeometry, name: str, scale: float, printed: float, half_digit: float
) -> None:
    value = float(getattr(seed_geom, name)) * scale
    assert abs(value - printed) <= half_digit, (name, value)


def test_seed_geometry_consistency(seed_geom: HelicalGeometry) -> None:
    g = seed_geom
    # zero shift: operating = reference
    assert float(g.alpha_wt) == pytest.approx(float(g.alpha_t), abs=1e-14)
    assert float(g.r1) * 1e3 == pytest.approx(161.925, abs=5e-4)
    assert float(g.ra1) == pytest.approx(float(g.r1) + 3.5e-3, abs=1e-15)
    # path of contact A..E is eps_alpha base pitches long; pitch point inside it
    assert float((g.rho_end - g.rho_start) / g.p_bt) == pytest.approx(float(g.eps_alpha), 1e-12)
    assert float(g.rho_start) < float(g.rho_pitch) < float(g.rho_end) < float(g.line_of_action)
    assert float(g.line_of_action) == pytest.approx(
        float(g.a) * math.sin(float(g.alpha_t)), rel=1e-14
    )
    assert float(g.rho_pitch) == pytest.approx(float(g.line_of_action) / 2, rel=1e-12)
    for f in dataclasses.fields(g):
        assert getattr(g, f.name).dtype == np.float64


def test_profile_shift_centre_distance() -> None:
    g = helical_geometry(**SEED, shift_pinion=0.3, shift_gear=0.2)
    assert float(g.a_w) > float(g.a)
    assert float(g.a_w * np.cos(g.alpha_wt)) == pytest.approx(float(g.a * np.cos(g.alpha_t)))
    assert float(g.ra1 - g.r1) == pytest.approx(3.5e-3 * 1.3, rel=1e-12)
    # zero-backlash standard relation gives the same operating centre distance
    a_w = centre_distance_standard(backlash=0.0, shift_pinion=0.3, shift_gear=0.2, **SEED_NO_B)
    assert float(a_w) == pytest.approx(float(g.a_w), rel=1e-14)
    # first-order shift formula: a_w - a ~ (x1 + x2) m_n (cos alpha_t / cos alpha_wt ~ 1)
    assert float(g.a_w - g.a) == pytest.approx(0.5 * 3.5e-3, rel=0.05)


# ------------------------------------------------------------------------------ ISO stiffness


def test_iso_stiffness_seed(seed_geom: HelicalGeometry) -> None:
    k = float(iso6336_mesh_stiffness(**SEED, eps_alpha=seed_geom.eps_alpha))
    assert k == pytest.approx(1.2e9, rel=0.05)
    # hand computation with the literal ISO 6336-1 numbers
    beta = math.radians(18.0)
    beta_b = float(seed_geom.beta_b)
    zn = 88.0 / (math.cos(beta_b) ** 2 * math.cos(beta))
    q = 0.04723 + 0.15551 / zn + 0.25791 / zn
    c_b = (1 + 0.5 * (1.2 - 1.25)) * (1 - 0.02 * (20 - 15))
    c_prime = (1 / q) * 0.8 * 1.0 * c_b * math.cos(beta)
    c_ga = c_prime * (0.75 * float(seed_geom.eps_alpha) + 0.25)
    assert k == pytest.approx(c_ga * 50.0 * 1e6, rel=1e-12)


def test_iso_stiffness_shift_and_trend() -> None:
    k0 = float(iso6336_mesh_stiffness(**SEED, eps_alpha=2.0))
    # wider face, larger contact ratio: stiffer; linear in face width
    k_wide = float(iso6336_mesh_stiffness(**{**SEED, "face_width": 0.1}, eps_alpha=2.0))
    assert k_wide == pytest.approx(2 * k0, rel=1e-12)
    assert float(iso6336_mesh_stiffness(**SEED, eps_alpha=2.5)) > k0
    # positive shift on the pinion changes q' by C4 x1 + C5 x1/zn1 + C8 x1^2 (< 0 for x1=0.5)
    k_shift = float(iso6336_mesh_stiffness(**SEED, eps_alpha=2.0, shift_pinion=0.5))
    assert k_shift > k0


# ------------------------------------------------------------------------------ harmonics


def _numeric_harmonics(ea: float, eb: float, n_grid: int, n_h: int = 3) -> tuple:
    """Independent check: sample the periodised contact-length sum and FFT it."""
    u = np.arange(n_grid, dtype=np.float64) / n_grid
    total = np.zeros(n_grid)
    n_lo = -math.ceil(ea + eb) - 2
    for n in range(n_lo, 3):
        v = u + n  # rolling position of pair n's mid-face point from A, base pitches
        if eb > 0.0:
            # length of the contact line [v - eb/2, v + eb/2] lying on the path [0, ea]
            seg = np.minimum(v + eb / 2, ea) - np.maximum(v - eb / 2, 0.0)
            total += np.clip(seg, 0.0, None) / eb
        else:  # spur: pairs in contact, half value exactly at the edges
            inside = ((v > 0.0) & (v < ea)).astype(float)
            edge = (v == 0.0) | (v == ea)
            total += np.where(edge, 0.5, inside)
    c = np.fft.fft(total) / n_grid
    mean = c[0].real
    kappa = 2.0 * np.abs(c[1 : n_h + 1]) / mean
    phase = np.angle(c[1 : n_h + 1])
    return mean, kappa, phase


def _wrap(x: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * x))


@pytest.mark.parametrize(
    ("ea", "eb"),
    [
        (2.072529889590141, 1.4051880615478085),  # seed gears
        (1.6, 0.8),
        (1.45, 2.3),
        (1.8, 0.37),
        (2.072529889590141, 1e-3),  # near spur
    ],
)
def test_stiffness_harmonics_vs_fft(ea: float, eb: float) -> None:
    mean, kappa_n, phase_n = _numeric_harmonics(ea, eb, 2**18)
    assert mean == pytest.approx(ea, rel=1e-9)  # mean number of pairs in contact
    kappa, phase = stiffness_harmonics(eps_alpha=ea, eps_beta=eb, n_harmonics=3)
    assert kappa.shape == (3,) and phase.shape == (3,)
    assert np.all(kappa >= 0.0)
    assert np.all((phase > -np.pi) & (phase <= np.pi))
    assert np.all(kappa_n > 1e-3)  # phases well defined
    np.testing.assert_allclose(kappa, kappa_n, atol=1e-6, rtol=0)
    np.testing.assert_allclose(_wrap(phase - phase_n), 0.0, atol=1e-6)


@pytest.mark.parametrize("ea", [1.375, 1.625, 1.875, 2.25])
def test_stiffness_harmonics_spur_limit(ea: float) -> None:
    # dyadic eps_alpha: the rectangular wave's edges fall on grid nodes
    _, kappa_n, phase_n = _numeric_harmonics(ea, 0.0, 2**16)
    assert np.all(kappa_n > 1e-2)  # phases well defined
    kappa, phase = stiffness_harmonics(eps_alpha=ea, eps_beta=0.0, n_harmonics=3)
    np.testing.assert_allclose(kappa, kappa_n, atol=1e-6, rtol=0)
    np.testing.assert_allclose(_wrap(phase - phase_n), 0.0, atol=1e-6)
    # rectangular wave of mean ea: kappa_h = 2 |sin(pi h ea)| / (pi h ea)
    h = np.arange(1, 4)
    np.testing.assert_allclose(
        kappa, 2 * np.abs(np.sin(np.pi * h * ea)) / (np.pi * h * ea), rtol=1e-12
    )
    # continuity eps_beta -> 0
    k_small, p_small = stiffness_harmonics(eps_alpha=ea, eps_beta=1e-7, n_harmonics=3)
    np.testing.assert_allclose(k_small, kappa, atol=1e-9)
    np.testing.assert_allclose(_wrap(p_small - phase), 0.0, atol=1e-9)


def test_stiffness_harmonics_seed_value(seed_geom: HelicalGeometry) -> None:
    kappa, phase = stiffness_harmonics(eps_alpha=seed_geom.eps_alpha, eps_beta=seed_geom.eps_beta)
    assert kappa.shape == (1,)
    assert float(kappa[0]) == pytest.approx(0.01503, abs=5e-5)
    assert float(kappa[0]) == pytest.approx(0.015, rel=0.05)  # MODEL.md: about 1.5 %
    # the coefficient is negative (sinc(eps_beta) < 0): phase = pi - pi eps_alpha (wrapped)
    assert float(phase[0]) == pytest.approx(float(_wrap(np.pi - np.pi * seed_geom.eps_alpha)))
    # with the rounded printed ratios (2.07, 1.41) kappa_1 is about 0.0146
    k_rounded, _ = stiffness_harmonics(eps_alpha=2.07, eps_beta=1.41)
    assert float(k_rounded[0]) == pytest.approx(0.0146, abs=1e-4)


def test_stiffness_harmonics_reconstructs_waveform() -> None:
    ea, eb = 1.6, 0.8
    kappa, phase = stiffness_harmonics(eps_alpha=ea, eps_beta=eb, n_harmonics=400)
    phi = np.linspace(0, 2 * np.pi, 257)
    h = np.arange(1, 401)
    series = 1 + np.sum(kappa * np.cos(h * phi[:, None] + phase), axis=1)
    u = phi / (2 * np.pi)
    direct = np.zeros_like(u)
    for n in range(-4, 3):
        v = u + n
        direct += np.clip(np.minimum(v + eb / 2, ea) - np.maximum(v - eb / 2, 0.0), 0, None) / eb
    np.testing.assert_allclose(series, direct / ea, atol=2e-4)


# ------------------------------------------------------------------------------ Hertz


def test_hertz_constant_seed_hand(seed_geom: HelicalGeometry) -> None:
    g = seed_geom
    k = float(
        hertz_constant(
            r1=g.r1,
            r2=g.r2,
            alpha_wt=g.alpha_wt,
            beta_b=g.beta_b,
            youngs_pinion=206e9,
            youngs_gear=206e9,
            poisson_pinion=0.3,
            poisson_gear=0.3,
        )
    )
    # hand: E* = E / (2 (1 - nu^2)); rho = 161.925 mm sin(15.7346 deg) / cos(17.3668 deg)
    e_star = 206e9 / (2 * (1 - 0.09))
    rho = 0.16192518253 * math.sin(math.radians(15.7345694)) / math.cos(math.radians(17.3667812))
    r_star = rho / 2
    assert rho == pytest.approx(0.0460084, abs=1e-7)
    assert k == pytest.approx(4 / 3 * e_star * math.sqrt(r_star), rel=1e-8)
    assert k == pytest.approx(2.28896e10, rel=1e-5)


def test_hertz_constant_asymmetric() -> None:
    k = float(
        hertz_constant(
            r1=0.05,
            r2=0.15,
            alpha_wt=math.radians(20.0),
            beta_b=0.0,
            youngs_pinion=210e9,
            youngs_gear=110e9,
            poisson_pinion=0.3,
            poisson_gear=0.34,
        )
    )
    s = math.sin(math.radians(20.0))
    rho1, rho2 = 0.05 * s, 0.15 * s
    e_star = 1 / ((1 - 0.09) / 210e9 + (1 - 0.34**2) / 110e9)
    assert k == pytest.approx(4 / 3 * e_star * math.sqrt(rho1 * rho2 / (rho1 + rho2)), rel=1e-13)


# ------------------------------------------------------------------------------ backlash


def test_centre_distance_zero_backlash_is_reference(seed_geom: HelicalGeometry) -> None:
    a_w = float(centre_distance_standard(backlash=0.0, **SEED_NO_B))
    assert a_w == pytest.approx(float(seed_geom.a), rel=1e-15)
    # the seed formula at zero backlash: m_n (z1 + z2) / 2, no 1/cos(beta)
    a_seed = float(centre_distance_seed_formula(backlash=0.0, **SEED_NO_B))
    assert a_seed == pytest.approx(3.5e-3 * 176 / 2, rel=1e-14)


@pytest.mark.parametrize("j", [1e-6, 5e-6, 2e-5])
def test_centre_distance_small_backlash_linear(seed_geom: HelicalGeometry, j: float) -> None:
    da = float(centre_distance_standard(backlash=j, **SEED_NO_B)) - float(seed_geom.a)
    assert da == pytest.approx(j / (2 * math.sin(float(seed_geom.alpha_t))), rel=2e-3)
    # seed formula: a_w decreases with backlash (its sign)
    assert float(centre_distance_seed_formula(backlash=j, **SEED_NO_B)) < 3.5e-3 * 88


def test_seed_table_rows() -> None:
    assert len(SEED_TABLE) == 5
    assert SEED_TABLE[0] == (1.1, 5.5094, 323.860)
    assert SEED_TABLE[-1] == (1.9, 8.6869, 324.264)


def test_seed_table_comparison_facts() -> None:
    rows = seed_table_comparison()
    assert [r["D"] for r in rows] == [1.1, 1.3, 1.5, 1.7, 1.9]
    keys = {
        "D",
        "seed_backlash_mm",
        "seed_centre_distance_mm",
        "standard_mm_reading_mm",
        "standard_um_reading_mm",
        "seed_formula_mm_reading_mm",
        "seed_formula_um_reading_mm",
        "standard_mm_reading_diff_mm",
        "standard_um_reading_diff_mm",
        "seed_formula_mm_reading_diff_mm",
        "seed_formula_um_reading_diff_mm",
    }
    for r in rows:
        assert set(r) == keys
        for name in ("standard_mm", "standard_um", "seed_formula_mm", "seed_formula_um"):
            assert r[f"{name}_reading_diff_mm"] == pytest.approx(
                r[f"{name}_reading_mm"] - r["seed_centre_distance_mm"], abs=1e-12
            )
    # row 1 is reproduced by the standard formula with the backlash in um, within 1 um
    assert abs(rows[0]["standard_um_reading_diff_mm"]) < 1e-3
    assert rows[0]["standard_um_reading_diff_mm"] == pytest.approx(0.52e-3, abs=0.05e-3)
    # rows 2..5 are not: the standard um reading falls short by these amounts [um]
    measured_um = [-24.9, -76.0, -224.4, -397.6]
    for r, d_um in zip(rows[1:], measured_um, strict=True):
        assert r["standard_um_reading_diff_mm"] * 1e3 == pytest.approx(d_um, abs=0.1)
    # the mm reading is far off (+8.8 to +12.8 mm), the seed formula even more (-15.8 to -22.2)
    for r in rows:
        assert 8.8 < r["standard_mm_reading_diff_mm"] < 12.8
        assert -16.3 < r["seed_formula_um_reading_diff_mm"] < -15.8
        assert -22.3 < r["seed_formula_mm_reading_diff_mm"] < -15.8
    # no other formula/unit combination reproduces any row within 10 um
    for i, r in enumerate(rows):
        for name in ("standard_mm", "standard_um", "seed_formula_mm", "seed_formula_um"):
            if i == 0 and name == "standard_um":
                continue
            assert abs(r[f"{name}_reading_diff_mm"]) > 1e-2


# ------------------------------------------------------------------------------ equivalent mass


def test_mesh_equivalent_mass(seed_geom: HelicalGeometry) -> None:
    m = float(
        mesh_equivalent_mass(
            rb1=seed_geom.rb1, rb2=seed_geom.rb2, inertia_pinion=0.4, inertia_gear=0.4
        )
    )
    assert m == pytest.approx(0.2 / 0.15585757140789672**2, rel=1e-14)
    assert m == pytest.approx(8.2333, abs=1e-4)
    m2 = float(mesh_equivalent_mass(rb1=0.05, rb2=0.1, inertia_pinion=0.01, inertia_gear=0.2))
    assert m2 == pytest.approx(1 / (0.0025 / 0.01 + 0.01 / 0.2), rel=1e-14)


# ------------------------------------------------------------------------------ vectorisation


def test_vectorised_matches_scalar_calls() -> None:
    z1 = np.array([20, 31, 88])
    z2 = np.array([50, 77, 88])
    mn = np.array([2e-3, 3e-3, 3.5e-3])
    an = np.array([20.0, 17.5, 15.0])
    beta = np.array([10.0, 25.0, 18.0])
    b = np.array([20e-3, 35e-3, 50e-3])
    x1 = np.array([0.1, 0.0, 0.0])
    x2 = np.array([-0.05, 0.2, 0.0])
    j = np.array([1e-5, 3e-5, 5.5094e-6])
    common = {
        "teeth_pinion": z1,
        "teeth_gear": z2,
        "normal_module": mn,
        "pressure_angle_deg": an,
        "helix_angle_deg": beta,
        "shift_pinion": x1,
        "shift_gear": x2,
    }
    gv = helical_geometry(**common, face_width=b)
    kv = iso6336_mesh_stiffness(**common, face_width=b, eps_alpha=gv.eps_alpha)
    kap_v, ph_v = stiffness_harmonics(eps_alpha=gv.eps_alpha, eps_beta=gv.eps_beta, n_harmonics=2)
    hv = hertz_constant(
        r1=gv.r1,
        r2=gv.r2,
        alpha_wt=gv.alpha_wt,
        beta_b=gv.beta_b,
        youngs_pinion=206e9,
        youngs_gear=206e9,
        poisson_pinion=0.3,
        poisson_gear=0.3,
    )
    cs_v = centre_distance_standard(backlash=j, **common)
    cf_v = centre_distance_seed_formula(backlash=j, **common)
    mv = mesh_equivalent_mass(rb1=gv.rb1, rb2=gv.rb2, inertia_pinion=0.4, inertia_gear=0.4)
    assert kap_v.shape == (3, 2) and ph_v.shape == (3, 2)
    for f in dataclasses.fields(gv):
        assert getattr(gv, f.name).shape == (3,)
    for i in range(3):
        ci = {k: float(v[i]) for k, v in common.items()}
        gs = helical_geometry(**ci, face_width=float(b[i]))
        for f in dataclasses.fields(gs):
            assert float(getattr(gs, f.name)) == float(getattr(gv, f.name)[i]), f.name
        ks = iso6336_mesh_stiffness(**ci, face_width=float(b[i]), eps_alpha=float(gs.eps_alpha))
        assert float(ks) == pytest.approx(float(kv[i]), rel=1e-15)
        kap, ph = stiffness_harmonics(
            eps_alpha=float(gs.eps_alpha), eps_beta=float(gs.eps_beta), n_harmonics=2
        )
        np.testing.assert_allclose(kap, kap_v[i], rtol=1e-15)
        np.testing.assert_allclose(ph, ph_v[i], rtol=1e-15)
        hs = hertz_constant(
            r1=float(gs.r1),
            r2=float(gs.r2),
            alpha_wt=float(gs.alpha_wt),
            beta_b=float(gs.beta_b),
            youngs_pinion=206e9,
            youngs_gear=206e9,
            poisson_pinion=0.3,
            poisson_gear=0.3,
        )
        assert float(hs) == pytest.approx(float(hv[i]), rel=1e-15)
        cs = centre_distance_standard(backlash=float(j[i]), **ci)
        cf = centre_distance_seed_formula(backlash=float(j[i]), **ci)
        assert float(cs) == pytest.approx(float(cs_v[i]), rel=1e-15)
        assert float(cf) == pytest.approx(float(cf_v[i]), rel=1e-15)
        ms = mesh_equivalent_mass(
            rb1=float(gs.rb1), rb2=float(gs.rb2), inertia_pinion=0.4, inertia_gear=0.4
        )
        assert float(ms) == pytest.approx(float(mv[i]), rel=1e-15)


def test_broadcasting_scalar_with_array() -> None:
    g = helical_geometry(**{**SEED, "helix_angle_deg": np.array([0.0, 10.0, 18.0, 30.0])})
    assert g.a.shape == (4,)
    assert g.r1.shape == (4,)
    assert float(g.eps_beta[0]) == 0.0  # spur
    assert np.all(np.diff(g.a) > 0)
